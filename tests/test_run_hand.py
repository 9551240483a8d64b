"""The run set-up's hand in one pass (``engine.articulated_hand.run_hand``) against the
tables it replaced on the set-up's path, which the live sim device still calls:
``hand_tables``' (3, task, grid) table at the ticks (the grid's every n_sub-th column, as
the set-up took it before) and ``held_torque_grid`` of that table, bit for bit (the bit
patterns compared: -0.0 is not 0.0), for a held hand, a moving anchor, a moving force, a
PHANToM hand of one moving axis and two held ones, the five-bar's axes of every kind, no
hand, and a length that spans several of the pass's blocks; and its refusal of a motion
that is not finite: the field and the text of ``hand_tables``' refusal, the force named
before the anchor wherever each lies on the grid."""

from __future__ import annotations

import numpy as np
import pytest

import hapticlab
from hapticlab.device.as_articulated import as_articulated
from hapticlab.engine.articulated_hand import (
    HandMotion,
    _hand_pass,
    hand_motion,
    hand_tables,
    held_torque_grid,
    motion_torque,
    run_hand,
)
from hapticlab.errors import ParameterError
from hapticlab.operator import TaskSpaceHand
from hapticlab.signals import Chirp, Multisine, Ramp, Sine

PERIOD = 1e-3


def _same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


def _oracle(hand, device, samples, substeps):
    """``hand_tables`` + the set-up's old slice at the ticks + ``held_torque_grid``."""
    task = device.task_dim
    hand_p, grid = hand_tables(hand, task, samples, substeps, PERIOD)
    ticks = np.ascontiguousarray(grid[:, :, :samples * substeps:substeps].transpose(2, 0, 1))
    return hand_p, ticks, held_torque_grid(device, hand_p, grid)


def _check(hand, device, samples=40, substeps=10):
    want_p, want_ticks, want_tau = _oracle(hand, device, samples, substeps)
    hand_p, motion, ticks, tau = run_hand(hand, device.task_dim, samples, substeps, PERIOD,
                                          device)
    assert _same_bits(hand_p, want_p)
    assert _same_bits(ticks, want_ticks)
    assert _same_bits(tau, want_tau)
    # without a device (another method): the same ticks, no torque
    _, _, ticks_only, none = run_hand(hand, device.task_dim, samples, substeps, PERIOD)
    assert none is None and _same_bits(ticks_only, want_ticks)
    # the torque again from the kept motion (another mechanism's path)
    assert _same_bits(motion_torque(device, hand_p, motion), want_tau)
    return motion


@pytest.fixture(scope="module")
def slider():
    return as_articulated(hapticlab.get_preset("kth-ballscrew"))


@pytest.fixture(scope="module")
def five_bar():
    return hapticlab.get_preset("haply-2diy")


@pytest.fixture(scope="module")
def phantom():
    return hapticlab.get_preset("phantom-premium-1.5")


def test_a_held_hand_is_one_column_and_one_tick(slider):
    motion = _check(TaskSpaceHand(force=(1.5,), anchor=(0.01,), stiffness=(300.0,),
                                  damping=(2.0,)), slider)
    assert motion.count == 1 and motion.anchor.shape == (1, 1)


def test_a_moving_anchor_the_wall_examples_hand(slider):
    hand = TaskSpaceHand(force=(0.0,), anchor=(Sine(amplitude=0.01, frequency=7.0,
                                                    offset=0.002),),
                         stiffness=(500.0,), damping=(5.0,))
    motion = _check(hand, slider)
    # the held force is one number, not a row of the grid
    assert motion.force.shape == (1, 1) and motion.anchor.shape == (1, 401)
    assert motion.stride.tolist() == [[0], [1], [1]]


@pytest.mark.parametrize("force", [Ramp(rate_of_change=100.0, ramp_time=0.02),
                                   Multisine(amplitude=0.5, count=3, low=1.0, high=5.0,
                                             record=1.0)])
def test_a_moving_force_a_held_anchor(slider, force):
    """A ramp (the compiled grid) and a multisine (numpy's), a held anchor."""
    motion = _check(TaskSpaceHand(force=(force,), anchor=(0.003,), stiffness=(120.0,),
                                  damping=(0.5,)), slider)
    assert motion.anchor.shape == (1, 1) and motion.force.shape == (1, 401)


def test_the_phantom_one_moving_axis_two_held(phantom):
    """Task 3, n 3 (J full, f(0) not 0): the anchor moves along y alone."""
    hand = TaskSpaceHand(force=(0.0, -1.0, 0.2),
                         anchor=(0.057, Sine(amplitude=0.01, frequency=3.0, offset=0.084),
                                 0.066),
                         stiffness=(200.0, 50.0, 200.0), damping=(2.0, 1.0, 2.0))
    motion = _check(hand, phantom)
    assert motion.stride.tolist() == [[0, 0, 0], [0, 1, 0], [0, 1, 0]]


