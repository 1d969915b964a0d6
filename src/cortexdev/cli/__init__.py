"""The ``cortexdev`` command line: one subcommand per job, each writing ``--out DIR``.

This module holds the application, the checks and helpers every command shares, and the smaller commands;
:mod:`cortexdev.cli.wwn` the Where-What commands (``demo`` among them) and :mod:`cortexdev.cli.navigation`
the ``navigation`` group.
"""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace

# One BLAS thread: the learners loop over samples and call small BLAS
# kernels, where extra threads only add contention (measured in benchmarks/).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import typer  # noqa: E402
from typer.core import TyperGroup  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn  # noqa: E402
from rich.table import Table  # noqa: E402

console = Console()
errors = Console(stderr=True)


class _OneLineErrors(TyperGroup):
    """Usage errors that click finds (a value out of range, an unknown option) as one line, like :func:`_fail`'s."""

    def main(self, *args, standalone_mode: bool = True, **kwargs):
        if not standalone_mode:
            return super().main(*args, standalone_mode=False, **kwargs)
        try:
            code = super().main(*args, standalone_mode=False, **kwargs)
        except typer.Abort:
            errors.print("Aborted.")
            sys.exit(1)
        except Exception as error:
            # click's (or Typer's vendored click's) usage errors: a message and an exit status
            if not (hasattr(error, "format_message") and hasattr(error, "exit_code")):
                raise
            if type(error).__name__ == "NoArgsIsHelpError" or not hasattr(error, "ctx"):
                error.show()
                sys.exit(error.exit_code)
            param = getattr(error, "param", None)
            name = getattr(error, "option_name", None) or (param.opts[0] if param is not None and param.opts else None)
            message = " ".join(error.format_message().split())
            errors.print(f"Error: {name}: {message}" if name else f"Error: {message}", markup=False, highlight=False,
                         soft_wrap=True)
            sys.exit(error.exit_code)
        sys.exit(code if isinstance(code, int) else 0)


app = typer.Typer(
    help="cortexdev: cortex-inspired developmental learning (in-place neurons, CCIPCA, IHDR, Where-What Networks).",
    no_args_is_help=True,
    add_completion=False,
    cls=_OneLineErrors,
)


def _fail(option: str, message: str):
    """Stop before any work: one line on stderr naming the option, exit status 2 (a usage error)."""
    errors.print(f"Error: {option}: {' '.join(message.split())}", markup=False, highlight=False, soft_wrap=True)
    raise typer.Exit(2)


def _check_out(out: Path | None, option: str = "--out") -> None:
    """``out`` must be a directory or creatable as one, and writable; checked before the work, not after it."""
    if out is None:
        return
    if out.exists() and not out.is_dir():
        _fail(option, f"{out} is a file, not a directory")
    existing = out
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        _fail(option, f"{out} lies under {existing}, which is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        _fail(option, f"cannot write under {existing} (permission denied)")
    # Permission bits do not tell everything (root passes os.access; /proc, a
    # read-only mount or a full disk refuse anyway): make the folder and a file
    # in it, then remove what was made, so a command refused later leaves nothing.
    made = [out, *out.parents[: len(out.parents) - len(existing.parents) - 1]] if not out.exists() else []
    try:
        try:
            out.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=out, prefix=".cortexdev-write-check-"):
                pass
        finally:
            for folder in made:
                if folder.is_dir():
                    folder.rmdir()
    except OSError as error:
        _fail(option, f"cannot write under {out} ({error.strerror or error})")


def _check_objects(spec: str, option: str = "--objects") -> None:
    """Load a folder of objects up front, so that a bad one stops the command before training."""
    if spec in ("paper", "fashion-mnist"):
        return
    from cortexdev.experiments.wwn import load_objects

    try:
        for split in ("train", "test"):  # class sub-folders hold out test instances: every file is read
            load_objects(spec, split=split)
    except ValueError as error:
        _fail(option, str(error))


@contextmanager
def _progress_bar():
    """Progress bars and the ``progress(done, total, description)`` callback that drives them: one bar a stage."""
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=False,
    ) as bar:
        stages: list = []

        def progress(done: int, total: int | None, description: str) -> None:
            if done == 0 or not stages:
                stages.append(bar.add_task(description, total=total))
            bar.update(stages[-1], completed=done, total=total, description=description)

        yield progress


