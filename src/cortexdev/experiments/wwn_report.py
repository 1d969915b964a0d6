"""Figures, report.md and the command-line summaries of the Where-What experiment (:mod:`cortexdev.experiments.wwn`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from cortexdev import io
from cortexdev.experiments.summary import Summary

if TYPE_CHECKING:
    from cortexdev.experiments.wwn import Config, Result

__all__ = ["write", "report", "summary", "validation_summary", "write_validation"]


def write(result: Result, out_dir) -> dict[str, Path]:
    """Write metrics.json (with the literal variants' scores, when run), the §5.8 figures, the network and report.md."""
    from cortexdev.wwn.figures import write_figures

    variants = result.variants
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"metrics": out / "metrics.json", "network": out / "network.safetensors", "report": out / "report.md"}
    metrics = dict(result.metrics, variants=variants) if variants else result.metrics
    paths["metrics"].write_text(json.dumps(metrics, indent=2))
    io.save(result.network, paths["network"])
    paths.update(write_figures(result.network, result.metrics, out))
    paths["report"].write_text(report(result.metrics, variants))
    return paths


def report(m: dict, variants: dict | None = None) -> str:
    """report.md: the three attention modes at the third and the last epoch, the errors, the CNN peer and the variants."""
    last = m["epochs"][-1]
    d = m["dissertation"]
    by3 = m["epochs"][min(2, len(m["epochs"]) - 1)]
    lines = [
        "# Where-What Network (§5.8)",
        "",
        f"Objects: {', '.join(m['objects'])} ({m['config']['objects']}); "
        f"masks: {m['config']['masks']}; training backgrounds: {', '.join(m['backgrounds']['train'])}; "
        f"test backgrounds (never seen in training): {', '.join(m['backgrounds']['test'])}; "
        f"{m['n_test']} test images per mode"
        + (f", drawn from {m['config']['test_instances']} test items a class." if m["config"]["objects"] == "fashion-mnist"
           and "test_instances" in m["config"] else "."),
        "",
        "| | dissertation (30 epochs) | this run, epoch %d | this run, epoch %d |" % (by3["epoch"], last["epoch"]),
        "|---|---|---|---|",
        f"| free viewing: recognition | {d['recognition']:.0%} | {by3['free']['recognition']:.1%} | {last['free']['recognition']:.1%} |",
        f"| free viewing: position error | {d['position_error_px']} px | {by3['free']['position_error_px']:.2f} px | {last['free']['position_error_px']:.2f} px |",
        f"| position given (PM imposed): recognition | — | {by3['position_given']['recognition']:.1%} | {last['position_given']['recognition']:.1%} |",
        f"| type given (TM imposed): position error | — | {by3['type_given']['position_error_px']:.2f} px | {last['type_given']['position_error_px']:.2f} px |",
        "",
        f"Training: {m['train_iterations_per_second']:.0f} network iterations per second "
        f"(3 per presentation); total {sum(e['train_seconds'] for e in m['epochs']):.1f} s training, "
        f"{sum(e['test_seconds'] for e in m['epochs']):.1f} s testing.",
        "",
        "Figures: `v2_bottom_up_depth*.png` (Figs. 5.10-5.12; with shared templates `v2_templates.png`, one a depth), "
        "`v2_crs_depth*.png` (Figs. 5.13-5.15), "
        "`pp_top_down.png`, `it_top_down.png` (Figs. 5.16-5.17), `class_maps.png` (Fig. 5.18), "
        "`entropy_maps.png` (Fig. 5.19), `pp_crs.png`, `it_crs.png` (Figs. 5.20-5.21), `performance.png` (Fig. 5.22).",
        "",
        "Stand-in data: the dissertation's objects (penguin, horse, car, person, table) and its Helsinki "
        "backgrounds are not bundled; the objects above are cut from photographs bundled with scikit-image, "
        "and the backgrounds are other bundled photographs.",
    ]
    errors = m.get("errors")
    if errors:
        per_type = ", ".join(f"{name} {rate:.1%}" for name, rate in errors["recognition_per_type"].items())
        predicted = ", ".join(f"{name} {count}" for name, count in errors["errors_by_predicted_type"].items() if count)
        lines += [
            "",
            f"## Where the errors are (free viewing, epoch {last['epoch']})",
            "",
            f"Recognition per type: {per_type}. Of the {errors['n_errors']} errors, "
            f"{errors['errors_attending_far']:.0%} attend a V2 neuron more than 2 px from the object "
            f"(correct answers: {errors['correct_attending_far']:.1%})"
            + (": a false match elsewhere, where some neuron's weights fit a window of background and part of the "
               "object better than any neuron near the object fits the object"
               if errors["errors_attending_far"] > 0.5 else
               "; most errors attend a neuron near the object whose weights stand for another type")
            + f". The wrong answers name: {predicted or 'none'}.",
        ]
        per_background = errors.get("recognition_per_background")
        if per_background:
            lines += [
                "",
                "Recognition and position error per test background: "
                + ", ".join(f"{name} {rate:.1%} / {errors['position_error_px_per_background'][name]:.2f} px"
                            for name, rate in per_background.items())
                + ".",
            ]
    cnn = m.get("baseline_cnn")
    if cnn:
        c3 = cnn["epochs"][min(2, len(cnn["epochs"]) - 1)]
        cl = cnn["epochs"][-1]
        lines += [
            "",
            "## Peer: a two-head CNN on the same stimuli, the same number of presentations",
            "",
            "| | WWN, epoch %d | CNN, epoch %d | WWN, epoch %d | CNN, epoch %d |" % (by3["epoch"], c3["epoch"], last["epoch"], cl["epoch"]),
            "|---|---|---|---|---|",
            f"| recognition | {by3['free']['recognition']:.1%} | {c3['free']['recognition']:.1%} | "
            f"{last['free']['recognition']:.1%} | {cl['free']['recognition']:.1%} |",
            f"| position error | {by3['free']['position_error_px']:.2f} px | {c3['free']['position_error_px']:.2f} px | "
            f"{last['free']['position_error_px']:.2f} px | {cl['free']['position_error_px']:.2f} px |",
            "",
            f"Parameters: WWN {m['n_parameters']:,} weights, CNN {cnn['n_parameters']:,}. Training time: WWN "
            f"{sum(e['train_seconds'] for e in m['epochs']):.1f} s, CNN {cnn['train_seconds']:.1f} s "
            "(one thread each). The CNN has no attention modes: it cannot be told where to look or what to find.",
        ]
    nearest = m.get("baseline_nearest")
    if nearest:
        lines += [
            "",
            "## Peer: sliding-window 1-NN over the training instances, on the same test images",
            "",
            "| | WWN, epoch %d | sliding-window 1-NN |" % last["epoch"],
            "|---|---|---|",
            f"| free viewing: recognition | {last['free']['recognition']:.1%} | {nearest['free']['recognition']:.1%} |",
            f"| free viewing: position error | {last['free']['position_error_px']:.2f} px | "
            f"{nearest['free']['position_error_px']:.2f} px |",
            f"| position given: recognition | {last['position_given']['recognition']:.1%} | "
            f"{nearest['position_given']['recognition']:.1%} |",
            f"| type given: position error | {last['type_given']['position_error_px']:.2f} px | "
            f"{nearest['type_given']['position_error_px']:.2f} px |",
            "",
            f"Storage: WWN {m['n_parameters']:,} weights; 1-NN {nearest['storage_elements']:,} instances, "
            f"{nearest['n_parameters']:,} values. The 1-NN matches every instance at every position by masked "
            f"normalised cross-correlation ({nearest['seconds']:.1f} s for the test set).",
        ]
    if "seeds" in m:
        lines += ["", *_seeds_section(m["seeds"], last["epoch"])]
    if variants:
        lines += [
            "",
            "## The choices a literal reading leaves open, and the twelve additions",
            "",
            "Free viewing after the epochs shown, each choice flipped alone from the defaults, then all together. "
            "Twelve defaults are not in the dissertation: recruitment of idle V2 neurons (`recruit_below`), "
            "recruitment of unfired PP/IT neurons for a position or type no winner stands for yet "
            "(`premotor_recruit_below`), a centre-surround stage in front of V2 standing for the LGN it omits "
            "(`surround_sigma`: V2 sees each image minus its Gaussian blur), a type gate under the pulvinar "
            "(`type_gate`: in training only V2 neurons of the imposed type may win), a gain on PP's response in "
            "V2's top-down input (`pp_feedback_gain`), IT reading the pooled V1 code of the window V2 attends "
            "(`it_input`, with recruitment by match, `it_recruit_below`) standardised by the amnesic moments of "
            "the codes it has seen (`it_standardize`), an IT of 1 600 neurons (`it_grid`; the dissertation's 400), "
            "V2 templates shared by every position "
            "(`v2_shared`), a training pulvinar of the object's position alone (`pulvinar_radius`) and, at test "
            "time, IT choosing the attended window among V2's best places (`it_search`), by its match and V2's "
            "(`it_search_v2_weight`). Their rows are the "
            "network without each.",
            "",
            "| variant | epochs | recognition | position error | position given: recognition | type given: error |",
            "|---|---|---|---|---|---|",
        ]
        n_variant = next(iter(variants.values()))["epoch"]
        rows = {"defaults (this run)": last}
        if n_variant < last["epoch"]:
            rows = {f"defaults, same run at epoch {n_variant}": m["epochs"][n_variant - 1], **rows}
        for name, v in {**rows, **variants}.items():
            lines.append(
                f"| {name} | {v['epoch']} | {v['free']['recognition']:.1%} | {v['free']['position_error_px']:.2f} px | "
                f"{v['position_given']['recognition']:.1%} | {v['type_given']['position_error_px']:.2f} px |"
            )
    return "\n".join(lines) + "\n"


