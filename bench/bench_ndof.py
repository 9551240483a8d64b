"""bench_engine.py's n-joint part: the PHANToM's plant beside MuJoCo (see its docstring).

The MJCF is a serial 3-link arm (MuJoCo's z up): a yaw joint, a shoulder, an elbow
*relative* to the upper arm (the PHANToM's parallelogram makes its third angle
absolute; a serial chain cannot, so the two mass matrices differ: the figures
compare the cost of stepping a mechanism of this size, not the trajectories). Its
bodies carry Cavusoglu's masses and inertias (the upper arm: ``be`` and ``c``; the
forearm: ``a`` and ``df``; the base's yaw inertia), at his lengths; the reflected
rotors ``J_rotor r^2`` are each joint's ``armature``, the preset's viscous damping
its ``damping``, its dry friction the joint's ``frictionloss`` and its stops the
joint's ``range``, so that MuJoCo's constraint solver runs as our friction and stops
do. ``balanceinertia`` mends the published tensors that break the triangle
inequality (hapticlab.mechanism.phantom's docstring).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from hapticlab import get_preset
from hapticlab.engine import articulated_plant as ap
from hapticlab.engine.articulated_exact import exact_refusal
from hapticlab.mechanism.base import dynamics_kernel

PERIOD = 1e-3
N_SUB = 10
SECONDS = 10.0
#: the process's CPU seconds of the last engine_seconds / mujoco_seconds of each kind:
#: on a loaded machine, the time the run had the processor, an estimate of its time
#: on an idle one (an estimate: other processes still share the caches and the cores)
CPU_SECONDS: dict = {}
#: each round's CPU seconds of :func:`mujoco_seconds`, by (engine, integrator)
CPU_ROUNDS: dict = {}


def preset_inputs(n_ticks):
    dev = get_preset("phantom-premium-1.5")
    mech = dev.mechanism
    joints = ap.device_joint_table(dev)
    k = np.arange(n_ticks)[:, None]
    duty = 0.01 * np.sin(2 * np.pi * np.array([1.0, 2.0, 3.0]) * k * PERIOD)
    return dev, mech, joints, np.ascontiguousarray(duty)


def open_loop(mech, joints, method, n_sub, z, duty, limits=None):
    """``run_open_loop`` (the fused kernel, the device's coupled limits where given):
    the state log and the drive log."""
    n_ticks, n = duty.shape
    log = np.zeros((n_ticks + 1, 3, n))
    drive = np.zeros((n_ticks, len(ap.DRIVE_ROWS), n))
    limits = np.zeros((0, n + 1)) if limits is None else limits
    ap.run_open_loop(method, dynamics_kernel(mech), mech.parameters(), joints, limits, n_sub,
                     PERIOD, z, duty, np.zeros_like(duty), log, drive)
    return log, drive


def engine_seconds(mech, joints, duty, method=ap.METHOD_RK4, n_sub=N_SUB, repeats=5,
                   limits=None):
    """Median wall-clock seconds of ``run_open_loop`` over the duty's ticks."""
    z0 = np.array([[0.0, 0.3, 0.6], [0.0] * 3, [0.0] * 3])
    log = None

    def once():
        nonlocal log
        log, _drive = open_loop(mech, joints, method, n_sub, z0.copy(), duty, limits)

    once()  # compile, or load the cache, outside the timing
    times, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        once()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    CPU_SECONDS[method, n_sub] = float(np.median(cpu))
    return float(np.median(times)), log


def mjcf(mech, dev, integrator):
    """The MJCF of the module docstring."""
    rotor = [d.reflected_inertia for d in dev.joints]
    damping = [d.friction.viscous_damping for d in dev.joints]
    loss = [d.friction.coulomb_torque for d in dev.joints]
    lo = [d.limits.lower_limit for d in dev.joints]
    hi = [d.limits.upper_limit for d in dev.joints]
    m_up = mech.mass_be + mech.mass_c
    com_up = (mech.mass_be * mech.l5 + mech.mass_c * 0.5 * mech.l1) / m_up
    m_fore = mech.mass_a + mech.mass_df
    com_fore = (mech.mass_a * 0.5 * mech.l2 - mech.mass_df * mech.l6) / m_fore

    inertia_up = " ".join(repr(a + b) for a, b in zip(
        (mech.inertia_be_xx, mech.inertia_be_yy, mech.inertia_be_zz),
        (mech.inertia_c_xx, mech.inertia_c_yy, mech.inertia_c_zz), strict=True))
    inertia_fore = " ".join(repr(a + b) for a, b in zip(
        (mech.inertia_a_xx, mech.inertia_a_yy, mech.inertia_a_zz),
        (mech.inertia_df_xx, mech.inertia_df_yy, mech.inertia_df_zz), strict=True))

    def joint(name, axis, j):
        return (f'<joint name="{name}" type="hinge" axis="{axis}" armature="{rotor[j]!r}" '
                f'damping="{damping[j]!r}" frictionloss="{loss[j]!r}" limited="true" '
                f'range="{lo[j]!r} {hi[j]!r}"/>')

    return f"""<mujoco model="phantom-like 3-link arm">
  <compiler angle="radian" balanceinertia="true"/>
  <option timestep="{PERIOD / N_SUB!r}" integrator="{integrator}" gravity="0 0 {-mech.gravity!r}">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="base">
      {joint("yaw", "0 0 1", 0)}
      <inertial pos="0 0 0" mass="1e-3" diaginertia="{mech.inertia_base_yy!r} 1e-6 1e-6"/>
      <body name="upper_arm">
        {joint("shoulder", "1 0 0", 1)}
        <inertial pos="0 {com_up!r} 0" mass="{m_up!r}" diaginertia="{inertia_up}"/>
        <body name="forearm" pos="0 {mech.l1!r} 0">
          {joint("elbow", "1 0 0", 2)}
          <inertial pos="0 0 {-com_fore!r}" mass="{m_fore!r}" diaginertia="{inertia_fore}"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="yaw"/> <motor joint="shoulder"/> <motor joint="elbow"/>
  </actuator>
</mujoco>"""


def mujoco_seconds(mech, dev, integrator, n_steps, repeats=5):
    """Median seconds of ``n_steps`` MuJoCo steps: a C loop (``mujoco.rollout``) and a
    Python loop of ``mj_step`` (one repeat of the latter)."""
    import mujoco
    from mujoco import rollout

    model = mujoco.MjModel.from_xml_string(mjcf(mech, dev, integrator))
    data = mujoco.MjData(model)
    data.qpos[:] = [0.0, 0.3, 0.3]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state0, spec)
    t = np.arange(n_steps)[:, None] * model.opt.timestep
    control = 0.01 * 24.0 * 0.0234 * np.array([13.3, 11.2, 11.2]) * np.sin(
        2 * np.pi * np.array([1.0, 2.0, 3.0]) * t) / 2.18  # about the engine's torques
    control = control[None]
    rollout.rollout(model, data, state0, control[:, :10])  # warm up
    times, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        rollout.rollout(model, data, state0, control)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    CPU_SECONDS["mujoco", integrator] = float(np.median(cpu))
    CPU_ROUNDS["mujoco", integrator] = list(cpu)
    mujoco.mj_setState(model, data, state0, spec)
    t0 = time.perf_counter()
    for k in range(n_steps):
        data.ctrl[:] = control[0, k]
        mujoco.mj_step(model, data)
    loop = time.perf_counter() - t0
    return float(np.median(times)), loop


