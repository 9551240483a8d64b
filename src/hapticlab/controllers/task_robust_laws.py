"""The adaptive, robust and excitation architectures on n-joint devices, joint by joint.

Three laws of the registry in the form :mod:`.task_law` declares, each a compiled
:data:`~.base.control_law` kernel; ``docs/task-space-robust.md`` derives them. Per
tick, from the measurement (``q_m``, ``qd_m``, ``i_m``, ``F_s`` the F/T sensor, and
``x_m``, ``v_m``, ``J = J(q_m)``, ``g = g(q_m)`` that the tick computes), the world's
force ``F_e = sum over planes`` (:mod:`hapticlab.environment.plane`) at ``x_m``,
``v_m``, and for each joint ``j`` its share ``tau_e,j = (J^T F_e)_j``:

**adaptive-compensated-impedance** (:class:`TaskAdaptiveCompensatedImpedance`): the
1-DoF law of :mod:`.adaptive_compensation` at each joint, in joint units. Joint ``j``'s
force balance, the others' motion left out::

    I_j qdd_j + b_j qd_j + tau_c,j sat(qd_j / w_b,j) + tau_0,j
        = n_r,j k_t,j i_j + (J^T F_s)_j - g_j(q_m)                  (the last: gravity_model)

``theta_j = [I_j, b_j, tau_c,j, tau_0,j]``, ``phi_j = [qdd_j, qd_j, sat(qd_j/w_b,j), 1]``
(``qdd`` the backward difference of ``qd_m``), estimated by recursive least squares
with forgetting, joint by joint, each side through the filters it has not passed as
the 1-DoF law does (the joint's current filter, the F/T sensor's filter, the common
low-pass; ``g(q_m)``, computed from the encoders, through all three). How the
1-DoF regressor generalises: ``m`` becomes the joint's inertia, ``b`` its viscous
damping, ``F_c`` its Coulomb torque, each the joint's own; the weight ``g_0``, a
constant along a 1-DoF axis, is a posture's torque ``g_j(q)`` on a serial arm (the
PHANToM's shoulder: 0.016 N*m at home, 0 with the arm up), which a constant with
forgetting can only chase. So by default (``gravity_model = true``) gravity is the
measurement's ``g(q_m)``, taken to the right-hand side, and ``tau_0,j`` adapts to
what is left (a model error, a constant offset); ``false`` is the 1-DoF law's
constant weight. Left in the regression's error (its known bias, the docs say
how large): the coupling ``sum_{k != j} M_jk(q) qdd_k``, the Coriolis torque ``c``,
and ``M_jj``'s change with the posture, so ``I_j`` is an effective inertia where the
joints move together. Compensation::

    tau_j = tau_e,j + s_b max(b_j,0) qd_j + max(tau_c,j,0) sat(qd_j/w_b,j) + tau_0,j
            [+ g_j(q_m)]

**disturbance-observer-impedance** (:class:`TaskDisturbanceObserverImpedance`): the
observer of :mod:`.disturbance_observer` at each joint, on a nominal joint
``P_n,j = 1 / (I_n,j s^2 + b_n,j s)``::

    d_j = Q(s) [(I_n,j s^2 + b_n,j s) q_m,j - (tau_m,j - g_j) - (J^T F_s)_j],
    tau_m,j = tau_e,j + g_j(q_m) - d_j,        Q = w_q^2 / (s^2 + 2 zeta_q w_q s + w_q^2)

``tau_m`` enters one sample late, after the current limit, as in the 1-DoF law;
the observer starts at rest at the first measured angle (the position filter's state
is its rest state for ``q_m(0)``, so a device held still reads ``d = 0``; the 1-DoF
law starts it at zero, the same for its usual ``x(0) = 0``, and an arm starting at
0.6 rad would otherwise read a kick of ``I_n w_q^2 q(0)``-scale and saturate);
the gravity model ``g(q_m)`` is a known torque, left out of what the observer
estimates (without it the observer would learn ``-g`` and the feed-forward add it
twice), so ``d_j`` is the rest: friction, the coupling, the inertia's error. The
nominal inertia is a constant per joint, the diagonal of ``M`` at
``nominal_posture`` (home by default), packed when the law is made: ``M(q_m)`` is not
in the measurement. Each joint's robust stability alone follows the 1-DoF
small-gain bound with ``I_j(q) / I_n,j`` the mass error; the docs give the
PHANToM's range.

**voltage-profile**: :mod:`.task_voltage_profile` (listed here in :data:`TASK_LAWS`).

With ``n = 1`` and the joint the motor shaft (``J = P``), each law is its 1-DoF
architecture: ``tau = P F``, the estimates and the observer's ``d`` in the joint's
units (``I = m P^2``, ``b = b P^2``, ``tau_c = F_c P``, ``tau_0 = g_0 P``, ``d = P d``),
tested to 1e-12.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from ..errors import ParameterError
from ..layout import Layout
from ..params import param
from .base import control_law
from .current_loop import (
    CURRENT_LOOP_SIZE,
    CURRENT_LOOP_STATE_SIZE,
    current_loop_step_at,
    design_current_loop,
    pack_current_loop,
)
from .current_loop_impedance import CurrentLoopParams, refuse_passivity_control
from .filters import (
    FILTER_SIZE,
    FILTER_STATE_SIZE,
    filter_rest_state,
    filter_step,
    pack_filter,
)
from .friction_compensation import DEFAULT_VISCOUS_SHARE
from .task_joint_common import (
    check_per_joint,
    filter_coefficient,
    joint_torque_of,
    joint_torque_of_measured_force,
    per_joint,
)
from .task_joint_common import planes_force_at_measurement as _planes_force
from .task_law import (
    A_CURRENT,
    A_GRAVITY_TORQUE,
    A_JOINT_POSITION,
    A_JOINT_VELOCITY,
    A_JOINTS,
    A_TASK,
    LAW_PARAMS,
    TaskLaw,
)
from .task_voltage_profile import TaskVoltageProfile

N_THETA = 4
_INERTIA = {"unit": "kg*m^2", "gt": 0.0}
_INERTIA0 = {"unit": "kg*m^2", "ge": 0.0}
_DAMPING = {"unit": "N*m*s/rad", "ge": 0.0}
_TORQUE = {"unit": "N*m"}
_TORQUE_GE0 = {"unit": "N*m", "ge": 0.0}
_SPEED = {"unit": "rad/s", "gt": 0.0}
_ANGLE = {"unit": "rad"}
_VARIANCE = {"unit": "1", "gt": 0.0}
#: the velocity band where the joint's encoder resolves nothing (an ideal one): assumed
IDEAL_ENCODER_VELOCITY_BAND = 1e-3


def _joint_damping(joint) -> float:
    """The joint's viscous damping, friction's plus the motor's reflected (N*m*s/rad),
    as :func:`hapticlab.engine.articulated_plant.device_joint_table` sums it."""
    r = joint.reduction
    return joint.friction.viscous_damping + joint.motor.motor_damping * r * r


def _nominal_diagonal(device, posture) -> np.ndarray:
    q0 = per_joint("nominal_posture", posture, device.dof, np.zeros(device.dof), _ANGLE)
    return np.diag(device.mass_matrix(q0)).copy()


def prior_covariance(inertia, max_torque) -> np.ndarray:
    """The default ``P(0) = diag(sigma^2)`` per joint (n, 4): the spreads of the estimates'
    prior in the joint's own units, ``sigma = [I_0, tau_max / (1 rad/s), tau_max,
    tau_max]`` (``I_0`` the diagonal of ``M`` at the nominal posture, ``tau_max = n_r k_t
    I_max``): the inertia may be off by itself, the damping, the Coulomb torque and the
    offset by the whole torque the drive has. Why not the 1-DoF law's ``p0 I``: with
    every entry alike the least-squares step is shortest in the units' numbers, and at
    the start of a fall (``qdd`` about constant, collinear with the offset's regressor
    1) it moves the inertia, whose regressor is large in rad/s^2, and leaves the offset
    where it was: the PHANToM then falls while the offset estimate stays near 0. A
    prior in the parameters' own scales (Ljung, *System Identification*, 2nd ed.,
    section 11.2: ``P(0)`` is the prior covariance of ``theta``) moves the offset."""
    inertia = np.asarray(inertia, dtype=float)
    tau = np.asarray(max_torque, dtype=float)
    return np.stack([inertia, tau / 1.0, tau, tau], axis=1) ** 2


def _current_loops(prm, device, period) -> np.ndarray:
    """Each joint's PI current loop, designed for its motor (n, CURRENT_LOOP_SIZE)."""
    return np.array([pack_current_loop(
        design_current_loop(j.motor.resistance, j.motor.inductance, prm.omega1, prm.omega2,
                            zeta=prm.zeta if prm.filtered else None, filtered=prm.filtered),
        period, j.amplifier.supply_voltage) for j in device.joints])


