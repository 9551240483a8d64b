"""Engine speed, every figure a ratio of the limit, all measured in one process.

Scenario: the thesis device (kth-ballscrew), the PI current loop, the thesis's
walls and a sine-moving hand (examples/wall.toml), 60 s of device time: a copy
of the file with its ``duration`` set to that, in a temporary folder.

The limit (bench/bench_limit.py): a hand-written exact-ZOH loop of the same
closed loop, one numba loop over precomputed matrices. Read against it, in
rounds that interleave them (so that a machine's load falls on all alike),
median over the rounds:

* ``load_scenario(path).run()``, the call a user makes: read and check the
  file, make the controller (once: ``Scenario.controller``), then
  ``simulate()`` (checks, discretization, the hand's force at every sub-step
  boundary, the loop, the result's signals), without the actuator's work
  (``port_work`` is off unless a scenario asks);
* ``scenario.run()`` again on a scenario already loaded;
* the same with ``[simulation] port_work = true`` (the exact integral of the
  actuator's work, ``actuator_work_J``);
* ``simulate()`` on the loaded scenario's parts (since issue 20's switch, the n-joint
  tick at n = 1: ``engine.one_dof_route.simulate_on_tick``), cold (the run before was of
  another device) and warm (the run before was this one: the route takes its memo of the
  last set-up, ``engine.one_dof_route._LAST``), beside ``simulate_one_dof_loop()``, the
  same run on the 1-DoF loop that ``simulate()`` ran before (issue 20: the 1-DoF figures
  beside today's), and their ratios;
* the compiled loop alone (``engine.tick.run_loop`` on inputs built once).

Also: the 7 x 7 and 14 x 14 matrix exponentials of a run with OpenBLAS's
threads and capped at one (``hapticlab._blas``); a scipy.integrate.solve_ivp
loop of the same plant (the same plant equations written out again as an ODE
right-hand side, integrated by RK45 from tick to tick with the duty held, the
sensors and the controller called from Python each tick, as one would write it
by hand; slow, so it runs a shorter stretch, and the trajectories are compared
over it); and the cost of one controller tick called from Python (what a live
real-time loop pays), against the 50 us budget of a 1-4 kHz loop.

n joints (issue 20; bench/bench_ndof.py): the PHANToM Premium 1.5 preset's plant
alone (:func:`hapticlab.engine.articulated_plant.run_open_loop`: its three drives,
Cavusoglu's mechanism through its fused dynamics kernel, friction, stops and the
parallelogram's coupled limits on, a small sine duty per joint, no sensors or
controller), 10 s at 1 kHz with 10 sub-steps, by the split scheme (4 mechanism
evaluations a tick) and RK4 (40), beside MuJoCo stepping a 3-link arm of the same
masses, inertias, lengths and reflected rotors (its ``armature``) the same 100,000
steps of 0.1 ms with its RK4 and its Euler integrators, in a C loop
(``mujoco.rollout``) and from a Python loop of ``mj_step``, in the same process: wall
and CPU (``time.process_time``) seconds, x real time, and the ratios hapticlab /
MuJoCo; then the error-vs-cost table of the integrators (RK4, ETD4, ETD2, split at 1
to 20 sub-steps): the time of the 10 s run, the PHANToM's free swing (windings open)
against DOP853 at rtol 1e-12 over 2 s, its largest joint error as a share of the
travel and its energy drift as a share of the swing's potential energy, and the
driven plant's errors (a run that diverges is flagged, not given a figure). Then issue
20's speed gate (bench/bench_articulated_tick.py): the whole 10 s PHANToM plane run
(examples/phantom_plane.toml: sensors, law, hand, plane, logs and plant) by the split
scheme, its CPU ratio to real time against the gate's 1,000x, beside MuJoCo's RK4
stepping the same mechanism the same 100,000 steps, and where the tick's time goes.
``--ndof-only`` runs this part alone.

Run: ``python bench/bench_engine.py`` (add ``--quick`` for a short check).
"""

from __future__ import annotations

import argparse
import re
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_limit import limit_run
from scipy.integrate import solve_ivp

from hapticlab.device.friction import dry_friction_level
from hapticlab.device.sensors import SENSOR_STATE_SIZE, condition, pack_sensors, transduce
from hapticlab.engine import Simulation, simulate
from hapticlab.engine.simulate import loop_inputs, simulate_one_dof_loop
from hapticlab.engine.tick import run_loop
from hapticlab.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


def engine_run(scenario, duration):
    sim = Simulation(duration=duration, substeps=scenario.simulation.substeps)
    return simulate(scenario.device, scenario.controller(), scenario.operator, sim)


