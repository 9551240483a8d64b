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


def step(lim, s, k, duty, fresh=1, meas=None, raw=None, missed=0, estop=0, t_wall=None):
    meas = np.zeros(5) if meas is None else meas
    raw = np.zeros(3) if raw is None else raw
    return safety_step(lim, s, k * T, k * T if t_wall is None else t_wall, fresh, meas, raw,
                       duty, missed, estop)


def test_a_clean_tick_passes_the_duty_through():
    lim, s = stage()
    assert step(lim, s, 10, 0.37) == 0.37
    assert s[S_FAULT] == 0


def test_ramp_up_is_t_over_ramp_time_then_one():
    lim, s = stage(force_ramp_time=0.2)
    out = [step(lim, s, k, 0.5) for k in range(1001)]
    for k in (0, 1, 50, 199):
        assert out[k] == pytest.approx(0.5 * (k * T) / 0.2, rel=1e-15, abs=0)
    assert out[200] == 0.5
    assert out[1000] == 0.5


@pytest.mark.parametrize("period", [0.0005, 0.002])
def test_the_ramp_lasts_its_time_at_any_rate(period):
    """0.2 s is 400 ticks at 2 kHz and 100 at 500 Hz, not 200 (a ramp counted at 1 kHz)."""
    lim = SafetyLimits(force_ramp_time=0.2).pack(DEVICE, True, period=period)
    s = initial_safety_state()
    n = round(0.2 / period)
    out = [safety_step(lim, s, k * period, k * period, 1, np.zeros(5), np.zeros(3), 0.5, 0, 0)
           for k in range(n + 1)]
    assert out[n // 2] == pytest.approx(0.25, rel=1e-12)
    assert out[n - 1] < 0.5
    assert out[n] == 0.5


def test_the_ramp_never_advances_on_stale_ticks():
    """A held command on stale data keeps the scale it had: 10 fresh ticks, 50 stale,
    then the 11th fresh tick is scaled by 10 T / T_r, not 60 T / T_r."""
    lim, s = stage(force_ramp_time=0.1, watchdog=1.0)
    for k in range(10):
        step(lim, s, k, 0.5)
    held = [step(lim, s, k, 0.9, fresh=0) for k in range(10, 60)]
    assert held == [0.5 * 9 * T / 0.1] * 50
    assert step(lim, s, 60, 0.5) == pytest.approx(0.5 * 10 * T / 0.1, rel=1e-12)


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
    for k in range(200):
        step(lim, s, k, 0.2)
    step(lim, s, 200, 0.2, estop=1)
    assert s[S_FAULT] == FAULT_ESTOP
    clear_fault(s, 0.5)
    assert s[S_FAULT] == 0
    out = [step(lim, s, 500 + j, 0.4) for j in range(102)]
    assert out[0] == 0.0          # the ramp's start
    assert out[50] == pytest.approx(0.4 * 0.05 / 0.1, rel=1e-12)
    assert out[101] == 0.4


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


def test_default_current_limit_is_a_quarter_above_the_stall_current_so_it_can_trip():
    """kth-ballscrew: U/R = 24 V / 3.23 ohm = 7.44 A at stall, far below the amplifier's
    20.3 A: the default is 1.25 x 7.44 = 9.29 A (1.25 x 20.3 = 25.4 A could never trip)."""
    stall = DEVICE.amplifier.supply_voltage / DEVICE.motor.resistance
    assert stall == pytest.approx(7.44, abs=0.005)
    assert stall < DEVICE.motor.max_current
    lim, s = stage()
    raw = np.zeros(3)
    raw[RAW_CURRENT] = 1.25 * stall * 0.999
    assert step(lim, s, 1, 0.2, raw=raw) == 0.2
    raw[RAW_CURRENT] = 1.25 * stall * 1.001
    assert step(lim, s, 2, 0.2, raw=raw) == 0.0
    assert s[S_FAULT] == FAULT_CURRENT


def test_default_current_limit_where_the_amplifier_limits_below_stall():
    import dataclasses

    motor = dataclasses.replace(DEVICE.motor, max_current=2.0)
    device = dataclasses.replace(DEVICE, motor=motor)
    assert SafetyLimits().default_current_limit(device) == 2.5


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


def test_one_late_tick_changes_nothing():
    """A late tick is computed as usual: no zero, no ramp restart (the scale stays 1)."""
    lim, s = stage(force_ramp_time=0.01)
    for k in range(20):
        step(lim, s, k, 0.5)
    assert step(lim, s, 21, 0.5, missed=1) == 0.5
    assert s[S_SCALE] == 1.0
    assert step(lim, s, 22, 0.5) == 0.5
    assert s[S_FAULT] == 0


def test_max_missed_consecutive_periods_are_a_fault_and_an_on_time_tick_ends_the_run():
    lim, s = stage(max_missed=20)
    for k in range(19):
        assert step(lim, s, k, 0.5, missed=1) == 0.5
    assert step(lim, s, 19, 0.5) == 0.5        # on time: the run of misses ends
    for k in range(20, 39):
        assert step(lim, s, k, 0.5, missed=1) == 0.5
    assert s[S_FAULT] == 0
    assert step(lim, s, 39, 0.5, missed=1) == 0.0  # the 20th in a row
    assert s[S_FAULT] == FAULT_DEADLINE


def test_one_stall_of_max_missed_periods_is_a_fault():
    lim, s = stage(max_missed=20)
    assert step(lim, s, 1, 0.5, missed=19) == 0.5
    assert step(lim, s, 2, 0.5) == 0.5
    assert step(lim, s, 3, 0.5, missed=20) == 0.0
    assert s[S_FAULT] == FAULT_DEADLINE


@pytest.mark.parametrize("policy", ["zero", "ramp-down"])
def test_the_former_policies_are_accepted_act_as_hold_and_say_so(policy):
    limits = SafetyLimits(missed_deadline=policy, max_missed=7)
    assert "deprecated" in limits.deprecation() and "--max-missed" in limits.deprecation()
    assert "7 consecutive" in limits.deprecation()
    assert SafetyLimits().deprecation() is None
    lim, s = stage(missed_deadline=policy)
    assert step(lim, s, 101, 0.5, missed=1) == 0.5


def _bounce(lim, s, hz, seconds, velocity=0.05, duty_at_limit=1.0, first=0):
    """A handle thrown out of a wall at full duty ``hz`` times a second: each cycle the
    duty sits at its limit for a fifth of it with the velocity negative, then the hand
    pushes it back (velocity positive, duty below the limit). Returns the fault's tick."""
    n = round(1.0 / (hz * T))
    meas = np.zeros(5)
    for k in range(first, first + round(seconds / T)):
        phase = (k - first) % n
        at_limit = phase < n // 5
        meas[VELOCITY] = -velocity if phase < n // 2 else velocity
        step(lim, s, k, duty_at_limit if at_limit else 0.3, meas=meas)
        if s[S_FAULT]:
            return k
    return None


def test_a_sustained_saturated_limit_cycle_is_a_fault_after_its_time():
    from hapticlab.runtime.safety import FAULT_LIMIT_CYCLE

    lim, s = stage(limit_cycle_time=0.5)
    k = _bounce(lim, s, 10.0, 2.0)
    assert s[S_FAULT] == FAULT_LIMIT_CYCLE
    # the reaches come every 100 ms from tick 0: the one at 0.5 s is the first that far
    assert k == 500


def test_slow_bouncing_a_steady_push_and_noise_at_the_limit_are_no_limit_cycle():
    lim, s = stage(limit_cycle_time=0.5)
    assert _bounce(lim, s, 2.0, 3.0) is None     # slower than 3 Hz
    lim, s = stage(limit_cycle_time=0.5)
    meas = np.zeros(5)
    for k in range(3000):  # a hand pushing into a wall: at the limit, not bouncing
        meas[VELOCITY] = 0.001 * (-1) ** k
        step(lim, s, k, -1.0, meas=meas)
    assert s[S_FAULT] == 0
    # at the limit half the ticks, the velocity toggling within one count per period
    # (one count per period: ratio 2 pi / counts per revolution / T, from the device)
    lim, s = stage(limit_cycle_time=0.5)
    band = DEVICE.ratio * 2 * math.pi / DEVICE.encoder.counts_per_rev / T
    for k in range(3000):
        meas[VELOCITY] = 0.9 * band * (-1) ** k
        step(lim, s, k, 1.0 if k % 2 else 0.9, meas=meas)
    assert s[S_FAULT] == 0


def test_a_bang_bang_cycle_between_both_limits_is_one_too():
    from hapticlab.runtime.safety import FAULT_LIMIT_CYCLE

    lim, s = stage(limit_cycle_time=0.5)
    meas = np.zeros(5)
    for k in range(2000):
        up = (k // 50) % 2 == 0  # 10 Hz between +1 and -1
        meas[VELOCITY] = 0.05 if up else -0.05
        step(lim, s, k, 1.0 if up else -1.0, meas=meas)
        if s[S_FAULT]:
            break
    assert s[S_FAULT] == FAULT_LIMIT_CYCLE
    # reaches every 50 ms from tick 0, the velocity reversed between each two: 0.5 s on
    assert k == 500


def test_the_limit_cycle_check_can_be_turned_off():
    lim, s = stage(limit_cycle_time=0.0)
    assert _bounce(lim, s, 10.0, 2.0) is None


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


def test_the_duty_sent_stays_within_the_pwm_range():
    lim, s = stage()
    assert step(lim, s, 1, 1.7) == 1.0
    assert step(lim, s, 2, -3.0) == -1.0
    assert step(lim, s, 3, 0.999) == 0.999


def test_the_defaults_are_the_ones_docs_runtime_md_gives():
    """docs/runtime.md's table: watchdog 5 ms, 20 missed periods, ramp 0.2 s, velocity
    limit 2 m/s, a limit cycle faults after 0.5 s at 3 Hz or faster (1/3 s between
    reaches). Each is checked by what it does at the stage, just inside and beyond."""
    from hapticlab.runtime.safety import L_LC_GAP, L_LC_TIME

    lim = SafetyLimits().pack(DEVICE, has_force_sensor=True)
    assert lim[L_LC_TIME] == 0.5
    assert lim[L_LC_GAP] == pytest.approx(1.0 / 3.0, rel=1e-15)
    # the watchdog: stale ticks 4.9 ms after the last fresh reading hold; 5.1 ms fault
    s = initial_safety_state()
    lim_noramp = SafetyLimits(force_ramp_time=0.0).pack(DEVICE, has_force_sensor=True)
    step(lim_noramp, s, 0, 0.3, t_wall=0.0)
    assert step(lim_noramp, s, 1, 0.3, fresh=0, t_wall=0.0049) == 0.3
    assert step(lim_noramp, s, 2, 0.3, fresh=0, t_wall=0.0051) == 0.0
    assert s[S_FAULT] == FAULT_WATCHDOG
    # 19 consecutive missed periods hold, the 20th faults
    s = initial_safety_state()
    for k in range(19):
        assert step(lim_noramp, s, k, 0.3, missed=1) == 0.3
    assert step(lim_noramp, s, 19, 0.3, missed=1) == 0.0
    assert s[S_FAULT] == FAULT_DEADLINE
    # the velocity limit: 1.99 m/s passes, 2.01 m/s faults
    s = initial_safety_state()
    meas = np.zeros(5)
    meas[VELOCITY] = 1.99
    assert step(lim_noramp, s, 1, 0.3, meas=meas) == 0.3
    meas[VELOCITY] = 2.01
    assert step(lim_noramp, s, 2, 0.3, meas=meas) == 0.0
    assert s[S_FAULT] == FAULT_VELOCITY
    # the ramp: 0.1 s into the default 0.2 s ramp the duty is half
    s = initial_safety_state()
    out = [step(lim, s, k, 0.4) for k in range(201)]
    assert out[100] == pytest.approx(0.2, rel=1e-12)
    assert out[200] == 0.4


def test_the_pwm_range_clips_both_signs_just_beyond_one():
    """[-1, 1] is the driver contract's range: 1.5 and -1.5 go out as 1 and -1 (a limit
    of 2 on either side would let them through; the force limit is off here)."""
    lim, s = stage()
    assert step(lim, s, 1, 1.5) == 1.0
    assert step(lim, s, 2, -1.5) == -1.0


def test_a_velocity_that_never_reverses_is_no_limit_cycle():
    """Rule 6 counts a reach of the limit only when the velocity went beyond +v_h *and*
    below -v_h since the previous reach. A handle pushed away at full duty ten times a
    second, its velocity positive throughout (never bouncing back), is not a limit cycle,
    however often the positive velocity is seen between reaches, nor one that moves away
    and then rests (velocity 0, within the band: no reversal either)."""
    meas = np.zeros(5)
    for rest in (0.05, 0.0):
        lim, s = stage(limit_cycle_time=0.5)
        for k in range(2000):
            at_limit = k % 100 < 20  # 10 Hz, at the limit a fifth of each cycle
            # far beyond one count per period, always the same way; then `rest`
            meas[VELOCITY] = 0.05 if k % 100 < 50 else rest
            step(lim, s, k, 1.0 if at_limit else 0.3, meas=meas)
        assert s[S_FAULT] == 0
    # the same reaches with the velocity reversing both ways in between: a fault at 0.5 s
    lim, s = stage(limit_cycle_time=0.5)
    for k in range(2000):
        meas[VELOCITY] = -0.05 if k % 100 < 50 else 0.05
        step(lim, s, k, 1.0 if k % 100 < 20 else 0.3, meas=meas)
        if s[S_FAULT]:
            break
    assert k == 500


def test_quantization_noise_of_one_count_per_period_is_no_bounce():
    """Rule 6's band is one encoder count per period, and a reversal is a velocity
    *beyond* it: a handle that moves one way and, the other way, only shows the backward
    difference of a quantized position jittering by one count (exactly q/T, with q = 2 pi
    ratio / counts) has not bounced, though it reaches both limits at 10 Hz."""
    band = DEVICE.ratio * 2.0 * math.pi / DEVICE.encoder.counts_per_rev / T
    meas = np.zeros(5)
    for up, down in ((band, -0.05), (0.05, -band)):
        lim, s = stage(limit_cycle_time=0.5)
        for k in range(3000):
            meas[VELOCITY] = up if (k // 10) % 2 else down
            step(lim, s, k, 1.0 if k % 100 < 20 else -1.0, meas=meas)
        assert s[S_FAULT] == 0, (up, down)


def test_an_ideal_encoder_has_a_zero_band_and_packs():
    """An ideal encoder (counts_per_rev = 0, documented as allowed) has no count: the
    limit cycle's velocity band is 0, and packing the limits must not divide by it."""
    import dataclasses

    from hapticlab.runtime.safety import L_LC_VELOCITY

    ideal = dataclasses.replace(DEVICE, encoder=dataclasses.replace(DEVICE.encoder,
                                                                    counts_per_rev=0))
    lim = SafetyLimits().pack(ideal, has_force_sensor=True)
    assert lim[L_LC_VELOCITY] == 0.0
