"""The admittance law on n joints: a task-space virtual model tracked by joint position control.

Force in, motion out (thesis section 1.2, figures 1.8-1.10), as
:mod:`.admittance_law` is on one joint. Every tick, from the task-space
measurement (:data:`.task_law.TASK_MEASUREMENT`: the F/T sensor's reading
``F_s``, the measured angles ``q_m`` and velocities ``qd_m``, and from them the
tick's ``x_m = f(q_m)``, ``J = J(q_m)``, ``g(q_m)``):

**The virtual model**, per task axis ``a`` (mass ``m_v,a``, damping ``b_v,a``),
driven by the sensed force and by the planes' force at the *virtual* position
(:func:`hapticlab.environment.plane.planes_force_into`)::

    a_v = (F_s + F_e(x_v, v_v) - b_v v_v) / m_v          (per axis)
    v_v <- v_v + T a_v,   x_v <- x_v + T v_v             (after the command)

the 1-DoF law's model and its semi-implicit (symplectic) Euler step, axis by axis,
started at ``x_v = x_m``, ``v_v = 0`` on the first tick; its closed form under a
constant force is in the tests. A plane is felt, in steady contact, as the
1-DoF wall is: ``x_v`` rests where the plane's force balances ``F_s``.

**The joint references**, by first-order inverse kinematics at the measured
posture::

    q_d   = q_m + J^+ (x_v - x_m)
    qd_d  = J^+ v_v,     qdd_d = J^+ a_v

``J^+`` is ``J^-1`` when ``J`` is square, ``(J^T J)^-1 J^T`` when it is tall (more
axes than joints: the least-squares joint step) and ``J^T (J J^T)^-1`` when it is
wide (the least-norm one). Why one linear step is enough: ``f(q_d) = x_m + J (q_d
- q_m) + O(|q_d - q_m|^2) = x_v + O(|e|^2)``, so the reference misses the virtual
position by a term second order in the tracking error ``e = x_v - x_m``, about
``e^2 / (2 l)`` for links of length ``l`` (the PHANToM's 0.2 m arms: 2.5 um for a
1 mm error; the tests measure it and its quadratic scaling) and, recomputed every tick from the
measured posture, it never accumulates: it is one Newton step of the inverse
kinematics a tick, which converges as the loop closes the error. ``qdd_d`` leaves
out ``-J^+ Jdot qd`` (the measurement carries no ``Jdot``): a term quadratic in
the joint speeds, part of the tracking error at haptic speeds. At a singular
posture (a pivot of the elimination below ``1e-10`` of the matrix's largest entry)
the references hold the measured posture (``q_d = q_m``, ``qd_d = qdd_d = 0``) and
``singular_posture`` is 1.

**The joint servo**, the 1-DoF servo terms in joint space::

    tau = K_p (q_d - q_m) + K_d (qd_d - qd_m) + M_ff qdd_d
          + b_ff o qd_d + b_fb o qd_m + [g(q_m)]

``K_p``, ``K_d``, ``M_ff`` are ``n x n`` matrices (diagonal for the per-joint
designs, ``M(q0) diag(k)`` for the computed-torque one), ``b_ff``, ``b_fb``
per joint, ``g(q_m)`` the holding torque when gravity compensation is on. Then,
per joint ``j``::

    i_ref,j = tau_j / (n_r,j k_t,j)    limited to +-I_max,j
    u_j     = R_j i_ref,j + k_e,j n_r,j qd_m,j      (or the PI current loop, with the
                                                     back-EMF term fed forward)
    duty_j  = u_j / U_j

**n = 1.** On a one-joint device whose joint is the motor shaft (``J = P``,
:meth:`hapticlab.device.device.Device.as_articulated`) the references are
``q_d - q_m = (x_v - x_m) / P``, ``qd_d = v_v / P``, ``qdd_d = a_v / P``; with the
joint gains ``P^2`` times the 1-DoF law's (``K_p,joint = P^2 K_p``: what
:mod:`.task_admittance_family` packs), ``M_ff = m P^2``, ``b = b_TCP P^2``,
``g = -P F_g`` and ``k_e qd_m = (k_e / P) v``, every term is ``P`` times the 1-DoF
law's force, hence ``i_ref = P F / k_t`` and the same duty: the n-joint form tracks
the motor position *through* ``J``, and with ``J = P`` that is the 1-DoF law (tested
to 1e-12 on every architecture, with and without the current loop).

Departures from the 1-DoF law: the plant's model fed forward is frozen at the
design posture (the measurement carries no ``M(q)``); gravity is the posture's
``g(q_m)``, not a constant force.

The kernel (:func:`task_admittance_law`) is compiled once for every device: it reads
``n``, ``task`` and the measurement's offsets from the address header
(:data:`.task_law.TASK_ADDRESS`) and its own offsets (parameters, state, internal
signals: :data:`LAW_PARAMS_HEAD`) from its parameters, written by
:func:`pack_task_admittance` from the sized layouts by name. (Its layouts hold ``n x n``
gains and a ``min(n, task)`` system, so no polynomial in ``n`` and ``task``
(:func:`.task_law.offset_terms`) places every field: the head stays.) On one joint and
one axis (the 1-DoF ``simulate`` on the n-joint tick) the law runs
:func:`task_admittance_law_one_joint` on :data:`_ONE_JOINT`, the same offsets computed
from the same layouts when the module is imported, which the compiler folds with
``n = task = 1``: 171 -> 72 ns a call, the 1-DoF admittance law's 130
(bench/bench_exact_n1.py ``--architecture position-admittance``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from ..environment.plane import planes_force_at
from ..errors import ParameterError
from ..layout import Layout
from .current_loop import (
    CURRENT_LOOP_SIZE,
    CURRENT_LOOP_STATE_SIZE,
    current_loop_step_at,
    design_current_loop,
    pack_current_loop,
)
from .task_law import (
    A_CURRENT,
    A_FORCE,
    A_GRAVITY_TORQUE,
    A_JACOBIAN,
    A_JOINT_POSITION,
    A_JOINT_VELOCITY,
    A_JOINTS,
    A_TASK,
    A_TCP_POSITION,
    LAW_PARAMS,
    TASK_ADDRESS,
    address_header,
    control_law_one_copy,
    task_output_layout,
)

#: the internal signals the kernel writes after the duties (``task_output_layout``)
INTERNAL_SIGNALS = (
    ("virtual_position_m", ("task",), "x_v at t_k, the set-point (m)"),
    ("virtual_velocity_m_per_s", ("task",), "v_v at t_k (m/s)"),
    ("virtual_environment_force_N", ("task",), "F_e(x_v, v_v): the planes' force on the "
                                               "virtual model (N)"),
    ("joint_position_reference_rad", ("n",), "q_d = q_m + J^+ (x_v - x_m) (rad)"),
    ("joint_velocity_reference_rad_per_s", ("n",), "qd_d = J^+ v_v (rad/s)"),
    ("torque_command_N_m", ("n",), "tau, before the current limit (N*m)"),
    ("current_reference_A", ("n",), "i_ref, limited (A)"),
    ("voltage_command_V", ("n",), "u commanded (V)"),
    ("singular_posture", (), "1 when J(q_m) is singular and the references hold q_m"),
)

#: the law's parameters sized by ``n`` and ``task`` (after the head)
BODY = Layout.declare(
    ("torque_per_current_N_m_per_A", ("n",), "n_r k_t"),
    ("max_current_A", ("n",), "the current limit the reference is clamped to"),
    ("resistance_ohm", ("n",), "R: the direct drive u = R i_ref"),
    ("emf_per_joint_velocity_V_s_per_rad", ("n",), "k_e n_r: back-EMF fed forward"),
    ("supply_V", ("n",), "U: duty = u / U"),
    ("current_loop", ("n", CURRENT_LOOP_SIZE), "each joint's packed PI current loop "
                                               "(zeros without the loop)"),
    ("virtual_mass_kg", ("task",), "m_v per axis"),
    ("virtual_damping_N_s_per_m", ("task",), "b_v per axis"),
    ("position_gain_N_m_per_rad", ("n", "n"), "K_p, row-major"),
    ("velocity_gain_N_m_s_per_rad", ("n", "n"), "K_d, row-major"),
    ("feedforward_inertia_kg_m2", ("n", "n"), "M_ff, row-major"),
    ("feedforward_damping_N_m_s_per_rad", ("n",), "b_ff on qd_d"),
    ("feedback_damping_N_m_s_per_rad", ("n",), "b_fb on qd_m"),
    name="task-space admittance parameters")

#: the law's state, sized by ``n``, ``task`` and ``k = min(n, task)``
STATE = Layout.declare(
    ("current_loop", ("n", CURRENT_LOOP_STATE_SIZE), "each joint's PI loop state"),
    ("virtual_position_m", ("task",), "x_v"),
    ("virtual_velocity_m_per_s", ("task",), "v_v"),
    ("virtual_acceleration_m_per_s2", ("task",), "a_v of the last tick"),
    ("started", (), "1 after the first tick"),
    ("task_rhs", (3, "task"), "scratch: x_v - x_m, v_v, a_v"),
    ("normal_system", ("k", "k3"), "scratch: the k x k system with its 3 right-hand sides"),
    ("joint_solution", (3, "n"), "scratch: J^+ of the three right-hand sides"),
    name="task-space admittance state")

_STATE_ADDRESSED = ("current_loop", "virtual_position_m", "virtual_velocity_m_per_s",
                    "virtual_acceleration_m_per_s2", "started", "task_rhs",
                    "normal_system", "joint_solution")

#: the head of the law's parameters: switches, then where each field begins (absolute
#: offsets into ``params``, ``state`` or ``out``), written from the sized layouts by name
LAW_PARAMS_HEAD = Layout.declare(
    ("use_current_loop", (), "1: each joint's PI current loop, 0: u = R i_ref"),
    ("gravity_compensation", (), "1: add g(q_m) to tau"),
    ("period_s", (), "T"),
    *((f"{f.name}_at", (), f"where params' {f.name} begins") for f in BODY.fields),
    *((f"state_{name}_at", (), f"where the state's {name} begins") for name in
      _STATE_ADDRESSED),
    *((f"out_{name}_at", (), f"where out's {name} begins") for name, _s, _m in
      INTERNAL_SIGNALS),
    name="task-space admittance parameter head")
_H = LAW_PARAMS_HEAD.sized()


def _head(name: str) -> int:
    return LAW_PARAMS + _H.offset(name)


_LOOP = _head("use_current_loop")
_GRAVITY = _head("gravity_compensation")
_PERIOD = _head("period_s")
_TPC = _head("torque_per_current_N_m_per_A_at")
_IMAX = _head("max_current_A_at")
_RES = _head("resistance_ohm_at")
_EMF = _head("emf_per_joint_velocity_V_s_per_rad_at")
_SUPPLY = _head("supply_V_at")
_CLOOP = _head("current_loop_at")
_MV = _head("virtual_mass_kg_at")
_BV = _head("virtual_damping_N_s_per_m_at")
_KP = _head("position_gain_N_m_per_rad_at")
_KD = _head("velocity_gain_N_m_s_per_rad_at")
_MFF = _head("feedforward_inertia_kg_m2_at")
_BFF = _head("feedforward_damping_N_m_s_per_rad_at")
_BFB = _head("feedback_damping_N_m_s_per_rad_at")
_S_LOOP = _head("state_current_loop_at")
_S_XV = _head("state_virtual_position_m_at")
_S_VV = _head("state_virtual_velocity_m_per_s_at")
_S_AV = _head("state_virtual_acceleration_m_per_s2_at")
_S_STARTED = _head("state_started_at")
_S_RHS = _head("state_task_rhs_at")
_S_SYS = _head("state_normal_system_at")
_S_SOL = _head("state_joint_solution_at")
_O_XV = _head("out_virtual_position_m_at")
_O_VV = _head("out_virtual_velocity_m_per_s_at")
_O_FE = _head("out_virtual_environment_force_N_at")
_O_QD = _head("out_joint_position_reference_rad_at")
_O_QDD = _head("out_joint_velocity_reference_rad_per_s_at")
_O_TAU = _head("out_torque_command_N_m_at")
_O_IREF = _head("out_current_reference_A_at")
_O_U = _head("out_voltage_command_V_at")
_O_SING = _head("out_singular_posture_at")

#: a pivot below this share of the system's largest entry is a singular posture
SINGULAR_PIVOT = 1e-10


def state_layout(n: int, task: int):
    """:data:`STATE` sized for ``n`` joints and ``task`` axes."""
    k = min(n, task)
    return STATE.sized(n=n, task=task, k=k, k3=k + 3)


@dataclass(frozen=True)
class JointServo:
    """The servo terms of the module's law in joint units (SI; arrays sized by ``n``)."""

    position_gain: np.ndarray      # K_p (n, n), N*m/rad
    velocity_gain: np.ndarray      # K_d (n, n), N*m*s/rad
    feedforward_inertia: np.ndarray  # M_ff (n, n), kg*m^2
    feedforward_damping: np.ndarray  # b_ff (n,), N*m*s/rad
    feedback_damping: np.ndarray     # b_fb (n,), N*m*s/rad
    gravity_compensation: bool


