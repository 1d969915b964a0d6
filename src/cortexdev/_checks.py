"""Parameter and input checks shared by every learner: one wording, one place.

Each check raises a ``ValueError`` or ``TypeError`` that says what was
expected and what came, and never changes its argument.
"""

from __future__ import annotations

import contextlib
import numbers

import numpy as np

__all__ = [
    "MAX_COUNT", "MAX_MAGNITUDE", "check_array", "has_state", "has_learned", "check_int", "check_learner", "is_int", "check_unit_interval", "check_schedule", "check_numeric", "check_finite_scale",
    "check_label_kind", "unchanged_on_error",
]

MAX_MAGNITUDE = 1e75
"""The largest |value| a learner accepts in its data (inputs, targets, rewards).

The learners square their inputs (norms, covariances, cosines) and CCIPCA
squares its estimates ``v ~ lambda e`` with ``lambda ~ x**2``, so fourth
powers of the data appear; at 1e75 they stay below 1e300, with room for sums
over features and sample counts below float64's 1.8e308.
"""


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


def check_square_images(name: str, X, side: int) -> np.ndarray:
    """``X`` as (n, side, side) images, from that shape or flattened (n, side²): numeric, non-empty, finite, in scale."""
    X = check_numeric(name, X)
    if X.ndim == 2 and X.shape[1] == side * side:
        X = X.reshape(len(X), side, side)
    if X.ndim != 3 or X.shape[1:] != (side, side):
        raise ValueError(f"{name} must have shape (n, {side}, {side}) or (n, {side * side}), got {X.shape}")
    if len(X) == 0:
        raise ValueError(f"{name} is an empty batch (0 samples)")
    if not np.all(np.isfinite(X)):
        raise ValueError(f"{name} contain NaN or infinity")
    return check_finite_scale(name, X)


def check_finite_scale(name: str, array, limit: float = MAX_MAGNITUDE) -> np.ndarray:
    """``array`` as an ndarray, if its values are finite and at most ``limit`` in magnitude; ValueError otherwise.

    Values that are finite but so large that their squares or products
    overflow would leave a learner's state NaN or infinite (see
    :data:`MAX_MAGNITUDE`); integer and bool arrays are always within it.
    """
    array = np.asarray(array)
    if array.size and array.dtype.kind == "f":
        peak = np.maximum(np.max(array), -np.min(array))  # NaN propagates; no |array| temporary
        if not peak <= limit:
            if not np.all(np.isfinite(array)):
                raise ValueError(f"{name} contains NaN or infinity")
            raise ValueError(
                f"{name} must have values of magnitude at most {limit:g} (their squares and products must stay "
                f"finite), got values up to {float(peak):.3g}; rescale the data"
            )
    return array


def check_label_kind(name: str, labels, classes, classes_name: str = "classes_") -> None:
    """ValueError if ``labels`` are strings and ``classes`` numbers, or the reverse (scikit-learn refuses the mix)."""
    kind, known = _label_kind(labels), _label_kind(classes)
    if kind != known:
        raise ValueError(
            f"{name} holds {kind} labels {np.asarray(labels).ravel()[:5].tolist()}, but {classes_name} holds {known} "
            f"labels {np.asarray(classes).ravel()[:5].tolist()}: labels must be of one kind (refit to change them)"
        )


def _label_kind(labels) -> str:
    labels = np.asarray(labels)
    if labels.dtype.kind in "US":
        return "string"
    if labels.dtype.kind != "O":
        return "number"
    strings = sum(isinstance(label, str) for label in labels.ravel())
    return "string" if strings == labels.size else "number" if strings == 0 else "mixed"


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


# ------------------------------------------------ loaded state (a learner's _check_state, called by io.load)
MAX_COUNT = 2**62
"""Largest count, age or index a loaded state may hold: leaves room to add to it in int64."""


def check_array(name: str, value, dtype, shape, *, low=None, high=None) -> np.ndarray:
    """``value``, if it is an ndarray of ``dtype`` and ``shape``, finite, within [low, high]; ValueError otherwise.

    For the ``_check_state`` of a learner (module docstring): the message
    names the array and says what was expected and what came.

    Parameters
    ----------
    name : str
        The attribute, as the message should name it.
    value : object
    dtype : numpy dtype
        Exactly this dtype (the compiled kernels take no other).
    shape : tuple of int or None
        The length of each axis; None where any length is fine.
    low, high : number or None
        Bounds of the values (inclusive); None is no bound. Floating arrays
        must be finite in any case.

    Examples
    --------
    >>> check_array("ages_", np.array([1, 0]), np.int64, (2,), low=1)
    Traceback (most recent call last):
    ...
    ValueError: ages_ must hold values in [1, None], got values in [0, 1]
    """
    dtype = np.dtype(dtype)
    wanted = "(" + ", ".join("any" if size is None else str(size) for size in shape) + ("," if len(shape) == 1 else "") + ")"
    if type(value) is not np.ndarray:
        raise ValueError(f"{name} must be a {dtype} array of shape {wanted}, got {type(value).__name__}")
    if value.dtype != dtype or value.ndim != len(shape) or any(
        size is not None and got != size for got, size in zip(value.shape, shape)
    ):
        raise ValueError(f"{name} must be a {dtype} array of shape {wanted}, got {value.dtype} of shape {value.shape}")
    if value.size:
        if dtype.kind in "fc" and not np.isfinite(value).all():
            raise ValueError(f"{name} must be finite, got NaN or infinity")
        if low is not None or high is not None:
            least, most = value.min(), value.max()
            if (low is not None and least < low) or (high is not None and most > high):
                raise ValueError(f"{name} must hold values in [{low}, {high}], got values in [{least}, {most}]")
    return value


def check_int(name: str, value, low=0, high=MAX_COUNT) -> int:
    """``value`` as an int, if it is an integer (not a bool) in [low, high]; ValueError otherwise (for ``_check_state``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not low <= value <= high:
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


def check_learner(name: str, value, cls) -> None:
    """ValueError unless ``value`` is an instance of ``cls`` (a class or tuple of classes), for ``_check_state``."""
    if not isinstance(value, cls):
        names = " or ".join(c.__qualname__ for c in (cls if isinstance(cls, tuple) else (cls,)))
        raise ValueError(f"{name} must be a {names}, got {type(value).__qualname__}")


def has_state(obj, names, what: str) -> bool:
    """True if ``obj`` holds every attribute in ``names``, False if it holds none; ValueError if only some (for ``_check_state``).

    ``what`` names the object in the message, e.g. "the layer".
    """
    present = [name for name in names if name in vars(obj)]
    if present and len(present) < len(names):
        raise ValueError(f"{what} holds {', '.join(present)} but not all of {', '.join(names)}")
    return bool(present)


def has_learned(obj, key: str, what: str, suffix: str = "") -> bool:
    """True if ``obj`` holds ``key``; False if it holds no learned attribute (``name_``); ValueError if it holds some but not ``key``."""
    if key in vars(obj):
        return True
    learned = [name for name in vars(obj) if name.endswith("_") and not name.startswith("_")]
    if learned:
        raise ValueError(f"{what} holds {', '.join(learned)} but no {key}{suffix}")
    return False

