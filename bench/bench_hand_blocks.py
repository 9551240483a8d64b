"""The route's cold set-up with the hand evaluated by blocks inside the pass (today's
``articulated_hand.hand_motion``) against the same set-up with every moving signal written
on the whole grid first (the path before: ``on_grid`` / ``on_grid_pair`` into (task,
count) arrays, then the pass), and the 1-DoF set-up (``loop_inputs``), interleaved round
by round in one process, CPU time (``time.process_time``).

    PYTHONPATH=src python bench/bench_hand_blocks.py [duration_s] [rounds]

"whole" re-makes the blocked motion's arrays on the grid (a few small arrays more than
the path before made, some 10 us). On a shared 2-core machine (load average ~0.7, the
quietest of five runs, 60 rounds; others of that hour were 2-3x slower throughout):
60 s, blocks 2.40 ms least / 2.74 median, whole 2.76 / 3.06, loop_inputs 2.11 / 2.38;
1 s (300 rounds), 0.50 / 0.56 against 0.51 / 0.57 (loop_inputs 0.19 / 0.22): the blocks
pay where the grid outgrows the cache, not at 1 s.
"""

from __future__ import annotations

import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from hapticlab.engine import articulated_hand as ah
from hapticlab.engine import one_dof_route
from hapticlab.engine.one_dof_route import one_dof_setup
from hapticlab.engine.simulate import loop_inputs
from hapticlab.scenario import scenario_from_dict
from hapticlab.signals import on_grid, on_grid_pair

ROOT = Path(__file__).resolve().parent.parent
BLOCKED = ah.hand_motion


def whole_grid_motion(hand, task, samples, substeps, period):
    """The motion as it was kept before the blocks: every moving entry on the grid."""
    motion = BLOCKED(hand, task, samples, substeps, period)
    if hand is None or motion.count == 1:
        return motion
    count, step = motion.count, motion.step
    stride = np.minimum(motion.stride, 1)
    moves_f = [not isinstance(f, float) for f in hand.force]
    moves_x = [not isinstance(x, float) for x in hand.anchor]
    force = np.empty((task, count if any(moves_f) else 1))
    for a, f in enumerate(hand.force):
        if moves_f[a]:
            force[a] = on_grid(f, count, step)
        else:
            force[a, 0] = f
    width = count if any(moves_x) else 1
    anchor, rate = np.empty((task, width)), np.empty((task, width))
    for a, x in enumerate(hand.anchor):
        if moves_x[a]:
            on_grid_pair(x, anchor[a], rate[a], step)
        else:
            anchor[a, 0], rate[a, 0] = x, 0.0
    return ah._frozen(motion._replace(force=force, anchor=anchor, rate=rate, stride=stride))


def main(duration: float = 60.0, rounds: int = 15) -> None:
    data = tomllib.load(open(ROOT / "examples/wall.toml", "rb"))
    data["simulation"]["duration"] = float(duration)
    sc = scenario_from_dict(data, base_dir=ROOT / "examples")
    c, d, op, sim = sc.controller(), sc.device, sc.operator, sc.simulation
    times = {"1.setup": [], "r.setup blocks": [], "r.setup whole": []}
    for _ in range(rounds + 2):
        for name, motion in (("r.setup blocks", BLOCKED), ("r.setup whole", whole_grid_motion)):
            ah.hand_motion = motion
            one_dof_route._LAST[0] = None
            start = time.process_time()
            one_dof_setup(d, c, op, sim)
            times[name].append(time.process_time() - start)
        ah.hand_motion = BLOCKED
        start = time.process_time()
        loop_inputs(d, c, op, sim)
        times["1.setup"].append(time.process_time() - start)
    for name, values in times.items():
        v = np.array(values[2:]) * 1e3
        print(f"{duration:g} s {name:15s} least {v.min():6.3f} ms  median {np.median(v):6.3f}")


if __name__ == "__main__":
    main(*(float(a) for a in sys.argv[1:2]), *(int(a) for a in sys.argv[2:3]))
