"""The slider (the 1-DoF device's axis as a one-joint mechanism) and Device.as_articulated:
closed forms from the thesis's MATLAB listing (section 1.6) and the 1-DoF Device's own
reflected figures, which tests/test_device.py checks against the listing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hapticlab.device import get_preset
from hapticlab.device.articulated import ArticulatedDevice
from hapticlab.errors import ParameterError
from hapticlab.mechanism.slider import Slider

G0 = 9.80665  # m/s^2, the conventional value the 1-DoF device uses


def test_kth_slider_is_the_listings_axis():
    """The listing: P = 0.009/(2 pi), M = 0.511 kg, Js = 800e-6, Jc = Jr = 7.2e-6 kg m^2;
    J_tot = M P^2 + Js + Jr + Jc at the motor shaft, m_eq = J_tot / P^2 (397 kg)."""
    art = get_preset("kth-ballscrew").as_articulated()
    P = 0.009 / (2 * math.pi)
    q = np.array([0.7])
    assert art.dof == 1 and art.task_dim == 1 and art.task_axes == ("x",)
    assert art.mechanism.linear is True
    assert art.forward_kinematics(q)[0] == pytest.approx(P * 0.7, rel=1e-15)
    assert art.jacobian(q)[0, 0] == pytest.approx(P, rel=1e-15)
    # the links' M excludes the rotor; the device's includes it (reduction 1)
    assert art.mechanism.mass_matrix(q)[0, 0] == pytest.approx(0.511 * P**2 + 800e-6 + 7.2e-6,
                                                               rel=1e-14)
    j_tot = 0.511 * P**2 + 800e-6 + 7.2e-6 + 7.2e-6
    assert art.mass_matrix(q)[0, 0] == pytest.approx(j_tot, rel=1e-14)
    assert art.task_mass(q)[0, 0] == pytest.approx(j_tot / P**2, rel=1e-12)
    assert art.task_mass(q)[0, 0] == pytest.approx(397.44, abs=0.01)
    assert art.bias_torque(q, [3.0])[0] == 0.0
    assert art.gravity_torque(q)[0] == 0.0  # the listing's axis is horizontal


@pytest.mark.parametrize("name", ["kth-ballscrew", "rice-haptic-paddle", "phantom-premium"])
def test_as_articulated_keeps_the_devices_reflected_figures(name):
    """At the TCP the joint's figures are the 1-DoF device's: M / P^2 = m_eq (bit for bit:
    the same sums in the same order), k_t / P the force per ampere, P 2 pi / N the count."""
    dev = get_preset(name)
    art = dev.as_articulated()
    P = dev.ratio
    assert art.mass_matrix([0.0])[0, 0] == dev.total_inertia
    assert art.jacobian([0.0])[0, 0] == P
    assert art.joints[0].torque_per_current / P == pytest.approx(dev.force_per_current,
                                                                 rel=1e-15)
    assert art.encoder_resolution([0.0])[0] == pytest.approx(dev.position_quantum, rel=1e-15)


def test_gravity_holds_the_weight_along_the_slope():
    """Inclined by alpha (+x up the slope): the 1-DoF device's gravity force is
    F_g = -m g sin(alpha) (N, along +x); the torque that holds the shaft is -J^T F_g =
    m g sin(alpha) P; with no current the shaft accelerates down the slope."""
    alpha = math.pi / 6
    dev = get_preset("kth-ballscrew").with_overrides({"inclination": alpha})
    art = dev.as_articulated()
    P = dev.ratio
    hold = 0.511 * G0 * 0.5 * P
    assert art.gravity_torque([0.2])[0] == pytest.approx(hold, rel=1e-14)
    assert art.gravity_torque([0.2])[0] == pytest.approx(-P * dev.gravity_force, rel=1e-15)
    qdd = np.linalg.solve(art.mass_matrix([0.0]), -art.gravity_torque([0.0]))
    assert qdd[0] < 0.0  # down the slope


def test_joint_drive_is_the_devices_in_shaft_units():
    """Friction, Stribeck speed, viscous friction and end stops moved through x = P q."""
    dev = get_preset("rice-haptic-paddle").with_overrides({"viscous_friction": 2.0})
    joint = dev.as_articulated().joints[0]
    P = dev.ratio  # 0.10 * 0.00713 / 0.0625
    assert P == pytest.approx(0.10 * 0.00713 / 0.0625, rel=1e-15)
    assert joint.reduction == 1.0 and joint.motor is dev.motor
    assert joint.friction.coulomb_torque == pytest.approx(0.15 * P, rel=1e-15)
    assert joint.friction.static_torque == pytest.approx(0.2 * P, rel=1e-15)
    assert joint.friction.stribeck_speed == pytest.approx(2e-3 / P, rel=1e-15)
    assert joint.friction.viscous_damping == pytest.approx(2.0 * P**2, rel=1e-15)
    assert joint.limits.lower_limit == pytest.approx(-0.045 / P, rel=1e-15)
    assert joint.limits.upper_limit == pytest.approx(0.045 / P, rel=1e-15)
    # the dry friction level at the TCP speed v, moved to the shaft: F(v) P at v / P
    v = 1.5e-3
    assert joint.friction.level(v / P) == pytest.approx(dev.friction.level(v) * P, rel=1e-14)


def test_force_sensor_clock_and_name_carry_over():
    dev = get_preset("kth-ballscrew")
    art = dev.as_articulated()
    assert isinstance(art, ArticulatedDevice)
    assert art.force_sensor is dev.force_sensor and art.clock is dev.clock
    assert art.name == dev.name
    assert get_preset("phantom-premium").as_articulated().force_sensor is None


def test_slider_refuses_bad_parameters():
    with pytest.raises(ParameterError, match="ratio_m_per_rad"):
        Slider(ratio_m_per_rad=0.0, moving_mass_kg=1.0)
    with pytest.raises(ParameterError, match="inclination_rad"):
        Slider(ratio_m_per_rad=1e-3, moving_mass_kg=1.0, inclination_rad=2.0)


def test_one_dof_device_speaks_the_n_joint_api():
    """The 1-DoF Device's own joint is the TCP's position (m): f(q) = q, J = [[1]], its mass
    matrix the reflected mass J_tot / P^2 (the listing's figures), its holding force
    M g sin(alpha); the motor-shaft joint of as_articulated is q_shaft = x / P, so the
    two agree at the TCP: the same task mass, and the holding torque P times the force."""
    alpha = 0.3
    dev = get_preset("kth-ballscrew").with_overrides({"inclination": alpha})
    P = 0.009 / (2 * math.pi)
    m_eq = (0.511 * P**2 + 800e-6 + 7.2e-6 + 7.2e-6) / P**2
    x = np.array([0.012])
    assert dev.dof == 1 and dev.task_dim == 1 and dev.task_axes == ("x",)
    assert dev.forward_kinematics(x).tolist() == [0.012]
    assert dev.jacobian(x).tolist() == [[1.0]]
    assert dev.mass_matrix(x)[0, 0] == pytest.approx(m_eq, rel=1e-13)
    assert dev.task_mass(x)[0, 0] == pytest.approx(m_eq, rel=1e-13)
    assert dev.bias_torque(x, [0.4]).tolist() == [0.0]
    assert dev.gravity_torque(x)[0] == pytest.approx(0.511 * G0 * math.sin(alpha), rel=1e-14)
    art = dev.as_articulated()
    q_shaft = x / P
    assert art.forward_kinematics(q_shaft)[0] == pytest.approx(0.012, rel=1e-15)
    assert art.task_mass(q_shaft)[0, 0] == pytest.approx(dev.task_mass(x)[0, 0], rel=1e-12)
    assert art.gravity_torque(q_shaft)[0] == pytest.approx(P * dev.gravity_torque(x)[0],
                                                           rel=1e-14)
    assert art.as_articulated() is art
    with pytest.raises(ValueError, match="1 joint"):
        dev.jacobian([0.0, 0.0])
