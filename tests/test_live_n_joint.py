"""The live simulated device on the n-joint plant (issue 20: one tick, "offline, batch and
live, to 1e-12 m").

:class:`hapticlab.runtime.sim_device.SimDevice` steps the 1-DoF device as one joint
through :mod:`hapticlab.engine.articulated_period`. Checked here against two other
implementations of the same run:

* :func:`hapticlab.engine.one_dof_route.simulate_on_tick`, the offline n-joint tick
  (every tick of the run in one compiled call, composed in
  :mod:`hapticlab.engine.articulated_tick`, its set-up made by
  :mod:`hapticlab.engine.articulated_setup`), and
* :func:`hapticlab.engine.simulate.simulate_one_dof_loop`, the 1-DoF engine (its own plant,
  :mod:`hapticlab.engine.linear_plant` on :func:`hapticlab.engine.setup.plant_model`, its
  own sensors in metres), which tests/test_n1_reproduces.py holds to the b215c8a runs;

both through the real live loop (:class:`hapticlab.runtime.loop.LoopCore` with the
``sim`` driver, in lock step: tests/loop_harness.py) and with the device stepped
directly by the offline run's own commands. Cases: a wall under a current loop, a
declared delay, an admittance law on the force sensor, noisy current and force sensors,
a force operator that drives the TCP into its end stop, a start away from 0. A locked
run has no live form (the live loop has no locked rotor; ``Simulation.locked`` is
offline only), so there is none here.

n > 1: the same entry steps the PHANToM (``phantom-premium-1.5``) one period at a time,
with the duties an offline n-joint run held, and gives that run's joint states, TCP,
hand force and raw encoder readings.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
from golden import make_golden

from hapticlab.engine.one_dof_route import simulate_on_tick
from hapticlab.engine.simulate import simulate_one_dof_loop
from hapticlab.runtime.sim_device import SimDevice
from hapticlab.scenario import scenario_from_dict

sys.path.insert(0, str(Path(__file__).resolve().parent))
from loop_harness import LockStep  # noqa: E402

#: issue 20's bound on the TCP position, n = 1 against today's runs
POSITION_TOL_M = 1e-12
#: the hand's force, ``k (x_h - x) + b (xdot_h - v)`` against ``F_ref - k x - b v``: what
#: the position's bound and a velocity bound of 1e-9 m/s (tests/test_n1_reproduces.py's
#: relative bound on the current) leave through the hand's spring and damper, plus 1e-9 N
VELOCITY_TOL_M_PER_S = 1e-9
#: the motor current: tests/test_n1_reproduces.py's bound
CURRENT_TOL_A = 1e-9


def _force_tol(operator) -> float:
    return (operator.stiffness * POSITION_TOL_M + operator.damping * VELOCITY_TOL_M_PER_S
            + 1e-9)


LIVE_TICKS = 2500

#: (case, example, architecture or None, [device] overrides, [simulation] changes)
CASES = (
    ("wall, current loop", "wall_fast_current_filter.toml", None, {}, {}),
    ("wall, delay 2", "wall_fast_current_filter.toml", None, {}, {"delay": 2}),
    ("wall, position admittance", "wall_fast_current_filter.toml", "position-admittance",
     {}, {}),
    ("wall, noisy current and force sensors", "wall_fast_current_filter.toml",
     "position-admittance", {"current_noise": 0.05, "force_noise": 0.3,
                             "force_offset": 0.2}, {"seed": 7}),
    ("force operator into the end stop", "push_wall.toml", None, {}, {}),
    ("detents, a start at -12 mm", "detents.toml", None, {}, {}),
)


def _scenario(example, architecture, device, simulation):
    data = make_golden.scenario_data(example, architecture, simulation=simulation)
    data["device"].update(device)
    return scenario_from_dict(data, base_dir=make_golden.EXAMPLES,
                              source=str(make_golden.EXAMPLES / example))


def _offline(sc, ticks, period, force_ramp_time):
    """The live run's offline twins: the same scenario, period, start ramp and ticks."""
    sim = dataclasses.replace(sc.simulation, duration=ticks * period,
                              force_ramp_time=force_ramp_time)
    route = simulate_on_tick(sc.device, sc.controller(), sc.operator, sim)
    engine = simulate_one_dof_loop(sc.device, sc.controller(), sc.operator, sim)
    return route, engine


