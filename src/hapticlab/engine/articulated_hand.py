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

import numpy as np

from ..errors import ParameterError
from ..operator import ForceOperator, HandOperator, TaskSpaceHand
from ..signals import on_grid
from .articulated_period import HAND_MOTION, HAND_ROWS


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
    rate), written straight into the table: that method's three arrays and their copy
    into a fresh table were most of a set-up's time with a moving hand (a 3 s run:
    ~200 -> ~130 us, the route's prototype, notes/route-setup-prototype.py)."""
    rows, motion = HAND_ROWS.sized(), HAND_MOTION.sized()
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
            anchor[a] = on_grid(x, count, step)
            rate[a] = on_grid(x, count, step, 0.0, 1.0)
    for field, value in (("force", force), ("anchor", anchor), ("anchor", rate)):
        if not np.all(np.isfinite(value)):
            raise ParameterError(f"operator.{field}: the hand's motion is not finite over the "
                                 "run")
    return table, grid


def held_torque_grid(device, hand_p: np.ndarray, hand_grid: np.ndarray) -> np.ndarray:
    """The exact method's held joint torque on the hand's grid, ``tau[j, g] = sum_a
    J[a, j] (force[a, g] + K_a (anchor[a, g] - f(0)_a) + B_a anchor'[a, g])``
    (:mod:`.articulated_exact`: the hand's ``K`` and ``B`` are in the joints' models),
    ``f(0)`` and ``J`` from the mechanism's compiled kernels at ``q = 0``, as the tick
    takes them; summed over ``a`` in order from 0.0, each term's operations in the tick's
    order (IEEE operations, none fused: the numbers the compiled loop made before this
    was hoisted here, to the bit), in place on two rows of scratch rather than seven
    temporaries (~70 -> ~40 us for a 3 s run's 30,001 points)."""
    n, task = device.dof, device.task_dim
    kernels = device.mechanism.kernels
    mech_p = device.mechanism.parameters()
    zeros = np.zeros(n)
    x_zero = np.zeros(task)
    J = np.zeros((task, n))
    kernels.forward_kinematics(mech_p, zeros, x_zero)
    kernels.jacobian(mech_p, zeros, J)
    rows, motion = HAND_ROWS.sized(), HAND_MOTION.sized()
    k_h, b_h = hand_p[rows.offset("stiffness_N_per_m")], hand_p[rows.offset("damping_N_s_per_m")]
    force = hand_grid[motion.offset("force_N")]
    anchor = hand_grid[motion.offset("anchor_m")]
    rate = hand_grid[motion.offset("anchor_velocity_m_per_s")]
    count = hand_grid.shape[2]
    tau = np.zeros((n, count))
    term, damper = np.empty(count), np.empty(count)
    for j in range(n):
        for a in range(task):
            # J (force + K (anchor - f(0)) + B anchor'), the operations in that order
            np.subtract(anchor[a], x_zero[a], out=term)
            np.multiply(k_h[a], term, out=term)
            np.add(force[a], term, out=term)
            np.multiply(b_h[a], rate[a], out=damper)
            np.add(term, damper, out=term)
            np.multiply(J[a, j], term, out=term)
            np.add(tau[j], term, out=tau[j])
    return tau
