"""Figures: weight grids and curves, written with matplotlib's non-interactive backend."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["weight_grid", "save_weight_grid"]


def weight_grid(images: np.ndarray, n_cols: int | None = None, pad: int = 1) -> np.ndarray:
    """Tile (n, h, w) images into one array, each scaled to [0, 1] on its own, row by row.

    Unfilled cells and the padding are 0.5 (mid grey).
    """
    images = np.asarray(images, dtype=np.float64)
    if images.ndim != 3 or len(images) == 0:
        raise ValueError(f"images must have shape (n, h, w) with n >= 1, got {images.shape}")
    n, h, w = images.shape
    n_cols = n_cols or int(np.ceil(np.sqrt(n)))
    n_rows = int(np.ceil(n / n_cols))
    low = images.min(axis=(1, 2), keepdims=True)
    span = images.max(axis=(1, 2), keepdims=True) - low
    scaled = np.divide(images - low, span, out=np.full_like(images, 0.5), where=span > 0)
    cells = np.full((n_rows * n_cols, h + pad, w + pad), 0.5)
    cells[:n, pad:, pad:] = scaled
    grid = cells.reshape(n_rows, n_cols, h + pad, w + pad).transpose(0, 2, 1, 3)
    grid = grid.reshape(n_rows * (h + pad), n_cols * (w + pad))
    grid = np.pad(grid, ((0, pad), (0, pad)), constant_values=0.5)
    return grid


def save_weight_grid(images: np.ndarray, path, title: str = "", n_cols: int | None = None) -> Path:
    """Write :func:`weight_grid` of ``images`` as a PNG; returns the path."""
    grid = weight_grid(images, n_cols)
    path = Path(path)
    fig, ax = plt.subplots(figsize=(8, 8 * grid.shape[0] / grid.shape[1] + 0.4))
    ax.imshow(grid, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
