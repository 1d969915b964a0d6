"""Figures, report.md and the command-line summary of the benchmark suite (:mod:`cortexdev.experiments.suite`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from cortexdev.experiments.summary import Summary
from cortexdev.viz import plt

if TYPE_CHECKING:
    from cortexdev.experiments.suite import Result

__all__ = ["write", "report", "summary", "prequential_figure", "class_incremental_figure"]


def write(result: Result, out_dir) -> dict[str, Path]:
    """Write metrics.json, one prequential figure per data set, one class-incremental figure where it ran, report.md."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m = result.metrics
    paths = {"metrics": out / "metrics.json"}
    for dataset, entry in m["datasets"].items():
        paths[f"prequential {dataset}"] = out / f"prequential_{dataset}.png"
        _save(prequential_figure(dataset, entry), paths[f"prequential {dataset}"])
        if entry.get("class_incremental"):
            paths[f"class-incremental {dataset}"] = out / f"class_incremental_{dataset}.png"
            _save(class_incremental_figure(dataset, entry), paths[f"class-incremental {dataset}"])
    paths["metrics"].write_text(json.dumps(m, indent=2))
    paths["report"] = out / "report.md"
    paths["report"].write_text(report(m))
    return paths


def prequential_figure(dataset: str, entry: dict):
    """Running prequential accuracy against samples seen, every learner that ran on ``dataset``."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, row in entry["learners"].items():
        if row["status"] == "ok" and row["prequential"]["samples_seen"]:
            curve = row["prequential"]
            ax.plot(curve["samples_seen"], curve["running_accuracy"], lw=1.2, label=name)
    ax.set_xlabel("training samples seen")
    ax.set_ylabel("running prequential accuracy")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.set_title(f"{dataset}: test-then-train, chunks of {_chunk(entry)}")
    ax.legend(fontsize=8, loc="lower right")
    return fig


def class_incremental_figure(dataset: str, entry: dict):
    """Accuracy over the classes seen so far after each task, with the Split-MNIST anchors."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    rows = {name: row for name, row in entry["class_incremental"].items() if row["status"] == "ok"}
    labels = []
    for name, row in rows.items():
        ax.plot(range(1, len(row["accuracy_after_task"]) + 1), row["accuracy_after_task"], "o-", label=name)
        labels = [f"{row['tasks'][0][0]}–{task[-1]}" for task in row["tasks"]]
    ax.axhline(0.9, color="0.5", ls="--", lw=0.8, label="Split-MNIST generative replay (≈90 %)")
    ax.axhline(0.2, color="0.5", ls=":", lw=0.8, label="Split-MNIST sequential / EWC / SI (≈20 %)")
    ax.set_xticks(range(1, len(labels) + 1), labels)
    ax.set_xlabel("classes seen (after each task)")
    ax.set_ylabel("accuracy over the classes seen")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.set_title(f"{dataset}: class-incremental, no replay")
    ax.legend(fontsize=8, loc="lower left")
    return fig


def _chunk(entry: dict) -> int | str:
    for row in entry["learners"].values():
        if row["status"] == "ok" and len(row["prequential"]["samples_seen"]) > 1:
            seen = row["prequential"]["samples_seen"]
            return seen[1] - seen[0]
    return "—"


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _pct(value) -> str:
    return "—" if value is None else f"{100 * value:.2f} %"


def _anchor(value: float) -> str:
    return f"{100 * value:.0f} %"


def _count(value) -> str:
    return "—" if value is None else f"{value:,}"


def _learner_table(entry: dict) -> str:
    lines = ["| learner | test acc. | balanced acc. | prototypes | parameters | train ms/sample | test ms/sample | "
             "final prequential acc. |", "|---|---|---|---|---|---|---|---|"]
    for name, r in entry["learners"].items():
        if r["status"] != "ok":
            lines.append(f"| {name} | failed: {r['error']} | | | | | | |")
            continue
        lines.append(f"| {name} | {_pct(r['test_accuracy'])} | {_pct(r['balanced_accuracy'])} | {_count(r['prototypes'])} | "
                     f"{_count(r['parameters'])} | {r['train_ms_per_sample']:.3f} | {r['test_ms_per_sample']:.3f} | "
                     f"{_pct(r['prequential_final'])} |")
    return "\n".join(lines)