_SEED_SCORES = (("free viewing: recognition", "free", "recognition", "%"),
                ("free viewing: position error", "free", "position_error_px", "px"),
                ("position given: recognition", "position_given", "recognition", "%"),
                ("type given: position error", "type_given", "position_error_px", "px"))


def _mean_std(entry: dict, unit: str) -> str:
    if unit == "%":
        return f"{entry['mean']:.1%} ± {entry['std']:.1%}"
    return f"{entry['mean']:.2f} ± {entry['std']:.2f} px"


def _seeds_section(runs: dict, epoch: int) -> list[str]:
    """The same job at each seed (``wwn --seeds``): each seed's last epoch, and mean ± std (numpy.std) over seeds."""
    lines = [f"## Over seeds ({', '.join(map(str, runs['seeds']))}), epoch {epoch}", "",
             "Each seed seeds the network and the stimuli; the sections above are the first seed's run. "
             "Mean ± std over seeds (population std).", "",
             "| seed | " + " | ".join(name for name, *_ in _SEED_SCORES) + " |",
             "|---" * (len(_SEED_SCORES) + 1) + "|"]
    for seed, e in zip(runs["seeds"], runs["per_seed"]):
        lines.append(f"| {seed} | " + " | ".join(
            f"{e[mode][key]:.1%}" if unit == "%" else f"{e[mode][key]:.2f} px" for _, mode, key, unit in _SEED_SCORES) + " |")
    lines.append("| mean ± std | " + " | ".join(_mean_std(runs[mode][key], unit) for _, mode, key, unit in _SEED_SCORES) + " |")
    return lines


