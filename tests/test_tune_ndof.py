"""hapticlab tune on an n-joint scenario: a real tune of the PHANToM's plane that finds
the closed-form optimum, the objectives' definitions, bad input one line and exit 2.

The known optimum. The PHANToM pushed into a plane by a hand force ``F`` along ``-n``
(no hand spring along ``n``), gravity compensated, settles at the penetration
``d = F / k`` to within the bound ``b`` of tests/test_phantom_plane.py (the encoders'
resolution along ``n`` and, with the joints' friction off as here, the one-count
gravity-compensation and coupling terms over ``k``). Tuning the plane's stiffness for a
target depth ``D`` therefore has the optimum ``k* = F / D``: for ``F = 1 N`` and
``D = 2.5 mm``, ``k* = 400 N/m``. A tuned ``k_t`` whose objective ``J_t = |d_t - D|``
was measured satisfies ``|F / k_t - D| <= J_t + b``, i.e.
``|k_t / k* - 1| <= (J_t + b) / (D - J_t - b)``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from test_phantom_plane import settled_bound_and_residual

from hapticlab.cli import main
from hapticlab.scenario import load_scenario
from hapticlab.tune import ndof

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
STIFFNESS = "environment.objects.0.stiffness"


def frictionless_plane(tmp_path, duration=0.4) -> Path:
    """examples/phantom_plane.toml over ``duration`` s with every joint's friction off."""
    text = (EXAMPLES / "phantom_plane.toml").read_text()
    # flat keys, applied in order (coulomb first, so that static >= coulomb holds)
    off = "".join(f'"joint.{j}.coulomb_torque" = 0.0\n"joint.{j}.static_torque" = 0.0\n'
                  for j in range(3))
    text = text.replace('preset = "phantom-premium-1.5"\n',
                        f'preset = "phantom-premium-1.5"\n{off}')
    text = text.replace("duration = 2.0", f"duration = {duration}")
    path = tmp_path / "plane.toml"
    path.write_text(text)
    return path


def test_a_tune_of_the_plane_finds_k_star_equal_f_over_d(tmp_path, capsys):
    path = frictionless_plane(tmp_path)
    target, force = 0.0025, 1.0
    code = main(["tune", str(path), "--parameter", f"{STIFFNESS}=100:2000:log",
                 "--objective", f"settled-penetration={target}", "--budget", "16",
                 "--json", "--quiet"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    k_star = force / target
    k_t = out["parameters"][STIFFNESS]
    j_t = out["objective"]["tuned"]
    # the bound at the tuned run's settled state (the helper of test_phantom_plane)
    text = path.read_text().replace("stiffness = 500.0", f"stiffness = {k_t!r}")
    tuned_path = tmp_path / "tuned.toml"
    tuned_path.write_text(text)
    scenario = load_scenario(tuned_path)
    assert scenario.planes[0].stiffness == k_t
    assert all(j.friction.static_torque == 0.0 for j in scenario.device.joints)
    bound = settled_bound_and_residual(scenario, scenario.run())[0]
    assert bound < 0.05 * target
    slack = (j_t + bound) / (target - j_t - bound)
    assert abs(k_t / k_star - 1.0) <= slack
    assert slack < 0.03  # the search came within a few percent: a real test of it
    # the objective is the settled depth's distance to the target, re-measured
    settled = out["metrics"]["tuned"]["settled_penetration_m"]
    assert abs(settled - target) == pytest.approx(j_t, rel=1e-12)
    # the base scenario (500 N/m) settles near 2 mm: half a millimetre off the target
    assert out["defaults"][STIFFNESS] == 500.0
    assert out["objective"]["default"] == pytest.approx(target - force / 500.0, abs=bound)
    assert out["runs"] == 16 and out["feasible_trials"] == 16
    best = min(t["objective"] for t in out["trials"])
    assert j_t == best  # re-run, the same number: runs are deterministic
    assert out["dof"] == 3 and out["device"] == "phantom-premium-1.5"


def test_the_objectives_read_their_columns():
    row = {"penetration_error_m": -2e-5, "settled_penetration_m": 0.0021,
           "rendered_stiffness_N_per_m": 476.0, "max_penetration_m": 0.003,
           "joint.0.max_current_A": 0.1, "joint.1.max_current_A": 1.2,
           "joint.2.max_current_A": 0.4}
    assert ndof.objective_of("penetration-error", None, row) == 2e-5
    assert ndof.objective_of("settled-penetration", 0.002, row) == pytest.approx(1e-4)
    assert ndof.objective_of("rendered-stiffness", 500.0, row) == pytest.approx(24 / 500)
    assert ndof.objective_of("max-penetration", None, row) == 0.003
    assert ndof.objective_of("max-current", None, row) == 1.2
    assert math.isnan(ndof.objective_of("penetration-error", None,
                                        {**row, "penetration_error_m": math.nan}))
    assert ndof.parse_parameter("device.joints.1.motor.resistance=2:3") == ndof.Parameter(
        "device.joints.1.motor.resistance", 2.0, 3.0, "linear")


@pytest.mark.parametrize("extra, words", [
    (["--parameter", "environment.objects.0.stiffness=2000:100", "--objective",
      "penetration-error"], "LOW and HIGH must be finite with LOW < HIGH"),
    (["--parameter", "environment.objects.0.stiffness", "--objective",
      "penetration-error"], "is not allowed without a range: architecture "
     "'open-loop-impedance' declares none for it"),
    (["--parameter", "environment.objects.0.stiffness=1", "--objective",
      "penetration-error"], "must be PATH (the law's declared range), PATH=LOW:HIGH or "
     "PATH=LOW:HIGH:log"),
    (["--parameter", "device.joints.4.motor.resistance=1:3", "--objective",
      "penetration-error"],
     "--parameter device.joints.4.motor.resistance = 1.0: device.joints.4 is not allowed: "
     "the joints are 0..2"),
    (["--parameter", "environment.objects.0.stiffnes=1:3", "--objective",
      "penetration-error"], "environment.objects[0]: unknown field(s) stiffnes"),
    (["--parameter", "environment.objects.0.stiffness=-5:3", "--objective",
      "penetration-error"], "stiffness = -5.0 is not allowed"),
    (["--parameter", "environment.objects.0.stiffness=1:3", "--objective", "stiffness"],
     "--objective = 'stiffness' is not allowed for an n-joint scenario"),
    (["--parameter", "environment.objects.0.stiffness=1:3", "--objective",
      "settled-penetration"], "settled-penetration needs a target > 0"),
    (["--parameter", "environment.objects.0.stiffness=1:3", "--objective",
      "penetration-error", "--constraint", "stiffness>=1"], "--constraint is not allowed"),
    (["--objective", "stiffness"],
     "--objective = 'stiffness' is not allowed for an n-joint scenario"),
    (["--objective", "penetration-error"], "its architecture declares no tune= range"),
])
def test_bad_n_dof_tunes_are_one_line_and_exit_2(extra, words, capsys):
    code = main(["tune", str(EXAMPLES / "phantom_plane.toml"), *extra, "--budget", "2",
                 "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and words in err[0], err


def test_parameter_on_a_one_joint_scenario_is_refused(capsys):
    code = main(["tune", str(EXAMPLES / "wall.toml"), "--parameter",
                 "environment.objects[0].stiffness=1:3", "--objective", "penetration-error",
                 "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "--parameter tunes the fields of an n-joint scenario" in err[0]
