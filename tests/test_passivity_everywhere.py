"""Accepted means acting: every architecture that accepts ``passivity_control`` either
acts on it or refuses it (iterating over the registry, never a hand-kept list)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hapticlab.controllers import REGISTRY
from hapticlab.device import get_preset
from hapticlab.engine import Simulation, simulate
from hapticlab.environment import Environment, Wall
from hapticlab.errors import ParameterError
from hapticlab.operator import ForceOperator
from hapticlab.signals import Hold

ACCEPTING = [name for name, cls in REGISTRY.items()
             if "passivity_control" in {f.name for f in dataclasses.fields(cls.Params)}]


def test_the_registry_has_architectures_that_accept_it():
    assert len(ACCEPTING) >= 7


@pytest.mark.parametrize("name", ACCEPTING)
def test_passivity_control_acts_or_is_refused(name):
    """On the thesis device (with its force sensor) pressed into a 1e6 N/m wall, far past
    the stiffest any architecture renders at 1 kHz (about 1e4-1e5 N/m: README's design
    criteria), the observer sees the wall give energy out: with the controller on, its
    damping acts and the run differs. Or the architecture refuses the option, naming it."""
    cls = REGISTRY[name]
    device = get_preset("kth-ballscrew")
    env = Environment((Wall(0.0, 1.0, 1.0e6),))
    try:
        on = cls(cls.Params(passivity_control=True), device, env, 1e-3)
    except ParameterError as err:
        assert "passivity_control = True is not allowed" in str(err)
        assert name in str(err)
        return
    off = cls(cls.Params(passivity_control=False), device, env, 1e-3)
    push = ForceOperator(Hold(20.0))
    sim = Simulation(duration=1.0, initial_position=1e-4)
    runs = {c is on: simulate(device, c, push, sim) for c in (off, on)}
    assert np.any(runs[True]["controller.passivity_damping_Ns_per_m"] > 0.0)
    assert np.all(runs[False]["controller.passivity_damping_Ns_per_m"] == 0.0)
    assert np.max(np.abs(runs[True]["duty_commanded"] - runs[False]["duty_commanded"])) > 1e-3


@pytest.mark.parametrize("name", ["adaptive-compensated-impedance",
                                  "disturbance-observer-impedance"])
def test_the_refusal_reaches_a_scenario_as_one_clear_line(name):
    from hapticlab.scenario import scenario_from_dict

    with pytest.raises(ParameterError, match=r"^controller\.passivity_control = True is not "
                                             r"allowed for " + name):
        scenario_from_dict({"controller": {"architecture": name, "passivity_control": True},
                            "simulation": {"duration": 0.01}})
