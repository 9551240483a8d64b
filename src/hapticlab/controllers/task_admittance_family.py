"""The admittance family on n joints: four configurations of :mod:`.task_admittance_law`.

Each class is the n-joint form of the 1-DoF architecture of the same registry name
(:mod:`.position_admittance`, :mod:`.hapticmaster_admittance`,
:mod:`.cobotic_admittance`, :mod:`.lqr_admittance`): the same virtual model, per task
axis, and the same servo terms, in joint space. What each configures (``tau`` of the
law's docstring; ``M0 = M(q0)``, ``b_j`` each joint's viscous damping, motor's
included, ``b_j = b_v,j + d_m,j n_r,j^2``):

=========================  ==============  ==============  ========  =====  =====
architecture               K_p             K_d             M_ff      b_ff   b_fb
=========================  ==============  ==============  ========  =====  =====
position-admittance        diag, designed  diag, designed  0         0      0
hapticmaster-admittance    diag, designed  diag, designed  M0        b_j    0
cobotic-admittance         M0 diag(k_x)    M0 diag(k_v)    M0        0      b_j
lqr-admittance             diag, LQR       diag, LQR       M0        b_j    0
=========================  ==============  ==============  ========  =====  =====

plus ``g(q_m)`` (``gravity_compensation``, on by default; the 1-DoF position
admittance has no gravity term, so with n = 1 on an inclined device it equals its
1-DoF form with ``gravity_compensation = false``; every 1-DoF preset is level).

**Per-joint design (every joint as the 1-DoF device it would be alone).** At the
design posture ``q0 = 0`` (the device's home, where :meth:`describe` states its
figures) joint ``j`` moves the TCP by its *lever* ``l_j = |J(q0) e_j|`` (m/rad), so
that, alone, it is a 1-DoF device of reflected mass ``m_j = M0_jj / l_j^2`` (kg) and
damping ``b'_j = b_j / l_j^2`` (N*s/m), with ``P = l_j``. Each joint's servo is the
1-DoF design for that device, in task units, then reflected to the joint by
``l_j^2`` (a gain of ``K`` N/m at the TCP is ``l_j^2 K`` N*m/rad at the joint):

* pole placement (position, HapticMaster): ``K_p = m_j w^2``, ``K_d = max(0,
  2 (0.7) m_j w - b'_j)`` (``w = 2 pi servo_frequency``), or the ``position_gain``
  and ``velocity_gain`` given (N/m, N*s/m, the same for every joint);
* computed torque (Cobotic): the error dynamics ``e'' + k_v e' + k_x e = 0`` per
  joint through the full ``M0``: ``k_x = w^2``, ``k_v = 2 (0.7) w``, or
  ``position_gain / m_j``, ``velocity_gain / m_j``;
* LQR: joint ``j``'s tracking error ``e_j = q_d,j - q_m,j`` (rad) with its model fed
  forward obeys ``M0_jj e'' + b_j e' = -tau_fb`` (the off-diagonal ``M0`` coupling
  neglected in the design, as any per-joint design neglects it); the 1-DoF cost
  ``int (q_e e_x^2 + q_v e_x'^2 + r F^2) dt`` with ``e_x = l_j e_j`` and ``F =
  tau / l_j`` is ``int (q_e l_j^2 e_j^2 + q_v l_j^2 e_j'^2 + (r / l_j^2) tau^2)
  dt``: the joint-space LQR with ``Q_j = l_j^2 diag(q_e, q_v)``, ``R_j = r /
  l_j^2``. Scaling ``A, B, Q, R`` so shows its gain is ``l_j^2`` times the 1-DoF
  LQR gain of ``(m_j, b'_j)`` with the same weights (with ``q_v = 0``: ``K_p =
  l_j^2 sqrt(q_e / r)``, ``K_d = sqrt(b_j^2 + 2 M0_jj K_p) - b_j``). The tests check it
  against python-control's ``lqr`` on the joint-space system, and say how far the
  sampled optimum (``dlqr``) is from it at the law's period.

  The default force weight differs from the 1-DoF form's constant ``r = 1e-4``
  (``K_p = 1e6`` N/m, chosen as the pole-placement stiffness of the thesis device,
  397 kg at 8 Hz: 1.004e6 N/m): it is that rule per joint, ``r_j = q_e / (m_j
  w^2)^2``, so that the optimum keeps the pole-placement stiffness and chooses the
  damping (with ``q_v = 0``, ``b = 0``: ``K_d = sqrt(2) m_j w``, a damping ratio of
  0.707). The 1-DoF constant would ask of the PHANToM 1e6 N/m at the TCP, 1000 N for
  a millimetre of error, where its motors give under 2 N there (0.39 N*m over a
  0.215 m lever). With ``force_weight``
  given, n = 1 is the 1-DoF law exactly.

Why per joint, not per task axis: the servo is joint-level; the task mass
``Lambda(q0)`` couples the joints wherever ``J`` does, and its gains would have to
be mapped back through ``J(q0)`` (a full matrix valid at ``q0`` only), while ``M0_jj``
and ``l_j`` keep each joint's loop its own, with the 1-DoF formulas, and reduce to
them at n = 1 (``l = |P|``, ``m_1`` the device's reflected mass).

The virtual model's defaults follow the 1-DoF rule "the device felt four times
lighter and less damped", isotropic: ``m_v = 0.25 mean_a Lambda_aa(q0)``, ``b_v =
0.25 mean_j b'_j``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import HapticlabError, ParameterError
from ..params import Validated, param
from .lqr_admittance import lqr_servo_design
from .task_admittance_law import (
    INTERNAL_SIGNALS,
    JointServo,
    pack_task_admittance,
    state_layout,
    task_admittance_law,
    task_admittance_law_one_joint,
)
from .task_law import TaskLaw, kernel_for

#: the damping ratio of every designed position loop (the 1-DoF designs')
DESIGN_DAMPING_RATIO = 0.7


#: a plane felt below this share of its stiffness, through the servo in series, is said
#: (:meth:`TaskAdmittanceArchitecture.default_warnings`)
FELT_SHARE = 0.9


@dataclass(frozen=True)
class TaskAdmittanceParams(Validated):
    """What every n-joint admittance architecture shares: the virtual model (isotropic),
    the joints' position loops and the drive (the module's docstring)."""

    virtual_mass: float | None = param(
        "kg", "m_v of the virtual model on every axis; default: a quarter of the mean "
        "task mass at q0", gt=0.0, optional=True, default=None,
        tune=lambda d: (0.01 * mean_task_mass(d), 2.0 * mean_task_mass(d), "log"))
    virtual_damping: float | None = param(
        "N*s/m", "b_v of the virtual model on every axis; default: a quarter of the mean "
        "joint damping at the TCP", ge=0.0, optional=True, default=None,
        tune=lambda d: (0.0, 2.0 * mean_damping_at_tcp(d), "linear"))
    servo_frequency: float = param("Hz", "natural frequency of each joint's designed "
                                   "position loop", gt=0.0, default=8.0,
                                   tune=(0.5, 30.0, "log"))
    position_gain: float | None = param("N/m", "K_p at the TCP, each joint's l_j^2 K_p; "
                                        "default designed", ge=0.0, optional=True,
                                        default=None)
    velocity_gain: float | None = param("N*s/m", "K_d at the TCP, each joint's l_j^2 K_d; "
                                        "default designed", ge=0.0, optional=True,
                                        default=None)
    gravity_compensation: bool = True
    current_loop: bool = False
    omega1: float = param("rad/s", "current loop pole (with current_loop)", gt=0.0,
                          default=300.0)
    omega2: float = param("rad/s", "current loop pole (with current_loop)", gt=0.0,
                          default=250.0)


@dataclass(frozen=True)
class JointDesign:
    """The device at the design posture, joint by joint (SI units)."""

    posture: np.ndarray        # q0 (rad)
    mass_matrix: np.ndarray    # M0 = M(q0) (kg*m^2), rotors included
    levers: np.ndarray         # l_j = |J(q0) e_j| (m/rad)
    damping: np.ndarray        # b_j (N*m*s/rad)
    task_mass: np.ndarray      # Lambda(q0) (kg)

    @property
    def masses_at_tcp(self) -> np.ndarray:
        """``m_j = M0_jj / l_j^2`` (kg)."""
        return np.diag(self.mass_matrix) / self.levers**2

    @property
    def damping_at_tcp(self) -> np.ndarray:
        """``b'_j = b_j / l_j^2`` (N*s/m)."""
        return self.damping / self.levers**2


