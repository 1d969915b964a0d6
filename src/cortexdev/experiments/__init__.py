"""Experiments that regenerate the dissertation's tables and figures.

Each module has a ``Config`` dataclass (one documented field per knob), a
``run(config) -> Result`` that seeds everything up front and then loops, and
a ``write(result, out_dir)`` that saves ``metrics.json``, figures and
``report.md``.
"""
