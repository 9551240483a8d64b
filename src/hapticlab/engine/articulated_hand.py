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
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..errors import ParameterError
from ..operator import ForceOperator, HandOperator, TaskSpaceHand
from ..signals import on_grid, on_grid_pair
from .articulated_period import HAND_MOTION, HAND_ROWS

#: the hand's sized layouts, made once (a sized layout is ~40 us to make: four a run's
#: set-up were a tenth of a 1 s route's fixed cost)
_ROWS, _MOTION = HAND_ROWS.sized(), HAND_MOTION.sized()


def task_hand(operator: HandOperator | ForceOperator) -> TaskSpaceHand:
    """The 1-DoF operator as a one-axis :class:`TaskSpaceHand` (the module's docstring)."""
    if operator.kind == "hand":
        return TaskSpaceHand(force=(0.0,), anchor=(operator.motion,),
                             stiffness=(float(operator.stiffness),),
                             damping=(float(operator.damping),))
    return TaskSpaceHand(force=(operator.force,))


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
    n, task = device.dof, device.task_dim
    kernels = device.mechanism.kernels
    mech_p = device.mechanism.parameters()
    zeros = np.zeros(n)
    x_zero = np.zeros(task)
    J = np.zeros((task, n))
    kernels.forward_kinematics(mech_p, zeros, x_zero)
    kernels.jacobian(mech_p, zeros, J)
    rows, motion = _ROWS, _MOTION
    tau = np.empty((n, hand_grid.shape[2]))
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
