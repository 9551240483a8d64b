"""Open-loop impedance in task space: the thesis's figure 1.14 law, joint by joint.

Every tick, from the task-space measurement (:data:`.task_law.TASK_MEASUREMENT`: the
measured joint angles ``q_m``, their velocities ``qd_m``, and from them the tick's
``x_m = f(q_m)``, ``v_m = J(q_m) qd_m``, ``J(q_m)``, ``g(q_m)``)::

    F      = F_env(x_m, v_m)                      (the planes, task space)
    tau    = J(q_m)^T F + g(q_m)                  (g: gravity compensation, a flag)
    i_ref  = tau_j / (n_r,j k_t,j), limited to +-I_max,j          per joint j
    u_j    = R_j i_ref,j + k_e,j n_r,j qd_m,j     (the last term: back-EMF
                                                   compensation, a flag)
    duty_j = u_j / U_j

This is :mod:`.open_loop_impedance` (the general law :mod:`.impedance_law` with
every compensation off and no current loop: ``i_ref = P F / k_t``, ``u = R i_ref
+ (k_e_hat / P) v``) with its scalar ``P`` replaced by the Jacobian transpose and
its one motor by one per joint. With ``n = 1``, ``J = P`` (TCP metres per motor
radian: the joint *is* the motor shaft) and no gravity term it is that law. The
issue's ``tau = J^T F + g(q)``; gravity compensation from the *measured* angles,
so it is off by ``g(q) - g(q_m)``, at most ``sum_j |dg/dq_j| dq_j`` (one count of
each joint), which the tests bound. Departures: the thesis's law is 1-DoF; the
gravity term here is the posture's torque ``g(q_m)``, not a constant force; the
1-DoF law's passivity margin is not carried over (no n-joint stability bound yet).

The kernel (:func:`open_loop_task_kernel`) is compiled once for every device: it
reads ``n``, ``task`` and the measurement's offsets from the address header
(:data:`.task_law.TASK_ADDRESS`), and its own offsets (the internal signals in ``out``,
the per-joint constants) from its parameters, where :meth:`TaskSpaceOpenLoopImpedance.pack`
writes them from the sized layouts by name. Needs: any number of joints, no force
sensor, no current sensor (open loop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..environment.plane import planes_force_into
from ..layout import Layout
from ..params import Validated
from .base import control_law
from .task_law import (
    A_GRAVITY_TORQUE,
    A_JACOBIAN,
    A_JOINT_VELOCITY,
    A_JOINTS,
    A_TASK,
    A_TCP_POSITION,
    A_TCP_VELOCITY,
    LAW_PARAMS,
    TaskLaw,
)

#: the law's per-joint constants, read once from the device
JOINT_CONSTANTS = Layout.declare(
    ("torque_per_current_N_m_per_A", ("n",), "n_r k_t: joint torque per ampere"),
    ("max_current_A", ("n",), "the current limit the law clamps its reference to"),
    ("resistance_ohm", ("n",), "R: the open-loop voltage R i_ref"),
    ("emf_per_joint_velocity_V_s_per_rad", ("n",), "k_e n_r: back-EMF per joint velocity"),
    ("supply_V", ("n",), "U: duty = u / U"),
    name="task-space impedance joint constants")

#: the internal signals the kernel writes after the duties
INTERNAL_SIGNALS = (
    ("environment_force_N", ("task",), "F_env(x_m, v_m), the planes' force at the measured "
                                       "TCP (N)"),
    ("torque_N_m", ("n",), "tau = J(q_m)^T F (+ g(q_m)), before the current limit (N*m)"),
    ("current_reference_A", ("n",), "i_ref, limited (A)"),
    ("voltage_V", ("n",), "u commanded (V)"),
)

#: the law's own parameters (after the address header): switches, then where each
#: internal signal and each per-joint constant begins (absolute offsets), then the
#: per-joint constants
OPEN_LOOP_PARAMS = Layout.declare(
    ("gravity_compensation", (), "1: add g(q_m)"),
    ("back_emf_compensation", (), "1: add k_e n_r qd_m to u"),
    *((f"{name}_at", (), f"where out's {name} begins") for name, _s, _m in INTERNAL_SIGNALS),
    *((f"{f.name}_at", (), f"where the constants' {f.name} begins in params")
      for f in JOINT_CONSTANTS.fields),
    ("joint", JOINT_CONSTANTS, "the per-joint constants"),
    name="task-space open-loop impedance parameters")
_P = OPEN_LOOP_PARAMS.sized(n=1)  # the scalar head's offsets do not depend on n
_GRAVITY = LAW_PARAMS + _P.offset("gravity_compensation")
_EMF = LAW_PARAMS + _P.offset("back_emf_compensation")
_FORCE_AT = LAW_PARAMS + _P.offset("environment_force_N_at")
_TORQUE_AT = LAW_PARAMS + _P.offset("torque_N_m_at")
_IREF_AT = LAW_PARAMS + _P.offset("current_reference_A_at")
_VOLTAGE_AT = LAW_PARAMS + _P.offset("voltage_V_at")
_TPC_AT = LAW_PARAMS + _P.offset("torque_per_current_N_m_per_A_at")
_IMAX_AT = LAW_PARAMS + _P.offset("max_current_A_at")
_R_AT = LAW_PARAMS + _P.offset("resistance_ohm_at")
_KE_AT = LAW_PARAMS + _P.offset("emf_per_joint_velocity_V_s_per_rad_at")
_SUPPLY_AT = LAW_PARAMS + _P.offset("supply_V_at")


@dataclass(frozen=True)
class TaskSpaceImpedanceParams(Validated):
    """The law's switches (``[controller]`` of an n-joint scenario)."""

    gravity_compensation: bool = True
    back_emf_compensation: bool = False