def pack_task_admittance(law, virtual_mass: np.ndarray, virtual_damping: np.ndarray,
                         servo: JointServo, current_loop: bool, omega1: float,
                         omega2: float) -> np.ndarray:
    """The law's own parameters (:data:`LAW_PARAMS_HEAD`, then :data:`BODY`) for the
    :class:`.task_law.TaskLaw` ``law`` (its device, period, sized output layout)."""
    device = law.device
    n, task = device.dof, device.task_dim
    body = BODY.sized(n=n, task=task)
    loops = np.zeros((n, CURRENT_LOOP_SIZE))
    if current_loop:
        for j, joint in enumerate(device.joints):
            try:
                design = design_current_loop(joint.motor.resistance, joint.motor.inductance,
                                             omega1, omega2)
                loops[j] = pack_current_loop(design, law.period,
                                             joint.amplifier.supply_voltage)
            except ParameterError as err:
                raise ParameterError(f"controller (joint {j}): {err}") from None
    values = body.pack(
        torque_per_current_N_m_per_A=[j.torque_per_current for j in device.joints],
        max_current_A=[j.motor.max_current for j in device.joints],
        resistance_ohm=[j.motor.resistance for j in device.joints],
        emf_per_joint_velocity_V_s_per_rad=[j.motor.back_emf_constant * j.reduction
                                            for j in device.joints],
        supply_V=[j.amplifier.supply_voltage for j in device.joints],
        current_loop=loops,
        virtual_mass_kg=np.broadcast_to(virtual_mass, (task,)),
        virtual_damping_N_s_per_m=np.broadcast_to(virtual_damping, (task,)),
        position_gain_N_m_per_rad=servo.position_gain,
        velocity_gain_N_m_s_per_rad=servo.velocity_gain,
        feedforward_inertia_kg_m2=servo.feedforward_inertia,
        feedforward_damping_N_m_s_per_rad=servo.feedforward_damping,
        feedback_damping_N_m_s_per_rad=servo.feedback_damping)
    head = _H.pack(
        use_current_loop=1.0 if current_loop else 0.0,
        gravity_compensation=1.0 if servo.gravity_compensation else 0.0,
        period_s=law.period, **_addresses(n, task, law.output))
    return np.concatenate([head, values])


