"""What the per-joint task-space laws share: joint torques from the measurement, the
planes' force at the measured TCP, per-joint parameters.

The n-joint laws of :mod:`.task_robust_laws` are compiled once for every device: they
read ``n``, ``task`` and where each measurement field begins from the address header
that :class:`~.task_law.TaskLaw` puts first in their parameters
(:data:`~.task_law.TASK_ADDRESS`); what they keep per joint is one fixed-size record a
joint (each law's ``*_JOINT`` layout), so each record's fields are module constants and
joint ``j``'s record starts at ``table + j * stride``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..environment.plane import planes_force_into
from ..errors import ParameterError
from ..params import check_number
from .task_law import A_FORCE, A_JACOBIAN, A_JOINTS, A_TASK, A_TCP_POSITION, A_TCP_VELOCITY


@nb.njit(cache=True, inline="always")
def planes_force_at_measurement(p, env, meas, f):
    """``f[:] =`` the planes' force (:func:`hapticlab.environment.plane.planes_force_into`)
    at the measured TCP ``x_m``, ``v_m``."""
    task = int(p[A_TASK])
    x0 = int(p[A_TCP_POSITION])
    v0 = int(p[A_TCP_VELOCITY])
    planes_force_into(env, meas[x0:x0 + task], meas[v0:v0 + task], f)


@nb.njit(cache=True, inline="always")
def joint_torque_of(p, meas, force, j):
    """``(J(q_m)^T F)_j``: joint ``j``'s torque for the task-space force ``force``."""
    n = int(p[A_JOINTS])
    task = int(p[A_TASK])
    aj = int(p[A_JACOBIAN])
    tau = 0.0
    for a in range(task):
        tau += meas[aj + a * n + j] * force[a]
    return tau


@nb.njit(cache=True, inline="always")
def joint_torque_of_measured_force(p, meas, j):
    """``(J(q_m)^T F_s)_j``, ``F_s`` the F/T sensor's reading in the measurement."""
    n = int(p[A_JOINTS])
    task = int(p[A_TASK])
    aj = int(p[A_JACOBIAN])
    af = int(p[A_FORCE])
    tau = 0.0
    for a in range(task):
        tau += meas[aj + a * n + j] * meas[af + a]
    return tau


def per_joint(name: str, value, n: int, derived, meta: dict) -> np.ndarray:
    """A per-joint parameter as ``n`` floats: ``None`` takes ``derived`` (n values from the
    device), a number is every joint's, a list or tuple gives each joint's; each value
    is checked against ``meta`` (:func:`hapticlab.params.check_number`), the field
    named with its joint (``controller.nominal_inertia[1]``)."""
    if value is None:
        return np.array([float(v) for v in derived])
    if isinstance(value, list | tuple):
        if len(value) != n:
            raise ParameterError(
                f"controller.{name} = {list(value)!r} is not allowed: must be one number or "
                f"{n} numbers (one per joint)")
        return np.array([check_number(f"controller.{name}[{j}]", v, meta)
                         for j, v in enumerate(value)])
    return np.full(n, float(check_number(f"controller.{name}", value, meta)))


def check_per_joint(name: str, value, meta: dict) -> None:
    """:func:`per_joint`'s checks on the values alone (the joint count is the device's,
    checked when the law is made): for a Params' ``_check``."""
    if value is None:
        return
    if isinstance(value, list | tuple) and not value:
        raise ParameterError(f"{name} = [] is not allowed: give one number or one per joint")
    values = value if isinstance(value, list | tuple) else (value,)
    for j, v in enumerate(values):
        where = f"{name}[{j}]" if isinstance(value, list | tuple) else name
        check_number(where, v, meta)


def filter_coefficient(cutoff: float, period: float) -> float:
    """``a = exp(-w_c T)`` of a first-order low-pass sampled at ``T`` (0: none, a = 0)."""
    return math.exp(-cutoff * period) if cutoff > 0 else 0.0
