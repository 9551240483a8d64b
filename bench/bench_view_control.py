"""Benchmark: what one slider change costs the view's server, against what it once cost.

A live run on ``sim`` (tests/view_support.py's scene: kth-ballscrew, the current-loop
impedance law, one wall at 20 mm, a held hand), and a
:class:`hapticlab.view.sources.LiveSource` of it, in this process. Each round moves the
wall's stiffness one slider step (1 % up) through ``LiveSource.control`` (what the
server runs on its one asyncio thread for a page's ``set`` message: the new scene made
and judged by the stability guard, its ramp checked, the change posted), timed two ways,
alternating:

- ``now``: the change alone;
- ``before``: the change, then every slider's stable range searched around the new
  scene (``run.tunables()``), which the source did at each change until the
  validation was split from the bounds (2026-12): the server answered nothing,
  /state included, until both were done.

Printed: wall time per change (median, max, ms) for each, and ``before / now``. The
server's thread is blocked for the whole of each figure: a page sending 10 changes a
second (its throttle) gets no frame for that long. Nothing is asserted.

Run: ``python bench/bench_view_control.py`` (``--rounds N``, default 10 of each).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from hapticlab.runtime.live import LiveRun  # noqa: E402
from hapticlab.runtime.safety import SafetyLimits  # noqa: E402
from hapticlab.scenario import scenario_from_dict  # noqa: E402
from hapticlab.view.sources import LiveSource  # noqa: E402

TARGET = "environment.0.stiffness"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=10)
    args = ap.parse_args()
    from view_support import scenario_toml

    here = Path("/tmp") / "bench_view_control"
    here.mkdir(exist_ok=True)
    scenario = scenario_from_dict(tomllib.loads(scenario_toml(here / "scene.toml")
                                                .read_text()))
    run = LiveRun(scenario, device="sim", safety=SafetyLimits(max_missed=1_000_000),
                  wait="sleep")
    source = LiveSource(run)
    times = {"now": [], "before": []}
    with run:
        value = run.controller.environment.objects[0].stiffness
        for _ in range(args.rounds):
            for kind in ("now", "before"):
                value *= 1.01
                t0 = time.perf_counter()
                reply = source.control({"type": "set", "target": TARGET, "value": value})
                if kind == "before":
                    run.tunables()
                times[kind].append(time.perf_counter() - t0)
                assert reply["ok"], reply
                time.sleep(0.6)  # the 0.5 s ramp done before the next change
        run.stop()
    for kind, ts in times.items():
        print(f"{kind:>7}: median {1e3 * statistics.median(ts):8.1f} ms, "
              f"max {1e3 * max(ts):8.1f} ms a change ({len(ts)} changes)")
    print(f"before / now (medians): "
          f"{statistics.median(times['before']) / statistics.median(times['now']):.0f}x")


if __name__ == "__main__":
    main()
