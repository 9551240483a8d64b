"""The n-joint laws' closed-loop impedance formula (TaskLaw.closed_loop_impedance,
controllers/task_port.py, analysis/task_impedance.py).

1. n = 1: on a 1-DoF device as a one-joint articulated device (J = P), every n-joint law
   that declares a formula gives the 1-DoF architecture's own formula
   (Controller.closed_loop_impedance, the thesis's section 1.2 forms) at every frequency,
   to 1e-12, free and against a wall through a hand; the laws that declare one are the
   ones whose 1-DoF form does.
2. n = 3, the PHANToM at a posture away from home, a wall with an oblique normal and a
   hand (and a few cases on the Falcon-like delta and the five-bar): the formula against
   python-control's frequency response of a state-space model built here (within 1e-7;
   they agree to 2e-9): the Jacobian of the nonlinear closed loop, taken by central
   differences (the mechanism's M(q), c(q, qd), g(q), f(q), J(q), each joint's damping,
   and the law restated from its docstring with the gains read from its packed
   parameters by name), so that the gravity gradient, the posture-dependent lever and
   the coupling come from the mechanism, not from the formula's algebra. Without gravity
   compensation the posture is held by the static force this test derives, and the test
   checks that it is an equilibrium.
3. ``along(u)``: the s^2 part of the current-loop law's u^T Z u is u^T Lambda u, the
   device's own task mass (J M^-1 J^T)^-1.
"""

from __future__ import annotations

import pickle
from types import SimpleNamespace

import control as ct
import numpy as np
import pytest

import hapticlab
from hapticlab.analysis.impedance import formula_impedance
from hapticlab.analysis.task_impedance import task_formula_impedance
from hapticlab.controllers import REGISTRY
from hapticlab.controllers.task_admittance_family import TaskAdmittanceArchitecture
from hapticlab.controllers.task_admittance_law import BODY, LAW_PARAMS_HEAD
from hapticlab.controllers.task_impedance_family import TaskImpedanceArchitecture
from hapticlab.controllers.task_impedance_law import PARAMS as IMPEDANCE_PARAMS
from hapticlab.controllers.task_law import LAW_PARAMS
from hapticlab.controllers.task_registry import task_laws
from hapticlab.controllers.task_robust_laws import TaskDisturbanceObserverImpedance
from hapticlab.device.as_articulated import as_articulated
from hapticlab.environment import Environment, Wall
from hapticlab.environment.plane import Plane, planes_table
from hapticlab.errors import ParameterError

LAWS = task_laws()
FREQUENCIES_HZ = np.array([0.7, 5.0, 40.0, 300.0])
PERIOD = 1e-3


def _one_dof_declares_a_formula(name: str) -> bool:
    from hapticlab.controllers.base import Controller

    return REGISTRY[name].closed_loop_impedance is not Controller.closed_loop_impedance


# -- 1. n = 1 is the 1-DoF formula ------------------------------------------------------
ONE_DOF_CASES = [  # (preset, wall (position, side, stiffness, damping) or None, hand k, b)
    ("kth-ballscrew", None, 0.0, 0.0),
    ("kth-ballscrew", (0.0, 1.0, 2.0e4, 50.0), 100.0, 3.0),
    ("rice-haptic-paddle", (0.0, -1.0, 800.0, 0.5), 40.0, 0.2),
]


def _extra(name):
    # the n-joint LQR's default force weight keeps the pole-placement stiffness, the
    # 1-DoF one is a constant (task_admittance_family's docstring): give the 1-DoF one
    return {"force_weight": 1e-4} if name == "lqr-admittance" else {}


@pytest.mark.parametrize("case", ONE_DOF_CASES,
                         ids=lambda c: f"{c[0]}-{'wall' if c[1] else 'free'}")