def _incremental_table(rows: dict) -> str:
    tasks = next((r["tasks"] for r in rows.values() if r["status"] == "ok"), [])
    heads = [f"after classes {tasks[0][0]}–{t[-1]}" for t in tasks]
    lines = ["| learner | " + " | ".join(heads) + " | final, all classes | shuffled stream | difference (points) |",
             "|---|" + "---|" * (len(heads) + 3)]
    for name, r in rows.items():
        if r["status"] != "ok":
            lines.append(f"| {name} | failed: {r['error']} |" + " |" * (len(heads) + 2))
            continue
        difference = f"{r['difference_points']:+.1f}" if "difference_points" in r else "—"
        lines.append(f"| {name} | " + " | ".join(_pct(a) for a in r["accuracy_after_task"]) +
                     f" | {_pct(r['final'])} | {_pct(r.get('shuffled'))} | {difference} |")
    return "\n".join(lines)


def _dataset_section(dataset: str, entry: dict, task_size: int) -> str:
    d = entry["data"]
    capped = [f"{name} learned the first {r['n_learned']:,} of {d['n_train']:,} training samples (river_max_train)"
              for name, r in entry["learners"].items() if r["status"] == "ok" and r["capped"]]
    text = [f"## {dataset}", "",
            f"{d['source']}. {d['n_train']:,} training samples (of {d['n_available'][0]:,}) in one shuffled pass, "
            f"{d['n_test']:,} held-out test samples (of {d['n_available'][1]:,}), images "
            f"{d['image_shape'][0]}×{d['image_shape'][1]}, {len(d['class_names'])} classes.", "",
            _learner_table(entry), ""]
    if capped:
        text += ["Capped: " + "; ".join(capped) + ".", ""]
    text += [f"![prequential accuracy](prequential_{dataset}.png)", ""]
    rows = entry.get("class_incremental")
    if rows:
        text += [f"### Class-incremental {dataset}", "",
                 f"Tasks of {task_size} classes in label order, learned one after another with no replay; accuracy on the "
                 "held-out samples of every class seen so far, after each task.", "", _incremental_table(rows), "",
                 f"![class-incremental](class_incremental_{dataset}.png)", ""]
    return "\n".join(text)


def _anchor_rows(m: dict) -> str:
    a, datasets = m["anchors"], m["datasets"]

    def test(dataset, learner):
        row = datasets.get(dataset, {}).get("learners", {}).get(learner)
        return _pct(row["test_accuracy"]) if row and row["status"] == "ok" else "not run"

    def incremental(learner):
        row = datasets.get("fashion-mnist", {}).get("class_incremental", {}).get(learner)
        return _pct(row["final"]) if row and row["status"] == "ok" else "not run"

    split = a["split_mnist_class_incremental"]
    return "\n".join([
        "| anchor | published | this run |", "|---|---|---|",
        f"| {a['fashion_mnist_1nn']['what']} | about {_anchor(a['fashion_mnist_1nn']['accuracy'])} | "
        f"1-NN {test('fashion-mnist', '1-nn')}, pathway {test('fashion-mnist', 'pathway')} |",
        f"| {a['fashion_mnist_best_knn']['what']} | {_anchor(a['fashion_mnist_best_knn']['accuracy'])} | "
        f"1-NN {test('fashion-mnist', '1-nn')} |",
        f"| {a['softhebb_mnist']['what']} | about {_anchor(a['softhebb_mnist']['accuracy'])} | "
        f"pathway on the MNIST subset {test('mnist', 'pathway')} |",
        f"| {split['what']} | sequential / EWC / SI ≈ {_anchor(split['sequential'])}, generative replay ≈ "
        f"{_anchor(split['generative_replay'])} | class-incremental Fashion-MNIST, final: pathway {incremental('pathway')}, "
        f"SGD {incremental('sgd')}, MLP {incremental('mlp')}, 1-NN {incremental('1-nn')} |",
    ])


def _verdict(met) -> str:
    return {True: "met", False: "not met", None: "not measured"}[met]


