"""The PHANToM Premium 1.5: base yaw, and a shoulder and elbow driven through a parallelogram.

Model: M. C. Cavusoglu, D. Feygin and F. Tendick, "A critical study of the
mechanical and electrical properties of the PHANToM haptic interface and
improvements for high performance control", *Presence* 11(6), 2002, appendix
(and the UC Berkeley memo of 2001 it draws on), as transcribed in the public
repository mahilab/Phantom (``matlab/cavusoglu.m``; the ``step_dynamics_cavusoglu``
function of ``cpp/src/PhantomModel.cpp``): their bodies, masses, inertias,
lengths and joint angles.

**Frame** (Cavusoglu's): ``y`` up; ``z`` horizontal, from the base toward the
user (the upper arm points along ``+z`` at ``q = 0``); ``x = y cross z``. The
origin is the TCP at ``q = 0``; the shoulder (where the yaw axis meets the
shoulder axis) lies at ``(0, l2, -l1)``.

**Joints** (rad): ``q1`` the base yaw about ``+y``; ``q2`` the upper arm's
elevation above the horizontal; ``q3`` the forearm's angle from the downward
vertical, an *absolute* angle, which the parallelogram makes the drive's own
(``q3`` is not measured from the upper arm). At ``q = 0`` the upper arm is
horizontal and the forearm vertical. With ``r = l1 cos q2 + l2 sin q3``:

.. math::

    x = r \\sin q_1, \\qquad y = l_2 - l_2 \\cos q_3 + l_1 \\sin q_2, \\qquad
    z = -l_1 + r \\cos q_1

**Bodies** (Cavusoglu's names): ``a`` the forearm (COM at ``l2/2`` from the
elbow, turning with ``q3``); ``c`` the parallelogram's link parallel to the
upper arm (COM at ``l1/2`` along it from the end of the crank of length ``l3``
that turns with ``q3``; it turns with ``q2``); ``be`` the upper arm with its
drive sector (COM at ``l5`` along the upper arm, turning with ``q2``); ``df``
the crank with its drive sector (COM at ``l6`` opposite the forearm's
direction, turning with ``q3``); the base (``Ibaseyy``, turning with ``q1``).
Each body's orientation depends on ``q2`` or ``q3`` alone: that is what the
parallelogram does.

**Mass matrix** (Cavusoglu et al., appendix; ``M12 = M13 = 0``)::

    M11 = a0 + a2 cos 2q2 + a3 cos 2q3 + k cos q2 sin q3
    M22 = Ibexx + Icxx + l1^2 ma + l1^2 mc / 4
    M23 = M32 = -(k/2) sin(q2 - q3)
    M33 = Iaxx + Idfxx + l2^2 ma / 4 + l3^2 mc

    a0 = (4 Iayy + 4 Iazz + 8 Ibaseyy + 4 Ibeyy + 4 Ibezz + 4 Icyy + 4 Iczz
          + 4 Idfyy + 4 Idfzz + 4 l1^2 ma + l2^2 ma + l1^2 mc + 4 l3^2 mc) / 8
    a2 = (4 Ibeyy - 4 Ibezz + 4 Icyy - 4 Iczz + l1^2 (4 ma + mc)) / 8
    a3 = (4 Iayy - 4 Iazz + 4 Idfyy - 4 Idfzz - l2^2 ma - 4 l3^2 mc) / 8
    k  = l1 (l2 ma + l3 mc)

**Coriolis and centrifugal torques** ``c = C(q, qd) qd``, derived here from the
Christoffel symbols ``c_i = sum_jk Gamma_ijk qd_j qd_k``,
``Gamma_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2``, of the ``M`` above
(``M`` does not depend on ``q1``)::

    d2 = dM11/dq2 = -2 a2 sin 2q2 - k sin q2 sin q3
    d3 = dM11/dq3 = -2 a3 sin 2q3 + k cos q2 cos q3
    c1 = qd1 (d2 qd2 + d3 qd3)
    c2 = -(d2/2) qd1^2 + (k/2) cos(q2 - q3) qd3^2
    c3 = -(d3/2) qd1^2 - (k/2) cos(q2 - q3) qd2^2

**Gravity** (the torques that hold the posture; ``g`` is gravity's acceleration)::

    g1 = 0
    g2 = g (l1 ma + l5 mbe + l1 mc / 2) cos q2
    g3 = g (l2 ma / 2 + l3 mc - l6 mdf) sin q3

the gradient of the potential ``g (ma y_a + mc y_c + mbe y_be + mdf y_df)`` of the
bodies' COM heights ``y_a = l1 sin q2 - (l2/2) cos q3``,
``y_c = (l1/2) sin q2 - l3 cos q3``, ``y_be = l5 sin q2``, ``y_df = l6 cos q3``
(relative to the shoulder).

**Checks and departures.**

* ``M`` is the exact kinetic energy of those bodies if the inertias of ``a``
  and ``c`` are about their COMs and those of ``be`` and ``df`` are about the
  shoulder point (their COM offsets ``l5``, ``l6`` appear in ``g`` but in no
  term of ``M``: tests/test_phantom_model.py rebuilds the bodies so in
  pinocchio and matches ``M`` to round-off). Read so, the published ``be`` and
  ``df`` tensors break the triangle inequality (``Ibexx = 11.09e-4 > Ibeyy +
  Ibezz = 10.65e-4``; ``Idfxx = 7.11e-4 > 6.875e-4``), so they are not the
  inertias of rigid bodies about any point; ``M`` is nonetheless positive
  definite over the whole range of joints. We keep the published figures.
* ``c``: the transcription's ``C32 = +(k/2) cos(q2 - q3) qd2`` has the wrong
  sign for its own ``M`` (``Mdot - 2C`` is then not skew-symmetric); ``c`` above
  is derived from ``M`` and is checked against pinocchio and against the
  Christoffel symbols of ``M`` computed numerically. Its other entries agree.
* ``g``: taken as published; it is the gradient of the potential above
  (checked). ``gravity`` defaults to the conventional 9.80665 m/s^2 (the
  transcription uses 9.81).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..layout import Layout
from ..params import Validated, param
from .base import Mechanism, MechanismKernels

#: the packed parameters (:meth:`PhantomPremium15.parameters`), the dataclass's fields
#: with their units in the names; the kernels' offsets come from it
PARAMETERS = Layout.declare(
    ("mass_a_kg", (), "body a, the forearm"),
    ("mass_c_kg", (), "body c, the parallelogram link"),
    ("mass_be_kg", (), "body be, the upper arm with its sector"),
    ("mass_df_kg", (), "body df, the crank with its sector"),
    *((f"inertia_{body}_{axis}_kg_m2", (), f"body {body} about its {where}, {axis[0]}")
      for body, where in (("a", "COM"), ("c", "COM"), ("be", "shoulder"), ("df", "shoulder"))
      for axis in ("xx", "yy", "zz")),
    ("inertia_base_yy_kg_m2", (), "the base about the yaw axis y"),
    ("l1_m", (), "upper arm: shoulder to elbow"),
    ("l2_m", (), "forearm: elbow to TCP"),
    ("l3_m", (), "the parallelogram's crank"),
    ("l5_m", (), "COM of body be along the upper arm"),
    ("l6_m", (), "COM of body df from the shoulder"),
    ("gravity_m_per_s2", (), "gravity's acceleration, along -y"),
    name="PHANToM Premium 1.5 parameters")
_PARAMS = PARAMETERS.sized()
#: each packed field's dataclass field: its name less its unit
_FIELD_OF = {name: next(name.removesuffix(unit) for unit in ("_kg_m2", "_m_per_s2", "_kg", "_m")
                        if name.endswith(unit))
             for name in _PARAMS.names}
_AT = {field: _PARAMS.offset(name) for name, field in _FIELD_OF.items()}
# module-level ints: numba reads them as compile-time constants
_MA, _MC, _MBE, _MDF = _AT["mass_a"], _AT["mass_c"], _AT["mass_be"], _AT["mass_df"]
_IAXX, _IAYY, _IAZZ = _AT["inertia_a_xx"], _AT["inertia_a_yy"], _AT["inertia_a_zz"]
_ICXX, _ICYY, _ICZZ = _AT["inertia_c_xx"], _AT["inertia_c_yy"], _AT["inertia_c_zz"]
_IBEXX, _IBEYY, _IBEZZ = _AT["inertia_be_xx"], _AT["inertia_be_yy"], _AT["inertia_be_zz"]
_IDFXX, _IDFYY, _IDFZZ = _AT["inertia_df_xx"], _AT["inertia_df_yy"], _AT["inertia_df_zz"]
_IBASE = _AT["inertia_base_yy"]
_L1, _L2, _L3, _L5, _L6 = _AT["l1"], _AT["l2"], _AT["l3"], _AT["l5"], _AT["l6"]
_G = _AT["gravity"]


@dataclass(frozen=True)
class PhantomPremium15(Validated, Mechanism):
    """Cavusoglu et al.'s PHANToM Premium 1.5 (see the module's docstring), SI units.

    Defaults: Cavusoglu et al. (2002), their table of bodies and lengths as
    transcribed in mahilab/Phantom ``matlab/cavusoglu.m`` (inertias given there
    in 1e-4 kg*m^2).
    """

    mass_a: float = param("kg", "mass of body a, the forearm", gt=0.0, default=0.0202)
    mass_c: float = param("kg", "mass of body c, the parallelogram link", gt=0.0, default=0.0249)
    mass_be: float = param("kg", "mass of body be, upper arm with its sector", gt=0.0,
                           default=0.2359)
    mass_df: float = param("kg", "mass of body df, crank with its sector", gt=0.0,
                           default=0.1906)
    inertia_a_xx: float = param("kg*m^2", "body a about its COM, x (the joint axes' direction)",
                                ge=0.0, default=0.4864e-4)
    inertia_a_yy: float = param("kg*m^2", "body a about its COM, y (its long axis at q3 = 0)",
                                ge=0.0, default=0.001843e-4)
    inertia_a_zz: float = param("kg*m^2", "body a about its COM, z", ge=0.0, default=0.4864e-4)
    inertia_c_xx: float = param("kg*m^2", "body c about its COM, x", ge=0.0, default=0.959e-4)
    inertia_c_yy: float = param("kg*m^2", "body c about its COM, y", ge=0.0, default=0.959e-4)
    inertia_c_zz: float = param("kg*m^2", "body c about its COM, z (its long axis at q2 = 0)",
                                ge=0.0, default=0.0051e-4)
    inertia_be_xx: float = param("kg*m^2", "body be about the shoulder, x (the shoulder axis)",
                                 ge=0.0, default=11.09e-4)
    inertia_be_yy: float = param("kg*m^2", "body be about the shoulder, y", ge=0.0,
                                 default=10.06e-4)
    inertia_be_zz: float = param("kg*m^2", "body be about the shoulder, z (along it at q2 = 0)",
                                 ge=0.0, default=0.591e-4)
    inertia_df_xx: float = param("kg*m^2", "body df about the shoulder, x (the shoulder axis)",
                                 ge=0.0, default=7.11e-4)
    inertia_df_yy: float = param("kg*m^2", "body df about the shoulder, y (along it at q3 = 0)",
                                 ge=0.0, default=0.629e-4)
    inertia_df_zz: float = param("kg*m^2", "body df about the shoulder, z", ge=0.0,
                                 default=6.246e-4)
    inertia_base_yy: float = param("kg*m^2", "the base about the yaw axis y", ge=0.0,
                                   default=11.87e-4)
    l1: float = param("m", "upper arm: shoulder to elbow", gt=0.0, default=0.215)
    l2: float = param("m", "forearm: elbow to TCP", gt=0.0, default=0.170)
    l3: float = param("m", "the parallelogram's crank", gt=0.0, default=0.0325)
    l5: float = param("m", "COM of body be along the upper arm (negative: behind the shoulder)",
                      default=-0.0368)
    l6: float = param("m", "COM of body df from the shoulder, opposite the forearm",
                      default=0.0527)
    gravity: float = param("m/s^2", "gravity's acceleration, along -y", ge=0.0, default=9.80665)

    dof = 3
    task_dim = 3
    joint_units = ("rad", "rad", "rad")

    def parameters(self) -> np.ndarray:
        p = _PARAMS.pack(**{name: getattr(self, field) for name, field in _FIELD_OF.items()})
        p.setflags(write=False)
        return p

    @property
    def kernels(self) -> MechanismKernels:
        return KERNELS


# -- compiled formulas (module level, cached on disk) ---------------------------------
@nb.njit(cache=True)
def forward_kinematics(p, q, x):
    """TCP position in Cavusoglu's frame (m); see the module's docstring."""
    l1, l2 = p[_L1], p[_L2]
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    r = l1 * math.cos(q[1]) + l2 * math.sin(q[2])
    x[0] = r * s1
    x[1] = l2 - l2 * math.cos(q[2]) + l1 * math.sin(q[1])
    x[2] = -l1 + r * c1


@nb.njit(cache=True)
def jacobian(p, q, J):
    """``J = dx/dq`` of :func:`forward_kinematics`, analytic (m/rad)."""
    l1, l2 = p[_L1], p[_L2]
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s2, c2 = math.sin(q[1]), math.cos(q[1])
    s3, c3 = math.sin(q[2]), math.cos(q[2])
    r = l1 * c2 + l2 * s3
    J[0, 0] = r * c1
    J[0, 1] = -l1 * s2 * s1
    J[0, 2] = l2 * c3 * s1
    J[1, 0] = 0.0
    J[1, 1] = l1 * c2
    J[1, 2] = l2 * s3
    J[2, 0] = -r * s1
    J[2, 1] = -l1 * s2 * c1
    J[2, 2] = l2 * c3 * c1


@nb.njit(cache=True, inline="always")
def _yaw_coefficients(p):
    """``a0, a2, a3, k`` of ``M11`` (kg*m^2); see the module's docstring."""
    ma, mc = p[_MA], p[_MC]
    l1, l2, l3 = p[_L1], p[_L2], p[_L3]
    a0 = (4.0 * p[_IAYY] + 4.0 * p[_IAZZ] + 8.0 * p[_IBASE] + 4.0 * p[_IBEYY]
          + 4.0 * p[_IBEZZ] + 4.0 * p[_ICYY] + 4.0 * p[_ICZZ] + 4.0 * p[_IDFYY]
          + 4.0 * p[_IDFZZ] + 4.0 * l1 * l1 * ma + l2 * l2 * ma + l1 * l1 * mc
          + 4.0 * l3 * l3 * mc) / 8.0
    a2 = (4.0 * p[_IBEYY] - 4.0 * p[_IBEZZ] + 4.0 * p[_ICYY] - 4.0 * p[_ICZZ]
          + l1 * l1 * (4.0 * ma + mc)) / 8.0
    a3 = (4.0 * p[_IAYY] - 4.0 * p[_IAZZ] + 4.0 * p[_IDFYY] - 4.0 * p[_IDFZZ]
          - l2 * l2 * ma - 4.0 * l3 * l3 * mc) / 8.0
    k = l1 * (l2 * ma + l3 * mc)
    return a0, a2, a3, k


