"""Independent runs (folds, seeds, drives) as tasks: in-process, on a local Dask cluster or on an existing one.

A sweep is a list of tasks, each ``function(**task)`` for one module-level,
pure ``function`` and a small picklable ``task`` dict (a config and a seed, a
fold's name): the result depends on the task alone, so it is the same, bit
for bit, wherever it ran. Results are plain data (metrics dicts), never
learners passed between machines; a task loads the data it needs itself.

Where the tasks run:

- neither ``workers`` nor ``scheduler``: in this process, one after another;
  Dask is not imported;
- ``workers=N``: a ``LocalCluster`` of N single-threaded worker processes,
  BLAS (OpenBLAS, OpenMP, MKL) pinned to one thread in each, closed when the
  sweep ends; its dashboard address is echoed when it starts;
- ``scheduler=ADDRESS``: the Dask cluster already listening there (whose
  workers must have ``cortexdev`` and its data installed, docs/sweeps.md).

Faults: a worker that dies mid-task (killed, out of memory) has its task
rerun on another worker by the scheduler, up to ``allowed_failures`` deaths
per task (set on the local cluster's scheduler; an existing scheduler keeps
its own ``distributed.scheduler.allowed-failures``). A task that raises is
not retried (it is pure: it would raise again); the other tasks finish, and
then :class:`SweepError` lists every failed task with its config and error,
and carries the results of those that succeeded.
"""

from __future__ import annotations

import logging
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from cortexdev.experiments.summary import Progress, no_progress

__all__ = ["run_tasks", "SweepError", "TaskFailure", "BLAS_THREADS"]

BLAS_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""Each worker process's environment: one BLAS thread (the learners call small BLAS kernels, benchmarks/)."""


@dataclass(frozen=True)
class TaskFailure:
    """A task that raised: where it stood in the sweep, its arguments and its error."""

    index: int
    """Position of the task in the list given to :func:`run_tasks`."""
    task: Mapping[str, Any]
    """The task's keyword arguments."""
    error: str
    """``ExceptionType: message``."""
    traceback: str
    """The formatted traceback (from the worker, where it ran on one)."""


class SweepError(RuntimeError):
    """Raised after every task ran when some raised: ``failures`` (:class:`TaskFailure`) and ``results``.

    ``results`` is in task order, None where the task failed.
    """

    def __init__(self, failures: list[TaskFailure], results: list):
        self.failures = failures
        self.results = results
        lines = [f"task {f.index} {dict(f.task)!r} raised {f.error}" for f in failures]
        super().__init__(f"{len(failures)} of {len(results)} tasks failed (the others finished):\n" + "\n".join(lines))


