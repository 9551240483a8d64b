"""Hybrid impedance control: motion feedback plus force feed-forward (thesis fig. 1.6 b).

The ViSHARD form (thesis section 1.2, after Buss): ``Z_c`` subtracts from the
device's impedance, the force feed-forward divides what is left, and a model
feed-forward compensates gravity and friction:

.. math::

    F_m = K F_s + (1 + K) F_e + Z_c X + \\hat F_g + \\hat F_f(\\hat v),
    \\qquad \\frac{X}{F} = \\frac{1}{Z_u + \\frac{Z_m - Z_c}{1 + K} + Z_e}

(derived as in :mod:`force_feedforward`: ``(1 + K) F_s = (Z_m - Z_c + (1+K)
Z_e) X`` once gravity and friction are cancelled; the thesis agrees).
Defaults: ``K = 1``, ``Z_c`` half the device's mass and damping, the
device's own gravity, Coulomb friction and back-EMF for the model terms.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..params import param
from .impedance_law import ImpedanceArchitecture, ImpedanceTerms
from .motion_feedback import MotionFeedbackParams


@dataclass(frozen=True)
class HybridParams(MotionFeedbackParams):
    """Motion feedback plus force feed-forward plus model feed-forward."""

    gain: float = param("1", "K, force feed-forward gain", ge=0.0, default=1.0,
                       tune=(0.0, 10.0, "linear"))
    coulomb_compensation: float | None = param(
        "N", "F_c_hat; default: the device's Coulomb friction", ge=0.0, optional=True,
        default=None)
    velocity_band: float = param("m/s", "width of the softened sign of the Coulomb term",
                                 gt=0.0, default=5e-3)
    gravity_compensation: float | None = param(
        "N", "force fed forward along +x; default: the device's M g sin(alpha)",
        optional=True, default=None)


class HybridImpedance(ImpedanceArchitecture):
    """Hybrid compensation; see the module docstring."""

    name = "hybrid-impedance"
    figure = "1.6 b, 1.7"
    description = "motion feedback Z_c plus force feed-forward K, gravity and friction models"
    Params = HybridParams
    needs_force_sensor = True

    def terms(self) -> ImpedanceTerms:
        p, d = self.params, self.device
        return ImpedanceTerms(
            **p.motion_terms(d),
            environment_gain=1.0 + p.gain,  # fig. 1.5a's form: F_m = K F_s + (1 + K) F_e
            force_gain=p.gain,
            coulomb_compensation=(d.friction.coulomb_friction if p.coulomb_compensation is None
                                  else p.coulomb_compensation),
            velocity_band=p.velocity_band,
            gravity_compensation=(-d.gravity_force if p.gravity_compensation is None
                                  else p.gravity_compensation),
        )
