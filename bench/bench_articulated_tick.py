"""The n-joint run: the compiled loop (engine/articulated_tick.py) against the Python
loop it replaced (tests/articulated_reference.py), on two 10 s PHANToM runs at 1 kHz with
10 sub-steps: the plane run (examples/phantom_plane.toml) and the moving run, the same
with the hand's anchor moving along x (a 10 mm, 1 Hz sine, :func:`moving_scenario`), so
that the joints move on nearly every tick.

Prints, for each run and each integrator asked (default: rk4 and split), the least
wall-clock and the least and median CPU seconds of the compiled run over ``--repeats``
rounds (compile excluded: a warm-up run first; the runs interleaved round by round), its
ratio to real time, and the share of its ticks that start with every joint at rest: the
split scheme tests those first for a device held still by its friction
(``articulated_plant._held_period``, one evaluation of ``g(q)`` and the currents' exact
ZOH); the plane run is at rest on ~99% of its ticks once the TCP has settled on the
plane, the moving run on ~3% (near the sine's turns), so it pays the full scheme. Then
the Python loop's wall time on the plane run over ``--python-seconds`` of simulated time
(default 2 s; the ratio is per simulated second) and the compiled loop's speed-up over
it, with the two runs' largest TCP difference over the stretch both ran, as a check that
they ran the same thing. Then MuJoCo stepping a 3-link arm of the PHANToM's masses,
inertias, lengths, rotors, friction and stops (bench/bench_ndof.py's model) the same
100,000 steps of 0.1 ms with its RK4, in a C loop (``mujoco.rollout``), in the same
process, and the ratios. Then where the split scheme's time goes, per run: its plant
alone, replaying the run's duties and hand torques through ``run_open_loop`` (the same
trajectory, checked), at 10 sub-steps and at 1, which gives a sub-step's cost and a
period's fixed cost; the rest of the tick (sensors, kinematics, law, logs) is the whole
run less the plant, and the run's set-up is a 1-tick run (those lines subtract times
taken at different moments: flagged as no valid measurement on a loaded machine). Then the
moving run's tick parts outside the plant, each alone in a compiled loop through the run's
own function handles (:func:`tick_parts`: the law's kernel, the kinematics fused and as
three kernels, the joint sensors, the planes' force). Then
the split period alone, the general code against the 3-joint variant
(``articulated_plant._split_period_n3``, n fixed at compile time), replaying the moving
run's inputs with every period the full scheme, interleaved in this process, and whether
the two give the same states to the bit. The load average before and
after is checked: a machine that was not idle is said in words (and in ``--json``'s
``warnings``).

Where the full split period's time went (perf of the plant replayed, each sample mapped to
its compiled function by the functions' addresses; commit f7471c3, load ~5, 3.74 us a tick
at 10 sub-steps): ``_split_period``'s own code 1.73 us (its fixed part ~1.28, its sub-step
loop ~0.45), ``_events`` 1.73 us (10 calls of ~0.17 us), the PHANToM's fused dynamics
with its sines and cosines 0.19 us (4 calls), the step's calls 0.08. Within the two, no
instruction holds more than 3.5% of the samples: the cost is spread over the generic-n
code (every vector a row of ``work`` through run-time strides, values through memory,
2.5 KB stack frames, a dozen array arguments a call). Tried and dropped, no gain measured:
an ``L D L^T`` factorisation without square roots (4.0 against 3.8 us, alternated).

Since then (tranche 8): the split period and its events are compiled for n = 3 with the
number of joints a compile-time constant (``articulated_plant._specialised``; the same
results, to the bit), which took the moving run from ~5.0 to ~2.9 us a tick, and the
run's signals are views of the logs, not copies (``articulated_run.result_from_logs``;
0.13 us a tick). Measured by this bench (load ~3.5 on 2 cores, least of 5, interleaved):
the full split period 3.96 us (general n) against 1.94 us (n = 3), the same states.

Tranche 9: the tick calls the PHANToM's fused kinematics (``f``, ``J``, ``g`` in one call)
once at ``q`` and once at ``q_m`` in place of five kernel calls (the same numbers to the bit):
interleaved in one process with the three kernels (load ~4 on 2 cores, least of 9), the
plane run 8.51 -> 7.42 ms, the moving run 30.70 -> 28.89 ms. The moving tick's parts
outside the plant, each alone in a compiled loop through the tick's first-class function
types (load ~8, least of 9, us a tick): the law's kernel (open-loop impedance, gravity
compensation) 0.17, the fused kinematics twice 0.10 (five calls of the three kernels 0.23),
the three joints' sensors 0.03, the planes' force 0.004; the rest of the "rest of the
tick" (~0.3 us of ~0.6 at load ~4) is the tick's own loops and log stores and the plant's
call through its address. The plant is ~2.0 us of the ~2.7 us moving tick (0.67 us a
period's fixed cost, 10 sub-steps of 0.13): 1,000x moving needs the plant itself under
~0.6 us.

Tranche 10: the step's 3-joint split period is written out in locals
(``articulated_plant._split_period_3``: the same operations in the same order, the same
states to the bit, checked here). Measured by this bench, the moving run's periods replayed
(every period the full scheme), interleaved, least of 9, load 3.2-3.4 on 2 cores: general n
4.81 us, the n = 3 variant 2.29, in locals 1.45; the same replay at 1 and 10 sub-steps
(load ~1.9): a sub-step 0.109 -> 0.059 us, a period's fixed part 1.06 -> 0.80 us. The whole
runs, the same call (not interleaved with the old code): plane 1,144x, moving 427x real
time (CPU least; before, 1,336x and 342x at load 0.9-2.4). On this shared machine the same
replay measured 1.45-2.65 us a period within minutes: compare only figures interleaved in
one process.

Issue 20's speed gate is the CPU ratio to real time of the whole run: at least 1,000x,
1 us a tick. Run::

    PYTHONPATH=src:tests python bench/bench_articulated_tick.py [--methods rk4 split]
        [--cases plane moving] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from articulated_reference import reference_run  # noqa: E402

from hapticlab.engine import articulated_plant as ap  # noqa: E402
from hapticlab.mechanism.base import dynamics_kernel  # noqa: E402
from hapticlab.scenario import load_scenario  # noqa: E402
from hapticlab.signals import Sine  # noqa: E402

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "phantom_plane.toml"
#: the moving run's anchor along x: a sine of this amplitude (m) and frequency (Hz)
MOVING_ANCHOR = (0.01, 1.0)
#: the runs: the plane run as the example gives it (held still by friction on most
#: ticks), and the moving run (:func:`moving_scenario`)
CASES = ("plane", "moving")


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


def moving_scenario(base):
    """``base`` (examples/phantom_plane.toml) with the hand's anchor moving along x, a
    10 mm, 1 Hz sine about the TCP's start (:data:`MOVING_ANCHOR`): the spring of 200
    N/m drags the TCP along the plane, so the joints move on every tick but near the
    sine's turns, and the split scheme runs its full period (not the held one)."""
    amplitude_m, frequency_hz = MOVING_ANCHOR
    x0 = base.hand.anchor[0]
    anchor = (Sine(amplitude=amplitude_m, frequency=frequency_hz, offset=x0),
              *base.hand.anchor[1:])
    return dataclasses.replace(base, hand=dataclasses.replace(base.hand, anchor=anchor))


