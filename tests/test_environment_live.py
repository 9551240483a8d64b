"""The new environment objects in the live loop: the same run as offline, the logged
environment force is the one the law used, dynamic objects' state is recorded and their
scene changes are refused where a ramp would not keep them what they are.

References: the offline engine (its own compiled loop) and a replay of the environment
written here along the rows' own measurements.
"""

import dataclasses

import numpy as np
import pytest
from live_support import wait_for_tick

from hapticlab.engine import simulate
from hapticlab.environment import ENV_STATE_PER_ROW, environment_step
from hapticlab.errors import ParameterError
from hapticlab.runtime.live import LiveRun
from hapticlab.runtime.safety import SafetyLimits
from hapticlab.scenario import scenario_from_dict

HOLD = SafetyLimits(missed_deadline="hold")

SCENARIO = {
    "device": {"preset": "phantom-premium"},
    "controller": {"architecture": "open-loop-impedance"},
    "environment": {"objects": [
        {"type": "virtual-mass", "position": 0.0, "mass": 0.2, "stiffness": 20.0,
         "damping": 0.5, "coupling_stiffness": 300.0, "coupling_damping": 1.0},
        {"type": "friction-patch", "lower": -0.005, "upper": 0.02, "model": "dahl",
         "coulomb_force": 0.2, "stiffness": 400.0},
        {"type": "spring", "position": 0.0, "stiffness": 20.0, "damping": 0.2},
    ]},
    "operator": {"type": "hand", "stiffness": 500.0, "damping": 5.0,
                 "motion": {"type": "sine", "amplitude": 0.01, "frequency": 2.0}},
    "simulation": {"duration": 1.0, "period": 0.001},
}


def test_live_dynamic_objects_follow_offline_and_log_what_the_law_used():
    scenario = scenario_from_dict(SCENARIO)
    with LiveRun(scenario, duration=0.8, safety=HOLD, keep=True) as run:
        pass
    rows = run.rows()
    n = rows["tick"].size
    assert n == 800
    offline = simulate(scenario.device, scenario.controller(), scenario.operator,
                       dataclasses.replace(scenario.simulation, duration=0.8,
                                           force_ramp_time=HOLD.force_ramp_time))
    assert np.ptp(offline["position_m"]) > 5e-3
    assert np.max(np.abs(rows["true_position_m"] - offline["position_m"])) <= 1e-12
    # the logged force is the one the law rendered (its internal signal), tick by tick
    np.testing.assert_array_equal(rows["environment_force_N"],
                                  rows["controller.environment_force_N"])
    # ... and the one a replay of the environment along the rows' measurements gives,
    # with the mass's recorded offset and the Dahl force where that replay leaves them
    table = scenario.controller().environment_table
    state = np.zeros(ENV_STATE_PER_ROW * table.shape[0])
    for k in range(n):
        f = environment_step(table, state, rows["position_m"][k], rows["velocity_m_per_s"][k])
        assert f == rows["environment_force_N"][k]
        assert state[0] == rows["environment.0.mass_offset_m"][k]
        assert state[1] == rows["environment.0.mass_velocity_m_per_s"][k]
        assert state[3] == rows["environment.1.dahl_force_N"][k]
    assert np.ptp(rows["environment.0.mass_offset_m"]) > 1e-3
    assert np.all(rows["environment.0.mass_kg"] == 0.2)
    assert np.all(rows["environment.1.coulomb_force_N"] == 0.2)
    assert np.all(rows["environment.2.stiffness_N_per_m"] == 20.0)


def test_live_scene_changes_ramp_springs_and_refuse_ramping_a_mass():
    scenario = scenario_from_dict(SCENARIO)
    with LiveRun(scenario, duration=1.0, safety=HOLD, keep=True) as run:
        wait_for_tick(run, 100)
        with pytest.raises(ParameterError,
                           match=r"environment.0: a virtual-mass's mass change.*ramp_s = 0"):
            run.set_wall(0, mass=0.4, ramp_s=0.2)
        with pytest.raises(ParameterError, match=r"environment.1: a friction-patch's model"):
            run.set_wall(1, model="karnopp", ramp_s=0.5)
        run.set_wall(0, mass=0.4, ramp_s=0.0)
        run.set_tunable("environment.2.stiffness", 40.0, ramp_s=0.1)
        wait_for_tick(run, 400)
    rows = run.rows()
    mass = rows["environment.0.mass_kg"]
    steps = np.flatnonzero(np.diff(mass))
    assert steps.size == 1 and mass[-1] == 0.4  # at once, one tick
    k = rows["environment.2.stiffness_N_per_m"]
    changing = np.flatnonzero(np.diff(k))
    assert changing.size == 100 and k[-1] == 40.0  # 0.1 s at 1 kHz, linear
    assert np.allclose(np.diff(k[changing[0]:changing[-1] + 2]), 20.0 / 100, rtol=1e-9)
