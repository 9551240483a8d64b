"""The safety stage: between the control law and the device, every tick.

On by default, each check with a test (tests/test_runtime_safety.py). Every
tick the haptic loop hands the stage the time, whether the driver's readings
are fresh, the measurement and the law's duty; the stage returns the duty to
send. Checks, in order:

1. **Emergency stop** requested (:meth:`hapticlab.runtime.live.LiveRun.emergency_stop`
   from any thread, SIGINT or SIGTERM; a live view's button calls the same): fault.
2. **Watchdog**: no fresh readings for longer than ``watchdog`` (s, wall
   clock; default 5 ms): fault. Stale readings are never used as fresh: on a
   tick without them the loop does not step the law and this stage holds the
   previous command, until the watchdog trips.
3. **Non-finite values**: a NaN or infinity in the position, velocity,
   current (when the device measures it), hand force (when it has a force
   sensor) or the law's duty: fault.
4. **Limits**: the raw current beyond ``current_limit`` (A) and the measured
   velocity beyond ``velocity_limit`` (m/s): fault. The force limit clips the
   duty to ``d_max = F_max R / ((k_t/P) U_supply)``, the duty whose stall
   force is ``force_limit`` (N): at rest the motor's force then stays within
   it; back-driven, back-EMF can raise the current beyond, which the current
   limit catches. Clipped ticks are counted. Then the duty is held to the
   PWM's range [-1, 1], where the amplifier saturates anyway.
5. **Envelope** ``s``, which scales the duty: the force ramp-up on start,
   ``s = min(1, t_k / force_ramp_time)`` (the expression the offline engine
   models, :func:`hapticlab.engine.kernel.start_ramp`, so a replay matches),
   again after a fault is cleared, and the missed-deadline policy.

A fault commands zero force at once and stays latched, the cause and time
logged, until it is cleared (:meth:`hapticlab.runtime.live.LiveRun.clear_fault`);
clearing restarts the ramp-up from zero.

Missed deadlines (an overrun: a tick that starts more than 1.5 periods after
the previous one): ``"zero"`` (the default, the safe choice) sends zero force
for that tick and restarts the ramp-up, so force returns smoothly; ``"hold"``
carries on as if on time (the amplifier held the last command meanwhile);
``"ramp-down"`` ramps the force to zero over ``force_ramp_time`` and then
latches a fault.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..device.plant import Device
from ..device.sensors import CURRENT, FORCE, POSITION, VELOCITY
from ..params import Validated, check_choice, param
from .driver import RAW_CURRENT

FAULT_NONE, FAULT_WATCHDOG, FAULT_NONFINITE, FAULT_CURRENT, FAULT_VELOCITY, FAULT_ESTOP, \
    FAULT_DEADLINE, FAULT_DRIVER = range(8)
#: a fault code's cause, in words
FAULT_CAUSES = {
    FAULT_WATCHDOG: "watchdog: no fresh sensor data",
    FAULT_NONFINITE: "a NaN or infinite value in the loop",
    FAULT_CURRENT: "current limit exceeded",
    FAULT_VELOCITY: "velocity limit exceeded",
    FAULT_ESTOP: "emergency stop",
    FAULT_DEADLINE: "missed deadline (policy ramp-down)",
    FAULT_DRIVER: "the device driver failed",
}
MISSED_DEADLINE_POLICIES = {"hold": 0.0, "zero": 1.0, "ramp-down": 2.0}

# packed limits
(L_WATCHDOG, L_DUTY_MAX, L_CURRENT, L_VELOCITY, L_RAMP, L_POLICY, L_HAS_FORCE,
 L_HAS_CURRENT) = range(8)
LIMITS_SIZE = 8
# safety state
(S_LAST_FRESH, S_FAULT, S_SCALE, S_RAMP_START, S_DOWN, S_DOWN_START, S_DOWN_FROM,
 S_LAST_DUTY, S_CLAMPED) = range(9)
SAFETY_STATE_SIZE = 9


@dataclass(frozen=True)
class SafetyLimits(Validated):
    """The safety stage's settings (SI units); None means "from the device"."""

    watchdog: float = param("s", "fault when no fresh sensor data arrives for this long",
                            gt=0.0, le=1.0, default=0.005)
    force_ramp_time: float = param("s", "force ramp-up on start and after a cleared fault; "
                                   "0 = none", ge=0.0, le=60.0, default=0.2)
    force_limit: float | None = param("N", "largest stall force the duty may command "
                                      "(default: the device's stall force, no clipping)",
                                      gt=0.0, optional=True, default=None)
    current_limit: float | None = param("A", "fault beyond this motor current (default: "
                                        "1.25 times the device's current limit)", gt=0.0,
                                        optional=True, default=None)
    velocity_limit: float = param("m/s", "fault beyond this TCP velocity", gt=0.0,
                                  default=2.0)
    missed_deadline: str = "zero"

    def _check(self) -> None:
        check_choice("safety.missed_deadline", self.missed_deadline,
                     tuple(MISSED_DEADLINE_POLICIES))

    def pack(self, device: Device, has_force_sensor: bool,
             has_current_sensor: bool = True) -> np.ndarray:
        """Flat limits for :func:`safety_step`, the device's defaults filled in."""
        p = np.zeros(LIMITS_SIZE)
        p[L_WATCHDOG] = self.watchdog
        p[L_DUTY_MAX] = (math.inf if self.force_limit is None else
                         self.force_limit * device.motor.resistance
                         / (device.force_per_current * device.amplifier.supply_voltage))
        p[L_CURRENT] = (1.25 * device.motor.max_current if self.current_limit is None
                        else self.current_limit)
        p[L_VELOCITY] = self.velocity_limit
        p[L_RAMP] = self.force_ramp_time
        p[L_POLICY] = MISSED_DEADLINE_POLICIES[self.missed_deadline]
        p[L_HAS_FORCE] = 1.0 if has_force_sensor else 0.0
        p[L_HAS_CURRENT] = 1.0 if has_current_sensor else 0.0
        return p


