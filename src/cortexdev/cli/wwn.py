"""The Where-What Network's commands: ``demo`` (the main job), ``wwn`` and ``wwn-validate``."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import typer

from cortexdev.cli import (
    _SCHEDULER, _WORKERS, _check_objects, _check_out, _check_sweep, _check_sweep_needs, _echo, _fail, _given,
    _progress_bar, _run, _seed_list, _show, app, console,
)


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


@app.command()
def demo(
    out: Path = typer.Option(Path("runs/demo"), help="Output directory."),
    epochs: int = typer.Option(10, min=1, help="Training epochs."),
    seed: int = typer.Option(0, help="Random seed."),
) -> None:
    """The main job on bundled data, in about a minute: the Where-What Network on the paper task (§5.8)."""
    from cortexdev.experiments.wwn import Config

    _run_wwn(Config(epochs=epochs, seed=seed), out, "cortexdev demo")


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
