"""LBIHDR retrieval and learning time at 4 800-d against brute-force K-NN, in one run.

The peer is scikit-learn's ``KNeighborsClassifier(n_neighbors=1,
algorithm="brute")`` fitted on the same prototypes. For each tree size the
script times single-sample queries of both and prints their ratio and 1-NN
accuracy on held-out windows; then it times every update of one LBIHDR tree
(``partial_fit`` one window at a time; per-update minimum over repeated
identical runs) and prints the median rate and the slowest / median ratio.
Data: 80x20x3 colour windows cut from bundled photographs
(``cortexdev.experiments.trees.window_images``), one class per photograph.

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_trees.py [--quick] [--json PATH]
"""

import os

# Before numpy is imported: BLAS reads its thread count once, when it loads.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
from dataclasses import asdict, replace  # noqa: E402

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from cortexdev.experiments.trees import Config, retrieval, update_times  # noqa: E402

FULL = Config(n_timing=5000, timing_repeats=2, sizes=(1000, 3000, 10000, 30000, 100000), n_queries=200, n_test=500)
QUICK = replace(FULL, n_timing=2000, sizes=(1000, 3000, 10000), n_queries=100, n_test=300)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="sizes up to 10 000 prototypes (about 2 minutes)")
    parser.add_argument("--json", metavar="PATH", help="also write the numbers to this JSON file")
    args = parser.parse_args()
    config = QUICK if args.quick else FULL
    with threadpool_limits(limits=1):
        print(f"python {platform.python_version()}, numpy {np.__version__}, cores {len(os.sched_getaffinity(0))}")
        print("config:", asdict(config), "\n")
        rows = retrieval(config)
        timing, _ = update_times(config)
    print(f"{'prototypes':>10}  {'depth':>5}  {'LBIHDR ms':>9}  {'brute ms':>9}  {'brute/LBIHDR':>12}  "
          f"{'LBIHDR acc':>10}  {'K-NN acc':>8}  {'agree':>6}")
    for r in rows:
        print(f"{r['n_prototypes']:>10,}  {r['depth']:>5}  {r['lbihdr_query_ms']:>9.3f}  {r['knn_brute_query_ms']:>9.2f}  "
              f"{r['speedup']:>12.1f}  {r['lbihdr_accuracy']:>10.3f}  {r['knn_accuracy']:>8.3f}  {r['agreement']:>6.3f}")
    first, last = rows[0], rows[-1]
    print(f"\nquery time ratio {last['n_prototypes']:,} / {first['n_prototypes']:,} prototypes: "
          f"LBIHDR {last['lbihdr_query_ms'] / first['lbihdr_query_ms']:.2f}x, "
          f"brute K-NN {last['knn_brute_query_ms'] / first['knn_brute_query_ms']:.2f}x "
          f"(prototypes {last['n_prototypes'] / first['n_prototypes']:.0f}x)")
    print(f"updates ({timing['n_updates']} at {timing['input_dim']}-d): median {timing['median_ms']:.3f} ms "
          f"({timing['update_rate_hz']:.0f} Hz), slowest {timing['max_ms']:.2f} ms = {timing['max_over_median']:.1f}x median "
          f"(single runs {', '.join(f'{r:.1f}x' for r in timing['max_over_median_single_run'])}), "
          f"{timing['balance_steps']} balance steps (max {timing['balance_max_ms']:.2f} ms), "
          f"{timing['redistributions']} redistributions (max {timing['redistribution_max_ms']:.2f} ms)")
    if args.json:
        with open(args.json, "w") as file:
            json.dump({"config": asdict(config), "retrieval": rows, "update_times": timing}, file, indent=2)


if __name__ == "__main__":
    main()