def _show(summary, title: str | None = None) -> None:
    """Print an experiment's :class:`~cortexdev.experiments.summary.Summary`: its table, then its notes."""
    if summary.rows:
        table = Table(title=title or summary.title)
        for i, column in enumerate(summary.columns):
            table.add_column(column, justify="left" if i == 0 else "right")
        for row in summary.rows:
            table.add_row(*row)
        console.print(table)
    for line in summary.notes:
        console.print(line)


def _run(experiment, report, config, out: Path, title: str | None = None, then=None) -> None:
    """``experiment.run(config)`` under a progress bar (then ``then(result, progress)``), ``report.write`` into
    ``out``, and ``report.summary`` printed."""
    _check_out(out)
    with _progress_bar() as progress:
        result = experiment.run(config, progress=progress)
        if then is not None:
            then(result, progress)
    paths = report.write(result, out)
    _show(report.summary(result), title)
    console.print(f"wrote {len(paths)} files to {out}: {', '.join(path.name for path in paths.values())}")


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
    from cortexdev.experiments import filters as experiment
    from cortexdev.experiments import filters_report as report

    config = experiment.Config(n_samples=n_samples, n_neurons=n_neurons, n_keep=n_keep or None, patch_size=patch_size, seed=seed)
    _run(experiment, report, config, out)


# Where a command's independent runs go (cortexdev.experiments.sweep, docs/sweeps.md).
_WORKERS = typer.Option(
    None, min=1, help="Run the independent parts on a local Dask cluster of this many single-threaded worker processes.",
)
_SCHEDULER = typer.Option(None, help="Run the independent parts on the Dask cluster at this scheduler address (tcp://host:8786).")


def _echo(line: str) -> None:
    """A sweep's line (a task's, the dashboard's address) as it is: no rich markup read into brackets, no wrapping."""
    console.print(line, markup=False, highlight=False, soft_wrap=True)


def _check_sweep(workers: int | None, scheduler: str | None) -> None:
    """``--workers`` and ``--scheduler`` exclude each other; checked before the work."""
    if workers is not None and scheduler is not None:
        _fail("--scheduler", f"give --workers or --scheduler, not both (got --workers {workers} and --scheduler {scheduler})")


def _seed_list(text: str, option: str = "--seeds") -> tuple[int, ...]:
    """Comma-separated distinct non-negative integers (empty: none); a bad list stops the command before any work."""
    try:
        seeds = tuple(int(value) for value in text.split(",") if value.strip())
    except ValueError:
        _fail(option, f"expected comma-separated integers (e.g. 0,1,2), got {text!r}")
    if len(set(seeds)) != len(seeds) or any(seed < 0 for seed in seeds):
        _fail(option, f"expected distinct non-negative seeds, got {text!r}")
    return seeds


def _check_sweep_needs(workers: int | None, scheduler: str | None, parts: tuple, what: str) -> None:
    """``--workers``/``--scheduler`` run ``parts``; refused (before any work) where there are none."""
    _check_sweep(workers, scheduler)
    if not parts and (workers is not None or scheduler is not None):
        _fail("--workers" if workers is not None else "--scheduler", f"runs the tasks of {what}; give {what}")


def _given(**values) -> dict:
    """The options given on the command line (None: left to the default of what they configure)."""
    return {name: value for name, value in values.items() if value is not None}