def at_rest_share(result, n):
    """The share of the run's ticks that start with every joint at rest (``qd = 0``
    exactly): the periods the split scheme tests first for a device held by its
    friction (``articulated_plant._held_period``)."""
    v = np.stack([result[f"joint.{j}.velocity_rad_per_s"] for j in range(n)], axis=1)
    return float(np.mean(np.all(v == 0.0, axis=1)))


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


def _replay_loop():
    """A compiled loop of split periods through ``split`` (the general
    ``articulated_plant._split_period`` or the 3-joint ``_split_period_n3``), each period
    set up as ``articulated_plant._period`` sets it (the duty's voltages, the drive
    zeroed) but without the held test: every period the full split scheme. Compiled here
    on first use (not cached: a bench's own)."""
    import numba as nb

    from hapticlab.device.amplifier import duty_to_voltage

    W_U0, WS, J_SUPPLY = ap.W_U0, ap.WORK_SIZE, ap.J_SUPPLY
    W_QS, W_VS, W_C, W_G = ap.W_QS, ap.W_VS, ap.W_C, ap.W_G
    n_coef, n_drive = len(ap.COEF_FIELDS), len(ap.DRIVE_ROWS)

    @nb.njit
    def replay(split, kernels, p, joints, limits, n_sub, period, z, duty, tau, log):
        n = z.shape[1]
        coef = np.empty((n, n_coef))
        ap.electrical_coefficients(joints, period / n_sub, coef)
        M = np.empty((n, n))
        work = np.zeros((WS + n, n))
        drive = np.zeros((n_drive, n))
        for k in range(duty.shape[0]):
            for j in range(n):
                for r in range(n_drive):
                    drive[r, j] = 0.0
                work[W_U0, j] = duty_to_voltage(duty[k, j], joints[j, J_SUPPLY])[0]
            split(kernels, p, joints, limits, coef, n_sub, period, z, tau[k], M, work, drive,
                  work[W_QS], work[W_VS], work[W_C], work[W_G], work[WS:WS + n])
            for r in range(3):
                for j in range(n):
                    log[k, r, j] = z[r, j]
    return replay


