"""Figures, report.md and the command-line summary of the chapter-4 experiment (:mod:`cortexdev.experiments.pathway`).

The report reads only ``metrics.json``'s content; the figures also read the
correlation matrices and example frames the run keeps in its
:class:`~cortexdev.experiments.pathway.Result`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cortexdev.data import FASHION_MNIST_CLASSES
from cortexdev.experiments.summary import Summary
from cortexdev.viz import plt

if TYPE_CHECKING:
    from cortexdev.experiments.pathway import Result

__all__ = ["write", "report", "summary", "fig_4_7", "fig_4_10", "fig_4_11", "scenes", "PILOT"]


def write(result: Result, out_dir) -> dict[str, Path]:
    """Write metrics.json, the figures (PNG) and report.md into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m = result.metrics
    paths = {"metrics": out / "metrics.json", "report": out / "report.md"}
    paths["fig_4_7"] = _save(fig_4_7(*result.figures["fig_4_7"], m["fig_4_7"]), out / "fig_4_7_correlation.png")
    paths["fig_4_10"] = _save(fig_4_10(m["fig_4_10"]), out / "fig_4_10_learning.png")
    paths["fig_4_11"] = _save(fig_4_11(m["cv10"], list(m["data"]["class_counts"])), out / "fig_4_11_cv.png")
    if result.windows is not None and result.windows.examples:
        paths["scenes"] = _save(scenes(result.windows.examples[:4]), out / "scenes.png")
    paths["metrics"].write_text(json.dumps(m, indent=2))
    paths["report"].write_text(report(m))
    return paths


def fig_4_7(pixel: np.ndarray, sparse: np.ndarray, f: dict):
    """Fig. 4.7: the correlation matrices of the windows in pixel and in sparse-code space."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.8))
    for ax, C, key, title in ((axes[0], pixel, "pixel", "(a) pixel space"), (axes[1], sparse, "sparse", "(b) sparse representation")):
        image = ax.imshow(C, vmin=-0.2, vmax=1.0, cmap="jet")
        means = f[key]
        ax.set_title(f"{title}: within {means['within_object']:.2f}, cross {means['cross_object']:.2f}", fontsize=9)
        fig.colorbar(image, ax=ax, fraction=0.046)
    fig.suptitle(f"Fig. 4.7: correlation of {f['n_windows']} windows, object by object")
    return fig


def fig_4_10(curve: dict):
    """Fig. 4.10: recognition of all samples against the fraction used for training."""
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(np.array(curve["fraction"]) * 100, np.array(curve["accuracy"]) * 100, "o-")
    ax.axhline(80, color="grey", ls=":", label="dissertation: ≈80 % at 25 %")
    ax.set_xlabel("samples used for incremental training (%)")
    ax.set_ylabel("recognition of all samples (%)")
    ax.set_title("Fig. 4.10: learning efficiency")
    ax.legend()
    return fig


def fig_4_11(cv: dict, names: list[str]):
    """Fig. 4.11: per-class recognition in each fold of the shuffled cross-validation, with and without sparse coding."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, key, title in ((axes[0], "sparse", "(a) with sparse coding"), (axes[1], "raw", "(b) without sparse coding")):
        folds = np.array(cv[key]["per_class_folds"]) * 100
        width = 0.8 / len(names)
        for i, name in enumerate(names):
            ax.bar(np.arange(len(folds)) + i * width, folds[:, i], width, label=name)
        ax.set_xlabel("fold")
        ax.set_title(title)
        ax.set_ylim(0, 105)
    axes[0].set_ylabel("recognition rate (%)")
    axes[0].legend(loc="lower right")
    fig.suptitle("Fig. 4.11: shuffled 10-fold cross-validation")
    return fig


def scenes(examples: list[dict]):
    """Simulated frames with the radar window marked, above the windows cut from them (cf. Figs. 4.2, 4.4)."""
    fig, axes = plt.subplots(2, len(examples), figsize=(3.2 * len(examples), 5))
    for j, example in enumerate(examples):
        top, bottom, left, right = example["box"]
        axes[0, j].imshow(example["frame"], cmap="gray", vmin=0, vmax=1)
        axes[0, j].add_patch(plt.Rectangle((left, top), right - left, bottom - top, fill=False, color="lime"))
        axes[1, j].imshow(example["window"], cmap="gray", vmin=0, vmax=1)
        for ax in axes[:, j]:
            ax.set_axis_off()
    fig.suptitle("Simulated frames (240×320) with the radar window, and the 56×56 window (cf. Figs. 4.2, 4.4)")
    return fig


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _pm(mean, std, scale=100.0, digits=1) -> str:
    return f"{scale * mean:.{digits}f} ± {scale * std:.{digits}f}"