@app.command()
def pathway(
    out: Path = typer.Option(Path("runs/pathway"), help="Output directory."),
    n_filter_samples: int = typer.Option(1_500_000, min=1, help="Whitened patches for V1 filter development."),
    n_filter_neurons: int = typer.Option(512, min=1, help="V1 filters developed."),
    n_filters: int = typer.Option(431, min=1, help="Oldest mature V1 filters kept."),
    environments: int = typer.Option(10, min=1, max=11, help="Environments (background photographs)."),
    sequences: int = typer.Option(11, min=1, help="Object sequences per environment."),
    continual_sequences: int = typer.Option(6, min=1, help="Sequences per environment of the three-class continual set."),
    grid: int = typer.Option(15, min=1, help="Side of the layer-2 grid (15: 225 neurons)."),
    folds: int = typer.Option(10, min=2, help="Folds of the cross-validation and the true-disjoint test."),
    class_set: str = typer.Option(
        "narrow", help="Class set of every evaluation: narrow (footwear vs trousers and dresses), garments (footwear vs the seven garment and bag classes), ten (the ten Fashion-MNIST classes)."
    ),
    compare_class_sets: str = typer.Option(
        "garments", help="Comma-separated further class sets on which Table 4.3 is run too (e.g. garments,ten); empty for none."
    ),
    frame_interval: float = typer.Option(0.5, min=0.01, help="Seconds between the frames of a sequence."),
    scene_seeds: str = typer.Option(
        "", help="Comma-separated further scene seeds (e.g. 1,2,3): Table 4.3 again on new windows of every class set, mean ± std over seeds; empty for none."
    ),
    seed: int = typer.Option(0, help="Random seed."),
    workers: int = _WORKERS,
    scheduler: str = _SCHEDULER,
) -> None:
    """The in-place sensorimotor pathway (chapter 4): Table 4.3, Figs. 4.7, 4.10, 4.11, ablations, continual learning.

    With --workers or --scheduler, the Table 4.3 runs of --scene-seeds are Dask tasks (docs/sweeps.md).
    """
    from dataclasses import replace

    from cortexdev.experiments import pathway as experiment
    from cortexdev.experiments import pathway_report as report
    from cortexdev.pathway.scenes import CLASS_SETS

    others = tuple(name.strip() for name in compare_class_sets.split(",") if name.strip())
    for name in (class_set, *others):
        if name not in CLASS_SETS:
            raise typer.BadParameter(f"unknown class set {name!r}; choose from {', '.join(CLASS_SETS)}")
    try:
        extra_seeds = tuple(int(value) for value in scene_seeds.split(",") if value.strip())
    except ValueError:
        raise typer.BadParameter(f"scene seeds must be comma-separated integers, got {scene_seeds!r}") from None
    base = experiment.Config()
    config = experiment.Config(
        scene=replace(base.scene, n_environments=environments, sequences_per_environment=sequences, frame_interval=frame_interval, seed=seed),
        class_set=class_set,
        compare_class_sets=others,
        scene_seeds=extra_seeds,
        n_filter_samples=n_filter_samples,
        n_filter_neurons=n_filter_neurons,
        n_filters=n_filters,
        grid=(grid, grid),
        n_folds=folds,
        continual_sequences_per_environment=continual_sequences,
        seed=seed,
    )
    _check_sweep(workers, scheduler)
    sweep = SimpleNamespace(run=lambda config, progress: experiment.run(
        config, progress, workers=workers, scheduler=scheduler, echo=console.print))
    _run(sweep, report, config, out)


