"""The default pathway's speed per sample on 28×28 images, on one core, beside its peers on the same stream.

Workload: the suite's stream (:func:`cortexdev.experiments.streams.load_stream`,
seed 0): ``--n-train`` images of Fashion-MNIST's training set, a stratified
sample in shuffled order (the Debian package; the bundled MNIST subset with
``--data mnist``), one pass in chunks of 100 through ``partial_fit``, then
``predict`` on ``--n-test`` stratified test images in one batch. The pathway is
``SensorimotorPathway()`` as it comes (2 000 layer-2 neurons, recruitment by
error and fair share, population read-out of 5), the issue's target is
train <= 2 ms and test <= 1 ms per sample. Peers: 1-NN storing every sample
(the suite's, BLAS distances), ``SGDClassifier(loss="hinge")`` and an
``MLPClassifier`` (one hidden layer of 256) through ``partial_fit``: the
suite's learners, built by its ``make_learner``.

Each time is the best of ``--repeats`` runs (the machine is shared).

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_realdata.py [--quick] [--json PATH]
"""

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
import time
import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from threadpoolctl import threadpool_limits

from cortexdev.experiments.streams import load_stream, make_learner

TARGET_TRAIN_MS, TARGET_TEST_MS = 2.0, 1.0


LEARNERS = {"pathway": "pathway", "1-NN": "1-nn", "SGD (hinge)": "sgd", "MLP (256)": "mlp"}
"""Row name: the suite's learner (:func:`cortexdev.experiments.streams.make_learner`), so the peers are the suite's."""


def run_one(name, X, y, Xt, classes, chunk: int = 100):
    model = make_learner(name)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        for first in range(0, len(X), chunk):
            model.partial_fit(X[first:first + chunk], y[first:first + chunk], classes=classes)
    train = time.perf_counter() - start
    start = time.perf_counter()
    predicted = model.predict(Xt)
    test = time.perf_counter() - start
    return train, test, predicted


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", choices=("fashion-mnist", "mnist"), default="fashion-mnist")
    parser.add_argument("--n-train", type=int, default=10_000)
    parser.add_argument("--n-test", type=int, default=2_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="2 000 / 500 images, one repeat")
    parser.add_argument("--json", help="write the numbers here")
    args = parser.parse_args()
    if args.quick:
        args.n_train, args.n_test, args.repeats = 2_000, 500, 1
    stream = load_stream(args.data, args.n_train, args.n_test, seed=0)
    X, y, Xt, yt = stream.X_train, stream.y_train, stream.X_test, stream.y_test
    classes = np.arange(len(stream.class_names))
    rows = {}
    with threadpool_limits(1):
        for name, learner in LEARNERS.items():
            best_train, best_test = np.inf, np.inf
            for _ in range(args.repeats):
                train, test, predicted = run_one(learner, X, y, Xt, classes)
                best_train, best_test = min(best_train, train), min(best_test, test)
            rows[name] = {"train_ms": 1e3 * best_train / len(X), "test_ms": 1e3 * best_test / len(Xt),
                          "accuracy": float(np.mean(predicted == yt))}
    print(f"{args.data}: {len(X)} training images (one pass, chunks of 100), {len(Xt)} test images, one BLAS thread")
    print(f"{'learner':14s} {'train ms':>9s} {'test ms':>8s} {'accuracy':>9s} {'train ratio':>12s} {'test ratio':>11s}")
    pathway = rows["pathway"]
    for name, row in rows.items():
        print(f"{name:14s} {row['train_ms']:9.3f} {row['test_ms']:8.3f} {row['accuracy']:9.4f} "
              f"{row['train_ms'] / pathway['train_ms']:12.2f} {row['test_ms'] / pathway['test_ms']:11.2f}")
    print("ratios are learner / pathway (above 1: slower than the pathway)")
    print(f"pathway vs target: train {pathway['train_ms']:.3f} <= {TARGET_TRAIN_MS} ms: {pathway['train_ms'] <= TARGET_TRAIN_MS}; "
          f"test {pathway['test_ms']:.3f} <= {TARGET_TEST_MS} ms: {pathway['test_ms'] <= TARGET_TEST_MS}")  # fmt: skip
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"data": args.data, "n_train": len(X), "n_test": len(Xt), "rows": rows}, handle, indent=2)


if __name__ == "__main__":
    main()
