"""Figures, report.md and the command-line summaries of the navigation experiment (:mod:`cortexdev.experiments.navigation`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cortexdev import io
from cortexdev.experiments.navigation import PROTOCOLS
from cortexdev.experiments.summary import Summary
from cortexdev.viz import plt

if TYPE_CHECKING:
    from cortexdev.experiments.navigation import Result
    from cortexdev.navigation import convergence

__all__ = ["write", "report", "summary", "collect_summary", "table_figure", "held_out_figure", "convergence_figure"]


def write(result: Result, out_dir) -> dict[str, Path]:
    """metrics.json, report.md, figures (PNG) and the trained agent (safetensors) into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m = result.metrics
    paths = {"metrics": out / "metrics.json", "report": out / "report.md"}
    paths["metrics"].write_text(json.dumps(m, indent=2))
    if result.agent is not None:
        paths["agent"] = out / "agent.safetensors"
        io.save(result.agent, paths["agent"])
    if "table_2_1" in m:
        paths["table"] = _save(table_figure(m["table_2_1"]), out / "table_2_1.png")
    if result.held_out:
        paths["held_out"] = _save(held_out_figure(result.held_out), out / "held_out_headings.png")
    if result.convergence is not None:
        paths["convergence"] = _save(convergence_figure(result.convergence), out / "convergence.png")
    paths["report"].write_text(report(m))
    return paths


def table_figure(t: dict):
    """Table 2.1 as bars: each method's heading RMS error under the three protocols."""
    fig, ax = plt.subplots(figsize=(8, 4))
    methods = [k for k, v in t["resubstitution"]["methods"].items() if "rms_deg" in v]
    width = 0.8 / len(methods)
    for j, method in enumerate(methods):
        values = [t[p]["methods"][method]["rms_deg"] for p in PROTOCOLS]
        ax.bar(np.arange(len(PROTOCOLS)) + j * width, values, width, label=method)
    ax.set_xticks(np.arange(len(PROTOCOLS)) + 0.4 - width / 2, ["resubstitution", "1 in 6", "held-out tracks"])
    ax.set_ylabel("heading RMS error (°)")
    ax.set_title("Table 2.1 on CarRacing")
    ax.legend()
    return fig


def held_out_figure(held_out: dict):
    """The teacher's heading on the held-out tracks and every model's prediction of it."""
    fig, ax = plt.subplots(figsize=(10, 3.5))
    for name, values in held_out.items():
        ax.plot(np.degrees(values), lw=2 if name == "truth" else 0.8, label=name, color="k" if name == "truth" else None)
    ax.set_xlabel("held-out frame")
    ax.set_ylabel("heading (°)")
    ax.legend(fontsize=7)
    return fig