def free_swing_reference(mech, joints, q0, qd0, seconds):
    r = joints[:, ap.J_RATIO]
    rotor = np.diag(joints[:, ap.J_ROTOR] * r**2)

    def rhs(_t, y):
        q, qd = y[:3], y[3:]
        tau = -mech.bias_torque(q, qd) - mech.gravity_torque(q)
        return np.concatenate([qd, np.linalg.solve(mech.mass_matrix(q) + rotor, tau)])

    n = int(round(seconds / PERIOD))
    sol = solve_ivp(rhs, (0.0, seconds), np.concatenate([q0, qd0]), method="DOP853",
                    rtol=1e-12, atol=1e-14, t_eval=np.arange(n + 1) * PERIOD)
    return sol.y.T, rotor


def potential(mech, q):
    """As tests/test_articulated_plant.py writes it (the bodies' COM heights)."""
    l1, l2, l3, l5, l6 = mech.l1, mech.l2, mech.l3, mech.l5, mech.l6
    return mech.gravity * (mech.mass_a * (l1 * np.sin(q[1]) - 0.5 * l2 * np.cos(q[2]))
                           + mech.mass_c * (0.5 * l1 * np.sin(q[1]) - l3 * np.cos(q[2]))
                           + mech.mass_be * l5 * np.sin(q[1]) + mech.mass_df * l6 * np.cos(q[2]))


