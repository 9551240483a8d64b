"""Optimal control: an LQR servo for the admittance family (thesis section 1.2).

The HapticMaster-style admittance of :mod:`hapticmaster_admittance` with its
servo gains chosen by a linear-quadratic regulator instead of by pole
placement. With the device model fed forward (``m_hat a_v + b_hat v_v``), the
tracking error ``e = x_v - x`` of the reflected mass-damper obeys

.. math:: m \\ddot e + b \\dot e = -F_{fb}, \\qquad
          z = [e, \\dot e], \\quad \\dot z = A z + B F_{fb}

    A = \\begin{bmatrix} 0 & 1 \\\\ 0 & -b/m \\end{bmatrix}, \\quad
    B = \\begin{bmatrix} 0 \\\\ -1/m \\end{bmatrix}

and ``F_fb = -K z = K_p e + K_d e'`` minimizes
``J = int (q_e e^2 + q_v e'^2 + r F_fb^2) dt``. python-control's ``lqr``
solves the Riccati equation; the gains are the continuous-time optimum, run at
the sample rate (the loop's bandwidth is far below it). Weights are
parameters: ``position_weight`` ``q_e`` (1/m^2), ``velocity_weight`` ``q_v``
(s^2/m^2), ``force_weight`` ``r`` (1/N^2). With ``q_v = 0`` the optimum has
``K_p = sqrt(q_e / r)`` and ``K_d = sqrt(b^2 + 2 m K_p) - b``; the defaults,
``q_e = 1e8``, ``r = 1e-4``, give ``K_p = 1e6`` N/m, the pole-placement
design's stiffness on the thesis device, with the damping the optimum picks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..params import param
from .admittance_law import AdmittanceArchitecture, AdmittanceParams, ServoTerms

if TYPE_CHECKING:  # python-control is imported where used: the live loop never needs it
    pass


@dataclass(frozen=True)
class LqrAdmittanceParams(AdmittanceParams):
    """The admittance's virtual model and drive, plus the LQR weights."""

    position_weight: float = param("1/m^2", "q_e, weight on the position error", gt=0.0,
                                   default=1.0e8, tune=(1.0e4, 1.0e12, "log"))
    velocity_weight: float = param("s^2/m^2", "q_v, weight on the velocity error", ge=0.0,
                                   default=0.0)
    force_weight: float = param("1/N^2", "r, weight on the feedback force", gt=0.0,
                                default=1.0e-4, tune=(1.0e-8, 1.0, "log"))


def lqr_servo_design(mass: float, damping: float, params: LqrAdmittanceParams):
    """``(K_p, K_d, closed_loop_poles)`` of the LQR servo for the reflected mass-damper."""
    import control as ct
    A = np.array([[0.0, 1.0], [0.0, -damping / mass]])
    B = np.array([[0.0], [-1.0 / mass]])
    Q = np.diag([params.position_weight, params.velocity_weight])
    K, _, poles = ct.lqr(A, B, Q, np.array([[params.force_weight]]))
    # F_fb = -K z with B negative: K = [-K_p, -K_d]
    return -float(K[0, 0]), -float(K[0, 1]), np.asarray(poles)


class LqrAdmittance(AdmittanceArchitecture):
    """Admittance with an LQR servo; see the module docstring."""

    name = "lqr-admittance"
    family = "optimal"
    figure = "1.9 with an LQR servo (section 1.2, optimal control)"
    description = "HapticMaster-style admittance whose servo gains come from an LQR design"
    Params = LqrAdmittanceParams

    def terms(self) -> ServoTerms:
        d = self.device
        kp, kd, self.closed_loop_poles = lqr_servo_design(d.mass, d.damping, self.params)
        return ServoTerms(position_gain=kp, velocity_gain=kd, feedforward_mass=d.mass,
                          feedforward_damping=d.damping,
                          gravity_compensation=-d.gravity_force)
