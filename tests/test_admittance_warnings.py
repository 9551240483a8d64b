"""The n-joint admittance laws' warning that the joint servo softens a plane
(:meth:`hapticlab.controllers.task_admittance_family.TaskAdmittanceArchitecture.
default_warnings`), against the engine.

The sentence's figure is a static series formula, ``k_felt = 1 / (1/k + c)``, ``c = n^T
J K_p^-1 J^T n``. The reference is the n-joint engine's own run of
examples/phantom_plane.toml (the PHANToM pushed by 1 N into a 500 N/m plane), with the
admittance law in place of the file's impedance law: the TCP's steady penetration over
the run's last second gives the felt stiffness, ``1 N / depth``. The engine integrates the
nonlinear mechanism with friction, the sensors, the sampled law and the drives, none of
which the formula has. The tolerance, 1.5%, is what the formula leaves out: the lever
terms (0.1%) and the joints' dry friction, which lets the servo's error settle anywhere
in a band (0.07% of the depth at 8 Hz, up to 1% at 16 Hz where the depth is 4 mm).
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hapticlab.engine.articulated_run import task_summary
from hapticlab.scenario import scenario_from_dict

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "phantom_plane.toml"
DATA = tomllib.loads(EXAMPLE.read_text())
PLANE_Y_M = DATA["environment"]["objects"][0]["position"]
PLANE_K = DATA["environment"]["objects"][0]["stiffness"]
PUSH_N = -DATA["operator"]["force"][1]
ADMITTANCE = ("position-admittance", "hapticmaster-admittance", "cobotic-admittance",
              "lqr-admittance")
FELT = re.compile(r"which is felt as ([0-9.e+]+) N/m")


def _scenario(architecture, duration=3.0, planes=True, **controller):
    data = {key: (dict(value) if isinstance(value, dict) else value)
            for key, value in DATA.items()}
    data["controller"] = {"architecture": architecture, **controller}
    data["device"]["force_sensor"] = True
    data["simulation"]["duration"] = duration
    if not planes:
        data["environment"] = {"objects": []}
    return scenario_from_dict(data, EXAMPLE.parent, str(EXAMPLE))


def _felt_in_run(scenario) -> float:
    """``1 N / depth``, the depth the TCP's mean over the run's last second."""
    y = scenario.run()["tcp_position_m.y"]
    depth = PLANE_Y_M - float(np.mean(y[-1000:]))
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
