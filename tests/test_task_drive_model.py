"""The n-joint impedance laws' model of the loop with its drives
(controllers/task_drive_model.py) and the warnings built on it
(``TaskImpedanceArchitecture.default_warnings``).

Three independent numbers:

1. The model's poles are the zeros of the loop's characteristic matrix written here in
   the frequency domain, from the law's equations (task_impedance_law.py's docstring and
   the RST current loop of current_loop.py), with no state augmentation:
   ``Z(s) q = 0``,

       Z(s) = M s^2 + B s + K_g + J^T (K_h + B_h s) J
              - diag(k_t n_r) D(s)^-1 [P_h(s) (T(s)/s diag(k_t n_r)^-1 (J^T F_q(s)
                + B_f P_v(s) s) + k_ec P_v(s) s) - k_e n_r s]

   ``D(s) = L s + R + P_h(s) S(s) / s`` (diagonal), ``P_v``, ``P_h`` the two Padé
   delays, ``F_q(s)`` the law's task force per joint displacement. At each of the model's
   slow poles ``Z`` is singular: its smallest singular value is 1e-7 of its largest.
2. The 1-DoF engine's own sampled loop, linearised exactly (analysis/sampled_loop.py:
   the compiled tick, the hold, the delay, the current loop, back-EMF), on a 1-DoF device
   built from the PHANToM's elbow drive (its RE25 motor, 11.2:1 capstan, the joint's
   inertia at the example's posture, felt at the TCP through |J_1|): with the default
   back-EMF compensation it has a pole outside the unit circle, without it none. The
   n-joint law on the same device (n = 1) gets the same verdicts from the model.
3. The engine's runs of examples/phantom_plane.toml: where the warning says a default
   makes the loop grow, the run is current-limited on a large share of its ticks;
   where it says nothing, the run settles at F/k.
"""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import hapticlab
from hapticlab.controllers.task_drive_model import drive_poles, growing
from hapticlab.controllers.task_port import linearised_port
from hapticlab.controllers.task_registry import get_task_law
from hapticlab.device.as_articulated import as_articulated
from hapticlab.environment.plane import Plane, planes_of_table, planes_table
from hapticlab.operator import TaskSpaceHand
from hapticlab.scenario import scenario_from_dict

EXAMPLE = Path(__file__).parent.parent / "examples" / "phantom_plane.toml"
POSTURE = np.array([0.2, 0.3, 0.5])


def pade(s, tau):
    return (1.0 - s * tau / 2.0) / (1.0 + s * tau / 2.0)


def characteristic(device, port, law, s):
    """``Z(s)`` of the module docstring, from the law's equations."""
    t = law.drive_terms()
    J, n = port.jacobian, device.dof
    kt = np.array([j.torque_per_current for j in device.joints])
    ke = np.array([j.motor.back_emf_constant * j.reduction for j in device.joints])
    R = np.array([j.motor.resistance for j in device.joints])
    L = np.array([j.motor.inductance for j in device.joints])
    T = law.period
    pv, ph = pade(s, T / 2.0), pade(s, T / 2.0 + law.delay * T)
    vel = pv * s  # qd_m per q
    hand = port.hand_stiffness + port.hand_damping * s
    acc = (t.acceleration_cutoff * s / (s + t.acceleration_cutoff) * vel
           if np.any(t.motion_mass) else 0.0)  # unused, its filter's pole is its own
    f_q = (t.environment_gain * -(port.wall_stiffness + port.wall_damping * vel)
           - t.force_gain * hand + np.diag(t.user_stiffness)
           + np.diag(t.user_damping + t.motion_damping) * vel
           + np.diag(t.motion_mass) * acc) @ J
    i_ref = np.diag(1.0 / kt) @ (J.T @ f_q + np.diag(t.viscous) * vel)
    if t.loops:
        tt = np.array([d.t0 * (s + d.omega1) / s for d in t.loops])
        ss = np.array([(d.s1 * s + d.s0) / s for d in t.loops])
    else:
        tt, ss = R, np.zeros(n)
    u = np.diag(tt) @ i_ref + np.diag(t.back_emf) * vel
    drive = L * s + R + ph * ss
    current = np.diag(1.0 / drive) @ (ph * u - np.diag(ke) * s)
    c_g = t.gravity_gain
    k_g = (1.0 - c_g) * (port.gravity_gradient
                          - port.torque_gradient(port.holding_force(port.gravity_torque)))
    return (port.mass_matrix * s * s + np.diag(port.joint_damping) * s + k_g
            + J.T @ hand @ J - np.diag(kt) @ current)