@nb.njit(cache=True)
def mass_matrix(p, q, M):
    """The links' ``M(q)`` (kg*m^2), Cavusoglu et al.'s closed form."""
    a0, a2, a3, k = _yaw_coefficients(p)
    ma, mc = p[_MA], p[_MC]
    l1, l2, l3 = p[_L1], p[_L2], p[_L3]
    q2, q3 = q[1], q[2]
    M[0, 0] = a0 + a2 * math.cos(2.0 * q2) + a3 * math.cos(2.0 * q3) + (
        k * math.cos(q2) * math.sin(q3))
    M[0, 1] = 0.0
    M[0, 2] = 0.0
    M[1, 0] = 0.0
    M[2, 0] = 0.0
    M[1, 1] = p[_IBEXX] + p[_ICXX] + l1 * l1 * ma + 0.25 * l1 * l1 * mc
    M[1, 2] = -0.5 * k * math.sin(q2 - q3)
    M[2, 1] = M[1, 2]
    M[2, 2] = p[_IAXX] + p[_IDFXX] + 0.25 * l2 * l2 * ma + l3 * l3 * mc


@nb.njit(cache=True)
def bias_torque(p, q, qd, c):
    """``c = C(q, qd) qd`` (N*m), from the Christoffel symbols of :func:`mass_matrix`."""
    _a0, a2, a3, k = _yaw_coefficients(p)
    s2, c2 = math.sin(q[1]), math.cos(q[1])
    s3, c3 = math.sin(q[2]), math.cos(q[2])
    d2 = -2.0 * a2 * math.sin(2.0 * q[1]) - k * s2 * s3  # dM11/dq2
    d3 = -2.0 * a3 * math.sin(2.0 * q[2]) + k * c2 * c3  # dM11/dq3
    h = 0.5 * k * math.cos(q[1] - q[2])  # dM23/dq3 = -dM23/dq2
    w1, w2, w3 = qd[0], qd[1], qd[2]
    c[0] = w1 * (d2 * w2 + d3 * w3)
    c[1] = -0.5 * d2 * w1 * w1 + h * w3 * w3
    c[2] = -0.5 * d3 * w1 * w1 - h * w2 * w2


