"""The default pathway's speed per sample on 28×28 images, on one core, beside its peers on the same stream.

Workload: the first ``--n-train`` images of a seeded shuffle of
Fashion-MNIST's training set (the Debian package; the bundled MNIST subset
with ``--data mnist``), one pass in chunks of 100 through ``partial_fit``,
then ``predict`` on ``--n-test`` test images in one batch. The pathway is
``SensorimotorPathway()`` as it comes (2 000 layer-2 neurons, recruitment by
error and fair share, population read-out of 5), the issue's target is
train <= 2 ms and test <= 1 ms per sample. Peers: 1-NN storing every sample
(scikit-learn, brute force), ``SGDClassifier(loss="hinge")`` and an
``MLPClassifier`` (one hidden layer of 256) through ``partial_fit``.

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
from sklearn.linear_model import SGDClassifier
from sklearn.neighbors import KNeighborsClassifier
from sklearn.neural_network import MLPClassifier
from threadpoolctl import threadpool_limits

from cortexdev.data import fashion_mnist, mnist_subset
from cortexdev.pathway import SensorimotorPathway

TARGET_TRAIN_MS, TARGET_TEST_MS = 2.0, 1.0


class NearestNeighbour:
    """1-NN storing every sample, refitted once at the end of the pass (its learning is only storing)."""

    def __init__(self):
        self.parts, self.labels = [], []

    def partial_fit(self, X, y, classes=None):
        self.parts.append(X)
        self.labels.append(y)
        self.model = None
        return self

    def predict(self, X):
        if self.model is None:
            self.model = KNeighborsClassifier(1, algorithm="brute").fit(np.vstack(self.parts), np.concatenate(self.labels))
        return self.model.predict(X)


def learners():
    return {
        "pathway": lambda: SensorimotorPathway(),
        "1-NN": NearestNeighbour,
        "SGD (hinge)": lambda: SGDClassifier(loss="hinge", random_state=0),
        "MLP (256)": lambda: MLPClassifier((256,), random_state=0),
    }


def data(name: str, n_train: int, n_test: int):
    if name == "mnist":
        X, y = mnist_subset()
        X = X.reshape(len(X), -1) / 255.0
        order = np.random.default_rng(0).permutation(len(X))
        X, y = X[order], y[order]
        return X[:n_train], y[:n_train], X[-n_test:], y[-n_test:]
    X, y = fashion_mnist(split="train")
    Xt, yt = fashion_mnist(split="test")
    order = np.random.default_rng(0).permutation(len(X))[:n_train]
    return X[order].reshape(n_train, -1) / 255.0, y[order], Xt[:n_test].reshape(n_test, -1) / 255.0, yt[:n_test]


def run_one(make, X, y, Xt, classes, chunk: int = 100):
    model = make()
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
    X, y, Xt, yt = data(args.data, args.n_train, args.n_test)
    classes = np.unique(y)
    rows = {}
    with threadpool_limits(1):
        for name, make in learners().items():
            best_train, best_test = np.inf, np.inf
            for _ in range(args.repeats):
                train, test, predicted = run_one(make, X, y, Xt, classes)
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
