"""The PI current loop: pole placement, its digital realization, anti-windup."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
from conftest import ideal_sensors

from hapticlab.controllers import CurrentLoopImpedance, CurrentLoopParams, design_current_loop
from hapticlab.controllers.current_loop import (
    CURRENT_LOOP_STATE_SIZE,
    current_loop_step,
    pack_current_loop,
)
from hapticlab.device import get_preset
from hapticlab.engine import Simulation, simulate
from hapticlab.environment import Environment, Wall
from hapticlab.errors import ParameterError
from hapticlab.operator import ForceOperator

R, L = 2.07, 0.620e-3  # thesis listing


def _loop_poles(design):
    """Poles of the continuous loop B/A with R u = T r - S y, by python-control."""
    loop = ct.feedback(design.plant * ct.tf(list(design.S), list(design.R)), 1)
    return np.sort_complex(ct.poles(loop))


@pytest.mark.parametrize("w1,w2", [(300.0, 250.0), (1000.0, 80.0), (5000.0, 4000.0)])
def test_pi_design_places_the_poles(w1, w2):
    d = design_current_loop(R, L, w1, w2)
    want = np.sort_complex(np.array([-w1, -w2], dtype=complex))
    np.testing.assert_allclose(_loop_poles(d), want, rtol=1e-9)
    np.testing.assert_allclose(d.closed_loop_poles, want, rtol=1e-9)
    # T = t0 Ao cancels the observer pole: i/i_ref = w2 / (s + w2)
    ref = ct.minreal(ct.feedback(d.plant * ct.tf(list(d.S), list(d.R)), 1)
                     * ct.tf(list(d.T), list(d.S)), verbose=False)
    w = np.logspace(0, 4, 20)
    np.testing.assert_allclose(ref(1j * w), w2 / (1j * w + w2), rtol=1e-7)


@pytest.mark.parametrize("w1,w2,zeta", [(3000.0, 2000.0, 0.7), (4000.0, 800.0, 0.3)])
def test_filtered_design_places_the_poles(w1, w2, zeta):
    d = design_current_loop(R, L, w1, w2, zeta=zeta, filtered=True)
    want = np.sort_complex(np.concatenate([[-w1], np.roots([1.0, 2 * zeta * w2, w2**2])]))
    np.testing.assert_allclose(_loop_poles(d), want, rtol=1e-8)
    assert d.r0 > 0


def test_thesis_filtered_formulas_miss_the_poles():
    """The thesis's Maple results (observer written without the ``s`` of its middle term)
    do not give the poles asked for; ours do (previous test). Documented departure."""
    w1, w2, zeta = 3000.0, 2000.0, 0.7
    r0 = (w1 * L - R) / L
    s1 = (2 * zeta * w2 * L**2 + w2**2 * L**2 - R * w1 * L + R**2) / L
    s0 = 2 * w1 * w2 * L * zeta + w1 * w2**2 * L
    plant = ct.tf([1 / L], [1, R / L])
    got = np.sort_complex(ct.poles(ct.feedback(plant * ct.tf([s1, s0], [1, r0, 0]), 1)))
    want = np.sort_complex(np.concatenate([[-w1], np.roots([1.0, 2 * zeta * w2, w2**2])]))
    assert np.max(np.abs(got - want) / np.abs(want)) > 0.05


def test_filtered_design_refuses_an_unstable_filter_pole():
    with pytest.raises(ParameterError, match=r"r0 = .* must be > 0"):
        design_current_loop(R, L, 300.0, 250.0, zeta=0.7, filtered=True)


def _clamped_wall_scenario(device, i_ref):
    """A wall pressing on the clamped handle: x = 0 sits 1 mm inside a wall whose
    force asks for the reference current ``i_ref`` (A)."""
    force = i_ref * device.force_per_current  # the force wanted, N
    side = -1.0 if force > 0 else 1.0  # a lower wall pushes +x, an upper one -x
    wall = Wall(position=side * -0.001, side=side, stiffness=abs(force) / 0.001)
    return Environment((wall,))


@pytest.mark.parametrize("filtered", [False, True])
def test_digital_loop_equals_python_control_closed_loop(filtered):
    """Locked rotor, ideal current sensor: the engine's current at the ticks equals the
    discrete loop python-control builds from the ZOH plant and Tustin(T/R), Tustin(S/R)."""
    device = ideal_sensors(get_preset("kth-ballscrew"))
    period = 1e-4
    params = (CurrentLoopParams(omega1=3000.0, omega2=2000.0, zeta=0.7, filtered=True)
              if filtered else CurrentLoopParams(omega1=1500.0, omega2=600.0))
    env = _clamped_wall_scenario(device, -1.0)
    ctrl = CurrentLoopImpedance(params, device, env, period)
    res = simulate(device, ctrl, ForceOperator(), Simulation(duration=0.02, locked=True))
    d = ctrl.design
    gd = ct.sample_system(d.plant, period, "zoh")
    cff = ct.sample_system(ct.tf(list(d.T), list(d.R)), period, "tustin")
    cfb = ct.sample_system(ct.tf(list(d.S), list(d.R)), period, "tustin")
    loop = ct.feedback(gd, cfb) * cff
    n = res.time.size
    ref = np.full(n, -1.0)
    expect = ct.forced_response(loop, np.arange(n) * period, ref).outputs
    np.testing.assert_allclose(res["current_A"], expect, rtol=0, atol=1e-9)
    assert res["saturated"].sum() == 0


def test_fast_digital_loop_follows_the_continuous_design():
    """Sampled at 100 kHz, the PI design's reference response is its continuous
    ``w2/(s + w2)``: ``i(t) = i_ref (1 - exp(-w2 t))`` within 2% of the step."""
    device = ideal_sensors(get_preset("kth-ballscrew"))
    period = 1e-5
    ctrl = CurrentLoopImpedance(CurrentLoopParams(omega1=2000.0, omega2=500.0), device,
                                _clamped_wall_scenario(device, 1.0), period)
    res = simulate(device, ctrl, ForceOperator(), Simulation(duration=0.01, substeps=2,
                                                             locked=True))
    t = res.time
    np.testing.assert_allclose(res["current_A"], 1.0 - np.exp(-500.0 * t), atol=0.02)


def test_discrete_loop_poles_match_engine_decay():
    """``discrete_loop_poles`` (with the thesis's 37 rad/s filter in the loop) against the
    ringing the engine shows: the dominant pair's frequency from the simulated current."""
    device = get_preset("kth-ballscrew").with_overrides({"counts_per_rev": 0})
    period = 1e-3
    ctrl = CurrentLoopImpedance(CurrentLoopParams(), device,
                                _clamped_wall_scenario(device, 1.0), period)
    res = simulate(device, ctrl, ForceOperator(), Simulation(duration=2.0, locked=True))
    poles = ctrl.design.discrete_loop_poles(period, device.current_sensor.current_filter_cutoff)
    dominant = poles[np.argmax(poles.real)]
    err = res["current_A"] - 1.0
    crossings = np.nonzero(np.diff(np.sign(err)) != 0)[0]
    half_periods = np.diff(crossings) * period
    measured_w = np.pi / np.mean(half_periods)
    np.testing.assert_allclose(measured_w, abs(dominant.imag), rtol=0.02)


def test_anti_windup_recovers_without_overshoot():
    """Reference beyond what the supply can drive for 0.3 s, then a reachable one.
    With the anti-windup form the current settles as the unsaturated loop does; the
    textbook form without it (a second implementation below) winds up and overshoots."""
    d = design_current_loop(R, L, 300.0, 250.0)
    period, ulim = 1e-4, 15.4
    p = pack_current_loop(d, period, ulim)
    gd = ct.sample_system(ct.ss(d.plant), period, "zoh")
    a, b = float(gd.A[0, 0]), float(gd.B[0, 0] * gd.C[0, 0])
    n = 6000
    ref = np.where(np.arange(n) < 3000, 20.0, 2.0)  # 20 A needs 41 V; 15.4 V gives 7.4 A

    s = np.zeros(CURRENT_LOOP_STATE_SIZE)
    x = 0.0
    with_aw = np.zeros(n)
    for k in range(n):
        u = current_loop_step(p, s, ref[k], x, 0.0)
        with_aw[k] = x
        x = a * x + b * np.clip(u, -ulim, ulim)

    # R u = T r - S y as a plain difference equation (Tustin), no saturation feedback
    cff = ct.sample_system(ct.tf(list(d.T), list(d.R)), period, "tustin")
    cfb = ct.sample_system(ct.tf(list(d.S), list(d.R)), period, "tustin")
    ff, fb = ct.ss(cff), ct.ss(cfb)
    xf, xb = np.zeros(ff.nstates), np.zeros(fb.nstates)
    x = 0.0
    without = np.zeros(n)
    for k in range(n):
        u = float((ff.C @ xf + ff.D[:, 0] * ref[k] - fb.C @ xb - fb.D[:, 0] * x)[0])
        xf = ff.A @ xf + ff.B[:, 0] * ref[k]
        xb = fb.A @ xb + fb.B[:, 0] * x
        without[k] = x
        x = a * x + b * np.clip(u, -ulim, ulim)

    after = slice(3000, n)
    assert np.max(with_aw[after]) < 7.5  # no rise above the saturated level
    overshoot_aw = (np.min(with_aw[after]) - 2.0) / 2.0
    assert overshoot_aw > -0.05  # settles from above without undershoot beyond 5%
    assert abs(with_aw[-1] - 2.0) < 0.01
    # the wound-up integrator holds the current at the limit long after the drop
    assert np.mean(without[3000:3500] > 7.0) > np.mean(with_aw[3000:3500] > 7.0) + 0.5


def test_discrete_loop_poles_without_a_filter_by_hand():
    """The PI loop with no current filter, sampled at 1 ms, worked out by hand: the ZOH
    of ``1/(L s + R)`` is ``G(z) = ((1 - a)/R) / (z - a)``, ``a = exp(-R T / L)``; the PI
    ``(s1 s + s0)/s`` under Tustin's ``s = (2/T)(z - 1)/(z + 1)`` is
    ``C(z) = s1 + s0 T (z + 1) / (2 (z - 1))``; the loop's poles are the roots of
    ``2 (z - a)(z - 1) + ((1 - a)/R)(2 s1 (z - 1) + s0 T (z + 1))``."""
    from hapticlab.controllers import design_current_loop

    R, L, T = 2.07, 0.620e-3, 1e-3
    d = design_current_loop(R, L, 300.0, 250.0)
    s1, s0 = L * (300.0 + 250.0) - R, L * 300.0 * 250.0  # the thesis's Maple session
    a = np.exp(-R * T / L)
    g = (1 - a) / R
    poly = np.polyadd(2 * np.polymul([1, -a], [1, -1]),
                      g * np.polyadd(2 * s1 * np.array([1.0, -1.0]), s0 * T * np.array([1.0, 1.0])))
    expected = np.sort_complex(np.log(np.roots(poly).astype(complex)) / T)
    np.testing.assert_allclose(np.sort_complex(d.discrete_loop_poles(T)), expected, rtol=1e-9)


def test_the_filtered_design_defaults_to_zeta_0_7_and_says_which_form_it_is():
    """The docstring's default damping ratio 0.7: the closed loop's poles are the roots
    of ``(s + w1)(s^2 + 2 0.7 w2 s + w2^2)``; each design reports the form it is."""
    from hapticlab.controllers import design_current_loop

    d = design_current_loop(2.07, 0.620e-3, 3000.0, 2000.0, filtered=True)
    expected = np.roots(np.polymul([1.0, 3000.0], [1.0, 2 * 0.7 * 2000.0, 2000.0**2]))
    np.testing.assert_allclose(np.sort_complex(np.asarray(d.closed_loop_poles, complex)),
                               np.sort_complex(expected), rtol=1e-9)
    assert d.as_dict()["filtered"] is True
    assert design_current_loop(2.07, 0.620e-3, 300.0, 250.0).as_dict()["filtered"] is False


@pytest.mark.parametrize("filtered", [False, True])
@pytest.mark.parametrize("period", [1e-3, 2.5e-4])
def test_tustin_without_python_control_is_python_controls_to_the_bit(filtered, period):
    """Making a controller no longer imports python-control (0.9 s): its own bilinear
    transform must be python-control's ``sample_system(..., "tustin")`` exactly, or every
    simulation would change. Also the PI case against the scalar closed form
    ``a_d = (1 + a T/2) / (1 - a T/2)`` of the bilinear map (Franklin, Powell and Workman,
    section 6.3.3)."""
    d = (design_current_loop(R, L, 3000.0, 2500.0, filtered=True) if filtered
         else design_current_loop(R, L, 300.0, 250.0))
    ref = ct.sample_system(d.controller_state_space(), period, method="tustin")
    ad, bd, cd, dd = d.tustin_matrices(period)
    for ours, theirs in ((ad, ref.A), (bd, ref.B), (cd, ref.C), (dd, ref.D)):
        assert ours.shape == theirs.shape
        assert np.array_equal(ours, theirs)
    if not filtered:
        a = -300.0  # the observer pole A_o = s + w1
        assert ad[0, 0] == pytest.approx((1 + a * period / 2) / (1 - a * period / 2), rel=1e-14)
