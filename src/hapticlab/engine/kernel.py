"""The compiled sampled-data loop: sensors, controller, hold, plant.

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
   travel past the stop, and the actuator's work over that sub-step is booked
   for the unconstrained motion).

Row ``k`` of every log holds what was true at ``t_k`` (state, measurement,
command) and what was applied over ``[t_k, t_{k+1})`` (the duty held; the
voltage and the friction force are their means over the sub-steps).

The actuator's work (``D_WORK``, J) is cumulative and, like the state, true at
``t_k``: ``W_k = integral from 0 to t_k of (k_t / P) i(t) v(t) dt``, the work
the motor's force at the TCP has done on the mechanism (positive when the
motor drives it). Each sub-step adds ``y_0^T G y_0`` (:mod:`.port_work`),
``y_0`` the sub-step's start state and the inputs it really held (the voltage
after the current limit, the external force less friction, the hand's
slope): exact for the integrated trajectory, to round-off. A ``gram`` that is
not 7 x 7 (the batch passes a 1 x 1) skips it.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import types

from ..controllers.base import KERNEL_TYPE, MATRIX, READONLY_VECTOR, VECTOR
from ..device.amplifier import duty_to_voltage
from ..device.friction import dry_friction_level, resolve_dry_friction
from ..device.sensors import condition, transduce

# packed plant parameters
(P_GRAVITY, P_COULOMB, P_STATIC, P_STRIBECK, P_SUPPLY, P_IMAX,
 P_HAND_K, P_HAND_B, P_LOCKED, P_LOWER_STOP, P_UPPER_STOP, P_RAMP_TIME) = range(12)
PLANT_PARAM_SIZE = 12

# columns of the "drive" log
(D_DUTY, D_VOLTAGE, D_HAND_FORCE, D_FRICTION, D_SATURATED, D_CURRENT_LIMITED,
 D_WORK, D_END_STOP) = range(8)
DRIVE_LOG_SIZE = 8


# the result of one period of the plant (plant_period's ``drive`` vector)
(W_VOLTAGE, W_FRICTION, W_SATURATED, W_CURRENT_LIMITED, W_END_STOP, W_WORK) = range(6)
PERIOD_DRIVE_SIZE = 6


@nb.njit(cache=True, inline="always")
def _add_port_work(gram, y0, y1, y2, y3, y4, y6, work):
    """``work + y^T G y`` for ``y = [y0, y1, y2, y3, y4, 0, y6]``.

    Summed as a 7-vector loop would: each row ``(G y)_r = sum_c G[r, c] y_c`` in index
    order from 0.0, then ``work += y_r (G y)_r`` in row order, a row whose ``y_r`` is
    zero skipped. The seven row sums are independent and are accumulated here side by
    side, column by column (reading ``G[c, r] = G[r, c]``: ``G`` is symmetric, exactly,
    by construction in :func:`.port_work.port_work_gramian`), which the compiler can
    turn into vector instructions; each row's additions keep their order, so every bit
    is the same as the row-by-row loop's.
    """
    r0 = r1 = r2 = r3 = r4 = r5 = r6 = 0.0
    for c in range(7):
        yc = (y0 if c == 0 else y1 if c == 1 else y2 if c == 2 else y3 if c == 3
              else y4 if c == 4 else 0.0 if c == 5 else y6)
        r0 += gram[c, 0] * yc
        r1 += gram[c, 1] * yc
        r2 += gram[c, 2] * yc
        r3 += gram[c, 3] * yc
        r4 += gram[c, 4] * yc
        r5 += gram[c, 5] * yc
        r6 += gram[c, 6] * yc
    if y0 != 0.0:
        work += y0 * r0
    if y1 != 0.0:
        work += y1 * r1
    if y2 != 0.0:
        work += y2 * r2
    if y3 != 0.0:
        work += y3 * r3
    if y4 != 0.0:
        work += y4 * r4
    if y6 != 0.0:
        work += y6 * r6
    return work


_PLANT_PERIOD_SIGNATURE = types.void(
    VECTOR, MATRIX, MATRIX, MATRIX, MATRIX, types.int64, types.float64, VECTOR, VECTOR,
    types.int64, types.float64, VECTOR)


@nb.njit(_PLANT_PERIOD_SIGNATURE, cache=True, inline="always")
def plant_period(plant_p, phi, g0, g1, gram, n_sub, period, z, f_ref, j0, duty, drive):
    """Integrate the plant over one period ``[t_k, t_k+1)`` with ``duty`` held.

    ``z = [x, v, i]`` (m, m/s, A) is updated in place from ``z(t_k)`` to
    ``z(t_k+1)``; ``f_ref[j0 : j0 + n_sub + 1]`` is the hand's reference force
    (N) at this period's sub-step boundaries. ``drive`` receives the means
    over the sub-steps of the voltage (V) and the friction force (N), the
    flags (1.0 or 0.0) saturated, current-limited and at-end-stop, and the
    actuator's work over the period (J; 0 when ``gram`` is not 7 x 7). The
    offline loop (:func:`run_loop`) and the live simulated device
    (:mod:`hapticlab.runtime.sim_device`) both step the plant with this one
    function, so that a live ``sim`` run and an offline run agree exactly.
    """
    gravity = plant_p[P_GRAVITY]
    supply = plant_p[P_SUPPLY]
    imax = plant_p[P_IMAX]
    lower_stop = plant_p[P_LOWER_STOP]
    upper_stop = plant_p[P_UPPER_STOP]
    locked = plant_p[P_LOCKED] > 0.0
    gain_v = g0[1, 1]  # end velocity per newton held over a sub-step
    gain_i = g0[2, 0]  # end current per volt held over a sub-step (> 0)
    track_work = gram.shape[0] == 7
    inv_h = n_sub / period
    # the state in scalars, not a scratch array: nothing is allocated per call (the live
    # loop calls this every tick), and the compiler keeps them in registers
    x = z[0]
    v = z[1]
    i = z[2]
    work = 0.0
    u_cmd, saturated = duty_to_voltage(duty, supply)
    limited = 0.0
    at_stop = 0.0
    friction_sum = 0.0
    voltage_sum = 0.0
    for j in range(j0, j0 + n_sub):
        f = 0.0
        fa = f_ref[j] + gravity
        dfab = f_ref[j + 1] - f_ref[j]
        xn = phi[0, 0] * x + phi[0, 1] * v + phi[0, 2] * i + g0[0, 1] * fa + g1[0, 1] * dfab
        vn = phi[1, 0] * x + phi[1, 1] * v + phi[1, 2] * i + g0[1, 1] * fa + g1[1, 1] * dfab
        i_n = phi[2, 0] * x + phi[2, 1] * v + phi[2, 2] * i + g0[2, 1] * fa + g1[2, 1] * dfab
        # current limit: the end current is affine in the held voltage
        u = u_cmd
        i_end = i_n + gain_i * u
        if i_end > imax or i_end < -imax:
            bound = imax if i_end > 0.0 else -imax
            u = (bound - i_n) / gain_i
            if u > supply:
                u = supply
            elif u < -supply:
                u = -supply
            limited = 1.0
        xn += g0[0, 0] * u
        vn += g0[1, 0] * u
        i_n += g0[2, 0] * u
        voltage_sum += u
        if not locked:
            level = dry_friction_level(plant_p[P_COULOMB], plant_p[P_STATIC],
                                       plant_p[P_STRIBECK], v)
            if level > 0.0:
                f = resolve_dry_friction(level, vn, gain_v)
                xn -= g0[0, 1] * f
                vn -= g0[1, 1] * f
                i_n -= g0[2, 1] * f
                friction_sum += f
        if i_n > imax or i_n < -imax:
            # friction moved the end current past the limit (through back-EMF):
            # correct the voltage once more; its effect on friction is second order
            bound = imax if i_n > 0.0 else -imax
            du = (bound - i_n) / gain_i
            if -supply <= u + du <= supply:
                u += du
                voltage_sum += du
                limited = 1.0
                xn += g0[0, 0] * du
                vn += g0[1, 0] * du
                i_n += g0[2, 0] * du
        if track_work:
            # every input really held over the sub-step is known now: u, fa - f, slope;
            # y = [x, v, i, u, F, u' = 0, F'] (see port_work), summed as y^T G y row by row
            work = _add_port_work(gram, x, v, i, u, fa - f, dfab * inv_h, work)
        # end stops: a plastic impact, then held while pressed (device/end_stops.py)
        if xn > upper_stop:
            xn = upper_stop
            if vn > 0.0:
                vn = 0.0
            at_stop = 1.0
        elif xn < lower_stop:
            xn = lower_stop
            if vn < 0.0:
                vn = 0.0
            at_stop = 1.0
        x = xn
        v = vn
        i = i_n
    z[0] = x
    z[1] = v
    z[2] = i
    drive[W_VOLTAGE] = voltage_sum / n_sub
    drive[W_FRICTION] = friction_sum / n_sub
    drive[W_SATURATED] = 1.0 if saturated else 0.0
    drive[W_CURRENT_LIMITED] = limited
    drive[W_END_STOP] = at_stop
    drive[W_WORK] = work


@nb.njit(cache=True, inline="always")
def start_ramp(plant_p, t):
    """The start ramp's scale of the duty at time ``t`` (s): ``min(1, t / T_ramp)``, 1 when
    ``T_ramp = 0`` (a live run's force ramp-up, :mod:`hapticlab.runtime.safety`)."""
    ramp = plant_p[P_RAMP_TIME]
    if ramp <= 0.0 or t >= ramp:
        return 1.0
    return t / ramp


_RUN_LOOP_SIGNATURE = types.float64[::1](
    KERNEL_TYPE, READONLY_VECTOR, VECTOR, MATRIX, VECTOR, VECTOR, VECTOR, MATRIX, MATRIX, MATRIX,
    MATRIX, types.int64, types.int64, VECTOR, VECTOR, MATRIX, MATRIX, MATRIX, MATRIX, MATRIX,
)


@nb.njit(_RUN_LOOP_SIGNATURE, cache=True)
def run_loop(ctrl_kernel, ctrl_p, ctrl_s, env, sens_p, sens_s, plant_p, phi, g0, g1, gram,
             n_sub, delay, z0, f_ref, noise, log_state, log_meas, log_out, log_drive):
    """Run ``log_state.shape[0]`` ticks; fill the logs in place; return the final state.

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
        # 1. sense
        transduce(sens_p, z[0], z[2], hand, noise[k, 0], noise[k, 1], raw)
        condition(sens_p, sens_s, k * period, raw, meas)
        # 2. control
        ctrl_kernel(ctrl_p, ctrl_s, env, meas, out)
        # 3. the start ramp scales the command when it is made, as the live safety stage
        # does; then the computation delay
        command = out[0] * start_ramp(plant_p, k * period)
        if delay > 0:
            slot = k % delay
            duty = pending[slot]
            pending[slot] = command
        else:
            duty = command
        # 4. amplifier and plant over [t_k, t_k+1)
        plant_period(plant_p, phi, g0, g1, gram, n_sub, period, z, f_ref, j0, duty, drive)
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
