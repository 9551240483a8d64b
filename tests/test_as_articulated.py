"""n = 1 is the same physics: a 1-DoF preset as one articulated joint (Device.as_articulated,
the motor shaft through the slider), integrated by the n-joint plant
(hapticlab.engine.articulated_plant.articulated_step: classical RK4, 10 sub-steps a
period, the windings' current limit, dry friction, end stops), against today's 1-DoF
plant (hapticlab.engine.tick.plant_period built by hapticlab.engine.setup.plant_model:
the exact zero-order hold of the linear part), under the same duties held per period.

The two share no code on the rigid body or the electrics: one is the matrix exponential
of the TCP-side linear model, the other RK4 on the joint-side ODE. What each may miss:

* the current. RK4 advances a free current transient by its stability polynomial
  ``R4(z) = 1 + z + z^2/2 + z^3/6 + z^4/24``, ``z = -h R / L``, where the exact step is
  ``e^z``; a duty step at a period's start (``di = dd U / R``) leaves at the period's end,
  ``n`` sub-steps later, the error ``n e^((n-1) z) |e^z - R4(z)| di`` (the local error
  ``|e^z - R4| e^((k-1) z) di`` made at each of the ``n`` sub-steps, decayed alike). The
  tests allow twice that;
* dry friction. The n-joint plant applies each sub-step's held friction torque ``f`` after
  the sub-step's integration (its docstring's step 2): to the velocity, the position and,
  through the back-EMF, the current (``+ k_e h phi_2(z) / L`` per rad/s removed), and
  gives back the torque that those changes of current and of damping torque make within
  the sub-step. Without that last part, the splitting biases the friction torque by the
  share ``eps = (h / m)(b / 2 + k_t k_e h phi_3(z) / L)`` (the response of ``L di/dt = -R
  i - k_e dv(t)`` to the ramp ``dv(t) = -(h f / m) t / h``, integrated, and ``-b dv(t)``
  integrated), which the electrical and viscous damping ``b + k_t k_e / R`` turn into a
  velocity error ``dv = eps F_c / (b + k_t k_e / R)``: the first-order bound
  (:func:`friction_bounds`) of the position ``P dv t`` (held for the run's ``t``) and the
  current ``2 k_e dv / R``. With it given back, classical RK4 is held to its frictionless
  allowances; ETD4 and the split scheme to the first-order bound. Before the back-EMF term
  (friction's velocity change seen by the current one sub-step late, a first-order error)
  the Rice paddle was off by 2.5e-6 m and 6.3e-5 A, the PHANToM joint by 5.8e-6 m and
  4.2e-5 A: past every bound here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hapticlab.device import get_preset
from hapticlab.device.as_articulated import as_articulated
from hapticlab.engine import articulated_plant as ap
from hapticlab.engine.plant_layout import PERIOD_DRIVE_SIZE, W_VOLTAGE
from hapticlab.engine.setup import plant_model
from hapticlab.engine.tick import plant_period
from hapticlab.mechanism.base import dynamics_kernel
from hapticlab.operator import ForceOperator
from hapticlab.signals import Hold

PERIOD = 1e-3
N_SUB = 10
H = PERIOD / N_SUB
N_TICKS = 500  # 0.5 s
NO_FRICTION = {"coulomb_friction": 0.0, "static_friction": 0.0}



#: a one-joint device has no coupled limit
NO_LIMITS = np.zeros((0, 2))

def duties(amplitude: float) -> np.ndarray:
    """A 3 Hz sine plus an 11 Hz square wave (duty steps that start current transients)."""
    t = np.arange(N_TICKS) * PERIOD
    return amplitude * (np.sin(2 * np.pi * 3.0 * t) + 0.3 * np.sign(np.sin(2 * np.pi * 11.0 * t)))


def both(device, duty, force_N=0.0, method=ap.METHOD_RK4):
    """``(x, i)`` per tick from today's exact plant and from the articulated joint (its
    TCP ``P q``), the ticks each flagged current-limited, and each period's mean voltage
    (exact, joint)."""
    model = plant_model(device, ForceOperator(force=Hold(force_N)), PERIOD, N_SUB)
    z1 = np.zeros(3)
    f_ref = np.full(N_SUB + 1, force_N)
    drive1 = np.zeros(PERIOD_DRIVE_SIZE)
    art = as_articulated(device)
    P = device.ratio
    dynamics, mech_p = dynamics_kernel(art.mechanism), art.mechanism.parameters()
    joint_p = ap.device_joint_table(art)
    coef = np.empty((1, len(ap.COEF_FIELDS)))
    ap.electrical_coefficients(joint_p, H, coef)
    M, work = np.empty((1, 1)), np.zeros((ap.WORK_SIZE + 1, 1))
    drive = np.zeros((len(ap.DRIVE_ROWS), 1))
    z = np.zeros((3, 1))
    tau_ext = np.array([P * force_N])  # J^T F
    exact, joint = [z1[[0, 2]].copy()], [np.zeros(2)]
    limited = [0, 0]
    volts = []  # each period's mean voltage, (exact, joint)
    for d in duty:
        plant_period(model.plant_p, model.phi, model.g0, model.g1, model.gram, N_SUB, PERIOD,
                     z1, f_ref, 0, float(d), drive1)
        ap.articulated_step(method, dynamics, mech_p, joint_p,
                            NO_LIMITS, coef, N_SUB, PERIOD, z, np.array([float(d)]), tau_ext,
                            M, work, drive)
        exact.append(z1[[0, 2]].copy())
        joint.append(np.array([P * z[ap.Z_Q, 0], z[ap.Z_I, 0]]))
        limited[0] += int(drive1[3])
        limited[1] += int(drive[ap.D_LIMITED, 0])
        volts.append((drive1[W_VOLTAGE], drive[ap.D_VOLTAGE, 0]))
    return np.array(exact), np.array(joint), limited, np.array(volts)


def rk4_current_bound(device, duty) -> float:
    """Twice ``n e^((n-1) z) |e^z - R4(z)| di`` (the module's docstring)."""
    z = -H * device.motor.resistance / device.motor.inductance
    r4 = 1.0 + z + z * z / 2.0 + z**3 / 6.0 + z**4 / 24.0
    step = np.max(np.abs(np.diff(duty))) * device.amplifier.supply_voltage / (
        device.motor.resistance)
    return 2.0 * N_SUB * math.exp((N_SUB - 1) * z) * abs(math.exp(z) - r4) * step


def friction_bounds(device, duration_s) -> tuple[float, float]:
    """The friction splitting's first-order position and current bounds (the module's
    docstring)."""
    art = as_articulated(device)
    joint = ap.device_joint_table(art)[0]
    m = art.mass_matrix(np.zeros(1))[0, 0]
    R, L, ke, kt = (joint[ap.J_R], joint[ap.J_L], joint[ap.J_KE], joint[ap.J_KT])
    b = joint[ap.J_DAMPING]
    z = -H * R / L
    phi3 = sum(z**k / math.factorial(k + 3) for k in range(30))
    eps = H / m * (b / 2.0 + kt * ke * H * phi3 / L)
    dv = eps * joint[ap.J_COULOMB] / (b + kt * ke / R)
    return device.ratio * dv * duration_s, 2.0 * ke * dv / R


def test_kth_ballscrew_as_one_joint_is_the_exact_plant():
    """The thesis's device, its friction on, inclined 0.5 rad (gravity holds), a 2 N force
    at the TCP, and its current limit lowered to 3 A so that the limit binds (its own
    20.3 A is above the supply's stall current 15.4 V / 2.07 ohm). Measured: 8.4e-11 m of a
    0.95 mm travel, 5.1e-5 A of 3 A (the bound 1.2e-4 A), the limit on the same 308 of the
    500 ticks. The friction (0.005 N on the 397 kg reflected mass) is below every error."""
    device = get_preset("kth-ballscrew").with_overrides({"max_current": 3.0, "inclination": 0.5})
    duty = duties(0.8)
    exact, joint, limited, _ = both(device, duty, force_N=2.0)
    assert np.ptp(exact[:, 0]) > 5e-4
    assert np.max(np.abs(exact[:, 1])) == pytest.approx(3.0, abs=1e-12)
    assert limited[0] == limited[1] > 100
    assert np.max(np.abs(joint[:, 0] - exact[:, 0])) < 1e-9
    assert np.max(np.abs(joint[:, 1] - exact[:, 1])) < rk4_current_bound(device, duty)


@pytest.mark.parametrize("friction", [False, True])
def test_haptic_paddle_as_one_joint_is_the_exact_plant(friction):
    """The Rice paddle (a capstan), its current limit (1.88 A) binding and its end stops
    (+-45 mm) met. Frictionless, measured 3.0e-9 m of the 90 mm travel and 1.9e-6 A (the
    bound 4.8e-6 A); the stops' impacts add to RK4's position error, so 1e-8 m is allowed.
    With its friction (0.15 N Coulomb, 0.2 N static, on 0.13 kg), held to the same
    allowances: measured 2.4e-9 m and 1.9e-6 A (the first-order bound of the module's
    docstring, 2.4e-6 m and 1.3e-5 A, is met by far), the periods' mean voltages within
    R times the current's allowance of the exact plant's; before the back-EMF term, 2.5e-6 m
    and 6.3e-5 A."""
    preset = get_preset("rice-haptic-paddle")
    device = preset if friction else preset.with_overrides(NO_FRICTION)
    duty = duties(0.5)
    exact, joint, limited, volts = both(device, duty)
    stops = device.end_stops
    assert np.min(exact[:, 0]) == stops.lower_end_stop
    assert np.max(exact[:, 0]) == stops.upper_end_stop
    assert limited[0] == limited[1] > 100
    # the amplifier's limit holds the winding's current within +-I_max (its voltage moved
    # once more where friction's back-EMF term would have pushed the current past it)
    assert np.max(np.abs(joint[:, 1])) <= device.motor.max_current * (1.0 + 1e-12)
    dx = np.max(np.abs(joint[:, 0] - exact[:, 0]))
    di = np.max(np.abs(joint[:, 1] - exact[:, 1]))
    assert dx < 1e-8
    assert di < rk4_current_bound(device, duty)
    if friction:
        # a limited sub-step's voltage holds the current at the bound against R i and the
        # back-EMF: its error is R times the current's allowance (measured 4.0e-6 V)
        dvolt = np.max(np.abs(volts[:, 0] - volts[:, 1]))
        assert dvolt < device.motor.resistance * rk4_current_bound(device, duty)


@pytest.mark.parametrize(("friction", "method"), [
    (False, ap.METHOD_RK4), (True, ap.METHOD_RK4), (True, ap.METHOD_ETD4),
    (True, ap.METHOD_SPLIT)])
def test_phantom_joint_two_is_the_exact_plant_where_rk4_is_hardest(friction, method):
    """The PHANToM joint-2 preset: its winding's L / R = 0.11 ms is about one sub-step
    (z = -0.92, RK4's |e^z - R4(z)| = 4.6e-3), the hardest case for RK4's current. Within
    the travel, without friction measured 9.4e-13 m of a 77 mm travel and 4.4e-6 A (the
    bound 8.3e-6 A); with its friction (0.048 N Coulomb, 0.06 N static, on 0.07 kg, stuck
    at the reversals) 1.4e-9 m and 4.6e-6 A; before the back-EMF term, 5.8e-6 m and 4.2e-5
    A. ETD4 and the split scheme (their current's linear part exact; measured without
    friction 2.7e-8 m, 2.6e-7 A and 1.0e-8 m, 2.7e-7 A) are held to the first-order bound
    (4.4e-6 m, 1.0e-5 A): measured 3.0e-8 m, 2.5e-7 A (ETD4) and 8.2e-7 m, 2.8e-6 A
    (split, whose mechanics' stages, once a period, do not see the friction)."""
    preset = get_preset("phantom-premium")
    device = preset if friction else preset.with_overrides(NO_FRICTION)
    duty = duties(0.05)
    exact, joint, _, _ = both(device, duty, method=method)
    assert np.ptp(exact[:, 0]) > 0.05
    assert np.max(np.abs(exact[:, 0])) < device.end_stops.upper_end_stop
    dx = np.max(np.abs(joint[:, 0] - exact[:, 0]))
    di = np.max(np.abs(joint[:, 1] - exact[:, 1]))
    if method != ap.METHOD_RK4:
        dx_bound, di_bound = friction_bounds(device, N_TICKS * PERIOD)
        assert dx < dx_bound
        assert di < di_bound
    else:
        # the stick-slip events at the reversals add to RK4's error as the paddle's stops do
        assert dx < (1e-8 if friction else 1e-9)
        assert di < rk4_current_bound(device, duty)


@pytest.mark.parametrize("method", [ap.METHOD_RK4, ap.METHOD_ETD4, ap.METHOD_ETD2,
                                    ap.METHOD_SPLIT])
def test_a_stuck_joint_carries_the_current_of_its_still_winding(method):
    """The PHANToM joint-2 preset held by its static friction (0.06 N at the TCP, 1.1e-3
    N m at the shaft) under a held duty of 0.003 (24 V: 0.072 V, 7.7e-4 N m at the shaft):
    it never moves, so its winding obeys ``L di/dt = u - R i`` (no back-EMF) and after 100
    ms (900 of its L / R) carries ``u / R`` exactly. Before the still joint's current was
    its winding's, it carried u / R - 2e-5 A (friction's velocity change unseen by the
    back-EMF)."""
    device = get_preset("phantom-premium")
    art = as_articulated(device)
    dynamics, mech_p = dynamics_kernel(art.mechanism), art.mechanism.parameters()
    joint_p = ap.device_joint_table(art)
    coef = np.empty((1, len(ap.COEF_FIELDS)))
    ap.electrical_coefficients(joint_p, H, coef)
    M, work = np.empty((1, 1)), np.zeros((ap.WORK_SIZE + 1, 1))
    drive = np.zeros((len(ap.DRIVE_ROWS), 1))
    z = np.zeros((3, 1))
    duty = 0.003
    u = duty * device.amplifier.supply_voltage
    R = device.motor.resistance
    assert device.motor.torque_constant * u / R < device.friction.static_friction * device.ratio
    # after the first period, the winding's step response: exact, or RK4's own
    # R4(z)^n_sub (twice its difference allowed)
    zh = -H * R / device.motor.inductance
    r4 = 1.0 + zh + zh * zh / 2.0 + zh**3 / 6.0 + zh**4 / 24.0
    first = u / R * (1.0 - math.exp(N_SUB * zh))
    allowed = (2.0 * u / R * abs(r4**N_SUB - math.exp(N_SUB * zh))
               if method == ap.METHOD_RK4 else 1e-12)
    for k in range(100):
        ap.articulated_step(method, dynamics, mech_p, joint_p,
                            NO_LIMITS, coef, N_SUB, PERIOD, z, np.array([duty]), np.zeros(1),
                            M, work, drive)
        assert z[ap.Z_Q, 0] == 0.0 and z[ap.Z_V, 0] == 0.0
        if k == 0:
            assert abs(z[ap.Z_I, 0] - first) < allowed
    assert abs(z[ap.Z_I, 0] - u / R) < 1e-12
