"""The safety stage, tick by tick, with the clock given (no timing luck).

References: the module's rules stated as closed forms (the ramp ``t / T_r``,
the force limit's duty ``F R / ((k_t/P) U)`` from the device's own motor
data), and the latching of faults.
"""

import math

import numpy as np
import pytest

from hapticlab.device import get_preset
from hapticlab.device.sensors import CURRENT, FORCE, POSITION, VELOCITY
from hapticlab.errors import ParameterError
from hapticlab.runtime.driver import RAW_CURRENT
from hapticlab.runtime.safety import (
    FAULT_CURRENT,
    FAULT_DEADLINE,
    FAULT_ESTOP,
    FAULT_NONFINITE,
    FAULT_VELOCITY,
    FAULT_WATCHDOG,
    S_FAULT,
    S_SCALE,
    SafetyLimits,
    clear_fault,
    initial_safety_state,
    safety_step,
)

DEVICE = get_preset("kth-ballscrew")
T = 0.001


def stage(**fields):
    limits = SafetyLimits(**{"force_ramp_time": 0.0, **fields})
    return limits.pack(DEVICE, has_force_sensor=True), initial_safety_state()


def step(lim, s, k, duty, fresh=1, meas=None, raw=None, overrun=0, estop=0, t_wall=None):
    meas = np.zeros(5) if meas is None else meas
    raw = np.zeros(3) if raw is None else raw
    return safety_step(lim, s, k * T, k * T if t_wall is None else t_wall, fresh, meas, raw,
                       duty, overrun, estop)


def test_a_clean_tick_passes_the_duty_through():
    lim, s = stage()
    assert step(lim, s, 10, 0.37) == 0.37
    assert s[S_FAULT] == 0


def test_ramp_up_is_t_over_ramp_time_then_one():
    lim, s = stage(force_ramp_time=0.2)
    for k in (0, 1, 50, 199):
        assert step(lim, s, k, 0.5) == pytest.approx(0.5 * (k * T) / 0.2, rel=1e-15, abs=0)
    assert step(lim, s, 200, 0.5) == 0.5
    assert step(lim, s, 1000, 0.5) == 0.5


def test_watchdog_holds_the_last_command_until_it_trips_then_zero_latched():
    lim, s = stage(watchdog=0.005)
    step(lim, s, 0, 0.3, t_wall=0.0)
    # stale readings: the previous command is held, the law's new output ignored
    assert step(lim, s, 1, 0.9, fresh=0, t_wall=0.0049) == 0.3
    assert s[S_FAULT] == 0
    assert step(lim, s, 2, 0.9, fresh=0, t_wall=0.0051) == 0.0
    assert s[S_FAULT] == FAULT_WATCHDOG
    # fresh data again does not release a latched fault
    assert step(lim, s, 3, 0.4, fresh=1, t_wall=0.006) == 0.0
    assert s[S_FAULT] == FAULT_WATCHDOG


def test_clearing_restarts_the_ramp_from_zero():
    lim, s = stage(force_ramp_time=0.1)
    step(lim, s, 0, 0.2, estop=1)
    assert s[S_FAULT] == FAULT_ESTOP
    clear_fault(s, 0.5)
    assert s[S_FAULT] == 0
    assert step(lim, s, 500, 0.4) == 0.0          # t = 0.5 s: the ramp's start
    assert step(lim, s, 550, 0.4) == pytest.approx(0.4 * 0.05 / 0.1, rel=1e-12)
    assert step(lim, s, 601, 0.4) == 0.4


