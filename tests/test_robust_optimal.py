"""The robust (disturbance observer) design: friction rejection and robust stability."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
from law_reference import tustin

from hapticlab.analysis.metrics import summarize
from hapticlab.controllers import REGISTRY
from hapticlab.controllers.disturbance_observer import robustness_margin
from hapticlab.device import get_preset
from hapticlab.engine import Simulation, simulate
from hapticlab.environment import Environment
from hapticlab.operator import HandOperator
from hapticlab.signals import Ramp

SPEED = 0.005  # m/s


def _drag(name, device):
    cls = REGISTRY[name]
    ctrl = cls(cls.Params(), device, Environment(()), 1e-3)
    hand = HandOperator(Ramp(0.0, SPEED), stiffness=2e5, damping=500.0)
    res = simulate(device, ctrl, hand, Simulation(duration=3.0))
    late = res.time > 1.5
    return res, float(np.mean(res["hand_force_N"][late]))


def test_disturbance_observer_rejects_unmodelled_coulomb_friction():
    """Dragged at 5 mm/s against 20 N of Coulomb friction the compensator does not know
    of: without the observer the hand feels ``b v + F_c`` (Coulomb's law plus the
    listing's damping), with it ``b v`` alone, the nominal model's."""
    device = get_preset("kth-ballscrew").with_overrides({
        "coulomb_friction": 20.0, "static_friction": 25.0, "current_filter_cutoff": 1000.0,
        "force_filter_cutoff": 1000.0})
    b = 0.03 / (0.009 / (2 * np.pi)) ** 2  # dm / P^2, the listing
    _, plain = _drag("current-loop-impedance", device)
    res, observed = _drag("disturbance-observer-impedance", device)
    assert plain == pytest.approx(b * SPEED + 20.0, rel=0.01)
    assert observed == pytest.approx(b * SPEED, rel=0.01)
    assert summarize(res)["stable"]


RANGE = (0.6, 0.8, 1.0, 1.5, 2.0)  # the stated range: 0.6 to 2 times nominal


def _sampled_loop_roots(device, params, mass, damping, period=1e-3):
    """Roots of the observer loop as the kernel runs it, with the true plant ``1/(m s^2
    + b s)`` held by a zero-order hold (python-control ``sample_system``), the filters
    ``Q (m_n s^2 + b_n s)`` on the position and ``Q`` on the forces by Tustin (written
    out independently in ``law_reference.tustin``), and the motor force entering the
    force filter one sample late (disturbance_observer.py's docstring). In free space,
    ``F_m = -d``: ``1 + Q_x P - z^-1 Q_f = 0``, times ``z D_q D_p``:
    ``z D_q D_p + z N_x N_p - N_f D_p = 0``. Its root at ``z = 1`` is the free device's
    rigid-body mode (``D_p`` and ``N_x`` both carry ``z - 1``); it is divided out."""
    m_n, b_n = params.nominal(device)
    w, z = params.observer_bandwidth, params.observer_damping
    den = [1.0, 2 * z * w, w * w]
    dq = tustin(den, 2, period)
    nx = tustin(np.polymul([w * w], [m_n, b_n, 0.0]), 2, period)
    nf = tustin([w * w], 2, period)
    plant = ct.sample_system(ct.tf([1.0], [mass, damping, 0.0]), period, method="zoh")
    num_p, den_p = (np.atleast_1d(np.squeeze(c[0][0])) for c in (plant.num, plant.den))
    shift = [1.0, 0.0]
    char = np.polysub(np.polyadd(np.polymul(np.polymul(dq, den_p), shift),
                                 np.polymul(np.polymul(nx, num_p), shift)),
                      np.polymul(nf, den_p))
    reduced, remainder = np.polydiv(char, [1.0, -1.0])
    assert np.max(np.abs(remainder)) < 1e-12 * np.max(np.abs(char))
    return np.roots(reduced)


@pytest.mark.parametrize("mass_share", RANGE)
@pytest.mark.parametrize("damping_share", RANGE)
def test_robust_stability_over_the_stated_range(mass_share, damping_share):
    """The stated range (disturbance_observer.py: mass and damping each within 0.6-2
    times nominal) keeps the sampled observer loop stable: every root inside the unit
    circle, for the true plant's poles, not the small-gain bound the module computes.
    That bound, below 1 at the same points, is consistent with it."""
    device = get_preset("kth-ballscrew")
    params = REGISTRY["disturbance-observer-impedance"].Params()
    m_n, b_n = params.nominal(device)
    roots = _sampled_loop_roots(device, params, m_n * mass_share, b_n * damping_share)
    assert np.max(np.abs(roots)) < 0.999
    assert robustness_margin(params, device, mass_share - 1, damping_share - 1) < 1.0


def test_the_sampled_loop_check_can_fail():
    """The root check bites: an observer of 3000 rad/s at 1 kHz on a plant 5 times lighter
    and damped 3 times more than nominal is unstable (a root outside the unit circle)."""
    device = get_preset("kth-ballscrew")
    params = REGISTRY["disturbance-observer-impedance"].Params(observer_bandwidth=3000.0)
    m_n, b_n = params.nominal(device)
    assert np.max(np.abs(_sampled_loop_roots(device, params, 0.3 * m_n, 3 * b_n))) > 1.0


def test_at_nominal_the_loop_keeps_the_nominal_plant_pole():
    """With the true plant equal to the nominal model, the observer sees no disturbance:
    the loop's slowest root is the plant's own ``exp(-b T / m)`` (ZOH of ``1/(m s + b)``),
    to within what the Tustin model of the nominal plant misses of its exact (ZOH)
    sampling, which is of order ``(b T / m)^3`` = 5e-5 here."""
    device = get_preset("kth-ballscrew")
    params = REGISTRY["disturbance-observer-impedance"].Params()
    m_n, b_n = params.nominal(device)
    roots = _sampled_loop_roots(device, params, m_n, b_n)
    assert np.min(np.abs(roots - np.exp(-b_n * 1e-3 / m_n))) < 1e-4


def test_equal_errors_follow_the_closed_form_bound():
    """``|Delta| = |e| / (1 + e)`` for equal mass and damping errors; with ``|Q| <= 1``
    (zeta = 0.7) and ``Q(0) = 1`` the bound is reached at low frequency."""
    device = get_preset("kth-ballscrew")
    params = REGISTRY["disturbance-observer-impedance"].Params()
    for e in (-0.4, -0.2, 0.3, 1.0):
        assert robustness_margin(params, device, e, e) == pytest.approx(abs(e) / (1 + e),
                                                                         rel=1e-3)
