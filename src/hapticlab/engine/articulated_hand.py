"""The hand of an n-joint run, as tables: what the set-up and the simulated device both make.

:func:`hand_tables` lays a :class:`~hapticlab.operator.TaskSpaceHand` out as the tick reads
it (:data:`.articulated_period.HAND_ROWS`, :data:`.articulated_period.HAND_MOTION`),
:func:`held_torque_grid` is the exact method's held joint torque on the hand's grid, and
:func:`task_hand` is a 1-DoF operator as a one-axis task-space hand.

They were in :mod:`.articulated_setup` (which re-exports the first two) and
:mod:`.one_dof_route` (which re-exports :func:`task_hand`); here they need neither the
n-joint tick (:mod:`.articulated_tick`, compiled at import) nor the batches, so the live
simulated device (:mod:`hapticlab.runtime.sim_device`) imports what it calls and no more
(issue 20, tranche 9: a live process's start-up).

:func:`run_hand` is what an offline run's set-up makes of its hand, and no more: the rows,
the motion at the ticks and the exact method's held torque on the sub-step grid, from
:func:`hand_motion`'s compact arrays (a held axis one number, a moving one the grid) in
one compiled pass (:func:`_hand_pass`) that also refuses a motion that is not finite.
Those numbers are :func:`hand_tables`' and :func:`held_torque_grid`'s, to the bit
(tests/test_run_hand.py), without their (3, task, grid) table, its held rows written at
every grid point, its strided copy at the ticks and a second pass for finiteness: the
route's set-up of examples/wall.toml for 60 s, 4.6 -> 2.8 ms of CPU (1 s: 0.39 -> 0.36 ms;
the 1-DoF set-up, ``loop_inputs``, 2.0 and 0.18 ms), least of 60 and 300 interleaved
rounds in one process, a shared machine at a load average of ~2.5. What is left of the
difference at 60 s is mostly memory: the route writes the anchor, its rate and the torque
on the grid (14.4 MB), the 1-DoF set-up one ``F_ref`` (4.8 MB); the pass itself, ~0.3 ms
warm, is near the memory's bandwidth.

A moving entry that is a signal with a ``grid_row`` (hold, ramp, sine, chirp) is no longer
written on the grid at all: :func:`hand_motion` keeps its row and the pass evaluates it
block by block (:func:`_blocked_pass`, a few thousand points, in the core's cache), so
that only the torque and the ticks are written whole (examples/wall.toml for 60 s: the
anchor's value and rate, 2 x 600,001 numbers, no longer; the numbers to the bit,
tests/test_run_hand.py; timings in bench/bench_hand_blocks.py). A multisine or a table is
still written on the grid (numpy's ``value`` and ``rate``) and copied into each block.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from ..errors import ParameterError
from ..operator import ForceOperator, HandOperator, TaskSpaceHand
from ..signals import _grid, on_grid, on_grid_pair
from .articulated_period import HAND_MOTION, HAND_ROWS

#: the hand's sized layouts, made once (a sized layout is ~40 us to make: four a run's
#: set-up were a tenth of a 1 s route's fixed cost)
_ROWS, _MOTION = HAND_ROWS.sized(), HAND_MOTION.sized()
_M_FORCE = _MOTION.offset("force_N")
_M_ANCHOR = _MOTION.offset("anchor_m")
_M_RATE = _MOTION.offset("anchor_velocity_m_per_s")
_H_K = _ROWS.offset("stiffness_N_per_m")
_H_B = _ROWS.offset("damping_N_s_per_m")


def task_hand(operator: HandOperator | ForceOperator) -> TaskSpaceHand:
    """The 1-DoF operator as a one-axis :class:`TaskSpaceHand` (the module's docstring).

    An operator that is neither (the engine's operator interface is duck-typed: a kind,
    ``reference_force_on_grid``, ``hand_position_on_grid``) says what hand it is by a
    ``task_hand()`` method of its own, as
    :class:`hapticlab.analysis.impedance_identification.GraspedForce` does."""
    own = getattr(operator, "task_hand", None)
    if own is not None:
        return own()
    kind = getattr(operator, "kind", None)
    if kind == "hand" and hasattr(operator, "motion"):
        return TaskSpaceHand(force=(0.0,), anchor=(operator.motion,),
                             stiffness=(float(operator.stiffness),),
                             damping=(float(operator.damping),))
    if kind == "force" and hasattr(operator, "force"):
        return TaskSpaceHand(force=(operator.force,))
    raise ParameterError(
        f"operator: a {type(operator).__name__} of kind {kind!r} is not allowed: the engine "
        "takes a hand with a motion (HandOperator), a force (ForceOperator), or an operator "
        "whose own task_hand() gives its TaskSpaceHand")


def hand_tables(hand, task: int, samples: int, substeps: int, period: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """The hand's :data:`.articulated_period.HAND_ROWS` (its ``K`` and ``B``, task columns)
    and its motion's :data:`.articulated_period.HAND_MOTION` table (rows, task, grid): one
    column for a hand that holds (the tick reads it with stride 0), else ``force``,
    ``anchor`` and ``anchor'`` at every sub-step boundary ``t = g T / n_sub``, ``g = 0 ..
    samples n_sub``, the 1-DoF engine's grid for its hand's ``F_ref``
    (:func:`hapticlab.engine.setup.hand_reference`). Zeros: hand off. A motion that is
    not finite is refused, naming the field.

    Each row is :meth:`hapticlab.operator.TaskSpaceHand.reference_on_grid`'s, to the bit
    (a held entry its number, a signal :func:`hapticlab.signals.on_grid`'s value and
    rate; a zero rate may be -0 where that method's is +0), written straight into the
    table, an anchor's value and rate from one pass (:func:`hapticlab.signals.on_grid_pair`),
    and checked for finite numbers in one compiled pass: that method's three arrays, their
    copy into a fresh table, two passes of a sine's rotation and three of ``isfinite``
    were most of a set-up's time with a moving hand (examples/wall.toml for 60 s on the
    1-DoF route, its set-up 8.3 -> 5.4 ms of CPU, least of 7, a loaded machine)."""
    rows, motion = _ROWS, _MOTION
    table = np.zeros((rows.size, task))
    if hand is None:
        return table, np.zeros((motion.size, task, 1))
    table[rows.offset("stiffness_N_per_m")] = hand.stiffness
    table[rows.offset("damping_N_s_per_m")] = hand.damping
    count = samples * substeps + 1 if hand.moving else 1
    step = period / substeps
    grid = np.empty((motion.size, task, count))
    force, anchor = grid[motion.offset("force_N")], grid[motion.offset("anchor_m")]
    rate = grid[motion.offset("anchor_velocity_m_per_s")]
    for a in range(task):
        f, x = hand.force[a], hand.anchor[a]
        force[a] = f if isinstance(f, float) else on_grid(f, count, step)
        if isinstance(x, float):
            anchor[a], rate[a] = x, 0.0
        else:
            on_grid_pair(x, anchor[a], rate[a], step)
    bad = _first_not_finite(grid)
    if bad >= 0:
        field = "force" if bad == motion.offset("force_N") else "anchor"
        raise ParameterError(f"operator.{field}: the hand's motion is not finite over the run")
    return table, grid


@nb.njit(cache=True)
def _first_not_finite(grid):
    """The first row of ``grid`` (rows, task, count) that holds a number that is not
    finite, or -1."""
    for r in range(grid.shape[0]):
        for a in range(grid.shape[1]):
            for g in range(grid.shape[2]):
                if not math.isfinite(grid[r, a, g]):
                    return r
    return -1


def held_torque_grid(device, hand_p: np.ndarray, hand_grid: np.ndarray) -> np.ndarray:
    """The exact method's held joint torque on the hand's grid, ``tau[j, g] = sum_a
    J[a, j] (force[a, g] + K_a (anchor[a, g] - f(0)_a) + B_a anchor'[a, g])``
    (:mod:`.articulated_exact`: the hand's ``K`` and ``B`` are in the joints' models),
    ``f(0)`` and ``J`` from the mechanism's compiled kernels at ``q = 0``, as the tick
    takes them; summed over ``a`` in order from 0.0, each term's operations in the tick's
    order (IEEE operations, none fused: the numbers the compiled loop made before this
    was hoisted here, to the bit), in one compiled pass (:func:`_held_torque`; before,
    seven numpy passes over the grid)."""
    J, x_zero = _jacobian_at_zero(device)
    rows, motion = _ROWS, _MOTION
    tau = np.empty((device.dof, hand_grid.shape[2]))
    _held_torque(J, x_zero, hand_p[rows.offset("stiffness_N_per_m")],
                 hand_p[rows.offset("damping_N_s_per_m")], hand_grid[motion.offset("force_N")],
                 hand_grid[motion.offset("anchor_m")],
                 hand_grid[motion.offset("anchor_velocity_m_per_s")], tau)
    return tau


@nb.njit(cache=True)
def _held_torque(J, x_zero, k_h, b_h, force, anchor, rate, tau):
    """``tau[j, g] = sum_a J[a, j] (force[a, g] + K_a (anchor[a, g] - f(0)_a) + B_a
    anchor'[a, g])`` (:func:`held_torque_grid`), summed over ``a`` in order from 0.0,
    each term's IEEE operations in that order (none fused), in one pass over the grid."""
    n, count = tau.shape
    task = J.shape[0]
    for j in range(n):
        for g in range(count):
            total = 0.0
            for a in range(task):
                term = force[a, g] + k_h[a] * (anchor[a, g] - x_zero[a]) + b_h[a] * rate[a, g]
                total = total + J[a, j] * term
            tau[j, g] = total


class HandMotion(NamedTuple):
    """A hand's motion as a run's set-up keeps it (:func:`hand_motion`), compact: ``force``,
    ``anchor`` and ``rate`` (``anchor'``), each (task, 1) where no axis of it is written on
    the grid, else (task, count) on the sub-step grid ``t = g T / n_sub``, ``g = 0 .. count
    - 1``; ``stride[row, a]`` (rows in :data:`.articulated_period.HAND_MOTION`'s order) is
    0 where axis ``a`` of that row holds (its one number in column 0, whatever the array's
    width: a wide array's other columns of a held axis are never written nor read), 1
    where it moves and is written on the grid (``row[a, g]``: a signal without a
    ``grid_row``, a multisine or a table, evaluated by numpy), 2 where it moves as a
    signal with a ``grid_row`` (hold, ramp, sine, chirp): ``signals[row, a]`` is that row
    (:meth:`hapticlab.signals.Sine.grid_row` and its kind, zero-padded to
    :data:`_SIGNAL_WIDTH`), evaluated by blocks inside the pass (:func:`_blocked_pass`,
    by :func:`hapticlab.signals._grid` at ``t = g step``), never written whole. Read-only."""

    force: np.ndarray
    anchor: np.ndarray
    rate: np.ndarray
    stride: np.ndarray
    count: int
    signals: np.ndarray
    step: float


#: the longest ``grid_row`` (a chirp's seven numbers)
_SIGNAL_WIDTH = 7


def hand_motion(hand, task: int, samples: int, substeps: int, period: float) -> HandMotion:
    """``hand``'s :class:`HandMotion` for a run of ``samples`` ticks of ``substeps``
    sub-steps: ``count = samples n_sub + 1`` grid points where it moves, 1 where it holds
    (:func:`hand_tables`' grid); zeros for no hand (None). A moving entry with a
    ``grid_row`` is kept as that row (stride 2: the pass evaluates it by blocks, the
    numbers :func:`hapticlab.signals.on_grid`'s and
    :func:`hapticlab.signals.on_grid_pair`'s to the bit, the grid's anchors being global
    multiples); another moving force axis is :func:`hapticlab.signals.on_grid`'s, another
    moving anchor's value and rate :func:`hapticlab.signals.on_grid_pair`'s, a held
    anchor's rate 0.0: the numbers of :func:`hand_tables`, each made once. Not checked
    for finite numbers (:func:`run_hand` does, in its pass)."""
    stride = np.zeros((_MOTION.size, task), dtype=np.int64)
    signals = np.zeros((_MOTION.size, task, _SIGNAL_WIDTH))
    step = period / substeps
    if hand is None:
        held = np.zeros((task, 1))
        return _frozen(HandMotion(held, held.copy(), held.copy(), stride, 1, signals, step))
    count = samples * substeps + 1 if hand.moving else 1

    def kind(entry) -> int:
        if isinstance(entry, float):
            return 0
        return 2 if getattr(entry, "grid_row", None) is not None else 1

    kinds_f = [kind(f) for f in hand.force]
    kinds_x = [kind(x) for x in hand.anchor]
    force = np.empty((task, count if 1 in kinds_f else 1))
    for a, f in enumerate(hand.force):
        if kinds_f[a] == 1:
            force[a] = on_grid(f, count, step)
        elif kinds_f[a] == 0:
            force[a, 0] = f
        else:
            force[a, 0] = 0.0  # never read: the pass evaluates the row
            row = f.grid_row()
            signals[_M_FORCE, a, :len(row)] = row
    width = count if 1 in kinds_x else 1
    anchor, rate = np.empty((task, width)), np.empty((task, width))
    for a, x in enumerate(hand.anchor):
        if kinds_x[a] == 1:
            on_grid_pair(x, anchor[a], rate[a], step)
        elif kinds_x[a] == 0:
            anchor[a, 0], rate[a, 0] = x, 0.0
        else:
            anchor[a, 0] = rate[a, 0] = 0.0  # never read: the pass evaluates the row
            row = x.grid_row()
            signals[_M_ANCHOR, a, :len(row)] = signals[_M_RATE, a, :len(row)] = row
    stride[_M_FORCE] = kinds_f
    stride[_M_ANCHOR] = stride[_M_RATE] = kinds_x
    return _frozen(HandMotion(force, anchor, rate, stride, count, signals, step))


def _frozen(motion: HandMotion) -> HandMotion:
    for array in (*motion[:4], motion.signals):
        array.setflags(write=False)
    return motion


def hand_rows(hand, task: int) -> np.ndarray:
    """The hand's :data:`.articulated_period.HAND_ROWS` (its ``K`` and ``B``, task
    columns); zeros for no hand (None)."""
    table = np.zeros((_ROWS.size, task))
    if hand is not None:
        table[_H_K] = hand.stiffness
        table[_H_B] = hand.damping
    return table


def run_hand(hand, task: int, samples: int, substeps: int, period: float, device=None
             ) -> tuple[np.ndarray, HandMotion, np.ndarray, np.ndarray | None]:
    """What an offline run reads of its hand: its rows (:func:`hand_rows`), its motion
    (:func:`hand_motion`, kept so that another mechanism's held torque is made of it,
    :func:`motion_torque`), the motion at the ticks ``ticks[k, row, a]`` (one row for a
    hand that holds, else ``samples``: grid point ``g = k n_sub``) and, for the exact
    method (``device`` given), the held torque ``tau[j, g]`` on the grid
    (:func:`held_torque_grid`'s sum; else None), all from one compiled pass
    (:func:`_hand_pass`), which refuses a motion that is not finite anywhere on the grid,
    naming ``operator.force`` before ``operator.anchor`` (:func:`hand_tables`' refusal:
    its table's first row that is not finite, the force's row first). The numbers are
    :func:`hand_tables`' grid at the ticks and :func:`held_torque_grid`'s of it, to the
    bit (tests/test_run_hand.py)."""
    hand_p = hand_rows(hand, task)
    motion = hand_motion(hand, task, samples, substeps, period)
    ticks = np.empty((samples if motion.count > 1 else 1, _MOTION.size, task))
    tau = None
    if device is None:
        bad = _pass(motion, substeps, True, _NO_J, _NO_X, hand_p, ticks,
                    np.empty((0, motion.count)))
    else:
        J, x_zero = _jacobian_at_zero(device)
        tau = np.empty((device.dof, motion.count))
        bad = _pass(motion, substeps, True, J, x_zero, hand_p, ticks, tau)
    if bad >= 0:
        field = "force" if bad == _M_FORCE else "anchor"
        raise ParameterError(f"operator.{field}: the hand's motion is not finite over the run")
    return hand_p, motion, ticks, _finite_torque(tau)


def _finite_torque(tau):
    """``tau``, refused where a number of it is not finite: a finite motion whose ``K
    anchor`` or ``B anchor'`` overflows (the 1-DoF set-up refused its ``F_ref`` so; the
    run would show inf and NaN from there on, unflagged). One compiled read of the grid
    (~0.1 ms for a minute's run)."""
    if tau is not None and tau.size and _not_finite(tau.reshape(-1)):
        raise ParameterError("operator: the hand's reference force is not finite over the run "
                             "(its stiffness times the anchor, or its damping times the "
                             "anchor's rate, overflows)")
    return tau


def motion_torque(device, hand_p: np.ndarray, motion: HandMotion) -> np.ndarray:
    """The exact method's held torque on the grid (:func:`held_torque_grid`'s sum, to the
    bit) of a :class:`HandMotion` already made and checked (:func:`run_hand`'s, another
    mechanism's ``J`` and ``f(0)``): the same pass, without the ticks and the check."""
    J, x_zero = _jacobian_at_zero(device)
    tau = np.empty((device.dof, motion.count))
    _pass(motion, 1, False, J, x_zero, hand_p,
          np.empty((0, _MOTION.size, motion.stride.shape[1])), tau)
    return _finite_torque(tau)


def _pass(motion: HandMotion, substeps, check, J, x_zero, hand_p, ticks, tau) -> int:
    """:func:`_hand_pass` over ``motion``, by :func:`_blocked_pass` where a row of it is a
    signal's ``grid_row`` (stride 2)."""
    if motion.count > 1 and np.any(motion.stride == 2):
        return _blocked_pass(*motion[:4], motion.signals, motion.step, motion.count, substeps,
                             check, J, x_zero, hand_p[_H_K], hand_p[_H_B], ticks, tau)
    return _hand_pass(*motion[:4], substeps, check, J, x_zero, hand_p[_H_K], hand_p[_H_B],
                      ticks, tau, 0)


def _jacobian_at_zero(device) -> tuple[np.ndarray, np.ndarray]:
    """``J`` (task, n) and ``f(0)`` (task,) from the mechanism's compiled kernels at ``q =
    0``, as the tick takes them (:func:`held_torque_grid`)."""
    n, task = device.dof, device.task_dim
    kernels = device.mechanism.kernels
    mech_p = device.mechanism.parameters()
    zeros = np.zeros(n)
    x_zero = np.zeros(task)
    J = np.zeros((task, n))
    kernels.forward_kinematics(mech_p, zeros, x_zero)
    kernels.jacobian(mech_p, zeros, J)
    return J, x_zero


#: :func:`_hand_pass`'s ``J`` and ``f(0)`` where it makes no torque
_NO_J, _NO_X = np.zeros((0, 0)), np.zeros(0)
#: grid points a block of :func:`_hand_pass` (rounded up to whole ticks): its rows, their
#: ticks and its torque stay in the core's cache from one use to the next
_BLOCK = 4096


@nb.njit(cache=True)
def _hand_pass(force, anchor, rate, stride, substeps, check, J, x_zero, k_h, b_h, ticks,
               tau, first):
    """One pass over a :class:`HandMotion` (``force``, ``anchor``, ``rate``, ``stride``), by
    blocks of whole ticks, writing

    * ``tau[j, g] = sum_a J[a, j] (force[a, g] + K_a (anchor[a, g] - f(0)_a) + B_a
      anchor'[a, g])`` (:func:`held_torque_grid`'s sum: over ``a`` in order from 0.0,
      each term's IEEE operations in that order, none fused, so its numbers to the bit; a
      held axis's term made once) where ``tau`` has rows;
    * ``ticks[k, row, a]``, the motion at grid point ``g = k n_sub`` (``k`` < its rows;
      one row: ``g = 0``);

    the arrays covering grid points ``first .. first + count - 1`` (``first`` a multiple
    of ``n_sub``: :func:`_blocked_pass`'s block, else 0), ``tau``'s and ``ticks``' columns
    and rows there;

    and, where ``check``, returning the first motion row (:data:`HAND_MOTION`'s offset,
    the force's before the anchor's and its rate's) that holds a number that is not
    finite, or -1: counted in the loops that read each number (the torque's, else one of
    its own), so that there is no second pass. Each loop is its own function
    (:func:`_add_term` and its kind), over 1-D slices of a block, so that LLVM vectorises
    it (one loop over the 2-D arrays, indexed by stride, ran ~4x as long)."""
    task = stride.shape[1]
    n = tau.shape[0]
    count = max(force.shape[1], anchor.shape[1])
    rows = ticks.shape[0]
    tick0 = first // substeps
    bad_f = 0
    bad_x = 0
    for a in range(task):
        if stride[_M_FORCE, a] == 0:
            bad_f += not math.isfinite(force[a, 0])
        if stride[_M_ANCHOR, a] == 0:
            bad_x += (not math.isfinite(anchor[a, 0])) + (not math.isfinite(rate[a, 0]))
    block = substeps * (_BLOCK // substeps + 1)
    for start in range(0, count, block):
        stop = min(start + block, count)
        if n == 0 and check:
            for a in range(task):
                if stride[_M_FORCE, a] != 0:
                    bad_f += _not_finite(force[a, start:stop])
                if stride[_M_ANCHOR, a] != 0:
                    bad_x += (_not_finite(anchor[a, start:stop])
                              + _not_finite(rate[a, start:stop]))
        for j in range(n):
            total = tau[j, first + start:first + stop]
            total[:] = 0.0
            count_here = check and j == 0
            for a in range(task):
                moves_f = stride[_M_FORCE, a] != 0
                moves_x = stride[_M_ANCHOR, a] != 0
                jac, k, b, x0 = J[a, j], k_h[a], b_h[a], x_zero[a]
                if not moves_f and not moves_x:
                    _add_held(total, jac, force[a, 0] + k * (anchor[a, 0] - x0)
                              + b * rate[a, 0])
                elif not moves_f:
                    bad_x += _add_anchor(total, jac, force[a, 0], k, x0, b,
                                         anchor[a, start:stop], rate[a, start:stop],
                                         count_here)
                elif not moves_x:
                    bad_f += _add_force(total, jac, force[a, start:stop],
                                        k * (anchor[a, 0] - x0), b * rate[a, 0], count_here)
                else:
                    f_bad, x_bad = _add_term(total, jac, force[a, start:stop], k, x0, b,
                                             anchor[a, start:stop], rate[a, start:stop],
                                             count_here)
                    bad_f += f_bad
                    bad_x += x_bad
        if rows > 1:
            lo = (start + substeps - 1) // substeps
            hi = min(rows - tick0, (stop + substeps - 1) // substeps)
            for a in range(task):
                s_f = stride[_M_FORCE, a] * substeps
                s_x = stride[_M_ANCHOR, a] * substeps
                for tick in range(lo, hi):
                    ticks[tick0 + tick, _M_FORCE, a] = force[a, s_f * tick]
                    ticks[tick0 + tick, _M_ANCHOR, a] = anchor[a, s_x * tick]
                    ticks[tick0 + tick, _M_RATE, a] = rate[a, s_x * tick]
    if rows == 1 and first == 0:
        for a in range(task):
            ticks[0, _M_FORCE, a] = force[a, 0]
            ticks[0, _M_ANCHOR, a] = anchor[a, 0]
            ticks[0, _M_RATE, a] = rate[a, 0]
    if not check:
        return -1
    return _M_FORCE if bad_f > 0 else (_M_ANCHOR if bad_x > 0 else -1)


@nb.njit(cache=True)
def _blocked_pass(force, anchor, rate, stride, signals, step, count, substeps, check, J,
                  x_zero, k_h, b_h, ticks, tau):
    """:func:`_hand_pass` over a :class:`HandMotion` with rows that are signals' ``grid_row``
    (stride 2), block by block: each block (``_BLOCK`` grid points rounded up to whole
    ticks, starting at ``first``) has its rows of stride 2 evaluated into a scratch block
    by :func:`hapticlab.signals._grid` at ``t = g step``, ``g = first ..`` (a force's value
    as :func:`hapticlab.signals.on_grid` makes it, an anchor's value and rate as
    :func:`hapticlab.signals.on_grid_pair` does: that function's anchors are global
    multiples, so a block holds the whole grid's numbers, to the bit), its rows of stride
    1 copied from the grid and its held axes' numbers in column 0; then the pass on that
    block writes its columns of ``tau`` and its rows of ``ticks``. Only ``tau`` and
    ``ticks`` are written whole: the anchor's value and rate on the grid (2 x 600,001
    numbers for a minute at 10 kHz) are no longer. Returns :func:`_hand_pass`'s code over
    the whole grid: the force's row wherever a block found a force not finite, else the
    anchor's, else -1."""
    task = stride.shape[1]
    local = np.minimum(stride, 1)
    block = substeps * (_BLOCK // substeps + 1)
    width = min(block, count)
    f_blk, x_blk, r_blk = np.empty((task, width)), np.empty((task, width)), np.empty((task, width))
    no_rate = np.empty(0)
    bad_f = False
    bad_x = False
    for start in range(0, count, block):
        if count - start < width:
            width = count - start
            f_blk, x_blk = np.empty((task, width)), np.empty((task, width))
            r_blk = np.empty((task, width))
        for a in range(task):
            kind = stride[_M_FORCE, a]
            if kind == 2:
                _grid(signals[_M_FORCE, a], 1.0, 0.0, False, step, start, f_blk[a], no_rate)
            elif kind == 1:
                f_blk[a, :] = force[a, start:start + width]
            else:
                f_blk[a, 0] = force[a, 0]
            kind = stride[_M_ANCHOR, a]
            if kind == 2:
                _grid(signals[_M_ANCHOR, a], 1.0, 0.0, False, step, start, x_blk[a], r_blk[a])
            elif kind == 1:
                x_blk[a, :] = anchor[a, start:start + width]
                r_blk[a, :] = rate[a, start:start + width]
            else:
                x_blk[a, 0] = anchor[a, 0]
                r_blk[a, 0] = rate[a, 0]
        code = _hand_pass(f_blk, x_blk, r_blk, local, substeps, check, J, x_zero, k_h, b_h,
                          ticks, tau, start)
        bad_f = bad_f or code == _M_FORCE
        bad_x = bad_x or code == _M_ANCHOR
    if not check:
        return -1
    return _M_FORCE if bad_f else (_M_ANCHOR if bad_x else -1)


@nb.njit(cache=True)
def _not_finite(values):
    """How many of ``values`` (1-D) are not finite."""
    bad = 0
    for g in range(values.size):
        bad += not math.isfinite(values[g])
    return bad


@nb.njit(cache=True)
def _add_held(total, jac, term):
    """``total[g] = total[g] + J_aj term``: an axis whose force and anchor hold."""
    for g in range(total.size):
        total[g] = total[g] + jac * term


@nb.njit(cache=True)
def _add_anchor(total, jac, force, k, x0, b, anchor, rate, check):
    """``total[g] = total[g] + J_aj (force + K_a (anchor[g] - f(0)_a) + B_a rate[g])``: a
    held force, a moving anchor; how many of its anchor and rate are not finite (where
    ``check``)."""
    bad = 0
    if check:
        for g in range(total.size):
            x, r = anchor[g], rate[g]
            bad += (not math.isfinite(x)) + (not math.isfinite(r))
            total[g] = total[g] + jac * (force + k * (x - x0) + b * r)
    else:
        for g in range(total.size):
            total[g] = total[g] + jac * (force + k * (anchor[g] - x0) + b * rate[g])
    return bad


@nb.njit(cache=True)
def _add_force(total, jac, force, spring, damper, check):
    """``total[g] = total[g] + J_aj (force[g] + spring + damper)``, ``spring = K_a (anchor
    - f(0)_a)``, ``damper = B_a rate``: a moving force, a held anchor; how many of its
    forces are not finite (where ``check``)."""
    bad = 0
    if check:
        for g in range(total.size):
            f = force[g]
            bad += not math.isfinite(f)
            total[g] = total[g] + jac * (f + spring + damper)
    else:
        for g in range(total.size):
            total[g] = total[g] + jac * (force[g] + spring + damper)
    return bad


@nb.njit(cache=True)
def _add_term(total, jac, force, k, x0, b, anchor, rate, check):
    """``total[g] = total[g] + J_aj (force[g] + K_a (anchor[g] - f(0)_a) + B_a rate[g])``:
    a moving force and anchor; how many of its forces, and of its anchors and rates, are
    not finite (where ``check``)."""
    bad_f = 0
    bad_x = 0
    if check:
        for g in range(total.size):
            f, x, r = force[g], anchor[g], rate[g]
            bad_f += not math.isfinite(f)
            bad_x += (not math.isfinite(x)) + (not math.isfinite(r))
            total[g] = total[g] + jac * (f + k * (x - x0) + b * r)
    else:
        for g in range(total.size):
            total[g] = total[g] + jac * (force[g] + k * (anchor[g] - x0) + b * rate[g])
    return bad_f, bad_x
