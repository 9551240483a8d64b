"""The 1-DoF run on the n-joint tick (engine/one_dof_route.py), against numbers from
elsewhere:

* every offline case of tests/golden/make_golden.py (every example, every architecture
  of the 1-DoF registry on examples/wall.toml, the variants), run through the n-joint
  tick, against the b215c8a fixtures, as tests/test_n1_reproduces.py compares the 1-DoF
  engine's (1e-12 m, 1e-9 A, 1e-9 of the duty): 1-DoF kernels, a plug-in law and the 1-D
  environment objects included;
* tests/articulated_reference.py (the plain Python loop, its own measurement writes by
  name, its own work sum) with a 1-DoF law rendering a dynamic 1-D object (a virtual
  mass), the port work on, bit for bit in practice;
* the port work: the 1-DoF engine's ``actuator_work_J`` (engine/port_work.py, itself
  checked against solve_ivp in tests/test_port_work.py); on the PHANToM's stepped
  method, the plant's own per-period work summed by the reference loop;
* a locked run: the rotor exactly at rest and the current the 1-DoF engine's locked run
  gives (``L di/dt = u - R i``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from articulated_reference import reference_run
from golden import make_golden
from test_n1_reproduces import _compare

import hapticlab.scenario
from hapticlab.controllers.task_registry import get_task_law
from hapticlab.device import get_preset
from hapticlab.device.sensors import ForceSensor
from hapticlab.engine.articulated_run import result_from_logs, simulate_articulated
from hapticlab.engine.one_dof_route import one_dof_setup, simulate_on_tick
from hapticlab.engine.simulate import simulate_one_dof_loop
from hapticlab.environment.plane import Plane, planes_table
from hapticlab.errors import ParameterError
from hapticlab.operator import TaskSpaceHand
from hapticlab.params import build
from hapticlab.scenario import load_scenario

EXAMPLES = make_golden.EXAMPLES
OFFLINE = make_golden.load_fixture("offline")


@pytest.mark.parametrize("case", sorted(OFFLINE))
def test_a_golden_case_on_the_n_joint_tick_is_the_b215c8a_run(case, monkeypatch):
    """The case's runner (``Scenario.run``) with ``simulate`` replaced by the route; and
    what its law read against the fixture's true TCP (:func:`_check_measured`)."""
    results = []

    def routed(*args):
        result = simulate_on_tick(*args)
        results.append(result)
        return result

    monkeypatch.setattr(hapticlab.scenario, "simulate", routed)
    report = _compare(OFFLINE[case], make_golden.cases()["offline"][case]())
    # the case ran once, on the n-joint tick
    assert [r.meta["engine"] for r in results] == ["articulated_tick"]
    assert not report["broken"], f"{case}: " + "; ".join(report["broken"])
    _check_measured(results[0], OFFLINE[case]["position_m"])


def _check_measured(result, x_fixture):
    """The route's ``measured_position_m`` (the task log's ``measured_tcp_position_m``, what
    the law read) is the encoder's count of the fixture's true TCP, ``x_m = floor(x / dx)
    dx`` (device/sensors.py): on the count grid, ``0 <= x - x_m < dx``, to the fixture's
    1e-12 m (``x_m = x`` for an ideal encoder); its ``measured_velocity_m_per_s`` is the
    backward difference of those counts (0 at ``t_0``) through the encoder's low-pass
    ``v_k = a v_(k-1) + (1 - a) (x_m,k - x_m,k-1) / T``, ``a = exp(-w_c T)``, written out
    here, to 1e-9 of its largest value."""
    device = result.context["device"]
    x_m = result["measured_position_m"]
    dx = device.position_quantum
    if dx > 0.0:
        gap = x_fixture - x_m
        assert np.all(gap >= -1e-12) and np.all(gap < dx + 1e-12), float(np.max(np.abs(gap)))
        counts = x_m / dx
        np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
    else:
        np.testing.assert_allclose(x_m, x_fixture, rtol=0, atol=1e-12)
    period = result.meta["period_s"]
    cutoff = device.encoder.velocity_filter_cutoff
    a = np.exp(-cutoff * period) if cutoff > 0.0 else 0.0
    v = np.zeros(x_m.size)
    for k in range(1, x_m.size):
        v[k] = a * v[k - 1] + (1.0 - a) * (x_m[k] - x_m[k - 1]) / period
    have = result["measured_velocity_m_per_s"]
    assert np.max(np.abs(have - v)) <= 1e-9 * max(1.0, float(np.max(np.abs(v))))


def _scenario(example: str, **simulation):
    sc = load_scenario(EXAMPLES / example)
    return dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation,
                                                                  **simulation))


