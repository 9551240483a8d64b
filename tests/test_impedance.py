"""Rendered impedance: the thesis's formulas as transfer functions, and identification."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hapticlab.analysis.impedance import compare_impedance, formula_impedance
from hapticlab.cli import main
from hapticlab.controllers import REGISTRY
from hapticlab.device import get_preset
from hapticlab.environment import Environment

P = 0.009 / (2 * np.pi)
M = (0.511 * P**2 + 814.4e-6) / P**2  # the listing's Jtot / P^2
B = 0.03 / P**2


def _ctrl(name, device=None, **params):
    device = device or get_preset("kth-ballscrew")
    cls = REGISTRY[name]
    return cls(cls.Params(**params), device, Environment(()), 1e-3)


@pytest.mark.parametrize("name,expected", [
    ("open-loop-impedance", lambda s: M * s**2 + B * s),  # fig. 1.4
    ("force-feedforward-impedance", lambda s: (M * s**2 + B * s) / 3),  # fig. 1.5, K = 2
    ("motion-feedback-impedance", lambda s: (M * s**2 + B * s) / 2),  # fig. 1.6a
    ("hybrid-impedance", lambda s: (M * s**2 + B * s) / 4),  # fig. 1.6b, K = 1
])
def test_formula_is_the_thesis_expression(name, expected):
    tf = formula_impedance(_ctrl(name))
    for w in (0.5, 5.0, 50.0):
        assert tf(1j * w) == pytest.approx(expected(1j * w), rel=1e-9)


def test_identified_open_loop_impedance_is_the_device_plus_its_winding():
    """Open loop holds 0 V in free space: the shorted winding adds ``k_t k_e/(R P^2)`` of
    damping to ``Z_m`` (quasi-static: L/R = 0.3 ms). The identified F/X matches that
    closed form within 3% over the band; the thesis's formula, without it, is off by the
    winding's share."""
    out = compare_impedance(_ctrl("open-loop-impedance"))
    assert out["valid"] and out["warnings"] == []
    assert out["stability"]["linear_stable"] is True
    f = np.array(out["frequency_Hz"])
    s = 2j * np.pi * f
    with_winding = M * s**2 + (B + 52.5e-3 * 0.0524 / (2.07 * P**2)) * s
    ident = np.array(out["identified_magnitude_N_per_m"])
    np.testing.assert_allclose(ident, np.abs(with_winding), rtol=0.03)


