"""The n-joint laws' own cost a call, at n = 1 (the thesis slider, wall.toml's device)
and n = 3 (the PHANToM Premium 1.5, examples/phantom_plane.toml's device): the figure
that issue 20's laws-compile work must keep (within 5%) while it cuts the compile time.

Each law (its defaults, the file's plane) replays ``TICKS`` measurement vectors built
from the device's own kinematics along a slow sine through the plane (``x = f(q)``,
``J(q)``, ``g(q)`` and ``v = J qd`` from :class:`hapticlab.device.articulated.ArticulatedDevice`,
currents a small sine), through bench/bench_exact_n1.py's compiled replay (the kernel a
first-class function, as the tick calls it), its state reset each pass; the null law's
cost is subtracted. CPU time (``process_time``), least of ``--rounds`` interleaved rounds.

Run: ``python bench/bench_law_calls.py [--rounds 9] [--reps 200] [--law NAME ...]``.
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
from bench_exact_n1 import law_null, replay  # noqa: E402

from hapticlab.controllers.task_registry import get_task_law  # noqa: E402
from hapticlab.device.as_articulated import as_articulated  # noqa: E402
from hapticlab.device.presets import get_preset  # noqa: E402
from hapticlab.environment.plane import Plane, planes_table  # noqa: E402
from hapticlab.params import build  # noqa: E402
from hapticlab.scenario import scenario_from_dict  # noqa: E402

TICKS = 2000
LAWS = ("open-loop-impedance", "current-loop-impedance", "position-admittance",
        "voltage-profile", "adaptive-compensated-impedance")


def devices():
    with open(ROOT / "examples" / "wall.toml", "rb") as f:
        data = tomllib.load(f)
    one = as_articulated(scenario_from_dict(data, base_dir=ROOT / "examples").device)
    three = get_preset("phantom-premium-1.5").with_overrides({"force_sensor": True})
    return {"n=1": (one, np.array([0.03 / one.reductions[0]])),
            "n=3": (three, np.array([0.2, 0.3, 0.5]))}


def rows_for(law, device, q0) -> np.ndarray:
    layout = law.measurement_layout
    n = device.dof
    rows = np.zeros((TICKS, layout.size))
    t = np.arange(TICKS) * law.period
    for k in range(TICKS):
        q = q0 * (1.0 + 0.02 * np.sin(2 * np.pi * 2.0 * t[k]))
        qd = q0 * 0.02 * 2 * np.pi * 2.0 * np.cos(2 * np.pi * 2.0 * t[k])
        jac = device.jacobian(q)
        row = layout.pack(time=t[k], joint_position_rad=q, joint_velocity_rad_per_s=qd,
                          current_A=0.1 * np.sin(t[k]) * np.ones(n),
                          force_N=np.zeros(device.task_dim),
                          tcp_position_m=device.forward_kinematics(q),
                          tcp_velocity_m_per_s=jac @ qd, jacobian=jac,
                          gravity_torque_N_m=device.gravity_torque(q))
        rows[k] = row
    return rows


def cases(names):
    out = {}
    for size, (device, q0) in devices().items():
        x0 = device.forward_kinematics(q0)
        normal = np.zeros(device.task_dim)
        normal[-1 if device.task_dim == 1 else 1] = 1.0
        plane = Plane(normal=tuple(normal), position=float(normal @ x0) - 1e-4,
                      stiffness=2000.0, damping=1.0)
        for name in names:
            cls = get_task_law(name)
            try:
                law = cls(build(cls.Params, {}, "controller"), device,
                          planes_table([plane], device.task_dim), 0.001, 0)
            except Exception as exc:  # a law this device cannot run
                print(f"{name} {size}: skipped ({exc})")
                continue
            rows = rows_for(law, device, q0)
            s0 = np.ascontiguousarray(law.initial_state(), dtype=np.float64)
            common = (law.packed, s0, law.environment_table, rows, np.zeros(rows.shape[1]),
                      np.zeros(law.output.size))
            out[(name, size)] = ((law.kernel, *common), (law_null, *common))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--reps", type=int, default=100)
    parser.add_argument("--law", nargs="*", default=list(LAWS))
    args = parser.parse_args()

    def once(kernel, p, s0, env, rows, meas, out, n):
        s = s0.copy()
        t0 = time.process_time()
        replay(kernel, p, s, s0, env, rows, meas, out, n)
        return time.process_time() - t0

    todo = cases(args.law)
    for pair in todo.values():
        for c in pair:
            once(*c, 1)
    least = {k: [np.inf, np.inf] for k in todo}
    for _ in range(args.rounds):
        for k, pair in todo.items():
            for i, c in enumerate(pair):
                least[k][i] = min(least[k][i], once(*c, args.reps))
    calls = args.reps * TICKS
    for (name, size), (law_t, null_t) in least.items():
        print(f"{name:28s} {size}: {1e9 * (law_t - null_t) / calls:7.1f} ns a call "
              f"(null {1e9 * null_t / calls:.1f})")


if __name__ == "__main__":
    main()
