"""The Novint Falcon's delta (Stamper's three-leg parallel mechanism): kinematics and dynamics.

Geometry
--------
libnifalcon ``FalconGeometry.h``, after R. E. Stamper, *A three degree of
freedom parallel manipulator with only translational degrees of freedom*, PhD
thesis, University of Maryland, 1997, page 30: leg ``i`` has its own frame,
``u`` along the direction ``phi_i`` in the x-y plane, ``v`` at
``phi_i + 90 deg``, ``w = z``; its base is at ``(r, s)`` in ``(u, v)``. The
thigh (the arm), of length ``a``, turns by the driven angle ``theta_i``
(libnifalcon's ``theta1``) in the u-w plane, about the axis through its base
along ``v``; the shin is a parallelogram of side ``b`` whose end joints sit
``e`` (knee side) and ``d`` (platform side) off it, and the TCP is ``(c, f)``
from the platform joint. With the TCP ``x`` in the leg frame,
``p_u = cos(phi) x + sin(phi) y - r``, ``p_v = -sin(phi) x + cos(phi) y - s``,
``p_w = z``, the leg closes when (the equations that libnifalcon's
``InverseKinematic.cpp`` solves for ``theta``)::

    p_u = a cos(theta) - c + (d + e + b sin(t3)) cos(t2)
    p_v = b cos(t3) - f
    p_w = a sin(theta) + (d + e + b sin(t3)) sin(t2)

with the passive angles ``t2`` and ``t3`` of the parallelogram. Eliminating
them: ``G_i(x, theta_i) = (rho_i - (d + e))^2 + (p_v + f)^2 - b^2 = 0``,
``rho_i = |(du, dw)|``, ``du = p_u + c - a cos theta``, ``dw = p_w - a sin theta``:
the TCP lies on a torus (tube ``b`` about a circle of radius ``d + e`` round the
knee), not on the sphere of a textbook delta. So there is no three-sphere closed
form for the Falcon; we start from one (the spheres of radius ``b`` about the
knees moved by ``d + e`` along +z, intersected by trilateration, the TCP taken
on the +z side) and finish with Newton's method on ``G`` (libnifalcon's
``DirectKinematic`` also iterates).

The Jacobian follows from the implicit-function theorem on ``G(x, theta) = 0``:
``J = -A^-1 B``, ``A = dG/dx`` (3x3), ``B = dG/dtheta`` (diagonal). Singular
where ``A`` is (a parallel singularity of the delta).

**Frame.** libnifalcon's: the legs' plane x-y is the device's front face, ``z``
points from it towards the user (the TCP's ``z`` is 0.07-0.18 m). We take ``y``
as up, so gravity is ``(0, -9.80665, 0)`` m/s^2 by default (*assumed*: the leg
at 105 deg is the top one and drivers read libnifalcon's ``y`` as height;
override ``gravity_*_m_per_s2`` for a device tilted on the desk).

Dynamics: the lumped model of Codourey
--------------------------------------
The standard delta model of A. Codourey, "Dynamic modeling of parallel robots
for computed-torque control implementation", *Int. J. Robotics Research* 17(12),
1998: each arm a rigid body about its actuated joint; each forearm (here the
parallelogram: two rods and their end links) two point masses, one at each end,
its own rotational inertia neglected; the platform a point mass. Here:

* arm ``i``: mass ``m_a``, centre at ``r_a`` from its axis along the arm,
  inertia ``I_a`` about its centre (about the axis direction; :class:`PlanarLink`
  in the arm's plane);
* forearm ``i``: mass ``m_f``, the share ``sigma m_f`` at the knee (the arm's end,
  a point of the arm, ``a`` from its axis), ``(1 - sigma) m_f`` at the platform;
* the platform with its grip: ``m_p`` at the TCP. The parallelograms keep it
  parallel to the base, so it only translates: every point of it, the forearms'
  platform shares included, moves with the TCP's velocity ``xd = J qd``.

*Kinetic energy*, the knee shares turning with their arms about fixed axes::

    T = 1/2 I_theta |qd|^2 + 1/2 m_x |J qd|^2,
    I_theta = I_a + m_a r_a^2 + sigma m_f a^2,   m_x = m_p + 3 (1 - sigma) m_f

so ``M(q) = I_theta 1 + m_x J^T J``. *Lagrange's equations*: the arms give
``I_theta qdd``; the platform's kinetic energy is a function of ``xd`` alone, so by
virtual work its generalised force is ``J^T (m_x xdd)`` with
``xdd = J qdd + Jd qd``, and

.. math::

    c(q, \\dot q) = m_x J^T \\dot J \\dot q

(the Christoffel form of ``M``'s derivatives, which tests/test_delta_dynamics.py
checks). *Potential*, ``gvec`` the gravity vector, ``u_i = (cos phi_i, sin phi_i, 0)``::

    V = -sum_i (m_a r_a + sigma m_f a) gvec . (cos q_i u_i + sin q_i z) - m_x gvec . x
    g_i = dV/dq_i = -(m_a r_a + sigma m_f a) gvec . (-sin q_i u_i + cos q_i z)
                    - m_x (J^T gvec)_i

(``g``: the torques that hold the posture still).

*The velocity product* ``Jd qd`` from the closure: differentiating
``G_i(x(t), q_i(t)) = 0`` twice, ``A xdd + B qdd + h = 0`` with ``h_i`` the
Hessian of ``G_i`` in ``(x, q_i)`` on the rates, so ``Jd qd = -A^-1 h``. With
``k = 2 (rho - (d + e)) / rho`` and the leg's rates
``du' = p_u' + a sin(q_i) qd_i``, ``dw' = z' - a cos(q_i) qd_i``, ``hv' = p_v'``
(``p' = `` the TCP's velocity in the leg frame), the Hessian of
``(rho - (d + e))^2`` in ``(du, dw)`` being ``k 1 + (2 - k) n n^T``,
``n = (du, dw) / rho``::

    h_i = k a qd_i^2 (du cos q_i + dw sin q_i) + k (du'^2 + dw'^2)
          + (2 - k) ((du du' + dw dw') / rho)^2 + 2 hv'^2

Where we depart from the Falcon: its parallelogram hangs from the knee by a
short link of length ``e`` that turns with ``t2``; the knee share sits at the
knee, not at that link's end, and the end links' inertia is neglected
(Codourey's lumping). None of the Falcon's masses is published:
:func:`falcon_masses` gives the *assumed* figures and their reasons. The rotors,
reflected through the capstans, are the device's (:mod:`hapticlab.device.preset_falcon`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numba import njit

from ..errors import ParameterError
from ..layout import Layout
from ..params import Validated, param
from .base import Mechanism, MechanismKernels
from .five_bar import PlanarLink

#: the packed parameters (:meth:`FalconDelta.parameters`): the geometry as given, and the
#: lumped figures of the module's docstring; the kernels' offsets come from it
PARAMETERS = Layout.declare(
    ("a_m", (), "thigh: leg base to the knee"),
    ("b_m", (), "shin parallelogram side"),
    ("c_m", (), "platform joint to TCP, u component"),
    ("d_m", (), "shin to platform joint offset"),
    ("e_m", (), "knee to shin joint offset"),
    ("f_m", (), "platform joint to TCP, v component"),
    ("r_m", (), "origin to leg base, u component"),
    ("s_m", (), "origin to leg base, v component"),
    ("leg_angles_rad", (3,), "phi_i: each leg's direction in the x-y plane"),
    ("arm_inertia_kg_m2", (), "I_theta = I_a + m_a r_a^2 + sigma m_f a^2, about the joint"),
    ("arm_moment_kg_m", (), "m_a r_a + sigma m_f a: gravity's lever on the arm"),
    ("translating_mass_kg", (), "m_x = m_p + 3 (1 - sigma) m_f, moving with the TCP"),
    ("gravity_x_m_per_s2", (), "gravity's component along x"),
    ("gravity_y_m_per_s2", (), "gravity's component along y"),
    ("gravity_z_m_per_s2", (), "gravity's component along z"),
    name="Falcon delta parameters")
_PARAMS = PARAMETERS.sized()
# module-level ints: numba reads them as compile-time constants
_A = _PARAMS.offset("a_m")
_B = _PARAMS.offset("b_m")
_C = _PARAMS.offset("c_m")
_D = _PARAMS.offset("d_m")
_E = _PARAMS.offset("e_m")
_F = _PARAMS.offset("f_m")
_R = _PARAMS.offset("r_m")
_S = _PARAMS.offset("s_m")
_LEG0 = _PARAMS.offset("leg_angles_rad")
_I_ARM = _PARAMS.offset("arm_inertia_kg_m2")
_ARM_MOMENT = _PARAMS.offset("arm_moment_kg_m")
_M_X = _PARAMS.offset("translating_mass_kg")
_GX = _PARAMS.offset("gravity_x_m_per_s2")
_GY = _PARAMS.offset("gravity_y_m_per_s2")
_GZ = _PARAMS.offset("gravity_z_m_per_s2")
#: Newton's iterations at most; the step (m) that ends them (the next would be ~1e-26 m,
#: Newton converging quadratically); the residual (m^2, 1e-14 of b^2) above which no
#: assembly was found
_MAX_NEWTON = 30
_LAST_STEP_M = 1e-13
_CLOSED_M2 = 1e-16

# -- kernels -----------------------------------------------------------------------------------
# They allocate nothing (the engine calls ``dynamics`` four times a sub-step): every
# vector and 3x3 matrix inside is a tuple of floats (``A`` and ``J`` three row tuples),
# and each is compiled without numba's reference counting (``_nrt=False``, as the
# plant's period is), so that an allocation in them is a compile error, not a cost.
_kernel = njit(cache=True, _nrt=False)


@_kernel
def _leg_terms(p, x0, x1, x2, i, theta):
    """For leg ``i`` at the TCP ``(x0, x1, x2)``: ``G_i``, ``dG_i/dx`` (3 values) and
    ``dG_i/dtheta_i``."""
    phi = p[_LEG0 + i]
    cp = math.cos(phi)
    sp = math.sin(phi)
    a = p[_A]
    pu = cp * x0 + sp * x1 - p[_R]
    pv = -sp * x0 + cp * x1 - p[_S]
    pw = x2
    du = pu + p[_C] - a * math.cos(theta)
    dw = pw - a * math.sin(theta)
    rho = math.sqrt(du * du + dw * dw)
    off = p[_D] + p[_E]
    k = 2.0 * (rho - off) / rho
    hv = pv + p[_F]
    g = (rho - off) ** 2 + hv * hv - p[_B] * p[_B]
    # dG/dp_u = k du, dG/dp_v = 2 hv, dG/dp_w = k dw; chained through the leg's rotation
    gx = k * du * cp - 2.0 * hv * sp
    gy = k * du * sp + 2.0 * hv * cp
    gz = k * dw
    gt = k * (du * a * math.sin(theta) - dw * a * math.cos(theta))
    return g, gx, gy, gz, gt


@_kernel
def _legs(p, x, q):
    """The three legs at the TCP ``x``: ``(G, A, t)``, ``G`` the residuals, ``A = dG/dx``
    (three rows) and ``t_i = dG_i/dtheta_i`` (``B``'s diagonal)."""
    g0, a00, a01, a02, t0 = _leg_terms(p, x[0], x[1], x[2], 0, q[0])
    g1, a10, a11, a12, t1 = _leg_terms(p, x[0], x[1], x[2], 1, q[1])
    g2, a20, a21, a22, t2 = _leg_terms(p, x[0], x[1], x[2], 2, q[2])
    return (g0, g1, g2), ((a00, a01, a02), (a10, a11, a12), (a20, a21, a22)), (t0, t1, t2)


@_kernel
def _solve3(m, b):
    """``m^-1 b`` for a 3x3 ``m`` (three row tuples) and a 3-vector ``b`` (Cramer's rule;
    it is well conditioned here)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    b0, b1, b2 = b
    det = (m00 * (m11 * m22 - m12 * m21)
           - m01 * (m10 * m22 - m12 * m20)
           + m02 * (m10 * m21 - m11 * m20))
    return ((b0 * (m11 * m22 - m12 * m21)
             - m01 * (b1 * m22 - m12 * b2)
             + m02 * (b1 * m21 - m11 * b2)) / det,
            (m00 * (b1 * m22 - m12 * b2)
             - b0 * (m10 * m22 - m12 * m20)
             + m02 * (m10 * b2 - b1 * m20)) / det,
            (m00 * (m11 * b2 - b1 * m21)
             - m01 * (m10 * b2 - b1 * m20)
             + b0 * (m10 * m21 - m11 * m20)) / det)


@_kernel
def _knee_sphere(p, q, i):
    """Leg ``i``'s sphere centre for :func:`_sphere_start`: its knee moved ``d + e`` along
    +z, in the device's frame."""
    phi = p[_LEG0 + i]
    cp = math.cos(phi)
    sp = math.sin(phi)
    u = p[_R] + p[_A] * math.cos(q[i]) - p[_C]
    v = p[_S] - p[_F]
    return cp * u - sp * v, sp * u + cp * v, p[_A] * math.sin(q[i]) + p[_D] + p[_E]


@_kernel
def _sphere_start(p, q):
    """The textbook delta's closed form: three spheres of radius ``b`` about the knees
    (moved ``d + e`` along +z) intersected by trilateration, the +z solution."""
    c0 = _knee_sphere(p, q, 0)
    c1 = _knee_sphere(p, q, 1)
    c2 = _knee_sphere(p, q, 2)
    ex0, ex1, ex2 = c1[0] - c0[0], c1[1] - c0[1], c1[2] - c0[2]
    dist = math.sqrt(ex0 ** 2 + ex1 ** 2 + ex2 ** 2)
    ex0, ex1, ex2 = ex0 / dist, ex1 / dist, ex2 / dist
    w0, w1, w2 = c2[0] - c0[0], c2[1] - c0[1], c2[2] - c0[2]
    i_ = ex0 * w0 + ex1 * w1 + ex2 * w2
    ey0, ey1, ey2 = w0 - i_ * ex0, w1 - i_ * ex1, w2 - i_ * ex2
    norm = math.sqrt(ey0 ** 2 + ey1 ** 2 + ey2 ** 2)
    ey0, ey1, ey2 = ey0 / norm, ey1 / norm, ey2 / norm
    j_ = ey0 * w0 + ey1 * w1 + ey2 * w2
    ez0, ez1, ez2 = ex1 * ey2 - ex2 * ey1, ex2 * ey0 - ex0 * ey2, ex0 * ey1 - ex1 * ey0
    if ez2 < 0.0:
        ez0, ez1, ez2 = -ez0, -ez1, -ez2
    xs = 0.5 * dist
    ys = (i_ * i_ + j_ * j_) / (2.0 * j_) - i_ * xs / j_
    zs2 = p[_B] ** 2 - xs * xs - ys * ys
    zs = math.sqrt(zs2) if zs2 > 0.0 else 0.0
    return (c0[0] + xs * ex0 + ys * ey0 + zs * ez0,
            c0[1] + xs * ex1 + ys * ey1 + zs * ez1,
            c0[2] + xs * ex2 + ys * ey2 + zs * ez2)


@_kernel
def _assemble(p, q):
    """``f(q)`` (m): the closed-form start, then Newton on ``G(x, q) = 0``; NaN if Newton
    does not converge (no assembly near the start)."""
    x = _sphere_start(p, q)
    for _ in range(_MAX_NEWTON):
        g, gp, _t = _legs(p, x, q)
        step = _solve3(gp, g)
        x = (x[0] - step[0], x[1] - step[1], x[2] - step[2])
        if max(max(max(0.0, abs(step[0])), abs(step[1])), abs(step[2])) < _LAST_STEP_M:
            break
    g, _gp, _t = _legs(p, x, q)
    worst = max(max(max(0.0, abs(g[0])), abs(g[1])), abs(g[2]))
    if not worst <= _CLOSED_M2:
        return math.nan, math.nan, math.nan
    return x


@_kernel
def forward_kinematics(p, q, x):
    """``x[:] = f(q)`` (m): :func:`_assemble`'s; NaN where the legs do not close."""
    x[0], x[1], x[2] = _assemble(p, q)


@_kernel
def _closure(p, q):
    """The loop at ``q``: ``(x, A, J)``, ``x = f(q)``, ``A = dG/dx`` and
    ``J = -A^-1 B`` (three row tuples each; NaN where the legs do not close)."""
    x = _assemble(p, q)
    _g, gp, t = _legs(p, x, q)
    # J's columns: A^-1 times B's columns, B = diag(t)
    col0 = _solve3(gp, (-t[0], 0.0, 0.0))
    col1 = _solve3(gp, (0.0, -t[1], 0.0))
    col2 = _solve3(gp, (0.0, 0.0, -t[2]))
    J = ((col0[0], col1[0], col2[0]), (col0[1], col1[1], col2[1]),
         (col0[2], col1[2], col2[2]))
    return x, gp, J


@_kernel
def jacobian(p, q, J):
    """``J[:, :] = -(dG/dx)^-1 dG/dtheta`` (m/rad) at ``f(q)``."""
    _x, _gp, rows = _closure(p, q)
    for r in range(3):
        for col in range(3):
            J[r, col] = rows[r][col]


@_kernel
def _leg_curvature(p, q, qd, x, v, i):
    """``h_i`` (module docstring): leg ``i``'s closure differentiated twice at
    ``qdd = 0``, the TCP at ``x`` moving at ``v = J qd``."""
    a = p[_A]
    off = p[_D] + p[_E]
    phi = p[_LEG0 + i]
    cp = math.cos(phi)
    sp = math.sin(phi)
    ct = math.cos(q[i])
    st = math.sin(q[i])
    du = cp * x[0] + sp * x[1] - p[_R] + p[_C] - a * ct
    dw = x[2] - a * st
    rho = math.sqrt(du * du + dw * dw)
    k = 2.0 * (rho - off) / rho
    rate_u = cp * v[0] + sp * v[1] + a * st * qd[i]
    rate_w = v[2] - a * ct * qd[i]
    rate_v = -sp * v[0] + cp * v[1]
    radial = (du * rate_u + dw * rate_w) / rho
    return (k * a * qd[i] * qd[i] * (du * ct + dw * st)
            + k * (rate_u * rate_u + rate_w * rate_w)
            + (2.0 - k) * radial * radial + 2.0 * rate_v * rate_v)


@_kernel
def _velocity_product(p, q, qd, x, gp, J):
    """``Jd qd = -A^-1 h`` (m/s^2), ``h_i`` the closure's second derivative at
    ``qdd = 0`` (module docstring)."""
    v = (J[0][0] * qd[0] + J[0][1] * qd[1] + J[0][2] * qd[2],
         J[1][0] * qd[0] + J[1][1] * qd[1] + J[1][2] * qd[2],
         J[2][0] * qd[0] + J[2][1] * qd[1] + J[2][2] * qd[2])
    h = (_leg_curvature(p, q, qd, x, v, 0), _leg_curvature(p, q, qd, x, v, 1),
         _leg_curvature(p, q, qd, x, v, 2))
    acc = _solve3(gp, h)
    return -acc[0], -acc[1], -acc[2]


@_kernel
def _mass_from(p, J, M):
    """``M = I_theta 1 + m_x J^T J`` (kg m^2)."""
    m_x = p[_M_X]
    for i in range(3):
        for j in range(3):
            M[i, j] = m_x * (J[0][i] * J[0][j] + J[1][i] * J[1][j] + J[2][i] * J[2][j])
        M[i, i] += p[_I_ARM]


@_kernel
def _bias_from(p, J, jdqd, out):
    """``c = m_x J^T (Jd qd)`` (N m)."""
    m_x = p[_M_X]
    for i in range(3):
        out[i] = m_x * (J[0][i] * jdqd[0] + J[1][i] * jdqd[1] + J[2][i] * jdqd[2])


@_kernel
def _gravity_from(p, q, J, out):
    """``g = dV/dq`` (N m), the torques that hold ``q`` (module docstring)."""
    gx = p[_GX]
    gy = p[_GY]
    gz = p[_GZ]
    m_x = p[_M_X]
    for i in range(3):
        phi = p[_LEG0 + i]
        ct = math.cos(q[i])
        st = math.sin(q[i])
        # gvec . d(cos q u + sin q z)/dq = gvec . (-sin q u + cos q z)
        lever = -st * (gx * math.cos(phi) + gy * math.sin(phi)) + ct * gz
        out[i] = (-p[_ARM_MOMENT] * lever
                  - m_x * (J[0][i] * gx + J[1][i] * gy + J[2][i] * gz))


@_kernel
def mass_matrix(p, q, M):
    """``M(q) = I_theta 1 + m_x J^T J`` (kg m^2)."""
    _x, _gp, J = _closure(p, q)
    _mass_from(p, J, M)


@_kernel
def bias_torque(p, q, qd, out):
    """``c = m_x J^T Jd qd`` (N m)."""
    x, gp, J = _closure(p, q)
    _bias_from(p, J, _velocity_product(p, q, qd, x, gp, J), out)


@_kernel
def gravity_torque(p, q, out):
    """``g = dV/dq`` (N m): the torques that hold ``q`` still."""
    _x, _gp, J = _closure(p, q)
    _gravity_from(p, q, J, out)


@_kernel
def dynamics(p, q, qd, M, c, g):
    """:func:`mass_matrix`, :func:`bias_torque` and :func:`gravity_torque` in one call
    (the engine's fused kernel, :class:`hapticlab.mechanism.base.MechanismKernels`): the
    loop closed once (the Newton solve and ``J``), not three times."""
    x, gp, J = _closure(p, q)
    jdqd = _velocity_product(p, q, qd, x, gp, J)
    _mass_from(p, J, M)
    _bias_from(p, J, jdqd, c)
    _gravity_from(p, q, J, g)


KERNELS = MechanismKernels(
    forward_kinematics=forward_kinematics,
    jacobian=jacobian,
    mass_matrix=mass_matrix,
    bias_torque=bias_torque,
    gravity_torque=gravity_torque,
    dynamics=dynamics,
)


# -- the Falcon's masses: assumed ---------------------------------------------------------------
def falcon_masses() -> tuple[PlanarLink, float, float]:
    """The Falcon's masses: ALL ASSUMED (Novint publishes none; no teardown with weights
    was found). Returns ``(arm, forearm_mass_kg, platform_mass_kg)``.

    Chosen for their order of magnitude from the published geometry (libnifalcon
    ``FalconGeometry.h``: the arm ``a = 0.060`` m, its capstan sector of diameter
    0.110 m, the shin ``b = 0.1025`` m) and moulded-plastic parts:

    * arm: the capstan sector, a 15 g plastic disc segment of radius 0.055 m centred
      on the axis (``m r^2 / 2 = 2.27e-5`` kg m^2 about it), a 10 g bar of 0.06 m
      (centre at 0.03 m) and 5 g of knee pins at 0.06 m: 30 g, centre at
      (10*0.03 + 5*0.06) / 30 = 0.020 m, inertia about the axis
      2.27e-5 + (1e-2 * 0.06^2 / 12 + 1e-2 * 0.03^2) + 5e-3 * 0.06^2 = 5.27e-5 kg m^2,
      so 4.07e-5 about the centre;
    * forearm (one parallelogram): two steel rods 3 mm across and 0.1 m long
      (5.5 g each) and two 2 g plastic end links: 15 g;
    * platform and grip: 0.1 kg (the platform with its three joint pairs, 40 g, and
      the ball grip with its buttons, 60 g).
    """
    sector, bar, pins = 0.015, 0.010, 0.005
    m_a = sector + bar + pins
    r_a = (bar * 0.03 + pins * 0.06) / m_a
    about_axis = (sector * 0.055**2 / 2 + bar * 0.06**2 / 12 + bar * 0.03**2
                  + pins * 0.06**2)
    arm = PlanarLink(mass_kg=m_a, center_of_mass_m=r_a,
                     inertia_kg_m2=about_axis - m_a * r_a**2)
    return arm, 0.015, 0.100


_ARM, _FOREARM_KG, _PLATFORM_KG = falcon_masses()


@dataclass(frozen=True)
class FalconDelta(Validated, Mechanism):
    """The Falcon's delta (module docstring): libnifalcon's geometry by default, and the
    assumed masses of :func:`falcon_masses`."""

    dof: ClassVar[int] = 3
    task_dim: ClassVar[int] = 3
    joint_units: ClassVar[tuple[str, ...]] = ("rad", "rad", "rad")
    #: the three arms at 0.46 rad: the TCP on the axis at z = 0.1254 m, the middle of the
    #: travel (0.07-0.18 m), J regular (condition number 1.8)
    home_q: ClassVar[tuple[float, float, float]] = (0.46, 0.46, 0.46)

    a_m: float = param("m", "thigh: leg base to the knee", gt=0.0, default=0.060)
    b_m: float = param("m", "shin parallelogram side", gt=0.0, default=0.1025)
    c_m: float = param("m", "platform joint to TCP, u component", default=0.014)
    d_m: float = param("m", "shin to platform joint offset", ge=0.0, default=0.01125)
    e_m: float = param("m", "knee to shin joint offset", ge=0.0, default=0.01125)
    f_m: float = param("m", "platform joint to TCP, v component", default=-0.025)
    r_m: float = param("m", "origin to leg base, u component", default=0.037233758)
    s_m: float = param("m", "origin to leg base, v component", default=-0.027330909)
    #: each leg's direction in the x-y plane: 90, -30 and -150 deg, plus 15 deg
    leg_angles_rad: tuple[float, float, float] = (
        math.pi / 2 + math.pi / 12, -math.pi / 6 + math.pi / 12, -5 * math.pi / 6 + math.pi / 12)
    #: each arm as a rigid body in its plane (centre along the arm from the joint axis)
    arm: PlanarLink = _ARM
    forearm_mass_kg: float = param("kg", "one shin parallelogram's mass", ge=0.0,
                                   default=_FOREARM_KG)
    forearm_knee_share: float = param(
        "1", "the share of a shin's mass lumped at its knee (the rest moves with the TCP)",
        ge=0.0, le=1.0, default=0.5)
    platform_mass_kg: float = param("kg", "the platform and its grip, a point mass at the TCP",
                                    ge=0.0, default=_PLATFORM_KG)
    gravity_x_m_per_s2: float = param("m/s^2", "gravity's component along x", default=0.0)
    gravity_y_m_per_s2: float = param("m/s^2", "gravity's component along y (up: -9.80665)",
                                      default=-9.80665)
    gravity_z_m_per_s2: float = param("m/s^2", "gravity's component along z", default=0.0)
    _packed: np.ndarray = field(init=False, repr=False, compare=False, default=None)

    def _check(self) -> None:
        if not isinstance(self.arm, PlanarLink):
            raise ParameterError(f"arm = {self.arm!r} is not allowed: must be a PlanarLink")
        angles = self.leg_angles_rad
        if not (isinstance(angles, tuple) and len(angles) == 3
                and all(isinstance(v, int | float) and math.isfinite(v) for v in angles)):
            raise ParameterError(f"leg_angles_rad = {angles!r} is not allowed: must be 3 "
                                 "finite angles (rad)")
        arm, m_f, share, a = self.arm, self.forearm_mass_kg, self.forearm_knee_share, self.a_m
        packed = _PARAMS.pack(
            a_m=a, b_m=self.b_m, c_m=self.c_m, d_m=self.d_m, e_m=self.e_m, f_m=self.f_m,
            r_m=self.r_m, s_m=self.s_m, leg_angles_rad=angles,
            arm_inertia_kg_m2=(arm.inertia_kg_m2 + arm.mass_kg * arm.center_of_mass_m**2
                               + share * m_f * a**2),
            arm_moment_kg_m=arm.mass_kg * arm.center_of_mass_m + share * m_f * a,
            translating_mass_kg=self.platform_mass_kg + 3.0 * (1.0 - share) * m_f,
            gravity_x_m_per_s2=self.gravity_x_m_per_s2,
            gravity_y_m_per_s2=self.gravity_y_m_per_s2,
            gravity_z_m_per_s2=self.gravity_z_m_per_s2)
        packed.setflags(write=False)
        object.__setattr__(self, "_packed", packed)

    def parameters(self) -> np.ndarray:
        """The packed parameters, laid out by :data:`PARAMETERS` (read-only)."""
        return self._packed

    @property
    def kernels(self) -> MechanismKernels:
        """The module's compiled kernels."""
        return KERNELS

    def _finite(self, values, what: str) -> np.ndarray:
        values = np.ascontiguousarray(values, dtype=float).reshape(-1)
        if values.size != 3 or not np.all(np.isfinite(values)):
            raise ValueError(f"{what} = {values.tolist()} is not allowed: must be 3 finite "
                             f"{'angles (rad)' if what == 'q' else 'rates (rad/s)'}")
        return values

    def _q(self, q) -> np.ndarray:
        """``q`` checked: 3 finite angles where the three legs close."""
        q = self._finite(q, "q")
        x = np.empty(3)
        forward_kinematics(self._packed, q, x)
        if not np.all(np.isfinite(x)):
            raise ValueError(f"q = {q.tolist()} is not allowed: the three legs do not close "
                             "there (outside the workspace)")
        return q

    def _qd(self, qd) -> np.ndarray:
        """``qd`` checked: 3 finite rates (a rate is no posture)."""
        return self._finite(qd, "qd")