# -- adaptive compensation ------------------------------------------------------------------
#: one joint's constants (the adaptive law)
ADAPTIVE_JOINT = Layout.declare(
    ("torque_per_current_N_m_per_A", (), "n_r k_t"),
    ("max_current_A", (), "the limit i_ref is clamped to"),
    ("resistance_ohm", (), "R: u = R i_ref without the current loop"),
    ("emf_per_joint_velocity_V_s_per_rad", (), "k_e n_r: back-EMF compensation"),
    ("supply_V", (), "U: duty = u / U"),
    ("current_filter", (), "a of the joint's current filter"),
    ("velocity_band_rad_per_s", (), "w_b of the softened sign"),
    ("initial_estimate", (N_THETA,), "theta(0): inertia, damping, Coulomb, offset"),
    ("initial_covariance", (N_THETA,), "the diagonal of P(0)"),
    ("current_loop", (CURRENT_LOOP_SIZE,), "the joint's PI current loop"),
    name="adaptive compensation joint constants")
_AJ = ADAPTIVE_JOINT.sized()
_AJ_TPC = _AJ.offset("torque_per_current_N_m_per_A")
_AJ_IMAX = _AJ.offset("max_current_A")
_AJ_R = _AJ.offset("resistance_ohm")
_AJ_EMF = _AJ.offset("emf_per_joint_velocity_V_s_per_rad")
_AJ_U = _AJ.offset("supply_V")
_AJ_AI = _AJ.offset("current_filter")
_AJ_VB = _AJ.offset("velocity_band_rad_per_s")
_AJ_TH0 = _AJ.offset("initial_estimate")
_AJ_P0 = _AJ.offset("initial_covariance")
_AJ_LOOP = _AJ.offset("current_loop")
ADAPTIVE_JOINT_SIZE = _AJ.size

