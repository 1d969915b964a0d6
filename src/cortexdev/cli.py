"""The ``cortexdev`` command line: one subcommand per job, each writing ``--out DIR``."""

from __future__ import annotations

import os
import re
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


def _run_wwn(config, out: Path, title: str | None = None, variant_epochs: int = 0, seeds: tuple = (),
             workers: int | None = None, scheduler: str | None = None) -> None:
    """The Where-What experiment (once per seed of ``seeds`` as sweep tasks, when given), then each literal
    variant for ``variant_epochs`` epochs (0: none) at the first seed."""
    from dataclasses import replace

    from cortexdev.experiments import wwn as experiment
    from cortexdev.experiments import wwn_report as report

    def variants(result, progress) -> None:
        result.variants = experiment.run_variants(result.config, variant_epochs, progress)

    job = experiment
    if seeds:
        config = replace(config, seed=seeds[0])
        job = SimpleNamespace(run=lambda config, progress: experiment.run_seeds(
            config, list(seeds), out, progress, workers=workers, scheduler=scheduler, echo=_echo))
    _run(job, report, config, out, title, then=variants if variant_epochs else None)


# WhereWhatNetwork parameters that `wwn` and `wwn-validate` both take (None: the network's default).
_SURROUND_SIGMA = typer.Option(None, min=0.0, help="The network's surround_sigma (default: the network's default).")
_RECRUIT_BELOW = typer.Option(None, min=0.0, max=1.0, help="The network's recruit_below (default: the network's default).")
_PREMOTOR_RECRUIT_BELOW = typer.Option(
    None, min=0.0, max=1.0, help="The network's premotor_recruit_below (default: the network's default).",
)
_TYPE_GATE = typer.Option(None, min=0.0, max=1.0, help="The network's type_gate (0: off; default: the network's default).")
_PP_FEEDBACK_GAIN = typer.Option(
    None, min=0.0, max=1.0, help="The network's pp_feedback_gain (1: Eq. 5.3 as written; default: the network's default).",
)
_IT_INPUT = typer.Option(None, help="The network's it_input: 'pooled' or 'v2' (Eq. 5.3; default: the network's default).")
_V2_SHARED = typer.Option(
    None, "--v2-shared/--no-v2-shared",
    help="The network's v2_shared: V2's templates shared by every position (default: the network's default).",
)
_PULVINAR_RADIUS = typer.Option(
    None, min=0, help="The network's pulvinar_radius: the training window of positions around the object's "
                      "(1: Eq. 5.1's 3 x 3; default: the network's default).",
)
_IT_SEARCH = typer.Option(
    None, min=1, help="The network's it_search: V2's candidate positions that IT's match chooses the attended window "
                      "among at test time (1: V2's winner; default: the network's default).",
)
_IT_SEARCH_BELOW = typer.Option(
    None, min=0.0, max=1.0, help="The network's it_search_below: IT searches where its best match to V2's window is "
                                 "below this (1: always; default: the network's default).",
)
_IT_SEARCH_V2_WEIGHT = typer.Option(
    None, min=0.0, max=1.0, help="The network's it_search_v2_weight: V2's share beside IT's match in the score of a "
                                 "place IT's search weighs (0: IT's match alone; default: the network's default).",
)
_IT_STANDARDIZE = typer.Option(
    None, "--it-standardize/--no-it-standardize",
    help="The network's it_standardize: IT reads each V1 code standardised by the moments of the codes it has seen "
         "(default: the network's default).",
)
_INSTANCES = typer.Option(None, min=1, max=6000, help="With --objects fashion-mnist: training instances per class, "
                                                        "at most the 6 000 of its training split (default: all).")
_IT_GRID = typer.Option(
    None, help="The network's it_grid, IT's neurons as ROWSxCOLUMNS (20x20: the dissertation's; default: the network's "
               "default).",
)
_IT_K = typer.Option(None, min=1, help="The network's it_k (1: top-1 IT at test time; default: the network's default).")
_IT_RECRUIT_BELOW = typer.Option(
    None, min=0.0, max=1.0, help="The network's it_recruit_below (0: off; default: the network's default).",
)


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


