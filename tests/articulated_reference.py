"""An independent reference for the compiled n-joint loop: the n-joint run written as a
plain Python loop over numpy (the first n-DoF path's loop, kept as its test oracle).

Independent of :mod:`hapticlab.engine.articulated_tick` in everything it composes: the
encoder, the velocity's backward difference and low-pass, the current and F/T filters,
the noise, the kinematic measurement (numpy matrix products over the device's public
``forward_kinematics``/``jacobian``/``gravity_torque``), the hand, the start ramp,
``held_start`` and the delay line are re-stated here from the module docstrings'
equations, and the signals are named here. What it shares with the compiled loop is
what the loop is not: the law's kernel (``law.step``), the mechanism and the plant's
period (:func:`hapticlab.engine.articulated_plant.articulated_step`; for the exact method
its joints' models, :func:`hapticlab.engine.articulated_exact.exact_coefficients`).

The hand: ``F_hand = force(t_k) + K (anchor(t_k) - x) + B (anchor'(t_k) - v)`` at the
true TCP, its motion read at ``t_k`` from the hand's own tables on the sub-step grid
(:meth:`hapticlab.operator.TaskSpaceHand.reference_on_grid`, the hand's input as the law's
kernel is the law's; the grid's indexing, the sampling and the hold are re-stated here).
The exact method (a linear mechanism, ``x = f(0) + J q``) carries the hand's stiffness
and damping in its joints' models, so the torque held is the rest alone, ``J^T (force +
K (anchor - f(0)) + B anchor')``, re-stated here from engine/articulated_exact.py's
docstring, at each sub-step boundary of the period with a first-order hold between them
(each joint stepped by the 1-DoF plant's kernel, ``linear_substeps``, on that period's
``n_sub + 1`` values); every other method holds ``J(q)^T F_hand(t_k)``.

The actuator's work (``port_work``): each joint's ``sum`` of the period's work that the
plant reports (the exact path's quadratic form, or the stepped methods' integral), booked
at ``t_k`` before the period that follows it, from 0 at ``t_0``. ``locked``: the hand
off and the start at ``q = 0``, the joints' clamped models (the plant's). The force
logged at the measured TCP is that of the law's ``planes`` where it has them apart from
its environment table (the 1-DoF route's law: none), else of its environment table.
"""

import numpy as np

from hapticlab.device.amplifier import duty_to_voltage
from hapticlab.engine import articulated_plant as ap
from hapticlab.engine.articulated_exact import exact_coefficients, resolve_method
from hapticlab.engine.linear_plant import linear_substeps
from hapticlab.environment.plane import planes_force
from hapticlab.mechanism.base import dynamics_kernel


def _filter_a(cutoff, period):
    """``a = exp(-w_c T)``, 0 without a filter (device/sensors.py's docstring)."""
    return np.exp(-cutoff * period) if cutoff > 0.0 else 0.0


def _matvec(A, x):
    """``A x`` summed left to right in plain float64. The products of numpy (BLAS, or
    its own pairwise and FMA paths) may differ from a left-to-right sum in the last bit;
    the joints' dry friction decides stick or slip on the sign of a sum, so a last-bit
    difference can become a 1e-10 rad step. Summing in one fixed order removes that
    round-off noise from the comparison; it changes nothing in exact arithmetic."""
    out = np.zeros(A.shape[0])
    for r in range(A.shape[0]):
        total = 0.0
        for c in range(A.shape[1]):
            total += A[r, c] * x[c]
        out[r] = total
    return out


def _quantise(q, quanta):
    """Each joint's encoder reading (rad): ``floor(q / dq) dq``, exact where ``dq = 0``."""
    out = q.copy()
    live = quanta > 0.0
    out[live] = np.floor(q[live] / quanta[live]) * quanta[live]
    return out