ADAPTIVE_PARAMS = Layout.declare(
    ("period_s", (), "T"),
    ("force_filter", (), "a of the F/T sensor's filter, replayed on the motor torque"),
    ("regressor_filter", (), "a of the common low-pass"),
    ("forgetting", (), "lambda"),
    ("viscous_share", (), "s_b"),
    ("compensate", (), "1: the estimates feed the compensation"),
    ("gravity_model", (), "1: g(q_m) is known, the offset adapts to the rest"),
    ("use_current_loop", (), "1: the PI current loops, 0: u = R i_ref"),
    ("at_out_environment_force", (), "offset of environment_force_N in out"),
    ("at_out_compensation", (), "offset of compensation_torque_N_m in out"),
    ("at_out_estimates", (), "offset of the first estimate in out"),
    ("joint", ("n", ADAPTIVE_JOINT_SIZE), "ADAPTIVE_JOINT, one row a joint"),
    name="task-space adaptive compensation parameters")
_AP = ADAPTIVE_PARAMS.sized(n=1)
_A_T = LAW_PARAMS + _AP.offset("period_s")
_A_AF = LAW_PARAMS + _AP.offset("force_filter")
_A_AH = LAW_PARAMS + _AP.offset("regressor_filter")
_A_LAMBDA = LAW_PARAMS + _AP.offset("forgetting")
_A_SHARE = LAW_PARAMS + _AP.offset("viscous_share")
_A_USE = LAW_PARAMS + _AP.offset("compensate")
_A_GRAV = LAW_PARAMS + _AP.offset("gravity_model")
_A_LOOP = LAW_PARAMS + _AP.offset("use_current_loop")
_A_OUT_ENV = LAW_PARAMS + _AP.offset("at_out_environment_force")
_A_OUT_COMP = LAW_PARAMS + _AP.offset("at_out_compensation")
_A_OUT_EST = LAW_PARAMS + _AP.offset("at_out_estimates")
_A_JOINT = LAW_PARAMS + _AP.offset("joint")  # the scalars before it are fixed: a constant

#: the filters each joint runs: the two sides (4), then the regressors and g (5 x 3)
N_FILTERED = N_THETA + 1
ADAPTIVE_JOINT_STATE = Layout.declare(
    ("current_loop", (CURRENT_LOOP_STATE_SIZE,), "the PI current loop's state"),
    ("estimate", (N_THETA,), "theta_j"),
    ("covariance", (N_THETA, N_THETA), "P_j, row-major"),
    ("output_filters", (4,), "the motor torque through the force filter and the common "
                             "low-pass, then J^T F_s through the current filter and the "
                             "common low-pass"),
    ("regressor_filters", (N_FILTERED, 3), "each regressor, then g_j, through the current, "
                                           "force and common filters"),
    ("previous_velocity", (), "qd_j at the previous tick"),
    name="adaptive compensation joint state")
_AS = ADAPTIVE_JOINT_STATE.sized()
_AS_LOOP = _AS.offset("current_loop")
_AS_TH = _AS.offset("estimate")
_AS_P = _AS.offset("covariance")
_AS_Y = _AS.offset("output_filters")
_AS_PHI = _AS.offset("regressor_filters")
_AS_PREV = _AS.offset("previous_velocity")
_F_PHI = _AS_PHI - _AS_Y  # the regressors' filters, from the start of the slice f
ADAPTIVE_JOINT_STATE_SIZE = _AS.size
ADAPTIVE_STATE = Layout.declare(
    ("started", (), "1 after the first tick"),
    ("joint", ("n", ADAPTIVE_JOINT_STATE_SIZE), "ADAPTIVE_JOINT_STATE, one row a joint"),
    name="task-space adaptive compensation state")
_ASTATE = ADAPTIVE_STATE.sized(n=1)
_A_STARTED = _ASTATE.offset("started")
_A_SJOINT = _ASTATE.offset("joint")


@nb.njit(cache=True, inline="always")
def _lowpass(s, k, a, u):
    """``s[k] <- a s[k] + (1 - a) u``, returned."""
    s[k] = a * s[k] + (1.0 - a) * u
    return s[k]


