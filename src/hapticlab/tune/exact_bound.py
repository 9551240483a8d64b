"""Where the exact sampled-loop bound covers a trial, and the bound itself.

:func:`hapticlab.analysis.stability.stable_max_stiffness` is exact for one loop:
a mass ``m`` (kg) with damping ``b`` (N*s/m), driven by an ideal force held by a
zero-order hold every ``T`` s, ``n`` samples late, under the law

.. math:: F_k = -K' x_{k-n} - B' \\frac{x_{k-n} - x_{k-n-1}}{T}.

An architecture of the impedance family (:mod:`hapticlab.controllers.impedance_law`)
is that loop when

* it has no current loop (``current_loop()`` is None: the voltage is ``R i_ref``),
* its law's terms are linear in ``x`` and ``v``: no Coulomb term, no force
  feed-forward, no acceleration feedback (``m_c = 0``), no user-contact spring,
  no passivity controller,
* the encoder's velocity is the plain backward difference (no
  ``velocity_filter_cutoff``: a low-pass would put its lag on every ``B'`` term),
* the device is an ideal force drive: no back-EMF (``k_e = 0``) nor its
  compensation, and an electrical time constant ``L / R`` under 1 % of ``T``
  (no current is measured, so the current sensor does not enter).

Then ``F_cmd = g_e F_e + (b_f + b_u + b_c) v``; for a wall ``F_e = -K x - B v``,
``K' = g_e K`` and ``B' = g_e B - (b_f + b_u + b_c)``, so the trial's walls of
stiffness ``K`` are stable exactly when ``g_e K < K_exact(m, b, T, B', n)``
(``v`` is the backward difference of the encoder position, as the bound assumes;
Coulomb friction and quantization only add dissipation or a bounded limit cycle
and are left out of the bound, as in ``hapticlab stability``). Every other case
is not covered, and :func:`sampled_loop_case` says why in words.
"""

from __future__ import annotations

from dataclasses import dataclass

#: the electrical time constant ``L / R`` below this share of the period counts as an
#: ideal force drive (the current settles within the tick)
IDEAL_DRIVE_SHARE = 0.01


@dataclass(frozen=True)
class SampledLoopCase:
    """A trial the exact bound covers: the loop of the module docstring."""

    mass: float  # kg
    damping: float  # N*s/m
    period: float  # s
    delay: int  # samples
    stiffness_gain: float  # g_e: K' = g_e K
    damping_shift: float  # N*s/m: B' = g_e B - damping_shift

    def max_wall_stiffness(self, wall_damping: float = 0.0):
        """The stiffest stable wall ``K`` (N/m) of damping ``wall_damping``, an Estimate."""
        from ..analysis.estimate import Estimate
        from ..analysis.stability import stable_max_stiffness

        if self.stiffness_gain <= 0.0:
            return Estimate(None, "N/m", "undecided", "the environment gain is not positive")
        virtual = self.stiffness_gain * wall_damping - self.damping_shift
        exact = stable_max_stiffness(self.mass, self.damping, self.period, virtual, self.delay)
        if exact.value is None:
            return exact
        return Estimate(exact.value / self.stiffness_gain, exact.unit, exact.relation,
                        exact.note)


def sampled_loop_case(controller) -> tuple[SampledLoopCase | None, str]:
    """The case of ``controller`` (built with the trial's parameters) and ``""``, or None
    and why the exact bound does not cover it (a clause)."""
    device = controller.device
    # the impedance law's architectures declare their terms and their current loop
    terms_of = getattr(controller, "terms", None)
    loop_of = getattr(controller, "current_loop", None)
    if terms_of is None or loop_of is None:
        return None, "its law is not the impedance law of a force drive"
    if loop_of() is not None:
        return None, "it closes a PI current loop, which the bound's ideal force drive lacks"
    t = terms_of()
    nonlinear = [name for name, on in (
        ("a Coulomb compensation", t.coulomb_compensation != 0.0),
        ("a force feed-forward", t.force_gain != 0.0),
        ("an acceleration feedback", t.motion_mass != 0.0),
        ("a user-contact spring", t.user_stiffness != 0.0),
        ("a passivity controller", t.passivity_control),
        ("a back-EMF compensation", t.back_emf_compensation != 0.0)) if on]
    if nonlinear:
        return None, f"its law has {', '.join(nonlinear)}, which the linear bound leaves out"
    motor = device.motor
    period = controller.period
    if motor.back_emf_constant != 0.0:
        return None, "the device has back-EMF, which an ideal force drive lacks"
    if motor.inductance / motor.resistance > IDEAL_DRIVE_SHARE * period:
        return None, (f"the device's electrical time constant L/R = "
                      f"{motor.inductance / motor.resistance:.3g} s is not under "
                      f"{IDEAL_DRIVE_SHARE:.0%} of the period, so the drive is not ideal")
    cutoff = device.encoder.velocity_filter_cutoff
    if cutoff > 0.0:
        # v is then a low-passed difference: B' acts through the filter's lag, another loop
        return None, (f"the encoder's velocity filter is on ({cutoff:g} rad/s), so v is "
                      "not the backward difference the bound assumes")
    return SampledLoopCase(
        mass=device.mass, damping=device.damping, period=period, delay=controller.delay,
        stiffness_gain=t.environment_gain,
        damping_shift=t.viscous_compensation + t.user_damping + t.motion_damping), ""
