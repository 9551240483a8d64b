"""The simulated device, stepped one period at a time in real time.

The same plant as the offline engine, set up from the n-joint engine's own pieces and
stepped by its own compiled period (:mod:`hapticlab.engine.articulated_period`): the
1-DoF device as one joint, the motor shaft ``q`` with the slider ``x = f(0) + J q =
P q`` (:func:`hapticlab.device.as_articulated.as_articulated`), the scenario's hand as
a one-axis :class:`~hapticlab.operator.TaskSpaceHand`
(:func:`hapticlab.engine.articulated_hand.task_hand`), the joint's exact model
(:func:`hapticlab.engine.articulated_exact.exact_coefficients`), its sensors in joint
units (:mod:`hapticlab.device.joint_sensors`). Two compiled calls a tick:
:meth:`SimDevice.sense` at ``t_k`` (:func:`~hapticlab.engine.articulated_period.
sense_tick`: the hand's force at the TCP, the joint's transducers and the F/T sensor's)
and :meth:`SimDevice.step` (:func:`~hapticlab.engine.articulated_period.period_step`:
the delay line and one period of the plant with the duty held). A live ``sim`` run
therefore follows, tick for tick, the offline run of the same scenario on the n-joint
tick (:func:`hapticlab.engine.one_dof_route.simulate_on_tick`, to the bit where nothing
was dragged) and today's 1-DoF engine (:func:`hapticlab.engine.simulate.simulate`) to
round-off (``hapticlab replay`` checks it; tests/test_live_n_joint.py). It backs the
``sim`` driver inside the haptic loop, the UDP device server and the serial board
emulator.

What the 1-DoF live loop is given is in metres, as before: the raw readings
``P q_raw`` (the encoder's ``floor(q / dq) dq`` at the TCP), the current and the F/T
sensor's force (:meth:`SimDevice.sense`), and the true state :attr:`SimDevice.z` ``=
[P q, P qd, i]`` (``x = f(0) + J q`` with ``f(0) = 0``, ``J = P``, the tick's sums).
Where the two 1-DoF routes differ, to round-off: :mod:`hapticlab.engine.one_dof_route`'s
docstring lists it (the state in joint units, the encoder's edge through ``P``, the
hand's force ``K (x_h - x) + B (xdot_h - v)`` against ``F_ref - k x - b v``).

**The hand.** On the exact path the hand's stiffness and damping are in the joint's
model, and only the held torque is an input, on the sub-step grid
(:func:`hapticlab.engine.articulated_hand.held_torque_grid`)::

    tau[g] = J^T (force[g] + K (anchor[g] - f(0)) + B anchor'[g])

With ``J = P``, ``f(0) = 0`` and the 1-DoF hand (``force = 0``, ``anchor = x_h``,
``K = k``, ``B = b``) that is ``tau = P (k x_h + b xdot_h) = P F_ref``: the 1-DoF
engine's held force through the ratio (a force operator: ``K = B = 0``, ``force =
F(t)``, ``tau = P F``).

A live view may drag the hand's target (:attr:`SimDevice.hand_request`, m;
NaN leaves the scenario's motion in charge). The hand then follows the
pointer with a first-order lag of :data:`HAND_LAG_S`, as a person's hand
would (a pointer jumps between frames at 30-60 Hz; a hand does not):

.. math:: x_f \\leftarrow x_f + (1 - e^{-T/\tau})(x_r - x_f), \\qquad
          \\dot x_f = (x_f - x_f^-)/T

as the hand's anchor and its rate at that tick (``anchor = x_f``, ``anchor' =
xdot_f``: the hand's force at ``t_k``), in place of the scenario's motion, and their
held torque ``P (k x_f + b xdot_f) = P F_ref`` at the period's sub-step boundaries,
the 1-DoF ``F_ref = k x_f + b xdot_f`` through the ratio (``x_f`` is, at the ticks, the
exact response of ``tau xdot_f + x_f = x_r`` to a request held over each period;
``xdot_f`` its mean rate over the period). It starts from where the scenario's hand
was, so that taking hold does not jump, and giving the hand back does not either
(:meth:`SimDevice._give_back`).

The hand's held torque (on the sub-step grid), its motion (at the ticks) and the
sensors' noise are made ahead in blocks (``block_s``, default 0.25 s), outside the
per-tick path except for the tick that starts a block. That tick pays for the whole
block, so a block is kept short: a 60 s block took 23-30 ms at a load of 5 on this
project's 2-core machine, more than the default 20 consecutive missed periods that fault
a live run (the review of issue 20, tranche 9); a block's numbers are the same whatever
its length (tests/test_live_n_joint.py runs 0.7 s blocks against the offline run, to
the bit). The noise is drawn from the
scenario's seed in the engine's order (a tick's row: the joint's current, then the F/T
axis's force), so the draws match an offline run's.
"""

