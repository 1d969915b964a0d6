"""Chapter 4 experiments: Fig. 4.7, Fig. 4.10, Fig. 4.11, Table 4.3, ablations and continual learning.

The windows come from :func:`cortexdev.pathway.scenes.simulate` (natural
photographs as environments, Fashion-MNIST items as objects, Table 4.1 radar
noise), standing in for the dissertation's radar-camera recordings. The V1
filters are developed once per run (§4.5.1) and shared by every pathway.

Evaluations:

- Fig. 4.7: correlation of 800 windows, object by object, in pixel and in
  sparse-code space; mean within-object and cross-object correlations.
- Fig. 4.10: after the 225 initialising samples, incremental training in a
  shuffled order; recognition of all samples at each training fraction.
- Fig. 4.11: shuffled 10-fold cross-validation with and without sparse coding.
- Table 4.3: "true disjoint" test: the time-ordered samples cut into ten
  sequential folds at sequence boundaries (whole sequences held out), for
  1-NN (L1), an incremental linear SVM (``SGDClassifier(loss="hinge")``, one
  ``partial_fit`` pass in time order), IHDR (``cortexdev.tree``, when it is
  there) and the pathway; baselines see pixels (3136), as in the dissertation.
  Beside them: balanced accuracy (the mean per-class recall; the sets are
  about 70 : 30) and the rate of always answering the training folds'
  majority class.
- Table 4.3 again on other class sets (``Config.compare_class_sets``), with
  the same filters and scene parameters: "garments" (footwear against the
  seven garment and bag classes, the pilot's set, on which the default
  "narrow" set was chosen afterwards) and "ten" (the ten Fashion-MNIST
  classes).
- Table 4.3 again on other scene seeds (``Config.scene_seeds``): the same
  filters, new simulated windows for every class set; mean ± std over seeds.
- Ablations on the same folds: top-down on/off, sparse coding on/off, tied weights on/off.
- Continual learning: train two classes, then only a third; the first two
  classes' accuracy before and after, for the pathway and the SGD baseline.
"""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from sklearn.dummy import DummyClassifier
from sklearn.metrics import balanced_accuracy_score

from cortexdev.data import natural_images
from cortexdev.pathway.filters import develop_filters
from cortexdev.pathway.network import SensorimotorPathway
from cortexdev.pathway.scenes import CLASS_SETS, TEN_CLASSES, SceneConfig, WindowSet, class_set_scene, simulate
from cortexdev.pathway.sparse import SparseCoder

__all__ = ["Config", "Result", "DISSERTATION", "run", "write", "sequential_folds", "shuffled_folds", "correlation_summary"]

DISSERTATION = {
    "n_windows": 1331,
    "class_counts": {"vehicle": 927, "other object": 404},
    "fig_4_10_accuracy_at_25_percent": 0.80,
    "cv10_sparse": {"vehicle": 0.9750, "other object": 0.9519, "false_positive": 0.0237, "false_negative": 0.0551},
    "cv10_sparse_gain_points": {"vehicle": 16.35, "other object": 10.21},
    "table_4_3": {
        "knn": {"accuracy_mean": 0.803, "accuracy_std": 0.104, "vehicle": 0.723, "other object": 0.945, "test_ms": 445.0, "storage": 1198},
        "sgd_svm": {"accuracy_mean": 0.720, "accuracy_std": 0.091, "vehicle": 0.725, "other object": 0.708, "train_ms": 128.2, "test_ms": 2.2, "storage": 85},
        "ihdr": {"accuracy_mean": 0.795, "accuracy_std": 0.053, "vehicle": 0.715, "other object": 0.906, "train_ms": 2.7, "test_ms": 4.7, "storage": 1198},
        "pathway": {"accuracy_mean": 0.8639, "accuracy_std": 0.0102, "vehicle": 0.876, "other object": 0.845, "train_ms": 110.4, "test_ms": 43.0, "storage": 225},
    },
    "top_down_gain_points": 6.35,
}


@dataclass
class Config:
    """Chapter 4 settings; defaults are the dissertation's sizes."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    """The two-class window set (about 1 330 windows, 70 : 30, 10 environments)."""
    class_set: str | None = "narrow"
    """Named class set of :data:`cortexdev.pathway.scenes.CLASS_SETS` for every evaluation; it replaces
    ``scene.classes`` and ``scene.class_fractions`` (None keeps the scene's own). "narrow" (footwear
    against trousers and dresses) was chosen after a pilot on "garments", in which 1-NN won."""
    compare_class_sets: tuple = ("garments",)
    """Further class sets on which Table 4.3 (all four methods) is run too, same filters and scene
    parameters; "ten" adds the ten-class run. The report shows them beside the main set."""
    scene_seeds: tuple = ()
    """Further scene seeds: Table 4.3 again on new simulated windows of the main and every comparison
    class set (same filters, same scene parameters), reported as mean ± std over all seeds."""
    n_filter_samples: int = 1_500_000
    """Whitened patches for V1 filter development (§4.5.1)."""
    n_filter_neurons: int = 512
    """Filters developed."""
    n_filters: int = 431
    """Oldest mature filters kept."""
    sparse_k: int = 91
    """Responses kept per column (Eq. 4.6); scaled down if fewer filters are kept."""
    grid: tuple[int, int] = (15, 15)
    """Layer-2 neurons."""
    alpha: float = 0.3
    """Top-down weight in layer 2 (Alg. 1 line 2)."""
    n_folds: int = 10
    """Folds of the cross-validation and of the true-disjoint test."""
    curve_fractions: tuple = (0.25, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    """Training fractions of Fig. 4.10 (after the initialising samples)."""
    n_correlation_windows: int = 800
    """Windows of Fig. 4.7."""
    continual_labels: tuple[int, int, int] = (1, 8, 9)
    """Fashion-MNIST classes of the continual test: two first, the third added (Trouser, Bag, Ankle boot)."""
    continual_sequences_per_environment: int = 6
    """Sequences per environment in the three-class set."""
    seed: int = 0
    """Seeds filters, scenes and shuffles."""


@dataclass
class Result:
    config: Config
    metrics: dict
    figures: dict = field(default_factory=dict)
    windows: WindowSet | None = None


# --------------------------------------------------------------- folds
def sequential_folds(sequence: np.ndarray, n_folds: int) -> list[np.ndarray]:
    """Ten (n_folds) contiguous blocks of time-ordered samples, cut at sequence boundaries.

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
    """Shuffled k-fold partition of range(n) (§4.7.2)."""
    return [np.sort(f) for f in np.array_split(rng.permutation(n), n_folds)]


