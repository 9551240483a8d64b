"""n = 1 is the same physics: a 1-DoF preset as one articulated joint (Device.as_articulated,
the motor shaft through the slider), integrated by the n-joint plant
(hapticlab.engine.articulated_plant.articulated_period: classical RK4, 10 sub-steps a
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
* dry friction. The n-joint plant applies the sub-step's held friction to the velocity and
  position only (``G = h M^-1``; its docstring's "neglected" list), not to the current
  through the back-EMF, which today's exact plant does (``i -= f2 f``). Each sliding
  sub-step's friction changes the velocity by ``h F_c / m_eq``, which the back-EMF sees
  one sub-step late: a current error of about ``(k_e / P)(h F_c / m_eq) / R`` (allowed
  twice), and a position error below ``(h F_c / m_eq) t`` (the velocity's error per
  sub-step, held for the run's ``t``). That first-order departure is the articulated
  plant's, and the largest one at n = 1 where the friction is not negligible.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hapticlab.device import get_preset
from hapticlab.engine import articulated_plant as ap
from hapticlab.engine.plant_layout import PERIOD_DRIVE_SIZE
from hapticlab.engine.setup import plant_model
from hapticlab.engine.tick import plant_period
from hapticlab.operator import ForceOperator
from hapticlab.signals import Hold

PERIOD = 1e-3
N_SUB = 10
H = PERIOD / N_SUB
N_TICKS = 500  # 0.5 s
NO_FRICTION = {"coulomb_friction": 0.0, "static_friction": 0.0}


def duties(amplitude: float) -> np.ndarray:
    """A 3 Hz sine plus an 11 Hz square wave (duty steps that start current transients)."""
    t = np.arange(N_TICKS) * PERIOD
    return amplitude * (np.sin(2 * np.pi * 3.0 * t) + 0.3 * np.sign(np.sin(2 * np.pi * 11.0 * t)))


def both(device, duty, force_N=0.0):
    """``(x, i)`` per tick from today's exact plant and from the articulated joint (its
    TCP ``P q``), and the ticks each flagged current-limited."""
    model = plant_model(device, ForceOperator(force=Hold(force_N)), PERIOD, N_SUB)
    z1 = np.zeros(3)
    f_ref = np.full(N_SUB + 1, force_N)
    drive1 = np.zeros(PERIOD_DRIVE_SIZE)
    art = device.as_articulated()
    P = device.ratio
    kernels, mech_p = art.mechanism.kernels, art.mechanism.parameters()
    joint_p = ap.device_joint_table(art)
    coef = np.empty((1, len(ap.COEF_FIELDS)))
    ap.electrical_coefficients(joint_p, H, coef)
    M, work = np.empty((1, 1)), np.zeros((ap.WORK_SIZE + 1, 1))
    drive = np.zeros((len(ap.DRIVE_ROWS), 1))
    z = np.zeros((3, 1))
    tau_ext = np.array([P * force_N])  # J^T F
    exact, joint = [z1[[0, 2]].copy()], [np.zeros(2)]
    limited = [0, 0]
    for d in duty:
        plant_period(model.plant_p, model.phi, model.g0, model.g1, model.gram, N_SUB, PERIOD,
                     z1, f_ref, 0, float(d), drive1)
        ap.articulated_period(ap.METHOD_RK4, kernels.mass_matrix, kernels.bias_torque,
                              kernels.gravity_torque, mech_p, joint_p, coef, N_SUB, PERIOD, z,
                              np.array([float(d)]), tau_ext, M, work, drive)
        exact.append(z1[[0, 2]].copy())
        joint.append(np.array([P * z[ap.Z_Q, 0], z[ap.Z_I, 0]]))
        limited[0] += int(drive1[3])
        limited[1] += int(drive[ap.D_LIMITED, 0])
    return np.array(exact), np.array(joint), limited


def rk4_current_bound(device, duty) -> float:
    """Twice ``n e^((n-1) z) |e^z - R4(z)| di`` (the module's docstring)."""
    z = -H * device.motor.resistance / device.motor.inductance
    r4 = 1.0 + z + z * z / 2.0 + z**3 / 6.0 + z**4 / 24.0
    step = np.max(np.abs(np.diff(duty))) * device.amplifier.supply_voltage / (
        device.motor.resistance)
    return 2.0 * N_SUB * math.exp((N_SUB - 1) * z) * abs(math.exp(z) - r4) * step


def test_kth_ballscrew_as_one_joint_is_the_exact_plant():
    """The thesis's device, its friction on, inclined 0.5 rad (gravity holds), a 2 N force
    at the TCP, and its current limit lowered to 3 A so that the limit binds (its own
    20.3 A is above the supply's stall current 15.4 V / 2.07 ohm). Measured: 8.4e-11 m of a
    0.95 mm travel, 5.1e-5 A of 3 A (the bound 1.2e-4 A), the limit on the same 308 of the
    500 ticks. The friction (0.005 N on the 397 kg reflected mass) is below every error."""
    device = get_preset("kth-ballscrew").with_overrides({"max_current": 3.0, "inclination": 0.5})
    duty = duties(0.8)
    exact, joint, limited = both(device, duty, force_N=2.0)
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
    With its friction (0.15 N Coulomb, 0.2 N static, on 0.13 kg), the articulated plant's
    friction departure (the module's docstring): measured 2.5e-6 m (bound 5.7e-5 m) and
    6.3e-5 A (bound 1.8e-4 A)."""
    preset = get_preset("rice-haptic-paddle")
    device = preset if friction else preset.with_overrides(NO_FRICTION)
    duty = duties(0.5)
    exact, joint, limited = both(device, duty)
    stops = device.end_stops
    assert np.min(exact[:, 0]) == stops.lower_end_stop
    assert np.max(exact[:, 0]) == stops.upper_end_stop
    assert limited[0] == limited[1] > 100
    dx = np.max(np.abs(joint[:, 0] - exact[:, 0]))
    di = np.max(np.abs(joint[:, 1] - exact[:, 1]))
    if friction:
        slip = H * preset.friction.coulomb_friction / device.mass  # m/s per sub-step
        assert dx < slip * N_TICKS * PERIOD
        assert di < 2.0 * device.emf_per_velocity * slip / device.motor.resistance
    else:
        assert dx < 1e-8
        assert di < rk4_current_bound(device, duty)
