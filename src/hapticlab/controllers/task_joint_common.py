"""What the per-joint task-space laws share: their address header, per-joint parameters.

The n-joint laws of :mod:`.task_robust_laws` and :mod:`.task_voltage_profile` are
compiled once for every device, so the offsets that depend on the joint count ``n``
and the task axes ``task`` (those of :data:`~.task_law.TASK_MEASUREMENT`, of the
law's output, of a plane's row) cannot be module constants. They are packed at the
head of the law's parameters, :data:`HEADER`, read from the sized layouts when the
law is made: MuJoCo's address arrays (``mjModel.jnt_qposadr``). Everything a law
keeps per joint is one fixed-size record a joint (the law's ``JOINT`` layout), so
each record's fields are module constants and joint ``j``'s starts at
``table + j * stride``.

:func:`planes_force_into` is the force of the task-space planes
(:mod:`hapticlab.environment.plane`) in numba, an inline copy until helper ntick's
kernel of that name lands in :mod:`hapticlab.environment.plane`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..environment.plane import PLANE_ROW
from ..errors import ParameterError
from ..layout import Layout
from ..params import check_number
from .task_law import TASK_MEASUREMENT

#: the addresses every per-joint law reads first (offsets as floats)
HEADER = Layout.declare(
    ("dof", (), "n, the joints"),
    ("task_dim", (), "the task axes"),
    ("at_time", (), "offset of time in the measurement"),
    ("at_joint_position", (), "offset of joint_position_rad"),
    ("at_joint_velocity", (), "offset of joint_velocity_rad_per_s"),
    ("at_current", (), "offset of current_A"),
    ("at_force", (), "offset of force_N"),
    ("at_tcp_position", (), "offset of tcp_position_m"),
    ("at_tcp_velocity", (), "offset of tcp_velocity_m_per_s"),
    ("at_jacobian", (), "offset of jacobian (task x n, row-major)"),
    ("at_gravity", (), "offset of gravity_torque_N_m"),
    ("at_plane_position", (), "offset of position_m in a plane's row (normal at 0)"),
    ("at_plane_stiffness", (), "offset of stiffness_N_per_m in a plane's row"),
    ("at_plane_damping", (), "offset of damping_N_s_per_m in a plane's row"),
    name="per-joint law header")
_H = HEADER.sized()
H_DOF = _H.offset("dof")
H_TASK = _H.offset("task_dim")
H_TIME = _H.offset("at_time")
H_Q = _H.offset("at_joint_position")
H_QD = _H.offset("at_joint_velocity")
H_I = _H.offset("at_current")
H_F = _H.offset("at_force")
H_X = _H.offset("at_tcp_position")
H_V = _H.offset("at_tcp_velocity")
H_J = _H.offset("at_jacobian")
H_G = _H.offset("at_gravity")
H_PLANE_POS = _H.offset("at_plane_position")
H_PLANE_K = _H.offset("at_plane_stiffness")
H_PLANE_B = _H.offset("at_plane_damping")
HEADER_SIZE = _H.size

_MEAS_FIELDS = (("at_time", "time"), ("at_joint_position", "joint_position_rad"),
                ("at_joint_velocity", "joint_velocity_rad_per_s"), ("at_current", "current_A"),
                ("at_force", "force_N"), ("at_tcp_position", "tcp_position_m"),
                ("at_tcp_velocity", "tcp_velocity_m_per_s"), ("at_jacobian", "jacobian"),
                ("at_gravity", "gravity_torque_N_m"))


def pack_header(device) -> np.ndarray:
    """The :data:`HEADER` of a law on ``device``: its sizes and the offsets of the
    measurement's fields and of a plane row's, from their declared layouts."""
    meas = TASK_MEASUREMENT.sized(n=device.dof, task=device.task_dim)
    plane = PLANE_ROW.sized(task=device.task_dim)
    if plane.offset("normal") != 0:  # the kernel reads the normal at the row's start
        raise AssertionError("PLANE_ROW must begin with the normal")
    values = {at: meas.offset(name) for at, name in _MEAS_FIELDS}
    return _H.pack(dof=device.dof, task_dim=device.task_dim,
                   at_plane_position=plane.offset("position_m"),
                   at_plane_stiffness=plane.offset("stiffness_N_per_m"),
                   at_plane_damping=plane.offset("damping_N_s_per_m"), **values)


@nb.njit(cache=True, inline="always")
def planes_force_into(p, env, meas, f):
    """``f[:] =`` the sum over the planes of ``n max(0, k d - b n.v)`` where ``d = p_w -
    n.x > 0`` (:mod:`hapticlab.environment.plane`), at the measured TCP ``x_m``, ``v_m``;
    ``p`` a law's parameters, whose :data:`HEADER` gives the offsets."""
    task = int(p[H_TASK])
    ax = int(p[H_X])
    av = int(p[H_V])
    o_pos = int(p[H_PLANE_POS])
    o_k = int(p[H_PLANE_K])
    o_b = int(p[H_PLANE_B])
    for a in range(task):
        f[a] = 0.0
    for r in range(env.shape[0]):
        nx = 0.0
        nv = 0.0
        for a in range(task):
            nx += env[r, a] * meas[ax + a]
            nv += env[r, a] * meas[av + a]
        d = env[r, o_pos] - nx
        if d > 0.0:
            level = env[r, o_k] * d - env[r, o_b] * nv
            if level > 0.0:
                for a in range(task):
                    f[a] += env[r, a] * level


@nb.njit(cache=True, inline="always")
def joint_torque_of(p, meas, force, j):
    """``(J(q_m)^T F)_j``: joint ``j``'s torque for the task-space force ``force``."""
    n = int(p[H_DOF])
    task = int(p[H_TASK])
    aj = int(p[H_J])
    tau = 0.0
    for a in range(task):
        tau += meas[aj + a * n + j] * force[a]
    return tau


@nb.njit(cache=True, inline="always")
def joint_torque_of_measured_force(p, meas, j):
    """``(J(q_m)^T F_s)_j``, ``F_s`` the F/T sensor's reading in the measurement."""
    n = int(p[H_DOF])
    task = int(p[H_TASK])
    aj = int(p[H_J])
    af = int(p[H_F])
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
    values = value if isinstance(value, list | tuple) else (value,)
    if isinstance(value, list | tuple) and not value:
        raise ParameterError(f"controller.{name} = [] is not allowed: give one number or one "
                             "per joint")
    for j, v in enumerate(values):
        where = f"{name}[{j}]" if isinstance(value, list | tuple) else name
        check_number(where, v, meta)


def filter_coefficient(cutoff: float, period: float) -> float:
    """``a = exp(-w_c T)`` of a first-order low-pass sampled at ``T`` (0: none, a = 0)."""
    return math.exp(-cutoff * period) if cutoff > 0 else 0.0
