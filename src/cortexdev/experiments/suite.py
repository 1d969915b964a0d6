"""The online benchmark suite on real image streams: the pathway beside its peers, one pass, prequential.

For each data set of :mod:`cortexdev.experiments.streams` and each learner,
on the same shuffled training stream:

1. Prequential (test-then-train) pass in chunks of ``chunk`` samples: each
   chunk is predicted and scored, then learned (:func:`prequential`). The
   first chunk is learned untested (there is no model yet). Recorded: the
   accuracy of every chunk and the running (cumulative) accuracy against the
   samples seen.
2. After the pass: held-out test accuracy, balanced accuracy (mean per-class
   recall), storage (prototypes: vectors kept, None for a learner that keeps
   none; parameters: floats held), train ms per sample (time in
   ``partial_fit`` only, over the samples learned) and test ms per sample
   (one batched ``predict`` of the test set, over its size). Every learner
   first learns and predicts a few samples on a throw-away copy, untimed, so
   that compilation and the pathway's default filter bank (developed once per
   process) do not count as learning time.
3. Class-incremental continual learning (:func:`class_incremental`, on the
   data sets of ``incremental_datasets``): the same training samples split
   into tasks of ``task_size`` classes in label order ({0, 1}, {2, 3}, ...),
   learned task after task without replay; after each task, the accuracy on
   the held-out samples of every class seen so far. Anchor: on
   class-incremental Split-MNIST, sequential training, EWC and SI end near
   20 % and generative replay near 90 % (van de Ven, Siegelmann and Tolias,
   Nature Communications 11, 4069, 2020).

The river tree learns at most ``river_max_train`` samples (pure Python, about
10 ms a sample at 784 features); the pass, the prequential curve and the
train time then cover those. The ``1-nn reservoir`` holds as many samples as
the pathway keeps prototypes after its pass (``reservoir_capacity`` None),
which is why the pathway runs first. A learner that rejects the data
(ValueError or TypeError) is recorded as failed, with the message, and the
suite goes on.

Figures, report.md and the command-line summary are
:mod:`cortexdev.experiments.suite_report`'s.
"""

from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass, field

import numpy as np
from sklearn.metrics import balanced_accuracy_score

from cortexdev.experiments.protocol import prequential
from cortexdev.experiments.streams import DATASETS, LEARNERS, N_CLASSES, Stream, load_stream, make_learner, missing
from cortexdev.experiments.summary import Progress, no_progress

__all__ = [
    "Config", "Result", "DATASETS", "LEARNERS", "INCREMENTAL_LEARNERS", "ANCHORS", "problems", "check", "prequential",
    "class_tasks", "class_incremental", "evaluate", "goals", "dataset_run", "run",
]

INCREMENTAL_LEARNERS = ("pathway", "sgd", "mlp", "1-nn")
"""The learners of the class-incremental study, when they are among the suite's learners."""

ANCHORS = {
    "fashion_mnist_1nn": {"accuracy": 0.85, "what": "1-NN on Fashion-MNIST, every training sample (issue 16)"},
    "fashion_mnist_best_knn": {"accuracy": 0.86, "what": "best K-NN of the public Fashion-MNIST benchmark (Xiao et al. 2017)"},
    "softhebb_mnist": {"accuracy": 0.96, "what": "SoftHebb, a one-epoch Hebbian soft winner-take-all network, on MNIST "
                                                  "(Moraitis et al. 2022)"},
    "split_mnist_class_incremental": {
        "sequential": 0.20, "ewc": 0.20, "si": 0.20, "generative_replay": 0.90,
        "what": "class-incremental Split-MNIST, 5 tasks of 2 digits: sequential training, EWC and SI near 20 %, "
                "generative replay near 90 % (van de Ven et al., Nature Communications 2020)"},
}
"""Published numbers the report sets the run beside."""


@dataclass
class Config:
    """What the suite runs; defaults are the full data sets, every learner, one pass."""

    datasets: tuple[str, ...] = DATASETS
    """Data sets, from :data:`cortexdev.experiments.streams.DATASETS`."""
    learners: tuple[str, ...] = LEARNERS
    """Learners, from :data:`cortexdev.experiments.streams.LEARNERS`; run in that module's order."""
    n_train: int | None = None
    """Training samples per data set: a stratified sample of the seeded shuffle (None: all)."""
    n_test: int | None = None
    """Held-out test samples per data set, stratified (None: all)."""
    chunk: int = 100
    """Samples per prequential chunk: predicted together, then learned together."""
    incremental_datasets: tuple[str, ...] = ("fashion-mnist",)
    """Data sets on which the class-incremental study runs, among those of ``datasets`` (empty: none)."""
    task_size: int = 2
    """Classes per task of the class-incremental study, in label order."""
    pathway_params: dict = field(default_factory=dict)
    """Keyword arguments of :class:`cortexdev.pathway.SensorimotorPathway` (empty: its defaults)."""
    reservoir_capacity: int | None = None
    """Samples the ``1-nn reservoir`` holds (None: as many as the pathway's prototypes after its pass)."""
    river_max_train: int | None = None
    """Training samples the river tree learns, the first of the stream (None: all)."""
    mlp_hidden: int = 256
    """Units of the MLP's hidden layer."""
    seed: int = 0
    """Seeds the shuffles, the samples kept and every learner."""