def convergence_figure(c: convergence.Result):
    """Figs. 2.9-2.11a: Q-values against visits, top-1 and top-5, and the Boltzmann ranges of the first visits."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.5))
    axes[0].plot(np.arange(len(c.top1_trace.q_values)), c.top1_trace.q_values)
    axes[0].set(title="Fig. 2.9: top-1, one image", xlabel="visit", ylabel="Q")
    axes[1].plot(c.topk_trace.q_values)
    axes[1].set(title="Fig. 2.10: top-5, 50 images x 20", xlabel="update", ylabel="Q")
    cumulative = np.cumsum(c.topk_trace.probabilities[:12], axis=1)
    for a in range(cumulative.shape[1]):
        axes[2].plot(np.arange(1, len(cumulative) + 1), cumulative[:, a])
    axes[2].plot(np.arange(1, len(cumulative) + 1), c.topk_trace.draws[:12], "+k")
    axes[2].set(title="Fig. 2.11a: Boltzmann ranges", xlabel="visit", ylabel="cumulative p")
    axes[0].legend([f"a{i + 1}" for i in range(c.top1_trace.q_values.shape[1])], fontsize=7)
    return fig


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def report(m: dict) -> str:
    """report.md: Table 2.1 with its peers, the covert behaviour, the convergence runs and the closed loop."""
    c, d = m["config"], m["dissertation"]["table_2_1"]
    lines = ["# Vision-based navigation on CarRacing (chapter 2)\n",
             f"{m['frames']} recorded frames: {c['n_tracks']} seeded tracks x {c['n_steps']} steps, the teacher "
             f"with steering noise {c['noise_std']}, seed {c['seed']}; run time {m['seconds']:.0f} s.\n"]
    if "table_2_1" in m:
        t = m["table_2_1"]
        lines += ["## Table 2.1: heading RMS error (°, Eq. 2.14) and test time per frame\n",
                  "| method | resubstitution | 1 in 6 held out | held-out tracks | test ms/frame | dissertation (resub. / disjoint / ms) |",
                  "|---|---|---|---|---|---|"]
        for method, row in t["resubstitution"]["methods"].items():
            if "rms_deg" not in row:
                lines.append(f"| {method} | {row['status']} | | | | |")
                continue
            ref = d.get(method)
            ref_text = f"{ref['resubstitution_deg']}° / {ref['disjoint_deg']}° / {ref['test_ms']}" if ref else "—"
            values = " | ".join(f"{t[p]['methods'][method]['rms_deg']:.2f}" for p in PROTOCOLS)
            lines.append(f"| {method} | {values} | {row['test_ms_per_frame']:.2f} | {ref_text} |")
        lines += ["", "Heading spread (std of the teacher's heading over the test frames): " + ", ".join(
            f"{p} {t[p]['heading_std_deg']:.1f}°" for p in PROTOCOLS) + ".", "",
            f"Covert behaviour (largest-Q boundary type of the nearest state vs ground truth, "
            f"{c.get('n_types', 5)} types per window, test frames): " + ", ".join(
            f"{p} {t[p]['covert']['accuracy']:.1%} (majority type {t[p]['covert']['majority_rate']:.1%})"
            for p in PROTOCOLS) + ".", "",
            f"The agent's covert level learns {c.get('n_types', 5)} boundary types per window, the training "
            f"tracks {c['covert_epochs']} time(s) over; it reads "
            f"each window as the mean boundary type of its {c['attend_neighbors']} nearest state(s), merges "
            f"heading-tree inputs closer than {c['heading_merge_threshold']} (step 8), and answers with the mean heading of the heading tree's {c['heading_neighbors']} nearest prototype(s). "
            "The rows \"..., literal\" are the dissertation's agent on the same frames: five types, one covert epoch, the middle "
            "of the nearest state's range, every frame a heading prototype, the nearest prototype's heading. "
            "The defaults were chosen on other recordings (seed 1, two folds of six tracks with no turn-round, "
            "four trained and two held out, and 1 frame in 6), by LBIHDR's mean disjoint error: see "
            "`docs/benchmarks.md`.",
            "",
            "The rows \"linear (ridge) on ... road vector\" fit a ridge regression to exactly what the heading "
            "trees read (a covert level's six attended locations and the path): set beside the tree rows of the same "
            "covert level, they separate what the tree loses from what reading each window through boundary types "
            "loses; the ridge and CNN on the view see the edges unquantised.",
            "",
            "The agent's test time covers the six window queries and the heading tree, one frame at a time.",
            "The dissertation's disjoint test is the 1-in-6 protocol. Its 4000 frames at 4 Hz from one "
            "vehicle and its heading labels are not comparable one to one with CarRacing's teacher heading; "
            "the held-out-tracks column is the honest generalisation test.", ""]
    if "seeds" in m:
        lines += _seeds_section(m["seeds"])
    if "convergence" in m:
        v = m["convergence"]
        lines += ["## Figs. 2.9-2.11: visits to converge\n",
                  f"top-1: {v['top1_visits_mean']:.1f} visits (dissertation about 17); top-5: {v['topk_visits_mean']:.1f} "
                  f"(about 5); speed-up {v['speedup']:.1f}x. Figure: `convergence.png`.", ""]
    if "closed_loop" in m:
        cl = m["closed_loop"]
        lines += ["## Closed loop on unseen tracks\n",
                  f"{len(cl['agent']['drives'])} tracks, {c['drive_steps']}-step limit, the teacher's speed control.\n",
                  "| driver | mean reward | tiles visited |", "|---|---|---|",
                  f"| agent (LBIHDR) | {cl['agent']['mean_reward']:.0f} | {cl['agent']['mean_tiles_fraction']:.1%} |"]
        if "agent_literal" in cl:
            lit = cl["agent_literal"]
            lines.append(f"| agent (LBIHDR, literal) | {lit['mean_reward']:.0f} | {lit['mean_tiles_fraction']:.1%} |")
        lines.append(f"| teacher (no noise) | {cl['teacher']['mean_reward']:.0f} | {cl['teacher']['mean_tiles_fraction']:.1%} |")
        for name, row in cl.get("peers", {}).items():
            lines.append(f"| {name}, trained on the same frames | {row['status']} | |" if "status" in row else
                         f"| {name}, trained on the same frames | {row['mean_reward']:.0f} | {row['mean_tiles_fraction']:.1%} |")
        lines += ["", "Every driver steers with the teacher's gain and speed control; only the heading differs.",
                  "", f"Target of the issue: mean reward >= {cl['target_mean_reward']}.", ""]
    return "\n".join(lines)


def _mean_std(entry: dict) -> str:
    return f"{entry['mean']:.2f} ± {entry['std']:.2f}"


def _seeds_section(runs: dict) -> list[str]:
    """Table 2.1 over seeds (``navigation table --seeds``): mean ± std (numpy.std) of each method's RMS error."""
    lines = [f"## Table 2.1 over seeds {', '.join(map(str, runs['seeds']))}\n",
             "Each seed seeds the recorded tracks, the agents and the peers; the table above is the first seed's. "
             "Heading RMS error (°), mean ± std over seeds (population std).\n",
             "| method | resubstitution | 1 in 6 held out | held-out tracks |", "|---|---|---|---|"]
    for method, protocols in runs["rms_deg"].items():
        lines.append(f"| {method} | " + " | ".join(_mean_std(protocols[p]) for p in PROTOCOLS) + " |")
    return lines + [""]


