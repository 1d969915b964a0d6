"""Figures, report.md and the command-line summaries of the navigation experiment (:mod:`cortexdev.experiments.navigation`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cortexdev import io
from cortexdev.experiments.navigation import PROTOCOLS, closed_loop_drivers
from cortexdev.experiments.summary import Summary
from cortexdev.viz import plt

if TYPE_CHECKING:
    from cortexdev.experiments.navigation import Result
    from cortexdev.navigation import convergence

__all__ = ["write", "report", "summary", "collect_summary", "table_figure", "held_out_figure", "convergence_figure",
           "teaching_figure"]


_SPEED_CONTROLS = {"cornering": "cornering: up to 100, slowed for the path's bends ahead, no gas or brake in a turn",
                   "constant": "constant: the recording teacher's target speed"}
"""How the report names each ``Config.speed_control`` (metrics written before it existed: ``constant``)."""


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
    if "teaching" in m:
        paths["teaching"] = _save(teaching_figure(m), out / "teaching_curve.png")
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


def teaching_figure(m: dict):
    """The learning curve of teaching in the closed loop: mean reward on the unseen tracks against teaching frames.

    The agent before teaching and after each round; the teacher's level and the peers fitted on every frame at the
    last round's frames. Pooled over seeds where ``m`` has them (``closed_loop_seeds``), else the one seed's.
    """
    pooled = m.get("closed_loop_seeds")
    if pooled is not None:
        curve, drivers = pooled["teaching_curve"], pooled["drivers"]
        title = f"{pooled['n_tracks']} unseen tracks of seeds {', '.join(map(str, pooled['seeds']))}"
    else:
        curve, drivers = m["teaching"]["curve"], closed_loop_drivers(m["closed_loop"])
        title = f"{len(drivers['agent']['drives'])} unseen tracks, seed {m['config']['seed']}"
    frames = [point["teaching_frames"] for point in curve]
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.plot(frames, [point["mean_reward"] for point in curve], "o-", lw=2, label="agent (LBIHDR)")
    ax.axhline(drivers["teacher"]["mean_reward"], color="k", ls="--", lw=1, label="teacher (no noise)")
    for name, row in drivers.items():
        if name not in ("agent", "teacher"):
            ax.plot(frames[-1], row["mean_reward"], "s", label=f"{name}, every frame")
    ax.set(xlabel="teaching frames learned (beyond the recording)", ylabel="mean reward on unseen tracks",
           title=f"Teaching in the closed loop (DAgger): {title}")
    ax.legend(fontsize=7)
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
            "The covert defaults were chosen on other recordings (seed 1, two folds of six tracks with no turn-round, "
            "four trained and two held out, and 1 frame in 6), by LBIHDR's mean disjoint error: see "
            "`docs/benchmarks.md`. The heading tree's 5 nearest prototypes were chosen driving, on the unseen tracks "
            "of validation seeds (`docs/design-notes.md#heading_neighbors`); on 1 frame in 6, where a held-out frame's "
            "neighbours in time are in the tree, the nearest prototype alone is closer.",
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
                  f"{len(cl['agent']['drives'])} tracks, {c['drive_steps']}-step limit, the teacher's speed control "
                  f"({_SPEED_CONTROLS[c.get('speed_control', 'constant')]}).\n",
                  "| driver | mean reward | tiles visited |", "|---|---|---|",
                  f"| agent (LBIHDR) | {cl['agent']['mean_reward']:.0f} | {cl['agent']['mean_tiles_fraction']:.1%} |"]
        if "agent_literal" in cl:
            lit = cl["agent_literal"]
            lines.append(f"| agent (LBIHDR, literal) | {lit['mean_reward']:.0f} | {lit['mean_tiles_fraction']:.1%} |")
        lines.append(f"| teacher (no noise) | {cl['teacher']['mean_reward']:.0f} | {cl['teacher']['mean_tiles_fraction']:.1%} |")
        for name, row in cl.get("peers", {}).items():
            lines.append(f"| {name}, trained on the same frames | {row['status']} | |" if "status" in row else
                         f"| {name}, trained on the same frames | {row['mean_reward']:.0f} | {row['mean_tiles_fraction']:.1%} |")
        if "teaching" in m:
            lines += ["", f"The agents after {c['teach_rounds']} rounds of teaching in the closed loop (below); the peers "
                          "fitted on the recording and the teaching frames."]
        lines += ["", "Every driver steers with the teacher's gain and speed control; only the heading differs.",
                  "", f"Target of the issue: mean reward >= {cl['target_mean_reward']}.", ""]
        lines += _per_track_table(closed_loop_drivers(cl), [d["track_seed"] for d in cl["agent"]["drives"]])
    if "teaching" in m:
        lines += _teaching_section(m["teaching"], c)
    if "closed_loop_seeds" in m:
        lines += _closed_loop_seeds_section(m["closed_loop_seeds"])
    return "\n".join(lines)


def _per_track_table(drivers: dict, labels: list) -> list[str]:
    """Reward and visited tiles of each driver on each track (``labels``: one a track, in drive order)."""
    lines = ["| track | " + " | ".join(drivers) + " |", "|---|" + "---|" * len(drivers)]
    for i, label in enumerate(labels):
        lines.append(f"| {label} | " + " | ".join(
            f"{row['drives'][i]['reward']:.0f} ({row['drives'][i]['tiles_fraction']:.0%})" for row in drivers.values()) + " |")
    return lines + ["", "Reward (tiles visited) per track.", ""]


def _teaching_section(teaching: dict, c: dict) -> list[str]:
    """Teaching in the closed loop (``navigation drive --teach-rounds``): each round and the learning curve."""
    lines = ["## Teaching in the closed loop (DAgger)\n",
             f"{c['teach_rounds']} round(s) of {c['teach_tracks']} new training track(s) ({c['teach_steps']}-step limit); in "
             f"round i the teacher's heading steers a step with probability {c['teach_beta']}^i, the agent's otherwise; "
             "the teacher also steers wherever the car is off the road (more than "
             f"{c.get('teach_take_over', float('inf')):g} road half-widths from the centreline or turned beyond 90 degrees); "
             "every state reached is labelled with the teacher's heading and boundary types"
             + (", the off-road ones left out," if c.get("teach_off_road", "keep") == "drop" else "")
             + " and learned after the round: the covert level on the round's frames, the heading tree "
             + ("on the round's frames (partial_fit)" if c.get("teach_heading", "incremental") == "incremental" else
                "anew on every frame so far (the aggregate), read through the covert level as the round left it")
             + "; the peers are fitted on the recording and every round's frames. "
             "Figure: `teaching_curve.png`.\n",
             "| round | beta | frames | steps the agent steered | steps off the road (dropped) | heading imposed (of the frames the tree learned) | "
             "teaching drives (reward) | teaching frames so far | mean reward on the unseen tracks |",
             "|---|---|---|---|---|---|---|---|---|"]
    curve = teaching["curve"]
    lines.append(f"| 0 (recording only) | 1 | | | | | | 0 | {curve[0]['mean_reward']:.0f} |")
    for row, point in zip(teaching["rounds"], curve[1:]):
        drives = row["drives"]
        agent_steps, steps = sum(d["agent_steps"] for d in drives), sum(d["steps"] for d in drives)
        off_road, dropped = (sum(d.get(key, 0) for d in drives) for key in ("off_road", "dropped"))
        rewards = ", ".join(f"{d['reward']:.0f}" for d in drives)
        lines.append(f"| {row['round']} | {row['beta']:.3g} | {row['frames']} | {agent_steps / max(steps, 1):.0%} | "
                     f"{off_road} ({dropped}) | {row['imposed'] / max(row['heading_frames'], 1):.0%} | {rewards} | {point['teaching_frames']} | "
                     f"{point['mean_reward']:.0f} |")
    return lines + [""]


def _closed_loop_seeds_section(pooled: dict) -> list[str]:
    """The closed loop over seeds (``navigation drive --seeds``): every unseen track pooled, per driver."""
    drivers = pooled["drivers"]
    lines = [f"## Closed loop over seeds {', '.join(map(str, pooled['seeds']))}: {pooled['n_tracks']} unseen tracks\n",
             "Each seed records its own tracks, trains (and teaches) its own agent and peers, and drives its own unseen "
             "tracks; the tracks of every seed pooled. Reward mean ± std (population std) over the tracks.\n",
             "| driver | mean reward | worst track (seed, track): reward, tiles | tiles visited |", "|---|---|---|---|"]
    for name, row in drivers.items():
        worst = row["worst"]
        lines.append(f"| {name} | {row['mean_reward']:.0f} ± {row['std_reward']:.0f} | {worst['seed']}, "
                     f"{worst['track_seed']}: {worst['reward']:.0f}, {worst['tiles_fraction']:.0%} | "
                     f"{row['mean_tiles_fraction']:.1%} |")
    lines.append("")
    if "teaching_curve" in pooled:
        lines += ["Learning curve pooled over the seeds (mean teaching frames of a seed: mean reward): " + ", ".join(
            f"{point['teaching_frames']:.0f}: {point['mean_reward']:.0f}" for point in pooled["teaching_curve"]) + ".", ""]
    labels = [f"{track['seed']}, {track['track_seed']}" for track in drivers["agent"]["tracks"]]
    return lines + _per_track_table({name: {"drives": row["tracks"]} for name, row in drivers.items()}, labels)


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
    if "teaching" in m:
        curve = m["teaching"]["curve"]
        notes.append("teaching in the closed loop, agent's mean reward on the unseen tracks against teaching frames: "
                     + ", ".join(f"{point['teaching_frames']}: {point['mean_reward']:.0f}" for point in curve))
    if "closed_loop_seeds" in m:
        pooled = m["closed_loop_seeds"]
        notes.append(f"over seeds {', '.join(map(str, pooled['seeds']))} ({pooled['n_tracks']} unseen tracks): " + ", ".join(
            f"{name} {row['mean_reward']:.0f} ± {row['std_reward']:.0f} (worst {row['worst']['reward']:.0f})"
            for name, row in pooled["drivers"].items()))
    columns = ("method", "resubstitution", "1 in 6", "held-out tracks", "test ms/frame")
    return Summary("Table 2.1 on CarRacing: heading RMS error (°)", columns, rows, notes)


def collect_summary(metrics: dict) -> Summary:
    """Each recorded track (``cortexdev.navigation.collect.collect``'s metrics): seed, frames, reward, off-centre RMS."""
    rows = [(row["file"], str(row["track_seed"]), str(row["frames"]), f"{row['reward']:.1f}", f"{row['off_centre_m_rms']:.2f}")
            for row in metrics["tracks"]]
    columns = ("track", "seed", "frames", "reward", "off-centre RMS (m)")
    return Summary("navigation collect", columns, rows, [f"{metrics['frames']} frames recorded"])