def test_one_joint_is_the_one_dof_formula(case):
    preset, wall, k_u, b_u = case
    device = hapticlab.get_preset(preset).with_overrides({"force_sensor": True})
    articulated = as_articulated(device)
    env = Environment((Wall(*wall),) if wall else ())
    plane = None if wall is None else Plane(normal=(-wall[1],), position=-wall[1] * wall[0],
                                            stiffness=wall[2], damping=wall[3])
    table = planes_table([plane] if plane else [], 1)
    declared = []
    for name, cls in LAWS.items():
        one = REGISTRY[name]
        ctrl = one(one.Params(**_extra(name)), device, env, PERIOD)
        law = cls(cls.Params(**_extra(name)), articulated, table, PERIOD)
        try:
            ours = task_formula_impedance(law, [0.0], FREQUENCIES_HZ, wall=plane,
                                          hand_stiffness=k_u, hand_damping=b_u)
        except ParameterError:
            with pytest.raises(ParameterError):
                formula_impedance(ctrl)
            continue
        declared.append(name)
        ze = {} if wall is None else {"wall_stiffness": wall[2], "wall_damping": wall[3]}
        ref = formula_impedance(ctrl, **ze, hand_stiffness=k_u,
                                hand_damping=b_u)(2j * np.pi * FREQUENCIES_HZ)
        got = ours.impedance[:, 0, 0]
        assert np.max(np.abs(got - ref) / np.abs(ref)) < 1e-12, name
        assert np.allclose(ours.along([-3.0]), got, rtol=1e-15, atol=0.0)
    # the 1-DoF laws without a formula (adaptive, the excitation) have none here either
    assert len(declared) == 13


# -- 2. the PHANToM against a state-space model of the nonlinear closed loop -------------
POSTURE = np.array([0.25, 0.5, 0.8])
NORMAL = tuple(np.array([0.3, 0.8, -0.5]) / np.linalg.norm([0.3, 0.8, -0.5]))


def _phantom():
    return hapticlab.get_preset("phantom-premium-1.5").with_overrides({"force_sensor": True})


def _joint_damping(device):
    return np.array([j.friction.viscous_damping + j.motor.motor_damping * j.reduction**2
                     for j in device.joints])


def _jacobian_of(fun, z, h=1e-6):
    cols = []
    for k in range(z.size):
        e = np.zeros(z.size)
        e[k] = h
        cols.append((fun(z + e) - fun(z - e)) / (2 * h))
    return np.stack(cols, axis=1)


def _plane_force(x, v, surface, scene):
    """The plane of ``scene.normal`` through ``surface``, in contact and linear (no max):
    F = -n (k n.(x - surface) + b n.v)."""
    n = np.array(scene.normal)
    return -n * (scene.wall_k * n @ (x - surface) + scene.wall_b * n @ v)


def _packed(law, layout, start):
    return layout.view(np.ascontiguousarray(law.packed[start:start + layout.size]))


def _impedance_family_loop(law, device, scene):
    """``(rhs(z, u), z0, output(z))``: z = (q, qd), u the hand's reference force; the law of
    task_impedance_law's docstring (linear terms, ideal drive and sensors, the
    acceleration a = J qdd)."""
    n = device.dof
    loops = n if law.uses_current_loop else 0
    p = _packed(law, IMPEDANCE_PARAMS.sized(n=n, task=n, loops=loops), LAW_PARAMS)
    g_e, k_ff, c_g = float(p["environment_gain"]), float(p["force_gain"]), float(p["gravity_gain"])
    b_f = p["viscous_compensation_N_m_s_per_rad"]
    k_u, b_u = p["user_stiffness_N_per_m"], p["user_damping_N_s_per_m"]
    m_c, b_c = p["motion_mass_kg"], p["motion_damping_N_s_per_m"]
    B = _joint_damping(device)
    x0 = device.forward_kinematics(scene.posture)
    g0 = device.gravity_torque(scene.posture)
    # the static hand force that holds the posture: J^T (1 + K) F_s0 = (1 - c_g) g(q0)
    f_s0 = np.linalg.solve(device.jacobian(scene.posture).T, (1.0 - c_g) * g0) / (1.0 + k_ff)

    def rhs(z, u):
        q, qd = z[:n], z[n:]
        J = device.jacobian(q)
        x, v = device.forward_kinematics(q), J @ qd
        f_s = f_s0 + u - scene.hand_k * (x - x0) - scene.hand_b * v
        f = (g_e * _plane_force(x, v, x0, scene) + k_ff * f_s + k_u * (x - x0)
             + (b_u + b_c) * v)  # + M_c J qdd, moved to the left
        tau = J.T @ f + c_g * device.gravity_torque(q) + b_f * qd
        rest = tau + J.T @ f_s - device.bias_torque(q, qd) - B * qd - device.gravity_torque(q)
        qdd = np.linalg.solve(device.mass_matrix(q) - J.T @ np.diag(m_c) @ J, rest)
        return np.concatenate([qd, qdd])

    z0 = np.concatenate([scene.posture, np.zeros(n)])
    return rhs, z0, lambda z: device.forward_kinematics(z[:n])


