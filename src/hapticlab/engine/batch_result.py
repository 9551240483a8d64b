"""A batch's result (:class:`BatchResult`) and the checks every 1-DoF batch makes before
it runs (:func:`check_batch`), shared by :func:`hapticlab.engine.batch.simulate_batch` and
the n-joint tick's batch (:func:`hapticlab.engine.one_dof_route.simulate_batch_on_tick`).

A module of their own, importing neither the batch nor the route: :mod:`.batch` runs its
batches on the route, so the route must not import :mod:`.batch` (a circle of modules,
tests/test_layering.py); it imports these from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..controllers.base import Controller
from ..errors import ParameterError
from .result import SimulationResult
from .simulation import Simulation

__all__ = ["BatchResult", "check_batch"]


@dataclass
class BatchResult:
    """``position_m[r, k]``: run ``r`` at tick ``k``; ``time_s``; ``saturated_fraction[r]``."""

    time_s: np.ndarray
    position_m: np.ndarray
    saturated_fraction: np.ndarray
    #: with ``keep="results"``: one :class:`SimulationResult` per run, else None
    results: list[SimulationResult] | None = None


def check_batch(controllers: list[Controller], simulation: Simulation, initial_positions,
                keep: str) -> np.ndarray:
    """What a 1-DoF batch checks before it runs (one line naming what is wrong): ``keep``,
    at least one run, one architecture with one parameter layout, one period and one
    number of objects; returns each run's start (m)."""
    if keep not in ("positions", "results"):
        raise ParameterError(f"simulate_batch: keep = {keep!r} is not allowed: must be "
                             "'positions' or 'results'")
    if not controllers:
        raise ParameterError("simulate_batch: no runs")
    first = controllers[0]
    for c in controllers:
        if c.kernel is not first.kernel or c.packed.size != first.packed.size:
            raise ParameterError("simulate_batch: every run must use one architecture with "
                                 f"one parameter layout ({first.name!r})")
        if c.period != first.period or c.environment_table.shape != \
                first.environment_table.shape:
            raise ParameterError("simulate_batch: every run must share the period and the "
                                 "number of environment objects")
    n_runs = len(controllers)
    x0 = (np.full(n_runs, simulation.initial_position) if initial_positions is None
          else np.asarray(initial_positions, dtype=np.float64))
    if x0.shape != (n_runs,) or not np.all(np.isfinite(x0)):
        raise ParameterError(f"initial_positions: need {n_runs} finite positions (m)")
    return x0
