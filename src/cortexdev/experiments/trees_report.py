"""Figures, report.md and the command-line summary of the tree experiment (:mod:`cortexdev.experiments.trees`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cortexdev.experiments.summary import Summary
from cortexdev.viz import plt

if TYPE_CHECKING:
    from cortexdev.experiments.trees import Result

__all__ = ["write", "report", "summary", "update_times_figure", "retrieval_figure"]


def write(result: Result, out_dir) -> dict[str, Path]:
    """Write metrics.json, update_times.png, retrieval.png and report.md into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m = result.metrics
    paths = {"metrics": out / "metrics.json", "update_times": out / "update_times.png",
             "retrieval": out / "retrieval.png", "report": out / "report.md"}
    _save(update_times_figure(result.traces, m["update_times"]), paths["update_times"])
    _save(retrieval_figure(m["retrieval"]), paths["retrieval"])
    paths["metrics"].write_text(json.dumps(m, indent=2))
    paths["report"].write_text(report(m))
    return paths


def update_times_figure(traces: dict, timing: dict):
    """Fig. 2.8 analogue: every update's time, balance steps and redistributions marked, and the median."""
    fig, ax = plt.subplots(figsize=(10, 4))
    ms = 1e3 * traces["seconds"]
    ax.plot(np.arange(len(ms)), ms, lw=0.5, color="0.3", label="update")
    for key, colour, label in (("balance", "tab:orange", "balance step (k-means / build)"),
                               ("redistribute", "tab:red", "redistribution (spawn)")):
        at = np.flatnonzero(traces[key])
        ax.scatter(at, ms[at], s=12, color=colour, label=label, zorder=3)
    ax.axhline(timing["median_ms"], color="tab:blue", ls="--", lw=1, label="median")
    ax.set_yscale("log")
    ax.set_xlabel("sample")
    ax.set_ylabel("update time (ms)")
    ax.set_title(f"LBIHDR updates, {timing['input_dim']}-d windows (Fig. 2.8 analogue)")
    ax.legend(fontsize=8, loc="upper left")
    return fig


def retrieval_figure(rows: list[dict]):
    """Single-query time of LBIHDR and of brute-force K-NN against the number of prototypes."""
    fig, ax = plt.subplots(figsize=(6, 4))
    sizes = [row["n_prototypes"] for row in rows]
    ax.plot(sizes, [row["lbihdr_query_ms"] for row in rows], "o-", label="LBIHDR (k-best, n_active=1)")
    ax.plot(sizes, [row["knn_brute_query_ms"] for row in rows], "s-", label="KNeighborsClassifier brute")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("prototypes")
    ax.set_ylabel("time per single query (ms)")
    ax.set_title("Retrieval at 4 800-d")
    ax.legend(fontsize=8)
    return fig


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(m: dict) -> str:
    """report.md: update times, retrieval beside brute-force K-NN, accuracy beside peers."""
    u, d = m["update_times"], m["dissertation"]
    retrieval_rows = "\n".join(
        f"| {r['n_prototypes']:,} | {r['depth']} | {r['lbihdr_query_ms']:.3f} | {r['knn_brute_query_ms']:.2f} | "
        f"{r['speedup']:.1f}x | {r['lbihdr_accuracy']:.3f} | {r['knn_accuracy']:.3f} | {r['agreement']:.3f} |"
        for r in m["retrieval"]
    )
    accuracy_rows = []
    for task, entry in m["accuracy"].items():
        for name, row in entry["methods"].items():
            accuracy_rows.append(f"| {task} ({entry['n_features']}-d, {entry['metric']}) | {name} | "
                                 f"{row['score']:.4f} | {row['train_seconds']:.2f} |")
    growth = m["retrieval_growth"]
    growth_line = (f"Query time grows {growth['ms_per_decade']:.3f} ms per tenfold more prototypes "
                   f"({growth['time_ratio_last_first']:.2f}x time for {growth['size_ratio_last_first']:.0f}x prototypes)."
                   if growth else "")
    return f"""# IHDR and LBIHDR trees (§2.4, §2.7.1, Table 2.1)

Windows: {m['update_times']['input_dim']}-d colour crops ({m['config']['window_width']}x{m['config']['window_height']}x3) of
{', '.join(m['data']['windows_from'])}, one class per photograph; {m['data']['stand_in']}.

## Learning time (Fig. 2.8 analogue, `update_times.png`)

| | dissertation | this run |
|---|---|---|
| update rate | {d['update_rate_hz']} | {u['update_rate_hz']:.0f} Hz (median {u['median_ms']:.2f} ms; mean rate {u['mean_rate_hz']:.0f} Hz) |
| slowest update | peaks at balancing and redistribution | {u['max_ms']:.1f} ms = {u['max_over_median']:.1f}x the median |
| balance steps | multiple steps from half maturity | {u['balance_steps']} (median {u['balance_median_ms'] or 0:.1f} ms, max {u['balance_max_ms'] or 0:.1f} ms) |
| redistributions | at maturity | {u['redistributions']} (median {u['redistribution_median_ms'] or 0:.1f} ms, max {u['redistribution_max_ms'] or 0:.1f} ms) |

{u['n_updates']} updates, per-update minimum over {m['config']['timing_repeats']} identical runs
(single runs: max/median {', '.join(f'{r:.1f}' for r in u['max_over_median_single_run'])}).

## Retrieval (Table 2.1's test time, `retrieval.png`)

Dissertation: {d['query_ms']['LBIHDR']} ms (LBIHDR), {d['query_ms']['IHDR']} ms (IHDR) per query.

| prototypes | depth | LBIHDR ms/query | brute K-NN ms/query | speed-up | LBIHDR 1-NN acc. | K-NN acc. | agreement |
|---|---|---|---|---|---|---|---|
{retrieval_rows}

{growth_line}

## Accuracy beside peers

| task | method | score | train s |
|---|---|---|---|
{chr(10).join(accuracy_rows)}

Table 2.1's heading errors (IHDR {d['heading_rms_deg']['IHDR']}, LBIHDR {d['heading_rms_deg']['LBIHDR']} degrees,
resubstitution / disjoint) are measured on CarRacing by `cortexdev navigation table`; Table 4.3's IHDR
column by `cortexdev pathway`.
"""


def summary(result: Result) -> Summary:
    """Update rate and peaks, query time at each tree size, and every method's score on the three tasks."""
    m = result.metrics
    u, d = m["update_times"], m["dissertation"]
    rows = [
        ("update rate (median)", "3-4 Hz", f"{u['update_rate_hz']:.0f} Hz"),
        ("slowest / median update", "peaks", f"{u['max_over_median']:.1f}x"),
    ]
    for row in m["retrieval"]:
        rows.append((f"query, {row['n_prototypes']:,} prototypes", f"{d['query_ms']['LBIHDR']} ms",
                     f"{row['lbihdr_query_ms']:.3f} ms ({row['speedup']:.0f}x brute K-NN)"))
    for task, entry in m["accuracy"].items():
        scores = ", ".join(f"{name} {row['score']:.3f}" for name, row in entry["methods"].items())
        rows.append((f"{task} {entry['metric']}", "—", scores))
    return Summary("IHDR / LBIHDR trees", ("measure", "dissertation", "this run"), rows)