def _worst(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))))


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_a_live_sim_run_is_the_offline_run_on_both_ticks(case):
    """The live loop's rows against :func:`simulate_on_tick` and :func:`simulate_one_dof_loop` with
    the live run's period and start ramp (its safety stage's ``force_ramp_time``, which
    the offline engines apply as ``Simulation.force_ramp_time``): the true TCP position
    within 1e-12 m at every tick, its velocity and current within 1e-9 (m/s, A), the
    hand's and the measured force within what the position's and velocity's bounds
    leave through the hand's spring and damper (:func:`_force_tol`)."""
    _, example, architecture, device, simulation = case
    sc = _scenario(example, architecture, device, simulation)
    h = LockStep(sc, capacity=LIVE_TICKS + 16)
    try:
        h.step(n=LIVE_TICKS)
        rows = h.drain()
        faults = h.summary()["faults"]
        ramp = h.run.safety.force_ramp_time
        live_sc = h.run.scenario_live
    finally:
        h.close()
    assert ramp > 0.0  # the live safety stage's ramp is on: the offline runs take it
    # a latched fault zeroes the device, which no offline run does (a scene the device
    # cannot render: its safety stage's limit-cycle check)
    assert faults == [] and np.all(rows["fault"] == 0.0), faults
    route, engine = _offline(live_sc, LIVE_TICKS, h.period, ramp)
    for name, offline in (("route", route), ("simulate", engine)):
        assert _worst(rows["position_m"], offline["position_m"]) <= POSITION_TOL_M, name
        # the device's true velocity and current, the loop's truth columns (SimDevice.z)
        assert _worst(rows["velocity_m_per_s"],
                      offline["velocity_m_per_s"]) <= VELOCITY_TOL_M_PER_S, name
        assert _worst(rows["current_A"], offline["current_A"]) <= CURRENT_TOL_A, name
        assert _worst(rows["measured_position_m"],
                      offline["measured_position_m"]) <= POSITION_TOL_M, name
        tol = _force_tol(sc.operator)
        assert _worst(rows["hand_force_N"], offline["hand_force_N"]) <= tol, name
        if sc.device.force_sensor is not None:
            assert _worst(rows["measured_force_N"], offline["measured_force_N"]) <= tol, name
    assert np.ptp(rows["position_m"]) > 1e-3  # the run moved (mm, not round-off)
    if case[0].startswith("force operator"):
        assert engine["at_end_stop"].max() == 1.0  # it reached the stop within the ticks
    if case[0].startswith("wall, noisy"):
        # the noise reached the law: without it the run is another
        quiet = _scenario(example, architecture, {}, simulation)
        _, calm = _offline(dataclasses.replace(quiet, period=h.period), LIVE_TICKS, h.period,
                           ramp)
        assert _worst(calm["measured_force_N"], rows["measured_force_N"]) > 1e-3


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_the_device_stepped_directly_is_the_offline_tick_to_the_bit(case):
    """:class:`SimDevice` given the offline run's own commands (the law's duty, the
    scenario's declared delay reproduced by the device's line): its true state at every
    ``t_k`` (position, velocity, current) is :func:`simulate_on_tick`'s to the bit (the
    same pieces on the same grid), :func:`simulate_one_dof_loop`'s within 1e-12 m (velocity and
    current 1e-9); its raw encoder reading, ``P floor(q / dq) dq``, is
    the position both offline runs measured (no filter on the encoder)."""
    _, example, architecture, device, simulation = case
    sc = _scenario(example, architecture, device, simulation)
    c = sc.controller()
    ticks = 3000
    sim = dataclasses.replace(sc.simulation, duration=ticks * c.period)
    route = simulate_on_tick(sc.device, c, sc.operator, sim)
    engine = simulate_one_dof_loop(sc.device, sc.controller(), sc.operator, sim)
    dev = SimDevice(sc.device, sc.operator, c.period, sim.substeps, sim.seed,
                    sim.initial_position, block_s=0.7, delay=c.delay)  # several blocks
    x, v, current, hand, measured, stop = (np.empty(ticks) for _ in range(6))
    raw = np.zeros(3)
    for k, command in enumerate(route["controller.duty_command"]):
        x[k], v[k], current[k] = dev.z
        dev.sense(raw)
        hand[k], measured[k] = dev.hand_force_N, raw[0]
        dev.step(command)
        stop[k] = dev.at_end_stop
    np.testing.assert_array_equal(x, route["position_m"])
    np.testing.assert_array_equal(v, route["velocity_m_per_s"])
    np.testing.assert_array_equal(current, route["current_A"])
    np.testing.assert_array_equal(hand, route["hand_force_N"])
    np.testing.assert_array_equal(stop, route["at_end_stop"])
    assert _worst(x, engine["position_m"]) <= POSITION_TOL_M
    assert _worst(v, engine["velocity_m_per_s"]) <= VELOCITY_TOL_M_PER_S
    assert _worst(current, engine["current_A"]) <= CURRENT_TOL_A
    assert _worst(measured, route["measured_position_m"]) <= POSITION_TOL_M
    assert _worst(measured, engine["measured_position_m"]) <= POSITION_TOL_M
    assert _worst(hand, engine["hand_force_N"]) <= _force_tol(sc.operator)
    assert np.array_equal(stop, engine["at_end_stop"])
    assert np.ptp(x) > 1e-3


