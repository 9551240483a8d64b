"""Sweeps on an n-joint device: the n-joint batch equals single runs to the bit, the
field paths reach per-joint fields, the metrics against the statics of the PHANToM at
rest, Dask's rows equal the local ones, bad input is one line and exit 2.

The settled state (derived here, independently of the law's code; the derivation of
tests/test_phantom_plane.py with the gravity compensation a switch). At rest the
windings carry ``i_ref`` and each joint's torque balance is::

    J(q_m)^T F_env + c g(q_m) + J(q)^T F_hand - g(q) = -f,     |f_j| <= F_s,j

(``c`` 1 with gravity compensation, 0 without; ``q_m = floor(q / dq) dq`` the encoder
reading; ``F_env = k d_m n`` the plane's force at the measured TCP). So the measured
penetration is

    k d_m = n . J_m^-T (g(q) - c g(q_m) - J^T F_hand) - (J_m^-1 n) . f

and the true one differs from it by at most the encoders' resolution along ``n``,
``sum_j |n . J_j| dq_j``: ``|d - d_pred| <= sum_j |n.J_j| dq_j + |J_m^-1 n| . F_s / k``
with ``d_pred`` the first term over ``k``. Without gravity compensation the plane
carries the arm's weight as well as the push: ``d - F/k`` is the weight's share.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hapticlab.cli import main
from hapticlab.engine.articulated_batch import simulate_articulated_batch
from hapticlab.errors import ParameterError
from hapticlab.scenario import scenario_from_dict
from hapticlab.sweep import run_sweep, sweep_from_dict
from hapticlab.sweep.ndof_points import as_run
from hapticlab.sweep.spec import SweepError, axis_unit

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
EXAMPLE = EXAMPLES / "sweep_phantom.toml"
STIFFNESS = "environment.objects.0.stiffness"
GRAVITY = "controller.gravity_compensation"


def example_data(duration=None):
    data = tomllib.loads(EXAMPLE.read_text())
    if duration is not None:
        data["simulation"]["duration"] = duration
    return data


def base_scenario(duration):
    data = example_data(duration)
    return {k: v for k, v in data.items() if k not in ("axes", "metrics")}


def test_the_batch_equals_single_runs_to_the_bit():
    """Four runs of one device kind that differ in a joint's winding, the plane's
    stiffness, the law's switch and the hand (one without): every signal of each equals
    its own single run's."""
    scenarios = []
    for k, resistance, gravity, hand in ((300.0, 2.18, True, True), (900.0, 3.1, True, True),
                                         (500.0, 2.18, False, True), (500.0, 2.5, True, False)):
        data = base_scenario(0.15)
        data["environment"]["objects"][0]["stiffness"] = k
        data["device"]["joints"] = {"1": {"motor": {"resistance": resistance}}}
        data["controller"]["gravity_compensation"] = gravity
        if not hand:  # hand off: its rows are zeros in the batch
            del data["operator"]
        scenarios.append(scenario_from_dict(data))
    first = scenarios[0]
    batch = simulate_articulated_batch([as_run(s) for s in scenarios], first.duration,
                                       first.period, first.substeps)
    assert scenarios[1].device.joints[1].motor.resistance == 3.1
    for scenario, got in zip(scenarios, batch, strict=True):
        single = scenario.run()
        assert set(got.signals) == set(single.signals)
        for name, values in single.signals.items():
            assert np.array_equal(got[name], values), name
    # the runs differ (a batch that ran run 0 three times would pass the loop above
    # only if the scenarios were equal)
    assert not np.array_equal(batch[0]["tcp_position_m.y"], batch[1]["tcp_position_m.y"])