def mean_task_mass(device) -> float:
    """``mean_a Lambda_aa(q0)`` (kg): the virtual mass's default is a quarter of it, its tune
    range 0.01 to 2 times it (the 1-DoF form's, of the reflected mass: its value at n = 1)."""
    return float(np.mean(np.diag(joint_design(device).task_mass)))


def mean_damping_at_tcp(device) -> float:
    """``mean_j b'_j`` (N*s/m): the virtual damping's default is a quarter of it, its tune
    range 0 to 2 times it (the 1-DoF form's, of the device's damping)."""
    return float(np.mean(joint_design(device).damping_at_tcp))


def joint_design(device) -> JointDesign:
    """:class:`JointDesign` at ``q0 = 0``; one line if the posture is singular there."""
    q0 = np.zeros(device.dof)
    jac = device.jacobian(q0)
    levers = np.linalg.norm(jac, axis=0)
    if not np.all(levers > 0.0):
        raise ParameterError(
            f"device {device.name!r}: joint(s) {np.flatnonzero(~(levers > 0.0)).tolist()} "
            "do not move the TCP at the design posture q = 0: no position loop can be "
            "designed there")
    try:
        task_mass = device.task_mass(q0)
    except HapticlabError as err:
        raise ParameterError(f"device {device.name!r}: the admittance design posture "
                             f"q = 0 is singular ({err})") from None
    damping = np.array([j.friction.viscous_damping + j.motor.motor_damping * j.reduction**2
                        for j in device.joints])
    return JointDesign(posture=q0, mass_matrix=device.mass_matrix(q0), levers=levers,
                       damping=damping, task_mass=task_mass)


