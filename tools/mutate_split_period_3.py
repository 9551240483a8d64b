"""Mutation run of the 3-joint split period in locals (``articulated_plant._split_period_3``
and its helpers), in-process: each mutant is the module's source of that block with one
edit, executed into a copy of the module's globals and compiled (not cached), then run
as ``articulated_plant._period`` runs it (the held test first) on the inputs of the frozen
fixture tests/golden/split_phantom.npz: the 2 s moving and plane closed-loop runs' duties
and hand torques (recorded from today's run, which matches the fixture to the bit) and the
open-loop duties. A mutant is killed where its states, voltages or friction torques differ
from the fixture's anywhere: up to a run's first differing period its inputs are those of
the closed loop, so the closed-loop test (tests/test_split_fixed_n.py,
``test_closed_loop_runs_to_the_bit``) sees the same first difference; the open-loop one is
``test_open_loop_to_the_bit``'s comparison itself; "falcon" is tests/test_split_period_3.py's
(the Falcon's delta, every joint coupled, against tests/golden/split_falcon.npz). Prints one
line a mutant.

    PYTHONPATH=src:tests python tools/mutate_split_period_3.py
"""

from __future__ import annotations

import inspect
import sys
from pathlib import Path

import numba as nb
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "golden"))

import make_split_falcon_golden as falcon  # noqa: E402
import make_split_golden as golden  # noqa: E402

from hapticlab.device.amplifier import duty_to_voltage  # noqa: E402
from hapticlab.engine import articulated_plant as ap  # noqa: E402
from hapticlab.mechanism.base import dynamics_kernel  # noqa: E402

START = "#: the 3-joint split period's scalar types"
END = "def _variant("

#: (name, the text, its replacement): each must occur in the block
MUTANTS = [
    ("cholesky: s -= l10^2 -> +=", "    s = a11\n    s -= l10 * l10",
     "    s = a11\n    s += l10 * l10"),
    ("factor solve: backward t -= l21 x2 -> +=", "    t = x1\n    t -= l21 * x2",
     "    t = x1\n    t += l21 * x2"),
    ("inverse: a01 and a02 swapped", "return c0[0], c1[0], c2[0], c1[1]",
     "return c0[0], c2[0], c1[0], c1[1]"),
    ("inverse times: y1 += a01 x0 -> a02 x0", "    y1 += a01 * x0", "    y1 += a02 * x0"),
    ("mobility: h a - h^2 t -> +", "return h * arc - h * h * t", "return h * arc + h * h * t"),
    ("mobility factor: t -= u01 u02 -> +=", "    t -= u01 * u02", "    t += u01 * u02"),
    ("slow acceleration: - b v -> + b v (joint 0)",
     "r0 = (coef[0, C_TORQUE] * c0 - joint_p[0, J_DAMPING] * vs0",
     "r0 = (coef[0, C_TORQUE] * c0 + joint_p[0, J_DAMPING] * vs0"),
    ("sub-step current limit: bound's sign", "        bound = imax if end > 0.0 else -imax\n"
     "        u = _clamp(u + (bound - end) / coef[j, C_GAIN]",
     "        bound = -imax if end > 0.0 else imax\n"
     "        u = _clamp(u + (bound - end) / coef[j, C_GAIN]"),
    ("upper stop: ve > 0 -> ve < 0", "    if qe > upper:\n        if ve > 0.0:",
     "    if qe > upper:\n        if ve < 0.0:"),
    ("friction over limit: h - Q1 -> h + Q1", "scale * (h - coef[j, C_Q1])",
     "scale * (h + coef[j, C_Q1])"),
    ("still joint: u - R i -> u + R i", "(u - joint_p[j, J_R] * i_start)",
     "(u + joint_p[j, J_R] * i_start)"),
    ("quadratic: -3 s1 -> -2 s1 (joint 0)", "c10, c20 = -3.0 * s10", "c10, c20 = -2.0 * s10"),
    ("all stuck: joint 2 not checked", "abs(f1) <= lv1 and abs(f2) <= lv2",
     "abs(f1) <= lv1"),
    ("sweep: joint 1's r -= g21 f2 -> +=", "                        r -= g21 * f2",
     "                        r += g21 * f2"),
    ("coupled limit: nu = 0", "nu = -sv / den if sv > 0.0 else 0.0", "nu = 0.0"),
    ("coupled limit: (b - s) -> (s - b)", "mu = (bound - s) / den", "mu = (s - bound) / den"),
    ("port work: - (vb - va) -> +", "dw0 += ve0 * ki0 - (ve0 - v0) * km0 / h",
     "dw0 += ve0 * ki0 + (ve0 - v0) * km0 / h"),
    ("friction port: D_v - b/2 -> + b/2 (joint 1)",
     "ki1 += h * (coef[1, C_DRAG_V] - 0.5 * bd) * X1",
     "ki1 += h * (coef[1, C_DRAG_V] + 0.5 * bd) * X1"),
    ("friction position: - C -> + C (joint 2)", "qe2 -= 0.5 * h * X2 - C2",
     "qe2 -= 0.5 * h * X2 + C2"),
    ("stage 3 velocity: half -> H (joint 0)", "vs0, vs1, vs2 = v0 + half * s20 + di0",
     "vs0, vs1, vs2 = v0 + H * s20 + di0"),
    ("stop flag: or dropped (joint 0)", "stop0 = stop0 or hit", "stop0 = hit"),
    ("friction mean: f2 -> f1", "df2 += f2 * inv_sub", "df2 += f1 * inv_sub"),
    ("limit flag after friction: not kept (joint 1)", "lim1 = lim1 or mv1", "lim1 = lim1"),
    ("friction current: + fric_i X -> - (joint 0)", "ie0 += coef[0, C_FRIC_I] * X0",
     "ie0 -= coef[0, C_FRIC_I] * X0"),
    ("sub-step slope: + x dropped (joint 1)", "s11 + ta * c11 + ta2 * c21 + x1",
     "s11 + ta * c11 + ta2 * c21"),
    ("friction over limit: its velocity change dropped", "                ve0 += y0\n"
     "                ve1 += y1\n                ve2 += y2\n                y0, y1, y2 = "
     "_factor_solve_3(F, la0, la1, la2)", "                y0, y1, y2 = "
     "_factor_solve_3(F, la0, la1, la2)"),
    ("lower stop: ve < 0 -> ve > 0", "    if qe < lower:\n        if ve < 0.0:",
     "    if qe < lower:\n        if ve > 0.0:"),
    ("stage 4 current: H -> H/2 (joint 1)",
     "_stage_current(coef, joint_p, 1, H, e1", "_stage_current(coef, joint_p, 1, 0.5 * H, e1"),
    ("stage 2 current: sqrt(decay) -> decay (joint 2)",
     "_stage_current(coef, joint_p, 2, 0.5 * H, math.sqrt(e2)",
     "_stage_current(coef, joint_p, 2, 0.5 * H, e2"),
]


