"""What every mechanism is: kinematics and rigid-body dynamics in its actuated joints.

A mechanism maps the ``n`` actuated joint coordinates ``q`` (rad for a revolute
joint, m for a prismatic one, per :attr:`Mechanism.joint_units`) to the tool
centre point (TCP) ``x = f(q)`` in task space (m, ``task_dim`` axes named
:data:`TASK_AXES`), and gives the joint-space dynamics of its links

.. math::

    M(q) \\ddot q + c(q, \\dot q) + g(q) = \\tau + J(q)^T F

``M``: the links' mass matrix (kg m^2 / kg; the rotors' inertias reflected
through the drives' ratios are the device's to add, not the mechanism's);
``c = C(q, \\dot q) \\dot q``: the Coriolis and centrifugal torques, from the
Christoffel symbols of ``M``; ``g``: :meth:`gravity_torque`, the joint torques
that hold the posture still (gravity's own torque is ``-g``); ``tau``: the
joint torques the drives apply; ``F``: the external force on the TCP (N);
``J = df/dq``: :meth:`jacobian`. A closed chain (a five-bar, a delta) gives
these in its actuated coordinates, the passive joints eliminated.

The compiled engine calls the mechanism through :class:`MechanismKernels`:
numba functions of the packed parameters (:meth:`Mechanism.parameters`) that
write into buffers the caller owns, so that a tick allocates nothing. The
Python methods below wrap the same kernels and return new numpy arrays: there
is one implementation of each formula.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

#: the names of the task-space axes, in order (a planar mechanism uses x and y)
TASK_AXES = ("x", "y", "z")


class MechanismKernels(NamedTuple):
    """The compiled formulas of one mechanism (``p``: :meth:`Mechanism.parameters`).

    Each writes its result into the last argument and returns nothing:

    * ``forward_kinematics(p, q, x)``: ``x[:] = f(q)`` (task_dim,);
    * ``jacobian(p, q, J)``: ``J[:, :] = df/dq`` (task_dim, dof);
    * ``mass_matrix(p, q, M)``: ``M(q)`` of the links (dof, dof);
    * ``bias_torque(p, q, qd, c)``: ``c = C(q, qd) qd`` (dof,);
    * ``gravity_torque(p, q, g)``: the torques that hold ``q`` still (dof,);
    * ``dynamics(p, q, qd, M, c, g)`` (optional): the last three in one call, so that
      a mechanism can share its sines and cosines and its closed chain's passive
      solution between them (the engine calls it four times a tick,
      :mod:`hapticlab.engine.articulated_plant`). Where a mechanism gives none,
      :func:`dynamics_kernel` composes the three;
    * ``kinematics(p, q, x, J, g)`` (optional): ``forward_kinematics``, ``jacobian`` and
      ``gravity_torque`` in one call, their sines and cosines shared (a tick evaluates
      ``f``, ``J`` at the true posture and ``f``, ``J``, ``g`` at the measured one). Where a
      mechanism gives none, :func:`kinematics_kernel` composes the three.
    """

    forward_kinematics: Callable
    jacobian: Callable
    mass_matrix: Callable
    bias_torque: Callable
    gravity_torque: Callable
    dynamics: Callable | None = None
    kinematics: Callable | None = None


#: the composed fallbacks of :func:`dynamics_kernel`, by the three kernels they call
_COMPOSED: dict[tuple[int, int, int], Callable] = {}


def compose_dynamics(mass_matrix: Callable, bias_torque: Callable,
                     gravity_torque: Callable) -> Callable:
    """The generic fused kernel ``dynamics(p, q, qd, M, c, g)``: the three kernels
    called in turn (compiled here, not cached on disk: a closure over its kernels
    would key numba's cache by objects a later process cannot find)."""
    key = (id(mass_matrix), id(bias_torque), id(gravity_torque))
    if key not in _COMPOSED:
        import numba as nb  # here: importing this module stays cheap

        @nb.njit(cache=False)
        def dynamics(p, q, qd, M, c, g):
            mass_matrix(p, q, M)
            bias_torque(p, q, qd, c)
            gravity_torque(p, q, g)

        # the key's kernels stay referenced, so that their ids stay theirs
        dynamics.composed_of = (mass_matrix, bias_torque, gravity_torque)
        _COMPOSED[key] = dynamics
    return _COMPOSED[key]


def dynamics_kernel(mechanism: Mechanism) -> Callable:
    """The mechanism's fused ``dynamics`` kernel, or :func:`compose_dynamics` of its
    three where it gives none."""
    k = mechanism.kernels
    if k.dynamics is not None:
        return k.dynamics
    return compose_dynamics(k.mass_matrix, k.bias_torque, k.gravity_torque)


#: the composed fallbacks of :func:`kinematics_kernel`, by the three kernels they call
_COMPOSED_KINEMATICS: dict[tuple[int, int, int], Callable] = {}


def compose_kinematics(forward_kinematics: Callable, jacobian: Callable,
                       gravity_torque: Callable) -> Callable:
    """The generic fused ``kinematics(p, q, x, J, g)``: the three kernels called in turn
    (compiled here, not cached on disk, as :func:`compose_dynamics`)."""
    key = (id(forward_kinematics), id(jacobian), id(gravity_torque))
    if key not in _COMPOSED_KINEMATICS:
        import numba as nb  # here: importing this module stays cheap

        @nb.njit(cache=False)
        def kinematics(p, q, x, J, g):
            forward_kinematics(p, q, x)
            jacobian(p, q, J)
            gravity_torque(p, q, g)

        kinematics.composed_of = (forward_kinematics, jacobian, gravity_torque)
        _COMPOSED_KINEMATICS[key] = kinematics
    return _COMPOSED_KINEMATICS[key]


def kinematics_kernel(mechanism: Mechanism) -> Callable:
    """The mechanism's fused ``kinematics`` kernel (``x = f(q)``, ``J(q)``, ``g(q)`` in one
    call), or :func:`compose_kinematics` of its three where it gives none."""
    k = mechanism.kernels
    if k.kinematics is not None:
        return k.kinematics
    return compose_kinematics(k.forward_kinematics, k.jacobian, k.gravity_torque)


class Mechanism(ABC):
    """Kinematics and link dynamics of an n-joint mechanism (see the module's docstring)."""

    #: the number of actuated joints ``n``
    dof: int
    #: the number of task-space axes of the TCP (:data:`TASK_AXES` ``[:task_dim]``)
    task_dim: int
    #: each joint's unit, "rad" (revolute) or "m" (prismatic)
    joint_units: tuple[str, ...]
    #: a regular posture (joint units) to describe the device at; ``None``: ``q = 0``
    home_q: tuple[float, ...] | None = None

    @abstractmethod
    def parameters(self) -> np.ndarray:
        """The packed float64 parameters the kernels read (read-only)."""

    @property
    @abstractmethod
    def kernels(self) -> MechanismKernels:
        """The compiled formulas (module-level numba functions, cached on disk)."""

    # -- Python wrappers: one implementation, the kernels' ------------------------------
    def _q(self, q) -> np.ndarray:
        q = np.ascontiguousarray(q, dtype=float).reshape(-1)
        if q.size != self.dof:
            raise ValueError(f"q has {q.size} entries; this mechanism has {self.dof} joints")
        return q

    def _qd(self, qd) -> np.ndarray:
        """Joint rates checked for their size only: a rate is no posture, so a mechanism's
        own check of ``q`` (a five-bar's loop closure) must not judge it."""
        qd = np.ascontiguousarray(qd, dtype=float).reshape(-1)
        if qd.size != self.dof:
            raise ValueError(f"qd has {qd.size} entries; this mechanism has {self.dof} joints")
        return qd

    def forward_kinematics(self, q) -> np.ndarray:
        """The TCP position ``f(q)`` (m, task_dim,)."""
        x = np.empty(self.task_dim)
        self.kernels.forward_kinematics(self.parameters(), self._q(q), x)
        return x

    def jacobian(self, q) -> np.ndarray:
        """``J(q) = df/dq`` (task_dim, dof): TCP velocity per joint velocity."""
        J = np.empty((self.task_dim, self.dof))
        self.kernels.jacobian(self.parameters(), self._q(q), J)
        return J

    def mass_matrix(self, q) -> np.ndarray:
        """The links' mass matrix ``M(q)`` (dof, dof), symmetric positive definite."""
        M = np.empty((self.dof, self.dof))
        self.kernels.mass_matrix(self.parameters(), self._q(q), M)
        return M

    def bias_torque(self, q, qd) -> np.ndarray:
        """The Coriolis and centrifugal torques ``C(q, qd) qd`` (dof,)."""
        c = np.empty(self.dof)
        self.kernels.bias_torque(self.parameters(), self._q(q), self._qd(qd), c)
        return c

    def gravity_torque(self, q) -> np.ndarray:
        """The joint torques that hold the posture ``q`` still (dof,)."""
        g = np.empty(self.dof)
        self.kernels.gravity_torque(self.parameters(), self._q(q), g)
        return g

    def dynamics(self, q, qd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(M(q), c(q, qd), g(q))`` from the fused kernel (:func:`dynamics_kernel`)."""
        M = np.empty((self.dof, self.dof))
        c = np.empty(self.dof)
        g = np.empty(self.dof)
        dynamics_kernel(self)(self.parameters(), self._q(q), self._qd(qd), M, c, g)
        return M, c, g
