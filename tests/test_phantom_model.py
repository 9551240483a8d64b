"""The PHANToM Premium 1.5's kinematics and dynamics against independent references.

Oracles, none of them the code's own formulas:

* pinocchio (CRBA for ``M``, RNEA for ``c`` and ``g``, the frame Jacobian for
  ``J``) on a model written here from Cavusoglu et al.'s bodies: a tree of two
  branches off the yaw joint, each body placed where the parallelogram puts it,
  in pinocchio's coordinates ``p = A q`` (see :func:`pinocchio_phantom`);
* the Christoffel symbols of ``M(q)``, by finite differences of the mass-matrix
  kernel (a different computation from the closed-form ``c``);
* the gradient, by finite differences, of the potential energy of the bodies'
  centres of mass written out here;
* finite differences of the forward kinematics for ``J``;
* the published figures (Cavusoglu's masses and lengths, the capstan ratios,
  the RE25's rotor, the 1024-line encoder), typed here, for the device's
  reflected inertias, task mass and encoder resolution.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

import hapticlab
from hapticlab.device.articulated import ArticulatedDevice
from hapticlab.errors import HapticlabError, ParameterError
from hapticlab.mechanism.phantom import PhantomPremium15

# Cavusoglu, Feygin and Tendick (2002), as mahilab/Phantom matlab/cavusoglu.m lists them
MA, MC, MBE, MDF = 0.0202, 0.0249, 0.2359, 0.1906
IA = np.array([0.4864, 0.001843, 0.4864]) * 1e-4
IC = np.array([0.959, 0.959, 0.0051]) * 1e-4
IBE = np.array([11.09, 10.06, 0.591]) * 1e-4
IDF = np.array([7.11, 0.629, 6.246]) * 1e-4
IBASE_YY = 11.87e-4
L1, L2, L3, L5, L6 = 0.215, 0.170, 0.0325, -0.0368, 0.0527
G = 9.80665
# the drives: capstans 13.3, 11.2, 11.2; Maxon RE25 rotor 10.3 g*cm^2; 1024 lines x 4
RATIOS = np.array([13.3, 11.2, 11.2])
ROTOR = 1.03e-6
COUNTS = 4096

DEG = math.pi / 180.0
LOWER = np.array([-90.0, -124.0, -29.0]) * DEG
UPPER = np.array([90.0, 119.0, 214.0]) * DEG

# pinocchio's joints (yaw, shoulder, elbow, crank, link c) in Cavusoglu's q: p = A q
A = np.array([[1.0, 0, 0], [0, 1, 0], [0, -1, 1], [0, 0, 1], [0, 1, -1]])


def postures(count: int, seed: int = 20) -> list[np.ndarray]:
    """Postures within the joints' stops and the parallelogram's limits, plus q = 0."""
    rng = np.random.default_rng(seed)
    out = [np.zeros(3)]
    while len(out) < count:
        q = rng.uniform(LOWER, UPPER)
        if q[1] - q[2] <= 65 * DEG and q[2] - q[1] <= 55 * DEG:
            out.append(q)
    return out


def _inertia_about_point(mass, com, inertia_about_origin):
    """pinocchio's inertia (about the COM) of a body whose tensor is given about its
    frame's origin: the parallel-axis theorem run backwards."""
    c = np.asarray(com, dtype=float)
    about_com = np.diag(inertia_about_origin) - mass * (c @ c * np.eye(3) - np.outer(c, c))
    return pin.Inertia(mass, c, about_com)