@dataclass
class Result:
    """What :func:`run` returns."""

    config: Config
    metrics: dict
    """The content of metrics.json."""


def problems(config: Config) -> list[tuple[str, str]]:
    """(config field, message) for each setting the suite cannot run with, data that is absent included."""
    found = []
    for name, known, values in (("datasets", DATASETS, config.datasets), ("learners", LEARNERS, config.learners),
                                ("incremental_datasets", DATASETS, config.incremental_datasets)):
        unknown = [value for value in values if value not in known]
        if unknown or (not values and name != "incremental_datasets"):
            found.append((name, f"expected names among {', '.join(known)}, got {', '.join(map(repr, unknown)) or 'none'}"))
    for name in config.incremental_datasets:
        if name in N_CLASSES and N_CLASSES[name] <= config.task_size:
            found.append(("incremental_datasets", f"{name} has {N_CLASSES[name]} classes, too few for tasks of "
                                                  f"{config.task_size}: the class-incremental study needs two tasks or more"))
    for name, value, low in (("chunk", config.chunk, 1), ("task_size", config.task_size, 1), ("n_train", config.n_train, 1),
                             ("n_test", config.n_test, 1), ("reservoir_capacity", config.reservoir_capacity, 1),
                             ("river_max_train", config.river_max_train, 1)):
        if value is not None and (not isinstance(value, (int, np.integer)) or value < low):
            found.append((name, f"expected an integer of at least {low}, got {value!r}"))
    if "1-nn reservoir" in config.learners and "pathway" not in config.learners and config.reservoir_capacity is None:
        found.append(("reservoir_capacity", "the 1-nn reservoir is sized by the pathway's prototypes: add the pathway "
                                            "to the learners or give the reservoir a capacity"))
    if "hoeffding" in config.learners:
        try:
            import river  # noqa: F401
        except ImportError:
            found.append(("learners", "hoeffding needs river: pip install 'cortexdev[suite]'"))
    for name in config.datasets:
        reason = missing(name) if name in DATASETS else None
        if reason:
            found.append(("datasets", reason))
    return found


def check(config: Config) -> None:
    """ValueError naming every setting of :func:`problems`."""
    found = problems(config)
    if found:
        raise ValueError("; ".join(f"{name}: {message}" for name, message in found))


# ---------------------------------------------------------------- protocol
def _warm_up(learner, X, y, classes) -> None:
    """Learn and predict a few samples on a throw-away copy: compilation and cached banks, untimed."""
    spare = copy.deepcopy(learner)
    spare.partial_fit(X[:20], y[:20], classes)
    spare.predict(X[:2])


def evaluate(learner, stream: Stream, chunk: int, max_train: int | None = None, step=None) -> dict:
    """One prequential pass over the first ``max_train`` samples of ``stream`` (None: all), then the held-out test."""
    n = len(stream.y_train) if max_train is None else min(max_train, len(stream.y_train))
    X, y, classes = stream.X_train[:n], stream.y_train[:n], np.arange(len(stream.class_names))
    _warm_up(learner, X, y, classes)
    curve = prequential(learner, X, y, classes, chunk, step)
    began = time.perf_counter()
    predicted = learner.predict(stream.X_test)
    test_seconds = time.perf_counter() - began
    return {
        "status": "ok",
        "test_accuracy": float(np.mean(predicted == stream.y_test)),
        "balanced_accuracy": float(balanced_accuracy_score(stream.y_test, predicted)),
        "prototypes": learner.prototypes,
        "parameters": learner.parameters,
        "train_ms_per_sample": 1e3 * curve["learn_seconds"] / n,
        "test_ms_per_sample": 1e3 * test_seconds / len(stream.y_test),
        "prequential_final": curve["final"],
        "n_learned": n,
        "capped": n < len(stream.y_train),
        "prequential": curve,
    }


def class_tasks(y: np.ndarray, classes, task_size: int) -> list[np.ndarray]:
    """Indices of ``y`` per task: ``task_size`` classes each, in label order, stream order kept within a task."""
    classes = np.sort(np.asarray(classes))
    groups = [classes[i : i + task_size] for i in range(0, len(classes), task_size)]
    return [np.flatnonzero(np.isin(y, group)) for group in groups]