def _admittance_family_loop(law, device, scene):
    """z = (q, qd, x_v, v_v): task_admittance_law's docstring, continuous."""
    n = device.dof
    head = _packed(law, LAW_PARAMS_HEAD.sized(), LAW_PARAMS)
    p = _packed(law, BODY.sized(n=n, task=n), LAW_PARAMS + LAW_PARAMS_HEAD.sized().size)
    c_g = float(head["gravity_compensation"])
    kp, kd = p["position_gain_N_m_per_rad"], p["velocity_gain_N_m_s_per_rad"]
    mff, bff = p["feedforward_inertia_kg_m2"], p["feedforward_damping_N_m_s_per_rad"]
    bfb = p["feedback_damping_N_m_s_per_rad"]
    mv, bv = p["virtual_mass_kg"], p["virtual_damping_N_s_per_m"]
    B = _joint_damping(device)
    x0 = device.forward_kinematics(scene.posture)
    g0 = device.gravity_torque(scene.posture)
    # without gravity compensation the servo holds the weight: K_p J^-1 (x_v0 - x0) = g(q0)
    xv0 = x0 + (1.0 - c_g) * device.jacobian(scene.posture) @ np.linalg.solve(kp, g0)

    def rhs(z, u):
        q, qd, xv, vv = z[:n], z[n:2 * n], z[2 * n:3 * n], z[3 * n:]
        J = device.jacobian(q)
        x, v = device.forward_kinematics(q), J @ qd
        f_s = u - scene.hand_k * (x - x0) - scene.hand_b * v
        av = (f_s + _plane_force(xv, vv, xv0, scene) - bv * vv) / mv
        e = np.linalg.solve(J, xv - x)
        qd_d, qdd_d = np.linalg.solve(J, vv), np.linalg.solve(J, av)
        tau = (kp @ e + kd @ (qd_d - qd) + mff @ qdd_d + bff * qd_d + bfb * qd
               + c_g * device.gravity_torque(q))
        rest = tau + J.T @ f_s - device.bias_torque(q, qd) - B * qd - device.gravity_torque(q)
        return np.concatenate([qd, np.linalg.solve(device.mass_matrix(q), rest), vv, av])

    z0 = np.concatenate([scene.posture, np.zeros(n), xv0, np.zeros(n)])
    return rhs, z0, lambda z: device.forward_kinematics(z[:n])


