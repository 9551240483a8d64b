"""The operator: the user's hand at the TCP.

Hand contact model (thesis, section 1.5, after its reference [5]): the hand
holds the handle through a spring-damper,

.. math:: F_u = b\\,(\\dot x_h - \\dot x) + k\\,(x_h - x)

where ``x_h(t)`` is where the hand wants to be (a trajectory) and ``x`` the
TCP. ``F_u`` is the force the hand applies to the TCP, +x positive; the force
sensor at the TCP measures it. Typical human figures: ``k`` a few hundred to
a few thousand N/m and ``b`` a few N*s/m (Hogan, "Controlling impedance at
the man/machine interface", ICRA 1989); a firm grasp is stiffer.

A force-driven operator applies a force profile ``F_u(t)`` directly (``k = b
= 0``), as a test rig or a weight hung on the handle would.

For the engine, both reduce to the same form: ``F_u = F_ref(t) - k x - b v``
with ``F_ref = k x_h + b xdot_h`` (hand) or the profile (force); ``k`` and
``b`` enter the plant's linear part, ``F_ref`` is the input.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .params import Validated, param
from .signals import Chirp, Hold, Ramp, Sine, Table, on_grid

Signal = Hold | Ramp | Sine | Chirp | Table


@dataclass(frozen=True)
class HandOperator(Validated):
    """A hand following ``motion`` (a position signal, m) through a spring-damper."""

    motion: Any = Hold(0.0)
    stiffness: float = param("N/m", "hand contact stiffness k", ge=0.0, default=2000.0)
    damping: float = param("N*s/m", "hand contact damping b", ge=0.0, default=10.0)

    kind = "hand"

    def reference_force(self, t: np.ndarray) -> np.ndarray:
        """``F_ref = k x_h(t) + b xdot_h(t)`` (N)."""
        return self.stiffness * self.motion.value(t) + self.damping * self.motion.rate(t)

    def reference_force_on_grid(self, count: int, step: float, first: int = 0) -> np.ndarray:
        """:meth:`reference_force` at ``t = (first + arange(count)) * step`` (s), compiled
        in one pass where the motion allows: numpy's numbers to the bit for a hold or a
        ramp, to round-off for a sine or a chirp (:func:`hapticlab.signals.on_grid`); a
        block from ``first`` is the same slice of the grid from 0, to the bit."""
        return on_grid(self.motion, count, step, self.stiffness, self.damping, first)

    def hand_position(self, t: np.ndarray) -> np.ndarray:
        """Where the hand wants to be, ``x_h(t)`` (m)."""
        return self.motion.value(t)

    def hand_position_on_grid(self, count: int, step: float) -> np.ndarray:
        """:meth:`hand_position` at ``t = arange(count) * step`` (s), compiled in one pass
        where the motion allows (:func:`hapticlab.signals.on_grid`: numpy's to the bit
        for a hold or a ramp, to round-off for a sine or a chirp)."""
        return on_grid(self.motion, count, step)


@dataclass(frozen=True)
class ForceOperator:
    """A force profile (a force signal, N) applied directly to the TCP."""

    force: Any = Hold(0.0)

    kind = "force"
    stiffness = 0.0
    damping = 0.0

    def reference_force(self, t: np.ndarray) -> np.ndarray:
        return self.force.value(t)

    def reference_force_on_grid(self, count: int, step: float, first: int = 0) -> np.ndarray:
        """:meth:`reference_force` at ``t = (first + arange(count)) * step`` (s)
        (:func:`hapticlab.signals.on_grid`: numpy's to the bit or to round-off)."""
        return on_grid(self.force, count, step, first=first)

    def hand_position(self, t: np.ndarray) -> np.ndarray:
        return np.full(np.shape(t), np.nan)

    def hand_position_on_grid(self, count: int, step: float) -> np.ndarray:
        """No hand position: NaN at each of the ``count`` grid points."""
        return np.full(count, np.nan)


Operator = HandOperator | ForceOperator