def test_the_five_bar_every_kind_of_axis(five_bar):
    """Each axis's force and anchor moving or held, in every pairing, over two axes."""
    sine = Sine(amplitude=0.01, frequency=7.0, offset=0.002)
    ramp = Ramp(start=-0.5, rate_of_change=40.0, ramp_time=0.03)
    chirp = Chirp(amplitude=0.004, start_frequency=1.0, end_frequency=20.0, sweep_time=0.04)
    for force, anchor in (((ramp, 0.3), (sine, 0.03)),     # both moving / both held
                          ((-1.5, ramp), (chirp, 0.03)),   # anchor alone / force alone
                          ((ramp, ramp), (sine, chirp))):  # both axes both moving
        _check(TaskSpaceHand(force=force, anchor=anchor, stiffness=(300.0, 120.0),
                             damping=(2.0, 0.5)), five_bar)


def test_no_hand_is_zeros(phantom):
    motion = _check(None, phantom)
    assert motion.count == 1 and not np.any(motion.force)


def test_a_run_of_several_blocks_and_an_odd_substep_count(slider):
    """12,001 and 14,001 grid points: the pass's blocks (4,096 points rounded up to whole
    ticks) end inside the grid and at its end."""
    hand = TaskSpaceHand(force=(Ramp(rate_of_change=10.0, ramp_time=0.5),),
                         anchor=(Sine(amplitude=0.01, frequency=2.0),), stiffness=(300.0,),
                         damping=(2.0,))
    _check(hand, slider, samples=1200, substeps=10)
    _check(hand, slider, samples=2000, substeps=7)


def test_the_motion_is_read_only_and_compact(phantom):
    hand = TaskSpaceHand(force=(Ramp(rate_of_change=1.0), 0.0, 0.0), anchor=(0.0, 0.0, 0.0))
    motion = hand_motion(hand, 3, 40, 10, PERIOD)
    assert isinstance(motion, HandMotion) and motion.count == 401
    assert motion.force.shape == (3, 401) and motion.anchor.shape == (3, 1)
    for array in motion[:4]:
        assert not array.flags.writeable


_BAD = Ramp(start=1.79e308, rate_of_change=1e308)  # past the largest double at 40 ms


@pytest.mark.parametrize("device_given", [True, False])
@pytest.mark.parametrize("where, field", [("force", "force"), ("anchor", "anchor"),
                                          ("both", "force")])
def test_a_motion_that_is_not_finite_is_refused_as_hand_tables_refuses_it(
        slider, device_given, where, field):
    force = (_BAD,) if where in ("force", "both") else (0.0,)
    anchor = (_BAD,) if where in ("anchor", "both") else (0.0,)
    hand = TaskSpaceHand(force=force, anchor=anchor, stiffness=(1.0,), damping=(0.0,))
    text = f"operator.{field}: the hand's motion is not finite over the run"
    with pytest.raises(ParameterError, match=text):
        hand_tables(hand, 1, 400, 10, PERIOD)
    with pytest.raises(ParameterError, match=text):
        run_hand(hand, 1, 400, 10, PERIOD, slider if device_given else None)


def _pass(force, anchor, rate, check, with_torque, count, substeps=10):
    """The pass over ``(task 2)`` rows written here, axis 0 held (stride 0), axis 1
    moving, the arrays read-only as :func:`hand_motion` makes them."""
    stride = np.array([[0, 1], [0, 1], [0, 1]], dtype=np.int64)
    for array in (force, anchor, rate, stride):
        array.setflags(write=False)
    J = np.ones((2, 2)) if with_torque else np.zeros((0, 0))
    return _hand_pass(force, anchor, rate, stride, substeps, check, J, np.zeros(2),
                      np.ones(2), np.ones(2), np.empty((count // substeps, 3, 2)),
                      np.empty((2 if with_torque else 0, count)))


@pytest.mark.parametrize("with_torque", [True, False])
def test_the_pass_names_the_force_before_the_anchor_wherever_each_lies(with_torque):
    """The compiled pass on a motion written here: a NaN or an infinity in a held axis
    (column 0) or anywhere on a moving row, in the first block or the last: the force's
    row (0) wherever a force is not finite, else the anchor's (1), else -1; a held axis's
    columns past 0 are not read; nothing is counted where the pass is told not to check."""
    count = 9001
    for bad in (np.nan, np.inf, -np.inf):
        for row, axis, g, want in ((0, 0, 0, 0), (0, 1, count - 1, 0), (1, 1, 5000, 1),
                                   (2, 1, count - 1, 1), (1, 0, 0, 1), (2, 0, 0, 1),
                                   (0, 0, 7, -1), (2, 0, count - 1, -1)):
            rows = [np.zeros((2, count)) for _ in range(3)]
            rows[row][axis, g] = bad
            assert _pass(*[r.copy() for r in rows], True, with_torque, count) == want, (
                bad, row, axis, g)
            assert _pass(*[r.copy() for r in rows], False, with_torque, count) == -1
            if row == 0 and want == 0:  # an anchor's too, earlier on the grid: the force
                rows[1][1, 3] = bad
                assert _pass(*rows, True, with_torque, count) == 0