def phantom_law(name, delay=0, **params):
    device = hapticlab.get_preset("phantom-premium-1.5").with_overrides(
        {"force_sensor": True})
    plane = Plane(normal=(0.0, 1.0, 0.0), position=0.08234781, stiffness=500.0)
    cls = get_task_law(name)
    return device, plane, cls(cls.Params(gravity_compensation=True, **params), device,
                              planes_table([plane], 3), 1e-3, delay)


@pytest.mark.parametrize("name, params, delay", [
    ("open-loop-impedance", {"back_emf_compensation": True}, 0),
    ("friction-compensated-impedance", {}, 0),
    ("friction-compensated-impedance", {}, 2),  # the hold's Padé takes T/2 + 2 T
    ("gravity-compensated-impedance", {}, 0),
    ("motion-feedback-impedance", {}, 0),
    ("force-feedforward-impedance", {}, 0),
])
def test_poles_are_the_zeros_of_the_characteristic_matrix(name, params, delay):
    device, plane, law = phantom_law(name, delay, **params)
    assert law.delay == delay
    port = linearised_port(device, POSTURE, plane, np.diag([200.0, 0.0, 200.0]),
                           np.diag([2.0, 2.0, 2.0]))
    poles = drive_poles(device, port, law.drive_terms(), law.period, law.delay)
    slow = poles[(np.abs(poles) < 1500.0) & (np.abs(poles) > 1.0)
                 & (np.abs(poles + law.drive_terms().acceleration_cutoff) > 1e-6)]
    assert slow.size >= 6  # the three joints' modes at least
    for s in slow:
        sv = np.linalg.svd(characteristic(device, port, law, s), compute_uv=False)
        assert sv[-1] <= 1e-7 * sv[0], (name, s, sv)
    # and not at a point beside them: the test can tell a pole from a non-pole
    sv = np.linalg.svd(characteristic(device, port, law, slow[0] + 5.0), compute_uv=False)
    assert sv[-1] > 1e-4 * sv[0]


def elbow_scenario(arch, ctrl):
    """A 1-DoF device with the PHANToM's elbow drive (joint 1 at the example's posture)
    pushed by 1 N into a 500 N/m wall 2 mm away, a hand of 2 N*s/m: the example's
    situation along one axis."""
    ph = hapticlab.get_preset("phantom-premium-1.5")
    joint, m = ph.joints[1], ph.joints[1].motor
    reach = float(np.linalg.norm(ph.jacobian(POSTURE)[:, 1]))   # m/rad at the joint
    ratio = reach / joint.reduction                            # m per motor radian
    shaft = (ph.mass_matrix(POSTURE)[1, 1] - m.rotor_inertia * joint.reduction**2) \
        / joint.reduction**2
    fr = joint.friction
    device = {"preset": "kth-ballscrew", "resistance": m.resistance,
              "inductance": m.inductance, "torque_constant": m.torque_constant,
              "back_emf_constant": m.back_emf_constant, "rotor_inertia": m.rotor_inertia,
              "motor_damping": 0.0, "max_current": m.max_current, "supply_voltage": 24.0,
              "counts_per_rev": 4096, "current_filter_cutoff": 0.0,
              "pitch": 2 * math.pi * ratio, "screw_inertia": shaft,
              "coupling_inertia": 0.0, "moving_mass": 1e-6,
              "viscous_friction": fr.viscous_damping / reach**2,
              "coulomb_friction": fr.coulomb_torque / reach,
              "static_friction": fr.static_torque / reach,
              "stribeck_velocity": fr.stribeck_speed * reach,
              "lower_end_stop": -0.5, "upper_end_stop": 0.5}
    return scenario_from_dict({
        "device": device, "controller": {"architecture": arch, **ctrl},
        "environment": {"objects": [{"type": "wall", "position": 0.002, "side": 1,
                                     "stiffness": 500.0, "damping": 0.0}]},
        "operator": {"type": "hand", "stiffness": 1.0, "damping": 2.0,
                     "motion": {"type": "hold", "level": 1.002}},
        "simulation": {"duration": 2.0, "period": 1e-3}})


