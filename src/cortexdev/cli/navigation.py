"""The ``navigation`` commands (chapter 2): ``collect``, ``table`` and ``drive``."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import typer

from cortexdev.cli import (
    _SCHEDULER, _WORKERS, _check_out, _check_sweep, _check_sweep_needs, _echo, _fail, _progress_bar, _run, _seed_list,
    _show, app, console,
)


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
_SHORT_LEAF = typer.Option(
    None, help="The window trees' search of a leaf too young for --attend-neighbors states: ancestor (its nearest "
               "ancestor that holds enough) or tree (every state); default: the experiment's.")
_LITERAL = typer.Option(True, help="Also run the dissertation's agent (five types, one covert epoch, nearest state and prototype).")


def _agent_options(boundary_types, covert_epochs, attend_neighbors, heading_merge, heading_neighbors,
                   short_leaf, literal) -> dict:
    """The experiment's agent settings given on the command line (None: the experiment's default)."""
    from cortexdev.tree.tree import SHORT_LEAF

    if short_leaf is not None and short_leaf not in SHORT_LEAF:
        _fail("--short-leaf", f"expected one of {', '.join(SHORT_LEAF)}, got {short_leaf!r}")
    given = {"n_types": boundary_types, "covert_epochs": covert_epochs, "attend_neighbors": attend_neighbors,
             "heading_merge_threshold": heading_merge, "heading_neighbors": heading_neighbors, "short_leaf": short_leaf}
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
    short_leaf: str = _SHORT_LEAF,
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
                                     heading_neighbors, short_leaf, literal))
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
    short_leaf: str = _SHORT_LEAF,
    literal: bool = _LITERAL,
    teach_rounds: int = typer.Option(
        0, min=0, help="DAgger rounds before the drives: the agent drives new training tracks, the teacher labels "
                       "every state and shares the control, the agent learns; the peers refit on the aggregate (0: none)."),
    teach_tracks: int = typer.Option(2, min=1, help="Training tracks driven in each teaching round."),
    teach_steps: int = typer.Option(1000, min=1, help="Step limit of each teaching drive."),
    teach_beta: float = typer.Option(
        0.5, min=0.0, max=1.0, help="The teacher's heading steers a step of round i with probability beta^i (0: the agent always)."),
    teach_take_over: float = typer.Option(
        1.5, help="The teacher also steers wherever the car is more than this many road "
                                          "half-widths from the centreline or turned more than 90 degrees from its "
                                          "heading (inf: never)."),
    teach_off_road: str = typer.Option(
        "drop", help="What becomes of a teaching drive's off-road steps (as --teach-take-over says): drop (left out "
                     "of every learner's frames) or keep (learned like the others)."),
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
    if teach_off_road not in ("drop", "keep"):
        _fail("--teach-off-road", f"expected drop or keep, got {teach_off_road!r}")
    if not teach_take_over > 0:
        _fail("--teach-take-over", f"expected a number > 0 (road half-widths; inf: never), got {teach_take_over!r}")
    if teach_rounds and not chosen and (workers is not None or scheduler is not None):
        _fail("--teach-rounds", "teaching rounds run in one process (each round's agent drives the next); "
                                "drop --workers/--scheduler, or give --seeds to run one task per seed")
    _check_out(out)
    config = Config(n_tracks=tracks, n_steps=steps, seed=seed, table=False, n_drive_tracks=drive_tracks,
                    drive_steps=drive_steps, speed_control=speed_control, cnn=cnn, teach_rounds=teach_rounds, teach_tracks=teach_tracks,
                    teach_steps=teach_steps, teach_beta=teach_beta, teach_take_over=teach_take_over,
                    teach_off_road=teach_off_road, teach_heading=teach_heading,
                    **_agent_options(boundary_types, covert_epochs, attend_neighbors, heading_merge,
                                     heading_neighbors, short_leaf, literal))
    _run_navigation(config, out, chosen, workers=workers, scheduler=scheduler)