from __future__ import annotations

import numpy as np

from ..device.as_articulated import as_articulated
from ..device.device import Device
from ..device.joint_sensors import draws_noise, force_sensor_parameters, joint_sensor_parameters
from ..device.sensors import RAW_CURRENT, RAW_FORCE, RAW_POSITION, RAW_SIZE
from ..engine import articulated_plant as ap
from ..engine.articulated_exact import exact_coefficients, resolve_method
from ..engine.articulated_hand import hand_tables, held_torque_grid, task_hand
from ..engine.articulated_period import HAND_MOTION, HAND_ROWS, period_step_exact, sense_tick_exact
from ..engine.setup import check_initial_position
from ..errors import ParameterError
from ..operator import ForceOperator, HandOperator

#: time constant of the hand following a dragged target (s)
HAND_LAG_S = 0.05
#: a hand given back follows the scenario's motion exactly once this near it (m)
HAND_HANDOVER_M = 1e-9

_HR = HAND_ROWS.sized()
_H_K = _HR.offset("stiffness_N_per_m")
_H_B = _HR.offset("damping_N_s_per_m")
_HM = HAND_MOTION.sized()
_M_FORCE = _HM.offset("force_N")
_M_ANCHOR = _HM.offset("anchor_m")
_M_RATE = _HM.offset("anchor_velocity_m_per_s")


def hand_motion_block(hand, count: int, step: float, first: int) -> np.ndarray:
    """A task-space hand's motion, :data:`~hapticlab.engine.articulated_tick.HAND_MOTION`
    rows (rows, task, count), at ``t = (first + arange(count)) step``
    (:meth:`hapticlab.operator.TaskSpaceHand.reference_on_grid` from grid point
    ``first``)."""
    grid = np.zeros((_HM.size, len(hand.force), count))
    grid[_M_FORCE], grid[_M_ANCHOR], grid[_M_RATE] = hand.reference_on_grid(count, step, first)
    return grid


