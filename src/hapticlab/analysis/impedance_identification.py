"""``F/X`` identified from the engine with a periodic force multisine, with its checks.

A periodic force (:class:`hapticlab.signals.Multisine`, ``count`` lines from
``low`` to ``high`` Hz, period ``record``) drives the TCP; with a wall in the
controller's environment a constant push of three times the multisine's peak
holds the TCP in it. The engine runs ``settle`` (a whole number of records) and
then two more records. The discrete Fourier transforms of force and position
over the last record, at the lines, give ``F/X`` without leakage, *if* the loop
has reached its periodic steady state and is linear. Three measurements on the
same run say whether it is:

* **convergence**: the last two records' ``X`` at the lines agree within the
  tolerance (a decaying transient, or a growing response, makes them differ;
  ``growth`` is the ratio of their RMS positions, above 1.5 a growing response);
* **harmonic distortion**: the RMS of ``X`` at the bins the multisine does not
  excite (up to twice its top line), over the RMS at its lines. A linear loop in
  periodic steady state puts nothing there (Pintelon and Schoukens, *System
  Identification: A Frequency Domain Approach*, 2012, ch. 3: odd/even
  non-excited lines detect nonlinear distortion);
* **limits**: the fraction of the last two records with the amplifier saturated,
  the current limited, or the TCP out of the wall's contact.

With a hand (a grasp of stiffness ``k_u`` and damping ``b_u``, as a scenario's
``[operator]`` holds the handle) the multisine is the hand's reference force
``F_ref`` (:mod:`hapticlab.operator`: ``F_u = F_ref - k_u x - b_u v`` on the TCP),
and the ratio is ``F_ref/X = Z_u + Z``, as the formula with ``Z_u`` has it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..engine import Simulation, simulate
from ..errors import ParameterError
from ..operator import ForceOperator, TaskSpaceHand
from ..signals import Multisine


@dataclass(frozen=True)
class Identification:
    """One identification run (see the module docstring); arrays over the lines."""

    frequency_Hz: np.ndarray
    impedance: np.ndarray            # F/X over the last record, N/m
    previous_impedance: np.ndarray   # over the record before it
    record_s: float
    settle_s: float
    saturated_fraction: float        # over the last two records
    current_limited_fraction: float
    out_of_contact_fraction: float
    harmonic_distortion: float
    growth: float

    @property
    def duration_s(self) -> float:
        return self.settle_s + 2 * self.record_s

    @property
    def record_change(self) -> float:
        """``max |Z_last - Z_prev| / |Z_last|`` over the lines."""
        z, p = self.impedance, self.previous_impedance
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.abs(z - p) / np.abs(z)
        return float(np.max(r)) if np.all(np.isfinite(r)) else float("inf")


@dataclass(frozen=True)
class GraspedForce:
    """A hand holding the handle through a spring-damper (``stiffness`` N/m, ``damping``
    N*s/m) whose reference force ``F_ref`` is the signal ``force`` (N): the engine's
    operator interface (:mod:`hapticlab.operator`) for a multisine through a grasp."""

    force: Any
    stiffness: float = 0.0
    damping: float = 0.0

    kind = "hand"

    def reference_force(self, t: np.ndarray) -> np.ndarray:
        return self.force.value(t)

    def reference_force_on_grid(self, count: int, step: float, first: int = 0) -> np.ndarray:
        return self.force.value((first + np.arange(count)) * step)

    def hand_position(self, t: np.ndarray) -> np.ndarray:
        return np.full(np.shape(t), np.nan)  # only the force through the grasp is given

    def hand_position_on_grid(self, count: int, step: float) -> np.ndarray:
        return np.full(count, np.nan)

    def task_hand(self) -> TaskSpaceHand:
        """This grasp as the engine's one-axis hand: ``F = F_ref - k x - b v`` is
        ``force + K (anchor - x) + B (anchor' - v)`` with the anchor held at 0
        (:func:`hapticlab.engine.articulated_hand.task_hand`)."""
        return TaskSpaceHand(force=(self.force,), anchor=(0.0,),
                             stiffness=(float(self.stiffness),), damping=(float(self.damping),))


def operating_point(controller, amplitude: float | None, count: int,
                    hand_stiffness: float = 0.0) -> tuple[float, float, float]:
    """``(amplitude, push, start)``: the multisine's amplitude per line (N; default the
    stall force over ``4 count``), the constant push into the wall (N, signed along +x;
    0 in free space) and the TCP's start (m, where the wall alone would hold it). With
    a hand of stiffness ``hand_stiffness`` (N/m) the push is its reference force
    ``F_ref``, which also carries the grasp's own spring at the start, ``k_u x``."""
    d = controller.device
    amp = d.stall_force / (4.0 * count) if amplitude is None else amplitude
    walls = controller.environment.walls
    if not walls:
        return amp, 0.0, 0.0
    w = walls[0]
    stop = d.end_stops.upper_end_stop if w.side > 0 else d.end_stops.lower_end_stop
    room = w.side * (stop - w.position)  # from the wall's surface to the end stop behind it
    if not room > 0.0:
        raise ParameterError(
            f"the wall at {w.position:g} m lies at or beyond the device's end stop at "
            f"{stop:g} m: the TCP cannot reach into it")
    push = 3.0 * amp * count
    if push / w.stiffness > 0.5 * room:
        # a soft wall: push only as deep as halfway to the end stop, and scale the
        # multisine with it (its peak stays a third of the push: the TCP never leaves)
        push = 0.5 * room * w.stiffness
        amp = push / (3.0 * count)
    start = w.position + w.side * push / w.stiffness
    return amp, w.side * push + hand_stiffness * start, start


