"""The step's 3-joint split period in locals (``articulated_plant._split_period_3``) gives
the periods of the general-n split period (``_split_period``) to the bit on a mechanism
whose mass matrix couples every joint (the Novint Falcon's delta): against the frozen
fixture tests/golden/split_falcon.npz, written by the general code
(tests/golden/make_split_falcon_golden.py says how and on which commit). The PHANToM's
fixture (tests/test_split_fixed_n.py) has ``M_01 = M_02 = 0``, so the coupling terms of
the factor, the inverse and the friction's mobility between its joint 0 and the others are
zero there whatever the code does with them. A refactoring regression, not an oracle of
the physics (tests/test_articulated_plant.py, tests/test_held_period.py are that)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

GOLDEN = Path(__file__).resolve().parent / "golden"
sys.path.insert(0, str(GOLDEN))

import make_split_falcon_golden as golden  # noqa: E402

from hapticlab import get_preset  # noqa: E402
from hapticlab.engine import articulated_plant as ap  # noqa: E402
from hapticlab.mechanism.base import dynamics_kernel  # noqa: E402


@pytest.fixture(scope="module")
def fixture():
    return np.load(GOLDEN / "split_falcon.npz")


def step(device, joints, duty):
    """The step itself (``run_open_loop``: the held test, then ``_split_period_3``)."""
    mech = device.mechanism
    log = np.zeros((duty.shape[0] + 1, 3, 3))
    drive = np.zeros((duty.shape[0], len(ap.DRIVE_ROWS), 3))
    ap.run_open_loop(ap.METHOD_SPLIT, dynamics_kernel(mech), mech.parameters(), joints,
                     ap.coupled_limit_table(device), golden.N_SUB, golden.PERIOD_S,
                     golden.start_state(device), duty, np.zeros_like(duty), log, drive)
    return log, drive


@pytest.fixture(scope="module")
def stepped():
    device = get_preset("novint-falcon")
    return {"": step(device, ap.device_joint_table(device), golden.duty()),
            "low_": step(device, ap.device_joint_table(device), golden.low_duty()),
            "stick_": step(device, golden.sticking_joints(device), golden.stick_duty())}


def test_the_fixture_couples_every_joint_and_meets_the_events(fixture):
    device = get_preset("novint-falcon")
    M = device.mass_matrix(np.asarray(device.mechanism.home_q))
    assert np.all(np.abs(M[np.triu_indices(3, 1)]) > 0.1 * np.abs(M[0, 0]))
    drive, state = fixture["drive"], fixture["state"]
    assert drive[:, ap.D_SATURATED, 0].any()
    assert drive[:, ap.D_LIMITED, 0].any()
    assert drive[:, ap.D_END_STOP, 0].any()
    assert np.all(drive[:, ap.D_FRICTION] != 0.0)
    # the full scheme, not the held period: the joints move on (nearly) every period
    assert np.mean(np.all(state[:-1, ap.Z_V] == 0.0, axis=1)) < 0.05


def test_the_low_run_meets_joint_2s_lower_stop(fixture):
    device = get_preset("novint-falcon")
    q = fixture["low_state"][:, ap.Z_Q, 2]
    assert fixture["low_drive"][:, ap.D_END_STOP, 2].any()
    assert q.min() == device.joints[2].limits.lower_limit


def test_the_sticking_run_stops_within_split_periods(fixture):
    # it comes to rest (then the held period), so some split periods end with every
    # joint stuck: the all-stuck trial, with G's factor coupling every joint
    v = fixture["stick_state"][:, ap.Z_V]
    moving = ~np.all(v == 0.0, axis=1)
    assert moving[1:40].any() and not moving[-50:].any()


def bits(a):
    """The array's bit patterns (``assert_array_equal`` takes -0.0 for 0.0)."""
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


@pytest.mark.parametrize("run", ["", "low_", "stick_"])
def test_the_step_gives_the_general_codes_states_to_the_bit(fixture, stepped, run):
    np.testing.assert_array_equal(bits(stepped[run][0]), bits(fixture[f"{run}state"]))


@pytest.mark.parametrize("run", ["", "low_", "stick_"])
def test_the_step_gives_the_general_codes_drive_to_the_bit(fixture, stepped, run):
    np.testing.assert_array_equal(bits(stepped[run][1]), bits(fixture[f"{run}drive"]))


def test_a_current_limit_met_through_friction_is_flagged_as_the_general_code_flags_it():
    """A run that meets joint 1's current limit for 28 periods (the PHANToM, its stops
    opened, joint 1's limit just under what its 0.2 duty drives against a 0.3 N*m hand):
    the step against the general period (the fixture's writer), every bit of both logs,
    and the flag on periods 0-27 only (the general code's). It does not kill the surviving
    mutant of docs/mutation.md (friction's last move past the limit not flagged): on this
    input the sub-step's own limit flags those periods too."""
    device = get_preset("phantom-premium-1.5")
    mech = device.mechanism
    joints = ap.device_joint_table(device).copy()
    joints[:, ap.J_LOWER], joints[:, ap.J_UPPER] = -10.0, 10.0
    joints[1, ap.J_IMAX] = 0.925 * 1.47109
    periods = 40
    duty, tau = np.zeros((periods, 3)), np.zeros((periods, 3))
    duty[:, 1], tau[:, 1] = 0.2, 0.3
    z0 = np.zeros((3, 3))
    z0[ap.Z_Q] = [0.2, 0.3, 0.5]
    limits = np.zeros((0, 4))
    log, drive = np.zeros((periods + 1, 3, 3)), np.zeros((periods, len(ap.DRIVE_ROWS), 3))
    ap.run_open_loop(ap.METHOD_SPLIT, dynamics_kernel(mech), mech.parameters(), joints, limits,
                     10, 1e-3, z0.copy(), duty, tau, log, drive)
    want_log, want_drive = np.zeros_like(log), np.zeros_like(drive)
    golden._general_periods((dynamics_kernel(mech),), mech.parameters(), joints, limits, 10,
                            1e-3, z0.copy(), duty, tau, want_log, want_drive)
    assert np.array_equal(np.nonzero(want_drive[:, ap.D_LIMITED, 1])[0], np.arange(28))
    np.testing.assert_array_equal(bits(drive), bits(want_drive))
    np.testing.assert_array_equal(bits(log), bits(want_log))