@app.command()
def wwn(
    out: Path = typer.Option(Path("runs/wwn"), help="Output directory."),
    epochs: int = typer.Option(30, min=1, help="Training epochs (each: every object at every position once)."),
    objects: str = typer.Option("paper", help="'paper', 'fashion-mnist', a folder of object images, or a folder of "
                                              "class sub-folders of instance images (a fifth held out for testing)."),
    masks: bool = typer.Option(False, help="Paste objects through their masks (background shows around them)."),
    instances: int = _INSTANCES,
    test_instances: int = typer.Option(
        None, min=1, max=1000, help="With --objects fashion-mnist: test items per class that the test images draw "
                                    "from, of the 1 000 of its test split (default: 50; 1 000 gives a sharper figure)."),
    variants: int = typer.Option(0, min=0, help="Also run each literal-reading variant for this many epochs (0: none)."),
    baseline: bool = typer.Option(False, help="Also train the two-head CNN peer on the same stimuli (needs the torch extra)."),
    nearest: bool = typer.Option(False, help="Also test the sliding-window 1-NN peer (every training instance at "
                                             "every position) on the same test images."),
    surround_sigma: float = _SURROUND_SIGMA,
    recruit_below: float = _RECRUIT_BELOW,
    premotor_recruit_below: float = _PREMOTOR_RECRUIT_BELOW,
    type_gate: float = _TYPE_GATE,
    pp_feedback_gain: float = _PP_FEEDBACK_GAIN,
    it_input: str = _IT_INPUT,
    it_k: int = _IT_K,
    it_recruit_below: float = _IT_RECRUIT_BELOW,
    v2_shared: bool = _V2_SHARED,
    pulvinar_radius: int = _PULVINAR_RADIUS,
    it_search: int = _IT_SEARCH,
    it_search_below: float = _IT_SEARCH_BELOW,
    it_search_v2_weight: float = _IT_SEARCH_V2_WEIGHT,
    it_standardize: bool = _IT_STANDARDIZE,
    it_grid: str = _IT_GRID,
    seed: int = typer.Option(0, help="Random seed."),
    seeds: str = typer.Option(
        "", help="Comma-separated seeds (e.g. 0,1,2), in place of --seed: the job once per seed, as sweep tasks; "
                 "mean ± std over seeds, the figures and network of the first; empty: --seed alone."),
    workers: int = _WORKERS,
    scheduler: str = _SCHEDULER,
) -> None:
    """Where-What Network: attention and recognition in natural backgrounds (§5.8).

    With --seeds and --workers or --scheduler, each seed's run is a Dask task (docs/sweeps.md).
    """
    from cortexdev.experiments.wwn import Config

    chosen = _seed_list(seeds)
    _check_sweep_needs(workers, scheduler, chosen, "--seeds")
    _check_out(out)
    _check_objects(objects)
    network = _network_params(surround_sigma, recruit_below, premotor_recruit_below, type_gate, pp_feedback_gain,
                              it_input, it_k, it_recruit_below, v2_shared, pulvinar_radius,
                              it_search, it_search_below, it_standardize, it_search_v2_weight, it_grid)
    config = Config(epochs=epochs, objects=objects, masks=masks, seed=seed, baseline=baseline, nearest=nearest,
                    network=network, **_given(instances=instances, test_instances=test_instances))
    _run_wwn(config, out, variant_epochs=variants, seeds=chosen, workers=workers, scheduler=scheduler)