def variant_comparison(scenario, result, repeats):
    """The split period, the general code against the 3-joint variant (n a compile-time
    constant), replaying ``result``'s duties and hand torques, interleaved round by round
    in this process: CPU seconds a period (least, median) of each, and whether their
    state logs are the same to the bit."""
    dev = scenario.device
    mech, n = dev.mechanism, dev.dof
    duty = np.ascontiguousarray(np.stack([result[f"joint.{j}.duty"] for j in range(n)], 1))
    q = np.stack([result[f"joint.{j}.position_rad"] for j in range(n)], axis=1)
    hand = np.stack([result[f"hand_force_N.{a}"] for a in "xyz"[:mech.task_dim]], axis=1)
    tau = np.ascontiguousarray([mech.jacobian(qk).T @ f for qk, f in zip(q, hand, strict=True)])
    z0 = np.array([q[0], [result[f"joint.{j}.velocity_rad_per_s"][0] for j in range(n)],
                   [result[f"joint.{j}.current_A"][0] for j in range(n)]])
    joints, limits = ap.device_joint_table(dev), ap.coupled_limit_table(dev)
    args = ((dynamics_kernel(mech),), mech.parameters(), joints, limits, scenario.substeps,
            scenario.period)
    replay = _replay_loop()
    variants = {"general n": ap._split_period, "n = 3": ap._split_period_n3,
                "n = 3 in locals": ap._split_period_3}
    logs = {name: np.zeros((duty.shape[0], 3, n)) for name in variants}
    seconds = {name: [] for name in variants}
    for round_ in range(repeats + 1):  # round 0 compiles
        for name, split in variants.items():
            c = time.process_time()
            replay(split, *args, z0.copy(), duty, tau, logs[name])
            if round_:
                seconds[name].append(time.process_time() - c)
    first, *others = logs.values()
    same = all(np.array_equal(first, other) for other in others)
    return {name: (min(v) / duty.shape[0], float(np.median(v)) / duty.shape[0])
            for name, v in seconds.items()}, same


