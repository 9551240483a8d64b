"""The impedance family on n-joint devices: eight configurations of one compiled law.

Each class is the n-joint form of the 1-DoF architecture of the same registry name
(:mod:`.open_loop_impedance` ... :mod:`.hybrid`): it chooses the terms of
:func:`.task_impedance_law.task_impedance_law` (that module's docstring gives the law)
exactly as the 1-DoF one chooses those of :mod:`.impedance_law`, with the joint terms
(friction, back-EMF) per joint and the task terms per axis:

==================================  ==========================================================
architecture                        terms (defaults derived from the device as the 1-DoF one)
==================================  ==========================================================
open-loop-impedance                 ``F_e``; ``u = R i_ref``
current-loop-impedance              ``F_e``; each joint's PI current loop
friction-compensated-impedance      + per joint ``b_f`` (90% of the joint's viscous damping,
                                    its motor's ``d_m n_r^2`` included), ``F_c`` (its Coulomb
                                    torque), back-EMF ``k_e n_r``
user-contact-compensated-impedance  + ``b_u`` (10 N*s/m) and ``k_u`` (0) on every axis
gravity-compensated-impedance       + ``g(q_m)``
force-feedforward-impedance         ``(1 + K) F_e + K F_s`` (a) or ``K (F_e + F_s)`` (b),
                                    back-EMF; needs the F/T sensor
motion-feedback-impedance           + ``Z_c``: per axis half the mass and damping felt at the
                                    TCP at the home posture, back-EMF
hybrid-impedance                    motion feedback + ``K F_s + (1 + K) F_e`` + ``g(q_m)`` +
                                    per-joint Coulomb; needs the F/T sensor
==================================  ==========================================================

Every architecture takes ``gravity_compensation`` (true or false): ``tau`` gains the
holding torque ``g(q_m)``. It is on by default where the 1-DoF form compensates gravity
(gravity-compensated, hybrid) and off elsewhere, so that each architecture keeps its
meaning and ``n = 1`` is today's law; a PHANToM otherwise sinks under its own weight,
so its scenarios set it (examples/phantom_plane.toml does).

Per-joint values (``viscous_compensation``, ``coulomb_compensation``, ``velocity_band``,
``back_emf_compensation``) are lists, one entry per joint, in joint units (N*m*s/rad,
N*m, rad/s, V*s/rad); left out, each is the device's joint's. The 1-DoF law's TCP
velocity band of 5 mm/s becomes at joint ``j`` ``5 mm/s / |J_j(0)|`` (``J_j`` the
Jacobian's column at the home posture ``q = 0``: the joint speed that moves the TCP
5 mm/s there; ``v_b / P`` for ``n = 1``). The motion-feedback model's mass and damping
per axis ``a`` are half of ``diag(J^+T M J^+)`` and ``diag(J^+T B J^+)`` at ``q = 0``
(``M`` the joints' mass matrix, rotors included; ``B = diag(b_j + d_m,j n_r,j^2)``;
``J^+`` the pseudo-inverse; for ``n = 1`` these are the 1-DoF device's mass and
damping), a scalar given applies to every axis. Departure from the 1-DoF forms: their
gravity force (N) is a holding torque here, on or off; a posture-dependent ``g(q)`` has
no one force to set.

Passivity control (``passivity_control``, ``passivity_margin`` in m on every axis; by
default two counts of each encoder at the TCP) is the law's vector form
(:mod:`.task_impedance_law`), on every architecture whose 1-DoF form takes it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import ParameterError
from ..params import Validated, check_number, declared_fields, param
from .current_loop import design_current_loop
from .task_impedance_law import (
    INTERNAL_SIGNALS,
    pack_task_impedance_law,
    state_layout,
    task_impedance_law,
    task_impedance_law_one_joint,
)
from .task_law import TaskLaw, kernel_for

#: the 1-DoF friction compensator's velocity band at the TCP (friction_compensation.py)
TCP_VELOCITY_BAND = 5e-3
#: share of each joint's viscous damping compensated by default (friction_compensation.py)
DEFAULT_VISCOUS_SHARE = 0.9


def joint_param(unit: str, doc: str, joint_tune=None, **bounds):
    """A per-joint field: a list of numbers, one per joint, each checked against
    ``bounds``; None (left out) derives it from the device. ``joint_tune(device)`` gives
    each joint's tune range, ``(lower, upper, scale)`` with ``lower`` and ``upper`` one
    entry per joint (:func:`hapticlab.controllers.task_law.task_tunables` makes a
    tunable ``controller.FIELD.J`` of each joint's)."""
    field = param(unit, doc + " (a list, one per joint)", optional=True, default=None,
                  **bounds)
    return dataclasses.field(default=None, metadata={**field.metadata, "per_joint": True,
                                                     "joint_tune": joint_tune})


# The per-joint tune ranges: the 1-DoF friction compensator's ranges
# (friction_compensation.FrictionCompensationParams) in joint units. A joint whose lever
# at q = 0 is l_j = |J(0) e_j| (m/rad) turns a TCP speed v into v / l_j and a TCP force F
# into F l_j; a damping it has of its own (b_j, N*m*s/rad) is already in joint units.
def _viscous_range(device):
    """``0`` to ``1.5 b_j``: the 1-DoF ``0`` to ``1.5 b`` of the device's own damping."""
    return np.zeros(device.dof), 1.5 * joint_damping(device), "linear"


def _coulomb_range(device):
    """``0`` to ``max(3 tau_c,j, (1 N) l_j)``: the 1-DoF ``max(3 F_c, 1 N)``, its floor a
    newton at the TCP."""
    coulomb = np.array([j.friction.coulomb_torque for j in device.joints])
    return np.zeros(device.dof), np.maximum(3.0 * coulomb, 1.0 * _levers(device)), "linear"


def _band_range(device):
    """``0.1`` to ``50 mm/s`` at the TCP, ``/ l_j`` (log): the 1-DoF range, whose default
    5 mm/s is this law's default band (:func:`default_velocity_band`)."""
    lever = _levers(device)
    return 1e-4 / lever, 0.05 / lever, "log"


@dataclass(frozen=True)
class TaskParams(Validated):
    """Validated parameters whose per-joint fields (:func:`joint_param`) are lists."""

    gravity_compensation: bool = False

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type in ("bool", bool) and not isinstance(value, bool):
                raise ParameterError(f"{f.name} = {value!r} is not allowed: must be true or "
                                     "false")
        for f in declared_fields(self):
            value = getattr(self, f.name)
            if value is None and f.metadata.get("optional"):
                continue
            if f.metadata.get("per_joint"):
                if not isinstance(value, list | tuple) or not value:
                    raise ParameterError(f"{f.name} = {value!r} is not allowed: must be a list "
                                         "of numbers, one per joint")
                checked = tuple(check_number(f"{f.name}[{j}]", v, f.metadata)
                                for j, v in enumerate(value))
                object.__setattr__(self, f.name, checked)
            else:
                object.__setattr__(self, f.name, check_number(f.name, value, f.metadata))
        self._check()




@dataclass(frozen=True)
class OpenLoopParams(TaskParams):
    """Open loop: the device's values; back-EMF compensation and gravity as switches."""

    back_emf_compensation: bool = False
    passivity_control: bool = False
    passivity_margin: float | None = param(
        "m", "the passivity controller's margin on every axis; None: two encoder counts "
        "of every joint at the TCP", ge=0.0, optional=True, default=None)


@dataclass(frozen=True)
class CurrentLoopParams(TaskParams):
    """Pole-placement targets of every joint's current loop (design_current_loop)."""

    omega1: float = param("rad/s", "closed-loop pole -omega1", gt=0.0, default=300.0,
                          tune=(20.0, 3000.0, "log"))
    omega2: float = param("rad/s", "closed-loop pole -omega2 (or quadratic's natural freq.)",
                          gt=0.0, default=250.0, tune=(20.0, 3000.0, "log"))
    zeta: float = param("1", "damping ratio of the quadratic (filtered only)", gt=0.0,
                        default=0.7)
    filtered: bool = False
    passivity_control: bool = False
    passivity_margin: float | None = param(
        "m", "the passivity controller's margin on every axis; None: two encoder counts "
        "of every joint at the TCP", ge=0.0, optional=True, default=None)


@dataclass(frozen=True)
class FrictionCompensationParams(CurrentLoopParams):
    """Current loops plus each joint's friction and back-EMF model."""

    viscous_compensation: tuple | None = joint_param(
        "N*m*s/rad", "b_f; default: 90% of the joint's viscous damping, its motor's "
        "included", joint_tune=_viscous_range, ge=0.0)
    coulomb_compensation: tuple | None = joint_param(
        "N*m", "F_c; default: the joint's Coulomb torque", joint_tune=_coulomb_range, ge=0.0)
    velocity_band: tuple | None = joint_param(
        "rad/s", "v_b of the softened sign; default: the joint speed moving the TCP 5 mm/s "
        "at q = 0", joint_tune=_band_range, gt=0.0)
    back_emf_compensation: tuple | None = joint_param(
        "V*s/rad", "k_e n_r; default: the joint's", ge=0.0)


@dataclass(frozen=True)
class UserContactParams(FrictionCompensationParams):
    """Friction compensation plus the hand's contact model on every axis."""

    user_stiffness: float = param("N/m", "k_u of the hand's contact model", ge=0.0,
                                  default=0.0, tune=(0.0, 1.0e5, "linear"))
    user_damping: float = param("N*s/m", "b_u of the hand's contact model", ge=0.0,
                                default=10.0, tune=(0.0, 500.0, "linear"))


@dataclass(frozen=True)
class GravityCompensationParams(UserContactParams):
    """All of the above plus the holding torque g(q_m)."""

    gravity_compensation: bool = True


@dataclass(frozen=True)
class ForceFeedforwardParams(CurrentLoopParams):
    """Current loops plus the feed-forward gain and form (fig. 1.5)."""

    gain: float = param("1", "K, force feed-forward gain", ge=0.0, default=2.0,
                        tune=(0.0, 10.0, "linear"))
    variant: str = "a"
    back_emf_compensation: tuple | None = joint_param(
        "V*s/rad", "k_e n_r; default: the joint's", ge=0.0)

    def _check(self) -> None:
        if self.variant not in ("a", "b"):
            raise ParameterError(
                f"variant = {self.variant!r} is not allowed: must be one of a, b (fig. 1.5)")


@dataclass(frozen=True)
class MotionFeedbackParams(CurrentLoopParams):
    """Current loops plus the Z_c model on every axis."""

    motion_mass: float | None = param(
        "kg", "m_c; default: per axis half the mass felt at the TCP at q = 0", ge=0.0,
        optional=True, default=None, tune=lambda d: (0.0, heaviest_axis(d), "linear"))
    motion_damping: float | None = param(
        "N*s/m", "b_c; default: per axis half the damping felt at the TCP at q = 0", ge=0.0,
        optional=True, default=None)
    acceleration_cutoff: float = param("rad/s", "low-pass on the acceleration estimate",
                                       gt=0.0, default=100.0, tune=(10.0, 1000.0, "log"))
    back_emf_compensation: tuple | None = joint_param(
        "V*s/rad", "k_e n_r; default: the joint's", ge=0.0)


@dataclass(frozen=True)
class HybridParams(MotionFeedbackParams):
    """Motion feedback plus force feed-forward plus gravity and Coulomb models."""

    gain: float = param("1", "K, force feed-forward gain", ge=0.0, default=1.0,
                        tune=(0.0, 10.0, "linear"))
    coulomb_compensation: tuple | None = joint_param(
        "N*m", "F_c; default: the joint's Coulomb torque", joint_tune=_coulomb_range, ge=0.0)
    velocity_band: tuple | None = joint_param(
        "rad/s", "v_b of the softened sign; default: the joint speed moving the TCP 5 mm/s "
        "at q = 0", joint_tune=_band_range, gt=0.0)
    gravity_compensation: bool = True


# -- what the device gives ---------------------------------------------------------------
def _home(device):
    return np.zeros(device.dof)


def heaviest_axis(device) -> float:
    """``max_a diag(J^+T M J^+)_a`` at ``q = 0`` (kg): the motion-feedback mass's tune range
    ends there, as the 1-DoF one ends at the device's reflected mass (its value at n = 1)."""
    return float(np.max(felt_at_tcp(device, device.mass_matrix(_home(device)))))


def joint_damping(device) -> np.ndarray:
    """Each joint's viscous damping, its motor's ``d_m n_r^2`` included (N*m*s/rad)."""
    return np.array([j.friction.viscous_damping + j.motor.motor_damping * j.reduction**2
                     for j in device.joints])


def _levers(device) -> np.ndarray:
    """``l_j = |J(0) e_j|`` (m/rad): how far joint ``j`` moves the TCP per radian at home."""
    return np.linalg.norm(device.jacobian(_home(device)), axis=0)


def default_velocity_band(device) -> np.ndarray:
    """``5 mm/s / |J_j(0)|`` per joint (rad/s): the module docstring."""
    reach = _levers(device)
    if np.any(reach <= 0.0):
        j = int(np.argmin(reach))
        raise ParameterError(
            f"controller.velocity_band: joint {j} does not move the TCP at q = 0, so no "
            "default band follows from the device; give velocity_band, one per joint (rad/s)")
    return TCP_VELOCITY_BAND / reach


def felt_at_tcp(device, joint_matrix: np.ndarray) -> np.ndarray:
    """``diag(J^+T A J^+)`` at ``q = 0``: a joint-space matrix ``A`` felt per task axis."""
    jp = np.linalg.pinv(device.jacobian(_home(device)))
    return np.diag(jp.T @ joint_matrix @ jp).copy()


class TaskImpedanceArchitecture(TaskLaw):
    """An architecture of the impedance family on n joints: it chooses the law's terms.

    Subclasses give :meth:`terms` (a dict of the overrides of :meth:`no_terms`) and
    ``uses_current_loop``."""

    family = "impedance"
    internal_signals = INTERNAL_SIGNALS
    uses_current_loop: ClassVar[bool] = True

    def no_terms(self) -> dict:
        n, m = self.device.dof, self.device.task_dim
        return {"environment_gain": 1.0, "force_gain": 0.0, "acceleration_cutoff": 100.0,
                "back_emf": np.zeros(n), "viscous": np.zeros(n), "coulomb": np.zeros(n),
                "band": np.ones(n), "user_stiffness": np.zeros(m),
                "user_damping": np.zeros(m), "motion_mass": np.zeros(m),
                "motion_damping": np.zeros(m)}

    def terms(self) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError

    def per_joint(self, name: str, fallback) -> np.ndarray:
        """The per-joint field ``name``, or ``fallback()`` when it is left out."""
        value = getattr(self.params, name)
        if value is None:
            return np.asarray(fallback(), dtype=float)
        if len(value) != self.device.dof:
            raise ParameterError(
                f"controller.{name} has {len(value)} entries: device {self.device.name!r} "
                f"has {self.device.dof} joints, one entry each")
        return np.array(value, dtype=float)

    def joint_values(self, name: str):
        """The per-joint compensation fields as :meth:`terms` uses them (the given list or
        the device's default): ``viscous_compensation``, ``coulomb_compensation``,
        ``velocity_band`` and ``back_emf_compensation``, where the class's ``Params``
        declares the field."""
        getters = {"viscous_compensation": lambda: self.friction()["viscous"],
                   "coulomb_compensation": self.coulomb, "velocity_band": self.band,
                   "back_emf_compensation": self.back_emf}
        field = next((f for f in dataclasses.fields(self.Params) if f.name == name), None)
        if field is None or not field.metadata.get("per_joint") or name not in getters:
            return None
        return getters[name]()

    def back_emf(self) -> np.ndarray:
        return self.per_joint("back_emf_compensation", lambda: [
            j.motor.back_emf_constant * j.reduction for j in self.device.joints])

    def friction(self) -> dict:
        d = self.device
        return {"viscous": self.per_joint("viscous_compensation",
                                          lambda: DEFAULT_VISCOUS_SHARE * joint_damping(d)),
                "coulomb": self.coulomb(), "band": self.band(), "back_emf": self.back_emf()}

    def coulomb(self) -> np.ndarray:
        return self.per_joint("coulomb_compensation", lambda: [
            j.friction.coulomb_torque for j in self.device.joints])

    def band(self) -> np.ndarray:
        return self.per_joint("velocity_band", lambda: default_velocity_band(self.device))

    def motion(self) -> dict:
        p, d, m = self.params, self.device, self.device.task_dim
        mass = (0.5 * felt_at_tcp(d, d.mass_matrix(_home(d))) if p.motion_mass is None
                else np.full(m, p.motion_mass))
        damping = (0.5 * felt_at_tcp(d, np.diag(joint_damping(d)))
                   if p.motion_damping is None else np.full(m, p.motion_damping))
        return {"motion_mass": mass, "motion_damping": damping,
                "acceleration_cutoff": p.acceleration_cutoff, "back_emf": self.back_emf()}

    def loops(self):
        if not self.uses_current_loop:
            return None
        p = self.params
        return [design_current_loop(j.motor.resistance, j.motor.inductance, p.omega1,
                                    p.omega2, zeta=p.zeta if p.filtered else None,
                                    filtered=p.filtered) for j in self.device.joints]

    def pack(self) -> np.ndarray:
        d, p = self.device, self.params
        t = {**self.no_terms(), **self.terms()}
        control = bool(getattr(p, "passivity_control", False))
        margin = getattr(p, "passivity_margin", None)
        if margin is not None and not control:  # accepted means acting
            raise ParameterError(
                f"controller.passivity_margin = {margin} needs passivity_control = true: the "
                "margin is the passivity controller's; set both, or leave the margin out")
        supply = np.array([j.amplifier.supply_voltage for j in d.joints])
        joints = {
            "torque_per_current": np.array([j.torque_per_current for j in d.joints]),
            "max_current": np.array([j.motor.max_current for j in d.joints]),
            "resistance": np.array([j.motor.resistance for j in d.joints]),
            "supply": supply, "back_emf": t["back_emf"], "viscous": t["viscous"],
            "coulomb": t["coulomb"], "band": t["band"], "quanta": d.position_quanta}
        task = {"user_stiffness": t["user_stiffness"], "user_damping": t["user_damping"],
                "motion_mass": t["motion_mass"], "motion_damping": t["motion_damping"],
                "margin": np.full(d.task_dim, 0.0 if margin is None else margin)}
        gains = {"environment_gain": t["environment_gain"], "force_gain": t["force_gain"],
                 "gravity_gain": 1.0 if p.gravity_compensation else 0.0,
                 "acceleration_cutoff": t["acceleration_cutoff"],
                 "passivity_control": control,
                 "margin_counts": 2.0 if margin is None else 0.0}
        return pack_task_impedance_law(joints=joints, task=task, gains=gains,
                                       loops=self.loops(), period=self.period,
                                       delay=self.delay, supply=supply)

    def initial_state(self) -> np.ndarray:
        return np.zeros(state_layout(self.device.dof, self.device.task_dim, self.delay).size)

    def closed_loop_impedance(self, port, s):
        """The 1-DoF family's formula (:meth:`.impedance_law.ImpedanceArchitecture.
        closed_loop_impedance`) in task space, about the posture of ``port``
        (:class:`.task_port.TaskPort`). The law's linear terms, ``tau = J^T F +
        c_g g(q_m) + B_f qd`` with ``F = g_e F_e + K F_s + K_u x + (B_u + B_c) v + M_c a``
        (``B_f = diag(b_f,j)``; ``K_u``, ``B_u``, ``M_c``, ``B_c`` diagonal per axis), in the
        port's equation ``Z_q dq = dtau + J0^T dF_s + E(F_0) dq`` with ``X = J0 dq``:

        .. math:: Z = Z_u + \\frac{J_0^{-T} (M_0 s^2 + (B - B_f) s + K_g) J_0^{-1}
                  - K_u - (B_u + B_c) s - M_c s^2 + g_e Z_e}{1 + K},

        ``K_g = (1 - c_g) (G - E(F_0))``: without gravity compensation the posture is held
        by the static task force ``F_0 = J0^-T g(q0)`` at the TCP (the hand's and the
        law's together), whose lever changes with the posture; with it ``g(q_m)`` cancels
        ``G`` and ``F_0 = 0``. With ``n = 1``, ``J = P``, ``b_f,j = P^2 b_f`` it is the 1-DoF
        formula. The Coulomb terms (constant forces beyond their band) and the passivity
        controller (nonlinear) are left out, as the 1-DoF formula leaves them out."""
        t = {**self.no_terms(), **self.terms()}
        s = np.asarray(s, dtype=complex)
        c_g = 1.0 if self.params.gravity_compensation else 0.0
        held = port.holding_force(port.gravity_torque)  # F_0, without compensation
        k_g = (1.0 - c_g) * (port.gravity_gradient - port.torque_gradient(held))
        sv = s[:, None, None]
        joint = port.joint_device(s) - np.diag(t["viscous"]) * sv + k_g
        task = (port.to_task(joint) - np.diag(t["user_stiffness"])
                - np.diag(t["user_damping"] + t["motion_damping"]) * sv
                - np.diag(t["motion_mass"]) * sv * sv + t["environment_gain"] * port.wall(s))
        return port.hand(s) + task / (1.0 + t["force_gain"])

    def drive_terms(self, overrides: dict | None = None):
        """The terms :mod:`.task_drive_model` keeps (:class:`.task_drive_model.DriveTerms`),
        ``overrides`` replacing some of :meth:`terms`; None where a joint's current loop is
        the filtered form, which the model does not write."""
        from .task_drive_model import DriveTerms

        t = {**self.no_terms(), **self.terms(), **(overrides or {})}
        loops = self.loops()
        if loops and any(d.filtered for d in loops):
            return None
        return DriveTerms(
            environment_gain=float(t["environment_gain"]), force_gain=float(t["force_gain"]),
            user_stiffness=np.asarray(t["user_stiffness"], dtype=float),
            user_damping=np.asarray(t["user_damping"], dtype=float),
            motion_mass=np.asarray(t["motion_mass"], dtype=float),
            motion_damping=np.asarray(t["motion_damping"], dtype=float),
            acceleration_cutoff=float(t["acceleration_cutoff"]),
            viscous=np.asarray(t["viscous"], dtype=float),
            back_emf=np.asarray(t["back_emf"], dtype=float),
            gravity_gain=1.0 if self.params.gravity_compensation else 0.0, loops=loops)

    def default_warnings(self, posture, hand=None) -> tuple[str, ...]:
        """Where the law's terms do not suit the device, the posture and the hand (each a
        sentence; :meth:`.task_law.TaskLaw.default_warnings`).

        - ``b_u`` above the hand's damping along an axis: the user-contact term ``+b_u v``
          cancels more damping than the hand has, so the TCP's free motion along it is
          undamped or worse by ``b_u - b_hand`` (N*s/m).
        - The linear model of the loop with its drives (:mod:`.task_drive_model`), in free
          space and touching each plane at ``posture``, has a growing pole: the sentence
          names the pole and the terms (back-EMF compensation, user damping, motion
          feedback) without which it has none."""
        from ..environment.plane import planes_of_table
        from .task_drive_model import drive_poles, growing
        from .task_port import linearised_port

        d, m = self.device, self.device.task_dim
        out = []
        k_h = np.zeros(m) if hand is None or hand.stiffness is None else np.asarray(
            hand.stiffness, dtype=float)
        b_h = np.zeros(m) if hand is None or hand.damping is None else np.asarray(
            hand.damping, dtype=float)
        b_u = np.asarray({**self.no_terms(), **self.terms()}["user_damping"], dtype=float)
        over = b_u - b_h
        if np.any(over > 0.0):
            a = int(np.argmax(over))
            out.append(
                f"{self.name}: user_damping = {b_u[a]:g} N*s/m is fed forward as +b_u v and "
                f"the hand's damping along {d.task_axes[a]} is {b_h[a]:g} N*s/m: the loop's "
                f"damping there is {over[a]:g} N*s/m less than the device's own, and the TCP "
                "can run away from the hand; set user_damping to at most the hand's damping")
        terms = self.drive_terms()
        if terms is None or d.dof != m:
            return tuple(out)
        planes = planes_of_table(self.environment_table, m)
        places = [("in free space", None)] + [(f"touching plane {k} (k = {p.stiffness:g} "
                                               "N/m)", p) for k, p in enumerate(planes)]
        suspects = [("back_emf_compensation", {"back_emf": np.zeros(d.dof)}),
                    ("user_damping", {"user_damping": np.zeros(m)}),
                    ("motion_mass and motion_damping", {"motion_mass": np.zeros(m),
                                                        "motion_damping": np.zeros(m)})]
        for where, plane in places:
            try:
                port = linearised_port(d, posture, plane, np.diag(k_h), np.diag(b_h))
            except ParameterError:  # a singular posture: no model there, nothing to say
                return tuple(out)

            def grows(changes=None, loops=None, port=port):
                t = terms if changes is None else self.drive_terms(changes)
                if loops is not None:
                    t = dataclasses.replace(t, loops=loops)
                return growing(drive_poles(d, port, t, self.period, self.delay))

            grow = grows()
            if grow.size == 0:
                continue
            pole = grow[0]
            used = [(name, zero) for name, zero in suspects
                    if any(np.any(getattr(terms, key) != 0.0) for key in zero)]
            # a term in use whose removal alone leaves no growing pole; else all of them
            culprits = [name for name, zero in used if grows(zero).size == 0]
            if not culprits and used and grows({k: v for _, z in used
                                                for k, v in z.items()}).size == 0:
                culprits = [" and ".join(name for name, _ in used)]
                cause = f"without {culprits[0]} together it has none"
            elif culprits:
                cause = f"without {' or without '.join(culprits)} it has none"
            else:
                cause = ("it keeps one without back-EMF compensation, user damping and motion "
                         "feedback")
            remedy = [f"set {c.replace(' and ', ' = 0 and ')} = 0" for c in culprits]
            lag = ""
            if terms.loops:
                w1, w2 = terms.loops[0].omega1, terms.loops[0].omega2
                if plane is not None:
                    lag = (f"; its current loops pass the force through w2 / (s + w2) (w2 = "
                           f"{w2:g} rad/s), whose lag takes k / w2 = {plane.stiffness / w2:.3g} "
                           "N*s/m of damping from the contact")
                faster = [design_current_loop(j.motor.resistance, j.motor.inductance,
                                              4.0 * w1, 4.0 * w2) for j in d.joints]
                if grows(loops=faster).size == 0:
                    remedy.append(f"raise omega1, omega2 to {4 * w1:g}, {4 * w2:g} rad/s "
                                  "(the model has no growing pole there)")
            out.append(
                f"{self.name}: the linear model of the loop with its drives "
                f"(controllers/task_drive_model.py) {where} at the start posture has a "
                f"growing pole at {pole.real:.3g}{pole.imag:+.3g}j rad/s; {cause}{lag}. "
                "Expect the TCP to run away or to cycle against the current limits; "
                + (" or ".join(remedy) if remedy else "lower the gains"))
        return tuple(out)

    def formula_notes(self) -> tuple[str, ...]:
        notes = []
        if getattr(self.params, "passivity_control", False):
            notes.append("the passivity controller is on: it scales the wall's force by a "
                         "nonlinear rule, which the formula leaves out (it is the law "
                         "without it)")
        t = self.terms()
        if np.any(np.asarray(t.get("motion_mass", 0.0)) != 0.0):
            notes.append("the formula's acceleration is s v; the law's estimate passes a "
                         f"first-order low-pass at {t['acceleration_cutoff']:g} rad/s, "
                         "which it leaves out (as the 1-DoF formula does)")
        return tuple(notes)

    @property
    def kernel(self):
        return kernel_for(self.device, task_impedance_law, task_impedance_law_one_joint)


class TaskOpenLoopImpedance(TaskImpedanceArchitecture):
    """Open-loop impedance (thesis fig. 1.14) through ``J^T``."""

    name = "open-loop-impedance"
    Params = OpenLoopParams
    uses_current_loop = False

    def terms(self) -> dict:
        if self.params.back_emf_compensation:
            return {"back_emf": np.array([j.motor.back_emf_constant * j.reduction
                                          for j in self.device.joints])}
        return {}


class TaskCurrentLoopImpedance(TaskImpedanceArchitecture):
    """Open-loop impedance with each joint's PI current loop."""

    name = "current-loop-impedance"
    Params = CurrentLoopParams
    needs_current_sensor = True

    def terms(self) -> dict:
        return {}


class TaskFrictionCompensatedImpedance(TaskImpedanceArchitecture):
    """Per-joint friction and back-EMF compensation (figs. 1.15, 1.16).

    A default that does not suit every device: the back-EMF compensation ``k_e n_r`` is
    on by default. On examples/phantom_plane.toml (PHANToM Premium 1.5, its PI current
    loops, a 2 N*s/m hand) it leaves joints 1 and 2 current-limited 35% and 26% of the
    ticks and the TCP does not settle; with ``back_emf_compensation = [0, 0, 0]`` no
    joint saturates and the TCP settles 2.0 mm into the plane (F/k = 2 mm; gravity
    compensated). The cause (:mod:`.task_drive_model`): the default PI loops (300, 250
    rad/s) pass the force through ``w2 / (s + w2)``, whose lag takes ``k / w2 = 2`` N*s/m
    of damping from the plane's contact mode (~90 rad/s), and the back-EMF, through the
    loop, was the damping that held it; compensated a half-period late it is gone. The same
    drive as a 1-DoF device cycles under the 1-DoF law too (the 1-DoF sampled loop's pole
    at ``|z| = 1.024``); it settles at ``T = 0.1`` ms or with omega1, omega2 = 1000 rad/s.
    :meth:`default_warnings` says so for the device, posture and planes of a run."""

    name = "friction-compensated-impedance"
    Params = FrictionCompensationParams
    needs_current_sensor = True

    def terms(self) -> dict:
        return self.friction()


class TaskUserContactCompensatedImpedance(TaskImpedanceArchitecture):
    """Friction compensation plus the hand's contact model (figs. 1.17, 1.18).

    The default ``user_damping`` (``b_u = 10`` N*s/m, :mod:`.user_contact_compensation`)
    is fed forward as ``+b_u v``: it cancels 10 N*s/m of the hand's damping, so with a
    hand softer than that the loop's damping can be negative. examples/phantom_plane.toml's
    hand has 2 N*s/m: with ``gravity-compensated-impedance`` (these terms and ``g(q_m)``;
    measured with it, not with this law) the TCP leaves the plane and ends 0.30 m
    above it, joints 1 and 2 current-limited 94% of the ticks;
    with ``user_damping = 0`` it stays in contact (9 mm deepest; then the back-EMF
    default of :class:`TaskFrictionCompensatedImpedance` saturates the joints 39% and 28%
    of the ticks), and with the back-EMF compensation also off it settles, no joint
    saturated. Set ``b_u`` to at most the hand's damping; :meth:`default_warnings` names
    it when it is above."""

    name = "user-contact-compensated-impedance"
    Params = UserContactParams
    needs_current_sensor = True

    def terms(self) -> dict:
        m = self.device.task_dim
        return {**self.friction(), "user_stiffness": np.full(m, self.params.user_stiffness),
                "user_damping": np.full(m, self.params.user_damping)}


class TaskGravityCompensatedImpedance(TaskUserContactCompensatedImpedance):
    """Every compensation of the thesis's progression, gravity as ``g(q_m)``."""

    name = "gravity-compensated-impedance"
    Params = GravityCompensationParams


class TaskForceFeedforwardImpedance(TaskImpedanceArchitecture):
    """Force feed-forward of the F/T sensor (fig. 1.5 a, b)."""

    name = "force-feedforward-impedance"
    Params = ForceFeedforwardParams
    needs_force_sensor = True
    needs_current_sensor = True

    def terms(self) -> dict:
        k = self.params.gain
        return {"environment_gain": 1.0 + k if self.params.variant == "a" else k,
                "force_gain": k, "back_emf": self.back_emf()}


class TaskMotionFeedbackImpedance(TaskImpedanceArchitecture):
    """Positive motion feedback ``Z_c`` per axis (fig. 1.6 a)."""

    name = "motion-feedback-impedance"
    Params = MotionFeedbackParams
    needs_current_sensor = True

    def terms(self) -> dict:
        return self.motion()


class TaskHybridImpedance(TaskImpedanceArchitecture):
    """Motion feedback, force feed-forward, gravity and Coulomb models (fig. 1.6 b)."""

    name = "hybrid-impedance"
    Params = HybridParams
    needs_force_sensor = True
    needs_current_sensor = True

    def terms(self) -> dict:
        k = self.params.gain
        return {**self.motion(), "environment_gain": 1.0 + k, "force_gain": k,
                "coulomb": self.coulomb(), "band": self.band()}


#: the n-joint impedance architectures (controllers/task_registry.py collects them)
TASK_LAWS = (
    TaskOpenLoopImpedance, TaskCurrentLoopImpedance, TaskFrictionCompensatedImpedance,
    TaskUserContactCompensatedImpedance, TaskGravityCompensatedImpedance,
    TaskForceFeedforwardImpedance, TaskMotionFeedbackImpedance, TaskHybridImpedance,
)
