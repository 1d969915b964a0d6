"""Shared pieces of the benchmark scripts: interleaved timing, machine and BLAS description, tables.

Import it after the script has pinned the BLAS thread count (the scripts set
the environment variables before anything imports NumPy).
"""

import os
import platform
import statistics
import time

import numba
import numpy as np
import scipy
import sklearn
from threadpoolctl import threadpool_info

__all__ = ["interleaved_medians", "machine", "blas_summary", "print_table"]


def interleaved_medians(jobs: dict, repeats: int) -> tuple[dict, dict]:
    """Median seconds of ``work(prepare())`` for each ``name: (prepare, work)``, timing only ``work``.

    Each round runs every job once, in turn, so a slow spell of a shared
    machine hits all of them alike and their ratios stay comparable. One
    untimed round comes first (numba compilation, caches). Returns the
    medians and the last result of each job.
    """
    times = {name: [] for name in jobs}
    results = {}
    for round_ in range(repeats + 1):
        for name, (prepare, work) in jobs.items():
            state = prepare()
            start = time.perf_counter()
            results[name] = work(state)
            if round_:
                times[name].append(time.perf_counter() - start)
    return {name: statistics.median(values) for name, values in times.items()}, results


def machine() -> dict:
    """CPU model, usable cores and library versions, as the report prints them."""
    cpu = "unknown"
    with open("/proc/cpuinfo") as cpuinfo:
        for line in cpuinfo:
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return {
        "cpu": cpu,
        "cores": len(os.sched_getaffinity(0)),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "scikit-learn": sklearn.__version__,
        "numba": numba.__version__,
    }


def blas_summary() -> list[str]:
    """One line per thread pool threadpoolctl sees (BLAS and OpenMP), with its thread count."""
    return [
        f"{pool['internal_api']} {pool.get('version')} ({pool.get('threading_layer', '?')} threading, "
        f"{pool.get('architecture', '?')}), num_threads={pool['num_threads']}: {_library(pool['filepath'])}"
        for pool in threadpool_info()
    ]


def _library(path: str) -> str:
    """A shared library's path from its package folder on (``numpy.libs/libscipy_openblas...so``)."""
    parts = os.path.normpath(path).split(os.sep)
    return os.path.join(*parts[-2:]) if len(parts) >= 2 else path


def _is_number(text: str) -> bool:
    """A number, a blank cell, or numbers joined by " / " (e.g. "3192 / 3588")."""
    if text == "":
        return True
    try:
        for part in text.split(" / "):
            float(part)
    except ValueError:
        return False
    return True


def print_table(header, rows):
    """A plain-text table: numeric columns right-aligned, text columns left-aligned."""
    lines = [[str(cell) for cell in line] for line in [header, *rows]]
    columns = list(zip(*lines))
    widths = [max(len(cell) for cell in column) for column in columns]
    numeric = [all(_is_number(cell) for cell in column[1:]) for column in columns]
    for i, line in enumerate(lines):
        print("  ".join(cell.rjust(w) if right else cell.ljust(w) for cell, w, right in zip(line, widths, numeric)).rstrip())
        if i == 0:
            print("  ".join("-" * w for w in widths))