def class_incremental(make, stream: Stream, chunk: int, task_size: int, step=None) -> dict:
    """Learn ``stream``'s training samples task after task (no replay); after each, accuracy over the classes seen.

    ``make()`` builds a fresh learner. Returns the tasks' classes and sizes,
    ``accuracy_after_task`` (on the held-out samples of every class seen so
    far), ``final`` (over every class) and ``final_per_task`` (each task's
    held-out samples at the end).
    """
    classes = np.arange(len(stream.class_names))
    tasks = class_tasks(stream.y_train, classes, task_size)
    learner = make()
    after, done, seen = [], 0, np.zeros(0, dtype=np.int64)
    for task in tasks:
        for start in range(0, len(task), chunk):
            part = task[start : start + chunk]
            learner.partial_fit(stream.X_train[part], stream.y_train[part], classes)
            done += 1
            if step:
                step(done)
        seen = np.union1d(seen, np.unique(stream.y_train[task]))
        held = np.isin(stream.y_test, seen)
        after.append(float(np.mean(learner.predict(stream.X_test[held]) == stream.y_test[held])))
    correct = learner.predict(stream.X_test) == stream.y_test
    groups = [np.unique(stream.y_train[task]) for task in tasks]
    return {"tasks": [group.tolist() for group in groups], "task_sizes": [len(task) for task in tasks],
            "accuracy_after_task": after, "final": after[-1],
            "final_per_task": [float(np.mean(correct[np.isin(stream.y_test, group)])) for group in groups]}


# ------------------------------------------------------------------- goals
def _goal(text: str, dataset: str, rows: dict, describe, holds) -> dict:
    """One goal: ``rows`` maps learner to its result (None: not run), the goal's subject first.

    A subject that failed on the data does not meet the goal; a peer that is
    missing or failed leaves it unmeasured (``met`` None).
    """
    subject, row = next(iter(rows.items()))
    goal = {"goal": text, "dataset": dataset, "measured": None, "met": None}
    if row is not None and row["status"] != "ok":
        return {**goal, "measured": f"{subject} failed", "met": False}
    if any(r is None or r["status"] != "ok" for r in rows.values()):
        return goal
    return {**goal, "measured": describe(rows), "met": bool(holds(rows))}


def goals(metrics: dict) -> list[dict]:
    """Issue 16's goals, each with what this run measured and whether it is met (None: not measured here)."""
    datasets = metrics["datasets"]

    def rows(dataset: str, *names: str) -> dict:
        return {name: datasets.get(dataset, {}).get("learners", {}).get(name) for name in names}

    def accuracies(r: dict) -> str:
        return ", ".join(f"{name} {row['test_accuracy']:.4f}" for name, row in r.items())

    out = [
        _goal("Fashion-MNIST: pathway above full 1-NN with at most 2 000 layer-2 neurons", "fashion-mnist",
              rows("fashion-mnist", "pathway", "1-nn"), lambda r: f"{accuracies(r)}; {r['pathway']['prototypes']:,} prototypes",
              lambda r: r["pathway"]["test_accuracy"] > r["1-nn"]["test_accuracy"] and r["pathway"]["prototypes"] <= 2000),
        _goal("MNIST subset: pathway at 95 % or more", "mnist", rows("mnist", "pathway"), accuracies,
              lambda r: r["pathway"]["test_accuracy"] >= 0.95),
    ]
    for dataset, entry in datasets.items():
        out.append(_goal("pathway above 1-NN at equal storage and above SGD", dataset,
                         rows(dataset, "pathway", "1-nn reservoir", "sgd"), accuracies,
                         lambda r: r["pathway"]["test_accuracy"] > max(r["1-nn reservoir"]["test_accuracy"],
                                                                       r["sgd"]["test_accuracy"])))
        out.append(_goal("LBIHDR within 1 point of 1-NN", dataset, rows(dataset, "lbihdr", "1-nn"), accuracies,
                         lambda r: r["lbihdr"]["test_accuracy"] >= r["1-nn"]["test_accuracy"] - 0.01))
        if entry["data"]["image_shape"] == [28, 28]:
            out.append(_goal("pathway train at most 2 ms and test at most 1 ms per sample (28×28)", dataset,
                             rows(dataset, "pathway"),
                             lambda r: f"train {r['pathway']['train_ms_per_sample']:.3f} ms, "
                                       f"test {r['pathway']['test_ms_per_sample']:.3f} ms",
                             lambda r: r["pathway"]["train_ms_per_sample"] <= 2 and r["pathway"]["test_ms_per_sample"] <= 1))
    incremental = datasets.get("fashion-mnist", {}).get("class_incremental", {})
    out.append(_goal("class-incremental Fashion-MNIST: pathway's final accuracy within 3 points of its shuffled accuracy",
                     "fashion-mnist", {"pathway": incremental.get("pathway"),
                                       "shuffled": rows("fashion-mnist", "pathway")["pathway"]},
                     lambda r: f"final {r['pathway']['final']:.4f}, shuffled {r['shuffled']['test_accuracy']:.4f} "
                               f"({r['pathway']['difference_points']:+.1f} points)",
                     lambda r: r["pathway"]["difference_points"] >= -3))
    return out


