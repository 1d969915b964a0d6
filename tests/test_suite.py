"""The online benchmark suite: its 1-NN peers against scikit-learn, the reservoir's sample, the prequential order,
the class-incremental tasks, an end-to-end run on the MNIST subset, and the command line's checks."""

import json

import numpy as np
import pytest
from sklearn.linear_model import SGDClassifier
from sklearn.neighbors import KNeighborsClassifier
from typer.testing import CliRunner

from cortexdev.cli import app
from cortexdev.experiments import suite, suite_report
from cortexdev.experiments.streams import LEARNERS, NearestNeighbour, load_stream, missing

runner = CliRunner()


def _chunks(n, sizes):
    """Slices cutting range(n) into pieces of the given sizes, cycled."""
    start, i = 0, 0
    while start < n:
        yield slice(start, min(n, start + sizes[i % len(sizes)]))
        start, i = start + sizes[i % len(sizes)], i + 1


def test_incremental_1nn_equals_sklearn_brute_1nn_ties_included():
    rng = np.random.default_rng(0)
    X = np.r_[rng.random((300, 12)), rng.integers(0, 3, (300, 12)).astype(float)]  # grid points: many exact ties
    X[250:300] = X[:50]  # duplicates with other labels: the lowest index wins
    y = rng.integers(0, 6, len(X))
    queries = np.r_[rng.random((100, 12)), rng.integers(0, 3, (200, 12)).astype(float), X[:80]]
    model = NearestNeighbour()
    for part in _chunks(len(X), [1, 37, 500, 3]):
        model.partial_fit(X[part], y[part])
    reference = KNeighborsClassifier(n_neighbors=1, algorithm="brute").fit(X, y).predict(queries)
    np.testing.assert_array_equal(model.predict(queries), reference)
    assert model.prototypes == len(X) and model.parameters == X.size


def test_reservoir_keeps_its_capacity_of_distinct_stream_samples_whatever_the_chunks():
    rng = np.random.default_rng(1)
    X, y = rng.random((500, 4)), np.arange(500)
    kept = []
    for sizes in ([1], [7, 100], [500]):
        model = NearestNeighbour(capacity=40, random_state=3)
        for part in _chunks(len(X), sizes):
            model.partial_fit(X[part], y[part])
        stored = model.y_[: model.prototypes]
        assert model.prototypes == 40 and len(np.unique(stored)) == 40
        np.testing.assert_array_equal(model.X_[:40], X[stored])  # each slot holds its sample's own vector
        kept.append(stored)
    np.testing.assert_array_equal(kept[0], kept[1])
    np.testing.assert_array_equal(kept[0], kept[2])
    small = NearestNeighbour(capacity=40).partial_fit(X[:25], y[:25])
    np.testing.assert_array_equal(small.y_[: small.prototypes], np.arange(25))  # below capacity: everything, in order


