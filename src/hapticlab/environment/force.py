"""The compiled environment: the force of every row of the table, and its step.

Three entry points (each a numba kernel, cached on disk):

* :func:`environment_force` ``(table, state, x, v)``: the force on the TCP (N)
  at position ``x`` (m) and velocity ``v`` (m/s), the dynamic objects at
  ``state``; pure, ``state`` is not changed;
* :func:`environment_step` ``(table, state, x, v)``: the same force at
  ``t_k``, then the dynamic objects advanced to ``t_(k+1)``: the control laws
  call it once per tick;
* :func:`environment_forces` ``(table, x, v)``: the environment replayed
  along a trajectory from its initial state (:func:`initial_environment_state`):
  for the dynamic objects this is the environment driven by the motion given
  (the engine passes the true motion, the laws saw the measured one).

``state`` holds :data:`ENV_STATE_PER_ROW` slots per row (layout in
:mod:`.table`). The force of each kind, with ``p`` a depth, ``[lo, hi]`` a
region (``lo = table[n, POSITION]``, ``hi = table[n, AUX]``), is written in
:mod:`hapticlab.environment.objects` beside the object's fields.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .table import (
    AMPLITUDE,
    AUX,
    BOTTOM_DEPTH,
    BUTTON,
    COULOMB,
    DAHL,
    DAMPING,
    DETENTS,
    ENV_STATE_PER_ROW,
    FRICTION,
    GAMMA,
    MODEL,
    PEAK_DEPTH,
    PEAK_FORCE,
    PHI,
    PITCH,
    POSITION,
    SNAP_DEPTH,
    SNAP_FORCE,
    SPRING,
    STICK_BAND,
    STIFFNESS,
    TEXTURE,
    VIRTUAL_MASS,
    VISCOUS,
    WALL,
)

TWO_PI = 2.0 * math.pi


@nb.njit(cache=True)
def dahl_update(force, dx, sigma, coulomb):
    """Dahl's friction force after a displacement ``dx`` (m), exactly.

    Dahl (1968): ``dF/dx = sigma (1 - (F / F_c) sgn(dx))``. For a displacement of
    one sign ``s`` this is linear in ``F``, so over ``dx``
    ``F' = s F_c + (F - s F_c) exp(-sigma |dx| / F_c)``.
    """
    if dx == 0.0 or coulomb <= 0.0:
        return force if coulomb > 0.0 else 0.0
    s = 1.0 if dx > 0.0 else -1.0
    return s * coulomb + (force - s * coulomb) * math.exp(-sigma * abs(dx) / coulomb)


@nb.njit(cache=True)
def _row_force(table, n, es, x, v):
    """Force of row ``n`` on the TCP (N); ``es`` the environment state (read only)."""
    kind = table[n, 0]
    if kind == WALL:
        side = table[n, AUX]
        depth = side * (x - table[n, POSITION])
        if depth > 0.0:
            push = table[n, STIFFNESS] * depth + table[n, DAMPING] * side * v
            if push > 0.0:
                return -side * push
        return 0.0
    if kind == SPRING:
        return -table[n, STIFFNESS] * (x - table[n, POSITION]) - table[n, DAMPING] * v
    if kind == VISCOUS:
        if table[n, POSITION] <= x <= table[n, AUX]:
            return -table[n, DAMPING] * v
        return 0.0
    if kind == DETENTS:
        pitch = table[n, PITCH]
        if table[n, POSITION] - 0.5 * pitch <= x <= table[n, AUX]:
            return -table[n, AMPLITUDE] * math.sin(TWO_PI * (x - table[n, POSITION]) / pitch)
        return 0.0
    if kind == TEXTURE:
        if table[n, POSITION] <= x <= table[n, AUX]:
            return -table[n, AMPLITUDE] * math.sin(
                TWO_PI * (x - table[n, POSITION]) / table[n, PITCH])
        return 0.0
    if kind == FRICTION:
        if not table[n, POSITION] <= x <= table[n, AUX]:
            return 0.0
        fc = table[n, COULOMB]
        if table[n, MODEL] == DAHL:
            i = ENV_STATE_PER_ROW * n
            if es[i + 2] == 0.0:
                return 0.0
            return -dahl_update(es[i], x - es[i + 1], table[n, STIFFNESS], fc)
        band = table[n, STICK_BAND]
        if v > band:
            return -fc
        if v < -band:
            return fc
        return -fc * v / band
    if kind == VIRTUAL_MASS:
        i = ENV_STATE_PER_ROW * n
        x_m = table[n, POSITION] + es[i]
        return -table[n, STIFFNESS] * (x - x_m) - table[n, DAMPING] * (v - es[i + 1])
    if kind == BUTTON:
        side = table[n, AUX]
        p = side * (x - table[n, POSITION])
        if p <= 0.0:
            return 0.0
        p1, f1 = table[n, PEAK_DEPTH], table[n, PEAK_FORCE]
        p2, f2 = table[n, SNAP_DEPTH], table[n, SNAP_FORCE]
        p3 = table[n, BOTTOM_DEPTH]
        if p < p1:
            f = f1 * p / p1
        elif p < p2:
            f = f1 + (f2 - f1) * (p - p1) / (p2 - p1)
        elif p < p3:
            f = f2
        else:
            f = f2 + table[n, STIFFNESS] * (p - p3)
        return -side * f
    return 0.0


@nb.njit(cache=True)
def _row_advance(table, n, es, x, v):
    """Advance row ``n``'s state from ``t_k`` (TCP at ``x``, ``v``) to ``t_(k+1)``."""
    kind = table[n, 0]
    i = ENV_STATE_PER_ROW * n
    if kind == FRICTION and table[n, MODEL] == DAHL:
        if table[n, POSITION] <= x <= table[n, AUX]:
            if es[i + 2] != 0.0:
                es[i] = dahl_update(es[i], x - es[i + 1], table[n, STIFFNESS], table[n, COULOMB])
        else:
            es[i] = 0.0  # off the patch the bristles relax
        es[i + 1] = x
        es[i + 2] = 1.0
    elif kind == VIRTUAL_MASS:
        # exact ZOH step of the mass: z = (x_m - x0, v_m), inputs (x - x0, v) held
        y = es[i]
        vm = es[i + 1]
        u = x - table[n, POSITION]
        es[i] = (table[n, PHI] * y + table[n, PHI + 1] * vm
                 + table[n, GAMMA] * u + table[n, GAMMA + 1] * v)
        es[i + 1] = (table[n, PHI + 2] * y + table[n, PHI + 3] * vm
                     + table[n, GAMMA + 2] * u + table[n, GAMMA + 3] * v)