def test_a_batch_refuses_runs_it_cannot_share():
    phantom = scenario_from_dict(base_scenario(0.1))
    five_bar = scenario_from_dict(tomllib.loads((EXAMPLES / "five_bar_plane.toml")
                                                .read_text()))
    runs = [as_run(phantom), as_run(five_bar)]
    with pytest.raises(ParameterError, match="run 1 differs from run 0 in its mechanism"):
        simulate_articulated_batch(runs, 0.1, 1e-3)
    data = base_scenario(0.1)
    data["environment"]["objects"] = []
    free = scenario_from_dict(data)
    with pytest.raises(ParameterError, match="run 1 differs from run 0 in its number of "
                                             "planes"):
        simulate_articulated_batch([as_run(phantom), as_run(free)], 0.1, 1e-3)
    with pytest.raises(ParameterError, match="no runs"):
        simulate_articulated_batch([], 0.1, 1e-3)


def predicted_penetration(scenario, q):
    """``d_pred`` and its bound (the module's docstring) at the settled angles ``q``."""
    device, plane, hand = scenario.device, scenario.planes[0], scenario.hand
    n, dq, k = np.array(plane.normal), device.position_quanta, plane.stiffness
    q_m = np.floor(q / dq) * dq
    J, J_m = device.jacobian(q), device.jacobian(q_m)
    f_hand = hand.hand_force(device.forward_kinematics(q), np.zeros(3))
    comp = device.gravity_torque(q_m) if scenario.law.params.gravity_compensation else 0.0
    torque = device.gravity_torque(q) - comp - J.T @ f_hand
    d_pred = n @ np.linalg.solve(J_m.T, torque) / k
    static = np.array([j.friction.static_torque for j in device.joints])
    bound = np.abs(n @ J) @ dq + np.abs(np.linalg.solve(J_m, n)) @ static / k
    return d_pred, bound, q_m, J_m


def test_the_example_settles_where_the_statics_say(capsys):
    """examples/sweep_phantom.toml (its 6 runs, 0.5 s), with the final joint angles and
    currents added as metrics: each run's settled penetration against the balance at rest
    (the module's docstring), the static penetration F/k of the 1 N push, and each
    joint's final current against the law's own equation written out here,
    ``i = (J_m^T F_env + c g(q_m)) / (n_r k_t)`` (task_impedance's docstring)."""
    data = example_data()
    extra = [f"final(joint.{j}.{s})" for s in ("position_rad", "velocity_rad_per_s",
                                                 "current_A") for j in range(3)]
    data["metrics"] = data["metrics"] + ["rendered_stiffness_N_per_m"] + extra
    spec = sweep_from_dict(data, base_dir=EXAMPLES)
    assert spec.dof == 3 and spec.n_runs == 6
    table = run_sweep(spec, chunk_size=4)  # two chunks: 4 + 2
    per_joint = [f"joint.{j}.{m}" for m in ("max_current_A", "saturated_fraction")
                 for j in range(3)]
    assert list(table.columns) == [STIFFNESS, GRAVITY, "max_penetration_m",
                                   "settled_penetration_m", "static_penetration_m",
                                   "penetration_error_m", *per_joint,
                                   "rendered_stiffness_N_per_m", *extra, "warnings"]
    assert list(table.index) == list(range(6))
    for run, row in table.iterrows():
        scenario = scenario_from_dict(spec.scenario_dict((row[STIFFNESS], row[GRAVITY])))
        k = row[STIFFNESS]
        assert scenario.planes[0].stiffness == k
        q = np.array([row[f"final(joint.{j}.position_rad)"] for j in range(3)])
        d_pred, bound, q_m, J_m = predicted_penetration(scenario, q)
        assert bound < 0.2 * d_pred
        assert abs(row["settled_penetration_m"] - d_pred) <= bound, run
        # F/k: the hand's 1 N push (no spring along the normal, at rest)
        assert row["static_penetration_m"] == pytest.approx(1.0 / k, rel=1e-6)
        assert row["penetration_error_m"] == pytest.approx(
            row["settled_penetration_m"] - 1.0 / k, rel=1e-5)
        # the stiffness felt, F / d_s = k (F/k) / d_s: |F/k - d_s| <= bound + |d_pred - F/k|
        slack = bound + abs(d_pred - 1.0 / k)
        assert abs(row["rendered_stiffness_N_per_m"] - k) <= \
            k * slack / row["settled_penetration_m"]
        assert abs(row["rendered_stiffness_N_per_m"] * row["settled_penetration_m"] - 1.0) \
            < 1e-6  # F = 1 N
        # the joint currents at rest, through the law's equation at the measured TCP
        device, plane = scenario.device, scenario.planes[0]
        x_m = device.forward_kinematics(q_m)
        f_env = plane.stiffness * max(plane.position - x_m[1], 0.0) * np.array(plane.normal)
        tau = J_m.T @ f_env + (device.gravity_torque(q_m) if row[GRAVITY] else 0.0)
        i_ref = tau / np.array([jt.torque_per_current for jt in device.joints])
        got = np.array([row[f"final(joint.{j}.current_A)"] for j in range(3)])
        # at rest (qd = 0, stuck in the friction band) u = R i_ref held gives i = i_ref
        # (L / R = 0.11 ms, a tenth of a period). The plant's winding settles up to
        # 3.5e-5 A above u / R at rest (seen here, said to the plant's owner in issue
        # 20's notes): 5e-5 A keeps the check a mapping of each joint's column to its own
        # equation (the joints' currents differ by 0.2 to 1 A)
        qd = np.array([row[f"final(joint.{j}.velocity_rad_per_s)"] for j in range(3)])
        assert np.all(qd == 0.0)
        np.testing.assert_allclose(got, i_ref, rtol=0.0, atol=5e-5)
        for j in range(3):
            assert row[f"joint.{j}.max_current_A"] >= abs(got[j])
            assert 0.0 <= row[f"joint.{j}.saturated_fraction"] <= 1.0
    on, off = table[table[GRAVITY]], table[~table[GRAVITY]]
    # without compensation the weight's share: far beyond the compensated runs' error
    assert np.all(np.abs(off["penetration_error_m"].to_numpy()
                         - on["penetration_error_m"].to_numpy()) > 5e-5)
    # the saturated run says so in its row (the impact on the 1000 N/m plane)
    stiff = table[(table[STIFFNESS] == 1000.0) & table[GRAVITY]].iloc[0]
    assert stiff["joint.1.saturated_fraction"] > 0.0
    assert "joint 1 was saturated or current-limited" in stiff["warnings"]