def summary(result: Result) -> Summary:
    """Table 2.1 (when computed) and the dissertation's figures under it; the closed loop's rewards (when driven)."""
    m = result.metrics
    rows, notes = [], []
    if "table_2_1" in m:
        t = m["table_2_1"]
        for method, row in t["resubstitution"]["methods"].items():
            if "rms_deg" not in row:
                rows.append((method, row["status"][:60], "", "", ""))
                continue
            rows.append((method, *(f"{t[p]['methods'][method]['rms_deg']:.2f}" for p in PROTOCOLS),
                         f"{row['test_ms_per_frame']:.2f}"))
        if "seeds" in m:
            runs = m["seeds"]
            rows += [(f"{method}, {len(runs['seeds'])} seeds (mean ± std)", *(_mean_std(protocols[p]) for p in PROTOCOLS), "")
                     for method, protocols in runs["rms_deg"].items()]
        notes.append("dissertation: IHDR 0.252° / 1.165° / 22.4 ms; LBIHDR 0° / 0.683° / 12.8 ms")
    if "closed_loop" in m:
        cl = m["closed_loop"]
        notes.append(
            f"closed loop on {len(cl['agent']['drives'])} unseen tracks: agent reward "
            f"{cl['agent']['mean_reward']:.0f} ({cl['agent']['mean_tiles_fraction']:.1%} tiles), teacher "
            f"{cl['teacher']['mean_reward']:.0f} ({cl['teacher']['mean_tiles_fraction']:.1%} tiles)"
            + "".join(f", {name} " + (row["status"] if "status" in row else
                                       f"{row['mean_reward']:.0f} ({row['mean_tiles_fraction']:.1%} tiles)")
                      for name, row in cl.get("peers", {}).items())
            + (f", literal agent {cl['agent_literal']['mean_reward']:.0f}" if "agent_literal" in cl else "")
        )
    columns = ("method", "resubstitution", "1 in 6", "held-out tracks", "test ms/frame")
    return Summary("Table 2.1 on CarRacing: heading RMS error (°)", columns, rows, notes)


def collect_summary(metrics: dict) -> Summary:
    """Each recorded track (``cortexdev.navigation.collect.collect``'s metrics): seed, frames, reward, off-centre RMS."""
    rows = [(row["file"], str(row["track_seed"]), str(row["frames"]), f"{row['reward']:.1f}", f"{row['off_centre_m_rms']:.2f}")
            for row in metrics["tracks"]]
    columns = ("track", "seed", "frames", "reward", "off-centre RMS (m)")
    return Summary("navigation collect", columns, rows, [f"{metrics['frames']} frames recorded"])