def _observer_loop(law, device, scene):
    """z = (q, qd, the filters' states): the observer of task_robust_laws' docstring with
    d = Q Z_n q - Q (tau_m - c_g g + J^T F_s), its filters realised by python-control
    from I_n = diag M(0), b_n the joint's damping (the docstring's defaults)."""
    n = device.dof
    prm = law.params
    w, zeta = prm.observer_bandwidth, prm.observer_damping
    c_g = 1.0 if prm.gravity_model else 0.0
    inertia = np.diag(device.mass_matrix(np.zeros(n)))
    B = _joint_damping(device)
    q_tf = ct.tf([w * w], [1.0, 2.0 * zeta * w, w * w])
    pos = [ct.ss(q_tf * ct.tf([inertia[j], B[j], 0.0], [1.0])) for j in range(n)]
    frc = ct.ss(q_tf)
    k1, k2 = pos[0].nstates, frc.nstates
    x0 = device.forward_kinematics(scene.posture)
    g0 = device.gravity_torque(scene.posture)

    def filter_rates(q, known, xs):
        dxs = np.zeros_like(xs)
        for j in range(n):
            a = slice(j * (k1 + k2), j * (k1 + k2) + k1)
            b = slice(j * (k1 + k2) + k1, (j + 1) * (k1 + k2))
            dxs[a] = pos[j].A @ xs[a] + pos[j].B[:, 0] * q[j]
            dxs[b] = frc.A @ xs[b] + frc.B[:, 0] * known[j]
        return dxs

    def rhs(z, u):
        q, qd, xs = z[:n], z[n:2 * n], z[2 * n:]
        J = device.jacobian(q)
        x, v = device.forward_kinematics(q), J @ qd
        f_s = u - scene.hand_k * (x - x0) - scene.hand_b * v
        # known = tau_m - c_g g + J^T F_s with tau_m = J^T F_e + c_g g - d: the force
        # filter is strictly proper, so d is its state's output, no algebraic loop
        d_pos = np.array([(pos[j].C @ xs[j * (k1 + k2):j * (k1 + k2) + k1])[0]
                          + pos[j].D[0, 0] * q[j] for j in range(n)])
        d_frc = np.array([(frc.C @ xs[j * (k1 + k2) + k1:(j + 1) * (k1 + k2)])[0]
                          for j in range(n)])
        d = d_pos - d_frc
        tau_m = J.T @ _plane_force(x, v, x0, scene) + c_g * device.gravity_torque(q) - d
        known = tau_m - c_g * device.gravity_torque(q) + J.T @ f_s
        dxs = filter_rates(q, known, xs)
        rest = tau_m + J.T @ f_s - device.bias_torque(q, qd) - B * qd - device.gravity_torque(q)
        return np.concatenate([qd, np.linalg.solve(device.mass_matrix(q), rest), dxs])

    # at rest: each position filter under q0, each force filter under its known torque
    # (0 with the gravity model; g(q0) without it, the observer then holds the weight)
    xs0 = []
    for j in range(n):
        xs0.append(-np.linalg.solve(pos[j].A, pos[j].B[:, 0] * scene.posture[j]))
        xs0.append(-np.linalg.solve(frc.A, frc.B[:, 0] * (1.0 - c_g) * g0[j]))
    z0 = np.concatenate([scene.posture, np.zeros(n), *xs0])
    return rhs, z0, lambda z: device.forward_kinematics(z[:n])


def _loop_of(law, device, scene):
    if isinstance(law, TaskImpedanceArchitecture):
        return _impedance_family_loop(law, device, scene)
    if isinstance(law, TaskAdmittanceArchitecture):
        return _admittance_family_loop(law, device, scene)
    if isinstance(law, TaskDisturbanceObserverImpedance):
        return _observer_loop(law, device, scene)
    raise AssertionError(f"{law.name}: a formula this test has no model for")


def _state_space_impedance(law, device, scene):
    rhs, z0, out = _loop_of(law, device, scene)
    n = device.dof
    drift = rhs(z0, np.zeros(n))
    assert np.max(np.abs(drift)) < 1e-9, "not an equilibrium"
    A = _jacobian_of(lambda z: rhs(z, np.zeros(n)), z0)
    Bm = _jacobian_of(lambda u: rhs(z0, u), np.zeros(n))
    C = _jacobian_of(out, z0)
    sys = ct.ss(A, Bm, C, np.zeros((n, n)))
    y = sys.frequency_response(2 * np.pi * FREQUENCIES_HZ).complex  # (out, in, F)
    return np.linalg.inv(np.moveaxis(y, -1, 0))


