"""The n-joint plant's integrator (hapticlab.engine.articulated_plant) against references
that owe it nothing:

* scipy's DOP853 at rtol = 1e-12 on the same ODE written out again here in numpy. For
  the planar double pendulum below, the reference builds ``M(q)`` from its two point
  masses' Jacobians (``M = sum m_k J_k^T J_k``), ``c`` from the Christoffel symbols
  of that ``M`` and ``g`` from the gradient of the potential, the derivatives by the
  complex step (exact to round-off; Squire and Trapp, SIAM Review 40(1), 1998), not
  from the closed forms the compiled kernels use. For the PHANToM it takes ``M``,
  ``c``, ``g`` from the mechanism's Python wrappers (tested against pinocchio in
  tests/test_phantom_model.py), the rotors and the drives written out here;
* closed forms (a joint stuck by dry friction stays still; Coulomb deceleration; the
  stop);
* today's exact-ZOH 1-DoF plant (hapticlab.engine.tick.plant_period) for one joint
  of constant inertia.

The issue's bound: a free swing (no damping, no friction, no command) matches DOP853
to 1e-8 of the travel over 2 s, and its energy drifts less than 1e-7 of its swing.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg.lapack import dposv

from hapticlab.engine import articulated_plant as ap
from hapticlab.engine.discretize import first_order_hold
from hapticlab.engine.tick import (
    P_COULOMB,
    P_GRAVITY,
    P_HAND_B,
    P_HAND_K,
    P_IMAX,
    P_LOCKED,
    P_LOWER_STOP,
    P_RAMP_TIME,
    P_STATIC,
    P_STRIBECK,
    P_SUPPLY,
    P_UPPER_STOP,
    PERIOD_DRIVE_SIZE,
    PLANT_PARAM_SIZE,
    plant_period,
)
from hapticlab.mechanism.base import compose_dynamics, dynamics_kernel

PERIOD = 1e-3
N_SUB = 10

# -- a planar double pendulum (y up), point masses at the links' ends -------------------
# parameters: m1, m2, l1, l2, gravity
PENDULUM = np.array([0.3, 0.2, 0.25, 0.2, 9.81])
PENDULUM.setflags(write=False)


@nb.njit(cache=False)
def pendulum_mass_matrix(p, q, M):
    m1, m2, l1, l2 = p[0], p[1], p[2], p[3]
    c2 = math.cos(q[1])
    M[0, 0] = (m1 + m2) * l1 * l1 + m2 * l2 * l2 + 2.0 * m2 * l1 * l2 * c2
    M[0, 1] = m2 * l2 * l2 + m2 * l1 * l2 * c2
    M[1, 0] = M[0, 1]
    M[1, 1] = m2 * l2 * l2


@nb.njit(cache=False)
def pendulum_bias(p, q, qd, c):
    m2, l1, l2 = p[1], p[2], p[3]
    hs = m2 * l1 * l2 * math.sin(q[1])
    c[0] = -hs * (2.0 * qd[0] * qd[1] + qd[1] * qd[1])
    c[1] = hs * qd[0] * qd[0]


@nb.njit(cache=False)
def pendulum_gravity(p, q, g):
    m1, m2, l1, l2, grav = p[0], p[1], p[2], p[3], p[4]
    g[0] = (m1 + m2) * grav * l1 * math.cos(q[0]) + m2 * grav * l2 * math.cos(q[0] + q[1])
    g[1] = m2 * grav * l2 * math.cos(q[0] + q[1])


def _pendulum_points(q):
    """The two masses' positions (x, y), complex-safe."""
    l1, l2 = PENDULUM[2], PENDULUM[3]
    x1 = l1 * np.cos(q[0])
    y1 = l1 * np.sin(q[0])
    return (x1, y1), (x1 + l2 * np.cos(q[0] + q[1]), y1 + l2 * np.sin(q[0] + q[1]))


def _complex_step(f, q, k, step=1e-30):
    dq = np.zeros(q.size, dtype=complex)
    dq[k] = 1j * step
    return np.imag(f(q.astype(complex) + dq)) / step


def reference_pendulum_mass(q):
    """``sum_k m_k J_k^T J_k``, the Jacobians by the complex step of the positions."""
    q = np.asarray(q)
    M = np.zeros((2, 2), dtype=q.dtype)
    for k, m in enumerate(PENDULUM[:2]):
        def point(qq, k=k):
            return np.array(_pendulum_points(qq)[k])
        J = np.stack([_complex_step(point, q, j) for j in range(2)], axis=1)
        M += m * J.T @ J
    return M


def reference_pendulum_mass_c(q):
    """``M(q)`` written out from the point masses' velocities, complex-safe (for the
    complex step of the Christoffel symbols)."""
    m1, m2, l1, l2 = PENDULUM[:4]
    a, b = q[0], q[0] + q[1]
    # velocities: v1 = l1 qd1 (-sin a, cos a); v2 = v1 + l2 (qd1 + qd2) (-sin b, cos b)
    j1 = np.array([[-l1 * np.sin(a), 0.0 * a], [l1 * np.cos(a), 0.0 * a]])
    j2 = j1 + np.array([[-l2 * np.sin(b), -l2 * np.sin(b)], [l2 * np.cos(b), l2 * np.cos(b)]])
    return m1 * j1.T @ j1 + m2 * j2.T @ j2


def reference_pendulum_potential(q):
    (_, y1), (_, y2) = _pendulum_points(q)
    return PENDULUM[4] * (PENDULUM[0] * y1 + PENDULUM[1] * y2)


