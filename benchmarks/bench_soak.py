"""Soak: a million online updates of CCIPCA, an InPlaceLayer and an LBIHDR tree with merging.

Each learner sees one long stream, in blocks; after every block the script
samples the process's resident memory and the time per update of that block,
so that growth of either shows as a trend along the stream. The stream is
stationary (a fixed mixture), so a learner with bounded state must show flat
memory and flat time per update. CCIPCA's peer on the same stream is
scikit-learn's IncrementalPCA (``partial_fit`` in batches of 500), and the
ratio of their time per sample is printed.

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_soak.py [--updates N] [--quick] [--json PATH]

Learners (sizes chosen so that one update is a few microseconds to a few
tens of microseconds):

- ``CCIPCA(n_components=5)`` on 32-d samples, one ``partial_fit`` per block;
- ``InPlaceLayer(grid=(10, 10, 1), n_inputs=32, k=1, neighbourhood=(3, 3))``,
  ``update`` on each block;
- ``LBIHDRRegressor(merge_threshold=0.5)`` on 16-d samples from 50 clusters
  with a scalar target, one ``partial_fit`` per block: samples closer than
  the threshold to a prototype merge into it, so the prototype count must
  stay bounded.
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import machine, print_table  # noqa: E402

from sklearn.decomposition import IncrementalPCA  # noqa: E402

from cortexdev.decomposition import CCIPCA  # noqa: E402
from cortexdev.layers import InPlaceLayer  # noqa: E402
from cortexdev.tree import LBIHDRRegressor  # noqa: E402


def resident_mib() -> float:
    """Current resident set size of this process, MiB (from /proc/self/statm)."""
    with open("/proc/self/statm") as statm:
        pages = int(statm.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def stream(kind: str, n: int, rng: np.random.Generator):
    """``n`` samples of a stationary stream, generated block by block (the stream itself is never held)."""
    dims = {"ccipca": 32, "layer": 32, "tree": 16}[kind]
    centres = np.random.default_rng(12345).standard_normal((50, dims)) * 3.0
    scales = np.linspace(3.0, 0.1, dims)

    def block(size):
        if kind == "tree":
            labels = rng.integers(0, len(centres), size)
            X = centres[labels] + 0.05 * rng.standard_normal((size, dims))
            return X, centres[labels, 0] + 0.01 * rng.standard_normal(size)
        X = rng.standard_normal((size, dims)) * scales
        if kind == "layer":
            X += centres[rng.integers(0, len(centres), size)]
        return X, None

    return block


def soak(name: str, make, learn, kind: str, n: int, block_size: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    draw = stream(kind, n, rng)
    model = make()
    learn(model, *draw(min(block_size, 1000)))  # compile and warm up
    samples = []
    done = 0
    while done < n:
        X, y = draw(min(block_size, n - done))
        start = time.perf_counter()
        learn(model, X, y)
        seconds = time.perf_counter() - start
        done += len(X)
        samples.append({"updates": done, "us_per_update": 1e6 * seconds / len(X), "rss_mib": resident_mib()})
    first, last = samples[: max(1, len(samples) // 10)], samples[-max(1, len(samples) // 10):]
    summary = {
        "learner": name, "updates": done,
        "us_first_tenth": float(np.median([s["us_per_update"] for s in first])),
        "us_last_tenth": float(np.median([s["us_per_update"] for s in last])),
        "rss_first_tenth": float(np.median([s["rss_mib"] for s in first])),
        "rss_last_tenth": float(np.median([s["rss_mib"] for s in last])),
        "rss_max": float(max(s["rss_mib"] for s in samples)),
        "samples": samples,
    }
    if hasattr(model, "n_prototypes_"):
        summary["prototypes"] = int(model.n_prototypes_)
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=1_000_000, help="updates per learner (default 10^6)")
    parser.add_argument("--quick", action="store_true", help="50 000 updates per learner (a smoke run)")
    parser.add_argument("--json", metavar="PATH", help="also write the numbers (and every sample) to this JSON file")
    args = parser.parse_args()
    n = 50_000 if args.quick else args.updates
    print(machine())
    print(f"config: updates={n} per learner\n")

    runs = [
        soak("CCIPCA(5), 32-d, partial_fit per block of 2000", lambda: CCIPCA(n_components=5),
             lambda m, X, y: m.partial_fit(X), "ccipca", n, 2000),
        soak("IncrementalPCA(5), 32-d, partial_fit per block of 500 (peer)", lambda: IncrementalPCA(n_components=5),
             lambda m, X, y: m.partial_fit(X), "ccipca", n, 500),
        soak("InPlaceLayer 10x10, 32 inputs, (3, 3) neighbourhood, update", lambda: InPlaceLayer(
            grid=(10, 10, 1), n_inputs=32, k=1, neighbourhood=(3, 3), random_state=0),
             lambda m, X, y: m.update(X), "layer", n, 2000),
        soak("LBIHDRRegressor(merge_threshold=0.5), 16-d, 50 clusters", lambda: LBIHDRRegressor(
            merge_threshold=0.5, random_state=0), lambda m, X, y: m.partial_fit(X, y), "tree", n, 2000),
    ]
    rows = [[r["learner"], f"{r['updates']:,}", f"{r['us_first_tenth']:.2f}", f"{r['us_last_tenth']:.2f}",
             f"{r['rss_first_tenth']:.0f}", f"{r['rss_last_tenth']:.0f}", f"{r['rss_max']:.0f}"] for r in runs]
    print_table(["learner", "updates", "us/update, first tenth", "us/update, last tenth", "RSS MiB, first tenth",
                 "RSS MiB, last tenth", "RSS MiB, max"], rows)
    ratio = runs[1]["us_last_tenth"] / runs[0]["us_last_tenth"]
    print(f"\nIncrementalPCA / CCIPCA time per sample (last tenth): {ratio:.2f}")
    for r in runs:
        growth = r["us_last_tenth"] / r["us_first_tenth"]
        kept = f", {r['prototypes']} prototypes kept" if "prototypes" in r else ""
        print(f"{r['learner']}: time per update last/first tenth {growth:.2f}, "
              f"RSS growth {r['rss_last_tenth'] - r['rss_first_tenth']:+.0f} MiB{kept}")
    if args.json:
        Path(args.json).write_text(json.dumps(runs, indent=1))


if __name__ == "__main__":
    main()
