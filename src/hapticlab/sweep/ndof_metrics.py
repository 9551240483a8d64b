"""The metrics of a sweep (and of tune) on an n-joint device, from each run's signals.

A run of :func:`hapticlab.engine.articulated_run.simulate_articulated` keeps the true
TCP ``x_k`` (task axes), the hand's force ``F_hand,k``, and per joint the current
``i_j,k`` and the drive's limit flags. With ``N`` ticks, the *settled window* is the
last quarter, ``k >= N - q``, ``q = max(N // 4, 1)`` (as the 1-DoF growth test cuts
its quarters, :mod:`.metrics`), and ``d_p(x) = max(0, p - n . x)`` the penetration
of plane ``(n, p, k_p)`` (:mod:`hapticlab.environment.plane`):

* ``max_penetration_m`` ``= max_k max_planes d_p(x_k)`` (0 with no plane), the
  n-joint run's summary's figure (:func:`~hapticlab.engine.articulated_run.task_summary`);
* ``settled_penetration_m`` ``d_s = mean_window d_c(x_k)``, ``c`` the *contact plane*:
  the plane deepest on average over the window;
* ``static_penetration_m`` ``= F / k_c``, ``F = mean_window (-n_c . F_hand,k)``: the
  hand's push into the contact plane at rest over its stiffness, the penetration at
  which a spring of ``k_c`` holds it (the issue's "settling at F/k");
* ``penetration_error_m`` ``= d_s - F / k_c``: what the device renders beside the
  ideal spring (quantisation, friction, the gravity compensation's one-count error);
* ``rendered_stiffness_N_per_m`` ``= F / d_s``: the stiffness the hand feels;
* ``max_current_A``, per joint ``j``: ``max_k |i_j,k|``;
* ``saturated_fraction``, per joint: the share of ticks in which joint ``j``'s duty
  was beyond [-1, 1] or its current limit acted;
* ``max(S)`` ``= max_k |S_k|``, ``rms(S)`` ``= sqrt(mean_k S_k^2)``, ``final(S)``
  ``= S_{N-1}`` of any signal ``S`` of the run (``joint.1.current_A``,
  ``tcp_position_m.y``, ...; checked against the first run's signals).

The per-joint metrics are one column a joint, ``joint.<j>.<metric>``
(:func:`columns`). A figure that is not a valid measurement is NaN and the run's
``warnings`` says why: no plane, no contact over the window (``d_s = 0``), no hand
(``F`` undefined), a hand that does not push into the plane (``F <= 0``), a plane of
no stiffness, or a window that has not settled (the penetration's peak-to-peak over
it above :data:`SETTLED_SHARE` of ``d_s`` and above :data:`SETTLED_FLOOR_M`). The
run summary's own warnings (a diverged run, a joint at its limits) are added.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

#: metrics of one number a run
TASK_METRICS = ("max_penetration_m", "settled_penetration_m", "static_penetration_m",
                "penetration_error_m", "rendered_stiffness_N_per_m")
#: metrics of one number a joint
JOINT_METRICS = ("max_current_A", "saturated_fraction")
PLAIN = TASK_METRICS + JOINT_METRICS
REDUCTIONS = ("max", "rms", "final")
DEFAULT = ("max_penetration_m", "penetration_error_m", "max_current_A", "saturated_fraction")
#: the settled window's peak-to-peak penetration, as a share of its mean, above which the
#: run has not settled
SETTLED_SHARE = 0.1
#: m: a peak-to-peak below this counts as settled whatever the mean (a few encoder counts
#: of the PHANToM along its TCP, 23-30 um a count)
SETTLED_FLOOR_M = 1e-4

_REDUCTION = re.compile(r"^(\w+)\(([\w.]+)\)$")


def allowed_text() -> str:
    return ", ".join([*PLAIN, "max(S)", "rms(S)", "final(S)"]) + \
        " (S a signal of the n-joint run, e.g. joint.0.current_A, tcp_position_m.y)"


def check_metric(name, where: str = "metrics") -> str:
    """``name`` if an n-joint sweep can compute it; one line otherwise (a reduction's
    signal is checked against the runs' signals when the first run is made)."""
    if isinstance(name, str):
        if name in PLAIN:
            return name
        match = _REDUCTION.match(name)
        if match and match.group(1) in REDUCTIONS:
            return name
    raise ParameterError(f"{where} = {name!r} is not allowed for an n-joint device: allowed: "
                         f"{allowed_text()}")


def columns(metrics, dof: int) -> tuple[str, ...]:
    """The table's metric columns: a per-joint metric as ``joint.<j>.<name>``."""
    out: list[str] = []
    for m in metrics:
        out += [f"joint.{j}.{m}" for j in range(dof)] if m in JOINT_METRICS else [m]
    return tuple(out)


def check_signals(metrics, result) -> None:
    """Every reduction's signal is one of ``result``'s; one line otherwise."""
    for m in metrics:
        match = _REDUCTION.match(m)
        if match and match.group(2) not in result.signals:
            have = ", ".join(s for s in result.names if s != "time_s")
            raise ParameterError(f"metrics: {m!r} is not allowed: the n-joint runs have no "
                                 f"signal {match.group(2)!r}; signals: {have}")


def _reduce(kind: str, values: np.ndarray) -> float:
    if kind == "max":
        return float(np.max(np.abs(values)))
    if kind == "rms":
        return float(np.sqrt(np.mean(values**2)))
    return float(values[-1])


@dataclass(frozen=True)
class _PlaneRow:
    normal: np.ndarray
    position: float
    stiffness: float


def _planes(table: np.ndarray, task: int) -> list[_PlaneRow]:
    """The planes of a law's environment table (:data:`PLANE_ROW` rows), by name."""
    from ..environment.plane import PLANE_ROW

    row = PLANE_ROW.sized(task=task)
    return [_PlaneRow(r[row.slice("normal")].copy(), float(r[row.offset("position_m")]),
                      float(r[row.offset("stiffness_N_per_m")])) for r in table]


def contact(result) -> dict:
    """The settled window's contact figures of one run (the module's docstring):
    ``settled``, ``static``, ``error``, ``rendered`` (NaN where not measured) and
    ``notes`` (why)."""
    device = result.context["device"]
    planes = _planes(result.context["law"].environment_table, device.task_dim)
    hand = result.context.get("hand")
    axes = device.task_axes
    x = np.column_stack([result[f"tcp_position_m.{a}"] for a in axes])
    q = max(x.shape[0] // 4, 1)
    window = x[-q:]
    nan = math.nan
    out = {"settled": nan, "static": nan, "error": nan, "rendered": nan, "notes": []}
    if not planes:
        out["notes"].append("no plane: the contact figures are not measured")
        return out
    if not np.all(np.isfinite(window)):
        out["notes"].append("the TCP is not finite over the last quarter: the contact "
                            "figures are not measured")
        return out
    depths = [np.maximum(0.0, p.position - window @ np.asarray(p.normal)) for p in planes]
    c = int(np.argmax([float(np.mean(d)) for d in depths]))
    plane, depth = planes[c], depths[c]
    settled = float(np.mean(depth))
    out["settled"] = settled
    if settled <= 0.0:
        out["notes"].append("the TCP is off every plane over the last quarter: no contact to "
                            "read a static penetration or a rendered stiffness from")
        return out
    spread = float(np.max(depth) - np.min(depth))
    if spread > SETTLED_SHARE * settled and spread > SETTLED_FLOOR_M:
        out["settled"] = nan
        out["notes"].append(f"the penetration of plane {c} varies by {spread:.3g} m over the "
                            f"last quarter (mean {settled:.3g} m): not settled, the contact "
                            "figures are not measured")
        return out
    if hand is None:
        out["notes"].append("no hand: no push F to set F/k against")
        return out
    f_hand = np.column_stack([result[f"hand_force_N.{a}"] for a in axes])[-q:]
    push = float(np.mean(-(f_hand @ np.asarray(plane.normal))))
    if not push > 0.0:
        out["notes"].append(f"the hand does not push into plane {c} over the last quarter "
                            f"(mean {push:.3g} N along -n): no F/k")
        return out
    if not plane.stiffness > 0.0:
        out["notes"].append(f"plane {c} has no stiffness: no F/k")
        return out
    out["static"] = push / plane.stiffness
    out["error"] = settled - out["static"]
    out["rendered"] = push / settled
    return out


def run_metrics(metrics, result) -> tuple[dict[str, float], str]:
    """The metric columns of one run (:func:`columns`' names) and its warnings, joined by
    ``"; "`` (empty when every figure is a valid measurement)."""
    from ..engine.articulated_run import task_summary

    summary = task_summary(result)
    dof = summary["dof"]
    notes = list(summary["warnings"])
    values: dict[str, float] = {}
    figures = None
    for m in metrics:
        if m in JOINT_METRICS:
            for j in range(dof):
                values[f"joint.{j}.{m}"] = float(summary[m][j])
        elif m == "max_penetration_m":
            depth = summary["max_penetration_m"]
            values[m] = math.nan if depth is None else float(depth)
        elif m in TASK_METRICS:
            if figures is None:
                figures = contact(result)
                notes += figures["notes"]
            values[m] = figures[{"settled_penetration_m": "settled",
                                 "static_penetration_m": "static",
                                 "penetration_error_m": "error",
                                 "rendered_stiffness_N_per_m": "rendered"}[m]]
        else:
            match = _REDUCTION.match(m)
            values[m] = _reduce(match.group(1), result[match.group(2)])
    return values, "; ".join(notes)
