"""n = 1 through the n-joint tick against the 1-DoF engine: the speed ratio that decides
whether :func:`hapticlab.engine.simulate` may route through the n-joint tick (issue 20:
"1-DoF speed within 5%").

Scenario: bench/bench_engine.py's 1-DoF case, examples/wall.toml (the thesis device, the PI
current loop, the two 1e6 N/m walls), ``DURATION`` s of device time at 1 kHz with 10
sub-steps, with the hand *held* (anchor 30 mm, from a start at 24 mm), and once with
the file's own sine hand, in one process, the contenders interleaved round by round and
the median taken:

* ``one_dof``: the 1-DoF compiled loop alone (:func:`hapticlab.engine.tick.run_loop` on
  inputs built once: bench_engine.py's "loop");
* ``one_dof_sine``: the same with the file's sine hand;
* ``n_joint_exact``: the n-joint compiled tick alone
  (:meth:`hapticlab.engine.articulated_setup.ArticulatedSetup.run` on a set-up built once)
  on ``as_articulated(device)`` with the n-joint law of the same name, the plane of the
  wall, the held hand, the exact method (the set-up's default for the slider);
* ``n_joint_rk4``: the same tick with RK4 (what it cost before the exact method);
* ``n_joint_exact_sine``: ``n_joint_exact`` with the file's sine hand as the task-space
  hand's moving anchor (its table read on the sub-step grid, stride 1: the route's real
  case), against ``one_dof_sine``;
* ``route`` and ``route_sine``: the 1-DoF run itself on the n-joint tick
  (:func:`hapticlab.engine.one_dof_route.one_dof_setup`: the 1-DoF law's own kernel,
  its 1-D walls, the 1-DoF operator as the task-space hand), held and with the sine
  hand, against ``one_dof`` and ``one_dof_sine``: what ``simulate`` would cost routed.

Like for like: each contender runs on inputs made once and writes logs made once (the
1-DoF loop's ``LoopInputs`` holds its logs; the n-joint contenders run
``ArticulatedSetup.run(logs)`` on logs from ``new_logs()``), so neither pays its logs' first
page faults in the timing; and each set-up holds its hand's motion on the sub-step grid
(the 1-DoF ``F_ref``, the n-joint exact method's held torque,
:func:`hapticlab.engine.articulated_setup.held_torque_grid`), made outside the timing.
What the n-joint set-up now makes once that its run once remade (tranche 6): the law's
initial state, the torque grid, the loop's function handles (each a numba conversion
per call before).

Then the law alone, a call: ``law_one_dof`` (the 1-DoF kernel) and ``law_n_joint`` (the
n-joint kernel on the same device), each replaying its own run's measurements, tick by
tick, ``--law-reps`` times through a compiled loop that calls it as the ticks do (a
first-class function of :data:`hapticlab.controllers.base.KERNEL_TYPE`), its state reset
each pass; a kernel that only copies one entry (``law_null``) is timed the same way
and subtracted, so the figure is the law's own cost (ns a call), least of the rounds.

Printed: each contender's median CPU time (``time.process_time``: the process's own
time, which a loaded machine's other processes disturb less than the wall clock) and
its x real time, its ratio to ``one_dof``, and the least time of the rounds with its
ratio (the least is the run the machine disturbed least). The twin runs are also
compared (max |dx| of the TCP), so that the figure is of the same run.

Last, the whole call (issue 20's 5% is of bench/bench_engine.py's whole run, not of the
loop alone): the 1-DoF engine (:func:`one_dof_engine`: its set-up, loop and naming, as
``simulate`` composed them before the one tick) against
:func:`hapticlab.engine.one_dof_route.simulate_on_tick` on wall.toml with its sine hand,
set-up, loop and naming of the signals, warm (the run before of the same device and
operator, whose set-up the route's memo holds: a sweep's next point, ``compare``'s next
architecture) and cold (the memo cleared: a first run, another device), for 60 s
(bench_engine.py's case) and 1 s (a set-up dominated run, as sweeps and tests make),
interleaved, CPU least and median of ``--whole-rounds`` rounds (five times as many at 1
s), each with its ratio to the 1-DoF engine.

Run: ``python bench/bench_exact_n1.py [--duration 10] [--rounds 15] [--law-reps 20]
[--architecture NAME] [--whole-rounds 9]``.
"""

from __future__ import annotations

import argparse
import time
import tomllib
from pathlib import Path

import numba as nb
import numpy as np
from numba import types

