"""What the view says the drive did: its limits, the force it applied, and a fault's zero.

References from outside the view: the device's figures as the thesis's MATLAB listing
gives them (kth-ballscrew, ``presets.py``: ``kt = 52.5e-3`` N*m/A, ``P = 0.009/(2 pi)``
m/rad, ``r = 2.07`` ohm, ``Umax = 15.4`` V), and the statics of a hand that presses the
handle into a wall the motor cannot hold: at rest the bridge at full duty drives the
stall current ``U/R`` and the motor pushes back with ``(k_t/P) U/R``; the hand's spring
holds the TCP where its force equals that.

One real live run on ``sim`` (1 kHz, the loop in its own process), read through the
view's own source, as the page reads it.
"""

from __future__ import annotations

import math
import time
import tomllib

import numpy as np
import pytest

from hapticlab.runtime.live import LiveRun
from hapticlab.runtime.safety import SafetyLimits
from hapticlab.scenario import scenario_from_dict
from hapticlab.view.frames import Drive, drive_limits, limit_names
from hapticlab.view.sources import LiveSource

#: the listing's figures (not read from the code under test)
KT_N_M_PER_A, PITCH_M, R_OHM, U_V, IMAX_A = 52.5e-3, 0.009, 2.07, 15.4, 20.3
FORCE_PER_CURRENT = KT_N_M_PER_A / (PITCH_M / (2 * math.pi))  # 36.65 N/A
STALL_FORCE_N = FORCE_PER_CURRENT * U_V / R_OHM  # 272.68 N: U/R = 7.44 A < I_max
HAND_STIFFNESS, HAND_AT_M = 1.0e5, 0.045
#: a late tick (a loaded machine) carries on, computed with the ticks that passed; a run of
#: 20 late periods (the default --max-missed) is a fault, which on this project's loaded
#: 2-core machine a 40 ms stall of the loop's process made, zeroing the force these tests
#: predict. On sim the physics advances by ticks (the device is stepped with the loop), so a
#: stall changes nothing measured here: no run of missed periods faults these runs
HOLD = SafetyLimits(max_missed=1_000_000)
WALL_AT_M, WALL_STIFFNESS = 0.02, 1.0e6

SCENARIO = f"""\
[device]
preset = "kth-ballscrew"
current_filter_cutoff = 1000.0

[controller]
architecture = "current-loop-impedance"
omega1 = 300.0
omega2 = 250.0

[environment]
objects = [{{ type = "wall", position = {WALL_AT_M!r}, side = 1, stiffness = {WALL_STIFFNESS!r} }}]

[operator]
type = "hand"
stiffness = {HAND_STIFFNESS!r}
damping = 50.0
motion = {{ type = "hold", level = {HAND_AT_M!r} }}

[simulation]
duration = 30.0
period = 0.001
"""


def frames_until(source, predicate, timeout_s=15.0):
    """Frames (about 60 a second) until ``predicate(frame)``; that frame."""
    end = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < end:
        f = source.frame()
        if f is not None:
            last = f
            if predicate(f):
                return f
        time.sleep(1 / 60)
    raise AssertionError(f"not reached in {timeout_s} s; last state: "
                         f"{last and last['state']}")


def test_the_drives_figures_are_the_listings():
    from hapticlab.device.presets import get_preset

    drive = Drive.of(get_preset("kth-ballscrew"), None)
    assert drive.force_per_current_N_per_A == pytest.approx(FORCE_PER_CURRENT, rel=1e-12)
    assert drive.stall_force_N == pytest.approx(STALL_FORCE_N, rel=1e-12)
    assert drive.stall_force_N == pytest.approx(272.68, abs=0.01)
    assert drive.max_current_A == IMAX_A and math.isinf(drive.duty_limit)
    # a 100 N force limit: the duty whose stall force is 100 N, F R / ((k_t/P) U)
    limited = Drive.of(get_preset("kth-ballscrew"), 100.0)
    assert limited.duty_limit == pytest.approx(100.0 / STALL_FORCE_N, rel=1e-12)


