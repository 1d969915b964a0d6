"""What an experiment hands the command line: progress while it runs, a summary table when it is done.

Every ``run(config, progress=None)`` calls ``progress(done, total, description)``
as it goes (``total`` None when it cannot be known up front; ``done`` 0 starts
a stage, which the command line draws as a bar of its own); every report
module's ``summary(result)`` returns a :class:`Summary`, which the command line
draws as one table and the lines under it. The command line itself knows no
metric keys and counts no steps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

__all__ = ["Progress", "Summary", "no_progress"]

Progress = Callable[[int, "int | None", str], None]
"""``progress(done, total, description)``: ``done`` of ``total`` steps of the stage ``description`` (0: it starts)."""


def no_progress(done: int, total: int | None, description: str) -> None:
    """The progress callback of a run nobody watches."""


@dataclass(frozen=True)
class Summary:
    """One table (first column a label, the others values) and the lines printed under it."""

    title: str
    """The table's title."""
    columns: tuple[str, ...] = ()
    """Column headers; the first column is left-aligned, the others right-aligned."""
    rows: list[tuple[str, ...]] = field(default_factory=list)
    """Rows of cells, as many as ``columns``; no rows: no table, only the notes."""
    notes: list[str] = field(default_factory=list)
    """Lines printed under the table."""