def christoffel_bias(mass_c, q, qd):
    """``c_i = sum_jk Gamma_ijk qd_j qd_k`` with ``dM/dq_k`` by the complex step."""
    n = q.size
    dM = np.stack([_complex_step(mass_c, q, k) for k in range(n)])  # dM[k] = dM/dq_k
    c = np.zeros(n)
    for i in range(n):
        for j in range(n):
            for k in range(n):
                gamma = 0.5 * (dM[k][i, j] + dM[j][i, k] - dM[i][j, k])
                c[i] += gamma * qd[j] * qd[k]
    return c


def reference_pendulum_rhs(rotor):
    def rhs(_t, y):
        q, qd = y[:2], y[2:]
        M = reference_pendulum_mass_c(q).real + np.diag(rotor)
        c = christoffel_bias(reference_pendulum_mass_c, q, qd)
        g = np.array([_complex_step(reference_pendulum_potential, q, k) for k in range(2)])
        return np.concatenate([qd, np.linalg.solve(M, -c - g)])
    return rhs


def energy(M, potential, q, qd):
    return 0.5 * qd @ M @ qd + potential


def joint_table(n, **overrides):
    """A drive per joint; by default decoupled (k_t = k_e = 0: the free swing needs the
    windings open, else the shorted motor's back-EMF damps it)."""
    cols = dict(resistance_ohm=2.18, inductance_H=0.238e-3, emf_V_s_per_rad=0.0,
                torque_N_m_per_A=0.0, ratio=1.0, rotor_inertia_kg_m2=0.0,
                damping_N_m_s_per_rad=0.0, supply_voltage_V=24.0, max_current_A=1e9,
                coulomb_friction_N_m=0.0, static_friction_N_m=0.0,
                stribeck_velocity_rad_per_s=1e-3, lower_end_stop_rad=-np.inf,
                upper_end_stop_rad=np.inf)
    cols.update(overrides)
    return ap.pack_joints(**{k: np.broadcast_to(np.asarray(v, dtype=float), (n,))
                             for k, v in cols.items()})


def run(dynamics, p, joints, z0, n_ticks, method=ap.METHOD_RK4, n_sub=N_SUB, duty=None,
        tau_ext=None, limits=None, drive=False):
    """``run_open_loop``'s state log (and its drive log where ``drive``)."""
    n = joints.shape[0]
    z = np.array(z0, dtype=float).reshape(3, n).copy()
    duty = np.zeros((n_ticks, n)) if duty is None else np.ascontiguousarray(duty, dtype=float)
    tau_ext = (np.zeros((n_ticks, n)) if tau_ext is None
               else np.ascontiguousarray(tau_ext, dtype=float))
    limits = np.zeros((0, n + 1)) if limits is None else np.asarray(limits, dtype=float)
    log = np.zeros((n_ticks + 1, 3, n))
    drive_log = np.zeros((n_ticks, len(ap.DRIVE_ROWS), n))
    ap.run_open_loop(method, dynamics, p, joints, limits, n_sub, PERIOD, z, duty, tau_ext, log,
                     drive_log)
    return (log, drive_log) if drive else log


PENDULUM_KERNELS = compose_dynamics(pendulum_mass_matrix, pendulum_bias, pendulum_gravity)


def dop853(rhs, y0, t_end, n_out):
    t = np.linspace(0.0, t_end, n_out)
    sol = solve_ivp(rhs, (0.0, t_end), y0, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=t)
    assert sol.success
    return sol.y.T


# -- the free swing: the bound ---------------------------------------------------
@pytest.mark.parametrize("method", [ap.METHOD_RK4, ap.METHOD_ETD4, ap.METHOD_SPLIT])
def test_pendulum_free_swing_matches_dop853_and_keeps_its_energy(method):
    q0 = np.array([-0.3, 0.8])  # released from rest, off equilibrium (-pi/2, 0)
    rotor = np.array([2e-4, 1e-4])
    joints = joint_table(2, rotor_inertia_kg_m2=rotor)
    n_ticks = 2000  # 2 s
    log = run(PENDULUM_KERNELS, PENDULUM, joints, [q0, [0, 0], [0, 0]], n_ticks, method)
    ref = dop853(reference_pendulum_rhs(rotor), np.concatenate([q0, [0, 0]]), 2.0,
                 n_ticks + 1)
    q_ref = ref[:, :2]
    travel = np.max(q_ref, axis=0) - np.min(q_ref, axis=0)
    err = np.max(np.abs(log[:, ap.Z_Q, :] - q_ref), axis=0)
    assert np.all(err < 1e-8 * travel), (err, travel)
    e = np.array([energy(reference_pendulum_mass_c(q).real + np.diag(rotor),
                         reference_pendulum_potential(q), q, qd)
                  for q, qd in zip(log[:, ap.Z_Q, :], log[:, ap.Z_V, :], strict=True)])
    potential = np.array([reference_pendulum_potential(q) for q in q_ref])
    swing = np.max(potential) - np.min(potential)  # the energy that swings kinetic <-> potential
    assert np.max(np.abs(e - e[0])) < 1e-7 * swing


def test_the_reference_ode_is_the_kernels_ode():
    """The two ways of writing the pendulum agree at a random state (so the DOP853
    comparison compares integrators, not models)."""
    rng = np.random.default_rng(1)
    q, qd = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)
    M = np.empty((2, 2))
    c = np.empty(2)
    g = np.empty(2)
    pendulum_mass_matrix(PENDULUM, q, M)
    pendulum_bias(PENDULUM, q, qd, c)
    pendulum_gravity(PENDULUM, q, g)
    np.testing.assert_allclose(M, reference_pendulum_mass(q), rtol=1e-13)
    np.testing.assert_allclose(c, christoffel_bias(reference_pendulum_mass_c, q, qd),
                               rtol=1e-12, atol=1e-14)
    g_ref = [_complex_step(reference_pendulum_potential, q, k) for k in range(2)]
    np.testing.assert_allclose(g, g_ref, rtol=1e-13)


