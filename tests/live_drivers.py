"""Drivers that misbehave on purpose, for the live loop's safety tests.

They are loaded in the haptic loop's own process through the ``python:MODULE:CLASS``
device URL (tests/ is put on its PYTHONPATH by the tests), and each wraps the real
simulated device, so the loop runs exactly as with ``--device sim`` until the fault.
"""

from __future__ import annotations

import math

from hapticlab.runtime.driver import RAW_FORCE
from hapticlab.runtime.drivers import DRIVERS, DeviceURL
from hapticlab.runtime.drivers.sim import SimDriver

FAULT_TICK = 300  # the tick from which each driver misbehaves


def _sim(scenario, period) -> SimDriver:
    return DRIVERS["sim"](DeviceURL("sim", "sim"), scenario, period)


class NanForceDriver(SimDriver):
    """The force sensor reads NaN from FAULT_TICK on."""

    def __init__(self, url, scenario, period):
        inner = _sim(scenario, period)
        super().__init__(inner.sim, inner.delay)

    def read(self, raw):
        super().read(raw)
        if self.sim.tick >= FAULT_TICK:
            raw[RAW_FORCE] = math.nan
        return True


class SilentDriver(SimDriver):
    """No fresh readings from FAULT_TICK on (a cable pulled); the plant still runs."""

    def __init__(self, url, scenario, period):
        inner = _sim(scenario, period)
        super().__init__(inner.sim, inner.delay)

    def read(self, raw):
        if self.sim.tick >= FAULT_TICK:
            return False
        return super().read(raw)


class SkippingDriver(SimDriver):
    """A reading every other tick only (a lossy link); the plant runs every tick."""

    def __init__(self, url, scenario, period):
        inner = _sim(scenario, period)
        super().__init__(inner.sim, inner.delay)

    def read(self, raw):
        if self.sim.tick % 2:
            return False
        return super().read(raw)
