"""The metrics a sweep computes per run, from what the batch engine keeps.

:func:`hapticlab.engine.batch.simulate_batch` keeps per run the TCP position at every
tick ``x_k`` (m) and the share of ticks at an actuator limit; nothing else. So a sweep
offers, per run:

* ``stable``: Z-width's growth test (:mod:`hapticlab.analysis.zwidth`) on the positions:
  every ``x_k`` finite, ``max_k |x_k - x_0| <= 1 m`` (a 1-DoF device's travel is
  centimetres, as in :mod:`hapticlab.analysis.metrics`), and the peak deviation from rest
  over the last quarter of the run no larger than over its first quarter,
  ``max_{last q} |x_k - r| <= max_{first q} |x_k - r| + 1 nm``, ``q = N // 4``. Z-width
  knows its rest ``r`` (the push over the stiffness); a sweep takes the mean of the last
  quarter, which is the equilibrium of a run that settles. The test reads a run that
  should come to rest, so it is offered only under a constant operator (a hand whose
  motion, or a force whose profile, is a ``hold``): a moving hand's forced response
  would read as growth;
* ``max_penetration_m``: ``max_k max_objects`` of the depth inside each environment
  object, as :func:`hapticlab.analysis.metrics.summarize` (0 outside every wall);
* ``saturated_fraction``: the share of ticks whose duty was beyond [-1, 1] or in which
  the current limit acted (the engine's own count);
* ``max(position_m)`` ``= max_k |x_k|``, ``rms(position_m)`` ``= sqrt(mean_k x_k^2)``,
  ``final(position_m)`` ``= x_{N-1}``.

The metrics of ``compare`` that need the force, the velocity or the current
(free-space force, apparent mass and damping, rendered stiffness, transparency error),
and max, rms or final of any signal but ``position_m``, are refused with a message
saying they are not available yet: the batch engine does not keep those signals.
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import ParameterError

#: metric names available now, each computed by :func:`compute`
PLAIN = ("stable", "max_penetration_m", "saturated_fraction")
#: ``max(S)``, ``rms(S)``, ``final(S)``: the signals the batch engine keeps
REDUCTIONS = ("max", "rms", "final")
KEPT_SIGNALS = ("position_m",)
#: names that exist elsewhere (``compare``) but need signals the batch does not keep
NOT_YET = ("free_space_force_rms_N", "apparent_mass_kg", "apparent_damping_Ns_per_m",
           "rendered_stiffness_N_per_m", "transparency_error_N")
DEFAULT = PLAIN
#: m: a deviation below this counts as rest in the growth test
REST_TOLERANCE_M = 1e-9

_REDUCTION = re.compile(r"^(\w+)\(([\w.]+)\)$")


def allowed_text() -> str:
    return ", ".join([*PLAIN, *(f"{r}(position_m)" for r in REDUCTIONS)])


def check_metric(name, where: str = "metrics") -> str:
    """``name`` if the sweep can compute it; a clear error otherwise."""
    if not isinstance(name, str):
        raise ParameterError(f"{where} = {name!r} is not allowed: must be a metric name "
                             f"(one of {allowed_text()})")
    if name in PLAIN:
        return name
    if name in NOT_YET:
        raise ParameterError(
            f"{where} = {name!r} is not available yet: it needs the force, velocity or "
            "current signals, which the batch engine does not keep (it keeps position_m "
            f"and the saturated fraction); available: {allowed_text()}")
    match = _REDUCTION.match(name)
    if match and match.group(1) in REDUCTIONS:
        if match.group(2) in KEPT_SIGNALS:
            return name
        raise ParameterError(
            f"{where} = {name!r} is not available yet: the batch engine keeps only "
            f"position_m of a run's signals; available: {allowed_text()}")
    raise ParameterError(f"{where} = {name!r} is not allowed: unknown metric; available: "
                         f"{allowed_text()}")


def growth_stable(positions: np.ndarray) -> np.ndarray:
    """The ``stable`` test of the module docstring, per row of ``positions`` (runs x
    ticks)."""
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

        _KERNEL.extend((growth, wall_depth))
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


def compute(name: str, positions: np.ndarray, saturated: np.ndarray,
            environments) -> np.ndarray:
    """Metric ``name`` per run: ``positions`` (runs x ticks, m), ``saturated`` (per run),
    ``environments`` (one :class:`~hapticlab.environment.Environment` per run)."""
    x = np.asarray(positions, dtype=np.float64)
    if name == "stable":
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
    kind = _REDUCTION.match(name).group(1)
    if kind == "max":
        return np.max(np.abs(x), axis=1)
    if kind == "rms":
        return np.sqrt(np.mean(x**2, axis=1))
    return x[:, -1].copy()