# -- the PHANToM (helper phantom's mechanism and preset) --------------------------------
def phantom():
    from hapticlab import get_preset

    return get_preset("phantom-premium-1.5")


def phantom_potential(mech, q):
    """``g sum m_k y_k`` of the bodies' COM heights (hapticlab.mechanism.phantom's
    docstring), written out here: the swing's energy."""
    l1, l2, l3, l5, l6 = mech.l1, mech.l2, mech.l3, mech.l5, mech.l6
    y_a = l1 * np.sin(q[1]) - 0.5 * l2 * np.cos(q[2])
    y_c = 0.5 * l1 * np.sin(q[1]) - l3 * np.cos(q[2])
    y_be = l5 * np.sin(q[1])
    y_df = l6 * np.cos(q[2])
    return mech.gravity * (mech.mass_a * y_a + mech.mass_c * y_c + mech.mass_be * y_be
                           + mech.mass_df * y_df)


def phantom_rhs(mech, joints, duty_of_t=None, port_work=False):
    """The plant's ODE written out in numpy, ``y = (q, qd, i)``, and where
    ``port_work`` each joint's port work as three more states, ``w_j' = k_t,j r_j i_j
    qd_j``. M, c, g from the mechanism's three kernels (the ones its ``mass_matrix``,
    ``bias_torque`` and ``gravity_torque`` wrappers call, tested against pinocchio in
    tests/test_phantom_model.py; not the fused kernel the plant calls), called
    directly: the wrappers pack the parameters and check the posture on every call,
    ~0.4 ms an evaluation against ~10 us here, and DOP853 at rtol 1e-12 makes ~90,000
    evaluations in the driven test. ``qdd`` by LAPACK's Cholesky solve (``dposv``; M
    is symmetric positive definite)."""
    R, L = joints[:, ap.J_R], joints[:, ap.J_L]
    ke, kt, r = joints[:, ap.J_KE], joints[:, ap.J_KT], joints[:, ap.J_RATIO]
    rotor = np.diag(joints[:, ap.J_ROTOR] * r**2)
    b, supply = joints[:, ap.J_DAMPING], joints[:, ap.J_SUPPLY]
    n = joints.shape[0]
    p, kernels = mech.parameters(), mech.kernels
    M, c, g = np.empty((n, n)), np.empty(n), np.empty(n)  # the kernels' outputs, reused
    size = 4 * n if port_work else 3 * n

    def rhs(t, y):
        q, qd, i = y[:n].copy(), y[n:2 * n].copy(), y[2 * n:3 * n]
        u = 0.0 if duty_of_t is None else duty_of_t(t) * supply
        kernels.mass_matrix(p, q, M)
        kernels.bias_torque(p, q, qd, c)
        kernels.gravity_torque(p, q, g)
        torque = r * kt * i
        dy = np.empty(size)
        dy[:n] = qd
        _factor, dy[n:2 * n], info = dposv(M + rotor, torque - b * qd - c - g)
        assert info == 0, info  # M not positive definite: a defect of the mechanism
        dy[2 * n:3 * n] = (u - R * i - ke * r * qd) / L
        if port_work:
            dy[3 * n:] = torque * qd
        return dy
    return rhs


def phantom_kernels(mech):
    return dynamics_kernel(mech)


@pytest.mark.parametrize("method", [ap.METHOD_RK4, ap.METHOD_ETD4, ap.METHOD_SPLIT])
def test_phantom_free_swing_matches_dop853_and_keeps_its_energy(method):
    """The issue's bound, on the PHANToM: rotors reflected, windings open, no friction,
    no damping, no stops, released from a posture away from equilibrium with the yaw
    turning (from rest, nothing would turn it: ``c_1 = qd_1 (...)``)."""
    dev = phantom()
    mech = dev.mechanism
    r = np.array([d.reduction for d in dev.joints])
    rotor = np.array([d.motor.rotor_inertia for d in dev.joints])
    joints = joint_table(3, ratio=r, rotor_inertia_kg_m2=rotor)
    q0 = np.array([0.4, 0.3, 0.6])
    qd0 = np.array([0.5, 0.0, 0.0])
    n_ticks = 2000
    log = run(phantom_kernels(mech), mech.parameters(), joints, [q0, qd0, [0] * 3],
              n_ticks, method)
    ref = dop853(phantom_rhs(mech, joints), np.concatenate([q0, qd0, np.zeros(3)]), 2.0,
                 n_ticks + 1)
    q_ref = ref[:, :3]
    travel = np.max(q_ref, axis=0) - np.min(q_ref, axis=0)
    assert np.all(travel > 0.1)  # a real swing of every joint
    err = np.max(np.abs(log[:, ap.Z_Q, :] - q_ref), axis=0)
    assert np.all(err < 1e-8 * travel), (err, travel)
    rot = np.diag(rotor * r**2)
    e = np.array([0.5 * qd @ (mech.mass_matrix(q) + rot) @ qd + phantom_potential(mech, q)
                  for q, qd in zip(log[:, ap.Z_Q, :], log[:, ap.Z_V, :], strict=True)])
    potential = np.array([phantom_potential(mech, q) for q in q_ref])
    swing = np.max(potential) - np.min(potential)
    assert np.max(np.abs(e - e[0])) < 1e-7 * swing


