"""The exact tick's two compiled forms (engine/articulated_tick.py, ``_tick_function``): the
copy compiled at n = 1 with one task axis, which the 1-DoF route and every one-joint
slider run, and the general exact tick, which ``articulated_loop`` no longer picks at
n = 1 (no other linear mechanism exists yet), each against tests/articulated_reference.py
(the plain Python loop), with every stage on: current noise and filter, a noisy offset
F/T sensor with its filter, a delay of one, a start ramp, the port work, a moving hand.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from articulated_reference import reference_run
from golden import make_golden

from hapticlab.device.joint_sensors import initial_sensor_state
from hapticlab.device.sensors import MEASUREMENT_SIZE, RAW_SIZE, ForceSensor
from hapticlab.engine import articulated_plant as ap
from hapticlab.engine import articulated_tick as at
from hapticlab.engine.articulated_run import result_from_logs
from hapticlab.engine.one_dof_route import one_dof_setup
from hapticlab.scenario import load_scenario

DURATION = 0.3


def _setup():
    """wall.toml's sine hand, every stage of the tick on (the module's docstring)."""
    sc = load_scenario(make_golden.EXAMPLES / "wall.toml")
    sim = dataclasses.replace(sc.simulation, duration=DURATION, port_work=True,
                              force_ramp_time=0.05, seed=3)
    device = dataclasses.replace(
        sc.device.with_overrides({"current_noise": 0.01, "current_filter_cutoff": 800.0}),
        force_sensor=ForceSensor(force_filter_cutoff=60.0, force_offset=0.02,
                                 force_noise=0.05))
    controller = type(sc.controller())(sc.controller_params, device, sc.environment,
                                       sc.period, 1)
    return sc, sim, device, one_dof_setup(device, controller, sc.operator, sim)


def _run_general(setup):
    """The general exact tick on ``setup`` (:meth:`ArticulatedSetup.run`'s arguments, and
    ``articulated_loop``'s scratch, allocated as it allocates them)."""
    n, task = setup.device.dof, setup.device.task_dim
    law = setup.law
    logs = setup.new_logs()
    dynamics, gravity, forward, jacobian, kernel, step, kinematics = setup.functions
    vectors = np.zeros((at._SCRATCH_ROWS, max(n, task, RAW_SIZE, MEASUREMENT_SIZE)))
    at._ticks_exact(
        setup.method, dynamics, gravity, forward, jacobian, setup.mech_p, setup.joint_p,
        setup.limits, setup.coef, setup.substeps, setup.period, kernel, law.packed,
        setup.law_state.copy(), law.environment_table, law.new_measurement(),
        setup.addresses, setup.planes, setup.sens_p, initial_sensor_state(n), setup.ft_p,
        initial_sensor_state(task), setup.hand_p, setup.hand_ticks, setup.tau_grid,
        setup.force_ramp_time, law.delay, setup.held_start, logs.z, setup.noise, logs.joint,
        logs.task, logs.out, np.zeros(logs.out.shape[1]), vectors, np.zeros((2, task, n)),
        np.zeros((max(law.delay, 1), n)), np.empty((n, n)), np.zeros((ap.WORK_SIZE + n, n)),
        np.zeros((len(ap.DRIVE_ROWS), n)), step, kinematics, setup.fused_kinematics)
    return logs


@pytest.mark.parametrize("form", ["one joint", "general"])
def test_each_exact_form_is_the_python_reference_loop(form):
    sc, sim, device, setup = _setup()
    assert setup.method == ap.METHOD_EXACT and setup.hand_ticks.shape[0] > 1  # it moves
    logs = setup.run() if form == "one joint" else _run_general(setup)
    result = result_from_logs(setup, logs)
    ref = reference_run(setup.device, setup.law, setup.hand, DURATION, sc.period,
                        sim.substeps, [sim.initial_position / device.ratio], method="exact",
                        force_ramp_time=0.05, seed=3, port_work=True)
    assert set(ref) == set(result.signals)
    for key, expected in ref.items():
        scale = max(1.0, float(np.nanmax(np.abs(expected))))
        np.testing.assert_allclose(result[key], expected, rtol=0, atol=1e-12 * scale,
                                   err_msg=f"{form}: {key}")
    assert np.max(np.abs(result["joint.0.duty"])) > 1e-3  # the law drove the motor
    assert np.std(np.diff(result["measured_force_N.x"][-50:])) > 1e-4  # the sensor's noise
    assert np.max(np.abs(result["joint.0.actuator_work_J"])) > 0.0