@pytest.mark.parametrize("emf, grows", [(None, True), (0.0, False)])
def test_one_joint_verdict_matches_the_one_dof_sampled_loop(emf, grows):
    from hapticlab.analysis.sampled_loop import sampled_loop_poles

    ctrl = {} if emf is None else {"back_emf_compensation": emf}
    scenario = elbow_scenario("friction-compensated-impedance", ctrl)
    # pushed with 1 N (plus the grasp's 1 N/m spring), started where the wall holds it
    sampled = sampled_loop_poles(scenario.controller(), force_N=1.004,
                                 initial_position_m=0.004, hand_stiffness=1.0,
                                 hand_damping=2.0)
    assert sampled.stable is (not grows)
    device = as_articulated(scenario.device)
    cls = get_task_law("friction-compensated-impedance")
    plane = Plane(normal=(-1.0,), position=-0.002, stiffness=500.0)
    params = {} if emf is None else {"back_emf_compensation": [emf]}
    law = cls(cls.Params(**params), device, planes_table([plane], 1), 1e-3)
    hand = TaskSpaceHand(force=(0.0,), anchor=(0.0,), stiffness=(1.0,), damping=(2.0,))
    port = linearised_port(device, np.array([0.004 / device.jacobian(np.zeros(1))[0, 0]]),
                           plane, 1.0, 2.0)
    poles = growing(drive_poles(device, port, law.drive_terms(), law.period, law.delay))
    assert (poles.size > 0) is grows
    warnings = law.default_warnings(np.zeros(1), hand)
    assert any("back_emf_compensation" in w for w in warnings) is grows
    if grows:  # the same mode: the sampled loop's growing pair and the model's
        s_exact = sampled.poles_rad_per_s[np.argmax(sampled.poles_rad_per_s.real)]
        assert abs(abs(poles[0].imag) - abs(s_exact.imag)) < 0.25 * abs(s_exact.imag)


def run_example(name, **params):
    data = tomllib.loads(EXAMPLE.read_text())
    data = copy.deepcopy(data)
    data["controller"] = {"architecture": name, "gravity_compensation": True, **params}
    scenario = scenario_from_dict(data)
    warnings = scenario.law.default_warnings(np.array(scenario.initial_joint_angles),
                                             scenario.hand)
    result = scenario.run()
    limited = [float(np.mean(np.maximum(result[f"joint.{j}.saturated"],
                                        result[f"joint.{j}.current_limited"])))
               for j in range(3)]
    depth = scenario.planes[0].position - result["tcp_position_m.y"][-1]
    return warnings, limited, depth


def test_warning_where_the_back_emf_default_makes_the_plane_cycle():
    warnings, limited, depth = run_example("friction-compensated-impedance")
    assert len(warnings) == 1 and "back_emf_compensation" in warnings[0]
    assert "k / w2 = 2 N*s/m" in warnings[0]  # 500 N/m / 250 rad/s
    assert max(limited) > 0.2  # measured 0.39 and 0.28: the run cycles
    warnings, limited, depth = run_example("friction-compensated-impedance",
                                           back_emf_compensation=[0.0, 0.0, 0.0])
    assert warnings == ()
    assert max(limited) == 0.0
    assert depth == pytest.approx(1.0 / 500.0, abs=0.15e-3)  # F/k, test_phantom_plane's bound


def test_user_damping_above_the_hands_is_named():
    """``b_u - b_hand`` = 10 - 2 N*s/m, the closed form of the free motion's lost damping."""
    _, plane, law = phantom_law("gravity-compensated-impedance")
    hand = TaskSpaceHand(force=(0.0, -1.0, 0.0), anchor=(0.0, 0.0, 0.0),
                         stiffness=(200.0, 0.0, 200.0), damping=(2.0, 2.0, 2.0))
    warnings = law.default_warnings(POSTURE, hand)
    assert "user_damping = 10 N*s/m" in warnings[0] and "8 N*s/m less" in warnings[0]
    assert any("in free space" in w and "without user_damping it has none" in w
               for w in warnings)
    calm = get_task_law("gravity-compensated-impedance")
    law0 = calm(calm.Params(user_damping=0.0, back_emf_compensation=[0.0, 0.0, 0.0]),
                law.device, law.environment_table, 1e-3)
    assert law0.default_warnings(POSTURE, hand) == ()
    # a stiffer hand damping (12 N*s/m) than b_u: no user-damping sentence
    firm = TaskSpaceHand(force=(0.0, -1.0, 0.0), anchor=(0.0, 0.0, 0.0),
                         stiffness=(200.0, 0.0, 200.0), damping=(12.0, 12.0, 12.0))
    assert not any("fed forward" in w for w in law.default_warnings(POSTURE, firm))


def test_planes_of_table_inverts_planes_table():
    planes = [Plane(normal=(0.0, 0.6, 0.8), position=0.1, stiffness=700.0, damping=3.0),
              Plane(normal=(1.0, 0.0, 0.0), position=-0.2, stiffness=50.0)]
    assert planes_of_table(planes_table(planes, 3), 3) == planes