def pinocchio_phantom(gravity: float = G):
    """Cavusoglu's bodies as a pinocchio tree (world axes: y up, z toward the user).

    The yaw joint turns about +y at the shoulder ``(0, l2, -l1)``. Off it, two
    branches, each joint about -x (so that a positive angle raises the upper
    arm and swings the forearm forward):

    * shoulder (angle q2) carries ``be`` (its tensor about the shoulder, COM at
      l5 along the arm, +z at q = 0); the elbow at l1 along the arm (angle
      q3 - q2, so the forearm's orientation is q3's) carries ``a`` (COM at
      l2/2 down the forearm, tensor about the COM) and the TCP at l2;
    * crank (angle q3) carries ``df`` (tensor about the shoulder, COM at l6
      opposite the forearm, +y at q = 0); at the crank's end, l3 along the
      forearm's direction, a joint of angle q2 - q3 carries ``c`` (COM at
      l1/2 along the upper arm's direction, tensor about the COM).

    The base's ``Ibaseyy`` turns with the yaw joint. Returns the model and the
    TCP frame's id.
    """
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, -gravity, 0.0]), np.zeros(3))
    eye = np.eye(3)
    axis = np.array([-1.0, 0.0, 0.0])
    yaw = model.addJoint(0, pin.JointModelRY(), pin.SE3(eye, np.array([0.0, L2, -L1])), "yaw")
    model.appendBodyToJoint(yaw, pin.Inertia(0.0, np.zeros(3), np.diag([0.0, IBASE_YY, 0.0])),
                            pin.SE3.Identity())
    shoulder = model.addJoint(yaw, pin.JointModelRevoluteUnaligned(axis), pin.SE3.Identity(),
                              "shoulder")
    model.appendBodyToJoint(shoulder, _inertia_about_point(MBE, [0.0, 0.0, L5], IBE),
                            pin.SE3.Identity())
    elbow = model.addJoint(shoulder, pin.JointModelRevoluteUnaligned(axis),
                           pin.SE3(eye, np.array([0.0, 0.0, L1])), "elbow")
    model.appendBodyToJoint(elbow, pin.Inertia(MA, np.array([0.0, -L2 / 2, 0.0]), np.diag(IA)),
                            pin.SE3.Identity())
    crank = model.addJoint(yaw, pin.JointModelRevoluteUnaligned(axis), pin.SE3.Identity(),
                           "crank")
    model.appendBodyToJoint(crank, _inertia_about_point(MDF, [0.0, L6, 0.0], IDF),
                            pin.SE3.Identity())
    link = model.addJoint(crank, pin.JointModelRevoluteUnaligned(axis),
                          pin.SE3(eye, np.array([0.0, -L3, 0.0])), "link_c")
    model.appendBodyToJoint(link, pin.Inertia(MC, np.array([0.0, 0.0, L1 / 2]), np.diag(IC)),
                            pin.SE3.Identity())
    tcp = model.addFrame(pin.Frame("tcp", elbow, pin.SE3(eye, np.array([0.0, -L2, 0.0])),
                                   pin.FrameType.OP_FRAME))
    return model, tcp


@pytest.fixture(scope="module")
def oracle():
    model, tcp = pinocchio_phantom()
    return model, model.createData(), tcp


@pytest.fixture(scope="module")
def mech():
    return PhantomPremium15()


def pin_mass(model, data, q):
    Mp = pin.crba(model, data, A @ q)
    Mp = np.triu(Mp) + np.triu(Mp, 1).T  # pinocchio fills the upper triangle
    return A.T @ Mp @ A


