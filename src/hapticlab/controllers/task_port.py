"""An n-joint device linearised about a held posture: what an n-joint law's closed-loop
impedance formula is written on.

The n-joint form of the 1-DoF formulas' ``Z_m = m s^2 + b s``, ``Z_e`` and ``Z_u``
(:meth:`hapticlab.controllers.base.Controller.closed_loop_impedance`). The rigid body of
:mod:`hapticlab.mechanism` with each joint's viscous damping,

.. math:: M(q) \\ddot q + c(q, \\dot q) + B \\dot q + g(q) = \\tau + J(q)^T F,

``F`` the task-space force on the TCP (the hand's, the law's), is taken to first order
about a posture ``q0`` held still (``qd = 0``, so the Coriolis term ``c``, quadratic in
``qd``, has none) under a static task force ``F_0``:

.. math:: M_0 \\delta\\ddot q + B \\delta\\dot q + G \\delta q
          = \\delta\\tau + J_0^T \\delta F + E(F_0) \\delta q,

``M_0 = M(q0)`` (rotors included), ``B = diag(b_j)`` (each joint's viscous damping, its
motor's ``d_m n_r^2`` included, as the n-joint plant sums it), ``G = dg/dq (q0)``, ``J_0 =
J(q0)`` and ``E(F)`` the torque's change with the posture under a fixed force,
``E(F)_{jk} = sum_a F_a dJ_{aj}/dq_k``. What the law adds is each law's (its
``closed_loop_impedance``). Left out, as the 1-DoF formulas leave them out: dry friction,
the sampling, the drive (the motor gives the torque asked), the sensors (the law reads
the true ``q``, ``qd`` and ``F``) and the end stops.

``G`` and ``dJ/dq`` are not in the mechanism's contract, so they are taken here by central
differences with one Richardson step (``(4 D(h/2) - D(h)) / 3``, ``h = 1e-3`` rad: a
truncation error of order ``h^4``, a round-off of order ``1e-13 / h``; about 1e-10 of the
derivative's scale on the PHANToM).

The wall is a plane (:mod:`hapticlab.environment.plane`) touched at ``q0``, in contact
(linear: its unilateral ``max`` is left out, as the 1-DoF formula's ``Z_e``): ``F_e =
-(k + b s) n n^T X``, so ``Z_e = (k + b s) n n^T``. The hand is a spring-damper ``Z_u =
K_u + B_u s`` (matrices; a scalar is isotropic) between the TCP and an anchor, and a
figure with a hand is then ``F/X`` for its reference force, ``Z_u + Z``, as in the 1-DoF
analysis (:mod:`hapticlab.analysis.impedance`).

The formulas are written on the task space of a square, regular ``J_0`` (as many task
axes as joints, ``J_0`` invertible): an ``F/X`` matrix exists only there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

#: the central differences' step (rad) and the largest ``cond(J_0)`` accepted
DIFFERENCE_STEP_RAD = 1e-3
MAX_CONDITION = 1e8


def _derivative(fun, q: np.ndarray, h: float = DIFFERENCE_STEP_RAD) -> np.ndarray:
    """``d fun / dq`` at ``q``, the last axis the joint ``k``: central differences with one
    Richardson step (the module docstring)."""
    def central(step):
        cols = []
        for k in range(q.size):
            e = np.zeros(q.size)
            e[k] = step
            cols.append((np.asarray(fun(q + e)) - np.asarray(fun(q - e))) / (2.0 * step))
        return np.stack(cols, axis=-1)

    return (4.0 * central(h / 2.0) - central(h)) / 3.0


def _matrix(name: str, value, m: int) -> np.ndarray:
    """A task-space matrix (m x m): a number is ``value I``."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = a * np.eye(m)
    if a.shape != (m, m) or not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} = {value!r} is not allowed: must be a finite number or "
                             f"a {m} x {m} matrix (task axes)")
    return a


def _vector(name: str, value, m: int) -> np.ndarray:
    """A task-space vector (m,): None is zero."""
    if value is None:
        return np.zeros(m)
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.shape != (m,) or not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} = {value!r} is not allowed: must be {m} finite numbers "
                             "(N, one per task axis)")
    return a


