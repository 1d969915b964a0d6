"""The ``cortexdev`` command line: one subcommand per job, each writing ``--out DIR``."""

from __future__ import annotations

import json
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


def _run_wwn(config, out: Path, title: str, variant_epochs: int = 0) -> None:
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
        variants = None
        if variant_epochs:
            progress.add_task("literal variants", total=None)
            variants = experiment.run_variants(config, variant_epochs)
    paths = experiment.write(result, out, variants)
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
    cnn = m.get("baseline_cnn")
    if cnn:
        table.add_row(
            "peer: two-head CNN, same stimuli", "—",
            f"{cnn['recognition']:.1%}, {cnn['position_error_px']:.2f} px",
        )  # fmt: skip
    if variants:
        for name, v in variants.items():
            table.add_row(f"variant: {name} ({v['epoch']} ep.)", "—", f"{v['free']['recognition']:.1%}, {v['free']['position_error_px']:.2f} px")
    console.print(table)
    console.print(f"wrote {len(paths)} files to {out} (metrics.json, report.md, figures, network.safetensors)")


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


@app.command()
def wwn(
    out: Path = typer.Option(Path("runs/wwn"), help="Output directory."),
    epochs: int = typer.Option(30, min=1, help="Training epochs (each: every object at every position once)."),
    objects: str = typer.Option("paper", help="'paper', 'fashion-mnist' or a folder of object images."),
    masks: bool = typer.Option(False, help="Paste objects through their masks (background shows around them)."),
    variants: int = typer.Option(0, min=0, help="Also run each literal-reading variant for this many epochs (0: none)."),
    baseline: bool = typer.Option(False, help="Also train the two-head CNN peer on the same stimuli (needs the torch extra)."),
    surround_sigma: float = _SURROUND_SIGMA,
    recruit_below: float = _RECRUIT_BELOW,
    premotor_recruit_below: float = _PREMOTOR_RECRUIT_BELOW,
    type_gate: float = _TYPE_GATE,
    pp_feedback_gain: float = _PP_FEEDBACK_GAIN,
    seed: int = typer.Option(0, help="Random seed."),
) -> None:
    """Where-What Network: attention and recognition in natural backgrounds (§5.8)."""
    from cortexdev.experiments.wwn import Config

    network = _network_params(surround_sigma, recruit_below, premotor_recruit_below, type_gate, pp_feedback_gain)
    config = Config(epochs=epochs, objects=objects, masks=masks, seed=seed, baseline=baseline, network=network)
    _run_wwn(config, out, "Where-What Network", variants)


def _network_params(surround_sigma, recruit_below, premotor_recruit_below, type_gate, pp_feedback_gain) -> dict:
    """The WhereWhatNetwork parameters given on the command line (None: the network's default)."""
    given = {
        "surround_sigma": surround_sigma, "recruit_below": recruit_below, "premotor_recruit_below": premotor_recruit_below,
        "type_gate": type_gate, "pp_feedback_gain": pp_feedback_gain,
    }
    return {name: value for name, value in given.items() if value is not None}


