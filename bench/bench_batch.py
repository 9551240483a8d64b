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
(``time.process_time``, every thread of the process) and least wall time: the 1-DoF batch
on numba's threads (its ``prange`` on every core: its CPU time undercounted, the output
says why; its workers left 0.25 s to stop spinning before the next timing) and on one,
the like-for-like figure the ratio is taken to; then each
contender's parts: its set-ups (checks, tables, stacking: all before its compiled call),
its compiled call (the 1-DoF batch's ``prange``, the route's
:func:`hapticlab.engine.articulated_batch.run_setups_positions`) and the rest; a warning
where the machine's load average is above 0.5.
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

    from hapticlab.engine import one_dof_route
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
    import numba

    from hapticlab.engine import batch as one_dof_batch

    # each contender's parts, CPU: its set-ups (checks, tables, stacking: everything
    # before its compiled call), the compiled call, and the rest (naming the result)
    names = ("set-ups", "compiled", "rest")
    contenders = ("one_dof", "one_dof_1", "route")
    titles = {"one_dof": f"1-DoF batch ({numba.get_num_threads()} threads)",
              "one_dof_1": "1-DoF batch (1 thread)", "route": "route"}
    parts = {who: dict.fromkeys(names, 0.0) for who in contenders}
    mark, current = [0.0], ["route"]
    patched = [(one_dof_batch, "_run_batch"), (one_dof_route, "run_setups"),
               (one_dof_route, "run_setups_positions")]
    originals = [getattr(module, name) for module, name in patched]

    def timed(function):
        def call(*args, **kwargs):
            t0 = time.process_time()
            parts[current[0]]["set-ups"] += t0 - mark[0]
            out = function(*args, **kwargs)
            mark[0] = time.process_time()
            parts[current[0]]["compiled"] += mark[0] - t0
            return out
        return call

    for (module, name), function in zip(patched, originals, strict=True):
        setattr(module, name, timed(function))
    cases = {}
    for label, ctrls in (("one device", one), ("eight devices", eight)):
        a = simulate_batch(ctrls, sc.operator, sim).position_m
        b = one_dof_route.simulate_batch_on_tick(ctrls, sc.operator, sim).position_m
        worst = float(np.max(np.abs(a - b)))
        assert worst <= 1e-12, worst
        cases[label] = (ctrls, worst)
    load = os.getloadavg()[0]
    threads = numba.get_num_threads()
    print(f"eight 3 s runs of examples/wall.toml, {rounds} interleaved rounds, least of "
          f"rounds, {os.cpu_count()} cores (CPU: every thread's time), load average "
          f"{load:.2f} at the start")
    if load > 0.5:
        print(f"  warning: the machine is not idle (load {load:.2f}): CPU times of a shared "
              "machine grow with its load; compare ratios, rerun idle for the figures")
    if threads > 1:
        print(f"  warning: the {threads}-thread 1-DoF batch's CPU time is not a valid "
              "measurement of its work: a worker thread's time is counted only up to its "
              "last scheduler tick (its least of rounds the most undercounted) and its "
              "spinning after the loop is counted too; the ratio is taken to the 1-thread "
              "batch (each contender timed after the workers have slept)")
    runners = {"one_dof": simulate_batch, "one_dof_1": simulate_batch,
               "route": one_dof_route.simulate_batch_on_tick}
    for label, (ctrls, worst) in cases.items():
        least = {k: [np.inf, np.inf] for k in contenders}
        least_parts = {who: dict.fromkeys(names, np.inf) for who in contenders}
        for _ in range(rounds):
            for name in contenders:
                numba.set_num_threads(1 if name == "one_dof_1" else threads)
                current[0] = name
                parts[name].update(dict.fromkeys(names, 0.0))
                w0, c0 = time.perf_counter(), time.process_time()
                mark[0] = c0
                runners[name](ctrls, sc.operator, sim)
                cpu, wall = time.process_time() - c0, time.perf_counter() - w0
                parts[name]["rest"] = time.process_time() - mark[0]
                least[name] = [min(least[name][0], cpu), min(least[name][1], wall)]
                least_parts[name] = {k: min(v, parts[name][k])
                                     for k, v in least_parts[name].items()}
                if name == "one_dof" and threads > 1:
                    # the prange's worker threads spin on after the loop (OpenMP's wait):
                    # let them sleep before the next contender's timing, which would
                    # count their spinning as its CPU time
                    time.sleep(0.25)
        numba.set_num_threads(threads)
        (c1, w1), (c2, w2) = least["one_dof_1"], least["route"]
        print(f"  {label:13s}: route {1e3 * c2:6.2f} ms CPU against the 1-thread 1-DoF batch's "
              f"{1e3 * c1:6.2f}: ratio CPU {c2 / c1:5.2f} (wall {w2 / w1:5.2f}); "
              f"max |dx| {worst:.1g} m")
        for who in contenders:
            p, (c, w) = least_parts[who], least[who]
            print(f"  {'':13s}  {titles[who]:25s} {1e3 * c:6.2f} ms CPU {1e3 * w:6.2f} ms wall;"
                  f" parts (CPU, least of rounds): set-ups {1e3 * p['set-ups']:5.2f} ms, "
                  f"compiled call {1e3 * p['compiled']:5.2f} ms, the rest "
                  f"{1e3 * p['rest']:5.2f} ms")
    for (module, name), function in zip(patched, originals, strict=True):
        setattr(module, name, function)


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