@control_law
def _adaptive_kernel(p, s, env, meas, out):
    n = int(p[A_JOINTS])
    T = p[_A_T]
    a_f = p[_A_AF]
    a_h = p[_A_AH]
    lam = p[_A_LAMBDA]
    oe = int(p[_A_OUT_ENV])
    oc = int(p[_A_OUT_COMP])
    ot = int(p[_A_OUT_EST])
    force = out[oe:oe + int(p[A_TASK])]  # the environment's force, written in place
    _planes_force(p, env, meas, force)
    first = s[_A_STARTED] == 0.0
    s[_A_STARTED] = 1.0
    phi = np.empty(N_THETA)
    raw = np.empty(N_FILTERED)
    Pphi = np.empty(N_THETA)
    for j in range(n):
        pj = _A_JOINT + j * ADAPTIVE_JOINT_SIZE
        sj = _A_SJOINT + j * ADAPTIVE_JOINT_STATE_SIZE
        qd = meas[int(p[A_JOINT_VELOCITY]) + j]
        g = meas[int(p[A_GRAVITY_TORQUE]) + j] if p[_A_GRAV] > 0.0 else 0.0
        th = s[sj + _AS_TH:sj + _AS_P]
        # P row-major in place at s[sp + N_THETA k + m]: no reshape, whose error path
        # alone took numba ~3 s to compile
        sp = sj + _AS_P
        f = s[sj + _AS_Y:sj + _AS_PREV]
        if first:
            for k in range(N_THETA):
                th[k] = p[pj + _AJ_TH0 + k]
                for m in range(N_THETA):
                    s[sp + N_THETA * k + m] = 0.0
                s[sp + N_THETA * k + k] = p[pj + _AJ_P0 + k]
            s[sj + _AS_PREV] = qd
        acc = (qd - s[sj + _AS_PREV]) / T
        s[sj + _AS_PREV] = qd
        r = qd / p[pj + _AJ_VB]
        sgn = 1.0 if r > 1.0 else (-1.0 if r < -1.0 else r)
        a_i = p[pj + _AJ_AI]
        motor = p[pj + _AJ_TPC] * meas[int(p[A_CURRENT]) + j]
        sensed = joint_torque_of_measured_force(p, meas, j)
        # y: the motor torque (already through the current filter) -> force filter ->
        # common; the sensed torque -> current filter -> common (the 1-DoF law's order)
        y = _lowpass(f, 1, a_h, _lowpass(f, 0, a_f, motor))
        y += _lowpass(f, 3, a_h, _lowpass(f, 2, a_i, sensed))
        raw[0] = acc
        raw[1] = qd
        raw[2] = sgn
        raw[3] = 1.0
        raw[4] = g
        for k in range(N_FILTERED):
            b = _F_PHI + 3 * k
            _lowpass(f, b, a_i, raw[k])
            _lowpass(f, b + 1, a_f, f[b])
            _lowpass(f, b + 2, a_h, f[b + 1])
        y -= f[_F_PHI + 3 * N_THETA + 2]  # g_j(q_m) through the same filters: known, not adapted
        for k in range(N_THETA):
            phi[k] = f[_F_PHI + 3 * k + 2]
        # recursive least squares with forgetting (Astrom and Wittenmark, section 2.2)
        den = lam
        err = y
        for k in range(N_THETA):
            acc_k = 0.0
            for m in range(N_THETA):
                acc_k += s[sp + N_THETA * k + m] * phi[m]
            Pphi[k] = acc_k
            den += phi[k] * acc_k
            err -= phi[k] * th[k]
        for k in range(N_THETA):
            th[k] += Pphi[k] / den * err
        for k in range(N_THETA):
            for m in range(N_THETA):
                c = sp + N_THETA * k + m
                s[c] = (s[c] - Pphi[k] / den * Pphi[m]) / lam
        comp = 0.0
        if p[_A_USE] > 0.0:
            comp = (p[_A_SHARE] * max(th[1], 0.0) * qd + max(th[2], 0.0) * sgn + th[3]) + g
        tau = joint_torque_of(p, meas, force, j) + comp
        tpc = p[pj + _AJ_TPC]
        imax = p[pj + _AJ_IMAX]
        i_ref = min(max(tau / tpc, -imax), imax)
        u_ff = p[pj + _AJ_EMF] * qd
        if p[_A_LOOP] > 0.0:
            u = current_loop_step_at(p, pj + _AJ_LOOP, s[sj + _AS_LOOP:sj + _AS_TH], i_ref,
                                     meas[int(p[A_CURRENT]) + j], u_ff)
        else:
            u = p[pj + _AJ_R] * i_ref + u_ff
        out[j] = u / p[pj + _AJ_U]
        out[oc + j] = comp
        for k in range(N_THETA):
            out[ot + k * n + j] = th[k]


