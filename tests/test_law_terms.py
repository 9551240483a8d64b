"""Every term of every control law, pinned to round-off against a second implementation.

Each architecture of the registry is built on a device where every term acts
(Coulomb friction, an inclined axis, a damped wall) and its compiled kernel is
driven one tick at a time (``Controller.step``) with a chosen measurement
sequence: a TCP that moves into and out of the wall, through zero velocity,
with a current and a force reading that vary. Its duty and its internal
signals are compared, tick by tick, with the law written out again from the
module's docstring (``law_reference.py``). Terms and defaults are taken from
each architecture's docstring, not from its code. A flipped sign, a doubled
coefficient or a wrong default in any term moves at least one signal far
beyond the 1e-9 relative tolerance; the sequence is checked to visit every
regime (in and out of the wall, inside the Coulomb band, current limit and
voltage saturation on and off) so that no term hides behind a limit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from law_reference import (
    AdaptiveReference,
    AdmittanceReference,
    CurrentLoop,
    ImpedanceReference,
    ObserverReference,
)

from hapticlab.controllers import REGISTRY
from hapticlab.controllers.admittance_law import AdmittanceArchitecture
from hapticlab.controllers.impedance_law import ImpedanceArchitecture
from hapticlab.device import get_preset
from hapticlab.environment import Environment, Wall

PERIOD = 1e-3
TICKS = 600
G = 9.80665  # standard gravity (m/s^2)
WALL = (0.025, 1.0, 1.0e6, 2.0e3)  # position (m), side, stiffness (N/m), damping (N*s/m)


def _device():
    """The thesis device with 20 N of Coulomb friction and a 0.3 rad incline."""
    return get_preset("kth-ballscrew").with_overrides(
        {"coulomb_friction": 20.0, "static_friction": 25.0, "inclination": 0.3})


def _environment():
    return Environment((Wall(*WALL),))


def _measurements(kind):
    """A TCP oscillating about the wall, up to 1.1 mm in (impedance) or near it, with varying
    current and force readings; the same every run (a fixed seed)."""
    rng = np.random.default_rng(7)
    t = np.arange(TICKS) * PERIOD
    m = np.zeros((TICKS, 5))
    m[:, 0] = t
    if kind == "admittance":
        x = 0.015 + 0.004 * np.sin(2 * np.pi * 2.0 * t)
        force = 150.0 + 120.0 * np.sin(2 * np.pi * 3.0 * t)  # pushes the virtual model in
    else:
        x = 0.0249 + 0.001 * np.sin(2 * np.pi * 4.0 * t)
        force = 30.0 * np.sin(2 * np.pi * 2.5 * t)
    m[:, 1] = x
    m[:, 2] = np.gradient(x, PERIOD) + 2e-4 * rng.standard_normal(TICKS)
    m[:, 3] = 8.0 * np.sin(2 * np.pi * 3.3 * t) + 0.5 * rng.standard_normal(TICKS)
    m[:, 4] = force + rng.standard_normal(TICKS)
    return m


def _compare(ctrl, reference, kind, tolerance=1e-9):
    """Run kernel and reference over the sequence; assert every shared output agrees
    within ``tolerance`` times the signal's largest magnitude."""
    meas = _measurements(kind)
    state = ctrl.initial_state()
    got = np.zeros((TICKS, ctrl.output_size))
    names = reference.signals
    want = {n: np.zeros(TICKS) for n in ("duty", *names)}
    regimes = {"clipped": 0, "saturated": 0}
    for k in range(TICKS):
        ctrl.step(state, meas[k].copy(), got[k])
        duty, sig = reference(meas[k])
        want["duty"][k] = duty
        for n in names:
            want[n][k] = sig[n]
        regimes["clipped"] += reference.stage.clipped
        loop = reference.stage.loop
        regimes["saturated"] += bool(loop is not None and loop.saturated)
    columns = {"duty": 0, **{n: 1 + ctrl.internal_signals.index(n) for n in names}}
    for n, col in columns.items():
        scale = np.max(np.abs(want[n])) + 1e-30
        np.testing.assert_allclose(got[:, col], want[n], rtol=0, atol=tolerance * scale,
                                   err_msg=f"{ctrl.name}: {n}")
    return meas, want, regimes


def _loop(device, params):
    if not getattr(params, "current_loop", True):
        return None
    m = device.motor
    return CurrentLoop(m.resistance, m.inductance, params.omega1, params.omega2, PERIOD,
                       device.amplifier.supply_voltage, zeta=getattr(params, "zeta", None),
                       filtered=getattr(params, "filtered", False))


