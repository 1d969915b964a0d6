"""Figures, report.md and the command-line summary of the V1 filter experiment (:mod:`cortexdev.experiments.filters`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from cortexdev import io
from cortexdev.experiments.summary import Summary
from cortexdev.viz import save_weight_grid

if TYPE_CHECKING:
    from cortexdev.experiments.filters import Result

__all__ = ["write", "report", "summary"]


def write(result: Result, out_dir) -> dict[str, Path]:
    """Write metrics.json, the filter grids (PNG), the filter bank and report.md into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m = result.metrics
    paths = {
        "metrics": out / "metrics.json",
        "filters": save_weight_grid(
            result.bank.pixel_filters(),
            out / "filters.png",
            f"{m['n_kept']} de-whitened filters (Eq. 4.4), oldest top-left",
        ),
        "receptive_fields": save_weight_grid(
            result.bank.receptive_fields(),
            out / "receptive_fields.png",
            f"{m['n_kept']} pixel-space receptive fields, oldest top-left",
        ),
        "bank": out / "filter_bank.safetensors",
        "report": out / "report.md",
    }
    io.save(result.bank, paths["bank"])
    paths["metrics"].write_text(json.dumps(m, indent=2))
    paths["report"].write_text(report(m))
    return paths


def report(m: dict) -> str:
    """report.md: the run beside the dissertation's sizes, and the measured orientation selectivity and localisation."""
    c, d = m["config"], m["dissertation"]
    rows = []
    for view, label in (("dewhitened", "de-whitened feature (Fig. 4.5 view)"), ("receptive_field", "pixel receptive field")):
        s = m["statistics"][view]
        rows.append(
            f"| {label} | {s['fraction_oriented']:.1%} | {s['orientation_index_median']:.2f} "
            f"(null {s['orientation_index_null_median']:.2f}) | {s['fraction_localised']:.1%} | "
            f"{s['spread_px_median']:.2f} (null {s['spread_px_null_median']:.2f}) |"
        )
    return f"""# V1 filter development (§4.5.1, Fig. 4.5)

| | dissertation | this run |
|---|---|---|
| neurons developed | {d['n_neurons']} | {c['n_neurons']} |
| whitened patches presented | {d['n_samples']:,} | {c['n_samples']:,} |
| natural images | {d['n_images']} (Helsinki ICA set) | {len(m['images'])} bundled photographs ({', '.join(m['images'])}) |
| mature neurons (more than {c['min_updates']} updates) | — | {m['n_mature']} |
| neurons kept (the oldest) | {d['n_kept']} | {m['n_kept']} |
| time | — | {m['seconds']:.1f} s ({m['microseconds_per_sample']:.1f} µs per sample) |

The dissertation shows the filters (Fig. 4.5) and calls them localised and
orientation selective; here that is measured. A filter counts as oriented when
its orientation-selectivity index (orientation energy of its Fourier power)
exceeds the {m['statistics']['null_percentile']:.0f}th percentile of random filters with the same
whitening, and as localised when its energy spread is below their
{100 - m['statistics']['null_percentile']:.0f}th percentile.

| view | oriented | median index (null) | localised | median spread px (null) |
|---|---|---|---|---|
{chr(10).join(rows)}

Figures: `filters.png` (de-whitened, Eq. 4.4, ordered by age as Fig. 4.5),
`receptive_fields.png`. The filter bank is saved in `filter_bank.safetensors`
(load with `cortexdev.io.load`).

Stand-in data: the dissertation's 13 Helsinki natural images are not bundled
here; the photographs above are.
"""


def summary(result: Result) -> Summary:
    """Sizes beside the dissertation's, then the oriented and localised fractions in both views, and the time."""
    m = result.metrics
    c, d = m["config"], m["dissertation"]
    rows = [
        ("neurons", str(d["n_neurons"]), str(c["n_neurons"])),
        ("whitened patches", f"{d['n_samples']:,}", f"{c['n_samples']:,}"),
        ("mature neurons (> t1 updates)", "—", str(m["n_mature"])),
        ("neurons kept (oldest)", str(d["n_kept"]), str(m["n_kept"])),
    ]
    for view, label in (("dewhitened", "de-whitened"), ("receptive_field", "receptive field")):
        s = m["statistics"][view]
        rows.append((f"oriented ({label})", "shown, not measured", f"{s['fraction_oriented']:.1%}"))
        rows.append((f"localised ({label})", "shown, not measured", f"{s['fraction_localised']:.1%}"))
    rows.append(("time", "—", f"{m['seconds']:.1f} s ({m['microseconds_per_sample']:.1f} µs/sample)"))
    return Summary("V1 filters", ("V1 filter development (§4.5.1)", "dissertation", "this run"), rows)