def test_the_raw_readings_are_in_metres_at_the_tcp():
    """``sense`` gives the 1-DoF loop metres: the encoder's count of the TCP at its
    quantum ``P 2 pi / counts`` (kth-ballscrew: lead 9 mm, 2000 counts a turn, 4.5 um;
    0.010002 m is 2222.67 counts, floored), no current at rest, the F/T sensor's offset
    with no hand; the true state ``z`` the start."""
    from hapticlab.device import get_preset
    from hapticlab.operator import ForceOperator
    from hapticlab.signals import Hold

    kth = get_preset("kth-ballscrew").with_overrides({"force_offset": 0.25})
    dev = SimDevice(kth, ForceOperator(Hold(0.0)), 1e-3, initial_position=0.010002)
    raw = np.zeros(3)
    dev.sense(raw)
    assert raw[0] == pytest.approx(2222 * 0.009 / 2000, rel=1e-12)
    assert raw[1] == 0.0 and raw[2] == 0.25
    assert dev.z[0] == pytest.approx(0.010002, rel=1e-15) and dev.z[1] == 0.0


def test_a_moving_hand_dragged_and_given_back_is_the_1_dof_rule():
    """A dragged hand (``hand_request``) holds ``anchor = x_f`` and its rate over the tick,
    so the held torque is ``P (k x_f + b xdot_f)``: the device's TCP, under the 1-DoF
    rule written out here (the lag ``x_f += (1 - e^(-T/tau)) (x_r - x_f)``, ``F_ref = k
    x_f + b xdot_f`` held), is today's 1-DoF plant's given that ``F_ref``
    (:func:`hapticlab.engine.tick.delay_and_hold` on :func:`plant_model`), to 1e-12 m,
    through taking hold, 300 ticks dragged and the give-back."""
    from hapticlab.engine.setup import NO_WORK, plant_model
    from hapticlab.engine.tick import PERIOD_DRIVE_SIZE, delay_and_hold
    from hapticlab.operator import HandOperator
    from hapticlab.runtime.sim_device import HAND_HANDOVER_M, HAND_LAG_S
    from hapticlab.signals import Sine

    sc = make_golden._load("wall_fast_current_filter.toml")
    op = HandOperator(Sine(amplitude=0.01, frequency=0.5), stiffness=3000.0, damping=20.0)
    period, n_sub = 1e-3, 10
    dev = SimDevice(sc.device, op, period, n_sub)
    plant = plant_model(sc.device, op, period, n_sub)
    lag = 1.0 - np.exp(-period / HAND_LAG_S)
    z = np.zeros(3)
    drive = np.zeros(PERIOD_DRIVE_SIZE)
    pending = np.zeros(1)
    h = period / n_sub
    x_f, offset, held, raw = 0.0, float("nan"), False, np.zeros(3)
    worst, given_back = 0.0, False
    for k in range(1400):
        t = (k * n_sub + np.arange(n_sub + 1)) * h
        f_ref = op.reference_force(t)
        scenario_x = float(op.hand_position(np.array([k * period]))[0])
        dev.hand_request = 0.004 if 100 <= k < 400 else float("nan")
        if dev.hand_request == dev.hand_request:
            if not held:
                held, x_f = True, scenario_x
            before = x_f
            x_f = before + lag * (0.004 - before)
            f_ref = np.full(n_sub + 1, 3000.0 * x_f + 20.0 * (x_f - before) / period)
        elif held:
            if offset != offset:
                offset = x_f - scenario_x
            before = offset
            offset = before * (1.0 - lag)
            f_ref = f_ref + 3000.0 * offset + 20.0 * (offset - before) / period
            x_f = scenario_x + offset
            if abs(offset) < HAND_HANDOVER_M:
                held, offset, given_back = False, float("nan"), True
        dev.sense(raw)
        duty = 0.05 * np.sin(0.01 * k)
        dev.step(duty)
        delay_and_hold(pending, 0, k, duty, plant.plant_p, plant.phi, plant.g0, plant.g1,
                       NO_WORK, n_sub, period, z, f_ref, 0, drive)
        worst = max(worst, abs(dev.z[0] - z[0]))
    assert worst <= POSITION_TOL_M
    assert given_back  # the give-back ended within the run
    assert abs(z[0]) > 1e-4  # it moved


