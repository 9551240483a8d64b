"""Batch engine against the single-run engine, the same 10,000 wall runs, same process.

Each run: the thesis device (kth-ballscrew), the PI current loop, one wall of
stiffness K and damping B (a 100 x 100 grid), a constant 50 N push, 2 s at
1 kHz with 10 plant sub-steps. The single-run engine runs them one at a time
(``simulate``, its Python set-up included, as a user's loop would); the
batch engine runs them along its batch axis on every core. Controllers are
built once, outside both timings. Positions must agree exactly.

Run: ``python bench/bench_batch.py`` (``--runs N`` for fewer).

``--route``: the 1-DoF batch against the same runs on the n-joint tick
(:func:`hapticlab.engine.one_dof_route.simulate_batch_on_tick`), the case issue 20's
"one tick" asks to be within 5% of: eight 3 s runs of examples/wall.toml (its sine hand
into its two walls) on one device (the file's, ``one device``: the sweeps' case, one
plant model for all) and on eight (each with its own motor damping, ``eight devices``),
``--rounds`` interleaved rounds, each contender's least CPU time
(``time.process_time``, every thread of the process: the 1-DoF batch's ``prange`` runs
on every core) and least wall time, then the route's parts: its set-ups (checks and
tables) and its compiled call
(:func:`hapticlab.engine.articulated_batch.run_setups_positions`).
Positions must agree within 1e-12 m.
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


def route_case(rounds: int) -> None:
    """The ``--route`` case (the module's docstring)."""
    import tomllib
    from pathlib import Path

    from hapticlab.engine import articulated_batch, one_dof_route
    from hapticlab.scenario import scenario_from_dict

    root = Path(__file__).resolve().parent.parent
    with open(root / "examples" / "wall.toml", "rb") as f:
        data = tomllib.load(f)
    data["simulation"]["duration"] = 3.0
    sc = scenario_from_dict(data, base_dir=root / "examples")
    sim = sc.simulation
    delay = sc.controller().delay
    one = [sc.controller() for _ in range(8)]
    devices = [sc.device.with_overrides({"motor_damping": 1e-3 * (1 + r)}) for r in range(8)]
    eight = [sc.architecture(sc.controller_params, d, sc.environment, sc.period, delay)
             for d in devices]
    parts = {"set-ups": 0.0, "compiled": 0.0}
    originals = {name: getattr(articulated_batch, name)
                 for name in ("run_setups", "run_setups_positions")}

    def timed(name):
        def call(setups, **kwargs):
            parts["set-ups"] += time.process_time() - start[0]
            t0 = time.process_time()
            out = originals[name](setups, **kwargs)
            parts["compiled"] += time.process_time() - t0
            return out
        return call

    start = [0.0]
    for name in originals:
        setattr(one_dof_route, name, timed(name))
    cases = {}
    for label, ctrls in (("one device", one), ("eight devices", eight)):
        a = simulate_batch(ctrls, sc.operator, sim).position_m
        b = one_dof_route.simulate_batch_on_tick(ctrls, sc.operator, sim).position_m
        worst = float(np.max(np.abs(a - b)))
        assert worst <= 1e-12, worst
        cases[label] = (ctrls, worst)
    print(f"eight 3 s runs of examples/wall.toml, {rounds} interleaved rounds, least of "
          f"rounds, {os.cpu_count()} cores (CPU: every thread's time)")
    for label, (ctrls, worst) in cases.items():
        least = {k: [np.inf, np.inf] for k in ("one_dof", "route")}
        least_parts = dict.fromkeys(parts, np.inf)
        for _ in range(rounds):
            for name, run in (("one_dof", simulate_batch),
                              ("route", one_dof_route.simulate_batch_on_tick)):
                parts.update(dict.fromkeys(parts, 0.0))
                w0, c0 = time.perf_counter(), time.process_time()
                start[0] = c0
                run(ctrls, sc.operator, sim)
                cpu, wall = time.process_time() - c0, time.perf_counter() - w0
                least[name] = [min(least[name][0], cpu), min(least[name][1], wall)]
                if name == "route":
                    least_parts = {k: min(v, parts[k]) for k, v in least_parts.items()}
        (c1, w1), (c2, w2) = least["one_dof"], least["route"]
        print(f"  {label:13s}: 1-DoF batch {1e3 * c1:6.2f} ms CPU {1e3 * w1:6.2f} ms wall; "
              f"route {1e3 * c2:6.2f} ms CPU {1e3 * w2:6.2f} ms wall; ratio CPU "
              f"{c2 / c1:5.2f} wall {w2 / w1:5.2f}; the route's set-ups "
              f"{1e3 * least_parts['set-ups']:5.2f} ms, compiled call "
              f"{1e3 * least_parts['compiled']:5.2f} ms (CPU); max |dx| {worst:.1g} m")
    for name, function in originals.items():
        setattr(one_dof_route, name, function)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=10_000)
    parser.add_argument("--route", action="store_true",
                        help="the 1-DoF batch against its runs on the n-joint tick")
    parser.add_argument("--rounds", type=int, default=15, help="--route's rounds")
    args = parser.parse_args()
    if args.route:
        route_case(args.rounds)
        return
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
