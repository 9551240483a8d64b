"""tune: the exact sampled-loop bound as a constraint, where one covers the trial."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from hapticlab.analysis.stability import reduced_device
from hapticlab.controllers import REGISTRY
from hapticlab.controllers.impedance_law import ImpedanceArchitecture, ImpedanceTerms
from hapticlab.device import get_preset
from hapticlab.environment import Environment, Wall
from hapticlab.params import Validated, param
from hapticlab.tune import objectives
from hapticlab.tune.exact_bound import sampled_loop_case
from hapticlab.tune.tuner import tune

MASS, DAMPING, PERIOD = 1.0, 150.0, 1e-3
#: the stiffest of the standard scenarios' walls: fast-impact's 5 x 2e4 N/m
STIFFEST_STANDARD_WALL = 1e5


def closed_form_max_stiffness(m: float, b: float, period: float) -> float:
    """The exact bound of ``F_k = -K x_k`` on ``m x'' + b x' = F`` under a ZOH, from Jury's
    test on the closed loop's characteristic polynomial (Gillespie and Cutkosky, "Stable
    user-specific haptic rendering of the virtual wall", ASME IMECE 1996):
    ``G(z) = (g1 z + g2) / ((z - 1)(z - a))``, ``a = exp(-b T / m)``, ``tau = m / b``,
    ``g1 = (T - tau (1 - a)) / b``, ``g2 = (tau (1 - a) - a T) / b``; the loop
    ``z^2 + (K g1 - 1 - a) z + (a + K g2)`` is stable for
    ``K < min((1 - a) / g2, 2 (1 + a) / (g1 - g2))``."""
    a = math.exp(-b * period / m)
    tau = m / b
    g1 = (period - tau * (1.0 - a)) / b
    g2 = (tau * (1.0 - a) - a * period) / b
    return min((1.0 - a) / g2, 2.0 * (1.0 + a) / (g1 - g2))


@dataclass(frozen=True)
class GainParams(Validated):
    environment_gain: float = param("1", "g_e", gt=0.0, default=1.0, tune=(0.5, 5.0, "log"))


class GainImpedance(ImpedanceArchitecture):
    """Open-loop impedance with a tunable environment gain: the exact bound's own loop."""

    name = "gain-impedance"
    figure = "-"
    description = "g_e F_e, open loop"
    Params = GainParams

    def current_loop(self):
        return None

    def terms(self) -> ImpedanceTerms:
        return ImpedanceTerms(environment_gain=self.params.environment_gain)


def ideal_device():
    d = reduced_device(MASS, DAMPING, PERIOD)
    return dataclasses.replace(d, motor=dataclasses.replace(d.motor, max_current=20.0))


EXACT = closed_form_max_stiffness(MASS, DAMPING, PERIOD)  # 307689.35 N/m


def _controller(cls, device, params=None):
    return cls(params or cls.Params(), device, Environment((Wall(0.0, 1.0, 2e4),)),
               device.clock.sample_period)


@pytest.mark.parametrize("gain", [1.0, 2.5])
def test_covered_case_gives_the_closed_form_bound(gain):
    case, reason = sampled_loop_case(_controller(GainImpedance, ideal_device(), GainParams(gain)))
    assert reason == "" and case is not None
    assert case.max_wall_stiffness().value == pytest.approx(EXACT / gain, rel=1e-5)


def test_a_trial_beyond_the_bound_is_infeasible_though_the_runs_hold():
    """g_e above 3.077 puts fast-impact's 1e5 N/m wall beyond the bound; its 1.5 s run
    grows too slowly to be judged unstable, so only the bound rules the trial out."""
    device = ideal_device()
    edge = EXACT / STIFFEST_STANDARD_WALL  # 3.0769
    inside = objectives.measure(device, GainImpedance, {"controller.environment_gain":
                                                        0.97 * edge})
    beyond = objectives.measure(device, GainImpedance, {"controller.environment_gain":
                                                        1.03 * edge})
    assert inside["within_exact_bound"] and inside["stable"]
    assert not beyond["within_exact_bound"] and not beyond["stable"]
    # the stiffest stable wall never exceeds the exact bound
    assert inside["stiffness"] <= EXACT / (0.97 * edge) * (1 + 1e-5)


def test_uncovered_cases_say_why():
    device = get_preset("kth-ballscrew")
    case, reason = sampled_loop_case(_controller(REGISTRY["current-loop-impedance"], device))
    assert case is None and "PI current loop" in reason
    case, reason = sampled_loop_case(_controller(REGISTRY["open-loop-impedance"], device))
    assert case is None and "back-EMF" in reason
    case, reason = sampled_loop_case(_controller(REGISTRY["position-admittance"], device))
    assert case is None and "not the impedance law" in reason


def tune_stiffness(architecture, budget: int) -> dict:
    """tune's stiffness objective for ``architecture`` on the ideal device, one wall."""
    scenario = SimpleNamespace(device=ideal_device(), architecture=architecture,
                               environment=Environment((Wall(0.0, 1.0, 2e4),)),
                               period=PERIOD)
    weights, sense = objectives.parse_objective("stiffness")
    return tune(scenario, weights, sense, "stiffness", [], budget, seed=0)


def test_tune_on_a_covered_case_keeps_every_feasible_trial_within_the_bound():
    out = tune_stiffness(GainImpedance, 3)
    assert not any("no exact sampled-loop bound" in w for w in out["warnings"])
    gain = out["parameters"]["environment_gain"]
    assert gain < EXACT / STIFFEST_STANDARD_WALL
    assert out["objective"]["tuned"] == pytest.approx(EXACT / gain, rel=1e-5)
    assert out["metrics"]["tuned"]["exact_bound"].value == pytest.approx(EXACT / gain, rel=1e-5)


