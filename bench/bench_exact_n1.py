"""n = 1 through the n-joint tick against the 1-DoF engine: the speed ratio that decides
whether :func:`hapticlab.engine.simulate` may route through the n-joint tick (issue 20:
"1-DoF speed within 5%").

Scenario: bench/bench_engine.py's 1-DoF case, examples/wall.toml (the thesis device, the PI
current loop, the two 1e6 N/m walls), ``DURATION`` s of device time at 1 kHz with 10
sub-steps, with the hand *held* (anchor 30 mm, from a start at 24 mm: the n-joint
TaskSpaceHand has no moving anchor), and once with the file's own sine hand (the 1-DoF
engine only), in one process, the contenders interleaved round by round and the median
taken:

* ``one_dof``: the 1-DoF compiled loop alone (:func:`hapticlab.engine.tick.run_loop` on
  inputs built once: bench_engine.py's "loop");
* ``one_dof_sine``: the same with the file's sine hand;
* ``n_joint_exact``: the n-joint compiled tick alone
  (:meth:`hapticlab.engine.articulated_setup.ArticulatedSetup.run` on a set-up built once)
  on ``as_articulated(device)`` with the n-joint law of the same name, the plane of the
  wall, the held hand, the exact method (the set-up's default for the slider);
* ``n_joint_rk4``: the same tick with RK4 (what it cost before the exact method).

Printed: each contender's median CPU time (``time.process_time``: the process's own
time, which a loaded machine's other processes disturb less than the wall clock) and
its x real time, its ratio to ``one_dof``, and the least time of the rounds with its
ratio (the least is the run the machine disturbed least). The twin runs are also
compared (max |dx| of the TCP), so that the figure is of the same run.

Run: ``python bench/bench_exact_n1.py [--duration 10] [--rounds 15]``.
"""

from __future__ import annotations

import argparse
import time
import tomllib
from pathlib import Path

import numpy as np

from hapticlab.controllers.task_registry import get_task_law
from hapticlab.device.as_articulated import as_articulated
from hapticlab.engine.articulated_setup import articulated_setup
from hapticlab.engine.simulate import loop_inputs
from hapticlab.engine.tick import run_loop
from hapticlab.environment.plane import Plane, planes_table
from hapticlab.operator import TaskSpaceHand
from hapticlab.params import build
from hapticlab.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parent.parent
HOLD_M, START_M = 0.030, 0.024


def wall_data(duration: float, held: bool) -> dict:
    with open(ROOT / "examples" / "wall.toml", "rb") as f:
        data = tomllib.load(f)
    data["simulation"]["duration"] = duration
    if held:
        data["operator"]["motion"] = {"type": "hold", "level": HOLD_M}
        data["simulation"]["initial_position"] = START_M
    return data


def contenders(duration: float) -> tuple[dict, float]:
    held = scenario_from_dict(wall_data(duration, True), base_dir=ROOT / "examples")
    sine = scenario_from_dict(wall_data(duration, False), base_dir=ROOT / "examples")
    one = loop_inputs(held.device, held.controller(), held.operator, held.simulation)
    one_sine = loop_inputs(sine.device, sine.controller(), sine.operator, sine.simulation)
    device = as_articulated(held.device)
    params = dict(wall_data(duration, True)["controller"])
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
    # the same run: the 1-DoF TCP against the joint's P q
    run_loop(*one.arguments())
    logs = exact.run()
    dx = float(np.max(np.abs(logs.task[:, 0, 0] - one.log_state[:, 0])))
    return {
        "one_dof": lambda: run_loop(*one.arguments()),
        "one_dof_sine": lambda: run_loop(*one_sine.arguments()),
        "n_joint_exact": exact.run,
        "n_joint_rk4": rk4.run,
    }, dx


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="device time (s)")
    parser.add_argument("--rounds", type=int, default=15)
    args = parser.parse_args()
    runs, dx = contenders(args.duration)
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
    print(f"wall.toml, hand held, {args.duration:g} s at 1 kHz x 10 sub-steps, "
          f"{args.rounds} interleaved rounds (median); max |dx| exact twin vs 1-DoF: "
          f"{dx:.3g} m")
    base = median["one_dof"]
    for name, seconds in median.items():
        print(f"  {name:14s} {1e3 * seconds:9.2f} ms CPU  {args.duration / seconds:9.0f}x real "
              f"time  ratio to one_dof {seconds / base:6.3f}   least {1e3 * least[name]:7.2f} "
              f"ms, ratio {least[name] / least['one_dof']:6.3f}")


if __name__ == "__main__":
    main()