class SimDevice:
    """One simulated device and hand; :meth:`sense` at ``t_k``, then :meth:`step`."""

    def __init__(self, device: Device, operator: HandOperator | ForceOperator, period: float,
                 substeps: int = 10, seed: int = 0, initial_position: float = 0.0,
                 block_s: float = 0.25, delay: int = 0) -> None:
        check_initial_position(device, initial_position)
        self.device = device
        self.operator = operator
        self.period = float(period)
        self.n_sub = int(substeps)
        # the n-joint set-up's pieces (engine/articulated_setup.py), as the 1-DoF route
        # makes them (one_dof_route.one_dof_setup), unlocked, without the start ramp (a
        # live run's ramp is its safety stage's) and without the port work
        joint = as_articulated(device)
        self.joint_device = joint
        self.hand = hand = task_hand(operator)
        q0 = [initial_position / device.ratio]
        # the exact method (a 1-DoF device's slider is linear: resolve_method refuses
        # anything else), whose compiled calls take no first-class function
        resolve_method(joint, hand, "exact", q0)
        n, task = joint.dof, joint.task_dim
        self.mech_p = joint.mechanism.parameters()
        self.coef = np.zeros((n, ap.COEF_SIZE))
        ap.electrical_coefficients(ap.device_joint_table(joint), self.period / self.n_sub,
                                   self.coef)
        exact_coefficients(joint, hand, self.period, self.n_sub, self.coef, q0)
        self.sens_p = joint_sensor_parameters(joint, self.period)
        self.ft_p = force_sensor_parameters(joint, self.period)
        self.hand_p = hand_tables(hand, task, 1, 1, self.period)[0]
        kernels = joint.mechanism.kernels
        # f(0) and J from the mechanism's kernels at q = 0, as the tick and
        # held_torque_grid take them (a linear mechanism's, constant)
        self._x_zero = np.zeros(task)
        self._J = np.zeros((task, n))
        kernels.forward_kinematics(self.mech_p, np.zeros(n), self._x_zero)
        kernels.jacobian(self.mech_p, np.zeros(n), self._J)
        self._ratio = float(self._J[0, 0])  # P, m/rad: the readings' and the state's scale
        self._x_zero0 = float(self._x_zero[0])
        self.noisy = draws_noise(joint)
        self.set_delay(delay)
        self.rng = np.random.default_rng(seed)
        self.block = max(1, int(round(block_s / self.period)))
        #: the plant's state in joint units, (3, n): q (rad), qd (rad/s), i (A)
        self.z_joint = np.zeros((3, n))
        self.z_joint[ap.Z_Q] = q0
        self._z_joint0 = self.z_joint[:, 0]  # joint 0's (q, qd, i), a view
        #: the true state the 1-DoF loop reads, [x, v, i] (m, m/s, A): P q, P qd, i
        self.z = np.zeros(3)
        self._publish_state()
        self.drive = np.zeros((len(ap.DRIVE_ROWS), n))
        self.tick = 0
        self._block_start = -1
        # the held torque on the sub-step grid (what the period reads), the hand's motion
        # at the ticks (what the sensing reads), and the scenario's of each (a dragged
        # hand overwrites a tick's; a hand given back returns to them): n + 2 HAND_MOTION
        # rows a tick beside 2 n a sub-step, as the 1-DoF device's F_ref and its copy
        count = self.block * self.n_sub + 1
        self._tau = np.zeros((n, count))
        self._tau_scenario = np.zeros_like(self._tau)
        self._motion = np.zeros((_HM.size, task, self.block))
        self._motion_scenario = np.zeros_like(self._motion)
        self._noise = np.zeros((self.block, n + task))
        self._hand_x = np.zeros(self.block)
        # the compiled calls' buffers, made once
        self._raw = np.zeros((n + task, RAW_SIZE))
        # row views made once: a tick reads them by one index (two cost more, per read)
        self._raw_joint, self._raw_ft = self._raw[0], self._raw[n]
        self._x = np.zeros(task)
        self._v = np.zeros(task)
        self._f_hand = np.zeros(task)
        self._tau_ext = np.zeros(n)
        self._command = np.zeros(n)
        self._duty = np.zeros(n)
        self.hand_force_N = 0.0
        #: where the hand wanted to be at the last :meth:`sense` (m; NaN for a force operator)
        self.hand_position = float("nan")
        #: where a view drags the hand's target (m); NaN: the scenario's motion
        self.hand_request = float("nan")
        self._hand_lag = 1.0 - np.exp(-self.period / HAND_LAG_S)
        self._hand_held = False  # the lag's state below is live
        self._hand_x_f = 0.0
        self._hand_offset = float("nan")  # while being given back: x_h - the scenario's
        self._make_block(0)

    @property
    def has_force_sensor(self) -> bool:
        return self.device.force_sensor is not None

    def _publish_state(self) -> None:
        """:attr:`z` from the joint's state: ``x = f(0) + J q``, ``v = 0 + J qd`` (the
        tick's sums, so that the TCP is the offline run's to the bit), ``i``."""
        joint, z, P = self._z_joint0, self.z, self._ratio
        z[0] = self._x_zero0 + P * joint[ap.Z_Q]
        z[1] = 0.0 + P * joint[ap.Z_V]
        z[2] = joint[ap.Z_I]

    def _make_block(self, first_tick: int) -> None:
        h = self.period / self.n_sub
        count = self.block * self.n_sub + 1
        t = (first_tick * self.n_sub + np.arange(count)) * h
        # the offline set-up's evaluation of the hand (articulated_hand.hand_tables), by
        # blocks: the same numbers as its whole grid, so that a live sim run replays to
        # the bit
        grid = hand_motion_block(self.hand, count, h, first_tick * self.n_sub)
        if not np.all(np.isfinite(grid)):
            raise ParameterError("operator: the hand's reference force is not finite")
        self._tau[:] = held_torque_grid(self.joint_device, self.hand_p, grid)
        self._tau_scenario[:] = self._tau  # a dragged hand overwrites a tick's columns
        self._motion[:] = grid[:, :, :-1:self.n_sub]
        self._motion_scenario[:] = self._motion
        self._hand_x[:] = self.operator.hand_position(t[:-1:self.n_sub])
        if self.noisy:
            self._noise[:] = self.rng.standard_normal(self._noise.shape)
        self._block_start = first_tick

    @property
    def time_s(self) -> float:
        """``t_k`` of the coming :meth:`sense` (s)."""
        return self.tick * self.period

    def sense(self, raw: np.ndarray) -> None:
        """The raw readings at ``t_k`` (see :mod:`.driver`) from the true state, in metres:
        ``P q_raw``, the current, the force."""
        if self.tick - self._block_start >= self.block:
            self._make_block(self.tick)
        k = self.tick - self._block_start
        if self.hand_request == self.hand_request and self.operator.kind == "hand":
            self._follow_request(k)
        elif self._hand_held:
            self._give_back(k)
        sense_tick_exact(self._x_zero, self._J, self.sens_p, self.ft_p, self.hand_p,
                         self._motion, k, self.z_joint, self._noise, k, self._raw, self._x,
                         self._v, self._f_hand, self._tau_ext)
        self.hand_force_N = float(self._f_hand[0])
        if not self._hand_held:
            self.hand_position = self._hand_x[k]
        joint, ft = self._raw_joint, self._raw_ft
        raw[RAW_POSITION] = self._ratio * joint[RAW_POSITION]
        raw[RAW_CURRENT] = joint[RAW_CURRENT]
        raw[RAW_FORCE] = ft[RAW_FORCE]

    def _torque(self, force, anchor, rate) -> np.ndarray:
        """``J^T (force + K (anchor - f(0)) + B rate)`` (n,), held_torque_grid's sum for one
        tick's motion (task,) (``f(0)`` and ``J`` the set-up's)."""
        J, x0, hp = self._J, self._x_zero, self.hand_p
        tau = np.zeros(J.shape[1])
        for j in range(J.shape[1]):
            for a in range(J.shape[0]):
                tau[j] = tau[j] + J[a, j] * (force[a] + hp[_H_K, a] * (anchor[a] - x0[a])
                                             + hp[_H_B, a] * rate[a])
        return tau

    def _follow_request(self, k: int) -> None:
        """This tick's hand motion from the dragged target, through the hand's lag."""
        if not self._hand_held:
            self._hand_held = True
            self._hand_x_f = float(self._hand_x[k])
        elif self._hand_offset == self._hand_offset:  # taken again while being given back
            self._hand_x_f = float(self._hand_x[k]) + self._hand_offset
        self._hand_offset = float("nan")
        before = self._hand_x_f
        self._hand_x_f = before + self._hand_lag * (self.hand_request - before)
        rate = (self._hand_x_f - before) / self.period
        # the tick's motion and its torque over the period's sub-step boundaries (a hand
        # operator's force is 0)
        m = self._motion
        m[_M_ANCHOR, :, k] = self._hand_x_f
        m[_M_RATE, :, k] = rate
        first = k * self.n_sub
        self._tau[:, first:first + self.n_sub + 1] = self._torque(
            m[_M_FORCE, :, k], m[_M_ANCHOR, :, k], m[_M_RATE, :, k])[:, None]
        self.hand_position = self._hand_x_f

    def _give_back(self, k: int) -> None:
        """This tick's hand motion while the hand returns to the scenario's: the
        scenario's anchor plus an offset ``e`` that decays with the same lag,
        ``e <- e exp(-T/tau)`` (its rate the offset's mean rate over the period), so that
        letting go does not jump either (the scenario's hand may be moving: the offset,
        not a chase, is what vanishes)."""
        scenario_x = float(self._hand_x[k])
        if self._hand_offset != self._hand_offset:  # just released
            self._hand_offset = self._hand_x_f - scenario_x
        before = self._hand_offset
        self._hand_offset = before * (1.0 - self._hand_lag)
        rate = (self._hand_offset - before) / self.period
        m, scenario = self._motion, self._motion_scenario
        m[_M_ANCHOR, :, k] = scenario[_M_ANCHOR, :, k] + self._hand_offset
        m[_M_RATE, :, k] = scenario[_M_RATE, :, k] + rate
        # the scenario's torque plus the offset's, J^T (K e + B e')
        zero = np.zeros(m.shape[1])
        extra = self._torque(zero, self._x_zero + self._hand_offset, zero + rate)
        first = k * self.n_sub
        last = first + self.n_sub + 1
        self._tau[:, first:last] = self._tau_scenario[:, first:last] + extra[:, None]
        self.hand_position = scenario_x + self._hand_offset
        self._hand_x_f = self.hand_position
        if abs(self._hand_offset) < HAND_HANDOVER_M:  # back: the scenario's from the next
            self._hand_held = False
            self._hand_offset = float("nan")

    def set_delay(self, delay: int) -> None:
        """Delay every duty :meth:`step` is given by ``delay`` samples (the scenario's
        declared computation delay, which a ``sim`` device reproduces): the duty given at
        ``t_k`` acts over ``[t_(k+delay), t_(k+delay+1))``; 0 before. The line starts
        empty."""
        if isinstance(delay, bool) or int(delay) != delay or not 0 <= delay <= 10_000:
            raise ParameterError(f"simulation.delay = {delay!r} is not allowed: must be a "
                                 "whole number of samples from 0 to 10000")
        self.delay = int(delay)
        self._pending = np.zeros((max(self.delay, 1), self.joint_device.dof))

    def clear_delay(self) -> None:
        """Empty the delay line: nothing given before acts any more (a zeroed device)."""
        self._pending[:] = 0.0

    def step(self, duty: float) -> None:
        """Hold ``duty``, through the delay line, over ``[t_k, t_k+1)``: the n-joint
        tick's delay line and plant (:func:`hapticlab.engine.articulated_period.
        period_step`), one compiled call; then ``t_k+1`` is the coming tick."""
        if self.tick - self._block_start >= self.block:
            self._make_block(self.tick)
        k = self.tick - self._block_start
        self._command[0] = duty
        period_step_exact(self.coef, self.n_sub, self.period, self.tick, self.delay,
                          self._pending, self._command, self.z_joint, self._tau,
                          k * self.n_sub, 1, self._duty, self.drive)
        self.tick += 1
        self._publish_state()

    def warm(self) -> None:
        """Load (or compile) the compiled calls on copies, leaving the device as it was."""
        z = self.z_joint.copy()
        sense_tick_exact(self._x_zero, self._J, self.sens_p, self.ft_p, self.hand_p,
                         self._motion, 0, z, self._noise, 0, self._raw.copy(), self._x.copy(),
                         self._v.copy(), self._f_hand.copy(), self._tau_ext.copy())
        period_step_exact(self.coef, self.n_sub, self.period, 0, self.delay,
                          self._pending.copy(), self._command.copy(), z, self._tau, 0, 1,
                          self._duty.copy(), self.drive.copy())

    @property
    def at_end_stop(self) -> bool:
        return self.drive[ap.D_END_STOP, 0] > 0.0
