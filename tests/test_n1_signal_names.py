"""An n = 1 run under the 1-DoF engine's signal names
(hapticlab.engine.articulated_run.one_dof_signals) against the 1-DoF engine's own run of
the same scenario (hapticlab.engine.simulate, the oracle; tests/test_exact_n1.py builds the
twin: the device as one joint, the n-joint law of the same name, the walls as planes, the
hand held).

Every 1-DoF signal is given, but those one_dof_signals' docstring names as not given
(``actuator_work_J``, the law's internal signals), and each agrees with the 1-DoF run's
within the golden test's bounds (tests/test_n1_reproduces.py: 1e-12 m, 1e-9 A, 1e-9 of
the duty), carried to each signal by its unit: a velocity's 1e-12 m over one 1 ms
period (1e-9 m/s), a force's through the stiffness it comes from (the wall's 1e6 N/m:
1e-6 N; the hand's 2e4 N/m and 50 N s/m: 1e-7 N), the voltage's through the supply
(1e-9 of 24 V, the largest here), the friction force to 1e-9 of its largest. The flags
are equal; the encoder's reading ``P q_m`` agrees with the 1-DoF ``floor(x / dx) dx`` to
round-off (measured 1e-17 m: no encoder edge flipped), held to 1e-12 m. Measured gaps, the
largest of the two runs: 5.9e-15 m, 2.7e-13 A, 5.9e-9 N of the wall's 590 N.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from test_exact_n1 import both_runs, scenario_data

from hapticlab.device import get_preset
from hapticlab.engine.articulated_run import one_dof_signals
from hapticlab.errors import ParameterError

#: each 1-DoF signal's bound (the module's docstring); 0: equal
BOUNDS = {
    "time_s": 0.0, "position_m": 1e-12, "velocity_m_per_s": 1e-9, "current_A": 1e-9,
    "hand_position_m": 0.0, "hand_force_N": 1e-7, "environment_force_N": 1e-6,
    "duty_commanded": 1e-9, "duty_applied": 1e-9, "voltage_V": 1e-9 * 24.0,
    "saturated": 0.0, "current_limited": 0.0, "at_end_stop": 0.0,
    "measured_position_m": 1e-12, "measured_velocity_m_per_s": 1e-9,
    "measured_current_A": 1e-9, "measured_force_N": 1e-7, "controller.duty_command": 1e-9,
}
NOT_GIVEN = {"actuator_work_J"}


@pytest.mark.parametrize("example, hold, x0", [
    ("wall.toml", 0.030, 0.024),  # the thesis device into its 1e6 N/m wall, an F/T sensor
    ("push_wall.toml", 3.0, -0.002),  # the Rice paddle pushed by 3 N: friction, no sensor
])
def test_the_one_dof_names_give_the_one_dof_run(example, hold, x0):
    one, twin, _walls = both_runs(scenario_data(example, hold, x0))
    named = one_dof_signals(twin)
    expected = {name for name in one.signals
                if not name.startswith("controller.") or name == "controller.duty_command"}
    assert set(named) == expected - NOT_GIVEN, set(named) ^ (expected - NOT_GIVEN)
    for name, values in named.items():
        ref = one[name]
        assert values.shape == ref.shape, name
        assert np.array_equal(np.isnan(values), np.isnan(ref)), name
        live = ~np.isnan(ref)
        bound = BOUNDS.get(name)
        if name == "friction_force_N":
            bound = 1e-9 * max(1.0, float(np.max(np.abs(ref))))
        gap = float(np.max(np.abs(values[live] - ref[live]), initial=0.0))
        assert gap <= bound, (example, name, gap, bound)
    # the runs are not idle: the TCP moved, the wall (or the paddle's spring) pushed back
    assert np.ptp(one["position_m"]) > 1e-4
    assert np.max(np.abs(one["environment_force_N"])) > 1.0


def _linear_device(dof: int, task_dim: int) -> SimpleNamespace:
    """A stand-in device: ``dof`` joints of a linear mechanism on ``task_dim`` axes."""
    return SimpleNamespace(name="stand-in", dof=dof, task_dim=task_dim,
                           mechanism=SimpleNamespace(linear=True))


@pytest.mark.parametrize("device", [
    get_preset("phantom-premium-1.5"),  # three joints of a nonlinear mechanism
    _linear_device(1, 2),  # one linear joint on two axes
    _linear_device(2, 1),  # two linear joints on one axis
], ids=["phantom", "one-joint-two-axes", "two-joints-one-axis"])
def test_a_device_that_is_not_one_linear_joint_on_one_axis_is_refused(device):
    with pytest.raises(ParameterError, match="1-DoF signal names: they need one linear"):
        one_dof_signals(SimpleNamespace(context={"device": device}))
