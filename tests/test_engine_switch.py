"""``simulate`` and ``simulate_batch`` run the n-joint tick (issue 20: one tick), and
every argument reaches it.

The reference is the 1-DoF loop (:func:`hapticlab.engine.simulate.simulate_one_dof_loop`,
:func:`hapticlab.engine.batch.simulate_batch_one_dof_loop`): a separate implementation of
the same sampled-data run (engine/tick.py's ``run_loop``, the code the b215c8a golden
runs were made with), which the tick reproduces to its documented round-off
(engine/one_dof_route.py's docstring lists each source): 1e-12 m in the TCP's position,
the tolerance tests/test_n1_reproduces.py holds the golden runs to. Each run sets every
field of :class:`~hapticlab.engine.Simulation` away from its default, and each field
changes the run (checked), so a field that the switch dropped or swapped on its way to
the tick fails here.
"""

from __future__ import annotations

import numpy as np
import pytest

from hapticlab.controllers import REGISTRY
from hapticlab.device import get_preset
from hapticlab.engine import Simulation, simulate
from hapticlab.engine.batch import simulate_batch, simulate_batch_one_dof_loop
from hapticlab.engine.simulate import simulate_one_dof_loop
from hapticlab.environment import Environment, Wall
from hapticlab.operator import HandOperator
from hapticlab.signals import Sine

POSITION_TOL_M = 1e-12  # tests/test_n1_reproduces.py's figure (issue 20)

#: every field away from its default (the noise's seed is read: the device is noisy)
SIM = Simulation(duration=0.3, substeps=7, seed=3, initial_position=0.001,
                 force_ramp_time=0.05, port_work=True)


def _runs(n: int = 1):
    device = get_preset("kth-ballscrew").with_overrides({"current_noise": 0.02})
    cls = REGISTRY["current-loop-impedance"]
    controllers = [cls(cls.Params(), device, Environment((Wall(0.002, 1.0, 2e4 * (r + 1)),)),
                       1e-3) for r in range(n)]
    return device, controllers, HandOperator(Sine(0.004, 3.0), stiffness=300.0, damping=3.0)


def test_simulate_runs_the_n_joint_tick_with_every_field():
    device, (ctrl,), op = _runs()
    got = simulate(device, ctrl, op, SIM)
    want = simulate_one_dof_loop(device, ctrl, op, SIM)
    assert got.meta["engine"] == "articulated_tick" and "engine" not in want.meta
    assert got.meta["substeps"] == 7 and got.meta["seed"] == 3
    # the start: the tick starts the joint at q0 = x0 / P, so x = P (x0 / P), to an ulp
    np.testing.assert_allclose(got["position_m"][0], 0.001, rtol=1e-15, atol=0)
    assert np.max(np.abs(got["position_m"] - want["position_m"])) <= POSITION_TOL_M
    # the start ramp's scale at t_k = 10 ms of a 50 ms ramp, the law's command before it
    k = 10
    assert got["duty_commanded"][k] == pytest.approx(
        got["controller.duty_command"][k] * (k * 1e-3 / 0.05), rel=1e-12)
    work = want["actuator_work_J"]
    assert np.max(np.abs(work)) > 1e-7  # asked for, and done (3e-7 J: light contact)
    assert np.max(np.abs(got["actuator_work_J"] - work)) <= 1e-10 * np.max(np.abs(work))
    # the seed is read: another seed, another run
    other = simulate(device, ctrl, op, Simulation(**{**SIM.__dict__, "seed": 4}))
    assert np.max(np.abs(other["measured_current_A"] - got["measured_current_A"])) > 1e-4


def test_simulate_without_a_simulation_runs_the_default_one():
    device, (ctrl,), op = _runs()
    got = simulate(device, ctrl, op)
    assert got.meta["engine"] == "articulated_tick"
    assert got.meta["duration_s"] == Simulation().duration and got.meta["substeps"] == 10


@pytest.mark.parametrize("keep", ["positions", "results"])
def test_simulate_batch_runs_the_n_joint_tick_with_every_argument(keep):
    """Two devices' walls, two starts, both ``keep`` modes: each run's positions are the
    1-DoF batch's to 1e-12 m, its limited share the same count; ``keep="results"`` gives
    each run's signals, its port work included (the batch's own noise is off)."""
    _, controllers, op = _runs(2)
    starts = [0.0015, -0.001]
    got = simulate_batch(controllers, op, SIM, starts, keep)
    want = simulate_batch_one_dof_loop(controllers, op, SIM, starts, keep)
    # the starts, to an ulp (the tick starts each joint at x0 / P)
    np.testing.assert_allclose(got.position_m[:, 0], starts, rtol=1e-15, atol=0)
    assert np.max(np.abs(got.position_m - want.position_m)) <= POSITION_TOL_M
    assert np.array_equal(got.saturated_fraction, want.saturated_fraction)
    assert np.array_equal(got.time_s, want.time_s) and got.time_s.size == 300
    if keep == "positions":
        assert got.results is None
        return
    for have, ref in zip(got.results, want.results, strict=True):
        assert have.meta["engine"] == "articulated_tick"
        assert np.max(np.abs(have["position_m"] - ref["position_m"])) <= POSITION_TOL_M
        work = ref["actuator_work_J"]
        assert np.max(np.abs(have["actuator_work_J"] - work)) <= 1e-10 * np.max(np.abs(work))
    for r, have in enumerate(got.results):
        assert np.array_equal(have["position_m"], got.position_m[r])