@app.command()
def trees(
    out: Path = typer.Option(Path("runs/trees"), help="Output directory."),
    n_timing: int = typer.Option(3000, min=10, help="LBIHDR updates timed (Fig. 2.8 analogue)."),
    timing_repeats: int = typer.Option(2, min=1, help="Identical timed runs; the per-update minimum is kept."),
    max_prototypes: int = typer.Option(100_000, min=10, help="Largest tree of the retrieval study (sizes 1k, 3k, 10k, ... up to it)."),
    n_queries: int = typer.Option(200, min=1, help="Single-sample queries timed per size."),
    n_test: int = typer.Option(500, min=1, help="Held-out windows for retrieval accuracy."),
    two_class_dim: int = typer.Option(1000, min=2, help="Dimension of the two-class case."),
    n_train: int = typer.Option(3000, min=10, help="Training samples of the two-class case and the regression stream."),
    seed: int = typer.Option(0, help="Random seed."),
) -> None:
    """IHDR and LBIHDR trees (§2.4): update times, retrieval vs brute-force K-NN, accuracy beside peers."""
    from cortexdev.experiments import trees as experiment
    from cortexdev.experiments import trees_report as report

    sizes = tuple(s for s in (1000, 3000, 10_000, 30_000, 100_000) if s < max_prototypes) + (max_prototypes,)
    config = experiment.Config(n_timing=n_timing, timing_repeats=timing_repeats, sizes=sizes, n_queries=n_queries,
                               n_test=n_test, two_class_dim=two_class_dim, two_class_train=n_train,
                               n_eval=max(100, n_train // 3), seed=seed)
    _run(experiment, report, config, out)


@app.command()
def suite(
    out: Path = typer.Option(Path("runs/suite"), help="Output directory."),
    datasets: str = typer.Option(None, help="Comma-separated data sets: fashion-mnist, mnist, scenes (default: all)."),
    learners: str = typer.Option(
        None, help="Comma-separated learners: pathway, lbihdr, 1-nn, 1-nn reservoir, sgd, mlp, hoeffding (default: all)."),
    n_train: int = typer.Option(None, min=1, help="Training samples per data set, a stratified sample of the shuffle (default: all)."),
    n_test: int = typer.Option(None, min=1, help="Held-out test samples per data set, stratified (default: all)."),
    chunk: int = typer.Option(100, min=1, help="Samples per prequential chunk (predicted, then learned)."),
    class_incremental: bool = typer.Option(True, help="Run the class-incremental study on --incremental-datasets."),
    incremental_datasets: str = typer.Option(
        "fashion-mnist", help="Comma-separated data sets of the class-incremental study, among --datasets."),
    reservoir_capacity: int = typer.Option(
        None, min=1, help="Samples the 1-NN reservoir holds (default: as many as the pathway's prototypes)."),
    river_max_train: int = typer.Option(None, min=1, help="Training samples the river tree learns (default: all)."),
    seed: int = typer.Option(0, help="Random seed."),
    workers: int = _WORKERS,
    scheduler: str = _SCHEDULER,
) -> None:
    """Online benchmark suite: the pathway and its peers on real image streams, prequential, one pass (issue 16).

    With --workers or --scheduler, each data set is one Dask task (docs/sweeps.md).
    """
    from cortexdev.experiments import suite as experiment
    from cortexdev.experiments import suite_report as report

    def names(text: str | None) -> tuple | None:
        return None if text is None else tuple(name.strip() for name in text.split(",") if name.strip())

    _check_sweep(workers, scheduler)
    _check_out(out)
    chosen = {"datasets": names(datasets), "learners": names(learners),
              "incremental_datasets": names(incremental_datasets) if class_incremental else ()}
    config = experiment.Config(**{k: v for k, v in chosen.items() if v is not None}, n_train=n_train, n_test=n_test,
                               chunk=chunk, reservoir_capacity=reservoir_capacity, river_max_train=river_max_train, seed=seed)
    found = experiment.problems(config)
    if found:
        field, message = found[0]
        _fail(f"--{field.replace('_', '-')}", message)
    sweep = SimpleNamespace(run=lambda config, progress: experiment.run(
        config, progress, workers=workers, scheduler=scheduler, echo=console.print))
    _run(sweep, report, config, out)


@app.command()
def teach(
    host: str = typer.Option("127.0.0.1", help="Address to serve on; any but the loopback one requires a token."),
    port: int = typer.Option(8000, min=1, max=65535, help="Port to serve on."),
    state: Path = typer.Option(Path("teach-state"), help="Folder holding each workspace's network and the labels given."),
    token: str = typer.Option(None, help="Token every request must carry (generated and printed when --host is not loopback)."),
    images: Path = typer.Option(None, help="A folder of your own images for the pathway workspace to step through, in file-name order (instead of the simulator's scenes)."),
) -> None:
    """The teaching interface in the browser: label, reward, steer and watch the networks develop (§4.7.3, Fig. 2.12)."""
    _check_out(state, "--state")
    if token is not None and len(token) < 8:
        _fail("--token", f"a token must have at least 8 characters, got {len(token)}")
    try:
        from cortexdev.teach import serve
    except ImportError as error:
        _fail("teach", f"the teaching interface needs FastAPI and uvicorn: pip install -e \".[teach]\" ({error})")
    if images is not None:
        from cortexdev.teach.pathway import image_folder

        try:
            image_folder(images)
        except ValueError as error:
            _fail("--images", str(error))
    serve(host=host, port=port, state_dir=state, token=token, echo=console.print, images=images)

# The Where-What and navigation commands register themselves on ``app`` (their modules need the names above).
from cortexdev.cli import navigation, wwn  # noqa: E402

__all__ = ["app", "navigation", "wwn"]
