"""The split period compiled for 3 joints (``articulated_plant._specialised``: the same
source with ``n`` a compile-time constant, which LLVM unrolls) gives the periods the
general-n code gave, to the bit: against the frozen fixture tests/golden/split_phantom.npz,
written on commit 9c9fed8, before the variant existed (tests/golden/make_split_golden.py
says what it holds and how it was made). A refactoring regression, not an oracle of the
physics: the split scheme's own tests (tests/test_articulated_plant.py, the free swing
against DOP853; tests/test_held_period.py) are that."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

GOLDEN = Path(__file__).resolve().parent / "golden"
sys.path.insert(0, str(GOLDEN))

import make_split_golden as golden  # noqa: E402


@pytest.fixture(scope="module")
def fixture():
    return np.load(GOLDEN / "split_phantom.npz")


@pytest.fixture(scope="module")
def recorded():
    return golden.record()


def test_the_moving_run_moves(fixture):
    # the fixture exercises the full split period, not the held one: the joints move on
    # nearly every tick (they rest only near the sine's turns)
    v = fixture["moving_velocity_rad_per_s"]
    assert np.mean(np.all(v == 0.0, axis=1)) < 0.05


def test_the_open_loop_run_meets_every_event(fixture):
    drive = fixture["open_drive"]
    from hapticlab.engine import articulated_plant as ap

    assert drive[:, ap.D_SATURATED, 0].all()
    assert drive[:, ap.D_LIMITED].any(axis=0).all()
    assert drive[:, ap.D_END_STOP].any(axis=0).all()
    assert np.any(drive[:, ap.D_FRICTION] != 0.0)


@pytest.mark.parametrize("case", ["moving", "plane"])
@pytest.mark.parametrize("signal", golden.SIGNALS)
def test_closed_loop_runs_to_the_bit(fixture, recorded, case, signal):
    key = f"{case}_{signal}"
    np.testing.assert_array_equal(recorded[key], fixture[key])


@pytest.mark.parametrize("key", ["open_state", "open_drive"])
def test_open_loop_to_the_bit(fixture, recorded, key):
    np.testing.assert_array_equal(recorded[key], fixture[key])


def test_the_three_joint_variant_is_compiled_for_three():
    # speed, not arithmetic: a variant that read n from z, or called the general events,
    # would give the same periods (the tests above cannot see it) at the general code's
    # cost; so its own globals are checked
    from hapticlab.engine import articulated_plant as ap

    split = getattr(ap._split_period_n3, "py_func", ap._split_period_n3)
    assert split.__globals__["FIXED_N"] == 3
    events = split.__globals__["_events"]
    assert events is not ap._events
    assert getattr(events, "py_func", events).__globals__["FIXED_N"] == 3
    assert ap.FIXED_N == 0


def test_the_step_calls_the_three_joint_period_in_locals():
    # speed, not arithmetic: the step's 3-joint branch calls the period written out for 3
    # joints (_split_period_3), whose results the runs above check to the bit
    from hapticlab.engine import articulated_plant as ap

    period = getattr(ap._period, "py_func", ap._period)
    assert "_split_period_3" in period.__code__.co_names
    assert "_split_period_n3" not in period.__code__.co_names