def test_the_entry_steps_a_phantom_one_period_at_a_time():
    """n = 3, ``phantom-premium-1.5`` under its plane example's law and hand: an offline
    n-joint run (:func:`hapticlab.engine.articulated_setup.articulated_setup`, RK4, noisy
    joint currents, a start ramp) logs each joint's held duty; the entry
    (:func:`~hapticlab.engine.articulated_period.sense_tick` at ``t_k``, then
    :func:`~hapticlab.engine.articulated_period.period_step` with that duty) gives the
    run's joint states, TCP, hand force and raw encoder readings at every tick, to
    round-off (1e-12 rad, m; 1e-9 N)."""
    from hapticlab.compiled import CompiledFunction
    from hapticlab.device.sensors import RAW_POSITION, RAW_SIZE
    from hapticlab.engine import articulated_plant as ap
    from hapticlab.engine.articulated_hand import hand_tables
    from hapticlab.engine.articulated_period import period_step, sense_tick
    from hapticlab.engine.articulated_setup import articulated_setup
    from hapticlab.engine.articulated_tick import (
        FORWARD_KINEMATICS_TYPE,
        JACOBIAN_TYPE,
        JOINT_LOG,
        TASK_LOG,
    )
    from hapticlab.mechanism.base import dynamics_kernel
    from hapticlab.scenario import load_scenario

    sc = load_scenario(make_golden.EXAMPLES / "phantom_plane.toml")
    device = sc.device.with_overrides({f"joint.{j}.current_noise": 0.01 for j in range(3)})
    ticks = 400
    setup = articulated_setup(device, sc.law, sc.hand, ticks * sc.period, sc.period,
                              sc.substeps, sc.initial_joint_angles, False, "rk4", 0.05, 4)
    logs = setup.run()
    jl, tl = JOINT_LOG.sized(), TASK_LOG.sized()
    n, task = device.dof, device.task_dim
    kernels = device.mechanism.kernels
    fk = CompiledFunction(kernels.forward_kinematics, FORWARD_KINEMATICS_TYPE)
    jac = CompiledFunction(kernels.jacobian, JACOBIAN_TYPE)
    dyn = CompiledFunction(dynamics_kernel(device.mechanism), ap.DYNAMICS_TYPE)
    step = CompiledFunction(ap.articulated_step, ap.STEP_TYPE)
    z = setup.z0.copy()
    raw = np.zeros((n + task, RAW_SIZE))
    x, v, f_hand, tau_ext = np.zeros(task), np.zeros(task), np.zeros(task), np.zeros(n)
    J = np.zeros((task, n))
    pending = np.zeros((1, n))
    duty, drive = np.zeros(n), np.zeros((len(ap.DRIVE_ROWS), n))
    M, work = np.zeros((n, n)), np.zeros((ap.WORK_SIZE + n, n))
    tau_grid = np.array(setup.tau_grid)  # unread by RK4
    # the hand's motion table as the live device makes it (the set-up keeps it compact)
    grid = hand_tables(sc.hand, task, ticks, sc.substeps, sc.period)[1]
    moving = grid.shape[2] > 1
    worst = {"q": 0.0, "qd": 0.0, "x": 0.0, "hand": 0.0, "raw": 0.0}
    for k in range(ticks):
        g = k * sc.substeps if moving else 0
        worst["q"] = max(worst["q"], _worst(z[ap.Z_Q], logs.joint[k, jl.offset("position_rad")]))
        worst["qd"] = max(worst["qd"], _worst(z[ap.Z_V],
                                              logs.joint[k, jl.offset("velocity_rad_per_s")]))
        sense_tick(fk, jac, setup.mech_p, J, setup.sens_p, setup.ft_p, setup.hand_p, grid, g,
                   z, setup.noise, k, raw, x, v, f_hand, tau_ext)
        worst["x"] = max(worst["x"], _worst(x, logs.task[k, tl.offset("tcp_position_m")]))
        worst["hand"] = max(worst["hand"], _worst(f_hand, logs.task[k, tl.offset("hand_force_N")]))
        worst["raw"] = max(worst["raw"], _worst(
            raw[:n, RAW_POSITION], logs.joint[k, jl.offset("measured_position_rad")]))
        command = np.ascontiguousarray(logs.joint[k, jl.offset("duty")])
        period_step(setup.method, step, dyn, setup.mech_p, setup.joint_p, setup.limits,
                    setup.coef, setup.substeps, setup.period, k, 0, pending, command, z,
                    tau_grid, 0, 0, tau_ext, M, work, duty, drive)
    np.testing.assert_array_equal(z, logs.z)  # the final state, after the last period
    assert worst["q"] <= 1e-12 and worst["qd"] <= 1e-9 and worst["x"] <= 1e-12, worst
    assert worst["hand"] <= 1e-9 and worst["raw"] <= 1e-12, worst
    q = logs.joint[:, jl.offset("position_rad")]
    assert np.max(np.ptp(q, axis=0)) > 1e-3  # the arm moved


def test_a_delayed_entry_holds_each_joints_command_d_ticks_later():
    """The entry's delay line against its closed form ``d_k = c_(k-d)``, 0 for ``k < d``,
    per joint (two joints, delays 0, 1 and 3): the duty the period held, read back."""
    from hapticlab.engine.articulated_period import delay_line

    rng = np.random.default_rng(1)
    commands = rng.uniform(-1.0, 1.0, (12, 2))
    for delay in (0, 1, 3):
        pending = np.zeros((max(delay, 1), 2))
        duty = np.zeros(2)
        got = []
        for k, c in enumerate(commands):
            delay_line(pending, delay, k, np.ascontiguousarray(c), duty)
            got.append(duty.copy())
        want = np.vstack([np.zeros((delay, 2)), commands[:len(commands) - delay]])
        np.testing.assert_array_equal(np.array(got), want)