@app.command("wwn-validate")
def wwn_validate(
    epochs: int = typer.Option(10, min=1, help="Training epochs per fold."),
    surround_sigma: float = _SURROUND_SIGMA,
    recruit_below: float = _RECRUIT_BELOW,
    premotor_recruit_below: float = _PREMOTOR_RECRUIT_BELOW,
    type_gate: float = _TYPE_GATE,
    pp_feedback_gain: float = _PP_FEEDBACK_GAIN,
    objects: str = typer.Option("paper", help="'paper' or a folder of object images (as for `cortexdev wwn`)."),
    seed: int = typer.Option(1, help="Random seed (stimuli and network)."),
    photographs: str = typer.Option(None, help="Comma-separated training photographs to leave out in turn (default: all seven)."),
    out: Path = typer.Option(None, help="Also write the scores to OUT/validation.json."),
) -> None:
    """Where-What model selection on the training photographs: leave one out at a time, never touch the test ones."""
    from cortexdev.experiments.wwn import Config, validate

    network = _network_params(surround_sigma, recruit_below, premotor_recruit_below, type_gate, pp_feedback_gain)
    with _progress() as progress:
        progress.add_task("leave-one-photograph-out folds", total=None)
        chosen = None if photographs is None else [name.strip() for name in photographs.split(",") if name.strip()]
        try:
            scores = validate(Config(epochs=epochs, objects=objects, seed=seed, network=network), chosen)
        except ValueError as error:
            raise typer.BadParameter(str(error), param_hint="--photographs") from None
    table = Table(title=f"Where-What Network, leave one training photograph out ({epochs} epochs, {network or 'defaults'})")
    for column in ("held-out photograph", "free: recognition", "free: error", "position given: recognition", "type given: error"):
        table.add_column(column, justify="left" if column.startswith("held") else "right")
    for name, f in {**scores["folds"], "mean": scores["mean"]}.items():
        table.add_row(
            name, f"{f['free']['recognition']:.2%}", f"{f['free']['position_error_px']:.3f} px",
            f"{f['position_given']['recognition']:.2%}", f"{f['type_given']['position_error_px']:.3f} px",
        )
    console.print(table)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "validation.json").write_text(
            json.dumps({"epochs": epochs, "objects": objects, "seed": seed, "network": network, **scores}, indent=1)
        )
        console.print(f"wrote {out / 'validation.json'}")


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
        "narrow", help="Class set of every evaluation: narrow (default; footwear vs trousers and dresses, chosen after a pilot on garments), garments (footwear vs the seven garment and bag classes), ten (the ten Fashion-MNIST classes)."
    ),
    compare_class_sets: str = typer.Option(
        "garments", help="Comma-separated further class sets on which Table 4.3 is run too (e.g. garments,ten); empty for none."
    ),
    frame_interval: float = typer.Option(0.5, min=0.01, help="Seconds between the frames of a sequence (the pilot used 0.2)."),
    scene_seeds: str = typer.Option(
        "", help="Comma-separated further scene seeds (e.g. 1,2,3): Table 4.3 again on new windows of every class set, mean ± std over seeds; empty for none."
    ),
    seed: int = typer.Option(0, help="Random seed."),
) -> None:
    """The in-place sensorimotor pathway (chapter 4): Table 4.3, Figs. 4.7, 4.10, 4.11, ablations, continual learning."""
    from dataclasses import replace

    from cortexdev.experiments import pathway as experiment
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
    n_sets = 1 + len([name for name in others if name != class_set])
    steps = 14 + 4 * (n_sets - 1) + 4 * n_sets * len([s for s in extra_seeds if s != seed])
    with _progress() as progress:
        task = progress.add_task("sensorimotor pathway", total=steps)
        result = experiment.run(config, progress=lambda step: progress.update(task, advance=1, description=step))
    paths = experiment.write(result, out)
    m = result.metrics
    table = Table(title="In-place sensorimotor pathway, true-disjoint folds (Table 4.3)")
    for column in ("method", "dissertation (%)", "this run (%)", "train ms", "test ms", "storage"):
        table.add_column(column, justify="left" if column == "method" else "right")
    for name, row in m["table_4_3"].items():
        reference = m["dissertation"]["table_4_3"][name]
        ref = f"{100 * reference['accuracy_mean']:.1f} ± {100 * reference['accuracy_std']:.1f}"
        if row.get("status") != "ok":
            table.add_row(name, ref, row["status"][:60], "", "", "")
            continue
        table.add_row(
            name, ref, f"{100 * row['accuracy_mean']:.1f} ± {100 * row['accuracy_std']:.1f}",
            f"{row['train_ms']:.3f}", f"{row['test_ms']:.3f}", f"{row['storage']:.0f}",
        )  # fmt: skip
    console.print(table)
    for name, entry in m["class_sets"].items():
        rows = entry["table_4_3"]
        console.print(
            f"class set {name}: "
            + ", ".join(f"{method} {100 * row['accuracy_mean']:.1f} %" for method, row in rows.items() if row.get("status") == "ok")
        )
    console.print(
        f"top-down on/off {100 * m['top_down']['on']:.1f} / {100 * m['top_down']['off']:.1f} %, "
        f"sparse coding on/off {100 * m['sparse_coding']['on']:.1f} / {100 * m['sparse_coding']['off']:.1f} %"
    )
    console.print(f"wrote {', '.join(str(p) for p in paths.values())}")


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

    sizes = tuple(s for s in (1000, 3000, 10_000, 30_000, 100_000) if s < max_prototypes) + (max_prototypes,)
    config = experiment.Config(n_timing=n_timing, timing_repeats=timing_repeats, sizes=sizes, n_queries=n_queries,
                               n_test=n_test, two_class_dim=two_class_dim, two_class_train=n_train,
                               n_eval=max(100, n_train // 3), seed=seed)
    with _progress() as progress:
        tasks: dict[str, int] = {}

        def report_progress(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = progress.add_task(stage, total=total)
            progress.update(tasks[stage], completed=done)

        result = experiment.run(config, progress=report_progress)
    paths = experiment.write(result, out)
    m = result.metrics
    u, d = m["update_times"], m["dissertation"]
    table = Table(title="IHDR / LBIHDR trees")
    table.add_column("measure")
    table.add_column("dissertation", justify="right")
    table.add_column("this run", justify="right")
    table.add_row("update rate (median)", "3-4 Hz", f"{u['update_rate_hz']:.0f} Hz")
    table.add_row("slowest / median update", "peaks", f"{u['max_over_median']:.1f}x")
    for row in m["retrieval"]:
        table.add_row(f"query, {row['n_prototypes']:,} prototypes", f"{d['query_ms']['LBIHDR']} ms",
                      f"{row['lbihdr_query_ms']:.3f} ms ({row['speedup']:.0f}x brute K-NN)")
    for task, entry in m["accuracy"].items():
        scores = ", ".join(f"{name} {row['score']:.3f}" for name, row in entry["methods"].items())
        table.add_row(f"{task} {entry['metric']}", "—", scores)
    console.print(table)
    console.print(f"wrote {', '.join(str(p) for p in paths.values())}")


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
    from cortexdev.navigation.collect import Config, collect

    config = Config(n_tracks=tracks, n_steps=steps, seed=seed, noise_std=noise)
    with _progress() as progress:
        task = progress.add_task("driving", total=tracks * steps)
        metrics = collect(config, out, progress=lambda done: progress.update(task, completed=done))
    table = Table(title="navigation collect")
    for column in ("track", "seed", "frames", "reward", "off-centre RMS (m)"):
        table.add_column(column, justify="right")
    for row in metrics["tracks"]:
        table.add_row(row["file"], str(row["track_seed"]), str(row["frames"]), f"{row['reward']:.1f}",
                      f"{row['off_centre_m_rms']:.2f}")
    console.print(table)
    console.print(f"wrote {metrics['frames']} frames to {out}")


def _run_navigation(config, out: Path) -> None:
    from cortexdev.experiments import navigation as experiment

    with _progress() as progress:
        task = progress.add_task("navigation", total=None)
        result = experiment.run(config, progress=lambda stage: progress.update(task, description=stage))
    paths = experiment.write(result, out)
    m = result.metrics
    if "table_2_1" in m:
        table = Table(title="Table 2.1 on CarRacing: heading RMS error (°)")
        for column in ("method", "resubstitution", "1 in 6", "held-out tracks", "test ms/frame"):
            table.add_column(column, justify="left" if column == "method" else "right")
        t = m["table_2_1"]
        for method, row in t["resubstitution"]["methods"].items():
            if "rms_deg" not in row:
                table.add_row(method, row["status"][:60], "", "", "")
                continue
            table.add_row(method, *(f"{t[p]['methods'][method]['rms_deg']:.2f}" for p in experiment.PROTOCOLS),
                          f"{row['test_ms_per_frame']:.2f}")
        console.print(table)
        console.print("dissertation: IHDR 0.252° / 1.165° / 22.4 ms; LBIHDR 0° / 0.683° / 12.8 ms")
    if "closed_loop" in m:
        cl = m["closed_loop"]
        console.print(f"closed loop on {len(cl['agent']['drives'])} unseen tracks: agent reward "
                      f"{cl['agent']['mean_reward']:.0f} ({cl['agent']['mean_tiles_fraction']:.1%} tiles), teacher "
                      f"{cl['teacher']['mean_reward']:.0f} ({cl['teacher']['mean_tiles_fraction']:.1%} tiles)"
                      + "".join(f", {name} " + (row["status"] if "status" in row else
                                                 f"{row['mean_reward']:.0f} ({row['mean_tiles_fraction']:.1%} tiles)")
                                for name, row in cl.get("peers", {}).items())
                      + (f", literal agent {cl['agent_literal']['mean_reward']:.0f}" if "agent_literal" in cl else ""))
    console.print(f"wrote {', '.join(str(p) for p in paths.values())}")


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


@navigation_app.command("table")
def navigation_table(
    out: Path = typer.Option(Path("runs/navigation/table"), help="Output directory."),
    tracks: int = typer.Option(6, min=2, help="Seeded tracks recorded."),
    steps: int = typer.Option(300, min=12, help="Steps recorded per track."),
    test_tracks: int = typer.Option(2, min=1, help="Last tracks held out whole."),
    recordings: Path = typer.Option(None, help="Use these recorded tracks (navigation collect) instead of recording."),
    cnn: bool = typer.Option(True, help="Train the CNN peer (needs torch)."),
    drive_tracks: int = typer.Option(0, min=0, help="Also drive this many unseen tracks in closed loop."),
    boundary_types: int = _BOUNDARY_TYPES,
    covert_epochs: int = _COVERT_EPOCHS,
    attend_neighbors: int = _ATTEND_NEIGHBORS,
    heading_merge: float = _HEADING_MERGE,
    heading_neighbors: int = _HEADING_NEIGHBORS,
    literal: bool = _LITERAL,
    seed: int = typer.Option(0, help="Seeds the tracks, the agents and the peers."),
) -> None:
    """Table 2.1: heading error of IHDR and LBIHDR agents beside ridge and CNN peers; Figs. 2.9-2.11."""
    from cortexdev.experiments.navigation import Config

    config = Config(n_tracks=tracks, n_steps=steps, n_test_tracks=test_tracks, seed=seed, cnn=cnn,
                    recordings=None if recordings is None else str(recordings), n_drive_tracks=drive_tracks,
                    **_agent_options(boundary_types, covert_epochs, attend_neighbors, heading_merge,
                                     heading_neighbors, literal))
    _run_navigation(config, out)


@navigation_app.command("drive")
def navigation_drive(
    out: Path = typer.Option(Path("runs/navigation/drive"), help="Output directory."),
    tracks: int = typer.Option(6, min=2, help="Seeded tracks recorded for training."),
    steps: int = typer.Option(300, min=12, help="Steps recorded per track."),
    drive_tracks: int = typer.Option(10, min=1, help="Unseen tracks driven."),
    drive_steps: int = typer.Option(1000, min=1, help="Step limit of each drive."),
    cnn: bool = typer.Option(True, help="Also drive the CNN peer (needs torch); the ridge peer always drives."),
    boundary_types: int = _BOUNDARY_TYPES,
    covert_epochs: int = _COVERT_EPOCHS,
    attend_neighbors: int = _ATTEND_NEIGHBORS,
    heading_merge: float = _HEADING_MERGE,
    heading_neighbors: int = _HEADING_NEIGHBORS,
    literal: bool = _LITERAL,
    seed: int = typer.Option(0, help="Seeds the tracks and the agent."),
) -> None:
    """Closed loop: the agent trained on recorded tracks drives unseen ones, beside the teacher and the peers."""
    from cortexdev.experiments.navigation import Config

    config = Config(n_tracks=tracks, n_steps=steps, seed=seed, table=False, n_drive_tracks=drive_tracks,
                    drive_steps=drive_steps, cnn=cnn,
                    **_agent_options(boundary_types, covert_epochs, attend_neighbors, heading_merge,
                                     heading_neighbors, literal))
    _run_navigation(config, out)


def main() -> None:  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    app()
