"""Sweeps: the same results in-process and on Dask, failures reported with their task, killed workers survived."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cortexdev.cli import app
from cortexdev.experiments import wwn as experiment
from cortexdev.experiments.sweep import BLAS_THREADS, SweepError, run_tasks
from cortexdev.layers import InPlaceLayer


def tiny_layer(seed: int, fail: bool = False, started: str | None = None, sleep: float = 0.0) -> dict:
    """A small in-place layer trained on seeded noise; optionally note the process (``started``), wait, or raise."""
    if started is not None:
        Path(started, f"{seed}-{os.getpid()}").touch()
    time.sleep(sleep)
    if fail:
        raise ValueError(f"seed {seed} was told to fail")
    layer = InPlaceLayer(grid=(4, 4, 1), n_inputs=6, k=2, random_state=seed)
    X = np.random.default_rng(seed).normal(size=(40, 6))
    for x in X:
        layer.update(x[None])
    return {"seed": seed, "weights": layer.bottom_up_.tolist(), "ages": layer.ages_.tolist()}


@pytest.fixture(scope="module")
def two_objects(tmp_path_factory):
    """The smallest Where-What task the real fold runs: two random 21x21 objects from a folder."""
    from skimage.io import imsave

    folder = tmp_path_factory.mktemp("objects")
    rng = np.random.default_rng(0)
    for i in range(2):
        imsave(folder / f"object{i}.png", (rng.random((21, 21)) * 255).astype(np.uint8), check_contrast=False)
    return str(folder)


@pytest.fixture(scope="module")
def cluster():
    """A 2-worker cluster that tests reach through its scheduler address, as a remote one is."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, env=BLAS_THREADS, dashboard_address=":0") as cluster:
        yield cluster


def test_wwn_folds_are_identical_serially_and_on_a_cluster(two_objects, cluster):
    config = experiment.Config(epochs=1, seed=1, objects=two_objects)
    serial = experiment.validate(config, ["moon", "brick"])
    parallel = experiment.validate(config, ["moon", "brick"], scheduler=cluster.scheduler_address)
    assert parallel == serial  # every score, exactly


def _without_timings(value):
    """Metrics with every timing removed (they are the only entries that may differ run to run)."""
    timing = ("seconds", "_ms", "ms_per", "per_second")
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if not any(t in k for t in timing)}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def test_suite_data_sets_are_identical_serially_and_on_a_cluster(cluster):
    from cortexdev.experiments import suite

    config = suite.Config(datasets=("mnist",), learners=("pathway", "1-nn", "sgd"), n_train=300, n_test=100,
                          incremental_datasets=(), pathway_params={"grid": (4, 5)})
    serial = suite.run(config).metrics
    parallel = suite.run(config, scheduler=cluster.scheduler_address).metrics
    # Goals are derived from the data-set entries, the speed goals from their timings: compare the entries.
    assert _without_timings(parallel["datasets"]) == _without_timings(serial["datasets"])
    assert serial["datasets"]["mnist"]["learners"]["pathway"]["status"] == "ok"


def test_pathway_scene_seeds_are_identical_serially_and_on_a_cluster(cluster):
    from dataclasses import replace

    from cortexdev.experiments import pathway

    base = pathway.Config()
    config = pathway.Config(scene=replace(base.scene, n_environments=4, sequences_per_environment=3), compare_class_sets=(),
                            scene_seeds=(1, 2), n_filter_samples=20_000, n_filter_neurons=80, n_filters=64, grid=(5, 5),
                            n_folds=3, continual_sequences_per_environment=2)
    serial = pathway.run(config).metrics["scene_seeds"]
    parallel = pathway.run(config, scheduler=cluster.scheduler_address).metrics["scene_seeds"]
    assert _without_timings(parallel) == _without_timings(serial) and len(serial["class_sets"]["narrow"]["per_seed"]) == 3


def test_progress_ticks_once_per_task_and_results_keep_task_order():
    calls, lines = [], []
    results = run_tasks(tiny_layer, [{"seed": s} for s in (3, 1, 2)], progress=lambda *call: calls.append(call),
                        description="layers", label=lambda task: f"seed {task['seed']}", echo=lines.append,
                        summarize=lambda result: f"{result['ages'][0]:.0f} updates of neuron 0")
    assert [r["seed"] for r in results] == [3, 1, 2]
    expected = [f"layers: seed {s}: {tiny_layer(s)['ages'][0]:.0f} updates of neuron 0" for s in (3, 1, 2)]
    assert calls == [(0, 3, "layers"), *((i, 3, line) for i, line in enumerate(expected, start=1))]
    assert lines == expected  # each task's line once, as it finishes


