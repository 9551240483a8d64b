"""Naming one run's logs: the 1-DoF route's (:func:`hapticlab.engine.one_dof_route._named`)
against the 1-DoF engine's (:func:`hapticlab.engine.simulate.result_from_logs`), each right
after its own run, as ``simulate_on_tick`` and ``simulate`` call them.

Scenario: examples/wall.toml as it is (the thesis device, its PI current loop and walls,
its sine hand), for ``--durations`` s (60 s: bench/bench_engine.py's case; 1 s: a run
whose set-up and naming weigh most, as sweeps and tests make). Each round, for each
duration, the two contenders in turn (their order alternating round by round): a fresh
run (the 1-DoF loop on fresh ``loop_inputs``; the route's set-up and ``setup.run()``, fresh
logs), then the naming alone, timed in CPU time (``time.process_time``). What the naming
costs beyond views of the logs is the arrays it makes: each fresh 60,001-entry array is
0.11-0.27 ms of a minute's run (first-touch page faults: 480 kB is below numpy's
huge-page size).

Printed: each contender's least and median CPU time (ms) over ``--rounds`` rounds and the
route's ratio to the 1-DoF naming. Run: ``python bench/bench_route_naming.py [--rounds
15] [--durations 60 1]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from hapticlab.engine.one_dof_route import _named, one_dof_setup
from hapticlab.engine.simulate import loop_inputs, result_from_logs
from hapticlab.engine.tick import run_loop
from hapticlab.scenario import load_scenario

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "wall.toml"


def one_dof_naming(sc, controller, sim) -> float:
    """A 1-DoF run, then its naming's CPU time (s)."""
    inputs = loop_inputs(sc.device, controller, sc.operator, sim)
    z_end = run_loop(*inputs.arguments())
    logs = (inputs.log_state, inputs.log_meas, inputs.log_out, inputs.log_drive)
    t0 = time.process_time()
    result_from_logs(sc.device, controller, sc.operator, sim, logs, inputs.setup.delay, z_end)
    return time.process_time() - t0


def route_naming(sc, controller, sim, named=_named) -> float:
    """A run on the n-joint tick, then its naming's CPU time (s)."""
    setup = one_dof_setup(sc.device, controller, sc.operator, sim)
    logs = setup.run()
    t0 = time.process_time()
    named(sc.device, controller, sc.operator, sim, setup, logs)
    return time.process_time() - t0


CONTENDERS = {"one_dof": one_dof_naming, "route": route_naming}


def main(rounds: int, durations: list[float], contenders=None) -> dict:
    contenders = contenders or CONTENDERS
    sc = load_scenario(EXAMPLE)
    controller = sc.controller()
    out = {}
    for duration in durations:
        sim = dataclasses.replace(sc.simulation, duration=duration)
        for run in contenders.values():  # warm-up: compiles, first runs
            run(sc, controller, sim)
        times = {name: [] for name in contenders}
        names = list(contenders)
        for r in range(rounds):
            for name in (names if r % 2 == 0 else names[::-1]):
                times[name].append(contenders[name](sc, controller, sim))
        base = "one_dof"
        print(f"wall.toml, {duration:g} s ({int(round(duration / sc.period)) + 1} ticks), "
              f"{rounds} rounds, CPU ms:")
        for name, ts in times.items():
            least, median = 1e3 * min(ts), 1e3 * float(np.median(ts))
            ratio = "" if name == base else (
                f"  x{least / (1e3 * min(times[base])):.2f} least, "
                f"x{median / (1e3 * float(np.median(times[base]))):.2f} median")
            print(f"  {name:>10}: least {least:7.3f}  median {median:7.3f}{ratio}")
        out[duration] = times
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--durations", type=float, nargs="+", default=[60.0, 1.0])
    args = parser.parse_args()
    main(args.rounds, args.durations)