@dataclass(frozen=True)
class TaskPort:
    """The device about ``q0``, the wall and the hand, in SI units (the module docstring).

    ``n`` joints, ``m = n`` task axes."""

    posture_rad: np.ndarray          # q0 (n,)
    mass_matrix: np.ndarray          # M0 (n, n), kg*m^2
    joint_damping: np.ndarray        # b_j (n,), N*m*s/rad
    gravity_torque: np.ndarray       # g(q0) (n,), N*m
    gravity_gradient: np.ndarray     # G (n, n), N*m/rad
    jacobian: np.ndarray             # J0 (m, n), m/rad
    jacobian_gradient: np.ndarray    # dJ_aj/dq_k (m, n, n)
    wall_stiffness: np.ndarray       # k n n^T (m, m), N/m
    wall_damping: np.ndarray         # b n n^T (m, m), N*s/m
    hand_stiffness: np.ndarray       # K_u (m, m), N/m
    hand_damping: np.ndarray         # B_u (m, m), N*s/m
    #: F_h0 (m,), N: the hand's static force on the TCP at the posture (a push into the
    #: plane; zero in free space), which a law holding it with a servo error feels through
    #: the lever of that error (:meth:`.task_admittance_family.TaskAdmittanceArchitecture.
    #: closed_loop_impedance`)
    hand_force: np.ndarray = None

    @property
    def jacobian_inverse(self) -> np.ndarray:
        return np.linalg.inv(self.jacobian)

    def joint_device(self, s: np.ndarray) -> np.ndarray:
        """``M0 s^2 + B s`` at each ``s`` (S, n, n)."""
        s = np.asarray(s, dtype=complex)[:, None, None]
        return self.mass_matrix * s * s + np.diag(self.joint_damping) * s

    def wall(self, s: np.ndarray) -> np.ndarray:
        """``Z_e = (k + b s) n n^T`` (S, m, m)."""
        s = np.asarray(s, dtype=complex)[:, None, None]
        return self.wall_stiffness + self.wall_damping * s

    def hand(self, s: np.ndarray) -> np.ndarray:
        """``Z_u = K_u + B_u s`` (S, m, m)."""
        s = np.asarray(s, dtype=complex)[:, None, None]
        return self.hand_stiffness + self.hand_damping * s

    def torque_gradient(self, force: np.ndarray) -> np.ndarray:
        """``E(F)_{jk} = sum_a F_a dJ_aj/dq_k``: how ``J(q)^T F`` changes with the posture
        under a fixed task force ``F`` (n, n)."""
        return np.einsum("ajk,a->jk", self.jacobian_gradient, np.asarray(force, dtype=float))

    def holding_force(self, torque: np.ndarray) -> np.ndarray:
        """The task force ``F_0 = J0^-T tau`` that holds joint torques ``tau`` at the TCP."""
        return np.linalg.solve(self.jacobian.T, np.asarray(torque, dtype=float))

    def to_task(self, joint_impedance: np.ndarray) -> np.ndarray:
        """``J0^-T Z_q J0^-1``: a joint-space ``Z_q`` (S, n, n) felt at the TCP (F/X)."""
        ji = self.jacobian_inverse
        return ji.T @ joint_impedance @ ji


def linearised_port(device, posture, wall=None, hand_stiffness=0.0,
                    hand_damping=0.0, hand_force=None) -> TaskPort:
    """The :class:`TaskPort` of an n-joint ``device`` at ``posture`` (rad, one per joint),
    touching ``wall`` (a :class:`hapticlab.environment.plane.Plane`, or None: free space),
    held through a hand of ``hand_stiffness`` (N/m) and ``hand_damping`` (N*s/m), numbers
    (isotropic) or task-space matrices, whose static force on the TCP there is
    ``hand_force`` (N, one per task axis; None: zero). One line naming the field where a
    value is not allowed: a posture of the wrong size, a device whose task space is not
    square, a singular posture, a static force of the wrong size."""
    n, m = device.dof, device.task_dim
    q0 = np.asarray(posture, dtype=float).reshape(-1)
    if q0.size != n or not np.all(np.isfinite(q0)):
        raise ParameterError(f"posture = {list(np.atleast_1d(posture))!r} is not allowed: "
                             f"must be {n} finite joint angles (rad) for {device.name!r}")
    if m != n:
        raise ParameterError(
            f"device {device.name!r}: {n} joints and {m} task axes: the closed-loop "
            "impedance F/X is a square task-space matrix, defined where J is square")
    jac = np.asarray(device.jacobian(q0), dtype=float)
    cond = np.linalg.cond(jac)
    if not cond <= MAX_CONDITION:
        raise ParameterError(f"posture = {q0.tolist()} is not allowed: J(q) is singular there "
                             f"(condition number {cond:.3g}, at most {MAX_CONDITION:g})")
    damping = np.array([j.friction.viscous_damping + j.motor.motor_damping * j.reduction**2
                        for j in device.joints])
    if wall is None:
        k_e = b_e = np.zeros((m, m))
    else:
        normal = np.asarray(wall.normal, dtype=float)
        if normal.shape != (m,):
            raise ParameterError(f"wall.normal = {list(normal)!r} is not allowed: must have "
                                 f"{m} entries (the task axes)")
        nn = np.outer(normal, normal)
        k_e, b_e = wall.stiffness * nn, wall.damping * nn
    return TaskPort(
        posture_rad=q0, mass_matrix=np.asarray(device.mass_matrix(q0), dtype=float),
        joint_damping=damping, gravity_torque=np.asarray(device.gravity_torque(q0), dtype=float),
        gravity_gradient=_derivative(device.gravity_torque, q0), jacobian=jac,
        jacobian_gradient=_derivative(device.jacobian, q0), wall_stiffness=k_e,
        wall_damping=b_e, hand_stiffness=_matrix("hand_stiffness", hand_stiffness, m),
        hand_damping=_matrix("hand_damping", hand_damping, m),
        hand_force=_vector("hand_force", hand_force, m))