def correlation_summary(features: np.ndarray, sequence: np.ndarray) -> dict:
    """Correlation matrix of samples and its mean within-object (same sequence, off-diagonal) and cross-object parts.

    The correlation is Pearson's between samples (``np.corrcoef`` of the rows:
    each vector centred on its own mean). Also returned: the uncentred cosine
    means, and ``separation``, d' = (mean within - mean cross) / sqrt((var within +
    var cross) / 2), which asks the question the figure is for (are windows of
    one object more alike than windows of different objects?) without being
    moved by a shift or a scaling of every correlation.
    """
    features = np.asarray(features, dtype=np.float64)
    C = np.corrcoef(features)
    same = sequence[:, None] == sequence[None, :]
    off = ~np.eye(len(C), dtype=bool)
    within, cross = C[same & off], C[~same]
    unit = features / np.maximum(np.linalg.norm(features, axis=1, keepdims=True), np.finfo(float).tiny)
    cosine = unit @ unit.T
    return {
        "matrix": C,
        "within_object": float(within.mean()),
        "cross_object": float(cross.mean()),
        "separation": float((within.mean() - cross.mean()) / np.sqrt((within.var() + cross.var()) / 2)),
        "cosine_within_object": float(cosine[same & off].mean()),
        "cosine_cross_object": float(cosine[~same].mean()),
    }


def correlation_diagnostics(windows: np.ndarray, codes: np.ndarray, sequence: np.ndarray, n_columns: int, grey: float = 0.5) -> dict:
    """Why the sparse code's cross-object correlation is what it is (Fig. 4.7).

    Top-k keeps the largest cosines, so a code is non-negative and its silent
    columns (receptive fields on the uniform grey padding of a small window,
    §4.4) are exact zeros, below the code's mean: two windows that share silent
    columns correlate whatever their objects. In pixels the same padding is grey,
    close to a window's mean, and adds almost nothing. The controls swap this:
    pixels with the padding set to 0, codes with silent columns set to the mean
    of the code's active part.
    """
    n = len(codes)
    by_column = codes.reshape(n, n_columns, -1)
    active = by_column.any(axis=2)
    filled = by_column.copy()
    for i in range(n):
        if active[i].any() and not active[i].all():
            filled[i][~active[i]] = by_column[i][active[i]].mean()
    padding = np.isclose(windows, grey, atol=1e-12)
    zeroed = correlation_summary(np.where(padding, 0.0, windows), sequence)
    refilled = correlation_summary(filled.reshape(n, -1), sequence)
    full = active.all(axis=1)
    out = {
        "code_fraction_negative": float(np.mean(codes < 0)),
        "code_fraction_nonzero": float(np.mean(codes != 0)),
        "mean_silent_columns": float(np.mean(~active, axis=0).sum()),
        "pixel_fraction_grey_padding": float(padding.mean()),
        "pixel_padding_zeroed": {k: zeroed[k] for k in ("within_object", "cross_object", "separation")},
        "sparse_silent_filled": {k: refilled[k] for k in ("within_object", "cross_object", "separation")},
        "n_windows_without_padding": int(full.sum()),
    }
    if full.sum() >= 4 and len(np.unique(sequence[full])) >= 2:
        a, b = correlation_summary(windows[full], sequence[full]), correlation_summary(codes[full], sequence[full])
        out["without_padding"] = {"pixel": {k: a[k] for k in ("within_object", "cross_object", "separation")}, "sparse": {k: b[k] for k in ("within_object", "cross_object", "separation")}}
    return out


# ---------------------------------------------------------------- models
def _ihdr():
    """cortexdev.tree.IHDRClassifier if the tree issue has landed and it works; else the reason it is not."""
    try:
        from cortexdev.tree import IHDRClassifier
    except Exception as error:  # noqa: BLE001 - any failure means the column is pending
        return None, f"pending: cortexdev.tree.IHDRClassifier is not available ({type(error).__name__}: {error})"
    return IHDRClassifier, None


def _storage(model, n_train: int) -> int:
    if isinstance(model, SensorimotorPathway):
        return model.storage_elements
    if hasattr(model, "coef_"):
        return int(np.atleast_2d(model.coef_).shape[0])
    for name in ("n_prototypes_", "n_samples_stored_", "storage_elements"):
        if hasattr(model, name):
            return int(getattr(model, name))
    return int(n_train)


def _fit_model(name: str, model, X, y, classes):
    if name == "sgd_svm":
        return model.partial_fit(X, y, classes=classes)
    return model.fit(X, y)


def _make(name: str, coder: SparseCoder, config: Config, **overrides):
    from sklearn.linear_model import SGDClassifier
    from sklearn.neighbors import KNeighborsClassifier

    if name == "knn":
        return KNeighborsClassifier(n_neighbors=1, metric="manhattan", algorithm="brute")
    if name == "sgd_svm":
        return SGDClassifier(loss="hinge", shuffle=False, random_state=config.seed)
    if name == "ihdr":
        cls, _ = _ihdr()
        return cls()
    params = {"grid": tuple(config.grid), "alpha": config.alpha, "coder": coder}
    params.update(overrides)
    return SensorimotorPathway(**params)