# --------------------------------------------------------------------- run
def _failed(error: Exception) -> dict:
    return {"status": "failed", "error": f"{type(error).__name__}: {' '.join(str(error).split())}"}


def dataset_run(config: Config, dataset: str, progress: Progress | None = None) -> dict:
    """Every learner of ``config`` on one data set, then its class-incremental study where asked: its entry.

    A pure function of ``config`` and ``dataset`` (but for the timings), so
    the data sets can run as tasks of :func:`cortexdev.experiments.sweep.run_tasks`.
    """
    progress = progress or no_progress
    learners = [name for name in LEARNERS if name in config.learners]
    progress(0, None, f"{dataset}: loading")
    stream = load_stream(dataset, config.n_train, config.n_test, config.seed)
    entry = {"data": stream.describe(), "learners": {}}
    capacity = config.reservoir_capacity
    for name in learners:
        limit = config.river_max_train if name == "hoeffding" else None
        n_chunks = -(-min(len(stream.y_train), limit or len(stream.y_train)) // config.chunk)
        description = f"{dataset}: {name}"
        progress(0, n_chunks, description)
        began = time.perf_counter()
        try:
            learner = make_learner(name, config.seed, config.pathway_params, capacity, config.mlp_hidden)
            row = evaluate(learner, stream, config.chunk, limit, lambda done: progress(done, n_chunks, description))
        except (ValueError, TypeError) as error:
            row = _failed(error)
        row["seconds"] = time.perf_counter() - began
        entry["learners"][name] = row
        if name == "pathway" and capacity is None and row["status"] == "ok":
            capacity = row["prototypes"]
    if dataset in config.incremental_datasets:
        entry["class_incremental"] = _incremental(config, stream, entry["learners"], progress)
    return entry


def run(config: Config = Config(), progress: Progress | None = None, *, workers: int | None = None,
        scheduler: str | None = None, echo=print) -> Result:
    """Every learner on every data set of ``config``, then the class-incremental study where asked.

    ``progress(done, total, description)`` counts chunks, one stage per data
    set and learner (see :mod:`cortexdev.experiments.summary`). With
    ``workers`` (a local Dask cluster) or ``scheduler`` (an existing one),
    each data set is one task of :func:`cortexdev.experiments.sweep.run_tasks`
    (:func:`dataset_run`), and progress counts data sets; the results are
    the same but for the timings (docs/sweeps.md).
    """
    check(config)
    progress = progress or no_progress
    started = time.perf_counter()
    m: dict = {"datasets": {}}
    if workers is None and scheduler is None:
        for dataset in config.datasets:
            m["datasets"][dataset] = dataset_run(config, dataset, progress)
    else:
        from cortexdev.experiments.sweep import run_tasks

        tasks = [{"config": config, "dataset": dataset} for dataset in config.datasets]
        entries = run_tasks(dataset_run, tasks, workers=workers, scheduler=scheduler, progress=progress,
                            description="data sets", label=lambda task: task["dataset"], echo=echo)
        m["datasets"] = dict(zip(config.datasets, entries))
    m["goals"] = goals(m)
    m["anchors"] = ANCHORS
    m["seconds"] = time.perf_counter() - started
    m["config"] = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}
    return Result(config, m)


def _incremental(config: Config, stream: Stream, shuffled: dict, progress: Progress) -> dict:
    """The class-incremental study on ``stream`` for the incremental learners among the suite's."""
    out = {}
    n_chunks = sum(-(-len(task) // config.chunk) for task in class_tasks(stream.y_train, np.arange(len(stream.class_names)),
                                                                        config.task_size))
    for name in (name for name in INCREMENTAL_LEARNERS if name in config.learners):
        description = f"{stream.name}: class-incremental {name}"
        progress(0, n_chunks, description)
        try:
            row = class_incremental(lambda: make_learner(name, config.seed, config.pathway_params, mlp_hidden=config.mlp_hidden),
                                    stream, config.chunk, config.task_size, lambda done: progress(done, n_chunks, description))
            row["status"] = "ok"
        except (ValueError, TypeError) as error:
            row = _failed(error)
        if row["status"] == "ok" and shuffled.get(name, {}).get("status") == "ok":
            row["shuffled"] = shuffled[name]["test_accuracy"]
            row["difference_points"] = 100 * (row["final"] - row["shuffled"])
        out[name] = row
    return out
