"""The first n-DoF run, end to end: the PHANToM pushed into a plane
(examples/phantom_plane.toml), a free run under quantised gravity compensation, and the
n-joint scenario files' validation.

The settled state's bound (derived here, evaluated at the settled posture). At rest
(``qd = 0``, so the measured velocity is 0 and the windings carry ``u / R = i_ref``)
each joint's torque balance is::

    J(q_m)^T F_env(x_m) + g(q_m) + J(q)^T F_hand(x) - g(q) = -f,   |f_j| <= F_s,j

``q_m = floor(q / dq) dq`` the encoder reading, ``F_s`` the joints' static friction.
With ``F_env = k d_m n`` and ``F_hand = -F n + (tangential springs)``, the normal
component of ``J(q_m)^-T`` applied to it gives
``k d_m = F + n.((J_m^-T J^T - I) F_hand) + (J_m^-1 n).(g(q) - g(q_m) - f)``, and the
true penetration differs from the measured one by at most the encoders' task-space
resolution along ``n``, ``sum_j |n.J_j| dq_j``. So

    |d - F/k| <= sum_j |n.J_j| dq_j
                 + (|n.((J_m^-T J^T - I) F_hand)| + sum_j |(J_m^-1 n)_j| (e_j + F_s,j)) / k

with ``e_j = sum_i |dg_j/dq_i| dq_i`` (one count of each joint; derivatives by central
differences here).
"""

import tomllib
from pathlib import Path

import numpy as np
import pytest

import hapticlab
from hapticlab.cli import main
from hapticlab.controllers.task_registry import get_task_law
from hapticlab.engine.articulated_run import simulate_articulated
from hapticlab.environment.plane import planes_table
from hapticlab.scenario import load_scenario, scenario_from_dict

EXAMPLE = Path(__file__).parent.parent / "examples" / "phantom_plane.toml"


def open_loop(device, table, gravity_compensation=True):
    """The registry's ``open-loop-impedance`` (whichever module declares it), gravity
    compensation as asked, no back-EMF compensation, at 1 kHz."""
    cls = get_task_law("open-loop-impedance")
    return cls(cls.Params(gravity_compensation=gravity_compensation,
                          back_emf_compensation=False), device, table, 1e-3)


def quantise(q, dq):
    return np.floor(q / dq) * dq


def gravity_slopes(device, q, h=1e-6):
    """``|dg_j/dq_i|`` by central differences."""
    cols = [(device.gravity_torque(q + h * e) - device.gravity_torque(q - h * e)) / (2 * h)
            for e in np.eye(device.dof)]
    return np.abs(np.column_stack(cols))


def final_state(result, device):
    q = np.array([result[f"joint.{j}.position_rad"][-1] for j in range(device.dof)])
    qd = np.array([result[f"joint.{j}.velocity_rad_per_s"][-1] for j in range(device.dof)])
    return q, qd


def settled_bound_and_residual(scenario, result):
    device, plane, hand = scenario.device, scenario.planes[0], scenario.hand
    n = np.array(plane.normal)
    dq = device.position_quanta
    q, qd = final_state(result, device)
    q_m = quantise(q, dq)
    x, x_m = device.forward_kinematics(q), device.forward_kinematics(q_m)
    J, J_m = device.jacobian(q), device.jacobian(q_m)
    f_hand = hand.hand_force(x, J @ qd)
    # the plane's force written out here: k (p - n.x_m) n, inside
    d_m = plane.position - n @ x_m
    f_env = plane.stiffness * max(d_m, 0.0) * n
    static = np.array([j.friction.static_torque for j in device.joints])
    e = gravity_slopes(device, q) @ dq
    w = np.linalg.solve(J_m, n)  # J_m^-1 n
    coupling = n @ (np.linalg.solve(J_m.T, J.T @ f_hand) - f_hand)
    bound = (np.abs(n @ J) @ dq
             + (abs(coupling) + np.abs(w) @ (e + static)) / plane.stiffness)
    residual = J_m.T @ f_env + device.gravity_torque(q_m) + J.T @ f_hand \
        - device.gravity_torque(q)
    return bound, residual, static, qd


