"""The n-joint run: sensors, the task-space law and the n-joint plant, tick by tick.

Tick ``k`` at ``t_k = k T``, in the 1-DoF tick's order (:mod:`hapticlab.engine.tick`):

1. *sense*: each joint's encoder reads ``q_m,j = floor(q_j / dq_j) dq_j``
   (``dq_j = 2 pi / (N_j n_r,j)``, the motor-shaft encoder in joint units), its
   velocity is the backward difference ``(q_m(t_k) - q_m(t_k-1)) / T`` (0 at ``k = 0``)
   through the encoder's first-order low-pass, its current ``i_j + sigma_i w`` through
   the current sensor's filter (:func:`hapticlab.device.sensors.transduce` and
   ``condition``, joint by joint); the F/T sensor at the TCP reads the hand's force
   ``F_hand + offset + sigma_F w`` per task axis through its filter (NaN without one);
   then ``x_m = f(q_m)``, ``v_m = J(q_m) qd_m``, ``J(q_m)``, ``g(q_m)``
   (:data:`hapticlab.controllers.task_law.TASK_MEASUREMENT`);
2. *control*: the law's kernel; its duties scaled by the start ramp
   ``min(1, t_k / T_r)`` when made, then each joint's delay line (``c_(k-d)``, 0 for
   ``k < d``);
3. *hand*: ``F_hand(t_k) = force(t_k) + K (anchor(t_k) - x) + B (anchor'(t_k) - v)`` at
   the true TCP ``x = f(q)``, ``v = J(q) qd`` (:class:`hapticlab.operator.TaskSpaceHand`;
   its motion tabled once by the set-up on the sub-step grid ``t = g T / n_sub``, the
   1-DoF engine's grid, :func:`.articulated_setup.hand_tables`), applied as ``tau_ext =
   J(q)^T F_hand(t_k)`` held over the period: the hand sampled at ``t_k`` and held.
   Departure from the 1-DoF engine, where the hand's ``k`` and ``b`` are part of the
   plant's exact linear step and its reference ``F_ref`` is first-order held between
   the sub-step boundaries: here both are sampled at ``t_k`` (an explicit coupling;
   stable while ``B T / m`` and ``K T^2 / m`` stay small for the task mass ``m``, 30-142
   g on the PHANToM; a moving hand's reference lags by half a period, a phase of ``pi f
   T`` at ``f``). Not so with the exact method (a linear, decoupled mechanism: a 1-DoF
   device as one joint), which is the 1-DoF engine's rule: ``K_q = J^T K J`` and ``B_q =
   J^T B J`` are in each joint's exact linear step, and only ``J^T (force + K (anchor -
   f(0)) + B anchor')`` is held, read at every sub-step boundary with a first-order hold
   between them (:mod:`.articulated_exact`), so an n = 1 run reproduces the 1-DoF
   engine's with the same hand profile;
4. *integrate*: :func:`hapticlab.engine.articulated_plant.articulated_step` with the
   duties held (zero-order hold); ``method`` None chooses ``exact`` where it applies,
   ``rk4`` elsewhere (:func:`.articulated_exact.resolve_method`).

Row ``k`` of the result is the state at ``t_k`` and what was computed from it. The
run is one compiled call (:func:`.articulated_tick.articulated_loop`, set up once by
:mod:`.articulated_setup`); ``tests/articulated_reference.py`` keeps it as a plain
Python loop, its test oracle.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..environment.plane import PLANE_ROW, planes_force_into
from ..errors import ParameterError
from .articulated_plant import METHODS
from .articulated_setup import articulated_setup
from .articulated_tick import JOINT_LOG, TASK_LOG
from .result import SimulationResult


def simulate_articulated(device, law, hand, duration: float, period: float,
                         substeps: int = 10, initial_joint_angles=None,
                         held_start: bool = False, method: str | None = None,
                         force_ramp_time: float = 0.0, seed: int = 0,
                         port_work: bool = False, locked: bool = False) -> SimulationResult:
    """Run an :class:`~hapticlab.device.articulated.ArticulatedDevice` under ``law`` (a
    :class:`~hapticlab.controllers.task_law.TaskLaw`, whose environment table holds the
    planes and whose ``delay`` is the computation delay; see the module's docstring).
    ``hand``: a :class:`~hapticlab.operator.TaskSpaceHand` or None (hand off).
    ``held_start``: the windings start carrying the current the law's first command
    drives at rest (``u / R``, the direct drive's steady current), a device already
    holding its posture; otherwise every current starts at 0 and the first millisecond
    lags by ``L / R``. ``force_ramp_time``: the start ramp (s, 0 = none); ``seed``: the
    sensors' noise; ``port_work``: give each joint's cumulative actuator work
    ``joint.<j>.actuator_work_J`` (``int_0^t_k k_t r i qd dt``; on the exact path its
    exact quadratic form, :mod:`hapticlab.engine.port_work`, as the 1-DoF engine's
    ``actuator_work_J``); ``locked``: the rotors clamped (no weight, no hand; the exact
    method only, :func:`.articulated_setup.articulated_setup`).

    Signals: ``tcp_position_m.<axis>``, ``tcp_velocity_m_per_s.<axis>`` (the true TCP),
    ``environment_force_N.<axis>`` (the planes' force at the measured TCP),
    ``hand_force_N.<axis>``, ``measured_force_N.<axis>`` (the F/T sensor's, with one),
    ``measured_tcp_position_m.<axis>``, ``measured_tcp_velocity_m_per_s.<axis>`` (what the
    law read: ``x_m = f(q_m)``, ``v_m = J(q_m) qd_m``, its measurement's numbers), per
    joint ``joint.<j>.position_rad``, ``.velocity_rad_per_s``, ``.current_A``,
    ``.duty`` (held), ``.duty_command`` (the law's, before the ramp and the delay),
    ``.voltage_V``, ``.friction_N_m``, ``.measured_position_rad``,
    ``.measured_velocity_rad_per_s``, ``.measured_current_A``, ``.saturated``,
    ``.current_limited``, ``.end_stop`` (``.actuator_work_J`` with ``port_work``), and the
    law's internal signals as ``controller.<column>``.
    """
    setup = articulated_setup(device, law, hand, duration, period, substeps,
                              initial_joint_angles, held_start, method, force_ramp_time, seed,
                              port_work, locked)
    logs = setup.run()
    return result_from_logs(setup, logs)


#: the logs' row layouts, sized once (no dimension to size): sizing them cost ~0.17 ms a
#: run (``Layout.sized``), more than handing out the signals
_TASK_ROWS = TASK_LOG.sized()
_JOINT_ROWS = JOINT_LOG.sized()


def result_from_logs(setup, logs) -> SimulationResult:
    """Name the logs' columns (:data:`.articulated_tick.JOINT_LOG`, ``TASK_LOG``, the
    law's output) as the docstring of :func:`simulate_articulated` says. Each signal is a
    view of its column of the logs, not a copy (the run owns its logs and gives them to
    the result; a copy of each of the PHANToM's 71 columns, strided, cost 1.3 ms of a 10 s
    run's 10.4, 0.13 us a tick): a view of the tick's sample-major logs is strided (a
    consumer that needs contiguous data makes it so: ``np.ascontiguousarray``)."""
    device, law = setup.device, setup.law
    axes = device.task_axes
    signals: dict[str, np.ndarray] = {"time_s": np.arange(setup.samples) * setup.period}
    rows = _TASK_ROWS
    for name in rows.names:
        if name == "measured_force_N" and device.force_sensor is None:
            continue
        for a, axis in enumerate(axes):
            signals[f"{name}.{axis}"] = logs.task[:, rows.offset(name), a]
    rows = _JOINT_ROWS
    for j in range(device.dof):
        for name in rows.names:
            if name == "actuator_work_J" and not setup.port_work:
                continue
            signals[f"joint.{j}.{name}"] = logs.joint[:, rows.offset(name), j]
    n_duty = law.output.field_size("duty")
    for j in range(n_duty):
        signals[f"joint.{j}.duty_command"] = logs.out[:, j]
    for c, column in enumerate(law.output.columns[n_duty:], start=n_duty):
        signals[f"controller.{column}"] = logs.out[:, c]
    meta = {"device": device.name, "architecture": law.name, "dof": device.dof,
            "duration_s": setup.samples * setup.period, "samples": setup.samples,
            "period_s": setup.period, "substeps": setup.substeps,
            "delay_samples": law.delay, "engine": "articulated_tick",
            "method": next(k for k, v in METHODS.items() if v == setup.method)}
    return SimulationResult(signals, meta, {"device": device, "hand": setup.hand, "law": law})


def one_dof_signals(result: SimulationResult) -> dict[str, np.ndarray]:
    """The signals of an n = 1 run under the 1-DoF engine's names
    (:func:`hapticlab.engine.simulate.result_from_logs`), for a one-joint, one-axis
    *linear* device (a 1-DoF device as one joint, :func:`hapticlab.device.as_articulated.
    as_articulated`: ``x = P q``, ``P`` its constant Jacobian). Each is its n-joint column,
    a joint quantity turned into the TCP's by ``P`` where the units ask:

    * ``position_m``, ``velocity_m_per_s``, ``hand_force_N``: the task columns
      ``tcp_position_m.x`` ... (already the TCP's); ``current_A``, ``voltage_V``,
      ``saturated``, ``current_limited``, ``measured_current_A``: joint 0's; ``at_end_stop``:
      ``joint.0.end_stop``; ``duty_commanded``: ``joint.0.duty`` (held, after the ramp and
      the delay), ``duty_applied`` it clipped to ``[-1, 1]``; ``controller.duty_command``:
      ``joint.0.duty_command``;
    * ``friction_force_N = friction_N_m / P`` (the joint's friction torque is the TCP's
      force times ``P``, the principle of virtual work); ``measured_position_m`` and
      ``measured_velocity_m_per_s``: the task columns ``measured_tcp_position_m.x`` and
      ``measured_tcp_velocity_m_per_s.x``, what the law read (``x_m = f(0) + P q_m``,
      ``v_m = P qd_m``, the tick's sums; the 1-DoF law reads the same quantities in
      metres); ``measured_force_N``: the F/T reading (NaN without a sensor, as the 1-DoF
      measurement has it);
    * ``environment_force_N``: the planes' force at the *true* TCP, as the 1-DoF engine
      replays its walls along ``x`` and ``v`` (the n-joint ``environment_force_N.x`` is
      the measured TCP's, what the law saw);
    * ``hand_position_m``: the hand's anchor at ``t_k`` where it has a spring (``K > 0``),
      NaN for a pure force (the 1-DoF force operator's).

    ``actuator_work_J``: ``joint.0.actuator_work_J`` where the run integrated it
    (``port_work``; ``k_t i qd`` on the shaft is ``(k_t / P) i (P qd)`` at the TCP). The
    law's internal signals keep the n-joint law's ``controller.<column>`` names (the two
    forms of a law need not name them alike; the 1-DoF law itself on this tick keeps the
    1-DoF names: :func:`hapticlab.engine.one_dof_route.simulate_on_tick`). A device that
    is not one linear joint on one axis is refused (ParameterError)."""
    device = result.context["device"]
    mechanism = device.mechanism
    if device.dof != 1 or device.task_dim != 1 or not getattr(mechanism, "linear", False):
        raise ParameterError(
            f"device {device.name!r} ({device.dof} joints, {device.task_dim} task axes, "
            f"{type(mechanism).__name__}) has no 1-DoF signal names: they need one linear "
            "joint on one axis")
    P = float(device.jacobian(np.zeros(1))[0, 0])
    axis = device.task_axes[0]
    n = result.meta["samples"]
    x = result[f"tcp_position_m.{axis}"]
    v = result[f"tcp_velocity_m_per_s.{axis}"]
    table = result.context["law"].environment_table
    hand = result.context["hand"]
    spring = hand is not None and hand.stiffness[0] > 0.0
    duty = result["joint.0.duty"]
    signals = {
        "time_s": result["time_s"],
        "position_m": x,
        "velocity_m_per_s": v,
        "current_A": result["joint.0.current_A"],
        "hand_position_m": (_anchor_at_ticks(result, hand) if spring
                            else np.full(n, np.nan)),
        "hand_force_N": result[f"hand_force_N.{axis}"],
        "environment_force_N": _planes_force_along(table, x, v),
        "friction_force_N": result["joint.0.friction_N_m"] / P,
        "duty_commanded": duty,
        "duty_applied": np.clip(duty, -1.0, 1.0),
        "voltage_V": result["joint.0.voltage_V"],
        "saturated": result["joint.0.saturated"],
        "current_limited": result["joint.0.current_limited"],
        "at_end_stop": result["joint.0.end_stop"],
        "measured_position_m": result[f"measured_tcp_position_m.{axis}"],
        "measured_velocity_m_per_s": result[f"measured_tcp_velocity_m_per_s.{axis}"],
        "measured_current_A": result["joint.0.measured_current_A"],
        "measured_force_N": (result[f"measured_force_N.{axis}"]
                             if f"measured_force_N.{axis}" in result.signals
                             else np.full(n, np.nan)),
        "controller.duty_command": result["joint.0.duty_command"],
    }
    if "joint.0.actuator_work_J" in result.signals:
        signals["actuator_work_J"] = result["joint.0.actuator_work_J"]
    return signals


@nb.njit(cache=True)
def _planes_force_along(env, x, v):
    """The planes' force (N) at each ``(x[k], v[k])`` of a one-axis run, in one compiled
    pass (:func:`hapticlab.environment.plane.planes_force_into`, the tick's own law of
    the planes). A call of the Python ``planes_force`` a tick cost 676 ms for a 10 s run
    at 1 kHz, against the run's 2.3 ms (bench_exact_n1's scenario); compiled lazily, at a
    first n = 1 run's signals, so the warm-up does not pay it."""
    f = np.empty(x.shape[0])
    xk = np.empty(1)
    vk = np.empty(1)
    fk = np.empty(1)
    for k in range(x.shape[0]):
        xk[0] = x[k]
        vk[0] = v[k]
        planes_force_into(env, xk, vk, fk)
        f[k] = fk[0]
    return f


def _anchor_at_ticks(result: SimulationResult, hand) -> np.ndarray:
    """The one-axis hand's anchor at each ``t_k`` (m), from the set-up's grid (every
    ``n_sub``-th point) where the hand moves."""
    n, n_sub = result.meta["samples"], result.meta["substeps"]
    if not hand.moving:
        return np.full(n, hand.anchor[0])
    _force, anchor, _rate = hand.reference_on_grid(n * n_sub + 1,
                                                   result.meta["period_s"] / n_sub)
    return anchor[0, :n * n_sub:n_sub].copy()


def _planes_penetration(table: np.ndarray, x: np.ndarray) -> float:
    """The deepest penetration (m) of the TCP positions ``x`` (samples, task) into the
    planes of ``table`` (:data:`PLANE_ROW` rows); 0 without planes."""
    if table.shape[0] == 0:
        return 0.0
    row = PLANE_ROW.sized(task=x.shape[1])
    normals = table[:, row.slice("normal")]
    depth = table[:, row.offset("position_m")][None, :] - x @ normals.T
    return float(np.max(np.maximum(depth, 0.0)))


def law_warnings(result: SimulationResult) -> list[str]:
    """Where the run's law's defaults do not suit its device, start posture and hand, the
    law's own sentences (:meth:`hapticlab.controllers.task_law.TaskLaw.default_warnings`:
    a linear model of the loop with its drives, in Python, ~5 ms on the PHANToM). Asked
    for by the summary, not by the run: a run's cost is the compiled loop's (a 10 s
    PHANToM run is ~15 ms), and sweeps and benches that read no summary do not pay it."""
    device, law = result.context["device"], result.context["law"]
    # the logged state at t_0 is the start posture, as the run was given it
    q0 = np.array([result[f"joint.{j}.position_rad"][0] for j in range(device.dof)])
    return list(law.default_warnings(q0, result.context["hand"]))


def task_summary(result: SimulationResult) -> dict:
    """The JSON summary of an n-joint run: the final TCP, the deepest penetration, the
    largest forces and currents, and the warnings (the plots are not drawn for n-DoF)."""
    device = result.context["device"]
    axes = device.task_axes
    x = np.column_stack([result[f"tcp_position_m.{a}"] for a in axes])
    depth = _planes_penetration(result.context["law"].environment_table, x)
    final = {a: float(x[-1, i]) for i, a in enumerate(axes)}
    f_env = np.column_stack([result[f"environment_force_N.{a}"] for a in axes])
    f_hand = np.column_stack([result[f"hand_force_N.{a}"] for a in axes])
    currents = [float(np.max(np.abs(result[f"joint.{j}.current_A"])))
                for j in range(device.dof)]
    limited = [float(np.mean(np.maximum(result[f"joint.{j}.saturated"],
                                        result[f"joint.{j}.current_limited"])))
               for j in range(device.dof)]
    warnings = []
    if not np.all(np.isfinite(x)):
        warnings.append("the run diverged: the TCP position is not finite")
    for j, share in enumerate(limited):
        if share > 0.0:
            warnings.append(f"joint {j} was saturated or current-limited for "
                            f"{100 * share:.3g}% of the ticks: the rendered force is not "
                            "the law's there")
    warnings.extend(law_warnings(result))
    return {
        "device": result.meta["device"], "architecture": result.meta["architecture"],
        "dof": device.dof, "duration_s": float(result.meta["duration_s"]),
        "samples": int(result.meta["samples"]), "period_s": float(result.meta["period_s"]),
        "final_tcp_position_m": final,
        "max_penetration_m": depth if math.isfinite(depth) else None,
        "max_environment_force_N": float(np.max(np.linalg.norm(f_env, axis=1))),
        "max_hand_force_N": float(np.max(np.linalg.norm(f_hand, axis=1))),
        "max_current_A": currents,
        "saturated_fraction": limited,
        "warnings": warnings,
    }
