"""The batch engine's ``keep="results"``: every run's signals equal ``simulate()``'s.

The reference is the single-run engine of :mod:`hapticlab.engine.simulate` run on each
controller alone. Both run the n-joint tick (issue 20: ``simulate`` one run through
``setup.run()``, the batch its runs in one compiled call, engine/articulated_batch.py,
each run on its own logs), so every signal must agree bit for bit (the examples' devices
have no sensor noise, which a batch leaves out). Against the 1-DoF loop, which both ran
before, the tick is compared in tests/test_engine_switch.py (1e-12 m).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hapticlab.controllers import REGISTRY
from hapticlab.device import get_preset
from hapticlab.engine import Simulation, simulate
from hapticlab.engine.batch import simulate_batch
from hapticlab.environment import Environment, Wall
from hapticlab.errors import HapticlabError
from hapticlab.operator import ForceOperator, HandOperator
from hapticlab.scenario import load_scenario
from hapticlab.signals import Hold, Sine

EXAMPLES = sorted(p for p in (Path(__file__).parent.parent / "examples").glob("*.toml")
                  if not p.name.startswith(("sweep_", "tune_"))
                  # the n-joint examples: their batch equals their single runs in
                  # tests/test_sweep_ndof.py (engine/articulated_batch.py)
                  and p.stem not in ("phantom_plane", "five_bar_plane", "falcon_plane"))


def assert_same(batch_result, single) -> None:
    assert batch_result.names == single.names
    for name in single.names:
        np.testing.assert_array_equal(batch_result[name], single[name], err_msg=name)
    np.testing.assert_array_equal(batch_result.context["final_state"],
                                  single.context["final_state"])
    assert batch_result.meta == single.meta


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_batched_equals_simulate(path):
    sc = load_scenario(path)
    sim = dataclasses.replace(sc.simulation, duration=min(sc.simulation.duration, 0.6))
    a = sc.controller()
    b = sc.controller()  # a second run in the same batch, on its own state
    batch = simulate_batch([a, b], sc.operator, sim, keep="results")
    single = simulate(sc.device, a, sc.operator, sim)
    for res in batch.results:
        assert_same(res, single)
    np.testing.assert_array_equal(batch.position_m[0], single["position_m"])
    share = np.mean((single["saturated"] > 0) | (single["current_limited"] > 0))
    assert batch.saturated_fraction[0] == share


@pytest.mark.parametrize("architecture", sorted(REGISTRY))
def test_every_architecture_batched_over_two_devices_equals_simulate(architecture):
    """Different devices and walls in one batch, a moving hand, the port's work: each
    run equals its own simulate()."""
    cls = REGISTRY[architecture]
    base = get_preset("kth-ballscrew")
    devices = [base, base.with_overrides({"screw_inertia": 2 * base.transmission.screw_inertia})]
    op = HandOperator(Sine(0.005, 2.0), stiffness=400.0, damping=4.0)
    sim = Simulation(duration=0.4, port_work=True)
    ctrls = [cls(cls.Params(), d, Environment((Wall(0.002, 1.0, k),)), 1e-3)
             for d, k in ((devices[0], 2e4), (devices[1], 5e4))]
    if ctrls[0].needs_force_sensor and devices[0].force_sensor is None:
        pytest.fail("the default device has a force sensor")
    batch = simulate_batch(ctrls, op, sim, keep="results")
    for ctrl, res in zip(ctrls, batch.results, strict=True):
        assert_same(res, simulate(ctrl.device, ctrl, op, sim))


def test_locked_and_ramped_runs_match_simulate():
    """A locked device (no hand, x = 0) and the start's force ramp, as simulate() runs
    them: positions and results alike."""
    device = get_preset("kth-ballscrew")
    cls = REGISTRY["current-loop-impedance"]
    ctrl = cls(cls.Params(), device, Environment((Wall(0.0, 1.0, 1e4),)), 1e-3)
    op = ForceOperator(Hold(20.0))
    for sim in (Simulation(duration=0.3, locked=True, initial_position=0.001),
                Simulation(duration=0.3, force_ramp_time=0.1)):
        single = simulate(device, ctrl, op, sim)
        assert_same(simulate_batch([ctrl], op, sim, keep="results").results[0], single)
        np.testing.assert_array_equal(simulate_batch([ctrl], op, sim).position_m[0],
                                      single["position_m"])


def test_keep_must_name_a_mode():
    device = get_preset("kth-ballscrew")
    cls = REGISTRY["open-loop-impedance"]
    ctrl = cls(cls.Params(), device, Environment(), 1e-3)
    with pytest.raises(HapticlabError, match=r"keep = 'all' is not allowed: must be"):
        simulate_batch([ctrl], ForceOperator(), Simulation(duration=0.1), keep="all")


def test_the_saturated_share_counts_the_current_limit():
    """A 200 N push on a wall with the drive limited to 2 A (73 N): the amplifier's
    current limit acts while the duty stays within +-1; both batch modes count those
    ticks as simulate() flags them."""
    device = get_preset("kth-ballscrew").with_overrides({"max_current": 2.0})
    cls = REGISTRY["open-loop-impedance"]
    ctrl = cls(cls.Params(), device, Environment((Wall(0.0, 1.0, 1e5),)), 1e-3)
    op, sim = ForceOperator(Hold(200.0)), Simulation(duration=0.5)
    single = simulate(device, ctrl, op, sim)
    limited_only = (single["current_limited"] > 0) & ~(single["saturated"] > 0)
    assert limited_only.sum() > 100  # the case exercises the limit alone
    share = np.mean((single["saturated"] > 0) | (single["current_limited"] > 0))
    for keep in ("positions", "results"):
        assert simulate_batch([ctrl], op, sim, keep=keep).saturated_fraction[0] == share
