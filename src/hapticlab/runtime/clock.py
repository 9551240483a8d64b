"""Waiting for the next tick: the clock of the haptic loop.

``time.sleep`` on a general-purpose kernel wakes 50-1000 us late, which at
1 kHz is a large share of the period; spinning on ``time.perf_counter_ns``
wakes within a microsecond or two but holds a core. :func:`wait_until`
offers both and a hybrid (sleep until ``spin_ns`` before the deadline, then
spin); ``bench/bench_rt.py`` measures each. The haptic loop spins by default,
in its own process pinned to its own core: on this project's virtual machine
a sleeping core wakes up to a millisecond late, a spinning one within
microseconds. Spinning holds the core, and on the real-time scheduler the
kernel throttles a task that never sleeps for 50 ms each second, so a
spinning loop stays on the normal scheduler (docs/runtime.md).
"""

from __future__ import annotations

import time

WAIT_MODES = ("spin", "hybrid", "sleep")
_now = time.perf_counter_ns


def wait_until(deadline_ns: int, mode: str = "spin", spin_ns: int = 200_000) -> int:
    """Return at or after ``deadline_ns`` (``time.perf_counter_ns`` units); the time then."""
    now = _now()
    if mode == "sleep":
        if deadline_ns > now:
            time.sleep((deadline_ns - now) * 1e-9)
        return _now()
    if mode == "hybrid" and deadline_ns - now > spin_ns:
        time.sleep((deadline_ns - now - spin_ns) * 1e-9)
        now = _now()
    while now < deadline_ns:
        now = _now()
    return now