def _parts_loops():
    """The tick's parts outside the plant, each in a compiled loop of one call a tick (not
    cached: a bench's own), each returning a sum of what it wrote so that LLVM cannot drop
    the work as unread."""
    import numba as nb

    from hapticlab.device.sensors import MEASUREMENT_SIZE, RAW_SIZE, condition, transduce
    from hapticlab.environment.plane import planes_force_into

    @nb.njit
    def law_loop(law, ctrl_p, ctrl_s, env, meas, out, ticks):
        acc = 0.0
        for k in range(ticks):
            meas[0] = k * 1e-3
            law(ctrl_p, ctrl_s, env, meas, out)
            acc += out[0]
        return acc

    @nb.njit
    def kinematics_loop(kinematics, forward, jacobian, gravity, p, q, fused, task):
        n = q.shape[1]
        x, J, g, qk = np.zeros(task), np.zeros((task, n)), np.zeros(n), np.zeros(n)
        acc = 0.0
        for k in range(q.shape[0]):
            for j in range(n):
                qk[j] = q[k, j]
            if fused:  # the tick's two calls: at q and at q_m
                kinematics(p, qk, x, J, g)
                kinematics(p, qk, x, J, g)
            else:  # its five calls of the three kernels
                forward(p, qk, x)
                jacobian(p, qk, J)
                forward(p, qk, x)
                jacobian(p, qk, J)
                gravity(p, qk, g)
            acc += x[0] + J[0, 0] + g[n - 1]
        return acc

    @nb.njit
    def sensors_loop(sens_p, sens_s, q, i, noise):
        raw, one = np.zeros(RAW_SIZE), np.zeros(MEASUREMENT_SIZE)
        acc = 0.0
        for k in range(q.shape[0]):
            for j in range(q.shape[1]):
                transduce(sens_p[j], q[k, j], i[k, j], 0.0, noise[k, j], 0.0, raw)
                condition(sens_p[j], sens_s[j], k * 1e-3, raw, one)
                acc += one[0] + one[1] + one[2]
        return acc

    @nb.njit
    def planes_loop(planes, x, v):
        f = np.zeros(x.shape[1])
        acc = 0.0
        for k in range(x.shape[0]):
            planes_force_into(planes, x[k], v[k], f)
            acc += f[0] + f[x.shape[1] - 1]
        return acc

    return law_loop, kinematics_loop, sensors_loop, planes_loop