def initial_safety_state() -> np.ndarray:
    s = np.zeros(SAFETY_STATE_SIZE)
    return s


@nb.njit(cache=True)
def _ramp(limits, s, t):
    ramp = limits[L_RAMP]
    elapsed = t - s[S_RAMP_START]
    if ramp <= 0.0 or elapsed >= ramp:
        return 1.0
    return elapsed / ramp if elapsed > 0.0 else 0.0


@nb.njit(cache=True)
def safety_step(limits, s, t_nominal, t_wall, fresh, meas, raw, duty_law, overrun, estop):
    """The duty to send this tick (see the module docstring); updates ``s`` in place.

    ``t_nominal = k T`` drives the envelope, ``t_wall`` (s since the run's start)
    the watchdog. ``fresh``, ``overrun`` and ``estop`` are 0 or 1. ``s[S_FAULT]``
    holds the latched fault's code (0 none) afterwards.
    """
    fault = 0
    if estop:
        fault = 5
    if fresh:
        s[S_LAST_FRESH] = t_wall
        bad = not (math.isfinite(meas[POSITION]) and math.isfinite(meas[VELOCITY])
                   and math.isfinite(duty_law))
        if limits[L_HAS_CURRENT] > 0.0 and not (math.isfinite(meas[CURRENT])
                                                and math.isfinite(raw[RAW_CURRENT])):
            bad = True
        if limits[L_HAS_FORCE] > 0.0 and not math.isfinite(meas[FORCE]):
            bad = True
        if bad:
            fault = 2 if fault == 0 else fault
        elif fault == 0:
            if limits[L_HAS_CURRENT] > 0.0 and abs(raw[RAW_CURRENT]) > limits[L_CURRENT]:
                fault = 3
            elif abs(meas[VELOCITY]) > limits[L_VELOCITY]:
                fault = 4
    elif t_wall - s[S_LAST_FRESH] > limits[L_WATCHDOG] and fault == 0:
        fault = 1
    if s[S_FAULT] == 0.0 and fault != 0:
        s[S_FAULT] = fault
    if s[S_FAULT] != 0.0:
        s[S_SCALE] = 0.0
        s[S_LAST_DUTY] = 0.0
        return 0.0
    duty = duty_law if fresh else s[S_LAST_DUTY]
    s[S_LAST_DUTY] = duty
    dmax = limits[L_DUTY_MAX]
    if duty > dmax:
        duty = dmax
        s[S_CLAMPED] += 1.0
    elif duty < -dmax:
        duty = -dmax
        s[S_CLAMPED] += 1.0
    # the PWM's range, where the amplifier saturates anyway (device/amplifier.py): the
    # driver contract promises [-1, 1]
    if duty > 1.0:
        duty = 1.0
    elif duty < -1.0:
        duty = -1.0
    policy = limits[L_POLICY]
    if overrun and policy == 1.0:
        s[S_RAMP_START] = t_nominal
        s[S_SCALE] = 0.0
        return 0.0
    if overrun and policy == 2.0 and s[S_DOWN] == 0.0:
        s[S_DOWN] = 1.0
        s[S_DOWN_START] = t_nominal
        s[S_DOWN_FROM] = s[S_SCALE]
    scale = _ramp(limits, s, t_nominal)
    if s[S_DOWN] > 0.0:
        ramp = limits[L_RAMP]
        left = 0.0 if ramp <= 0.0 else 1.0 - (t_nominal - s[S_DOWN_START]) / ramp
        if left <= 0.0:
            s[S_FAULT] = 6.0
            s[S_SCALE] = 0.0
            return 0.0
        scale = min(scale, s[S_DOWN_FROM] * left)
    s[S_SCALE] = scale
    return duty * scale


@nb.njit(cache=True)
def clear_fault(s, t_nominal):
    """Clear a latched fault; force comes back through the ramp-up from ``t_nominal``."""
    s[S_FAULT] = 0.0
    s[S_DOWN] = 0.0
    s[S_RAMP_START] = t_nominal
    s[S_SCALE] = 0.0
    s[S_LAST_DUTY] = 0.0
