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
3. *hand*: ``F_hand`` at the true TCP ``x = f(q)``, ``v = J(q) qd``
   (:class:`hapticlab.operator.TaskSpaceHand`), applied as ``tau_ext = J(q)^T F_hand``
   held over the period. Departure from the 1-DoF engine, where the hand's ``k`` and
   ``b`` are part of the plant's exact linear step: here they are sampled at ``t_k``
   (an explicit coupling; stable while ``B T / m`` and ``K T^2 / m`` stay small for
   the task mass ``m``, 30-142 g on the PHANToM);
4. *integrate*: :func:`hapticlab.engine.articulated_plant.articulated_period` with the
   duties held (zero-order hold).

Row ``k`` of the result is the state at ``t_k`` and what was computed from it.
"""

from __future__ import annotations

import math

import numpy as np

from ..device.amplifier import duty_to_voltage
from ..device.sensors import filter_coefficient
from ..environment.plane import PLANE_ROW, planes_force
from ..errors import ParameterError
from ..timing import tick_count
from . import articulated_plant as ap
from .result import SimulationResult


def _quantise(q: np.ndarray, quanta: np.ndarray) -> np.ndarray:
    """Each joint's encoder reading (rad): ``floor(q / dq) dq``, exact where ``dq = 0``."""
    out = q.copy()
    live = quanta > 0.0
    out[live] = np.floor(q[live] / quanta[live]) * quanta[live]
    return out


def check_run(device, law, hand, period, initial_joint_angles) -> np.ndarray:
    """The checks every n-joint run makes before it starts; returns ``q0``."""
    n, dim = device.dof, device.task_dim
    if law.device is not device and (law.device.dof, law.device.task_dim) != (n, dim):
        raise ParameterError(f"controller: the law was made for device {law.device.name!r}, "
                             f"not {device.name!r}")
    if abs(law.period - period) > 1e-15 * period:
        raise ParameterError(f"simulation.period = {period!r} is not allowed: the law was "
                             f"made for period {law.period!r} s")
    q0 = np.zeros(n) if initial_joint_angles is None else np.asarray(initial_joint_angles,
                                                                     dtype=float)
    if q0.shape != (n,) or not np.all(np.isfinite(q0)):
        raise ParameterError(f"simulation.initial_joint_angles = {q0.tolist()} is not allowed: "
                             f"must be {n} finite angles (rad)")
    if hand is not None and len(hand.force) != dim:
        raise ParameterError(f"operator.force has {len(hand.force)} components: the device's "
                             f"task space has {dim} axes")
    return q0