def _network_params(surround_sigma, recruit_below, premotor_recruit_below, type_gate, pp_feedback_gain,
                    it_input=None, it_k=None, it_recruit_below=None, v2_shared=None, pulvinar_radius=None,
                    it_search=None, it_search_below=None, it_standardize=None,
                    it_search_v2_weight=None, it_grid=None) -> dict:
    """The WhereWhatNetwork parameters given on the command line (None: the network's default)."""
    from cortexdev.wwn.network import IT_INPUTS

    if it_input is not None and it_input not in IT_INPUTS:
        _fail("--it-input", f"expected one of {', '.join(IT_INPUTS)}, got {it_input!r}")
    given = {
        "surround_sigma": surround_sigma, "recruit_below": recruit_below, "premotor_recruit_below": premotor_recruit_below,
        "type_gate": type_gate, "pp_feedback_gain": pp_feedback_gain, "it_input": it_input, "it_k": it_k,
        "it_recruit_below": it_recruit_below, "v2_shared": v2_shared, "pulvinar_radius": pulvinar_radius,
        "it_search": it_search, "it_search_below": it_search_below, "it_standardize": it_standardize,
        "it_search_v2_weight": it_search_v2_weight, "it_grid": None if it_grid is None else _grid("--it-grid", it_grid),
    }
    return _given(**given)


