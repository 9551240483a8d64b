"""A lock-step harness: the real loop's tick (:class:`hapticlab.runtime.loop.LoopCore`)
against a driver stepped by hand, with the clock given, no process and no real time.

It runs the same code as a live run: the :class:`LiveRun` made here maps the same
shared memory, the core publishes the same rows, and the run's own ``_drain`` and
``_statistics`` read them, so that summaries and warnings are tested too. Nothing
expected comes from here.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hapticlab.runtime.drivers import DeviceURL, make_driver
from hapticlab.runtime.live import LiveRun
from hapticlab.runtime.loop import LoopCore
from hapticlab.runtime.safety import SafetyLimits


class LockStep:
    """``scenario`` run tick by tick; ``step(late_s)`` starts the next tick ``late_s``
    after its deadline."""

    def __init__(self, scenario, rate_hz=None, safety: SafetyLimits | None = None,
                 driver=None, capacity: int = 8192, **live) -> None:
        self.run = LiveRun(scenario, device="sim", rate_hz=rate_hz, safety=safety,
                           cpu=None, capacity=capacity, keep=True, **live)
        self.run._attach()
        self.driver = driver if driver is not None else self.sim_driver()
        self.driver.open()
        self.now_ns = 0
        self.core = LoopCore(self.run.loop_config(), self.driver, self.run.views,
                             clock=lambda: self.now_ns)
        self.core.warm()
        self.core.begin(0)
        self._block = np.empty((capacity, self.run.layout.size))

    def sim_driver(self):
        return make_driver(DeviceURL("sim", "sim"), self.run.scenario_live, self.run.period)

    @property
    def period(self) -> float:
        return self.run.period

    def step(self, late_s: float = 0.0, n: int = 1) -> None:
        """Run ``n`` ticks; the first starts ``late_s`` (s) after its deadline."""
        for j in range(n):
            self.now_ns = self.core.deadline + (int(round(late_s * 1e9)) if j == 0 else 0)
            self.core.tick(self.now_ns)

    def step_after(self, gap_s: float, n: int = 1) -> None:
        """Run ``n`` ticks, each starting ``gap_s`` (s) after the previous one's start."""
        for _ in range(n):
            self.now_ns = self.core.previous + int(round(gap_s * 1e9))
            self.core.tick(self.now_ns)

    def drain(self) -> dict[str, np.ndarray]:
        """Every row so far, by column (the run's own consumer code reads them)."""
        self.run._drain(self._block)
        self.run._collect_faults()
        return self.run.rows()

    def summary(self) -> dict:
        self.drain()
        return self.run._statistics(final=False)

    def close(self) -> None:
        self.run.shared.unlink()


def with_wall(scenario, stiffness: float, index: int = 0):
    """``scenario`` with object ``index``'s stiffness changed."""
    objects = list(scenario.environment.objects)
    objects[index] = dataclasses.replace(objects[index], stiffness=stiffness)
    return dataclasses.replace(scenario, environment=dataclasses.replace(
        scenario.environment, objects=tuple(objects)))
