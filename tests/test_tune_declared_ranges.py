"""The n-joint tune's bare ``--parameter PATH``: the range is the law's declared one.

1. At n = 1 (the 1-DoF device as one joint, device/as_articulated.py) the range a bare
   path takes for every field of every n-joint law is the range the 1-DoF tuner
   searches for that architecture on the 1-DoF device
   (tune/tuner.controller_tunables: the declared ``tune=`` range widened to the value
   in use), field by field; on the PHANToM it is ``task_tunables``'s (and the declared
   range itself for the motion-feedback mass, whose default is one value per axis).
2. On the command line a bare path searches that range (each trial inside it, the JSON
   says the range and that it was declared), ``PATH=LOW:HIGH`` overrides it, no
   ``--parameter`` tunes every declared field (the 1-DoF tune's rule), and a bare path
   with no declared range is one line naming it and listing the declared ones (exit 2).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import hapticlab
from hapticlab.cli import main
from hapticlab.controllers import REGISTRY
from hapticlab.controllers.task_law import task_tunables
from hapticlab.controllers.task_registry import task_laws
from hapticlab.device.as_articulated import as_articulated
from hapticlab.environment import Environment
from hapticlab.environment.plane import planes_table
from hapticlab.params import declared_fields
from hapticlab.tunables import declared_range
from hapticlab.tune.ndof import Parameter, declared_parameters, law_ranges
from hapticlab.tune.tuner import controller_tunables

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: the 1-DoF tunables that are per-joint lists on n joints (one range per joint instead)
#: 1-DoF laws whose construction (their design) takes seconds of CPU
SLOW_ONE_DOF = {"lqr-admittance", "adaptive-compensated-impedance",
                "disturbance-observer-impedance"}
PER_JOINT = {"controller.viscous_compensation", "controller.coulomb_compensation",
             "controller.velocity_band"}


def _bare(law) -> list[Parameter]:
    return declared_parameters(law, [Parameter(target, None, None, None)
                                     for target in law_ranges(law)])


def test_at_n_1_a_bare_path_takes_the_one_dof_tuners_range():
    device = hapticlab.get_preset("kth-ballscrew")
    if device.force_sensor is None:
        device = device.with_overrides({"force_sensor": True})
    joint = as_articulated(device)
    period = device.clock.sample_period
    checked = 0
    for name, cls in task_laws().items():
        # the 1-DoF tuner's ranges: its own function where building the 1-DoF law is
        # cheap; the declared ranges on the 1-DoF device where the design takes seconds
        # (the LQR, the adaptive and observer designs), every default inside them
        if name in SLOW_ONE_DOF:
            one = {f"controller.{f.name}": declared_range(f.metadata, device)
                   for f in declared_fields(REGISTRY[name].Params)
                   if f.metadata.get("tune") is not None}
        else:
            one = {t.target: (t.lower, t.upper, t.scale) for t in controller_tunables(
                device, REGISTRY[name], Environment(()), period)}
        law = cls(cls.Params(), joint, planes_table([], 1), period)
        got = {p.target: p for p in _bare(law)}
        # the per-joint fields' joint ranges: tests/test_tune_joint_ranges.py
        got = {t: p for t, p in got.items() if t.rsplit(".", 1)[0] not in PER_JOINT}
        assert set(one) - PER_JOINT == set(got), name
        for target, p in got.items():
            lower, upper, scale = one[target]
            assert p.declared and p.scale == scale, (name, target)
            assert (p.lower, p.upper) == pytest.approx((lower, upper), rel=1e-12,
                                                       abs=1e-300), (name, target)
            checked += 1
    assert checked >= 20


def test_a_scene_value_outside_the_declared_range_widens_it():
    """As the 1-DoF tunables: the range takes in the value the scene sets (a scene at
    omega1 = 5000 rad/s tunes it from 20 to 5000, not from 20 to 3000 without it)."""
    device = hapticlab.get_preset("phantom-premium-1.5")
    cls = task_laws()["current-loop-impedance"]
    law = cls(cls.Params(omega1=5000.0), device, planes_table([], 3),
              device.clock.sample_period)
    (p,) = declared_parameters(law, [Parameter("controller.omega1", None, None, None)])
    assert (p.lower, p.upper, p.scale, p.declared) == (20.0, 5000.0, "log", True)


def _phantom_file(tmp_path, architecture="current-loop-impedance", duration=0.05) -> Path:
    text = (EXAMPLES / "phantom_plane.toml").read_text()
    text = text.replace('architecture = "open-loop-impedance"',
                        f'architecture = "{architecture}"')
    text = text.replace("back_emf_compensation = false\n", "")
    text = text.replace("duration = 2.0", f"duration = {duration}")
    path = tmp_path / "phantom.toml"
    path.write_text(text)
    return path


def _tune(capsys, path, *args) -> dict:
    code = main(["tune", str(path), *args, "--objective", "max-current", "--budget", "3",
                 "--batch", "3", "--json", "--quiet"])
    assert code == 0
    return json.loads(capsys.readouterr().out)


def test_a_bare_path_searches_the_declared_range_and_a_range_overrides_it(tmp_path, capsys):
    from hapticlab.scenario import load_scenario

    path = _phantom_file(tmp_path)
    law = load_scenario(path).law
    declared = {t.target: t for t in task_tunables(law)}
    omega1 = declared["controller.omega1"]
    # the 1-DoF architecture's declaration (controllers/current_loop_impedance.py)
    assert (omega1.lower, omega1.upper, omega1.scale) == (20.0, 3000.0, "log")
    out = _tune(capsys, path, "--parameter", "controller.omega1")
    assert out["ranges"] == {"controller.omega1": {"lower": 20.0, "upper": 3000.0,
                                                   "scale": "log", "declared": True}}
    assert out["defaults"]["controller.omega1"] == 300.0
    assert all(20.0 <= t["parameters"]["controller.omega1"] <= 3000.0 for t in out["trials"])
    out = _tune(capsys, path, "--parameter", "controller.omega1=100:200")
    assert out["ranges"]["controller.omega1"] == {"lower": 100.0, "upper": 200.0,
                                                  "scale": "linear", "declared": False}
    assert all(100.0 <= t["parameters"]["controller.omega1"] <= 200.0
               for t in out["trials"])
    # no --parameter: every declared field, as the 1-DoF tune
    out = _tune(capsys, path)
    assert set(out["parameters"]) == set(declared) == {"controller.omega1",
                                                       "controller.omega2"}
    for target, t in declared.items():
        assert out["ranges"][target] == {"lower": t.lower, "upper": t.upper,
                                         "scale": t.scale, "declared": True}


def test_a_bare_path_without_a_declared_range_is_one_line(tmp_path, capsys):
    path = _phantom_file(tmp_path)
    code = main(["tune", str(path), "--parameter", "environment.objects.0.stiffness",
                 "--objective", "max-current", "--budget", "2", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert ("--parameter = 'environment.objects.0.stiffness' is not allowed without a "
            "range: architecture 'current-loop-impedance' declares none for it; give "
            "environment.objects.0.stiffness=LOW:HIGH[:log], or a path with a declared "
            "range: controller.omega1 (20 to 3000 rad/s, log), controller.omega2 (20 to "
            "3000 rad/s, log)") in err[0]
