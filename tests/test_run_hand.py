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
    _blocked_pass,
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
    # the held force is one number; the sine is its row, evaluated by blocks in the pass
    assert motion.force.shape == (1, 1) and motion.anchor.shape == (1, 1)
    assert motion.stride.tolist() == [[0], [2], [2]]
    assert motion.signals[1, 0, :6].tolist() == list(hand.anchor[0].grid_row())


@pytest.mark.parametrize("force", [Ramp(rate_of_change=100.0, ramp_time=0.02),
                                   Multisine(amplitude=0.5, count=3, low=1.0, high=5.0,
                                             record=1.0)])
def test_a_moving_force_a_held_anchor(slider, force):
    """A ramp (the compiled grid) and a multisine (numpy's), a held anchor."""
    motion = _check(TaskSpaceHand(force=(force,), anchor=(0.003,), stiffness=(120.0,),
                                  damping=(0.5,)), slider)
    # the ramp is its row (stride 2), the multisine written on the grid (stride 1)
    wide = isinstance(force, Multisine)
    assert motion.anchor.shape == (1, 1) and motion.force.shape == (1, 401 if wide else 1)
    assert motion.stride[0, 0] == (1 if wide else 2)


def test_the_phantom_one_moving_axis_two_held(phantom):
    """Task 3, n 3 (J full, f(0) not 0): the anchor moves along y alone."""
    hand = TaskSpaceHand(force=(0.0, -1.0, 0.2),
                         anchor=(0.057, Sine(amplitude=0.01, frequency=3.0, offset=0.084),
                                 0.066),
                         stiffness=(200.0, 50.0, 200.0), damping=(2.0, 1.0, 2.0))
    motion = _check(hand, phantom)
    assert motion.stride.tolist() == [[0, 0, 0], [0, 2, 0], [0, 2, 0]]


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
    assert motion.force.shape == (3, 1) and motion.anchor.shape == (3, 1)
    for array in (*motion[:4], motion.signals):
        assert not array.flags.writeable
    table = Multisine(amplitude=0.5, count=3, low=1.0, high=5.0, record=1.0)
    hand = TaskSpaceHand(force=(table, 0.0, 0.0), anchor=(0.0, 0.0, 0.0))
    assert hand_motion(hand, 3, 40, 10, PERIOD).force.shape == (3, 401)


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


def _frozen(*arrays):
    for array in arrays:
        array.setflags(write=False)
    return arrays


#: (force's, anchor's) stride of axes 0 and 1: every pairing of a moving and a held row
_STRIDES = [(f, x) for f in ((0, 0), (1, 0), (0, 1), (1, 1)) for x in ((0, 0), (1, 1), (0, 1))]


@pytest.mark.parametrize("moves_f, moves_x", _STRIDES)
def test_the_pass_is_the_sum_written_here_on_any_motion(moves_f, moves_x):
    """The compiled pass on motion arrays drawn here (task 2, n 3, three blocks): a held
    axis's number in column 0 (its rate too, any number: the pass assumes nothing of it)
    and NaN in every other column of a wide array (never read), against the held
    torque summed here in numpy (from 0.0, axis by axis, each term's operations in the
    stated order) and the motion at every n_sub-th grid point, bit for bit."""
    rng = np.random.default_rng(7)
    samples, substeps, task, n = 900, 10, 2, 3
    count = samples * substeps + 1
    stride = np.array([moves_f, moves_x, moves_x], dtype=np.int64)
    rows = []
    for r in range(3):
        row = np.full((task, count if any(stride[r]) else 1), np.nan)
        for a in range(task):
            if stride[r, a]:
                row[a] = rng.normal(size=count)
            else:
                row[a, 0] = rng.normal()
        rows.append(row)
    J, x_zero = rng.normal(size=(task, n)), rng.normal(size=task)
    k_h, b_h = rng.uniform(1.0, 500.0, task), rng.uniform(0.1, 5.0, task)
    grid = count if stride.any() else 1  # a motion that holds is one grid point
    ticks, tau = np.empty((samples if grid > 1 else 1, 3, task)), np.empty((n, grid))
    assert _hand_pass(*_frozen(*rows, stride), substeps, True, J, x_zero, k_h, b_h, ticks,
                      tau, 0) == -1
    g = np.arange(grid)
    f, x, v = ([row[a, stride[r, a] * g] for a in range(task)] for r, row in enumerate(rows))
    want = np.zeros((n, grid))
    for j in range(n):
        total = np.zeros(grid)
        for a in range(task):
            total = total + J[a, j] * (f[a] + k_h[a] * (x[a] - x_zero[a]) + b_h[a] * v[a])
        want[j] = total
    assert _same_bits(tau, want)
    motion = np.array([f, x, v])  # (3, task, grid)
    assert _same_bits(ticks, motion[:, :, ::substeps][:, :, :ticks.shape[0]].transpose(2, 0, 1))