@dataclass(frozen=True)
class TaskAdaptiveCompensationParams(CurrentLoopParams):
    """The 1-DoF law's tuning (:class:`.adaptive_compensation.AdaptiveCompensationParams`)
    in joint units. A per-joint field takes one number (every joint), one per joint, or
    None (derived from the device, as its meaning says)."""

    initial_inertia: Any = None  # kg*m^2, per joint; None: diag M(nominal_posture)
    initial_damping: Any = None  # N*m*s/rad, per joint; None: the joint's viscous damping
    initial_coulomb: Any = 0.0  # N*m, per joint
    initial_offset: Any = 0.0  # N*m, per joint
    #: P(0)'s diagonal: None (:func:`prior_covariance`, from the device), one number
    #: (P(0) = p0 I, the 1-DoF law's form) or four (inertia, damping, Coulomb, offset)
    initial_covariance: Any = None
    nominal_posture: Any = None  # rad, per joint; None: home (q = 0)
    velocity_band: Any = None  # rad/s, per joint; None: one encoder count a period
    forgetting: float = param("1", "forgetting factor lambda", gt=0.9, le=1.0, default=0.9995,
                              tune=(0.99, 1.0, "linear"))
    regressor_cutoff: float = param("rad/s", "the common low-pass on both sides", gt=0.0,
                                    default=30.0, tune=(1.0, 300.0, "log"))
    viscous_share: float = param("1", "s_b, share of the estimated damping cancelled",
                                 ge=0.0, le=1.0, default=DEFAULT_VISCOUS_SHARE)
    compensate: bool = True
    gravity_model: bool = True
    current_loop: bool = False

    def _check(self) -> None:
        super()._check()
        refuse_passivity_control(self, "adaptive-compensated-impedance")
        for name, meta in (("initial_inertia", _INERTIA0), ("initial_damping", _DAMPING),
                           ("initial_coulomb", _TORQUE_GE0), ("initial_offset", _TORQUE),
                           ("nominal_posture", _ANGLE), ("velocity_band", _SPEED)):
            check_per_joint(name, getattr(self, name), meta)
        cov = self.initial_covariance
        if isinstance(cov, list | tuple) and len(cov) != N_THETA:
            raise ParameterError(f"controller.initial_covariance = {list(cov)!r} is not "
                                 f"allowed: must be one number or {N_THETA} (inertia, damping, "
                                 "Coulomb, offset)")
        check_per_joint("initial_covariance", cov, _VARIANCE)


_ADAPTIVE_SIGNALS = (
    ("environment_force_N", ("task",), "the planes' force F_e at x_m (N)"),
    ("compensation_torque_N_m", ("n",), "each joint's compensation (N*m)"),
    ("inertia_estimate_kg_m2", ("n",), "I_j"),
    ("damping_estimate_N_m_s_per_rad", ("n",), "b_j"),
    ("coulomb_estimate_N_m", ("n",), "tau_c,j"),
    ("offset_estimate_N_m", ("n",), "tau_0,j: the weight's torque without the gravity "
                                    "model, what it leaves with it"),
)


class TaskAdaptiveCompensatedImpedance(TaskLaw):
    """Adaptive friction and gravity compensation, joint by joint (the module's docstring)."""

    name = "adaptive-compensated-impedance"
    family = "adaptive"
    Params = TaskAdaptiveCompensationParams
    internal_signals = _ADAPTIVE_SIGNALS
    needs_force_sensor = True

    def joint_values(self, name: str):
        """``nominal_posture``, and the per-joint rows as :meth:`pack` packed them, read by
        name (:data:`ADAPTIVE_JOINT`): the initial estimates ``theta(0) = (inertia,
        damping, Coulomb, offset)`` and ``velocity_band``."""
        n = self.device.dof
        if name == "nominal_posture":
            return per_joint(name, self.params.nominal_posture, n, np.zeros(n), _ANGLE)
        packed = np.ascontiguousarray(self.packed[LAW_PARAMS:])
        rows = np.ascontiguousarray(ADAPTIVE_PARAMS.sized(n=n).view(packed)["joint"])
        joint = ADAPTIVE_JOINT.sized().view(rows)
        estimates = ("initial_inertia", "initial_damping", "initial_coulomb", "initial_offset")
        if name in estimates:
            return np.asarray(joint["initial_estimate"])[:, estimates.index(name)]
        if name == "velocity_band":
            return np.asarray(joint["velocity_band_rad_per_s"])
        return None

    def pack(self) -> np.ndarray:
        d, prm, T, n = self.device, self.params, self.period, self.device.dof
        for j, joint in enumerate(d.joints):
            if joint.encoder.velocity_filter_cutoff > 0:
                raise ParameterError(
                    f"adaptive-compensated-impedance: joint {j}'s velocity filter "
                    f"({joint.encoder.velocity_filter_cutoff:g} rad/s) is not equalized in "
                    "the regression yet; set its velocity_filter_cutoff = 0")
        out = self.output
        diag = _nominal_diagonal(d, prm.nominal_posture)
        quanta = d.position_quanta
        bands = per_joint("velocity_band", prm.velocity_band, n,
                          [q / T if q > 0 else IDEAL_ENCODER_VELOCITY_BAND for q in quanta],
                          _SPEED)
        theta0 = np.stack([
            per_joint("initial_inertia", prm.initial_inertia, n, diag, _INERTIA0),
            per_joint("initial_damping", prm.initial_damping, n,
                      [_joint_damping(j) for j in d.joints], _DAMPING),
            per_joint("initial_coulomb", prm.initial_coulomb, n, (), _TORQUE_GE0),
            per_joint("initial_offset", prm.initial_offset, n, (), _TORQUE)], axis=1)
        cov = prm.initial_covariance
        if cov is None:  # the prior's spreads in the joint's own units, squared
            p0 = prior_covariance(diag, [j.max_torque for j in d.joints])
        else:
            p0 = np.tile(np.array(cov, dtype=float) if isinstance(cov, list | tuple)
                         else np.full(N_THETA, float(cov)), (n, 1))
        loops = _current_loops(prm, d, T)
        rows = np.array([_AJ.pack(
            torque_per_current_N_m_per_A=j.torque_per_current,
            max_current_A=j.motor.max_current, resistance_ohm=j.motor.resistance,
            emf_per_joint_velocity_V_s_per_rad=j.motor.back_emf_constant * j.reduction,
            supply_V=j.amplifier.supply_voltage,
            current_filter=filter_coefficient(j.current_sensor.current_filter_cutoff, T),
            velocity_band_rad_per_s=bands[k], initial_estimate=theta0[k],
            initial_covariance=p0[k], current_loop=loops[k])
            for k, j in enumerate(d.joints)])
        fs = d.force_sensor
        return ADAPTIVE_PARAMS.sized(n=n).pack(
            period_s=T,
            force_filter=filter_coefficient(fs.force_filter_cutoff if fs else 0.0, T),
            regressor_filter=filter_coefficient(prm.regressor_cutoff, T),
            forgetting=prm.forgetting, viscous_share=prm.viscous_share,
            compensate=float(prm.compensate), gravity_model=float(prm.gravity_model),
            use_current_loop=float(prm.current_loop),
            at_out_environment_force=out.offset("environment_force_N"),
            at_out_compensation=out.offset("compensation_torque_N_m"),
            at_out_estimates=out.offset("inertia_estimate_kg_m2"),
            joint=rows)

    def initial_state(self) -> np.ndarray:
        return np.zeros(ADAPTIVE_STATE.sized(n=self.device.dof).size)

    @property
    def kernel(self):
        return _adaptive_kernel