@nb.njit(cache=True)
def gravity_torque(p, q, g):
    """The joint torques that hold ``q`` still (N*m), Cavusoglu et al.'s ``N``."""
    ma, mc = p[_MA], p[_MC]
    g[0] = 0.0
    g[1] = p[_G] * (p[_L1] * ma + p[_L5] * p[_MBE] + 0.5 * p[_L1] * mc) * math.cos(q[1])
    g[2] = p[_G] * (0.5 * p[_L2] * ma + p[_L3] * mc - p[_L6] * p[_MDF]) * math.sin(q[2])


@nb.njit(cache=True)
def dynamics(p, q, qd, M, c, g):
    """:func:`mass_matrix`, :func:`bias_torque` and :func:`gravity_torque` in one call
    (the engine's fused kernel, :class:`hapticlab.mechanism.base.MechanismKernels`):
    the same formulas, the four sines and cosines of ``q2`` and ``q3`` shared, the
    double and difference angles from them (``cos 2a = c^2 - s^2``, ``sin 2a = 2 s c``,
    ``sin(a - b) = s_a c_b - c_a s_b``, ``cos(a - b) = c_a c_b + s_a s_b``): equal to
    the three kernels to round-off (tests/test_phantom_model.py)."""
    a0, a2, a3, k = _yaw_coefficients(p)
    ma, mc = p[_MA], p[_MC]
    l1, l2, l3 = p[_L1], p[_L2], p[_L3]
    s2, c2 = math.sin(q[1]), math.cos(q[1])
    s3, c3 = math.sin(q[2]), math.cos(q[2])
    sin_23 = s2 * c3 - c2 * s3  # sin(q2 - q3)
    cos_23 = c2 * c3 + s2 * s3  # cos(q2 - q3)
    M[0, 0] = a0 + a2 * (c2 * c2 - s2 * s2) + a3 * (c3 * c3 - s3 * s3) + k * c2 * s3
    M[0, 1] = 0.0
    M[0, 2] = 0.0
    M[1, 0] = 0.0
    M[2, 0] = 0.0
    M[1, 1] = p[_IBEXX] + p[_ICXX] + l1 * l1 * ma + 0.25 * l1 * l1 * mc
    M[1, 2] = -0.5 * k * sin_23
    M[2, 1] = M[1, 2]
    M[2, 2] = p[_IAXX] + p[_IDFXX] + 0.25 * l2 * l2 * ma + l3 * l3 * mc
    d2 = -4.0 * a2 * s2 * c2 - k * s2 * s3  # dM11/dq2
    d3 = -4.0 * a3 * s3 * c3 + k * c2 * c3  # dM11/dq3
    h = 0.5 * k * cos_23
    w1, w2, w3 = qd[0], qd[1], qd[2]
    c[0] = w1 * (d2 * w2 + d3 * w3)
    c[1] = -0.5 * d2 * w1 * w1 + h * w3 * w3
    c[2] = -0.5 * d3 * w1 * w1 - h * w2 * w2
    g[0] = 0.0
    g[1] = p[_G] * (l1 * ma + p[_L5] * p[_MBE] + 0.5 * l1 * mc) * c2
    g[2] = p[_G] * (0.5 * l2 * ma + l3 * mc - p[_L6] * p[_MDF]) * s3


