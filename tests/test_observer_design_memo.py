"""The disturbance observer's packed parameters are designed once per (parameters,
device, period) and shared (``controllers.disturbance_observer._packed_observer``): each
distinct triple gets the design made afresh for it, in any order, and no controller can
write into the shared array."""

import dataclasses

import numpy as np
import pytest

from hapticlab.controllers import REGISTRY
from hapticlab.controllers.disturbance_observer import _packed_observer
from hapticlab.device import get_preset
from hapticlab.environment import Environment

DOB = REGISTRY["disturbance-observer-impedance"]


def test_every_triple_gets_its_own_design_whatever_came_before():
    base = DOB.Params()
    thesis = get_preset("kth-ballscrew")
    # another motor: its winding's resistance enters the current loop's design
    devices = [thesis, dataclasses.replace(thesis, motor=dataclasses.replace(
        thesis.motor, resistance=2.0 * thesis.motor.resistance))]
    params = [base, dataclasses.replace(base, current_loop=not base.current_loop)]
    triples = [(p, d, T) for p in params for d in devices for T in (1e-3, 5e-4)]
    fresh = [_packed_observer.__wrapped__(*t)[0] for t in triples]
    assert len({a.tobytes() for a in fresh}) == len(triples)  # each field tells them apart
    for t, want in zip(triples + triples[::-1], fresh + fresh[::-1], strict=True):
        ctrl = DOB(t[0], t[1], Environment.thesis_walls(), t[2])
        assert np.array_equal(ctrl.packed, want)
        assert ctrl.design == _packed_observer.__wrapped__(*t)[1]


def test_the_shared_array_is_read_only_and_each_controller_has_its_own_copy():
    ctrl = DOB(DOB.Params(), get_preset("kth-ballscrew"), Environment.thesis_walls(), 1e-3)
    shared, _ = _packed_observer(ctrl.params, ctrl.device, ctrl.period)
    with pytest.raises(ValueError):
        shared[0] = 1.0
    assert not np.shares_memory(ctrl.packed, shared)