#: (preset, posture, a unit normal for the wall): the PHANToM (serial), the Falcon-like
#: delta (parallel, its J from the loop closure) and the five-bar (2 joints, level)
DEVICES = {"phantom-premium-1.5": (POSTURE, NORMAL),
           "novint-falcon": (np.array([0.4, 0.5, 0.45]),
                             tuple(np.array([0.6, -0.48, 0.64]))),
           "haply-2diy": (np.array([2.2, 0.9]), (0.6, -0.8))}
#: the presets' motors have no viscous damping: one case gives two of them some, which
#: the joint feels through its capstan squared
OVERRIDES = {"phantom-damped": ("phantom-premium-1.5", {"joint.1.motor_damping": 2e-6,
                                                        "joint.2.motor_damping": 5e-6})}
DEVICES["phantom-damped"] = DEVICES["phantom-premium-1.5"]


def _device(key):
    preset, overrides = OVERRIDES.get(key, (key, {}))
    return hapticlab.get_preset(preset).with_overrides({"force_sensor": True, **overrides})


def _scene(preset, where):
    posture, normal = DEVICES[preset]
    if where == "free":  # a force source: the gravity gradient and lever are a large share
        return SimpleNamespace(wall_k=0.0, wall_b=0.0, hand_k=0.0, hand_b=0.0,
                               posture=posture, normal=normal)
    return SimpleNamespace(wall_k=2.0e3, wall_b=5.0, hand_k=200.0, hand_b=2.0,
                           posture=posture, normal=normal)


PHANTOM = "phantom-premium-1.5"
CASES = [(PHANTOM, name, {}, "contact") for name in LAWS] + [
    (PHANTOM, "open-loop-impedance", {}, "free"),
    (PHANTOM, "force-feedforward-impedance", {}, "free"),
    (PHANTOM, "position-admittance", {"gravity_compensation": False}, "free"),
    (PHANTOM, "cobotic-admittance", {"gravity_compensation": False}, "contact"),
    (PHANTOM, "disturbance-observer-impedance", {"gravity_model": False}, "free"),
    (PHANTOM, "gravity-compensated-impedance", {"gravity_compensation": False}, "free"),
    (PHANTOM, "user-contact-compensated-impedance", {"user_stiffness": 300.0}, "free"),
    ("phantom-damped", "current-loop-impedance", {}, "free"),
    ("phantom-damped", "position-admittance", {}, "free"),
    ("novint-falcon", "open-loop-impedance", {}, "free"),
    ("novint-falcon", "hapticmaster-admittance", {}, "contact"),
    ("haply-2diy", "hybrid-impedance", {}, "contact"),
    ("haply-2diy", "disturbance-observer-impedance", {}, "free"),
]


@pytest.mark.parametrize("preset,name,extra,where", CASES, ids=[
    "-".join([p.replace("-premium-1.5", "").split("-2diy")[0], n,
              *(f"{k}={v}" for k, v in e.items()), w])
    for p, n, e, w in CASES])