def _addresses(n: int, task: int, output) -> dict[str, int]:
    """The head's ``*_at`` entries: where each field of the sized :data:`BODY` (absolute
    in ``params``), :data:`STATE` and ``output`` begins, by name."""
    body, state = BODY.sized(n=n, task=task), state_layout(n, task)
    start = LAW_PARAMS + _H.size  # absolute offset of the body in params
    return {**{f"{f.name}_at": start + body.offset(f.name) for f in BODY.fields},
            **{f"state_{name}_at": state.offset(name) for name in _STATE_ADDRESSED},
            **{f"out_{name}_at": output.offset(name) for name, _s, _m in INTERNAL_SIGNALS}}


#: the offsets :func:`_law` takes, in its order: the measurement's (the address header's
#: ``*_at``), then the head's
_MEASURED = ("joint_position_rad", "joint_velocity_rad_per_s", "current_A", "force_N",
             "tcp_position_m", "jacobian", "gravity_torque_N_m")
_OFFSETS = ("virtual_mass_kg_at", "virtual_damping_N_s_per_m_at", "position_gain_N_m_per_rad_at",
            "velocity_gain_N_m_s_per_rad_at", "feedforward_inertia_kg_m2_at",
            "feedforward_damping_N_m_s_per_rad_at", "feedback_damping_N_m_s_per_rad_at",
            "torque_per_current_N_m_per_A_at", "max_current_A_at", "resistance_ohm_at",
            "emf_per_joint_velocity_V_s_per_rad_at", "supply_V_at", "current_loop_at",
            "state_current_loop_at", "state_virtual_position_m_at",
            "state_virtual_velocity_m_per_s_at", "state_virtual_acceleration_m_per_s2_at",
            "state_started_at", "state_task_rhs_at", "state_normal_system_at",
            "state_joint_solution_at", "out_virtual_position_m_at",
            "out_virtual_velocity_m_per_s_at", "out_virtual_environment_force_N_at",
            "out_joint_position_reference_rad_at", "out_joint_velocity_reference_rad_per_s_at",
            "out_torque_command_N_m_at", "out_current_reference_A_at", "out_voltage_command_V_at",
            "out_singular_posture_at")


