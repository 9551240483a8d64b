"""The n-joint tick, compiled: sensors, kinematic measurement, law, ramp, delay, hand,
plant, for every tick of a run in one call (:func:`articulated_loop`); the planes' force
at the measured TCP and each joint's cumulative actuator work are logged.

The n-joint form of :func:`hapticlab.engine.tick.run_loop`, in its order and with its
timing (that module's docstring): at ``t_k = k T``

1. *hand*: the true TCP ``x = f(q)``, ``v = J(q) qd`` and the hand's force there,
   ``F_hand = force(t_k) + K (anchor(t_k) - x) + B (anchor'(t_k) - v)``
   (:class:`hapticlab.operator.TaskSpaceHand`; ``K``, ``B`` in :data:`HAND_ROWS`, the
   motion in :data:`HAND_MOTION` at the ticks, ``hand_ticks[k, row, a]``, a moving
   hand's sub-step grid at ``g_k = k n_sub`` in a compact table (one row a tick: what
   the tick reads lies together), its one row for a hand that holds; all zero: hand off);
2. *sense*: each joint through :func:`hapticlab.device.sensors.transduce` and
   ``condition`` with its row of joint sensor parameters
   (:mod:`hapticlab.device.joint_sensors`): the encoder ``floor(q_j / dq_j) dq_j``, the
   backward-difference velocity through its low-pass, the current with its seeded noise
   through its filter; the F/T sensor the same way, one row per task axis, reading
   ``F_hand`` (the hand's force on the TCP, task axes) with its offset, noise and filter;
   then the kinematic measurement from the *measured* angles, ``x_m = f(q_m)``,
   ``v_m = J(q_m) qd_m``, ``J(q_m)``, ``g(q_m)`` (the mechanism's kernels, first-class
   functions: its fused ``kinematics``, ``f``, ``J`` and ``g`` in one call, where it has one,
   once at ``q`` and once at ``q_m``, in place of five calls of the three; the same
   numbers to the bit; measured on the PHANToM's 10 s runs, interleaved in one process,
   load ~4 on 2 cores: 0.11 us a tick less on the plane run, 0.18 on the moving one,
   CPU least of 9; with the exact method, whose mechanism is linear, ``f(0)``, ``J`` and ``g``
   are evaluated once before the first tick and ``x = f(0) + J q`` is summed in the tick,
   at ``q`` and at ``q_m``), each written where the tick's own address array says
   (:data:`TICK_ADDRESS`: one entry per field of
   :data:`hapticlab.controllers.task_law.TASK_MEASUREMENT`, so that a law of any
   measurement layout runs, a 1-DoF kernel at n = 1 among them, :mod:`.one_dof_route`);
3. *control*: the law's kernel (:data:`hapticlab.controllers.base.KERNEL_TYPE`); its
   duties ``out[0:n]`` scaled by the start ramp ``min(1, t_k / T_r)`` when made
   (:func:`hapticlab.engine.tick.start_ramp`'s rule), then each joint's delay line
   (``c_(k-d)``, 0 for ``k < d``; :func:`hapticlab.engine.tick.delay_and_hold`'s rule,
   one slot row per joint). A ``held_start`` run sets each winding's current at
   ``k = 0`` to the current the first command drives at rest, ``u / R``;
4. *plant*: ``tau_ext = J(q)^T F_hand`` held over ``[t_k, t_k+1)`` (the hand sampled
   at ``t_k`` and held: :mod:`.articulated_run` says why; with the exact method of a
   linear mechanism, whose joints' models carry the hand's ``K_q = J^T K J`` and ``B_q
   = J^T B J``, only ``tau_g = J^T (force_g + K (anchor_g - f(0)) + B anchor'_g)`` at
   every sub-step boundary ``g = k n_sub + s`` of the grid, first-order held between
   them, as the 1-DoF engine holds its hand's ``F_ref`` (:mod:`.linear_plant`, ``stride
   = 1``; one column and ``stride = 0`` for a hand that holds), :mod:`.articulated_exact`) and
   :func:`hapticlab.engine.articulated_plant.articulated_step` (the exact method calls its
   period, :func:`~hapticlab.engine.articulated_plant.exact_period`, inlined; the mechanism's fused
   dynamics kernel, :func:`hapticlab.mechanism.base.dynamics_kernel`, and the device's
   coupled limits, :func:`hapticlab.engine.articulated_plant.coupled_limit_table`).

Row ``k`` of the logs holds the state at ``t_k``, what was measured and computed from
it, and what was applied over ``[t_k, t_k+1)`` (the duty held; the voltage and the
friction torque as means over the sub-steps, the flags). The logs' rows are declared
layouts: :data:`JOINT_LOG` (``log_joint[k, row, j]``), :data:`TASK_LOG`
(``log_task[k, row, a]``), and the law's output vector (``log_out[k]``). The task log
holds what the law read, ``x_m`` and ``v_m`` (``measured_tcp_position_m``,
``measured_tcp_velocity_m_per_s``), stored from the scratch its measurement was written
from, so a run names them as views (the 1-DoF route's ``measured_position_m`` was ``P
q_m``, a new array a run: :func:`hapticlab.engine.one_dof_route._named`). Their two
stores a task axis a tick, measured against a copy of the tick without them compiled in
the same process (interleaved, least of 15, load 3-6 on the shared 2-core machine): the
cached tick 0.98-0.99x on the PHANToM's plane run (split), 0.93x on its moving run,
1.00x on the 1-DoF route's wall.toml 10 s; a copy of the very same source compiled in
that process ran 1.01-1.33x of the copy without them: placement, not the stores.

Speed (``bench/bench_exact_n1.py``, n = 1 against the 1-DoF loop): the ticks run in one
call of :func:`_ticks`, compiled without reference counting on scratch that
:func:`articulated_loop` allocates once; on the exact path no mechanism kernel and no
plant function is called per tick (each such call, and each counted row view of a
sensor table, was a visible share of a tick that the 1-DoF loop does in ~0.23 us); at
n = 1 with one task axis (the 1-DoF route) the exact tick runs a copy compiled with those
sizes frozen (:func:`_tick_function`), 7-25% cheaper than the general form in one
process, 0.90-1.09x of the 1-DoF loop's tick from one process to the next.

The delay line and the plant's period are :mod:`.articulated_period`'s ``delay_line``
and ``hold_period`` (inlined), the very pieces the live ``sim`` device calls one period at
a time (:class:`hapticlab.runtime.sim_device.SimDevice`), so offline and live step the
n-joint plant by one rule. The start ramp is re-stated here rather than called:
``start_ramp`` reads its ramp time from the 1-DoF plant's packed parameters, which the
n-joint loop has not; ``tests/test_articulated_tick.py`` checks it against the Python
reference loop.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import types

from ..controllers.base import KERNEL_TYPE, MATRIX, READONLY_VECTOR, VECTOR
from ..controllers.task_law import TASK_MEASUREMENT
from ..device.amplifier import duty_to_voltage
from ..device.sensors import (
    CURRENT,
    FORCE,
    MEASUREMENT_SIZE,
    POSITION,
    RAW_SIZE,
    SENSOR_PARAMS,
    VELOCITY,
    condition,
    transduce,
)
from ..environment.plane import planes_force_into
from ..layout import Layout
from . import articulated_plant as ap
from .articulated_period import (  # noqa: F401 (HAND_* importable from here)
    HAND_MOTION,
    HAND_ROWS,
    _affine_tcp,
    delay_line,
    hold_period,
)

#: one tick's per-joint log: ``log_joint[k, row, j]``
JOINT_LOG = Layout.declare(
    ("position_rad", (), "q at t_k"),
    ("velocity_rad_per_s", (), "qd at t_k"),
    ("current_A", (), "i at t_k"),
    ("duty", (), "the duty held over [t_k, t_k+1), after the ramp and the delay"),
    ("voltage_V", (), "the mean voltage over the sub-steps"),
    ("friction_N_m", (), "the mean dry friction torque over the sub-steps"),
    ("measured_position_rad", (), "the encoder's q_m"),
    ("measured_velocity_rad_per_s", (), "qd_m"),
    ("measured_current_A", (), "the current sensor's filtered reading"),
    ("saturated", (), "1 if the duty was beyond [-1, 1]"),
    ("current_limited", (), "1 if the amplifier limited the current"),
    ("end_stop", (), "1 if the joint was at an end stop"),
    ("actuator_work_J", (), "int_0^t_k k_t r i qd dt, the motor's work on the joint "
                            "(cumulative; 0 on the exact path without its port-work form)"),
    name="n-joint tick log, per joint")
#: one tick's task-space log: ``log_task[k, row, a]``
TASK_LOG = Layout.declare(
    ("tcp_position_m", (), "x = f(q), the true TCP"),
    ("tcp_velocity_m_per_s", (), "v = J(q) qd"),
    ("environment_force_N", (), "the planes' force at the measured TCP, F_env(x_m, v_m)"),
    ("hand_force_N", (), "F_hand on the TCP, at the true TCP"),
    ("measured_force_N", (), "the F/T sensor's filtered reading (NaN without one)"),
    ("measured_tcp_position_m", (), "x_m = f(q_m), the TCP the law read (its measurement's "
                                    "tcp_position_m, the same number)"),
    ("measured_tcp_velocity_m_per_s", (), "v_m = J(q_m) qd_m, the TCP velocity the law read "
                                          "(its measurement's tcp_velocity_m_per_s)"),
    name="n-joint tick log, task space")
_JL = JOINT_LOG.sized()
_L_Q = _JL.offset("position_rad")
_L_QD = _JL.offset("velocity_rad_per_s")
_L_I = _JL.offset("current_A")
_L_DUTY = _JL.offset("duty")
_L_U = _JL.offset("voltage_V")
_L_FRICTION = _JL.offset("friction_N_m")
_L_QM = _JL.offset("measured_position_rad")
_L_QDM = _JL.offset("measured_velocity_rad_per_s")
_L_IM = _JL.offset("measured_current_A")
_L_SAT = _JL.offset("saturated")
_L_LIMITED = _JL.offset("current_limited")
_L_STOP = _JL.offset("end_stop")
_L_WORK = _JL.offset("actuator_work_J")
JOINT_LOG_SIZE = _JL.size
_TL = TASK_LOG.sized()
_L_X = _TL.offset("tcp_position_m")
_L_V = _TL.offset("tcp_velocity_m_per_s")
_L_FENV = _TL.offset("environment_force_N")
_L_FHAND = _TL.offset("hand_force_N")
_L_FM = _TL.offset("measured_force_N")
_L_XM = _TL.offset("measured_tcp_position_m")
_L_VM = _TL.offset("measured_tcp_velocity_m_per_s")
TASK_LOG_SIZE = _TL.size
_HR = HAND_ROWS.sized()
_H_K = _HR.offset("stiffness_N_per_m")
_H_B = _HR.offset("damping_N_s_per_m")
HAND_ROWS_SIZE = _HR.size
_FT_HAS_FORCE = SENSOR_PARAMS.sized().offset("has_force_sensor")
_HM = HAND_MOTION.sized()
_M_FORCE = _HM.offset("force_N")
_M_ANCHOR = _HM.offset("anchor_m")
_M_RATE = _HM.offset("anchor_velocity_m_per_s")
HAND_MOTION_SIZE = _HM.size

#: where the tick writes each measured quantity in the law's measurement buffer: the
#: tick's own address array, ``addresses[row]`` (:func:`measurement_addresses`), one row
#: per field of :data:`hapticlab.controllers.task_law.TASK_MEASUREMENT`, in its order
TICK_ADDRESS = Layout.declare(
    *((f"{f.name}_at", (), f"where {f.name} begins in the law's measurement")
      for f in TASK_MEASUREMENT.fields),
    name="n-joint tick measurement addresses")
_TA = TICK_ADDRESS.sized()
(_AT_TIME, _AT_Q, _AT_QD, _AT_I, _AT_F, _AT_X, _AT_V, _AT_J, _AT_G) = (
    _TA.offset(f"{f.name}_at") for f in TASK_MEASUREMENT.fields)


def measurement_addresses(layout) -> np.ndarray:
    """The tick's :data:`TICK_ADDRESS` array for a law whose measurement buffer is laid out
    by ``layout`` (a sized layout holding every field of ``TASK_MEASUREMENT`` by name, in
    any order: an n-joint law's ``TASK_MEASUREMENT`` itself, or the 1-DoF route's, which
    puts the 1-DoF measurement's fields first, :mod:`.one_dof_route`), each field's offset
    by name. Why an array of the tick's own, not the law's address header: a law of
    another contract (a 1-DoF kernel, a plug-in law) has no header, and its measurement
    is not laid out as an n-joint law's. Made once a layout object, read-only (a run's
    set-up spent ~0.1 ms of its ~0.5 ms here; the 1-DoF route has one layout for every
    run)."""
    made = _ADDRESSES.get(id(layout))
    if made is not None:  # the entry holds its layout alive: the id is that layout's
        return made[1]
    sizes = {"n": layout.field_size("joint_position_rad"),
             "task": layout.field_size("tcp_position_m")}
    want = TASK_MEASUREMENT.sized(**sizes)
    for f in TASK_MEASUREMENT.fields:
        if layout.field_size(f.name) != want.field_size(f.name):
            raise ValueError(f"measurement layout {layout.name!r}: field {f.name!r} has "
                             f"{layout.field_size(f.name)} entries, the tick writes "
                             f"{want.field_size(f.name)}")
    addresses = np.array([layout.offset(f.name) for f in TASK_MEASUREMENT.fields],
                         dtype=np.int64)
    addresses.setflags(write=False)
    if len(_ADDRESSES) >= 256:
        _ADDRESSES.clear()
    _ADDRESSES[id(layout)] = (layout, addresses)
    return addresses


#: :func:`measurement_addresses`' arrays by their layout's id, each kept with its layout
#: (so that the id is not reused while its entry lives); cleared past 256 entries
_ADDRESSES: dict[int, tuple] = {}


#: ``forward_kinematics(p, q, x)`` and ``jacobian(p, q, J)`` as first-class functions
FORWARD_KINEMATICS_TYPE = types.FunctionType(types.void(READONLY_VECTOR, VECTOR, VECTOR))
JACOBIAN_TYPE = types.FunctionType(types.void(READONLY_VECTOR, VECTOR, MATRIX))
#: ``kinematics(p, q, x, J, g)``, the mechanism's fused kernel (``f``, ``J`` and ``g`` in one
#: call, their sines and cosines shared: :class:`hapticlab.mechanism.base.MechanismKernels`)
KINEMATICS_TYPE = types.FunctionType(types.void(READONLY_VECTOR, VECTOR, VECTOR, MATRIX, VECTOR))
TENSOR3 = types.float64[:, :, ::1]
READONLY_MATRIX = types.Array(types.float64, 2, "C", readonly=True)
INDEX_VECTOR = types.Array(types.int64, 1, "C", readonly=True)

_LOOP_SIGNATURE = types.void(
    types.int64, ap.DYNAMICS_TYPE, ap.GRAVITY_TORQUE_TYPE,
    FORWARD_KINEMATICS_TYPE, JACOBIAN_TYPE, READONLY_VECTOR, MATRIX, MATRIX, MATRIX, types.int64,
    types.float64, KERNEL_TYPE, READONLY_VECTOR, VECTOR, MATRIX, VECTOR, INDEX_VECTOR,
    MATRIX, MATRIX, MATRIX, MATRIX, MATRIX, MATRIX, TENSOR3, READONLY_MATRIX, types.float64,
    types.int64, types.boolean,
    MATRIX, MATRIX, TENSOR3, TENSOR3, MATRIX, ap.STEP_TYPE, KINEMATICS_TYPE, types.boolean)


@nb.njit(KINEMATICS_TYPE.signature, cache=True)
def no_kinematics(p, q, x, J, g):
    """The loop's ``kinematics`` for a mechanism without a fused kernel (``fused`` False:
    never called, the tick calls its three kernels); does nothing."""


#: the rows of :func:`articulated_loop`'s vector scratch, by name (each as wide as the
#: widest of n, task, the raw readings and one sensor's measurement)
_SCRATCH = Layout.declare(
    ("raw", (), "one sensor's raw readings"), ("one", (), "one sensor's conditioned reading"),
    ("q", (), "q at t_k"), ("qd", (), "qd at t_k"), ("q_m", (), "the encoders' q_m"),
    ("g_m", (), "g(q_m)"), ("g", (), "g(q), the fused kinematics' (unread)"),
    ("x", (), "f(q)"), ("v", (), "J(q) qd"), ("x_m", (), "f(q_m)"),
    ("v_m", (), "J(q_m) qd_m"), ("f_hand", (), "F_hand"), ("f_env", (), "F_env(x_m, v_m)"),
    ("duty", (), "each joint's duty held"), ("tau_ext", (), "the held joint torque"),
    ("x_zero", (), "f(0), the exact method's"), ("zeros", (), "q = 0, never written"),
    ("work", (), "each joint's actuator work up to t_k"),
    ("command", (), "each joint's command c_k after the start ramp"),
    name="n-joint tick scratch rows")
_SC = _SCRATCH.sized()
_SCRATCH_ROWS = _SC.size
(_R_RAW, _R_ONE, _R_Q, _R_QD, _R_QM, _R_GM, _R_G, _R_X, _R_V, _R_XM, _R_VM, _R_FHAND, _R_FENV,
 _R_DUTY, _R_TAU, _R_XZERO, _R_ZEROS, _R_WORK, _R_COMMAND) = (
    _SC.offset(f.name) for f in _SCRATCH.fields)


def _tick_function(exact_method: bool, one_joint: bool = False):
    """:func:`_ticks` compiled for one kind of method: ``exact_method`` True, the exact
    method (a linear mechanism, no kernel per tick), False, every other. One source, the
    flag frozen at compile time (numba takes a closure's cells as constants, and its
    disk cache keys on them), so that the exact path's machine code holds none of the
    other methods' branches (the kernels' calls, the plant's step, the torque ``J^T
    F_hand``) and the per-tick tests of ``exact`` fold away. Measured on the 1-DoF
    route's wall.toml runs (bench/bench_exact_n1.py's ``route`` and ``route_sine``, the
    old and the new tick compiled side by side in one process, interleaved, four
    processes on the shared 2-core machine): 1-3% of a tick, least of 25 rounds, where
    the same code's time moves by up to 15% from one process to the next (the route
    against the 1-DoF loop 0.89-1.26x held in one process: placement, not code). The
    price: the tick is compiled twice (its cold compile ~6.5 -> ~9.5 s of CPU).

    ``one_joint`` True: the exact tick with ``n = 1`` joint and ``task = 1`` axis frozen at
    compile time, the 1-DoF route's and a one-joint slider's (every ``for j in range(n)``
    and ``for a in range(task)`` then folds to straight-line code, and the logs' and the
    tables' addresses to constants): measured on bench/bench_exact_n1.py's wall.toml 10 s
    runs, both forms compiled side by side in one process, three processes, the shared
    2-core machine, least of 30 interleaved rounds, the route's tick 0.85-0.90x of the
    1-DoF loop's with the held hand and 0.90-0.92x with the sine hand, where the general
    form took 0.97-1.10x; the same numbers to the bit (the same operations in the same
    order). Across processes the cached route against the 1-DoF loop still moves by
    +-10% (0.90-1.09x, light load, least of 25: placement, not code). A third compile
    (~3 s of CPU cold).
    :func:`articulated_loop` picks the function by ``method`` and the shapes."""

    @nb.njit(cache=True, error_model="numpy", _nrt=False)
    def _ticks(method, dynamics, gravity_torque, forward_kinematics, jacobian, mech_p, joint_p,
               limits, coef, n_sub, period, law, ctrl_p, ctrl_s, env, meas, addresses, planes,
               sens_p, sens_s, ft_p, ft_s, hand_p, hand_ticks, tau_grid, ramp_time, delay,
               held_start, z, noise, log_joint, log_task, log_out, out, vectors, jacobians,
               pending, M, work, drive, step, kinematics, fused):
        """The ticks of :func:`articulated_loop` on its scratch; allocates nothing.

        With the exact method (a linear mechanism, ``x = f(0) + J q``,
        :mod:`.articulated_exact`) the kinematics are folded in once before the first tick:
        ``f(0)``, ``J`` and ``g`` from the mechanism's kernels at ``q = 0``, then ``x = f(0) +
        J q`` and ``v = J qd`` in the tick (at ``q_m`` for the measurement), so no kernel is
        called per tick, and the measurement's constant ``J`` and ``g`` are written once; the
        held torque ``tau_grid`` (n, grid), made by the set-up for every grid point of the
        hand's motion (:func:`hapticlab.engine.articulated_setup.held_torque_grid`, as the
        1-DoF set-up makes its hand's ``F_ref``), is read on the grid, and the joints' exact
        plant is inlined (:func:`.articulated_period._exact_period_on_grid`). Every other
        method calls the kernels at ``q`` and ``q_m`` and the plant's
        :func:`~hapticlab.engine.articulated_plant.articulated_step`. ``tau_grid`` of one
        column holds (``stride = 0``), a longer one is the sub-step grid (``stride = 1``);
        ``hand_ticks`` of one row holds, a longer one has a row a tick. ``fused``: the
        mechanism's fused ``kinematics`` is called, once at ``q`` (``f``, ``J``; its ``g``
        unread) and once at ``q_m`` (``f``, ``J``, ``g``), in place of five calls of its three
        kernels (the same formulas in the same order, so the same numbers to the bit:
        tests/test_kinematics_kernel.py; measured, 0.196 -> 0.086 us a tick)."""
        n_ticks = log_joint.shape[0]
        # one joint and one axis frozen (``one_joint``: articulated_loop checked the shapes)
        n = 1 if one_joint else z.shape[1]
        task = 1 if one_joint else hand_p.shape[1]
        stride = 1 if tau_grid.shape[1] > 1 else 0
        moving = hand_ticks.shape[0] > 1
        at_t = addresses[_AT_TIME]
        at_q = addresses[_AT_Q]
        at_qd = addresses[_AT_QD]
        at_i = addresses[_AT_I]
        at_f = addresses[_AT_F]
        at_x = addresses[_AT_X]
        at_v = addresses[_AT_V]
        at_j = addresses[_AT_J]
        at_g = addresses[_AT_G]
        raw = vectors[_R_RAW]
        one = vectors[_R_ONE]
        q = vectors[_R_Q, :n]
        qd = vectors[_R_QD, :n]
        q_m = vectors[_R_QM, :n]
        g_m = vectors[_R_GM, :n]
        g_q = vectors[_R_G, :n]
        x = vectors[_R_X, :task]
        v = vectors[_R_V, :task]
        x_m = vectors[_R_XM, :task]
        v_m = vectors[_R_VM, :task]
        f_hand = vectors[_R_FHAND, :task]
        f_env = vectors[_R_FENV, :task]
        duty = vectors[_R_DUTY, :n]
        commands = vectors[_R_COMMAND, :n]
        tau_ext = vectors[_R_TAU, :n]
        x_zero = vectors[_R_XZERO, :task]
        work_sum = vectors[_R_WORK, :n]
        for j in range(n):
            work_sum[j] = 0.0
        J = jacobians[0]
        J_m = jacobians[1]
        # the exact method: a linear mechanism's f(0), J and g, once; the tick holds only
        # J^T (force + K (anchor - f(0)) + B anchor') on the grid (tau_grid, made by the
        # set-up: articulated_setup.held_torque_grid), the hand's K and B being in its joints'
        # models. J and g are constant there, so their measurement entries are written once
        exact = exact_method
        if exact:
            zeros = vectors[_R_ZEROS, :n]
            forward_kinematics(mech_p, zeros, x_zero)
            jacobian(mech_p, zeros, J)
            jacobian(mech_p, zeros, J_m)
            gravity_torque(mech_p, zeros, g_m)
            for a in range(task):
                for j in range(n):
                    meas[at_j + a * n + j] = J_m[a, j]
            for j in range(n):
                meas[at_g + j] = g_m[j]
        # without an F/T sensor its reading is NaN at every tick (transduce's rule, which
        # condition's filters keep), so it is written, not computed (its filter state is
        # read by nothing else)
        has_ft = task > 0 and ft_p[0, _FT_HAS_FORCE] > 0.0
        for k in range(n_ticks):
            t = k * period
            g_k = k * n_sub * stride  # t_k on the held torque's grid
            h_k = k if moving else 0  # and in the hand's motion at the ticks
            # 1. the hand, at the true TCP
            for j in range(n):
                q[j] = z[ap.Z_Q, j]
                qd[j] = z[ap.Z_V, j]
            if exact:
                _affine_tcp(x_zero, J, q, x, task, n)
            elif fused:
                kinematics(mech_p, q, x, J, g_q)
            else:
                forward_kinematics(mech_p, q, x)
                jacobian(mech_p, q, J)
            for a in range(task):
                va = 0.0
                for j in range(n):
                    va += J[a, j] * qd[j]
                v[a] = va
                f_hand[a] = (hand_ticks[h_k, _M_FORCE, a]
                             + hand_p[_H_K, a] * (hand_ticks[h_k, _M_ANCHOR, a] - x[a])
                             + hand_p[_H_B, a] * (hand_ticks[h_k, _M_RATE, a] - va))
            # 2. sense: each joint, then each axis of the F/T sensor, then the kinematics
            meas[at_t] = t
            for j in range(n):
                transduce(sens_p[j], q[j], z[ap.Z_I, j], 0.0, noise[k, j], 0.0, raw)
                condition(sens_p[j], sens_s[j], t, raw, one)
                q_m[j] = one[POSITION]
                meas[at_q + j] = one[POSITION]
                meas[at_qd + j] = one[VELOCITY]
                meas[at_i + j] = one[CURRENT]
            for a in range(task):
                if has_ft:
                    transduce(ft_p[a], 0.0, 0.0, f_hand[a], 0.0, noise[k, n + a], raw)
                    condition(ft_p[a], ft_s[a], t, raw, one)
                    meas[at_f + a] = one[FORCE]
                else:
                    meas[at_f + a] = np.nan
            if exact:
                _affine_tcp(x_zero, J_m, q_m, x_m, task, n)
            else:
                if fused:
                    kinematics(mech_p, q_m, x_m, J_m, g_m)
                else:
                    forward_kinematics(mech_p, q_m, x_m)
                    jacobian(mech_p, q_m, J_m)
                    gravity_torque(mech_p, q_m, g_m)
                for a in range(task):
                    for j in range(n):
                        meas[at_j + a * n + j] = J_m[a, j]
                for j in range(n):
                    meas[at_g + j] = g_m[j]
            for a in range(task):
                va = 0.0
                for j in range(n):
                    va += J_m[a, j] * meas[at_qd + j]
                v_m[a] = va
                meas[at_x + a] = x_m[a]
                meas[at_v + a] = va
            # 3. control; the start ramp when the command is made; the delay line
            law(ctrl_p, ctrl_s, env, meas, out)
            scale = 1.0 if ramp_time <= 0.0 or t >= ramp_time else t / ramp_time
            for j in range(n):
                commands[j] = out[j] * scale
                if k == 0 and held_start:
                    volts, _saturated = duty_to_voltage(commands[j], joint_p[j, ap.J_SUPPLY])
                    z[ap.Z_I, j] = volts / joint_p[j, ap.J_R]
            # the delay line and the plant's period are articulated_period's, which the
            # live sim device calls one period at a time: one rule for both
            delay_line(pending, delay, k, commands, duty)
            # 4. the hand's torque held over the period (the exact method's, on the grid, was
            # made before the first tick); the plant
            if not exact:
                for j in range(n):
                    tau = 0.0
                    for a in range(task):
                        tau += J[a, j] * f_hand[a]
                    tau_ext[j] = tau
            planes_force_into(planes, x_m, v_m, f_env)
            for j in range(n):
                log_joint[k, _L_WORK, j] = work_sum[j]
                log_joint[k, _L_Q, j] = q[j]
                log_joint[k, _L_QD, j] = qd[j]
                log_joint[k, _L_I, j] = z[ap.Z_I, j]
                log_joint[k, _L_DUTY, j] = duty[j]
                log_joint[k, _L_QM, j] = q_m[j]
                log_joint[k, _L_QDM, j] = meas[at_qd + j]
                log_joint[k, _L_IM, j] = meas[at_i + j]
            for a in range(task):
                log_task[k, _L_X, a] = x[a]
                log_task[k, _L_V, a] = v[a]
                log_task[k, _L_FENV, a] = f_env[a]
                log_task[k, _L_FHAND, a] = f_hand[a]
                log_task[k, _L_FM, a] = meas[at_f + a]
                # what the law read, from the scratch the measurement was written from
                # (a law may write its buffer: the scratch is what it was handed)
                log_task[k, _L_XM, a] = x_m[a]
                log_task[k, _L_VM, a] = v_m[a]
            for c in range(out.size):
                log_out[k, c] = out[c]
            # the plant through its address (``step``, articulated_plant.articulated_step)
            # where the method is not the exact one: called by name, numba would link the
            # whole plant into this function and generate it again (~28 s of CPU cold)
            hold_period(method, step, dynamics, mech_p, joint_p, limits, coef, n_sub, period,
                        z, duty, tau_grid, g_k, stride, tau_ext, M, work, drive)
            for j in range(n):
                log_joint[k, _L_U, j] = drive[ap.D_VOLTAGE, j]
                log_joint[k, _L_FRICTION, j] = drive[ap.D_FRICTION, j]
                log_joint[k, _L_SAT, j] = drive[ap.D_SATURATED, j]
                log_joint[k, _L_LIMITED, j] = drive[ap.D_LIMITED, j]
                log_joint[k, _L_STOP, j] = drive[ap.D_END_STOP, j]
                work_sum[j] += drive[ap.D_WORK, j]

    return _ticks


#: the tick for the exact method, for it at n = 1 with one task axis, and for every other
#: method (:func:`_tick_function`)
_ticks_exact = _tick_function(True)
_ticks_exact_one = _tick_function(True, True)
_ticks_other = _tick_function(False)


@nb.njit(_LOOP_SIGNATURE, cache=True)
def articulated_loop(method, dynamics, gravity_torque, forward_kinematics, jacobian, mech_p,
                     joint_p, limits, coef, n_sub, period, law, ctrl_p, ctrl_s, env,
                     meas, addresses, planes, sens_p, sens_s, ft_p, ft_s, hand_p, hand_ticks,
                     tau_grid, ramp_time, delay, held_start, z, noise, log_joint, log_task,
                     log_out, step, kinematics, fused):
    """Run ``log_joint.shape[0]`` ticks (the module's docstring); ``z`` (3, n) goes from
    the initial state to the final one in place, the logs are filled in place.

    ``sens_p``/``sens_s``: (n, .) joint sensor parameters and conditioning state;
    ``ft_p``/``ft_s``: (task, .) the F/T sensor's; ``hand_p``: (:data:`HAND_ROWS`, task);
    ``hand_ticks``: (1 or ticks, :data:`HAND_MOTION`, task), the hand's motion held or at
    each tick; ``tau_grid``: the exact method's held joint torque ``J^T (force + K (anchor
    - f(0)) + B anchor')``, (n, 1) for a hand that holds, (n, ``ticks n_sub + 1``) on the
    sub-step grid for one that moves
    (:func:`hapticlab.engine.articulated_setup.held_torque_grid`), unread by the other
    methods (any (n, 1));
    ``noise``: (ticks, n + task) standard normal draws, joint ``j``'s current noise in
    column ``j``, the F/T axis ``a``'s in column ``n + a``; ``addresses``
    (:data:`TICK_ADDRESS`, :func:`measurement_addresses`) says where each measured quantity
    goes in ``meas``, the law's measurement buffer (an n-joint law's
    :data:`hapticlab.controllers.task_law.TASK_MEASUREMENT`, or the 1-DoF route's);
    ``planes``: the plane table (:data:`hapticlab.environment.plane.PLANE_ROW` rows) whose
    force at the measured TCP is logged (an n-joint law's environment table; the 1-DoF
    route's holds none: its law renders 1-D objects, named after the run); ``kinematics``
    the mechanism's fused kernel where ``fused`` (:func:`no_kinematics` where it has none).

    This function allocates the run's scratch, once, and hands it to :func:`_ticks`,
    which runs every tick without reference counting (``_nrt=False``, as the plant's
    period is compiled): the tick's row views of the sensor tables (``sens_p[j]``, ...)
    then cost nothing, where each cost two atomic reference counts a tick."""
    n = z.shape[1]
    task = hand_p.shape[1]
    vectors = np.zeros((_SCRATCH_ROWS, max(n, task, RAW_SIZE, MEASUREMENT_SIZE)))
    jacobians = np.zeros((2, task, n))
    pending = np.zeros((max(delay, 1), n))  # slot k % delay holds c_(k-delay), per joint
    M = np.empty((n, n))
    work = np.zeros((ap.WORK_SIZE + n, n))
    drive = np.zeros((len(ap.DRIVE_ROWS), n))
    out = np.zeros(log_out.shape[1])
    if method == ap.METHOD_EXACT and n == 1 and task == 1:
        _ticks_exact_one(method, dynamics, gravity_torque, forward_kinematics, jacobian,
                         mech_p, joint_p, limits, coef, n_sub, period, law, ctrl_p, ctrl_s, env,
                         meas, addresses, planes, sens_p, sens_s, ft_p, ft_s, hand_p,
                         hand_ticks, tau_grid, ramp_time, delay, held_start, z, noise,
                         log_joint, log_task, log_out, out, vectors, jacobians, pending, M,
                         work, drive, step, kinematics, fused)
    elif method == ap.METHOD_EXACT:
        _ticks_exact(method, dynamics, gravity_torque, forward_kinematics, jacobian, mech_p,
                     joint_p, limits, coef, n_sub, period, law, ctrl_p, ctrl_s, env, meas,
                     addresses, planes, sens_p, sens_s, ft_p, ft_s, hand_p, hand_ticks, tau_grid,
                     ramp_time, delay, held_start, z, noise, log_joint, log_task, log_out, out,
                     vectors, jacobians, pending, M, work, drive, step, kinematics, fused)
    else:
        _ticks_other(method, dynamics, gravity_torque, forward_kinematics, jacobian, mech_p,
                     joint_p, limits, coef, n_sub, period, law, ctrl_p, ctrl_s, env, meas,
                     addresses, planes, sens_p, sens_s, ft_p, ft_s, hand_p, hand_ticks, tau_grid,
                     ramp_time, delay, held_start, z, noise, log_joint, log_task, log_out, out,
                     vectors, jacobians, pending, M, work, drive, step, kinematics, fused)