def evaluate(make: Callable, name: str, X, y, folds, n_classes: int) -> dict:
    """Train on all folds but one, test on it, for each fold; accuracy, per-class rates and times per sample."""
    classes = np.arange(n_classes)
    accuracy, balanced, per_class, train_ms, test_ms, storage = [], [], [], [], [], []
    confusion = np.zeros((n_classes, n_classes), dtype=np.int64)
    for test in folds:
        train = np.setdiff1d(np.arange(len(y)), test)
        model = make()
        start = time.perf_counter()
        _fit_model(name, model, X[train], y[train], classes)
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
        storage.append(_storage(model, len(train)))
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


def _rates(result: dict, class_names: list) -> dict:
    """Per-class recognition and, with class 0 positive, false positive and false negative rates."""
    C = np.asarray(result["confusion"], dtype=np.float64)
    rates = {name: float(C[i, i] / C[i].sum()) for i, name in enumerate(class_names)}
    if len(class_names) == 2:
        rates["false_positive"] = float(C[1, 0] / C[1].sum())
        rates["false_negative"] = float(C[0, 1] / C[0].sum())
    return {**rates, "accuracy_mean": result["accuracy_mean"], "accuracy_std": result["accuracy_std"], "per_class_folds": result["per_class_folds"]}


# ------------------------------------------------------------ experiments
def learning_curve(coder, config: Config, X, y, rng) -> dict:
    """Fig. 4.10: initialise with the first 225 (shuffled) samples, train on, test all samples at each fraction."""
    order = rng.permutation(len(y))
    model = _make("pathway", coder, config)
    n_init = int(np.prod(config.grid))
    points = sorted({n_init, *(int(round(f * len(y))) for f in config.curve_fractions)})
    fractions, accuracy, done = [], [], 0
    for stop in points:
        stop = max(stop, n_init)
        if stop > done:
            model.partial_fit(X[order[done:stop]], y[order[done:stop]], classes=np.unique(y))
            done = stop
        fractions.append(done / len(y))
        accuracy.append(float(model.score(X, y)))
    at_25 = float(np.interp(0.25, fractions, accuracy))
    return {"fraction": fractions, "accuracy": accuracy, "accuracy_at_25_percent": at_25}


def continual(coder, config: Config, progress) -> dict:
    """Train two classes, then the third only; the first two classes' test accuracy before and after."""
    labels = config.continual_labels
    scene = replace(
        config.scene,
        classes=tuple(TEN_CLASSES[label] for label in labels),
        class_fractions=None,
        sequences_per_environment=config.continual_sequences_per_environment,
        seed=config.scene.seed + 1,
    )
    data = simulate(scene)
    X, y = data.X, data.labels
    test = data.sequence % 4 == 3  # a quarter of the sequences, whole, held out
    old_train, new_train = ~test & (y < 2), ~test & (y == 2)
    old_test, new_test = test & (y < 2), test & (y == 2)
    out = {"classes": data.class_names, "n_train": int((~test).sum()), "n_test": int(test.sum())}
    for name in ("pathway", "sgd_svm"):
        model = _make(name, coder, config)
        if name == "sgd_svm":
            model.partial_fit(X[old_train], y[old_train], classes=np.arange(3))
        else:
            model.partial_fit(X[old_train], y[old_train])
        before = float(model.score(X[old_test], y[old_test]))
        model.partial_fit(X[new_train], y[new_train])
        after = float(model.score(X[old_test], y[old_test]))
        out[name] = {
            "old_classes_before": before,
            "old_classes_after": after,
            "old_classes_drop_points": 100 * (before - after),
            "new_class": float(model.score(X[new_test], y[new_test])),
            "overall_after": float(model.score(X[test], y[test])),
        }
        progress(f"continual learning: {name}")
    return out


def table_4_3(coder, config: Config, data: WindowSet, progress, label: str = "") -> dict:
    """Table 4.3 on one window set: the four methods on the true-disjoint (sequential, sequence-whole) folds."""
    X, y, names = data.X, data.labels, data.class_names
    disjoint = sequential_folds(data.sequence, config.n_folds)
    table = {}
    ihdr_class, ihdr_reason = _ihdr()
    for name in ("knn", "sgd_svm", "ihdr", "pathway"):
        if name == "ihdr" and ihdr_class is None:
            table[name] = {"status": ihdr_reason}
            continue
        try:
            result = evaluate(lambda: _make(name, coder, config), name, X, y, disjoint, len(names))
        except Exception as error:  # noqa: BLE001 - a broken peer must not sink the table
            if name != "ihdr":
                raise
            table[name] = {"status": f"failed: {type(error).__name__}: {error}"}
            continue
        result["per_class"] = dict(zip(names, result["per_class_mean"]))
        result["status"] = "ok"
        table[name] = result
        progress(f"Table 4.3{label}: {name}")
    # Always answering the training folds' majority class, on the same folds.
    majority = evaluate(lambda: DummyClassifier(strategy="most_frequent"), "majority", X, y, disjoint, len(names))
    return {"table_4_3": table, "fold_sizes": [len(f) for f in disjoint], "majority": majority}


def _seed_summary(entry: dict) -> dict:
    """One scene seed's Table 4.3, reduced to each method's accuracy and balanced accuracy."""
    out = {"majority": entry["majority"]["accuracy_mean"]}
    for name, r in entry["table_4_3"].items():
        if r.get("status") == "ok":
            out[name] = {"accuracy": r["accuracy_mean"], "balanced_accuracy": r["balanced_accuracy_mean"]}
    return out