def _one_joint_offsets() -> tuple[int, ...]:
    """:func:`_law`'s offsets for one joint and one task axis, from the layouts by name,
    as the packing writes them (:func:`address_header`, :func:`_addresses`): the n = 1
    fast path's compile-time constants."""
    output = task_output_layout(INTERNAL_SIGNALS).sized(n=1, task=1)
    header = TASK_ADDRESS.sized().view(address_header(1, 1))
    at = _addresses(1, 1, output)
    return (tuple(int(header[f"{name}_at"]) for name in _MEASURED)
            + tuple(int(at[name]) for name in _OFFSETS))


_ONE_JOINT = _one_joint_offsets()


@nb.njit(cache=True, inline="always")
def _solve_references(m, jac, n, task, s, rhs, sys, sol):
    """``s[sol + r*n : ...] = J^+ s[rhs + r*task : ...]`` for the three right-hand sides
    ``r`` (the module's docstring), ``J`` row-major at ``m[jac]``; by Gaussian
    elimination with partial pivoting on the ``k x k`` system in ``s[sys]``. Returns
    1.0 (and zero solutions) at a singular posture, else 0.0."""
    k = n if n < task else task
    w = k + 3  # the system's row: k coefficients, then 3 right-hand sides
    # assemble: square J, tall J^T J (with J^T b), wide J J^T (with b)
    for i in range(k):
        for c in range(k):
            acc = 0.0
            if task == n:
                acc = m[jac + i * n + c]
            elif task > n:
                for a in range(task):
                    acc += m[jac + a * n + i] * m[jac + a * n + c]
            else:
                for j in range(n):
                    acc += m[jac + i * n + j] * m[jac + c * n + j]
            s[sys + i * w + c] = acc
        for r in range(3):
            acc = 0.0
            if task > n:
                for a in range(task):
                    acc += m[jac + a * n + i] * s[rhs + r * task + a]
            else:
                acc = s[rhs + r * task + i]
            s[sys + i * w + k + r] = acc
    scale = 0.0
    for i in range(k):
        for c in range(k):
            value = abs(s[sys + i * w + c])
            if value > scale:
                scale = value
    singular = scale == 0.0
    # forward elimination with partial pivoting
    for c in range(k):
        if singular:
            break
        best = c
        for i in range(c + 1, k):
            if abs(s[sys + i * w + c]) > abs(s[sys + best * w + c]):
                best = i
        if not abs(s[sys + best * w + c]) > SINGULAR_PIVOT * scale:
            singular = True
            break
        if best != c:
            for e in range(w):
                tmp = s[sys + c * w + e]
                s[sys + c * w + e] = s[sys + best * w + e]
                s[sys + best * w + e] = tmp
        pivot = s[sys + c * w + c]
        for i in range(c + 1, k):
            factor = s[sys + i * w + c] / pivot
            if factor != 0.0:
                for e in range(c, w):
                    s[sys + i * w + e] -= factor * s[sys + c * w + e]
    if singular:
        for e in range(3 * n):
            s[sol + e] = 0.0
        return 1.0
    # back substitution, in place: the system's right-hand columns become y
    for r in range(3):
        for i in range(k - 1, -1, -1):
            acc = s[sys + i * w + k + r]
            for c in range(i + 1, k):
                acc -= s[sys + i * w + c] * s[sys + c * w + k + r]
            s[sys + i * w + k + r] = acc / s[sys + i * w + i]
        if task < n:  # least norm: dq = J^T y
            for j in range(n):
                acc = 0.0
                for a in range(task):
                    acc += m[jac + a * n + j] * s[sys + a * w + k + r]
                s[sol + r * n + j] = acc
        else:
            for j in range(n):
                s[sol + r * n + j] = s[sys + j * w + k + r]
    return 0.0