def simulate_articulated(device, law, hand, duration: float, period: float,
                         substeps: int = 10, initial_joint_angles=None,
                         held_start: bool = False, method: str = "rk4",
                         force_ramp_time: float = 0.0, seed: int = 0) -> SimulationResult:
    """Run an :class:`~hapticlab.device.articulated.ArticulatedDevice` under ``law`` (a
    :class:`~hapticlab.controllers.task_law.TaskLaw`, whose environment table holds the
    planes and whose ``delay`` is the computation delay; see the module's docstring).
    ``hand``: a :class:`~hapticlab.operator.TaskSpaceHand` or None (hand off).
    ``held_start``: the windings start carrying the current the law's first command
    drives at rest (``u / R``, the direct drive's steady current), a device already
    holding its posture; otherwise every current starts at 0 and the first millisecond
    lags by ``L / R``. ``force_ramp_time``: the start ramp (s, 0 = none); ``seed``: the
    sensors' noise.

    Signals: ``tcp_position_m.<axis>``, ``tcp_velocity_m_per_s.<axis>`` (the true TCP),
    ``environment_force_N.<axis>`` (the planes' force at the measured TCP),
    ``hand_force_N.<axis>``, ``measured_force_N.<axis>`` (the F/T sensor's, with one),
    per joint ``joint.<j>.position_rad``, ``.velocity_rad_per_s``, ``.current_A``,
    ``.duty``, ``.voltage_V``, ``.friction_N_m``, ``.measured_position_rad``,
    ``.measured_velocity_rad_per_s``, ``.measured_current_A``, ``.saturated``,
    ``.current_limited``, ``.end_stop``, and the law's internal signals as
    ``controller.<column>``.
    """
    n, dim = device.dof, device.task_dim
    q0 = check_run(device, law, hand, period, initial_joint_angles)
    samples = tick_count(duration, period, substeps)
    ms = law.measurement_layout
    out_layout = law.output
    table = law.environment_table
    mech = device.mechanism
    kernels = mech.kernels
    mech_p = mech.parameters()
    joint_p = ap.device_joint_table(device)
    coef = np.empty((n, len(ap.COEF_FIELDS)))
    ap.electrical_coefficients(joint_p, period / substeps, coef)
    M = np.empty((n, n))
    work = np.zeros((ap.WORK_SIZE + n, n))
    drive = np.zeros((len(ap.DRIVE_ROWS), n))
    z = np.zeros((3, n))
    z[ap.Z_Q] = q0
    quanta = device.position_quanta
    a_vel = np.array([filter_coefficient(j.encoder.velocity_filter_cutoff, period)
                      for j in device.joints])
    a_cur = np.array([filter_coefficient(j.current_sensor.current_filter_cutoff, period)
                      for j in device.joints])
    sigma_i = np.array([j.current_sensor.current_noise for j in device.joints])
    ft = device.force_sensor
    a_ft = 0.0 if ft is None else filter_coefficient(ft.force_filter_cutoff, period)
    noise = np.random.default_rng(seed).standard_normal((samples, n + dim))
    method_code = ap.METHODS[method]
    delay = law.delay
    pending = np.zeros((max(delay, 1), n))
    state = law.initial_state()
    out = np.zeros(out_layout.size)
    meas = law.new_measurement()

    rec = {name: np.empty((samples, k)) for name, k in (
        ("x", dim), ("v", dim), ("f_env", dim), ("f_hand", dim), ("f_m", dim), ("q", n),
        ("qd", n), ("i", n), ("duty", n), ("q_m", n), ("qd_m", n), ("i_m", n),
        ("voltage", n), ("friction", n), ("saturated", n), ("limited", n), ("stop", n),
        ("out", out_layout.size))}
    q_prev = None
    qd_m = np.zeros(n)
    i_m = np.zeros(n)
    f_m = np.zeros(dim)
    tau_ext = np.zeros(n)
    for k in range(samples):
        t = k * period
        q, qd, i = z[ap.Z_Q].copy(), z[ap.Z_V].copy(), z[ap.Z_I].copy()
        # the hand, at the true TCP (it is also what the F/T sensor feels)
        J = device.jacobian(q)
        x, v = device.forward_kinematics(q), J @ qd
        f_hand = np.zeros(dim) if hand is None else hand.hand_force(x, v)
        # 1. sense
        q_m = _quantise(q, quanta)
        raw_v = np.zeros(n) if q_prev is None else (q_m - q_prev) / period
        qd_m = a_vel * qd_m + (1.0 - a_vel) * raw_v
        q_prev = q_m
        i_m = a_cur * i_m + (1.0 - a_cur) * (i + sigma_i * noise[k, :n])
        if ft is None:
            f_m = np.full(dim, np.nan)
        else:
            f_m = a_ft * f_m + (1.0 - a_ft) * (f_hand + ft.force_offset
                                                + ft.force_noise * noise[k, n:])
        J_m = device.jacobian(q_m)
        x_m, v_m = device.forward_kinematics(q_m), J_m @ qd_m
        ms.write(meas, time=t, joint_position_rad=q_m, joint_velocity_rad_per_s=qd_m,
                 current_A=i_m, force_N=f_m, tcp_position_m=x_m, tcp_velocity_m_per_s=v_m,
                 jacobian=J_m, gravity_torque_N_m=device.gravity_torque(q_m))
        # 2. control, the start ramp, the delay line
        law.step(state, meas, out)
        ramp = 1.0 if force_ramp_time <= 0.0 or t >= force_ramp_time else t / force_ramp_time
        command = out[:n] * ramp
        if k == 0 and held_start:
            z[ap.Z_I] = [duty_to_voltage(c, u)[0] / r for c, u, r in zip(
                command, joint_p[:, ap.J_SUPPLY], joint_p[:, ap.J_R], strict=True)]
            i = z[ap.Z_I].copy()
        if delay > 0:
            duty = pending[k % delay].copy()
            pending[k % delay] = command
        else:
            duty = command
        tau_ext[:] = J.T @ f_hand
        for name, value in (("x", x), ("v", v), ("f_env", planes_force(table, x_m, v_m)),
                            ("f_hand", f_hand), ("f_m", f_m), ("q", q), ("qd", qd), ("i", i),
                            ("duty", duty), ("q_m", q_m), ("qd_m", qd_m), ("i_m", i_m),
                            ("out", out)):
            rec[name][k] = value
        # 4. integrate
        ap.articulated_period(method_code, kernels.mass_matrix, kernels.bias_torque,
                              kernels.gravity_torque, mech_p, joint_p, coef, substeps,
                              period, z, np.ascontiguousarray(duty), tau_ext, M, work, drive)
        for name, row in (("voltage", ap.D_VOLTAGE), ("friction", ap.D_FRICTION),
                          ("saturated", ap.D_SATURATED), ("limited", ap.D_LIMITED),
                          ("stop", ap.D_END_STOP)):
            rec[name][k] = drive[row]
    return _result(device, law, hand, samples, period, substeps, rec, "python")