def test_tasks_finishing_out_of_order_advance_the_bar_and_print_each_line_once(cluster):
    calls, lines = [], []
    tasks = [{"seed": 0, "sleep": 2.0}, {"seed": 1}, {"seed": 2}]
    results = run_tasks(tiny_layer, tasks, scheduler=cluster.scheduler_address, progress=lambda *call: calls.append(call),
                        description="layers", label=lambda task: f"seed {task['seed']}", echo=lines.append)
    assert results == [tiny_layer(s) for s in range(3)]
    assert [done for done, _, _ in calls] == [0, 1, 2, 3]
    assert sorted(lines) == [f"layers: seed {s}: done" for s in range(3)]
    assert lines[-1] == "layers: seed 0: done"  # the slow first task finished last


@pytest.mark.parametrize("on_cluster", [False, True], ids=["in-process", "on-cluster"])
def test_a_failing_task_is_reported_with_its_config_and_the_others_finish(on_cluster, request):
    tasks = [{"seed": 0}, {"seed": 1, "fail": True}, {"seed": 2}]
    scheduler = request.getfixturevalue("cluster").scheduler_address if on_cluster else None
    with pytest.raises(SweepError) as caught:
        run_tasks(tiny_layer, tasks, scheduler=scheduler)
    error = caught.value
    assert [f.index for f in error.failures] == [1]
    assert error.failures[0].task == {"seed": 1, "fail": True}
    assert "'fail': True" in str(error) and "ValueError: seed 1 was told to fail" in str(error)
    assert "tiny_layer" in error.failures[0].traceback
    assert error.results[1] is None
    assert error.results[0] == tiny_layer(0) and error.results[2] == tiny_layer(2)


def test_a_worker_killed_mid_task_has_its_task_rerun_and_the_sweep_completes(tmp_path):
    tasks = [{"seed": s, "started": str(tmp_path), "sleep": 1.0} for s in range(3)]
    lines = []
    killed = []

    def kill_first_worker_that_starts_a_task():
        deadline = time.monotonic() + 60
        while not killed and time.monotonic() < deadline:
            for note in tmp_path.iterdir():
                pid = int(note.name.split("-")[1])
                os.kill(pid, signal.SIGKILL)
                killed.append(note.name)
                break
            time.sleep(0.02)

    killer = threading.Thread(target=kill_first_worker_that_starts_a_task, daemon=True)
    killer.start()
    parallel = run_tasks(tiny_layer, tasks, workers=2, echo=lines.append)
    killer.join()
    assert killed, "no task started on a worker"
    seed = int(killed[0].split("-")[0])
    assert len([n for n in os.listdir(tmp_path) if n.startswith(f"{seed}-")]) == 2  # it ran again, elsewhere
    assert parallel == [tiny_layer(s) for s in range(3)]
    assert "dashboard: http" in lines[0]
    assert sorted(lines[1:]) == [f"tasks: task {s}: done" for s in range(3)]


