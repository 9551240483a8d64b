"""The task-space pieces of the first n-DoF path, each against an independent number:
the plane's force (its closed form, and the 1-D wall it generalises), the law's
``J^T F`` (finite differences of the virtual work), its per-joint drive (the preset's
published motor figures by hand), and the task-space hand."""

import numpy as np
import pytest

import hapticlab
from hapticlab.controllers.task_registry import get_task_law
from hapticlab.environment import Environment, Wall
from hapticlab.environment.plane import PLANE_ROW, Plane, planes_force, planes_table
from hapticlab.errors import ParameterError
from hapticlab.operator import TaskSpaceHand


def command(device, q, qd, force, **switches):
    """One tick of the open-loop law's kernel for the task-space force ``force``, at the
    joint angles ``q`` and velocities ``qd``: the measurement written here from the
    device's public kinematics, and ``force`` made a plane's (normal ``F / |F|``,
    ``k = 1``, the TCP ``|F|`` inside it: ``k d n = F``). The law is the registry's
    ``open-loop-impedance`` (whichever module declares it); returns its duties."""
    x = device.forward_kinematics(q)
    J = device.jacobian(q)
    size = float(np.linalg.norm(force))
    planes = [] if size == 0.0 else [Plane(tuple(force / size), position=float(
        force @ x / size + size), stiffness=1.0)]
    cls = get_task_law("open-loop-impedance")
    law = cls(cls.Params(**switches), device, planes_table(planes, device.task_dim), 1e-3)
    meas = law.measurement_layout.pack(
        time=0.0, joint_position_rad=q, joint_velocity_rad_per_s=qd,
        current_A=np.zeros(device.dof), force_N=np.full(device.task_dim, np.nan),
        tcp_position_m=x, tcp_velocity_m_per_s=J @ qd, jacobian=J,
        gravity_torque_N_m=device.gravity_torque(q))
    out = law.step(law.initial_state(), meas)
    return out[law.output.slice("duty")]


#: the PHANToM's RE25 drives (published: R 2.18 ohm, k_t 23.4 mN*m/A, capstans 13.3,
#: 11.2, 11.2) and the preset's assumed 24 V supply: the joint torque per unit duty of an
#: open-loop drive below its current limit, tau = duty U / R * n_r k_t
TORQUE_PER_DUTY = 24.0 / 2.18 * np.array([13.3, 11.2, 11.2]) * 0.0234


@pytest.fixture(scope="module")
def phantom():
    return hapticlab.get_preset("phantom-premium-1.5")


# -- the plane -----------------------------------------------------------------------
def test_plane_force_is_its_closed_form():
    n = np.array([0.6, 0.0, 0.8])
    plane = Plane(tuple(n), position=0.01, stiffness=400.0, damping=3.0)
    x = np.array([0.002, 0.5, 0.004])  # n.x = 0.0044: 5.6 mm in
    v = np.array([0.01, 1.0, -0.02])  # n.v = -0.01 (going in)
    depth = 0.01 - 0.0044
    assert plane.penetration(x) == pytest.approx(depth, rel=1e-12)
    expected = n * (400.0 * depth + 3.0 * 0.01)
    np.testing.assert_allclose(plane.force(x, v), expected, rtol=1e-12)
    # outside: nothing, whatever the velocity, and no penetration
    assert plane.penetration(np.array([0.0, 0.0, 0.02])) == 0.0
    np.testing.assert_array_equal(plane.force(np.array([0.0, 0.0, 0.02]), v), 0.0)


def test_plane_is_unilateral_it_never_pulls():
    plane = Plane((0.0, 1.0), position=0.0, stiffness=100.0, damping=10.0)
    # 1 mm in, leaving at 0.05 m/s: k d - b v = 0.1 - 0.5 < 0 -> zero, not a pull
    np.testing.assert_array_equal(plane.force(np.array([0.0, -1e-3]), np.array([0.0, 0.05])),
                                  0.0)
    # leaving slower: 0.1 - 10 * 0.005 = 0.05 N out
    np.testing.assert_allclose(plane.force(np.array([0.3, -1e-3]), np.array([0.0, 0.005])),
                               [0.0, 0.05], rtol=1e-12)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_a_plane_along_x_is_the_1d_wall(side):
    """The 1-D wall at ``x_w`` with ``side`` is the plane ``n = -side``, ``p = -side x_w``."""
    wall_env = Environment((Wall(0.02 * side, side, 2000.0, 5.0),))
    plane = Plane((-side,), position=-side * 0.02 * side, stiffness=2000.0, damping=5.0)
    for x, v in ((0.023 * side, 0.1 * side), (0.021 * side, -0.05 * side), (0.0, 0.0),
                 (0.0201 * side, -0.2 * side)):
        assert plane.force(np.array([x]), np.array([v]))[0] == pytest.approx(
            wall_env.force(x, v), rel=1e-12, abs=1e-15)