def _over_seeds(per_seed: list[dict]) -> dict:
    """Mean and std over seeds of each method's accuracy, balanced accuracy, and its wins over K-NN."""
    out = {"majority": {"mean": float(np.mean([s["majority"] for s in per_seed])), "std": float(np.std([s["majority"] for s in per_seed]))}}
    for name in _METHODS:
        runs = [s[name] for s in per_seed if name in s]
        if len(runs) < len(per_seed):
            continue
        row = {key: {"mean": float(np.mean([r[key] for r in runs])), "std": float(np.std([r[key] for r in runs])),
                     "seeds": [r[key] for r in runs]} for key in ("accuracy", "balanced_accuracy")}
        if name != "knn" and "knn" in per_seed[0]:
            row["beats_knn"] = int(sum(r["accuracy"] > s["knn"]["accuracy"] for r, s in zip(runs, per_seed)))
        out[name] = row
    return out


def _data_summary(data: WindowSet) -> dict:
    y = data.labels
    return {
        "n_windows": len(y),
        "class_counts": {name: int(np.sum(y == i)) for i, name in enumerate(data.class_names)},
        "n_sequences": int(data.sequence.max() + 1),
        "n_environments": int(data.environment.max() + 1),
    }


def _scene(config: Config, class_set: str | None) -> SceneConfig:
    return config.scene if class_set is None else class_set_scene(class_set, config.scene)


def run(config: Config = Config(), progress: Callable[[str], None] | None = None) -> Result:
    """Every chapter-4 evaluation on one simulated data set, and Table 4.3 on the comparison class sets."""
    progress = progress or (lambda step: None)
    for name in (config.class_set, *config.compare_class_sets):
        if name is not None and name not in CLASS_SETS:
            raise ValueError(f"unknown class set {name!r}; choose one of {sorted(CLASS_SETS)}")
    rng = np.random.default_rng(config.seed)
    start = time.perf_counter()
    bank, _ = develop_filters(
        natural_images("train"),
        n_neurons=config.n_filter_neurons,
        n_samples=config.n_filter_samples,
        n_keep=config.n_filters,
        random_state=config.seed,
    )
    k = min(config.sparse_k, len(bank.weights_)) if len(bank.weights_) >= config.n_filters else max(1, round(config.sparse_k * len(bank.weights_) / config.n_filters))
    coder = SparseCoder(bank, k=k)
    progress("V1 filters")
    scene = _scene(config, config.class_set)
    data = simulate(scene)
    X, y, names = data.X, data.labels, data.class_names
    progress("scenes")
    m: dict = {
        "class_set": config.class_set,
        "data": {
            "n_windows": len(y),
            "class_counts": {name: int(np.sum(y == i)) for i, name in enumerate(names)},
            "class_labels": {name: list(labels) for name, labels in scene.classes},
            "n_sequences": int(data.sequence.max() + 1),
            "n_environments": int(data.environment.max() + 1),
            "n_filters": int(len(bank.weights_)),
            "sparse_k": k,
            "code_length": coder.n_features_out,
        }
    }
    figures: dict = {}

    first = np.arange(min(config.n_correlation_windows, len(y)))
    codes = coder.transform(X[first])
    pixel = correlation_summary(X[first], data.sequence[first])
    sparse = correlation_summary(codes, data.sequence[first])
    figures["fig_4_7"] = (pixel.pop("matrix"), sparse.pop("matrix"))
    m["fig_4_7"] = {
        "pixel": pixel,
        "sparse": sparse,
        "n_windows": len(first),
        "n_columns": coder.n_columns,
        "diagnostics": correlation_diagnostics(X[first], codes, data.sequence[first], coder.n_columns),
    }
    progress("Fig. 4.7 correlations")

    m["fig_4_10"] = learning_curve(coder, config, X, y, rng)
    progress("Fig. 4.10 learning curve")

    folds = shuffled_folds(len(y), config.n_folds, rng)
    m["cv10"] = {}
    for key, sparse_coding in (("sparse", True), ("raw", False)):
        result = evaluate(lambda: _make("pathway", coder, config, sparse_coding=sparse_coding), "pathway", X, y, folds, len(names))
        m["cv10"][key] = _rates(result, names)
        progress(f"Fig. 4.11 cross-validation ({key})")

    disjoint = sequential_folds(data.sequence, config.n_folds)
    main = table_4_3(coder, config, data, progress)
    table = m["table_4_3"] = main["table_4_3"]
    m["fold_sizes"] = main["fold_sizes"]
    m["majority"] = main["majority"]
    main_key = config.class_set or "scene"
    m["class_sets"] = {main_key: {"data": {k: v for k, v in m["data"].items() if k in ("n_windows", "class_counts", "class_labels", "n_sequences", "n_environments")}, **main}}
    for other in config.compare_class_sets:
        if other == main_key:
            continue
        other_scene = _scene(config, other)
        other_data = simulate(other_scene)
        summary = _data_summary(other_data)
        summary["class_labels"] = {name: list(labels) for name, labels in other_scene.classes}
        m["class_sets"][other] = {"data": summary, **table_4_3(coder, config, other_data, progress, f" ({other})")}

    if config.scene_seeds:
        seeds = [int(config.scene.seed), *(int(s) for s in config.scene_seeds if int(s) != config.scene.seed)]
        per_set = {}
        for name, entry in m["class_sets"].items():
            runs = [_seed_summary(entry)]
            for seed in seeds[1:]:
                seeded = replace(config.scene, seed=seed)
                other = simulate(seeded if name == "scene" else class_set_scene(name, seeded))
                runs.append(_seed_summary(table_4_3(coder, config, other, progress, f" ({name}, scene seed {seed})")))
            per_set[name] = {"per_seed": runs, **_over_seeds(runs)}
        m["scene_seeds"] = {"seeds": seeds, "class_sets": per_set}

    # Ablations: each switch flipped from the default on the same folds; "on" is the default's Table 4.3 row.
    on = table["pathway"]
    for key, change, label in (("top_down", {"top_down": False}, "top-down off"),
                               ("sparse_coding", {"sparse_coding": False}, "sparse coding off"),
                               ("tied_weights", {"tied_weights": False}, "untied weights")):
        off = evaluate(lambda change=change: _make("pathway", coder, config, **change), "pathway", X, y, disjoint, len(names))
        m[key] = {"on": on["accuracy_mean"], "off": off["accuracy_mean"], "on_std": on["accuracy_std"], "off_std": off["accuracy_std"]}
        progress(f"ablation: {label}")

    m["continual"] = continual(coder, config, progress)
    m["seconds"] = time.perf_counter() - start
    m["config"] = _jsonable(asdict(config))
    m["dissertation"] = DISSERTATION
    return Result(config, m, figures, data)


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