def swing_error(mech, joints_free, ref, rotor, method, n_sub):
    n_ticks = ref.shape[0] - 1
    z = np.array([ref[0, :3], ref[0, 3:], [0.0] * 3])
    log, _drive = open_loop(mech, joints_free, method, n_sub, z, np.zeros((n_ticks, 3)))
    travel = np.ptp(ref[:, :3], axis=0)
    err = float(np.max(np.abs(log[:, ap.Z_Q] - ref[:, :3]) / travel))
    e = [0.5 * qd @ (mech.mass_matrix(q) + rotor) @ qd + potential(mech, q)
         for q, qd in zip(log[:, ap.Z_Q], log[:, ap.Z_V], strict=True)]
    pot = [potential(mech, q) for q in ref[:, :3]]
    drift = float(np.max(np.abs(np.array(e) - e[0])) / np.ptp(pot))
    return err, drift


def driven_reference(mech, dev, n_ticks=300):
    """The driven plant of tests/test_articulated_plant.py (friction, damping, stops and
    the current limit off; a duty that changes every tick) by DOP853, tick by tick."""
    joints = ap.device_joint_table(dev)
    joints[:, ap.J_COULOMB] = joints[:, ap.J_STATIC] = joints[:, ap.J_DAMPING] = 0.0
    joints[:, ap.J_LOWER], joints[:, ap.J_UPPER] = -np.inf, np.inf
    joints[:, ap.J_IMAX] = 1e9
    k = np.arange(n_ticks)[:, None]
    duty = 0.01 * np.sin(2 * np.pi * np.array([3.0, 5.0, 7.0]) * k * PERIOD + [0, 1, 2])
    R, L = joints[:, ap.J_R], joints[:, ap.J_L]
    ke, kt, r = joints[:, ap.J_KE], joints[:, ap.J_KT], joints[:, ap.J_RATIO]
    rotor = np.diag(joints[:, ap.J_ROTOR] * r**2)
    supply = joints[:, ap.J_SUPPLY]

    def rhs(_t, y, d):
        q, qd, i = y[:3], y[3:6], y[6:]
        tau = r * kt * i - mech.bias_torque(q, qd) - mech.gravity_torque(q)
        return np.concatenate([qd, np.linalg.solve(mech.mass_matrix(q) + rotor, tau),
                               (d * supply - R * i - ke * r * qd) / L])

    y = np.concatenate([[0.1, 0.2, 0.5], np.zeros(6)])
    ref = [y]
    for tick in range(n_ticks):
        y = solve_ivp(rhs, (0.0, PERIOD), y, method="DOP853", rtol=1e-12, atol=1e-14,
                      args=(duty[tick],)).y[:, -1]
        ref.append(y)
    return joints, np.ascontiguousarray(duty), np.array(ref)


def driven_error(mech, joints, duty, ref, method, n_sub):
    """Max joint error (rad) and current error (A) against :func:`driven_reference`."""
    z = np.array([ref[0, :3], ref[0, 3:6], ref[0, 6:]])
    log, _drive = open_loop(mech, joints, method, n_sub, z, duty)
    return (float(np.max(np.abs(log[:, ap.Z_Q] - ref[:, :3]))),
            float(np.max(np.abs(log[:, ap.Z_I] - ref[:, 6:]))))