class TaskAdmittanceArchitecture(TaskLaw):
    """An n-joint admittance architecture: it chooses the joint servo (:meth:`servo`)."""

    family = "admittance"
    Params = TaskAdmittanceParams
    internal_signals = INTERNAL_SIGNALS
    needs_force_sensor = True

    def __init__(self, params, device, environment_table, period, delay=0) -> None:
        # the design is read by pack(), which the base calls
        self.design = joint_design(device)
        super().__init__(params, device, environment_table, period, delay)

    # -- the design --------------------------------------------------------------------
    def virtual_model(self) -> tuple[float, float]:
        """``(m_v, b_v)`` with the defaults resolved (the module's docstring)."""
        p, d = self.params, self.design
        mv = (0.25 * float(np.mean(np.diag(d.task_mass))) if p.virtual_mass is None
              else p.virtual_mass)
        bv = (0.25 * float(np.mean(d.damping_at_tcp)) if p.virtual_damping is None
              else p.virtual_damping)
        return mv, bv

    def resolved(self, name: str):
        if name in ("virtual_mass", "virtual_damping"):
            return self.virtual_model()[name == "virtual_damping"]
        return super().resolved(name)

    def pole_placement_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """Each joint's ``(K_p, K_d)`` (N*m/rad, N*m*s/rad): the 1-DoF design for
        ``(m_j, b'_j)``, times ``l_j^2``."""
        p, d = self.params, self.design
        w = 2.0 * math.pi * p.servo_frequency
        m, b = d.masses_at_tcp, d.damping_at_tcp
        kp = m * w**2 if p.position_gain is None else np.full(self.device.dof,
                                                                p.position_gain)
        kd = (np.maximum(0.0, 2.0 * DESIGN_DAMPING_RATIO * m * w - b)
              if p.velocity_gain is None else np.full(self.device.dof, p.velocity_gain))
        return d.levers**2 * kp, d.levers**2 * kd

    def servo(self) -> JointServo:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- the TaskLaw contract --------------------------------------------------------------
    def pack(self) -> np.ndarray:
        mv, bv = self.virtual_model()
        return pack_task_admittance(self, np.full(self.device.task_dim, mv),
                                    np.full(self.device.task_dim, bv), self.servo(),
                                    self.params.current_loop, self.params.omega1,
                                    self.params.omega2)

    def initial_state(self) -> np.ndarray:
        return np.zeros(state_layout(self.device.dof, self.device.task_dim).size)

    def closed_loop_impedance(self, port, s):
        """The 1-DoF family's formula (:meth:`.admittance_law.AdmittanceArchitecture.
        closed_loop_impedance`) in task space, about the posture of ``port``
        (:class:`.task_port.TaskPort`). The virtual model ``W X_v = F_s`` with ``W =
        diag(m_v s^2 + b_v s) + Z_e`` (the wall at the virtual position), the references
        linearised (``q_d - q_m = J^-1 (x_v - x_m)``, ``qd_d = J^-1 s X_v``, ``qdd_d =
        J^-1 s^2 X_v``) and the servo of the law's docstring in the port's equation give

        .. math:: Z_c\\, dq = (K_q + Z_{ff}) J_0^{-1} X_v + J_0^T F_s, \\qquad
                  Z = Z_u + W \\left[(K_q + Z_{ff}) J_0^{-1} + J_0^T W\\right]^{-1}
                      Z_c J_0^{-1},

        ``K_q = K_p + K_d s``, ``Z_ff = M_ff s^2 + diag(b_ff) s``, ``Z_c = M_0 s^2 + B s +
        K_q - diag(b_fb) s + K_g``. The servo holds what loads the posture statically with
        a joint error ``w``: the weight without gravity compensation (``c_g = 0``) and the
        hand's static push ``F_h0`` (``port.hand_force``: into a plane, the push the plane
        balances), ``K_p w = (1 - c_g) g(q0) - J0^T F_h0``; the reference's lever of that
        error changes with the posture, and so does the push's own torque, so

        .. math:: K_g = (1 - c_g) G + K_p J_0^{-1} D(w) - E(F_{h0}), \\qquad
                  D(w)_{ak} = \\sum_j \\partial J_{aj} / \\partial q_k\\, w_j

        (zero with gravity compensated in free space). In contact the push is not small:
        the PHANToM's designed 8 Hz servo is ~130 N/m at the TCP, so 4 N into a plane
        leave a 3 cm error whose lever term changes ``Z`` by ~6% (tests/
        test_task_impedance_identified.py measures it). With ``n = 1`` (``J`` constant: no
        lever) and the joint gains ``P^2`` times the 1-DoF ones it is the 1-DoF formula
        ``(Z_m + K - b_fb s)(Z_v + Z_e)/(K + Z_ff + Z_v + Z_e)``."""
        s = np.asarray(s, dtype=complex)
        sv = s[:, None, None]
        servo = self.servo()
        mv, bv = self.virtual_model()
        m = self.device.task_dim
        ji = port.jacobian_inverse
        # the servo's static joint error w holds the weight (uncompensated) and the hand's
        # static push: K_p w = (1 - c_g) g(q0) - J0^T F_h0 (the port's torque balance)
        c_g = 1.0 if servo.gravity_compensation else 0.0
        f_h0 = port.hand_force
        w = np.linalg.solve(servo.position_gain,
                            (1.0 - c_g) * port.gravity_torque - port.jacobian.T @ f_h0)
        lever = np.einsum("ajk,j->ak", port.jacobian_gradient, w)
        k_g = ((1.0 - c_g) * port.gravity_gradient + servo.position_gain @ ji @ lever
               - port.torque_gradient(f_h0))
        kq = servo.position_gain + servo.velocity_gain * sv
        zff = servo.feedforward_inertia * sv * sv + np.diag(servo.feedforward_damping) * sv
        zc = port.joint_device(s) + kq - np.diag(servo.feedback_damping) * sv + k_g
        virtual = (mv * sv * sv + bv * sv) * np.eye(m) + port.wall(s)
        inner = (kq + zff) @ ji + port.jacobian.T @ virtual
        return port.hand(s) + virtual @ np.linalg.solve(inner, zc @ ji)

    def default_warnings(self, posture, hand=None) -> tuple[str, ...]:
        """Where the joint servo softens a plane (each a sentence;
        :meth:`.task_law.TaskLaw.default_warnings`).

        In steady contact the virtual model rests where the plane's force balances the
        sensed push ``F`` (a penetration ``F / k`` of the *virtual* position), and the
        servo holds that push with a joint error: ``K_p (q_d - q_m) = -J^T F`` (the weight
        compensated, or held apart as an offset), so the TCP lies ``C F`` past the virtual
        position, ``C = J K_p^-1 J^T`` (m/N). Along the plane's normal ``n`` the servo is a
        spring ``1 / c``, ``c = n^T C n``, in series with the plane, ``1 / (1/k + c)``.
        That series form leaves out how the error's lever and the push's torque change
        with the posture (:meth:`closed_loop_impedance`'s ``K_g``), which on the
        five-bar's short links is 5% of the figure. So the figure said is the formula's
        own static stiffness along the normal, the tangential motion held:

        .. math:: k_{felt} = n^T Z(0) n

        at the start posture, touching the plane, under the hand's push there (the
        :class:`~hapticlab.operator.TaskSpaceHand`'s force at ``t = 0`` and the start
        TCP). Against the engine's runs (tests/test_admittance_warnings.py): the PHANToM
        plane at 8 Hz 90.75 N/m said, 1 N / 11.01 mm = 90.9 N/m run; the five-bar 111.5
        against 111.5-111.8; the Falcon 165.7 against 164.4.

        A sentence where ``k_felt`` is below :data:`FELT_SHARE` of ``k``, with the servo's
        spring ``1 / c`` and the gain that would reach that share by the series form
        (``K_p`` times ``c k / (1 / FELT_SHARE - 1)``): every design's ``K_p`` scales as
        ``servo_frequency^2`` (pole placement ``m_j w^2``, computed torque ``M0 w^2``,
        the default LQR weights ``l_j^2 m_j w^2``), as ``position_gain``, or as
        ``sqrt(q_e / r)`` (:meth:`stiffer`). Whether the sampled servo is stable at that
        gain is not modelled here, and the sentence says so: on the PHANToM the
        HapticMaster servo at the 50.9 Hz named renders 90% in the engine's run, where
        position-admittance cycles from 50 Hz; on the five-bar the HapticMaster servo at
        the 43.5 Hz named cycles, and is felt as 366 N/m (73%)."""
        from ..environment.plane import planes_of_table
        from .task_port import linearised_port

        d = self.device
        q0 = np.asarray(posture, dtype=float)
        jac = np.asarray(d.jacobian(q0), dtype=float)
        if jac.shape[0] != jac.shape[1]:
            return ()  # no F/X matrix (task_port's rule): nothing to say
        push = np.zeros(d.task_dim)
        if hand is not None:
            x0 = np.asarray(d.forward_kinematics(q0), dtype=float)
            push = hand.hand_force(x0, np.zeros(d.task_dim), 0.0)
        k_p = self.servo().position_gain
        out = []
        for index, plane in enumerate(planes_of_table(self.environment_table, d.task_dim)):
            if plane.stiffness <= 0.0:
                continue
            normal = np.asarray(plane.normal, dtype=float)
            lever = jac.T @ normal
            where = (f"{self.name}: along plane {index}'s normal (k = {plane.stiffness:g} "
                     "N/m), at the start posture,")
            try:
                c = float(lever @ np.linalg.solve(k_p, lever))
            except np.linalg.LinAlgError:
                out.append(f"{where} the joint servo has no stiffness (its K_p is "
                           "singular): the TCP does not hold the virtual model's position "
                           "against the push, and the plane is not felt; give the servo a "
                           "position gain")
                continue
            try:
                port = linearised_port(d, q0, plane, hand_force=push)
            except ParameterError:  # a singular posture: no formula there, nothing to say
                continue
            z0 = self.closed_loop_impedance(port, np.zeros(1))[0].real
            felt = float(normal @ z0 @ normal)
            if felt >= FELT_SHARE * plane.stiffness or not c > 0.0:
                continue
            # K_p times `scale` makes c / scale = (1 / FELT_SHARE - 1) / k
            scale = c * plane.stiffness / (1.0 / FELT_SHARE - 1.0)
            out.append(
                f"{where} the joint servo holds the push as a {1.0 / c:.3g} N/m spring in "
                f"series with the plane, which is felt as {felt:.4g} N/m "
                f"({100.0 * felt / plane.stiffness:.0f}% of it): {self.stiffer(scale)} "
                f"would render {100.0 * FELT_SHARE:.0f}% (a static figure: whether the "
                "sampled servo is stable there is not modelled; check with a run)")
        return tuple(out)

    def stiffer(self, scale: float) -> str:
        """What to set to multiply every joint's ``K_p`` by ``scale`` (a phrase)."""
        p = self.params
        if p.position_gain is not None:
            return f"position_gain = {p.position_gain * scale:.3g} N/m"
        return f"servo_frequency = {p.servo_frequency * math.sqrt(scale):.3g} Hz"

    def formula_notes(self) -> tuple[str, ...]:
        return ("the law steps its virtual model by semi-implicit Euler at its period; the "
                "formula is that model's continuous form (as the 1-DoF formula is)",)

    @property
    def kernel(self):
        return kernel_for(self.device, task_admittance_law, task_admittance_law_one_joint)