@nb.njit(cache=True)
def kinematics(p, q, x, J, g):
    """:func:`forward_kinematics`, :func:`jacobian` and :func:`gravity_torque` in one call
    (:class:`hapticlab.mechanism.base.MechanismKernels`' ``kinematics``): the same
    formulas in the same order, the six sines and cosines of ``q`` computed once rather
    than twelve times, so equal to the three kernels to the bit
    (tests/test_kinematics_kernel.py). Measured (a tick's true ``f, J`` and measured ``f,
    J, g``, called through their addresses; load ~5 on 2 cores): 0.196 us a tick as the
    three kernels, 0.086 us as this one twice."""
    l1, l2 = p[_L1], p[_L2]
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s2, c2 = math.sin(q[1]), math.cos(q[1])
    s3, c3 = math.sin(q[2]), math.cos(q[2])
    r = l1 * c2 + l2 * s3
    x[0] = r * s1
    x[1] = l2 - l2 * c3 + l1 * s2
    x[2] = -l1 + r * c1
    J[0, 0] = r * c1
    J[0, 1] = -l1 * s2 * s1
    J[0, 2] = l2 * c3 * s1
    J[1, 0] = 0.0
    J[1, 1] = l1 * c2
    J[1, 2] = l2 * s3
    J[2, 0] = -r * s1
    J[2, 1] = -l1 * s2 * c1
    J[2, 2] = l2 * c3 * c1
    ma, mc = p[_MA], p[_MC]
    g[0] = 0.0
    g[1] = p[_G] * (p[_L1] * ma + p[_L5] * p[_MBE] + 0.5 * p[_L1] * mc) * c2
    g[2] = p[_G] * (0.5 * p[_L2] * ma + p[_L3] * mc - p[_L6] * p[_MDF]) * s3


KERNELS = MechanismKernels(
    forward_kinematics=forward_kinematics,
    jacobian=jacobian,
    mass_matrix=mass_matrix,
    bias_torque=bias_torque,
    gravity_torque=gravity_torque,
    dynamics=dynamics,
    kinematics=kinematics,
)
