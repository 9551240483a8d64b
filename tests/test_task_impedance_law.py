"""The impedance family on n joints (controllers/task_impedance_law.py, task_impedance_family.py).

1. n = 1: on the 1-DoF thesis device as a one-joint articulated device (joint = motor
   shaft, ``J = P``: Device.as_articulated), each of the eight architectures' duties,
   currents, voltages and port energy equal the 1-DoF architecture's kernel's, tick by
   tick with the state carried, to 1e-12 of the signal's range, on the measurement
   sequence of test_law_terms (in and out of a stiff wall, current limit and voltage
   saturation visited), with defaults and with passivity control on under delay.
2. The PHANToM (3 joints): the duties equal a plain-numpy restatement of the law's
   docstring equations (written here, with the family docstring's defaults derived
   from the device here), at random postures and measurements, over several ticks.
3. Physics: the PHANToM pushed into a plane by a 1 N hand settles at F/k within the
   bound tests/test_phantom_plane.py derives, under the current-loop and the
   friction-compensated laws.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from law_reference import CurrentLoop
from test_law_terms import PERIOD, WALL, _device, _measurements
from test_phantom_plane import settled_bound_and_residual

import hapticlab
from hapticlab.controllers import REGISTRY
from hapticlab.controllers.task_impedance_family import TASK_LAWS
from hapticlab.device.as_articulated import as_articulated
from hapticlab.engine.articulated_run import simulate_articulated
from hapticlab.environment import Environment, Wall
from hapticlab.environment.plane import Plane, planes_table
from hapticlab.errors import ParameterError
from hapticlab.operator import TaskSpaceHand

NAMES = [cls.name for cls in TASK_LAWS]
TASK = {cls.name: cls for cls in TASK_LAWS}
TICKS = 400


def test_the_family_is_the_one_dof_impedance_family():
    from hapticlab.controllers.impedance_law import ImpedanceArchitecture

    one_dof = sorted(n for n, c in REGISTRY.items() if issubclass(c, ImpedanceArchitecture))
    assert sorted(NAMES) == one_dof


# -- 1. n = 1 is the 1-DoF law --------------------------------------------------------------
def _one_joint_measurement(law, device, row):
    """The n-joint measurement of the 1-DoF reading ``[t, x, v, i, F_s]``: q = x / P,
    qd = v / P, J = P, g = P M g sin(alpha) (the slider's holding torque)."""
    P = device.ratio
    m = law.new_measurement()
    law.measurement_layout.write(
        m, time=row[0], joint_position_rad=[row[1] / P], joint_velocity_rad_per_s=[row[2] / P],
        current_A=[row[3]], force_N=[row[4]], tcp_position_m=[row[1]],
        tcp_velocity_m_per_s=[row[2]], jacobian=[[P]],
        gravity_torque_N_m=[-P * device.gravity_force])
    return m


@pytest.mark.parametrize("variant", ["defaults", "passivity"])
@pytest.mark.parametrize("name", NAMES)
def test_one_joint_reproduces_the_one_dof_law(name, variant):
    device = _device()
    articulated = as_articulated(device)
    if TASK[name].needs_force_sensor:
        assert articulated.force_sensor is not None
    one, task = REGISTRY[name], TASK[name]
    extra = {"passivity_control": True} if variant == "passivity" else {}
    delay = 1 if variant == "passivity" else 0
    # with passivity control, an undamped 2e4 N/m wall: its sampled spring gives out more
    # than it took, within the current limit, so the budget's clip binds (not the limit)
    wall = WALL if variant == "defaults" else (WALL[0], WALL[1], 2.0e4, 0.0)
    ctrl = one(one.Params(**extra), device, Environment((Wall(*wall),)), PERIOD, delay)
    plane = Plane(normal=(-wall[1],), position=-wall[1] * wall[0], stiffness=wall[2],
                  damping=wall[3])
    law = task(task.Params(**extra), articulated, planes_table([plane], 1), PERIOD, delay)
    meas = _measurements("impedance")[:TICKS]
    s1, s2 = ctrl.initial_state(), law.initial_state()
    o1, o2 = np.zeros(ctrl.output_size), np.zeros(law.output.size)
    names = ("duty", "current_reference_A", "voltage_command_V", "environment_force_N",
             "observed_energy_J", "acceleration_estimate_m_per_s2",
             "passivity_damping_Ns_per_m")
    got = {k: np.zeros(TICKS) for k in names}
    want = {k: np.zeros(TICKS) for k in names}
    col = {k: 1 + ctrl.internal_signals.index(k) for k in names[1:]}
    view = law.output.view(o2)
    for k in range(TICKS):
        ctrl.step(s1, meas[k].copy(), o1)
        law.step(s2, _one_joint_measurement(law, device, meas[k]), o2)
        want["duty"][k] = o1[0]
        for n in names[1:]:
            want[n][k] = o1[col[n]]
        for n in names:
            got[n][k] = float(np.asarray(view[n]).reshape(-1)[0])
    for n in names:
        scale = np.max(np.abs(want[n])) + 1e-30
        np.testing.assert_allclose(got[n], want[n], rtol=0, atol=1e-12 * scale,
                                   err_msg=f"{name} ({variant}): {n}")
    # the sequence is no idle one: the wall pushes, and the limits act
    assert np.max(np.abs(want["environment_force_N"])) > 10.0
    if variant == "passivity":  # the budget clipped the wall, well inside the current limit
        f_wall = np.array([-max(0.0, wall[2] * (x - wall[0]) + wall[3] * v)
                           if x > wall[0] else 0.0 for x, v in meas[:, 1:3]])
        assert np.max(np.abs(f_wall)) < 0.2 * device.max_force
        assert np.max(np.abs(want["environment_force_N"] - f_wall)) > 0.2 * np.max(np.abs(f_wall))


# -- 2. the PHANToM against the docstring, restated ------------------------------------------
G_ON = {"gravity-compensated-impedance", "hybrid-impedance"}


class Reference:
    """task_impedance_law.py's equations and task_impedance_family.py's terms and
    defaults, written out in numpy from their docstrings."""

    def __init__(self, name, params, device, plane, period, open_loop_emf=False):
        self.d, self.plane, self.T = device, plane, period
        n, m = device.dof, device.task_dim
        joints = device.joints
        q0 = np.zeros(n)
        J0 = device.jacobian(q0)
        damping = np.array([j.friction.viscous_damping + j.motor.motor_damping
                            * j.reduction**2 for j in joints])
        emf = np.array([j.motor.back_emf_constant * j.reduction for j in joints])
        coulomb = np.array([j.friction.coulomb_torque for j in joints])
        band = 5e-3 / np.sqrt((J0**2).sum(axis=0))
        Jp = np.linalg.pinv(J0)
        felt_m = np.diag(Jp.T @ device.mass_matrix(q0) @ Jp)
        felt_b = np.diag(Jp.T @ np.diag(damping) @ Jp)
        z = np.zeros
        self.ge, self.K, self.wa = 1.0, 0.0, 100.0
        self.bf, self.fc, self.vb, self.ke = z(n), z(n), np.ones(n), z(n)
        self.ku, self.bu, self.mc, self.bc = z(m), z(m), z(m), z(m)
        self.gravity = name in G_ON
        self.loop = name != "open-loop-impedance"
        if name in ("friction-compensated-impedance", "user-contact-compensated-impedance",
                    "gravity-compensated-impedance"):
            self.bf, self.fc, self.vb, self.ke = 0.9 * damping, coulomb, band, emf
        if name in ("user-contact-compensated-impedance", "gravity-compensated-impedance"):
            self.bu = np.full(m, 10.0)
        if name == "force-feedforward-impedance":
            self.ge, self.K, self.ke = 3.0, 2.0, emf  # (a), K = 2: (1 + K) F_e + K F_s
        if name in ("motion-feedback-impedance", "hybrid-impedance"):
            self.mc, self.bc, self.ke = 0.5 * felt_m, 0.5 * felt_b, emf
        if name == "hybrid-impedance":
            self.ge, self.K, self.fc, self.vb = 2.0, 1.0, coulomb, band
        if open_loop_emf:  # open loop's back_emf_compensation = true: the joints' k_e n_r
            self.ke = emf
        self.loops = [CurrentLoop(j.motor.resistance, j.motor.inductance, 300.0, 250.0,
                                  period, j.amplifier.supply_voltage) for j in joints]
        self.first = True

    def __call__(self, q, qd, i, fs):
        d, pl = self.d, self.plane
        x, J = d.forward_kinematics(q), d.jacobian(q)
        v = J @ qd
        if self.first:
            self.x0, self.v_prev, self.acc, self.first = x, v, np.zeros_like(x), False
        aa = math.exp(-self.wa * self.T)
        self.acc = aa * self.acc + (1 - aa) * (v - self.v_prev) / self.T
        self.v_prev = v
        normal = np.array(pl.normal)
        depth = pl.position - normal @ x
        fe = normal * max(0.0, pl.stiffness * depth - pl.damping * normal @ v) if depth > 0 \
            else np.zeros_like(x)
        F = self.ge * fe + self.K * fs + self.ku * (x - self.x0) + self.bu * v \
            + self.mc * self.acc + self.bc * v
        tau = J.T @ F + self.bf * qd + self.fc * np.clip(qd / self.vb, -1, 1)
        if self.gravity:
            tau = tau + d.gravity_torque(q)
        duty = np.zeros(d.dof)
        for j, joint in enumerate(d.joints):
            imax = joint.motor.max_current
            i_ref = min(imax, max(-imax, tau[j] / (joint.reduction * joint.motor.torque_constant)))
            if self.loop:
                u = self.loops[j](i_ref, i[j], self.ke[j] * qd[j])
            else:
                u = joint.motor.resistance * i_ref + self.ke[j] * qd[j]
            duty[j] = u / joint.amplifier.supply_voltage
        return duty


@pytest.mark.parametrize("name", [*NAMES, "open-loop-impedance+emf"])
def test_phantom_duties_match_the_docstring(name):
    device = hapticlab.get_preset("phantom-premium-1.5").with_overrides({"force_sensor": True})
    plane = Plane(normal=(0.0, 1.0, 0.0), position=0.085, stiffness=800.0, damping=2.0)
    emf = name.endswith("+emf")
    name = name.removesuffix("+emf")
    params = TASK[name].Params(back_emf_compensation=True) if emf else TASK[name].Params()
    law = TASK[name](params, device, planes_table([plane], 3), PERIOD)
    ref = Reference(name, law.params, device, plane, PERIOD, open_loop_emf=emf)
    rng = np.random.default_rng(3)
    state = law.initial_state()
    out = np.zeros(law.output.size)
    q_mid = np.array([0.2, 0.3, 0.5])
    duties, wants, accs, want_accs = [], [], [], []
    for k in range(40):
        q = q_mid + 0.05 * np.sin(0.3 * k + np.arange(3)) + 0.01 * rng.standard_normal(3)
        qd = rng.standard_normal(3)
        i = 0.3 * rng.standard_normal(3)
        fs = rng.standard_normal(3)
        J = device.jacobian(q)
        m = law.new_measurement()
        law.measurement_layout.write(
            m, time=k * PERIOD, joint_position_rad=q, joint_velocity_rad_per_s=qd,
            current_A=i, force_N=fs, tcp_position_m=device.forward_kinematics(q),
            tcp_velocity_m_per_s=J @ qd, jacobian=J, gravity_torque_N_m=device.gravity_torque(q))
        law.step(state, m, out)
        duties.append(np.array(law.output.view(out)["duty"]))
        wants.append(ref(q, qd, i, fs))
        accs.append(np.array(law.output.view(out)["acceleration_estimate_m_per_s2"]))
        want_accs.append(ref.acc)
    duties, wants = np.array(duties), np.array(wants)
    np.testing.assert_allclose(duties, wants, rtol=0, atol=1e-12 * np.max(np.abs(wants)))
    np.testing.assert_allclose(accs, want_accs, rtol=0,
                               atol=1e-12 * np.max(np.abs(want_accs)))
    assert np.max(np.abs(wants)) > 1e-3


# -- passivity control on three joints ----------------------------------------------------------
def restated_passivity(device, xs, js, raw, delay, margin):
    """The passivity controller from task_impedance_law.py's docstring, by a different
    route: the candidates for ``lambda`` (1, 0, ``B / w+``, ``B / w-``, the current
    limit's ends), the feasible one nearest 1 (0 when none is); the observer and the
    reservations restated alongside. Returns the forces and energies per tick."""
    tau_max = np.array([j.torque_per_current * j.motor.max_current for j in device.joints])
    dq = device.position_quanta
    energy, forces, reserved = 0.0, [], []
    out_e, out_f, out_a = [], [], []
    for k in range(len(xs)):
        if k:
            held = forces[k - 1 - delay] if k - 1 - delay >= 0 else np.zeros(3)
            energy -= held @ (xs[k] - xs[k - 1])
        d = xs[k] - xs[k - 1] if k else np.zeros(3)
        M = np.full(3, margin) if margin is not None else 2.0 * np.abs(js[k]) @ dq
        lo, hi = d - M, d + M
        lo[np.abs(lo) <= 1e-9 * M] = 0.0
        hi[np.abs(hi) <= 1e-9 * M] = 0.0
        fe = raw[k]
        budget = energy - sum(reserved[max(0, k - delay):k])
        w_hi = np.sum(np.maximum(fe * lo, fe * hi))
        w_lo = np.sum(np.minimum(fe * lo, fe * hi))
        torque = np.abs(js[k].T @ fe)
        limit = np.min(tau_max[torque > 0] / torque[torque > 0]) if np.any(torque > 0) \
            else np.inf

        cands = [1.0, 0.0, limit, -limit]
        cands += [budget / w for w in (w_hi, w_lo) if w != 0.0]
        scale = abs(w_hi) + abs(w_lo)
        ok = [c for c in cands if np.isfinite(c)
              and max(c * w_hi, c * w_lo) <= budget + 1e-12 * (abs(budget) + abs(c) * scale)
              and abs(c) <= limit * (1 + 1e-12)]
        lam = min(ok, key=lambda c: abs(c - 1.0)) if ok else 0.0
        # Hannaford-Ryu's damper along the corner whose budget bound binds (w+'s corner
        # maximises F_e . d, w-'s minimises it); none where 1 or the current limit is kept
        corner = None
        if not ok or (w_hi != 0.0 and lam == budget / w_hi and lam != limit):
            corner = np.where(fe * hi >= fe * lo, hi, lo)
        elif w_lo != 0.0 and lam == budget / w_lo and lam != limit:
            corner = np.where(fe * hi >= fe * lo, lo, hi)
        alpha = 0.0
        if corner is not None and lam != 1.0 and corner @ corner > 0.0:
            alpha = (1.0 - lam) * (fe @ corner) * PERIOD / (corner @ corner)
        out_a.append(alpha)
        f = lam * fe
        forces.append(f)
        reserved.append(max(0.0, np.sum(np.maximum(f * lo, f * hi))))
        out_e.append(energy)
        out_f.append(f)
    return np.array(out_f), np.array(out_e), np.array(out_a)


def _passivity_run(control, delay, margin=1e-5):
    """The PHANToM's TCP driven in and out of a stiff tilted plane along a smooth joint
    path (a sampled spring gives out more than it took: the leak the controller stops)."""
    device = hapticlab.get_preset("phantom-premium-1.5")
    normal = (0.6, 0.8, 0.0)
    q_mid = np.array([0.2, 0.3, 0.5])
    plane_at = float(np.array(normal) @ device.forward_kinematics(q_mid))
    plane = Plane(normal=normal, position=plane_at, stiffness=5000.0)
    cls = TASK["open-loop-impedance"]
    params = cls.Params(passivity_control=True, passivity_margin=margin) if control \
        else cls.Params()
    if control and margin is None:
        params = cls.Params(passivity_control=True)
    law = cls(params, device, planes_table([plane], 3), PERIOD, delay)
    state, out = law.initial_state(), np.zeros(law.output.size)
    view = law.output.view(out)
    xs, forces, energy, raw, js, alpha = [], [], [], [], [], []
    for k in range(TICKS):
        t = k * PERIOD
        q = q_mid + np.array([0.02, -0.03, 0.04]) * np.sin(2 * np.pi * 5.0 * t)
        qd = np.array([0.02, -0.03, 0.04]) * 2 * np.pi * 5.0 * np.cos(2 * np.pi * 5.0 * t)
        J = device.jacobian(q)
        x = device.forward_kinematics(q)
        m = law.new_measurement()
        law.measurement_layout.write(
            m, time=t, joint_position_rad=q, joint_velocity_rad_per_s=qd, current_A=np.zeros(3),
            force_N=np.full(3, np.nan), tcp_position_m=x, tcp_velocity_m_per_s=J @ qd,
            jacobian=J, gravity_torque_N_m=device.gravity_torque(q))
        law.step(state, m, out)
        xs.append(x)
        forces.append(np.array(view["environment_force_N"]))
        energy.append(float(view["observed_energy_J"]))
        raw.append(plane.force(x, J @ qd))
        js.append(J)
        alpha.append(float(view["passivity_damping_Ns_per_m"]))
    return (np.array(xs), np.array(forces), np.array(energy), np.array(raw), np.array(js),
            device, np.array(alpha))


@pytest.mark.parametrize("delay", [0, 1])
def test_vector_passivity_observer_and_controller(delay):
    """The observer is ``E_k = E_(k-1) - F_(k-1-n) . (x_k - x_(k-1))`` (restated here);
    with every displacement inside its box ``d_k +- M`` (checked), the controller keeps
    ``E_k >= 0`` at every tick, where without it the sampled plane gives energy out."""
    margin = 1e-5
    for control in (True, False):
        x, f, e, raw, _js, _device, _alpha = _passivity_run(control, delay, margin)
        d = np.diff(x, axis=0)
        assert np.max(np.abs(np.diff(d, axis=0))) <= margin  # the premise of the guarantee
        booked = np.zeros(TICKS)
        for k in range(1, TICKS):
            held = f[k - 1 - delay] if k - 1 - delay >= 0 else np.zeros(3)
            booked[k] = booked[k - 1] - held @ (x[k] - x[k - 1])
        np.testing.assert_allclose(e, booked, rtol=0, atol=1e-12 * np.max(np.abs(booked)))
        # the force kept the plane's direction: lambda F_e, 0 <= lambda
        cross = np.cross(f, raw)
        assert np.max(np.abs(cross)) <= 1e-9 * np.max(np.abs(raw)) ** 2
        if control:
            assert np.min(e) >= -1e-12
            assert np.max(np.abs(f - raw)) > 0.1  # it acted
        else:
            assert np.min(e) < -1e-4  # the leak it stops: 0.85 mJ (delay 0), 2.5 mJ (delay 1)
            np.testing.assert_allclose(f, raw, rtol=1e-12, atol=0)


@pytest.mark.parametrize("margin", [1e-5, None, 1e-7], ids=["margin", "two-counts", "too-small"])
@pytest.mark.parametrize("delay", [0, 2])
def test_vector_passivity_controller_matches_its_docstring(delay, margin):
    """Tick by tick, the kernel's port forces and energies equal the docstring's
    controller restated here (restated_passivity), with a constant margin, with the
    default two counts of every encoder at the TCP, and with one too small for the
    motion (0.1 um: the displacements leave their boxes, the store runs into deficit,
    and the branches of a negative budget, a negative lambda among them, are visited)."""
    x, f, e, raw, js, device, alpha = _passivity_run(True, delay, margin)
    want_f, want_e, want_a = restated_passivity(device, x, js, raw, delay, margin)
    np.testing.assert_allclose(f, want_f, rtol=0, atol=1e-9 * np.max(np.abs(raw)))
    np.testing.assert_allclose(e, want_e, rtol=0, atol=1e-9 * np.max(np.abs(want_e)))
    np.testing.assert_allclose(alpha, want_a, rtol=0, atol=1e-9 * np.max(np.abs(want_a)))
    assert np.max(np.abs(want_a)) > 0.0
    assert np.max(np.abs(f - raw)) > 0.1
    if margin == 1e-7:
        assert np.min(want_e) < 0.0
        assert np.any(np.sum(want_f * raw, axis=1) < 0.0)  # lambda < 0 somewhere


# -- refusals ---------------------------------------------------------------------------------
def test_refusals_name_the_field():
    phantom = hapticlab.get_preset("phantom-premium-1.5")
    table = planes_table([], 3)
    cls = TASK["friction-compensated-impedance"]
    with pytest.raises(ParameterError, match=r"viscous_compensation has 2 entries: .* 3 joints"):
        cls(cls.Params(viscous_compensation=[0.1, 0.2]), phantom, table, PERIOD)
    with pytest.raises(ParameterError, match=r"coulomb_compensation\[1\] = -1.0 is not allowed"):
        cls.Params(coulomb_compensation=[0.0, -1.0, 0.0])
    with pytest.raises(ParameterError, match="must be a list of numbers, one per joint"):
        cls.Params(velocity_band=0.1)
    with pytest.raises(ParameterError, match="passivity_margin = 0.001 needs passivity_control"):
        cls(cls.Params(passivity_margin=1e-3), phantom, table, PERIOD)
    ff = TASK["force-feedforward-impedance"]
    with pytest.raises(ParameterError, match="needs a force sensor at the TCP"):
        ff(ff.Params(), phantom, table, PERIOD)


# -- 3. physics: the PHANToM pushed into a plane settles at F/k -------------------------------
#: friction-compensated with its back-EMF compensation off: with the 1-DoF default (the
#: joint's whole k_e n_r fed forward) the PHANToM keeps a limit cycle of a few mm about the
#: plane (measured: 4.6 rad/s at joint 2 after 1 s; 25 % of it still 0.24 rad/s): the
#: electrical damping k_t k_e n_r^2 / R = 0.045 N*m*s/rad, ninety times the joints'
#: viscous 0.5 mN*m*s/rad, is what damps it, and the feed-forward takes it away
#: (docs/task-space.md)
SETTLES = {"current-loop-impedance": {},
           "friction-compensated-impedance": {"back_emf_compensation": [0.0, 0.0, 0.0]}}


@pytest.mark.parametrize("name", sorted(SETTLES))
def test_phantom_settles_at_f_over_k(name):
    device = hapticlab.get_preset("phantom-premium-1.5")
    plane = Plane(normal=(0.0, 1.0, 0.0), position=0.08234781, stiffness=500.0)
    hand = TaskSpaceHand(force=(0.0, -1.0, 0.0), anchor=(0.05699817, 0.08434781, 0.06618079),
                         stiffness=(200.0, 0.0, 200.0), damping=(2.0, 2.0, 2.0))
    cls = TASK[name]
    law = cls(cls.Params(gravity_compensation=True, **SETTLES[name]), device,
              planes_table([plane], 3), PERIOD)
    result = simulate_articulated(device, law, hand, 1.0, PERIOD, substeps=10,
                                  initial_joint_angles=[0.2, 0.3, 0.5], held_start=True)
    scenario = SimpleNamespace(device=device, planes=[plane], hand=hand)
    target = 1.0 / plane.stiffness
    depth = plane.position - result["tcp_position_m.y"][-1]
    bound, _residual, _static, qd = settled_bound_and_residual(scenario, result)
    assert np.max(np.abs(qd)) < 1e-6
    assert bound < 0.1 * target
    assert abs(depth - target) <= bound
