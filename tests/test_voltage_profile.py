"""The excitation controller plays its table and then holds the last value (its
module docstring), read one tick at a time from Python."""

from __future__ import annotations

import numpy as np
import pytest

from hapticlab.controllers import VoltageProfile, VoltageProfileParams
from hapticlab.device import get_preset
from hapticlab.device.sensors import TIME
from hapticlab.environment import Environment
from hapticlab.signals import Ramp

T = 1e-3


@pytest.mark.parametrize("t", [0.0, 0.05, 0.1, 0.1 + T, 0.1 + 2 * T, 0.5, 10.0])
def test_the_table_is_played_then_its_last_value_held(t):
    """A duty ramp of 1 per second tabulated for 0.1 s: ``duty(t) = min(t, 0.1)``."""
    ctrl = VoltageProfile(VoltageProfileParams(profile=Ramp(0.0, 1.0), duration=0.1),
                          get_preset("kth-ballscrew"), Environment(()), T)
    meas = ctrl.new_measurement()
    meas[TIME] = t
    out = ctrl.step(ctrl.initial_state(), meas)
    assert out[0] == pytest.approx(min(t, 0.1), abs=1e-12)
    assert np.isfinite(out[0])
