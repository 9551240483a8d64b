"""Several trials measured at once on the batch engine, the same figures as one by one.

:func:`measure_batch` gives, for a list of trials of one architecture, what
:func:`hapticlab.tune.objectives.measure` gives for each: every standard scenario
runs as one :func:`hapticlab.engine.batch.simulate_batch` over the trials
(``keep="results"``: one :class:`SimulationResult` per run, the signals of
``simulate()`` with the sensors' noise off, so a device with sensor noise is
measured one by one instead), and the stiffness bisection runs its steps across
the trials in lockstep: at each step every trial's next wall is run in one batch
per push (the push depends on the wall below ``2 F_stall / d``, so the trials are
grouped by it). Each trial's bisection takes the same steps it takes alone, so
the figures are identical, not close (tested).
"""

from __future__ import annotations

import numpy as np

from ..analysis.metrics import summarize
from ..compare import STIFFNESS_SEARCH, row_metrics, standard_scenarios
from ..engine import Simulation
from ..engine.batch import simulate_batch
from ..environment import Environment, Wall
from . import objectives


def _noisy(device) -> bool:
    return device.current_sensor.current_noise > 0 or (
        device.force_sensor is not None and device.force_sensor.force_noise > 0)


def _stable_many(device, cls, params_list, stiffnesses) -> list[bool]:
    """Whether each trial is stable on the bisection's wall of its own stiffness."""
    out: list[bool | None] = [None] * len(params_list)
    groups: dict[float, list[int]] = {}
    for i, k in enumerate(stiffnesses):
        final = min(0.5 * device.stall_force, 0.5 * k * device.end_stops.upper_end_stop)
        groups.setdefault(final, []).append(i)
    for index in groups.values():
        controllers = [cls(params_list[i], device,
                           Environment((Wall(0.0, 1.0, float(stiffnesses[i])),)),
                           device.clock.sample_period) for i in index]
        push = objectives.bisection_push(device, float(stiffnesses[index[0]]))
        batch = simulate_batch(controllers, push, Simulation(duration=3.0), keep="results")
        for i, res in zip(index, batch.results, strict=True):
            out[i] = bool(summarize(res)["stable"])
    return out


def _bisect_many(device, cls, params_list) -> list[tuple[float, str]]:
    """:func:`hapticlab.tune.objectives.max_stable_stiffness` for every trial at once."""
    n = len(params_list)
    low, high = STIFFNESS_SEARCH
    at_low = _stable_many(device, cls, params_list, [low] * n)
    at_high = _stable_many(device, cls, params_list, [high] * n)
    result: list[tuple[float, str] | None] = [None] * n
    open_ = []
    for i in range(n):
        if not at_low[i]:
            result[i] = (low, "<")
        elif at_high[i]:
            result[i] = (high, ">=")
        else:
            open_.append(i)
    lo = {i: np.log(low) for i in open_}
    hi = {i: np.log(high) for i in open_}
    for _ in range(objectives.STIFFNESS_STEPS):
        if not open_:
            break
        mids = {i: 0.5 * (lo[i] + hi[i]) for i in open_}
        ok = _stable_many(device, cls, [params_list[i] for i in open_],
                          [float(np.exp(mids[i])) for i in open_])
        for i, stable in zip(open_, ok, strict=True):
            lo[i], hi[i] = (mids[i], hi[i]) if stable else (lo[i], mids[i])
    for i in open_:
        result[i] = (float(np.exp(lo[i])), "=")
    return result


def measure_batch(device, architecture, values_list, area: bool = False) -> list[dict]:
    """:func:`hapticlab.tune.objectives.measure` of each trial in ``values_list``."""
    from ..errors import ParameterError

    cls = objectives._class(architecture)
    if _noisy(device) or len(values_list) < 2:
        return [objectives.measure(device, cls, v, area) for v in values_list]
    try:
        return _measure_batch(device, cls, values_list, area)
    except ParameterError as err:
        if "simulate_batch" not in str(err):
            raise
        # trials whose parameters change the packed layout cannot share one batch
        return [objectives.measure(device, cls, v, area) for v in values_list]


def _measure_batch(device, cls, values_list, area) -> list[dict]:
    params_list = [cls.Params(**{k.split(".", 1)[1]: x for k, x in v.items()})
                   for v in values_list]
    scenarios = standard_scenarios(device)
    rows: list[dict] = [{} for _ in params_list]
    for sc in scenarios:
        controllers = [cls(p, device, sc.environment, device.clock.sample_period)
                       for p in params_list]
        batch = simulate_batch(controllers, sc.operator, Simulation(duration=sc.duration),
                               keep="results")
        for r, res in zip(rows, batch.results, strict=True):
            r[sc.name] = row_metrics(res, sc.measures)
    bisections = _bisect_many(device, cls, params_list)
    return [objectives.finish(device, cls, p, scenarios, r, k, rel, area)
            for p, r, (k, rel) in zip(params_list, rows, bisections, strict=True)]