@pytest.fixture(scope="module")
def example():
    scenario = load_scenario(EXAMPLE)
    return scenario, scenario.run()


def test_example_settles_at_f_over_k(example):
    scenario, result = example
    plane, hand = scenario.planes[0], scenario.hand
    force = -hand.force[1]
    assert force == 1.0 and tuple(plane.normal) == (0.0, 1.0, 0.0)  # the comment's claim
    target = force / plane.stiffness  # 2.0 mm
    depth = plane.position - result["tcp_position_m.y"][-1]
    bound, residual, static, qd = settled_bound_and_residual(scenario, result)
    assert np.max(np.abs(qd)) < 1e-9  # at rest
    assert bound < 0.1 * target  # the bound is a real test: under a tenth of F/k
    assert abs(depth - target) <= bound
    # the force balance: what is left is held by the joints' static friction
    assert np.all(np.abs(residual) <= static * (1 + 1e-9))
    # the TCP fell 2 mm onto the plane first, then pressed in
    assert result["tcp_position_m.y"][0] - plane.position == pytest.approx(0.002, abs=1e-8)


def test_five_bar_example_settles_at_f_over_k():
    """examples/five_bar_plane.toml: the Haply 2DIY in its plane, the same bound."""
    scenario = load_scenario(EXAMPLE.parent / "five_bar_plane.toml")
    result = scenario.run()
    plane = scenario.planes[0]
    target = -scenario.hand.force[1] / plane.stiffness
    depth = plane.position - result["tcp_position_m.y"][-1]
    bound, residual, static, qd = settled_bound_and_residual(scenario, result)
    assert target == pytest.approx(0.002)
    assert np.max(np.abs(qd)) < 1e-9
    assert bound < 0.15 * target  # 0.23 mm: mostly the assumed joint friction
    assert abs(depth - target) <= bound
    assert np.all(np.abs(residual) <= static * (1 + 1e-9) + 1e-12)


def test_frictionless_stays_within_the_quantisation_bound(example):
    """Friction off, the bound is the encoders' and the quantised gravity
    compensation's alone (38 um here, against F/k = 2 mm). Without friction to hold it
    the quantised loop does not come to rest: it keeps a limit cycle across the count
    edges (measured: 7 um peak to peak along y, 1e-3 rad/s), which stays inside the
    static bound over the whole last second."""
    scenario, _ = example
    free = scenario.device.with_overrides(
        {f"joint.{j}.{name}": 0.0 for j in range(3)
         for name in ("coulomb_torque", "static_torque")})
    law = open_loop(free, scenario.law.environment_table)
    run = type(scenario)(free, law, scenario.planes, scenario.hand, 3.0, scenario.period,
                         scenario.substeps, scenario.initial_joint_angles, True)
    result = run.run()
    target = 1.0 / run.planes[0].stiffness
    depth = run.planes[0].position - result["tcp_position_m.y"][-1000:]
    bound, _residual, static, _qd = settled_bound_and_residual(run, result)
    assert np.all(static == 0.0)
    assert bound < 0.05 * target
    assert np.all(np.abs(depth - target) <= bound)