# -- impedance family: the terms each architecture's docstring gives it -------------------
def _no_terms():
    return {"environment_gain": 1.0, "force_gain": 0.0, "viscous_compensation": 0.0,
            "coulomb_compensation": 0.0, "velocity_band": 1e-3, "gravity_compensation": 0.0,
            "user_stiffness": 0.0, "user_damping": 0.0, "motion_mass": 0.0,
            "motion_damping": 0.0, "acceleration_cutoff": 100.0, "back_emf_compensation": 0.0}


def pick(value, fallback):
    return fallback if value is None else value


def _friction(d, p):
    """friction_compensation.py: b_hat default 90% of the device's damping, F_c_hat and
    k_e_hat the device's."""
    return {"viscous_compensation": pick(p.viscous_compensation, 0.9 * d.damping),
            "coulomb_compensation": pick(p.coulomb_compensation, d.friction.coulomb_friction),
            "velocity_band": p.velocity_band,
            "back_emf_compensation": pick(p.back_emf_compensation, d.emf_per_velocity)}


def _weight(d, p):
    """gravity_compensation.py: F_g_hat = M g sin(alpha) by default."""
    v = getattr(p, "gravity_compensation", None)
    return d.load.moving_mass * G * math.sin(d.load.inclination) if v is None else v


def _motion(d, p):
    """motion_feedback.py: Z_c default half the device's mass and damping; k_e_hat."""
    return {"motion_mass": pick(p.motion_mass, 0.5 * d.mass),
            "motion_damping": pick(p.motion_damping, 0.5 * d.damping),
            "acceleration_cutoff": p.acceleration_cutoff,
            "back_emf_compensation": pick(p.back_emf_compensation, d.emf_per_velocity)}


def _impedance_terms(name, d, p):
    t = _no_terms()
    if name in ("open-loop-impedance", "current-loop-impedance"):
        pass
    elif name == "friction-compensated-impedance":
        t.update(_friction(d, p))
    elif name in ("user-contact-compensated-impedance", "gravity-compensated-impedance"):
        t.update(_friction(d, p), user_stiffness=p.user_stiffness, user_damping=p.user_damping)
        if name == "gravity-compensated-impedance":
            t["gravity_compensation"] = _weight(d, p)
    elif name == "force-feedforward-impedance":
        # fig. 1.5: (a) F_m = K F_s + (1 + K) F_e, (b) F_m = K (F_s + F_e)
        emf = d.emf_per_velocity if p.back_emf_compensation is None else p.back_emf_compensation
        t.update(environment_gain=1.0 + p.gain if p.variant == "a" else p.gain,
                 force_gain=p.gain, back_emf_compensation=emf)
    elif name == "motion-feedback-impedance":
        t.update(_motion(d, p))
    elif name == "hybrid-impedance":
        # hybrid.py: F_m = K F_s + (1 + K) F_e + Z_c X + F_g + F_f (Coulomb)
        t.update(_motion(d, p), environment_gain=1.0 + p.gain, force_gain=p.gain,
                 coulomb_compensation=(d.friction.coulomb_friction
                                       if p.coulomb_compensation is None
                                       else p.coulomb_compensation),
                 velocity_band=p.velocity_band, gravity_compensation=_weight(d, p))
    else:
        raise AssertionError(f"no reference terms for {name}: add them from its docstring")
    return t


#: non-default parameters, so that the explicit path of each knob is pinned too
EXPLICIT = {
    "open-loop-impedance": {},
    "current-loop-impedance": {"filtered": True, "omega1": 3000.0, "omega2": 1000.0,
                               "zeta": 0.8},
    "friction-compensated-impedance": {"viscous_compensation": 5000.0,
                                       "coulomb_compensation": 12.0, "velocity_band": 2e-3,
                                       "back_emf_compensation": 20.0, "omega1": 400.0},
    "user-contact-compensated-impedance": {"user_stiffness": 3.0e4, "user_damping": 800.0},
    "gravity-compensated-impedance": {"gravity_compensation": 40.0, "user_damping": 300.0},
    "force-feedforward-impedance": {"gain": 1.5, "variant": "b",
                                    "back_emf_compensation": 10.0},
    "motion-feedback-impedance": {"motion_mass": 150.0, "motion_damping": 3000.0,
                                  "acceleration_cutoff": 300.0},
    "hybrid-impedance": {"gain": 0.5, "coulomb_compensation": 15.0, "velocity_band": 1e-2,
                         "gravity_compensation": -7.0, "motion_mass": 90.0},
}

