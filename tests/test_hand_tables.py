"""The hand's tables of an n-joint run (``engine.articulated_hand``): every row of the motion
table is the hand's own ``reference_on_grid`` to the bit (another path: the operator's,
which the live sim device calls), the held torque is ``J^T (force + K (anchor - f(0)) + B
anchor')`` summed as written here in numpy (a separate implementation, the operations in
the stated order), and a motion that is not finite is refused, naming its field."""

from __future__ import annotations

import numpy as np
import pytest

import hapticlab
from hapticlab.engine.articulated_hand import hand_tables, held_torque_grid
from hapticlab.engine.articulated_period import HAND_MOTION, HAND_ROWS
from hapticlab.errors import ParameterError
from hapticlab.operator import TaskSpaceHand
from hapticlab.signals import Ramp, Sine

SAMPLES, N_SUB, PERIOD = 40, 10, 1e-3


def _hand():
    return TaskSpaceHand(force=(Ramp(rate_of_change=100.0, ramp_time=0.02), -1.5),
                         anchor=(Sine(amplitude=0.01, frequency=7.0, offset=0.002), 0.03),
                         stiffness=(300.0, 120.0), damping=(2.0, 0.5))


def test_the_motion_table_is_the_hands_reference_on_the_grid():
    hand = _hand()
    table, grid = hand_tables(hand, 2, SAMPLES, N_SUB, PERIOD)
    rows, motion = HAND_ROWS.sized(), HAND_MOTION.sized()
    assert np.array_equal(table[rows.offset("stiffness_N_per_m")], [300.0, 120.0])
    assert np.array_equal(table[rows.offset("damping_N_s_per_m")], [2.0, 0.5])
    count = SAMPLES * N_SUB + 1
    assert grid.shape == (motion.size, 2, count)
    force, anchor, rate = hand.reference_on_grid(count, PERIOD / N_SUB)
    for name, want in (("force_N", force), ("anchor_m", anchor),
                       ("anchor_velocity_m_per_s", rate)):
        assert np.array_equal(grid[motion.offset(name)], want), name
    # the sine's rate is 2 pi f A cos(2 pi f t) at t = 0 (a closed form), the held anchor's 0
    assert grid[motion.offset("anchor_velocity_m_per_s"), 0, 0] == pytest.approx(
        2 * np.pi * 7.0 * 0.01, rel=1e-12)
    assert not np.any(grid[motion.offset("anchor_velocity_m_per_s"), 1])
    held = TaskSpaceHand(force=(1.0,))
    assert hand_tables(held, 1, SAMPLES, N_SUB, PERIOD)[1].shape == (motion.size, 1, 1)


def test_the_held_torque_is_j_transposed_times_the_hands_force_at_f0():
    """The five-bar (``f(0) != 0``, a full ``J``): the grid's torque against the sum
    written here, to the bit."""
    device = hapticlab.get_preset("haply-2diy")
    hand = _hand()
    table, grid = hand_tables(hand, 2, SAMPLES, N_SUB, PERIOD)
    zeros = np.zeros(2)
    x0, J = device.forward_kinematics(zeros), device.jacobian(zeros)
    assert np.all(x0 != 0.0) and np.all(J != 0.0)
    motion = HAND_MOTION.sized()
    f, x, v = (grid[motion.offset(name)] for name in ("force_N", "anchor_m",
                                                      "anchor_velocity_m_per_s"))
    want = np.zeros((2, grid.shape[2]))
    for j in range(2):
        for a in range(2):
            want[j] = want[j] + J[a, j] * (f[a] + table[0, a] * (x[a] - x0[a])
                                           + table[1, a] * v[a])
    assert np.array_equal(held_torque_grid(device, table, grid), want)


@pytest.mark.parametrize("where", ["force", "anchor"])
def test_a_motion_that_is_not_finite_is_refused_naming_its_field(where):
    bad = Ramp(start=1.79e308, rate_of_change=1e308)  # past the largest double by 40 ms
    hand = (TaskSpaceHand(force=(bad,)) if where == "force"
            else TaskSpaceHand(force=(0.0,), anchor=(bad,), stiffness=(1.0,), damping=(0.0,)))
    with pytest.raises(ParameterError, match=f"operator.{where}: the hand's motion is not "
                                             "finite"):
        hand_tables(hand, 1, SAMPLES, N_SUB, PERIOD)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_the_finite_check_finds_the_row_of_any_number_not_finite(bad):
    """The motion table's compiled check (``_first_not_finite``): the first row holding a
    NaN or an infinity, wherever in the row it lies, and -1 for a finite table."""
    from hapticlab.engine.articulated_hand import _first_not_finite

    grid = np.zeros((3, 2, 50))
    assert _first_not_finite(grid) == -1
    grid[2, 1, 49] = bad
    assert _first_not_finite(grid) == 2
    grid[1, 0, 0] = bad
    assert _first_not_finite(grid) == 1
