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
from .signals import Chirp, Hold, Multisine, Ramp, Sine, Table, on_grid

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


#: the signals an entry of a task-space hand's ``force`` or ``anchor`` may be
#: (:mod:`hapticlab.signals`): the 1-DoF operators' profiles, axis by axis; every field of
#: each is frozen (a :class:`~hapticlab.signals.Table` keeps tuples), so the same object
#: is the same motion from one run to the next
TASK_SIGNALS = (Hold, Ramp, Sine, Chirp, Multisine, Table)


def is_plug_in_signal(entry) -> bool:
    """Whether ``entry`` is a user's signal: not one of :data:`TASK_SIGNALS`, with a
    callable ``value(t)`` and ``rate(t)`` (the interface a 1-DoF operator's motion has
    always had; the engine reads it through numpy, :func:`hapticlab.signals.on_grid`). Its
    numbers may change between two runs (it is the user's object)."""
    return (not isinstance(entry, TASK_SIGNALS + (int, float))
            and callable(getattr(entry, "value", None))
            and callable(getattr(entry, "rate", None)))


@dataclass(frozen=True)
class TaskSpaceHand:
    """A hand in task space, for an n-joint device: a force plus a spring-damper to an
    anchor, each axis on its own (diagonal stiffness and damping)::

        F_hand(t) = force(t) + K (anchor(t) - x) + B (anchor'(t) - v)
                                                   (N; x, v the true TCP's)

    ``force`` (N) and ``anchor`` (m) have one entry per task axis, each a number (held)
    or a signal of :mod:`hapticlab.signals` (a hold, ramp, sine ``offset + amplitude
    sin(2 pi f t + phase)``, chirp, multisine or CSV table: the 1-DoF operators'
    profiles, :class:`HandOperator`'s ``motion`` for the anchor, :class:`ForceOperator`'s
    ``force`` for the force); ``stiffness`` (N/m) and ``damping`` (N*s/m) are constants,
    one per axis. The damper acts on the velocity relative to the anchor's, as the 1-DoF
    hand's ``b (xdot_h - xdot)`` does, so along one axis with ``force = 0`` this is
    :class:`HandOperator` (``F_ref = k x_h + b xdot_h``) and with ``K = B = 0``
    :class:`ForceOperator`. A hold entry is stored as its number, so a hand whose every
    entry holds is :attr:`moving` False and runs as before the motions came.

    A zero stiffness along an axis leaves the hand free along it (a pure force there):
    the PHANToM example pushes down with ``force`` along ``-y`` and holds the TCP
    sideways with the springs along ``x`` and ``z``. The engine applies ``J(q)^T
    F_hand`` at the joints (:mod:`hapticlab.engine.articulated_run` says when it samples
    the motion); it reads the motion on the sub-step grid through
    :meth:`reference_on_grid`.
    """

    force: tuple
    anchor: tuple | None = None
    stiffness: tuple[float, ...] | None = None
    damping: tuple[float, ...] | None = None

    kind = "task-hand"

    def __post_init__(self) -> None:
        import math

        from .errors import ParameterError

        dim = len(self.force) if isinstance(self.force, list | tuple) else 0
        for name in ("force", "anchor", "stiffness", "damping"):
            value = getattr(self, name)
            if value is None:  # left out: zeros
                value = (0.0,) * dim
            signals = name in ("force", "anchor")
            ok = isinstance(value, list | tuple) and len(value) == dim and dim > 0
            entries = []
            for c in value if ok else ():
                if signals and isinstance(c, TASK_SIGNALS):
                    entries.append(float(c.level) if isinstance(c, Hold) else c)
                elif signals and is_plug_in_signal(c):
                    entries.append(c)
                elif (isinstance(c, int | float) and not isinstance(c, bool)
                        and math.isfinite(c) and not (not signals and c < 0.0)):
                    entries.append(float(c))
                else:
                    ok = False
            if not ok:
                need = ("finite numbers or signals (hold, ramp, sine, chirp, multisine, csv, "
                        "or an object with value(t) and rate(t))" if signals
                        else "finite numbers >= 0")
                raise ParameterError(
                    f"{name} = {value!r} is not allowed: must be a list of {need}, one per "
                    f"task axis ({dim or 'as many as force has'})")
            object.__setattr__(self, name, tuple(entries))

    @property
    def moving(self) -> bool:
        """True when an entry of ``force`` or ``anchor`` is a signal that is not a hold."""
        return any(not isinstance(c, float) for c in self.force + self.anchor)

    def force_at(self, t: float) -> np.ndarray:
        """``force(t)`` (N), each axis."""
        return np.array([_value(c, t) for c in self.force])

    def anchor_at(self, t: float) -> np.ndarray:
        """``anchor(t)`` (m), each axis."""
        return np.array([_value(c, t) for c in self.anchor])

    def anchor_velocity_at(self, t: float) -> np.ndarray:
        """``anchor'(t)`` (m/s), each axis (0 where it holds)."""
        return np.array([0.0 if isinstance(c, float) else float(c.rate(np.array([t]))[0])
                         for c in self.anchor])

    def hand_force(self, x: np.ndarray, v: np.ndarray, t: float = 0.0) -> np.ndarray:
        """``F_hand(t)`` (N) on the TCP at ``x`` (m) moving at ``v`` (m/s), numpy's
        signals at ``t`` (s)."""
        return (self.force_at(t) + np.array(self.stiffness) * (self.anchor_at(t) - x)
                + np.array(self.damping) * (self.anchor_velocity_at(t) - v))

    def reference_on_grid(self, count: int, step: float,
                          first: int = 0) -> tuple[np.ndarray, ...]:
        """``force``, ``anchor`` and ``anchor'`` at ``t = (first + arange(count)) * step``
        (s), each (task, count): a held entry its number, a signal by
        :func:`hapticlab.signals.on_grid` (numpy's ``value``/``rate`` to the bit for a
        hold or a ramp, to round-off for a sine or a chirp; a block from ``first`` is
        the same slice of the grid from 0, to the bit: the live sim device's blocks)."""
        task = len(self.force)
        force, anchor, rate = (np.zeros((task, count)) for _ in range(3))
        for a in range(task):
            f, x = self.force[a], self.anchor[a]
            force[a] = f if isinstance(f, float) else on_grid(f, count, step, first=first)
            if isinstance(x, float):
                anchor[a] = x
            else:
                anchor[a] = on_grid(x, count, step, first=first)
                rate[a] = on_grid(x, count, step, 0.0, 1.0, first)
        return force, anchor, rate


def _value(entry, t: float) -> float:
    """A hand entry at ``t``: its number, or its signal's numpy ``value``."""
    return entry if isinstance(entry, float) else float(entry.value(np.array([t]))[0])