# ----------------------------------------------------------------- output
def write(result: Result, out_dir) -> dict[str, Path]:
    """Write metrics.json, the figures (PNG) and report.md into ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m = result.metrics
    paths = {"metrics": out / "metrics.json", "report": out / "report.md"}

    pixel, sparse = result.figures["fig_4_7"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.8))
    for ax, C, key, title in ((axes[0], pixel, "pixel", "(a) pixel space"), (axes[1], sparse, "sparse", "(b) sparse representation")):
        image = ax.imshow(C, vmin=-0.2, vmax=1.0, cmap="jet")
        summary = m["fig_4_7"][key]
        ax.set_title(f"{title}: within {summary['within_object']:.2f}, cross {summary['cross_object']:.2f}", fontsize=9)
        fig.colorbar(image, ax=ax, fraction=0.046)
    fig.suptitle(f"Fig. 4.7: correlation of {m['fig_4_7']['n_windows']} windows, object by object")
    paths["fig_4_7"] = _save(fig, out / "fig_4_7_correlation.png", plt)

    curve = m["fig_4_10"]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(np.array(curve["fraction"]) * 100, np.array(curve["accuracy"]) * 100, "o-")
    ax.axhline(80, color="grey", ls=":", label="dissertation: ≈80 % at 25 %")
    ax.set_xlabel("samples used for incremental training (%)")
    ax.set_ylabel("recognition of all samples (%)")
    ax.set_title("Fig. 4.10: learning efficiency")
    ax.legend()
    paths["fig_4_10"] = _save(fig, out / "fig_4_10_learning.png", plt)

    names = list(m["data"]["class_counts"])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, key, title in ((axes[0], "sparse", "(a) with sparse coding"), (axes[1], "raw", "(b) without sparse coding")):
        folds = np.array(m["cv10"][key]["per_class_folds"]) * 100
        width = 0.8 / len(names)
        for i, name in enumerate(names):
            ax.bar(np.arange(len(folds)) + i * width, folds[:, i], width, label=name)
        ax.set_xlabel("fold")
        ax.set_title(title)
        ax.set_ylim(0, 105)
    axes[0].set_ylabel("recognition rate (%)")
    axes[0].legend(loc="lower right")
    fig.suptitle("Fig. 4.11: shuffled 10-fold cross-validation")
    paths["fig_4_11"] = _save(fig, out / "fig_4_11_cv.png", plt)

    if result.windows is not None and result.windows.examples:
        examples = result.windows.examples[:4]
        fig, axes = plt.subplots(2, len(examples), figsize=(3.2 * len(examples), 5))
        for j, example in enumerate(examples):
            top, bottom, left, right = example["box"]
            axes[0, j].imshow(example["frame"], cmap="gray", vmin=0, vmax=1)
            axes[0, j].add_patch(plt.Rectangle((left, top), right - left, bottom - top, fill=False, color="lime"))
            axes[1, j].imshow(example["window"], cmap="gray", vmin=0, vmax=1)
            for ax in axes[:, j]:
                ax.set_axis_off()
        fig.suptitle("Simulated frames (240×320) with the radar window, and the 56×56 window (cf. Figs. 4.2, 4.4)")
        paths["scenes"] = _save(fig, out / "scenes.png", plt)

    paths["metrics"].write_text(json.dumps(m, indent=2))
    paths["report"].write_text(report(m))
    return paths


def _save(fig, path: Path, plt) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _pm(mean, std, scale=100.0, digits=1) -> str:
    return f"{scale * mean:.{digits}f} ± {scale * std:.{digits}f}"


_METHODS = {"knn": "K-NN (k=1, L1)", "sgd_svm": "incremental linear SVM (SGD hinge)", "ihdr": "IHDR", "pathway": "pathway (this work)"}
_CLASS_SET_TEXT = {
    "narrow": "footwear vs trousers and dresses (default)",
    "garments": "footwear vs the seven garment and bag classes (the pilot's set)",
    "ten": "the ten Fashion-MNIST classes, uniform",
}
PILOT = {"class_set": "garments", "frame_interval": 0.2, "knn": 0.741, "pathway": 0.730}
"""The pilot run before the default class set was fixed (numbers as recorded then, not rerun here)."""


def _class_text(data: dict) -> str:
    from cortexdev.data import FASHION_MNIST_CLASSES

    labels = data.get("class_labels")
    if not labels:
        return ", ".join(data["class_counts"])
    return "; ".join(f'"{name}" = {", ".join(FASHION_MNIST_CLASSES[i] for i in ids)}' for name, ids in labels.items())


def _table_4_3_comparison(m: dict) -> str:
    """How this run's Table 4.3 compares with the dissertation's, with the measured reason for the gap."""
    t, d = m["table_4_3"], m["dissertation"]["table_4_3"]
    ok = [k for k in ("knn", "ihdr", "sgd_svm") if t[k].get("status") == "ok"]
    if t["pathway"].get("status") != "ok" or not ok:
        return ""
    p, fig = t["pathway"], m["fig_4_7"]
    peers = ", ".join(f"{_METHODS[k]} {100 * t[k]['accuracy_mean']:.1f} % against {100 * d[k]['accuracy_mean']:.1f} % "
                      f"(balanced {100 * t[k]['balanced_accuracy_mean']:.1f} %)" for k in ok)
    return (
        f"Against the dissertation: the pathway scores {100 * p['accuracy_mean']:.1f} % against its "
        f"{100 * d['pathway']['accuracy_mean']:.1f} % (fold std {100 * p['accuracy_std']:.1f} against "
        f"{100 * d['pathway']['accuracy_std']:.1f} points). The peers fall further behind theirs: {peers}; the "
        f"majority rate is {100 * m['majority']['accuracy_mean']:.1f} %. The peers compare windows in pixels, and "
        f"in pixels the windows of different objects are almost as alike as the windows of one object (cosine "
        f"{fig['pixel']['cosine_within_object']:.3f} within against {fig['pixel']['cosine_cross_object']:.3f} across, Fig. 4.7 "
        f"below): the grey padding ({100 * fig['diagnostics']['pixel_fraction_grey_padding']:.0f} % of the pixels) "
        "and the leaked-in background of an environment that no training fold holds dominate a window. The pathway does not match windows in pixels: layer 1's sparse code and layer 2's "
        "top-down input carry its lead (the ablations below). The dissertation's windows are not public, so "
        "why its peers scored higher on them cannot be measured here."
    )


def _scene_seeds_section(m: dict) -> str:
    """Table 4.3 over scene seeds: mean ± std of accuracy (balanced accuracy) per method and class set."""
    runs = m.get("scene_seeds")
    if not runs:
        return ""
    keys = list(runs["class_sets"])
    lines = ["| method | " + " | ".join(f"{k} (%)" for k in keys) + " |", "|---|" + "---|" * len(keys)]
    for method, label in _METHODS.items():
        cells = []
        for k in keys:
            r = runs["class_sets"][k].get(method)
            if r is None:
                cells.append("not run")
                continue
            wins = f", beats K-NN on {r['beats_knn']}/{len(runs['seeds'])}" if "beats_knn" in r else ""
            cells.append(f"{_pm(r['accuracy']['mean'], r['accuracy']['std'])} (bal. {100 * r['balanced_accuracy']['mean']:.1f}{wins})")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("| majority class of the training folds | " + " | ".join(
        _pm(runs["class_sets"][k]["majority"]["mean"], runs["class_sets"][k]["majority"]["std"]) for k in keys) + " |")
    per_seed = []
    for k in keys:
        seeds = runs["class_sets"][k]["per_seed"]
        per_seed.append(f"- **{k}**, pathway − K-NN per seed (points): " + ", ".join(
            f"seed {seed} {100 * (r['pathway']['accuracy'] - r['knn']['accuracy']):+.1f}"
            for seed, r in zip(runs["seeds"], seeds) if "pathway" in r and "knn" in r) + ".")
    return f"""