@nb.njit(cache=True)
def environment_force(table, state, x, v):
    """Sum of the objects' forces on the TCP (N) at ``x`` (m), ``v`` (m/s); pure."""
    total = 0.0
    for n in range(table.shape[0]):
        total += _row_force(table, n, state, x, v)
    return total


@nb.njit(cache=True)
def environment_step(table, state, x, v):
    """The force at ``t_k`` (as :func:`environment_force`), then the dynamic objects
    advanced to ``t_(k+1)`` in ``state``."""
    total = 0.0
    for n in range(table.shape[0]):
        total += _row_force(table, n, state, x, v)
        _row_advance(table, n, state, x, v)
    return total


def initial_environment_state(table: np.ndarray) -> np.ndarray:
    """A fresh environment state for ``table``: all zeros (every mass at rest at its
    anchor, every Dahl patch relaxed and not started), so that a zero-padded or
    zero-reset state is a valid initial one."""
    return np.zeros(ENV_STATE_PER_ROW * table.shape[0])


@nb.njit(cache=True)
def environment_forces(table, x, v):
    """The environment replayed along positions ``x`` and velocities ``v`` from its
    initial state: the force at each sample, the dynamic objects stepped between them."""
    state = np.zeros(ENV_STATE_PER_ROW * table.shape[0])  # the initial state
    out = np.empty(x.size)
    for k in range(x.size):
        out[k] = environment_step(table, state, x[k], v[k])
    return out