class TaskPositionAdmittance(TaskAdmittanceArchitecture):
    """Admittance with position feedback (thesis fig. 1.8), joint by joint."""

    name = "position-admittance"

    def servo(self) -> JointServo:
        n = self.device.dof
        kp, kd = self.pole_placement_gains()
        return JointServo(np.diag(kp), np.diag(kd), np.zeros((n, n)), np.zeros(n),
                          np.zeros(n), self.params.gravity_compensation)


class TaskHapticMasterAdmittance(TaskAdmittanceArchitecture):
    """PVA set-point and a servo with the model fed forward (thesis fig. 1.9)."""

    name = "hapticmaster-admittance"

    def servo(self) -> JointServo:
        n, d = self.device.dof, self.design
        kp, kd = self.pole_placement_gains()
        return JointServo(np.diag(kp), np.diag(kd), d.mass_matrix.copy(), d.damping.copy(),
                          np.zeros(n), self.params.gravity_compensation)


class TaskCoboticAdmittance(TaskAdmittanceArchitecture):
    """Acceleration feed-forward and computed torque through ``M0`` (thesis fig. 1.10)."""

    name = "cobotic-admittance"

    def servo(self) -> JointServo:
        p, d, n = self.params, self.design, self.device.dof
        w = 2.0 * math.pi * p.servo_frequency
        m = d.masses_at_tcp
        kx = np.full(n, w**2) if p.position_gain is None else p.position_gain / m
        kv = (np.full(n, 2.0 * DESIGN_DAMPING_RATIO * w) if p.velocity_gain is None
              else p.velocity_gain / m)
        return JointServo(d.mass_matrix * kx, d.mass_matrix * kv, d.mass_matrix.copy(),
                          np.zeros(n), d.damping.copy(), p.gravity_compensation)