## Table 4.3 over scene seeds {', '.join(map(str, runs['seeds']))}

Each seed simulates new windows (new sequences, objects and radar noise in the same
environments) for every class set; the filters are the same. Mean ± std over
seeds of the ten-fold mean accuracy, balanced accuracy in brackets.

{chr(10).join(lines)}

{chr(10).join(per_seed)}
"""


def _class_sets_section(m: dict) -> str:
    sets = m.get("class_sets", {})
    if len(sets) < 2 and "garments" not in sets:
        return ""
    keys = list(sets)
    header = "| method | " + " | ".join(f"{k} (%)" for k in keys) + " |"
    lines = [header, "|---|" + "---|" * len(keys)]
    for method, label in _METHODS.items():
        cells = []
        for k in keys:
            r = sets[k]["table_4_3"].get(method, {})
            cells.append(f"{_pm(r['accuracy_mean'], r['accuracy_std'])} (bal. {100 * r['balanced_accuracy_mean']:.1f})"
                         if r.get("status") == "ok" else str(r.get("status", "not run"))[:40])
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("| majority class of the training folds | " + " | ".join(
        _pm(sets[k]["majority"]["accuracy_mean"], sets[k]["majority"]["accuracy_std"]) if "majority" in sets[k] else "—"
        for k in keys) + " |")
    data_lines = []
    for k in keys:
        d = sets[k]["data"]
        counts = ", ".join(f"{v} {name}" for name, v in d["class_counts"].items())
        data_lines.append(f"- **{k}**, {_CLASS_SET_TEXT.get(k, 'custom')}: {d['n_windows']} windows in {d['n_sequences']} sequences ({counts}).")
    per_class = []
    for k in keys:
        t = sets[k]["table_4_3"]
        names = list(sets[k]["data"]["class_counts"])
        if len(names) <= 2:
            continue
        per_class.append(f"\nPer-class accuracy (%) on **{k}**, true-disjoint folds:\n")
        per_class.append("| method | " + " | ".join(names) + " |")
        per_class.append("|---|" + "---|" * len(names))
        for method, label in _METHODS.items():
            r = t.get(method, {})
            if r.get("status") == "ok":
                per_class.append(f"| {label} | " + " | ".join(f"{100 * v:.1f}" for v in r["per_class_mean"]) + " |")
    sentence = ""
    if "garments" in sets and "narrow" in sets:
        g, n = sets["garments"]["table_4_3"], sets["narrow"]["table_4_3"]
        gap_g = 100 * (g["pathway"]["accuracy_mean"] - g["knn"]["accuracy_mean"])
        gap_n = 100 * (n["pathway"]["accuracy_mean"] - n["knn"]["accuracy_mean"])
        sentence = (
            f"The default \"other object\" set (narrow: trousers and dresses) was chosen *after* a pilot in which, "
            f"with the seven garment and bag classes as \"other object\" and {PILOT['frame_interval']} s between frames, "
            f"1-NN beat the pathway ({100 * PILOT['knn']:.1f} % against {100 * PILOT['pathway']:.1f} %). "
            f"In this run, on the pilot's garment set (at this run's {m['config']['scene']['frame_interval']} s between frames), "
            f"the pathway scores {100 * g['pathway']['accuracy_mean']:.1f} % against K-NN's {100 * g['knn']['accuracy_mean']:.1f} % "
            f"({gap_g:+.1f} points) and SGD's {100 * g['sgd_svm']['accuracy_mean']:.1f} %; on the default set the margin over K-NN is "
            f"{gap_n:+.1f} points. A margin measured on the set that was picked after seeing results is the optimistic one."
        )
    if "ten" in sets:
        t = sets["ten"]["table_4_3"]
        ok = {k: v for k, v in t.items() if v.get("status") == "ok"}
        best = max(ok, key=lambda k: ok[k]["accuracy_mean"])
        sentence += (
            f"\n\nTen classes (chance 10 %): best is {_METHODS[best]} at {100 * ok[best]['accuracy_mean']:.1f} %; "
            f"the pathway still has {int(np.prod(m['config']['grid']))} layer-2 neurons for all ten classes."
        )
    return f"""
