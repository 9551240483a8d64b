"""Run points of a sweep through the batch engine, one table per batch.

Each run's controller is built as it is enumerated, from the parts its axis values change
(:class:`hapticlab.sweep.build.RunBuilder`), and put in the buffer of its group (runs that
share the kernel, the period, the number of environment objects, the operator and the
``[simulation]`` table: what one call of :func:`hapticlab.engine.batch.simulate_batch`
needs in common); a buffer of ``chunk_size`` runs is run at once, the rest at the end.
The local sweep (:func:`hapticlab.sweep.run.run_sweep`) runs every point through
:func:`run_points`, and a Dask worker a chunk of them (:mod:`hapticlab.sweep.dist`): both
import this module, and neither imports the other's.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..engine.batch import simulate_batch
from ..errors import HapticlabError
from ..scenario import scenario_from_dict
from . import metrics
from .build import RunBuilder
from .spec import SweepError, SweepSpec

#: the most runs in one batch, unless told (memory: that many runs' positions)
DEFAULT_CHUNK_SIZE = 1000


def _hold_only(op) -> str | None:
    """Why ``zwidth_stable`` cannot judge the runs of this operator, or None."""
    signal = getattr(op, "motion", None) if op.kind == "hand" else getattr(op, "force", None)
    kind = getattr(signal, "kind", None)
    if kind != "hold":
        return (f"metric zwidth_stable is not allowed for a moving operator (operator "
                f"{op.kind} with a {kind} signal): from positions alone it judges runs under a "
                "constant operator (a hold), and a moving hand's forced response would read as "
                "growth; metric stable (compare's verdict) judges any operator")
    return None


def _label(spec: SweepSpec, values: tuple) -> str:
    return ", ".join(f"{p} = {v!r}" for p, v in zip(spec.columns, values, strict=True))


def _results_batch_size(controllers, simulation) -> int:
    """Runs per sub-batch so that their logs fit :data:`metrics.RESULTS_BYTES`."""
    from ..engine.articulated_tick import JOINT_LOG_SIZE, TASK_LOG_SIZE
    from ..timing import tick_count

    first = controllers[0]
    ticks = tick_count(simulation.duration, first.period, simulation.substeps)
    # the one tick's logs at n = 1 (simulate_batch runs it: the joint's, the TCP's, the
    # law's output), and about as many columns again of signals made from them
    per_run = 8 * ticks * 2 * (JOINT_LOG_SIZE + TASK_LOG_SIZE + first.output_size)
    return max(1, metrics.RESULTS_BYTES // per_run)


def _whole_runs(spec: SweepSpec, controllers, operator, simulation):
    """Positions, saturated shares, whole-run metrics and warnings of ``controllers``,
    in sub-batches whose logs fit in memory."""
    sim = dataclasses.replace(simulation, port_work=metrics.needs_port_work(spec.metrics))
    size = _results_batch_size(controllers, sim)
    positions, saturated, values, warnings = [], [], [], []
    for start in range(0, len(controllers), size):
        res = simulate_batch(controllers[start:start + size], operator, sim, keep="results")
        if start == 0:
            metrics.check_signals(spec.metrics, res.results[0], controllers[0].name)
        v, w = metrics.from_results(spec.metrics, res.results)
        positions.append(res.position_m)
        saturated.append(res.saturated_fraction)
        values.append(v)
        warnings += w
    joined = {m: np.concatenate([v[m] for v in values]) for m in values[0]}
    return np.concatenate(positions), np.concatenate(saturated), joined, warnings


def _column(name: str, values):
    """A metric's column: ``meets_thesis_min_stiffness`` is a nullable boolean (compare's
    None, it cannot say, is NA); others as computed (NaN: not measured, see warnings)."""
    if name == "meets_thesis_min_stiffness":
        import pandas as pd

        return pd.array([None if np.isnan(v) else bool(v) for v in values], dtype="boolean")
    return values


def _run_chunk(spec: SweepSpec, buffer: list):
    """One batch: ``buffer`` holds ``(run, values, environment, controller, operator,
    simulation)`` of runs in one group."""
    import pandas as pd

    operator, simulation = buffer[0][4], buffer[0][5]
    if "zwidth_stable" in spec.metrics:
        why = _hold_only(operator)
        if why:
            raise SweepError(why)
    controllers = [b[3] for b in buffer]
    environments = [b[2] for b in buffer]
    whole: dict = {}
    warnings = None
    if metrics.needs_results(spec.metrics):
        positions, saturated, whole, warnings = _whole_runs(spec, controllers, operator,
                                                            simulation)
    else:
        res = simulate_batch(controllers, operator, simulation)
        positions, saturated = res.position_m, res.saturated_fraction
    columns: dict = {}
    for j, path in enumerate(spec.columns):
        columns[path] = [b[1][j] for b in buffer]
    from_positions = metrics.compute_all(spec.metrics, positions, saturated, environments)
    for name in spec.metrics:
        columns[name] = _column(name, whole[name]) if name in whole else from_positions[name]
    if warnings is not None:
        columns["warnings"] = warnings
    index = pd.Index([b[0] for b in buffer], name="run")
    return pd.DataFrame(columns, index=index)


def run_points(spec: SweepSpec, points, chunk_size: int = DEFAULT_CHUNK_SIZE):
    """Run ``points`` (``(run, values)`` pairs) of ``spec``; yield one table per batch as
    soon as it is measured. The local sweep runs every point through it; a Dask worker
    runs a chunk of points (:mod:`hapticlab.sweep.dist`). An n-joint sweep's points run
    through :func:`hapticlab.sweep.ndof_points.run_points`."""
    if spec.articulated:
        from .ndof_points import run_points as run_articulated_points

        yield from run_articulated_points(spec, points, chunk_size)
        return
    buffers: dict[tuple, list] = {}
    builder = RunBuilder(spec, scenario_from_dict(spec.base, spec.base_dir, spec.source))
    for index, values in points:
        try:
            environment, ctrl, operator, simulation, key = builder.build(values)
        except HapticlabError as err:
            raise SweepError(f"run {index} ({_label(spec, values)}): {err}") from None
        buffers.setdefault(key, []).append((index, values, environment, ctrl, operator,
                                            simulation))
        if len(buffers[key]) >= chunk_size:
            yield _run_chunk(spec, buffers.pop(key))
    for key in list(buffers):
        yield _run_chunk(spec, buffers.pop(key))