def close(actual, expected, rel=1e-12, scale=None):
    """Every entry within ``rel`` of ``scale``, by default the largest entry of
    ``expected`` (so that zero entries are held to the same absolute bound)."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    scale = np.max(np.abs(expected)) if scale is None else scale
    assert scale > 0.0
    err = np.max(np.abs(actual - expected))
    assert err <= rel * scale, f"max error {err:.3e} against scale {scale:.3e}"


def derivative(f, q, k, h=1e-3):
    """d f / d q_k by the five-point central difference (error ~ h^4)."""
    e = np.zeros(3)
    e[k] = h
    return (-f(q + 2 * e) + 8 * f(q + e) - 8 * f(q - e) + f(q - 2 * e)) / (12 * h)


# -- pinocchio -------------------------------------------------------------------------
def test_mass_matrix_matches_pinocchio(oracle, mech):
    model, data, _ = oracle
    for q in postures(40):
        close(mech.mass_matrix(q), pin_mass(model, data, q))


def test_bias_torque_matches_pinocchio_rnea(oracle, mech):
    model, data, _ = oracle
    rng = np.random.default_rng(3)
    for q in postures(40):
        qd = rng.uniform(-6.0, 6.0, 3)
        p, pd = A @ q, A @ qd
        with_gravity = pin.rnea(model, data, p, pd, np.zeros(5))
        gravity_only = pin.rnea(model, data, p, np.zeros(5), np.zeros(5))
        close(mech.bias_torque(q, qd), A.T @ (with_gravity - gravity_only), rel=1e-13)


def test_bias_torque_matches_pinocchio_coriolis_matrix(oracle, mech):
    model, data, _ = oracle
    rng = np.random.default_rng(4)
    for q in postures(10, seed=5):
        qd = rng.uniform(-6.0, 6.0, 3)
        C = pin.computeCoriolisMatrix(model, data, A @ q, A @ qd)
        close(mech.bias_torque(q, qd), A.T @ C @ A @ qd, rel=1e-13)


def test_gravity_matches_pinocchio(oracle, mech):
    model, data, _ = oracle
    for q in postures(40):
        close(mech.gravity_torque(q), A.T @ pin.computeGeneralizedGravity(model, data, A @ q))


def test_fused_dynamics_kernel_matches_pinocchio(oracle, mech):
    """The engine's one-call kernel (``M``, ``c``, ``g`` sharing their sines and cosines)
    against pinocchio's CRBA and RNEA, as the three kernels are above, and its buffers
    fully written (they start as NaN)."""
    model, data, _ = oracle
    rng = np.random.default_rng(21)
    for q in postures(40, seed=22):
        qd = rng.uniform(-6.0, 6.0, 3)
        p, pd = A @ q, A @ qd
        M, c, g = (np.full((3, 3), np.nan), np.full(3, np.nan), np.full(3, np.nan))
        mech.kernels.dynamics(mech.parameters(), q, qd, M, c, g)
        close(M, pin_mass(model, data, q))
        gravity_only = pin.rnea(model, data, p, np.zeros(5), np.zeros(5))
        close(c, A.T @ (pin.rnea(model, data, p, pd, np.zeros(5)) - gravity_only), rel=1e-13)
        close(g, A.T @ pin.computeGeneralizedGravity(model, data, p))
        # the Python wrapper is the same kernel
        for mine, theirs in zip(mech.dynamics(q, qd), (M, c, g), strict=True):
            np.testing.assert_array_equal(mine, theirs)


def test_kinematics_match_pinocchio_tcp_frame(oracle, mech):
    model, data, tcp = oracle
    for q in postures(40):
        p = A @ q
        pin.forwardKinematics(model, data, p)
        pin.updateFramePlacements(model, data)
        close(mech.forward_kinematics(q), data.oMf[tcp].translation, scale=L1)
        Jp = pin.computeFrameJacobian(model, data, p, tcp, pin.LOCAL_WORLD_ALIGNED)[:3]
        close(mech.jacobian(q), Jp @ A)


# -- the Christoffel symbols, the potential and the kinematics by finite differences ------
def test_bias_torque_is_the_christoffel_form_of_the_mass_matrix(mech):
    """``c_i = sum_jk Gamma_ijk qd_j qd_k``, ``Gamma_ijk = (dM_ij/dq_k + dM_ik/dq_j -
    dM_jk/dq_i) / 2``, with ``dM/dq_k`` from finite differences of the M kernel."""
    rng = np.random.default_rng(6)
    for q in postures(25, seed=7):
        dM = np.array([derivative(mech.mass_matrix, q, k) for k in range(3)])  # [k, i, j]
        gamma = 0.5 * (np.einsum("kij->ijk", dM) + np.einsum("jik->ijk", dM)
                       - np.einsum("ijk->ijk", dM))
        # gamma[i, j, k] = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2
        for _ in range(3):
            qd = rng.uniform(-6.0, 6.0, 3)
            close(mech.bias_torque(q, qd), np.einsum("ijk,j,k->i", gamma, qd, qd), rel=1e-11)


def test_christoffel_index_order():
    """The einsum above, checked on a tensor with distinct entries."""
    dM = np.arange(27.0).reshape(3, 3, 3)  # dM[k, i, j] = dM_ij/dq_k
    gamma = 0.5 * (np.einsum("kij->ijk", dM) + np.einsum("jik->ijk", dM)
                   - np.einsum("ijk->ijk", dM))
    i, j, k = 0, 1, 2
    assert gamma[i, j, k] == 0.5 * (dM[k, i, j] + dM[j, i, k] - dM[i, j, k])


def centres_of_mass(q):
    """Heights (m, y up) of the bodies' COMs, from the shoulder; the module docstring's
    bodies, written out here in vector form."""
    # (height, horizontal reach) suffices: gravity is vertical
    arm = np.array([math.sin(q[1]), math.cos(q[1])])  # the upper arm's direction
    forearm = np.array([-math.cos(q[2]), math.sin(q[2])])  # down at q3 = 0
    return {
        "a": L1 * arm + L2 / 2 * forearm,
        "c": L3 * forearm + L1 / 2 * arm,
        "be": L5 * arm,
        "df": -L6 * forearm,
    }


def potential(q):
    masses = {"a": MA, "c": MC, "be": MBE, "df": MDF}
    return sum(G * masses[b] * pos[0] for b, pos in centres_of_mass(q).items())


def test_gravity_is_the_gradient_of_the_potential(mech):
    for q in postures(40):
        grad = np.array([derivative(lambda x: np.array([potential(x)]), q, k)[0]
                         for k in range(3)])
        close(mech.gravity_torque(q), grad, rel=1e-11)


def test_jacobian_is_the_derivative_of_the_kinematics(mech):
    for q in postures(40):
        fd = np.column_stack([derivative(mech.forward_kinematics, q, k) for k in range(3)])
        close(mech.jacobian(q), fd, rel=1e-11)


def test_kinematics_at_the_home_posture_and_straight_up(mech):
    """At q = 0 the TCP is the origin; with the upper arm raised 90 deg and the forearm
    horizontal forward, it is l1 up and l2 forward of the shoulder (0, l2, -l1)."""
    np.testing.assert_allclose(mech.forward_kinematics([0.0, 0.0, 0.0]), 0.0, atol=1e-15)
    np.testing.assert_allclose(mech.forward_kinematics([0.0, math.pi / 2, math.pi / 2]),
                               [0.0, L2 + L1, -L1 + L2], atol=1e-15)
    np.testing.assert_allclose(mech.forward_kinematics([math.pi / 2, 0.0, 0.0]),
                               [L1, 0.0, -L1], atol=1e-15)


def test_every_kernel_writes_every_entry_of_its_buffer(mech):
    """The engine hands the kernels buffers it reuses: an entry left unwritten keeps the
    last tick's value. Here they start as NaN, and must come back finite."""
    k, p = mech.kernels, mech.parameters()
    q, qd = np.array([0.3, -0.4, 0.5]), np.array([1.0, 2.0, -3.0])
    for call, shape in ((lambda out: k.forward_kinematics(p, q, out), (3,)),
                        (lambda out: k.jacobian(p, q, out), (3, 3)),
                        (lambda out: k.mass_matrix(p, q, out), (3, 3)),
                        (lambda out: k.bias_torque(p, q, qd, out), (3,)),
                        (lambda out: k.gravity_torque(p, q, out), (3,))):
        out = np.full(shape, np.nan)
        call(out)
        assert np.all(np.isfinite(out)), out


