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
- Ablations on the same folds: top-down on/off, sparse coding on/off.
- Continual learning: train two classes, then only a third; the first two
  classes' accuracy before and after, for the pathway and the SGD baseline.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from cortexdev.data import natural_images
from cortexdev.pathway.filters import develop_filters
from cortexdev.pathway.network import SensorimotorPathway
from cortexdev.pathway.scenes import TEN_CLASSES, SceneConfig, WindowSet, simulate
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
    """Correlation matrix of samples and its mean within-object (same sequence, off-diagonal) and cross-object parts."""
    C = np.corrcoef(features)
    same = sequence[:, None] == sequence[None, :]
    off = ~np.eye(len(C), dtype=bool)
    return {"matrix": C, "within_object": float(C[same & off].mean()), "cross_object": float(C[~same].mean())}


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
    accuracy, per_class, train_ms, test_ms, storage = [], [], [], [], []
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
        per_class.append([float(np.mean(predicted[y[test] == c] == c)) if np.any(y[test] == c) else np.nan for c in classes])
        np.add.at(confusion, (y[test], predicted), 1)
        storage.append(_storage(model, len(train)))
    per_class = np.array(per_class)
    return {
        "accuracy_mean": float(np.mean(accuracy)),
        "accuracy_std": float(np.std(accuracy)),
        "accuracy_folds": accuracy,
        "per_class_mean": np.nanmean(per_class, axis=0).tolist(),
        "per_class_std": np.nanstd(per_class, axis=0).tolist(),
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


def run(config: Config = Config(), progress: Callable[[str], None] | None = None) -> Result:
    """Every chapter-4 evaluation on one simulated data set."""
    progress = progress or (lambda step: None)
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
    data = simulate(config.scene)
    X, y, names = data.X, data.labels, data.class_names
    progress("scenes")
    m: dict = {
        "data": {
            "n_windows": len(y),
            "class_counts": {name: int(np.sum(y == i)) for i, name in enumerate(names)},
            "n_sequences": int(data.sequence.max() + 1),
            "n_environments": int(data.environment.max() + 1),
            "n_filters": int(len(bank.weights_)),
            "sparse_k": k,
            "code_length": coder.n_features_out,
        }
    }
    figures: dict = {}

    first = np.arange(min(config.n_correlation_windows, len(y)))
    pixel = correlation_summary(X[first], data.sequence[first])
    sparse = correlation_summary(coder.transform(X[first]), data.sequence[first])
    figures["fig_4_7"] = (pixel.pop("matrix"), sparse.pop("matrix"))
    m["fig_4_7"] = {"pixel": pixel, "sparse": sparse, "n_windows": len(first)}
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
        progress(f"Table 4.3: {name}")
    m["table_4_3"] = table
    m["fold_sizes"] = [len(f) for f in disjoint]

    off = evaluate(lambda: _make("pathway", coder, config, top_down=False), "pathway", X, y, disjoint, len(names))
    m["top_down"] = {"on": table["pathway"]["accuracy_mean"], "off": off["accuracy_mean"], "on_std": table["pathway"]["accuracy_std"], "off_std": off["accuracy_std"]}
    progress("ablation: top-down off")
    raw = evaluate(lambda: _make("pathway", coder, config, sparse_coding=False), "pathway", X, y, disjoint, len(names))
    m["sparse_coding"] = {"on": table["pathway"]["accuracy_mean"], "off": raw["accuracy_mean"], "on_std": table["pathway"]["accuracy_std"], "off_std": raw["accuracy_std"]}
    progress("ablation: sparse coding off")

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


def report(m: dict) -> str:
    d, t = m["dissertation"], m["table_4_3"]
    names = list(m["data"]["class_counts"])
    rows = []
    labels = {"knn": "K-NN (k=1, L1)", "sgd_svm": "incremental linear SVM (SGD hinge)", "ihdr": "IHDR", "pathway": "pathway (this work)"}
    for key, label in labels.items():
        ref = d["table_4_3"][key]
        ref_text = f"{_pm(ref['accuracy_mean'], ref['accuracy_std'])}"
        r = t[key]
        if r.get("status") != "ok":
            rows.append(f"| {label} | {ref_text} | {r['status']} | | | | |")
            continue
        per_class = " / ".join(f"{100 * v:.1f}" for v in r["per_class_mean"])
        rows.append(
            f"| {label} | {ref_text} | {_pm(r['accuracy_mean'], r['accuracy_std'])} | {per_class} | "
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
environments, Fashion-MNIST items ("vehicle" = footwear, "other object" = trousers and
dresses) drawn at perspective size, radar returns with the noise of Table 4.1 turned into
56×56 windows by the attention stage of §4.4. Layer 1: {data['n_filters']} developed V1
filters, top-{data['sparse_k']} per column, code length {data['code_length']}.

## Table 4.3: true-disjoint test (ten sequential folds, whole sequences held out)

| method | dissertation accuracy (%) | this run (%) | per class ({' / '.join(names)}) | train ms/sample | test ms/sample | storage |
|---|---|---|---|---|---|---|
{chr(10).join(rows)}

Dissertation: train 110.4 ms and test 43.0 ms per sample for the pathway
(MATLAB, 2008), 225 storage elements (layer-2 neurons); K-NN and IHDR stored
1198 samples, the incremental SVM 85 support vectors. Here times are wall
clock per sample on this machine (training includes sparse coding; see
`benchmarks/bench_pathway.py` for one-core numbers), and storage counts stored
vectors: training samples for K-NN, weight vectors for the linear SVM,
layer-2 neurons for the pathway.

## Ablations (true-disjoint folds)

| switch | on (%) | off (%) | gain (points) | dissertation |
|---|---|---|---|---|
| top-down connections | {_pm(td['on'], td['on_std'])} | {_pm(td['off'], td['off_std'])} | {100 * (td['on'] - td['off']):+.2f} | +6.35 (journal version) |
| sparse coding | {_pm(sc['on'], sc['on_std'])} | {_pm(sc['off'], sc['off_std'])} | {100 * (sc['on'] - sc['off']):+.2f} | +16.35 / +10.21 per class (10-fold CV) |

## Fig. 4.11: shuffled 10-fold cross-validation

| layer 1 | {' | '.join(names)} | false positive | false negative |
|---|---|---|---|---|
{chr(10).join(cv_rows)}

Dissertation, with sparse coding: 97.50 / 95.19 %, false positive 2.37 %, false
negative 5.51 %; sparse coding gained 16.35 and 10.21 points. Here class 0
("{names[0]}") is the positive class.

## Fig. 4.7: correlation of {m['fig_4_7']['n_windows']} windows, object by object

| space | mean within-object | mean cross-object |
|---|---|---|
| pixels | {m['fig_4_7']['pixel']['within_object']:.3f} | {m['fig_4_7']['pixel']['cross_object']:.3f} |
| sparse code | {m['fig_4_7']['sparse']['within_object']:.3f} | {m['fig_4_7']['sparse']['cross_object']:.3f} |

The dissertation shows (not measures) that sparse coding lowers cross-object
correlation while within-object samples stay highly correlated.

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