@nb.njit(cache=True, inline="always")
def _law(p, s, env, m, out, n, task, at):
    """One tick on ``n`` joints and ``task`` axes, ``at`` the offsets (:data:`_MEASURED`,
    then :data:`_OFFSETS`)."""
    (q_at, qd_at, i_at, f_at, x_at, jac, grav,
     mv, bv, kp, kd, mff, bff, bfb, tpc, imax, res, emf, supply, cloop,
     s_loop, xv, vv, av, s_started, rhs, sys_at, sol,
     o_xv, o_vv, o_fe, o_qd, o_qdd, o_tau, o_iref, o_u, o_sing) = at
    T = p[_PERIOD]
    if s[s_started] == 0.0:
        for a in range(task):
            s[xv + a] = m[x_at + a]
            s[vv + a] = 0.0
        s[s_started] = 1.0
    # the set-point at t_k and its acceleration under the force read at t_k ...
    planes_force_at(env, s, xv, s, vv, out, o_fe, task)
    for a in range(task):
        acc = (m[f_at + a] + out[o_fe + a] - p[bv + a] * s[vv + a]) / p[mv + a]
        s[av + a] = acc
        s[rhs + a] = s[xv + a] - m[x_at + a]
        s[rhs + task + a] = s[vv + a]
        s[rhs + 2 * task + a] = acc
        out[o_xv + a] = s[xv + a]
        out[o_vv + a] = s[vv + a]
    out[o_sing] = _solve_references(m, jac, n, task, s, rhs, sys_at, sol)
    # ... then the virtual model steps to t_k+1 (semi-implicit Euler)
    for a in range(task):
        s[vv + a] = s[vv + a] + T * s[av + a]
        s[xv + a] = s[xv + a] + T * s[vv + a]
    # the joint servo, the current references and the voltages
    gravity_on = p[_GRAVITY] > 0.0
    loop_on = p[_LOOP] > 0.0
    for i in range(n):
        tau = p[bff + i] * s[sol + n + i] + p[bfb + i] * m[qd_at + i]
        for j in range(n):
            tau += (p[kp + i * n + j] * s[sol + j]
                    + p[kd + i * n + j] * (s[sol + n + j] - m[qd_at + j])
                    + p[mff + i * n + j] * s[sol + 2 * n + j])
        if gravity_on:
            tau += m[grav + i]
        i_ref = tau / p[tpc + i]
        limit = p[imax + i]
        if i_ref > limit:
            i_ref = limit
        elif i_ref < -limit:
            i_ref = -limit
        u_ff = p[emf + i] * m[qd_at + i]
        if loop_on:
            u = current_loop_step_at(p, cloop + i * CURRENT_LOOP_SIZE,
                                     s[s_loop + i * CURRENT_LOOP_STATE_SIZE:
                                       s_loop + (i + 1) * CURRENT_LOOP_STATE_SIZE],
                                     i_ref, m[i_at + i], u_ff)
        else:
            u = p[res + i] * i_ref + u_ff
        out[o_qd + i] = m[q_at + i] + s[sol + i]
        out[o_qdd + i] = s[sol + n + i]
        out[o_tau + i] = tau
        out[o_iref + i] = i_ref
        out[o_u + i] = u
        out[i] = u / p[supply + i]