def _result(device, law, hand, samples, period, substeps, rec, engine) -> SimulationResult:
    axes = device.task_axes
    signals: dict[str, np.ndarray] = {"time_s": np.arange(samples) * period}
    for prefix, key in (("tcp_position_m", "x"), ("tcp_velocity_m_per_s", "v"),
                        ("environment_force_N", "f_env"), ("hand_force_N", "f_hand")):
        for a, axis in enumerate(axes):
            signals[f"{prefix}.{axis}"] = rec[key][:, a].copy()
    if device.force_sensor is not None:
        for a, axis in enumerate(axes):
            signals[f"measured_force_N.{axis}"] = rec["f_m"][:, a].copy()
    for j in range(device.dof):
        for suffix, key in (("position_rad", "q"), ("velocity_rad_per_s", "qd"),
                            ("current_A", "i"), ("duty", "duty"), ("voltage_V", "voltage"),
                            ("friction_N_m", "friction"), ("measured_position_rad", "q_m"),
                            ("measured_velocity_rad_per_s", "qd_m"),
                            ("measured_current_A", "i_m"), ("saturated", "saturated"),
                            ("current_limited", "limited"), ("end_stop", "stop")):
            signals[f"joint.{j}.{suffix}"] = rec[key][:, j].copy()
    n_duty = law.output.field_size("duty")
    for c, column in enumerate(law.output.columns[n_duty:], start=n_duty):
        signals[f"controller.{column}"] = rec["out"][:, c].copy()
    meta = {"device": device.name, "architecture": law.name, "dof": device.dof,
            "duration_s": samples * period, "samples": samples, "period_s": period,
            "substeps": substeps, "delay_samples": law.delay, "engine": engine}
    return SimulationResult(signals, meta, {"device": device, "hand": hand, "law": law})


def _planes_penetration(table: np.ndarray, x: np.ndarray) -> float:
    """The deepest penetration (m) of the TCP positions ``x`` (samples, task) into the
    planes of ``table`` (:data:`PLANE_ROW` rows); 0 without planes."""
    if table.shape[0] == 0:
        return 0.0
    row = PLANE_ROW.sized(task=x.shape[1])
    normals = table[:, row.slice("normal")]
    depth = table[:, row.offset("position_m")][None, :] - x @ normals.T
    return float(np.max(np.maximum(depth, 0.0)))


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
