"""voltage-profile on an n-joint device: identification's excitation, joint by joint.

The 1-DoF law (:mod:`.voltage_profile`) plays a duty signal sampled at the ticks,
``duty_k = signal(k T)``, the last value held after the table ends. Here joint ``j``
plays its own profile ``duty_j,k = signal_j(k T)`` (one signal for every joint, or one
per joint); with ``joint`` given only that joint plays, and the others are *held*:
their duty gives the holding torque ``g_j(q_m)`` of the measurement,
``duty_j = R_j g_j(q_m) / (n_r,j k_t,j U_j)`` (the direct drive's steady current times
R; ``hold_gravity = false``: zero), so that the arm does not fall while one joint is
identified. A played joint's duty is the table's, untouched by any measurement (what
identification needs: the input known exactly). With ``n = 1`` it is the 1-DoF law.
Listed in :data:`.task_robust_laws.TASK_LAWS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from ..environment.plane import planes_force_at
from ..errors import ParameterError
from ..layout import Layout
from ..params import Validated, param
from ..signals import Hold
from ..timing import tick_count
from .base import control_law
from .task_law import (
    A_JOINTS,
    A_TASK,
    LAW_PARAMS,
    M_GRAVITY_TORQUE,
    M_TCP_POSITION,
    M_TCP_VELOCITY,
    M_TIME,
    TaskLaw,
    kernel_for,
    offset_at,
    offset_terms,
    task_output_layout,
)

PROFILE_PARAMS = Layout.declare(
    ("period_s", (), "T"),
    ("hold_gravity", (), "1: a held joint's duty gives g_j(q_m)"),
    ("plays", ("n",), "1: the joint plays its profile, 0: it is held"),
    ("hold_duty_per_torque", ("n",), "R / (n_r k_t U): duty per joint torque (1/(N*m))"),
    ("duty", ("samples", "n"), "row k: every joint's duty from t = k T (1)"),
    name="task-space voltage profile parameters")
#: recorded beside the duties, not used; also what lets TaskLaw size the output by
#: ``task`` (requests.md: a layout must use every dimension it is sized by)
INTERNAL_SIGNALS = (("environment_force_N", ("task",),
                     "the planes' force at x_m (N), recorded, not used"),)
_PP = PROFILE_PARAMS.sized(n=1, samples=1)
_PR_T = LAW_PARAMS + _PP.offset("period_s")
_PR_HOLD = LAW_PARAMS + _PP.offset("hold_gravity")
_PR_PLAYS = LAW_PARAMS + _PP.offset("plays")  # the scalars before it are fixed: a constant
# the sized fields as polynomials in n and task (task_law.offset_terms; ``duty`` is last,
# so the table's length moves no offset)
P_GAIN = offset_terms(PROFILE_PARAMS, "hold_duty_per_torque", base=LAW_PARAMS)
P_DUTY = offset_terms(PROFILE_PARAMS, "duty", base=LAW_PARAMS)
O_ENV = offset_terms(task_output_layout(INTERNAL_SIGNALS), "environment_force_N")


@nb.njit(cache=True, inline="always")
def _profile(p, s, env, meas, out, n, task):
    """One tick on ``n`` joints and ``task`` axes (the module's docstring)."""
    at_gain = offset_at(P_GAIN, n, task, 0)
    at_duty = offset_at(P_DUTY, n, task, 0)
    samples = (p.size - at_duty) // n
    k = int(meas[offset_at(M_TIME, n, task, 0)] / p[_PR_T] + 0.5)
    if k >= samples:
        k = samples - 1
    planes_force_at(env, meas, offset_at(M_TCP_POSITION, n, task, 0), meas,
                    offset_at(M_TCP_VELOCITY, n, task, 0), out, offset_at(O_ENV, n, task, 0),
                    task)
    at_g = offset_at(M_GRAVITY_TORQUE, n, task, 0)
    for j in range(n):
        if p[_PR_PLAYS + j] > 0.0:
            out[j] = p[at_duty + k * n + j]
        else:
            out[j] = p[_PR_HOLD] * p[at_gain + j] * meas[at_g + j]


@control_law
def _profile_kernel(p, s, env, meas, out):
    """:func:`_profile` with ``n`` and ``task`` from the address header."""
    _profile(p, s, env, meas, out, int(p[A_JOINTS]), int(p[A_TASK]))


@control_law
def _profile_kernel_one_joint(p, s, env, meas, out):
    """:func:`_profile` on one joint and one axis (:func:`.task_law.kernel_for`): the
    offsets fold and the table's row needs no division (bench/bench_exact_n1.py)."""
    _profile(p, s, env, meas, out, 1, 1)


@dataclass(frozen=True)
class TaskVoltageProfileParams(Validated):
    """``profile``: one duty signal (every joint plays it) or one per joint; ``joint``:
    None (every joint plays) or the one joint that plays while the rest are held."""

    profile: Any = Hold(0.0)
    duration: float = param("s", "length of the table", gt=0.0, default=10.0)
    joint: int | None = param("1", "the one joint that plays; None: every joint", ge=0,
                              integer=True, optional=True, default=None)
    hold_gravity: bool = True

    def _check(self) -> None:
        profiles = self.profile if isinstance(self.profile, list | tuple) else (self.profile,)
        if not profiles or not all(hasattr(prof, "value") for prof in profiles):
            raise ParameterError("controller.profile must be a signal table (type = ...) or a "
                                 "list of them, one per joint")

    def profiles(self, n: int) -> tuple:
        if not isinstance(self.profile, list | tuple):
            return (self.profile,) * n
        if len(self.profile) != n:
            raise ParameterError(f"controller.profile has {len(self.profile)} signals: the "
                                 f"device has {n} joints (give one, or one per joint)")
        return tuple(self.profile)


class TaskVoltageProfile(TaskLaw):
    """Plays a duty profile per joint, the others held (the module's docstring)."""

    name = "voltage-profile"
    family = "excitation"
    Params = TaskVoltageProfileParams
    internal_signals = INTERNAL_SIGNALS

    def pack(self) -> np.ndarray:
        d, prm, T, n = self.device, self.params, self.period, self.device.dof
        if prm.joint is not None and prm.joint >= n:
            raise ParameterError(f"controller.joint = {prm.joint} is not allowed: the device "
                                 f"has joints 0 to {n - 1}")
        samples = tick_count(prm.duration, T, name="controller.duration") + 1
        t = np.arange(samples) * T
        table = np.stack([prof.value(t) for prof in prm.profiles(n)], axis=1)
        plays = np.ones(n) if prm.joint is None else (np.arange(n) == prm.joint) * 1.0
        gain = [j.motor.resistance / (j.torque_per_current * j.amplifier.supply_voltage)
                for j in d.joints]
        layout = PROFILE_PARAMS.sized(n=n, samples=samples)
        return layout.pack(
            period_s=T, hold_gravity=float(prm.hold_gravity), plays=plays,
            hold_duty_per_torque=gain, duty=table)

    def initial_state(self) -> np.ndarray:
        return np.zeros(1)

    @property
    def kernel(self):
        return kernel_for(self.device, _profile_kernel, _profile_kernel_one_joint)