def test_formula_matches_the_linearised_closed_loop(preset, name, extra, where):
    device = _device(preset)
    scene = _scene(preset, where)
    cls = LAWS[name]
    plane = Plane(normal=scene.normal, position=float(np.dot(scene.normal, device.
                  forward_kinematics(scene.posture))), stiffness=scene.wall_k,
                  damping=scene.wall_b)
    law = cls(cls.Params(**extra), device, planes_table([plane], device.task_dim), PERIOD)
    if not _one_dof_declares_a_formula(name):
        with pytest.raises(ParameterError, match="no closed-loop impedance formula"):
            task_formula_impedance(law, scene.posture, FREQUENCIES_HZ)
        return
    ours = task_formula_impedance(law, scene.posture, FREQUENCIES_HZ,
                                  wall=plane if where == "contact" else None,
                                  hand_stiffness=scene.hand_k, hand_damping=scene.hand_b)
    ref = _state_space_impedance(law, device, scene)
    scale = np.linalg.norm(ref, axis=(1, 2))
    err = np.linalg.norm(ours.impedance - ref, axis=(1, 2)) / scale
    # they agree to 2e-9 (1.6e-8 on the five-bar, whose closure the test's differences
    # solve); a Richardson step taken at 2h in place of h/2 in the port's gravity and
    # lever gradients is 5e-7 off on the PHANToM in free space
    assert np.max(err) < 1e-7, (name, err)
    assert "left out" in ours.label


# -- 3. along a direction ---------------------------------------------------------------
def test_along_a_direction_the_mass_is_the_device_task_mass():
    device = _phantom()
    cls = LAWS["current-loop-impedance"]
    law = cls(cls.Params(gravity_compensation=True), device, planes_table([], 3), PERIOD)
    f = np.array([2.0, 20.0])
    u = np.array([0.2, -0.5, 0.7])
    z = task_formula_impedance(law, POSTURE, f).along(u)
    w2 = (2 * np.pi * f) ** 2
    mass = (z[0].real - z[1].real) / (w2[1] - w2[0])  # Re Z = k - w^2 u.Lambda.u
    u = u / np.linalg.norm(u)
    assert mass == pytest.approx(u @ device.task_mass(POSTURE) @ u, rel=1e-9)


def test_what_a_formula_leaves_out_is_said():
    device = _phantom()
    notes = {}
    for name, extra in (("current-loop-impedance", {}),
                        ("current-loop-impedance", {"passivity_control": True}),
                        ("motion-feedback-impedance", {}), ("position-admittance", {}),
                        ("disturbance-observer-impedance", {})):
        law = LAWS[name](LAWS[name].Params(**extra), device, planes_table([], 3), PERIOD)
        notes[name, bool(extra)] = " ".join(
            task_formula_impedance(law, POSTURE, [1.0]).warnings)
    assert notes["current-loop-impedance", False] == ""
    assert "passivity controller" in notes["current-loop-impedance", True]
    assert "low-pass at 100 rad/s" in notes["motion-feedback-impedance", False]
    assert "semi-implicit Euler" in notes["position-admittance", False]
    assert "Tustin" in notes["disturbance-observer-impedance", False]


def test_bad_input_is_one_line():
    device = _phantom()
    law = LAWS["current-loop-impedance"](LAWS["current-loop-impedance"].Params(), device,
                                         planes_table([], 3), PERIOD)
    with pytest.raises(ParameterError, match="posture"):
        task_formula_impedance(law, [0.1, 0.2], [1.0])
    with pytest.raises(ParameterError, match="frequency_Hz"):
        task_formula_impedance(law, POSTURE, [0.0, 1.0])
    with pytest.raises(ParameterError, match="hand_stiffness"):
        task_formula_impedance(law, POSTURE, [1.0], hand_stiffness=np.eye(2))
    with pytest.raises(ParameterError, match="direction"):
        task_formula_impedance(law, POSTURE, [1.0]).along([0.0, 0.0, 0.0])


def test_an_unpickled_law_keeps_its_parameters_read_only():
    device = _phantom()
    cls = LAWS["current-loop-impedance"]
    law = cls(cls.Params(), device, planes_table([], 3), PERIOD)
    back = pickle.loads(pickle.dumps(law))
    assert not back.packed.flags.writeable
    meas = law.new_measurement()
    law.measurement_layout.write(meas, joint_position_rad=POSTURE, jacobian=device.jacobian(
        POSTURE), tcp_position_m=device.forward_kinematics(POSTURE))
    assert np.array_equal(back.step(back.initial_state(), meas),
                          law.step(law.initial_state(), meas))
