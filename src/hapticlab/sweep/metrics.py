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
    x = np.asarray(positions, dtype=np.float64)
    finite = np.all(np.isfinite(x), axis=1)
    with np.errstate(invalid="ignore"):
        travel_ok = np.max(np.abs(x - x[:, :1]), axis=1) <= 1.0
        q = max(x.shape[1] // 4, 1)
        rest = np.mean(x[:, -q:], axis=1, keepdims=True)
        dev = np.abs(x - rest)
        grows = dev[:, -q:].max(axis=1) > dev[:, :q].max(axis=1) + REST_TOLERANCE_M
    return finite & travel_ok & ~grows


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
        return np.array([float(np.max(env.penetration(row))) if env.objects else 0.0
                         for env, row in zip(environments, x, strict=True)])
    kind = _REDUCTION.match(name).group(1)
    if kind == "max":
        return np.max(np.abs(x), axis=1)
    if kind == "rms":
        return np.sqrt(np.mean(x**2, axis=1))
    return x[:, -1].copy()
