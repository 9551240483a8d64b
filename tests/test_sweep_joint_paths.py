"""Sweep and tune paths into per-joint and per-axis fields of an n-joint scenario.

1. A path that indexes a list the file leaves to its default
   (``controller.viscous_compensation.1``) fills the point with the list in use and
   sets that entry: the other entries are the law's derived defaults, checked here
   against the numbers the laws' docstrings give from the device's own figures
   (task_impedance_family: ``b_f = 0.9 (b_v + d_m n_r^2)``, ``F_c`` the joint's Coulomb
   torque, ``k_e n_r``, ``v_b = 5 mm/s / |J_j(0)|``; task_robust_laws: ``diag M(q0)``,
   ``b_v + d_m n_r^2``, one encoder count a period), computed here, not by the laws.
2. Each swept row equals a single run of the scenario with the value written into the
   file by hand (the whole list, its other entries those numbers), in every figure.
3. The index moves that joint's entry only, and the run feels it where the physics
   says: viscous compensation on joint 1 takes damping out of joint 1 alone
   (``b_v,1 - b_f,1``), so joint 1 swings faster in the fall onto the plane while the
   settled penetration (at rest, ``qd = 0``: no viscous term) does not move.
4. A bad path or index is one line naming the path, the value and what is allowed
   (exit 2 on the command line).
"""

from __future__ import annotations

import copy
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from test_phantom_plane import settled_bound_and_residual

from hapticlab.cli import main
from hapticlab.scenario import load_scenario, scenario_from_dict
from hapticlab.sweep import ndof_metrics, run_sweep, sweep_from_dict
from hapticlab.sweep.spec import SweepError, axis_unit

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
VISCOUS = "controller.viscous_compensation.1"
JOINT_EXAMPLE = EXAMPLES / "sweep_phantom_joint.toml"


def base_data(architecture: str, duration: float = 0.05, sensor: bool = False) -> dict:
    data = tomllib.loads((EXAMPLES / "phantom_plane.toml").read_text())
    data["simulation"]["duration"] = duration
    data["controller"] = {"architecture": architecture}
    if architecture not in ("adaptive-compensated-impedance",
                            "disturbance-observer-impedance"):  # their gravity_model
        data["controller"]["gravity_compensation"] = True
    if sensor:
        data["device"]["force_sensor"] = True
    return data


def documented_defaults(device, period) -> dict:
    """Each per-joint field's default from the laws' docstrings and the device's figures
    (the module's docstring, point 1)."""
    joints = device.joints
    damping = np.array([j.friction.viscous_damping + j.motor.motor_damping * j.reduction**2
                        for j in joints])
    home = np.zeros(device.dof)
    diag = np.diag(device.mass_matrix(home))
    reach = np.linalg.norm(device.jacobian(home), axis=0)
    return {
        "viscous_compensation": 0.9 * damping,
        "coulomb_compensation": np.array([j.friction.coulomb_torque for j in joints]),
        "back_emf_compensation": np.array([j.motor.back_emf_constant * j.reduction
                                           for j in joints]),
        "velocity_band": 5e-3 / reach,
        "nominal_inertia": diag, "nominal_damping": damping, "nominal_posture": home,
        "initial_inertia": diag, "initial_damping": damping,
        "initial_coulomb": np.zeros(device.dof), "initial_offset": np.zeros(device.dof),
        "adaptive_velocity_band": np.asarray(device.position_quanta) / period}


#: architecture -> its per-joint fields (the Params' lists, one entry a joint)
PER_JOINT = {
    "friction-compensated-impedance": ("viscous_compensation", "coulomb_compensation",
                                       "velocity_band", "back_emf_compensation"),
    "gravity-compensated-impedance": ("viscous_compensation", "coulomb_compensation",
                                      "velocity_band", "back_emf_compensation"),
    "force-feedforward-impedance": ("back_emf_compensation",),
    "motion-feedback-impedance": ("back_emf_compensation",),
    "hybrid-impedance": ("back_emf_compensation", "coulomb_compensation", "velocity_band"),
    "adaptive-compensated-impedance": ("initial_inertia", "initial_damping",
                                       "initial_coulomb", "initial_offset", "nominal_posture",
                                       "velocity_band"),
    "disturbance-observer-impedance": ("nominal_inertia", "nominal_damping",
                                       "nominal_posture"),
}