def _goal_lines(m: dict) -> str:
    g = m["goals"]
    table = ["| goal | data set | measured | verdict |", "|---|---|---|---|"]
    table += [f"| {x['goal']} | {x['dataset'] or '—'} | {x['measured'] or '—'} | {_verdict(x['met'])} |" for x in g]
    met = [f"{x['goal']} ({x['dataset']})" for x in g if x["met"] is True]
    unmet = [f"{x['goal']} ({x['dataset']})" for x in g if x["met"] is False]
    unmeasured = [f"{x['goal']} ({x['dataset']})" for x in g if x["met"] is None]
    config = m["config"]
    caps = [f"{k}={config[k]:,}" for k in ("n_train", "n_test") if config[k] is not None]
    statement = [f"Goals met: {len(met)} of {len(met) + len(unmet)} measured"
                 + (f" ({'; '.join(met)})." if met else "."),
                 f"Not met: {'; '.join(unmet)}." if unmet else "Not met: none.",
                 f"Not measured in this run: {'; '.join(unmeasured)}." if unmeasured else ""]
    if caps:
        statement.append(f"This run was capped ({', '.join(caps)}); the issue states its goals for the full data sets.")
    return "\n".join(table) + "\n\n" + "\n".join(line for line in statement if line)


def report(m: dict) -> str:
    """report.md: a table per data set, the class-incremental tables, the anchors and the goals."""
    config = m["config"]
    sections = "\n".join(_dataset_section(dataset, entry, config["task_size"]) for dataset, entry in m["datasets"].items())
    params = config["pathway_params"] or "its defaults"
    return f"""# Online benchmark suite on real image streams (issue 16)

Every learner meets the same shuffled training stream, once. Prequential protocol: the stream is cut into chunks of
{config['chunk']} samples; each chunk is predicted and scored, then learned (the first chunk is learned untested).
After the pass: accuracy and balanced accuracy (mean per-class recall) on the held-out test set. Prototypes are the
vectors a learner keeps (— for one that keeps none), parameters the floats it holds (river's tree: estimated as five
floats per leaf, feature and class). Train ms/sample is the time in `partial_fit` only over the samples learned;
test ms/sample one batched `predict` of the test set over its size; one BLAS thread. The pathway is
`SensorimotorPathway` with {params}; the 1-NN reservoir holds {('as many samples as the pathway has prototypes'
if config['reservoir_capacity'] is None else f"{config['reservoir_capacity']:,} samples")} (Vitter's algorithm R);
seed {config['seed']}. Run time {m['seconds']:.0f} s.

{sections}
## Anchors

{_anchor_rows(m)}

Class-incremental anchor: G. M. van de Ven, H. T. Siegelmann and A. S. Tolias, "Brain-inspired replay for continual
learning with artificial neural networks", Nature Communications 11, 4069 (2020).

## Goals of issue 16

{_goal_lines(m)}
"""


def summary(result: Result) -> Summary:
    """Every learner's numbers on every data set; the class-incremental finals and the goals under the table."""
    m = result.metrics
    rows, notes = [], []
    for dataset, entry in m["datasets"].items():
        for name, r in entry["learners"].items():
            if r["status"] != "ok":
                rows.append((f"{dataset}: {name}", "failed", "", "", "", "", ""))
                notes.append(f"{dataset}: {name} failed: {r['error']}")
                continue
            rows.append((f"{dataset}: {name}", f"{r['test_accuracy']:.4f}", f"{r['balanced_accuracy']:.4f}",
                         _count(r["prototypes"]), f"{r['train_ms_per_sample']:.3f}", f"{r['test_ms_per_sample']:.3f}",
                         "—" if r["prequential_final"] is None else f"{r['prequential_final']:.4f}"))
        for name, r in (entry.get("class_incremental") or {}).items():
            if r["status"] == "ok":
                shuffled = f" (shuffled {r['shuffled']:.4f}, {r['difference_points']:+.1f} points)" if "shuffled" in r else ""
                notes.append(f"{dataset} class-incremental {name}: final {r['final']:.4f}{shuffled}")
            else:
                notes.append(f"{dataset} class-incremental {name} failed: {r['error']}")
    measured = [g for g in m["goals"] if g["met"] is not None]
    notes.append(f"issue 16 goals met: {sum(g['met'] for g in measured)} of {len(measured)} measured "
                 f"({len(m['goals']) - len(measured)} not measured in this run); see report.md")
    return Summary("Online benchmark suite", ("data set: learner", "test acc.", "balanced", "prototypes", "train ms",
                                              "test ms", "prequential"), rows, notes)