def test_phantom_driven_plant_matches_dop853():
    """The electrical part coupled (the preset's drives; friction, damping and stops
    off, no current limit), a duty that changes every tick: RK4 and ETD4 against DOP853
    over 0.3 s at 10 sub-steps. Measured: RK4 within 3.7e-12 rad and 1.3e-6 A (of a
    current swing above 0.05 A); ETD4 within 2.0e-7 rad and 1.9e-7 A: the exponential
    gets the current's transients 7 times closer, and the mechanics 5e4 times worse,
    which is why RK4 is the default (hapticlab.engine.articulated_plant)."""
    dev = phantom()
    mech = dev.mechanism
    joints = ap.device_joint_table(dev)
    joints[:, ap.J_COULOMB] = joints[:, ap.J_STATIC] = joints[:, ap.J_DAMPING] = 0.0
    joints[:, ap.J_LOWER], joints[:, ap.J_UPPER] = -np.inf, np.inf
    joints[:, ap.J_IMAX] = 1e9
    n_ticks = 300
    k = np.arange(n_ticks)[:, None]
    duty = 0.01 * np.sin(2 * np.pi * np.array([3.0, 5.0, 7.0]) * k * PERIOD + [0, 1, 2])
    q0 = np.array([0.1, 0.2, 0.5])
    z0 = [q0, [0.0] * 3, [0.0] * 3]

    y = np.concatenate([q0, np.zeros(9)])
    ref = [y]
    for tick in range(n_ticks):
        sol = solve_ivp(phantom_rhs(mech, joints, lambda _t, d=duty[tick]: d, port_work=True),
                        (0.0, PERIOD), y, method="DOP853", rtol=1e-12, atol=1e-14)
        y = sol.y[:, -1]
        ref.append(y)
    ref = np.array(ref)
    errors, work_errors = {}, {}
    work_ref = ref[1:, 9:]
    for method in (ap.METHOD_RK4, ap.METHOD_ETD4, ap.METHOD_SPLIT):
        log, drive = run(phantom_kernels(mech), mech.parameters(), joints, z0, n_ticks, method,
                         duty=duty, drive=True)
        errors[method] = (np.max(np.abs(log[:, ap.Z_Q, :] - ref[:, :3])),
                          np.max(np.abs(log[:, ap.Z_I, :] - ref[:, 6:9])))
        work = np.cumsum(drive[:, ap.D_WORK, :], axis=0)
        work_errors[method] = np.max(np.abs(work - work_ref) / np.ptp(work_ref, axis=0))
    # the port work (J), each joint's, against the integral DOP853 carries: measured
    # RK4 2.6e-8, ETD4 1.0e-6, split 7.4e-7 of each joint's work swing (the currents'
    # errors, integrated)
    assert np.all(np.ptp(work_ref, axis=0) > 1e-5)
    assert work_errors[ap.METHOD_RK4] < 1e-7, work_errors
    assert work_errors[ap.METHOD_ETD4] < 5e-6, work_errors
    assert work_errors[ap.METHOD_SPLIT] < 3e-6, work_errors
    current_swing = np.max(np.abs(ref[:, 6:9]))
    assert current_swing > 0.05
    dq_etd, di_etd = errors[ap.METHOD_ETD4]
    dq_rk4, di_rk4 = errors[ap.METHOD_RK4]
    assert dq_rk4 < 2e-11 and di_rk4 < 5e-6, errors
    assert dq_etd < 1e-6 and di_etd < 5e-7, errors
    assert dq_etd > 1e3 * dq_rk4 and di_etd < di_rk4, errors  # the measured trade
    # the split scheme (4 evaluations a tick, not 40): measured 1.0e-7 rad (of travels
    # 0.057, 0.13 and 0.35 rad) and 5.4e-7 A: the mechanics' error is RK4's at the tick
    # rate plus the back-EMF's velocity taken linear over each sub-step
    dq_split, di_split = errors[ap.METHOD_SPLIT]
    assert dq_split < 3e-7 and di_split < 1e-6, errors


# -- one joint of constant inertia against today's exact-ZOH plant -----------------------
ONE_JOINT = np.array([2.0e-3, 0.015])  # link inertia (kg m^2), holding torque (N m)
ONE_JOINT.setflags(write=False)


@nb.njit(cache=False)
def one_mass(p, q, M):
    M[0, 0] = p[0]


@nb.njit(cache=False)
def one_bias(p, q, qd, c):
    c[0] = 0.0


@nb.njit(cache=False)
def one_gravity(p, q, g):
    g[0] = p[1]


ONE_KERNELS = compose_dynamics(one_mass, one_bias, one_gravity)


def today_exact(joints, duty, z0, n_sub=N_SUB):
    """The same joint through hapticlab.engine.tick.plant_period (exact ZOH)."""
    R, L, ke, kt, r, rotor, b, supply, imax = (joints[0, c] for c in (
        ap.J_R, ap.J_L, ap.J_KE, ap.J_KT, ap.J_RATIO, ap.J_ROTOR, ap.J_DAMPING, ap.J_SUPPLY,
        ap.J_IMAX))
    m = ONE_JOINT[0] + rotor * r * r
    A = np.array([[0.0, 1.0, 0.0], [0.0, -b / m, kt * r / m], [0.0, -ke * r / L, -R / L]])
    B = np.array([[0.0, 0.0], [0.0, 1.0 / m], [1.0 / L, 0.0]])
    phi, g0, g1 = first_order_hold(A, B, PERIOD / n_sub)
    plant_p = np.zeros(PLANT_PARAM_SIZE)
    plant_p[P_GRAVITY] = -ONE_JOINT[1]  # today's gravity is the force it adds
    plant_p[P_SUPPLY], plant_p[P_IMAX] = supply, imax
    plant_p[P_COULOMB] = plant_p[P_STATIC] = 0.0
    plant_p[P_STRIBECK] = 1e-3
    plant_p[P_HAND_K] = plant_p[P_HAND_B] = plant_p[P_LOCKED] = plant_p[P_RAMP_TIME] = 0.0
    plant_p[P_LOWER_STOP], plant_p[P_UPPER_STOP] = -np.inf, np.inf
    z = np.array(z0, dtype=float)
    f_ref = np.zeros(n_sub + 1)
    drive = np.zeros(PERIOD_DRIVE_SIZE)
    log = [z.copy()]
    for d in duty:
        plant_period(plant_p, phi, g0, g1, np.zeros((1, 1)), n_sub, PERIOD, z, f_ref, 0,
                     float(d), drive)
        log.append(z.copy())
    return np.array(log)