@pytest.mark.parametrize("example", ["virtual_mass.toml", "wall.toml"])
def test_a_one_dof_law_on_the_tick_is_the_python_reference_loop(example):
    """virtual_mass.toml's law renders a dynamic 1-D object from its own state, wall.toml's
    two walls; the force sensor noisy and offset, a start ramp, a delay of one: every
    signal of the compiled tick against the plain loop's. The route's law has no
    task-space planes (its 1-D objects are its kernel's): the plane force logged is 0."""
    sc = _scenario(example, duration=0.3, port_work=True, force_ramp_time=0.05, seed=3)
    device = dataclasses.replace(
        sc.device.with_overrides({"current_noise": 0.01}),
        force_sensor=ForceSensor(force_filter_cutoff=60.0, force_offset=0.02,
                                 force_noise=0.05))
    cls = type(sc.controller())
    controller = cls(sc.controller_params, device, sc.environment, sc.period, 1)
    setup = one_dof_setup(device, controller, sc.operator, sc.simulation)
    result = result_from_logs(setup, setup.run())
    ref = reference_run(setup.device, setup.law, setup.hand, 0.3, sc.period,
                        sc.simulation.substeps,
                        [sc.simulation.initial_position / device.ratio], method="exact",
                        force_ramp_time=0.05, seed=3, port_work=True)
    assert set(ref) == set(result.signals)
    for key, expected in ref.items():
        scale = max(1.0, float(np.nanmax(np.abs(expected))))
        np.testing.assert_allclose(result[key], expected, rtol=0, atol=1e-12 * scale,
                                   err_msg=key)
    assert np.all(result["environment_force_N.x"] == 0.0)
    assert np.max(np.abs(result["joint.0.duty"])) > 1e-3  # the law drove the motor
    assert result["joint.0.duty"][0] == 0.0  # the delay: nothing before the first command


def test_the_port_work_is_the_one_dof_engines():
    """wall.toml for 1.5 s (the hand's sine reaches the wall at 1.27 s) with the port
    work: the tick's cumulative joint work ``int k_t i qd dt`` against the 1-DoF engine's
    ``int (k_t / P) i v dt``, to round-off of the largest work."""
    sc = _scenario("wall.toml", duration=1.5, port_work=True)
    controller = sc.controller()
    one = simulate_one_dof_loop(sc.device, controller, sc.operator, sc.simulation)
    two = simulate_on_tick(sc.device, controller, sc.operator, sc.simulation)
    want = one["actuator_work_J"]
    assert want[0] == 0.0 and two["actuator_work_J"][0] == 0.0
    assert np.max(np.abs(want)) > 1e-4  # the motor did work
    np.testing.assert_allclose(two["actuator_work_J"], want, rtol=0,
                               atol=1e-10 * np.max(np.abs(want)))
    without = simulate_on_tick(sc.device, controller, sc.operator,
                               dataclasses.replace(sc.simulation, port_work=False))
    assert "actuator_work_J" not in without.signals


def test_the_stepped_methods_work_is_booked_as_the_reference_loop_books_it():
    """The PHANToM on RK4, pushed into a plane: each joint's cumulative work is the sum,
    from 0 at t_0, of the plant's work over the periods before t_k."""
    device = get_preset("phantom-premium-1.5")
    cls = get_task_law("open-loop-impedance")
    planes = planes_table([Plane(normal=(0.0, 1.0, 0.0), position=-0.11, stiffness=800.0,
                                 damping=1.0)], 3)
    law = cls(build(cls.Params, {}, "controller"), device, planes, 1e-3, 0)
    hand = TaskSpaceHand(force=(0.0, -1.0, 0.0), anchor=(0.0, 0.0, 0.05),
                         stiffness=(200.0, 0.0, 200.0), damping=(2.0, 2.0, 2.0))
    args = (device, law, hand, 0.1, 1e-3, 10, [0.0, 0.3, -0.2])
    got = simulate_articulated(*args, method="rk4", port_work=True)
    ref = reference_run(*args, method="rk4", port_work=True)
    for j in range(3):
        key = f"joint.{j}.actuator_work_J"
        assert got[key][0] == 0.0
        np.testing.assert_allclose(got[key], ref[key], rtol=0,
                                   atol=1e-12 * max(1e-3, np.max(np.abs(ref[key]))))
    assert max(np.max(np.abs(got[f"joint.{j}.actuator_work_J"])) for j in range(3)) > 1e-5