from hapticlab.controllers.base import KERNEL_TYPE, MATRIX, READONLY_VECTOR, VECTOR, control_law
from hapticlab.controllers.task_registry import get_task_law
from hapticlab.device.as_articulated import as_articulated
from hapticlab.engine.articulated_setup import articulated_setup
from hapticlab.engine.articulated_tick import _L_FM, _L_IM, _L_QDM, _L_QM
from hapticlab.engine.one_dof_route import one_dof_setup
from hapticlab.engine.simulate import loop_inputs
from hapticlab.engine.tick import run_loop
from hapticlab.environment.plane import Plane, planes_table
from hapticlab.operator import TaskSpaceHand
from hapticlab.params import build
from hapticlab.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parent.parent
HOLD_M, START_M = 0.030, 0.024


def wall_data(duration: float, held: bool, architecture: str | None = None) -> dict:
    """wall.toml for ``duration`` s, the hand held or the file's; with ``architecture``
    that law in the file's place, with its defaults, on the device with an F/T sensor
    (for the laws that need one; both engines then read it)."""
    with open(ROOT / "examples" / "wall.toml", "rb") as f:
        data = tomllib.load(f)
    data["simulation"]["duration"] = duration
    if architecture is not None:
        data["controller"] = {"architecture": architecture}
        data["device"]["force_sensor"] = True
    if held:
        data["operator"]["motion"] = {"type": "hold", "level": HOLD_M}
        data["simulation"]["initial_position"] = START_M
    return data


@control_law
def law_null(p, s, env, meas, out):
    """The replay's own cost: one read, one write."""
    out[0] = meas[0]


@nb.njit(types.void(KERNEL_TYPE, READONLY_VECTOR, VECTOR, VECTOR, MATRIX,
                    types.Array(types.float64, 2, "C"), VECTOR, VECTOR, types.int64))
def replay(law, p, s, s0, env, rows, meas, out, reps):
    """``reps`` passes of ``law`` over the measurements ``rows`` (one a tick), the state
    ``s`` reset to ``s0`` before each."""
    for _ in range(reps):
        for c in range(s.size):
            s[c] = s0[c]
        for k in range(rows.shape[0]):
            for c in range(meas.size):
                meas[c] = rows[k, c]
            law(p, s, env, meas, out)


def n_joint_measurements(law, logs, ratio: float, period: float) -> np.ndarray:
    """The n-joint run's measurement rows, tick by tick, from its joint log (``q_m``,
    ``qd_m``, ``i_m``, ``F_s``) with the slider's kinematics ``x = P q``, ``J = P``,
    ``g = 0`` (a ball-screw joint: f(0) = 0)."""
    layout = law.measurement_layout
    rows = np.zeros((logs.joint.shape[0], layout.size))
    q_m, qd_m = logs.joint[:, _L_QM, 0], logs.joint[:, _L_QDM, 0]
    for name, value in (("time", np.arange(rows.shape[0]) * period),
                        ("joint_position_rad", q_m), ("joint_velocity_rad_per_s", qd_m),
                        ("current_A", logs.joint[:, _L_IM, 0]),
                        ("force_N", logs.task[:, _L_FM, 0]), ("tcp_position_m", ratio * q_m),
                        ("tcp_velocity_m_per_s", ratio * qd_m), ("jacobian", ratio),
                        ("gravity_torque_N_m", 0.0)):
        rows[:, layout.offset(name)] = value
    return rows