def test_planes_add_and_their_rows_are_declared():
    a = Plane((0.0, 1.0), position=0.0, stiffness=100.0)
    b = Plane((1.0, 0.0), position=0.0, stiffness=300.0)
    table = planes_table([a, b], 2)
    layout = PLANE_ROW.sized(task=2)
    assert table.shape == (2, layout.size)
    assert table[1, layout.offset("stiffness_N_per_m")] == 300.0
    np.testing.assert_allclose(planes_force(table, np.array([-0.01, -0.02]), np.zeros(2)),
                               [3.0, 2.0], rtol=1e-12)
    with pytest.raises(ParameterError, match="normal has 2 components"):
        planes_table([a], 3)


@pytest.mark.parametrize("kwargs, field", [
    ({"normal": (0.0, 2.0, 0.0)}, "normal"),
    ({"normal": (0.0, 1.0, 0.0), "stiffness": -1.0}, "stiffness"),
    ({"normal": (0.0, 1.0, 0.0), "damping": float("inf")}, "damping"),
    ({"normal": "up"}, "normal"),
])
def test_plane_refuses_bad_values_naming_the_field(kwargs, field):
    with pytest.raises(ParameterError, match=f"^{field} = "):
        Plane(**kwargs)


# -- the law ---------------------------------------------------------------------------
def test_law_torque_is_the_virtual_work_gradient(phantom):
    """``J^T F`` against central differences of the virtual work ``W(q) = F . f(q)``."""
    q = np.array([0.3, -0.4, 0.9])
    force = np.array([0.7, -1.3, 0.4])
    h = 1e-6
    grad = np.array([(force @ phantom.forward_kinematics(q + h * e)
                      - force @ phantom.forward_kinematics(q - h * e)) / (2 * h)
                     for e in np.eye(3)])
    duty = command(phantom, q, np.zeros(3), force, gravity_compensation=False,
                   back_emf_compensation=False)
    np.testing.assert_allclose(duty * TORQUE_PER_DUTY, grad, rtol=1e-7, atol=1e-10)


def test_law_adds_the_gravity_torque_when_asked(phantom):
    q = np.array([0.1, 0.5, 0.7])
    tau = command(phantom, q, np.zeros(3), np.zeros(3), gravity_compensation=True,
                  back_emf_compensation=False) * TORQUE_PER_DUTY
    # Cavusoglu's N2, N3 (design note ndof.md), written out here from the bodies' table
    g, l1, l2, l3, l5, l6 = 9.81, 0.215, 0.170, 0.0325, -0.0368, 0.0527
    ma, mc, mbe, mdf = 0.0202, 0.0249, 0.2359, 0.1906
    n2 = 0.5 * g * (2 * l1 * ma + 2 * l5 * mbe + l1 * mc) * np.cos(q[1])
    n3 = 0.5 * g * (l2 * ma + 2 * l3 * mc - 2 * l6 * mdf) * np.sin(q[2])
    np.testing.assert_allclose(tau, [0.0, n2, n3], rtol=1e-3, atol=1e-12)


def test_law_drive_is_the_open_loop_voltage_per_joint(phantom):
    """``i_ref = tau / (n_r k_t)`` clamped to the 1.24 A limit, ``u = R i_ref + k_e n_r
    qd`` with back-EMF compensation, ``duty = u / 24 V``: the preset's published RE25
    figures (R 2.18 ohm, k_t 23.4 mN*m/A, k_e 0.02346 V*s/rad, ratios 13.3, 11.2, 11.2)."""
    q = np.zeros(3)  # J = diag(l1, l1, l2) here
    qd = np.array([0.5, -1.0, 2.0])
    force = np.array([0.5, -20.0, 0.3])  # joint 1 asks for 4.3 N*m: clamped
    cmd = command(phantom, q, qd, force, gravity_compensation=False,
                  back_emf_compensation=True)
    ratio = np.array([13.3, 11.2, 11.2])
    tau = np.array([0.215 * 0.5, 0.215 * -20.0, 0.170 * 0.3])
    i_ref = np.clip(tau / (ratio * 0.0234), -1.24, 1.24)
    assert i_ref[1] == -1.24
    u = 2.18 * i_ref + 0.02346 * ratio * qd
    np.testing.assert_allclose(cmd, u / 24.0, rtol=1e-12)
    off = command(phantom, q, qd, force, gravity_compensation=False,
                  back_emf_compensation=False)
    np.testing.assert_allclose(off, 2.18 * i_ref / 24.0, rtol=1e-12)


# -- the hand --------------------------------------------------------------------------
def test_task_hand_is_force_plus_a_diagonal_spring_damper():
    hand = TaskSpaceHand(force=(0.0, -1.0, 0.0), anchor=(0.1, 0.2, 0.3),
                         stiffness=(200.0, 0.0, 50.0), damping=(2.0, 1.0, 0.0))
    x = np.array([0.11, 0.0, 0.28])
    v = np.array([0.5, -0.2, 9.0])
    np.testing.assert_allclose(hand.hand_force(x, v),
                               [200 * -0.01 - 1.0, -1.0 + 0.2, 50 * 0.02], rtol=1e-12)
    with pytest.raises(ParameterError, match="^stiffness = "):
        TaskSpaceHand(force=(0.0, 1.0), stiffness=(1.0, -1.0))
    with pytest.raises(ParameterError, match="^anchor = "):
        TaskSpaceHand(force=(0.0, 1.0), anchor=(0.0,))
