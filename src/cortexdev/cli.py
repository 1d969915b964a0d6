"""The ``cortexdev`` command line: one subcommand per job, each writing ``--out DIR``."""

from __future__ import annotations

import os
from pathlib import Path

# One BLAS thread: the learners loop over samples and call small BLAS
# kernels, where extra threads only add contention (measured in benchmarks/).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import typer  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn  # noqa: E402
from rich.table import Table  # noqa: E402

app = typer.Typer(
    help="cortexdev: cortex-inspired developmental learning (in-place neurons, CCIPCA, IHDR, Where-What Networks).",
    no_args_is_help=True,
    add_completion=False,
)
console = Console()


def _progress() -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=False,
    )


def _run_filters(config, out: Path, title: str) -> None:
    from cortexdev.experiments import filters as experiment

    with _progress() as progress:
        task = progress.add_task("developing V1 filters", total=config.n_samples)
        result = experiment.run(config, progress=lambda done: progress.update(task, completed=done))
    paths = experiment.write(result, out)
    m = result.metrics
    table = Table(title=title)
    table.add_column("V1 filter development (§4.5.1)")
    table.add_column("dissertation", justify="right")
    table.add_column("this run", justify="right")
    d = m["dissertation"]
    table.add_row("neurons", str(d["n_neurons"]), str(config.n_neurons))
    table.add_row("whitened patches", f"{d['n_samples']:,}", f"{config.n_samples:,}")
    table.add_row("mature neurons (> t1 updates)", "—", str(m["n_mature"]))
    table.add_row("neurons kept (oldest)", str(d["n_kept"]), str(m["n_kept"]))
    for view, label in (("dewhitened", "de-whitened"), ("receptive_field", "receptive field")):
        s = m["statistics"][view]
        table.add_row(f"oriented ({label})", "shown, not measured", f"{s['fraction_oriented']:.1%}")
        table.add_row(f"localised ({label})", "shown, not measured", f"{s['fraction_localised']:.1%}")
    table.add_row("time", "—", f"{m['seconds']:.1f} s ({m['microseconds_per_sample']:.1f} µs/sample)")
    console.print(table)
    console.print(f"wrote {', '.join(str(p) for p in paths.values())}")


@app.command()
def filters(
    out: Path = typer.Option(Path("runs/filters"), help="Output directory."),
    n_samples: int = typer.Option(1_500_000, min=1, help="Whitened patches presented."),
    n_neurons: int = typer.Option(512, min=1, help="Neurons developed."),
    n_keep: int = typer.Option(431, min=0, help="Oldest mature neurons kept (0: keep all mature)."),
    patch_size: int = typer.Option(16, min=2, help="Side of the square patches."),
    seed: int = typer.Option(0, help="Random seed."),
) -> None:
    """Develop V1 orientation-selective filters from natural images (§4.5.1, Fig. 4.5)."""
    from cortexdev.experiments.filters import Config

    config = Config(n_samples=n_samples, n_neurons=n_neurons, n_keep=n_keep or None, patch_size=patch_size, seed=seed)
    _run_filters(config, out, "V1 filters")


def _run_wwn(config, out: Path, title: str) -> None:
    from cortexdev.experiments import wwn as experiment

    with _progress() as progress:
        task = progress.add_task("Where-What Network epochs", total=config.epochs)

        def step(epoch, row):
            free = row["free"]
            progress.update(
                task, completed=epoch,
                description=f"epoch {epoch}: {free['recognition']:.1%} recognised, {free['position_error_px']:.2f} px",
            )

        result = experiment.run(config, progress=step)
    paths = experiment.write(result, out)
    m, d = result.metrics, result.metrics["dissertation"]
    last = m["epochs"][-1]
    table = Table(title=title)
    table.add_column(f"Where-What Network (§5.8), {', '.join(m['objects'])}")
    table.add_column(f"dissertation ({d['epochs']} epochs)", justify="right")
    table.add_column(f"this run ({last['epoch']} epochs)", justify="right")
    table.add_row("free viewing: recognition", f"{d['recognition']:.0%}", f"{last['free']['recognition']:.1%}")
    table.add_row("free viewing: position error", f"{d['position_error_px']} px", f"{last['free']['position_error_px']:.2f} px")
    table.add_row("position given: recognition", "—", f"{last['position_given']['recognition']:.1%}")
    table.add_row("type given: position error", "—", f"{last['type_given']['position_error_px']:.2f} px")
    table.add_row("training speed", "—", f"{m['train_iterations_per_second']:.0f} iterations/s")
    console.print(table)
    console.print(f"wrote {len(paths)} files to {out} (metrics.json, report.md, figures, network.safetensors)")


@app.command()
def wwn(
    out: Path = typer.Option(Path("runs/wwn"), help="Output directory."),
    epochs: int = typer.Option(30, min=1, help="Training epochs (each: every object at every position once)."),
    objects: str = typer.Option("paper", help="'paper', 'fashion-mnist' or a folder of object images."),
    masks: bool = typer.Option(False, help="Paste objects through their masks (background shows around them)."),
    seed: int = typer.Option(0, help="Random seed."),
) -> None:
    """Where-What Network: attention and recognition in natural backgrounds (§5.8)."""
    from cortexdev.experiments.wwn import Config

    _run_wwn(Config(epochs=epochs, objects=objects, masks=masks, seed=seed), out, "Where-What Network")


@app.command()
def demo(
    out: Path = typer.Option(Path("runs/demo"), help="Output directory."),
    epochs: int = typer.Option(10, min=1, help="Training epochs."),
    seed: int = typer.Option(0, help="Random seed."),
) -> None:
    """The main job on bundled data, in about a minute: the Where-What Network on the paper task (§5.8)."""
    from cortexdev.experiments.wwn import Config

    _run_wwn(Config(epochs=epochs, seed=seed), out, "cortexdev demo")


def main() -> None:  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    app()