_METHODS = {"knn": "K-NN (k=1, L1)", "sgd_svm": "incremental linear SVM (SGD hinge)", "ihdr": "IHDR", "pathway": "pathway (this work)"}
_CLASS_SET_TEXT = {
    "narrow": "footwear vs trousers and dresses (default)",
    "garments": "footwear vs the seven garment and bag classes",
    "ten": "the ten Fashion-MNIST classes, uniform",
}
PILOT = {"class_set": "garments", "frame_interval": 0.2, "knn": 0.741, "pathway": 0.730}
"""The pilot on "garments" after which the default class set, "narrow", was chosen: its frame interval and
the 1-NN and pathway accuracies it recorded (not rerun here; see ``docs/changelog.md``). The report sets
this run's margins on both sets beside it, since a margin on a set picked after seeing results is the
optimistic one."""


def _class_text(data: dict) -> str:
    labels = data.get("class_labels")
    if not labels:
        return ", ".join(data["class_counts"])
    return "; ".join(f'"{name}" = {", ".join(FASHION_MNIST_CLASSES[i] for i in ids)}' for name, ids in labels.items())


def _table_4_3_comparison(m: dict) -> str:
    """How this run's Table 4.3 compares with the dissertation's, with the measured reason for the gap."""
    t, d = m["table_4_3"], m["dissertation"]["table_4_3"]
    peers = ("knn", "ihdr", "sgd_svm")
    p, fig = t["pathway"], m["fig_4_7"]
    peers = ", ".join(f"{_METHODS[k]} {100 * t[k]['accuracy_mean']:.1f} % against {100 * d[k]['accuracy_mean']:.1f} % "
                      f"(balanced {100 * t[k]['balanced_accuracy_mean']:.1f} %)" for k in peers)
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
            r = runs["class_sets"][k][method]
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
            for seed, r in zip(runs["seeds"], seeds)) + ".")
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
            r = sets[k]["table_4_3"][method]
            cells.append(f"{_pm(r['accuracy_mean'], r['accuracy_std'])} (bal. {100 * r['balanced_accuracy_mean']:.1f})")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("| majority class of the training folds | " + " | ".join(
        _pm(sets[k]["majority"]["accuracy_mean"], sets[k]["majority"]["accuracy_std"]) for k in keys) + " |")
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
            per_class.append(f"| {label} | " + " | ".join(f"{100 * v:.1f}" for v in t[method]["per_class_mean"]) + " |")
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
        best = max(t, key=lambda k: t[k]["accuracy_mean"])
        sentence += (
            f"\n\nTen classes (chance 10 %): best is {_METHODS[best]} at {100 * t[best]['accuracy_mean']:.1f} %; "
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
    """report.md: Table 4.3, the other class sets and scene seeds, ablations, Figs. 4.11, 4.7 and 4.10, continual learning."""
    d, t = m["dissertation"], m["table_4_3"]
    names = list(m["data"]["class_counts"])
    rows = []
    for key, label in _METHODS.items():
        ref = d["table_4_3"][key]
        ref_text = f"{_pm(ref['accuracy_mean'], ref['accuracy_std'])}"
        r = t[key]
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


def summary(result: Result) -> Summary:
    """Table 4.3 beside the dissertation's, then each class set's accuracies and the top-down and sparse-coding ablations."""
    m = result.metrics
    rows = []
    for name, row in m["table_4_3"].items():
        reference = m["dissertation"]["table_4_3"][name]
        rows.append((
            name, _pm(reference["accuracy_mean"], reference["accuracy_std"]), _pm(row["accuracy_mean"], row["accuracy_std"]),
            f"{row['train_ms']:.3f}", f"{row['test_ms']:.3f}", f"{row['storage']:.0f}",
        ))  # fmt: skip
    notes = [
        f"class set {name}: " + ", ".join(f"{method} {100 * row['accuracy_mean']:.1f} %" for method, row in entry["table_4_3"].items())
        for name, entry in m["class_sets"].items()
    ]
    notes.append(
        f"top-down on/off {100 * m['top_down']['on']:.1f} / {100 * m['top_down']['off']:.1f} %, "
        f"sparse coding on/off {100 * m['sparse_coding']['on']:.1f} / {100 * m['sparse_coding']['off']:.1f} %"
    )
    columns = ("method", "dissertation (%)", "this run (%)", "train ms", "test ms", "storage")
    return Summary("In-place sensorimotor pathway, true-disjoint folds (Table 4.3)", columns, rows, notes)
