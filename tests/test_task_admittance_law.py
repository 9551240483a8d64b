"""The admittance family on n joints (controllers/task_admittance_law.py and
task_admittance_family.py) against numbers from elsewhere:

* n = 1: on a 1-DoF preset seen as a one-joint device (joint = motor shaft, J = P),
  every architecture's duties and signals equal the 1-DoF architecture's kernel, tick
  by tick, to 1e-12, with and without the current loop, pressed into a wall;
* the virtual model under a constant sensed force: the closed form of its
  semi-implicit Euler recursion (and, within its first-order error, the continuous
  mass-damper's step response), per axis, with different masses and dampings;
* the PHANToM at random postures: the duties equal a plain-numpy restatement of the
  module's equations (numpy's solve / pinv for J^+), over several ticks, with a
  plane; a wide and a tall Jacobian use numpy's pinv;
* the first-order inverse kinematics: the reference misses the virtual position by a
  term second order in the tracking error (its measured scaling);
* the LQR design against python-control's lqr on the joint-space system, its
  q_v = 0 closed form, and dlqr at the law's period;
* a PHANToM run (engine/articulated_run.simulate_articulated): a constant hand force
  along x moves the virtual model as its closed form says and the TCP at F/b_v behind
  it by the joint loops' static compliance, within the friction and encoder bound.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import control as ct
import numpy as np
import pytest

from hapticlab import get_preset
from hapticlab.controllers import REGISTRY
from hapticlab.controllers.task_admittance_family import (
    TASK_LAWS,
    TaskAdmittanceParams,
    TaskCoboticAdmittance,
    TaskHapticMasterAdmittance,
    TaskLqrAdmittance,
    TaskLqrAdmittanceParams,
    TaskPositionAdmittance,
)
from hapticlab.controllers.task_admittance_law import pack_task_admittance
from hapticlab.device.as_articulated import as_articulated
from hapticlab.device.sensors import MEASUREMENT
from hapticlab.environment import Environment
from hapticlab.environment.objects import Wall
from hapticlab.environment.plane import Plane, planes_table
from hapticlab.errors import ParameterError

PERIOD = 1e-3
BY_NAME = {cls.name: cls for cls in TASK_LAWS}


# -- n = 1: the 1-DoF architectures ----------------------------------------------------------
def _one_dof_device():
    # inclined, so that gravity compensation is a term
    return get_preset("kth-ballscrew").with_overrides({"inclination": 0.3})


@pytest.mark.parametrize("current_loop", [False, True])
@pytest.mark.parametrize("name", sorted(BY_NAME))
def test_n1_equals_the_one_dof_architecture(name, current_loop):
    device = _one_dof_device()
    joint_device = as_articulated(device)
    P = device.ratio
    wall_x, k_wall, b_wall = 2e-5, 2e5, 50.0
    one = REGISTRY[name]
    one_params = one.Params(current_loop=current_loop)
    law1 = one(one_params, device, Environment((Wall(wall_x, 1.0, k_wall, b_wall),)), PERIOD)
    cls = BY_NAME[name]
    extra = {}
    if name == "lqr-admittance":
        extra["force_weight"] = one_params.force_weight  # the 1-DoF constant
    if name == "position-admittance":
        extra["gravity_compensation"] = False  # the 1-DoF form has no gravity term
    params = cls.Params(current_loop=current_loop, **extra)
    table = planes_table([Plane((-1.0,), -wall_x, k_wall, b_wall)], 1)
    lawn = cls(params, joint_device, table, PERIOD)
    s1, sn = law1.initial_state(), lawn.initial_state()
    m1 = np.zeros(MEASUREMENT.sized(n=1).size)
    mn = lawn.new_measurement()
    L1, Ln = MEASUREMENT.sized(n=1), lawn.measurement_layout
    rng = np.random.default_rng(7)
    q = 0.0
    peak = np.zeros(4)
    for k in range(40):
        # the device lags the virtual model a little; the hand pushes 5..15 N into the wall
        q_new = q + rng.normal(0.0, 0.2)
        qd = (q_new - q) / PERIOD
        q = q_new
        force = 10.0 + 5.0 * math.sin(0.3 * k)
        current = rng.normal(0.0, 0.5)
        L1.write(m1, time=k * PERIOD, position=P * q, velocity=P * qd, current=current,
                 force=force)
        Ln.write(mn, time=k * PERIOD, joint_position_rad=[q], joint_velocity_rad_per_s=[qd],
                 current_A=[current], force_N=[force], tcp_position_m=[P * q],
                 tcp_velocity_m_per_s=[P * qd], jacobian=[[P]],
                 gravity_torque_N_m=joint_device.gravity_torque([q]))
        out1 = law1.step(s1, m1)
        outn = lawn.step(sn, mn)
        got = lawn.output.view(outn)
        want = _one_dof_signals(law1, out1)
        pairs = [(got["duty"], want["duty_command"]),
                 (got["virtual_position_m"], want["virtual_position_m"]),
                 (got["virtual_velocity_m_per_s"], want["virtual_velocity_m_per_s"]),
                 (got["torque_command_N_m"], P * want["force_command_N"]),
                 (got["current_reference_A"], want["current_reference_A"]),
                 (got["voltage_command_V"], want["voltage_command_V"])]
        pairs = [(np.ravel(a)[0], np.ravel(b)[0]) for a, b in pairs]
        for index, (_a, b) in enumerate(pairs[:4]):
            peak[index] = max(peak[index], abs(b))
        for a, b in pairs:
            assert a == pytest.approx(b, rel=1e-12, abs=1e-300), (name, k)
    # the run exercised the wall, the servo and the current limit's linear range
    assert peak[1] > wall_x and peak[3] > 0.0


def _one_dof_signals(law, out):
    from hapticlab.controllers.base import output_layout

    layout = output_layout(law.internal_signals).sized()
    return {name: out[layout.offset(name)] for name in layout.names}


# -- the virtual model's closed form ------------------------------------------------------------
def _phantom(**overrides):
    return get_preset("phantom-premium-1.5").with_overrides({"force_sensor": True,
                                                             **overrides})


class _PerAxisModel(TaskPositionAdmittance):
    """The position admittance with a different virtual mass and damping per axis."""

    masses = np.array([0.02, 0.05, 0.1])
    dampings = np.array([2.0, 0.5, 0.0])

    def pack(self):
        return pack_task_admittance(self, self.masses, self.dampings, self.servo(), False,
                                    300.0, 250.0)


def _measure(law, device, q, qd, force, current=None):
    m = law.new_measurement()
    law.measurement_layout.write(
        m, joint_position_rad=q, joint_velocity_rad_per_s=qd,
        current_A=np.zeros(device.dof) if current is None else current, force_N=force,
        tcp_position_m=device.forward_kinematics(q),
        tcp_velocity_m_per_s=device.jacobian(q) @ qd, jacobian=device.jacobian(q),
        gravity_torque_N_m=device.gravity_torque(q))
    return m


def test_virtual_model_step_response_per_axis():
    device = _phantom()
    law = _PerAxisModel(TaskAdmittanceParams(), device, np.zeros((0, 6)), PERIOD)
    q0 = np.array([0.1, 0.2, 0.3])
    force = np.array([0.3, -0.2, 0.1])
    m = _measure(law, device, q0, np.zeros(3), force)
    x0 = device.forward_kinematics(q0)
    s = law.initial_state()
    view = law.output.view
    ticks = 200
    for k in range(ticks):
        got = view(law.step(s, m))
        # x_v, v_v at t_k: k semi-implicit Euler steps of m a = F - b v from rest at x0
        mv, bv, T = law.masses, law.dampings, PERIOD
        with np.errstate(divide="ignore", invalid="ignore"):
            rho = 1.0 - bv * T / mv
            v_k = np.where(bv > 0, force / bv * (1.0 - rho**k), force / mv * T * k)
            # x_k = x0 + T sum_{i=1..k} v_i
            x_k = np.where(bv > 0, x0 + T * force / bv * (k - rho * (1.0 - rho**k) / (1.0 - rho)),
                           x0 + force / mv * T**2 * k * (k + 1) / 2.0)
        np.testing.assert_allclose(got["virtual_velocity_m_per_s"], v_k, rtol=1e-11,
                                   atol=1e-15)
        np.testing.assert_allclose(got["virtual_position_m"], x_k, rtol=1e-12, atol=1e-14)
    # the continuous step response, v = (F/b)(1 - exp(-t b/m)), within the scheme's
    # first-order error: |e^{-kh} - (1-h)^k| <= h for h = bT/m <= 1
    t = (ticks - 1) * PERIOD
    damped = law.dampings > 0
    tau = law.masses[damped] / law.dampings[damped]
    v_exact = force[damped] / law.dampings[damped] * (1.0 - np.exp(-t / tau))
    h = PERIOD / tau
    assert np.all(np.abs(got["virtual_velocity_m_per_s"][damped] - v_exact)
                  <= np.abs(force[damped] / law.dampings[damped]) * h)
    # after many time constants it moves at F/b on the damped axes
    assert got["virtual_velocity_m_per_s"][0] == pytest.approx(force[0] / 2.0, rel=1e-6)


def test_virtual_model_rests_on_a_plane_at_its_stiffness():
    """A plane of stiffness k under the virtual model: pushed with F_s into it, the
    model rests at p - |F_s|/k along the normal (the 1-DoF wall's Z_e^-1 F_s)."""
    device = _phantom()
    k_plane, p_plane = 2000.0, 0.08  # y up (Cavusoglu's frame)
    table = planes_table([Plane((0.0, 1.0, 0.0), p_plane, k_plane, 5.0)], 3)
    law = TaskHapticMasterAdmittance(TaskAdmittanceParams(virtual_damping=2.0), device,
                                     table, PERIOD)
    q0 = np.array([0.2, 0.3, 0.5])
    x0 = device.forward_kinematics(q0)
    assert x0[1] > p_plane  # it starts above the plane
    m = _measure(law, device, q0, np.zeros(3), np.array([0.0, -1.5, 0.0]))
    s = law.initial_state()
    for _ in range(1500):
        got = law.output.view(law.step(s, m))
    assert got["virtual_position_m"][1] == pytest.approx(p_plane - 1.5 / k_plane, rel=1e-9)
    np.testing.assert_allclose(got["virtual_environment_force_N"], [0.0, 1.5, 0.0],
                               rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(got["virtual_position_m"][[0, 2]], x0[[0, 2]], rtol=1e-12)


# -- the PHANToM: a plain-numpy restatement ---------------------------------------------------
def _restated_tick(state, meas, c):
    """One tick of the module docstring's equations, in numpy (``c``: the design)."""
    q, qd, i_m, F_s, x_m, J, g = meas
    if state is None:
        state = {"xv": x_m.copy(), "vv": np.zeros_like(x_m)}
    xv, vv = state["xv"], state["vv"]
    f_e = np.zeros_like(xv)
    for n_, p_, k_, b_ in c["planes"]:
        d = p_ - n_ @ xv
        if d > 0:
            f_e += n_ * max(0.0, k_ * d - b_ * (n_ @ vv))
    a_v = (F_s + f_e - c["bv"] * vv) / c["mv"]
    Jp = np.linalg.pinv(J)
    dq, qd_d, qdd_d = Jp @ (xv - x_m), Jp @ vv, Jp @ a_v
    tau = (c["Kp"] @ dq + c["Kd"] @ (qd_d - qd) + c["Mff"] @ qdd_d + c["bff"] * qd_d
           + c["bfb"] * qd + (g if c["gravity"] else 0.0))
    i_ref = np.clip(tau / c["tpc"], -c["imax"], c["imax"])
    u = c["R"] * i_ref + c["emf"] * qd
    vv_next = vv + PERIOD * a_v
    new = {"xv": xv + PERIOD * vv_next, "vv": vv_next}
    return new, {"duty": u / c["U"], "tau": tau, "q_d": q + dq, "xv": xv}


def _restated_design(law, name, table):
    """The design of task_admittance_family's docstring, restated from the device."""
    dev = law.device
    q0 = np.zeros(dev.dof)
    J0, M0 = dev.jacobian(q0), dev.mass_matrix(q0)
    lever = np.sqrt((J0**2).sum(axis=0))
    b = np.array([j.friction.viscous_damping + j.motor.motor_damping * j.reduction**2
                  for j in dev.joints])
    w = 2 * np.pi * law.params.servo_frequency
    Mjj = np.diag(M0)
    n = dev.dof
    zero, zeros = np.zeros((n, n)), np.zeros(n)
    kp = np.diag(Mjj * w**2)
    kd = np.diag(np.maximum(0.0, 1.4 * Mjj * w - b))
    design = {"position-admittance": (kp, kd, zero, zeros, zeros),
              "hapticmaster-admittance": (kp, kd, M0, b, zeros),
              "cobotic-admittance": (w**2 * M0, 1.4 * w * M0, M0, zeros, b)}[name]
    Lam = np.linalg.inv(J0 @ np.linalg.solve(M0, J0.T))
    return {
        "Kp": design[0], "Kd": design[1], "Mff": design[2], "bff": design[3],
        "bfb": design[4], "gravity": True,
        "mv": 0.25 * np.trace(Lam) / dev.task_dim,
        "bv": (0.25 * np.mean(b / lever**2) if law.params.virtual_damping is None
               else law.params.virtual_damping),
        "planes": [(row[:3], row[3], row[4], row[5]) for row in table],
        "tpc": np.array([j.reduction * j.motor.torque_constant for j in dev.joints]),
        "imax": np.array([j.motor.max_current for j in dev.joints]),
        "R": np.array([j.motor.resistance for j in dev.joints]),
        "emf": np.array([j.motor.back_emf_constant * j.reduction for j in dev.joints]),
        "U": np.array([j.amplifier.supply_voltage for j in dev.joints]),
    }


@pytest.mark.parametrize("name", ["position-admittance", "hapticmaster-admittance",
                                  "cobotic-admittance"])
def test_phantom_duties_equal_a_numpy_restatement(name):
    # a motor with viscous damping, so that the joint damping's motor term is one
    device = _phantom(**{"joint.1.motor_damping": 2e-6})
    rng = np.random.default_rng(3)
    pushed, linear = 0.0, 0
    for _walk in range(3):  # three random postures of its workspace, a walk from each
        q = rng.uniform([-0.8, 0.0, -0.2], [0.8, 0.9, 0.6])
        x0 = device.forward_kinematics(q)
        # a plane the virtual model starts 0.5 mm inside, and one it is pushed towards
        table = planes_table([Plane((0.0, 1.0, 0.0), x0[1] + 5e-4, 800.0, 2.0),
                              Plane((0.6, 0.0, 0.8), 0.6 * x0[0] + 0.8 * x0[2] - 1e-4,
                                    500.0, 0.0)], 3)
        law = BY_NAME[name](TaskAdmittanceParams(virtual_damping=1.0), device, table, PERIOD)
        design = _restated_design(law, name, table)
        s = law.initial_state()
        state = None
        force = np.array([-0.6, 0.2, -0.8])
        for _k in range(12):
            qd = rng.normal(0.0, 0.3, 3)
            q = q + PERIOD * qd
            m = _measure(law, device, q, qd, force)
            got = law.output.view(law.step(s, m))
            state, want = _restated_tick(state, (q, qd, np.zeros(3), force,
                                                 device.forward_kinematics(q),
                                                 device.jacobian(q), device.gravity_torque(q)),
                                         design)
            np.testing.assert_allclose(got["virtual_position_m"], want["xv"], rtol=1e-12)
            np.testing.assert_allclose(got["joint_position_reference_rad"], want["q_d"],
                                       rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(got["torque_command_N_m"], want["tau"], rtol=1e-9,
                                       atol=1e-12 * np.abs(want["tau"]).max())
            np.testing.assert_allclose(got["duty"], want["duty"], rtol=1e-9,
                                       atol=1e-12 * np.abs(want["duty"]).max())
            assert got["singular_posture"] == 0.0
            pushed = max(pushed, np.abs(got["virtual_environment_force_N"]).max())
            linear += int(np.sum(np.abs(got["current_reference_A"]) < design["imax"]))
    # the planes pushed the virtual model, and most of the 108 references were below the limit
    assert pushed > 0.1 and linear > 54


def test_first_order_references_miss_by_a_second_order_term():
    """``f(q_d) - x_v = O(|x_v - x_m|^2)``: halving the tracking error quarters the miss,
    which stays near ``e^2 / (2 l)`` (l ~ 0.2 m, the PHANToM's arms)."""
    device = _phantom()
    law = TaskPositionAdmittance(TaskAdmittanceParams(), device, np.zeros((0, 6)), PERIOD)
    q = np.array([0.3, 0.4, 0.6])
    x_m = device.forward_kinematics(q)
    direction = np.array([0.6, -0.48, 0.64])
    misses = []
    for error in (2e-3, 1e-3, 5e-4):
        s = law.initial_state()
        m = _measure(law, device, q, np.zeros(3), np.zeros(3))
        law.step(s, m)  # starts the virtual model at x_m, at rest
        x_v = x_m + error * direction
        s[law_state_slice(law, "virtual_position_m")] = x_v
        got = law.output.view(law.step(s, m))
        misses.append(np.linalg.norm(device.forward_kinematics(
            got["joint_position_reference_rad"]) - x_v))
    assert misses[0] / misses[1] == pytest.approx(4.0, rel=0.02)
    assert misses[1] / misses[2] == pytest.approx(4.0, rel=0.02)
    assert misses[1] < 1e-3**2 / (2 * 0.1)


def law_state_slice(law, name):
    from hapticlab.controllers.task_admittance_law import state_layout

    return state_layout(law.device.dof, law.device.task_dim).slice(name)


def _duck_device(jacobian):
    """A device whose Jacobian at every posture is ``jacobian`` (task x n), with the
    PHANToM's joints: to reach the tall and wide cases of J^+."""
    phantom = _phantom()
    task, n = jacobian.shape
    joints = (phantom.joints * 2)[:n]
    mass = np.diag(np.linspace(2e-3, 4e-3, n))
    return SimpleNamespace(
        name="duck", dof=n, task_dim=task, joints=joints, force_sensor=object(),
        jacobian=lambda q: jacobian, mass_matrix=lambda q: mass,
        task_mass=lambda q: np.linalg.pinv(jacobian @ np.linalg.solve(mass, jacobian.T)))


@pytest.mark.parametrize("shape", [(2, 3), (3, 2)])
def test_joint_references_use_the_pseudo_inverse(shape):
    rng = np.random.default_rng(11)
    J = rng.normal(0.0, 0.2, shape)
    device = _duck_device(J)
    task, n = shape
    law = TaskPositionAdmittance(TaskAdmittanceParams(virtual_damping=1.0), device,
                                 np.zeros((0, 3 + task)), PERIOD)
    s = law.initial_state()
    force = rng.normal(0.0, 1.0, task)
    x0 = rng.normal(0.0, 0.05, task)
    for _k in range(5):
        q = rng.normal(0.0, 0.3, n)
        x_m = x0 + 1e-3 * rng.normal(size=task)
        m = law.new_measurement()
        law.measurement_layout.write(m, joint_position_rad=q, force_N=force,
                                     tcp_position_m=x_m, jacobian=J)
        got = law.output.view(law.step(s, m))
        xv, vv = got["virtual_position_m"], got["virtual_velocity_m_per_s"]
        np.testing.assert_allclose(got["joint_position_reference_rad"],
                                   q + np.linalg.pinv(J) @ (xv - x_m), rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(got["joint_velocity_reference_rad_per_s"],
                                   np.linalg.pinv(J) @ vv, rtol=1e-10, atol=1e-14)


def test_singular_posture_holds_the_measured_angles():
    device = _phantom()
    law = TaskPositionAdmittance(TaskAdmittanceParams(virtual_damping=1.0,
                                                      gravity_compensation=False),
                                 device, np.zeros((0, 6)), PERIOD)
    s = law.initial_state()
    q = np.array([0.0, 0.3, 0.2])
    m = _measure(law, device, q, np.zeros(3), np.array([1.0, 0.0, 0.0]))
    law.step(s, m)  # the virtual model moves off x_m
    J = device.jacobian(q)
    J[:, 2] = J[:, 1]  # rank 2
    law.measurement_layout.write(m, jacobian=J)
    got = law.output.view(law.step(s, m))
    assert got["singular_posture"] == 1.0
    np.testing.assert_array_equal(got["joint_position_reference_rad"], q)
    np.testing.assert_array_equal(got["torque_command_N_m"], np.zeros(3))


# -- the LQR design ---------------------------------------------------------------------------
def _joint_lqr(M_jj, b_j, lever, q_e, q_v, r):
    """The joint-space LQR of task_admittance_family's docstring, from python-control."""
    A = np.array([[0.0, 1.0], [0.0, -b_j / M_jj]])
    B = np.array([[0.0], [-1.0 / M_jj]])
    K, _, poles = ct.lqr(A, B, lever**2 * np.diag([q_e, q_v]), np.array([[r / lever**2]]))
    return -K[0, 0], -K[0, 1], (A, B, np.abs(poles).max())


@pytest.mark.parametrize("weights", [{}, {"velocity_weight": 1e2, "force_weight": 3.0}])
def test_lqr_gains_against_python_control(weights):
    device = _phantom()
    law = TaskLqrAdmittance(TaskLqrAdmittanceParams(**weights), device, np.zeros((0, 6)),
                            PERIOD)
    p = law.params
    q0 = np.zeros(3)
    M0, J0 = device.mass_matrix(q0), device.jacobian(q0)
    kp, kd = law.lqr_gains()
    w = 2 * np.pi * p.servo_frequency
    for j, joint in enumerate(device.joints):
        lever = np.linalg.norm(J0[:, j])
        b_j = joint.friction.viscous_damping + joint.motor.motor_damping * joint.reduction**2
        m_tcp = M0[j, j] / lever**2
        r = p.force_weight if p.force_weight is not None else p.position_weight / (
            m_tcp * w**2) ** 2
        kp_ref, kd_ref, (A, B, fastest) = _joint_lqr(M0[j, j], b_j, lever, p.position_weight,
                                            p.velocity_weight, r)
        assert kp[j] == pytest.approx(kp_ref, rel=1e-9)
        assert kd[j] == pytest.approx(kd_ref, rel=1e-9)
        if p.velocity_weight == 0.0:  # the closed form of the q_v = 0 optimum
            assert kp[j] == pytest.approx(lever**2 * math.sqrt(p.position_weight / r), rel=1e-9)
            assert kd[j] == pytest.approx(math.sqrt(b_j**2 + 2 * M0[j, j] * kp[j]) - b_j,
                                          rel=1e-9)
            # the default r keeps the pole-placement stiffness M_jj w^2
            assert kp[j] == pytest.approx(M0[j, j] * w**2, rel=1e-12)
        # the sampled optimum at the law's period (ZOH model, cost sampled: Q T, R T)
        # differs from the continuous one by a first-order term in the fastest
        # closed-loop pole times T (0.05 for the default design: 3.5 % and 1.8 %)
        sysd = ct.c2d(ct.ss(A, B, np.eye(2), 0), PERIOD, method="zoh")
        Kd_, _, _ = ct.dlqr(sysd.A, sysd.B, lever**2 * np.diag([p.position_weight,
                                                               p.velocity_weight]) * PERIOD,
                            np.array([[r / lever**2 * PERIOD]]))
        assert -Kd_[0, 0] == pytest.approx(kp[j], rel=fastest * PERIOD)
        assert -Kd_[0, 1] == pytest.approx(kd[j], rel=fastest * PERIOD)


def test_lqr_n1_gains_are_the_one_dof_design_times_p_squared():
    device = get_preset("kth-ballscrew")
    one = REGISTRY["lqr-admittance"]
    law1 = one(one.Params(), device, Environment(()), PERIOD)
    terms = law1.terms()
    lawn = TaskLqrAdmittance(TaskLqrAdmittanceParams(force_weight=one.Params().force_weight),
                             as_articulated(device), np.zeros((0, 4)), PERIOD)
    kp, kd = lawn.lqr_gains()
    assert kp[0] == pytest.approx(device.ratio**2 * terms.position_gain, rel=1e-12)
    assert kd[0] == pytest.approx(device.ratio**2 * terms.velocity_gain, rel=1e-12)


# -- needs and bad input ---------------------------------------------------------------------
def test_needs_a_force_sensor():
    device = get_preset("phantom-premium-1.5")
    with pytest.raises(ParameterError, match="needs a force sensor at the TCP"):
        TaskCoboticAdmittance(TaskAdmittanceParams(), device, np.zeros((0, 6)), PERIOD)


def test_registry_names_and_families():
    assert [c.name for c in TASK_LAWS] == ["position-admittance", "hapticmaster-admittance",
                                          "cobotic-admittance", "lqr-admittance"]
    for cls in TASK_LAWS:
        assert cls.family == REGISTRY[cls.name].family
        assert cls.needs_force_sensor
    with pytest.raises(ParameterError, match="virtual_mass"):
        TaskAdmittanceParams(virtual_mass=-1.0)


# -- a PHANToM run ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(BY_NAME))
def test_phantom_pushed_moves_as_the_virtual_mass_damper(name):
    """A constant 0.5 N along x, nothing else: the F/T sensor reads it exactly, so the
    virtual model follows its closed form (test above) to 1e-12 and reaches F/b_v =
    0.1 m/s in a few m_v/b_v = 3 ms. The joints track it through J^+; after their loops'
    transient (8 Hz, zeta 0.7: 0.15 s) the TCP leads x_v by the loops' static compliance
    under the hand's load, ``e = J K_p^-1 J^T F`` (4.4 mm here), to within the joints'
    friction seen through the same compliance, ``|J K_p^-1| (tau_c + b_j |qd_j|)``, and
    the encoders' resolution at the TCP (the quasi-static bound; the margin of 25 %
    covers the dynamic terms it leaves out: M(q) - M(q0), the velocity's quantisation
    through K_d). So the TCP moves at F/b_v too, within that bound's change over the
    window."""
    from hapticlab.engine.articulated_run import simulate_articulated
    from hapticlab.operator import TaskSpaceHand

    device = _phantom()
    force, b_v = np.array([0.5, 0.0, 0.0]), 5.0
    cls = BY_NAME[name]
    law = cls(cls.Params(virtual_damping=b_v), device, np.zeros((0, 6)), PERIOD)
    q0 = np.array([0.0, 0.3, 0.5])
    run = simulate_articulated(device, law, TaskSpaceHand(force=tuple(force)), 0.4, PERIOD,
                               substeps=10, initial_joint_angles=q0)
    sig = run.signals
    X = np.stack([sig[f"tcp_position_m.{a}"] for a in "xyz"], axis=1)
    XV = np.stack([sig[f"controller.virtual_position_m.{a}"] for a in range(3)], axis=1)
    Q = np.stack([sig[f"joint.{j}.position_rad"] for j in range(3)], axis=1)
    QD = np.stack([sig[f"joint.{j}.velocity_rad_per_s"] for j in range(3)], axis=1)
    np.testing.assert_array_equal(sig["measured_force_N.x"], 0.5)
    # the virtual model: k semi-implicit Euler steps of m_v a = F - b_v v from rest
    m_v = law.virtual_model()[0]
    k = np.arange(len(X))
    rho = 1.0 - b_v * PERIOD / m_v
    closed = XV[0, 0] + PERIOD * 0.5 / b_v * (k - rho * (1.0 - rho**k) / (1.0 - rho))
    np.testing.assert_allclose(XV[:, 0], closed, rtol=1e-12)
    np.testing.assert_array_equal(XV[:, 1:], np.broadcast_to(XV[0, 1:], XV[:, 1:].shape))
    # the TCP: the static lead, within friction and the encoders
    servo = law.servo()
    feedforward_damping = np.any(servo.feedforward_damping) or np.any(servo.feedback_damping)
    b_j = law.design.damping
    tau_c = np.array([j.friction.coulomb_torque for j in device.joints])
    settled = k >= 150
    for i in np.flatnonzero(settled):
        J = device.jacobian(Q[i])
        compliance = J @ np.linalg.inv(servo.position_gain)
        lead = compliance @ (J.T @ force)
        friction = tau_c + (0.0 if feedforward_damping else b_j * np.abs(QD[i]))
        bound = np.abs(compliance) @ friction + device.encoder_resolution(Q[i])
        assert np.all(np.abs(X[i] - XV[i] - lead) <= 1.25 * bound), (i, X[i] - XV[i], lead)
    assert np.linalg.norm(lead) > 4e-3  # 4.4 mm: the loops' compliance under 0.5 N
    # hence the TCP's speed, over the last 0.2 s
    t1, t2 = 200, len(X) - 1
    speed = (X[t2, 0] - X[t1, 0]) / ((t2 - t1) * PERIOD)
    assert speed == pytest.approx(0.1, rel=0.05)
    assert speed == pytest.approx(0.1, abs=2.5 * bound[0] / ((t2 - t1) * PERIOD))


def test_a_joint_that_does_not_move_the_tcp_at_q0_is_refused():
    J = np.array([[0.2, 0.0, 0.1], [0.0, 0.0, 0.15]])
    with pytest.raises(ParameterError, match=r"joint\(s\) \[1\] do not move the TCP"):
        TaskPositionAdmittance(TaskAdmittanceParams(), _duck_device(J), np.zeros((0, 5)),
                               PERIOD)


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_the_singular_posture_rule_is_relative_to_the_jacobians_scale(scale):
    """A pivot below 1e-10 of the system's largest entry is singular, whatever the units:
    a smallest singular value 1e-7 of the largest is not, 1e-11 is."""
    device = _phantom()
    law = TaskPositionAdmittance(TaskAdmittanceParams(virtual_damping=1.0,
                                                      gravity_compensation=False),
                                 device, np.zeros((0, 6)), PERIOD)
    q = np.array([0.0, 0.3, 0.2])
    for ratio, singular in ((1e-7, 0.0), (1e-11, 1.0)):
        s = law.initial_state()
        m = _measure(law, device, q, np.zeros(3), np.array([1.0, 1.0, 1.0]))
        law.step(s, m)
        J = scale * np.diag([1.0, 0.5, ratio])
        law.measurement_layout.write(m, jacobian=J)
        got = law.output.view(law.step(s, m))
        assert got["singular_posture"] == singular
        if not singular:
            np.testing.assert_allclose(
                got["joint_velocity_reference_rad_per_s"],
                np.linalg.solve(J, got["virtual_velocity_m_per_s"]), rtol=1e-12)


def test_cobotic_gains_given_at_the_tcp_are_the_one_dof_forms_at_n1():
    """``position_gain`` and ``velocity_gain`` (N/m, N*s/m) given: the cobotic form's
    ``k_x = K_p / m``, ``k_v = K_d / m`` (the 1-DoF form's), so the joint gains are
    ``P^2`` times the 1-DoF law's ``K_p``, ``K_d``."""
    device = get_preset("kth-ballscrew")
    one = REGISTRY["cobotic-admittance"]
    given = {"position_gain": 3.0e5, "velocity_gain": 2.0e3}
    terms = one(one.Params(**given), device, Environment(()), PERIOD).terms()
    law = TaskCoboticAdmittance(TaskAdmittanceParams(**given), as_articulated(device),
                                np.zeros((0, 4)), PERIOD)
    servo = law.servo()
    P2 = device.ratio**2
    assert servo.position_gain[0, 0] == pytest.approx(P2 * terms.position_gain, rel=1e-12)
    assert servo.velocity_gain[0, 0] == pytest.approx(P2 * terms.velocity_gain, rel=1e-12)
    assert servo.position_gain[0, 0] == pytest.approx(P2 * 3.0e5, rel=1e-12)