def _grid(option: str, text: str) -> tuple[int, int]:
    """A grid given as ROWSxCOLUMNS (``20x20``; ``20,20`` too) as two positive ints, or a usage error."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX,]\s*(\d+)\s*", text)
    if match is None or min(int(match[1]), int(match[2])) < 1:
        _fail(option, f"expected ROWSxCOLUMNS of two positive integers, e.g. 20x20, got {text!r}")
    return int(match[1]), int(match[2])


def _given(**values) -> dict:
    """The options given on the command line (None: left to the default of what they configure)."""
    return {name: value for name, value in values.items() if value is not None}


@app.command("wwn-validate")
def wwn_validate(
    epochs: int = typer.Option(10, min=1, help="Training epochs per fold."),
    surround_sigma: float = _SURROUND_SIGMA,
    recruit_below: float = _RECRUIT_BELOW,
    premotor_recruit_below: float = _PREMOTOR_RECRUIT_BELOW,
    type_gate: float = _TYPE_GATE,
    pp_feedback_gain: float = _PP_FEEDBACK_GAIN,
    it_input: str = _IT_INPUT,
    it_k: int = _IT_K,
    it_recruit_below: float = _IT_RECRUIT_BELOW,
    v2_shared: bool = _V2_SHARED,
    pulvinar_radius: int = _PULVINAR_RADIUS,
    it_search: int = _IT_SEARCH,
    it_search_below: float = _IT_SEARCH_BELOW,
    it_search_v2_weight: float = _IT_SEARCH_V2_WEIGHT,
    it_standardize: bool = _IT_STANDARDIZE,
    it_grid: str = _IT_GRID,
    objects: str = typer.Option("paper", help="'paper', 'fashion-mnist' (its training instances) or a folder of "
                                              "object images (as for `cortexdev wwn`)."),
    instances: int = _INSTANCES,
    seed: int = typer.Option(1, help="Random seed (stimuli and network)."),
    photographs: str = typer.Option(None, help="Comma-separated training photographs to leave out in turn (default: all seven)."),
    out: Path = typer.Option(None, help="Also write the scores to OUT/validation.json."),
    workers: int = _WORKERS,
    scheduler: str = _SCHEDULER,
) -> None:
    """Where-What model selection on the training photographs: leave one out at a time, never touch the test ones."""
    from cortexdev.experiments.wwn import Config, validate
    from cortexdev.experiments.wwn_report import validation_summary, write_validation

    _check_sweep(workers, scheduler)
    _check_out(out)
    _check_objects(objects)
    config = Config(epochs=epochs, objects=objects, seed=seed, **_given(instances=instances),
                    network=_network_params(surround_sigma, recruit_below, premotor_recruit_below, type_gate, pp_feedback_gain,
                                            it_input, it_k, it_recruit_below, v2_shared, pulvinar_radius,
                                            it_search, it_search_below, it_standardize, it_search_v2_weight, it_grid))
    chosen = None if photographs is None else [name.strip() for name in photographs.split(",") if name.strip()]
    if chosen is not None:
        from cortexdev.data import natural_image_names

        unknown = sorted(set(chosen) - set(natural_image_names("train")))
        if unknown or not chosen:
            _fail("--photographs", f"expected names among the training photographs {natural_image_names('train')}, "
                                   f"got {unknown or photographs!r}")
    with _progress_bar() as progress:
        scores = validate(config, chosen, progress, workers=workers, scheduler=scheduler, echo=_echo)
    _show(validation_summary(config, scores))
    if out is not None:
        console.print(f"wrote {write_validation(config, scores, out)}")


@app.command()
def demo(
    out: Path = typer.Option(Path("runs/demo"), help="Output directory."),
    epochs: int = typer.Option(10, min=1, help="Training epochs."),
    seed: int = typer.Option(0, help="Random seed."),
) -> None:
    """The main job on bundled data, in about a minute: the Where-What Network on the paper task (§5.8)."""
    from cortexdev.experiments.wwn import Config

    _run_wwn(Config(epochs=epochs, seed=seed), out, "cortexdev demo")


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


navigation_app = typer.Typer(help="Vision-based navigation on Gymnasium CarRacing (chapter 2).", no_args_is_help=True)
app.add_typer(navigation_app, name="navigation")


@navigation_app.command("collect")
def navigation_collect(
    out: Path = typer.Option(Path("runs/navigation/recordings"), help="Output directory."),
    tracks: int = typer.Option(6, min=1, help="Seeded tracks to drive."),
    steps: int = typer.Option(1000, min=1, help="Steps per track after the zoom animation."),
    seed: int = typer.Option(0, help="Seeds the tracks and the exploration noise."),
    noise: float = typer.Option(0.3, min=0.0, help="Standard deviation of the teacher's steering noise."),
) -> None:
    """Record the teacher driver with exploration noise: views and ground truth per track (npz)."""
    from cortexdev.experiments.navigation_report import collect_summary
    from cortexdev.navigation.collect import Config, collect

    _check_out(out)
    config = Config(n_tracks=tracks, n_steps=steps, seed=seed, noise_std=noise)
    with _progress_bar() as progress:
        progress(0, tracks * steps, "driving")
        metrics = collect(config, out, progress=lambda done: progress(done, tracks * steps, "driving"))
    _show(collect_summary(metrics))
    console.print(f"wrote the recordings to {out}")


def _run_navigation(config, out: Path, seeds: tuple = (), workers: int | None = None, scheduler: str | None = None) -> None:
    """The navigation experiment (once per seed of ``seeds`` as sweep tasks, when given; its closed-loop tracks as
    tasks with ``workers`` or ``scheduler``)."""
    from dataclasses import replace

    from cortexdev.experiments import navigation as experiment
    from cortexdev.experiments import navigation_report as report

    if seeds:
        config = replace(config, seed=seeds[0])
        job = SimpleNamespace(run=lambda config, progress: experiment.run_seeds(
            config, list(seeds), out, progress, workers=workers, scheduler=scheduler, echo=_echo))
    else:
        job = SimpleNamespace(run=lambda config, progress: experiment.run(
            config, progress, workers=workers, scheduler=scheduler, echo=_echo, out=out))
    _run(job, report, config, out)


_BOUNDARY_TYPES = typer.Option(
    None, min=2, help="Boundary types per attention window (the dissertation: 5; default: the experiment's).")
_COVERT_EPOCHS = typer.Option(
    None, min=1, help="Passes of the covert level over the training tracks (default: the experiment's).")
_ATTEND_NEIGHBORS = typer.Option(
    None, min=1, help="Nearest states whose boundary types are averaged (1: nearest; default: the experiment's).")
_HEADING_MERGE = typer.Option(
    None, min=0.0, help="Heading-tree inputs closer than this merge into a prototype (default: the experiment's).")
_HEADING_NEIGHBORS = typer.Option(
    None, min=1, help="Nearest heading prototypes averaged (1: nearest; default: the experiment's).")
_LITERAL = typer.Option(True, help="Also run the dissertation's agent (five types, one covert epoch, nearest state and prototype).")


def _agent_options(boundary_types, covert_epochs, attend_neighbors, heading_merge, heading_neighbors,
                   literal) -> dict:
    """The experiment's agent settings given on the command line (None: the experiment's default)."""
    given = {"n_types": boundary_types, "covert_epochs": covert_epochs, "attend_neighbors": attend_neighbors,
             "heading_merge_threshold": heading_merge, "heading_neighbors": heading_neighbors}
    return {"literal": literal, **{name: value for name, value in given.items() if value is not None}}


_SPEED_CONTROL = typer.Option(
    "cornering", help="Speed control of every closed-loop and teaching drive, the same for every driver: cornering "
                      "(up to 100, slowed for the desired path's bends ahead, gas and brake only with the wheels nearly "
                      "straight) or constant (the recording teacher's 50).")


def _check_speed_control(speed_control: str) -> None:
    from cortexdev.experiments.navigation import SPEED_CONTROLS

    if speed_control not in SPEED_CONTROLS:
        _fail("--speed-control", f"expected one of {', '.join(SPEED_CONTROLS)}, got {speed_control!r}")


@navigation_app.command("table")
def navigation_table(
    out: Path = typer.Option(Path("runs/navigation/table"), help="Output directory."),
    tracks: int = typer.Option(6, min=2, help="Seeded tracks recorded."),
    steps: int = typer.Option(300, min=12, help="Steps recorded per track."),
    test_tracks: int = typer.Option(2, min=1, help="Last tracks held out whole."),
    recordings: Path = typer.Option(None, help="Use these recorded tracks (navigation collect) instead of recording."),
    cnn: bool = typer.Option(True, help="Train the CNN peer (needs torch)."),
    drive_tracks: int = typer.Option(0, min=0, help="Also drive this many unseen tracks in closed loop."),
    speed_control: str = _SPEED_CONTROL,
    boundary_types: int = _BOUNDARY_TYPES,
    covert_epochs: int = _COVERT_EPOCHS,
    attend_neighbors: int = _ATTEND_NEIGHBORS,
    heading_merge: float = _HEADING_MERGE,
    heading_neighbors: int = _HEADING_NEIGHBORS,
    literal: bool = _LITERAL,
    seed: int = typer.Option(0, help="Seeds the tracks, the agents and the peers."),
    seeds: str = typer.Option(
        "", help="Comma-separated seeds (e.g. 0,1,2), in place of --seed: the table once per seed, as sweep tasks; "
                 "mean ± std over seeds, the figures and agent of the first; empty: --seed alone."),
    workers: int = _WORKERS,
    scheduler: str = _SCHEDULER,
) -> None:
    """Table 2.1: heading error of IHDR and LBIHDR agents beside ridge and CNN peers; Figs. 2.9-2.11.

    With --workers or --scheduler, each seed of --seeds (or else each closed-loop track) is a Dask task (docs/sweeps.md).
    """
    from cortexdev.experiments.navigation import Config

    chosen = _seed_list(seeds)
    _check_sweep_needs(workers, scheduler, chosen or ((drive_tracks,) if drive_tracks else ()),
                       "--seeds or --drive-tracks")
    _check_speed_control(speed_control)
    _check_out(out)
    if recordings is not None:
        found = len(list(recordings.glob("track_*.npz"))) if recordings.is_dir() else 0
        if not recordings.is_dir():
            _fail("--recordings", f"{recordings} is not a folder of recorded tracks (cortexdev navigation collect)")
        if found < tracks:
            _fail("--recordings", f"{recordings} holds {found} recorded tracks (track_*.npz), but --tracks is {tracks}")
    config = Config(n_tracks=tracks, n_steps=steps, n_test_tracks=test_tracks, seed=seed, cnn=cnn,
                    recordings=None if recordings is None else str(recordings), n_drive_tracks=drive_tracks,
                    speed_control=speed_control,
                    **_agent_options(boundary_types, covert_epochs, attend_neighbors, heading_merge,
                                     heading_neighbors, literal))
    _run_navigation(config, out, chosen, workers, scheduler)


@navigation_app.command("drive")
def navigation_drive(
    out: Path = typer.Option(Path("runs/navigation/drive"), help="Output directory."),
    tracks: int = typer.Option(6, min=2, help="Seeded tracks recorded for training."),
    steps: int = typer.Option(300, min=12, help="Steps recorded per track."),
    drive_tracks: int = typer.Option(10, min=1, help="Unseen tracks driven."),
    drive_steps: int = typer.Option(1000, min=1, help="Step limit of each drive."),
    speed_control: str = _SPEED_CONTROL,
    cnn: bool = typer.Option(True, help="Also drive the CNN peer (needs torch); the ridge peer always drives."),
    boundary_types: int = _BOUNDARY_TYPES,
    covert_epochs: int = _COVERT_EPOCHS,
    attend_neighbors: int = _ATTEND_NEIGHBORS,
    heading_merge: float = _HEADING_MERGE,
    heading_neighbors: int = _HEADING_NEIGHBORS,
    literal: bool = _LITERAL,
    teach_rounds: int = typer.Option(
        0, min=0, help="DAgger rounds before the drives: the agent drives new training tracks, the teacher labels "
                       "every state and shares the control, the agent learns; the peers refit on the aggregate (0: none)."),
    teach_tracks: int = typer.Option(2, min=1, help="Training tracks driven in each teaching round."),
    teach_steps: int = typer.Option(1000, min=1, help="Step limit of each teaching drive."),
    teach_beta: float = typer.Option(
        0.5, min=0.0, max=1.0, help="The teacher's heading steers a step of round i with probability beta^i (0: the agent always)."),
    teach_heading: str = typer.Option(
        "aggregate", help="How the heading tree learns a round: aggregate (a new tree on every frame so far, through "
                          "the covert level as it now is; chosen on seed 5) or incremental (the round's frames, partial_fit)."),
    seed: int = typer.Option(0, help="Seeds the tracks and the agent."),
    seeds: str = typer.Option(
        "", help="Comma-separated seeds (e.g. 5,6,7,8), in place of --seed: the whole job once per seed (tracks recorded, "
                 "agent trained and taught, --drive-tracks unseen tracks driven); every track pooled: mean ± std, the "
                 "worst track, each track; the figures and agent of the first seed. Empty: --seed alone."),
    workers: int = _WORKERS,
    scheduler: str = _SCHEDULER,
) -> None:
    """Closed loop: the agent trained on recorded tracks drives unseen ones, beside the teacher and the peers.

    With --workers or --scheduler, each seed of --seeds (or else each unseen track) is a Dask task; each worker
    records and trains the drivers itself, once (docs/sweeps.md). Teaching rounds run in one process: with
    --teach-rounds, only the seeds of --seeds can be tasks.
    """
    from cortexdev.experiments.navigation import Config

    chosen = _seed_list(seeds)
    _check_sweep(workers, scheduler)
    if teach_heading not in ("incremental", "aggregate"):
        _fail("--teach-heading", f"expected incremental or aggregate, got {teach_heading!r}")
    _check_speed_control(speed_control)
    if teach_rounds and not chosen and (workers is not None or scheduler is not None):
        _fail("--teach-rounds", "teaching rounds run in one process (each round's agent drives the next); "
                                "drop --workers/--scheduler, or give --seeds to run one task per seed")
    _check_out(out)
    config = Config(n_tracks=tracks, n_steps=steps, seed=seed, table=False, n_drive_tracks=drive_tracks,
                    drive_steps=drive_steps, speed_control=speed_control, cnn=cnn, teach_rounds=teach_rounds, teach_tracks=teach_tracks,
                    teach_steps=teach_steps, teach_beta=teach_beta, teach_heading=teach_heading,
                    **_agent_options(boundary_types, covert_epochs, attend_neighbors, heading_merge,
                                     heading_neighbors, literal))
    _run_navigation(config, out, chosen, workers=workers, scheduler=scheduler)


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

if __name__ == "__main__":  # pragma: no cover
    app()
