"""How stiff a sampled virtual wall can be: four answers that check each other.

The device is reduced to a mass ``m`` (kg) with physical damping ``b``
(N*s/m); the wall is a spring ``K`` (N/m) with virtual damping ``B`` (N*s/m,
either sign: a negative ``B`` cancels some of the device's own damping)
acting on the backward-difference velocity, sampled every ``T`` seconds,
held by a zero-order hold, with ``n`` samples of computation delay:

.. math:: F_k = -K x_{k-n} - B \\frac{x_{k-n} - x_{k-n-1}}{T},
          \\qquad H(z) = \\Big(K + B \\frac{1 - z^{-1}}{T}\\Big) z^{-n}

1. :func:`passive_max_stiffness`: the passivity condition of Colgate and
   Schenkel ("Passivity of a class of sampled-data systems: application to
   haptic interfaces", J. Robotic Systems 14(1), 1997, eq. 20) itself,

   .. math:: b > \\frac{T}{2 (1 - \\cos \\omega T)}
             \\,\\mathrm{Re}\\{(1 - e^{-j \\omega T}) H(e^{j \\omega T})\\}
             \\quad \\text{for } 0 \\le \\omega \\le \\pi / T,

   evaluated for any delay and either sign of ``B``. With ``theta = w T`` and
   ``1 - e^{-j theta} = 2 j sin(theta/2) e^{-j theta/2}`` the right side is
   exactly (our derivation; the identities are checked in the tests against
   the complex form evaluated directly)

   .. math:: \\frac{K T}{2} D_n(\\theta) - B \\cos((n + 1) \\theta),
             \\qquad D_n(\\theta) = \\frac{\\sin((n + \\tfrac12)\\theta)}
             {\\sin(\\theta / 2)} = 1 + 2 \\sum_{k=1}^{n} \\cos k\\theta,

   linear in ``K`` at each ``theta``, so the passive stiffnesses are an
   interval and its top is a one-dimensional minimization (a dense grid in
   ``theta``, refined by a bounded scalar search). Its two ends give the linear
   forms: at ``theta -> 0`` ``D_n -> 2 n + 1`` and ``cos -> 1``, so
   ``b > K T (n + 1/2) - B``, the low-frequency limit (the linear passivity
   condition of Hulin, Albu-Schaeffer and Hirzinger, "Passivity and stability
   boundaries for haptic systems with time delay", IEEE TCST 22(4), 2014); at
   ``theta = pi`` ``D_n = (-1)^n`` and ``cos((n + 1) pi) = (-1)^(n + 1)``, so for even
   ``n`` ``b > K T / 2 + B`` (for odd ``n`` a lower bound on ``K`` only). The
   ``|B|`` of Colgate and Schenkel's ``b > K T / 2 + |B|`` (``n = 0``) is the two ends
   together: ``-B`` binds at ``theta -> 0`` when ``B < 0``, ``+B`` at ``theta = pi``
   when ``B > 0``. :func:`linear_form_max_stiffness` gives the low-frequency form,
   ``(b + B) / (T (n + 1/2))``, as a labelled extra: the condition over every
   frequency can only lower it, so it is an upper estimate of the passive bound,
   equal to it where ``B <= 0`` (``D_n`` and ``-B cos((n + 1) theta)`` both peak at
   ``theta = 0``) and above it otherwise (for ``m = 1, b = 1, B = 0.5, T = 1 ms,
   n = 1``: 1000 against 732 N/m).
2. :func:`stable_max_stiffness`: the exact stability boundary of the sampled
   linear loop: the plant ``1/(m s^2 + b s)`` discretized exactly with its ZOH
   (python-control), the loop closed with the delayed wall as a shift register
   (:func:`loop_matrix`), the largest ``K`` with every pole inside the unit
   circle (bisection on ``K``, each step deciding by the loop's eigenvalues).
3. :func:`quantization_max_stiffness`: with Coulomb friction ``F_c`` and an
   encoder of resolution ``dx``, passivity also requires ``K < 2 F_c / dx``
   (Abbott and Okamura, "Effects of position quantization and sampling rate
   on virtual-wall passivity", IEEE Trans. Robotics 21(5), 2005).
4. :func:`simulated_max_stiffness`: bisection on ``K`` with the engine, on the
   device reduced to ``m`` and ``b`` with an ideal force drive
   (:func:`reduced_device`), plus Coulomb friction and encoder quantization
   when given. The wall is rendered as a bilateral spring-damper
   (``F = -K x - B v`` on both sides of its surface), so that the run is the
   linear loop whose poles the exact bound places, and instability is judged as
   the exact bound defines it: the deviation from equilibrium grows. A run
   starts at rest half again as deep as its equilibrium under a constant push
   (:func:`run_set_up`: large enough to overcome friction tenfold and to sit a
   hundred counts deep) and is judged unstable when the peak deviation over its
   last quarter exceeds that over its second quarter (by more than two encoder
   counts: a bounded limit cycle of a few counts, which passivity analysis
   counts as active, is not an instability by this test), or when the law's
   current reaches its limit (a runaway held there). Leaving the wall, which a
   stable but non-passive loop does when it overshoots by more than its initial
   deviation, is reported apart (``leaves_wall_above`` of
   :func:`simulated_bounds`: where the run crosses ``x = 0``, a unilateral
   wall would have let go; up to that crossing the two runs are one).
   *Departure from the earlier hapticlab*, which judged a unilateral wall and
   read leaving it as instability: 206 against an exact 241 N/m for
   ``m = 0.05, b = 25, T = 0.1, B = 5, n = 1``. A run's length comes from the
   linear loop's poles at its ``K`` (:func:`run_ticks`), capped at
   :data:`MAX_RUN_TICKS`; where the cap binds, a warning says how close to the
   boundary the runs still resolve growth.
Every bound is an :class:`~hapticlab.analysis.estimate.Estimate`: a search
that ends at the top of its range says "at least", one whose lowest try is
already unstable says "below". :func:`wall_bounds` gathers them with the
``warnings`` of ``hapticlab stability``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..params import check_number
from .estimate import Estimate

_POS = {"gt": 0.0}
#: N/m: the exact bound's search stops here ("at least")
STIFFNESS_CEILING = 1e15
#: ticks: the longest run of the simulated bound
MAX_RUN_TICKS = 200_000
UNIT = "N/m"


def _check(mass, damping, period, virtual_damping, delay):
    check_number("mass", mass, {**_POS, "unit": "kg"})
    check_number("damping", damping, {"ge": 0.0, "unit": "N*s/m"})
    check_number("period", period, {**_POS, "unit": "s"})
    check_number("virtual_damping", virtual_damping, {"unit": "N*s/m"})
    if isinstance(delay, bool) or not isinstance(delay, int | float) or delay != int(delay) \
            or not 0 <= delay <= 10_000:
        raise ParameterError(f"delay = {delay!r} is not allowed: must be a whole number from 0 "
                             "to 10000 (samples)")
    return int(delay)


# -- 1. passivity ----------------------------------------------------------------
def _dirichlet(theta: np.ndarray, n: int) -> np.ndarray:
    """``D_n(theta) = sin((n + 1/2) theta) / sin(theta / 2)``, ``2 n + 1`` at 0."""
    theta = np.asarray(theta, dtype=float)
    half = np.sin(0.5 * theta)
    safe = np.where(np.abs(half) < 1e-12, 1.0, half)
    return np.where(np.abs(half) < 1e-12, 2.0 * n + 1.0, np.sin((n + 0.5) * theta) / safe)


def _stiffness_limits(theta, damping, period, virtual_damping, n):
    """At each ``theta``: the condition ``(K T / 2) D - B cos((n+1) theta) < b`` as
    ``K < hi`` (where ``D > 0``) or ``K > lo`` (where ``D < 0``)."""
    d = _dirichlet(theta, n)
    room = damping + virtual_damping * np.cos((n + 1) * theta)  # b + B cos((n+1) theta)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = 2.0 * room / (period * d)
    return d, room, k


def passive_max_stiffness(mass: float, damping: float, period: float,
                          virtual_damping: float = 0.0, delay: int = 0) -> Estimate:
    """The largest ``K`` (N/m) satisfying the Colgate-Schenkel condition (module
    docstring, item 1), to a relative 1e-9. ``mass`` does not enter the condition; it is
    checked for symmetry with the other bounds. The value is 0 (exact, with a note)
    when no stiffness is passive."""
    n = _check(mass, damping, period, virtual_damping, delay)
    from scipy.optimize import minimize_scalar

    count = max(20_001, 400 * (n + 1) + 1)
    theta = np.linspace(0.0, math.pi, count)
    d, room, k = _stiffness_limits(theta, damping, period, virtual_damping, n)
    tiny = 1e-12 * (2 * n + 1)
    if np.any((np.abs(d) <= tiny) & (room <= 0.0)):
        return Estimate(0.0, UNIT, "=", "no stiffness is passive: the virtual damping B gives "
                        "out energy where the spring's term vanishes (|B| >= b)")
    upper = np.where(d > tiny, k, np.inf)
    lower = np.where(d < -tiny, k, -np.inf)
    i = int(np.argmin(upper))
    k_hi = float(upper[i])
    # refine the grid's minimum by a bounded scalar search between its neighbours

    def f(t):
        dd, _, kk = _stiffness_limits(np.array([t]), damping, period, virtual_damping, n)
        return float(kk[0]) if dd[0] > tiny else math.inf

    best = minimize_scalar(f, bounds=(theta[max(i - 1, 0)], theta[min(i + 1, count - 1)]),
                           method="bounded", options={"xatol": 1e-14 * math.pi})
    k_hi = min(k_hi, float(best.fun))
    k_lo = max(0.0, float(np.max(lower)))
    if k_hi <= 0.0 or k_hi < k_lo:
        return Estimate(0.0, UNIT, "=", "no stiffness is passive: |B| >= b, or the delay "
                        "leaves no passive interval")
    note = "" if k_lo == 0.0 else (f"passive only for K between {k_lo:.6g} and {k_hi:.6g} N/m")
    return Estimate(k_hi, UNIT, "=", note)


#: where the low-frequency linear form comes from
LINEAR_FORM_SOURCE = ("Hulin, Albu-Schaeffer and Hirzinger, 'Passivity and stability boundaries "
                      "for haptic systems with time delay', IEEE TCST 22(4), 2014")


def linear_form_max_stiffness(mass: float, damping: float, period: float,
                              virtual_damping: float = 0.0, delay: int = 0) -> float:
    """``max(0, (b + B) / (T (n + 1/2)))`` (N/m): the largest ``K`` of the linear form
    ``b > K T (n + 1/2) - B`` (:data:`LINEAR_FORM_SOURCE`), the ``theta -> 0`` limit of
    the Colgate-Schenkel condition (module docstring, item 1). Not a bound: it is at or
    above :func:`passive_max_stiffness`, equal to it where ``B <= 0``."""
    n = _check(mass, damping, period, virtual_damping, delay)
    return max(0.0, (damping + virtual_damping) / (period * (n + 0.5)))


def linear_form(mass: float, damping: float, period: float, virtual_damping: float = 0.0,
                delay: int = 0) -> dict[str, Any]:
    """:func:`linear_form_max_stiffness` as a labelled extra of ``hapticlab stability``:
    ``value``, ``unit``, ``rule``, ``source`` and what it is (``note``)."""
    n = _check(mass, damping, period, virtual_damping, delay)
    return {"value": linear_form_max_stiffness(mass, damping, period, virtual_damping, n),
            "unit": UNIT, "rule": f"b > K T ({n} + 1/2) - B", "source": LINEAR_FORM_SOURCE,
            "note": "the literature's linear form, the low-frequency limit of the "
                    "Colgate-Schenkel condition; not a bound: the condition at every "
                    "frequency (passive_max_stiffness) lies at or below it, equal where "
                    "B <= 0"}


# -- 3. quantization -------------------------------------------------------------
def quantization_max_stiffness(coulomb: float, resolution: float) -> Estimate:
    """``2 F_c / dx`` (N/m), Abbott and Okamura 2005."""
    check_number("coulomb", coulomb, {"ge": 0.0, "unit": "N"})
    check_number("resolution", resolution, {"gt": 0.0, "unit": "m"})
    return Estimate(2.0 * coulomb / resolution, UNIT)


# -- 2. the exact sampled loop ---------------------------------------------------
#: delays (samples) beyond which the exact bound is not computed: the loop matrix is
#: ``n + 3`` square and the bisection takes some forty eigenvalue problems
MAX_EXACT_DELAY = 300


def _sampled_plant(mass, damping, period):
    """``(Phi, Gamma)`` of ``[x, v]_(k+1) = Phi [x, v]_k + Gamma F_k``: the plant
    ``m x'' + b x' = F`` under a zero-order hold (python-control)."""
    import warnings

    # imported here: python-control and scipy.signal cost ~1 s of CPU to import, which
    # the live view's first scene paid for bounds that never reach this function
    import control as ct

    sys = ct.ss([[0.0, 1.0], [0.0, -damping / mass]], [[0.0], [1.0 / mass]], [[1.0, 0.0]],
                [[0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = ct.sample_system(sys, period, method="zoh")
    phi, gamma = np.asarray(d.A, dtype=float), np.asarray(d.B, dtype=float)[:, 0]
    if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(gamma))):
        raise ParameterError(
            f"mass = {mass!r}, damping = {damping!r}, period = {period!r} are not allowed "
            "together: the sampled plant is not finite (damping * period / mass is too large)")
    return phi, gamma


def loop_matrix(mass, damping, period, stiffness, virtual_damping=0.0, delay=0) -> np.ndarray:
    """The closed loop's state matrix: the sampled plant and a shift register of the
    ``n + 1`` past positions the delayed wall reads,
    ``F_k = -K x_(k-n) - B (x_(k-n) - x_(k-n-1)) / T``. Its eigenvalues are the loop's
    poles; unlike the roots of the characteristic polynomial (of degree ``n + 2``) they
    stay accurate for long delays."""
    n = _check(mass, damping, period, virtual_damping, delay)
    phi, gamma = _sampled_plant(mass, damping, period)
    return _assembled_loop(phi, gamma, period, stiffness, virtual_damping, n)


def _assembled_loop(phi, gamma, period, stiffness, virtual_damping, n) -> np.ndarray:
    """:func:`loop_matrix` from the sampled plant ``(Phi, Gamma)`` (which does not depend
    on the wall, so a bisection on ``K`` samples it once)."""
    size = 2 + n + 1  # [x_k, v_k, x_(k-1), ..., x_(k-n-1)]
    A = np.zeros((size, size))
    A[:2, :2] = phi
    # the wall's force as a row over the state: -K x_(k-n) - (B/T)(x_(k-n) - x_(k-n-1))
    force = np.zeros(size)
    at_n = 0 if n == 0 else 2 + n - 1  # where x_(k-n) sits
    force[at_n] += -stiffness - virtual_damping / period
    force[2 + n] += virtual_damping / period  # x_(k-n-1)
    A[:2, :] += np.outer(gamma, force)
    A[2, 0] = 1.0  # x_(k-1) <- x_k
    for j in range(3, size):
        A[j, j - 1] = 1.0
    return A


def _eigenvalues(A, mass, damping, period, stiffness) -> np.ndarray:
    try:
        return np.linalg.eigvals(A)
    except np.linalg.LinAlgError:
        raise ParameterError(
            f"the sampled loop's poles cannot be computed for mass = {mass!r}, damping = "
            f"{damping!r}, period = {period!r}, stiffness = {stiffness!r}: the values are "
            "too far apart") from None


def loop_poles(mass, damping, period, stiffness, virtual_damping=0.0, delay=0) -> np.ndarray:
    """The closed loop's poles (z-plane), the eigenvalues of :func:`loop_matrix`."""
    A = loop_matrix(mass, damping, period, stiffness, virtual_damping, delay)
    return _eigenvalues(A, mass, damping, period, stiffness)


def is_loop_stable(mass, damping, period, stiffness, virtual_damping=0.0, delay=0) -> bool:
    return bool(np.all(np.abs(loop_poles(mass, damping, period, stiffness, virtual_damping,
                                         delay)) < 1.0))


def stable_max_stiffness(mass: float, damping: float, period: float,
                         virtual_damping: float = 0.0, delay: int = 0,
                         rtol: float = 1e-6) -> Estimate:
    """Largest ``K`` (N/m) with every closed-loop pole inside the unit circle, to ``rtol``.

    When the loop is unstable already at a stiffness small against the boundary's scale
    (a net damping ``b + B`` below zero, or a virtual damping too large for the delay),
    a log-spaced scan up to :data:`STIFFNESS_CEILING` looks for a stable band above it:
    "below" the smallest stiffness tried when there is none, the band's upper edge
    (with a note) when there is. "At least" when the loop is stable up to the ceiling;
    "undecided" beyond :data:`MAX_EXACT_DELAY` samples of delay.
    """
    n = _check(mass, damping, period, virtual_damping, delay)
    if n > MAX_EXACT_DELAY:
        return Estimate(None, UNIT, "undecided", f"a delay of {n} samples is beyond the "
                        f"{MAX_EXACT_DELAY} for which the exact poles are computed")
    # the plant is sampled once (a matrix exponential each step cost more than the poles
    # of a short delay's loop); each step is then :func:`is_loop_stable`'s test exactly
    phi, gamma = _sampled_plant(mass, damping, period)

    def stable(k: float) -> bool:
        A = _assembled_loop(phi, gamma, period, k, virtual_damping, n)
        return bool(np.all(np.abs(_eigenvalues(A, mass, damping, period, k)) < 1.0))

    # a stiffness small against the boundary's scale, yet not so small that the pole it
    # moves off z = 1 drowns in round-off
    scale = (damping + abs(virtual_damping)) / period if damping + abs(virtual_damping) > 0 \
        else mass / period**2
    small = 1e-4 * scale
    band = ""
    if not stable(small):
        tries = np.logspace(np.log10(small), np.log10(STIFFNESS_CEILING), 121)[1:]
        found = next((float(k) for k in tries if stable(float(k))), None)
        if found is None:
            return Estimate(small, UNIT, "<", f"no stiffness tried from {small:.3g} to "
                            f"{STIFFNESS_CEILING:.3g} N/m is stable (a net damping b + B "
                            "below zero, or a virtual damping too large for the delay)")
        lo_band = found
        band = f"stable only in a band above about {lo_band:.3g} N/m; below it the loop is not"
        lo, hi = found, found * 2.0
    else:
        lo, hi = 0.0, max(1.0, 4.0 * (damping + abs(virtual_damping)) / period)
    while stable(hi):
        lo, hi = hi, hi * 2.0
        if hi > STIFFNESS_CEILING:
            return Estimate(STIFFNESS_CEILING, UNIT, ">=",
                            f"the loop is stable at every stiffness tried up to "
                            f"{STIFFNESS_CEILING:g} N/m")
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return Estimate(lo, UNIT, "=", band)


# -- 4. simulated ----------------------------------------------------------------
def reduced_device(mass: float, damping: float, period: float, coulomb: float = 0.0,
                   resolution: float = 0.0):
    """A device that is only a mass and a damper driven by an ideal force: a 1 m/rad
    transmission, a winding of 1 ohm and 1 nH (force follows voltage within a
    nanosecond: a 1 uH winding's microsecond of lag moved the simulated bound 0.8 %
    below the exact one at T = 0.25 ms), no back-EMF, no current or voltage limit to
    speak of. ``resolution`` (m) is the encoder's travel per count, ``2 pi / counts``
    on the 1 m/rad transmission."""
    from ..device import (
        BallScrew,
        CurrentSensor,
        DCMotor,
        Device,
        Encoder,
        Friction,
        Load,
        PwmAmplifier,
        SampleClock,
    )

    counts = 0 if resolution == 0.0 else max(1, round(2.0 * math.pi / resolution))
    return Device(
        name="reduced", description=f"mass {mass} kg, damping {damping} N*s/m",
        motor=DCMotor(resistance=1.0, inductance=1e-9, torque_constant=1.0,
                      back_emf_constant=0.0, rotor_inertia=mass, motor_damping=damping,
                      max_current=1e9),
        transmission=BallScrew(pitch=2.0 * math.pi, screw_inertia=0.0, coupling_inertia=0.0),
        load=Load(moving_mass=0.0),
        friction=Friction(coulomb_friction=coulomb, static_friction=coulomb),
        amplifier=PwmAmplifier(supply_voltage=1e12),
        encoder=Encoder(counts_per_rev=counts),
        current_sensor=CurrentSensor(current_filter_cutoff=0.0),
        force_sensor=None,
        clock=SampleClock(sample_period=period),
    )


#: the factor by which a run's record must show the dominant pole's growth (or decay)
#: between its second and its last quarter (see :func:`run_ticks`)
SHOW_FACTOR = 1.1
#: how far (relative to the dominant mode) the loop's other modes have decayed when the
#: second quarter of a run begins
SETTLE_RATIO = 1e-3


def dominant_rate(mass: float, damping: float, period: float, stiffness: float,
                  virtual_damping: float = 0.0, delay: int = 0) -> float:
    """``ln max |z|`` (per sample) of the linear loop's poles at ``stiffness``: the growth
    (> 0) or decay (< 0) of the deviation from equilibrium per tick."""
    z = loop_poles(mass, damping, period, stiffness, virtual_damping, delay)
    return float(np.log(np.max(np.abs(z))))


def run_ticks(mass: float, damping: float, period: float, stiffness: float,
              virtual_damping: float = 0.0, delay: int = 0,
              resolution_rate: float = 0.0) -> int:
    """Length (ticks, uncapped) of one run of the simulated bound, from the linear loop's
    poles ``z_i`` at ``stiffness`` (:func:`loop_poles`):

    .. math:: N = \\max\\Big(400,\\; \\frac{2 \\ln F}{\\max(|g|, g_r)},\\;
              \\frac{4 \\ln(1/\\epsilon)}{\\ln(|z_1| / |z_2|)}\\Big),
              \\qquad g = \\ln |z_1|

    with ``|z_1|`` the largest modulus and ``|z_2|`` the next smaller one. The second term
    makes the dominant mode grow or decay by :data:`SHOW_FACTOR` ``F`` between the run's
    second and last quarter (whose centres lie ``N / 2`` apart); ``g_r``
    (``resolution_rate``) is the rate at the edge of the bisection's tolerance, so that a
    run nearer the boundary than the search needs to resolve does not run forever. The
    third lets the other modes decay to :data:`SETTLE_RATIO` ``epsilon`` of the dominant
    one before the second quarter begins. Infinite where nothing grows or decays
    (``|z_1| = 1`` and ``g_r = 0``)."""
    z = np.abs(loop_poles(mass, damping, period, stiffness, virtual_damping, delay))
    z1 = float(np.max(z))
    rate = max(abs(math.log(z1)), resolution_rate)
    show = 2.0 * math.log(SHOW_FACTOR) / rate if rate > 0.0 else math.inf
    others = z[z < z1 * (1.0 - 1e-9)]
    z2 = float(np.max(others)) if others.size else 0.0
    settle = 0.0 if z2 == 0.0 else 4.0 * math.log(1.0 / SETTLE_RATIO) / math.log(z1 / z2)
    wanted = max(400.0, show, settle)
    return int(math.ceil(wanted)) if math.isfinite(wanted) else MAX_RUN_TICKS * 10**6


def run_set_up(device, stiffness: float) -> tuple[float, float]:
    """``(push_N, start_m)`` of one run: a constant push large enough to overcome friction
    tenfold and to hold the equilibrium ``push / K`` a hundred encoder counts deep (and at
    least 1 N), from rest half again as deep as that equilibrium."""
    push = max(1.0, 10.0 * device.friction.coulomb_friction,
               100.0 * stiffness * device.position_quantum)
    return push, 1.5 * push / stiffness


def _run(device, stiffness, virtual_damping, delay, period, ticks):
    """One run (module docstring, item 4): ``(grows, leaves_wall)``."""
    from ..controllers import OpenLoopImpedance, OpenLoopImpedanceParams
    from ..engine import Simulation, simulate
    from ..environment import Environment, Spring
    from ..operator import ForceOperator
    from ..signals import Hold

    push, start = run_set_up(device, stiffness)
    depth = push / stiffness
    # a bilateral spring: the wall's force law on both sides of its surface, so that the
    # run is the linear loop of the exact bound; where x <= 0 a unilateral wall would
    # have let go (reported apart, as leaving the wall)
    env = Environment((Spring(position=0.0, stiffness=stiffness, damping=virtual_damping),))
    ctrl = OpenLoopImpedance(OpenLoopImpedanceParams(), device, env, period, delay=delay)
    res = simulate(device, ctrl, ForceOperator(Hold(push)),
                   Simulation(duration=ticks * period, delay=delay, substeps=4,
                              initial_position=start, port_work=False))
    x = res["position_m"]
    limited = np.max(np.abs(res["controller.current_reference_A"])) >= device.motor.max_current
    if not np.all(np.isfinite(x)) or limited or np.any(res["saturated"]) \
            or np.any(res["current_limited"]):
        # a runaway that reached the law's current limit (1e9 A) or the drive's is bounded
        # there, in a saturated cycle that the quarters' peaks would read as steady
        return True, True
    dev = np.abs(x - depth)
    q = dev.size // 4
    # a limit cycle of a count or two (quantization) is not growth
    allowance = 2.0 * device.position_quantum
    grows = bool(np.max(dev[-q:]) > np.max(dev[q:2 * q]) * (1.0 + 1e-9) + allowance)
    return grows, bool(np.any(x <= 0.0))


def _grows(device, stiffness, virtual_damping, delay, period,
           resolution_rate: float = 0.0) -> tuple[bool, bool]:
    """(unstable, capped): one run of the simulated bound's test, its length from
    :func:`run_ticks`."""
    wanted = run_ticks(device.mass, device.damping, period, stiffness, virtual_damping,
                       delay, resolution_rate)
    ticks = min(wanted, MAX_RUN_TICKS)
    grows, _ = _run(device, stiffness, virtual_damping, delay, period, ticks)
    return grows, wanted > ticks


def _edge_rate(mass, damping, period, virtual_damping, n, boundary, rel) -> float:
    """The smaller ``|ln max |z||`` of the loop at ``boundary (1 -+ rel)``."""
    return min(abs(dominant_rate(mass, damping, period, boundary * (1.0 + s * rel),
                                 virtual_damping, n)) for s in (-1.0, 1.0))


def _resolution(mass, damping, period, virtual_damping, n, boundary) -> float | None:
    """The relative distance from ``boundary`` beyond which a run of
    :data:`MAX_RUN_TICKS` shows the dominant pole's growth by :data:`SHOW_FACTOR`
    (bisection; None when not even at 50 %)."""
    need = 2.0 * math.log(SHOW_FACTOR) / MAX_RUN_TICKS
    rate = lambda r: _edge_rate(mass, damping, period, virtual_damping, n, boundary, r)  # noqa: E731
    lo, hi = 1e-9, 0.5
    if rate(hi) < need:
        return None
    while hi - lo > 1e-3 * hi:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if rate(mid) < need else (lo, mid)
    return hi


def simulated_bounds(mass: float, damping: float, period: float,
                     virtual_damping: float = 0.0, delay: int = 0, coulomb: float = 0.0,
                     resolution: float = 0.0, rtol: float = 2e-3) -> dict[str, Any]:
    """The simulated bound (module docstring, item 4) and where the loop leaves the wall.

    Keys: ``stable`` (an :class:`Estimate`: the largest ``K`` whose run does not grow),
    ``leaves_wall_above`` (the smallest ``K`` whose run from rest at 1.5 times its
    equilibrium depth crosses the wall's surface, bisected to 1 %; ">=" the stable bound
    when no stable run leaves), ``run_ticks`` (the length of each run, by ``K``) and
    ``warnings``.
    """
    n = _check(mass, damping, period, virtual_damping, delay)
    device = reduced_device(mass, damping, period, coulomb, resolution)
    exact = stable_max_stiffness(mass, damping, period, virtual_damping, n, rtol=1e-9)
    sure = exact.exact and exact.value > 0 and not exact.note
    g_res = _edge_rate(mass, damping, period, virtual_damping, n, exact.value, rtol) \
        if sure else 0.0
    runs: dict[float, tuple[bool, bool]] = {}
    lengths: dict[float, int] = {}
    capped = False

    def run(k):
        nonlocal capped
        if k not in runs:
            wanted = run_ticks(mass, damping, period, k, virtual_damping, n, g_res)
            ticks = min(wanted, MAX_RUN_TICKS)
            capped = capped or wanted > ticks
            lengths[k] = ticks
            runs[k] = _run(device, k, virtual_damping, n, period, ticks)
        return runs[k]

    grows = lambda k: run(k)[0]  # noqa: E731
    guess = exact.value if exact.exact and exact.value > 0 else \
        max(2.0 * (damping + abs(virtual_damping)) / period, 1.0)
    lo, hi = 0.25 * guess, 4.0 * guess
    floor, ceiling = 1e-6 * guess, STIFFNESS_CEILING
    estimate = None
    while grows(lo):
        lo *= 0.25
        if lo < floor:
            estimate = Estimate(floor, UNIT, "<", f"every run down to {floor:.3g} N/m grew")
            break
    if estimate is None:
        while not grows(hi):
            lo, hi = hi, hi * 4.0
            if hi > ceiling:
                estimate = Estimate(ceiling, UNIT, ">=", "every run up to "
                                    f"{ceiling:g} N/m decayed")
                break
    if estimate is None:
        while hi - lo > rtol * hi:
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if not grows(mid) else (lo, mid)
        estimate = Estimate(lo, UNIT)
    warnings = []
    if capped:
        reach = _resolution(mass, damping, period, virtual_damping, n, exact.value) \
            if sure else None
        if reach is None:
            warnings.append(
                f"some runs of the simulated bound were cut at {MAX_RUN_TICKS} samples, too "
                "short for the loop's slowest pole to show its growth or decay: the "
                "simulated bound is undecided; trust the exact one")
            estimate = Estimate(None, UNIT, "undecided", "runs cut short; the search ended "
                                f"at {estimate.text()}")
        else:
            warnings.append(
                f"some runs of the simulated bound were cut at {MAX_RUN_TICKS} samples: "
                f"near the boundary the loop's dominant pole grows or decays so slowly "
                f"that the runs show it (by a factor {SHOW_FACTOR:g}) only beyond "
                f"{reach:.2%} of the exact bound, so the simulated bound "
                f"({estimate.text()}) is resolved to about {reach:.2%}, not {rtol:.2%}")
            estimate = Estimate(estimate.value, UNIT, estimate.relation,
                                f"resolved to about {reach:.2%} (runs capped)")
    leaves = _leaving(run, estimate, floor)
    return {"stable": estimate, "leaves_wall_above": leaves,
            "run_ticks": dict(sorted(lengths.items())), "warnings": warnings}


def _leaving(run, stable: Estimate, floor: float) -> Estimate | None:
    """The smallest ``K`` at which a run leaves the wall, below the stable bound (a
    bisection that assumes one crossing, to 1 %); None when the stable bound is not a
    value."""
    if stable.value is None or stable.relation == "<":
        return None
    top = stable.value
    if not run(top)[1]:
        return Estimate(top, UNIT, ">=", "no stable run left the wall: it holds up to the "
                        "simulated stability bound")
    lo = top
    while run(lo)[1]:
        lo *= 0.5
        if lo < floor:
            return Estimate(floor, UNIT, "<", f"every run down to {floor:.3g} N/m left "
                            "the wall")
    hi = top if lo == top else 2.0 * lo
    while hi - lo > 1e-2 * hi:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if not run(mid)[1] else (lo, mid)
    return Estimate(hi, UNIT, "=", "to 1 %: the smallest stiffness whose run, from rest "
                    "half again as deep as its equilibrium, crosses the wall's surface")


def simulated_max_stiffness(mass: float, damping: float, period: float,
                            virtual_damping: float = 0.0, delay: int = 0,
                            coulomb: float = 0.0, resolution: float = 0.0,
                            rtol: float = 2e-3) -> tuple[Estimate, list[str]]:
    """Bisection on ``K`` (N/m) with the engine; see the module docstring and
    :func:`simulated_bounds`. Returns the estimate and the warnings of its runs."""
    out = simulated_bounds(mass, damping, period, virtual_damping, delay, coulomb,
                           resolution, rtol)
    return out["stable"], out["warnings"]


# -- all of them -----------------------------------------------------------------
def wall_bounds(mass: float, damping: float, period: float, virtual_damping: float = 0.0,
                delay: int = 0, coulomb: float | None = None, resolution: float | None = None,
                simulated: bool = True) -> dict[str, Any]:
    """Every bound of the module docstring, with the ``warnings`` that qualify them.

    ``coulomb`` and ``resolution`` (both or neither) add the quantization bound and
    put friction and quantization into the simulated one.
    """
    n = _check(mass, damping, period, virtual_damping, delay)
    if (coulomb is None) != (resolution is None):
        raise ParameterError("coulomb and resolution go together: give both or neither")
    out: dict[str, Any] = {
        "mass_kg": mass, "damping_Ns_per_m": damping, "period_s": period,
        "virtual_damping_Ns_per_m": virtual_damping, "delay_samples": n,
        "passive_max_stiffness": passive_max_stiffness(mass, damping, period,
                                                       virtual_damping, n),
        "passive_max_stiffness_linear_form": linear_form(mass, damping, period,
                                                         virtual_damping, n),
        "stable_max_stiffness": stable_max_stiffness(mass, damping, period, virtual_damping, n),
    }
    warnings: list[str] = []
    if simulated:
        sim_out = simulated_bounds(mass, damping, period, virtual_damping, n, coulomb or 0.0,
                                   resolution or 0.0)
        out["simulated_max_stiffness"] = sim_out["stable"]
        leaves = sim_out["leaves_wall_above"]
        if leaves is not None:
            out["simulated_leaves_wall_above"] = leaves
            if leaves.exact:
                warnings.append(
                    f"from rest half again as deep as its equilibrium, the loop overshoots "
                    f"and leaves the wall above K = {leaves.value:.4g} N/m, below its "
                    f"simulated stability bound ({sim_out['stable'].text()}): stable but not "
                    "passive there; a unilateral wall bounces")
        warnings += sim_out["warnings"]
    if coulomb is not None:
        out["quantization_max_stiffness"] = quantization_max_stiffness(coulomb, resolution)
    if out["passive_max_stiffness"].note:
        warnings.append(f"the passivity bound: {out['passive_max_stiffness'].note}")
    names = {"passive_max_stiffness": "the passivity bound",
             "stable_max_stiffness": "the exact stability bound",
             "simulated_max_stiffness": "the simulated bound"}
    for key, what in names.items():
        if key in out and (w := out[key].warning(what)) is not None:
            warnings.append(w)
    exact, sim = out["stable_max_stiffness"], out.get("simulated_max_stiffness")
    if exact.exact and exact.note:
        warnings.append(f"the exact stability bound: {exact.note}")
    if sim is not None and exact.exact and sim.exact and sim.value > 1.05 * exact.value:
        warnings.append(
            f"the simulated bound ({sim.value:.4g} N/m) lies {sim.value / exact.value - 1:.0%} "
            f"above the exact linear bound ({exact.value:.4g} N/m): friction or quantization "
            "holds what the linear loop would not, or the runs were too short to show growth; "
            "design to the exact bound")
    if damping == 0.0 and virtual_damping <= 0.0:
        warnings.append("with no damping (b = 0, B <= 0) no stiffness is passive and the "
                        "sampled wall is not stable at any stiffness")
    out["warnings"] = warnings
    return out


# -- every object of a scenario's environment: analysis/environment_passivity.py; kept here
# for the callers that import it from stability (cli.py, tests)
from .environment_passivity import environment_passivity, environment_passivity_lines  # noqa: E402,F401