@pytest.mark.parametrize("where", ["position", "velocity", "current", "force", "duty", "raw"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_value_faults_and_zeroes(where, bad):
    lim, s = stage()
    meas, raw, duty = np.zeros(5), np.zeros(3), 0.2
    index = {"position": POSITION, "velocity": VELOCITY, "current": CURRENT, "force": FORCE}
    if where in index:
        meas[index[where]] = bad
    elif where == "raw":
        raw[RAW_CURRENT] = bad
    else:
        duty = bad
    assert step(lim, s, 5, duty, meas=meas, raw=raw) == 0.0
    assert s[S_FAULT] == FAULT_NONFINITE


def test_nan_force_is_no_fault_without_a_force_sensor():
    lim = SafetyLimits(force_ramp_time=0.0).pack(DEVICE, has_force_sensor=False)
    s = initial_safety_state()
    meas = np.zeros(5)
    meas[FORCE] = math.nan
    assert step(lim, s, 5, 0.2, meas=meas) == 0.2
    assert s[S_FAULT] == 0


def test_current_and_velocity_limits():
    lim, s = stage(current_limit=2.0)
    raw = np.zeros(3)
    raw[RAW_CURRENT] = 1.99
    assert step(lim, s, 1, 0.2, raw=raw) == 0.2
    raw[RAW_CURRENT] = -2.01
    assert step(lim, s, 2, 0.2, raw=raw) == 0.0
    assert s[S_FAULT] == FAULT_CURRENT
    lim, s = stage(velocity_limit=0.5)
    meas = np.zeros(5)
    meas[VELOCITY] = 0.51
    assert step(lim, s, 1, 0.2, meas=meas) == 0.0
    assert s[S_FAULT] == FAULT_VELOCITY


def test_default_current_limit_is_a_quarter_above_the_amplifiers():
    lim, s = stage()
    raw = np.zeros(3)
    raw[RAW_CURRENT] = 1.25 * DEVICE.motor.max_current * 0.999
    assert step(lim, s, 1, 0.2, raw=raw) == 0.2
    raw[RAW_CURRENT] = 1.25 * DEVICE.motor.max_current * 1.001
    assert step(lim, s, 2, 0.2, raw=raw) == 0.0


def test_force_limit_clips_the_duty_at_the_stall_force():
    force = 5.0
    lim, s = stage(force_limit=force)
    # at stall the current is U/R, the force (k_t/P) U/R, with U = duty * U_supply
    motor, amp = DEVICE.motor, DEVICE.amplifier
    duty_max = force * motor.resistance / (
        motor.torque_constant / DEVICE.ratio * amp.supply_voltage)
    assert step(lim, s, 1, 0.9) == pytest.approx(duty_max, rel=1e-12)
    assert step(lim, s, 2, -0.9) == pytest.approx(-duty_max, rel=1e-12)
    assert step(lim, s, 3, 0.5 * duty_max) == pytest.approx(0.5 * duty_max, rel=1e-12)
    assert s[S_FAULT] == 0


def test_missed_deadline_zero_sends_zero_then_ramps_back():
    lim, s = stage(force_ramp_time=0.01, missed_deadline="zero")
    step(lim, s, 100, 0.5)
    assert step(lim, s, 101, 0.5, overrun=1) == 0.0
    assert s[S_FAULT] == 0
    assert step(lim, s, 106, 0.5) == pytest.approx(0.5 * 0.005 / 0.01, rel=1e-9)
    assert step(lim, s, 112, 0.5) == 0.5


def test_missed_deadline_hold_changes_nothing():
    lim, s = stage(missed_deadline="hold")
    assert step(lim, s, 101, 0.5, overrun=1) == 0.5


def test_missed_deadline_ramp_down_ramps_to_zero_then_faults():
    lim, s = stage(force_ramp_time=0.01, missed_deadline="ramp-down")
    step(lim, s, 100, 0.5)
    out = [step(lim, s, k, 0.5, overrun=1 if k == 101 else 0) for k in range(101, 115)]
    assert out[0] == pytest.approx(0.5, rel=1e-12)
    assert out[5] == pytest.approx(0.5 * (1 - 0.005 / 0.01), rel=1e-9)
    assert all(a >= b for a, b in zip(out, out[1:], strict=False))
    assert out[-1] == 0.0
    assert s[S_FAULT] == FAULT_DEADLINE


def test_emergency_stop_is_immediate():
    lim, s = stage()
    assert step(lim, s, 1, 0.7, estop=1) == 0.0
    assert s[S_FAULT] == FAULT_ESTOP
    assert s[S_SCALE] == 0.0


def test_bad_settings_are_refused_by_name():
    with pytest.raises(ParameterError, match="watchdog = 0"):
        SafetyLimits(watchdog=0.0)
    with pytest.raises(ParameterError, match="missed_deadline"):
        SafetyLimits(missed_deadline="pray")


def test_without_a_current_sensor_its_nan_and_its_limit_are_not_checked():
    lim = SafetyLimits(force_ramp_time=0.0, current_limit=1.0).pack(
        DEVICE, has_force_sensor=True, has_current_sensor=False)
    s = initial_safety_state()
    meas, raw = np.zeros(5), np.zeros(3)
    meas[CURRENT] = math.nan
    raw[RAW_CURRENT] = 5.0  # beyond the limit, but not a measurement
    assert step(lim, s, 1, 0.2, meas=meas, raw=raw) == 0.2
    raw[RAW_CURRENT] = math.nan
    assert step(lim, s, 2, 0.2, meas=meas, raw=raw) == 0.2
    assert s[S_FAULT] == 0


def test_limits_are_beyond_not_at():
    lim, s = stage(current_limit=2.0, velocity_limit=0.5)
    meas, raw = np.zeros(5), np.zeros(3)
    raw[RAW_CURRENT] = -2.0
    meas[VELOCITY] = 0.5
    assert step(lim, s, 1, 0.2, meas=meas, raw=raw) == 0.2
    assert s[S_FAULT] == 0


def test_the_watchdog_measures_from_the_last_fresh_reading_not_from_the_start():
    lim, s = stage(watchdog=0.005)
    step(lim, s, 1000, 0.3, t_wall=1.0)
    assert step(lim, s, 1001, 0.3, fresh=0, t_wall=1.0049) == 0.3
    assert s[S_FAULT] == 0
    assert step(lim, s, 1002, 0.3, fresh=0, t_wall=1.0051) == 0.0
    assert s[S_FAULT] == FAULT_WATCHDOG


def test_a_latched_fault_keeps_its_first_cause():
    lim, s = stage(watchdog=0.005)
    step(lim, s, 0, 0.3, t_wall=0.0)
    step(lim, s, 10, 0.3, fresh=0, t_wall=0.01)
    assert s[S_FAULT] == FAULT_WATCHDOG
    step(lim, s, 11, 0.3, estop=1, t_wall=0.011)
    assert s[S_FAULT] == FAULT_WATCHDOG


def test_clipped_ticks_are_counted_once_each_and_the_limit_itself_is_not_clipped():
    from hapticlab.runtime.safety import L_DUTY_MAX, S_CLAMPED

    lim, s = stage(force_limit=5.0)
    dmax = lim[L_DUTY_MAX]
    for k, duty in enumerate((0.9, -0.9, 0.1 * dmax, dmax, -dmax, 2 * dmax)):
        step(lim, s, k, duty)
    assert s[S_CLAMPED] == 3


def test_ramp_down_reaches_zero_exactly_at_the_ramp_time():
    lim, s = stage(force_ramp_time=0.01, missed_deadline="ramp-down")
    step(lim, s, 100, 0.5)
    step(lim, s, 101, 0.5, overrun=1)
    assert step(lim, s, 110, 0.5) == pytest.approx(0.5 * 0.1, rel=1e-9)
    assert s[S_FAULT] == 0
    # a second overrun while ramping down does not restart the ramp
    assert step(lim, s, 111, 0.5, overrun=1) == pytest.approx(0.0, abs=1e-12)
    assert step(lim, s, 112, 0.5) == 0.0
    assert s[S_FAULT] == FAULT_DEADLINE


def test_ramp_down_without_a_ramp_time_faults_at_once():
    lim, s = stage(force_ramp_time=0.0, missed_deadline="ramp-down")
    step(lim, s, 100, 0.5)
    assert step(lim, s, 101, 0.5, overrun=1) == 0.0
    assert s[S_FAULT] == FAULT_DEADLINE


def test_the_duty_sent_stays_within_the_pwm_range():
    lim, s = stage()
    assert step(lim, s, 1, 1.7) == 1.0
    assert step(lim, s, 2, -3.0) == -1.0
    assert step(lim, s, 3, 0.999) == 0.999
