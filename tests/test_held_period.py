"""The split scheme's period of a device held still by its friction
(:func:`hapticlab.engine.articulated_plant._held_period`; the module docstring's
``METHOD_SPLIT``), against closed forms.

A still joint's winding obeys ``L di/dt = u - R i`` (no back-EMF), so over a period with
``u`` held ``i(t) = u/R + (i_0 - u/R) e^(-t R/L)``; its friction holds the static balance
``f = k_t r i + tau_ext - g(q)`` while that is below the static level. The PHANToM with
gravity at a posture off its symmetric ones (``g(q)`` from its own gravity kernel, tested
against the gradient of its potential in tests/test_phantom_model.py).
"""

from __future__ import annotations

import math

import numpy as np

from hapticlab.engine import articulated_plant as ap
from hapticlab.mechanism.base import dynamics_kernel
from hapticlab.mechanism.phantom import PhantomPremium15

PERIOD, N_SUB = 1e-3, 10
R, L, KT = 2.18, 0.238e-3, 23.4e-3  # Maxon RE25 (issue 20's figures)
RATIO = np.array([13.3, 11.2, 11.2])
FC = 0.01  # N m, Coulomb and static
Q0 = np.array([0.2, 0.3, 0.5])


def joints(**overrides):
    cols = dict(resistance_ohm=R, inductance_H=L, emf_V_s_per_rad=KT, torque_N_m_per_A=KT,
                ratio=RATIO, rotor_inertia_kg_m2=1.03e-6, damping_N_m_s_per_rad=5e-4,
                supply_voltage_V=24.0, max_current_A=1e9, coulomb_friction_N_m=FC,
                static_friction_N_m=FC, stribeck_velocity_rad_per_s=0.01,
                lower_end_stop_rad=-np.inf, upper_end_stop_rad=np.inf)
    cols.update(overrides)
    return ap.pack_joints(**{k: np.broadcast_to(np.asarray(v, dtype=float), (3,))
                             for k, v in cols.items()})


def run(method, joint_p, duty, net, n_ticks, i0=(0.0, 0.0, 0.0)):
    """``n_ticks`` periods from rest at ``Q0`` with ``duty`` held and ``tau_ext = g(Q0) +
    net`` (so ``net`` is what the friction and the motors must balance)."""
    mech = PhantomPremium15()
    tau = mech.gravity_torque(Q0) + np.asarray(net, dtype=float)
    z = np.array([Q0, np.zeros(3), i0], dtype=float)
    log = np.zeros((n_ticks + 1, 3, 3))
    drive = np.zeros((n_ticks, len(ap.DRIVE_ROWS), 3))
    ap.run_open_loop(method, dynamics_kernel(mech), mech.parameters(), joint_p,
                     np.zeros((0, 4)), N_SUB, PERIOD, z, np.tile(duty, (n_ticks, 1)),
                     np.tile(tau, (n_ticks, 1)), log, drive)
    return log, drive


def test_a_held_device_keeps_its_posture_its_current_rises_as_the_zoh_and_friction_holds():
    duty = np.array([0.001, -0.001, 0.0005])
    net = FC * np.array([0.3, -0.2, 0.4])
    n_ticks = 30
    log, drive = run(ap.METHOD_SPLIT, joints(), duty, net, n_ticks, i0=(0.004, 0.0, -0.002))
    assert np.all(log[:, ap.Z_Q, :] == Q0)
    assert np.all(log[:, ap.Z_V, :] == 0.0)
    u = 24.0 * duty
    i_rest = u / R
    i0 = np.array([0.004, 0.0, -0.002])
    a = R / L
    t = np.arange(n_ticks + 1)[:, None] * PERIOD
    current = i_rest + (i0 - i_rest) * np.exp(-a * t)
    np.testing.assert_allclose(log[:, ap.Z_I, :], current, rtol=1e-12, atol=1e-17)
    # the mean over period k of k_t r i(t) + net: int_tk^tk+1 e^(-a t) dt / T
    decay_mean = (np.exp(-a * t[:-1]) - np.exp(-a * t[1:])) / (a * PERIOD)
    friction = KT * RATIO * (i_rest + (i0 - i_rest) * decay_mean) + net
    assert np.all(np.abs(friction) < FC)  # held: below the static level
    np.testing.assert_allclose(drive[:, ap.D_FRICTION, :], friction, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(drive[:, ap.D_VOLTAGE, :], np.tile(u, (n_ticks, 1)),
                               rtol=1e-14)
    assert np.all(drive[:, ap.D_WORK, :] == 0.0)
    assert np.all(drive[:, (ap.D_LIMITED, ap.D_END_STOP), :] == 0.0)


def test_a_joint_the_rising_current_breaks_away_moves_within_the_period():
    """Joint 0 starts held (``|net| < F_c`` at ``i_0 = 0``) but its current's torque passes
    the level within the first period (``k_t r u/R = 0.0114 N m``): it must move then,
    as RK4 (which has no held-period test) says."""
    duty = np.array([0.0114 / (KT * RATIO[0]) * R / 24.0, 0.0, 0.0])
    net = FC * np.array([0.5, 0.0, 0.0])
    assert abs(net[0]) < FC < abs(net[0] + KT * RATIO[0] * 24.0 * duty[0] / R)
    log, _ = run(ap.METHOD_SPLIT, joints(), duty, net, 20)
    rk4, _ = run(ap.METHOD_RK4, joints(), duty, net, 20)
    assert log[1, ap.Z_V, 0] > 0.0
    np.testing.assert_allclose(log[:, ap.Z_Q, 0], rk4[:, ap.Z_Q, 0], rtol=0,
                               atol=1e-3 * np.max(np.abs(rk4[:, ap.Z_Q, 0] - Q0[0])))


def test_a_held_device_at_its_current_limit_is_limited():
    """A current that would pass ``I_max`` within the period (``u/R = 0.0110 A``, ``I_max
    = 0.005 A``) is not a held period: the sub-steps limit it."""
    duty = np.array([0.001, 0.0, 0.0])
    imax = 0.005
    log, drive = run(ap.METHOD_SPLIT, joints(max_current_A=imax), duty, np.zeros(3), 5)
    assert 24.0 * duty[0] / R > imax
    assert np.all(drive[:, ap.D_LIMITED, 0] == 1.0)
    assert np.all(np.abs(log[:, ap.Z_I, 0]) <= imax * (1.0 + 1e-9))
    np.testing.assert_allclose(log[1:, ap.Z_I, 0], imax, rtol=1e-6)
    assert math.isfinite(log[-1, ap.Z_Q, 0])


def test_a_device_started_past_its_stop_is_put_on_it_not_held():
    """Joint 2 starts at rest 0.01 rad past its upper stop, every torque below friction:
    the period is not a held one (it would keep the posture); the sub-steps' end stop
    puts the joint on the stop and flags it."""
    upper = Q0[2] - 0.01
    joint_p = joints(upper_end_stop_rad=[np.inf, np.inf, upper])
    log, drive = run(ap.METHOD_SPLIT, joint_p, np.zeros(3), np.zeros(3), 3)
    assert log[1, ap.Z_Q, 2] == upper
    assert drive[0, ap.D_END_STOP, 2] == 1.0