def test_free_run_drifts_no_more_than_quantised_gravity_compensation_allows():
    """No plane, hand off, gravity compensation on, no friction, starting at rest and
    held (the windings at the law's first current). The torque left unbalanced is
    ``g(q_m) - g(q)``, at most ``e_j = sum_i |dg_j/dq_i| dq_i``, so from rest
    ``|q(t) - q0| <= (1/2) ||M^-1|| ||e|| t^2`` (the damping, the back-EMF and the
    friction only slow it; the Coriolis terms are second order in the speed, and M's
    change over a sub-milliradian move is below 1%, covered by a factor 1.1)."""
    device = hapticlab.get_preset("phantom-premium-1.5").with_overrides(
        {f"joint.{j}.{name}": 0.0 for j in range(3)
         for name in ("coulomb_torque", "static_torque")})
    law = open_loop(device, planes_table([], 3))
    q0 = np.array([0.2, 0.3, 0.5])
    duration = 0.5
    result = simulate_articulated(device, law, None, duration, 1e-3, 10, q0, held_start=True)
    q = np.column_stack([result[f"joint.{j}.position_rad"] for j in range(3)])
    t = result.time
    e = gravity_slopes(device, q0) @ device.position_quanta
    inv_m = np.linalg.norm(np.linalg.inv(device.mass_matrix(q0)), 2)
    joint_bound = 1.1 * 0.5 * inv_m * np.linalg.norm(e) * t**2
    drift = np.linalg.norm(q - q0, axis=1)
    assert np.all(drift <= joint_bound + 1e-12)
    x = np.column_stack([result[f"tcp_position_m.{a}"] for a in "xyz"])
    tcp_drift = np.linalg.norm(x - x[0], axis=1)
    tcp_bound = np.linalg.norm(device.jacobian(q0), 2) * joint_bound * 1.01
    assert np.all(tcp_drift <= tcp_bound + 1e-12)
    assert tcp_bound[-1] < 1e-3  # the bound is sub-millimetre: gravity is compensated
    # without compensation the same start falls by far more than the bound
    off = open_loop(device, planes_table([], 3), gravity_compensation=False)
    fall = simulate_articulated(device, off, None, 0.05, 1e-3, 10, q0, held_start=True)
    fallen = np.linalg.norm([fall[f"joint.{j}.position_rad"][-1] - q0[j] for j in range(3)])
    assert fallen > 100 * joint_bound[50]


def test_example_signals_are_named_per_axis_and_joint(example):
    _, result = example
    for prefix in ("tcp_position_m", "tcp_velocity_m_per_s", "environment_force_N",
                   "hand_force_N"):
        for axis in "xyz":
            assert f"{prefix}.{axis}" in result.signals
    for j in range(3):
        for name in ("position_rad", "velocity_rad_per_s", "current_A", "duty"):
            assert f"joint.{j}.{name}" in result.signals
    # what the law saw: each encoder's floor(q / dq) dq (sensors.transduce's rule), its
    # backward difference over T, and the plane's closed form at the measured TCP
    scenario = load_scenario(EXAMPLE)
    device, plane = scenario.device, scenario.planes[0]
    dq = device.position_quanta
    q_all = np.column_stack([result[f"joint.{j}.position_rad"] for j in range(3)])
    q_m = np.column_stack([result[f"joint.{j}.measured_position_rad"] for j in range(3)])
    np.testing.assert_array_equal(q_m, quantise(q_all, dq))
    qd_m = np.column_stack([result[f"joint.{j}.measured_velocity_rad_per_s"]
                            for j in range(3)])
    np.testing.assert_allclose(qd_m[1:], np.diff(q_m, axis=0) / scenario.period, rtol=1e-12)
    depth_m = plane.position - np.array([device.forward_kinematics(q)[1] for q in q_m])
    np.testing.assert_allclose(result["environment_force_N.y"],
                               plane.stiffness * np.maximum(depth_m, 0.0), rtol=1e-9,
                               atol=1e-12)
    assert np.max(depth_m) > 0.0019  # in contact
    # the TCP is f(q) of the recorded joints, at a tick picked in the middle
    k = 700
    q = [result[f"joint.{j}.position_rad"][k] for j in range(3)]
    np.testing.assert_allclose([result[f"tcp_position_m.{a}"][k] for a in "xyz"],
                               device.forward_kinematics(q), rtol=1e-12)


def test_cli_runs_the_example_with_task_space_columns(tmp_path, capsys):
    csv = tmp_path / "run.csv"
    assert main(["simulate", str(EXAMPLE), "--json", "--csv", str(csv),
                 "--plot", str(tmp_path / "p.png")]) == 0
    import json

    summary = json.loads(capsys.readouterr().out)
    assert summary["dof"] == 3
    assert summary["final_tcp_position_m"]["y"] == pytest.approx(0.08234781 - 0.002, abs=2e-4)
    assert any("--plot was not drawn" in w for w in summary["warnings"])
    assert not (tmp_path / "p.png").exists()
    header = csv.read_text().splitlines()[0].split(",")
    assert "tcp_position_m.y" in header and "joint.2.current_A" in header