def identify_impedance(controller, amplitude: float | None = None, low: float = 0.5,
                       high: float = 10.0, record: float = 10.0, count: int = 24,
                       settle: float = 10.0, hand_stiffness: float = 0.0,
                       hand_damping: float = 0.0) -> Identification:
    """Run the multisine for ``settle`` (rounded up to whole records, at least one) and
    two records more; ``amplitude`` N per line (see :func:`operating_point`); through a
    hand of ``hand_stiffness`` and ``hand_damping`` where they are not 0 (module
    docstring)."""
    d = controller.device
    amp, push, start = operating_point(controller, amplitude, count, hand_stiffness)
    walls = controller.environment.walls
    excitation = Multisine(amp, low, high, count, record, offset=push)
    n_settle = max(1, int(np.ceil(settle / record - 1e-9)))
    grasped = hand_stiffness != 0.0 or hand_damping != 0.0
    operator = GraspedForce(excitation, hand_stiffness, hand_damping) if grasped else \
        ForceOperator(excitation)
    res = simulate(d, controller, operator, Simulation(duration=(n_settle + 2) * record,
                                                       initial_position=start))
    n = int(round(record / controller.period))
    x_all = res["position_m"]
    # the reference force at the ticks: the hand's force on the TCP plus the grasp's own
    f_all = res["hand_force_N"] + hand_stiffness * x_all + hand_damping * res["velocity_m_per_s"]
    lines = np.round(excitation.frequencies() * record).astype(int)

    def spectra(seg):
        f, x = f_all[seg], x_all[seg]
        return np.fft.rfft(f), np.fft.rfft(x - np.mean(x))

    F1, X1 = spectra(slice(-n, None))
    F0, X0 = spectra(slice(-2 * n, -n))
    with np.errstate(divide="ignore", invalid="ignore"):
        z_last, z_prev = F1[lines] / X1[lines], F0[lines] / X0[lines]
    top = min(X1.size, 2 * int(lines.max()) + 1)
    others = np.setdiff1d(np.arange(1, top), lines)
    excited = np.sqrt(np.mean(np.abs(X1[lines]) ** 2))
    distortion = float(np.sqrt(np.mean(np.abs(X1[others]) ** 2)) / excited) \
        if excited > 0 else float("inf")
    x1, x0 = x_all[-n:], x_all[-2 * n:-n]
    rms1, rms0 = np.std(x1), np.std(x0)
    growth = float(rms1 / rms0) if rms0 > 0 else float("inf")
    tail = slice(-2 * n, None)
    if walls:
        w = walls[0]
        out_of_contact = float(np.mean(w.side * (x_all[tail] - w.position) <= 0.0))
    else:
        out_of_contact = 0.0
    return Identification(
        frequency_Hz=lines / record, impedance=z_last, previous_impedance=z_prev,
        record_s=float(record), settle_s=float(n_settle * record),
        saturated_fraction=float(np.mean(res["saturated"][tail])),
        current_limited_fraction=float(np.mean(res["current_limited"][tail])),
        out_of_contact_fraction=out_of_contact, harmonic_distortion=distortion,
        growth=growth)