def test_cli(tmp_path, capsys):
    png = tmp_path / "z.png"
    assert main(["impedance", "position-admittance", "--plot", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    shown = out if out["valid"] else out["unvalidated"]
    assert len(out["frequency_Hz"]) == len(shown["complex_relative_difference"]) > 10
    assert isinstance(out["warnings"], list) and (out["valid"] or out["warnings"])
    assert out["plot"] == str(png) and out["band_Hz"] == [0.5, 10.0]
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert main(["impedance", "no-such-architecture"]) == 2
    assert "is not allowed" in capsys.readouterr().err


@pytest.mark.parametrize("argv,words", [
    (["open-loop-impedance", "--band", "5:1"], "--band = '5:1' is not allowed"),
    (["open-loop-impedance", "--band", "0.5"], "--band = '0.5' is not allowed"),
    (["open-loop-impedance", "--band", "0.5:600"], "Nyquist frequency 500 Hz"),
    (["open-loop-impedance", "--band", "0.5:500"], "Nyquist frequency 500 Hz"),
    (["open-loop-impedance", "--band", "0.001:10"], "at least 0.01 Hz"),
    ([], "give ARCH"),
    (["open-loop-impedance", "--scenario", "examples/push_wall.toml"], "not both"),
    (["--scenario", "examples/push_wall.toml", "--wall-stiffness", "1e4"],
     "do not go with --scenario"),
    (["--scenario", "examples/wall.toml"], "wall at 0.025 m, wall at -0.025 m"),
])
def test_bad_input_is_one_line(argv, words, capsys):
    """Each bad value: exit 2, one line on stderr naming the flag and what is allowed."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    argv = [str(root / a) if a.startswith("examples/") else a for a in argv]
    try:
        code = main(["impedance", *argv])
    except SystemExit as stop:  # argparse's own checks (the --band format) exit
        code = stop.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert words in err and len(err.splitlines()) == 1, err


def test_scenario_gives_the_gains_wall_and_hand(tmp_path, capsys):
    """``--scenario``: force feed-forward with the scenario's K = 1 (not the default 2),
    variant b, in its 1e4 N/m wall at 10 mm, held by its hand (2000 N/m, 10 N*s/m). The
    formula is the thesis's fig. 1.5b ``(Z_m + K Z_e)/(1 + K)`` plus the hand's ``Z_u``,
    evaluated here; the identified ``F_ref/X`` (the multisine through the grasp) is
    within 1% of the sampled-loop model; the band is the one asked."""
    path = tmp_path / "ff.toml"
    path.write_text("""
[device]
preset = "kth-ballscrew"
[controller]
architecture = "force-feedforward-impedance"
gain = 1.0
variant = "b"
[environment]
objects = [ { type = "wall", position = 0.01, side = 1, stiffness = 1.0e4 } ]
[operator]
type = "hand"
stiffness = 2000.0
damping = 10.0
motion = { type = "hold", level = 0.0 }
""")
    assert main(["impedance", "--scenario", str(path), "--band", "0.5:50", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    f = np.array(out["frequency_Hz"])
    assert f[0] == pytest.approx(0.5) and f[-1] == pytest.approx(50.0) and f.size == 24
    s = 2j * np.pi * f
    z_m, z_e, z_u = M * s**2 + B * s, 1.0e4, 2000.0 + 10.0 * s
    np.testing.assert_allclose(out["formula_magnitude_N_per_m"],
                               np.abs(z_u + (z_m + 1.0 * z_e) / 2.0), rtol=1e-9)
    assert out["valid"], out["warnings"]
    assert max(out["model_complex_relative_difference"]) < 0.01
    assert out["hand_stiffness_N_per_m"] == 2000.0 and out["scenario"] == str(path)
    assert out["margins"]["gain_margin"] > 1.0


def test_disturbance_observer_renders_its_nominal_model():
    """``Z = (1 - Q) Z_m + Q Z_n``: with a nominal mass half the device's, the formula
    tends to ``Z_n`` below the observer's bandwidth and to ``Z_m`` above it, and the
    engine's identified impedance follows it (fast sensor filters: the formula, like
    the thesis's, assumes the force asked is the force made)."""
    device = get_preset("kth-ballscrew").with_overrides({"current_filter_cutoff": 1000.0,
                                                         "force_filter_cutoff": 1000.0})
    ctrl = _ctrl("disturbance-observer-impedance", device, nominal_mass=M / 2)
    tf = formula_impedance(ctrl)
    low, high = 2j * np.pi * 0.05, 2j * np.pi * 500.0
    assert tf(low) == pytest.approx(M / 2 * low**2 + B * low, rel=1e-3)
    assert tf(high) == pytest.approx(M * high**2 + B * high, rel=2e-2)
    out = compare_impedance(ctrl)
    assert np.median(out["complex_relative_difference"]) < 0.1


def test_in_contact_the_wall_adds_Z_e():
    """Pushed into a 1e5 N/m wall the open-loop device shows ``Z_m + Z_e`` (thesis fig.
    1.4, plus the shorted winding's damping), identified within 3%; a force feed-forward
    of gain 2 (fig. 1.5b) shows ``(Z_m + 2 Z_e)/3``."""
    from hapticlab.environment import Wall

    device = get_preset("kth-ballscrew")
    env = Environment((Wall(0.0, 1.0, 1.0e5),))
    cls = REGISTRY["open-loop-impedance"]
    out = compare_impedance(cls(cls.Params(), device, env, 1e-3))
    f = np.array(out["frequency_Hz"])
    s = 2j * np.pi * f
    expected = M * s**2 + (B + 52.5e-3 * 0.0524 / (2.07 * P**2)) * s + 1.0e5
    np.testing.assert_allclose(out["identified_magnitude_N_per_m"], np.abs(expected),
                               rtol=0.03)
    ff = REGISTRY["force-feedforward-impedance"]
    ctrl = ff(ff.Params(variant="b", gain=2.0), device, env, 1e-3)
    tf = formula_impedance(ctrl, wall_stiffness=1.0e5)
    for w in (1.0, 10.0):
        z_m = M * (1j * w) ** 2 + B * 1j * w
        assert tf(1j * w) == pytest.approx((z_m + 2 * 1.0e5) / 3, rel=1e-9)


def test_a_soft_wall_is_measured_within_the_travel():
    """The thesis's own 20 N/cm wall: the constant push is scaled so that its equilibrium
    (push / K) lies halfway to the +50 mm end stop, and the device still shows
    ``Z_m + Z_e`` (plus the shorted winding's damping) within 3%; the TCP never
    reaches the stop."""
    from hapticlab.environment import Wall

    device = get_preset("kth-ballscrew")
    cls = REGISTRY["open-loop-impedance"]
    env = Environment((Wall(0.0, 1.0, 2000.0),))
    out = compare_impedance(cls(cls.Params(), device, env, 1e-3))
    assert out["valid"], out["warnings"]
    s = 2j * np.pi * np.array(out["frequency_Hz"])
    expected = M * s**2 + (B + 52.5e-3 * 0.0524 / (2.07 * P**2)) * s + 2000.0
    np.testing.assert_allclose(out["identified_magnitude_N_per_m"], np.abs(expected),
                               rtol=0.03)


# -- is the identified figure a measurement? (issue 7) -----------------------------
def _in_wall(name, stiffness=1.0e5, **params):
    from hapticlab.environment import Wall

    cls = REGISTRY[name]
    return cls(cls.Params(**params), get_preset("kth-ballscrew"),
               Environment((Wall(0.0, 1.0, stiffness),)), 1e-3)


def test_unstable_force_feedforward_in_a_wall_is_not_reported():
    """Force feed-forward, K = 2 (the default), pushed into a 1e5 N/m wall: the issue
    found it linearly unstable. Confirmed here by the engine alone: under a constant
    5 N push, which a stable loop holds still 50 um into the wall (the open-loop law
    does, to within a few encoder counts), it oscillates 0.6 mm peak to peak without
    decaying: it has grown from rest into a limit cycle. The output gives no
    identified figure and says why."""
    from hapticlab.engine import Simulation, simulate
    from hapticlab.operator import ForceOperator
    from hapticlab.signals import Hold

    def swing(name):
        ctrl = _in_wall(name)
        res = simulate(ctrl.device, ctrl, ForceOperator(Hold(5.0)),
                       Simulation(duration=6.0, initial_position=5.0 / 1.0e5))
        x = res["position_m"]
        return np.ptp(x[2000:3000]), np.ptp(x[5000:6000])

    held, settled = swing("open-loop-impedance")
    assert settled < 1e-6 and settled <= held
    middle, late = swing("force-feedforward-impedance")
    assert late > 3e-4 and late > 0.9 * middle

    ctrl = _in_wall("force-feedforward-impedance")
    out = compare_impedance(ctrl)
    assert out["valid"] is False
    assert out["identified_magnitude_N_per_m"] is None and out["unvalidated"] is None
    assert out["stability"]["linear_stable"] is False
    assert any("unstable" in w for w in out["warnings"])
    json.dumps(out)


def test_saturating_motion_feedback_is_flagged():
    """Motion feedback in free space saturates about 20% of the time (the issue's own
    measurement); the output says so and gives no identified figure as valid."""
    cls = REGISTRY["motion-feedback-impedance"]
    out = compare_impedance(_ctrl("motion-feedback-impedance"))
    assert out["valid"] is False and out["identified_magnitude_N_per_m"] is None
    assert 0.1 < out["linearity"]["saturated_fraction"] < 0.3
    assert any("saturates" in w for w in out["warnings"])
    assert cls.name == out["architecture"]


def test_saturation_of_a_stable_loop_is_flagged():
    """Force feed-forward in free space is stable. With 4 N per line on 24 lines the
    multisine peaks near 150 N (Schroeder phases, crest factor about 1.6 on 68 N RMS);
    K = 2 asks the motor for twice the 10 rad/s-filtered force, and holding more than
    the 273 N stall force needs more than the 15.4 V supply (R i > U), however small the
    back-EMF (under 1 V at the few cm/s this mass moves). The test computes that demand
    from the multisine through scipy's filter; the output must flag the saturation."""
    from scipy.signal import lfilter

    from hapticlab.signals import Multisine

    amp, gain, T = 4.0 * 272.676 / 96, 2.0, 1e-3
    t = np.arange(0, 10.0, T)
    force = Multisine(amp * 4, 0.5, 10.0, 24, 10.0).value(t)
    a = np.exp(-10.0 * T)
    filtered = lfilter([1 - a], [1, -a], np.tile(force, 3))[-t.size:]
    demand = np.max(np.abs(gain * filtered))
    assert demand > 1.5 * 272.676
    ctrl = _ctrl("force-feedforward-impedance")
    clean = compare_impedance(ctrl)
    assert clean["valid"] and clean["linearity"]["saturated_fraction"] == 0.0
    out = compare_impedance(ctrl, amplitude=amp * 4)
    assert out["valid"] is False and out["unvalidated"] is not None
    assert out["linearity"]["saturated_fraction"] > 0.0
    assert any("saturates" in w for w in out["warnings"])


def _current_loop_in_wall_model(stiffness, frequency_Hz, T=1e-3):
    """X/F at the lines, and the discrete closed-loop poles, of the current loop
    rendering a wall, written here from the plant's equations and the thesis's PI
    design (``s_1 = L (w_1 + w_2) - R``, ``s_0 = L w_1 w_2``, ``t_0 = L w_2``; w = 300,
    250 rad/s): the plant ``M v' = (k_t/P) i - B v + F``, ``L i' = u - R i - (k_e/P) v``
    sampled with a zero-order hold (python-control), the PI ``u = (t_0 (s + w_1)
    i_ref - (s_1 s + s_0) i_f)/s`` by Tustin, the current filter ``y_k = a y_(k-1) +
    (1 - a) i_k`` (a = exp(-37 T)), and ``i_ref = -P k x / k_t``."""
    import control as ct

    R, L, kt, ke, w1, w2 = 2.07, 0.62e-3, 0.0525, 0.0524, 300.0, 250.0
    s1, s0, t0 = L * (w1 + w2) - R, L * w1 * w2, L * w2
    A = [[0, 1, 0], [0, -B / M, kt / (P * M)], [0, -ke / (P * L), -R / L]]
    Bm = [[0, 0], [0, 1 / M], [1 / L, 0]]  # inputs u, F
    plant = ct.c2d(ct.ss(A, Bm, [[1, 0, 0], [0, 0, 1]], 0), T, "zoh")
    c_ref = ct.c2d(ct.tf([t0, t0 * w1], [1, 0]), T, "tustin")
    c_fb = ct.c2d(ct.tf([s1, s0], [1, 0]), T, "tustin")
    a = np.exp(-37.0 * T)
    filt = ct.tf([1 - a, 0], [1, -a], T)
    g_x = c_ref * (-P * stiffness / kt)  # u per x
    g_i = -c_fb * filt                    # u per i
    out = []
    for f in frequency_Hz:
        z = np.exp(2j * np.pi * f * T)
        Pz = plant(z)                     # outputs (x, i) per inputs (u, F)
        gx, gi = g_x(z), g_i(z)
        # [x, i] = Pz[:, 0] u + Pz[:, 1] F, u = gx x + gi i
        Mx = np.eye(2) - np.outer(Pz[:, 0], [gx, gi])
        out.append(np.linalg.solve(Mx, Pz[:, 1])[0])
    return np.array(out)


def test_lightly_damped_current_loop_in_a_wall_gets_a_long_enough_record(tmp_path):
    """The current loop in a 1e5 N/m wall leaves a 4.6 Hz pair with zeta = 0.007 (the
    issue; about 5 s time constant). A 10 s record leaves 26% error at 4.6 Hz; the
    record chosen from the poles must settle it: the identified F/X matches the
    sampled-loop model written in this test within 2% at every line.

    The differences are labelled (issue 19): against the formula ``Z_m + Z_e`` (fig. 1.4
    with an ideal current loop, evaluated here) the reference's magnitudes differ by 2%
    at 4 Hz while the complex difference is 63%, and 90% at the resonance; the figure
    is a valid measurement, and a warning says the formula leaves out the sampling, the
    current loop, the sensor filters and back-EMF. The model column (the engine's
    linearized loop) is within 1% of the identified figure. The Bode plot labels the
    ticks between decades."""
    ctrl = _in_wall("current-loop-impedance")
    out = compare_impedance(ctrl)
    assert out["valid"]
    f = np.array(out["frequency_Hz"])
    reference = 1.0 / _current_loop_in_wall_model(1.0e5, f)
    np.testing.assert_allclose(out["identified_magnitude_N_per_m"], np.abs(reference),
                               rtol=0.02)
    assert out["record"]["settle_s"] >= 25.0  # 5 time constants of 5 s

    s = 2j * np.pi * f
    formula = M * s**2 + B * s + 1.0e5
    mag = (np.abs(reference) - np.abs(formula)) / np.abs(formula)
    phase = np.degrees(np.angle(reference / formula))
    np.testing.assert_allclose(out["magnitude_relative_difference"], mag, atol=0.02)
    np.testing.assert_allclose(out["phase_difference_deg"], phase, atol=2.0)
    np.testing.assert_allclose(out["complex_relative_difference"],
                               np.abs(reference - formula) / np.abs(formula), atol=0.03)
    at4 = int(np.argmin(np.abs(f - 4.0)))
    assert abs(mag[at4]) < 0.03 and np.abs(reference - formula)[at4] / abs(formula[at4]) > 0.5
    assert out["formula_check"]["agrees"] is False
    assert out["formula_check"]["max_magnitude_difference"] == pytest.approx(
        np.max(np.abs(mag)), abs=0.02)
    assert len(out["warnings"]) == 1
    assert all(w in out["warnings"][0] for w in ("sampling", "current loop", "back-EMF"))
    assert max(out["model_complex_relative_difference"]) < 0.01

    from hapticlab.plots.bode_plot import bode_figure

    fig = bode_figure(out)
    fig.canvas.draw()
    phase_ax = fig.axes[1]
    minor = {t.get_text() for t in phase_ax.xaxis.get_ticklabels(minor=True)}
    assert {"0.5", "2", "5"} <= minor
    mag_minor = {t.get_text() for t in fig.axes[0].yaxis.get_ticklabels(minor=True)}
    assert {"200000", "500000"} <= mag_minor


def test_short_run_cap_on_the_lightly_damped_case_is_flagged():
    """Capped at 30 s, the same run cannot settle a 5 s time constant: the output says so
    instead of giving the figure as valid."""
    out = compare_impedance(_in_wall("current-loop-impedance"), max_duration=30.0)
    assert out["valid"] is False
    assert any("capped" in w for w in out["warnings"])


def test_position_admittance_in_contact_shows_both_formulas():
    """In contact the thesis's fig. 1.8 formula ``F/X = Z_e (Z_m + K)/(K + Z_e)`` (force
    source, ``Z_u = 0``) has the wall alone as ``Z_e``; hapticlab keeps the virtual
    model in series. Both come out, labelled; the thesis's is evaluated here from its
    expression, and they are about 4x apart at 10 Hz (the issue)."""
    from hapticlab.environment import Wall

    device = get_preset("kth-ballscrew")
    cls = REGISTRY["position-admittance"]
    ctrl = cls(cls.Params(), device, Environment((Wall(0.0, 1.0, 1.0e5),)), 1e-3)
    kp, kd = ctrl.params.gains(device)
    out = compare_impedance(ctrl)
    f = np.array(out["frequency_Hz"])
    s = 2j * np.pi * f
    zm, ze, k = M * s**2 + B * s, 1.0e5 + 0 * s, kp + kd * s
    np.testing.assert_allclose(out["thesis_formula_magnitude_N_per_m"],
                               np.abs(ze * (zm + k) / (k + ze)), rtol=1e-6)
    assert "fig. 1.8" in out["thesis_formula_label"] and out["formula_label"]
    ratio = out["thesis_formula_magnitude_N_per_m"][-1] / out["formula_magnitude_N_per_m"][-1]
    assert 2.0 < max(ratio, 1 / ratio) < 8.0


def test_text_shows_the_columns_poles_margins_and_plot(tmp_path, capsys):
    """The text names each difference, lists the loop's poles (the largest modulus is
    the JSON's) and margins, and says where the plot went."""
    png = tmp_path / "z.png"
    argv = ["impedance", "open-loop-impedance", "--wall-stiffness", "2000"]
    assert main(argv + ["--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert main(argv + ["--plot", str(png)]) == 0
    text = capsys.readouterr().out
    for words in ("|Z| diff", "phase diff", "complex diff", "|Z_id - Z_f|/|Z_f|",
                  "poles of the sampled loop", f"{out['stability']['max_pole_magnitude']:.6f}",
                  "gain margin", "broken at the actuator", f"plot: {png}"):
        assert words in text, words
    assert png.read_bytes()[:4] == b"\x89PNG"