def _edited(**sections):
    data = tomllib.loads(EXAMPLE.read_text())
    for key, value in sections.items():
        path = key.split("__")
        table = data
        for part in path[:-1]:
            table = table.setdefault(part, {})
        table[path[-1]] = value
    return data


def test_per_joint_override_reaches_the_joint():
    scenario = scenario_from_dict(_edited(device__joints={"1": {"motor": {"resistance": 3.0}}}))
    assert scenario.device.joints[1].motor.resistance == 3.0
    assert scenario.device.joints[0].motor.resistance == 2.18
    assert [j.motor.resistance for j in scenario.law.device.joints] == [2.18, 3.0, 2.18]


@pytest.mark.parametrize("order", [("coulomb_torque", "static_torque"),
                                   ("static_torque", "coulomb_torque")])
def test_a_component_table_is_checked_as_a_whole(order):
    """Static >= Coulomb friction is a cross-field rule: lowering both at once is valid in
    either order, and a pair that breaks it names the field."""
    scenario = scenario_from_dict(_edited(device__joints={"0": {"friction": {
        name: 0.0 for name in order}}}))
    friction = scenario.device.joints[0].friction
    assert (friction.coulomb_torque, friction.static_torque) == (0.0, 0.0)
    from hapticlab.errors import ParameterError

    with pytest.raises(ParameterError, match=r"^device\.joints\.0\.friction\.static_torque = "):
        scenario_from_dict(_edited(device__joints={"0": {"friction": {
            "coulomb_torque": 0.02, "static_torque": 0.01}}}))


@pytest.mark.parametrize("edit, message", [
    ({"device__joints": {"1": {"motor": {"resistance": -1.0}}}},
     "device.joints.1.motor.resistance = -1.0 is not allowed"),
    ({"device__joints": {"3": {"motor": {"resistance": 1.0}}}}, "device.joints.3 is not"),
    ({"device__joints": {"0": {"motr": {"resistance": 1.0}}}}, "device.joints.0.motr is not"),
    ({"device__joints": {"0": {"motor": {"resistanse": 1.0}}}},
     "device.joints.0.motor.resistanse is not"),
    ({"environment__objects": [{"type": "plane", "normal": [0.0, 1.0]}]},
     "environment.objects[0].normal has 2 components"),
    ({"environment__objects": [{"type": "plane", "normal": [0.0, 1.0, 1.0]}]},
     "environment.objects[0].normal = "),
    ({"environment__objects": [{"type": "wall"}]}, "environment.objects[0].type = 'wall'"),
    ({"operator": {"type": "task-hand", "force": [0.0, -1.0]}},
     "operator.force has 2 components"),
    ({"operator__stiffness": [1.0, -1.0, 0.0]}, "operator.stiffness = "),
    ({"controller__architecture": "no-such-law"}, "controller.architecture = 'no-such-law'"),
    ({"controller__gravity_compensation": 1}, "controller.gravity_compensation = 1 is not"),
    ({"controller__gain": 1.0}, "controller: unknown field(s) gain"),
    ({"simulation__method": "euler"}, "simulation.method = 'euler' is not allowed"),
    ({"simulation__delay": -1}, "simulation.delay = -1 is not allowed"),
    ({"simulation__initial_joint_angles": [0.0]}, "simulation.initial_joint_angles = "),
    ({"simulation__locked": True}, "simulation: unknown field(s) locked"),
])
def test_bad_n_dof_scenarios_name_the_field(edit, message):
    from hapticlab.errors import ParameterError

    with pytest.raises(ParameterError) as err:
        scenario_from_dict(_edited(**edit))
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_bad_override_exits_2_in_one_line(tmp_path, capsys):
    text = EXAMPLE.read_text().replace(
        "[controller]", "[device.joints.1.motor]\nresistance = -1.0\n\n[controller]")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["simulate", str(path), "--json"]) == 2
    err = capsys.readouterr().err
    assert err == ("hapticlab: error: device.joints.1.motor.resistance = -1.0 is not "
                   "allowed: must be a finite number > 0 (ohm)\n")


def test_one_dof_scenarios_are_still_read_as_before():
    from hapticlab.scenario import Scenario

    assert isinstance(load_scenario(EXAMPLE.parent / "wall.toml"), Scenario)
