"""Batch engine against the single-run engine, the same 10,000 wall runs, same process.

Each run: the thesis device (kth-ballscrew), the PI current loop, one wall of
stiffness K and damping B (a 100 x 100 grid), a constant 50 N push, 2 s at
1 kHz with 10 plant sub-steps. The single-run engine runs them one at a time
(``simulate``, its Python set-up included, as a user's loop would); the
batch engine runs them along its batch axis on every core. Controllers are
built once, outside both timings. Positions must agree exactly.

Run: ``python bench/bench_batch.py`` (``--runs N`` for fewer).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from hapticlab.controllers import CurrentLoopImpedance, CurrentLoopParams
from hapticlab.device import get_preset
from hapticlab.engine import Simulation, simulate
from hapticlab.engine.batch import simulate_batch
from hapticlab.environment import Environment, Wall
from hapticlab.operator import ForceOperator
from hapticlab.signals import Hold


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=10_000)
    args = parser.parse_args()
    side = int(round(np.sqrt(args.runs)))
    device = get_preset("kth-ballscrew")
    op, sim = ForceOperator(Hold(50.0)), Simulation(duration=2.0, port_work=False)
    params = CurrentLoopParams()
    t0 = time.perf_counter()
    ctrls = [CurrentLoopImpedance(params, device,
                                  Environment((Wall(0.0, 1.0, float(k), float(b)),)), 1e-3)
             for k in np.logspace(4, 7, side) for b in np.linspace(0.0, 5e4, side)]
    build = time.perf_counter() - t0

    simulate_batch(ctrls[:4], op, sim)  # compile (or load the cache) outside the timing
    simulate(device, ctrls[0], op, sim)
    t0 = time.perf_counter()
    batch = simulate_batch(ctrls, op, sim)
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    worst = 0.0
    for r, ctrl in enumerate(ctrls):
        single = simulate(device, ctrl, op, sim)["position_m"]
        worst = max(worst, float(np.max(np.abs(single - batch.position_m[r]))))
    t_single = time.perf_counter() - t0
    n = len(ctrls)
    print(f"{n} wall runs of 2 s (kth-ballscrew, current-loop-impedance, 1 kHz, 10 sub-steps)"
          f" on {os.cpu_count()} cores; controllers built in {build:.2f} s")
    print(f"batch engine : {t_batch:6.2f} s  ({t_batch / n * 1e3:.3f} ms a run)")
    print(f"one at a time: {t_single:6.2f} s  ({t_single / n * 1e3:.3f} ms a run)")
    print(f"ratio        : batch is {t_single / t_batch:.1f} x faster; "
          f"largest position difference {worst:.1e} m")


if __name__ == "__main__":
    main()
