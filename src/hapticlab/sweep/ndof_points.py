"""Run points of an n-joint sweep through the n-joint batch, one table per batch.

The n-joint form of :mod:`.points`: each run's scenario is built the full way
(:func:`hapticlab.scenario.scenario_from_dict` on the base with the run's values, so a
run that cannot be built fails with that function's line, naming the run), put in the
buffer of its group (what one call of
:func:`hapticlab.engine.articulated_batch.simulate_articulated_batch` shares: the
mechanism, the joints, the task axes, the number of planes, a hand or none, the
duration, period and sub-steps), and a buffer of ``chunk_size`` runs is run at once, in
sub-batches whose signals fit :data:`hapticlab.sweep.metrics.RESULTS_BYTES`. Its
metrics (:mod:`.ndof_metrics`) become the rows; the ``warnings`` column is always there
(an n-joint figure may be NaN: it says why).
"""

from __future__ import annotations

from ..engine.articulated_batch import ArticulatedRun, simulate_articulated_batch
from ..errors import HapticlabError
from ..scenario import scenario_from_dict
from . import metrics, ndof_metrics
from .spec import SweepError, SweepSpec

#: float64 signals a tick per joint and per task axis (at most; the run's own names
#: are what :func:`hapticlab.engine.articulated_run.simulate_articulated` records)
_PER_JOINT, _PER_AXIS = 8, 4


def _label(spec: SweepSpec, values: tuple) -> str:
    return ", ".join(f"{p} = {v!r}" for p, v in zip(spec.columns, values, strict=True))


def as_run(scenario) -> ArticulatedRun:
    """The batch's run of an :class:`~hapticlab.scenario_articulated.ArticulatedScenario`."""
    return ArticulatedRun(scenario.device, scenario.law, scenario.hand,
                          scenario.initial_joint_angles, scenario.held_start,
                          scenario.force_ramp_time, scenario.seed)


def group_key(scenario) -> tuple:
    """What the runs of one batch call share (the module's docstring)."""
    device = scenario.device
    law = scenario.law
    return (type(device.mechanism).__name__, device.dof, device.task_dim, law.name,
            law.packed.size, law.output.size, law.environment_table.shape,
            scenario.duration, scenario.period, scenario.substeps, scenario.method)


def batch_size(scenario) -> int:
    """Runs a sub-batch, so that their signals fit :data:`metrics.RESULTS_BYTES`."""
    from ..timing import tick_count

    ticks = tick_count(scenario.duration, scenario.period, scenario.substeps)
    device = scenario.device
    per_run = 8 * ticks * (1 + _PER_JOINT * device.dof + _PER_AXIS * device.task_dim)
    return max(1, metrics.RESULTS_BYTES // per_run)


def run_scenarios(spec_metrics, scenarios) -> tuple[list[dict], list[str]]:
    """The metric columns and warnings of each of ``scenarios`` (one group), run through
    the n-joint batch in sub-batches."""
    first = scenarios[0]
    size = batch_size(first)
    values, warnings = [], []
    for start in range(0, len(scenarios), size):
        part = scenarios[start:start + size]
        results = simulate_articulated_batch([as_run(s) for s in part], first.duration,
                                             first.period, first.substeps, first.method)
        if start == 0:
            ndof_metrics.check_signals(spec_metrics, results[0])
        for res in results:
            v, w = ndof_metrics.run_metrics(spec_metrics, res)
            values.append(v)
            warnings.append(w)
    return values, warnings


def _run_chunk(spec: SweepSpec, buffer: list):
    """One batch: ``buffer`` holds ``(run, values, scenario)`` of runs in one group."""
    import pandas as pd

    values, warnings = run_scenarios(spec.metrics, [b[2] for b in buffer])
    columns: dict = {path: [b[1][j] for b in buffer] for j, path in enumerate(spec.columns)}
    for name in spec.metric_columns:
        columns[name] = [v[name] for v in values]
    columns["warnings"] = warnings
    return pd.DataFrame(columns, index=pd.Index([b[0] for b in buffer], name="run"))


def run_points(spec: SweepSpec, points, chunk_size: int):
    """Run ``points`` (``(run, values)`` pairs) of an n-joint ``spec``; yield one table per
    batch as soon as it is measured (the local sweep and a Dask worker alike)."""
    buffers: dict[tuple, list] = {}
    for index, values in points:
        try:
            scenario = scenario_from_dict(spec.scenario_dict(values), spec.base_dir,
                                          spec.source)
        except HapticlabError as err:
            raise SweepError(f"run {index} ({_label(spec, values)}): {err}") from None
        key = group_key(scenario)
        buffers.setdefault(key, []).append((index, values, scenario))
        if len(buffers[key]) >= chunk_size:
            yield _run_chunk(spec, buffers.pop(key))
    for key in list(buffers):
        yield _run_chunk(spec, buffers.pop(key))
