"""Impedance control with positive motion feedback ``Z_c`` (thesis fig. 1.6 a).

A model of the device's own impedance, ``Z_c = m_c s^2 + b_c s``, is fed
back from the measured motion to cancel what the user would feel of it:

.. math:: F_m = F_e + m_c \\hat a + b_c \\hat v, \\qquad
          \\frac{X}{F} = \\frac{1}{Z_u + Z_m - Z_c + Z_e}

*Departure from the thesis*: its text prints the denominator as
``Z_u + Z_m + Z_e - Z_e``; substituting ``F_m = Z_c X + F_e`` into
``Z_m X = F_m + F_s``, ``F_s = F - Z_u X`` gives ``Z_u + Z_m - Z_c + Z_e``.
The acceleration ``hat a`` differences the velocity estimate through a
first-order low-pass (``acceleration_cutoff``). As the thesis warns, static
friction cannot be cancelled this way (no force without motion), and the
feedback amplifies sensor noise; cancelling more than the device has
(``Z_c > Z_m``) makes it active. Defaults: half the device's reflected mass
and damping, with the PI current loop and back-EMF compensation.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..params import param
from .current_loop_impedance import CurrentLoopParams
from .impedance_law import ImpedanceArchitecture, ImpedanceTerms


@dataclass(frozen=True)
class MotionFeedbackParams(CurrentLoopParams):
    """Current loop targets plus the ``Z_c`` model."""

    motion_mass: float | None = param("kg", "m_c; default: half the device's reflected mass",
                                      ge=0.0, optional=True, default=None,
                                      tune=lambda d: (0.0, d.mass, "linear"))
    motion_damping: float | None = param(
        "N*s/m", "b_c; default: half the device's reflected damping", ge=0.0, optional=True,
        default=None)
    acceleration_cutoff: float = param("rad/s", "low-pass on the acceleration estimate",
                                       gt=0.0, default=100.0, tune=(10.0, 1000.0, "log"))
    back_emf_compensation: float | None = param(
        "V*s/m", "k_e_hat / P; default: the device's", ge=0.0, optional=True, default=None)

    def motion_terms(self, device) -> dict:
        def pick(value, fallback):
            return fallback if value is None else value

        return {
            "motion_mass": pick(self.motion_mass, 0.5 * device.mass),
            "motion_damping": pick(self.motion_damping, 0.5 * device.damping),
            "acceleration_cutoff": self.acceleration_cutoff,
            "back_emf_compensation": pick(self.back_emf_compensation, device.emf_per_velocity),
        }


class MotionFeedbackImpedance(ImpedanceArchitecture):
    """Positive motion feedback; see the module docstring."""

    name = "motion-feedback-impedance"
    figure = "1.6 a"
    description = "positive feedback of a device model Z_c = m_c s^2 + b_c s"
    Params = MotionFeedbackParams

    def terms(self) -> ImpedanceTerms:
        return ImpedanceTerms(**self.params.motion_terms(self.device))
