"""What the law read in task space, logged by the n-joint tick (engine/articulated_tick.py's
``measured_tcp_position_m`` and ``measured_tcp_velocity_m_per_s`` task-log rows) and named
by the runs (engine/articulated_run.py, engine/one_dof_route.py's ``_named``):

* against the law itself: a law that echoes the TCP entries of its measurement buffer as
  its internal signals, on every compiled form of the tick (the stepped methods' general
  tick on the PHANToM and the five-bar, the exact tick at n = 1 and its general form, the
  batch's loop, the 1-DoF route with a 1-DoF law), bit for bit;
* the route's ``measured_position_m``, ``measured_velocity_m_per_s`` and
  ``friction_force_N`` against the formulas the route used before these rows
  (``P q_m``, ``P qd_m`` from the joint log, ``friction_N_m / P``), bit for bit, on a few
  runs, each a view of the run's logs (no array of its own);
* on the frozen golden runs (tests/golden/, b215c8a), through tests/test_one_dof_route.py:
  the encoder's rule ``x_m = floor(x / dx) dx`` read against the fixture's true TCP.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from golden import make_golden
from test_tick_one_joint import _run_general

import hapticlab
from hapticlab.controllers.base import Controller, control_law
from hapticlab.controllers.task_law import (
    A_JOINTS,
    A_TASK,
    A_TCP_POSITION,
    A_TCP_VELOCITY,
    LAW_PARAMS,
    TaskLaw,
)
from hapticlab.device.as_articulated import as_articulated
from hapticlab.device.sensors import POSITION, VELOCITY
from hapticlab.engine import articulated_plant as ap
from hapticlab.engine.articulated_batch import ArticulatedRun, simulate_articulated_batch
from hapticlab.engine.articulated_run import result_from_logs, simulate_articulated
from hapticlab.engine.articulated_setup import articulated_setup
from hapticlab.engine.articulated_tick import JOINT_LOG
from hapticlab.engine.one_dof_route import _named, one_dof_setup, simulate_on_tick
from hapticlab.environment.plane import planes_table
from hapticlab.operator import TaskSpaceHand
from hapticlab.scenario import load_scenario

PERIOD = 1e-3
_JL = JOINT_LOG.sized()


def _bits(values) -> np.ndarray:
    """The float64 values' bit patterns (so that -0.0 and 0.0, or two NaNs, are told
    apart or alike as the bits are)."""
    return np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)


@control_law
def _echo_task_kernel(p, s, env, m, out):
    """Joint j's duty is its one parameter, held; then the TCP position and velocity the
    law was handed, per task axis, as its internal signals."""
    n = int(p[A_JOINTS])
    task = int(p[A_TASK])
    at_x = int(p[A_TCP_POSITION])
    at_v = int(p[A_TCP_VELOCITY])
    for j in range(n):
        out[j] = p[LAW_PARAMS + j]
    for a in range(task):
        out[n + a] = m[at_x + a]
        out[n + task + a] = m[at_v + a]


@dataclasses.dataclass(frozen=True)
class _EchoParams:
    duty: tuple = (0.0,)


class _EchoTaskLaw(TaskLaw):
    name = "test-echo-task"
    family = "excitation"
    Params = _EchoParams
    internal_signals = (("read_x", ("task",), "the TCP position the law read"),
                        ("read_v", ("task",), "the TCP velocity the law read"))

    def pack(self):
        return np.array(self.params.duty, dtype=float)

    def initial_state(self):
        return np.zeros(1)

    @property
    def kernel(self):
        return _echo_task_kernel


def _assert_logged_is_read(result, axes):
    for a, axis in enumerate(axes):  # the law's own columns: numbered, one axis unnumbered
        for logged, read in (("measured_tcp_position_m", "read_x"),
                             ("measured_tcp_velocity_m_per_s", "read_v")):
            have = result[f"{logged}.{axis}"]
            column = f"controller.{read}" + (f".{a}" if len(axes) > 1 else "")
            assert np.array_equal(_bits(have), _bits(result[column])), (logged, axis)
        assert np.ptp(result[f"measured_tcp_velocity_m_per_s.{axis}"]) > 0.0, axis  # it moved


def _slider():
    """wall.toml's thesis device as one joint (the exact method's linear mechanism), a
    small duty against a hand spring 10 mm on, so that the encoder counts."""
    sc = load_scenario(make_golden.EXAMPLES / "wall.toml")
    device = as_articulated(sc.device)
    x0 = 0.024
    law = _EchoTaskLaw(_EchoParams((0.05,)), device, planes_table([], 1), PERIOD)
    hand = TaskSpaceHand(force=(0.0,), anchor=(x0 + 0.01,), stiffness=(300.0,), damping=(2.0,))
    return device, law, hand, [x0 / sc.device.ratio]


@pytest.mark.parametrize("case", ["phantom rk4", "phantom split", "five-bar split",
                                  "slider exact", "slider exact general", "phantom batch"])
def test_the_logged_tcp_is_what_the_law_read(case):
    if case.startswith("slider"):
        device, law, hand, q0 = _slider()
        setup = articulated_setup(device, law, hand, 0.2, PERIOD, 10, q0)
        assert setup.method == ap.METHOD_EXACT
        logs = setup.run() if case == "slider exact" else _run_general(setup)
        _assert_logged_is_read(result_from_logs(setup, logs), device.task_axes)
        return
    name = "haply-2diy" if case.startswith("five-bar") else "phantom-premium-1.5"
    device = hapticlab.get_preset(name)
    q0 = (2.6, 0.5) if name == "haply-2diy" else (0.2, 0.3, 0.5)
    duty = (0.03, -0.02, 0.04)[:device.dof]
    law = _EchoTaskLaw(_EchoParams(duty), device, planes_table([], device.task_dim), PERIOD)
    method = case.split()[-1]
    if method == "batch":
        runs = [ArticulatedRun(device, law, initial_joint_angles=q0),
                ArticulatedRun(device, law, initial_joint_angles=(0.1, 0.4, 0.6))]
        results = simulate_articulated_batch(runs, 0.1, PERIOD, 10, "rk4")
    else:
        results = [simulate_articulated(device, law, None, 0.1, PERIOD, 10, q0,
                                        method=method)]
    for result in results:
        _assert_logged_is_read(result, device.task_axes)


@control_law
def _echo_one_dof_kernel(p, s, env, m, out):
    """A spring of ``p[0]`` (duty per m) about ``p[1]`` with a damper of ``p[2]`` (duty s
    per m), read from the 1-DoF measurement; then the position and velocity it read."""
    x = m[POSITION]
    v = m[VELOCITY]
    out[0] = -p[0] * (x - p[1]) - p[2] * v
    out[1] = x
    out[2] = v


@dataclasses.dataclass(frozen=True)
class _EchoOneDofParams:
    gain: float = 20.0
    anchor: float = 0.024
    damping: float = 0.5


class _EchoOneDofLaw(Controller):
    name = "test-echo-one-dof"
    family = "impedance"
    figure = "-"
    description = "a spring-damper duty that echoes what it read"
    internal_signals = ("read_position_m", "read_velocity_m_per_s")
    Params = _EchoOneDofParams

    def pack(self):
        prm = self.params
        return np.array([prm.gain, prm.anchor, prm.damping])

    def _law_state(self):
        return np.zeros(0)

    @property
    def kernel(self):
        return _echo_one_dof_kernel


def test_the_routes_measured_signals_are_what_a_one_dof_law_read():
    sc = load_scenario(make_golden.EXAMPLES / "wall.toml")
    sim = dataclasses.replace(sc.simulation, duration=0.5)
    law = _EchoOneDofLaw(_EchoOneDofParams(), sc.device, sc.environment, sc.period)
    result = simulate_on_tick(sc.device, law, sc.operator, sim)
    for logged, read in (("measured_position_m", "read_position_m"),
                         ("measured_velocity_m_per_s", "read_velocity_m_per_s")):
        assert np.array_equal(_bits(result[logged]), _bits(result[f"controller.{read}"])), (
            logged)
    assert np.ptp(result["measured_velocity_m_per_s"]) > 0.0


@pytest.mark.parametrize("example", ["wall.toml", "push_wall.toml", "inclined_ramp.toml"])
def test_the_routes_names_are_its_former_formulas_to_the_bit(example):
    """``P q_m``, ``P qd_m`` and ``friction_N_m / P`` from the joint log, as the route
    named them before the task log held what the law read; the measured position and
    velocity now views of the run's task log, so naming makes no array for them."""
    sc = load_scenario(make_golden.EXAMPLES / example)
    sim = dataclasses.replace(sc.simulation, duration=0.4)
    controller = sc.controller()
    setup = one_dof_setup(sc.device, controller, sc.operator, sim)
    logs = setup.run()
    P = sc.device.ratio
    joint = logs.joint[:, :, 0].copy()
    result = _named(sc.device, controller, sc.operator, sim, setup, logs)
    expected = {
        "measured_position_m": P * joint[:, _JL.offset("measured_position_rad")],
        "measured_velocity_m_per_s": P * joint[:, _JL.offset("measured_velocity_rad_per_s")],
        "friction_force_N": joint[:, _JL.offset("friction_N_m")] / P,
    }
    for name, want in expected.items():
        assert np.array_equal(_bits(result[name]), _bits(want)), (example, name)
    for name in ("measured_position_m", "measured_velocity_m_per_s"):
        assert np.shares_memory(result[name], logs.task), name
    assert np.ptp(result["measured_position_m"]) > 0.0
    if example == "push_wall.toml":  # the Rice paddle's friction is on
        assert np.max(np.abs(result["friction_force_N"])) > 0.0
