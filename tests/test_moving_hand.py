"""The moving task-space hand (operator.TaskSpaceHand's signals per axis) on the n-joint
tick, against numbers from elsewhere:

* the closed-form forced response of a one-joint slider (a 1-DoF preset as one joint,
  hapticlab.device.as_articulated) in free space, its law silent (duty 0: the winding
  shorted through R), written here from the physics: the mass ``m``, the viscous ``b``,
  the motor's force per ampere ``k_f`` and volts per m/s ``k_e``, ``L`` and ``R`` give the
  admittance ``Y(s) = 1 / (m s + b + k_f k_e / (L s + R))``; a hand ``F = f(t) + K (a(t)
  - x) + B (a'(t) - v)`` gives ``X = (F_f + (K + B s) A) / (s / Y(s) + B s + K)``. What
  each sampling convention does to a sinusoid of frequency ``w`` is a closed form too:
  the exact path's first-order hold between sub-step boundaries ``h`` passes its
  fundamental times ``sinc^2(w h / 2)`` (a triangle kernel), the stepped methods' hand
  sampled at ``t_k`` and held over ``T`` times ``sinc(w T / 2) e^(-j w T / 2)`` (the
  zero-order hold), ``sinc(x) = sin(x) / x``;
* the 1-DoF engine (engine/simulate.py) on the 1-DoF examples with their own moving hands
  (a sine, a chirp, a force ramp, a CSV trajectory), within the golden test's bounds;
* tests/articulated_reference.py (the plain Python loop) with a moving hand on the
  PHANToM (RK4) and on one linear joint (the exact path), bit for bit in practice;
* the scenario file's motion fields, refused in one line naming the field (exit 2).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from articulated_reference import reference_run

import hapticlab
from hapticlab.cli import main
from hapticlab.controllers.task_registry import get_task_law
from hapticlab.device import get_preset
from hapticlab.device.as_articulated import as_articulated
from hapticlab.device.sensors import ForceSensor
from hapticlab.engine import simulate
from hapticlab.engine.articulated_run import one_dof_signals, simulate_articulated
from hapticlab.environment.objects import Wall
from hapticlab.environment.plane import Plane, planes_table
from hapticlab.errors import ParameterError
from hapticlab.operator import TaskSpaceHand
from hapticlab.params import build
from hapticlab.scenario import scenario_from_dict
from hapticlab.signals import Chirp, Hold, Ramp, Sine

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
PERIOD = 1e-3
N_SUB = 10


def sinc(x: float) -> float:
    return 1.0 if x == 0.0 else math.sin(x) / x


def fit_phasor(t: np.ndarray, y: np.ndarray, w: float) -> complex:
    """The complex amplitude ``Y`` of ``y = Re(Y e^(j w t)) + c`` by least squares."""
    basis = np.column_stack([np.cos(w * t), -np.sin(w * t), np.ones_like(t)])
    (re, im, _c), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(re, im)


def frictionless(preset: str):
    """The 1-DoF preset without dry friction (the closed form is linear) and its joint."""
    one = get_preset(preset).with_overrides({"coulomb_friction": 0.0, "static_friction": 0.0})
    return one, as_articulated(one)


def silent_law(device):
    """open-loop-impedance with nothing to render and no compensation: duty 0."""
    cls = get_task_law("open-loop-impedance")
    return cls(cls.Params(gravity_compensation=False, back_emf_compensation=False), device,
               planes_table([], device.task_dim), PERIOD, 0)


def slider_response(one, s: complex, K: float, B: float) -> tuple[complex, complex]:
    """``X / F_f`` and ``X / A`` of the shorted slider held by the hand (the docstring)."""
    m, b = one.mass, one.damping
    L, R = one.motor.inductance, one.motor.resistance
    z_device = m * s * s + b * s + s * one.force_per_current * one.emf_per_velocity / (
        L * s + R)
    den = z_device + B * s + K
    return 1.0 / den, (K + B * s) / den


@pytest.mark.parametrize("frequency_Hz", [5.0, 20.0])
def test_a_moving_anchor_on_the_exact_path_is_the_closed_form(frequency_Hz):
    """The slider (phantom-premium as one joint, 70 g) held by K = 300 N/m, B = 2 N*s/m to
    an anchor ``x0 + 2 mm sin(w t + 0.3)`` plus a force ``0.1 sin(w t)``: after 1 s (the
    slowest pole at -19.6 1/s has decayed to 3e-9) the TCP's phasor is the closed form's
    times the first-order hold's ``sinc^2(w h / 2)``, to 1e-8 of it (measured 2.8e-10 at
    5 Hz, 2.5e-10 at 20 Hz; without the hold's factor 8.2e-7 and 1.3e-5): what is left
    is the hold's images at ``n / h +- f`` read as ``f`` at the samples (through the
    mechanism's ``1/s^2`` and the triangle's ``sinc^2``, ``(f h)^4`` of the response) and
    round-off."""
    one, device = frictionless("phantom-premium")
    w = 2.0 * math.pi * frequency_Hz
    K, B, x0 = 300.0, 2.0, 0.003
    hand = TaskSpaceHand(force=(Sine(amplitude=0.1, frequency=frequency_Hz),),
                         anchor=(Sine(amplitude=0.002, frequency=frequency_Hz, offset=x0,
                                      phase=0.3),), stiffness=(K,), damping=(B,))
    run = simulate_articulated(device, silent_law(device), hand, 1.6, PERIOD, N_SUB, [0.0])
    assert run.meta["method"] == "exact"
    t, x = run["time_s"], run["tcp_position_m.x"]
    keep = t >= 1.0
    got = fit_phasor(t[keep], x[keep], w)
    per_force, per_anchor = slider_response(one, 1j * w, K, B)
    # a sin(w t + phi) is Re(a e^(j(phi - pi/2)) e^(j w t))
    expected = (per_force * 0.1 * np.exp(-0.5j * np.pi)
                + per_anchor * 0.002 * np.exp(1j * (0.3 - 0.5 * np.pi)))
    expected *= sinc(w * PERIOD / N_SUB / 2.0) ** 2
    assert abs(got - expected) <= 1e-8 * abs(expected), (got, expected)
    assert np.mean(x[keep]) == pytest.approx(x0, abs=1e-9)  # the anchor's offset holds it


@pytest.mark.parametrize("frequency_Hz", [5.0, 20.0])
def test_a_moving_force_on_a_stepped_method_is_sampled_and_held(frequency_Hz):
    """The same slider under a pure force ``0.2 sin(w t)`` (K = B = 0) stepped by RK4: the
    hand is sampled at ``t_k`` and held, a staircase whose spectrum is the sine's at every
    ``w_n = w + n w_s`` (``w_s = 2 pi / T``) times ``sinc(w_n T / 2) e^(-j w_n T / 2)``;
    at the samples ``t_k`` every ``w_n`` reads as ``w``, so the velocity's phasor there is
    exactly ``sum_n j w_n Y(j w_n) sinc(w_n T / 2) e^(-j w_n T / 2) F``, summed here over
    ``|n| <= 4000`` (the terms fall as ``1/n^2``, the tail as ``1/N``). The ``n = 0`` term
    alone (the hold's lag, 3.6 degrees at 20 Hz) misses by 8.7e-5 at 5 Hz and 1.3e-3 at
    20 Hz, ``n = +-1`` still by 3.4e-5 and 5.2e-4. To 1e-6 of the sum (measured 1.3e-8 at
    5 Hz, 2.0e-7 at 20 Hz, the truncated tail's size): RK4's error on the shorted
    winding's fast pole (h = 0.1 ms, ``|h lambda| = 0.9``) and the fit, after the 10.4
    1/s pole has decayed for 2.5 s (e^-26), are below it."""
    one, device = frictionless("phantom-premium")
    w = 2.0 * math.pi * frequency_Hz
    hand = TaskSpaceHand(force=(Sine(amplitude=0.2, frequency=frequency_Hz),))
    run = simulate_articulated(device, silent_law(device), hand, 3.0, PERIOD, N_SUB, [0.0],
                               method="rk4")
    t, v = run["time_s"], run["tcp_velocity_m_per_s.x"]
    keep = t >= 2.5
    got = fit_phasor(t[keep], v[keep], w)
    w_n = w + 2.0 * math.pi / PERIOD * np.arange(-4000, 4001)
    per_force, _ = slider_response(one, 1j * w_n, 0.0, 0.0)
    hold = np.sin(w_n * PERIOD / 2.0) / (w_n * PERIOD / 2.0) * np.exp(-0.5j * w_n * PERIOD)
    expected = complex(np.sum(1j * w_n * per_force * hold)) * 0.2 * np.exp(-0.5j * np.pi)
    assert abs(got - expected) <= 1e-6 * abs(expected), (got, expected, abs(got / expected))


# -- n = 1 against the 1-DoF engine, each example with its own moving hand ----------------
#: the 1-DoF examples the n-joint tick can express (tests/test_exact_n1.py's list), now
#: with their own hands: (example, its motion's kind, whether it reaches a wall)
MOVING = (
    ("wall.toml", "sine", True),
    ("tune_current_loop.toml", "sine", True),
    ("push_wall.toml", "force ramp", True),
    ("free_space.toml", "chirp", False),
    ("inclined_ramp.toml", "csv", False),
)


def twin_runs(example: str, duration: float):
    """The example's 1-DoF run and its n-joint twin: the hand's motion (or force profile)
    as the one axis's signal, its k and b as K and B (tests/test_exact_n1.py's map)."""
    with open(EXAMPLES / example, "rb") as f:
        data = tomllib.load(f)
    data.setdefault("simulation", {})["duration"] = duration
    scenario = scenario_from_dict(data, base_dir=EXAMPLES, source="test")
    controller = scenario.controller()
    one = simulate(scenario.device, controller, scenario.operator, scenario.simulation)
    device = as_articulated(scenario.device)
    params = dict(data["controller"])
    cls = get_task_law(params.pop("architecture"))
    walls = scenario.environment.objects
    assert all(isinstance(w, Wall) for w in walls)
    planes = [Plane(normal=(-float(w.side),), position=-w.side * w.position,
                    stiffness=w.stiffness, damping=w.damping) for w in walls]
    law = cls(build(cls.Params, params, "controller"), device, planes_table(planes, 1),
              scenario.period, controller.delay)
    op = scenario.operator
    if op.kind == "hand":
        hand = TaskSpaceHand(force=(0.0,), anchor=(op.motion,), stiffness=(op.stiffness,),
                             damping=(op.damping,))
    else:
        hand = TaskSpaceHand(force=(op.force,))
    sim = scenario.simulation
    twin = simulate_articulated(device, law, hand, sim.duration, scenario.period,
                                sim.substeps, [sim.initial_position / scenario.device.ratio],
                                force_ramp_time=sim.force_ramp_time, seed=sim.seed)
    return one, twin, walls


@pytest.mark.parametrize("example, kind, contact", MOVING)
def test_an_example_with_its_moving_hand_is_the_one_dof_run(example, kind, contact):
    """Each example for 3 s (wall.toml's sine reaches its +25 mm wall at 1.3 s) with its
    own hand: the TCP within 1e-12 m, the current within 1e-9 A, the duty within 1e-9,
    the hand's force and position within 1e-9 N and 1e-12 m (the golden bounds,
    tests/test_n1_reproduces.py; the two forms' reference differs in round-off: ``k x_h +
    b xdot_h`` there, ``K (a - f(0)) + B a'`` here, through ``P``)."""
    one, twin, walls = twin_runs(example, 3.0)
    assert twin.meta["method"] == "exact"
    names = one_dof_signals(twin)
    for key, tol in (("position_m", 1e-12), ("current_A", 1e-9), ("duty_commanded", 1e-9),
                     ("hand_force_N", 1e-9), ("hand_position_m", 1e-12)):
        a, b = names[key], one[key]
        if np.all(np.isnan(b)):
            assert np.all(np.isnan(a)), key
            continue
        assert np.max(np.abs(a - b)) <= tol, (example, key, float(np.max(np.abs(a - b))))
    x = one["position_m"]
    assert np.ptp(one["hand_force_N"]) > 0.1, kind  # the hand really moved
    if contact:
        assert max(np.max(w.side * (x - w.position)) for w in walls) > 0.0, example


def test_a_moving_hand_that_only_holds_runs_as_the_held_hand_to_the_bit():
    """Hold signals are stored as their numbers (not moving), and a ramp of zero slope
    that is a signal gives the same run as the held number it equals: the moving path
    with an exact-zero slope is the held path's arithmetic."""
    one, device = frictionless("rice-haptic-paddle")
    law = silent_law(device)
    held = TaskSpaceHand(force=(0.3,), anchor=(0.01,), stiffness=(300.0,), damping=(2.0,))
    as_hold = TaskSpaceHand(force=(Hold(level=0.3),), anchor=(Hold(level=0.01),),
                            stiffness=(300.0,), damping=(2.0,))
    flat = TaskSpaceHand(force=(Ramp(start=0.3),), anchor=(Ramp(start=0.01),),
                         stiffness=(300.0,), damping=(2.0,))
    assert not as_hold.moving and as_hold == held and flat.moving
    for method in ("exact", "rk4"):
        a = simulate_articulated(device, law, held, 0.2, PERIOD, N_SUB, [0.0], method=method)
        b = simulate_articulated(device, law, flat, 0.2, PERIOD, N_SUB, [0.0], method=method)
        for key in a.signals:
            assert np.array_equal(a[key], b[key]), (method, key)


# -- against the Python reference --------------------------------------------------------
def test_a_moving_hand_on_the_phantom_is_its_python_reference():
    """The PHANToM under RK4 with every sensor stage on (filters, noise, an F/T sensor),
    delay 1, pushed into a plane by a chirp force along -y and held sideways by springs to
    a sine anchor along x: tests/articulated_reference.py to 1e-12 of each signal."""
    device = hapticlab.get_preset("phantom-premium-1.5").with_overrides(
        {**{f"joint.{j}.current_filter_cutoff": 500.0 for j in range(3)},
         **{f"joint.{j}.current_noise": 0.01 for j in range(3)}})
    device = dataclasses.replace(device, force_sensor=ForceSensor(
        force_filter_cutoff=60.0, force_offset=0.05, force_noise=0.02))
    cls = get_task_law("open-loop-impedance")
    law = cls(cls.Params(back_emf_compensation=True), device,
              planes_table([Plane((0.0, 1.0, 0.0), 0.08234781, 500.0, 2.0)], 3), PERIOD, 1)
    hand = TaskSpaceHand(
        force=(0.0, Chirp(amplitude=0.5, start_frequency=1.0, end_frequency=8.0,
                          sweep_time=0.3, offset=-1.0), 0.0),
        anchor=(Sine(amplitude=0.004, frequency=3.0, offset=0.05699817), 0.08434781,
                0.06618079), stiffness=(200.0, 0.0, 200.0), damping=(2.0,) * 3)
    args = (device, law, hand, 0.3, PERIOD, N_SUB, (0.2, 0.3, 0.5))
    run = {"seed": 5, "force_ramp_time": 0.02, "method": "rk4"}
    result = simulate_articulated(*args, **run)
    ref = reference_run(*args, **run)
    assert set(ref) == set(result.signals)
    for key, expected in ref.items():
        scale = max(1.0, float(np.max(np.abs(expected))))
        assert np.max(np.abs(result[key] - expected)) <= 1e-12 * scale, key
    assert np.max(result["environment_force_N.y"]) > 0.3  # in the plane
    assert np.ptp(result["tcp_position_m.x"]) > 1e-3  # led sideways by the anchor


def test_a_moving_hand_on_the_exact_path_is_its_python_reference():
    """One linear joint (the rice paddle) on the exact path, its anchor a sine and its
    force a ramp, a noisy current sensor and an F/T sensor: tests/articulated_reference.py
    steps each joint by the 1-DoF plant's kernel on the period's n_sub + 1 held torques;
    to 1e-12 of each signal."""
    base = get_preset("rice-haptic-paddle").with_overrides(
        {"current_filter_cutoff": 800.0, "current_noise": 0.01})
    device = dataclasses.replace(as_articulated(base), force_sensor=ForceSensor(
        force_filter_cutoff=60.0, force_noise=0.02))
    cls = get_task_law("open-loop-impedance")
    law = cls(cls.Params(back_emf_compensation=True), device, planes_table(
        [Plane(normal=(-1.0,), position=-0.01, stiffness=800.0, damping=1.0)], 1), PERIOD, 0)
    hand = TaskSpaceHand(force=(Ramp(start=0.0, rate_of_change=1.0),),
                         anchor=(Sine(amplitude=0.006, frequency=4.0, offset=0.008),),
                         stiffness=(300.0,), damping=(2.0,))
    args = (device, law, hand, 0.3, PERIOD, N_SUB, [0.008 / base.ratio])
    result = simulate_articulated(*args, seed=2)
    ref = reference_run(*args, seed=2)
    assert result.meta["method"] == "exact"
    for key, expected in ref.items():
        scale = max(1.0, float(np.max(np.abs(expected))))
        assert np.max(np.abs(result[key] - expected)) <= 1e-12 * scale, key
    assert np.min(result["environment_force_N.x"]) < -0.2  # the sine took it into the plane


# -- the hand's fields ---------------------------------------------------------------------
def test_the_hands_grid_is_its_signals_and_a_hand_force_at_t():
    """reference_on_grid against numpy's signals (hapticlab.signals: value and rate), and
    hand_force at t the docstring's formula with those numbers."""
    sine = Sine(amplitude=0.002, frequency=7.0, offset=0.1, phase=0.4)
    hand = TaskSpaceHand(force=(Ramp(start=1.0, rate_of_change=-2.0), 0.5),
                         anchor=(0.0, sine), stiffness=(0.0, 300.0), damping=(1.0, 2.0))
    t = np.arange(101) * 1e-4
    force, anchor, rate = hand.reference_on_grid(101, 1e-4)
    assert np.array_equal(force[0], 1.0 - 2.0 * t) and np.all(force[1] == 0.5)
    assert np.max(np.abs(anchor[1] - sine.value(t))) <= 1e-15
    assert np.max(np.abs(rate[1] - 0.002 * 14 * np.pi * np.cos(14 * np.pi * t + 0.4))) <= 1e-14
    assert np.all(anchor[0] == 0.0) and np.all(rate[0] == 0.0)
    x, v, at = np.array([0.01, 0.09]), np.array([0.1, -0.2]), 0.0031
    a_t = 0.1 + 0.002 * math.sin(14 * math.pi * at + 0.4)
    ad_t = 0.002 * 14 * math.pi * math.cos(14 * math.pi * at + 0.4)
    expected = [1.0 - 2.0 * at + 1.0 * (0.0 - 0.1), 0.5 + 300.0 * (a_t - 0.09)
                + 2.0 * (ad_t + 0.2)]
    assert np.allclose(hand.hand_force(x, v, at), expected, rtol=1e-13, atol=0.0)


@pytest.mark.parametrize("anchor, message", [
    ('[0.0, { type = "sine", amplitude = "big" }, 0.0]', "operator.anchor[1].amplitude"),
    ('[0.0, { type = "wobble" }, 0.0]', "operator.anchor[1].type"),
    ('[0.0, "0.08", 0.0]', "operator.anchor = "),
    ('[0.0, { type = "sine", frequency = -1.0 }, 0.0]', "operator.anchor[1].frequency"),
])
def test_a_bad_motion_field_exits_2_in_one_line(tmp_path, capsys, anchor, message):
    """examples/phantom_plane.toml with a bad anchor entry: status 2, one line naming it."""
    text = (EXAMPLES / "phantom_plane.toml").read_text()
    line = "anchor = [0.05699817, 0.08434781, 0.06618079]"
    assert line in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(line, f"anchor = {anchor}"))
    assert main(["simulate", str(path), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_a_moving_hand_in_a_scenario_file_runs():
    """phantom_plane.toml with its push a sine about -1 N: the file's table entry is the
    axis's signal, and the run's hand force along y follows it at the true TCP."""
    with open(EXAMPLES / "phantom_plane.toml", "rb") as f:
        data = tomllib.load(f)
    data["operator"]["force"][1] = {"type": "sine", "offset": -1.0, "amplitude": 0.2,
                                    "frequency": 2.0}
    data["simulation"]["duration"] = 0.5
    scenario = scenario_from_dict(data, base_dir=EXAMPLES, source="test")
    assert scenario.hand.moving and isinstance(scenario.hand.force[1], Sine)
    run = scenario.run()
    t = run["time_s"]
    # free along y (K = 0), damped by B: F_y = f(t) - B v_y
    expected = -1.0 + 0.2 * np.sin(4 * np.pi * t) - 2.0 * run["tcp_velocity_m_per_s.y"]
    assert np.max(np.abs(run["hand_force_N.y"] - expected)) <= 1e-12


def test_a_bad_hand_signal_is_refused_by_the_hand():
    with pytest.raises(ParameterError, match="anchor = .* finite numbers or signals"):
        TaskSpaceHand(force=(0.0,), anchor=(object(),))
    with pytest.raises(ParameterError, match="stiffness"):
        TaskSpaceHand(force=(0.0,), stiffness=(Sine(),))  # a stiffness is a constant


def test_a_batch_with_a_moving_and_a_held_hand_is_each_single_run():
    """engine/articulated_batch.py: a held hand beside a moving one is repeated along the
    grid; each run of the batch equals its single run, every signal to the bit (the
    exact path: one linear joint; RK4: the five-bar)."""
    from hapticlab.engine.articulated_batch import ArticulatedRun, simulate_articulated_batch

    _one, joint = frictionless("rice-haptic-paddle")
    five_bar = hapticlab.get_preset("haply-2diy")
    for device, q0, method in ((joint, (0.0,), "exact"), (five_bar, (2.6, 0.5), "rk4")):
        m = device.task_dim
        law = silent_law(device)
        held = TaskSpaceHand(force=(0.2,) * m, anchor=tuple(device.forward_kinematics(
            np.array(q0))), stiffness=(300.0,) * m, damping=(2.0,) * m)
        moving = dataclasses.replace(held, force=(Sine(amplitude=0.3, frequency=6.0),) * m)
        runs = [ArticulatedRun(device, law, hand, q0) for hand in (held, moving, None)]
        batch = simulate_articulated_batch(runs, 0.2, PERIOD, N_SUB, method)
        for run, got in zip(runs, batch, strict=True):
            single = simulate_articulated(device, law, run.hand, 0.2, PERIOD, N_SUB, q0,
                                          method=method)
            for key in single.signals:
                assert np.array_equal(got[key], single[key]), (method, key)
        assert np.ptp(batch[1]["hand_force_N.x"]) > 0.1  # the moving one moved


def test_a_csv_entry_is_read_relative_to_the_base_dir(tmp_path):
    """An anchor entry ``{ type = "csv", path = "push.csv" }``: articulated_scenario reads
    it from ``base_dir``, and the run's anchor follows the table (linear between rows)."""
    from hapticlab.scenario_articulated import articulated_device, articulated_scenario

    (tmp_path / "push.csv").write_text("time_s,value\n0.0,0.0\n1.0,-2.0\n")
    with open(EXAMPLES / "phantom_plane.toml", "rb") as f:
        data = tomllib.load(f)
    data["operator"]["force"][1] = {"type": "csv", "path": "push.csv"}
    device = articulated_device(hapticlab.get_preset("phantom-premium-1.5"), {})
    hand = articulated_scenario(device, data, base_dir=tmp_path).hand
    assert hand.moving
    assert hand.force_at(0.25)[1] == pytest.approx(-0.5, rel=1e-12)


def test_a_scenario_files_csv_entry_is_read_beside_the_file(tmp_path, monkeypatch):
    """The same entry through ``load_scenario``: the file's own folder is the base, not
    the working directory (as a 1-DoF operator's csv is read)."""
    from hapticlab.scenario import load_scenario

    folder = tmp_path / "scene"
    folder.mkdir()
    (folder / "push.csv").write_text("time_s,value\n0.0,0.0\n1.0,-2.0\n")
    text = (EXAMPLES / "phantom_plane.toml").read_text()
    old = "force = [0.0, -1.0, 0.0]"
    assert old in text
    (folder / "s.toml").write_text(text.replace(
        old, 'force = [0.0, { type = "csv", path = "push.csv" }, 0.0]'))
    monkeypatch.chdir(tmp_path)  # no push.csv here
    hand = load_scenario(folder / "s.toml").hand
    assert hand.force_at(0.25)[1] == pytest.approx(-0.5, rel=1e-12)