# -- disturbance observer -------------------------------------------------------------------
DOB_JOINT = Layout.declare(
    ("torque_per_current_N_m_per_A", (), "n_r k_t"),
    ("max_current_A", (), "the limit i_ref is clamped to"),
    ("resistance_ohm", (), "R"),
    ("emf_per_joint_velocity_V_s_per_rad", (), "k_e n_r"),
    ("supply_V", (), "U"),
    ("position_filter", (FILTER_SIZE,), "Q (I_n s^2 + b_n s), Tustin"),
    ("position_filter_rest", (FILTER_STATE_SIZE,), "(I - A)^-1 B of the position filter: "
                                                   "its state at rest under 1 rad"),
    ("force_filter", (FILTER_SIZE,), "Q, Tustin"),
    ("current_loop", (CURRENT_LOOP_SIZE,), "the joint's PI current loop"),
    name="disturbance observer joint constants")
_DJ = DOB_JOINT.sized()
_DJ_TPC = _DJ.offset("torque_per_current_N_m_per_A")
_DJ_IMAX = _DJ.offset("max_current_A")
_DJ_R = _DJ.offset("resistance_ohm")
_DJ_EMF = _DJ.offset("emf_per_joint_velocity_V_s_per_rad")
_DJ_U = _DJ.offset("supply_V")
_DJ_QX = _DJ.offset("position_filter")
_DJ_REST = _DJ.offset("position_filter_rest")
_DJ_QF = _DJ.offset("force_filter")
_DJ_LOOP = _DJ.offset("current_loop")
DOB_JOINT_SIZE = _DJ.size
DOB_PARAMS = Layout.declare(
    ("gravity_model", (), "1: tau_m adds g(q_m), and the observer leaves it out"),
    ("use_current_loop", (), "1: the PI current loops"),
    ("at_out_environment_force", (), "offset of environment_force_N in out"),
    ("at_out_disturbance", (), "offset of disturbance_estimate_N_m"),
    ("at_out_torque", (), "offset of torque_command_N_m"),
    ("at_out_current", (), "offset of current_reference_A"),
    ("joint", ("n", DOB_JOINT_SIZE), "DOB_JOINT, one row a joint"),
    name="task-space disturbance observer parameters")
_DP = DOB_PARAMS.sized(n=1)
_D_GRAV = LAW_PARAMS + _DP.offset("gravity_model")
_D_LOOP = LAW_PARAMS + _DP.offset("use_current_loop")
_D_OUT_ENV = LAW_PARAMS + _DP.offset("at_out_environment_force")
_D_OUT_D = LAW_PARAMS + _DP.offset("at_out_disturbance")
_D_OUT_TAU = LAW_PARAMS + _DP.offset("at_out_torque")
_D_OUT_I = LAW_PARAMS + _DP.offset("at_out_current")
_D_JOINT = LAW_PARAMS + _DP.offset("joint")
DOB_JOINT_STATE = Layout.declare(
    ("current_loop", (CURRENT_LOOP_STATE_SIZE,), "the PI current loop's state"),
    ("position_filter", (FILTER_STATE_SIZE,), "Q (I_n s^2 + b_n s)'s state"),
    ("force_filter", (FILTER_STATE_SIZE,), "Q's state"),
    ("motor_torque_N_m", (), "tau_m asked at the last tick, after the limit, less g_j"),
    name="disturbance observer joint state")