def test_mass_matrix_positive_definite_and_symmetric_over_the_range(mech):
    for q in postures(300, seed=8):
        M = mech.mass_matrix(q)
        assert np.array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0.0


def test_work_energy_identity(mech):
    """Power balance: ``qd^T c = qd^T Mdot qd / 2`` (``Mdot - 2C`` skew), ``Mdot`` by finite
    differences along the motion."""
    rng = np.random.default_rng(9)
    for q in postures(20, seed=10):
        qd = rng.uniform(-6.0, 6.0, 3)
        m_dot = sum(derivative(mech.mass_matrix, q, k) * qd[k] for k in range(3))
        power = qd @ mech.bias_torque(q, qd)
        assert abs(power - 0.5 * qd @ m_dot @ qd) <= 1e-9 * np.abs(qd) @ np.abs(m_dot) @ np.abs(qd)


# -- the device ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def phantom():
    return hapticlab.get_preset("phantom-premium-1.5")


def test_get_preset_gives_the_three_joint_device(phantom):
    assert isinstance(phantom, ArticulatedDevice)
    assert phantom.dof == 3 and phantom.task_dim == 3
    np.testing.assert_array_equal(phantom.reductions, RATIOS)
    assert [j.motor.torque_constant for j in phantom.joints] == [0.0234] * 3
    assert [j.motor.resistance for j in phantom.joints] == [2.18] * 3
    assert [j.motor.inductance for j in phantom.joints] == [0.238e-3] * 3
    assert [j.encoder.counts_per_rev for j in phantom.joints] == [COUNTS] * 3


def test_joint_torque_figures_are_the_published_drive_s(phantom):
    """Per joint: ``n_r k_t`` N*m/A, and at the current limit (the RE25's continuous
    1.24 A, the preset's assumed limit) ``n_r k_t I_max``."""
    np.testing.assert_allclose([j.torque_per_current for j in phantom.joints],
                               RATIOS * 0.0234, rtol=1e-15)
    np.testing.assert_allclose([j.max_torque for j in phantom.joints],
                               RATIOS * 0.0234 * 1.24, rtol=1e-15)
    np.testing.assert_allclose(phantom.position_quanta, 2 * math.pi / (COUNTS * RATIOS),
                               rtol=1e-15)


