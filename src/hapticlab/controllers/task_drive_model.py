"""An n-joint impedance law's loop with its drives: a linear model, to say when a default
does not suit a device.

:meth:`.task_impedance_family.TaskImpedanceArchitecture.closed_loop_impedance` is the law
with its drive ideal (the motor gives the torque asked). Two of the family's defaults act
through the drive, so that formula cannot see what they do: the back-EMF compensation
``k_e n_r qd_m`` fed forward in the voltage, and the current loop it is fed into. This
module writes the loop with each joint's winding, its PI current loop (or ``u = R i_ref``)
and the sampling as delays, linearised about a held posture (:class:`.task_port.TaskPort`:
``M_0``, ``B``, ``J_0``, the plane touched, the hand), and gives its poles.

The continuous model, each joint ``j`` (``k_t n_r`` its torque per ampere, ``k_e n_r``
its back-EMF per joint speed):

.. math::

    M_0 \\ddot q = -B \\dot q - K_g q + \\mathrm{diag}(k_t n_r)\\, i + J_0^T F_h,
    \\qquad F_h = -K_u J_0 q - B_u J_0 \\dot q

    L_j \\dot i_j = \\bar u_j - R_j i_j - k_{e,j} n_{r,j} \\dot q_j

and the law (:mod:`.task_impedance_law`) on the measured velocity ``qd_m``:

.. math::

    F = g_e (-K_e J_0 q - B_e J_0 \\dot q_m) + K F_h + k_u J_0 q + (b_u + b_c) J_0 \\dot q_m
        + m_c a, \\qquad a = \\frac{w_a s}{s + w_a} J_0 \\dot q_m

    i_{ref} = \\mathrm{diag}(k_t n_r)^{-1} (J_0^T F + B_f \\dot q_m), \\qquad
    u = t_0 i_{ref} - s_1 i + z + k_{e,c} \\dot q_m, \\quad
    \\dot z = t_0 \\omega_1 i_{ref} - s_0 i

(the PI loop in its RST form, :func:`.current_loop.design_current_loop`: ``R = s``,
``S = s_1 s + s_0``, ``T = t_0 (s + \\omega_1)``; without the loops ``u = R i_ref +
k_{e,c} \\dot q_m``). ``K_g = (1 - c_g)(G - E(F_0))`` as in the impedance formula. The
sampling enters as two delays, each a first-order Padé ``(1 - s tau/2)/(1 + s tau/2)``:
the backward-difference velocity lags the true one by ``T/2`` (``qd_m``), and the
voltage held over the tick, computed ``delay`` ticks late, by ``T/2 + delay T``
(``\\bar u``). Left out: dry friction and the law's Coulomb compensation (both constant
beyond their band), the encoder's quantization, the current sensor's filter, the limits
of current and voltage, and the passivity controller. So it is a model of the small
motions about the posture, not the sampled loop itself: :mod:`hapticlab.analysis.
sampled_loop` linearises the 1-DoF engine's tick exactly, and on the PHANToM's elbow
drive as a 1-DoF device it finds the same verdicts (tests/test_task_drive_model.py).

**Why the back-EMF compensation is the default that fails on a light drive.** The PI
loop's poles (the thesis's 300 and 250 rad/s, :class:`.task_impedance_family.
CurrentLoopParams`) are slower than the PHANToM motor's own ``R/L = 9,160`` rad/s, so
``s_1 = L(\\omega_1 + \\omega_2) - R < 0`` and the loop passes the back-EMF to the
current as ``i = -e s / (L (s + \\omega_1)(s + \\omega_2))``: near the contact mode
(``sqrt(k / m)``, 90-100 rad/s on the plane of examples/phantom_plane.toml) that is a
damper of several N*s/m at the TCP, the loop's only damping beside the hand's 2 N*s/m.
The compensation removes it, and what is left of it, the late ``qd_m``, pushes the
contact mode across the axis. The 1-DoF device of the thesis is 7,000 times heavier at
its TCP (397 kg), where the same lag is negligible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: a pole counts as growing where ``Re s`` is above this fraction of ``|s|`` (round-off of
#: the eigenvalues of a matrix whose entries span 1e-4 ... 1e8)
GROWTH_TOLERANCE = 1e-9


@dataclass(frozen=True)
class DriveTerms:
    """What the law adds through each drive and in task space (SI units; n joints, m
    task axes): the terms of :mod:`.task_impedance_law` this model keeps."""

    environment_gain: float            # g_e
    force_gain: float                  # K
    user_stiffness: np.ndarray         # k_u (m,)
    user_damping: np.ndarray           # b_u (m,)
    motion_mass: np.ndarray            # m_c (m,)
    motion_damping: np.ndarray         # b_c (m,)
    acceleration_cutoff: float         # w_a, rad/s
    viscous: np.ndarray                # B_f diagonal (n,), N*m*s/rad
    back_emf: np.ndarray               # k_e,c (n,), V*s/rad
    gravity_gain: float                # c_g
    loops: list | None                 # design_current_loop per joint, or None


def drive_state_matrix(device, port, terms: DriveTerms, period: float,
                       delay: int) -> np.ndarray:
    """The state matrix ``A`` of the module's model (``x' = A x``), state
    ``[q, qd, i, z (with loops), w (velocity delay), y (acceleration filter), p (hold
    delay)]``."""
    n, m = device.dof, device.task_dim
    joints = device.joints
    J = port.jacobian
    kt = np.array([j.torque_per_current for j in joints])                 # k_t n_r
    ke = np.array([j.motor.back_emf_constant * j.reduction for j in joints])
    R = np.array([j.motor.resistance for j in joints])
    L = np.array([j.motor.inductance for j in joints])
    loops = terms.loops
    blocks = [("q", n), ("qd", n), ("i", n), ("z", n if loops else 0), ("w", n),
              ("y", m), ("p", n)]
    at, size = {}, 0
    for name, k in blocks:
        at[name] = slice(size, size + k)
        size += k

    def pick(name):
        out = np.zeros((at[name].stop - at[name].start, size))
        out[:, at[name]] = np.eye(out.shape[0])
        return out

    Q, QD, I, W, Y, P = (pick(k) for k in ("q", "qd", "i", "w", "y", "p"))
    tau_v = period / 2.0
    tau_h = period / 2.0 + delay * period
    QM = 2.0 * W - QD                                    # Padé of qd over T/2
    VM = J @ QM
    wa = terms.acceleration_cutoff
    ACC = wa * VM - wa * wa * Y                          # w_a s / (s + w_a) v_m
    FH = -port.hand_stiffness @ J @ Q - port.hand_damping @ J @ QD
    F = (terms.environment_gain * (-port.wall_stiffness @ J @ Q - port.wall_damping @ VM)
         + terms.force_gain * FH + np.diag(terms.user_stiffness) @ J @ Q
         + np.diag(terms.user_damping + terms.motion_damping) @ VM
         + np.diag(terms.motion_mass) @ ACC)
    IREF = np.diag(1.0 / kt) @ (J.T @ F + np.diag(terms.viscous) @ QM)
    if loops:
        t0 = np.array([d.t0 for d in loops])
        s0 = np.array([d.s0 for d in loops])
        s1 = np.array([d.s1 for d in loops])
        w1 = np.array([d.omega1 for d in loops])
        U = np.diag(t0) @ IREF - np.diag(s1) @ I + pick("z")
    else:
        U = np.diag(R) @ IREF
    U = U + np.diag(terms.back_emf) @ QM
    U_HELD = 2.0 * P - U                                 # Padé of u over T/2 + delay T
    c_g = terms.gravity_gain
    held = port.holding_force(port.gravity_torque)
    K_g = (1.0 - c_g) * (port.gravity_gradient - port.torque_gradient(held))
    Minv = np.linalg.inv(port.mass_matrix)
    A = np.zeros((size, size))
    A[at["q"]] = QD
    A[at["qd"]] = Minv @ (-np.diag(port.joint_damping) @ QD - K_g @ Q + np.diag(kt) @ I
                          + J.T @ FH)
    A[at["i"]] = np.diag(1.0 / L) @ (U_HELD - np.diag(R) @ I - np.diag(ke) @ QD)
    if loops:
        A[at["z"]] = np.diag(t0 * w1) @ IREF - np.diag(s0) @ I
    A[at["w"]] = (2.0 / tau_v) * (QD - W)
    A[at["y"]] = -wa * Y + VM
    A[at["p"]] = (2.0 / tau_h) * (U - P)
    return A


def drive_poles(device, port, terms: DriveTerms, period: float, delay: int) -> np.ndarray:
    """The model's poles (rad/s, complex), most growing first."""
    poles = np.linalg.eigvals(drive_state_matrix(device, port, terms, period, delay))
    return poles[np.argsort(-poles.real)]


def growing(poles: np.ndarray) -> np.ndarray:
    """The poles whose real part is positive (beyond round-off)."""
    return poles[poles.real > GROWTH_TOLERANCE * np.maximum(np.abs(poles), 1.0)]
