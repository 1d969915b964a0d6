"""Sensorimotor pathway speed per sample on one core, sparse coding included, against its peers.

The dissertation's pathway (MATLAB, 2008) trained in 110.4 ms and tested in
43.0 ms per sample (Table 4.3); the target here is <= 2 ms and <= 1 ms.
Workload: the dissertation's sizes, 56×56 windows from the scene simulator,
431 V1 filters on 36 columns (top-91, code length 15 516), a 15×15 layer 2
with top-down (alpha = 0.3) and a 3×3 neighbourhood, two motor neurons.

- train: ``SensorimotorPathway.fit`` on ``n_train`` windows (first 225
  initialise layer 2, the rest are learned one at a time), per sample;
- test: ``predict`` on ``n_test`` windows, per sample (batched);
- also per stage: sparse coding alone (``SparseCoder.transform``), and the
  peers of Table 4.3 on pixels: 1-NN (L1), ``SGDClassifier(loss="hinge")``
  one ``partial_fit`` pass, and IHDR when ``cortexdev.tree`` has it.

Each time is the best of ``--repeats`` runs (the machine is shared). The
filter bank is developed from ``--filter-samples`` patches (the count does
not change the speed, only the filters).

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_pathway.py [--quick] [--json PATH]
"""

import os

# Before numpy is imported: BLAS reads its thread count once, when it loads.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
import platform
import time

from threadpoolctl import threadpool_info, threadpool_limits

from cortexdev.data import natural_images
from cortexdev.pathway import LITERAL, SceneConfig, SensorimotorPathway, SparseCoder, develop_filters, simulate

TARGET_TRAIN_MS, TARGET_TEST_MS = 2.0, 1.0
DISSERTATION_TRAIN_MS, DISSERTATION_TEST_MS = 110.4, 43.0


def best_ms(function, n_samples: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return 1e3 * min(times) / n_samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer windows and repeats")
    parser.add_argument("--filter-samples", type=int, default=200_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", help="write the numbers here")
    args = parser.parse_args()
    repeats = 2 if args.quick else args.repeats

    bank, _ = develop_filters(natural_images("train"), n_keep=431, n_samples=args.filter_samples, random_state=0)
    coder = SparseCoder(bank, k=91)
    data = simulate(SceneConfig(n_environments=4 if args.quick else 10, seed=1))
    X, y = data.X, data.labels
    n_train = min(len(y) - 100, 600 if args.quick else 1000)
    train, test = slice(0, n_train), slice(n_train, len(y))
    n_test = len(y) - n_train

    from sklearn.linear_model import SGDClassifier
    from sklearn.neighbors import KNeighborsClassifier

    rows = {}
    with threadpool_limits(limits=1):
        model = SensorimotorPathway(**{**LITERAL, "coder": coder})
        rows["pathway"] = {
            "train_ms": best_ms(lambda: model.fit(X[train], y[train]), n_train, repeats),
            "test_ms": best_ms(lambda: model.predict(X[test]), n_test, repeats),
        }
        rows["sparse coding alone"] = {"train_ms": None, "test_ms": best_ms(lambda: coder.transform(X[test]), n_test, repeats)}
        knn = KNeighborsClassifier(n_neighbors=1, metric="manhattan", algorithm="brute")
        rows["knn (k=1, L1)"] = {
            "train_ms": best_ms(lambda: knn.fit(X[train], y[train]), n_train, repeats),
            "test_ms": best_ms(lambda: knn.predict(X[test]), n_test, repeats),
        }
        sgd = SGDClassifier(loss="hinge", shuffle=False, random_state=0)
        rows["sgd_svm (hinge)"] = {
            "train_ms": best_ms(lambda: sgd.partial_fit(X[train], y[train], classes=[0, 1]), n_train, repeats),
            "test_ms": best_ms(lambda: sgd.predict(X[test]), n_test, repeats),
        }
        try:
            from cortexdev.tree import IHDRClassifier

            ihdr = IHDRClassifier(n_active=1)
            rows["ihdr"] = {
                "train_ms": best_ms(lambda: ihdr.fit(X[train], y[train]), n_train, repeats),
                "test_ms": best_ms(lambda: ihdr.predict(X[test]), n_test, repeats),
            }
        except Exception as error:  # noqa: BLE001 - the tree issue may not have landed
            rows["ihdr"] = {"train_ms": None, "test_ms": None, "status": f"pending ({type(error).__name__})"}

    pathway = rows["pathway"]
    blas = ", ".join(f"{p['internal_api']} {p['num_threads']} thread(s)" for p in threadpool_info())
    print(f"machine: {platform.processor() or platform.machine()}, BLAS: {blas}")
    print(f"{n_train} training and {n_test} test windows (56x56), best of {repeats}\n")
    print(f"{'':24s} {'train ms/sample':>16s} {'test ms/sample':>15s} {'train ratio':>12s} {'test ratio':>11s}")
    for name, row in rows.items():
        def cell(value):
            return f"{value:16.3f}" if value is not None else f"{'—':>16s}"

        ratio_train = f"{row['train_ms'] / pathway['train_ms']:12.2f}" if row["train_ms"] else f"{'—':>12s}"
        ratio_test = f"{row['test_ms'] / pathway['test_ms']:11.2f}" if row["test_ms"] else f"{'—':>11s}"
        print(f"{name:24s} {cell(row['train_ms'])} {cell(row['test_ms'])[1:]} {ratio_train} {ratio_test} {row.get('status', '')}")
    print("\nratios are peer / pathway (above 1: the peer is slower)")
    print(f"pathway vs target: train {pathway['train_ms']:.3f} <= {TARGET_TRAIN_MS} ms: {pathway['train_ms'] <= TARGET_TRAIN_MS}; "
          f"test {pathway['test_ms']:.3f} <= {TARGET_TEST_MS} ms: {pathway['test_ms'] <= TARGET_TEST_MS}")  # fmt: skip
    print(f"vs the dissertation (110.4 / 43.0 ms): {DISSERTATION_TRAIN_MS / pathway['train_ms']:.0f}x / "
          f"{DISSERTATION_TEST_MS / pathway['test_ms']:.0f}x faster")  # fmt: skip
    if args.json:
        with open(args.json, "w") as file:
            json.dump({"n_train": n_train, "n_test": n_test, "repeats": repeats, "rows": rows}, file, indent=2)


if __name__ == "__main__":
    main()
