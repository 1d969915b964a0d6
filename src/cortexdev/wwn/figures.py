"""Figures of §5.8: weights, cumulative response-weighted stimuli, class and entropy maps, curves."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cortexdev.viz import save_weight_grid  # noqa: E402

__all__ = ["class_statistics", "write_figures"]


def class_statistics(counts: np.ndarray):
    """Per neuron: the class with the largest empirical probability (Eq. 5.9) and the normalised entropy.

    ``counts[i, c]`` is how often neuron i fired for class c. Neurons that
    never fired get class -1 and entropy NaN. Entropy is divided by log(n_classes),
    so 0 is a neuron that fires for one class and 1 one that fires for all alike.
    """
    counts = np.asarray(counts, dtype=np.float64)
    total = counts.sum(axis=1, keepdims=True)
    p = np.divide(counts, total, out=np.zeros_like(counts), where=total > 0)
    logp = np.log(p, out=np.zeros_like(p), where=p > 0)
    entropy = -(p * logp).sum(axis=1) / np.log(max(counts.shape[1], 2))
    fired = total[:, 0] > 0
    return np.where(fired, p.argmax(axis=1), -1), np.where(fired, entropy, np.nan)


def write_figures(net, metrics: dict, out: Path) -> dict[str, Path]:
    out = Path(out)
    s, side, n_pos, depth = net.object_size, net.input_size, net.n_positions, net.v2_depth
    paths: dict[str, Path] = {}
    W = net.v2_.bottom_up_.reshape(n_pos * n_pos, depth, s, s)
    crs = net.v2_crs_.reshape(n_pos * n_pos, depth, side, side)
    shared = bool(getattr(net, "v2_shared_", False))
    if shared:  # every position holds its depth's template: one panel a depth
        paths["v2_templates"] = save_weight_grid(
            W[0], out / "v2_templates.png", f"V2-L4 bottom-up weights: the {depth} templates shared by every position "
            "(Figs. 5.10-5.12, one per depth)", depth
        )
    for d in range(depth):
        if not shared:
            paths[f"v2_bottom_up_depth{d + 1}"] = save_weight_grid(
                W[:, d], out / f"v2_bottom_up_depth{d + 1}.png", f"V2-L4 bottom-up weights, depth {d + 1} (Fig. 5.1{d})",
                n_pos,
            )
        paths[f"v2_crs_depth{d + 1}"] = save_weight_grid(
            crs[:, d], out / f"v2_crs_depth{d + 1}.png", f"V2-L4 CRS, depth {d + 1} (Fig. 5.1{3 + d})", n_pos
        )
    pp_rows, pp_cols = net.pp_grid
    paths["pp_top_down"] = save_weight_grid(
        net.pp_.top_down_.reshape(-1, n_pos, n_pos), out / "pp_top_down.png", "PP top-down weights from PM (Fig. 5.16)", pp_cols
    )
    paths["it_top_down"] = save_weight_grid(
        net.it_.top_down_.reshape(-1, 1, net.n_types), out / "it_top_down.png", "IT top-down weights from TM (Fig. 5.17)", net.it_grid[1]
    )
    paths["pp_crs"] = save_weight_grid(net.pp_crs_.reshape(-1, side, side), out / "pp_crs.png", "PP CRS (Fig. 5.20)", pp_cols)
    paths["it_crs"] = save_weight_grid(net.it_crs_.reshape(-1, side, side), out / "it_crs.png", "IT CRS (Fig. 5.21)", net.it_grid[1])

    fig_c, axes_c = plt.subplots(1, 2, figsize=(9, 4.5))
    fig_e, axes_e = plt.subplots(1, 2, figsize=(9, 4.5))
    for k, (name, counts, grid, n_classes) in enumerate(
        (("PP", net.pp_class_counts_, net.pp_grid, n_pos * n_pos), ("IT", net.it_class_counts_, net.it_grid, net.n_types))
    ):
        label, entropy = class_statistics(counts)
        cmap = plt.get_cmap("hsv" if n_classes > 20 else "tab10", n_classes).with_extremes(under="black")
        im = axes_c[k].imshow(label.reshape(grid), cmap=cmap, vmin=0, vmax=n_classes - 1, interpolation="nearest")
        axes_c[k].set_title(f"{name} class map ({'positions' if name == 'PP' else 'types'}; black: never fired)")
        fig_c.colorbar(im, ax=axes_c[k], fraction=0.046)
        im = axes_e[k].imshow(entropy.reshape(grid), cmap="viridis", vmin=0, vmax=1, interpolation="nearest")
        axes_e[k].set_title(f"{name} normalised class entropy")
        fig_e.colorbar(im, ax=axes_e[k], fraction=0.046)
    for fig, name in ((fig_c, "class_maps"), (fig_e, "entropy_maps")):
        for ax in fig.axes[:2]:
            ax.set_axis_off()
        fig.tight_layout()
        paths[name] = out / f"{name}.png"
        fig.savefig(paths[name], dpi=110)
        plt.close(fig)

    epochs = [e["epoch"] for e in metrics["epochs"]]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(epochs, [e["free"]["position_error_px"] for e in metrics["epochs"]], "o-", label="free viewing")
    a.plot(epochs, [e["type_given"]["position_error_px"] for e in metrics["epochs"]], "s-", label="type given (TM imposed)")
    a.axhline(metrics["dissertation"]["position_error_px"], color="grey", ls="--", label="dissertation, 30 epochs")
    a.set(xlabel="epoch", ylabel="mean position error (px)", title="(a) where motor (PM)")
    b.plot(epochs, [100 * e["free"]["recognition"] for e in metrics["epochs"]], "o-", label="free viewing")
    b.plot(epochs, [100 * e["position_given"]["recognition"] for e in metrics["epochs"]], "s-", label="position given (PM imposed)")
    b.axhline(100 * metrics["dissertation"]["recognition"], color="grey", ls="--", label="dissertation, 30 epochs")
    b.set(xlabel="epoch", ylabel="recognition (%)", title="(b) what motor (TM)")
    for ax in (a, b):
        ax.legend()
        ax.grid(alpha=0.3)
    fig.tight_layout()
    paths["performance"] = out / "performance.png"
    fig.savefig(paths["performance"], dpi=110)
    plt.close(fig)
    return paths
