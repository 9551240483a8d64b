"""The metrics a sweep computes per run: compare's figures, and any signal's max, rms or
final value.

Two routes, chosen per sweep from the metrics it names:

**From positions** (:func:`hapticlab.engine.batch.simulate_batch`'s default, which keeps
per run only the TCP position at every tick ``x_k`` (m) and the share of ticks at an
actuator limit; the fast route, used when every metric of the sweep is one of these):

* ``zwidth_stable``: Z-width's growth test (:mod:`hapticlab.analysis.zwidth`) on the
  positions: every ``x_k`` finite, ``max_k |x_k - x_0| <= 1 m`` (a 1-DoF device's travel
  is centimetres, as in :mod:`hapticlab.analysis.metrics`), and the peak deviation from
  rest over the last quarter of the run no larger than over its first quarter,
  ``max_{last q} |x_k - r| <= max_{first q} |x_k - r| + 1 nm``, ``q = N // 4``. Z-width
  knows its rest ``r`` (the push over the stiffness); a sweep takes the mean of the last
  quarter, which is the equilibrium of a run that settles. The test reads a run that
  should come to rest, so it is offered only under a constant operator (a hand whose
  motion, or a force whose profile, is a ``hold``): a moving hand's forced response
  would read as growth. It is the growth half of Z-width's judgement only: Z-width also
  calls a run unstable when the TCP leaves the wall, which holds there because every
  map run starts half again as deep as its equilibrium; a sweep's runs start where the
  scenario says. So a bounded limit cycle smaller than the start's transient (a wall
  chattering against a saturated drive on the thesis device) passes this test, and
  ``stable`` (compare's verdict, below) is the judgement to read on such devices;
* ``max_penetration_m``: ``max_k max_objects`` of the depth inside each environment
  object, as :func:`hapticlab.analysis.metrics.summarize` (0 outside every wall);
* ``saturated_fraction``: the share of ticks whose duty was beyond [-1, 1] or in which
  the current limit acted (the engine's own count);
* ``max(position_m)`` ``= max_k |x_k|``, ``rms(position_m)`` ``= sqrt(mean_k x_k^2)``,
  ``final(position_m)`` ``= x_{N-1}``.

**From whole runs** (``simulate_batch(..., keep="results")``: every signal of
:func:`hapticlab.engine.simulate.simulate`, sensor noise off, in sub-batches of at most
:data:`RESULTS_BYTES` of logs): the figures of ``compare``
(:func:`hapticlab.compare.row_metrics`, the same function on the same signals):

* ``stable``: compare's verdict (:func:`hapticlab.analysis.metrics.stability_verdict`),
  for any operator;
* ``free_space_force_rms_N``, ``free_space_force_peak_N``, ``apparent_mass_kg``,
  ``apparent_damping_Ns_per_m``, ``rendered_stiffness_N_per_m``,
  ``meets_thesis_min_stiffness``, ``transparency_error_N``;
* ``max(S)`` ``= max_k |S_k|``, ``rms(S)`` ``= sqrt(mean_k S_k^2)``, ``final(S)``
  ``= S_{N-1}`` of any signal ``S`` of a run (:data:`SIGNALS`, or ``controller.NAME``
  of the architecture's internal signals).

A figure compare cannot measure on a run (no contact for a rendered stiffness, no free
motion for a free-space force) is NaN in the table, and the run's ``warnings`` column
says why, as do the figures measured on a run judged unstable (compare's
``warnings``). A sweep with no whole-run metric has no ``warnings`` column: its figures
are exact for every run.
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import ParameterError

#: from positions: the fast route
POSITION_METRICS = ("zwidth_stable", "max_penetration_m", "saturated_fraction")
#: compare's figures (:func:`hapticlab.compare.row_metrics`), from whole runs
RESULT_METRICS = ("stable", "free_space_force_rms_N", "free_space_force_peak_N",
                  "apparent_mass_kg", "apparent_damping_Ns_per_m",
                  "rendered_stiffness_N_per_m", "meets_thesis_min_stiffness",
                  "transparency_error_N")
PLAIN = POSITION_METRICS + RESULT_METRICS
REDUCTIONS = ("max", "rms", "final")
#: the signals of every run (:func:`hapticlab.engine.simulate.result_from_logs`); a
#: controller's own are ``controller.NAME``
SIGNALS = ("position_m", "velocity_m_per_s", "current_A", "hand_position_m", "hand_force_N",
           "environment_force_N", "friction_force_N", "duty_commanded", "duty_applied",
           "voltage_V", "saturated", "current_limited", "at_end_stop", "actuator_work_J",
           "measured_position_m", "measured_velocity_m_per_s", "measured_current_A",
           "measured_force_N", "controller.duty_command")
DEFAULT = ("stable", "max_penetration_m", "saturated_fraction")
#: m: a deviation below this counts as rest in the growth test
REST_TOLERANCE_M = 1e-9
#: bytes of logs one sub-batch of whole runs may hold (with the signals made from them)
RESULTS_BYTES = 64 * 2**20

_REDUCTION = re.compile(r"^(\w+)\(([\w.]+)\)$")


def allowed_text() -> str:
    return ", ".join([*PLAIN, "max(S)", "rms(S)", "final(S)"]) + \
        f" (S a signal: {', '.join(SIGNALS)}, or controller.NAME)"


def check_metric(name, where: str = "metrics") -> str:
    """``name`` if the sweep can compute it; a clear error otherwise. A ``controller.NAME``
    signal is checked against the architecture when the runs are made
    (:func:`check_signals`)."""
    if not isinstance(name, str):
        raise ParameterError(f"{where} = {name!r} is not allowed: must be a metric name "
                             f"({allowed_text()})")
    if name in PLAIN:
        return name
    match = _REDUCTION.match(name)
    if match and match.group(1) in REDUCTIONS:
        signal = match.group(2)
        if signal in SIGNALS or signal.startswith("controller.") and signal.count(".") == 1:
            return name
        raise ParameterError(f"{where} = {name!r} is not allowed: no signal {signal!r}; "
                             f"signals: {', '.join(SIGNALS)}, or controller.NAME")
    raise ParameterError(f"{where} = {name!r} is not allowed: unknown metric; allowed: "
                         f"{allowed_text()}")


def signal_of(name: str) -> str | None:
    """The signal a reduction ``max(S)`` reads, or None for a plain metric."""
    match = _REDUCTION.match(name)
    return match.group(2) if match else None


def needs_results(metrics) -> bool:
    """Whether any metric needs whole runs (not positions alone)."""
    return any(m in RESULT_METRICS or signal_of(m) not in (None, "position_m")
               for m in metrics)


def needs_port_work(metrics) -> bool:
    return any(signal_of(m) == "actuator_work_J" for m in metrics)


def check_signals(metrics, result, architecture: str) -> None:
    """Every reduction's signal is one of ``result``'s; a clear error otherwise."""
    for m in metrics:
        signal = signal_of(m)
        if signal is not None and signal not in result.signals:
            have = ", ".join(s for s in result.names if s != "time_s")
            raise ParameterError(f"metrics: {m!r} is not allowed for architecture "
                                 f"{architecture!r}: its runs have no signal {signal!r}; "
                                 f"signals: {have}")


def growth_stable(positions: np.ndarray) -> np.ndarray:
    """The ``zwidth_stable`` test of the module docstring, per row of ``positions`` (runs
    x ticks)."""
    x = np.ascontiguousarray(positions, dtype=np.float64)
    out = np.zeros(x.shape[0], dtype=np.bool_)
    if x.shape[0]:
        q = max(x.shape[1] // 4, 1)
        with np.errstate(invalid="ignore"):
            rest = np.mean(x[:, -q:], axis=1)  # numpy's pairwise sum, as before
        _kernels()[0](x, rest, REST_TOLERANCE_M, out)
    return out


_KERNEL: list = []


def _kernels():
    """The growth test and the walls' penetration compiled, one pass per row over every
    core (numpy's forms made several passes over a chunk's positions, together half the
    engine's time for 2 s runs)."""
    if not _KERNEL:
        import numba as nb

        @nb.njit(parallel=True, cache=True)
        def growth(x, rests, tolerance, out):
            n_runs, n = x.shape
            q = max(n // 4, 1)
            for r in nb.prange(n_runs):
                ok = True
                for k in range(n):
                    if not np.isfinite(x[r, k]) or abs(x[r, k] - x[r, 0]) > 1.0:
                        ok = False
                        break
                if not ok:
                    continue
                rest = rests[r]
                first = 0.0
                for k in range(q):
                    first = max(first, abs(x[r, k] - rest))
                last = 0.0
                for k in range(n - q, n):
                    last = max(last, abs(x[r, k] - rest))
                out[r] = not last > first + tolerance

        @nb.njit(parallel=True, cache=True)
        def wall_depth(x, positions, sides, out):
            # max_k max_walls max(0, side (x_k - position)): Wall.penetration's floats; a
            # NaN position gives NaN, as numpy's maximum does
            for r in nb.prange(x.shape[0]):
                peak = 0.0
                for k in range(x.shape[1]):
                    if np.isnan(x[r, k]):
                        peak = np.nan
                        break
                    for w in range(positions.shape[1]):
                        peak = max(peak, max(0.0, sides[r, w] * (x[r, k] - positions[r, w])))
                out[r] = peak

        @nb.njit(parallel=True, cache=True)
        def growth_and_depth(x, rests, tolerance, positions, sides, stable, depth):
            # both in one pass over each row while it is in cache (each alone reads a
            # chunk's positions from memory: together they were 6 us of a 2 s run's 190);
            # the same floats and verdicts as growth and wall_depth
            n_runs, n = x.shape
            q = max(n // 4, 1)
            for r in nb.prange(n_runs):
                ok = True
                peak = 0.0
                rest = rests[r]
                first = 0.0
                last = 0.0
                for k in range(n):
                    xk = x[r, k]
                    if not np.isfinite(xk) or abs(xk - x[r, 0]) > 1.0:
                        ok = False
                    if np.isnan(xk):
                        peak = np.nan
                    elif not np.isnan(peak):
                        for w in range(positions.shape[1]):
                            peak = max(peak, max(0.0, sides[r, w] * (xk - positions[r, w])))
                    if k < q:
                        first = max(first, abs(xk - rest))
                    if k >= n - q:
                        last = max(last, abs(xk - rest))
                depth[r] = peak
                stable[r] = ok and not last > first + tolerance

        _KERNEL.extend((growth, wall_depth, growth_and_depth))
    return _KERNEL


def _walls(environments) -> list | None:
    """``[(positions, sides)]`` per object index when every run has the same number of
    objects and all are walls (:meth:`hapticlab.environment.Wall.penetration`), else
    None."""
    from ..environment import Wall

    counts = {len(env.objects) for env in environments}
    if len(counts) != 1 or any(type(o) is not Wall for env in environments
                               for o in env.objects):
        return None
    return [(np.array([env.objects[i].position for env in environments]),
             np.array([env.objects[i].side for env in environments]))
            for i in range(counts.pop())]


def reduce(kind: str, values: np.ndarray) -> np.ndarray:
    """``max``, ``rms`` or ``final`` along the last axis (the ticks)."""
    if kind == "max":
        return np.max(np.abs(values), axis=-1)
    if kind == "rms":
        return np.sqrt(np.mean(values**2, axis=-1))
    return values[..., -1].copy()


def compute_all(names, positions: np.ndarray, saturated: np.ndarray,
                environments) -> dict[str, np.ndarray]:
    """Every position metric of ``names`` per run, as :func:`compute` gives each; the
    growth test and the walls' penetration in one pass when both are asked and every
    object is a wall."""
    wanted = [n for n in names if n in POSITION_METRICS or signal_of(n) == "position_m"]
    out: dict[str, np.ndarray] = {}
    if "zwidth_stable" in wanted and "max_penetration_m" in wanted:
        walls = _walls(environments)
        if walls:
            x = np.ascontiguousarray(positions, dtype=np.float64)
            q = max(x.shape[1] // 4, 1)
            with np.errstate(invalid="ignore"):
                rests = np.mean(x[:, -q:], axis=1)  # as growth_stable takes it
            stable, depth = np.zeros(x.shape[0], dtype=np.bool_), np.zeros(x.shape[0])
            _kernels()[2](x, rests, REST_TOLERANCE_M, np.stack([p for p, _ in walls], 1),
                          np.stack([d for _, d in walls], 1), stable, depth)
            out["zwidth_stable"], out["max_penetration_m"] = stable, depth
    for name in wanted:
        if name not in out:
            out[name] = compute(name, positions, saturated, environments)
    return out


def compute(name: str, positions: np.ndarray, saturated: np.ndarray,
            environments) -> np.ndarray:
    """Position metric ``name`` per run: ``positions`` (runs x ticks, m), ``saturated``
    (per run), ``environments`` (one :class:`~hapticlab.environment.Environment` per
    run)."""
    x = np.asarray(positions, dtype=np.float64)
    if name == "zwidth_stable":
        return growth_stable(x)
    if name == "saturated_fraction":
        return np.asarray(saturated, dtype=np.float64)
    if name == "max_penetration_m":
        walls = _walls(environments)
        if walls is not None:  # every run's objects are walls: the same floats, compiled
            out = np.zeros(x.shape[0])
            if walls:
                _kernels()[1](np.ascontiguousarray(x), np.stack([p for p, _ in walls], 1),
                              np.stack([d for _, d in walls], 1), out)
            return out
        return np.array([float(np.max(env.penetration(row))) if env.objects else 0.0
                         for env, row in zip(environments, x, strict=True)])
    return reduce(_REDUCTION.match(name).group(1), x)


def from_results(metrics, results) -> tuple[dict[str, np.ndarray], list[str]]:
    """The whole-run metrics of ``metrics`` for each of ``results``
    (:class:`~hapticlab.engine.result.SimulationResult`), and each run's warnings
    joined by ``"; "`` (compare's, for the figures asked: empty when every figure is a
    valid measurement)."""
    from ..compare import FIGURE_NAMES, row_metrics

    wanted = [m for m in metrics if m in RESULT_METRICS]
    measures = tuple(m for m in wanted if m in FIGURE_NAMES)
    out = {m: np.empty(len(results), dtype=bool if m == "stable" else np.float64)
           for m in metrics if m not in POSITION_METRICS}
    warnings = []
    for r, res in enumerate(results):
        notes: list[str] = []
        if wanted:
            row = row_metrics(res, measures)
            for m in wanted:
                value = row[m]
                out[m][r] = np.nan if value is None else value
            notes = row["warnings"]
        for m in metrics:
            signal = signal_of(m)
            if signal is not None and m not in POSITION_METRICS:
                out[m][r] = reduce(_REDUCTION.match(m).group(1), res[signal])
        warnings.append("; ".join(notes))
    return out, warnings