def summary(result: Result) -> Summary:
    """The last epoch in the three attention modes beside the dissertation, the training speed, the CNN peer
    and the literal variants when they were run."""
    m, d = result.metrics, result.metrics["dissertation"]
    last = m["epochs"][-1]
    rows = [
        ("free viewing: recognition", f"{d['recognition']:.0%}", f"{last['free']['recognition']:.1%}"),
        ("free viewing: position error", f"{d['position_error_px']} px", f"{last['free']['position_error_px']:.2f} px"),
        ("position given: recognition", "—", f"{last['position_given']['recognition']:.1%}"),
        ("type given: position error", "—", f"{last['type_given']['position_error_px']:.2f} px"),
        ("training speed", "—", f"{m['train_iterations_per_second']:.0f} iterations/s"),
    ]
    if "seeds" in m:
        runs = m["seeds"]
        rows += [(f"{name}, {len(runs['seeds'])} seeds", "—", _mean_std(runs[mode][key], unit))
                 for name, mode, key, unit in _SEED_SCORES]
    cnn = m.get("baseline_cnn")
    if cnn:
        rows.append(("peer: two-head CNN, same stimuli", "—", f"{cnn['recognition']:.1%}, {cnn['position_error_px']:.2f} px"))
    nearest = m.get("baseline_nearest")
    if nearest:
        rows.append(("peer: sliding-window 1-NN, same test images", "—",
                     f"{nearest['free']['recognition']:.1%}, {nearest['free']['position_error_px']:.2f} px"))
    for name, v in (result.variants or {}).items():
        rows.append((f"variant: {name} ({v['epoch']} ep.)", "—",
                     f"{v['free']['recognition']:.1%}, {v['free']['position_error_px']:.2f} px"))
    columns = (f"Where-What Network (§5.8), {', '.join(m['objects'])}", f"dissertation ({d['epochs']} epochs)",
               f"this run ({last['epoch']} epochs)")
    return Summary("Where-What Network", columns, rows)


def validation_summary(config: Config, scores: dict) -> Summary:
    """Each held-out photograph's scores in the three modes, and their mean (:func:`~cortexdev.experiments.wwn.validate`)."""
    title = f"Where-What Network, leave one training photograph out ({config.epochs} epochs, {config.network or 'defaults'})"
    columns = ("held-out photograph", "free: recognition", "free: error", "position given: recognition", "type given: error")
    rows = [
        (name, f"{f['free']['recognition']:.2%}", f"{f['free']['position_error_px']:.3f} px",
         f"{f['position_given']['recognition']:.2%}", f"{f['type_given']['position_error_px']:.3f} px")
        for name, f in {**scores["folds"], "mean": scores["mean"]}.items()
    ]
    return Summary(title, columns, rows)


def write_validation(config: Config, scores: dict, out_dir) -> Path:
    """Write the validation scores, with the settings they were measured at, to ``out_dir/validation.json``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "validation.json"
    settings = {"epochs": config.epochs, "objects": config.objects, "seed": config.seed, "network": config.network}
    path.write_text(json.dumps({**settings, **scores}, indent=1))
    return path
