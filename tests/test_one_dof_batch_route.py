"""The 1-DoF batch on the n-joint tick (``engine.one_dof_route.simulate_batch_on_tick``):
every batch case of tests/golden/make_golden.py (three architectures, devices and starts
per batch, ``keep="positions"`` and ``keep="results"``) reproduces the b215c8a fixtures
as tests/test_n1_reproduces.py compares them (1e-12 m; current and duty 1e-9), and each
run's share of ticks at a drive limit is the 1-DoF batch engine's (an independent
count: ``engine.batch.simulate_batch_one_dof_loop``, the 1-DoF loop's own batch, since
``simulate_batch`` itself runs the n-joint tick)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from golden import make_golden
from test_n1_reproduces import _compare

from hapticlab.engine.batch import simulate_batch_one_dof_loop
from hapticlab.engine.one_dof_route import simulate_batch_on_tick
from hapticlab.errors import ParameterError


def _runs(example, architecture, overrides, starts):
    scenario = make_golden._scenario(example, architecture)
    arch, params = scenario.architecture, scenario.controller_params
    controllers = [arch(params, scenario.device.with_overrides(o), scenario.environment,
                        scenario.period, scenario.controller().delay) for o in overrides]
    sim = dataclasses.replace(scenario.simulation, duration=make_golden.BATCH_DURATION_S)
    return controllers, scenario.operator, sim, None if starts is None else np.array(starts)


@pytest.mark.parametrize("case", make_golden.BATCH_CASES, ids=[c[0] for c in
                                                               make_golden.BATCH_CASES])
def test_a_golden_batch_on_the_n_joint_tick_is_the_b215c8a_batch(case):
    name, example, architecture, overrides, starts, keep = case
    controllers, operator, sim, x0 = _runs(example, architecture, overrides, starts)
    out = simulate_batch_on_tick(controllers, operator, sim, initial_positions=x0, keep=keep)
    got = {"position_m": out.position_m}
    if keep == "results":
        assert all(r.meta["engine"] == "articulated_tick" for r in out.results)
        for s in ("current_A", "duty_commanded"):
            got[s] = np.stack([r[s] for r in out.results])
    expected = make_golden.load_fixture("batch")[name]
    report = _compare(expected, got)
    assert not report["broken"], report["broken"]
    one_dof = simulate_batch_one_dof_loop(controllers, operator, sim, initial_positions=x0,
                                          keep=keep)
    assert np.array_equal(out.saturated_fraction, one_dof.saturated_fraction)
    assert np.array_equal(out.time_s, one_dof.time_s)


def test_it_refuses_what_the_one_dof_batch_refuses():
    controllers, operator, sim, _ = _runs("wall.toml", None, ({}, {}), None)
    with pytest.raises(ParameterError, match="keep = 'all' is not allowed"):
        simulate_batch_on_tick(controllers, operator, sim, keep="all")
    with pytest.raises(ParameterError, match="need 2 finite positions"):
        simulate_batch_on_tick(controllers, operator, sim, initial_positions=[0.0])


def test_a_noisy_sensor_and_a_current_limit_are_the_one_dof_batchs():
    """The sensors' noise is off in a batch (a noisy current sensor changes nothing), and a
    drive at its current limit counts as at a limit, as in the 1-DoF batch: wall.toml
    with a noisy current sensor, and with a current limit the push reaches (where the
    PWM is not saturated: the two counts differ)."""
    controllers, operator, sim, _ = _runs(
        "wall.toml", None, ({}, {"current_noise": 0.05}, {"max_current": 2.0}), None)
    one_dof = simulate_batch_one_dof_loop(controllers, operator, sim, keep="results")
    limited = one_dof.results[2]
    assert np.any((limited["current_limited"] > 0) & (limited["saturated"] == 0))
    out = simulate_batch_on_tick(controllers, operator, sim)
    assert np.max(np.abs(out.position_m - one_dof.position_m)) <= 1e-12
    assert np.array_equal(out.position_m[1], out.position_m[0])  # the noise is off
    assert np.array_equal(out.saturated_fraction, one_dof.saturated_fraction)
