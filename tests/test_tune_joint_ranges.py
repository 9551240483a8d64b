"""Per-joint tune ranges: ``controller.FIELD.J`` of the impedance family's friction fields.

1. At n = 1 (the 1-DoF device as one joint whose joint is the motor shaft, J = P:
   device/as_articulated.py) joint 0's range is the 1-DoF tuner's range for the same
   field (tune/tuner.controller_tunables, the 1-DoF declaration of
   controllers/friction_compensation.py) carried to the joint: a damping times P^2, a
   force times P, a speed over P.
2. On the PHANToM and the five-bar each joint's range is the 1-DoF rule in that
   joint's units, written here from the preset's own joint data: viscous 0 to 1.5 (b_j +
   d_m,j n_r,j^2), Coulomb 0 to max(3 tau_c,j, 1 N x l_j), the band 0.1 to 50 mm/s over
   l_j (log), l_j = |J(0) e_j|; a value the scene sets outside a joint's range widens
   that joint's only. (The PHANToM's Coulomb ranges end at the floor; item 1's 2 N ball
   screw is past it.)
3. ``hapticlab tune`` with a bare per-joint path searches that joint's range; an index
   past the last joint is one line naming the indices allowed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import hapticlab
from hapticlab.cli import main
from hapticlab.controllers import REGISTRY
from hapticlab.controllers.task_registry import task_laws
from hapticlab.device.as_articulated import as_articulated
from hapticlab.environment import Environment
from hapticlab.environment.plane import planes_table
from hapticlab.tune.ndof import Parameter, declared_parameters, law_ranges
from hapticlab.tune.tuner import controller_tunables

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: how each field's unit goes from the TCP to the joint, as a power of P
TO_JOINT = {"viscous_compensation": 2, "coulomb_compensation": 1, "velocity_band": -1}


def _ranges(law, field):
    return {t: r for t, r in law_ranges(law).items() if t.startswith(f"controller.{field}.")}


#: (preset, overrides): the presets' Coulomb ranges end at the 1 N floor; a 2 N friction
#: takes the ball screw's past it, to 3 F_c
ONE_DOF_DEVICES = [("kth-ballscrew", {}), ("rice-haptic-paddle", {}),
                   ("kth-ballscrew", {"coulomb_friction": 2.0, "static_friction": 2.0})]


@pytest.mark.parametrize("preset, overrides", ONE_DOF_DEVICES,
                         ids=["kth-ballscrew", "rice-haptic-paddle", "ballscrew-2N-coulomb"])
def test_at_n_1_joint_0_takes_the_one_dof_range_carried_to_the_joint(preset, overrides):
    device = hapticlab.get_preset(preset).with_overrides(overrides)
    period = device.clock.sample_period
    one = {t.target: (t.lower, t.upper, t.scale) for t in controller_tunables(
        device, REGISTRY["friction-compensated-impedance"], Environment(()), period)}
    cls = task_laws()["friction-compensated-impedance"]
    law = cls(cls.Params(), as_articulated(device), planes_table([], 1), period)
    p = device.ratio
    for field, power in TO_JOINT.items():
        lower, upper, scale = one[f"controller.{field}"]
        (target, got), = _ranges(law, field).items()
        assert target == f"controller.{field}.0"
        assert got[2] == scale, field
        assert got[:2] == pytest.approx((lower * abs(p) ** power, upper * abs(p) ** power),
                                        rel=1e-12, abs=1e-300), field
    if overrides:  # past the floor: 3 F_c at the TCP, 3 F_c P at the joint
        assert one["controller.coulomb_compensation"][1] == pytest.approx(6.0, rel=1e-12)


def _phantom_law(preset="phantom-premium-1.5", **params):
    device = hapticlab.get_preset(preset)
    cls = task_laws()["friction-compensated-impedance"]
    return cls(cls.Params(**params), device, planes_table([], device.task_dim),
               device.clock.sample_period), device


# the PHANToM's J(0) is diagonal; the five-bar's is not (a column's norm is not a row's)
@pytest.mark.parametrize("preset", ["phantom-premium-1.5", "haply-2diy"])
def test_each_joint_has_the_rule_in_its_own_units(preset):
    law, device = _phantom_law(preset)
    n, joints = device.dof, device.joints
    damping = [j.friction.viscous_damping + j.motor.motor_damping * j.reduction**2
               for j in joints]
    jac = device.jacobian(np.zeros(n))
    levers = [float(np.sqrt(sum(jac[a][j] ** 2 for a in range(len(jac))))) for j in range(n)]
    expected = {
        "viscous_compensation": [(0.0, 1.5 * b, "linear") for b in damping],
        "coulomb_compensation": [(0.0, max(3.0 * j.friction.coulomb_torque, 1.0 * lv),
                                  "linear") for j, lv in zip(joints, levers, strict=True)],
        "velocity_band": [(1e-4 / lv, 0.05 / lv, "log") for lv in levers],
    }
    for field, rows in expected.items():
        got = _ranges(law, field)
        assert list(got) == [f"controller.{field}.{j}" for j in range(n)]
        for (lo, hi, scale), (glo, ghi, gscale) in zip(rows, got.values(), strict=True):
            assert gscale == scale and (glo, ghi) == pytest.approx((lo, hi), rel=1e-12)
    # the law's default band, 5 mm/s at the TCP, lies inside each joint's range
    band = law.joint_values("velocity_band")
    assert np.allclose(band * levers, 5e-3, rtol=1e-12)


def test_a_joints_value_outside_its_range_widens_that_joint_only():
    base, _ = _phantom_law()
    upper = {t: r[1] for t, r in _ranges(base, "viscous_compensation").items()}
    law, _ = _phantom_law(viscous_compensation=[0.0, 5.0, 0.0])
    got = _ranges(law, "viscous_compensation")
    assert got["controller.viscous_compensation.1"] == (0.0, 5.0, "linear")
    for j in (0, 2):
        target = f"controller.viscous_compensation.{j}"
        assert got[target] == (0.0, upper[target], "linear")
    (p,) = declared_parameters(law, [Parameter("controller.viscous_compensation.1", None,
                                               None, None)])
    assert (p.lower, p.upper, p.scale, p.declared) == (0.0, 5.0, "linear", True)


def test_tune_searches_a_bare_joints_range(tmp_path, capsys):
    text = (EXAMPLES / "phantom_plane.toml").read_text()
    text = text.replace('architecture = "open-loop-impedance"',
                        'architecture = "friction-compensated-impedance"')
    text = text.replace("back_emf_compensation = false\n", "")
    text = text.replace("duration = 2.0", "duration = 0.05")
    path = tmp_path / "phantom.toml"
    path.write_text(text)
    law, _ = _phantom_law()
    lower, upper, scale = law_ranges(law)["controller.coulomb_compensation.2"]
    code = main(["tune", str(path), "--parameter", "controller.coulomb_compensation.2",
                 "--objective", "max-current", "--budget", "3", "--batch", "3", "--json",
                 "--quiet"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ranges"]["controller.coulomb_compensation.2"] == {
        "lower": lower, "upper": upper, "scale": scale, "declared": True}
    assert all(lower <= t["parameters"]["controller.coulomb_compensation.2"] <= upper
               for t in out["trials"])


@pytest.mark.parametrize("index", ["3", "7"])
def test_a_bare_joint_past_the_last_is_one_line_naming_the_indices(tmp_path, capsys, index):
    text = (EXAMPLES / "phantom_plane.toml").read_text()
    text = text.replace('architecture = "open-loop-impedance"',
                        'architecture = "friction-compensated-impedance"')
    text = text.replace("back_emf_compensation = false\n", "")
    path = tmp_path / "phantom.toml"
    path.write_text(text)
    code = main(["tune", str(path), "--parameter", f"controller.viscous_compensation.{index}",
                 "--objective", "max-current", "--budget", "2", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].endswith(
        f"--parameter = 'controller.viscous_compensation.{index}': index {index} is not "
        "allowed: controller.viscous_compensation has one entry per joint, indices 0..2")
