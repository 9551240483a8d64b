"""The batch's compiled call keeping positions only (``articulated_batch.run_setups_positions``)
and its shared tables: each run's TCP positions are its single run's logs to the bit, its
limited share the count of its single run's ticks at a drive limit on any joint (counted
here in numpy from those logs: an independent count), whatever tables the runs share and in
whatever order; a run of another ratio in a 1-DoF batch is the 1-DoF batch engine's run
(another implementation); the integrator resolved once a device; a batch of two coupled-limit
tables refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from golden import make_golden

import hapticlab
from hapticlab.controllers.task_registry import get_task_law
from hapticlab.engine import articulated_batch, articulated_setup
from hapticlab.engine.articulated_tick import JOINT_LOG, TASK_LOG
from hapticlab.engine.batch import simulate_batch_one_dof_loop
from hapticlab.engine.one_dof_route import one_dof_setup, simulate_batch_on_tick
from hapticlab.environment.plane import Plane, planes_table
from hapticlab.errors import ParameterError
from hapticlab.operator import TaskSpaceHand
from hapticlab.signals import Sine

PERIOD, N_SUB, DURATION = 1e-3, 10, 0.3


def _limited_share(joint_log: np.ndarray) -> float:
    """The share of ticks where some joint's duty saturated or its current was limited."""
    rows = JOINT_LOG.sized()
    hit = (joint_log[:, rows.offset("saturated")] > 0.0) | (
        joint_log[:, rows.offset("current_limited")] > 0.0)
    return float(np.mean(np.any(hit, axis=1)))


@pytest.fixture(scope="module")
def five_bar_runs():
    """Three five-bar runs (RK4) pushed into a stiff plane by a moving hand: hands A, B, A
    (the third takes the first's tables: the same hand object) and two starts."""
    device = hapticlab.get_preset("haply-2diy")
    q0 = np.array((2.6, 0.5))
    cls = get_task_law("open-loop-impedance")
    plane = Plane(normal=(0.0, 1.0), position=float(device.forward_kinematics(q0)[1]) - 0.002,
                  stiffness=3e4, damping=5.0)
    law = cls(cls.Params(), device, planes_table([plane], 2), PERIOD, 0)
    a = TaskSpaceHand(force=(Sine(amplitude=3.0, frequency=4.0),
                             Sine(amplitude=4.0, frequency=3.0, offset=-2.0)))
    b = TaskSpaceHand(force=(Sine(amplitude=2.0, frequency=5.0), -3.0))
    setups = []
    for hand, start in ((a, q0), (b, q0 + 0.05), (a, q0 + 0.02)):
        setups.append(articulated_setup.articulated_setup(
            device, law, hand, DURATION, PERIOD, N_SUB, start, False, "rk4",
            shared=setups[0] if setups else None))
    assert setups[2].hand_ticks is setups[0].hand_ticks
    assert setups[1].hand_ticks is not setups[0].hand_ticks
    return setups


def test_positions_and_limited_shares_are_each_single_runs(five_bar_runs):
    setups = five_bar_runs
    positions, limited = articulated_batch.run_setups_positions(setups)
    logs = articulated_batch.run_setups(setups)
    tcp = TASK_LOG.sized().offset("tcp_position_m")
    only = [0, 0]
    for r, s in enumerate(setups):
        single = s.run()
        assert np.array_equal(positions[r], single.task[:, tcp, :]), r
        assert limited[r] == _limited_share(single.joint), r
        for got, want in ((logs[r].joint, single.joint), (logs[r].task, single.task),
                          (logs[r].out, single.out), (logs[r].z, single.z)):
            assert np.array_equal(got, want, equal_nan=True), r
        rows = JOINT_LOG.sized()
        hit = (single.joint[:, rows.offset("saturated")] > 0.0) | (
            single.joint[:, rows.offset("current_limited")] > 0.0)
        only[0] += int(np.sum(hit[:, 0] & ~hit[:, 1]))
        only[1] += int(np.sum(hit[:, 1] & ~hit[:, 0]))
    # each joint alone at a limit at some ticks: the share counts either joint's
    assert min(only) > 0, only
    assert np.all(np.isfinite(positions))
    assert len(set(limited.tolist())) == 3 and np.ptp(positions[:, -1, 1]) > 1e-4