def reference_run(device, law, hand, duration, period, substeps=10,
                  initial_joint_angles=None, held_start=False, method=None,
                  force_ramp_time=0.0, seed=0, port_work=False, locked=False):
    """The run of :func:`hapticlab.engine.articulated_run.simulate_articulated`, tick by
    tick in Python; returns ``{signal name: array}``."""
    n, dim = device.dof, device.task_dim
    q0 = np.zeros(n) if initial_joint_angles is None else np.asarray(initial_joint_angles,
                                                                     dtype=float)
    if locked:
        hand, q0 = None, np.zeros(n)
    samples = int(round(duration / period))
    ms = law.measurement_layout
    out_layout = law.output
    table = law.planes if getattr(law, "planes", None) is not None else law.environment_table
    mech = device.mechanism
    dynamics = dynamics_kernel(mech)
    limits = ap.coupled_limit_table(device)
    mech_p = mech.parameters()
    joint_p = ap.device_joint_table(device)
    method = resolve_method(device, hand, method, q0)
    exact = method == "exact"
    coef = np.zeros((n, ap.COEF_SIZE))
    ap.electrical_coefficients(joint_p, period / substeps, coef)
    if exact:
        exact_coefficients(device, hand, period, substeps, coef, q0, port_work, locked)
    M = np.empty((n, n))
    work = np.zeros((ap.WORK_SIZE + n, n))
    drive = np.zeros((len(ap.DRIVE_ROWS), n))
    z = np.zeros((3, n))
    z[ap.Z_Q] = q0
    quanta = device.position_quanta
    a_vel = np.array([_filter_a(j.encoder.velocity_filter_cutoff, period)
                      for j in device.joints])
    a_cur = np.array([_filter_a(j.current_sensor.current_filter_cutoff, period)
                      for j in device.joints])
    sigma_i = np.array([j.current_sensor.current_noise for j in device.joints])
    ft = device.force_sensor
    a_ft = 0.0 if ft is None else _filter_a(ft.force_filter_cutoff, period)
    noise = np.random.default_rng(seed).standard_normal((samples, n + dim))
    method_code = ap.METHODS[method]
    delay = law.delay
    pending = np.zeros((max(delay, 1), n))
    state = law.initial_state()
    out = np.zeros(out_layout.size)
    meas = law.new_measurement()

    rec = {name: np.empty((samples, k)) for name, k in (
        ("x", dim), ("v", dim), ("f_env", dim), ("f_hand", dim), ("f_m", dim), ("x_m", dim),
        ("v_m", dim), ("q", n),
        ("qd", n), ("i", n), ("duty", n), ("q_m", n), ("qd_m", n), ("i_m", n),
        ("voltage", n), ("friction", n), ("saturated", n), ("limited", n), ("stop", n),
        ("work", n), ("out", out_layout.size))}
    work_done = np.zeros(n)  # each joint's actuator work from t_0 to t_k
    q_prev = None
    qd_m = np.zeros(n)
    i_m = np.zeros(n)
    f_m = np.zeros(dim)
    tau_ext = np.zeros(n)
    if hand is not None:
        count = samples * substeps + 1 if hand.moving else 1
        h_force, h_anchor, h_rate = hand.reference_on_grid(count, period / substeps)
        h_k, h_b = np.array(hand.stiffness), np.array(hand.damping)
        x_zero = device.forward_kinematics(np.zeros(n))
    for k in range(samples):
        t = k * period
        q, qd, i = z[ap.Z_Q].copy(), z[ap.Z_V].copy(), z[ap.Z_I].copy()
        # the hand, at the true TCP (it is also what the F/T sensor feels)
        J = device.jacobian(q)
        x, v = device.forward_kinematics(q), _matvec(J, qd)
        if hand is None:
            f_hand = np.zeros(dim)
        else:
            g = k * substeps if hand.moving else 0  # t_k on the grid; one column: held
            f_hand = (h_force[:, g] + h_k * (h_anchor[:, g] - x)
                      + h_b * (h_rate[:, g] - v))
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
        x_m, v_m = device.forward_kinematics(q_m), _matvec(J_m, qd_m)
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
        tau_grid = None
        if exact and hand is not None:
            cols = [k * substeps + s for s in range(substeps + 1)] if hand.moving else [0]
            tau_grid = np.column_stack([_matvec(J.T, h_force[:, g] + h_k * (
                h_anchor[:, g] - x_zero) + h_b * h_rate[:, g]) for g in cols])
        elif exact:
            tau_ext[:] = 0.0
        else:
            tau_ext[:] = _matvec(J.T, f_hand)
        for name, value in (("x", x), ("v", v), ("f_env", planes_force(table, x_m, v_m)),
                            ("f_hand", f_hand), ("f_m", f_m), ("x_m", x_m), ("v_m", v_m),
                            ("q", q), ("qd", qd), ("i", i),
                            ("duty", duty), ("q_m", q_m), ("qd_m", qd_m), ("i_m", i_m),
                            ("work", work_done), ("out", out)):
            rec[name][k] = value
        # 4. integrate
        if tau_grid is not None:
            stride = 1 if tau_grid.shape[1] > 1 else 0
            for j in range(n):
                (z[ap.Z_Q, j], z[ap.Z_V, j], z[ap.Z_I, j], drive[ap.D_VOLTAGE, j],
                 drive[ap.D_FRICTION, j], drive[ap.D_SATURATED, j], drive[ap.D_LIMITED, j],
                 drive[ap.D_END_STOP, j], drive[ap.D_WORK, j]) = linear_substeps(
                    ap._joint_model(coef, j), substeps, period, z[ap.Z_Q, j], z[ap.Z_V, j],
                    z[ap.Z_I, j], np.ascontiguousarray(tau_grid[j]), 0, stride, float(duty[j]))
        else:
            ap.articulated_step(method_code, dynamics, mech_p, joint_p, limits, coef,
                                substeps, period, z, np.ascontiguousarray(duty), tau_ext, M,
                                work, drive)
        for name, row in (("voltage", ap.D_VOLTAGE), ("friction", ap.D_FRICTION),
                          ("saturated", ap.D_SATURATED), ("limited", ap.D_LIMITED),
                          ("stop", ap.D_END_STOP)):
            rec[name][k] = drive[row]
        work_done = work_done + drive[ap.D_WORK]
    axes = device.task_axes
    signals = {"time_s": np.arange(samples) * period}
    for prefix, key in (("tcp_position_m", "x"), ("tcp_velocity_m_per_s", "v"),
                        ("environment_force_N", "f_env"), ("hand_force_N", "f_hand"),
                        ("measured_force_N", "f_m"), ("measured_tcp_position_m", "x_m"),
                        ("measured_tcp_velocity_m_per_s", "v_m")):
        for a, axis in enumerate(axes):
            signals[f"{prefix}.{axis}"] = rec[key][:, a]
    for j in range(n):
        for suffix, key in (("position_rad", "q"), ("velocity_rad_per_s", "qd"),
                            ("current_A", "i"), ("duty", "duty"), ("voltage_V", "voltage"),
                            ("friction_N_m", "friction"), ("measured_position_rad", "q_m"),
                            ("measured_velocity_rad_per_s", "qd_m"),
                            ("measured_current_A", "i_m"), ("saturated", "saturated"),
                            ("current_limited", "limited"), ("end_stop", "stop"),
                            ("actuator_work_J", "work")):
            if suffix == "actuator_work_J" and not port_work:
                continue
            signals[f"joint.{j}.{suffix}"] = rec[key][:, j]
    for c, column in enumerate(law.output.columns):
        if c < n:
            signals[f"joint.{c}.duty_command"] = rec["out"][:, c]
        else:
            signals[f"controller.{column}"] = rec["out"][:, c]
    return signals


