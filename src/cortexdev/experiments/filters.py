"""§4.5.1 / Fig. 4.5: develop V1 filters from natural images and measure them.

The dissertation developed 512 neurons from 1 500 000 whitened 16x16 patches
of 13 natural images and kept 431 mature ones. Here the photographs are the
training split of :func:`cortexdev.data.natural_images` (photographs bundled
with scikit-image and scikit-learn). Figures, report.md and the command-line
summary are :mod:`cortexdev.experiments.filters_report`'s.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from cortexdev.data import natural_image_names, natural_images
from cortexdev.experiments.summary import Progress
from cortexdev.layers import InPlaceLayer
from cortexdev.pathway.filters import FilterBank, develop_filters, filter_statistics

__all__ = ["Config", "Result", "run", "DISSERTATION"]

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
    """Keep the oldest this many mature neurons (the dissertation's 431); None keeps all mature."""
    split: str = "train"
    """Which natural photographs to draw patches from."""
    seed: int = 0
    """Seeds patch sampling and initial weights."""


@dataclass
class Result:
    """What :func:`run` returns."""

    config: Config
    bank: FilterBank
    """The kept filters with their whitening (saved as filter_bank.safetensors)."""
    layer: InPlaceLayer
    """The developed layer, every neuron."""
    metrics: dict = field(default_factory=dict)
    """The content of metrics.json."""


def run(config: Config = Config(), progress: Progress | None = None) -> Result:
    """Develop the filters and measure orientation selectivity and localisation.

    ``progress(done, total, description)`` is called as patches are presented (see
    :mod:`cortexdev.experiments.summary`).
    """
    description = "developing V1 filters"
    if progress is not None:
        progress(0, config.n_samples, description)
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
        progress=None if progress is None else (lambda done: progress(done, config.n_samples, description)),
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