def block_source():
    text = inspect.getsource(ap)
    return text[text.index(START):text.index(END)]


def compile_block(source):
    """The block executed into a copy of the module's globals, nothing cached; its
    ``_split_period_3``."""
    scope = dict(vars(ap))
    exec(compile(source.replace("cache=True", "cache=False"), "<mutant>", "exec"), scope)
    return scope["_split_period_3"]


N_COEF, N_DRIVE = len(ap.COEF_FIELDS), len(ap.DRIVE_ROWS)
W_U0, WS, J_SUPPLY = ap.W_U0, ap.WORK_SIZE, ap.J_SUPPLY
W_QS, W_VS, W_C, W_G = ap.W_QS, ap.W_VS, ap.W_C, ap.W_G
D_SAT = ap.D_SATURATED


@nb.njit
def replay(split, kernels, p, joints, limits, n_sub, period, z, duty, tau, zlog, dlog):
    """``_period``'s split branch for 3 joints, period by period: ``zlog[k]`` the state at
    ``t_k`` (the run's log), ``dlog[k]`` period k's drive."""
    n = 3
    coef = np.empty((n, N_COEF))
    ap.electrical_coefficients(joints, period / n_sub, coef)
    M = np.empty((n, n))
    work = np.zeros((WS + n, n))
    drive = np.zeros((N_DRIVE, n))
    for k in range(duty.shape[0]):
        for r in range(3):
            for j in range(n):
                zlog[k, r, j] = z[r, j]
        for j in range(n):
            for r in range(N_DRIVE):
                drive[r, j] = 0.0
            volts, saturated = duty_to_voltage(duty[k, j], joints[j, J_SUPPLY])
            work[W_U0, j] = volts
            drive[D_SAT, j] = 1.0 if saturated else 0.0
        if not ap._held_period(kernels, p, joints, limits, coef, n_sub, period, z, tau[k], M,
                               work, drive, work[W_QS], work[W_VS], work[W_C], work[W_G], 3):
            split(kernels, p, joints, limits, coef, n_sub, period, z, tau[k], M, work, drive,
                  work[W_QS], work[W_VS], work[W_C], work[W_G], work[WS:WS + n])
        for r in range(N_DRIVE):
            for j in range(n):
                dlog[k, r, j] = drive[r, j]
    for r in range(3):
        for j in range(n):
            zlog[duty.shape[0], r, j] = z[r, j]


