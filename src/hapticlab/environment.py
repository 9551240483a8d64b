"""The virtual environment: what the TCP touches in the virtual world.

Objects are rows of one float64 table, so that a compiled controller can
evaluate any combination of them every tick without Python objects:

======  ============================================================
column  meaning
======  ============================================================
0       kind code (``WALL = 1``)
1       position of the wall surface (m)
2       side: +1 blocks motion towards +x (inside where ``x > position``),
        -1 blocks motion towards -x
3       stiffness k (N/m)
4       damping b (N*s/m)
======  ============================================================

Wall (the thesis's spring collision model, section 1.6): with penetration
``p = side * (x - position)``,

.. math:: F = -\\,\\mathrm{side}\\; \\max\\big(0,\\ k p + b\\, \\mathrm{side}\\, v\\big)
          \\quad (p > 0), \\qquad F = 0 \\quad (p \\le 0)

The force pushes the TCP out of the wall. Damping acts only while inside and
is cut so that the wall never pulls the TCP in (a wall pushes, it does not
stick), the usual unilateral form of the spring-damper wall (Colgate and
Brown, "Factors affecting the Z-width of a haptic display", ICRA 1994).
The damping may be negative: Colgate and Schenkel's passivity condition
takes ``|b|``, and a negative virtual damping is how a controller cancels
part of the device's own damping.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .errors import ParameterError
from .params import Validated, param

WALL = 1.0
ENV_COLUMNS = 5


@dataclass(frozen=True)
class Wall(Validated):
    """A spring-damper wall. ``side`` +1 is a wall at x_max, -1 one at x_min."""

    position: float = param("m", "wall surface position", default=0.025)
    side: float = param("1", "+1: blocks +x (upper wall), -1: blocks -x (lower wall)",
                        default=1.0)
    stiffness: float = param("N/m", "wall stiffness k", ge=0.0, default=1.0e6,
                             tune=(10.0, 1.0e7, "log"))
    damping: float = param("N*s/m", "wall damping b; negative cancels some of the device's own "
                           "damping (the wall still only pushes)", default=0.0,
                           tune=lambda d: (0.0, max(2.0 * d.damping, 1.0), "linear"))

    kind = "wall"

    def _check(self) -> None:
        if self.side not in (1.0, -1.0):
            raise ParameterError(f"side = {self.side!r} is not allowed: must be +1 or -1")

    def row(self) -> list[float]:
        return [WALL, self.position, self.side, self.stiffness, self.damping]

    def penetration(self, position: np.ndarray) -> np.ndarray:
        """Depth inside the wall (m), zero outside."""
        return np.maximum(0.0, self.side * (np.asarray(position) - self.position))


OBJECT_KINDS = {"wall": Wall}


@dataclass(frozen=True)
class Environment:
    """A composition of virtual objects; no objects is free space."""

    objects: tuple[Wall, ...] = field(default_factory=tuple)

    @classmethod
    def thesis_walls(cls, x_min: float = -0.025, x_max: float = 0.025,
                     stiffness: float = 1.0e6, damping: float = 0.0) -> Environment:
        """The thesis's two walls (listing: ``xmin=-25``, ``xmax=25`` mm, ``kspring=1e6``).

        The listing gives no unit for ``kspring``; we read it as N/m.
        """
        return cls((Wall(x_max, 1.0, stiffness, damping), Wall(x_min, -1.0, stiffness, damping)))

    def table(self) -> np.ndarray:
        """The float64 object table evaluated by :func:`environment_force`."""
        t = np.zeros((len(self.objects), ENV_COLUMNS))
        for n, obj in enumerate(self.objects):
            t[n] = obj.row()
        return t

    def force(self, position: float, velocity: float = 0.0) -> float:
        """Environment force on the TCP (N) at a position and velocity."""
        return environment_force(self.table(), position, velocity)

    def penetration(self, position: np.ndarray) -> np.ndarray:
        """Deepest penetration into any object (m) at each position."""
        out = np.zeros(np.shape(position))
        for obj in self.objects:
            out = np.maximum(out, obj.penetration(position))
        return out


@nb.njit(cache=True)
def environment_force(table, x, v):
    """Sum of the objects' forces on the TCP (N) at position x (m), velocity v (m/s)."""
    total = 0.0
    for n in range(table.shape[0]):
        if table[n, 0] == WALL:
            side = table[n, 2]
            depth = side * (x - table[n, 1])
            if depth > 0.0:
                push = table[n, 3] * depth + table[n, 4] * side * v
                if push > 0.0:
                    total -= side * push
    return total


@nb.njit(cache=True)
def environment_forces(table, x, v):
    """:func:`environment_force` at each of the positions ``x`` and velocities ``v``."""
    out = np.empty(x.size)
    for k in range(x.size):
        out[k] = environment_force(table, x[k], v[k])
    return out