def scenario_copy(folder: Path, duration: float, port_work: bool | None = None) -> Path:
    """examples/wall.toml with ``duration`` (s), and ``port_work`` where it is given (else
    the default), written to ``folder``."""
    text = (ROOT / "examples" / "wall.toml").read_text()
    line = f"duration = {duration!r}"
    if port_work is not None:
        line += f"\nport_work = {str(port_work).lower()}"
    text, n = re.subn(r"(?m)^duration = .*$", line, text)
    if n != 1:
        raise SystemExit("bench_engine: examples/wall.toml has no single [simulation] duration")
    path = folder / f"wall_{duration:g}s_{port_work}.toml"
    path.write_text(text)
    return path


def interleaved(scenario, duration, rounds):
    """Median wall-clock seconds of each contender over ``rounds`` interleaved rounds."""
    with tempfile.TemporaryDirectory() as folder:
        path = scenario_copy(Path(folder), duration)
        loaded = load_scenario(path)
        with_work = load_scenario(scenario_copy(Path(folder), duration, port_work=True))
        inputs = loop_inputs(loaded.device, loaded.controller(), loaded.operator,
                             loaded.simulation)
        parts = (loaded.device, loaded.controller(), loaded.operator, loaded.simulation)
        contenders = {
            "limit": lambda: limit_run(scenario, duration),
            "user": lambda: load_scenario(path).run(),
            "run": loaded.run,
            "run_work": with_work.run,
            # cold: the run before (run_work) was of another device, so the route's memo
            # of its last set-up (engine.one_dof_route._LAST) holds nothing of this run
            "simulate": lambda: simulate(*parts),
            # warm: the run before was this very one, whose set-up's parts it takes
            "simulate_warm": lambda: simulate(*parts),
            "one_dof": lambda: simulate_one_dof_loop(*parts),
            "loop": lambda: run_loop(*inputs.arguments()),
        }
        for run in contenders.values():  # compile, or load the caches, outside the timing
            run()
        times = {name: [] for name in contenders}
        for _ in range(rounds):
            for name, run in contenders.items():
                t0 = time.perf_counter()
                run()
                times[name].append(time.perf_counter() - t0)
    return {name: float(np.median(t)) for name, t in times.items()}


def expm_cost(repeats=200):
    """Median seconds of the run's two matrix exponentials, BLAS threads free and capped."""
    from scipy.linalg import expm

    from hapticlab._blas import one_blas_thread

    rng = np.random.default_rng(0)
    out = {}
    for size in (7, 14):
        a = rng.standard_normal((size, size)) * 0.1
        for label in ("free", "capped"):
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                if label == "capped":
                    with one_blas_thread():
                        expm(a)
                else:
                    expm(a)
                times.append(time.perf_counter() - t0)
            out[size, label] = (float(np.median(times)), float(np.max(times)))
    return out


def solve_ivp_run(scenario, duration):
    """The baseline described in the module docstring; returns (t, x, v, i)."""
    dev, op = scenario.device, scenario.operator
    ctrl = scenario.controller()
    period = ctrl.period
    m, b, kf = dev.mass, dev.damping, dev.force_per_current
    R, L, emf = dev.motor.resistance, dev.motor.inductance, dev.emf_per_velocity
    imax, supply, grav = dev.motor.max_current, dev.amplifier.supply_voltage, dev.gravity_force
    fr = dev.friction
    kh, bh = op.stiffness, op.damping

    def rhs(t, z, u_cmd):
        x, v, i = z
        u = u_cmd
        if abs(i) >= imax and (u - R * i - emf * v) * i > 0:
            u = R * i + emf * v  # the amplifier's current limit
        # dry friction, regularized for a smooth solver (v_eps = 1e-5 m/s)
        dry = dry_friction_level(fr.coulomb_friction, fr.static_friction,
                                 fr.stribeck_velocity, v) * np.tanh(v / 1e-5)
        f_hand_ref = float(op.reference_force(np.array([t]))[0])
        dv = (kf * i - b * v - kh * x - bh * v + f_hand_ref + grav - dry) / m
        di = (u - R * i - emf * v) / L
        return [v, dv, di]

    n = int(round(duration / period))
    sens_p = pack_sensors(dev.encoder, dev.current_sensor, dev.force_sensor, dev.ratio, period)
    sens_s = np.zeros(SENSOR_STATE_SIZE)
    raw, meas = np.zeros(3), ctrl.new_measurement()
    state, out = ctrl.initial_state(), np.zeros(ctrl.output_size)
    z = np.array([scenario.simulation.initial_position, 0.0, 0.0])
    log = np.zeros((n, 3))
    for k in range(n):
        t = k * period
        log[k] = z
        hand = float(op.reference_force(np.array([t]))[0]) - kh * z[0] - bh * z[1]
        transduce(sens_p, z[0], z[2], hand, 0.0, 0.0, raw)
        condition(sens_p, sens_s, t, raw, meas)
        ctrl.step(state, meas, out)
        u = float(np.clip(out[0], -1.0, 1.0)) * supply
        sol = solve_ivp(rhs, (t, t + period), z, args=(u,), method="RK45",
                        rtol=1e-8, atol=[1e-11, 1e-9, 1e-8])
        z = sol.y[:, -1]
    return np.arange(n) * period, log[:, 0], log[:, 1], log[:, 2]