@pytest.mark.parametrize("moves_f, moves_x", [((0, 1), (0, 1)), ((0, 0), (0, 1)),
                                              ((0, 1), (0, 0))])
@pytest.mark.parametrize("with_torque", [True, False])
def test_the_pass_names_the_force_before_the_anchor_wherever_each_lies(with_torque, moves_f,
                                                                       moves_x):
    """The compiled pass on a motion written here (task 2; axis 0 held, axis 1's force or
    anchor or both moving): a NaN or an infinity in a held axis (column 0) or anywhere on
    a moving row, in the first block or the last: the force's row (0) wherever a force
    is not finite, else the anchor's (1), else -1; a held axis's columns past 0 are not
    read; nothing is counted where the pass is told not to check."""
    count, substeps = 9001, 10
    stride = np.array([moves_f, moves_x, moves_x], dtype=np.int64)

    def run(rows, check):
        J = np.ones((2, 2)) if with_torque else np.zeros((0, 0))
        return _hand_pass(*_frozen(*rows, stride.copy()), substeps, check, J, np.zeros(2),
                          np.ones(2), np.ones(2), np.empty((count // substeps, 3, 2)),
                          np.empty((2 if with_torque else 0, count)), 0)

    for bad in (np.nan, np.inf, -np.inf):
        for row, axis, g in ((0, 0, 0), (0, 1, count - 1), (1, 1, 5000), (2, 1, count - 1),
                             (1, 0, 0), (2, 0, 0), (0, 0, 7), (2, 0, count - 1), (1, 1, 1)):
            read = g == 0 or stride[row, axis] == 1
            want = (0 if row == 0 else 1) if read else -1
            rows = [np.zeros((2, count)) for _ in range(3)]
            rows[row][axis, g] = bad
            assert run([r.copy() for r in rows], True) == want, (bad, row, axis, g)
            assert run([r.copy() for r in rows], False) == -1
            if want == 0:  # an anchor's too, earlier on the grid: still the force
                rows[1][:, 0] = bad
                assert run(rows, True) == 0


def test_a_run_set_up_reads_the_pass():
    """The set-ups that take the pass: the 1-DoF route's (the exact method, wall.toml's
    moving hand; a locked run, no hand) and an RK4 PHANToM run's (its example's held
    hand): the ticks and the torque the tick reads are the oracle's; RK4's torque is the
    unread (n, 1) zeros."""
    import dataclasses

    from golden import make_golden

    from hapticlab.engine.articulated_setup import articulated_setup
    from hapticlab.engine.one_dof_route import one_dof_setup
    from hapticlab.scenario import load_scenario

    scenario = make_golden._scenario("wall.toml", None)
    for locked in (False, True):
        sim = dataclasses.replace(scenario.simulation, duration=0.05, locked=locked)
        setup = one_dof_setup(scenario.device, scenario.controller(), scenario.operator, sim)
        hand = None if locked else setup.hand
        _, ticks, tau = _oracle(hand, setup.device, setup.samples, setup.substeps)
        assert _same_bits(setup.hand_ticks, ticks) and _same_bits(setup.tau_grid, tau)
        count = setup.samples * setup.substeps + 1
        assert setup.tau_grid.shape == ((1, 1) if locked else (1, count))
    sc = load_scenario(make_golden.EXAMPLES / "phantom_plane.toml")
    setup = articulated_setup(sc.device, sc.law, sc.hand, 0.05, sc.period, sc.substeps,
                              sc.initial_joint_angles, False, "rk4")
    _, ticks, _ = _oracle(sc.hand, sc.device, setup.samples, setup.substeps)
    assert _same_bits(setup.hand_ticks, ticks) and _same_bits(setup.tau_grid, np.zeros((3, 1)))


# --- the blocked path: signals with a grid_row evaluated block by block in the pass ----

#: the pass's block for 1 and 2 sub-steps (4,096 grid points rounded up to whole ticks):
#: 4,097 and 4,098, so 8,193 ticks of 1 sub-step are 8,194 grid points, two whole blocks,
#: and 4,098 ticks of 2 sub-steps 8,197, two blocks and one point (the grid's last, no
#: tick's)
_LENGTHS = [(8193, 1), (5000, 1), (4098, 2), (3001, 2)]


@pytest.mark.parametrize("samples, substeps", _LENGTHS)
def test_the_blocks_are_the_whole_grid_s_numbers(slider, samples, substeps):
    """A chirp's anchor (rotation re-anchored every 32 points, blocks not multiples of
    32) and a ramp's force whose corners (its start and end) fall inside blocks and on
    a block's first point (t = 4.097 s, grid point 4,097 for 1 sub-step)."""
    ramp = Ramp(start=0.1, rate_of_change=2.0, delay=4.097,
                ramp_time=1.5)
    chirp = Chirp(amplitude=0.004, start_frequency=1.0, end_frequency=30.0, sweep_time=5.0,
                  offset=0.001)
    hand = TaskSpaceHand(force=(ramp,), anchor=(chirp,), stiffness=(300.0,), damping=(2.0,))
    motion = _check(hand, slider, samples, substeps)
    assert motion.stride.tolist() == [[2], [2], [2]] and motion.force.shape == (1, 1)


def test_a_block_mixes_a_grid_written_row_and_evaluated_rows(five_bar):
    """The five-bar: a multisine force (written on the grid, copied into each block), a
    sine's anchor and a ramp's force (evaluated in it), held axes, over three blocks."""
    table = Multisine(amplitude=0.5, count=3, low=1.0, high=5.0, record=1.0)
    sine = Sine(amplitude=0.01, frequency=7.0, offset=0.002, phase=0.3)
    ramp = Ramp(start=-0.5, rate_of_change=40.0, delay=0.2, ramp_time=0.3)
    hand = TaskSpaceHand(force=(table, ramp), anchor=(sine, 0.03), stiffness=(300.0, 120.0),
                         damping=(2.0, 0.5))
    motion = _check(hand, five_bar, samples=1000, substeps=10)
    assert motion.stride.tolist() == [[1, 2], [2, 0], [2, 0]]
    assert motion.force.shape == (2, 10001) and motion.anchor.shape == (2, 1)
    # and the other way round: a multisine's anchor (its value and rate copied), a sine's
    # force
    hand = TaskSpaceHand(force=(sine, 0.2), anchor=(0.01, table), stiffness=(300.0, 120.0),
                         damping=(2.0, 0.5))
    motion = _check(hand, five_bar, samples=1000, substeps=10)
    assert motion.stride.tolist() == [[2, 0], [0, 1], [0, 1]]


def test_the_phantom_s_share_remakes_the_torque_by_blocks(phantom, five_bar):
    """What the set-up keeps for another mechanism (the motion's rows, no grid): the
    torque of the five-bar's hand on the PHANToM's mechanism, and back, bit for bit."""
    hand = TaskSpaceHand(force=(0.0, Ramp(rate_of_change=3.0), 0.5),
                         anchor=(0.057, Sine(amplitude=0.01, frequency=3.0, offset=0.084),
                                 Chirp(amplitude=0.002, sweep_time=2.0, offset=0.066)),
                         stiffness=(200.0, 50.0, 200.0), damping=(2.0, 1.0, 2.0))
    hand_p, motion, _, _ = run_hand(hand, 3, 900, 10, PERIOD, phantom)
    _, grid = hand_tables(hand, 3, 900, 10, PERIOD)
    assert motion.anchor.shape == (3, 1) and motion.force.shape == (3, 1)
    assert _same_bits(motion_torque(phantom, hand_p, motion),
                      held_torque_grid(phantom, hand_p, grid))


#: not finite past t = 6 s (the second block of 1 sub-step), and from t = 0
_LATE_BAD = Ramp(start=1.79e308, rate_of_change=1e308, delay=6.0)


@pytest.mark.parametrize("device_given", [True, False])
@pytest.mark.parametrize("force, anchor, field", [
    (_LATE_BAD, 0.0, "force"),        # in the second block alone
    (0.0, _LATE_BAD, "anchor"),
    (_LATE_BAD, _BAD, "force"),       # the anchor's in the first block, the force's later
    (_BAD, Sine(amplitude=1e308, frequency=1.0), "force"),  # the sine's rate: inf
    (0.0, Sine(amplitude=1e308, frequency=1.0), "anchor")])
def test_the_blocks_refuse_a_motion_that_is_not_finite_force_first(slider, device_given,
                                                                   force, anchor, field):
    hand = TaskSpaceHand(force=(force,), anchor=(anchor,), stiffness=(1.0,), damping=(0.0,))
    text = f"operator.{field}: the hand's motion is not finite over the run"
    with pytest.raises(ParameterError, match=text):
        hand_tables(hand, 1, 8193, 1, PERIOD)
    with pytest.raises(ParameterError, match=text):
        run_hand(hand, 1, 8193, 1, PERIOD, slider if device_given else None)


@pytest.mark.parametrize("row, g, want", [(0, 5, 0), (1, 5, 1), (2, 4096, 1), (0, 8193, 0),
                                          (1, 0, 1)])
def test_the_blocks_name_a_row_not_finite_in_any_block(row, g, want):
    """The blocked pass on rows written here (task 2, 1 sub-step, two blocks of 4,097):
    axis 0's force and anchor written on the grid (stride 1), axis 1's a sine's row
    (stride 2); a NaN at grid point ``g`` of axis 0's row ``row``, in the first block or
    the last: that row's field (the force's 0, the anchor's and its rate's 1), with or
    without a torque; an anchor's NaN beside a force's later one: still the force."""
    count = 8194
    stride = np.array([[1, 0], [1, 2], [1, 2]], dtype=np.int64)
    signals = np.zeros((3, 2, 7))
    signals[1, 1, :6] = signals[2, 1, :6] = Sine(amplitude=0.01, frequency=3.0).grid_row()
    for torque in (True, False):
        rows = [np.zeros((2, count)) for _ in range(3)]
        rows[row][0, g] = np.nan
        args = (*rows, stride, signals, PERIOD, count, 1)
        J, n = (np.ones((2, 2)), 2) if torque else (np.zeros((0, 0)), 0)
        tail = (J, np.zeros(2), np.ones(2), np.ones(2), np.empty((count - 1, 3, 2)),
                np.empty((n, count)))
        assert _blocked_pass(*args, True, *tail) == want
        assert _blocked_pass(*args, False, *tail) == -1
        if want == 1:
            rows[0][0, count - 1] = np.inf
            assert _blocked_pass(*rows, stride, signals, PERIOD, count, 1, True, *tail) == 0
