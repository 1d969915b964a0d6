"""§2.7.1 / Fig. 2.8 and Table 2.1: IHDR and LBIHDR learning and retrieval times, and accuracy beside peers.

Three studies, on data that can be had here:

1. Update times (Fig. 2.8 analogue): one LBIHDR tree fed 80x20x3 = 4 800-d
   colour windows, one ``partial_fit`` per window, every update timed, the
   balance steps and redistributions marked. The dissertation's windows came
   from the vehicle's cameras; natural-photograph crops (the first
   ``n_classes`` photographs of :func:`cortexdev.data.natural_image_names`,
   labelled by photograph) stand in for them.
2. Retrieval time against the number of prototypes at 4 800-d, beside
   scikit-learn's brute-force ``KNeighborsClassifier`` on the same
   prototypes: single-sample queries, their ratio and the 1-NN accuracy of
   both on held-out windows.
3. Accuracy beside K-NN, river's Hoeffding trees and ``SGDClassifier`` /
   ``SGDRegressor`` on scikit-learn's digits, the two-class high-dimensional
   case of §2.4.2 (each class a mixture of blobs placed in mirror pairs, so
   both class means are 0 and IHDR's one-dimensional MDF subspace carries no
   class information) and a two-output regression stream of a known function.

Times are wall-clock on one BLAS thread (the command line pins it). The
update-time trace is the per-update minimum over ``timing_repeats`` identical
runs, which removes interference from other processes (the runs are
bit-identical, so every update does the same work each time).

Figures, report.md and the command-line summary are
:mod:`cortexdev.experiments.trees_report`'s.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
from sklearn.datasets import load_digits
from sklearn.linear_model import SGDClassifier, SGDRegressor
from sklearn.multioutput import MultiOutputRegressor
from sklearn.neighbors import KNeighborsClassifier, KNeighborsRegressor

from cortexdev.data import natural_image_names, natural_images
from cortexdev.experiments.protocol import seconds_per_sample
from cortexdev.experiments.summary import Progress
from cortexdev.tree import IHDRClassifier, IHDRRegressor, LBIHDRClassifier, LBIHDRRegressor

__all__ = [
    "Config", "Result", "run", "update_times", "retrieval", "accuracy_table", "window_images", "two_class_blobs",
    "regression_stream", "DISSERTATION",
]

DISSERTATION = {
    "update_rate_hz": "3-4 (Fig. 2.8, §2.7.1: 715 updates of one LBIHDR tree, 80x20x3 windows)",
    "query_ms": {"IHDR": 22.4, "LBIHDR": 12.8},
    "table": "Table 2.1 (test time per sample)",
    "heading_rms_deg": {"IHDR": [0.252, 1.165], "LBIHDR": [0.0, 0.683]},
}


@dataclass
class Config:
    """Sizes of the three studies; defaults take a few minutes on one core."""

    window_height: int = 20
    """Rows of a window (the dissertation's windows: 80 x 20 pixels, 3 colours)."""
    window_width: int = 80
    """Columns of a window."""
    n_classes: int = 5
    """Photographs the windows are cut from, one class each (the navigation trees had 5 internal actions)."""
    n_timing: int = 3000
    """Updates timed in the Fig. 2.8 analogue."""
    timing_repeats: int = 2
    """Identical timed runs; the per-update minimum is reported."""
    sizes: tuple[int, ...] = (1000, 3000, 10000, 30000, 100000)
    """Prototype counts at which retrieval is timed."""
    n_queries: int = 200
    """Single-sample queries timed per size (brute force: at most 50 at the larger sizes)."""
    n_test: int = 500
    """Held-out windows for the 1-NN accuracy of the retrieval study."""
    two_class_dim: int = 1000
    """Input dimension of the two-class case."""
    two_class_train: int = 3000
    """Training samples of the two-class case (and of the regression stream)."""
    n_eval: int = 1000
    """Test samples of the two-class case and the regression stream."""
    seed: int = 0
    """Seeds data and models."""


@dataclass
class Result:
    """What :func:`run` returns."""

    config: Config
    metrics: dict = field(default_factory=dict)
    """The content of metrics.json."""
    traces: dict = field(default_factory=dict)
    """Per-update ``seconds`` and the ``balance`` and ``redistribute`` marks of the timed tree (update_times.png)."""


def window_images(n: int, rng: np.random.Generator, height: int = 20, width: int = 80, n_classes: int = 5):
    """``n`` colour windows (n, height * width * 3) at random places in the first ``n_classes`` photographs, and their labels."""
    photos = natural_images("all", grey=False)[:n_classes]
    labels = rng.integers(n_classes, size=n)
    windows = np.empty((n, height * width * 3))
    for i, label in enumerate(labels):
        photo = photos[label]
        row, col = rng.integers(photo.shape[0] - height + 1), rng.integers(photo.shape[1] - width + 1)
        windows[i] = photo[row : row + height, col : col + width].ravel()
    return windows, labels


def two_class_blobs(n: int, d: int, rng: np.random.Generator, centres: np.ndarray | None = None,
                    n_blobs: int = 4, separation: float = 7.0):
    """Two classes, each ``2 n_blobs`` unit-variance Gaussian blobs in mirror pairs (both class means are 0).

    Returns (X, y, centres); pass ``centres`` back to draw test data of the same classes.
    """
    if centres is None:
        directions = rng.standard_normal((2 * n_blobs, d))
        directions *= separation / np.linalg.norm(directions, axis=1, keepdims=True)
        centres = np.concatenate([directions[:n_blobs], -directions[:n_blobs], directions[n_blobs:], -directions[n_blobs:]])
    blob = rng.integers(len(centres), size=n)
    return centres[blob] + rng.standard_normal((n, d)), (blob >= len(centres) // 2).astype(np.int64), centres


def regression_stream(n: int, rng: np.random.Generator, d: int = 10):
    """x ~ U(-2, 2)^d; y = (sin(2 x0) + x1^2 / 2, cos(x2) x3) + N(0, 0.05^2): two outputs, d - 4 irrelevant inputs."""
    X = rng.uniform(-2, 2, size=(n, d))
    Y = np.column_stack([np.sin(2 * X[:, 0]) + 0.5 * X[:, 1] ** 2, np.cos(X[:, 2]) * X[:, 3]])
    return X, Y + 0.05 * rng.standard_normal(Y.shape)


def update_times(config: Config, progress: Callable[[int], None] | None = None) -> tuple[dict, dict]:
    """Fig. 2.8 analogue: (metrics, traces) of one LBIHDR tree's per-update times."""
    rng = np.random.default_rng(config.seed)
    X, y = window_images(config.n_timing, rng, config.window_height, config.window_width, config.n_classes)
    classes = np.arange(config.n_classes)
    LBIHDRClassifier(n_active=1, random_state=config.seed).fit(X[:300], y[:300])  # compile and warm caches, untimed
    runs = []
    for _ in range(config.timing_repeats):
        model = LBIHDRClassifier(n_active=1, random_state=config.seed)
        seconds = np.empty(len(X))
        balance = np.zeros(len(X), dtype=bool)
        redistribute = np.zeros(len(X), dtype=bool)
        for i in range(len(X)):
            before = dict(model.tree_.n_events_) if i else {"balance_steps": 0, "redistributions": 0}
            start = time.perf_counter()
            model.partial_fit(X[i : i + 1], y[i : i + 1], classes=classes)
            seconds[i] = time.perf_counter() - start
            balance[i] = model.tree_.n_events_["balance_steps"] > before["balance_steps"]
            redistribute[i] = model.tree_.n_events_["redistributions"] > before["redistributions"]
            if progress:
                progress(len(runs) * len(X) + i + 1)
        runs.append(seconds)
    seconds = np.min(runs, axis=0)
    plain = ~(balance | redistribute)
    median = float(np.median(seconds))
    metrics = {
        "n_updates": len(X),
        "input_dim": int(X.shape[1]),
        "median_ms": 1e3 * median,
        "max_ms": 1e3 * float(seconds.max()),
        "max_over_median": float(seconds.max() / median),
        "max_over_median_single_run": [float(run.max() / np.median(run)) for run in runs],
        "update_rate_hz": 1.0 / median,
        "mean_rate_hz": 1.0 / float(seconds.mean()),
        "plain_max_ms": 1e3 * float(seconds[plain].max()),
        "balance_steps": int(balance.sum()),
        "balance_median_ms": 1e3 * float(np.median(seconds[balance])) if balance.any() else None,
        "balance_max_ms": 1e3 * float(seconds[balance].max()) if balance.any() else None,
        "redistributions": int(redistribute.sum()),
        "redistribution_median_ms": 1e3 * float(np.median(seconds[redistribute])) if redistribute.any() else None,
        "redistribution_max_ms": 1e3 * float(seconds[redistribute].max()) if redistribute.any() else None,
        "n_prototypes": int(model.n_prototypes_),
        "depth": int(model.depth_),
    }
    return metrics, {"seconds": seconds, "balance": balance, "redistribute": redistribute}


def retrieval(config: Config, progress: Callable[[int], None] | None = None) -> list[dict]:
    """Single-query time and 1-NN accuracy of LBIHDR and brute-force K-NN at each size of ``config.sizes``."""
    rng = np.random.default_rng(config.seed + 1)
    n_max = max(config.sizes)
    X, y = window_images(n_max, rng, config.window_height, config.window_width, config.n_classes)
    X_test, y_test = window_images(config.n_test, rng, config.window_height, config.window_width, config.n_classes)
    queries = X_test[: config.n_queries]
    model = LBIHDRClassifier(n_active=1, random_state=config.seed)
    rows, learned = [], 0
    for size in sorted(config.sizes):
        for start in range(learned, size, 1000):
            model.partial_fit(X[start : min(size, start + 1000)], y[start : min(size, start + 1000)],
                              classes=np.arange(config.n_classes))
            if progress:
                progress(min(size, start + 1000))
        learned = size
        knn = KNeighborsClassifier(n_neighbors=1, algorithm="brute").fit(X[:size], y[:size])
        brute_queries = queries if size <= 10_000 else queries[:50]
        tree_seconds = seconds_per_sample(model.predict, queries, warm_up=True)
        brute_seconds = seconds_per_sample(knn.predict, brute_queries, warm_up=True)
        tree_prediction, brute_prediction = model.predict(X_test), knn.predict(X_test)
        rows.append({
            "n_prototypes": int(model.n_prototypes_),
            "depth": int(model.depth_),
            "lbihdr_query_ms": 1e3 * tree_seconds,
            "knn_brute_query_ms": 1e3 * brute_seconds,
            "speedup": brute_seconds / tree_seconds,
            "lbihdr_accuracy": float(np.mean(tree_prediction == y_test)),
            "knn_accuracy": float(np.mean(brute_prediction == y_test)),
            "agreement": float(np.mean(tree_prediction == brute_prediction)),
        })
    return rows


def _river_learner(kind: str):
    try:
        from river import tree
    except ImportError:
        return None
    return tree.HoeffdingTreeClassifier() if kind == "classification" else tree.ISOUPTreeRegressor()


def _river_score(kind: str, X, y, X_test, y_test):
    """Accuracy or RMSE of river's Hoeffding tree learning one sample at a time; None without river."""
    learner = _river_learner(kind)
    if learner is None:
        return None, None
    start = time.perf_counter()
    names = [f"x{j}" for j in range(X.shape[1])]
    for x, target in zip(X, y):
        sample = dict(zip(names, x))
        if kind == "classification":
            learner.learn_one(sample, int(target))
        else:
            learner.learn_one(sample, dict(enumerate(target)))
    seconds = time.perf_counter() - start
    predictions = [learner.predict_one(dict(zip(names, x))) for x in X_test]
    if kind == "classification":
        return float(np.mean(np.array(predictions) == y_test)), seconds
    Y = np.array([[p.get(j, 0.0) for j in range(y_test.shape[1])] for p in predictions])
    return float(np.sqrt(np.mean((Y - y_test) ** 2))), seconds


def accuracy_table(config: Config) -> dict:
    """Accuracy (classification) or RMSE (regression) and training time of every method on the three tasks."""
    rng = np.random.default_rng(config.seed + 2)
    digits_X, digits_y = load_digits(return_X_y=True)
    order = rng.permutation(len(digits_X))
    split = int(0.75 * len(order))
    X2, y2, centres = two_class_blobs(config.two_class_train, config.two_class_dim, rng)
    X2_test, y2_test, _ = two_class_blobs(config.n_eval, config.two_class_dim, rng, centres)
    Xr, Yr = regression_stream(config.two_class_train, rng)
    Xr_test, Yr_test = regression_stream(config.n_eval, rng)
    tasks = {
        "digits": ("classification", digits_X[order[:split]], digits_y[order[:split]], digits_X[order[split:]], digits_y[order[split:]]),
        "two_class_high_dim": ("classification", X2, y2, X2_test, y2_test),
        "regression_stream": ("regression", Xr, Yr, Xr_test, Yr_test),
    }
    table = {}
    for task, (kind, X, y, X_test, y_test) in tasks.items():
        if kind == "classification":
            methods = {
                "IHDR": IHDRClassifier(n_active=1, random_state=config.seed),
                "LBIHDR": LBIHDRClassifier(n_active=1, random_state=config.seed),
                "IHDR (n_active=2)": IHDRClassifier(n_active=2, random_state=config.seed),
                "LBIHDR (n_active=2)": LBIHDRClassifier(n_active=2, random_state=config.seed),
                "1-NN": KNeighborsClassifier(n_neighbors=1),
                "SGDClassifier": SGDClassifier(random_state=config.seed),
            }
        else:
            methods = {
                "IHDR": IHDRRegressor(n_neighbors=3, n_active=1, random_state=config.seed),
                "LBIHDR": LBIHDRRegressor(n_neighbors=3, n_active=1, random_state=config.seed),
                "3-NN": KNeighborsRegressor(n_neighbors=3),
                "SGDRegressor": MultiOutputRegressor(SGDRegressor(random_state=config.seed)),
            }
        rows = {}
        for name, model in methods.items():
            start = time.perf_counter()
            model.fit(X, y)
            seconds = time.perf_counter() - start
            prediction = model.predict(X_test)
            score = (float(np.mean(prediction == y_test)) if kind == "classification"
                     else float(np.sqrt(np.mean((prediction - y_test) ** 2))))
            rows[name] = {"score": score, "train_seconds": seconds}
        river_score, river_seconds = _river_score(kind, X, y, X_test, y_test)
        if river_score is not None:
            rows["river Hoeffding tree" if kind == "classification" else "river iSOUP tree"] = {
                "score": river_score, "train_seconds": river_seconds}
        table[task] = {"metric": "accuracy" if kind == "classification" else "rmse", "n_train": len(X),
                       "n_test": len(X_test), "n_features": int(X.shape[1]), "methods": rows}
    return table


def run(config: Config = Config(), progress: Progress | None = None) -> Result:
    """The three studies; ``progress(done, total, description)`` is called as they go (see
    :mod:`cortexdev.experiments.summary`)."""

    def stage(name: str, total: int | None):
        if progress is None:
            return None
        progress(0, total, name)
        return lambda done: progress(done, total, name)

    timing, traces = update_times(config, stage("timing updates", config.n_timing * config.timing_repeats))
    retrieval_rows = retrieval(config, stage("growing the retrieval tree", max(config.sizes)))
    stage("accuracy beside peers", None)
    table = accuracy_table(config)
    sizes = np.array([row["n_prototypes"] for row in retrieval_rows], dtype=float)
    query = np.array([row["lbihdr_query_ms"] for row in retrieval_rows])
    growth = None
    if len(sizes) > 1:
        # Query time against log(n): a slope that does not grow with n is logarithmic growth or better.
        growth = {
            "ms_per_decade": float(np.polyfit(np.log10(sizes), query, 1)[0]),
            "time_ratio_last_first": float(query[-1] / query[0]),
            "size_ratio_last_first": float(sizes[-1] / sizes[0]),
        }
    metrics = {
        "config": asdict(config),
        "data": {"windows_from": natural_image_names("all")[: config.n_classes],
                 "stand_in": "natural-photograph crops stand in for the vehicle's camera windows"},
        "update_times": timing,
        "retrieval": retrieval_rows,
        "retrieval_growth": growth,
        "accuracy": table,
        "dissertation": DISSERTATION,
    }
    return Result(config, metrics, traces)