def test_workers_and_scheduler_exclude_each_other():
    with pytest.raises(ValueError, match="not both"):
        run_tasks(tiny_layer, [{"seed": 0}], workers=2, scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(ValueError, match="at least 1"):
        run_tasks(tiny_layer, [{"seed": 0}], workers=0)


def test_wwn_validate_refuses_workers_with_scheduler_before_any_work():
    result = CliRunner().invoke(app, ["wwn-validate", "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"])
    assert result.exit_code == 2
    assert "--scheduler" in result.output and "--workers" in result.output


def test_wwn_seeds_are_identical_serially_and_on_a_cluster(two_objects, cluster, tmp_path):
    import json

    from cortexdev import io

    lines = []
    serial = experiment.run_seeds(experiment.Config(epochs=1, objects=two_objects), [1, 2], tmp_path / "serial",
                                  echo=lines.append)
    parallel = CliRunner().invoke(app, ["wwn", "--epochs", "1", "--objects", two_objects, "--seeds", "1,2",
                                        "--scheduler", cluster.scheduler_address, "--out", str(tmp_path / "cluster")])
    assert parallel.exit_code == 0, parallel.output
    metrics = {"serial": json.loads(json.dumps(serial.metrics)),
               "cluster": json.loads((tmp_path / "cluster" / "metrics.json").read_text())}
    assert _without_timings(metrics["cluster"]) == _without_timings(metrics["serial"])
    runs = metrics["serial"]["seeds"]
    assert runs["seeds"] == [1, 2] and len(runs["per_seed"]) == 2
    recognition = [epoch["free"]["recognition"] for epoch in runs["per_seed"]]
    assert runs["free"]["recognition"] == {"mean": np.mean(recognition), "std": np.std(recognition)}
    # The figures, report and network are the first seed's run, as `wwn --seed 1` makes it.
    assert metrics["serial"]["config"]["seed"] == 1 and metrics["serial"]["epochs"][-1] == runs["per_seed"][0]
    for name in ("network.safetensors", "seeds/network_seed1.safetensors", "seeds/network_seed2.safetensors"):
        on_worker = io.load(tmp_path / "cluster" / name)
        in_process = io.load(tmp_path / "serial" / name) if "seeds" in name else serial.network
        np.testing.assert_array_equal(on_worker.v2_.bottom_up_, in_process.v2_.bottom_up_)
        np.testing.assert_array_equal(on_worker.it_.bottom_up_, in_process.it_.bottom_up_)
    # Each seed's line once, in either run, and mean ± std in the report.
    printed = [line for line in parallel.output.splitlines()
               if "per seed: seed" in line and line.endswith(" px")]  # not the bar (it ends with its columns)
    assert sorted(printed) == sorted(lines) and len(lines) == 2 and lines[0].startswith(
        "Where-What Network, 1 epochs per seed: seed 1: "), parallel.output
    assert "Over seeds (1, 2)" in (tmp_path / "cluster" / "report.md").read_text()


def _small_navigation(**changes):
    from cortexdev.experiments import navigation

    return navigation.Config(**{"n_tracks": 2, "n_steps": 12, "n_test_tracks": 1, "n_timed": 2, "covert_epochs": 1,
                                "cnn_epochs": 1, **changes})


@pytest.mark.parametrize("drivers", [
    {"cnn": False, "literal": False},
    pytest.param({"cnn": True, "literal": True}, marks=pytest.mark.slow),
], ids=["agent-teacher-ridge", "every-driver"])
def test_navigation_drive_tracks_are_identical_serially_and_on_a_cluster(drivers, cluster, tmp_path):
    from cortexdev.experiments import navigation

    config = _small_navigation(table=False, n_drive_tracks=2, drive_steps=5, **drivers)
    serial = navigation.run(config)
    parallel = navigation.run(config, scheduler=cluster.scheduler_address, echo=lambda line: None, out=tmp_path)
    assert parallel.metrics["closed_loop"] == serial.metrics["closed_loop"]
    assert _without_timings(parallel.metrics) == _without_timings(serial.metrics)  # frames counted on the workers
    drives = serial.metrics["closed_loop"]["agent"]["drives"]
    assert [d["track_seed"] for d in drives] == navigation.unseen_tracks(config) and drives[0]["steps"] == 5
    peers = {"linear (ridge)", "CNN (ALVINN-style)"} if drivers["cnn"] else {"linear (ridge)"}
    assert set(serial.metrics["closed_loop"]["peers"]) == peers
    assert ("agent_literal" in serial.metrics["closed_loop"]) == drivers["literal"]
    # The agent the first task saved is the one trained in-process.
    frames = np.random.default_rng(0).integers(0, 255, size=(3, 80, 160, 3), dtype=np.uint8), np.zeros((3, 10, 2))
    assert np.array_equal(parallel.agent.predict(*frames), serial.agent.predict(*frames))


@pytest.mark.slow
def test_navigation_table_seeds_are_identical_serially_and_on_a_cluster(cluster, tmp_path):
    from cortexdev.experiments import navigation

    config = _small_navigation(cnn=False, literal=False)
    serial = navigation.run_seeds(config, [2, 3], tmp_path / "serial", echo=lambda line: None)
    parallel = navigation.run_seeds(config, [2, 3], tmp_path / "cluster", scheduler=cluster.scheduler_address,
                                    echo=lambda line: None)
    assert _without_timings(parallel.metrics) == _without_timings(serial.metrics)
    assert serial.metrics["config"]["seed"] == 2  # the first seed's run, as `navigation table --seed 2` makes it
    lbihdr = serial.metrics["seeds"]["rms_deg"]["LBIHDR"]["held_out_tracks"]
    assert lbihdr["mean"] == np.mean(lbihdr["seeds"]) and lbihdr["std"] == np.std(lbihdr["seeds"]) > 0
    assert lbihdr["seeds"][0] == serial.metrics["table_2_1"]["held_out_tracks"]["methods"]["LBIHDR"]["rms_deg"]
    frames = np.random.default_rng(0).integers(0, 255, size=(3, 80, 160, 3), dtype=np.uint8), np.zeros((3, 10, 2))
    assert np.array_equal(parallel.agent.predict(*frames), serial.agent.predict(*frames))


@pytest.mark.parametrize("args, option", [
    (["wwn", "--workers", "2"], "--workers"),
    (["wwn", "--seeds", "1,x"], "--seeds"),
    (["wwn", "--seeds", "1,1"], "--seeds"),
    (["wwn", "--seeds", "2,-1"], "--seeds"),
    (["navigation", "table", "--scheduler", "tcp://127.0.0.1:8786"], "--scheduler"),
    (["navigation", "table", "--seeds", "0,two"], "--seeds"),
    (["navigation", "drive", "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "--scheduler"),
])
def test_bad_sweep_options_stop_before_any_work(args, option, tmp_path):
    result = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    assert result.output.startswith(f"Error: {option}:") and len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()
