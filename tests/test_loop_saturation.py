"""A drive at its limit is said: the law asked for more than the device makes.

The lock-step harness (tests/loop_harness.py) runs the real loop's tick on the thesis
device (the PI current loop, the 1000 rad/s current filter) with a hand held hard into
a wall. Whether the law must saturate is a closed form: without a limit the TCP would rest
where the hand's spring and the wall's balance, ``x = (k_h x_h + K x_w) / (k_h + K)``, and
the wall would push ``K (x - x_w)``; the drive makes at most its stall force,
``(k_t / P) U / R`` = 36.65 N/A x 7.44 A = 272.7 N (the thesis's listing). Beyond it the
summary must say the drive was at its limit, on the share of ticks the recording shows;
below it, nothing.
"""

import numpy as np
import pytest
from loop_harness import LockStep
from view_support import scenario_toml

from hapticlab.runtime.safety import SafetyLimits
from hapticlab.scenario import load_scenario

HAND_K, HAND_AT_M, WALL_AT_M = 1.0e5, 0.045, 0.02
STALL_FORCE_N = 52.5e-3 / (0.009 / (2 * np.pi)) * 15.4 / 2.07


def scene(folder, wall_stiffness: float):
    return load_scenario(scenario_toml(
        folder / "press.toml", wall_position_m=WALL_AT_M, wall_stiffness=wall_stiffness,
        hand_stiffness=HAND_K, hand_damping=500.0,
        motion=f'{{ type = "hold", level = {HAND_AT_M!r} }}', duration_s=3.0))


def wall_force_unlimited(wall_stiffness: float) -> float:
    x = (HAND_K * HAND_AT_M + wall_stiffness * WALL_AT_M) / (HAND_K + wall_stiffness)
    return wall_stiffness * (x - WALL_AT_M)


@pytest.mark.parametrize("wall_stiffness, saturates", [(1.0e6, True), (1.0e3, False)])
def test_a_drive_at_its_limit_is_warned_of_with_the_share_the_recording_shows(
        wall_stiffness, saturates, tmp_path):
    assert (wall_force_unlimited(wall_stiffness) > STALL_FORCE_N) == saturates
    h = LockStep(scene(tmp_path, wall_stiffness), safety=SafetyLimits(max_missed=1_000_000))
    try:
        h.step(n=3000)
        rows = h.drain()
        summary = h.summary()
    finally:
        h.close()
    assert summary["faults"] == []
    # the ticks after the start ramp first reached 1, counted from the recording
    after = np.flatnonzero(rows["force_scale"] >= 1.0)[0]
    asked = np.abs(rows["controller.duty_command"][after:])
    at_limit = int(np.count_nonzero(asked > 1.0))
    assert summary["saturated_share"] == pytest.approx(at_limit / asked.size, rel=1e-12)
    said = [w for w in summary["warnings"] if "drive was at its limit" in w]
    if saturates:
        # held hard into the stiff wall, the law asks beyond the PWM's range from contact on
        assert at_limit > 0.5 * asked.size
        assert said and f"{at_limit} of the {asked.size} ticks" in said[0]
        assert "soften it" in said[0]
        # and the device indeed makes no more than its stall force: the hand's spring
        # holds the TCP where it balances that force, not at the wall
        x = rows["position_m"][-1]
        assert HAND_K * (HAND_AT_M - x) == pytest.approx(STALL_FORCE_N, rel=0.02)
    else:
        assert at_limit <= 0.01 * asked.size and said == []


@pytest.mark.parametrize("saturated, warned", [(10, False), (11, True)])
def test_the_saturation_warning_starts_beyond_one_percent_of_the_ticks(saturated, warned,
                                                                       tmp_path):
    """docs/runtime.md: warned of beyond 1% of the fault-free ticks after the start ramp
    (10 of 1000 is not beyond it, 11 is); the loop's counters are set by hand here."""
    from hapticlab.runtime.shared import C

    h = LockStep(scene(tmp_path, 1.0e3), safety=SafetyLimits(max_missed=1_000_000))
    try:
        h.step(n=5)
        h.run.views.control[C["after_ramp"]] = 1000
        h.run.views.control[C["saturated"]] = saturated
        said = [w for w in h.run.rendering_warnings() if "drive was at its limit" in w]
    finally:
        h.close()
    assert bool(said) == warned
    if warned:
        assert "11 of the 1000 ticks" in said[0] and "(1.10%" in said[0]
