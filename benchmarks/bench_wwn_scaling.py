"""How the Where-What Network's training cost grows with V2 depth and with the number of classes.

One core (every BLAS pool pinned to one thread). Stimuli of
``cortexdev.experiments.wwn``: the paper task's five objects, and
Fashion-MNIST's ten classes of instances (``load_objects("fashion-mnist")``),
every class at every position once per epoch on the training backgrounds.
For each (object set, ``v2_depth``) a fresh ``WhereWhatNetwork(n_types=N,
v2_depth=D, random_state=0)`` learns one epoch (V2 neighbourhood updates),
then a second epoch is timed (winner only, the steady state); the figure is
network iterations per second (a presentation is 3 iterations) and the time
per presentation relative to the paper task at depth 3 (the default). A
warm-up call compiles the kernels first. One timed epoch per cell.

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_wwn_scaling.py [--depths 1,3,6,12] [--json PATH]
"""

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import blas_summary, machine, print_table  # noqa: E402

from cortexdev.data import natural_images, where_what_stimuli  # noqa: E402
from cortexdev.experiments.wwn import load_objects  # noqa: E402
from cortexdev.wwn import WhereWhatNetwork  # noqa: E402


def measure(spec: str, depth: int, seed: int = 0) -> dict:
    objects, _, names = load_objects(spec, seed=seed)
    rng = np.random.default_rng(seed)
    backgrounds = natural_images("train")
    first, second = (where_what_stimuli(objects, backgrounds, rng=rng) for _ in range(2))
    net = WhereWhatNetwork(n_types=len(names), v2_depth=depth, random_state=seed)
    net.partial_fit(*first)
    start = time.perf_counter()
    net.partial_fit(*second)
    seconds = time.perf_counter() - start
    n = len(second[0])
    return {"objects": spec, "n_types": len(names), "v2_depth": depth, "presentations": n,
            "iterations_per_second": 3 * n / seconds, "ms_per_presentation": 1e3 * seconds / n,
            "v2_neurons": int(net.v2_.n_neurons)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--depths", default="1,3,6,12", help="V2 depths, comma-separated")
    parser.add_argument("--objects", default="paper,fashion-mnist", help="object sets, comma-separated")
    parser.add_argument("--json", metavar="PATH", help="also write the numbers to this JSON file")
    args = parser.parse_args()
    depths = [int(d) for d in args.depths.split(",")]
    with threadpool_limits(limits=1):
        print(", ".join(f"{key} {value}" for key, value in machine().items()))
        for line in blas_summary():
            print(line)
        warm = load_objects("paper")[0]
        WhereWhatNetwork(n_types=5, random_state=0).partial_fit(
            *where_what_stimuli(warm, natural_images("train"), n=20, rng=0))
        rows = [measure(spec, depth) for spec in args.objects.split(",") for depth in depths]
    base = next((r for r in rows if r["objects"] == "paper" and r["v2_depth"] == 3), rows[0])
    table = [[r["objects"], r["n_types"], r["v2_depth"], r["v2_neurons"], f"{r['iterations_per_second']:.0f}",
              f"{r['ms_per_presentation']:.3f}", f"{r['ms_per_presentation'] / base['ms_per_presentation']:.2f}"]
             for r in rows]
    print(f"\nload average {os.getloadavg()[0]:.2f}; one timed epoch (the second) per row\n")
    print_table(["objects", "types", "V2 depth", "V2 neurons", "iterations/s", "ms/presentation",
                 "/ paper at depth 3"], table)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