IMPEDANCE = sorted(n for n, c in REGISTRY.items() if issubclass(c, ImpedanceArchitecture))


def test_every_impedance_architecture_has_reference_terms():
    assert sorted(EXPLICIT) == IMPEDANCE


@pytest.mark.parametrize("explicit", [False, True], ids=["defaults", "explicit"])
@pytest.mark.parametrize("name", IMPEDANCE)
def test_impedance_law_matches_its_docstring_to_round_off(name, explicit):
    d, cls = _device(), REGISTRY[name]
    params = cls.Params(**(EXPLICIT[name] if explicit else {}))
    ctrl = cls(params, d, _environment(), PERIOD)
    loop = None if name == "open-loop-impedance" else _loop(d, params)
    ref = ImpedanceReference(d, [WALL], PERIOD, _impedance_terms(name, d, params), loop)
    meas, want, regimes = _compare(ctrl, ref, "impedance")
    # the sequence visits every regime, so no term hides behind a limit
    assert np.any(want["environment_force_N"] < 0) and np.any(want["environment_force_N"] == 0)
    band = ref.t["velocity_band"]
    assert np.any(np.abs(meas[:, 2]) < band) and np.any(np.abs(meas[:, 2]) > band)
    assert 0 < regimes["clipped"] < TICKS
    if loop is not None:
        assert 0 < regimes["saturated"] < TICKS


# -- admittance family ---------------------------------------------------------------------
def _servo(name, d, p):
    """admittance_law.py: m_v, b_v default a quarter of the device's; K_p = m w^2, K_d =
    max(0, 2 (0.7) m w - b). Then each architecture's docstring."""
    w = 2 * math.pi * p.servo_frequency
    m, b, fg = d.mass, d.damping, _weight(d, p)
    mv = 0.25 * m if p.virtual_mass is None else p.virtual_mass
    bv = 0.25 * b if p.virtual_damping is None else p.virtual_damping
    kp = m * w**2 if p.position_gain is None else p.position_gain
    kd = max(0.0, 1.4 * m * w - b) if p.velocity_gain is None else p.velocity_gain
    t = {"mv": mv, "bv": bv, "kp": kp, "kd": kd, "mff": 0.0, "bff": 0.0, "bfb": 0.0, "fg": 0.0}
    if name == "position-admittance":  # fig. 1.8: F_m = K (x_v - x)
        return t
    mh = m if getattr(p, "model_mass", None) is None else p.model_mass
    bh = b if getattr(p, "model_damping", None) is None else p.model_damping
    if name == "hapticmaster-admittance":  # F_m = Kp e + Kd e' + m a_v + b v_v + F_g
        return {**t, "mff": mh, "bff": bh, "fg": fg}
    if name == "cobotic-admittance":
        # F_m = m (a_v + k_v e' + k_x e) + b v + F_g, k_x = w^2, k_v = 1.4 w
        kx = w**2 if p.position_gain is None else p.position_gain / mh
        kv = 1.4 * w if p.velocity_gain is None else p.velocity_gain / mh
        return {**t, "kp": mh * kx, "kd": mh * kv, "mff": mh, "bfb": bh, "fg": fg}
    if name == "lqr-admittance":
        # lqr_admittance.py, q_v = 0: K_p = sqrt(q_e / r), K_d = sqrt(b^2 + 2 m K_p) - b
        assert p.velocity_weight == 0.0
        kp = math.sqrt(p.position_weight / p.force_weight)
        return {**t, "kp": kp, "kd": math.sqrt(b * b + 2 * m * kp) - b, "mff": m, "bff": b,
                "fg": fg}
    raise AssertionError(f"no reference servo terms for {name}: add them from its docstring")


ADMITTANCE = sorted(n for n, c in REGISTRY.items() if issubclass(c, AdmittanceArchitecture))
#: the architectures with a law of their own, each pinned by a test below
OWN_LAW = ["adaptive-compensated-impedance", "disturbance-observer-impedance",
           "voltage-profile"]


def test_every_architecture_of_the_registry_is_pinned_here():
    assert sorted(IMPEDANCE + ADMITTANCE + OWN_LAW) == sorted(REGISTRY)