@control_law_one_copy
def task_admittance_law(p, s, env, m, out):
    """The module's law, one tick (:data:`hapticlab.controllers.base.KERNEL_SIGNATURE`):
    :func:`_law` on the offsets the address header and the law's head give."""
    _law(p, s, env, m, out, int(p[A_JOINTS]), int(p[A_TASK]), (
        int(p[A_JOINT_POSITION]), int(p[A_JOINT_VELOCITY]), int(p[A_CURRENT]),
        int(p[A_FORCE]), int(p[A_TCP_POSITION]), int(p[A_JACOBIAN]),
        int(p[A_GRAVITY_TORQUE]),
        int(p[_MV]), int(p[_BV]), int(p[_KP]), int(p[_KD]), int(p[_MFF]), int(p[_BFF]),
        int(p[_BFB]), int(p[_TPC]), int(p[_IMAX]), int(p[_RES]), int(p[_EMF]),
        int(p[_SUPPLY]), int(p[_CLOOP]),
        int(p[_S_LOOP]), int(p[_S_XV]), int(p[_S_VV]), int(p[_S_AV]), int(p[_S_STARTED]),
        int(p[_S_RHS]), int(p[_S_SYS]), int(p[_S_SOL]),
        int(p[_O_XV]), int(p[_O_VV]), int(p[_O_FE]), int(p[_O_QD]), int(p[_O_QDD]),
        int(p[_O_TAU]), int(p[_O_IREF]), int(p[_O_U]), int(p[_O_SING])))


@control_law_one_copy
def task_admittance_law_one_joint(p, s, env, m, out):
    """:func:`task_admittance_law` for one joint and one task axis only (the 1-DoF
    ``simulate`` on the n-joint tick; :func:`.task_law.kernel_for` picks it), on
    :data:`_ONE_JOINT`, constants the compiler folds (bench/bench_exact_n1.py)."""
    _law(p, s, env, m, out, 1, 1, _ONE_JOINT)
