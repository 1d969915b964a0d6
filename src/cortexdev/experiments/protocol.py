"""Protocol code shared by the experiments: folds, the fold evaluation, per-sample timing.

- :func:`sequential_folds`: contiguous blocks of time-ordered samples, cut at
  sequence boundaries (the "true disjoint" test of Table 4.3);
- :func:`shuffled_folds`: a shuffled k-fold partition (§4.7.2);
- :func:`evaluate`: train on all folds but one, test on it, for each fold;
- :func:`stored_vectors`: what a model stores, in vectors (Table 4.3's storage column);
- :func:`seconds_per_sample`: a predictor timed one sample at a time (Table 2.1's and
  Table 4.3's test times);
- :func:`prequential`: test-then-train over a stream in chunks (the real-data suite).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable

import numpy as np
from sklearn.metrics import balanced_accuracy_score

__all__ = ["sequential_folds", "shuffled_folds", "evaluate", "stored_vectors", "seconds_per_sample", "prequential"]


def sequential_folds(sequence: np.ndarray, n_folds: int) -> list[np.ndarray]:
    """``n_folds`` contiguous blocks of time-ordered samples, cut at sequence boundaries.

    Each cut is the sequence start nearest to ``i * n / n_folds``, so no
    sequence is split between training and testing.
    """
    sequence = np.asarray(sequence)
    starts = np.flatnonzero(np.r_[True, sequence[1:] != sequence[:-1]])
    if len(starts) < n_folds:
        raise ValueError(f"{len(starts)} sequences cannot fill {n_folds} sequence-disjoint folds")
    targets = np.arange(1, n_folds) * len(sequence) / n_folds
    cuts = starts[np.abs(starts[None, :] - targets[:, None]).argmin(axis=1)]
    cuts = np.unique(np.r_[0, cuts, len(sequence)])
    if len(cuts) != n_folds + 1:
        raise ValueError(f"sequences too long to cut {len(sequence)} samples into {n_folds} folds")
    return [np.arange(a, b) for a, b in zip(cuts[:-1], cuts[1:])]


def shuffled_folds(n: int, n_folds: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Shuffled k-fold partition of range(n) (§4.7.2), each fold sorted."""
    return [np.sort(f) for f in np.array_split(rng.permutation(n), n_folds)]


def stored_vectors(model, n_train: int) -> int:
    """Vectors a fitted model stores: ``storage_elements``, the rows of ``coef_``, its prototypes, or ``n_train``."""
    if hasattr(model, "storage_elements"):
        return int(model.storage_elements)
    if hasattr(model, "coef_"):
        return int(np.atleast_2d(model.coef_).shape[0])
    for name in ("n_prototypes_", "n_samples_stored_"):
        if hasattr(model, name):
            return int(getattr(model, name))
    return int(n_train)


def evaluate(make: Callable, X, y, folds, n_classes: int, fit: Callable | None = None) -> dict:
    """Train a fresh ``make()`` on all folds but one, test on it, for each fold.

    ``fit(model, X, y, classes)`` trains (None: ``model.fit(X, y)``).
    Returns accuracy and balanced accuracy (mean per-class recall) per fold
    with their mean and std, per-class rates, the summed confusion matrix,
    train and test milliseconds per sample and the mean :func:`stored_vectors`.
    """
    classes = np.arange(n_classes)
    accuracy, balanced, per_class, train_ms, test_ms, storage = [], [], [], [], [], []
    confusion = np.zeros((n_classes, n_classes), dtype=np.int64)
    for test in folds:
        train = np.setdiff1d(np.arange(len(y)), test)
        model = make()
        start = time.perf_counter()
        if fit is None:
            model.fit(X[train], y[train])
        else:
            fit(model, X[train], y[train], classes)
        train_ms.append(1e3 * (time.perf_counter() - start) / len(train))
        start = time.perf_counter()
        predicted = model.predict(X[test])
        test_ms.append(1e3 * (time.perf_counter() - start) / len(test))
        accuracy.append(float(np.mean(predicted == y[test])))
        with warnings.catch_warnings():  # a fold without one of the classes: the mean over the classes it has
            warnings.simplefilter("ignore", UserWarning)
            balanced.append(float(balanced_accuracy_score(y[test], predicted)))
        per_class.append([float(np.mean(predicted[y[test] == c] == c)) if np.any(y[test] == c) else np.nan for c in classes])
        np.add.at(confusion, (y[test], predicted), 1)
        storage.append(stored_vectors(model, len(train)))
    per_class = np.array(per_class)
    with warnings.catch_warnings():  # a class absent from every test fold (a tiny set) is NaN, said so
        warnings.simplefilter("ignore", RuntimeWarning)
        per_class_mean, per_class_std = np.nanmean(per_class, axis=0), np.nanstd(per_class, axis=0)
    return {
        "accuracy_mean": float(np.mean(accuracy)),
        "accuracy_std": float(np.std(accuracy)),
        "accuracy_folds": accuracy,
        "balanced_accuracy_mean": float(np.mean(balanced)),
        "balanced_accuracy_std": float(np.std(balanced)),
        "balanced_accuracy_folds": balanced,
        "per_class_mean": per_class_mean.tolist(),
        "per_class_std": per_class_std.tolist(),
        "per_class_folds": per_class.tolist(),
        "confusion": confusion.tolist(),
        "train_ms": float(np.mean(train_ms)),
        "train_ms_std": float(np.std(train_ms)),
        "test_ms": float(np.mean(test_ms)),
        "test_ms_std": float(np.std(test_ms)),
        "storage": float(np.mean(storage)),
    }


def seconds_per_sample(predict: Callable, *arrays: np.ndarray, n: int | None = None, warm_up: bool = False) -> float:
    """Seconds per call of ``predict(a[i:i + 1], ...)``, one sample at a time over the first ``n`` (default: all).

    With ``warm_up``, one untimed call on the first sample goes before (compilation, caches).
    """
    n = len(arrays[0]) if n is None else min(n, len(arrays[0]))
    if warm_up:
        predict(*(a[:1] for a in arrays))
    start = time.perf_counter()
    for i in range(n):
        predict(*(a[i : i + 1] for a in arrays))
    return (time.perf_counter() - start) / n


def prequential(learner, X, y, classes, chunk: int, step=None) -> dict:
    """Test-then-train over ``(X, y)`` in chunks; ``step(done_chunks)`` after each chunk.

    Returns ``samples_seen`` (the stream position after each scored chunk),
    ``chunk_accuracy`` and ``running_accuracy`` (correct over tested, from the
    second chunk on), ``final`` (the last running accuracy, None for a
    one-chunk stream) and ``learn_seconds``, the time in ``partial_fit``.
    """
    starts = range(0, len(y), chunk)
    correct, tested, seen, learn_seconds = [], [], [], 0.0
    for i, start in enumerate(starts):
        part = slice(start, min(len(y), start + chunk))
        if i:
            correct.append(int(np.sum(learner.predict(X[part]) == y[part])))
            tested.append(part.stop - part.start)
            seen.append(part.stop)
        began = time.perf_counter()
        learner.partial_fit(X[part], y[part], classes)
        learn_seconds += time.perf_counter() - began
        if step:
            step(i + 1)
    correct, tested = np.array(correct), np.array(tested)
    running = np.cumsum(correct) / np.maximum(np.cumsum(tested), 1)
    return {"samples_seen": seen, "chunk_accuracy": (correct / np.maximum(tested, 1)).tolist(),
            "running_accuracy": running.tolist(), "final": float(running[-1]) if len(running) else None,
            "learn_seconds": learn_seconds}