class FragileGainImpedance(GainImpedance):
    """Its design fails above g_e = 2, as an LQR's Riccati solve fails for extreme
    weights (scipy's ordqz: 'the problem is very ill-conditioned')."""

    name = "fragile-gain-impedance"

    def terms(self) -> ImpedanceTerms:
        if self.params.environment_gain > 2.0:
            raise ValueError("the design is too ill-conditioned to solve")
        return super().terms()


def test_a_trial_that_cannot_be_built_is_infeasible_not_the_end():
    out = tune_stiffness(FragileGainImpedance, 8)
    broken = [t for t in out["trials"] if t["parameters"]["environment_gain"] > 2.0]
    assert broken and all(not t["feasible"] and t["stiffness_N_per_m"] is None for t in broken)
    assert any("could not be built" in w and "ill-conditioned" in w for w in out["warnings"])
    assert out["parameters"]["environment_gain"] <= 2.0 and out["stable"]


def test_a_velocity_filter_is_not_covered():
    """With the encoder's velocity low-pass on, v is not the backward difference the bound
    assumes, so any B' != 0 (a damped wall, a viscous compensation) is another loop."""
    d = ideal_device()
    filtered = dataclasses.replace(d, encoder=dataclasses.replace(
        d.encoder, velocity_filter_cutoff=200.0))
    case, reason = sampled_loop_case(_controller(GainImpedance, filtered))
    assert case is None and "velocity filter" in reason and "200 rad/s" in reason
    # the same device without the filter is covered (the refusal is the filter's alone)
    assert sampled_loop_case(_controller(GainImpedance, d))[0] is not None


def independent_max_stiffness(m: float, b: float, period: float, virtual_damping: float) -> float:
    """The stiffest stable ``K'`` of ``F_k = -K' x_k - B' (x_k - x_{k-1}) / T`` on the ZOH
    plant of :func:`closed_form_max_stiffness`, ``G(z) = (g1 z + g2) / ((z - 1)(z - a))``,
    here by numpy's roots of the closed loop ``z (z - 1)(z - a) + (g1 z + g2)((K' + B'/T) z
    - B'/T)`` and a bisection on ``K'`` (written apart from the package's own poles)."""
    a = math.exp(-b * period / m)
    tau = m / b
    g1 = (period - tau * (1.0 - a)) / b
    g2 = (tau * (1.0 - a) - a * period) / b
    d = virtual_damping / period

    def stable(k: float) -> bool:
        poly = np.polyadd(np.polymul([1.0, 0.0], np.polymul([1.0, -1.0], [1.0, -a])),
                          np.polymul([g1, g2], [k + d, -d]))
        return bool(np.all(np.abs(np.roots(poly)) < 1.0))

    lo, hi = 1.0, 1e9
    assert stable(lo) and not stable(hi)
    while hi - lo > 1e-9 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


@dataclass(frozen=True)
class ViscousParams(Validated):
    environment_gain: float = param("1", "g_e", gt=0.0, default=2.0)
    viscous_compensation: float = param("N*s/m", "b_f", default=30.0)
    user_damping: float = param("N*s/m", "b_u", default=10.0)
    motion_damping: float = param("N*s/m", "b_c", default=7.0)


class ViscousImpedance(GainImpedance):
    """g_e F_e plus the law's three velocity terms: ``F = g_e F_e + (b_f + b_u + b_c) v``."""

    name = "viscous-impedance"
    Params = ViscousParams

    def terms(self) -> ImpedanceTerms:
        p = self.params
        return ImpedanceTerms(environment_gain=p.environment_gain,
                              viscous_compensation=p.viscous_compensation,
                              user_damping=p.user_damping, motion_damping=p.motion_damping)


@pytest.mark.parametrize("wall_damping", [0.0, 20.0])
def test_velocity_terms_shift_the_bound_by_their_sum(wall_damping):
    """g_e = 2, b_f + b_u + b_c = 47 N*s/m, a wall of damping B: the loop's
    ``B' = g_e B - 47`` (-47 or -7 N*s/m), and the wall's bound is ``K'_max(B') / g_e``,
    ``K'_max`` from the independent roots above (and the package's closed form, with
    ``virtual_damping = B'``). A flipped sign on the velocity terms (B' = +47, +87) or on
    the wall's damping (-87), or the wall's damping without g_e (-27), reads another
    bound."""
    from hapticlab.analysis.stability import stable_max_stiffness

    case, reason = sampled_loop_case(_controller(ViscousImpedance, ideal_device()))
    assert reason == ""
    shifted = 2.0 * wall_damping - 47.0
    reference = independent_max_stiffness(MASS, DAMPING, PERIOD, shifted)
    got = case.max_wall_stiffness(wall_damping)
    assert got.relation == "="
    assert got.value == pytest.approx(reference / 2.0, rel=1e-5)
    assert got.value == pytest.approx(
        stable_max_stiffness(MASS, DAMPING, PERIOD, virtual_damping=shifted).value / 2.0,
        rel=1e-5)
    # the references tell the wrong signs apart (else the test would prove little)
    for wrong in (2.0 * wall_damping + 47.0, -2.0 * wall_damping - 47.0, wall_damping - 47.0):
        if wrong != shifted:
            assert abs(independent_max_stiffness(MASS, DAMPING, PERIOD, wrong)
                       - reference) > 1e-3 * reference
