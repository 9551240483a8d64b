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


class RaisingDriver(SimDriver):
    """The link fails for good at FAULT_TICK: read raises DriverError."""

    def __init__(self, url, scenario, period):
        inner = _sim(scenario, period)
        super().__init__(inner.sim, inner.delay)

    def read(self, raw):
        from hapticlab.runtime.driver import DriverError

        if self.sim.tick >= FAULT_TICK:
            raise DriverError("the board was unplugged")
        return super().read(raw)


class NanOnceDriver(SimDriver):
    """One NaN force reading, at FAULT_TICK only (a glitch, then good data again)."""

    def __init__(self, url, scenario, period):
        inner = _sim(scenario, period)
        super().__init__(inner.sim, inner.delay)

    def read(self, raw):
        super().read(raw)
        if self.sim.tick == FAULT_TICK:
            raw[RAW_FORCE] = math.nan
        return True


class HangingDriver(SimDriver):
    """read never returns from FAULT_TICK on (a driver stuck in a blocking call)."""

    def __init__(self, url, scenario, period):
        inner = _sim(scenario, period)
        super().__init__(inner.sim, inner.delay)

    def read(self, raw):
        import time

        if self.sim.tick >= FAULT_TICK:
            time.sleep(3600)
        return super().read(raw)

    def zero(self):
        """Zeroed: say so in the file the test named (the process ends right after)."""
        import os

        super().zero()
        if self.sim.tick >= FAULT_TICK and os.environ.get("HAPTICLAB_TEST_ZEROED"):
            with open(os.environ["HAPTICLAB_TEST_ZEROED"], "a") as f:
                f.write(f"zeroed at tick {self.sim.tick}\n")


class StampingDriver(SimDriver):
    """The simulated device that writes the monotonic clock (ns, shared by every process
    on the machine) to the file in HAPTICLAB_TEST_ZEROED each time it is zeroed, and
    "running" there once it ticks: a host's death can be timed to the zero force."""

    def __init__(self, url, scenario, period):
        inner = _sim(scenario, period)
        super().__init__(inner.sim, inner.delay)
        import os

        self._path = os.environ.get("HAPTICLAB_TEST_ZEROED")
        self._said = False

    def write(self, duty):
        super().write(duty)
        if not self._said and self._path and self.sim.tick > 10:
            self._said = True
            with open(self._path, "a") as f:
                f.write("running\n")

    def zero(self):
        import time

        super().zero()
        if self._path and self._said:
            with open(self._path, "a") as f:
                f.write(f"{time.monotonic_ns()}\n")
