"""The impedance an n-joint device renders at a posture, ``F = Z(s) X``: the law's formula.

The n-joint form of :func:`hapticlab.analysis.impedance.formula_impedance`. The device is
linearised about a held posture ``q0`` (:func:`hapticlab.controllers.task_port.
linearised_port`: ``M(q0)``, ``J(q0)``, each joint's damping, the gravity gradient and the
Jacobian's, the wall touched there and the hand), and the law declares what it adds
(:meth:`hapticlab.controllers.task_law.TaskLaw.closed_loop_impedance`): a task-space
matrix ``Z(j w)`` at each frequency, complex, N/m. Along a unit direction ``u``,
``u^T Z u`` is the force along ``u`` per displacement along ``u`` where the TCP is moved
only along ``u`` (:meth:`TaskImpedance.along`); with ``n = 1`` ``Z`` is the 1-DoF
formula's (tests/test_task_closed_loop_impedance.py checks both on every architecture
that declares one, and the PHANToM's against python-control on a state-space model
linearised in the test from the nonlinear closed loop).

Like the 1-DoF formulas it is the continuous law with its drive ideal and its sensors
exact: the sampling (hold and delay), the current loops, the sensor filters, back-EMF,
dry friction and the encoder's quantization are left out. Every result says so in its
``label``, and ``warnings`` add what each law's formula leaves out beyond that
(:meth:`~hapticlab.controllers.task_law.TaskLaw.formula_notes`: a sampled filter taken
as its continuous form, a nonlinear passivity controller).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..controllers.task_port import TaskPort, linearised_port
from ..errors import ParameterError

#: what every n-joint formula leaves out (the 1-DoF formulas leave out the same)
LABEL = ("the law's continuous closed-loop impedance F = Z(s) X at the posture, linearised "
         "about it: its drive ideal, its sensors exact; the sampling (hold and delay), the "
         "current loops, the sensor filters, back-EMF, dry friction and the encoder's "
         "quantization left out")


@dataclass(frozen=True)
class TaskImpedance:
    """``Z(j 2 pi f)`` of a law at a posture (SI units)."""

    architecture: str
    device: str
    posture_rad: np.ndarray       # q0 (n,)
    frequency_Hz: np.ndarray      # f (F,)
    impedance: np.ndarray         # Z (F, m, m), complex, N/m
    port: TaskPort
    label: str = LABEL
    warnings: tuple[str, ...] = field(default=())

    def along(self, direction) -> np.ndarray:
        """``u^T Z u`` at each frequency (complex, N/m), ``u`` the unit vector of
        ``direction`` (any non-zero task vector; one line if it is not one)."""
        u = np.asarray(direction, dtype=float).reshape(-1)
        m = self.impedance.shape[-1]
        norm = float(np.linalg.norm(u)) if u.size == m else 0.0
        if not (math.isfinite(norm) and norm > 0.0):
            raise ParameterError(f"direction = {list(np.atleast_1d(direction))!r} is not "
                                 f"allowed: must be a non-zero finite vector of {m} task axes")
        u = u / norm
        return np.einsum("a,fab,b->f", u, self.impedance, u)

    def to_json(self) -> dict:
        z = self.impedance
        return {"architecture": self.architecture, "device": self.device,
                "posture_rad": self.posture_rad.tolist(),
                "frequency_Hz": self.frequency_Hz.tolist(), "label": self.label,
                "impedance_real_N_per_m": z.real.tolist(),
                "impedance_imag_N_per_m": z.imag.tolist(),
                "warnings": list(self.warnings)}


def task_formula_impedance(law, posture, frequency_Hz, wall=None, hand_stiffness=0.0,
                           hand_damping=0.0, hand_force=None) -> TaskImpedance:
    """The formula ``Z`` of the n-joint ``law`` at ``posture`` (rad) and ``frequency_Hz``
    (positive, Hz), touching ``wall`` (a :class:`hapticlab.environment.plane.Plane`; None:
    free space) through a hand of ``hand_stiffness`` (N/m) and ``hand_damping`` (N*s/m),
    numbers or task matrices (0: a force source; with a hand ``F`` is its reference
    force and ``Z`` includes ``Z_u``); ``hand_force`` (N, one per task axis; None: zero):
    the hand's static force on the TCP at the posture, a push into the wall, which a law
    that holds it with a servo error feels (the admittance family). One line, a
    :class:`ParameterError`, for a law without a formula or a value not allowed."""
    f = np.atleast_1d(np.asarray(frequency_Hz, dtype=float))
    if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or not np.all(f > 0.0):
        raise ParameterError(f"frequency_Hz = {frequency_Hz!r} is not allowed: must be one "
                             "or more finite positive frequencies (Hz)")
    port = linearised_port(law.device, posture, wall, hand_stiffness, hand_damping,
                           hand_force)
    z = law.closed_loop_impedance(port, 2j * np.pi * f)
    if z is None:
        raise ParameterError(f"{law.name!r}: no closed-loop impedance formula for its n-joint "
                             "form: its law is not linear (the adaptive compensator) or "
                             "declares none (TaskLaw.closed_loop_impedance)")
    return TaskImpedance(architecture=law.name, device=law.device.name,
                         posture_rad=port.posture_rad, frequency_Hz=f, impedance=z,
                         port=port, warnings=tuple(law.formula_notes()))
