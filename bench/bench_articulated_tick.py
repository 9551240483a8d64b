"""The n-joint run: the compiled loop (engine/articulated_tick.py) against the Python
loop it replaced (tests/articulated_reference.py), on a 10 s PHANToM plane run
(examples/phantom_plane.toml, 1 kHz, 10 sub-steps).

Prints, for each integrator asked (default: rk4 and split), the wall-clock and CPU
seconds of the compiled run (best of ``--repeats``, compile excluded: a warm-up run
first), its ratio to real time, and the Python loop's wall time and the compiled loop's
speed-up over it. The Python loop is timed over ``--python-seconds`` of simulated time
(default 2 s; the ratio is per simulated second, so it does not depend on the length);
``--python-seconds 10`` times it over the whole run. The two runs' largest TCP
difference over the stretch both ran is printed beside, as a check that they ran the
same thing. Then MuJoCo stepping a 3-link arm of the PHANToM's masses, inertias,
lengths, rotors, friction and stops (bench/bench_ndof.py's model) the same 100,000 steps
of 0.1 ms with its RK4, in a C loop (``mujoco.rollout``), in the same process, and the
ratio. Then where the split scheme's time goes (``--methods`` with split): its plant
alone, replaying the run's duties and hand torques through ``run_open_loop`` (the same
trajectory, checked), at 10 sub-steps and at 1, which gives a sub-step's cost and a
period's fixed cost; the rest of the tick (sensors, kinematics, law, logs) is the whole
run less the plant, and the run's set-up is a 1-tick run. The share of periods that start
with every joint at rest is printed beside: the split scheme tests those first for a
device held still by its friction (``articulated_plant._held_period``, one evaluation of
``g(q)`` and the currents' exact ZOH), and this run is at rest on most of its ticks once
the TCP has settled on the plane; a moving device pays the full scheme (its plant alone:
``bench/bench_ndof.py``'s sine duty, printed by ``bench/bench_engine.py``).

Where the full split period's time went (perf of the plant replayed, each sample mapped to
its compiled function by the functions' addresses; commit f7471c3, load ~5, 3.74 us a tick
at 10 sub-steps): ``_split_period``'s own code 1.73 us (its fixed part ~1.28, its sub-step
loop ~0.45), ``_events`` 1.73 us (10 calls of ~0.17 us), the PHANToM's fused dynamics
with its sines and cosines 0.19 us (4 calls), the step's calls 0.08. Within the two, no
instruction holds more than 3.5% of the samples: the cost is spread over the generic-n
code (every vector a row of ``work`` through run-time strides, values through memory,
2.5 KB stack frames, a dozen array arguments a call). Tried and dropped, no gain measured:
an ``L D L^T`` factorisation without square roots (4.0 against 3.8 us, alternated).

Issue 20's speed gate is the CPU ratio to real time of the whole run: at least 1,000x,
1 us a tick. Run::

    PYTHONPATH=src:tests python bench/bench_articulated_tick.py [--methods rk4 split]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from articulated_reference import reference_run  # noqa: E402

from hapticlab.engine import articulated_plant as ap  # noqa: E402
from hapticlab.mechanism.base import dynamics_kernel  # noqa: E402
from hapticlab.scenario import load_scenario  # noqa: E402

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "phantom_plane.toml"


def timed(fn, repeats):
    """Best wall and CPU seconds of ``repeats`` calls, and the last result."""
    best_wall = best_cpu = float("inf")
    result = None
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        result = fn()
        best_wall = min(best_wall, time.perf_counter() - w)
        best_cpu = min(best_cpu, time.process_time() - c)
    return best_wall, best_cpu, result


def plant_breakdown(scenario, result, repeats):
    """The split plant alone on ``result``'s trajectory: CPU seconds at the scenario's
    sub-steps and at 1, the largest joint-angle difference from the run, and the
    set-up's CPU seconds (a 1-tick run)."""
    dev = scenario.device
    mech = dev.mechanism
    n = dev.dof
    axes = "xyz"[:mech.task_dim]
    duty = np.stack([result[f"joint.{j}.duty"] for j in range(n)], axis=1)
    q = np.stack([result[f"joint.{j}.position_rad"] for j in range(n)], axis=1)
    hand = np.stack([result[f"hand_force_N.{a}"] for a in axes], axis=1)
    tau = np.array([mech.jacobian(qk).T @ f for qk, f in zip(q, hand, strict=True)])
    z0 = np.array([q[0], [result[f"joint.{j}.velocity_rad_per_s"][0] for j in range(n)],
                   [result[f"joint.{j}.current_A"][0] for j in range(n)]])
    joints, limits = ap.device_joint_table(dev), ap.coupled_limit_table(dev)
    kernel, p = dynamics_kernel(mech), mech.parameters()
    duty, tau = np.ascontiguousarray(duty), np.ascontiguousarray(tau)
    log = np.zeros((duty.shape[0] + 1, 3, n))
    drive = np.zeros((duty.shape[0], len(ap.DRIVE_ROWS), n))
    seconds = {}
    for n_sub in (scenario.substeps, 1):
        def once(n_sub=n_sub):
            ap.run_open_loop(ap.METHOD_SPLIT, kernel, p, joints, limits, n_sub,
                             scenario.period, z0.copy(), duty, tau, log, drive)
        once()
        if n_sub == scenario.substeps:
            dq = float(np.max(np.abs(log[:-1, ap.Z_Q, :] - q)))
        seconds[n_sub] = timed(once, repeats)[1]
    one_tick = dataclasses.replace(scenario, duration=scenario.period)
    one_tick.run()
    # the periods that start with every joint at rest: the split scheme's held-period
    # test (articulated_plant._held_period) runs first on them
    at_rest = float(np.mean(np.all(log[:-1, ap.Z_V, :] == 0.0, axis=1)))
    return seconds[scenario.substeps], seconds[1], dq, timed(one_tick.run, repeats)[1], at_rest


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--python-seconds", type=float, default=2.0)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--methods", nargs="+", default=["rk4", "split"])
    parser.add_argument("--no-mujoco", dest="mujoco", action="store_false",
                        help="skip MuJoCo's run")
    args = parser.parse_args(argv)
    base = dataclasses.replace(load_scenario(EXAMPLE), duration=args.seconds)
    print(f"10 s PHANToM plane run: {args.seconds:g} s simulated, period "
          f"{base.period * 1e3:g} ms, {base.substeps} sub-steps")
    print(f"{'method':>6} {'compiled wall':>14} {'CPU':>8} {'x real time (wall, CPU)':>24} "
          f"{'python wall/s':>14} {'speed-up':>9} {'max |dx| (m)':>13}")
    cpus, results = {}, {}
    for method in args.methods:
        scenario = dataclasses.replace(base, method=method)
        scenario.run()  # compile and warm up
        wall, cpu, result = timed(scenario.run, args.repeats)
        short = args.python_seconds
        w0 = time.perf_counter()
        ref = reference_run(scenario.device, scenario.law, scenario.hand, short,
                            scenario.period, scenario.substeps, scenario.initial_joint_angles,
                            scenario.held_start, method)
        py_wall = (time.perf_counter() - w0) / short
        rows = len(ref["time_s"])
        dx = max(float(np.max(np.abs(result[f"tcp_position_m.{a}"][:rows]
                                     - ref[f"tcp_position_m.{a}"]))) for a in "xyz")
        per_second = wall / args.seconds
        cpus[method] = wall, cpu
        results[method] = scenario, result
        print(f"{method:>6} {wall * 1e3:>11.1f} ms {cpu * 1e3:>5.1f} ms "
              f"{args.seconds / wall:>11,.0f}x {args.seconds / cpu:>11,.0f}x "
              f"{py_wall:>12.2f} s {py_wall / per_second:>8.0f}x {dx:>13.1e}")
    if args.mujoco:
        from bench_ndof import CPU_SECONDS, mujoco_seconds

        n_steps = int(round(args.seconds / base.period)) * base.substeps
        roll, _loop = mujoco_seconds(base.device.mechanism, base.device, "RK4", n_steps,
                                     repeats=args.repeats)
        roll_cpu = CPU_SECONDS["mujoco", "RK4"]
        print(f"MuJoCo RK4, {n_steps:,} steps (C loop, rollout; plant only, no sensors or "
              f"law): wall {roll * 1e3:.1f} ms, CPU {roll_cpu * 1e3:.1f} ms "
              f"({args.seconds / roll_cpu:,.0f}x real time, CPU)")
        for method, (wall, cpu) in cpus.items():
            print(f"  hapticlab {method} whole tick / MuJoCo RK4 plant: wall {wall / roll:.3f}, "
                  f"CPU {cpu / roll_cpu:.3f} (below 1: hapticlab is faster)")
    if "split" in results:
        scenario, result = results["split"]
        plant, plant_one, dq, setup, at_rest = plant_breakdown(scenario, result, args.repeats)
        ticks = len(result["time_s"])
        sub = scenario.substeps
        whole = cpus["split"][1]
        per_sub = (plant - plant_one) / (ticks * (sub - 1))
        print(f"split, where the time goes (CPU, us a tick; {ticks:,} ticks; the plant "
              f"replayed on the run's trajectory, max |dq| {dq:.1e} rad):")
        print(f"  whole tick {whole / ticks * 1e6:.2f} = plant {plant / ticks * 1e6:.2f} "
              f"(a period's fixed cost {(plant_one / ticks - per_sub) * 1e6:.2f}, "
              f"{sub} sub-steps of {per_sub * 1e6:.3f}) + the rest of the tick "
              f"{(whole - plant - setup) / ticks * 1e6:.2f} + the run's set-up "
              f"{setup / ticks * 1e6:.2f} ({setup * 1e3:.1f} ms once)")
        print(f"  the periods that start at rest (the split scheme's held-period test; "
              f"the rest run the full scheme): {at_rest:.1%}")
        print(f"  the gate's budget: {args.seconds / 1000.0 / ticks * 1e6:.2f} us a tick")
    for method, (_wall, cpu) in cpus.items():
        ratio = args.seconds / cpu
        print(f"gate ({method}: the whole run at least 1,000x real time, CPU): "
              f"{ratio:,.0f}x, {'met' if ratio >= 1000.0 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