@pytest.mark.parametrize("architecture", sorted(PER_JOINT))
def test_a_list_left_to_its_default_is_filled_with_the_laws_own(architecture):
    data = base_data(architecture, sensor=True)
    base = scenario_from_dict(copy.deepcopy(data))
    expected = documented_defaults(base.device, base.period)
    for field in PER_JOINT[architecture]:
        want = expected["adaptive_velocity_band" if (
            architecture == "adaptive-compensated-impedance" and field == "velocity_band")
            else field]
        for joint in (0, 2):  # an index flipped (j -> n - 1 - j) lands on the other
            value = 2.0 * float(want[joint]) + 1e-3  # a value no default has
            sweep = {**copy.deepcopy(data),
                     "axes": {f"controller.{field}.{joint}": [value]}}
            spec = sweep_from_dict(sweep)
            point = spec.scenario_dict((value,))
            given = point["controller"][field]
            hand = [float(v) for v in want]
            hand[joint] = value
            assert given == pytest.approx(hand, rel=1e-14, abs=1e-300), (field, joint)
            # the law built from the point holds the entry at that joint only
            law = scenario_from_dict(point).law
            held = getattr(law.params, field)
            assert list(held) == given
            # and with the default written back at that joint, the point is the base
            # law to the bit
            again = spec.scenario_dict((given[joint],))
            again["controller"][field][joint] = _in_use(base, field)[joint]
            assert np.array_equal(scenario_from_dict(again).law.packed, base.law.packed)


def _in_use(scenario, field):
    from hapticlab.sweep.joint_fields import joint_values

    return joint_values(scenario.law, field)


def test_a_row_equals_the_file_written_by_hand_and_joint_1_feels_it(tmp_path):
    """Points 2 and 3 of the module's docstring: examples/sweep_phantom_joint.toml (the
    PHANToM's plane, 0.5 s; the law's Coulomb and back-EMF terms written as zeros, its
    viscous term left to the law)."""
    sweep = tomllib.loads(JOINT_EXAMPLE.read_text())
    spec = sweep_from_dict(sweep, base_dir=EXAMPLES)
    assert [a.fill for a in spec.axes] == [("controller", "viscous_compensation")]
    base = scenario_from_dict({k: v for k, v in sweep.items() if k not in ("axes",
                                                                          "metrics")})
    defaults = documented_defaults(base.device, base.period)["viscous_compensation"]
    table = run_sweep(spec, chunk_size=2)  # two chunks
    text = JOINT_EXAMPLE.read_text()
    axes = '[axes]\n"controller.viscous_compensation.1" = [0.0, 0.002, 0.005]'
    assert axes in text
    for run, row in table.iterrows():
        hand = [float(defaults[0]), float(row[VISCOUS]), float(defaults[2])]
        body = text.replace(axes, "").replace(
            'architecture = "friction-compensated-impedance"\n',
            'architecture = "friction-compensated-impedance"\n'
            f"viscous_compensation = {hand!r}\n")
        body = "\n".join(line for line in body.splitlines()
                         if not line.startswith(("metrics", '           "max(')))
        path = tmp_path / f"run{run}.toml"
        path.write_text(body)
        single = load_scenario(path)
        assert single.law.params.viscous_compensation == tuple(hand)
        result = single.run()
        values, warnings = ndof_metrics.run_metrics(spec.metrics, result)
        assert warnings == row["warnings"] == ""
        for name in spec.metric_columns:
            assert values[name] == row[name], (run, name)
        # at rest the viscous term is zero (qd = 0): every row settles at F/k within the
        # statics' bound of tests/test_phantom_plane.py (encoder counts, static friction)
        bound, _, _, qd = settled_bound_and_residual(single, result)
        assert np.max(np.abs(qd)) < 1e-9 and bound < 0.1 * 0.002
        assert abs(row["settled_penetration_m"] - 1.0 / 500.0) <= bound, run
    # the fall: each step of b_f,1 takes damping out of joint 1 (b_v,1 + d_m n_r^2 -
    # b_f,1: 5e-4, -1.5e-3, -4.5e-3 N*m*s/rad), so joint 1 swings faster
    swing = table["max(joint.1.velocity_rad_per_s)"].to_numpy()
    assert np.all(np.diff(swing) > 0.0), swing