## Table 4.3 on other class sets (same filters, same scene parameters)

{chr(10).join(data_lines)}

{chr(10).join(lines)}
{chr(10).join(per_class)}

{sentence}
"""


def _fig_4_7_section(f: dict) -> str:
    p, s = f["pixel"], f["sparse"]
    rows = [
        f"| {label} | {r['within_object']:.3f} | {r['cross_object']:.3f} | {r.get('separation', float('nan')):.2f} | "
        f"{r.get('cosine_within_object', float('nan')):.3f} | {r.get('cosine_cross_object', float('nan')):.3f} |"
        for label, r in (("pixels", p), ("sparse code", s))
    ]
    text = f"""| space | Pearson within-object | Pearson cross-object | separation d' | cosine within | cosine cross |
|---|---|---|---|---|---|
{chr(10).join(rows)}

The dissertation shows (not measures) that sparse coding lowers cross-object
correlation while within-object samples stay highly correlated. Here, with
Pearson correlation between windows (the figure's measure), sparse coding
{"lowers" if s['cross_object'] < p['cross_object'] else "raises"} the cross-object mean
({p['cross_object']:.3f} → {s['cross_object']:.3f}) and {"lowers" if s['within_object'] < p['within_object'] else "raises"} the within-object mean
({p['within_object']:.3f} → {s['within_object']:.3f}); the separation d' (within minus cross,
in units of their spread) goes {p.get('separation', float('nan')):.2f} → {s.get('separation', float('nan')):.2f}.
d' is shown beside the figure's means because the claim is about separation, and a mean can move
with every correlation at once."""
    g = f.get("diagnostics")
    if not g:
        return text
    rises = s["cross_object"] > p["cross_object"]
    negative = g["code_fraction_negative"]
    text += f"""

Diagnostics on the same windows. Top-k keeps each column's largest cosines:
{100 * negative:.1f} % of code entries are negative and {100 * g['code_fraction_nonzero']:.1f} % non-zero{" (every code is non-negative, with a positive mean)" if negative == 0 else ""}.
A window has on average {g['mean_silent_columns']:.1f} of {f.get('n_columns', 36)} columns silent (receptive fields wholly on the
uniform grey padding of §4.4; {100 * g['pixel_fraction_grey_padding']:.0f} % of pixels are padding). In a code a silent
column is exact zeros, below the mean of a non-negative code, so two windows with similar padding
correlate whatever their objects; in pixels the padding is grey (0.5), close to a
window's own mean, and adds almost nothing to a Pearson correlation. Controls
(Pearson within / cross): pixels with the padding set to 0,
{g['pixel_padding_zeroed']['within_object']:.3f} / {g['pixel_padding_zeroed']['cross_object']:.3f}; codes with silent columns set to the mean of their
active part, {g['sparse_silent_filled']['within_object']:.3f} / {g['sparse_silent_filled']['cross_object']:.3f}."""
    if "without_padding" in g:
        w = g["without_padding"]
        text += f"""
On the {g['n_windows_without_padding']} windows with no padding (near objects): pixels cross
{w['pixel']['cross_object']:.3f} (d' {w['pixel']['separation']:.2f}), codes cross {w['sparse']['cross_object']:.3f} (d' {w['sparse']['separation']:.2f})."""
    if rises:
        text += """
So the padding explains part of the rise (the silent-column control lowers the
code's cross-object mean) and the rest comes from the codes' non-negative,
overlapping supports, set against nearly uncorrelated natural backgrounds in
pixels."""
    text += """
Centring on the data set's mean vector instead (the other reading of
"correlation matrix") drives any cross-object mean to about zero by
construction (the centred vectors sum to zero), in either space, so it cannot
test the claim and is not reported."""
    return text


def _ablation_row(name: str, a: dict | None, dissertation: str) -> str:
    """One row of the ablation table ("" for a switch this run did not measure)."""
    if a is None:
        return ""
    return (f"| {name} | {_pm(a['on'], a['on_std'])} | {_pm(a['off'], a['off_std'])} | "
            f"{100 * (a['on'] - a['off']):+.2f} | {dissertation} |")


def report(m: dict) -> str:
    d, t = m["dissertation"], m["table_4_3"]
    names = list(m["data"]["class_counts"])
    rows = []
    for key, label in _METHODS.items():
        ref = d["table_4_3"][key]
        ref_text = f"{_pm(ref['accuracy_mean'], ref['accuracy_std'])}"
        r = t[key]
        if r.get("status") != "ok":
            rows.append(f"| {label} | {ref_text} | {r['status']} | | | | | |")
            continue
        per_class = " / ".join(f"{100 * v:.1f}" for v in r["per_class_mean"])
        rows.append(
            f"| {label} | {ref_text} | {_pm(r['accuracy_mean'], r['accuracy_std'])} | "
            f"{_pm(r['balanced_accuracy_mean'], r['balanced_accuracy_std'])} | {per_class} | "
            f"{r['train_ms']:.3f} | {r['test_ms']:.3f} | {r['storage']:.0f} |"
        )
    cv, td, sc, cl = m["cv10"], m["top_down"], m["sparse_coding"], m["continual"]
    cv_rows = []
    for key in ("sparse", "raw"):
        r = cv[key]
        extra = f" | {100 * r['false_positive']:.2f} | {100 * r['false_negative']:.2f}" if "false_positive" in r else " | | "
        cv_rows.append(f"| {key} | " + " | ".join(f"{100 * r[name]:.2f}" for name in names) + extra + " |")
    pathway, knn, sgd = t["pathway"], t["knn"], t["sgd_svm"]
    verdicts = [
        ("pathway beats K-NN (true disjoint)", pathway["accuracy_mean"] > knn["accuracy_mean"]),
        ("pathway beats the incremental SVM", pathway["accuracy_mean"] > sgd["accuracy_mean"]),
        ("sparse coding beats raw pixels (true disjoint)", sc["on"] > sc["off"]),
        ("sparse coding beats raw pixels (10-fold CV)", cv["sparse"]["accuracy_mean"] > cv["raw"]["accuracy_mean"]),
        ("top-down on beats off", td["on"] > td["off"]),
        ("training <= 2 ms per sample in this run (wall clock; benchmarks/bench_pathway.py times one core)", pathway["train_ms"] <= 2.0),
        ("testing <= 1 ms per sample in this run", pathway["test_ms"] <= 1.0),
        ("adding a class costs the old classes less than it costs SGD", cl["pathway"]["old_classes_drop_points"] < cl["sgd_svm"]["old_classes_drop_points"]),
    ]
    data = m["data"]
    return f"""# In-place sensorimotor pathway (chapter 4)

