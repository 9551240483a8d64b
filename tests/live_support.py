"""Helpers for tests of live runs (nothing expected comes from here)."""

import time


def wait_for_tick(run, tick, timeout=60.0):
    """The first snapshot of ``run`` at ``tick`` or later (AssertionError after ``timeout``)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        snap = run.snapshot()
        if snap is not None and snap["tick"] >= tick:
            return snap
        time.sleep(0.005)
    raise AssertionError(f"tick {tick} not reached")
