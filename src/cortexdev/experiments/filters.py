"""§4.5.1 / Fig. 4.5: develop V1 filters from natural images and measure them.

The dissertation developed 512 neurons from 1 500 000 whitened 16x16 patches
of 13 natural images and kept 431 mature ones. Here the photographs are the
training split of :func:`cortexdev.data.natural_images` (photographs bundled
with scikit-image and scikit-learn).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from cortexdev import io
from cortexdev.data import natural_image_names, natural_images
from cortexdev.layers import InPlaceLayer
from cortexdev.pathway.filters import FilterBank, develop_filters, filter_statistics
from cortexdev.viz import save_weight_grid

__all__ = ["Config", "Result", "run", "write", "DISSERTATION"]

DISSERTATION = {
    "n_neurons": 512,
    "n_samples": 1_500_000,
    "n_images": 13,
    "n_kept": 431,
    "patch_size": 16,
    "figure": "Fig. 4.5: localized, orientation-selective filters (shown, not measured)",
}


@dataclass
class Config:
    """Filter development settings; defaults are the dissertation's sizes."""

    n_neurons: int = 512
    """Neurons developed (a 1 x n grid, top-1 competition, no top-down)."""
    patch_size: int = 16
    """Side of the square patches (receptive field)."""
    n_samples: int = 1_500_000
    """Whitened patches presented, one at a time."""
    n_whitening_samples: int = 50_000
    """Patches used to estimate the PCA whitening matrix (Eq. 4.1)."""
    n_components: int | None = None
    """Whitened dimensions kept; None keeps all but the DC."""
    min_updates: int = 20
    """Neurons with at most this many updates are immature and dropped (t1 of the schedule)."""
    n_keep: int | None = 431
    """Keep the oldest this many mature neurons (the dissertation kept 431); None keeps all mature."""
    split: str = "train"
    """Which natural photographs to draw patches from."""
    seed: int = 0
    """Seeds patch sampling and initial weights."""


@dataclass
class Result:
    config: Config
    bank: FilterBank
    layer: InPlaceLayer
    metrics: dict = field(default_factory=dict)


def run(config: Config = Config(), progress: Callable[[int], None] | None = None) -> Result:
    """Develop the filters and measure orientation selectivity and localisation."""
    images = natural_images(config.split)
    start = time.perf_counter()
    bank, layer = develop_filters(
        images,
        n_neurons=config.n_neurons,
        patch_size=config.patch_size,
        n_samples=config.n_samples,
        n_whitening_samples=config.n_whitening_samples,
        n_components=config.n_components,
        min_updates=config.min_updates,
        n_keep=config.n_keep,
        random_state=config.seed,
        progress=progress,
    )
    seconds = time.perf_counter() - start
    updates = layer.ages_ - 1
    metrics = {
        "config": asdict(config),
        "images": natural_image_names(config.split),
        "n_whitened_dims": int(bank.whitening_.shape[0]),
        "n_mature": int(np.sum(updates > config.min_updates)),
        "n_kept": int(len(bank.weights_)),
        "updates_per_neuron": {
            "min": int(updates.min()),
            "median": float(np.median(updates)),
            "max": int(updates.max()),
        },
        "seconds": seconds,
        "microseconds_per_sample": 1e6 * seconds / config.n_samples,
        "statistics": filter_statistics(bank, random_state=config.seed),
        "dissertation": DISSERTATION,
    }
    return Result(config, bank, layer, metrics)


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
