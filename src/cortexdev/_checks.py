"""Parameter and input checks shared by every learner: one wording, one place.

Each check raises a ``ValueError`` or ``TypeError`` that says what was
expected and what came, and never changes its argument.
"""

from __future__ import annotations

import contextlib
import numbers

import numpy as np

__all__ = ["is_int", "check_unit_interval", "check_schedule", "check_numeric", "unchanged_on_error"]


def is_int(value) -> bool:
    """An integer that is not a bool (``True`` is an ``int`` to Python, never a count here)."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def check_unit_interval(name: str, value) -> float:
    """``value`` as a float, if it is a real number in [0, 1] (not a bool); ValueError otherwise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be a number in [0, 1], got {value!r}")
    return float(value)


def check_schedule(schedule, name: str = "schedule") -> None:
    """TypeError unless ``schedule`` is None or an :class:`~cortexdev.plasticity.AmnesicSchedule`."""
    from cortexdev.plasticity import AmnesicSchedule  # plasticity imports this module

    if schedule is not None and not isinstance(schedule, AmnesicSchedule):
        raise TypeError(f"{name} must be an AmnesicSchedule or None, got {type(schedule).__name__}")


def check_numeric(name: str, array) -> np.ndarray:
    """``array`` as an ndarray of numbers (bool included), else TypeError naming the dtype that came."""
    array = np.asarray(array)
    if array.dtype == object or not (np.issubdtype(array.dtype, np.number) or array.dtype == bool):
        raise TypeError(f"{name} must be numeric, got dtype {array.dtype}")
    return array


@contextlib.contextmanager
def unchanged_on_error(obj):
    """Restore ``obj``'s attributes if the body raises, so a rejected call leaves the object as it was.

    The attributes are restored as objects, not copied: the body must not
    mutate an existing array in place before it has validated its input.
    """
    saved = dict(vars(obj))
    try:
        yield
    except BaseException:
        vars(obj).clear()
        vars(obj).update(saved)
        raise