def test_hand_and_initial_angle_lists_left_out_are_filled():
    data = base_data("open-loop-impedance")
    del data["operator"]["stiffness"]  # zeros per task axis (TaskSpaceHand)
    del data["simulation"]["initial_joint_angles"]  # zeros per joint
    data["axes"] = {"operator.stiffness.z": [150.0], "operator.stiffness[0]": [120.0],
                    "simulation.initial_joint_angles.1": [0.3], "operator.damping.y": [7.0]}
    spec = sweep_from_dict(data)
    assert spec.axes[0].tokens == ("operator", "stiffness", 2)  # z is the third task axis
    assert spec.axes[3].tokens == ("operator", "damping", 1)
    point = spec.scenario_dict((150.0, 120.0, 0.3, 7.0))
    scenario = scenario_from_dict(point)
    assert scenario.hand.stiffness == (120.0, 0.0, 150.0)
    assert scenario.hand.damping == (2.0, 7.0, 2.0)  # the file's list, its y entry set
    assert scenario.initial_joint_angles == (0.0, 0.3, 0.0)
    assert [axis_unit(spec, a) for a in spec.axes] == ["N/m", "N/m", "rad", "N*s/m"]
    # the five-bar has two task axes, x and y
    five = tomllib.loads((EXAMPLES / "five_bar_plane.toml").read_text())
    five["axes"] = {"operator.force.z": [1.0]}
    with pytest.raises(SweepError, match=r"axes.operator.force.z = 1.0: 'z' is not a task "
                                         r"axis of device 'haply-2diy': the axes are x, y "
                                         r"\(or their indices 0..1\)"):
        sweep_from_dict(five, base_dir=EXAMPLES)


def test_a_per_joint_axis_has_its_fields_unit():
    data = base_data("friction-compensated-impedance")
    data["axes"] = {VISCOUS: [0.001], "controller.coulomb_compensation.0": [0.01]}
    spec = sweep_from_dict(data)
    assert [axis_unit(spec, a) for a in spec.axes] == ["N*m*s/rad", "N*m"]


@pytest.mark.parametrize("path, words", [
    ("controller.viscous_compensation.3",
     "axes.controller.viscous_compensation.3 = 0.001: index 3 is not allowed: "
     "controller.viscous_compensation has one entry per joint, indices 0..2"),
    ("controller.omega1.0",
     "axes.controller.omega1.0 = 0.001: controller.omega1 is not a list, so 0 cannot "
     "index it; a per-joint or per-axis index follows one of: "
     "controller.viscous_compensation, "),
    ("operator.force.3",
     "axes.operator.force.3 = 0.001: operator.force.3 is not in the base scenario "
     "(operator.force has 3 entries); the indices allowed: 0..2"),
    ("operator.force.w",
     "axes.operator.force.w = 0.001: 'w' is not a task axis of device "
     "'phantom-premium-1.5': the axes are x, y, z (or their indices 0..2)"),
    ("simulation.initial_joint_angles.x",  # a joint's list: no task axis names it
     "axes.simulation.initial_joint_angles.x = 0.001: simulation.initial_joint_angles is a "
     "list, so 'x' cannot name an entry: index it by a number, 0..2"),
    ("controller.viscous_compensation.1.x",
     "controller.viscous_compensation[1] is a number; end the path there"),
])
def test_a_bad_index_is_one_line_naming_path_value_and_what_is_allowed(path, words,
                                                                        tmp_path, capsys):
    data = base_data("friction-compensated-impedance")
    data["axes"] = {path: [0.001]}
    with pytest.raises(SweepError) as err:
        sweep_from_dict(data)
    assert words in str(err.value) and "\n" not in str(err.value)
    # on the command line: that line, exit 2
    lines = [f'scenario = "{EXAMPLES / "phantom_plane.toml"}"', "[axes]",
             f'"{path}" = [0.001]']
    body = "\n".join(lines) + "\n"
    file = tmp_path / "bad.toml"
    file.write_text(body)
    assert main(["sweep", str(file), "--quiet"]) == 2
    err_lines = capsys.readouterr().err.strip().splitlines()
    assert len(err_lines) == 1
    if path == "controller.viscous_compensation.3":  # the example's own law has none
        assert "controller.viscous_compensation is not a list" in err_lines[0]
    else:
        assert path in err_lines[0]