def contenders(duration: float, architecture: str | None = None) -> tuple[dict, float, dict]:
    held = scenario_from_dict(wall_data(duration, True, architecture),
                              base_dir=ROOT / "examples")
    sine = scenario_from_dict(wall_data(duration, False, architecture),
                              base_dir=ROOT / "examples")
    one = loop_inputs(held.device, held.controller(), held.operator, held.simulation)
    one_sine = loop_inputs(sine.device, sine.controller(), sine.operator, sine.simulation)
    device = as_articulated(held.device)
    params = dict(wall_data(duration, True, architecture)["controller"])
    cls = get_task_law(params.pop("architecture"))
    planes = [Plane(normal=(-float(w.side),), position=-w.side * w.position,
                    stiffness=w.stiffness, damping=w.damping)
              for w in held.environment.objects]
    law = cls(build(cls.Params, params, "controller"), device, planes_table(planes, 1),
              held.period, 0)
    op = held.operator
    hand = TaskSpaceHand(force=(0.0,), anchor=(HOLD_M,), stiffness=(op.stiffness,),
                         damping=(op.damping,))
    q0 = [START_M / held.device.ratio]
    exact = articulated_setup(device, law, hand, duration, held.period, 10, q0)
    rk4 = articulated_setup(device, law, hand, duration, held.period, 10, q0, method="rk4")
    assert exact.method != rk4.method
    moving = TaskSpaceHand(force=(0.0,), anchor=(sine.operator.motion,),
                           stiffness=(sine.operator.stiffness,),
                           damping=(sine.operator.damping,))
    q0_sine = [sine.simulation.initial_position / sine.device.ratio]
    exact_sine = articulated_setup(device, law, moving, duration, sine.period, 10, q0_sine)
    # the same run: the 1-DoF TCP against the joint's P q
    run_loop(*one.arguments())
    logs = exact.run()
    dx = float(np.max(np.abs(logs.task[:, 0, 0] - one.log_state[:, 0])))
    run_loop(*one_sine.arguments())
    dx_sine = float(np.max(np.abs(exact_sine.run().task[:, 0, 0] - one_sine.log_state[:, 0])))
    route = one_dof_setup(held.device, held.controller(), held.operator, held.simulation)
    route_sine = one_dof_setup(sine.device, sine.controller(), sine.operator,
                               sine.simulation)
    dx_route = float(np.max(np.abs(route.run().task[:, 0, 0] - one.log_state[:, 0])))
    dx_route = max(dx_route, float(np.max(np.abs(route_sine.run().task[:, 0, 0]
                                                 - one_sine.log_state[:, 0]))))
    args = one.arguments()
    rows_one = np.ascontiguousarray(one.log_meas)
    rows_n = n_joint_measurements(law, logs, held.device.ratio, held.period)
    s_n = np.ascontiguousarray(law.initial_state(), dtype=np.float64)
    one_dof_law = (args[1], args[2], args[3], rows_one, np.zeros(rows_one.shape[1]),
                   np.zeros(one.log_out.shape[1]))
    n_joint_law = (law.packed, s_n, law.environment_table, rows_n, np.zeros(rows_n.shape[1]),
                   np.zeros(law.output.size))
    laws = {"law_one_dof": (args[0], *one_dof_law), "law_null_one": (law_null, *one_dof_law),
            "law_n_joint": (law.kernel, *n_joint_law), "law_null_n": (law_null, *n_joint_law)}
    # each contender writes logs made once, as the 1-DoF loop's LoopInputs holds its own
    held_logs, rk4_logs, sine_logs = exact.new_logs(), rk4.new_logs(), exact_sine.new_logs()
    route_logs, route_sine_logs = route.new_logs(), route_sine.new_logs()
    return {
        "one_dof": lambda: run_loop(*one.arguments()),
        "one_dof_sine": lambda: run_loop(*one_sine.arguments()),
        "n_joint_exact": lambda: exact.run(held_logs),
        "n_joint_rk4": lambda: rk4.run(rk4_logs),
        "n_joint_exact_sine": lambda: exact_sine.run(sine_logs),
        "route": lambda: route.run(route_logs),
        "route_sine": lambda: route_sine.run(route_sine_logs),
    }, (dx, dx_sine, dx_route), laws


def time_laws(laws: dict, reps: int, rounds: int) -> dict[str, float]:
    """Each law's least CPU time a call (ns) over ``rounds`` interleaved rounds of
    ``reps`` replays, its null's subtracted (the module's docstring)."""
    def once(kernel, p, s0, env, rows, meas, out, n):
        s = s0.copy()
        t0 = time.process_time()
        replay(kernel, p, s, s0, env, rows, meas, out, n)
        return time.process_time() - t0

    for case in laws.values():
        once(*case, 1)
    least = dict.fromkeys(laws, np.inf)
    for _ in range(rounds):
        for name, case in laws.items():
            least[name] = min(least[name], once(*case, reps))
    calls = {name: reps * case[4].shape[0] for name, case in laws.items()}
    ns = {name: 1e9 * t / calls[name] for name, t in least.items()}
    return {"law_one_dof": ns["law_one_dof"] - ns["law_null_one"],
            "law_n_joint": ns["law_n_joint"] - ns["law_null_n"], "null": ns["law_null_n"]}


def one_dof_engine(device, controller, operator, sim):
    """The 1-DoF engine's whole call, composed as ``simulate`` composed it before the one
    tick (its set-up, loop and naming: :mod:`hapticlab.engine.simulate`'s pieces)."""
    from hapticlab.engine.simulate import loop_inputs, result_from_logs
    from hapticlab.engine.tick import run_loop

    inputs = loop_inputs(device, controller, operator, sim)
    z_end = run_loop(*inputs.arguments())
    logs = (inputs.log_state, inputs.log_meas, inputs.log_out, inputs.log_drive)
    return result_from_logs(device, controller, operator, sim, logs, inputs.setup.delay, z_end)