@pytest.mark.parametrize("method", [ap.METHOD_RK4, ap.METHOD_SPLIT])
@pytest.mark.parametrize("limited", [False, True])
def test_one_joint_reproduces_todays_exact_plant(limited, method):
    """n = 1, constant inertia: RK4 against today's exact ZOH (to what error: the issue
    asks). Measured over 1 s of a 7 Hz duty, 10 sub-steps: 3.3e-13 rad of a 0.43 rad
    travel and 1.9e-7 A of 0.37 A free (RK4's polynomial of h R/L = 0.92 on each tick's
    current transient); with the current limit active (the duty 10 times larger,
    I_max = 0.5 A, reached exactly by both), 8.8e-6 rad of 1.4 rad and 7.9e-6 A: each
    limited sub-step's voltage jump starts a transient that RK4 integrates inexactly."""
    joints = joint_table(1, emf_V_s_per_rad=0.0235, torque_N_m_per_A=0.0234, ratio=11.2,
                         rotor_inertia_kg_m2=1.03e-6, damping_N_m_s_per_rad=5e-4,
                         max_current_A=0.5 if limited else 1e9)
    n_ticks = 1000
    duty = (0.3 if limited else 0.03) * np.sin(2 * np.pi * 7.0 * np.arange(n_ticks) * PERIOD)
    mine = run(ONE_KERNELS, ONE_JOINT, joints, [[0.0], [0.0], [0.0]], n_ticks,
               duty=duty[:, None], method=method)
    today = today_exact(joints, duty, [0.0, 0.0, 0.0])
    dq = np.max(np.abs(mine[:, ap.Z_Q, 0] - today[:, 0]))
    di = np.max(np.abs(mine[:, ap.Z_I, 0] - today[:, 2]))
    travel = np.ptp(today[:, 0])
    assert travel > 0.1
    if limited:
        assert np.max(np.abs(today[:, 2])) == pytest.approx(0.5, abs=1e-12)
        # the limit is met as today's: the end current on the bound, not past it
        assert np.max(np.abs(mine[:, ap.Z_I, 0])) == pytest.approx(0.5, abs=1e-12)
        if method == ap.METHOD_SPLIT:
            # measured 1.9e-7 of the travel and 5.8e-7 A: each limited sub-step's voltage
            # solved exactly (the end current is affine in it), the stages' currents limited
            # alike (hapticlab.engine.articulated_plant._stage_current)
            assert dq < 1e-6 * travel and di < 2e-6
        else:
            assert dq < 3e-5 * travel and di < 3e-5
    elif method == ap.METHOD_SPLIT:
        # measured 8.2e-8 of the travel and 2.8e-7 A: the back-EMF's velocity is taken
        # linear over each sub-step, its slope the sub-step's start acceleration
        assert dq < 3e-7 * travel and di < 1e-6
    else:
        assert dq < 1e-11 * travel and di < 1e-6


# -- friction and stops: closed forms ----------------------------------------------------
@pytest.mark.parametrize("method", [ap.METHOD_RK4, ap.METHOD_SPLIT])
def test_dry_friction_holds_a_joint_below_breakaway_exactly_still(method):
    """A held torque below the static level: no motion at all (Stewart and Trinkle's
    sticking), on both joints of the double pendulum under gravity, its motors driven by
    a held duty; a still winding has no back-EMF, so each carries ``u / R`` (its L / R =
    0.11 ms: settled to round-off within the 50 ms)."""
    kt, R, supply = 0.0234, 2.18, 24.0
    joints = joint_table(2, coulomb_friction_N_m=2.0, static_friction_N_m=2.0,
                         torque_N_m_per_A=kt, emf_V_s_per_rad=0.02346, resistance_ohm=R,
                         supply_voltage_V=supply)
    q0 = np.array([-0.3, 0.8])
    duty = np.array([0.5, -0.5])
    log = run(PENDULUM_KERNELS, PENDULUM, joints, [q0, [0, 0], [0, 0]], 50, method,
              duty=np.tile(duty, (50, 1)))
    g = np.empty(2)
    pendulum_gravity(PENDULUM, q0, g)
    u = duty * supply
    # gravity's and the motors' torques are below the breakaway level
    assert np.all(np.abs(g) + np.abs(kt * u / R) < 2.0)
    assert np.max(np.abs(log[:, ap.Z_Q, :] - q0)) < 1e-14
    assert np.max(np.abs(log[:, ap.Z_V, :])) < 1e-12
    assert np.max(np.abs(log[-1, ap.Z_I, :] - u / R)) < 1e-12


