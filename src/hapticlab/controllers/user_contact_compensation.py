"""Friction, back-EMF and user-contact compensation (thesis figs. 1.17, 1.18).

As :mod:`friction_compensation`, plus the thesis's "user contact model"
(fig. 1.18), the spring-damper ``F_u = b_u xdot + k_u dx`` of section 1.5,
fed forward so that the hand's own contact impedance is cancelled from what
the user feels:

.. math:: F_{cmd} = F_e + \\hat b\\,\\hat v + \\hat F_c\\,\\mathrm{sat}(\\hat v/v_b)
                    + \\hat k_u (\\hat x - x_0) + \\hat b_u \\hat v

with ``x_0`` the position where the hand took the handle (the first
sample). Closed-loop impedance:

.. math:: \\frac{X}{F} = \\frac{1}{(Z_u - \\hat Z_u) + (Z_m - \\hat b s) + Z_e}

Our reading: the thesis shows the block without its equations; this is the
form in which a contact model can be "compensated". Defaults: damping only
(``b_u = 10`` N*s/m, the order of a relaxed grasp, Hogan 1989), no stiffness,
since a positive position feedback ``k_u`` makes the device drift off when
the hand lets go.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..params import param
from .friction_compensation import FrictionCompensationParams
from .impedance_law import ImpedanceArchitecture, ImpedanceTerms


@dataclass(frozen=True)
class UserContactCompensationParams(FrictionCompensationParams):
    """Friction compensation plus the user's contact model."""

    user_stiffness: float = param("N/m", "k_u of the hand's contact model", ge=0.0,
                                  default=0.0, tune=(0.0, 1.0e5, "linear"))
    user_damping: float = param("N*s/m", "b_u of the hand's contact model", ge=0.0,
                                default=10.0, tune=(0.0, 500.0, "linear"))

    def user_terms(self, device) -> dict:
        return {**self.friction_terms(device), "user_stiffness": self.user_stiffness,
                "user_damping": self.user_damping}


class UserContactCompensatedImpedance(ImpedanceArchitecture):
    """Friction, back-EMF and user-contact compensation; see the module docstring."""

    name = "user-contact-compensated-impedance"
    figure = "1.17, 1.18"
    description = "friction and back-EMF compensation plus the hand's contact model fed forward"
    Params = UserContactCompensationParams

    def terms(self) -> ImpedanceTerms:
        return ImpedanceTerms(**self.params.user_terms(self.device))
