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
  ``partial_fit`` pass in time order), IHDR (:class:`cortexdev.tree.IHDRClassifier`)
  and the pathway; baselines see pixels (3136), as in the dissertation.
  Beside them: balanced accuracy (the mean per-class recall; the sets are
  about 70 : 30) and the rate of always answering the training folds'
  majority class.
- Table 4.3 again on other class sets (``Config.compare_class_sets``), with
  the same filters and scene parameters: "garments" (footwear against the
  seven garment and bag classes) and "ten" (the ten Fashion-MNIST classes).
- Table 4.3 again on other scene seeds (``Config.scene_seeds``): the same
  filters, new simulated windows for every class set; mean ± std over seeds.
- Ablations on the same folds: top-down on/off, sparse coding on/off, tied weights on/off.
- Continual learning: train two classes, then only a third; the first two
  classes' accuracy before and after, for the pathway and the SGD baseline.

Folds and the fold evaluation are :mod:`cortexdev.experiments.protocol`'s;
figures, report.md and the command-line summary are
:mod:`cortexdev.experiments.pathway_report`'s.
"""

from __future__ import annotations

import functools
import itertools
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from sklearn.dummy import DummyClassifier
from sklearn.linear_model import SGDClassifier
from sklearn.neighbors import KNeighborsClassifier

from cortexdev.data import natural_images
from cortexdev.experiments.protocol import evaluate, sequential_folds, shuffled_folds
from cortexdev.experiments.summary import Progress, no_progress
from cortexdev.pathway.filters import develop_filters
from cortexdev.pathway.network import LITERAL, SensorimotorPathway
from cortexdev.pathway.scenes import CLASS_SETS, TEN_CLASSES, SceneConfig, WindowSet, class_set_scene, simulate
from cortexdev.pathway.sparse import SparseCoder
from cortexdev.tree import IHDRClassifier

__all__ = [
    "Config", "Result", "DISSERTATION", "METHODS", "run", "correlation_summary", "correlation_diagnostics",
    "learning_curve", "table_4_3", "continual",
]

METHODS = ("knn", "sgd_svm", "ihdr", "pathway")
"""Table 4.3's methods, in its order."""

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
    ``scene.classes`` and ``scene.class_fractions`` (None keeps the scene's own). Default "narrow":
    footwear against trousers and dresses."""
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
    """What :func:`run` returns."""

    config: Config
    metrics: dict
    """The content of metrics.json."""
    figures: dict = field(default_factory=dict)
    """Arrays the figures need beyond the metrics: ``"fig_4_7"``, the pixel and sparse-code correlation matrices."""
    windows: WindowSet | None = None
    """The main window set (its example frames go into scenes.png)."""


# ------------------------------------------------------------- analysis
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
def _make(name: str, coder: SparseCoder, config: Config, **overrides):
    """A fresh, unfitted model of Table 4.3's method ``name``; ``overrides`` change the pathway's parameters."""
    if name == "knn":
        return KNeighborsClassifier(n_neighbors=1, metric="manhattan", algorithm="brute")
    if name == "sgd_svm":
        return SGDClassifier(loss="hinge", shuffle=False, random_state=config.seed)
    if name == "ihdr":
        return IHDRClassifier(n_active=1)  # the dissertation's greedy retrieval
    params = {"grid": tuple(config.grid), "alpha": config.alpha, "coder": coder}
    params.update(overrides)
    return SensorimotorPathway(**{**LITERAL, **params})


def _partial_fit(model, X, y, classes):
    """The incremental SVM's training: one ``partial_fit`` pass in time order, told every class."""
    return model.partial_fit(X, y, classes=classes)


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


def continual(coder, config: Config, step: Callable[[str], None]) -> dict:
    """Train two classes, then the third only; the first two classes' test accuracy before and after.

    ``step(description)`` is called after each model.
    """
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
        step(f"continual learning: {name}")
    return out


def table_4_3(coder, config: Config, data: WindowSet, step: Callable[[str], None], label: str = "") -> dict:
    """Table 4.3 on one window set: the four methods on the true-disjoint (sequential, sequence-whole) folds.

    ``step(description)`` is called after each method.
    """
    X, y, names = data.X, data.labels, data.class_names
    disjoint = sequential_folds(data.sequence, config.n_folds)
    table = {}
    for name in METHODS:
        fit = _partial_fit if name == "sgd_svm" else None
        result = evaluate(lambda: _make(name, coder, config), X, y, disjoint, len(names), fit=fit)
        result["per_class"] = dict(zip(names, result["per_class_mean"]))
        result["status"] = "ok"
        table[name] = result
        step(f"Table 4.3{label}: {name}")
    # Always answering the training folds' majority class, on the same folds.
    majority = evaluate(lambda: DummyClassifier(strategy="most_frequent"), X, y, disjoint, len(names))
    return {"table_4_3": table, "fold_sizes": [len(f) for f in disjoint], "majority": majority}


def _seed_summary(entry: dict) -> dict:
    """One scene seed's Table 4.3, reduced to each method's accuracy and balanced accuracy."""
    out = {"majority": entry["majority"]["accuracy_mean"]}
    for name, r in entry["table_4_3"].items():
        out[name] = {"accuracy": r["accuracy_mean"], "balanced_accuracy": r["balanced_accuracy_mean"]}
    return out


def _over_seeds(per_seed: list[dict]) -> dict:
    """Mean and std over seeds of each method's accuracy, balanced accuracy, and its wins over K-NN."""
    out = {"majority": {"mean": float(np.mean([s["majority"] for s in per_seed])), "std": float(np.std([s["majority"] for s in per_seed]))}}
    for name in METHODS:
        runs = [s[name] for s in per_seed]
        row = {key: {"mean": float(np.mean([r[key] for r in runs])), "std": float(np.std([r[key] for r in runs])),
                     "seeds": [r[key] for r in runs]} for key in ("accuracy", "balanced_accuracy")}
        if name != "knn":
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


def _n_steps(config: Config) -> int:
    """Steps :func:`run` counts: filters, scenes, Figs. 4.7 and 4.10, two cross-validations, one per method of
    each Table 4.3 (main set, comparison sets, further scene seeds of every set), three ablations, two continual models."""
    main = config.class_set or "scene"
    others = [name for name in config.compare_class_sets if name != main]
    seeds = [s for s in config.scene_seeds if int(s) != config.scene.seed]
    tables = 1 + len(others) + (1 + len(set(others))) * len(seeds)
    return 6 + len(METHODS) * tables + 3 + 2


@functools.lru_cache(maxsize=2)
def _coder(n_neurons: int, n_samples: int, n_keep: int, sparse_k: int, seed: int) -> SparseCoder:
    """Layer 1 of the chapter-4 runs: V1 filters developed on the training photographs, top-k sparse coding.

    Kept for the process, so a sweep worker develops its filters once, as the client did.
    """
    bank, _ = develop_filters(natural_images("train"), n_neurons=n_neurons, n_samples=n_samples, n_keep=n_keep,
                              random_state=seed)
    k = min(sparse_k, len(bank.weights_)) if len(bank.weights_) >= n_keep else max(1, round(sparse_k * len(bank.weights_) / n_keep))
    return SparseCoder(bank, k=k)


def _seed_windows(config: Config, class_set: str, seed: int) -> WindowSet:
    """New simulated windows of ``class_set`` ("scene": the config's own classes) with scene seed ``seed``."""
    seeded = replace(config.scene, seed=seed)
    return simulate(seeded if class_set == "scene" else class_set_scene(class_set, seeded))


def scene_seed_table(config: Config, class_set: str, seed: int) -> dict:
    """Table 4.3 on new windows of one class set and scene seed, summarised: one task of a ``--scene-seeds`` sweep.

    A pure function of its arguments: the worker develops the config's filters itself (:func:`_coder`).
    """
    coder = _coder(config.n_filter_neurons, config.n_filter_samples, config.n_filters, config.sparse_k, config.seed)
    return _seed_summary(table_4_3(coder, config, _seed_windows(config, class_set, seed), lambda description: None))


def run(config: Config = Config(), progress: Progress | None = None, *, workers: int | None = None,
        scheduler: str | None = None, echo=print) -> Result:
    """Every chapter-4 evaluation on one simulated data set, and Table 4.3 on the comparison class sets.

    ``progress(done, total, description)`` is called after each step (see :mod:`cortexdev.experiments.summary`).
    With ``workers`` (a local Dask cluster) or ``scheduler`` (an existing one), the Table 4.3 runs of
    ``config.scene_seeds`` are tasks of :func:`cortexdev.experiments.sweep.run_tasks`
    (:func:`scene_seed_table`), with the same results (docs/sweeps.md).
    """
    progress, total, done = progress or no_progress, _n_steps(config), itertools.count(1)

    def step(description: str) -> None:
        progress(next(done), total, description)

    progress(0, total, "sensorimotor pathway")
    for name in (config.class_set, *config.compare_class_sets):
        if name is not None and name not in CLASS_SETS:
            raise ValueError(f"unknown class set {name!r}; choose one of {sorted(CLASS_SETS)}")
    rng = np.random.default_rng(config.seed)
    start = time.perf_counter()
    coder = _coder(config.n_filter_neurons, config.n_filter_samples, config.n_filters, config.sparse_k, config.seed)
    k, bank = coder.k, coder.filter_bank
    step("V1 filters")
    scene = _scene(config, config.class_set)
    data = simulate(scene)
    X, y, names = data.X, data.labels, data.class_names
    step("scenes")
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
    step("Fig. 4.7 correlations")

    m["fig_4_10"] = learning_curve(coder, config, X, y, rng)
    step("Fig. 4.10 learning curve")

    folds = shuffled_folds(len(y), config.n_folds, rng)
    m["cv10"] = {}
    for key, sparse_coding in (("sparse", True), ("raw", False)):
        result = evaluate(lambda: _make("pathway", coder, config, sparse_coding=sparse_coding), X, y, folds, len(names))
        m["cv10"][key] = _rates(result, names)
        step(f"Fig. 4.11 cross-validation ({key})")

    disjoint = sequential_folds(data.sequence, config.n_folds)
    main = table_4_3(coder, config, data, step)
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
        m["class_sets"][other] = {"data": summary, **table_4_3(coder, config, other_data, step, f" ({other})")}

    if config.scene_seeds:
        seeds = [int(config.scene.seed), *(int(s) for s in config.scene_seeds if int(s) != config.scene.seed)]
        tasks = [{"config": config, "class_set": name, "seed": seed} for name in m["class_sets"] for seed in seeds[1:]]
        if workers is None and scheduler is None:
            tables = [_seed_summary(table_4_3(coder, config, _seed_windows(config, task["class_set"], task["seed"]), step,
                                              f" ({task['class_set']}, scene seed {task['seed']})")) for task in tasks]
        else:
            from cortexdev.experiments.sweep import run_tasks

            tables = run_tasks(scene_seed_table, tasks, workers=workers, scheduler=scheduler, progress=progress,
                               description="scene seeds", label=lambda task: f"{task['class_set']}, seed {task['seed']}",
                               echo=echo)
        per_set = {}
        for name, entry in m["class_sets"].items():
            runs = [_seed_summary(entry), *(table for task, table in zip(tasks, tables) if task["class_set"] == name)]
            per_set[name] = {"per_seed": runs, **_over_seeds(runs)}
        m["scene_seeds"] = {"seeds": seeds, "class_sets": per_set}

    # Ablations: each switch flipped from the default on the same folds; "on" is the default's Table 4.3 row.
    on = table["pathway"]
    for key, change, label in (("top_down", {"top_down": False}, "top-down off"),
                               ("sparse_coding", {"sparse_coding": False}, "sparse coding off"),
                               ("tied_weights", {"tied_weights": False}, "untied weights")):
        off = evaluate(lambda change=change: _make("pathway", coder, config, **change), X, y, disjoint, len(names))
        m[key] = {"on": on["accuracy_mean"], "off": off["accuracy_mean"], "on_std": on["accuracy_std"], "off_std": off["accuracy_std"]}
        step(f"ablation: {label}")

    m["continual"] = continual(coder, config, step)
    m["seconds"] = time.perf_counter() - start
    m["config"] = _jsonable(asdict(config))
    m["dissertation"] = DISSERTATION
    return Result(config, m, figures, data)


def _jsonable(value):
    """``value`` with every tuple a list, as ``json`` writes it."""
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value