def whole_calls(rounds: int) -> None:
    """The 1-DoF engine against ``simulate_on_tick``, the whole call (the module's
    docstring), the route warm (the run before was of the same device and operator: its
    set-up's memo, :data:`hapticlab.engine.one_dof_route._LAST`, is taken) and cold (the
    memo cleared before each call: a first run, or one of another device)."""
    from hapticlab.engine import one_dof_route
    from hapticlab.engine.one_dof_route import simulate_on_tick

    def cold(*args):
        one_dof_route._LAST[0] = None
        return simulate_on_tick(*args)

    for duration, count in ((60.0, rounds), (1.0, 5 * rounds)):
        sc = scenario_from_dict(wall_data(duration, False), base_dir=ROOT / "examples")
        contenders = (("one_dof_engine", one_dof_engine), ("route_warm", simulate_on_tick),
                      ("route_cold", cold))
        calls = {name: (lambda f=f, sc=sc: f(sc.device, sc.controller(), sc.operator,
                                             sc.simulation))
                 for name, f in contenders}
        for call in calls.values():
            call()
        # each round's route_warm follows the round before's route_cold, which leaves the
        # memo holding this very run's set-up, as a sweep's next point finds it
        times: dict[str, list[float]] = {name: [] for name in calls}
        for _ in range(count):
            for name, call in calls.items():
                t0 = time.process_time()
                call()
                times[name].append(time.process_time() - t0)
        least = {name: min(t) for name, t in times.items()}
        median = {name: float(np.median(t)) for name, t in times.items()}
        print(f"the whole call, wall.toml's sine hand, {duration:g} s ({count} interleaved "
              "rounds, CPU):")
        base = "one_dof_engine"
        for name in calls:
            print(f"  {name:18s} least {1e3 * least[name]:8.2f} ms  ratio "
                  f"{least[name] / least[base]:6.3f}   median {1e3 * median[name]:8.2f} ms"
                  f"  ratio {median[name] / median[base]:6.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="device time (s)")
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--law-reps", type=int, default=20,
                        help="replays of the run's measurements a round, for the law's cost")
    parser.add_argument("--architecture", default=None,
                        help="another law than wall.toml's (its defaults; the device gains "
                             "an F/T sensor)")
    parser.add_argument("--whole-rounds", type=int, default=9,
                        help="rounds of the whole call (simulate against simulate_on_tick); "
                             "0 skips it")
    args = parser.parse_args()
    runs, (dx, dx_sine, dx_route), laws = contenders(args.duration, args.architecture)
    for run in runs.values():  # compile, or load the caches, outside the timing
        run()
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(args.rounds):
        for name, run in runs.items():
            t0 = time.process_time()
            run()
            times[name].append(time.process_time() - t0)
    median = {name: float(np.median(t)) for name, t in times.items()}
    least = {name: min(t) for name, t in times.items()}
    print(f"wall.toml ({args.architecture or 'its own law'}), hand held, {args.duration:g} s "
          "at 1 kHz x 10 sub-steps, "
          f"{args.rounds} interleaved rounds (median); max |dx| exact twin vs 1-DoF: "
          f"{dx:.3g} m, sine twins: {dx_sine:.3g} m, the routed 1-DoF runs: {dx_route:.3g} m")
    for name, seconds in median.items():
        # the sine hand's contender against the 1-DoF loop with the same hand
        twin = "one_dof_sine" if name in ("n_joint_exact_sine", "route_sine") else "one_dof"
        print(f"  {name:18s} {1e3 * seconds:9.2f} ms CPU  {args.duration / seconds:9.0f}x real "
              f"time  ratio to {twin:12s} {seconds / median[twin]:6.3f}   least "
              f"{1e3 * least[name]:7.2f} ms, ratio {least[name] / least[twin]:6.3f}")
    cost = time_laws(laws, args.law_reps, args.rounds)
    print(f"the law alone, a call (CPU, least of {args.rounds} rounds of {args.law_reps} "
          f"replays, the replay's own {cost['null']:.1f} ns subtracted):")
    ratio = cost["law_n_joint"] / cost["law_one_dof"]
    print(f"  law_one_dof   {cost['law_one_dof']:7.1f} ns    law_n_joint "
          f"{cost['law_n_joint']:7.1f} ns    ratio {ratio:6.3f}")
    if args.whole_rounds > 0:
        whole_calls(args.whole_rounds)


if __name__ == "__main__":
    main()