def ndof_section() -> None:
    n_ticks = int(round(SECONDS / PERIOD))
    dev, mech, joints, duty = preset_inputs(n_ticks)
    limits = ap.coupled_limit_table(dev)
    n_steps = n_ticks * N_SUB
    print(f"n joints: {dev.name} plant alone (3 drives, Cavusoglu's mechanism through its "
          f"fused kernel, friction, stops and the parallelogram's coupled limits on), "
          f"{SECONDS:g} s at {1 / PERIOD:g} Hz, {N_SUB} sub-steps; wall and CPU "
          f"(time.process_time) seconds, medians of 5:")
    runs = {}
    for name in ("split", "rk4"):
        method = ap.METHODS[name]
        ours, log = engine_seconds(mech, joints, duty, method, limits=limits)
        runs[name] = ours, CPU_SECONDS[method, N_SUB]
        flag = "" if np.all(np.isfinite(log)) else "  (WARNING: the run is not finite)"
        print(f"  hapticlab {name:5s} ({ap.evaluations_per_tick(method, N_SUB):2d} evaluations "
              f"a tick): wall {ours * 1e3:8.2f} ms ({SECONDS / ours:7,.0f} x real time), CPU "
              f"{runs[name][1] * 1e3:8.2f} ms ({SECONDS / runs[name][1]:7,.0f} x real time)"
              f"{flag}")
    mujoco_rk4 = None
    for integrator in ("RK4", "Euler"):
        roll, loop = mujoco_seconds(mech, dev, integrator, n_steps)
        roll_cpu = CPU_SECONDS["mujoco", integrator]
        if integrator == "RK4":
            mujoco_rk4 = roll
        print(f"  MuJoCo {integrator:5s} {n_steps:,} steps of {PERIOD / N_SUB * 1e3:g} ms, C loop "
              f"(rollout): wall {roll * 1e3:8.2f} ms ({SECONDS / roll:7,.0f} x real time), CPU "
              f"{roll_cpu * 1e3:8.2f} ms; Python mj_step loop {loop * 1e3:8.2f} ms")
        for name, (wall, cpu) in runs.items():
            print(f"    hapticlab {name} / MuJoCo {integrator}: wall {wall / roll:6.3f}, CPU "
                  f"{cpu / roll_cpu:6.3f} (below 1: hapticlab is faster)")

    # the error-vs-cost table
    free = ap.device_joint_table(dev)
    free[:, [ap.J_KE, ap.J_KT, ap.J_DAMPING, ap.J_COULOMB, ap.J_STATIC]] = 0.0
    free[:, ap.J_LOWER], free[:, ap.J_UPPER] = -np.inf, np.inf
    ref, rotor = free_swing_reference(mech, free, np.array([0.4, 0.3, 0.6]),
                                      np.array([0.5, 0.0, 0.0]), 2.0)
    driven_joints, driven_duty, driven_ref = driven_reference(mech, dev)
    print("integrators: 10 s run (as above), its time / MuJoCo RK4's | free swing vs DOP853 "
          "over 2 s: max joint error / travel, energy drift / swing | driven 0.3 s vs "
          "DOP853: max joint error (rad), current error (A)")
    for name, method in ap.METHODS.items():
        why = exact_refusal(dev, None, None) if name == "exact" else ""
        if why:  # a linear, decoupled mechanism's method: no figure of it here
            print(f"  {name:5s} not applicable: {why}")
            continue
        for n_sub in (1, 2, 5, 10, 20):
            cost, _ = engine_seconds(mech, joints, duty, method, n_sub, repeats=3)
            err, drift = swing_error(mech, free, ref, rotor, method, n_sub)
            dq, di = driven_error(mech, driven_joints, driven_duty, driven_ref, method, n_sub)
            # RK4 on the current is unstable where h R/L > 2.79 (1 and 2 sub-steps here):
            # the run overflows to a state that is not finite
            driven = (f"{dq:9.2e} {di:9.2e}" if np.isfinite(dq) and np.isfinite(di)
                      else "WARNING: diverged (no figure)")
            print(f"  {name:5s} {n_sub:3d} sub-steps ({ap.evaluations_per_tick(method, n_sub):3d} "
                  f"evaluations a tick): {cost * 1e3:9.2f} ms ({SECONDS / cost:7,.0f} x real "
                  f"time, {cost / mujoco_rk4:6.3f} x MuJoCo) | {err:9.2e} {drift:9.2e} | "
                  f"{driven}")