def tick_parts(scenario, result, repeats):
    """The tick's parts outside the plant on ``result``'s trajectory, each alone in a
    compiled loop through the tick's own first-class function handles (the set-up's):
    CPU seconds a tick (least, median of ``repeats`` rounds, interleaved). The joint
    sensors only: a device without an F/T sensor (the PHANToM's) has the tick write its
    reading, not compute it."""
    from hapticlab.device.joint_sensors import initial_sensor_state
    from hapticlab.engine.articulated_setup import articulated_setup

    dev = scenario.device
    n, task = dev.dof, dev.mechanism.task_dim
    setup = articulated_setup(dev, scenario.law, scenario.hand, scenario.duration,
                              scenario.period, scenario.substeps,
                              scenario.initial_joint_angles, scenario.held_start,
                              scenario.method)
    _dyn, gravity, forward, jacobian, law, _step, kinematics = setup.functions
    axes = "xyz"[:task]
    q = np.ascontiguousarray(np.stack([result[f"joint.{j}.position_rad"] for j in range(n)], 1))
    i = np.ascontiguousarray(np.stack([result[f"joint.{j}.current_A"] for j in range(n)], 1))
    x = np.ascontiguousarray(np.stack([result[f"tcp_position_m.{a}"] for a in axes], 1))
    v = np.ascontiguousarray(np.stack([result[f"tcp_velocity_m_per_s.{a}"] for a in axes], 1))
    law_loop, kinematics_loop, sensors_loop, planes_loop = _parts_loops()
    lw = scenario.law
    parts = {
        "law kernel": lambda: law_loop(law, lw.packed, setup.law_state.copy(),
                                       lw.environment_table, lw.new_measurement(),
                                       np.zeros(lw.output.size), q.shape[0]),
        "kinematics, fused (2 calls)": lambda: kinematics_loop(
            kinematics, forward, jacobian, gravity, setup.mech_p, q, True, task),
        "kinematics, 3 kernels (5 calls)": lambda: kinematics_loop(
            kinematics, forward, jacobian, gravity, setup.mech_p, q, False, task),
        "joint sensors": lambda: sensors_loop(setup.sens_p, initial_sensor_state(n), q, i,
                                              setup.noise),
        "planes' force": lambda: planes_loop(setup.planes, x, v),
    }
    if not setup.fused_kinematics:
        del parts["kinematics, fused (2 calls)"]
    seconds = {name: [] for name in parts}
    for round_ in range(repeats + 1):  # round 0 compiles
        for name, fn in parts.items():
            c = time.process_time()
            fn()
            if round_:
                seconds[name].append(time.process_time() - c)
    ticks = q.shape[0]
    return {name: (min(v) / ticks, float(np.median(v)) / ticks) for name, v in seconds.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--python-seconds", type=float, default=2.0,
                        help="the Python loop's simulated seconds (the plane run only; 0: "
                             "not run)")
    parser.add_argument("--repeats", type=int, default=5, help="rounds, each case once a round")
    parser.add_argument("--methods", nargs="+", default=["rk4", "split"])
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--no-mujoco", dest="mujoco", action="store_false",
                        help="skip MuJoCo's run")
    parser.add_argument("--json", type=Path, default=None,
                        help="write the figures and the warnings to this file")
    args = parser.parse_args(argv)
    if args.seconds <= 0.0 or args.repeats < 1 or args.python_seconds < 0.0:
        print(f"bad input: --seconds {args.seconds:g} (> 0), --repeats {args.repeats} (>= 1), "
              f"--python-seconds {args.python_seconds:g} (>= 0)", file=sys.stderr)
        return 2
    load_before = os.getloadavg()[0]
    base = dataclasses.replace(load_scenario(EXAMPLE), duration=args.seconds)
    scenarios = {"plane": base, "moving": moving_scenario(base)}
    print(f"10 s PHANToM runs: {args.seconds:g} s simulated, period "
          f"{base.period * 1e3:g} ms, {base.substeps} sub-steps; plane: "
          f"examples/phantom_plane.toml; moving: its anchor's x a "
          f"{MOVING_ANCHOR[0] * 1e3:g} mm, {MOVING_ANCHOR[1]:g} Hz sine")
    runs = {}
    for case in args.cases:
        for method in args.methods:
            scenario = dataclasses.replace(scenarios[case], method=method)
            result = scenario.run()  # compile and warm up
            runs[case, method] = scenario, result, [], []
    # the rounds interleaved: each case and method once a round, so that a change of the
    # machine's load falls on all of them
    for _ in range(args.repeats):
        for scenario, _result, walls, cpus in runs.values():
            w, c = time.perf_counter(), time.process_time()
            scenario.run()
            walls.append(time.perf_counter() - w)
            cpus.append(time.process_time() - c)
    print(f"{'case':>6} {'method':>6} {'wall least':>11} {'CPU least':>10} {'CPU median':>11} "
          f"{'x real time (CPU least, median)':>32} {'at rest':>8}")
    figures = {}
    no_figures = []  # the cases whose rest of the tick came out negative
    for (case, method), (scenario, result, walls, cpus) in runs.items():
        rest = at_rest_share(result, scenario.device.dof)
        least, median = min(cpus), float(np.median(cpus))
        figures[f"{case}.{method}"] = {
            "wall_least_s": min(walls), "cpu_least_s": least, "cpu_median_s": median,
            "x_real_time_cpu_least": args.seconds / least,
            "x_real_time_cpu_median": args.seconds / median, "at_rest_share": rest}
        print(f"{case:>6} {method:>6} {min(walls) * 1e3:>8.1f} ms {least * 1e3:>7.1f} ms "
              f"{median * 1e3:>8.1f} ms {args.seconds / least:>15,.0f}x "
              f"{args.seconds / median:>14,.0f}x {rest:>8.1%}")
    if args.python_seconds > 0.0 and "plane" in args.cases:
        print(f"the Python loop it replaced (tests/articulated_reference.py), the plane run "
              f"over {args.python_seconds:g} s:")
        for method in args.methods:
            scenario, result, walls, _cpus = runs["plane", method]
            short = args.python_seconds
            w0 = time.perf_counter()
            ref = reference_run(scenario.device, scenario.law, scenario.hand, short,
                                scenario.period, scenario.substeps,
                                scenario.initial_joint_angles, scenario.held_start, method)
            py_wall = (time.perf_counter() - w0) / short
            rows = len(ref["time_s"])
            dx = max(float(np.max(np.abs(result[f"tcp_position_m.{a}"][:rows]
                                         - ref[f"tcp_position_m.{a}"]))) for a in "xyz")
            speed_up = py_wall / (min(walls) / args.seconds)
            print(f"  {method:>6}: {py_wall:.2f} s of wall a simulated second, the compiled "
                  f"loop {speed_up:,.0f}x faster; max |dx| between them {dx:.1e} m")
            figures[f"plane.{method}"].update(python_wall_s_per_s=py_wall, speed_up=speed_up,
                                              max_dx_m=dx)
    roll_cpu = None
    if args.mujoco:
        from bench_ndof import CPU_ROUNDS, mujoco_seconds

        n_steps = int(round(args.seconds / base.period)) * base.substeps
        roll, _loop = mujoco_seconds(base.device.mechanism, base.device, "RK4", n_steps,
                                     repeats=args.repeats)
        rounds = CPU_ROUNDS["mujoco", "RK4"]
        roll_cpu, roll_median = min(rounds), float(np.median(rounds))
        print(f"MuJoCo RK4, {n_steps:,} steps (C loop, rollout; plant only, no sensors or "
              f"law): wall median {roll * 1e3:.1f} ms, CPU least {roll_cpu * 1e3:.1f} ms, "
              f"median {roll_median * 1e3:.1f} ms ({args.seconds / roll_cpu:,.0f}x, "
              f"{args.seconds / roll_median:,.0f}x real time, CPU)")
        figures["mujoco.RK4"] = {"cpu_least_s": roll_cpu, "cpu_median_s": roll_median,
                                 "x_real_time_cpu_least": args.seconds / roll_cpu,
                                 "x_real_time_cpu_median": args.seconds / roll_median}
        for (case, method), (_s, _r, _w, cpus) in runs.items():
            print(f"  hapticlab {case} {method} whole tick / MuJoCo RK4 plant, CPU least: "
                  f"{min(cpus) / roll_cpu:.3f} (below 1: hapticlab is faster)")
    for case in args.cases:
        if "split" not in args.methods:
            break
        scenario, result, _walls, cpus = runs[case, "split"]
        plant, plant_one, dq, setup, at_rest = plant_breakdown(scenario, result, args.repeats)
        ticks = len(result["time_s"])
        sub = scenario.substeps
        whole = min(cpus)
        per_sub = (plant - plant_one) / (ticks * (sub - 1))
        print(f"split, {case}: where the time goes (CPU least, us a tick; {ticks:,} ticks; the "
              f"plant replayed on the run's trajectory, max |dq| {dq:.1e} rad):")
        rest_s = whole - plant - setup
        # a negative rest is no measurement: the replayed plant ran in a slower moment
        rest_text = (f"{rest_s / ticks * 1e6:.2f}" if rest_s >= 0.0 else
                     "NO FIGURE (the plant replayed took longer than the whole run less its "
                     "set-up: the machine's speed changed between them)")
        print(f"  whole tick {whole / ticks * 1e6:.2f} = plant {plant / ticks * 1e6:.2f} "
              f"(a period's fixed cost {(plant_one / ticks - per_sub) * 1e6:.2f}, "
              f"{sub} sub-steps of {per_sub * 1e6:.3f}) + the rest of the tick "
              f"{rest_text} + the run's set-up "
              f"{setup / ticks * 1e6:.2f} ({setup * 1e3:.1f} ms once)")
        print(f"  the periods that start at rest (the held-period test; the rest run the "
              f"full scheme): {at_rest:.1%}")
        figures[f"{case}.split"].update(
            plant_us_per_tick=plant / ticks * 1e6, setup_s=setup,
            rest_of_tick_us=rest_s / ticks * 1e6 if rest_s >= 0.0 else None)
        if rest_s < 0.0:
            no_figures.append(case)
    if "split" in args.methods and "moving" in args.cases:
        scenario, result, _walls, _cpus = runs["moving", "split"]
        print("split, moving: the tick's parts outside the plant, each alone in a compiled "
              "loop through the tick's handles (CPU, us a tick):")
        parts = tick_parts(scenario, result, args.repeats)
        for name, (least, median) in parts.items():
            print(f"  {name:>31}: least {least * 1e6:.3f}, median {median * 1e6:.3f}")
        figures["moving.split"]["parts_us_per_tick"] = {
            name: {"least": least * 1e6, "median": median * 1e6}
            for name, (least, median) in parts.items()}
    if "split" in args.methods and "moving" in args.cases and base.device.dof == 3:
        scenario, result, _walls, _cpus = runs["moving", "split"]
        per_period, same = variant_comparison(scenario, result, args.repeats)
        print("the split period, the general code against the 3-joint variant (n fixed at "
              "compile time) and the 3-joint period in locals (the step's), the moving run's "
              "duties and hand torques replayed, every period the full scheme (no held test), "
              "interleaved (CPU, us a period):")
        for name, (least, median) in per_period.items():
            print(f"  {name:>15}: least {least * 1e6:.2f}, median {median * 1e6:.2f}")
        print(f"  their states the same to the bit: {same}")
        figures["split_period_variants"] = {
            name: {"least_us": least * 1e6, "median_us": median * 1e6}
            for name, (least, median) in per_period.items()} | {"same_to_the_bit": same}
    print(f"the gate's budget: {args.seconds / 1000.0 / (args.seconds / base.period) * 1e6:.2f} "
          f"us a tick")
    for (case, method), (_s, _r, _w, cpus) in runs.items():
        least, median = args.seconds / min(cpus), args.seconds / float(np.median(cpus))
        print(f"gate ({case}, {method}: the whole run at least 1,000x real time, CPU): least "
              f"{least:,.0f}x, median {median:,.0f}x, "
              f"{'met' if least >= 1000.0 else 'NOT met'}")
    load_after = os.getloadavg()[0]
    cores = os.cpu_count() or 1
    warnings = []
    if max(load_before, load_after) > 0.5:
        warnings.append(f"the machine was not idle (load average {load_before:.2f} before, "
                        f"{load_after:.2f} after, {cores} cores): the times are upper bounds "
                        f"of an idle machine's, the ratios lower bounds")
    warnings.append("the where-the-time-goes lines subtract times measured at different "
                    "moments (the whole run, the plant replayed, a 1-tick run): under a "
                    "changing load their differences are not a valid measurement of the "
                    "rest of the tick")
    if max(load_before, load_after) <= 0.5:
        warnings.pop()
    for case in no_figures:
        warnings.append(f"split, {case}: the rest of the tick has no figure (its subtraction "
                        "came out negative: the machine's speed changed between the timings)")
    for w in warnings:
        print(f"warning: {w}")
    if args.json is not None:
        args.json.write_text(json.dumps({"figures": figures, "warnings": warnings,
                                         "load_average": [load_before, load_after],
                                         "cores": cores}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