def closed_loop_inputs(scenario):
    """A closed-loop run's duties and the hand's joint torques, summed as the tick sums
    them (``tau_j = sum_a J[a, j] F_a``), and its start state."""
    result = scenario.run()
    mech = scenario.device.mechanism
    duty = np.ascontiguousarray(np.stack([result[f"joint.{j}.duty"] for j in range(3)], 1))
    q = np.stack([result[f"joint.{j}.position_rad"] for j in range(3)], axis=1)
    hand = np.stack([result[f"hand_force_N.{a}"] for a in "xyz"], axis=1)
    tau = np.zeros_like(duty)
    for k in range(duty.shape[0]):
        J = mech.jacobian(q[k])
        for j in range(3):
            t = 0.0
            for a in range(3):
                t += J[a, j] * hand[k, a]
            tau[k, j] = t
    z0 = np.array([q[0], [result[f"joint.{j}.velocity_rad_per_s"][0] for j in range(3)],
                   [result[f"joint.{j}.current_A"][0] for j in range(3)]])
    return duty, tau, z0


def main() -> int:
    fixture = np.load(HERE.parent / "tests" / "golden" / "split_phantom.npz")
    dev = golden.plane_scenario().device
    mech = dev.mechanism
    args = ((dynamics_kernel(mech),), mech.parameters(), ap.device_joint_table(dev),
            ap.coupled_limit_table(dev), 10, 1e-3)
    runs = {"moving": closed_loop_inputs(golden.moving_scenario()),
            "plane": closed_loop_inputs(golden.plane_scenario())}
    z0 = np.zeros((3, 3))
    z0[ap.Z_Q] = [0.2, 0.3, 0.5]
    runs["open"] = (golden.open_duty(), np.zeros_like(golden.open_duty()), z0)
    fixture_falcon = np.load(HERE.parent / "tests" / "golden" / "split_falcon.npz")
    dev_f = falcon.get_preset("novint-falcon")
    args_f = ((dynamics_kernel(dev_f.mechanism),), dev_f.mechanism.parameters(),
              ap.device_joint_table(dev_f), ap.coupled_limit_table(dev_f), falcon.N_SUB,
              falcon.PERIOD_S)

    def differs(split):
        where = []
        for name, (duty, tau, z) in runs.items():
            zlog = np.zeros((duty.shape[0] + 1, 3, 3))
            dlog = np.zeros((duty.shape[0], N_DRIVE, 3))
            replay(split, *args, z.copy(), duty, tau, zlog, dlog)
            if name == "open":
                same = (np.array_equal(zlog, fixture["open_state"])
                        and np.array_equal(dlog, fixture["open_drive"]))
            else:
                mine = {"position_rad": zlog[:-1, ap.Z_Q], "velocity_rad_per_s": zlog[:-1, ap.Z_V],
                        "current_A": zlog[:-1, ap.Z_I], "voltage_V": dlog[:, ap.D_VOLTAGE],
                        "friction_N_m": dlog[:, ap.D_FRICTION]}
                same = all(np.array_equal(mine[s], fixture[f"{name}_{s}"]) for s in mine)
            if not same:
                where.append(name)
        for key, joints, duty in (("", ap.device_joint_table(dev_f), falcon.duty()),
                                  ("low_", ap.device_joint_table(dev_f), falcon.low_duty()),
                                  ("stick_", falcon.sticking_joints(dev_f),
                                   falcon.stick_duty())):
            zlog = np.zeros((duty.shape[0] + 1, 3, 3))
            dlog = np.zeros((duty.shape[0], N_DRIVE, 3))
            replay(split, args_f[0], args_f[1], joints, *args_f[3:],
                   falcon.start_state(dev_f), duty, np.zeros_like(duty), zlog, dlog)
            if not (np.array_equal(zlog, fixture_falcon[f"{key}state"])
                    and np.array_equal(dlog, fixture_falcon[f"{key}drive"])):
                where.append(f"falcon {key or 'sliding'}".strip("_ "))
        return where

    source = block_source()
    base = differs(compile_block(source))
    print(f"unmutated: differs from the fixture in {base or 'nothing'}")
    if base:
        return 1
    survived = 0
    for name, old, new in MUTANTS:
        if source.count(old) != 1:
            print(f"{name}: the text occurs {source.count(old)} times, not run")
            continue
        where = differs(compile_block(source.replace(old, new)))
        survived += not where
        print(f"{name}: {'killed by ' + ', '.join(where) if where else 'SURVIVED'}")
    print(f"{len(MUTANTS)} mutants, {survived} survived")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