ADMITTANCE_EXPLICIT = {
    "position-admittance": {"virtual_mass": 60.0, "virtual_damping": 900.0,
                            "position_gain": 4.0e5, "velocity_gain": 9.0e3,
                            "current_loop": True},
    "hapticmaster-admittance": {"model_mass": 300.0, "model_damping": 9000.0,
                                "servo_frequency": 5.0},
    "cobotic-admittance": {"model_mass": 250.0, "model_damping": 8000.0,
                           "position_gain": 3.0e5, "velocity_gain": 2.0e4},
    "lqr-admittance": {"position_weight": 4.0e8, "force_weight": 1.0e-3},
}


def test_every_admittance_architecture_has_reference_terms():
    assert sorted(ADMITTANCE_EXPLICIT) == ADMITTANCE


@pytest.mark.parametrize("explicit", [False, True], ids=["defaults", "explicit"])
@pytest.mark.parametrize("name", ADMITTANCE)
def test_admittance_law_matches_its_docstring_to_round_off(name, explicit):
    d, cls = _device(), REGISTRY[name]
    params = cls.Params(**(ADMITTANCE_EXPLICIT[name] if explicit else {}))
    ctrl = cls(params, d, _environment(), PERIOD)
    ref = AdmittanceReference(d, [WALL], PERIOD, _servo(name, d, params), _loop(d, params))
    _, want, regimes = _compare(ctrl, ref, "admittance")
    xv = want["virtual_position_m"]
    assert np.any(xv > WALL[0]) and np.any(xv < WALL[0])  # the virtual model met the wall
    assert regimes["clipped"] < TICKS


# -- robust and adaptive -------------------------------------------------------------------
@pytest.mark.parametrize("explicit", [False, True], ids=["defaults", "explicit"])
def test_disturbance_observer_matches_its_docstring_to_round_off(explicit):
    d, cls = _device(), REGISTRY["disturbance-observer-impedance"]
    kw = {"nominal_mass": 300.0, "nominal_damping": 1.0e4, "observer_bandwidth": 90.0,
          "observer_damping": 0.9, "current_loop": True} if explicit else {}
    params = cls.Params(**kw)
    ctrl = cls(params, d, _environment(), PERIOD)
    mn = kw.get("nominal_mass", d.mass)
    bn = kw.get("nominal_damping", d.damping)
    ref = ObserverReference(d, [WALL], PERIOD, mn, bn, kw.get("observer_bandwidth", 60.0),
                            kw.get("observer_damping", 0.75), _loop(d, params))
    # Tustin's difference equation of Q (m s^2 + b s) on the position cancels terms of
    # ~1e8 N (the state space the kernel runs does not): round-off is ~1e-8 N here
    _, _, regimes = _compare(ctrl, ref, "impedance", tolerance=1e-7)
    assert 0 < regimes["clipped"] < TICKS


@pytest.mark.parametrize("explicit", [False, True], ids=["defaults", "explicit"])
def test_adaptive_compensation_matches_its_docstring_to_round_off(explicit):
    d, cls = _device(), REGISTRY["adaptive-compensated-impedance"]
    kw = {"initial_mass": 200.0, "initial_damping": 5000.0, "initial_coulomb": 3.0,
          "initial_weight": 2.0, "initial_covariance": 50.0, "forgetting": 0.99,
          "regressor_cutoff": 80.0, "velocity_band": 1e-3, "viscous_share": 0.6} if (
        explicit) else {}
    params = cls.Params(**kw)
    ctrl = cls(params, d, _environment(), PERIOD)

    def a(cutoff):  # exp(-w_c T), the sensors' first-order filter
        return math.exp(-cutoff * PERIOD)

    ref = AdaptiveReference(
        d, [WALL], PERIOD, a(d.current_sensor.current_filter_cutoff),
        a(d.force_sensor.force_filter_cutoff), a(kw.get("regressor_cutoff", 30.0)),
        kw.get("forgetting", 0.9995), kw.get("velocity_band", 2e-4),
        kw.get("viscous_share", 0.9),
        [kw.get(k, v) for k, v in (("initial_mass", 100.0), ("initial_damping", 1000.0),
                                   ("initial_coulomb", 0.0), ("initial_weight", 0.0))],
        kw.get("initial_covariance", 1.0e6), loop=None)
    _, want, _ = _compare(ctrl, ref, "impedance")
    assert np.all(np.diff(want["damping_estimate_Ns_per_m"]) != 0)  # the estimator moves