def test_a_locked_run_holds_the_rotor_and_is_the_one_dof_locked_run():
    """A locked-rotor run (``Simulation.locked``) of the voltage profile's sine duty on
    wall.toml: the TCP exactly at 0 at every tick, no hand force, and the current the
    1-DoF engine's locked run gives (its model ``L di/dt = u - R i``)."""
    sc = make_golden._scenario("wall.toml", "voltage-profile", {"profile": {
        "type": "sine", "amplitude": 0.2, "frequency": 20.0}}, {"duration": 0.2})
    sc = dataclasses.replace(sc, simulation=dataclasses.replace(
        sc.simulation, locked=True, initial_position=0.01))
    controller = sc.controller()
    one = simulate_one_dof_loop(sc.device, controller, sc.operator, sc.simulation)
    two = simulate_on_tick(sc.device, controller, sc.operator, sc.simulation)
    assert np.all(two["position_m"] == 0.0) and np.all(two["velocity_m_per_s"] == 0.0)
    assert np.all(two["hand_force_N"] == 0.0)
    assert np.max(np.abs(one["current_A"])) > 1e-3
    np.testing.assert_allclose(two["current_A"], one["current_A"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(two["duty_commanded"], one["duty_commanded"], rtol=0,
                               atol=1e-12)
    # a clamped rotor feels no dry friction (the 1-DoF locked run books none)
    np.testing.assert_array_equal(two["friction_force_N"], one["friction_force_N"])
    np.testing.assert_allclose(two["voltage_V"], one["voltage_V"], rtol=0, atol=1e-12)


def test_a_locked_run_on_a_stepped_method_is_refused():
    device = get_preset("phantom-premium-1.5")
    cls = get_task_law("open-loop-impedance")
    law = cls(build(cls.Params, {}, "controller"), device, planes_table([], 3), 1e-3, 0)
    with pytest.raises(ParameterError, match="simulation.locked"):
        simulate_articulated(device, law, None, 0.01, 1e-3, locked=True, method="rk4")


def test_a_force_sensor_reading_reaches_a_one_dof_admittance_law():
    """position-admittance reads the F/T sensor at the 1-DoF measurement's ``force``: its
    run on the tick is the 1-DoF engine's (a law fed NaN or 0 there would not be)."""
    sc = _scenario("wall_fast_current_filter.toml", duration=0.5)
    device = sc.device.with_overrides({})
    assert isinstance(device.force_sensor, ForceSensor)
    arch = hapticlab.scenario.get_architecture("position-admittance")
    controller = arch(build(arch.Params, {}, "controller"), device, sc.environment,
                      sc.period, 0)
    one = simulate_one_dof_loop(device, controller, sc.operator, sc.simulation)
    two = simulate_on_tick(device, controller, sc.operator, sc.simulation)
    assert np.max(np.abs(one["position_m"])) > 1e-3
    np.testing.assert_allclose(two["measured_force_N"], one["measured_force_N"], rtol=0,
                               atol=1e-9)
    np.testing.assert_allclose(two["position_m"], one["position_m"], rtol=0, atol=1e-12)


@pytest.mark.parametrize("example", ["wall.toml", "virtual_mass.toml", "inclined_ramp.toml",
                                     "plugin_wall.toml"])
def test_every_signal_is_the_one_dof_engines(example):
    """Every signal the 1-DoF engine names, the route names, with the same numbers: the
    TCP's to 1e-12 m (m/s), the rest to 1e-9 of each signal's largest value (the hand's
    and the walls' forces carry the TCP's round-off times their stiffness; NaN where the
    1-DoF engine has NaN)."""
    sc = _scenario(example, duration=1.5)
    controller = sc.controller()
    one = simulate_one_dof_loop(sc.device, controller, sc.operator, sc.simulation)
    two = simulate_on_tick(sc.device, controller, sc.operator, sc.simulation)
    assert set(two.signals) == set(one.signals)
    for key, want in one.signals.items():
        have = two[key]
        assert np.array_equal(np.isnan(have), np.isnan(want)), key
        live = ~np.isnan(want)
        if not live.any():
            continue
        tol = 1e-12 if key in ("position_m", "velocity_m_per_s", "measured_position_m") \
            else 1e-9 * max(1.0, float(np.max(np.abs(want[live]))))
        assert np.max(np.abs(have[live] - want[live])) <= tol, key
    assert np.max(np.abs(two["friction_force_N"])) > 0.0
    assert two.meta["engine"] == "articulated_tick"
    for key in ("samples", "delay_samples", "operator", "locked", "architecture"):
        assert two.meta[key] == one.meta[key], key
    np.testing.assert_allclose(two.context["final_state"], one.context["final_state"],
                               rtol=0, atol=1e-9)
