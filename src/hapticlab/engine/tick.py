"""The 1-DoF tick, compiled: sensors, conditioning, law, ramp, delay, hold, plant.

The 1-DoF loops are made of the same compiled pieces: the sensors
(:func:`hapticlab.device.sensors.transduce`, ``condition``), the control law
(the controller's *kernel*, :mod:`hapticlab.controllers.base`), the start ramp
(:func:`start_ramp`), and :func:`delay_and_hold` (the computation delay's line,
then the plant over one period, :func:`plant_period`). The offline 1-DoF loop
(:func:`run_loop`) composes them below; the sampled-loop analysis and the stability
guard run it, and :func:`hapticlab.engine.simulate.simulate_one_dof_loop` and
:func:`hapticlab.engine.batch.simulate_batch_one_dof_loop` keep it as the benches'
baseline and the tests' independent implementation, while
:func:`hapticlab.engine.simulate.simulate` and the batch run the n-joint tick at n = 1
(:mod:`.one_dof_route`; issue 20, tranche 11). The live runtime calls the same functions,
in two compiled calls a tick:
:func:`hapticlab.runtime.live_tick.live_step` (conditioning, environment, law,
safety) and :meth:`hapticlab.runtime.sim_device.SimDevice.step` (delay line and
plant), so that a live ``sim`` run and an offline run agree to the bit. What
each needs is made once per run by :mod:`.setup`.

Timing, exactly (``T`` the period, ``k = 0, 1, ..., N-1``):

1. At ``t_k = k T`` the sensors sample the plant's state ``z(t_k)`` (and the
   hand force at ``t_k``); the first sample is taken at ``t = 0``, from the
   initial state.
2. The controller computes its command ``c_k`` from that measurement (the
   computation itself takes no simulated time).
3. With a computation delay of ``n`` samples, the duty applied to the
   amplifier over ``[t_k, t_{k+1})`` is ``c_{k-n}``; before any command exists
   (``k < n``) it is 0. With ``n = 0`` the command from ``t_k`` acts at once.
   A start ramp (``Simulation.force_ramp_time`` ``T_r`` > 0, the force
   ramp-up a live run applies for safety) scales the command ``c_k`` by
   ``min(1, t_k / T_r)`` when it is made, before the delay, as the live safety
   stage does, so that a replay of a live run sees what the device was sent.
4. The amplifier holds that duty (zero-order hold) over the whole period;
   the plant is integrated over ``[t_k, t_{k+1})`` in ``substeps`` equal
   sub-steps: the linear part exactly (:mod:`.discretize`), the hand's
   reference force with a first-order hold between sub-step boundaries, dry
   friction as a per-sub-step complementarity problem
   (:mod:`hapticlab.device.friction`) and the amplifier's current limit per
   sub-step (:mod:`hapticlab.device.amplifier`). Within a sub-step the
   current limit is settled first, then friction given that voltage, then the
   voltage is corrected once for friction's (small) effect on the current
   through back-EMF; that correction's effect on friction is neglected.
   Last, the mechanical end stops (:mod:`hapticlab.device.end_stops`): a
   sub-step that ends past a stop ends at the stop, its velocity into the stop
   removed (a plastic impact; the position error is at most one sub-step's
   travel past the stop). The actuator's work over that sub-step is the free
   motion's scaled by the share of its travel that the TCP really made,
   ``(x_stop - x_j) / (x_free - x_j)``: the constrained motion goes from
   ``x_j`` to the stop and then rests, and at rest ``v = 0`` does no work, so a
   sub-step that starts at rest on the stop books none. The share is exact
   where the actuator's force is constant over the sub-step; otherwise the
   error is of the order of the force's change over one sub-step times that
   sub-step's travel, once per impact (``tests/test_end_stops.py``: within
   1e-6 of an event-located ``solve_ivp`` on a real drive).

Row ``k`` of every log holds what was true at ``t_k`` (state, measurement,
command) and what was applied over ``[t_k, t_{k+1})`` (the duty held; the
voltage and the friction force are their means over the sub-steps).

The actuator's work (``D_WORK``, J) is cumulative and, like the state, true at
``t_k``: ``W_k = integral from 0 to t_k of (k_t / P) i(t) v(t) dt``, the work
the motor's force at the TCP has done on the mechanism (positive when the
motor drives it). Each sub-step adds ``y_0^T G y_0`` (:mod:`.port_work`),
``y_0`` the sub-step's start state and the inputs it really held (the voltage
after the current limit, the external force less friction, the hand's
slope): exact for the integrated trajectory, to round-off, but for a sub-step
that ends on an end stop (step 4). A ``gram`` that is not 7 x 7 (the batch
passes a 1 x 1) skips it: ``Simulation.port_work`` asks for it.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import types

from ..controllers.base import KERNEL_TYPE, MATRIX, READONLY_VECTOR, VECTOR
from ..device.sensors import condition, transduce

# the exact plant of one linear drive over one period: one implementation, which the
# n-joint plant's exact method steps joint by joint (linear_plant.py)
from .linear_plant import plant_period  # also hapticlab.engine.tick.plant_period

# the offsets of the packed plant parameters, the drive log and one period's drive,
# generated from their declared layouts (plant_layout.py) and importable from here
from .plant_layout import (  # noqa: F401
    D_CURRENT_LIMITED,
    D_DUTY,
    D_END_STOP,
    D_FRICTION,
    D_HAND_FORCE,
    D_SATURATED,
    D_VOLTAGE,
    D_WORK,
    DRIVE_LOG_SIZE,
    P_COULOMB,
    P_GRAVITY,
    P_HAND_B,
    P_HAND_K,
    P_IMAX,
    P_LOCKED,
    P_LOWER_STOP,
    P_RAMP_TIME,
    P_STATIC,
    P_STRIBECK,
    P_SUPPLY,
    P_UPPER_STOP,
    PERIOD_DRIVE_SIZE,
    PLANT_PARAM_SIZE,
    W_CURRENT_LIMITED,
    W_END_STOP,
    W_FRICTION,
    W_SATURATED,
    W_VOLTAGE,
    W_WORK,
)


@nb.njit(cache=True, inline="always")
def start_ramp(plant_p, t):
    """The start ramp's scale of the duty at time ``t`` (s): ``min(1, t / T_ramp)``, 1 when
    ``T_ramp = 0`` (a live run's force ramp-up, :mod:`hapticlab.runtime.safety`)."""
    ramp = plant_p[P_RAMP_TIME]
    if ramp <= 0.0 or t >= ramp:
        return 1.0
    return t / ramp


@nb.njit(cache=True, inline="always")
def delay_and_hold(pending, delay, k, command, plant_p, phi, g0, g1, gram, n_sub, period, z,
                   f_ref, j0, drive):
    """Steps 3-4 of tick ``k``: the computation delay's line, then the plant over
    ``[t_k, t_k+1)`` with the delayed duty held (:func:`plant_period`, which fills
    ``drive``); returns that duty.

    The line: ``pending`` (at least ``max(delay, 1)`` slots, zero at the start) holds
    in slot ``k % delay`` the command ``c_(k-delay)``: it is taken out and ``c_k`` put
    in, so the duty is ``c_(k-delay)``, 0 for ``k < delay``; with ``delay = 0`` the
    command acts at once. The offline loop and the live simulated device
    (:meth:`hapticlab.runtime.sim_device.SimDevice.step`) both delay through this."""
    if delay > 0:
        slot = k % delay
        duty = pending[slot]
        pending[slot] = command
    else:
        duty = command
    plant_period(plant_p, phi, g0, g1, gram, n_sub, period, z, f_ref, j0, duty, drive)
    return duty


_RUN_LOOP_SIGNATURE = types.float64[::1](
    KERNEL_TYPE, READONLY_VECTOR, VECTOR, MATRIX, VECTOR, VECTOR, VECTOR, MATRIX, MATRIX, MATRIX,
    MATRIX, types.int64, types.int64, VECTOR, VECTOR, MATRIX, MATRIX, MATRIX, MATRIX, MATRIX,
)


@nb.njit(_RUN_LOOP_SIGNATURE, cache=True)
def run_loop(law, ctrl_p, ctrl_s, env, sens_p, sens_s, plant_p, phi, g0, g1, gram,
             n_sub, delay, z0, f_ref, noise, log_state, log_meas, log_out, log_drive):
    """Run ``log_state.shape[0]`` ticks; fill the logs in place; return the final state.

    ``law`` is the controller's kernel (:data:`hapticlab.controllers.base.KERNEL_TYPE`).

    ``f_ref`` holds the hand's reference force at every sub-step boundary
    (length ``N * n_sub + 1``), ``noise`` two standard normal draws per tick
    (current, force), ``gram`` the port-work matrix of :mod:`.port_work` (or 1 x 1 to
    skip the work).
    """
    n_ticks = log_state.shape[0]
    period = sens_p[1]
    z = z0.copy()
    raw = np.zeros(3)
    meas = np.zeros(log_meas.shape[1])
    out = np.zeros(log_out.shape[1])
    drive = np.zeros(PERIOD_DRIVE_SIZE)
    pending = np.zeros(max(delay, 1))  # ring buffer: slot k % delay holds c_(k-delay)
    k_h = plant_p[P_HAND_K]
    b_h = plant_p[P_HAND_B]
    work = 0.0
    for k in range(n_ticks):
        j0 = k * n_sub
        log_state[k, 0] = z[0]
        log_state[k, 1] = z[1]
        log_state[k, 2] = z[2]
        log_drive[k, D_WORK] = work
        hand = f_ref[j0] - k_h * z[0] - b_h * z[1]
        # 1. sense; 2. control
        transduce(sens_p, z[0], z[2], hand, noise[k, 0], noise[k, 1], raw)
        # the law is called here, not through a shared compiled wrapper of the two: a
        # wrapper (inlined or not) made this loop 1.5-1.7 times slower (measured on
        # examples/wall.toml, 60 s: 46-66 ms against 27-40 ms), which the 5% rule forbids
        condition(sens_p, sens_s, k * period, raw, meas)
        law(ctrl_p, ctrl_s, env, meas, out)
        # 3. the start ramp scales the command when it is made, as the live safety stage
        # does; then the computation delay; 4. amplifier and plant over [t_k, t_k+1)
        command = out[0] * start_ramp(plant_p, k * period)
        duty = delay_and_hold(pending, delay, k, command, plant_p, phi, g0, g1, gram, n_sub,
                              period, z, f_ref, j0, drive)
        work += drive[W_WORK]
        log_drive[k, D_END_STOP] = drive[W_END_STOP]
        log_drive[k, D_DUTY] = duty
        log_drive[k, D_VOLTAGE] = drive[W_VOLTAGE]
        log_drive[k, D_HAND_FORCE] = hand
        log_drive[k, D_FRICTION] = drive[W_FRICTION]
        log_drive[k, D_SATURATED] = drive[W_SATURATED]
        log_drive[k, D_CURRENT_LIMITED] = drive[W_CURRENT_LIMITED]
        for c in range(meas.size):
            log_meas[k, c] = meas[c]
        for c in range(out.size):
            log_out[k, c] = out[c]
    return z
