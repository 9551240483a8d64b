"""The n-joint plant one tick at a time: a device stepped by a loop outside the engine.

:func:`hapticlab.engine.articulated_tick.articulated_loop` runs every tick of an offline
run in one compiled call; a live loop (the ``sim`` driver, the UDP device server, the
serial board emulator: :class:`hapticlab.runtime.sim_device.SimDevice`) reads the device
at ``t_k``, computes its duties itself, and hands them back. This module is that device's
two compiled calls a tick, each the n-joint tick's own rule (that module's docstring,
steps 1, 2 and 4, and step 3's delay line), general in ``n``:

* :func:`sense_tick`, at ``t_k`` from the true state ``z(t_k)``: the TCP ``x = f(q)``,
  ``v = J(q) qd`` (with the exact method, whose mechanism is linear, ``x = f(0) + J q``
  with ``f(0)`` and ``J`` made once by the caller: no kernel called), the hand's force
  there ``F_hand = force + K (anchor - x) + B (anchor' - v)`` (its motion read on the
  sub-step grid at ``g_k = k n_sub``), each joint's raw readings in joint units through
  :func:`hapticlab.device.sensors.transduce` (``floor(q_j / dq_j) dq_j``, the current with
  its noise draw ``noise[k, j]``), each task axis of the F/T sensor reading ``F_hand``
  (its draw ``noise[k, n + a]``; NaN without a sensor, ``transduce``'s rule), and the
  joint torque the hand holds over the period, ``tau_ext = J(q)^T F_hand`` (read by the
  methods other than the exact one);
* :func:`period_step`, after the duties are known: each joint's delay line (``c_(k-d)``,
  0 for ``k < d``, one slot row per joint: ``pending[k % d, j]``), then the plant over
  ``[t_k, t_k+1)`` with those duties held: for a linear mechanism the exact method on
  the hand's held-torque grid (:func:`_exact_period_on_grid`, each joint by
  :func:`hapticlab.engine.linear_plant.linear_substeps`; the held torque ``tau_grid[j,
  j0 + stride s]``, ``s = 0 .. n_sub``, made as
  :func:`hapticlab.engine.articulated_setup.held_torque_grid` makes it), and
  :func:`hapticlab.engine.articulated_plant.articulated_step` (called through its
  address, ``step``) otherwise. It fills the period's ``drive`` rows
  (:data:`hapticlab.engine.articulated_plant.DRIVE_ROWS`: the mean voltage and friction
  torque, the flags, the port work) and the duties held, ``duty``.

:func:`sense_tick_exact` and :func:`period_step_exact` are the two for a linear
mechanism (the exact method), without first-class function arguments, each of which a
call from Python converts at every call (:mod:`hapticlab.compiled`): measured on the
live 1-DoF device (``bench/bench_sim_device.py``, a shared 2-core machine), a tick's
``sense`` + ``step`` cost ~40 us with the four handles, ~3 us without (the 1-DoF plant's
path before: ~2.7 us). Nothing is allocated per call (``_nrt=False``: the callers own
every buffer). The same pieces, in the same order, are what
:func:`~hapticlab.engine.articulated_tick._ticks` does inline for every tick of a run, so
a device stepped here one period at a time and the offline run of the same duties agree
to the bit where the hand's grid is the same (tests/test_live_n_joint.py: the 1-DoF
device against :func:`hapticlab.engine.one_dof_route.simulate_on_tick`, the PHANToM
against its offline run). :func:`delay_line` and :func:`hold_period` are
``inline="always"`` so that a compiled tick can call them in place of its own lines.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..device.sensors import transduce
from ..layout import Layout
from . import articulated_plant as ap
from .linear_plant import linear_substeps

#: the task-space hand's constants: ``hand_p[row, a]``
HAND_ROWS = Layout.declare(
    ("stiffness_N_per_m", (), "K, diagonal"),
    ("damping_N_s_per_m", (), "B, diagonal"),
    name="task-space hand rows")
#: the task-space hand's motion, a row each: on the sub-step grid ``t = g T / n_sub``,
#: ``g = 0 .. ticks n_sub`` (a moving hand), or one column ``g = 0`` (a hand that holds),
#: as :func:`hapticlab.engine.articulated_hand.hand_tables` lays it out
#: (``hand_grid[row, a, g]``: the live sim device's blocks); the offline loop reads it at
#: the ticks, ``hand_ticks[k, row, a]`` (:func:`hapticlab.engine.articulated_hand.run_hand`)
HAND_MOTION = Layout.declare(
    ("force_N", (), "force(t)"),
    ("anchor_m", (), "anchor(t), the springs' end"),
    ("anchor_velocity_m_per_s", (), "anchor'(t), the dampers' end"),
    name="task-space hand motion rows")

@nb.njit(inline="always")
def _affine_tcp(x_zero, J, q, x, task, n):
    """``x = f(0) + J q``: a linear mechanism's TCP (the exact method's; J is constant)."""
    for a in range(task):
        xa = x_zero[a]
        for j in range(n):
            xa += J[a, j] * q[j]
        x[a] = xa


@nb.njit(inline="always")
def _exact_period_on_grid(coef, n_sub, period, z, duty, tau_grid, j0, stride, drive):
    """The exact method over one period with each joint's held torque read on the
    sub-step grid, ``tau_grid[j, j0 + stride s]``, ``s = 0 .. n_sub``
    (:func:`hapticlab.engine.linear_plant.linear_substeps`' first-order hold): the form
    of :func:`hapticlab.engine.articulated_plant.exact_period` (which holds one torque,
    ``stride = 0``) for a moving hand; with one column and ``stride = 0`` it is that
    function's arithmetic. A ``coef`` without the exact columns gives a state that is not
    finite (the step's contract)."""
    n = z.shape[1]
    if coef.shape[1] < ap.COEF_SIZE:
        for j in range(n):
            z[ap.Z_Q, j] = np.nan
            z[ap.Z_V, j] = np.nan
            z[ap.Z_I, j] = np.nan
        return
    for j in range(n):
        q, qd, i, voltage, friction, saturated, limited, at_stop, work = linear_substeps(
            ap._joint_model(coef, j), n_sub, period, z[ap.Z_Q, j], z[ap.Z_V, j],
            z[ap.Z_I, j], tau_grid[j], j0, stride, duty[j])
        z[ap.Z_Q, j] = q
        z[ap.Z_V, j] = qd
        z[ap.Z_I, j] = i
        drive[ap.D_VOLTAGE, j] = voltage
        drive[ap.D_FRICTION, j] = friction
        drive[ap.D_SATURATED, j] = saturated
        drive[ap.D_LIMITED, j] = limited
        drive[ap.D_END_STOP, j] = at_stop
        drive[ap.D_WORK, j] = work


_HR = HAND_ROWS.sized()
_H_K = _HR.offset("stiffness_N_per_m")
_H_B = _HR.offset("damping_N_s_per_m")
_HM = HAND_MOTION.sized()
_M_FORCE = _HM.offset("force_N")
_M_ANCHOR = _HM.offset("anchor_m")
_M_RATE = _HM.offset("anchor_velocity_m_per_s")


@nb.njit(cache=True, inline="always")
def delay_line(pending, delay, k, command, duty):
    """Tick ``k``'s duties through each joint's delay line: ``pending`` (``max(delay, 1)``
    rows, n; zero at the start) holds in row ``k % delay`` the commands ``c_(k-delay)``,
    taken out into ``duty`` and replaced by ``c_k`` (``command``); ``delay = 0``: ``duty =
    command`` (:func:`hapticlab.engine.tick.delay_and_hold`'s rule, per joint)."""
    n = duty.shape[0]
    if delay > 0:
        slot = k % delay
        for j in range(n):
            duty[j] = pending[slot, j]
            pending[slot, j] = command[j]
    else:
        for j in range(n):
            duty[j] = command[j]


@nb.njit(cache=True, inline="always")
def hold_period(method, step, dynamics, mech_p, joint_p, limits, coef, n_sub, period, z, duty,
                tau_grid, j0, stride, tau_ext, M, work, drive):
    """The plant over one period with ``duty`` held (the module's docstring): the exact
    method on the held-torque grid ``tau_grid`` from column ``j0`` (``stride`` 1: the
    sub-step grid; 0: one value held), else ``step`` (:func:`hapticlab.engine.
    articulated_plant.articulated_step`) with ``tau_ext`` held."""
    if method == ap.METHOD_EXACT:
        _exact_period_on_grid(coef, n_sub, period, z, duty, tau_grid, j0, stride, drive)
    else:
        step(method, dynamics, mech_p, joint_p, limits, coef, n_sub, period, z, duty, tau_ext,
             M, work, drive)


@nb.njit(cache=True, error_model="numpy", _nrt=False)
def period_step(method, step, dynamics, mech_p, joint_p, limits, coef, n_sub, period, k,
                delay, pending, command, z, tau_grid, j0, stride, tau_ext, M, work, duty,
                drive):
    """Tick ``k``'s second half (the module's docstring): ``command`` (n,) through the delay
    line ``pending`` into ``duty`` (n,), then the plant from ``z(t_k)`` to ``z(t_k+1)`` in
    place (``z`` (3, n), :data:`hapticlab.engine.articulated_plant.STATE_ROWS`), its
    period's rows into ``drive`` (:data:`~hapticlab.engine.articulated_plant.DRIVE_ROWS`,
    n). ``M`` (n, n) and ``work`` (:data:`~hapticlab.engine.articulated_plant.WORK_SIZE` +
    n, n) are the plant's scratch; ``step`` and ``dynamics`` first-class functions
    (:class:`hapticlab.compiled.CompiledFunction` handles), unread by the exact method."""
    delay_line(pending, delay, k, command, duty)
    hold_period(method, step, dynamics, mech_p, joint_p, limits, coef, n_sub, period, z, duty,
                tau_grid, j0, stride, tau_ext, M, work, drive)


@nb.njit(cache=True, error_model="numpy", _nrt=False)
def period_step_exact(coef, n_sub, period, k, delay, pending, command, z, tau_grid, j0, stride,
                      duty, drive):
    """:func:`period_step` for the exact method (a linear mechanism), without its
    first-class function arguments: a call from Python converts each such argument at
    every call, several microseconds apiece (:mod:`hapticlab.compiled`), which the exact
    path, the 1-DoF devices' and so the live ``sim`` device's, need not pay."""
    delay_line(pending, delay, k, command, duty)
    _exact_period_on_grid(coef, n_sub, period, z, duty, tau_grid, j0, stride, drive)


@nb.njit(cache=True, inline="always")
def _hand_and_sensors(J, x, sens_p, ft_p, hand_p, hand_grid, g, z, noise, k, raw, v, f_hand,
                      tau_ext):
    """:func:`sense_tick` once the TCP ``x`` and ``J`` at ``q`` are known."""
    n = z.shape[1]
    task = hand_p.shape[1]
    for a in range(task):
        va = 0.0
        for j in range(n):
            va += J[a, j] * z[ap.Z_V, j]
        v[a] = va
        f_hand[a] = (hand_grid[_M_FORCE, a, g]
                     + hand_p[_H_K, a] * (hand_grid[_M_ANCHOR, a, g] - x[a])
                     + hand_p[_H_B, a] * (hand_grid[_M_RATE, a, g] - va))
    for j in range(n):
        transduce(sens_p[j], z[ap.Z_Q, j], z[ap.Z_I, j], 0.0, noise[k, j], 0.0, raw[j])
        tau = 0.0
        for a in range(task):
            tau += J[a, j] * f_hand[a]
        tau_ext[j] = tau
    for a in range(task):
        transduce(ft_p[a], 0.0, 0.0, f_hand[a], 0.0, noise[k, n + a], raw[n + a])


@nb.njit(cache=True, error_model="numpy", _nrt=False)
def sense_tick(forward_kinematics, jacobian, mech_p, J, sens_p, ft_p, hand_p, hand_grid, g, z,
               noise, k, raw, x, v, f_hand, tau_ext):
    """Tick ``k``'s first half at ``t_k`` (the module's docstring), from ``z`` (3, n).

    Writes the true TCP ``x = f(q)`` and ``J = J(q)`` (the mechanism's kernels,
    first-class functions), ``v = J qd`` (task,), the hand's force ``f_hand`` (task,)
    from its rows ``hand_p`` (:data:`hapticlab.engine.articulated_tick.HAND_ROWS`, task)
    and its motion ``hand_grid[row, a, g]`` (:data:`~hapticlab.engine.articulated_tick.
    HAND_MOTION`), the raw readings ``raw`` (n + task, RAW_SIZE; :data:`hapticlab.device.
    sensors.RAW`): row ``j`` joint ``j``'s sensors (``sens_p[j]``, draw ``noise[k, j]``),
    row ``n + a`` the F/T sensor's axis ``a`` (``ft_p[a]``, draw ``noise[k, n + a]``),
    and ``tau_ext = J^T F_hand`` (n,), the torque the period holds."""
    q = z[ap.Z_Q]
    forward_kinematics(mech_p, q, x)
    jacobian(mech_p, q, J)
    _hand_and_sensors(J, x, sens_p, ft_p, hand_p, hand_grid, g, z, noise, k, raw, v, f_hand,
                      tau_ext)


@nb.njit(cache=True, error_model="numpy", _nrt=False)
def sense_tick_exact(x_zero, J, sens_p, ft_p, hand_p, hand_grid, g, z, noise, k, raw, x, v,
                     f_hand, tau_ext):
    """:func:`sense_tick` for a linear mechanism (the exact method's): ``x = f(0) + J q``
    with ``f(0)`` (``x_zero``) and ``J`` the caller's, constant (made once from the
    mechanism's kernels at ``q = 0``, as the n-joint tick makes them); no kernel called,
    no first-class function argument (:func:`period_step_exact` says why)."""
    _affine_tcp(x_zero, J, z[ap.Z_Q], x, hand_p.shape[1], z.shape[1])
    _hand_and_sensors(J, x, sens_p, ft_p, hand_p, hand_grid, g, z, noise, k, raw, v, f_hand,
                      tau_ext)
