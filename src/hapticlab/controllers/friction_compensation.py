"""Closed-loop impedance with friction and back-EMF compensation (thesis figs. 1.15, 1.16).

Control law: the PI current loop renders

.. math:: F_{cmd} = F_e + \\hat b\\,\\hat v + \\hat F_c\\,\\mathrm{sat}(\\hat v / v_b),
          \\qquad u = u_{PI} + \\frac{\\hat k_e}{P}\\,\\hat v

the friction model (``hat b``, ``hat F_c``) and the back-EMF model being
parameters that may differ from the plant's (left out, they are the
device's own Coulomb friction and back-EMF, and 90% of its damping). Closed-loop impedance (thesis
section 1.2 with the compensation subtracted from the device's):

.. math:: \\frac{X}{F} = \\frac{1}{Z_u + (Z_m - \\hat b s) + Z_e}

Caution, from the model rather than the thesis: the viscous damping that
this cancels is what lets a sampled wall be passive (Colgate and Schenkel
1997: ``b > K T / 2``); cancelling all of it leaves a stiff wall nothing
to dissipate with, hence the 90% default.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..params import param
from .current_loop_impedance import CurrentLoopParams
from .impedance_law import ImpedanceArchitecture, ImpedanceTerms

#: share of the device's damping compensated by default: leaving 10% keeps
#: ``b - b_hat > K T / 2`` (Colgate and Schenkel 1997) for the thesis's 1e6 N/m
#: wall at 1 kHz on the thesis device (1462 > 500 N*s/m)
DEFAULT_VISCOUS_SHARE = 0.9


@dataclass(frozen=True)
class FrictionCompensationParams(CurrentLoopParams):
    """Current loop targets plus the compensator's friction and back-EMF model."""

    viscous_compensation: float | None = param(
        "N*s/m", "b_hat; default: 90% of the device's reflected damping", ge=0.0,
        optional=True, default=None, tune=lambda d: (0.0, 1.5 * d.damping, "linear"))
    coulomb_compensation: float | None = param(
        "N", "F_c_hat; default: the device's Coulomb friction", ge=0.0, optional=True,
        default=None,
        tune=lambda d: (0.0, max(3.0 * d.friction.coulomb_friction, 1.0), "linear"))
    velocity_band: float = param("m/s", "width of the softened sign of the Coulomb term",
                                 gt=0.0, default=5e-3, tune=(1e-4, 0.05, "log"))
    back_emf_compensation: float | None = param(
        "V*s/m", "k_e_hat / P; default: the device's", ge=0.0, optional=True, default=None)

    def friction_terms(self, device) -> dict:
        """The friction and back-EMF terms of the general law, defaults resolved."""
        def pick(value, fallback):
            return fallback if value is None else value

        return {
            "viscous_compensation": pick(self.viscous_compensation,
                                         DEFAULT_VISCOUS_SHARE * device.damping),
            "coulomb_compensation": pick(self.coulomb_compensation,
                                         device.friction.coulomb_friction),
            "velocity_band": self.velocity_band,
            "back_emf_compensation": pick(self.back_emf_compensation, device.emf_per_velocity),
        }


class FrictionCompensatedImpedance(ImpedanceArchitecture):
    """Friction and back-EMF compensation; see the module docstring."""

    name = "friction-compensated-impedance"
    figure = "1.15, 1.16"
    description = "PI current loop plus model-based friction and back-EMF compensation"
    Params = FrictionCompensationParams

    def terms(self) -> ImpedanceTerms:
        return ImpedanceTerms(**self.params.friction_terms(self.device))