_DS = DOB_JOINT_STATE.sized()
_DS_LOOP = _DS.offset("current_loop")
_DS_QX = _DS.offset("position_filter")
_DS_QF = _DS.offset("force_filter")
_DS_TM = _DS.offset("motor_torque_N_m")
DOB_JOINT_STATE_SIZE = _DS.size
DOB_STATE = Layout.declare(("started", (), "1 after the first tick"),
                           ("joint", ("n", DOB_JOINT_STATE_SIZE), "one row a joint"),
                           name="task-space disturbance observer state")
_DSTATE = DOB_STATE.sized(n=1)
_D_STARTED = _DSTATE.offset("started")
_D_SJOINT = _DSTATE.offset("joint")


@control_law
def _dob_kernel(p, s, env, meas, out):
    n = int(p[A_JOINTS])
    oe = int(p[_D_OUT_ENV])
    od = int(p[_D_OUT_D])
    ot = int(p[_D_OUT_TAU])
    oi = int(p[_D_OUT_I])
    force = out[oe:oe + int(p[A_TASK])]  # the environment's force, written in place
    _planes_force(p, env, meas, force)
    first = s[_D_STARTED] == 0.0
    s[_D_STARTED] = 1.0
    for j in range(n):
        pj = _D_JOINT + j * DOB_JOINT_SIZE
        sj = _D_SJOINT + j * DOB_JOINT_STATE_SIZE
        g = meas[int(p[A_GRAVITY_TORQUE]) + j] if p[_D_GRAV] > 0.0 else 0.0
        q = meas[int(p[A_JOINT_POSITION]) + j]
        if first:  # at rest at the first angle: Q Z_n of a constant is 0, so is d
            for k in range(FILTER_STATE_SIZE):
                s[sj + _DS_QX + k] = p[pj + _DJ_REST + k] * q
        qd = meas[int(p[A_JOINT_VELOCITY]) + j]
        known = s[sj + _DS_TM] + joint_torque_of_measured_force(p, meas, j)
        d_hat = (filter_step(p[pj + _DJ_QX:pj + _DJ_QF], s[sj + _DS_QX:sj + _DS_QF], q)
                 - filter_step(p[pj + _DJ_QF:pj + _DJ_LOOP], s[sj + _DS_QF:sj + _DS_TM],
                               known))
        tau = joint_torque_of(p, meas, force, j) + g - d_hat
        tpc = p[pj + _DJ_TPC]
        imax = p[pj + _DJ_IMAX]
        i_ref = min(max(tau / tpc, -imax), imax)
        s[sj + _DS_TM] = i_ref * tpc - g  # asked of the motor after its limit, less the model
        u_ff = p[pj + _DJ_EMF] * qd
        if p[_D_LOOP] > 0.0:
            u = current_loop_step_at(p, pj + _DJ_LOOP, s[sj + _DS_LOOP:sj + _DS_QX], i_ref,
                                     meas[int(p[A_CURRENT]) + j], u_ff)
        else:
            u = p[pj + _DJ_R] * i_ref + u_ff
        out[j] = u / p[pj + _DJ_U]
        out[od + j] = d_hat
        out[ot + j] = tau
        out[oi + j] = i_ref


@dataclass(frozen=True)
class TaskDisturbanceObserverParams(CurrentLoopParams):
    """The 1-DoF observer's tuning in joint units; per-joint fields as the adaptive law's."""

    nominal_inertia: Any = None  # kg*m^2, per joint; None: diag M(nominal_posture)
    nominal_damping: Any = None  # N*m*s/rad, per joint; None: the joint's viscous damping
    nominal_posture: Any = None  # rad, per joint; None: home (q = 0)
    observer_bandwidth: float = param("rad/s", "w_q of the Q filter", gt=0.0, default=60.0,
                                      tune=(5.0, 500.0, "log"))
    observer_damping: float = param("1", "zeta_q of the Q filter", gt=0.0, default=0.75,
                                    tune=(0.2, 2.0, "linear"))
    gravity_model: bool = True
    current_loop: bool = False

    def _check(self) -> None:
        super()._check()
        refuse_passivity_control(self, "disturbance-observer-impedance")
        for name, meta in (("nominal_inertia", _INERTIA), ("nominal_damping", _DAMPING),
                           ("nominal_posture", _ANGLE)):
            check_per_joint(name, getattr(self, name), meta)

    def nominal(self, device) -> tuple[np.ndarray, np.ndarray]:
        """Each joint's nominal inertia ``I_n`` and damping ``b_n``."""
        n = device.dof
        inertia = per_joint("nominal_inertia", self.nominal_inertia, n,
                            _nominal_diagonal(device, self.nominal_posture), _INERTIA)
        damping = per_joint("nominal_damping", self.nominal_damping, n,
                            [_joint_damping(j) for j in device.joints], _DAMPING)
        return inertia, damping

    def q_filter(self):
        import control as ct
        w, z = self.observer_bandwidth, self.observer_damping
        return ct.tf([w * w], [1.0, 2.0 * z * w, w * w])