def run_tasks(
    function: Callable[..., Any],
    tasks: Sequence[Mapping[str, Any]],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Progress | None = None,
    description: str = "tasks",
    label: Callable[[Mapping[str, Any]], str] | None = None,
    summarize: Callable[[Any], str] | None = None,
    echo: Callable[[str], None] = print,
    allowed_failures: int = 3,
) -> list:
    """``[function(**task) for task in tasks]``, in task order, in-process or on Dask.

    Parameters
    ----------
    function : callable
        A module-level function (workers import it by name), pure in its arguments.
    tasks : sequence of dicts
        Keyword arguments of each call; picklable and small (configs, seeds, names).
    workers : int, optional
        Run on a fresh ``LocalCluster`` of this many single-threaded worker processes.
    scheduler : str, optional
        Run on the Dask scheduler at this address (``tcp://host:8786``). At most
        one of ``workers`` and ``scheduler``; neither: in this process.
    progress : callable, optional
        ``progress(done, total, description)`` (:mod:`cortexdev.experiments.summary`):
        0 when the sweep starts, then once per finished task, in the order they finish.
    description, label, summarize
        The progress stage's name, each task's name in its line (default:
        its index) and what the line says of a task's result (default:
        ``"done"``): ``"{description}: {label(task)}: {summarize(result)}"``,
        or ``"...: failed: {error}"``.
    echo : callable
        Where each task's line is written, once, as the task finishes (in
        the order they finish), and the local cluster's dashboard address.
    allowed_failures : int
        Worker deaths a task survives on the local cluster before it is
        reported as failed (``distributed.scheduler.allowed-failures``).

    Raises
    ------
    SweepError
        After all tasks ran, when some raised (or lost more workers than allowed).
    """
    if workers is not None and scheduler is not None:
        raise ValueError(f"give workers or scheduler, not both (got workers={workers!r}, scheduler={scheduler!r})")
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers!r}")
    tasks = list(tasks)
    progress = progress or no_progress
    results: list = [None] * len(tasks)
    failures: list[TaskFailure] = []

    progress(0, len(tasks), description)
    if workers is None and scheduler is None:
        outcomes = _in_process(function, tasks)
    else:
        outcomes = _on_dask(function, tasks, workers, scheduler, echo, allowed_failures)
    for done, (index, outcome) in enumerate(outcomes, start=1):
        name = label(tasks[index]) if label is not None else f"task {index}"
        if isinstance(outcome, TaskFailure):
            failures.append(outcome)
            line = f"{description}: {name}: failed: {outcome.error}"
        else:
            results[index] = outcome
            line = f"{description}: {name}: {summarize(outcome) if summarize is not None else 'done'}"
        echo(line)
        progress(done, len(tasks), line)
    if failures:
        raise SweepError(sorted(failures, key=lambda f: f.index), results)
    return results


def _failure(index: int, task: Mapping[str, Any], error: BaseException, trace=None) -> TaskFailure:
    trace = trace if trace is not None else error.__traceback__
    return TaskFailure(index, task, f"{type(error).__name__}: {error}",
                       "".join(traceback.format_exception(type(error), error, trace)))


def _call(function, task):
    """``function(**task)`` on a worker (the task's keys never meet ``Client.submit``'s own keywords)."""
    return function(**task)


def _in_process(function, tasks):
    """Yield ``(index, result or TaskFailure)`` for each task in turn, in this process."""
    for index, task in enumerate(tasks):
        try:
            outcome = function(**task)
        except Exception as error:  # noqa: BLE001 -- reported with its task once the others ran
            outcome = _failure(index, task, error)
        yield index, outcome


def _dashboard(cluster) -> str:
    """The dashboard's address, and what its pages need when bokeh is missing (Dask then serves only that notice)."""
    link = cluster.dashboard_link
    if not link:
        return "none"
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return f"{link} (its pages need bokeh: pip install bokeh)"
    return link


def _on_dask(function, tasks, workers, scheduler, echo, allowed_failures):
    """Yield ``(index, result or TaskFailure)`` as the tasks finish on Dask."""
    import dask
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if workers is not None:
        # The scheduler reads allowed-failures when it is created.
        with dask.config.set({"distributed.scheduler.allowed-failures": allowed_failures}):
            # silence_logs: the nannies' warnings as the cluster closes (a worker slow to exit is killed) are noise.
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, env=BLAS_THREADS,
                                   silence_logs=logging.ERROR)
        echo(f"Dask local cluster: {workers} worker processes, one thread each; dashboard: {_dashboard(cluster)}")
    try:
        with Client(cluster if cluster is not None else scheduler) as client:
            # pure=False: equal tasks are still run (and rerun) as tasks of their own; no retries on
            # an exception (a pure task raises again), reruns after worker deaths are the scheduler's.
            futures = [client.submit(_call, function, task, pure=False, retries=0) for task in tasks]
            index_of = {future.key: index for index, future in enumerate(futures)}
            for future in as_completed(futures):
                index = index_of[future.key]
                if future.status == "finished":
                    yield index, future.result()
                else:
                    yield index, _failure(index, tasks[index], future.exception(), future.traceback())
    finally:
        if cluster is not None:
            cluster.close()