def test_an_ideal_encoder_has_no_quantum(phantom):
    ideal = phantom.with_overrides({"joint.0.counts_per_rev": 0})
    np.testing.assert_array_equal(ideal.position_quanta[0], 0.0)
    assert ideal.encoder_resolution(np.zeros(3))[0] == 0.0  # x at home: joint 0 alone


def test_describe_is_json_with_units(phantom):
    import json

    described = json.loads(json.dumps(phantom.describe()))
    assert described["dof"] == 3 and described["warnings"] == []
    joint = {p["name"]: p for p in described["joints"][2]["parameters"]}
    assert joint["reduction"]["value"] == 11.2 and joint["reduction"]["unit"] == "1"
    assert joint["upper_limit"]["value"] == pytest.approx(214 * DEG, rel=1e-15)
    mech = {p["name"]: p for p in described["mechanism_parameters"]}
    assert mech["l5"]["value"] == L5 and mech["l5"]["unit"] == "m"
    close(described["derived_at_home"]["task_mass_eigenvalues_kg"],
          np.sort(np.diag(phantom.task_mass(np.zeros(3)))))


def test_device_mass_matrix_adds_the_reflected_rotors(oracle, phantom):
    model, data, _ = oracle
    for q in postures(10):
        close(phantom.mass_matrix(q), pin_mass(model, data, q) + np.diag(ROTOR * RATIOS**2))


def test_device_dynamics_are_the_mechanism_s(oracle, phantom):
    model, data, _ = oracle
    q, qd = postures(3)[2], np.array([1.0, -2.0, 3.0])
    close(phantom.gravity_torque(q), A.T @ pin.computeGeneralizedGravity(model, data, A @ q))
    c = pin.rnea(model, data, A @ q, A @ qd, np.zeros(5)) - pin.rnea(
        model, data, A @ q, np.zeros(5), np.zeros(5))
    close(phantom.bias_torque(q, qd), A.T @ c, rel=1e-13)
    close(phantom.forward_kinematics(q), PhantomPremium15().forward_kinematics(q))


def test_task_mass_matches_pinocchio(oracle, phantom):
    """``Lambda = (J M^-1 J^T)^-1`` from pinocchio's M and frame Jacobian, rotors added."""
    model, data, tcp = oracle
    for q in postures(20):
        p = A @ q
        J = pin.computeFrameJacobian(model, data, p, tcp, pin.LOCAL_WORLD_ALIGNED)[:3] @ A
        M = pin_mass(model, data, q) + np.diag(ROTOR * RATIOS**2)
        close(phantom.task_mass(q), np.linalg.inv(J @ np.linalg.inv(M) @ J.T), rel=1e-11)


def test_task_mass_at_home_is_diagonal_closed_form(phantom):
    """At q = 0, J = diag(l1, l1, l2) and M is diagonal, so the task mass is
    ``diag(M11 / l1^2, M22 / l1^2, M33 / l2^2)`` with Cavusoglu's entries at q = 0."""
    m11 = (IA[1] + IBASE_YY + IBE[1] + IC[1] + IDF[1] + L1**2 * MA + L1**2 * MC / 4
           + ROTOR * RATIOS[0] ** 2)
    m22 = IBE[0] + IC[0] + L1**2 * MA + L1**2 * MC / 4 + ROTOR * RATIOS[1] ** 2
    m33 = IA[0] + IDF[0] + L2**2 * MA / 4 + L3**2 * MC + ROTOR * RATIOS[2] ** 2
    close(phantom.task_mass(np.zeros(3)), np.diag([m11 / L1**2, m22 / L1**2, m33 / L2**2]))


def test_tip_mass_in_the_design_note_s_range(phantom):
    """ndof.md section 1: tip-mass eigenvalues 30-142 g across three test postures (which
    ones is not said). At the home posture ours are 36.7, 55.3 and 81.2 g: inside it.
    Tolerance: the range itself."""
    eig = np.linalg.eigvalsh(phantom.task_mass(np.zeros(3)))
    assert np.all((eig > 0.030) & (eig < 0.142)), eig


def test_task_mass_at_a_singular_posture_is_refused(phantom):
    # upper arm straight up, forearm straight down: the TCP on the yaw axis, whose
    # motion then moves it not at all
    q = np.array([0.0, math.pi / 2, 0.0])
    with pytest.raises(HapticlabError, match="singular"):
        phantom.task_mass(q)