def controller_tick_cost(scenario, calls=100_000):
    ctrl = scenario.controller()
    state, meas, out = ctrl.initial_state(), ctrl.new_measurement(), np.zeros(ctrl.output_size)
    meas[1] = 0.026  # inside the upper wall: the full law runs
    ctrl.step(state, meas, out)
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(calls):
            ctrl.step(state, meas, out)
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="shorter runs")
    parser.add_argument("--rounds", type=int, default=None,
                        help="interleaved rounds (default 11, 5 with --quick)")
    parser.add_argument("--ndof-only", action="store_true",
                        help="only the n-joint part (the PHANToM beside MuJoCo)")
    args = parser.parse_args()
    if args.ndof_only:
        ndof_figures()
        return
    scenario = load_scenario(ROOT / "examples" / "wall.toml")
    duration = 10.0 if args.quick else 60.0
    baseline_duration = 1.0 if args.quick else 3.0

    rounds = args.rounds or (5 if args.quick else 11)
    wall = interleaved(scenario, duration, rounds)
    limit = wall["limit"]
    blas = expm_cost()

    t0 = time.perf_counter()
    t, x_ivp, v_ivp, i_ivp = solve_ivp_run(scenario, baseline_duration)
    ivp_wall = time.perf_counter() - t0
    ivp_rate = baseline_duration / ivp_wall

    res = engine_run(scenario, baseline_duration)
    dx = np.max(np.abs(res["position_m"] - x_ivp))
    di = np.max(np.abs(res["current_A"] - i_ivp))
    x_range = np.max(np.abs(x_ivp))
    i_range = np.max(np.abs(i_ivp))

    tick = controller_tick_cost(scenario)
    print(f"scenario: examples/wall.toml ({scenario.device.name}, "
          f"{scenario.architecture.name}), period {scenario.period * 1e3:g} ms, "
          f"{scenario.simulation.substeps} sub-steps")
    print(f"{duration:g} s simulated, median of {rounds} interleaved rounds; x real time, "
          "and the time as a multiple of the limit's:")
    names = {"limit": "limit (bench_limit.py)", "user": "load_scenario(path).run()",
             "run": "scenario.run(), loaded once", "run_work": "  with port_work = true",
             "simulate": "simulate() (n-joint tick), cold",
             "simulate_warm": "  again, warm (the memo)",
             "one_dof": "simulate_one_dof_loop() (1-DoF)",
             "loop": "compiled loop alone (run_loop)"}
    for name, label in names.items():
        print(f"  {label:32s} {wall[name] * 1e3:8.2f} ms  {duration / wall[name]:8,.0f} x real "
              f"time  {wall[name] / limit:5.2f} x the limit")
    for name, how in (("simulate", "cold (a first run, another device)"),
                      ("simulate_warm", "warm (the run before was the same)")):
        switch = wall[name] / wall["one_dof"]
        print(f"  simulate() on the n-joint tick, {how}, is {switch:.2f} x the 1-DoF loop's "
              "whole call (medians): " + ("within" if switch <= 1.05 else "NOT within")
              + " issue 20's rule (the 1-DoF speed drops by at most 5%)")
    for size in (7, 14):
        (free, free_max), (capped, capped_max) = blas[size, "free"], blas[size, "capped"]
        print(f"expm {size:2d} x {size:<2d}: BLAS threads free {free * 1e6:8.1f} us (max "
              f"{free_max * 1e6:8.1f}), capped at one {capped * 1e6:6.1f} us (max "
              f"{capped_max * 1e6:8.1f}): {free / capped:6.1f} x")
    print(f"solve_ivp : {baseline_duration:g} s simulated in {ivp_wall:.2f} s"
          f" -> {ivp_rate:,.1f} x real time")
    print(f"ratio     : scenario.run() is {duration / wall['run'] / ivp_rate:,.0f} x faster "
          "than solve_ivp")
    print(f"agreement over {baseline_duration:g} s: max |dx| = {dx:.3g} m "
          f"({dx / x_range:.2e} of max |x| = {x_range:.3g} m), max |di| = {di:.3g} A "
          f"({di / i_range:.2e} of max |i|)")
    print(f"controller tick from Python: {tick * 1e6:.2f} us "
          f"({tick / 50e-6:.1%} of a 50 us budget)")

    ndof_figures()


def ndof_figures() -> None:
    """The n-joint part: the PHANToM's plant alone beside MuJoCo, the integrators'
    error-vs-cost table (bench/bench_ndof.py), then issue 20's speed gate, the whole
    10 s PHANToM plane run by the split scheme beside MuJoCo stepping the same
    mechanism the same 100,000 steps, and where its tick goes
    (bench/bench_articulated_tick.py)."""
    import bench_articulated_tick
    from bench_ndof import ndof_section

    ndof_section()
    print()
    bench_articulated_tick.main(["--methods", "split", "--python-seconds", "0.2"])


if __name__ == "__main__":
    main()