@pytest.mark.parametrize("yaw_share", [0.5, 1.5])
@pytest.mark.parametrize("method", [ap.METHOD_RK4, ap.METHOD_SPLIT])
def test_dry_friction_balances_the_held_torques_of_coupled_joints(method, yaw_share):
    """The PHANToM without gravity at ``q = (0, 0, pi/2)``, where its shoulder and elbow
    are coupled (``M23 = k/2``) and every centrifugal coefficient is zero (``dM11/dq2 =
    dM11/dq3 = 0``), windings open, held torques ``tau = F_c (a, 0.3, -0.4)``. Joints
    below breakaway stay exactly still and their friction torque is the torque it holds,
    ``f_j = tau_j`` (a still joint has no acceleration); the yaw at ``a = 1.5`` slips
    with ``f_1 = F_c`` and ``qdd_1 = (tau_1 - F_c) / (M11 + J_rotor r^2)``, a constant
    (``M11`` depends on ``q2, q3`` alone); at ``a = 0.5`` all three stick."""
    from hapticlab.mechanism.phantom import PhantomPremium15

    mech = PhantomPremium15(gravity=0.0)
    fc, rotor, ratio = 0.01, 1.03e-6, 11.2
    joints = joint_table(3, coulomb_friction_N_m=fc, static_friction_N_m=fc,
                         rotor_inertia_kg_m2=rotor, ratio=ratio)
    q0 = np.array([0.0, 0.0, 0.5 * math.pi])
    tau = fc * np.array([yaw_share, 0.3, -0.4])
    n_ticks = 50
    log, drive = run(dynamics_kernel(mech), mech.parameters(), joints, [q0, [0] * 3, [0] * 3],
                     n_ticks, method, tau_ext=np.tile(tau, (n_ticks, 1)), drive=True)
    assert mech.mass_matrix(q0)[1, 2] > 1e-4  # coupled
    held = slice(0, 3) if yaw_share < 1.0 else slice(1, 3)
    assert np.all(log[:, ap.Z_Q, held] == q0[held])
    assert np.all(log[:, ap.Z_V, held] == 0.0)
    np.testing.assert_allclose(drive[:, ap.D_FRICTION, held], np.tile(tau[held], (n_ticks, 1)),
                               rtol=0, atol=1e-9 * fc)
    if yaw_share > 1.0:
        t = np.arange(n_ticks + 1) * PERIOD
        qdd = (tau[0] - fc) / (mech.mass_matrix(q0)[0, 0] + rotor * ratio**2)
        np.testing.assert_allclose(drive[:, ap.D_FRICTION, 0], fc, rtol=1e-12)
        # to 1e-9: the split scheme's stages see the still joints' trial motion (~H^2 qdd)
        np.testing.assert_allclose(log[:, ap.Z_V, 0], qdd * t, rtol=1e-9, atol=0)
        np.testing.assert_allclose(log[:, ap.Z_Q, 0], 0.5 * qdd * t**2, rtol=1e-9, atol=0)


# a constant, fully coupled 3 x 3 mass matrix (symmetric positive definite), no bias, no
# gravity: p holds its six entries M00, M11, M22, M01, M02, M12
COUPLED = np.array([3.0e-3, 2.0e-3, 1.5e-3, 0.8e-3, 0.6e-3, -0.5e-3])
COUPLED.setflags(write=False)


@nb.njit(cache=False)
def coupled_dynamics(p, q, qd, M, c, g):
    """The fused kernel (one compile, not four): ``M`` from ``p``, ``c = g = 0``."""
    M[0, 0], M[1, 1], M[2, 2] = p[0], p[1], p[2]
    M[0, 1] = M[1, 0] = p[3]
    M[0, 2] = M[2, 0] = p[4]
    M[1, 2] = M[2, 1] = p[5]
    c[:] = 0.0
    g[:] = 0.0


@pytest.mark.parametrize("first_share", [0.5, 1.5])
@pytest.mark.parametrize("method", [ap.METHOD_RK4, ap.METHOD_SPLIT])
def test_dry_friction_of_fully_coupled_joints_is_the_static_balance(method, first_share):
    """Three joints coupled through every entry of a constant ``M``, held torques ``tau
    = F_c (a, 0.3, -0.4)``. All stuck (``a = 0.5``): ``f = tau``. Joint 0 slipping
    (``a = 1.5``), joints 1 and 2 still: ``M (qdd_0, 0, 0) = tau - f`` gives ``qdd_0 =
    (tau_0 - F_c) / M00`` and the still joints' ``f_k = tau_k - M_k0 qdd_0``."""
    fc = 0.01
    joints = joint_table(3, coulomb_friction_N_m=fc, static_friction_N_m=fc)
    tau = fc * np.array([first_share, 0.3, -0.4])
    n_ticks = 20
    log, drive = run(coupled_dynamics, COUPLED, joints, [[0.1, 0.2, 0.3], [0] * 3, [0] * 3],
                     n_ticks, method, tau_ext=np.tile(tau, (n_ticks, 1)), drive=True)
    M = np.array([[COUPLED[0], COUPLED[3], COUPLED[4]], [COUPLED[3], COUPLED[1], COUPLED[5]],
                  [COUPLED[4], COUPLED[5], COUPLED[2]]])
    if first_share < 1.0:
        qdd0, f = 0.0, tau
    else:
        qdd0 = (tau[0] - fc) / M[0, 0]
        f = np.array([fc, tau[1] - M[1, 0] * qdd0, tau[2] - M[2, 0] * qdd0])
        assert np.all(np.abs(f[1:]) < fc)  # so joints 1 and 2 do stick
    np.testing.assert_allclose(drive[:, ap.D_FRICTION, :], np.tile(f, (n_ticks, 1)),
                               rtol=0, atol=1e-9 * fc)
    t = np.arange(n_ticks + 1) * PERIOD
    np.testing.assert_allclose(log[:, ap.Z_V, 0], qdd0 * t, rtol=0, atol=1e-12)
    assert np.all(log[:, ap.Z_V, 1:] == 0.0)
    assert np.all(log[:, ap.Z_Q, 1:] == [0.2, 0.3])