def test_paths_to_per_joint_fields_and_their_units():
    data = example_data(0.1)
    data["axes"] = {"device.joints.1.motor.resistance": [2.18, 3.0],
                    "device.l1": [0.215], "operator.stiffness[0]": [150.0],
                    STIFFNESS: [400.0], "simulation.initial_joint_angles.1": [0.31]}
    spec = sweep_from_dict(data, base_dir=EXAMPLES)
    tokens = {a.path: a.tokens for a in spec.axes}
    assert tokens["device.joints.1.motor.resistance"] == ("device", "joints", "1", "motor",
                                                          "resistance")
    assert tokens[STIFFNESS] == ("environment", "objects", 0, "stiffness")
    assert tokens["simulation.initial_joint_angles.1"] == ("simulation",
                                                           "initial_joint_angles", 1)
    built = scenario_from_dict(spec.scenario_dict((3.0, 0.2, 150.0, 400.0, 0.31)))
    assert built.device.joints[1].motor.resistance == 3.0
    assert built.device.joints[0].motor.resistance == 2.18
    assert built.device.mechanism.l1 == 0.2
    assert built.hand.stiffness[0] == 150.0 and built.planes[0].stiffness == 400.0
    assert built.initial_joint_angles == (0.2, 0.31, 0.5)
    units = [axis_unit(spec, a) for a in spec.axes]
    assert units == ["ohm", "m", "N/m", "N/m", "rad"]


