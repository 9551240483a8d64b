"""A law handed from Python to a compiled loop: as its dispatcher, or as its address.

The live loop calls ``live_step`` once a tick, and the stability guard calls ``run_loop``
for each point of a Jacobian, each with the control law as a first-class function
argument. Passed as its numba dispatcher, the law is typed and converted on every call;
passed as :class:`hapticlab.compiled.CompiledFunction` (numba's
``WrapperAddressProtocol``), its address is looked up once. This prints the CPU time
(``time.process_time``) of one one-tick ``run_loop`` call both ways on
``examples/wall.toml``, alternated, least of ``--rounds`` rounds, and their ratio; the
baseline is the same call with the dispatcher, in the same process.

Run: ``python bench/bench_kernel_address.py [--rounds N] [--calls N]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from hapticlab.analysis.sampled_loop import _OneTick
from hapticlab.controllers.base import kernel_address
from hapticlab.device.sensors import MEASUREMENT_SIZE
from hapticlab.engine.tick import DRIVE_LOG_SIZE, run_loop
from hapticlab.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--calls", type=int, default=2000)
    args = ap.parse_args()
    ctrl = load_scenario(ROOT / "examples" / "wall.toml").controller()
    o = _OneTick(ctrl)
    s = o.initial(0.0)
    z = np.ascontiguousarray(s[:3])
    cs, ss = np.array(s[3:3 + o.n_ctrl]), np.array(s[3 + o.n_ctrl:])
    rest = (ctrl.packed, cs, ctrl.environment_table, o.sens_p, ss, o.plant_p, o.phi, o.g0,
            o.g1, o.no_work, o.n_sub, 0, z, np.zeros(o.n_sub + 1), o.noise, np.zeros((1, 3)),
            np.zeros((1, MEASUREMENT_SIZE)), np.zeros((1, ctrl.output_size)),
            np.zeros((1, DRIVE_LOG_SIZE)))
    ways = {"dispatcher": ctrl.kernel, "address": kernel_address(ctrl.kernel)}
    best = dict.fromkeys(ways, float("inf"))
    for way in ways.values():
        run_loop(way, *rest)
    for _ in range(args.rounds):
        for name, way in ways.items():
            t = time.process_time()
            for _ in range(args.calls):
                run_loop(way, *rest)
            best[name] = min(best[name], (time.process_time() - t) / args.calls)
    print(f"one run_loop tick called from Python, {ctrl.name} (examples/wall.toml), CPU "
          f"time a call, least of {args.rounds} rounds of {args.calls}:")
    for name, t in best.items():
        print(f"  law as its {name:10s}: {t * 1e6:7.2f} us")
    print(f"  address / dispatcher: {best['address'] / best['dispatcher']:.3f} "
          "(below 1: the address is cheaper)")


if __name__ == "__main__":
    main()