@dataclass(frozen=True)
class TaskLqrAdmittanceParams(TaskAdmittanceParams):
    """The admittance's virtual model and drive, plus the LQR weights (task units, as the
    1-DoF form's; each joint's are ``l_j^2 q``, ``r / l_j^2``)."""

    position_weight: float = param("1/m^2", "q_e, weight on the TCP position error", gt=0.0,
                                   default=1.0e8, tune=(1.0e4, 1.0e12, "log"))
    velocity_weight: float = param("s^2/m^2", "q_v, weight on the TCP velocity error",
                                   ge=0.0, default=0.0)
    force_weight: float | None = param(
        "1/N^2", "r, weight on the feedback force at the TCP; default per joint: "
        "q_e / (m_j w^2)^2, the pole-placement stiffness", gt=0.0, optional=True,
        default=None, tune=(1.0e-8, 1.0, "log"))


class TaskLqrAdmittance(TaskAdmittanceArchitecture):
    """HapticMaster-style admittance whose joint gains come from a per-joint LQR."""

    name = "lqr-admittance"
    family = "optimal"
    Params = TaskLqrAdmittanceParams

    def lqr_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """Each joint's ``(K_p, K_d)`` (N*m/rad, N*m*s/rad): the 1-DoF LQR of
        ``(m_j, b'_j)``, times ``l_j^2`` (the module's docstring)."""
        d, p = self.design, self.params
        w = 2.0 * math.pi * p.servo_frequency
        weights = [p if p.force_weight is not None
                   else p.replace(force_weight=p.position_weight / (m * w**2) ** 2)
                   for m in d.masses_at_tcp]
        gains = [lqr_servo_design(m, b, q)[:2]
                 for m, b, q in zip(d.masses_at_tcp, d.damping_at_tcp, weights, strict=True)]
        kp, kd = (np.array(g) for g in zip(*gains, strict=True))
        return d.levers**2 * kp, d.levers**2 * kd

    def stiffer(self, scale: float) -> str:
        """With ``force_weight`` given, ``K_p = l_j^2 sqrt(q_e / r)`` (the module's
        docstring): ``r / scale^2`` multiplies it by ``scale``; else the default weights
        scale it as ``servo_frequency^2`` (``position_gain`` is not read by the LQR
        design)."""
        p = self.params
        if p.force_weight is not None:
            return f"force_weight = {p.force_weight / scale**2:.3g} 1/N^2"
        return f"servo_frequency = {p.servo_frequency * math.sqrt(scale):.3g} Hz"

    def servo(self) -> JointServo:
        n, d = self.device.dof, self.design
        kp, kd = self.lqr_gains()
        return JointServo(np.diag(kp), np.diag(kd), d.mass_matrix.copy(), d.damping.copy(),
                          np.zeros(n), self.params.gravity_compensation)


#: collected by :mod:`.task_registry`
TASK_LAWS = (TaskPositionAdmittance, TaskHapticMasterAdmittance, TaskCoboticAdmittance,
             TaskLqrAdmittance)