@pytest.mark.parametrize("method", [ap.METHOD_RK4, ap.METHOD_SPLIT])
def test_coulomb_friction_decelerates_one_joint_as_the_closed_form(method):
    """``qd(t) = qd0 - (F_c / m) t`` until rest, ``q(t) = qd0 t - F_c t^2 / (2 m)``, then
    still: one joint of constant inertia, no other torque."""
    p = np.array([2.0e-3, 0.0])
    p.setflags(write=False)
    fc, qd0 = 0.01, 3.0
    joints = joint_table(1, coulomb_friction_N_m=fc, static_friction_N_m=fc)
    log = run(ONE_KERNELS, p, joints, [[0.0], [qd0], [0.0]], 1000, method)
    t = np.arange(1001) * PERIOD
    m = p[0]
    t_stop = qd0 * m / fc
    moving = t < t_stop
    np.testing.assert_allclose(log[moving, ap.Z_V, 0], qd0 - fc / m * t[moving],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(log[:, ap.Z_Q, 0],
                               np.where(moving, qd0 * t - fc * t**2 / (2 * m),
                                        qd0**2 * m / (2 * fc)), rtol=0, atol=1e-12)
    assert np.all(log[~moving, ap.Z_V, 0] == 0.0)


@pytest.mark.parametrize("method", [ap.METHOD_RK4, ap.METHOD_SPLIT])
def test_a_joint_pushed_into_its_stop_rests_on_it(method):
    """A held torque ``tau`` from rest reaches the stop ``d`` away at
    ``t* = sqrt(2 d m / tau)``, then rests on it with no velocity into it."""
    p = np.array([2.0e-3, 0.0])
    p.setflags(write=False)
    tau, stop = 0.02, 0.5
    joints = joint_table(1, upper_end_stop_rad=stop)
    n_ticks = 800
    log = run(ONE_KERNELS, p, joints, [[0.0], [0.0], [0.0]], n_ticks,
              method=method, tau_ext=np.full((n_ticks, 1), tau))
    t = np.arange(n_ticks + 1) * PERIOD
    t_hit = math.sqrt(2 * stop * p[0] / tau)
    before = t < t_hit - PERIOD
    np.testing.assert_allclose(log[before, ap.Z_Q, 0], tau / p[0] * t[before]**2 / 2,
                               rtol=0, atol=1e-12)
    after = t > t_hit + PERIOD
    assert np.all(log[after, ap.Z_Q, 0] == stop)
    assert np.all(log[after, ap.Z_V, 0] == 0.0)
    assert np.all(log[:, ap.Z_Q, 0] <= stop)


def test_the_joint_table_is_the_presets_drives():
    dev = phantom()
    table = ap.device_joint_table(dev)
    assert table.shape == (3, ap.JOINT_PARAM_SIZE)
    np.testing.assert_array_equal(table[:, ap.J_RATIO], [13.3, 11.2, 11.2])
    assert table[0, ap.J_KT] == 0.0234 and table[0, ap.J_R] == 2.18
    assert table[2, ap.J_UPPER] == pytest.approx(math.radians(214.0))


@pytest.mark.parametrize("z", [-0.5, -0.916, -1.0, -1.01, -3.0, -9.16])
def test_the_phi_functions_are_their_closed_forms(z):
    """``phi_1 = (e^z - 1)/z``, ``phi_2 = (e^z - 1 - z)/z^2``, ``phi_3 = (e^z - 1 - z -
    z^2/2)/z^3`` (Hochbruck and Ostermann, Acta Numerica 19, 2010, eq. 2.10), in exact
    rational arithmetic on a 40-term Taylor series of e^z (its remainder below 1e-30)."""
    from fractions import Fraction

    zf = Fraction(z)
    exp = sum(zf**m / math.factorial(m) for m in range(60))
    expected = [(exp - 1) / zf, (exp - 1 - zf) / zf**2, (exp - 1 - zf - zf**2 / 2) / zf**3]
    np.testing.assert_allclose(ap._phi(z), [float(e) for e in expected], rtol=1e-13)


# -- coupled limits, divergence, the two calls -------------------------------------------
@nb.njit(cache=False)
def two_mass(p, q, M):
    M[0, 0] = p[0]
    M[0, 1] = M[1, 0] = 0.0
    M[1, 1] = p[1]


@nb.njit(cache=False)
def two_zero(p, q, out):
    out[0] = out[1] = 0.0


@nb.njit(cache=False)
def two_bias(p, q, qd, c):
    c[0] = c[1] = 0.0


TWO_KERNELS = compose_dynamics(two_mass, two_bias, two_zero)


@pytest.mark.parametrize("method", [ap.METHOD_RK4, ap.METHOD_SPLIT])
def test_a_coupled_limit_is_the_plastic_impact_of_two_bodies(method):
    """Two free joints of inertias ``m0``, ``m1``, the limit ``q1 - q0 <= u``; joint 1
    moves at ``V`` toward it, joint 0 at rest. Derived by hand: the constraint's
    impulse acts on the two joints equally and oppositely, so ``m0 qd0 + m1 qd1`` is
    kept and, plastic, both end at ``m1 V / (m0 + m1)``; the mass-weighted centre
    ``X = m1 V t / (m0 + m1)`` moves uniformly all through, and after the impact
    ``q0 = X - m1 u / (m0 + m1)``, ``q1 = X + m0 u / (m0 + m1)``; before it
    ``q = (0, V t)``. The impact at ``t* = u / V`` falls inside a sub-step."""
    m0, m1, V, u = 2.0e-3, 1.0e-3, 2.0, 0.1037
    p = np.array([m0, m1])
    p.setflags(write=False)
    joints = joint_table(2)
    n_ticks = 200
    log, drive = run(TWO_KERNELS, p, joints, [[0.0, 0.0], [0.0, V], [0.0, 0.0]], n_ticks,
                     method, limits=[[-1.0, 1.0, u]], drive=True)
    t = np.arange(n_ticks + 1) * PERIOD
    t_hit = u / V
    after = t > t_hit
    X = m1 * V * t / (m0 + m1)
    q0 = np.where(after, X - m1 * u / (m0 + m1), 0.0)
    q1 = np.where(after, X + m0 * u / (m0 + m1), V * t)
    np.testing.assert_allclose(log[:, ap.Z_Q, 0], q0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(log[:, ap.Z_Q, 1], q1, rtol=0, atol=1e-12)
    v_common = m1 * V / (m0 + m1)
    np.testing.assert_allclose(log[after, ap.Z_V, :], v_common, rtol=1e-12)
    np.testing.assert_array_equal(log[~after, ap.Z_V, :], [[0.0, V]] * int(np.sum(~after)))
    # the tick of the impact flags both joints, and the first tick does not
    hit = int(t_hit / PERIOD)
    assert np.all(drive[hit, ap.D_END_STOP] == 1.0) and np.all(drive[0, ap.D_END_STOP] == 0.0)


def test_the_phantom_s_coupled_limits_are_the_device_s():
    """The table :func:`ap.coupled_limit_table` packs is the preset's declaration (the
    parallelogram, hapticlab.device.presets: q2 - q3 <= 65 deg, q3 - q2 <= 55 deg), and
    a PHANToM whose forearm is flung up ends on ``q3 - q2 = 55 deg``, not past it."""
    dev = phantom()
    table = ap.coupled_limit_table(dev)
    np.testing.assert_array_equal(table, [[0.0, 1.0, -1.0, math.radians(65.0)],
                                          [0.0, -1.0, 1.0, math.radians(55.0)]])
    mech = dev.mechanism
    joints = ap.device_joint_table(dev)
    log = run(phantom_kernels(mech), mech.parameters(), joints,
              [[0.0, 0.0, 0.8], [0.0, 0.0, 40.0], [0.0] * 3], 100, ap.METHOD_SPLIT,
              limits=table)
    gap = log[:, ap.Z_Q, 2] - log[:, ap.Z_Q, 1]
    assert np.max(gap) <= math.radians(55.0) + 1e-12
    assert np.max(gap) > math.radians(55.0) - 1e-12  # it got there, and rests on it


def test_rk4_past_its_stability_bound_gives_a_non_finite_state_not_an_exception():
    """RK4 on the current is unstable where ``h R / L > 2.79`` (its stability interval
    on the negative real axis): one sub-step of the PHANToM's 1 ms tick is ``h R / L =
    9.16``. The run overflows; it must end with a state that is not finite (the
    caller's sign of divergence), not a ZeroDivisionError from a zero pivot. (The
    driven plant of :func:`test_phantom_driven_plant_matches_dop853`: with the preset's
    current limit and stops on, they hold the run bounded, if wrong.)"""
    dev = phantom()
    mech = dev.mechanism
    joints = ap.device_joint_table(dev)
    joints[:, ap.J_COULOMB] = joints[:, ap.J_STATIC] = joints[:, ap.J_DAMPING] = 0.0
    joints[:, ap.J_LOWER], joints[:, ap.J_UPPER] = -np.inf, np.inf
    joints[:, ap.J_IMAX] = 1e9
    r_over_l = joints[0, ap.J_R] / joints[0, ap.J_L]
    assert PERIOD * r_over_l > 2.79
    n_ticks = 300
    k = np.arange(n_ticks)[:, None]
    duty = 0.01 * np.sin(2 * np.pi * np.array([3.0, 5.0, 7.0]) * k * PERIOD)
    log = run(phantom_kernels(mech), mech.parameters(), joints,
              [[0.1, 0.2, 0.5], [0.0] * 3, [0.0] * 3], n_ticks, ap.METHOD_RK4, n_sub=1,
              duty=duty)
    assert not np.all(np.isfinite(log[-1]))
    assert np.all(np.isfinite(log[0]))


@pytest.mark.parametrize("method", [ap.METHOD_RK4, ap.METHOD_SPLIT])
def test_port_work_balances_kinetic_energy_and_coulomb_friction(method):
    """The work-energy theorem on one driven joint of constant inertia ``m`` (rotor in),
    no damping or gravity, Coulomb friction ``F_c`` and a held duty that drives it
    one way all through (it never stops, so friction takes ``F_c`` times the distance):
    ``sum W_port = m (v_end^2 - v_0^2) / 2 + F_c (q_end - q_0)``."""
    fc = 0.01
    joints = joint_table(1, emf_V_s_per_rad=0.0235, torque_N_m_per_A=0.0234, ratio=11.2,
                         rotor_inertia_kg_m2=1.03e-6, coulomb_friction_N_m=fc,
                         static_friction_N_m=fc)
    p = np.array([2.0e-3, 0.0])
    p.setflags(write=False)
    n_ticks = 200
    log, drive = run(ONE_KERNELS, p, joints, [[0.0], [1.0], [0.0]], n_ticks, method,
                     duty=np.full((n_ticks, 1), 0.1), drive=True)
    v, q = log[:, ap.Z_V, 0], log[:, ap.Z_Q, 0]
    assert np.all(np.diff(v) > 0.0)  # driven one way all through
    m = p[0] + 1.03e-6 * 11.2**2
    balance = 0.5 * m * (v[-1] ** 2 - v[0] ** 2) + fc * (q[-1] - q[0])
    work = np.sum(drive[:, ap.D_WORK, 0])
    # measured 4.8e-8 (RK4: its friction step is first order) and 8.6e-9 (split) of it;
    # with the sign of RK4's friction share flipped, or of the work of friction's change
    # of current (its back-EMF term), the bound fails (mutation run)
    assert abs(work - balance) < 1e-6 * balance, (work, balance)
