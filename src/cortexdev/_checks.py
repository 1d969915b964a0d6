"""Small predicates shared by the parameter checks of every learner."""

from __future__ import annotations

import numbers

__all__ = ["is_int"]


def is_int(value) -> bool:
    """An integer that is not a bool (``True`` is an ``int`` to Python, never a count here)."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)