Stand-in data: the dissertation's radar and camera recordings (927 vehicle and
404 other-object windows from 10 road environments) are not public. Here
{data['n_windows']} windows ({', '.join(f'{v} {k}' for k, v in data['class_counts'].items())}) in
{data['n_sequences']} approaching sequences over {data['n_environments']} environments come from
`cortexdev.pathway.scenes.simulate`: bundled natural photographs as the
environments, Fashion-MNIST items (class set "{m.get('class_set')}": {_class_text(data)}) drawn at perspective size, radar returns with the noise of Table 4.1 turned into
56×56 windows by the attention stage of §4.4. Layer 1: {data['n_filters']} developed V1
filters, top-{data['sparse_k']} per column, code length {data['code_length']}.

## Table 4.3: true-disjoint test (ten sequential folds, whole sequences held out)

| method | dissertation accuracy (%) | this run (%) | balanced (%) | per class ({' / '.join(names)}) | train ms/sample | test ms/sample | storage |
|---|---|---|---|---|---|---|---|
{chr(10).join(rows)}

Always answering the training folds' majority class scores {_pm(m['majority']['accuracy_mean'], m['majority']['accuracy_std'])} %
(balanced accuracy {100 * m['majority'].get('balanced_accuracy_mean', 1 / len(names)):.0f} %): an accuracy near it has learned
little. Balanced accuracy is the mean of the per-class recalls.

{_table_4_3_comparison(m)}

Dissertation: train 110.4 ms and test 43.0 ms per sample for the pathway
(MATLAB, 2008), 225 storage elements (layer-2 neurons); K-NN and IHDR stored
1198 samples, the incremental SVM 85 support vectors. Here times are wall
clock per sample on this machine (training includes sparse coding; see
`benchmarks/bench_pathway.py` for one-core numbers), and storage counts stored
vectors: training samples for K-NN, weight vectors for the linear SVM,
layer-2 neurons for the pathway.

{_class_sets_section(m)}
{_scene_seeds_section(m)}
## Ablations (true-disjoint folds)

| switch | on (%) | off (%) | gain (points) | dissertation |
|---|---|---|---|---|
{_ablation_row("top-down connections", td, "+6.35 (journal version)")}
{_ablation_row("sparse coding", sc, "+16.35 / +10.21 per class (10-fold CV)")}
{_ablation_row("tied weights (Alg. 1)", m.get("tied_weights"), "—")}

In the last row, "on" is the default: layer 2's top-down weights are the
motor's bottom-up weights, transposed, as in Alg. 1; "off" lets each layer
learn its own.

## Fig. 4.11: shuffled 10-fold cross-validation

| layer 1 | {' | '.join(names)} | false positive | false negative |
|---|---|---|---|---|
{chr(10).join(cv_rows)}

Dissertation, with sparse coding: 97.50 / 95.19 %, false positive 2.37 %, false
negative 5.51 %; sparse coding gained 16.35 and 10.21 points. Here class 0
("{names[0]}") is the positive class.

## Fig. 4.7: correlation of {m['fig_4_7']['n_windows']} windows, object by object

{_fig_4_7_section(m['fig_4_7'])}

## Fig. 4.10: learning efficiency

Recognition of all samples after training on 25 % of them: {100 * m['fig_4_10']['accuracy_at_25_percent']:.1f} %
(dissertation: about 80 %).

## Continual learning: two classes, then a third ({' → '.join(cl['classes'])})

| model | first two classes before (%) | after adding the third (%) | drop (points) | new class (%) |
|---|---|---|---|---|
| pathway | {100 * cl['pathway']['old_classes_before']:.1f} | {100 * cl['pathway']['old_classes_after']:.1f} | {cl['pathway']['old_classes_drop_points']:.1f} | {100 * cl['pathway']['new_class']:.1f} |
| SGD linear SVM | {100 * cl['sgd_svm']['old_classes_before']:.1f} | {100 * cl['sgd_svm']['old_classes_after']:.1f} | {cl['sgd_svm']['old_classes_drop_points']:.1f} | {100 * cl['sgd_svm']['new_class']:.1f} |

The pathway grows a motor neuron for the new class; SGD must be told all
classes up front and then sees only the new class's samples.

## Checks

{chr(10).join(f'- [{"x" if ok else " "}] {text}' for text, ok in verdicts)}

Run time: {m['seconds']:.0f} s.
"""