def test_encoder_resolution_at_home(phantom):
    """At q = 0, J = diag(l1, l1, l2): one count is l1 * 2 pi / (4096 * 13.3) along x,
    l1 * 2 pi / (4096 * 11.2) along y and l2 * 2 pi / (4096 * 11.2) along z."""
    dq = 2 * math.pi / (COUNTS * RATIOS)
    expected = np.array([L1 * dq[0], L1 * dq[1], L2 * dq[2]])
    close(phantom.encoder_resolution(np.zeros(3)), expected)
    close(phantom.count_displacement(np.zeros(3)), np.diag(expected))


def test_encoder_resolution_follows_the_jacobian(phantom):
    """The worst TCP error per axis, ``sum_j |J_aj| dq_j``, by brute force: the corners
    of the one-count box in joint space, mapped through the kinematics (to first order,
    small counts)."""
    q = postures(4)[3]
    dq = 2 * math.pi / (COUNTS * RATIOS)
    x0 = phantom.forward_kinematics(q)
    worst = np.zeros(3)
    scale = 1e-3  # a thousandth of a count keeps the second-order term below 1e-9
    for signs in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3):
        worst = np.maximum(worst, np.abs(phantom.forward_kinematics(q + scale * signs * dq)
                                         - x0) / scale)
    close(phantom.encoder_resolution(q), worst, rel=1e-6)


# -- names and bad input -----------------------------------------------------------------
def test_every_one_dof_preset_still_a_device():
    from hapticlab.device import PRESETS, Device
    from hapticlab.device.presets import ARTICULATED_PRESETS

    assert list(PRESETS) == ["kth-ballscrew", "rice-haptic-paddle", "phantom-premium"]
    assert "phantom-premium-1.5" in ARTICULATED_PRESETS and not set(PRESETS) & set(
        ARTICULATED_PRESETS)
    for name in PRESETS:
        assert isinstance(hapticlab.get_preset(name), Device)


def test_unknown_preset_lists_every_name():
    with pytest.raises(ParameterError) as err:
        hapticlab.get_preset("phantom-premium-1.6")
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith("device.preset = 'phantom-premium-1.6' is not allowed")
    for name in ("kth-ballscrew", "rice-haptic-paddle", "phantom-premium,",
                 "phantom-premium-1.5"):
        assert name in message


def test_overrides_are_checked_by_name(phantom):
    changed = phantom.with_overrides({"l1": 0.20955, "joint.1.resistance": 2.5})
    assert changed.mechanism.l1 == 0.20955 and changed.joints[1].motor.resistance == 2.5
    assert changed.joints[0].motor.resistance == 2.18
    with pytest.raises(ParameterError, match=r"^device\.joint\.2\.resistance = -1\.0 is not "
                                             r"allowed: must be a finite number > 0 \(ohm\)$"):
        phantom.with_overrides({"joint.2.resistance": -1.0})
    with pytest.raises(ParameterError, match=r"^device\.l2 = 0\.0 is not allowed"):
        phantom.with_overrides({"l2": 0.0})
    for key in ("joint.3.resistance", "joint.x.resistance", "resistance", "joint.0.pitch"):
        with pytest.raises(ParameterError, match=rf"^device: unknown parameter '{key}'; "
                                                 "allowed: force_sensor, "):
            phantom.with_overrides({key: 1.0})


def test_wrong_number_of_joints_is_refused(phantom):
    with pytest.raises(ParameterError, match="2 joint drives given; its mechanism has 3"):
        ArticulatedDevice(name="x", mechanism=phantom.mechanism, joints=phantom.joints[:2])


def test_one_dof_path_refuses_the_three_joint_device_in_one_line(capsys, monkeypatch):
    """A path that takes 1-DoF devices only (the exact stability bound) stops with one line
    and status 2 when named the n-joint preset (``simulate`` takes it since the task-space
    path: tests/test_phantom_plane.py). The command's words and status, in this process
    (tests/cli_support.py)."""
    from cli_support import in_process

    run = in_process(capsys, monkeypatch, "stability", "--device", "phantom-premium-1.5",
                     check=False)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "has 3 joints" in lines[0] and "hapticlab presets" in lines[0]


def test_import_stays_cheap():
    code = ("import sys, hapticlab; assert 'hapticlab.device' not in sys.modules; "
            "assert 'hapticlab.mechanism.phantom' not in sys.modules; "
            "assert callable(hapticlab.get_preset); assert 'hapticlab.device' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=600)