@pytest.mark.parametrize("force_limit, duty, law, current, fault, limits", [
    (None, 1.0, 1.3, 7.0, 0, ["pwm"]),
    (None, -1.0, -9.0, -7.0, 0, ["pwm"]),
    (None, 0.999999, 0.999999, 7.0, 0, []),         # just inside the PWM's range
    (100.0, 0.3, 0.5, 1.0, 0, ["force_limit"]),     # clipped to d_max = 0.3667
    (100.0, 0.3666, 0.3666, 1.0, 0, []),            # inside d_max: not clipped
    (None, 0.3, 0.5, 1.0, 0, []),                   # no force limit: nothing clips
    (None, 0.2, 0.2, -IMAX_A, 0, ["current_limit"]),
    (None, 0.2, 0.2, IMAX_A * 0.99, 0, []),
    (None, 0.0, 5.0, 30.0, 5, []),                  # a faulted row sends zero: no limit
    (300.0, 1.0, 2.0, IMAX_A, 0, ["pwm", "force_limit", "current_limit"]),
])
def test_each_limit_is_flagged_at_its_bound_and_not_inside(force_limit, duty, law, current,
                                                           fault, limits):
    from hapticlab.device.presets import get_preset

    # d_max = F_max / stall force: 100 N gives 0.3667, 300 N 1.100 (the PWM binds first)
    drive = Drive.of(get_preset("kth-ballscrew"), force_limit)
    bits = drive_limits(np.array([duty]), np.array([law]), np.array([current]),
                        np.array([fault]), drive)
    assert limit_names(int(bits[0])) == limits


def test_a_saturated_drive_is_said_with_what_it_applied_and_a_fault_shows_zero():
    scenario = scenario_from_dict(tomllib.loads(SCENARIO))
    run = LiveRun(scenario, device="sim", duration=20.0, wait="sleep", safety=HOLD)
    source = LiveSource(run)
    scene = source.scene()
    assert scene["drive"]["stall_force_N"] == pytest.approx(STALL_FORCE_N, rel=1e-12)
    assert scene["drive"]["force_per_current_N_per_A"] == pytest.approx(FORCE_PER_CURRENT,
                                                                         rel=1e-12)
    assert "on the TCP" in scene["force_convention"] and "+x" in scene["force_convention"]
    with run:
        # at rest against the wall: the hand's spring balances the motor's stall force
        rest_m = HAND_AT_M - STALL_FORCE_N / HAND_STIFFNESS

        def at_rest(f):
            s = f["state"]
            if None in (s["position_m"], s["force_N"], s["velocity_m_per_s"]):
                return False
            return (abs(s["position_m"] - rest_m) < 1e-4 and abs(s["velocity_m_per_s"]) < 1e-4
                    and abs(s["force_N"] - STALL_FORCE_N) < 0.01 * STALL_FORCE_N)

        state = frames_until(source, at_rest)["state"]
        # the law asks the wall's K (x - x_w), 22 kN, where the motor makes 273 N
        asked = -WALL_STIFFNESS * (state["position_m"] - WALL_AT_M)
        assert state["environment_force_N"] == pytest.approx(asked, rel=1e-3)
        assert state["force_asked_N"] == pytest.approx(asked, rel=1e-3)  # ramp over: 1
        assert state["duty"] == 1.0 or state["duty"] == -1.0
        assert state["drive"]["limits"] == ["pwm"]
        assert state["drive"]["limits_since_last_frame"] == ["pwm"]
        assert state["drive"]["rows_at_limit"] == state["drive"]["rows"] > 0
        # what it applied: at rest (no back-EMF) the current is U/R, the force -(k_t/P) U/R,
        # pushing the hand back (-x); the sensed hand force (+x, on the TCP) balances it
        assert state["drive"]["motor_force_from"] == "true current"
        assert state["motor_force_N"] == pytest.approx(-STALL_FORCE_N, rel=2e-3)
        assert state["force_N"] == pytest.approx(-state["motor_force_N"], rel=0.01)

        run.emergency_stop()
        state = frames_until(source, lambda f: f["state"]["estop"]
                             and f["state"]["drive"]["rows"] > 5)["state"]
        # the law still computes the wall's force; the device is asked for none
        assert abs(state["environment_force_N"]) > 1000.0
        assert state["force_asked_N"] == 0.0 and state["duty"] == 0.0
        assert state["fault_cause"] == "emergency stop"
        assert state["drive"]["limits"] == []
        # the bridge at zero duty: the current decays in L/R = 0.3 ms; the TCP is pushed
        # by the hand, so back-EMF brakes it with k_e v / R, small at these speeds
        assert abs(state["motor_force_N"]) < 0.1 * STALL_FORCE_N
        run.stop()
