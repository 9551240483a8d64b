"""Plots of runs (matplotlib on its Agg canvas, no screen needed).

The figure itself is built by :func:`hapticlab.plots.run_plot.run_figure`;
this module keeps the entry point the command line calls.
"""

from __future__ import annotations

from pathlib import Path


def plot_result(result, path: Path) -> Path:
    """Four stacked panels, position, forces, current and duty, written to ``path``
    (:mod:`hapticlab.plots.run_plot`); returns the path."""
    from .plots.run_plot import run_figure
    from .plots.style import save_figure

    return save_figure(run_figure(result), path)
