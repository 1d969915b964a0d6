"""Leave-one-photograph-out folds of ``cortexdev wwn-validate``: in-process, then on a local Dask cluster.

Both runs in one process, one after the other, on the same config
(``wwn-validate --epochs 2`` by default: paper objects, seed 1, all seven
training photographs):

1. serial: :func:`cortexdev.experiments.wwn.validate` with neither workers
   nor scheduler (the folds in turn, in this process);
2. parallel: the same call with ``workers=N`` (``--workers N``): a
   ``LocalCluster`` of N single-threaded worker processes, started and
   closed inside the timed call, so its start-up (spawning the workers,
   importing cortexdev, loading numba's cache) is counted.

Printed: each fold's scores from both runs (they must be identical: the
script exits 1 otherwise), both wall times and the speedup serial /
parallel. With F folds on N workers the speedup cannot pass F / ceil(F / N)
(7 folds on 2 workers: 1.75).

Then, unless ``--no-probe``, what the machine itself allows, without Dask:
one fold timed in a fresh process alone, then the same fold in N fresh
processes at once (each process imports the package and runs one untimed
1-epoch fold first, so that only the fold is timed). N cores running N
folds at once do ``N * alone / slowest`` times the work of one; where that
is below N, the folds contend for something the cores share (memory
bandwidth, cache), and no scheduler gets past it.

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_sweep.py [--epochs 2] [--workers 2]
        [--photographs moon,brick] [--no-probe] [--json PATH]

Target (issue 19): identical scores, speedup >= 1.7 with 2 workers on 2 cores.
"""

import os

# Before numpy is imported: BLAS reads its thread count once, when it loads.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import blas_summary, machine, print_table  # noqa: E402

from cortexdev.data import natural_image_names  # noqa: E402
from cortexdev.experiments.wwn import Config, validate  # noqa: E402


_PROBE = """
import sys, time
from cortexdev.experiments.wwn import Config, validation_fold
validation_fold(Config(epochs=1, seed=int(sys.argv[3])), sys.argv[2])
start = time.perf_counter()
validation_fold(Config(epochs=int(sys.argv[1]), seed=int(sys.argv[3])), sys.argv[2])
print(time.perf_counter() - start)
"""


def _folds_at_once(n: int, epochs: int, photograph: str, seed: int) -> list[float]:
    """Seconds of one fold in each of ``n`` fresh processes started together (each warmed up first, untimed)."""
    runs = [subprocess.Popen([sys.executable, "-c", _PROBE, str(epochs), photograph, str(seed)], stdout=subprocess.PIPE,
                             text=True) for _ in range(n)]
    return [float(run.communicate()[0].split()[-1]) for run in runs]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--epochs", type=int, default=2, help="Training epochs per fold (wwn-validate --epochs).")
    parser.add_argument("--workers", type=int, default=2, help="Local cluster size of the parallel run.")
    parser.add_argument("--photographs", default=None, help="Comma-separated folds (default: all seven).")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--no-probe", action="store_true", help="Skip timing folds in plain processes alone and at once.")
    parser.add_argument("--json", type=Path, default=None, help="Also write the numbers here.")
    args = parser.parse_args()

    chosen = args.photographs.split(",") if args.photographs else natural_image_names("train")
    config = Config(epochs=args.epochs, seed=args.seed)
    print("machine:", machine())
    for line in blas_summary():
        print("  ", line)
    print(f"wwn-validate --epochs {args.epochs} --seed {args.seed}: {len(chosen)} folds ({', '.join(chosen)})")

    start = time.perf_counter()
    serial = validate(config, chosen)
    serial_seconds = time.perf_counter() - start
    start = time.perf_counter()
    parallel = validate(config, chosen, workers=args.workers)
    parallel_seconds = time.perf_counter() - start

    rows = []
    for name in chosen:
        for run, scores in (("serial", serial), (f"{args.workers} workers", parallel)):
            fold = scores["folds"][name]
            rows.append((f"{name} ({run})", f"{fold['free']['recognition']:.4f}", f"{fold['free']['position_error_px']:.4f}",
                         f"{fold['position_given']['recognition']:.4f}", f"{fold['type_given']['position_error_px']:.4f}"))
    print_table(("fold", "free recognition", "free error px", "position-given recognition", "type-given error px"), rows)
    identical = serial == parallel
    speedup = serial_seconds / parallel_seconds
    bound = len(chosen) / math.ceil(len(chosen) / args.workers)
    print(f"per-fold scores identical: {identical}")
    print(f"serial {serial_seconds:.1f} s, {args.workers} workers {parallel_seconds:.1f} s: "
          f"speedup {speedup:.2f}x (at most {bound:.2f}x for {len(chosen)} folds on {args.workers} workers; target 1.7x)")
    probe = {}
    if not args.no_probe:
        probe["alone"] = _folds_at_once(1, args.epochs, chosen[0], args.seed)[0]
        probe["at_once"] = _folds_at_once(args.workers, args.epochs, chosen[0], args.seed)
        probe["throughput"] = args.workers * probe["alone"] / max(probe["at_once"])
        print(f"one fold ({chosen[0]}) in a plain process: {probe['alone']:.1f} s alone, "
              f"{', '.join(f'{t:.1f}' for t in probe['at_once'])} s in {args.workers} processes at once: "
              f"{args.workers} cores do {probe['throughput']:.2f}x the work of one on these folds")
    if args.json is not None:
        args.json.write_text(json.dumps({
            "machine": machine(), "epochs": args.epochs, "workers": args.workers, "folds": chosen,
            "serial_seconds": serial_seconds, "parallel_seconds": parallel_seconds, "speedup": speedup,
            "identical": identical, "probe": probe, "serial": serial, "parallel": parallel,
        }, indent=2))
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
