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
    timing = ("seconds", "_ms", "ms_per")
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
    calls = []
    results = run_tasks(tiny_layer, [{"seed": s} for s in (3, 1, 2)], progress=lambda *call: calls.append(call),
                        description="layers", label=lambda task: f"seed {task['seed']}")
    assert [r["seed"] for r in results] == [3, 1, 2]
    assert calls == [(0, 3, "layers"), (1, 3, "layers: seed 3 done"), (2, 3, "layers: seed 1 done"),
                     (3, 3, "layers: seed 2 done")]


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


def test_workers_and_scheduler_exclude_each_other():
    with pytest.raises(ValueError, match="not both"):
        run_tasks(tiny_layer, [{"seed": 0}], workers=2, scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(ValueError, match="at least 1"):
        run_tasks(tiny_layer, [{"seed": 0}], workers=0)


def test_wwn_validate_refuses_workers_with_scheduler_before_any_work():
    result = CliRunner().invoke(app, ["wwn-validate", "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"])
    assert result.exit_code == 2
    assert "--scheduler" in result.output and "--workers" in result.output
