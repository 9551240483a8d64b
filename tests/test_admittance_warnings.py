"""The n-joint admittance laws' warning that the joint servo softens a plane
(:meth:`hapticlab.controllers.task_admittance_family.TaskAdmittanceArchitecture.
default_warnings`), against the engine.

The sentence's figure is the law's static closed-loop stiffness along the plane's normal,
``n^T Z(0) n``, and its remedy scales the servo's gain by the series form ``1 / (1/k +
c)``, ``c = n^T J K_p^-1 J^T n``. The reference is the n-joint engine's own run of the
examples' plane scenes (the PHANToM, the five-bar and the Falcon pushed by 1 N into a
500 N/m plane), with the admittance law in place of the file's impedance law: the TCP's
steady penetration over the run's last second gives the felt stiffness, ``1 N / depth``.
The engine integrates the nonlinear mechanism with friction, the sensors, the sampled law
and the drives, none of which the formula has. The tolerance, 1.5%, is what the formula
leaves out: the joints' dry friction, which lets the servo's error settle anywhere in a
band (0.07% of the depth on the PHANToM at 8 Hz, up to 1% at 16 Hz where the depth is
4 mm), and the sampling (the Falcon's computed-torque servo: 0.8%).
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hapticlab.engine.articulated_run import task_summary
from hapticlab.scenario import scenario_from_dict

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
EXAMPLE = EXAMPLES / "phantom_plane.toml"
PLANE_K = 500.0  # N/m, each example's plane
PUSH_N = 1.0  # N, each example's push into it
ADMITTANCE = ("position-admittance", "hapticmaster-admittance", "cobotic-admittance",
              "lqr-admittance")
FELT = re.compile(r"which is felt as ([0-9.e+]+) N/m")


def _scenario(architecture, duration=3.0, planes=True, example=EXAMPLE, **controller):
    data = tomllib.loads(example.read_text())
    plane = data["environment"]["objects"][0]
    assert (plane["stiffness"], -np.dot(data["operator"]["force"], plane["normal"])) == (
        PLANE_K, PUSH_N)
    data["controller"] = {"architecture": architecture, **controller}
    data["device"]["force_sensor"] = True
    data["simulation"]["duration"] = duration
    if not planes:
        data["environment"] = {"objects": []}
    return scenario_from_dict(data, example.parent, str(example))


def _felt_in_run(scenario) -> float:
    """``1 N / depth``, the depth the TCP's mean over the run's last second."""
    plane = tomllib.loads(Path(scenario.source).read_text())["environment"]["objects"][0]
    result = scenario.run()
    x = np.column_stack([result[f"tcp_position_m.{a}"] for a in scenario.device.task_axes])
    depth = plane["position"] - float(np.mean(x[-1000:] @ plane["normal"]))
    return PUSH_N / depth


def _sentence(scenario) -> str | None:
    law = scenario.law
    said = [w for w in law.default_warnings(np.array(scenario.initial_joint_angles),
                                            scenario.hand) if "in series" in w]
    assert len(said) <= 1
    return said[0] if said else None


@pytest.mark.parametrize("architecture", ADMITTANCE)
@pytest.mark.parametrize("frequency_hz", [8.0, 16.0])
def test_the_felt_stiffness_said_is_the_runs(architecture, frequency_hz):
    scenario = _scenario(architecture, servo_frequency=frequency_hz)
    sentence = _sentence(scenario)
    assert sentence is not None, "a servo this soft must be said"
    said = float(FELT.search(sentence).group(1))
    measured = _felt_in_run(scenario)
    assert said == pytest.approx(measured, rel=0.015)
    assert measured < 0.9 * PLANE_K  # and it is said because it is soft


@pytest.mark.parametrize("example", ["five_bar_plane", "falcon_plane"])
@pytest.mark.parametrize("architecture", ["hapticmaster-admittance", "cobotic-admittance"])
def test_the_felt_stiffness_said_on_the_five_bar_and_the_falcon(example, architecture):
    """The five-bar's short links, where the series form alone is 5% off (the error's
    lever), and the Falcon's parallel kinematics."""
    scenario = _scenario(architecture, duration=4.0, example=EXAMPLES / f"{example}.toml")
    said = float(FELT.search(_sentence(scenario)).group(1))
    assert said == pytest.approx(_felt_in_run(scenario), rel=0.015)


def test_the_frequency_named_renders_ninety_percent():
    """The remedy's figure: every design's K_p scales as the servo frequency squared, so
    the frequency named must bring the run's felt stiffness to 90% of the plane's."""
    sentence = _sentence(_scenario("hapticmaster-admittance"))
    named = float(re.search(r"servo_frequency = ([0-9.]+) Hz", sentence).group(1))
    assert 40.0 < named < 60.0  # 8 Hz * sqrt(9 k c), c = 9.0 mm/N: 50.9 Hz
    measured = _felt_in_run(_scenario("hapticmaster-admittance", servo_frequency=named))
    assert measured == pytest.approx(0.9 * PLANE_K, rel=0.01)


def test_the_lqr_force_weight_named_renders_ninety_percent():
    """With its force weight given the LQR servo's K_p is l^2 sqrt(q_e / r): the weight
    named (r / scale^2) must bring the run to 90%."""
    given = 2.0e4  # K_p = l^2 sqrt(1e8 / 2e4) = l^2 71 N/m: softer than the default
    sentence = _sentence(_scenario("lqr-admittance", force_weight=given))
    assert sentence is not None and "servo_frequency" not in sentence
    named = float(re.search(r"force_weight = ([0-9.e+-]+) 1/N\^2", sentence).group(1))
    measured = _felt_in_run(_scenario("lqr-admittance", force_weight=named))
    assert measured == pytest.approx(0.9 * PLANE_K, rel=0.01)


def test_a_stiff_servo_and_free_space_are_not_said():
    stiff = _scenario("hapticmaster-admittance", servo_frequency=60.0)
    assert _sentence(stiff) is None
    assert _felt_in_run(stiff) > 0.9 * PLANE_K  # and the run agrees it is stiff enough
    assert _sentence(_scenario("hapticmaster-admittance", planes=False)) is None


def test_the_summary_carries_the_sentence():
    result = _scenario("position-admittance", duration=0.2).run()
    said = [w for w in task_summary(result)["warnings"] if "in series" in w]
    assert len(said) == 1 and "servo_frequency = " in said[0]



@pytest.mark.parametrize("architecture", ["position-admittance", "hapticmaster-admittance"])
def test_the_servo_spring_said_is_the_runs(architecture):
    """The series spring ``1 / c``, ``c = (J^T n)^T K_p^-1 (J^T n)``, against the run's
    servo error along the normal, ``F / (n^T (x_v - x))`` (the virtual position the law
    logs): on the PHANToM at 8 Hz, where the lever terms are 0.1% (on the five-bar's short
    links and the Falcon the series form is 5% off the run: the formula's felt figure is
    the one checked there)."""
    scenario = _scenario(architecture)
    spring = float(re.search(r"as a ([0-9.e+]+) N/m spring", _sentence(scenario)).group(1))
    result = scenario.run()
    error = [result[f"controller.virtual_position_m.{a}"] - result[f"tcp_position_m.{axis}"]
             for a, axis in enumerate(scenario.device.task_axes)]
    normal = tomllib.loads(EXAMPLE.read_text())["environment"]["objects"][0]["normal"]
    along = float(np.mean(np.asarray(normal) @ np.array(error)[:, -1000:]))
    assert spring == pytest.approx(PUSH_N / along, rel=0.015)
