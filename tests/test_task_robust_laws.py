"""The n-joint adaptive, disturbance-observer and voltage-profile laws
(hapticlab.controllers.task_robust_laws) against independent references:

* n = 1: the 1-DoF kernels of the same architectures, on a one-joint device whose
  joint is the motor shaft (J = P), to 1e-12 relative over several ticks;
* the observer's transfer functions, derived here, evaluated with python-control;
* the adaptation's closed form (the batch weighted least squares that recursive least
  squares equals on noise-free data) on a closed-form plant written here;
* a plain-numpy restatement of each law's equations (docstring) on the PHANToM at random
  measurements, its filters discretized by scipy, not python-control.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.signal

from hapticlab import get_preset
from hapticlab.controllers import REGISTRY
from hapticlab.controllers.task_robust_laws import TASK_LAWS
from hapticlab.controllers.task_robust_laws import TaskAdaptiveCompensatedImpedance as Adaptive
from hapticlab.controllers.task_robust_laws import TaskDisturbanceObserverImpedance as Observer
from hapticlab.controllers.task_robust_laws import TaskVoltageProfile as Profile
from hapticlab.device.as_articulated import as_articulated
from hapticlab.device.sensors import ForceSensor
from hapticlab.environment import Environment
from hapticlab.environment.objects import Wall
from hapticlab.environment.plane import Plane, planes_force, planes_table
from hapticlab.errors import ParameterError
from hapticlab.signals import Chirp, Hold, Ramp

T = 1e-3
RNG_SEED = 20


def one_joint(device):
    """The 1-DoF ``device`` as one joint, the motor shaft (helper ndev's rule: x = P q,
    friction F P, viscous b P^2, the same motor, sensors and clock)."""
    return as_articulated(device)


def kth(**overrides):
    """The thesis's device with P = 2^-10 m/rad: ``x / P``, ``m P^2`` and ``P F`` are then
    exact in floating point, so the n = 1 comparisons see the laws, not the last bit of
    the unit change (the observer has a pole at z = 1, its integral action, and with the
    preset's P accumulates that bit: about 1e-13 of the duty a tick)."""
    return get_preset("kth-ballscrew").with_overrides(
        {"pitch": 2.0 * math.pi / 1024.0, **overrides})


WALL = Wall(0.0002, 1.0, 2.0e4, 30.0)  # at +0.2 mm, blocks +x


def paired_measurements(device, law, ticks, rng, gravity=0.0, scale=1.0):
    """Random 1-DoF measurements (x around the wall, v, i, F) and the n = 1 task-space
    ones of the same instant (q = x / P, J = P)."""
    P = device.ratio
    t = np.arange(ticks) * T
    x = 0.0002 + scale * (0.0005 * np.sin(2 * np.pi * 7 * t) + 1e-7 * rng.standard_normal(ticks))
    x[0] = 0.0  # the 1-DoF observer starts its filters at zero, the n-joint one at q_m(0)
    v = scale * (0.02 * np.cos(2 * np.pi * 7 * t) + 0.005 * rng.standard_normal(ticks))
    i = scale * 0.5 * rng.standard_normal(ticks)
    f = scale * 3.0 * rng.standard_normal(ticks)
    one = np.zeros((ticks, 5))
    one[:, 0], one[:, 1], one[:, 2], one[:, 3], one[:, 4] = t, x, v, i, f
    L = law.measurement_layout
    task = np.zeros((ticks, L.size))
    for k in range(ticks):
        m = task[k]
        m[L.offset("time")] = t[k]
        m[L.offset("joint_position_rad")] = x[k] / P
        m[L.offset("joint_velocity_rad_per_s")] = v[k] / P
        m[L.offset("current_A")] = i[k]
        m[L.offset("force_N")] = f[k]
        m[L.offset("tcp_position_m")] = x[k]
        m[L.offset("tcp_velocity_m_per_s")] = v[k]
        m[L.offset("jacobian")] = P
        m[L.offset("gravity_torque_N_m")] = gravity
    return one, task


def run_pair(ctrl, law, one, task):
    s1, sn = ctrl.initial_state(), law.initial_state()
    o1, on = [], []
    for k in range(one.shape[0]):
        o1.append(ctrl.step(s1, np.ascontiguousarray(one[k])).copy())
        on.append(law.step(sn, np.ascontiguousarray(task[k])).copy())
    return np.array(o1), np.array(on)


def table_of(wall):
    return planes_table([Plane(normal=(-wall.side,), position=-wall.side * wall.position,
                               stiffness=wall.stiffness, damping=wall.damping)], 1)


def close(a, b, rel=1e-12):
    a, b = np.asarray(a), np.asarray(b)
    scale = max(np.max(np.abs(b)), 1e-300)
    assert np.max(np.abs(a - b)) <= rel * scale, (a, b)


@pytest.mark.parametrize("gravity_model", [False, True])
def test_adaptive_n1_is_the_1dof_law(gravity_model):
    """Estimates in joint units (I = m P^2, b = b P^2, tau_c = F_c P, tau_0 = g_0 P) and
    duties equal the 1-DoF law's, with P(0) = p0 diag(P^2, P^2, 1, 1) (the 1-DoF p0 I
    transformed) and w_b = v_b / P. With the gravity model, the holding torque g of the
    0.3 rad slope is known: the offset starts (and stays) g below the 1-DoF's weight."""
    dev1 = kth(inclination=0.3, counts_per_rev=0)
    P = dev1.ratio
    devn = one_joint(dev1)
    g = -dev1.gravity_force * P
    cls = REGISTRY["adaptive-compensated-impedance"]
    p1 = cls.Params(initial_weight=1.5)
    ctrl = cls(p1, dev1, Environment((WALL,)), T)
    pn = Adaptive.Params(
        initial_inertia=p1.initial_mass * P**2, initial_damping=p1.initial_damping * P**2,
        initial_coulomb=p1.initial_coulomb * P,
        initial_offset=1.5 * P - (g if gravity_model else 0.0),
        initial_covariance=[p1.initial_covariance * P**2] * 2 + [p1.initial_covariance] * 2,
        velocity_band=p1.velocity_band / P, gravity_model=gravity_model)
    law = Adaptive(pn, devn, table_of(WALL), T)
    one, task = paired_measurements(dev1, law, 40, np.random.default_rng(RNG_SEED), g)
    o1, on = run_pair(ctrl, law, one, task)
    O = law.output
    close(on[:, O.offset("duty")], o1[:, 0])
    close(on[:, O.offset("environment_force_N")], o1[:, 1])
    close(on[:, O.offset("compensation_torque_N_m")], P * o1[:, 2])
    close(on[:, O.offset("inertia_estimate_kg_m2")], P**2 * o1[:, 3])
    close(on[:, O.offset("damping_estimate_N_m_s_per_rad")], P**2 * o1[:, 4])
    close(on[:, O.offset("coulomb_estimate_N_m")], P * o1[:, 5])
    shift = g if gravity_model else 0.0
    close(on[:, O.offset("offset_estimate_N_m")] + shift, P * o1[:, 6])
    assert np.ptp(o1[:, 3]) > 1.0  # the estimates moved: the test compares an adaptation


class _Repacked:
    """``law`` with its observer's filters replaced by the 1-DoF controller's, the position
    filter's output row scaled by P^2 (exact: P is a power of two)."""

    def __init__(self, law, ctrl, P):
        from hapticlab.controllers import disturbance_observer as one
        from hapticlab.controllers import task_robust_laws as tr
        from hapticlab.controllers.filters import FILTER

        f = FILTER.sized()
        qx = np.array(ctrl.packed[one._QX:one._QF])
        for name in ("c", "d"):
            qx[f.slice(name)] *= P**2
        p = np.array(law.packed)
        base = tr._D_JOINT
        self.own_qx = p[base + tr._DJ_QX:base + tr._DJ_REST].copy()
        self.own_qf = p[base + tr._DJ_QF:base + tr._DJ_LOOP].copy()
        p[base + tr._DJ_QX:base + tr._DJ_REST] = qx
        p[base + tr._DJ_QF:base + tr._DJ_LOOP] = ctrl.packed[one._QF:one._LOOP]
        self.qx, self.qf = qx, np.array(ctrl.packed[one._QF:one._LOOP])
        p.setflags(write=False)
        self.p, self.law = p, law
        self.initial_state, self.output = law.initial_state, law.output

    def step(self, s, m):
        out = np.zeros(self.law.output.size)
        self.law.kernel(self.p, s, self.law.environment_table, m, out)
        return out


@pytest.mark.parametrize("current_loop", [False, True])
def test_observer_n1_is_the_1dof_law(current_loop):
    """d = P d_1dof and the duties equal. Two parts: the law's filters, discretized by
    python-control in joint units, are the 1-DoF's scaled to 1e-12 (not to the last bit:
    python-control balances the realization, which depends on the units); with those
    scaled filters the kernel is the 1-DoF kernel to 1e-12 over 40 ticks. (Run with its
    own filters the two drift apart by about 1e-11 of the duty a tick: the observer's
    loop ``1 / (1 - z^-1 Q)`` has a pole at z = 1, its integral action, which sums the
    coefficients' last bits.)"""
    dev1 = kth(counts_per_rev=0)
    P = dev1.ratio
    cls = REGISTRY["disturbance-observer-impedance"]
    ctrl = cls(cls.Params(current_loop=current_loop), dev1, Environment((WALL,)), T)
    law = _Repacked(Observer(Observer.Params(current_loop=current_loop), one_joint(dev1),
                             table_of(WALL), T), ctrl, P)
    close(law.own_qx, law.qx)
    close(law.own_qf, law.qf)
    one, task = paired_measurements(dev1, law.law, 40, np.random.default_rng(RNG_SEED + 1))
    o1, on = run_pair(ctrl, law, one, task)
    O = law.output
    close(on[:, O.offset("duty")], o1[:, 0])
    close(on[:, O.offset("environment_force_N")], o1[:, 1])
    close(on[:, O.offset("disturbance_estimate_N_m")], P * o1[:, 2])
    close(on[:, O.offset("torque_command_N_m")], P * o1[:, 3])
    close(on[:, O.offset("current_reference_A")], o1[:, 4])
    assert np.ptp(o1[:, 2]) > 0.0


def test_observer_gravity_model_adds_the_holding_torque_only():
    dev1 = kth(counts_per_rev=0, inclination=0.3)
    P, m = dev1.ratio, dev1.motor
    g = -dev1.gravity_force * P
    cls = REGISTRY["disturbance-observer-impedance"]
    ctrl = cls(cls.Params(), dev1, Environment((WALL,)), T)
    law = _Repacked(Observer(Observer.Params(), one_joint(dev1), table_of(WALL), T), ctrl, P)
    one, task = paired_measurements(dev1, law.law, 30, np.random.default_rng(RNG_SEED + 2), g,
                                    scale=0.01)
    o1, on = run_pair(ctrl, law, one, task)
    assert np.abs(o1[:, 4]).max() < 0.9 * m.max_current  # no tick at the limit
    O = law.output
    close(on[:, O.offset("disturbance_estimate_N_m")], P * o1[:, 2])
    close(on[:, O.offset("duty")] - m.resistance * g / (m.torque_constant * 15.4), o1[:, 0],
          rel=1e-11)


def test_voltage_profile_n1_is_the_1dof_law():
    dev1 = kth()
    cls = REGISTRY["voltage-profile"]
    chirp = Chirp(0.3, 1.0, 40.0, 0.05)
    ctrl = cls(cls.Params(profile=chirp, duration=0.05), dev1, Environment(()), T)
    law = Profile(Profile.Params(profile=chirp, duration=0.05), one_joint(dev1),
                  planes_table([], 1), T)
    one, task = paired_measurements(dev1, law, 60, np.random.default_rng(0))  # past the end
    o1, on = run_pair(ctrl, law, one, task)
    close(on[:, law.output.offset("duty")], o1[:, 0])
    assert np.ptp(o1[:, 0]) > 0.1


# -- the observer's transfer functions (python-control) -------------------------------------
def _steady_gain(u, y, w):
    """The complex gain of y over u, both sinusoids of frequency w at the ticks, fitted by
    least squares over the given samples beside a constant and a ramp (what a pole at
    z = 1, the observer's integral action, leaves of the start)."""
    k = np.arange(u.size)
    basis = np.stack([np.cos(w * T * k), np.sin(w * T * k), np.ones(u.size), k * T], axis=1)
    cu = np.linalg.lstsq(basis, u, rcond=None)[0][:2]
    cy = np.linalg.lstsq(basis, y, rcond=None)[0][:2]
    return complex(cy[0], -cy[1]) / complex(cu[0], -cu[1])


@pytest.mark.parametrize("w", [20.0, 150.0])
def test_observer_transfer_functions_against_python_control(w):
    """One joint, no plane, no gravity, no current limit reached. With ``tau' = tau_m - g``
    the law is ``d = Qx q - Q (z^-1 tau' + tau_s)``, ``tau' = -d``: from the joint angle
    ``tau'/q = -Qx / (1 - z^-1 Q)``, from the sensed torque ``tau'/tau_s = Q / (1 - z^-1
    Q)``, ``Qx = Q (I_n s^2 + b_n s)``. A Tustin filter at ``z = e^{jwT}`` is its
    continuous transfer function at ``w' = (2/T) tan(wT/2)`` (python-control's evalfr)."""
    import control as ct

    dev = dataclasses.replace(get_preset("phantom-premium-1.5"),
                              force_sensor=ForceSensor(force_filter_cutoff=0.0))
    prm = Observer.Params(observer_bandwidth=80.0, observer_damping=0.6)
    law = Observer(prm, dev, planes_table([], 3), T)
    I_n, b_n = prm.nominal(dev)
    wq, zq = 80.0, 0.6
    Q = ct.tf([wq * wq], [1.0, 2 * zq * wq, wq * wq])
    wp = 2.0 / T * math.tan(w * T / 2.0)
    zinv = np.exp(-1j * w * T)
    L, O = law.measurement_layout, law.output
    ticks = 3000
    k = np.arange(ticks)
    for path in ("angle", "sensed"):
        s = law.initial_state()
        u = np.zeros(ticks)
        y = np.zeros((ticks, 3))
        for i in range(ticks):
            m = law.new_measurement()
            m[L.slice("jacobian")] = np.eye(3).ravel()  # tau_s = F_s
            value = 1e-3 * np.sin(w * T * k[i])
            if path == "angle":
                m[L.slice("joint_position_rad")] = value
            else:
                m[L.slice("force_N")] = 0.01 * np.sin(w * T * k[i])
                value = 0.01 * np.sin(w * T * k[i])
            u[i] = value
            y[i] = law.step(s, m)[O.slice("torque_command_N_m")]
        for j in range(3):
            q_c = complex(ct.evalfr(Q, 1j * wp))
            if path == "angle":
                qx_c = complex(ct.evalfr(Q * ct.tf([I_n[j], b_n[j], 0.0], [1.0]), 1j * wp))
                expected = -qx_c / (1.0 - zinv * q_c)
            else:
                expected = q_c / (1.0 - zinv * q_c)
            got = _steady_gain(u[1500:], y[1500:, j], w)
            assert abs(got - expected) <= 1e-6 * abs(expected), (path, j, got, expected)


# -- the adaptation's closed form on a closed-form plant -----------------------------------
def test_adaptive_estimates_follow_the_batch_least_squares_closed_form():
    """Each PHANToM joint as its own closed-form plant: inertia I_j, a constant load
    torque G_j (a gravity the law's model gets 80 % of), an ideal current (the current
    measured at tick k is the one asked at k - 1, which acted over the period), a hand
    torque h (5 Hz, a cosine: the joints swing both ways, so that sat(qd / w_b) is not the
    constant regressor; sensed at the end of the period it acts over), no friction:
    qd_(k+1) = qd_k + T (tau_m,k + h_(k+1) - G_j) / I_j, held still before t = 0.
    Then ``y_k = tau_m,(k-1) + h_k - 0.8 G_j = I_j acc_k + 0.2 G_j`` exactly, and
    recursive least squares with forgetting equals its batch form (Astrom and
    Wittenmark, *Adaptive Control*, section 2.2):
    ``P_k^-1 = lam^k P_0^-1 + sum_i lam^(k-i) phi_i phi_i^T`` and
    ``P_k^-1 (theta_k - theta*) = lam^k P_0^-1 (theta_0 - theta*)``, theta* =
    [I_j, 0, 0, 0.2 G_j]. Filters off: no current or force filter, and a 1e6 rad/s
    common low-pass, whose coefficient exp(-1000) is 0.0 in floating point."""
    dev = dataclasses.replace(get_preset("phantom-premium-1.5"),
                              force_sensor=ForceSensor(force_filter_cutoff=0.0))
    inertia = np.array([4.0e-3, 2.6e-3, 1.1e-3])
    G = np.array([0.02, -0.05, 0.03])
    lam = 0.995
    p0 = np.ones(4)
    prm = Adaptive.Params(forgetting=lam, regressor_cutoff=1e6, initial_inertia=1e-3,
                          initial_damping=0.0, initial_covariance=list(p0),
                          viscous_share=0.0)
    law = Adaptive(prm, dev, planes_table([], 3), T)
    L, O = law.measurement_layout, law.output
    tpc = np.array([j.torque_per_current for j in dev.joints])
    band = dev.position_quanta / T

    def hand(k):
        return 0.12 * np.cos(2 * np.pi * 5.0 * k * T) * np.array([1.0, 0.7, 0.3])

    s = law.initial_state()
    qd = np.zeros(3)
    i_meas = (G - hand(0)) / tpc  # held still before the law starts
    theta0 = np.array([[1e-3, 0.0, 0.0, 0.0]] * 3)
    star = np.stack([inertia, np.zeros(3), np.zeros(3), 0.2 * G], axis=1)
    info = np.array([np.diag(1.0 / p0)] * 3)  # P_k^-1, by the batch form
    rhs = np.array([np.diag(1.0 / p0) @ (theta0[j] - star[j]) for j in range(3)])
    prev = qd.copy()
    errors = []
    names = ("inertia_estimate_kg_m2", "damping_estimate_N_m_s_per_rad",
             "coulomb_estimate_N_m", "offset_estimate_N_m")
    for k in range(300):
        m = law.new_measurement()
        m[L.slice("joint_velocity_rad_per_s")] = qd
        m[L.slice("current_A")] = i_meas
        m[L.slice("force_N")] = hand(k)
        m[L.slice("gravity_torque_N_m")] = 0.8 * G
        m[L.slice("jacobian")] = np.eye(3).ravel()
        out = law.step(s, m)
        acc = (qd - prev) / T
        prev = qd.copy()
        theta = np.stack([out[O.slice(n)] for n in names], axis=1)
        for j in range(3):
            phi = np.array([acc[j], qd[j], np.clip(qd[j] / band[j], -1, 1), 1.0])
            info[j] = lam * info[j] + np.outer(phi, phi)
            rhs[j] = lam * rhs[j]
            expected = star[j] + np.linalg.solve(info[j], rhs[j])
            assert np.allclose(theta[j], expected, rtol=1e-6, atol=1e-9 * np.abs(star[j]).max()
                               ), (k, j, theta[j], expected)
        errors.append(np.abs(theta[:, 3] - 0.2 * G))
        i_ref = np.clip(out[O.slice("compensation_torque_N_m")] / tpc, -1.24, 1.24)
        qd = qd + T * (tpc * i_ref + hand(k + 1) - G) / inertia
        i_meas = i_ref
    errors = np.array(errors)
    assert np.all(errors[0] > 0.05 * np.abs(G))  # it started wrong (theta_0: offset 0)
    assert np.all(errors[-1] < 1e-3 * np.abs(G))  # and ends at the 20 % the model misses


# -- plain-numpy restatements on the PHANToM at random measurements ------------------------
def phantom_with_sensor(**overrides):
    dev = get_preset("phantom-premium-1.5").with_overrides(overrides) if overrides else \
        get_preset("phantom-premium-1.5")
    return dataclasses.replace(dev, force_sensor=ForceSensor(force_filter_cutoff=25.0))


PLANES = [Plane(normal=(0.0, 0.0, 1.0), position=-0.05, stiffness=800.0, damping=2.0),
          Plane(normal=(0.6, 0.0, 0.8), position=-0.04, stiffness=500.0, damping=0.0)]


def random_measurements(law, ticks, rng):
    L = law.measurement_layout
    rows = []
    for k in range(ticks):
        m = law.new_measurement()
        m[L.offset("time")] = k * T
        m[L.slice("joint_position_rad")] = rng.uniform(-0.5, 0.5, 3)
        m[L.slice("joint_velocity_rad_per_s")] = rng.normal(0, 0.5, 3)
        m[L.slice("current_A")] = rng.normal(0, 0.3, 3)
        m[L.slice("force_N")] = rng.normal(0, 1.0, 3)
        m[L.slice("tcp_position_m")] = rng.normal(-0.05, 0.02, 3)
        m[L.slice("tcp_velocity_m_per_s")] = rng.normal(0, 0.05, 3)
        m[L.slice("jacobian")] = rng.normal(0, 0.15, 9)
        m[L.slice("gravity_torque_N_m")] = rng.normal(0, 0.02, 3)
        rows.append(m)
    return rows


def unpack(law, m):
    L = law.measurement_layout
    return {name: m[L.slice(name)] for name in L.names}


def test_adaptive_restated_in_numpy_on_the_phantom():
    """The module's equations, vectorised over joints, with the filters and RLS written
    out as the docstring says (a = exp(-w T)); the 37 rad/s current filter is given to
    joint 1 only."""
    dev = phantom_with_sensor(**{"joint.1.current_filter_cutoff": 37.0})
    prm = Adaptive.Params(initial_covariance=[1e-3, 1e-3, 1e-1, 1e-1], compensate=True)
    law = Adaptive(prm, dev, planes_table(PLANES, 3), T)
    rng = np.random.default_rng(RNG_SEED + 3)
    ms = random_measurements(law, 12, rng)
    a_i = np.exp(-np.array([0.0, 37.0, 0.0]) * T) * np.array([0, 1, 0])
    a_f, a_h, lam = math.exp(-25.0 * T), math.exp(-30.0 * T), 0.9995
    tpc = np.array([j.torque_per_current for j in dev.joints])
    band = dev.position_quanta / T
    theta = np.stack([np.diag(dev.mass_matrix(np.zeros(3))),
                      [5e-4] * 3, [0.0] * 3, [0.0] * 3], axis=1)
    Pm = np.array([np.diag([1e-3, 1e-3, 1e-1, 1e-1])] * 3)
    yf = np.zeros((3, 4))
    rf = np.zeros((3, 5, 3))
    s = law.initial_state()
    O = law.output
    prev = None
    for m in ms:
        d = unpack(law, m)
        J = d["jacobian"].reshape(3, 3)
        qd = d["joint_velocity_rad_per_s"]
        g = d["gravity_torque_N_m"]
        prev = qd if prev is None else prev
        acc = (qd - prev) / T
        prev = qd
        sgn = np.clip(qd / band, -1, 1)
        motor = tpc * d["current_A"]
        sensed = J.T @ d["force_N"]
        yf[:, 0] = a_f * yf[:, 0] + (1 - a_f) * motor
        yf[:, 1] = a_h * yf[:, 1] + (1 - a_h) * yf[:, 0]
        yf[:, 2] = a_i * yf[:, 2] + (1 - a_i) * sensed
        yf[:, 3] = a_h * yf[:, 3] + (1 - a_h) * yf[:, 2]
        raw = np.stack([acc, qd, sgn, np.ones(3), g], axis=1)
        rf[:, :, 0] = a_i[:, None] * rf[:, :, 0] + (1 - a_i[:, None]) * raw
        rf[:, :, 1] = a_f * rf[:, :, 1] + (1 - a_f) * rf[:, :, 0]
        rf[:, :, 2] = a_h * rf[:, :, 2] + (1 - a_h) * rf[:, :, 1]
        y = yf[:, 1] + yf[:, 3] - rf[:, 4, 2]
        for j in range(3):
            phi = rf[j, :4, 2]
            K = Pm[j] @ phi / (lam + phi @ Pm[j] @ phi)
            theta[j] = theta[j] + K * (y[j] - phi @ theta[j])
            Pm[j] = (Pm[j] - np.outer(K, phi @ Pm[j])) / lam
        comp = (0.9 * np.maximum(theta[:, 1], 0) * qd + np.maximum(theta[:, 2], 0) * sgn
                + theta[:, 3] + g)
        f_env = planes_force(planes_table(PLANES, 3), d["tcp_position_m"],
                             d["tcp_velocity_m_per_s"])
        tau = J.T @ f_env + comp
        i_ref = np.clip(tau / tpc, -1.24, 1.24)
        u = 2.18 * i_ref + 0.02346 * dev.reductions * qd
        out = law.step(s, m)
        np.testing.assert_allclose(out[O.slice("duty")], u / 24.0, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(out[O.slice("environment_force_N")], f_env, rtol=1e-12,
                                   atol=1e-15)
        np.testing.assert_allclose(out[O.slice("compensation_torque_N_m")], comp, rtol=1e-9,
                                   atol=1e-15)
        np.testing.assert_allclose(out[O.slice("offset_estimate_N_m")], theta[:, 3], rtol=1e-8,
                                   atol=1e-13)
        np.testing.assert_allclose(out[O.slice("inertia_estimate_kg_m2")], theta[:, 0],
                                   rtol=1e-8, atol=1e-13)
    assert np.abs(f_env).max() >= 0.0


def _tustin_biquad(num, den):
    """scipy's bilinear discretization of num/den (continuous), as (b, a) of z^-1."""
    b, a, _ = scipy.signal.cont2discrete((num, den), T, method="bilinear")
    return np.atleast_1d(np.squeeze(b)), np.atleast_1d(a)


class _DirectForm:
    """y_k = (sum b_i u_(k-i) - sum_(i>0) a_i y_(k-i)) / a_0, its own past kept."""

    def __init__(self, b, a):
        self.b, self.a = b / a[0], a / a[0]
        self.u = np.zeros(len(b))
        self.y = np.zeros(len(a))

    def at_rest(self, u):
        """As if ``u`` had always been the input (the law's start at the first angle)."""
        self.u[:] = u
        self.y[:] = u * self.b.sum() / self.a.sum()
        return self

    def __call__(self, u):
        self.u = np.roll(self.u, 1)
        self.u[0] = u
        y = self.b @ self.u - self.a[1:] @ self.y[:-1]
        self.y = np.roll(self.y, 1)
        self.y[0] = y
        return y


def test_observer_restated_in_numpy_on_the_phantom():
    dev = phantom_with_sensor()
    prm = Observer.Params(nominal_posture=[0.2, 0.3, 0.4])
    law = Observer(prm, dev, planes_table(PLANES, 3), T)
    M0 = dev.mass_matrix(np.array([0.2, 0.3, 0.4]))
    b_n = 5e-4
    wq, zq = 60.0, 0.75
    den = [1.0, 2 * zq * wq, wq * wq]
    qx = [_DirectForm(*_tustin_biquad([wq * wq * M0[j, j], wq * wq * b_n, 0.0], den))
          for j in range(3)]
    qf = [_DirectForm(*_tustin_biquad([wq * wq], den)) for _ in range(3)]
    tpc = np.array([j.torque_per_current for j in dev.joints])
    tm = np.zeros(3)
    s = law.initial_state()
    O = law.output
    rng = np.random.default_rng(RNG_SEED + 4)
    for k, m in enumerate(random_measurements(law, 15, rng)):
        d = unpack(law, m)
        if k == 0:
            qx = [f.at_rest(d["joint_position_rad"][j]) for j, f in enumerate(qx)]
        J = d["jacobian"].reshape(3, 3)
        g = d["gravity_torque_N_m"]
        known = tm + J.T @ d["force_N"]
        d_hat = np.array([qx[j](d["joint_position_rad"][j]) - qf[j](known[j])
                          for j in range(3)])
        f_env = planes_force(planes_table(PLANES, 3), d["tcp_position_m"],
                             d["tcp_velocity_m_per_s"])
        tau = J.T @ f_env + g - d_hat
        i_ref = np.clip(tau / tpc, -1.24, 1.24)
        tm = i_ref * tpc - g
        u = 2.18 * i_ref + 0.02346 * dev.reductions * d["joint_velocity_rad_per_s"]
        out = law.step(s, m)
        np.testing.assert_allclose(out[O.slice("disturbance_estimate_N_m")], d_hat,
                                   rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(out[O.slice("current_reference_A")], i_ref, rtol=1e-9,
                                   atol=1e-14)
        np.testing.assert_allclose(out[O.slice("duty")], u / 24.0, rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("joint", [None, 1])
def test_voltage_profile_restated_on_the_phantom(joint):
    """Each joint plays its own profile at ``k = round(t / T)``, the last held past the
    table; with ``joint`` the others give the holding torque, duty ``R g / (n_r k_t U)``."""
    dev = get_preset("phantom-premium-1.5")
    profiles = (Ramp(0.0, 50.0, 0.004, 0.002), Chirp(0.2, 1.0, 50.0, 0.01), Hold(-0.3))
    law = Profile(Profile.Params(profile=profiles, duration=0.01, joint=joint), dev,
                  planes_table([], 3), T)
    rng = np.random.default_rng(RNG_SEED + 5)
    s = law.initial_state()
    for m in random_measurements(law, 16, rng):
        m[law.measurement_layout.offset("time")] += rng.uniform(-0.4, 0.4) * T
        d = unpack(law, m)
        k = min(int(round(d["time"][0] / T)), 10)
        expected = np.array([p.value(np.array([k * T]))[0] for p in profiles])
        if joint is not None:
            hold = 2.18 * d["gravity_torque_N_m"] / (dev.reductions * 0.0234 * 24.0)
            expected = np.where(np.arange(3) == joint, expected, hold)
        out = law.step(s, m)
        np.testing.assert_allclose(out[law.output.slice("duty")], expected, rtol=1e-12,
                                   atol=1e-15)


# -- declarations and bad input -----------------------------------------------------------
def test_the_module_declares_its_laws():
    assert {c.name for c in TASK_LAWS} == {"adaptive-compensated-impedance",
                                           "disturbance-observer-impedance", "voltage-profile"}
    assert {c.name for c in TASK_LAWS} <= set(REGISTRY)


@pytest.mark.parametrize("make,message", [
    (lambda d: Observer(Observer.Params(nominal_inertia=[1e-3, 2e-3]), d,
                        planes_table([], 3), T), "nominal_inertia"),
    (lambda d: Observer.Params(nominal_inertia=-1.0), "nominal_inertia = -1.0"),
    (lambda d: Adaptive.Params(initial_covariance=[1.0, 2.0]), "initial_covariance"),
    (lambda d: Profile(Profile.Params(joint=3), d, planes_table([], 3), T), "controller.joint"),
    (lambda d: Profile(Profile.Params(profile=(Hold(0.1),) * 2), d,
                       planes_table([], 3), T), "controller.profile"),
    (lambda d: Observer(Observer.Params(), get_preset("phantom-premium-1.5"),
                        planes_table([], 3), T), "force sensor"),
])
def test_bad_input_names_the_field(make, message):
    dev = phantom_with_sensor()
    with pytest.raises(ParameterError, match=message.replace("[", r"\[")):
        make(dev)


# -- short PHANToM runs through the compiled n-joint tick ------------------------------------
Q0 = np.array([0.0, 0.3, 0.6])  # shoulder and elbow carry 0.016 and 0.042 N*m of weight


def frictionless_phantom_with_sensor():
    overrides = {"force_sensor": True}
    for j in range(3):  # Coulomb first: static >= Coulomb is checked field by field
        overrides[f"joint.{j}.coulomb_torque"] = 0.0
        overrides[f"joint.{j}.static_torque"] = 0.0
    return get_preset("phantom-premium-1.5").with_overrides(overrides)


def joints(result, name):
    return np.stack([result[f"{name}.{j}"] for j in range(3)], axis=1)


def test_observer_holds_the_phantom_against_a_weight_it_is_not_told():
    """No gravity model, no hand, no friction: the weight is a disturbance. Within Q's
    band the observer cancels it and the joints behave as the nominal ones: a step
    disturbance w leaves ``q = (1 - Q) w / ((1 - Q) Z + Q Z_n)``, whose final value
    (python-control's dcgain) is ``2 zeta_q w / (w_q b_n)`` whatever the true Z: the arm
    droops by that and stops, and ``d -> -g(q)``. (Without the observer the elbow falls
    at g / I = 40 rad/s^2.)"""
    import control as ct

    from hapticlab.engine.articulated_run import simulate_articulated

    dev = frictionless_phantom_with_sensor()
    prm = Observer.Params(gravity_model=False, nominal_damping=0.05)
    law = Observer(prm, dev, planes_table([], 3), T)
    res = simulate_articulated(dev, law, None, 0.4, T, 10, Q0, held_start=True)
    q = np.stack([res[f"joint.{j}.position_rad"] for j in range(3)], axis=1)
    d = joints(res, "controller.disturbance_estimate_N_m")
    g_end = dev.gravity_torque(q[-1])
    inertia, b_n = prm.nominal(dev)
    Q = prm.q_filter()
    for j in (1, 2):
        Z = ct.tf([dev.mass_matrix(Q0)[j, j], 5e-4, 0.0], [1.0])
        Zn = ct.tf([inertia[j], b_n[j], 0.0], [1.0])
        H = ct.minreal((1 - Q) / ((1 - Q) * Z + Q * Zn), verbose=False)
        droop = float(np.real(ct.dcgain(H))) * -g_end[j]  # w = -g: gravity's own torque
        # the last 0.1 s: the coupled arm still rocks by a few % of the droop about it
        assert q[-100:, j].mean() - Q0[j] == pytest.approx(droop, rel=0.15), j
        assert d[-100:, j].mean() == pytest.approx(-g_end[j], rel=0.1), j


def test_adaptive_learns_the_weight_the_hand_held():
    """No gravity model: a stiff hand (300 N/m) holds the TCP where it starts, the F/T
    sensor reads it, and the offset estimates learn the weight's torque ``g(q)``
    (the regression's y is the motor's torque plus J^T F_s: the hand's share of the
    holding is in it). As they do, the compensation takes the weight off the hand."""
    from hapticlab.engine.articulated_run import simulate_articulated
    from hapticlab.operator import TaskSpaceHand

    dev = frictionless_phantom_with_sensor()
    x0 = dev.forward_kinematics(Q0)
    hand = TaskSpaceHand(force=(0.0, 0.0, 0.0), anchor=tuple(x0), stiffness=(300.0,) * 3,
                         damping=(3.0,) * 3)
    law = Adaptive(Adaptive.Params(gravity_model=False), dev, planes_table([], 3), T)
    res = simulate_articulated(dev, law, hand, 0.4, T, 10, Q0, held_start=True)
    q = np.stack([res[f"joint.{j}.position_rad"] for j in range(3)], axis=1)
    offset = joints(res, "controller.offset_estimate_N_m")
    hand_force = np.linalg.norm(np.stack([res[f"hand_force_N.{a}"] for a in "xyz"], 1), axis=1)
    g_end = dev.gravity_torque(q[-1])
    np.testing.assert_allclose(offset[-1, 1:], g_end[1:], rtol=0.05)
    assert abs(offset[0, 2]) < 0.05 * abs(g_end[2])  # it started from nothing
    assert hand_force[-1] < 0.05 * hand_force.max()


def test_voltage_profile_plays_one_joint_and_holds_the_others():
    """Joint 0 (the base, about the vertical) plays a duty ramp; the shoulder and elbow
    are held by their gravity duty and do not move (their 0.01 N*m static friction holds
    what the base's motion leaves). Joint 0 is then a DC motor on the inertia M_00(q0)
    with Coulomb friction: scipy's solve_ivp (DOP853) of ``L di/dt = u - R i - k_e n_r
    qd``, ``M_00 qdd = n_r k_t i - b qd - F_c`` gives its angle."""
    from scipy.integrate import solve_ivp

    from hapticlab.engine.articulated_run import simulate_articulated

    dev = get_preset("phantom-premium-1.5")
    ramp = Ramp(0.0, 1.0, 0.02, 0.05)  # 0 to 0.05 over 20-70 ms
    law = Profile(Profile.Params(profile=ramp, duration=0.15, joint=0), dev,
                  planes_table([], 3), T)
    res = simulate_articulated(dev, law, None, 0.15, T, 10, Q0, held_start=True)
    q = np.stack([res[f"joint.{j}.position_rad"] for j in range(3)], axis=1)
    duty = np.stack([res[f"joint.{j}.duty"] for j in range(3)], axis=1)
    k = np.arange(duty.shape[0])
    np.testing.assert_allclose(duty[:, 0], ramp.value(k * T), rtol=0, atol=1e-15)
    assert np.abs(q[:, 1:] - Q0[1:]).max() == 0.0
    j0 = dev.joints[0]
    m, r = j0.motor, j0.reduction
    M00 = dev.mass_matrix(Q0)[0, 0]
    b, Fc = j0.friction.viscous_damping, j0.friction.coulomb_torque

    def rhs(t, z):
        i, qd, _ = z
        u = 24.0 * ramp.value(np.array([np.floor(t / T + 1e-9) * T]))[0]
        tau = r * m.torque_constant * i - b * qd
        if qd <= 0.0 and tau <= Fc:  # stuck: static = Coulomb = F_c
            return [(u - m.resistance * i) / m.inductance, 0.0, 0.0]
        return [(u - m.resistance * i - m.back_emf_constant * r * qd) / m.inductance,
                (tau - Fc) / M00, qd]

    z = [0.0, 0.0, 0.0]
    angle = [0.0]
    for kk in range(duty.shape[0] - 1):
        sol = solve_ivp(rhs, (kk * T, (kk + 1) * T), z, method="DOP853", rtol=1e-10,
                        atol=1e-13)
        z = sol.y[:, -1]
        angle.append(z[2])
    travel = np.ptp(q[:, 0])
    assert travel > 0.02
    np.testing.assert_allclose(q[:, 0] - Q0[0], angle, rtol=0, atol=1e-3 * travel)
