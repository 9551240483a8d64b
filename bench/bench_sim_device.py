"""The live simulated device's cost a tick: :meth:`SimDevice.sense` + :meth:`SimDevice.step`,
before and after it moved onto the n-joint plant (issue 20, tranche 8).

*before*: the per-tick path of ``hapticlab.runtime.sim_device.SimDevice`` at 9c9fed8, the
1-DoF plant, written out here statement for statement (:class:`Before`: the block check,
the hand's force ``F_ref - k x - b v``, :func:`hapticlab.device.sensors.transduce` in
metres; then :func:`hapticlab.engine.tick.delay_and_hold` on
:func:`hapticlab.engine.setup.plant_model`). *after*: today's :class:`SimDevice`, on
:mod:`hapticlab.engine.articulated_period` (two compiled calls a tick, the joint in
joint units, the readings back in metres). Both on the same scenario, the same duties (a
sine), in this one process, interleaved round by round; each figure is the least of the
rounds' mean us per tick (the machine may be shared: the least is the one least
disturbed). The live loop's budget is one period, 1 ms at 1 kHz.

Run: ``PYTHONPATH=src python bench/bench_sim_device.py [--ticks N] [--rounds R]
[--json]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from hapticlab.device.sensors import transduce
from hapticlab.engine.tick import P_HAND_B, P_HAND_K, delay_and_hold

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ("wall_fast_current_filter.toml", "push_wall.toml")


class Before:
    """The 9c9fed8 SimDevice's per-tick path (module docstring); no dragged hand."""

    def __init__(self, device, operator, period, substeps, seed, initial_position, delay):
        from hapticlab.engine.setup import NO_WORK, plant_model, sensor_parameters
        from hapticlab.engine.tick import PERIOD_DRIVE_SIZE

        plant = plant_model(device, operator, period, substeps)
        self.phi, self.g0, self.g1, self.plant_p = plant.phi, plant.g0, plant.g1, plant.plant_p
        self.sens_p = sensor_parameters(device, period)
        self.no_work = NO_WORK
        self.period, self.n_sub, self.delay = period, substeps, delay
        self._pending = np.zeros(max(delay, 1))
        self.block = int(round(60.0 / period))
        self.z = np.array([initial_position, 0.0, 0.0])
        self.drive = np.zeros(PERIOD_DRIVE_SIZE)
        self.tick, self._block_start = 0, 0
        self._f_ref = operator.reference_force_on_grid(self.block * substeps + 1,
                                                       period / substeps, 0)
        rng = np.random.default_rng(seed)
        self._noise = rng.standard_normal((self.block, 2))
        self._hand_x = np.zeros(self.block)
        self.hand_request = float("nan")
        self.operator = operator
        self._hand_held = False

    def sense(self, raw):
        if self.tick - self._block_start >= self.block:
            raise RuntimeError("the bench runs within one block")
        k = self.tick - self._block_start
        z = self.z
        if self.hand_request == self.hand_request and self.operator.kind == "hand":
            pass
        elif self._hand_held:
            pass
        self.hand_force_N = (self._f_ref[k * self.n_sub] - self.plant_p[P_HAND_K] * z[0]
                             - self.plant_p[P_HAND_B] * z[1])
        if not self._hand_held:
            self.hand_position = self._hand_x[k]
        transduce(self.sens_p, z[0], z[2], self.hand_force_N, self._noise[k, 0],
                  self._noise[k, 1], raw)

    def step(self, duty):
        if self.tick - self._block_start >= self.block:
            raise RuntimeError("the bench runs within one block")
        k = self.tick - self._block_start
        delay_and_hold(self._pending, self.delay, self.tick, float(duty), self.plant_p,
                       self.phi, self.g0, self.g1, self.no_work, self.n_sub, self.period,
                       self.z, self._f_ref, k * self.n_sub, self.drive)
        self.tick += 1


def _time(device, duties) -> tuple[float, np.ndarray]:
    """Mean us a tick of ``sense`` + ``step`` over ``duties``, and the positions."""
    raw = np.zeros(3)
    x = np.empty(len(duties))
    sense, step, z = device.sense, device.step, device.z
    start = time.perf_counter_ns()
    for k, d in enumerate(duties):
        sense(raw)
        step(d)
        x[k] = z[0]
    return (time.perf_counter_ns() - start) * 1e-3 / len(duties), x


def main(argv=None) -> int:
    from hapticlab.runtime.sim_device import SimDevice
    from hapticlab.scenario import load_scenario

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=20000)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.ticks < 1 or args.rounds < 1:
        print("bench_sim_device: --ticks and --rounds must be at least 1", file=sys.stderr)
        return 2
    out = {"ticks": args.ticks, "rounds": args.rounds, "scenarios": {}, "warnings": [
        "timings from a possibly shared machine: each is the least of the rounds"]}
    for name in SCENARIOS:
        sc = load_scenario(ROOT / "examples" / name)
        sim = sc.simulation
        delay = 0 if sim.delay is None else sim.delay
        duties = 0.3 * np.sin(np.arange(args.ticks) * 2e-3)

        def make(kind, sc=sc, sim=sim, delay=delay):
            cls = Before if kind == "before" else SimDevice
            if cls is Before:
                return Before(sc.device, sc.operator, sc.period, sim.substeps, sim.seed,
                              sim.initial_position, delay)
            return SimDevice(sc.device, sc.operator, sc.period, sim.substeps, sim.seed,
                             sim.initial_position, delay=delay)

        for kind in ("before", "after"):  # compile or load each first, outside the rounds
            _time(make(kind), duties[:10])
        best = {"before": np.inf, "after": np.inf}
        paths = {}
        for _ in range(args.rounds):
            for kind in ("before", "after"):
                us, x = _time(make(kind), duties)
                best[kind] = min(best[kind], us)
                paths[kind] = x
        dx = float(np.max(np.abs(paths["after"] - paths["before"])))
        out["scenarios"][name] = {"before_us_per_tick": best["before"],
                                  "after_us_per_tick": best["after"],
                                  "ratio_after_over_before": best["after"] / best["before"],
                                  "max_position_difference_m": dx}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"SimDevice.sense + step, us a tick (least of {args.rounds} rounds of {args.ticks} "
          "ticks; machine possibly shared)")
    print(f"{'scenario':36s} {'before':>9s} {'after':>9s} {'ratio':>7s} {'max |dx| m':>11s}")
    for name, r in out["scenarios"].items():
        print(f"{name:36s} {r['before_us_per_tick']:9.2f} {r['after_us_per_tick']:9.2f} "
              f"{r['ratio_after_over_before']:7.2f} {r['max_position_difference_m']:11.2e}")
    for w in out["warnings"]:
        print("warning:", w)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
