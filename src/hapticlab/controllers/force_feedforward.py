"""Impedance control with force feed-forward (thesis fig. 1.5 a and b; Hogan).

With the force sensor reading ``F_s`` (the hand's force on the TCP) and gain
``K``, the motor force is, in the two forms of the thesis:

.. math::

    \\text{(a)}\\quad F_m = K F_s + (1 + K) F_e, \\qquad
    \\frac{X}{F} = \\frac{1}{Z_u + \\frac{Z_m}{1+K} + Z_e}

    \\text{(b)}\\quad F_m = K (F_s + F_e), \\qquad
    \\frac{X}{F} = \\frac{1}{Z_u + \\frac{Z_m}{1+K} + \\frac{K}{1+K} Z_e}

(``F_e = -Z_e X`` is the environment's force on the TCP.) Derivation: the
device obeys ``Z_m X = F_m + F_s`` and the hand ``F_s = F - Z_u X``;
substituting (a) gives ``(1 + K) F_s = (Z_m + (1+K) Z_e) X``, (b) gives
``(1 + K) F_s = (Z_m + K Z_e) X``. Both agree with the thesis. The device's
impedance is divided by ``1 + K``; form (b) also divides the rendered wall
(its static stiffness is ``K/(1+K) k_e``). The force-sensor filter sits
inside this loop, which is what limits ``K`` (the thesis: "the force sensor
causes some stability issues"). Built on the PI current loop with back-EMF
compensation, without friction compensation, so that the feed-forward alone
is measured.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ParameterError
from ..params import param
from .current_loop_impedance import CurrentLoopParams
from .impedance_law import ImpedanceArchitecture, ImpedanceTerms


@dataclass(frozen=True)
class ForceFeedforwardParams(CurrentLoopParams):
    """Current loop targets plus the feed-forward gain and form."""

    gain: float = param("1", "K, force feed-forward gain", ge=0.0, default=2.0,
                       tune=(0.0, 10.0, "linear"))
    variant: str = "a"
    back_emf_compensation: float | None = param(
        "V*s/m", "k_e_hat / P; default: the device's", ge=0.0, optional=True, default=None)

    def _check(self) -> None:
        super()._check()
        if self.variant not in ("a", "b"):
            raise ParameterError(
                f"variant = {self.variant!r} is not allowed: must be one of a, b (fig. 1.5)")

    def feedforward_terms(self, device) -> dict:
        k = self.gain
        emf = device.emf_per_velocity if self.back_emf_compensation is None else (
            self.back_emf_compensation)
        env_gain = 1.0 + k if self.variant == "a" else k
        return {"environment_gain": env_gain, "force_gain": k, "back_emf_compensation": emf}


class ForceFeedforwardImpedance(ImpedanceArchitecture):
    """Force feed-forward impedance control; see the module docstring."""

    name = "force-feedforward-impedance"
    figure = "1.5 a, b"
    description = "force-sensor feed-forward K F_s divides the device's impedance by 1 + K"
    Params = ForceFeedforwardParams
    needs_force_sensor = True

    def terms(self) -> ImpedanceTerms:
        return ImpedanceTerms(**self.params.feedforward_terms(self.device))