@control_law
def open_loop_task_kernel(p, s, env, m, out):
    """The module's law, one tick (:data:`hapticlab.controllers.base.KERNEL_SIGNATURE`)."""
    n = int(p[A_JOINTS])
    task = int(p[A_TASK])
    x_at = int(p[A_TCP_POSITION])
    v_at = int(p[A_TCP_VELOCITY])
    jac = int(p[A_JACOBIAN])
    grav = int(p[A_GRAVITY_TORQUE])
    qd_at = int(p[A_JOINT_VELOCITY])
    f_at = int(p[_FORCE_AT])
    tau_at = int(p[_TORQUE_AT])
    i_at = int(p[_IREF_AT])
    u_at = int(p[_VOLTAGE_AT])
    tpc = int(p[_TPC_AT])
    imax = int(p[_IMAX_AT])
    res = int(p[_R_AT])
    emf = int(p[_KE_AT])
    supply = int(p[_SUPPLY_AT])
    gravity_on = p[_GRAVITY] > 0.0
    emf_on = p[_EMF] > 0.0
    planes_force_into(env, m[x_at:x_at + task], m[v_at:v_at + task], out[f_at:f_at + task])
    for j in range(n):
        tau = 0.0
        for a in range(task):  # (J^T F)_j, J row-major (task x n)
            tau += m[jac + a * n + j] * out[f_at + a]
        if gravity_on:
            tau += m[grav + j]
        i_ref = tau / p[tpc + j]
        limit = p[imax + j]
        if i_ref > limit:
            i_ref = limit
        elif i_ref < -limit:
            i_ref = -limit
        u = p[res + j] * i_ref
        if emf_on:
            u += p[emf + j] * m[qd_at + j]
        out[tau_at + j] = tau
        out[i_at + j] = i_ref
        out[u_at + j] = u
        out[j] = u / p[supply + j]


class TaskSpaceOpenLoopImpedance(TaskLaw):
    """Open-loop impedance through ``J^T`` (the module's docstring) for one device."""

    name = "open-loop-impedance"
    family = "impedance"
    Params = TaskSpaceImpedanceParams
    internal_signals = INTERNAL_SIGNALS

    def pack(self) -> np.ndarray:
        device = self.device
        own = OPEN_LOOP_PARAMS.sized(n=device.dof)
        return own.pack(
            gravity_compensation=float(self.params.gravity_compensation),
            back_emf_compensation=float(self.params.back_emf_compensation),
            **{f"{name}_at": self.output.offset(name) for name, _s, _m in INTERNAL_SIGNALS},
            **{f"{f.name}_at": LAW_PARAMS + own.offset(f"joint.{f.name}")
               for f in JOINT_CONSTANTS.fields},
            joint={
                "torque_per_current_N_m_per_A": [j.torque_per_current for j in device.joints],
                "max_current_A": [j.motor.max_current for j in device.joints],
                "resistance_ohm": [j.motor.resistance for j in device.joints],
                "emf_per_joint_velocity_V_s_per_rad": [j.motor.back_emf_constant * j.reduction
                                                       for j in device.joints],
                "supply_V": [j.amplifier.supply_voltage for j in device.joints]})

    def initial_state(self) -> np.ndarray:
        return np.zeros(1)

    @property
    def kernel(self):
        return open_loop_task_kernel


#: this module's n-joint laws, for :mod:`.task_registry`
TASK_LAWS = (TaskSpaceOpenLoopImpedance,)