def test_a_tune_of_a_per_joint_field_left_to_its_default(capsys, tmp_path):
    """``--parameter controller.viscous_compensation.1=LOW:HIGH`` on a file that leaves
    the list to the law: every trial's scenario holds joint 0's and 2's defaults, and
    the tune's base value is the law's own entry."""
    text = (EXAMPLES / "phantom_plane.toml").read_text().replace(
        'architecture = "open-loop-impedance"', 'architecture = "friction-compensated-impedance"'
    ).replace("back_emf_compensation = false\n", "").replace("duration = 2.0",
                                                            "duration = 0.05")
    # joint 1's friction unlike the others', so that its default is its own
    text += "\n[device.joints.1.friction]\nviscous_damping = 0.002\n"
    path = tmp_path / "friction.toml"
    path.write_text(text)
    code = main(["tune", str(path), "--parameter", f"{VISCOUS}=0:0.002",
                 "--objective", "max-current", "--budget", "2", "--batch", "2", "--json",
                 "--quiet"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    scenario = load_scenario(path)
    defaults = documented_defaults(scenario.device, scenario.period)["viscous_compensation"]
    assert scenario.device.joints[1].friction.viscous_damping == 0.002
    assert out["defaults"][VISCOUS] == pytest.approx(defaults[1], rel=1e-14)
    assert abs(defaults[1] - defaults[0]) > 1e-3
    assert out["ranges"][VISCOUS] == {"lower": 0.0, "upper": 0.002, "scale": "linear",
                                      "declared": False}
    assert all(0.0 <= t["parameters"][VISCOUS] <= 0.002 for t in out["trials"])


def test_at_n_1_the_filled_entries_are_the_one_dof_laws_own():
    """At n = 1 (the 1-DoF device as one joint, the motor shaft: x = P q, F = tau / P)
    the list a path fills is the 1-DoF friction compensator's own default
    (controllers/friction_compensation.py's ``friction_terms``, a separate
    implementation) moved to the joint: ``b P^2``, ``F_c P``, ``v_b / P``,
    ``(k_e / P) P``."""
    import hapticlab
    from hapticlab.controllers import REGISTRY
    from hapticlab.controllers.task_registry import task_laws
    from hapticlab.device.as_articulated import as_articulated
    from hapticlab.environment.plane import planes_table
    from hapticlab.sweep.joint_fields import joint_values

    name = "friction-compensated-impedance"
    for preset in ("kth-ballscrew", "rice-haptic-paddle"):
        device = hapticlab.get_preset(preset)
        P = device.ratio
        one = REGISTRY[name].Params().friction_terms(device)
        cls = task_laws()[name]
        law = cls(cls.Params(), as_articulated(device), planes_table([], 1),
                  device.clock.sample_period)
        expected = {"viscous_compensation": one["viscous_compensation"] * P**2,
                    "coulomb_compensation": one["coulomb_compensation"] * P,
                    "back_emf_compensation": one["back_emf_compensation"] * P}
        for field, value in expected.items():
            (got,) = joint_values(law, field)
            assert got == pytest.approx(value, rel=1e-12), (preset, field)
        # the band: the 1-DoF law's 5 mm/s at the TCP is 5 mm/s / P at the shaft
        (band,) = joint_values(law, "velocity_band")
        assert band == pytest.approx(one["velocity_band"] / P, rel=1e-12)