def test_voltage_profile_plays_its_signal_at_the_nearest_tick_and_holds_the_last():
    """voltage_profile.py: ``duty_k = signal(k T)``, the last value held after the end."""
    from hapticlab.signals import Sine

    cls = REGISTRY["voltage-profile"]
    sine = Sine(amplitude=0.4, frequency=3.0, offset=0.1, phase=0.2)
    ctrl = cls(cls.Params(profile=sine, duration=0.1), _device(), Environment(()), PERIOD)
    state, meas = ctrl.initial_state(), ctrl.new_measurement()
    for k, jitter in ((0, 0.0), (17, 0.3), (42, -0.4), (100, 0.0), (150, 0.0)):
        meas[0] = (k + jitter) * PERIOD
        duty = ctrl.step(state, meas)[0]
        kk = min(k, 100)  # the table covers 0 .. duration
        assert duty == pytest.approx(0.1 + 0.4 * math.sin(2 * math.pi * 3.0 * kk * PERIOD
                                                          + 0.2), abs=1e-12)


def test_sensor_conditioning_follows_its_docstring():
    """sensors.py: backward-difference velocity (0 at the first sample) through
    ``exp(-w_v T)``, current and force through ``y_k = a y_{k-1} + (1 - a) u_k``,
    ``a = exp(-w_c T)``, states from zero; the encoder floors to its quantum."""
    from hapticlab.device.sensors import condition, pack_sensors, transduce

    d = _device().with_overrides({"velocity_filter_cutoff": 200.0, "force_offset": 1.5,
                                  "force_noise": 0.2, "current_noise": 0.1})
    p = pack_sensors(d.encoder, d.current_sensor, d.force_sensor, d.ratio, PERIOD)
    av, ai, af = (math.exp(-w * PERIOD) for w in (200.0, 37.0, 10.0))
    quantum = d.ratio * 2 * math.pi / d.encoder.counts_per_rev
    state, raw, meas = np.zeros(5), np.zeros(3), np.zeros(5)
    rng = np.random.default_rng(3)
    vel = cur = frc = prev = 0.0
    for k in range(200):
        x, i, f = 0.01 * math.sin(7.0 * k * PERIOD), rng.normal(2.0, 1.0), rng.normal(5, 3)
        ni, nf = rng.standard_normal(2)
        transduce(p, x, i, f, ni, nf, raw)
        assert raw[0] == math.floor(x / quantum) * quantum
        assert raw[1] == pytest.approx(i + 0.1 * ni, abs=1e-12)
        assert raw[2] == pytest.approx(f + 1.5 + 0.2 * nf, abs=1e-12)
        condition(p, state, k * PERIOD, raw, meas)
        vel = 0.0 if k == 0 else av * vel + (1 - av) * (raw[0] - prev) / PERIOD
        prev = raw[0]
        cur, frc = ai * cur + (1 - ai) * raw[1], af * frc + (1 - af) * raw[2]
        np.testing.assert_allclose(meas, [k * PERIOD, raw[0], vel, cur, frc], rtol=1e-12,
                                   atol=1e-12)


def test_documented_defaults():
    """The defaults the docstrings state (the law tests above read the others from the
    parameters): the thesis listing's current loop ``w1 = 300``, ``w2 = 250`` rad/s
    (current_loop_impedance.py), ``zeta = 0.7`` (design_current_loop), ``zeta_q = 0.75``
    (disturbance_observer.py), ``b_u = 10`` N*s/m (user_contact_compensation.py), ``K = 1``
    (hybrid.py), ``s_b = 0.9`` (adaptive_compensation.py), and ``q_e = 1e8``, ``r = 1e-4``
    giving ``K_p = 1e6`` N/m (lqr_admittance.py)."""
    p = REGISTRY["current-loop-impedance"].Params()
    assert (p.omega1, p.omega2, p.zeta) == (300.0, 250.0, 0.7)
    assert REGISTRY["disturbance-observer-impedance"].Params().observer_damping == 0.75
    assert REGISTRY["user-contact-compensated-impedance"].Params().user_damping == 10.0
    assert REGISTRY["hybrid-impedance"].Params().gain == 1.0
    assert REGISTRY["adaptive-compensated-impedance"].Params().viscous_share == 0.9
    lqr = REGISTRY["lqr-admittance"].Params()
    assert math.sqrt(lqr.position_weight / lqr.force_weight) == pytest.approx(1.0e6)
