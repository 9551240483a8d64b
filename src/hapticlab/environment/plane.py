"""A plane in task space: the first object an n-DoF TCP can be pushed into.

The plane is ``{x : n . x = p}``, ``n`` its unit normal (pointing out of the
material, into free space), ``p`` (m) the surface's position along ``n``. With
the signed distance ``s = n . x - p`` the penetration is ``d = max(0, -s)``,
and the force on a TCP at ``x`` moving at ``v`` is the 1-D wall's
(:mod:`.objects`, thesis section 1.6; unilateral, Colgate and Brown 1994)
along the normal::

    F = n max(0, k d - b (n . v))     for d > 0,   else 0

``k`` (N/m) the stiffness, ``b`` (N*s/m) the damping. The ``max`` keeps it
unilateral: it pushes out, never pulls (a damper leaving the surface fast gives
zero, not a pull), as :class:`.objects.Wall` does. A 1-D wall at ``x_w`` with
``side`` is this plane with ``n = -side``, ``p = -side x_w``.

Planes are rows of their own table (:data:`PLANE_ROW`, sized by the task
dimension), not of the 1-D object table (:mod:`.table`), whose rows stay as
they are for every 1-DoF run. 3-D objects and proxy rendering are the next
issue's.

Two forms of the one law: :func:`plane_force` / :func:`planes_force` (numpy, for
Python and for the summaries) and :func:`planes_force_into` (compiled, for the n-joint
tick, :mod:`hapticlab.engine.articulated_tick`), with its form on offsets into the
buffers, :func:`planes_force_at`, for the n-joint laws' kernels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..errors import ParameterError
from ..layout import Layout

#: one plane's row, ``task`` the task dimension (3 for the PHANToM, 2 for a five-bar)
PLANE_ROW = Layout.declare(
    ("normal", ("task",), "the unit normal n, out of the material (1)"),
    ("position_m", (), "the surface's position p along n: the plane is n . x = p"),
    ("stiffness_N_per_m", (), "k"),
    ("damping_N_s_per_m", (), "b, on the normal velocity inside"),
    name="task-space plane row")


def _affine_offset(name: str) -> tuple[int, int]:
    """``(a, b)`` with ``offset(name) = a + b task`` for every task dimension: the row's
    offsets are affine in ``task`` (one field sized by it), so two sizings give them
    from the layout, by name, for the compiled kernel, which learns ``task`` from its
    arguments."""
    one, two = PLANE_ROW.sized(task=1).offset(name), PLANE_ROW.sized(task=2).offset(name)
    assert PLANE_ROW.sized(task=3).offset(name) == 2 * two - one
    return one - (two - one), two - one


_NORMAL = _affine_offset("normal")
_POSITION = _affine_offset("position_m")
_STIFFNESS = _affine_offset("stiffness_N_per_m")
_DAMPING = _affine_offset("damping_N_s_per_m")


@dataclass(frozen=True)
class Plane:
    """A unilateral plane in task space (see the module's docstring); SI units."""

    normal: tuple[float, ...]
    position: float = 0.0
    stiffness: float = 1000.0
    damping: float = 0.0

    kind = "plane"

    def __post_init__(self) -> None:
        normal = self.normal
        if (not isinstance(normal, list | tuple) or not normal
                or not all(isinstance(c, int | float) and not isinstance(c, bool)
                           and math.isfinite(c) for c in normal)):
            raise ParameterError(f"normal = {normal!r} is not allowed: must be a list of "
                                 "finite numbers, one per task axis")
        norm = math.sqrt(sum(c * c for c in normal))
        if abs(norm - 1.0) > 1e-9:
            raise ParameterError(f"normal = {list(normal)!r} is not allowed: must be a unit "
                                 f"vector (its length is {norm:g})")
        object.__setattr__(self, "normal", tuple(float(c) for c in normal))
        for name, low in (("position", None), ("stiffness", 0.0), ("damping", 0.0)):
            value = getattr(self, name)
            if (not isinstance(value, int | float) or isinstance(value, bool)
                    or not math.isfinite(value) or (low is not None and value < low)):
                allowed = "a finite number" + ("" if low is None else " >= 0")
                raise ParameterError(f"{name} = {value!r} is not allowed: must be {allowed}")
            object.__setattr__(self, name, float(value))

    @property
    def task_dim(self) -> int:
        """The number of task axes the plane lives in."""
        return len(self.normal)

    def row(self) -> np.ndarray:
        """The plane's :data:`PLANE_ROW`."""
        return PLANE_ROW.sized(task=self.task_dim).pack(
            normal=np.array(self.normal), position_m=self.position,
            stiffness_N_per_m=self.stiffness, damping_N_s_per_m=self.damping)

    def penetration(self, x) -> np.ndarray:
        """``d = max(0, p - n . x)`` (m) at each position (``x``: (..., task_dim))."""
        return np.maximum(0.0, self.position - np.asarray(x, dtype=float) @ np.array(self.normal))

    def force(self, x, v) -> np.ndarray:
        """The force on the TCP (N, task_dim,) at ``x`` (m) moving at ``v`` (m/s)."""
        return plane_force(self.row(), np.asarray(x, dtype=float), np.asarray(v, dtype=float))


def plane_force(row: np.ndarray, x: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The force (N) of one plane given by its packed :data:`PLANE_ROW` ``row``."""
    layout = PLANE_ROW.sized(task=x.shape[0])
    n = row[layout.slice("normal")]
    d = row[layout.offset("position_m")] - float(n @ x)
    if d <= 0.0:
        return np.zeros_like(x)
    level = row[layout.offset("stiffness_N_per_m")] * d - row[
        layout.offset("damping_N_s_per_m")] * float(n @ v)
    return n * max(0.0, level)


def planes_force(table: np.ndarray, x: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The sum of every plane's force (N); ``table`` one :data:`PLANE_ROW` per row."""
    total = np.zeros_like(x)
    for row in table:
        total += plane_force(row, x, v)
    return total


@nb.njit(cache=True, inline="always")
def planes_force_into(env, x, v, f):
    """``f[:] =`` the sum of every plane's force (N) at ``x`` (m) moving at ``v`` (m/s):
    :func:`planes_force`'s law, compiled; ``env``: one :data:`PLANE_ROW` per row
    (no rows: free space, ``f = 0``); ``task = x.shape[0]``."""
    planes_force_at(env, x, 0, v, 0, f, 0, x.shape[0])


@nb.njit(cache=True, inline="always")
def planes_force_at(env, x, x_at, v, v_at, f, f_at, task):
    """:func:`planes_force_into` on offsets into the buffers: ``f[f_at:f_at + task] =``
    the planes' force at ``x[x_at:x_at + task]`` moving at ``v[v_at:v_at + task]`` (the
    same operations in the same order, so the same numbers). Why offsets: a law's
    measurement and output are one buffer each, and a slice of one made in a kernel
    costs its reference count (a measured 10-17 ns a call of the n-joint impedance law,
    bench/bench_exact_n1.py)."""
    for a in range(task):
        f[f_at + a] = 0.0
    n0 = _NORMAL[0] + _NORMAL[1] * task
    at_p = _POSITION[0] + _POSITION[1] * task
    at_k = _STIFFNESS[0] + _STIFFNESS[1] * task
    at_b = _DAMPING[0] + _DAMPING[1] * task
    for r in range(env.shape[0]):
        nx = 0.0
        nv = 0.0
        for a in range(task):
            nx += env[r, n0 + a] * x[x_at + a]
            nv += env[r, n0 + a] * v[v_at + a]
        d = env[r, at_p] - nx
        if d > 0.0:
            level = env[r, at_k] * d - env[r, at_b] * nv
            if level > 0.0:
                for a in range(task):
                    f[f_at + a] += env[r, n0 + a] * level


def planes_table(planes, task_dim: int) -> np.ndarray:
    """The planes' rows stacked, ``(len(planes), PLANE_ROW size)``; every plane must live
    in the device's ``task_dim`` axes."""
    size = PLANE_ROW.sized(task=task_dim).size
    rows = []
    for k, plane in enumerate(planes):
        if plane.task_dim != task_dim:
            raise ParameterError(
                f"environment.objects[{k}].normal has {plane.task_dim} components: the device's "
                f"task space has {task_dim} axes")
        rows.append(plane.row())
    return np.array(rows).reshape(len(rows), size)


def planes_of_table(table: np.ndarray, task_dim: int) -> list[Plane]:
    """The :class:`Plane` objects of a table made by :func:`planes_table` (its inverse)."""
    layout = PLANE_ROW.sized(task=task_dim)
    rows = np.asarray(table, dtype=float).reshape(-1, layout.size)
    return [Plane(normal=tuple(float(c) for c in row[layout.slice("normal")]),
                  position=float(row[layout.offset("position_m")]),
                  stiffness=float(row[layout.offset("stiffness_N_per_m")]),
                  damping=float(row[layout.offset("damping_N_s_per_m")])) for row in rows]