def test_reservoir_is_a_uniform_sample():
    n, capacity, runs = 40, 8, 2000
    X, y = np.arange(n, dtype=float)[:, None], np.arange(n)
    counts = np.zeros(n)
    for seed in range(runs):
        model = NearestNeighbour(capacity=capacity, random_state=seed)
        for part in _chunks(n, [3, 5]):
            model.partial_fit(X[part], y[part])
        counts[model.y_[:capacity]] += 1
    frequency = counts / runs
    # Each sample is kept with probability capacity / n = 0.2; 5 standard deviations of 2 000 runs is 0.045.
    assert np.max(np.abs(frequency - capacity / n)) < 0.045, frequency
    # Early and late halves of the stream alike (keeping the first or favouring the last fails this).
    assert abs(frequency[: n // 2].mean() - frequency[n // 2 :].mean()) < 0.02


def test_prequential_scores_each_chunk_before_learning_it():
    chunk, blocks = 5, 6
    rng = np.random.default_rng(2)
    X, y = [], []
    for block in range(blocks):  # each block twice in a row; every block brings classes never seen before
        Xb, yb = rng.random((chunk, 3)), block * chunk + np.arange(chunk)
        X += [Xb, Xb]
        y += [yb, yb]
    X, y = np.concatenate(X), np.concatenate(y)
    curve = suite.prequential(NearestNeighbour(), X, y, np.arange(blocks * chunk), chunk)
    # Chunk 1 (the first repeat) is known; chunk 2 is new and cannot be, and so on; chunk 0 is not scored.
    expected = [1.0, 0.0] * (blocks - 1) + [1.0]
    assert curve["chunk_accuracy"] == expected
    assert curve["samples_seen"] == list(range(2 * chunk, len(y) + 1, chunk))
    np.testing.assert_allclose(curve["running_accuracy"], np.cumsum(expected) / np.arange(1, len(expected) + 1))
    assert curve["final"] == curve["running_accuracy"][-1]


def test_class_tasks_hold_their_classes_in_stream_order():
    y = np.random.default_rng(3).integers(0, 10, 300)
    tasks = suite.class_tasks(y, np.arange(10), 2)
    assert len(tasks) == 5
    for i, task in enumerate(tasks):
        assert set(y[task]) == {2 * i, 2 * i + 1}
        assert np.all(np.diff(task) > 0)
    np.testing.assert_array_equal(np.sort(np.concatenate(tasks)), np.arange(300))


@pytest.fixture(scope="module")
def mnist_run(tmp_path_factory):
    config = suite.Config(datasets=("mnist",), n_train=500, n_test=200, incremental_datasets=("mnist",),
                          river_max_train=150, pathway_params={"sparse_coding": False})
    result = suite.run(config)
    out = tmp_path_factory.mktemp("suite")
    return config, result, suite_report.write(result, out), out


def test_suite_on_mnist_runs_every_learner_on_the_same_stream(mnist_run):
    config, result, paths, _ = mnist_run
    entry = result.metrics["datasets"]["mnist"]
    assert entry["data"]["n_train"] == 500 and entry["data"]["n_test"] == 200
    assert entry["data"]["train_class_counts"] == [50] * 10 and entry["data"]["test_class_counts"] == [20] * 10
    rows = entry["learners"]
    assert list(rows) == list(LEARNERS)
    for name, row in rows.items():
        assert row["status"] == "ok", (name, row.get("error"))
        # A class-balanced test set: balanced accuracy is the accuracy.
        assert row["balanced_accuracy"] == pytest.approx(row["test_accuracy"])
        curve = row["prequential"]
        assert curve["samples_seen"] == list(range(200, row["n_learned"], 100)) + [row["n_learned"]]
        weights = np.diff([100] + curve["samples_seen"])
        np.testing.assert_allclose(curve["running_accuracy"],
                                   np.cumsum(np.multiply(curve["chunk_accuracy"], weights)) / np.cumsum(weights))
    # The peers answer as scikit-learn does when it is fed the same stream.
    stream = load_stream("mnist", 500, 200, config.seed)
    knn = KNeighborsClassifier(n_neighbors=1, algorithm="brute").fit(stream.X_train, stream.y_train)
    assert rows["1-nn"]["test_accuracy"] == knn.score(stream.X_test, stream.y_test)
    sgd = SGDClassifier(loss="hinge", random_state=config.seed)
    for start in range(0, 500, 100):
        sgd.partial_fit(stream.X_train[start : start + 100], stream.y_train[start : start + 100], classes=np.arange(10))
    assert rows["sgd"]["test_accuracy"] == sgd.score(stream.X_test, stream.y_test)
    assert rows["1-nn"]["prototypes"] == 500 and rows["1-nn"]["parameters"] == 500 * 784
    assert rows["1-nn reservoir"]["prototypes"] == min(rows["pathway"]["prototypes"], 500)  # sized by the pathway
    assert rows["sgd"]["prototypes"] is None and rows["sgd"]["parameters"] == 10 * 784 + 10
    assert rows["hoeffding"]["n_learned"] == 150 and rows["hoeffding"]["capped"]
    assert not any(rows[name]["capped"] for name in LEARNERS if name != "hoeffding")
    assert rows["1-nn"]["test_accuracy"] > 0.8 and rows["sgd"]["test_accuracy"] > 0.6


def test_suite_class_incremental_forgets_for_sgd_not_for_1nn(mnist_run):
    _, result, _, _ = mnist_run
    entry = result.metrics["datasets"]["mnist"]
    study = entry["class_incremental"]
    assert list(study) == list(suite.INCREMENTAL_LEARNERS)
    for name, row in study.items():
        assert row["status"] == "ok", (name, row.get("error"))
        assert row["tasks"] == [[0, 1], [2, 3], [4, 5], [6, 7], [8, 9]] and row["task_sizes"] == [100] * 5
        assert row["shuffled"] == entry["learners"][name]["test_accuracy"]
        assert row["difference_points"] == pytest.approx(100 * (row["final"] - row["shuffled"]))
    # Sequential training forgets the earlier tasks; 1-NN keeps every sample, so order cannot change it.
    assert study["sgd"]["final"] < study["sgd"]["shuffled"] - 0.25
    assert study["sgd"]["final_per_task"][-1] > 0.8 and min(study["sgd"]["final_per_task"][:-1]) < 0.3
    assert study["1-nn"]["final"] == study["1-nn"]["shuffled"]
    assert study["sgd"]["accuracy_after_task"][0] > 0.9  # two digits alone are easy


def test_suite_writes_metrics_figures_report_and_goals(mnist_run):
    _, result, paths, out = mnist_run
    assert json.loads((out / "metrics.json").read_text()) == json.loads(json.dumps(result.metrics))
    for name in ("prequential_mnist.png", "class_incremental_mnist.png"):
        assert (out / name).stat().st_size > 5000
    assert set(paths.values()) == {out / name for name in
                                   ("metrics.json", "prequential_mnist.png", "class_incremental_mnist.png", "report.md")}
    report = (out / "report.md").read_text()
    rows = result.metrics["datasets"]["mnist"]["learners"]
    for name, row in rows.items():
        assert f"| {name} | {100 * row['test_accuracy']:.2f} % |" in report
    goals = {(g["goal"], g["dataset"]): g for g in result.metrics["goals"]}
    mnist_goal = goals[("MNIST subset: pathway at 95 % or more", "mnist")]
    assert mnist_goal["met"] == (rows["pathway"]["test_accuracy"] >= 0.95)
    storage_goal = goals[("pathway above 1-NN at equal storage and above SGD", "mnist")]
    assert storage_goal["met"] == (rows["pathway"]["test_accuracy"] >
                                   max(rows["1-nn reservoir"]["test_accuracy"], rows["sgd"]["test_accuracy"]))
    assert goals[("Fashion-MNIST: pathway above full 1-NN with at most 2 000 layer-2 neurons", "fashion-mnist")]["met"] is None
    lines = suite_report.summary(result)
    assert [row[0] for row in lines.rows] == [f"mnist: {name}" for name in LEARNERS]


def test_goal_of_a_failed_pathway_is_not_met_and_of_a_missing_peer_not_measured(mnist_run):
    import copy

    metrics = copy.deepcopy(mnist_run[1].metrics)
    rows = metrics["datasets"]["mnist"]["learners"]
    rows["pathway"] = {"status": "failed", "error": "ValueError: no"}
    del rows["1-nn"]
    goals = {g["goal"]: g for g in suite.goals(metrics) if g["dataset"] == "mnist"}
    assert goals["MNIST subset: pathway at 95 % or more"]["met"] is False
    assert goals["pathway above 1-NN at equal storage and above SGD"]["met"] is False
    assert goals["LBIHDR within 1 point of 1-NN"]["met"] is None


def test_fashion_mnist_stream_is_capped_stratified_and_scaled():
    if missing("fashion-mnist"):
        pytest.skip(missing("fashion-mnist"))
    stream = load_stream("fashion-mnist", n_train=1000, n_test=500, seed=1)
    assert stream.X_train.shape == (1000, 784) and stream.X_test.shape == (500, 784)
    assert stream.n_available == (60_000, 10_000) and stream.image_shape == (28, 28)
    assert np.bincount(stream.y_train).tolist() == [100] * 10 and np.bincount(stream.y_test).tolist() == [50] * 10
    assert stream.X_train.dtype == np.float64 and stream.X_train.max() == 1.0 and stream.X_train.min() == 0.0
    again = load_stream("fashion-mnist", n_train=1000, n_test=500, seed=1)
    np.testing.assert_array_equal(again.X_train, stream.X_train)


def test_cli_suite_writes_its_files(tmp_path):
    out = tmp_path / "run"
    result = runner.invoke(app, ["suite", "--datasets", "mnist", "--learners", "sgd,1-nn", "--n-train", "200",
                                 "--n-test", "100", "--no-class-incremental", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "prequential_mnist.png", "report.md"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics["datasets"]["mnist"]["learners"]) == ["1-nn", "sgd"]
    assert "class_incremental" not in metrics["datasets"]["mnist"]


CASES = [
    (["--datasets", "mnist,nope"], "--datasets"),
    (["--learners", "pathway,nope"], "--learners"),
    (["--learners", ""], "--learners"),
    (["--incremental-datasets", "scenes"], "--incremental-datasets"),
    (["--learners", "1-nn reservoir,sgd"], "--reservoir-capacity"),
    (["--out", "{tmp}/a_file"], "--out"),
]


@pytest.mark.parametrize("args, option", CASES, ids=[" ".join(a) for a, _ in CASES])
def test_cli_suite_bad_options_exit_2_before_any_work(tmp_path, args, option):
    (tmp_path / "a_file").write_text("not a folder")
    args = [a.format(tmp=tmp_path) for a in args]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "out")]
    result = runner.invoke(app, ["suite", *args])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"Error: {option}: "), result.output
    assert not (tmp_path / "out").exists()