@pytest.mark.parametrize("axes, words", [
    ({"device.joints.3.motor.resistance": [2.0]},
     "axes.device.joints.3.motor.resistance = 2.0: device.joints.3 is not allowed: the "
     "joints are 0..2"),
    ({"device.joints.1.motor.resistanse": [2.0]},
     "device.joints.1.motor.resistanse is not allowed: motor's fields are resistance"),
    ({"device.joints.1.motor.resistance": [-1.0]}, "device.joints.1.motor.resistance"),
    ({"environment.objects.2.stiffness": [1.0]},
     "environment.objects[2] is not in the base scenario (environment.objects has 1 "
     "entries)"),
    ({"operator.force.3": [1.0]}, "operator.force.3 is not in the base scenario"),
    ({"controller.omega1": [300.0]}, "controller: unknown field(s) omega1"),
])
def test_a_bad_axis_is_one_line_naming_it(axes, words):
    data = example_data(0.1)
    data["axes"] = axes
    with pytest.raises(SweepError) as err:
        sweep_from_dict(data, base_dir=EXAMPLES)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_the_command_line_refuses_bad_n_dof_sweeps_with_exit_2(tmp_path, capsys):
    text = EXAMPLE.read_text()
    cases = {"joint": text.replace('"controller.gravity_compensation" = [true, false]',
                                   '"device.joints.7.motor.resistance" = [2.0]'),
             "metric": text.replace('metrics = ["max_penetration_m",',
                                    'metrics = ["zwidth_stable", "max_penetration_m",'),
             "signal": text.replace('metrics = ["max_penetration_m",',
                                    'metrics = ["max(joint.9.current_A)", '
                                    '"max_penetration_m",').replace("0.5\nperiod", "0.02\n"
                                                                    "period")}
    expected = {"joint": "device.joints.7 is not allowed: the joints are 0..2",
                "metric": "'zwidth_stable' is not allowed for an n-joint device",
                "signal": "no signal 'joint.9.current_A'"}
    for name, body in cases.items():
        path = tmp_path / f"{name}.toml"
        path.write_text(body)
        assert main(["sweep", str(path), "--quiet"]) == 2, name
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and expected[name] in err[0], (name, err)


def test_the_command_line_sweeps_an_n_dof_spec_to_json_and_csv(tmp_path, capsys):
    """Two short runs (10 ms: no contact yet, the TCP has fallen less than 1 mm of the
    2): the contact figures are NaN and the JSON's warnings say so, per run and in the
    summary."""
    body = EXAMPLE.read_text().replace("[250.0, 500.0, 1000.0]", "[500.0]") \
        .replace("duration = 0.5", "duration = 0.01")
    path = tmp_path / "short.toml"
    path.write_text(body)
    out = tmp_path / "short.csv"
    assert main(["sweep", str(path), "--out", str(out), "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["runs"] == 2
    table = pd.read_csv(out, index_col="run")
    assert "joint.2.max_current_A" in table.columns
    assert table["settled_penetration_m"].tolist() == [0.0, 0.0]  # off the plane
    assert table["static_penetration_m"].isna().all()
    assert all("off every plane" in w for w in table["warnings"])
    assert any("static_penetration_m could not be measured in 2 of 2 runs" in w
               for w in summary["warnings"])


def test_a_dask_cluster_gives_the_local_rows_exactly():
    distributed = pytest.importorskip("distributed")
    data = example_data(0.1)
    data["axes"] = {STIFFNESS: [400.0, 800.0]}
    spec = sweep_from_dict(data, base_dir=EXAMPLES)
    local = run_sweep(spec, chunk_size=1)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=50) as cluster:
        remote = run_sweep(copy.deepcopy(spec), chunk_size=1,
                           scheduler=cluster.scheduler_address)
    pd.testing.assert_frame_equal(remote, local, check_exact=True)
    assert not math.isnan(local["max_penetration_m"].iloc[1])


def test_a_run_still_ringing_has_no_settled_figures():
    """80 ms: the TCP hit the plane at about 14 ms and still rings (the contact's period
    2 pi sqrt(m / k), some 60 ms on the PHANToM's 30-80 g at 500 N/m): the window's
    penetration spans more than a tenth of its mean, so the contact figures are NaN."""
    data = example_data(0.08)
    data["axes"] = {STIFFNESS: [500.0]}
    table = run_sweep(sweep_from_dict(data, base_dir=EXAMPLES))
    assert table["settled_penetration_m"].isna().all()
    assert "not settled" in table["warnings"].iloc[0]