_DOB_SIGNALS = (
    ("environment_force_N", ("task",), "the planes' force F_e at x_m (N)"),
    ("disturbance_estimate_N_m", ("n",), "d_j"),
    ("torque_command_N_m", ("n",), "tau_e,j + g_j - d_j, before the current limit"),
    ("current_reference_A", ("n",), "i_ref,j after the limit"),
)


class TaskDisturbanceObserverImpedance(TaskLaw):
    """A disturbance observer at each joint (the module's docstring)."""

    name = "disturbance-observer-impedance"
    family = "robust"
    Params = TaskDisturbanceObserverParams
    internal_signals = _DOB_SIGNALS
    needs_force_sensor = True

    def joint_values(self, name: str):
        """``nominal_posture`` (home when left out), ``nominal_inertia`` and
        ``nominal_damping`` (:meth:`TaskDisturbanceObserverParams.nominal`)."""
        n = self.device.dof
        if name == "nominal_posture":
            return per_joint(name, self.params.nominal_posture, n, np.zeros(n), _ANGLE)
        inertia, damping = self.params.nominal(self.device)
        return {"nominal_inertia": inertia, "nominal_damping": damping}.get(name)

    def pack(self) -> np.ndarray:
        import control as ct

        d, prm, T, n = self.device, self.params, self.period, self.device.dof
        inertia, damping = prm.nominal(d)
        q = prm.q_filter()
        qf = pack_filter(q, T)
        loops = _current_loops(prm, d, T)
        position_filters = [
            pack_filter(q * ct.tf([inertia[k], damping[k], 0.0], [1.0]), T) for k in range(n)]
        rows = np.array([_DJ.pack(
            torque_per_current_N_m_per_A=j.torque_per_current,
            max_current_A=j.motor.max_current, resistance_ohm=j.motor.resistance,
            emf_per_joint_velocity_V_s_per_rad=j.motor.back_emf_constant * j.reduction,
            supply_V=j.amplifier.supply_voltage,
            position_filter=position_filters[k],
            position_filter_rest=filter_rest_state(position_filters[k]), force_filter=qf,
            current_loop=loops[k]) for k, j in enumerate(d.joints)])
        out = self.output
        return DOB_PARAMS.sized(n=n).pack(
            gravity_model=float(prm.gravity_model),
            use_current_loop=float(prm.current_loop),
            at_out_environment_force=out.offset("environment_force_N"),
            at_out_disturbance=out.offset("disturbance_estimate_N_m"),
            at_out_torque=out.offset("torque_command_N_m"),
            at_out_current=out.offset("current_reference_A"), joint=rows)

    def initial_state(self) -> np.ndarray:
        return np.zeros(DOB_STATE.sized(n=self.device.dof).size)

    def closed_loop_impedance(self, port, s):
        """The 1-DoF observer's formula (:meth:`.disturbance_observer.
        DisturbanceObserverImpedance.closed_loop_impedance`) in task space, about the
        posture of ``port`` (:class:`.task_port.TaskPort`). The observer of the module's
        docstring, ``d = Q (Z_n q - (tau_m - c_g g) - J^T F_s)`` with ``tau_m = J^T F_e +
        c_g g(q_m) - d`` (its one sample of delay left out), in the port's equation
        (``F_0 = 0``: the observer or the gravity model holds the posture):

        .. math:: Z = Z_u + J_0^{-T} \\left[(1 - Q) Z_p + Q Z_n\\right] J_0^{-1} + Z_e,

        ``Z_p = M_0 s^2 + B s + (1 - c_g) G`` the joints' own dynamics (the full ``M_0``:
        the coupling is the observer's to cancel within its bandwidth), ``Z_n = diag(I_n,j
        s^2 + b_n,j s)`` the nominal joints, ``Q = w_q^2 / (s^2 + 2 zeta_q w_q s + w_q^2)``.
        With ``n = 1`` it is the 1-DoF ``(1 - Q) Z_m + Q Z_n + Z_e``."""
        s = np.asarray(s, dtype=complex)
        sv = s[:, None, None]
        prm = self.params
        inertia, damping = prm.nominal(self.device)
        w, z = prm.observer_bandwidth, prm.observer_damping
        q = (w * w / (s * s + 2.0 * z * w * s + w * w))[:, None, None]
        c_g = 1.0 if prm.gravity_model else 0.0
        plant = port.joint_device(s) + (1.0 - c_g) * port.gravity_gradient
        nominal = np.eye(self.device.dof) * (inertia * sv * sv + damping * sv)
        return port.hand(s) + port.to_task((1.0 - q) * plant + q * nominal) + port.wall(s)

    def formula_notes(self) -> tuple[str, ...]:
        return ("the law's filters are Q and Q Z_n discretised by Tustin at its period, and "
                "its motor torque enters the observer one sample late; the formula is their "
                "continuous form (as the 1-DoF formula is)",)

    @property
    def kernel(self):
        return _dob_kernel


#: the n-joint laws of this module (helper ntick's registry collects them)
TASK_LAWS = (TaskAdaptiveCompensatedImpedance, TaskDisturbanceObserverImpedance,
             TaskVoltageProfile)