def test_a_one_dof_batch_of_two_ratios_is_the_one_dof_batch_engines():
    """wall.toml's runs on the ball screw and on one of twice its pitch (another held
    torque grid, another joint model), devices A, B, A and three starts: the route's
    positions are the 1-DoF batch engine's (within 1e-12 m) and its limited shares the
    same counts."""
    scenario = make_golden._scenario("wall.toml", None)
    sim = dataclasses.replace(scenario.simulation, duration=DURATION)
    a = scenario.device
    b = a.with_overrides({"pitch": 2.0 * a.transmission.pitch})
    controllers = [scenario.architecture(scenario.controller_params, d, scenario.environment,
                                         scenario.period, scenario.controller().delay)
                   for d in (a, b, a)]
    starts = [0.0, 0.002, -0.001]
    got = simulate_batch_on_tick(controllers, scenario.operator, sim, starts)
    want = simulate_batch_one_dof_loop(controllers, scenario.operator, sim, starts)
    assert np.max(np.abs(got.position_m - want.position_m)) <= 1e-12
    assert np.array_equal(got.saturated_fraction, want.saturated_fraction)
    assert np.max(np.abs(got.position_m[1] - got.position_m[0])) > 1e-3  # B is another run


def test_the_integrator_is_resolved_once_a_device_and_hand(monkeypatch):
    """Runs of one device and hand take the first's resolved exact method (its check is of
    the device and the hand, not the start); another device, or a hand of another
    stiffness, is resolved again."""
    scenario = make_golden._scenario("wall.toml", None)
    sim = dataclasses.replace(scenario.simulation, duration=0.05)
    calls = []
    resolve = articulated_setup.resolve_method

    def counted(*args):
        calls.append(args[0])
        return resolve(*args)

    monkeypatch.setattr(articulated_setup, "resolve_method", counted)
    a = scenario.device
    b = a.with_overrides({"motor_damping": 0.05})

    def make(device, start, shared):
        c = scenario.architecture(scenario.controller_params, device, scenario.environment,
                                  scenario.period, scenario.controller().delay)
        return one_dof_setup(device, c, scenario.operator,
                             dataclasses.replace(sim, initial_position=start), shared)

    first = make(a, 0.0, None)
    again = make(a, 0.003, first)
    assert len(calls) == 1 and again.method == first.method
    assert again.method == articulated_setup.ap.METHOD_EXACT
    make(b, 0.0, first)
    assert len(calls) == 2
    stiffer = dataclasses.replace(first.hand, stiffness=(3.0 * first.hand.stiffness[0],))
    articulated_setup.articulated_setup(first.device, first.law, stiffer, 0.05, PERIOD, N_SUB,
                                        [0.0], False, "exact", shared=first)
    assert len(calls) == 3
    # another integrator named: its own (the shared exact method is not taken)
    rk4 = articulated_setup.articulated_setup(first.device, first.law, first.hand, 0.05,
                                              PERIOD, N_SUB, [0.0], False, "rk4", shared=first)
    assert rk4.method == articulated_setup.ap.METHODS["rk4"] and len(calls) == 4


def test_a_batch_of_two_coupled_limit_tables_or_lengths_is_refused():
    """The runs of one call share the coupled limits (the loop reads run 0's) and the
    length, period, sub-steps and integrator: a batch of two is refused, naming the run."""
    scenario = make_golden._scenario("wall.toml", None)
    sim = dataclasses.replace(scenario.simulation, duration=0.05)
    c = scenario.controller()
    first = one_dof_setup(c.device, c, scenario.operator, sim)
    other = dataclasses.replace(first, limits=np.ones((1, first.limits.shape[1] or 1)))
    with pytest.raises(ParameterError, match="run 1 differs from run 0 in its device's "
                                             "coupled joint limits"):
        articulated_batch.run_setups_positions([first, other])
    longer = one_dof_setup(c.device, c, scenario.operator,
                           dataclasses.replace(sim, duration=0.06), first)
    with pytest.raises(ParameterError, match="run 2 differs from run 0 in its length"):
        articulated_batch.run_setups([first, first, longer])


def test_noisy_runs_of_two_seeds_read_each_its_own_draws():
    """Not quiet: wall.toml's device with a noisy current sensor, seeds 1 and 2 (two draws
    tables): each run of the batch is its single run, every log to the bit; quiet, each is
    its single run with zero draws."""
    scenario = make_golden._scenario("wall.toml", None)
    device = scenario.device.with_overrides({"current_noise": 0.05})
    c = scenario.architecture(scenario.controller_params, device, scenario.environment,
                              scenario.period, scenario.controller().delay)
    setups = []
    for seed in (1, 2, 1):
        sim = dataclasses.replace(scenario.simulation, duration=0.1, seed=seed)
        setups.append(one_dof_setup(device, c, scenario.operator, sim,
                                    setups[0] if setups else None))
    assert setups[2].noise is setups[0].noise and setups[1].noise is not setups[0].noise
    for quiet in (False, True):
        logs = articulated_batch.run_setups(setups, quiet=quiet)
        for r, s in enumerate(setups):
            if quiet:
                s = dataclasses.replace(s, noise=np.zeros_like(s.noise))
            single = s.run()
            for got, want in ((logs[r].joint, single.joint), (logs[r].out, single.out)):
                assert np.array_equal(got, want), (quiet, r)
    noisy = articulated_batch.run_setups(setups)
    assert not np.array_equal(noisy[0].joint, noisy[1].joint)  # the draws differ
