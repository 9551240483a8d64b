"""A batch's runs share what is made of the same inputs (``articulated_setup(shared=)``,
``one_dof_setup(shared=)``): the device's tables are taken from another run's set-up only
where it was made of the same device object and hand, the hand's tables of the same
hand, the held torque of the same hand and mechanism parameters, the noise of the same
seed, each with the same length, period, sub-steps, integrator and flags, and a run so
set up is the run set up alone, to the bit (the independent path: every table made
again). The batch's own result is held against the b215c8a fixtures in
tests/test_one_dof_batch_route.py."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from golden import make_golden

from hapticlab.engine.one_dof_route import one_dof_setup, simulate_batch_on_tick, task_hand

_SHARED = ("joint_p", "coef", "sens_p", "ft_p", "noise", "limits", "hand_p", "hand_motion",
           "hand_ticks", "tau_grid", "functions", "addresses")


@pytest.fixture(scope="module")
def wall():
    scenario = make_golden._scenario("wall.toml", None)
    sim = dataclasses.replace(scenario.simulation, duration=0.4)
    return scenario, sim


def _controller(scenario, device):
    return scenario.architecture(scenario.controller_params, device, scenario.environment,
                                 scenario.period, scenario.controller().delay)


def _same_run(a, b):
    la, lb = a.run(), b.run()
    return all(np.array_equal(x, y) for x, y in ((la.joint, lb.joint), (la.task, lb.task),
                                                 (la.out, lb.out), (la.z, lb.z)))


def test_a_run_of_the_same_device_takes_its_tables_and_is_the_run_set_up_alone(wall):
    scenario, sim = wall
    device = scenario.device
    first = one_dof_setup(device, _controller(scenario, device), scenario.operator, sim)
    second_sim = dataclasses.replace(sim, initial_position=0.004)
    c = _controller(scenario, device)
    shared = one_dof_setup(device, c, scenario.operator, second_sim, first)
    alone = one_dof_setup(device, c, scenario.operator, second_sim)
    assert shared.device is first.device and shared.hand is first.hand
    for name in _SHARED:
        assert getattr(shared, name) is getattr(first, name), name
    assert shared.law.controller is c and shared.z0[0, 0] == 0.004 / device.ratio
    assert _same_run(shared, alone)


def test_another_device_object_takes_the_hands_tables_not_the_devices(wall):
    """A device with another motor damping (its exact coefficients differ): nothing of the
    device is taken; the hand's tables and the held torque are (its hand is the same
    operator's, the same motion object, and its slider's ratio is the same), and its run
    is its own, as set up alone."""
    scenario, sim = wall
    first = one_dof_setup(scenario.device, _controller(scenario, scenario.device),
                          scenario.operator, sim)
    other = scenario.device.with_overrides({"motor_damping": 0.05})
    c = _controller(scenario, other)
    shared = one_dof_setup(other, c, scenario.operator, sim, first)
    alone = one_dof_setup(other, c, scenario.operator, sim)
    assert not np.array_equal(shared.coef, first.coef)
    for name in ("joint_p", "coef", "sens_p"):
        assert getattr(shared, name) is not getattr(first, name), name
    assert shared.hand is not first.hand  # made for its device, the same hand
    for name in ("hand_p", "hand_motion", "hand_ticks", "tau_grid", "noise"):
        assert getattr(shared, name) is getattr(first, name), name
    assert shared.functions is first.functions  # the same kernels: their handles
    assert np.array_equal(shared.coef, alone.coef)
    assert _same_run(shared, alone)
    # the articulated set-up itself, handed the same hand object: the device decides
    from hapticlab.engine.articulated_setup import articulated_setup

    same_hand = articulated_setup(shared.device, shared.law, first.hand, sim.duration,
                                  c.period, sim.substeps, [0.0], False, "exact", 0.0,
                                  sim.seed, sim.port_work, False, first)
    assert same_hand.coef is not first.coef
    assert np.array_equal(same_hand.coef, alone.coef)


def test_another_ratio_takes_the_hands_tables_not_its_held_torque(wall, monkeypatch):
    """A slider of another ratio P: the hand's tables are taken, the held torque ``J^T
    F`` (``J = P``) is its own, made of the kept motion (the hand's signal is not
    evaluated again), and is the one made alone (twice the ratio, twice the torque of
    the same force: the grid's independent check)."""
    from hapticlab.engine import articulated_hand

    scenario, sim = wall
    device = scenario.device
    first = one_dof_setup(device, _controller(scenario, device), scenario.operator, sim)
    other = device.with_overrides({"pitch": 2.0 * device.transmission.pitch})
    assert other.ratio == 2.0 * device.ratio  # the ball screw's P = pitch / (2 pi)
    c = _controller(scenario, other)

    def no_signal(*args, **kwargs):
        raise AssertionError("the hand's signal evaluated again")

    with monkeypatch.context() as patch:
        for name in ("on_grid", "on_grid_pair"):
            patch.setattr(articulated_hand, name, no_signal)
        shared = one_dof_setup(other, c, scenario.operator, sim, first)
    assert shared.hand_ticks is first.hand_ticks and shared.hand_motion is first.hand_motion
    assert shared.tau_grid is not first.tau_grid
    assert np.array_equal(shared.tau_grid,
                          one_dof_setup(other, c, scenario.operator, sim).tau_grid)
    # tau = P (k x_h + b xdot_h) (f(0) = 0): the ratio doubled doubles it
    assert np.allclose(shared.tau_grid, 2.0 * first.tau_grid, rtol=1e-15, atol=0.0)
    assert np.ptp(first.tau_grid) > 0.0


@pytest.mark.parametrize("change", ["seed", "substeps", "duration", "port_work", "hand"])
def test_a_run_made_of_other_inputs_takes_no_table_that_reads_them(wall, change):
    """The same device object, but another seed, sub-steps, length, port-work flag or
    hand (another stiffness): the tables that read it are its own (the noise; the
    coefficients and the grids' lengths), and a run of another seed takes the rest."""
    scenario, sim = wall
    device = scenario.device
    first = one_dof_setup(device, _controller(scenario, device), scenario.operator, sim)
    c = _controller(scenario, device)
    if change == "hand":
        # the articulated set-up itself, a hand of another stiffness
        from hapticlab.engine.articulated_setup import articulated_setup

        hand = dataclasses.replace(first.hand, stiffness=(2.0 * first.hand.stiffness[0],))
        shared = articulated_setup(first.device, first.law.__class__(c, first.device),
                                   hand, sim.duration, c.period, sim.substeps, [0.0],
                                   False, "exact", 0.0, sim.seed, sim.port_work, False, first)
    else:
        value = {"seed": sim.seed + 1, "substeps": sim.substeps + 2,
                 "duration": sim.duration + 0.1, "port_work": not sim.port_work}[change]
        shared = one_dof_setup(device, c, scenario.operator,
                               dataclasses.replace(sim, **{change: value}), first)
    assert shared.noise is not first.noise or change == "hand"
    if change == "seed":
        assert shared.coef is first.coef and shared.tau_grid is first.tau_grid
        return
    assert shared.coef is not first.coef and shared.tau_grid is not first.tau_grid
    if change == "hand":
        assert not np.array_equal(shared.coef, first.coef)  # K in the joint's model
        assert not np.array_equal(shared.tau_grid, first.tau_grid)  # and in J^T K x_h
    if change in ("substeps", "port_work"):
        assert not np.array_equal(shared.coef, first.coef)


def test_a_hand_made_again_of_the_same_operator_is_the_same_hand(wall):
    """Two hands of one operator (task_hand twice: the same motion object, equal numbers)
    share their tables; a hand whose anchor is another object of the same value does not
    (a signal is the same only as one object)."""
    from hapticlab.engine.articulated_setup import _same_hand
    from hapticlab.signals import Sine

    scenario, _sim = wall
    a, b = task_hand(scenario.operator), task_hand(scenario.operator)
    assert a is not b and _same_hand(a, b) and _same_hand(a, a)
    assert not _same_hand(a, None) and _same_hand(None, None)
    motion = a.anchor[0]
    assert isinstance(motion, Sine)
    twin = dataclasses.replace(a, anchor=(dataclasses.replace(motion),))
    assert not _same_hand(a, twin)
    assert not _same_hand(a, dataclasses.replace(a, damping=(a.damping[0] + 1.0,)))
    held = type(a)(force=(1.0,))
    assert _same_hand(held, type(a)(force=(1.0,)))
    assert not _same_hand(held, type(a)(force=(2.0,)))


def test_a_batch_of_two_devices_is_each_run_set_up_alone(wall):
    """simulate_batch_on_tick over two devices (two runs each, other starts): every run's
    positions are its own set-up's, alone (noise off, as the batch runs)."""
    scenario, sim = wall
    devices = [scenario.device, scenario.device.with_overrides({"coulomb_friction": 0.0})]
    controllers = [_controller(scenario, d) for d in devices for _ in range(2)]
    starts = [0.0, 0.003, -0.002, 0.001]
    out = simulate_batch_on_tick(controllers, scenario.operator, sim, starts)
    for r, (c, x0) in enumerate(zip(controllers, starts, strict=True)):
        alone = one_dof_setup(c.device, c, scenario.operator,
                              dataclasses.replace(sim, initial_position=x0))
        alone = dataclasses.replace(alone, noise=np.zeros_like(alone.noise))
        assert np.array_equal(out.position_m[r], alone.run().task[:, 0, 0]), r


def test_a_law_of_another_kernel_and_layout_takes_neither_handles_nor_addresses(wall):
    """The n-joint law of the same name on the same joint (another kernel, another
    measurement layout), set up with the route's set-up as ``shared``: its device tables
    are taken (the same device and hand objects), its function handles and measurement
    addresses are its own, and its run is its run set up alone."""
    from hapticlab.controllers.task_registry import get_task_law
    from hapticlab.engine.articulated_setup import articulated_setup
    from hapticlab.environment.plane import Plane, planes_table
    from hapticlab.params import build

    scenario, sim = wall
    route = one_dof_setup(scenario.device, _controller(scenario, scenario.device),
                          scenario.operator, sim)
    cls = get_task_law(scenario.controller().name)
    planes = [Plane(normal=(-float(w.side),), position=-w.side * w.position,
                    stiffness=w.stiffness, damping=w.damping)
              for w in scenario.environment.objects]
    params = {k: v for k, v in make_golden.scenario_data("wall.toml")["controller"].items()
              if k != "architecture"}
    law = cls(build(cls.Params, params, "controller"), route.device, planes_table(planes, 1),
              scenario.period, 0)
    args = (route.device, law, route.hand, sim.duration, scenario.period, sim.substeps, [0.0],
            False, "exact", 0.0, sim.seed, sim.port_work, False)
    shared, alone = articulated_setup(*args, shared=route), articulated_setup(*args)
    assert shared.coef is route.coef and shared.tau_grid is route.tau_grid
    assert shared.functions is not route.functions
    assert shared.functions[4].function is law.kernel
    assert shared.addresses is not route.addresses
    assert np.array_equal(shared.addresses, alone.addresses)
    assert not np.array_equal(shared.addresses, route.addresses)
    assert _same_run(shared, alone)


def test_a_batch_shares_one_set_up_a_device(wall, monkeypatch):
    """Devices A, B, A, B: runs 2 and 3 take the tables of runs 0 and 1, and every run
    takes run 0's function handles and one zero noise."""
    from hapticlab.engine import one_dof_route

    scenario, sim = wall
    a, b = scenario.device, scenario.device.with_overrides({"motor_damping": 0.05})
    controllers = [_controller(scenario, d) for d in (a, b, a, b)]
    seen = []
    run_setups = one_dof_route.run_setups_positions

    def capture(setups, **kwargs):
        seen.extend(setups)
        return run_setups(setups, **kwargs)

    monkeypatch.setattr(one_dof_route, "run_setups_positions", capture)
    simulate_batch_on_tick(controllers, scenario.operator, sim)
    assert seen[2].coef is seen[0].coef and seen[3].coef is seen[1].coef
    assert seen[1].coef is not seen[0].coef
    assert all(s.functions is seen[0].functions for s in seen)
    assert all(s.hand_ticks is seen[0].hand_ticks for s in seen)  # one hand a batch


def test_a_function_handle_is_made_once_and_holds_its_function():
    """The handle cache: one handle a function and type, holding that very function (its
    id is then never another's), at the address numba's own lookup gives."""
    from numba.experimental.function_type import _get_wrapper_address

    from hapticlab.engine import articulated_setup as setup_module
    from hapticlab.engine.articulated_plant import STEP_TYPE, articulated_step

    first = setup_module._handle(articulated_step, STEP_TYPE)
    assert setup_module._handle(articulated_step, STEP_TYPE) is first
    assert first.function is articulated_step
    assert first.__wrapper_address__() == _get_wrapper_address(articulated_step,
                                                               STEP_TYPE.signature)


def test_a_noisy_device_takes_no_zero_draws_of_a_quiet_one(wall):
    """The same seed and shape, but the first device draws no noise (its draws are zeros)
    and the second has a noisy current sensor: the second's draws are its own, the seeded
    normal draws it makes alone."""
    scenario, sim = wall
    first = one_dof_setup(scenario.device, _controller(scenario, scenario.device),
                          scenario.operator, sim)
    noisy = scenario.device.with_overrides({"current_noise": 0.05})
    c = _controller(scenario, noisy)
    shared = one_dof_setup(noisy, c, scenario.operator, sim, first)
    assert not np.any(first.noise)
    assert shared.noise is not first.noise
    assert np.array_equal(shared.noise, one_dof_setup(noisy, c, scenario.operator, sim).noise)
    assert np.std(shared.noise) > 0.9  # standard normal draws
