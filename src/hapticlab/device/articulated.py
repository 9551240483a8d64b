"""A device of n driven joints: one drive per joint, a mechanism to the TCP, and its specs.

Equation of motion in the joints (``q``: joint coordinates, ``tau``: the drives'
joint torques ``n_r k_t i`` less friction, ``F``: the external force on the TCP)::

    (M_links(q) + diag(J_rotor,j n_r,j^2)) qdd + c(q, qd) + g(q) = tau + J(q)^T F

``M_links``, ``c``, ``g`` and ``J`` are the mechanism's
(:mod:`hapticlab.mechanism.base`); the rotors reflected through their reductions
are the drives' (:mod:`hapticlab.device.joint`).

Task-space figures:

* the mass felt at the TCP, ``Lambda(q) = (J M^-1 J^T)^-1`` (kg; Khatib,
  "A unified approach for motion and force control of robot manipulators: the
  operational space formulation", IEEE J. Robotics and Automation 3(1), 1987);
  along a unit direction ``u`` the mass felt is ``1 / (u^T Lambda^-1 u)``;
* the encoders' resolution at the TCP: one count of joint ``j`` moves the TCP
  by ``J[:, j] dq_j`` (``dq_j = 2 pi / (N_j n_r,j)``), and the quantisation of
  every joint at once moves it by at most ``sum_j |J[a, j]| dq_j`` along axis ``a``.

**Towards one Device.** Today's 1-DoF :class:`hapticlab.device.device.Device` is
``n = 1`` of this class through :meth:`Device.as_articulated
<hapticlab.device.device.Device.as_articulated>` (:mod:`hapticlab.device.as_articulated`):
its joint is the motor shaft (rad), its mechanism the linear
:class:`~hapticlab.mechanism.slider.Slider` (``x = P q``, ``M = M P^2 + J_s + J_c``,
the rotor the drive's at reduction 1), its friction and end stops today's TCP ones
moved to the shaft through ``P``. Today's ``Device`` still runs every 1-DoF path
unchanged; :meth:`ArticulatedDevice.as_articulated` is the identity, so that
``get_preset(name).as_articulated()`` is an n-joint device for every preset.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import HapticlabError, ParameterError
from ..mechanism.base import TASK_AXES, Mechanism
from ..params import declared_fields
from .device import Device, SampleClock
from .joint import JointDrive
from .sensors import ForceSensor


class OneDofOnlyError(ParameterError, AttributeError):
    """A 1-DoF device's attribute asked of an n-joint device: the paths that still take
    only 1-DoF devices (the engine, the scenario files, the commands' ``--device``) stop
    with one clear line, and ``hasattr`` answers False."""


#: what today's 1-DoF Device has and an n-joint one has not (its motor, its ratio ...)
_ONE_DOF_ONLY = frozenset(
    name for name in dir(Device) if not name.startswith("_")) | {
    f.name for f in dataclasses.fields(Device)}


@dataclass(frozen=True)
class ArticulatedDevice:
    """An n-joint haptic device (see the module's docstring); SI units, numpy in and out.

    ``joints[j]`` drives the mechanism's joint ``j``. ``force_sensor``: an
    optional force/torque sensor at the TCP (its filter and noise per axis).
    ``coupled_limits``: limits on combinations of joints that no single joint's
    stops express, each ``(coefficients, upper)`` meaning
    ``sum_j coefficients[j] q_j <= upper`` (rad), such as a parallelogram's.
    """

    name: str
    mechanism: Mechanism
    joints: tuple[JointDrive, ...]
    clock: SampleClock = SampleClock()
    force_sensor: ForceSensor | None = None
    coupled_limits: tuple[tuple[tuple[float, ...], float], ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        if len(self.joints) != self.mechanism.dof:
            raise ParameterError(
                f"device {self.name!r}: {len(self.joints)} joint drives given; its mechanism "
                f"has {self.mechanism.dof} joints")
        for coefficients, _upper in self.coupled_limits:
            if len(coefficients) != self.dof:
                raise ParameterError(
                    f"device {self.name!r}: a coupled limit has {len(coefficients)} "
                    f"coefficients; the device has {self.dof} joints")

    def __getattr__(self, name: str):
        # only reached for a missing attribute: a 1-DoF path was handed this device
        if name in _ONE_DOF_ONLY and name not in type(self).__dict__:
            # the presets module builds this class: naming its table here would be a circle
            raise OneDofOnlyError(
                f"device {self.__dict__.get('name', '?')!r} has "
                f"{len(self.__dict__.get('joints', ()))} joints: this path takes 1-DoF devices "
                f"only, until the n-DoF engine lands (issue 20); `hapticlab presets` lists "
                f"the 1-DoF presets")
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def as_articulated(self) -> ArticulatedDevice:
        """This device itself (a 1-DoF :class:`Device`'s ``as_articulated`` makes one)."""
        return self

    # -- sizes -------------------------------------------------------------------------
    @property
    def dof(self) -> int:
        """The number of driven joints ``n``."""
        return self.mechanism.dof

    @property
    def task_dim(self) -> int:
        """The number of task-space axes of the TCP."""
        return self.mechanism.task_dim

    @property
    def task_axes(self) -> tuple[str, ...]:
        """The task-space axes' names (``x``, ``y``, ``z`` in order)."""
        return TASK_AXES[: self.task_dim]

    # -- per-joint constants -------------------------------------------------------------
    @property
    def reductions(self) -> np.ndarray:
        """Each joint's reduction ``n_r`` (motor rad per joint rad)."""
        return np.array([j.reduction for j in self.joints])

    @property
    def reflected_inertias(self) -> np.ndarray:
        """Each rotor's inertia at its joint, ``J_rotor n_r^2`` (kg*m^2)."""
        return np.array([j.reflected_inertia for j in self.joints])

    @property
    def position_quanta(self) -> np.ndarray:
        """Each joint's angle per encoder count ``dq_j`` (rad)."""
        return np.array([j.position_quantum for j in self.joints])

    # -- kinematics and dynamics -------------------------------------------------------
    def forward_kinematics(self, q) -> np.ndarray:
        """The TCP position ``f(q)`` (m, task_dim,)."""
        return self.mechanism.forward_kinematics(q)

    def jacobian(self, q) -> np.ndarray:
        """``J(q) = df/dq`` (m/rad, task_dim x dof)."""
        return self.mechanism.jacobian(q)

    def mass_matrix(self, q) -> np.ndarray:
        """The links' ``M(q)`` plus ``diag(J_rotor n_r^2)`` (kg*m^2, dof x dof)."""
        return self.mechanism.mass_matrix(q) + np.diag(self.reflected_inertias)

    def bias_torque(self, q, qd) -> np.ndarray:
        """The Coriolis and centrifugal torques ``C(q, qd) qd`` (N*m); the rotors, turning
        about fixed axes at fixed ratios, add none."""
        return self.mechanism.bias_torque(q, qd)

    def gravity_torque(self, q) -> np.ndarray:
        """The joint torques that hold the posture ``q`` still (N*m)."""
        return self.mechanism.gravity_torque(q)

    def task_mass(self, q) -> np.ndarray:
        """``Lambda(q) = (J M^-1 J^T)^-1`` (kg, task_dim x task_dim), rotors included.

        Raises :class:`HapticlabError` at a singular posture, where the mass is
        unbounded along some direction: no finite matrix is the answer there.
        """
        J = self.jacobian(q)
        inverse = J @ np.linalg.solve(self.mass_matrix(q), J.T)  # Lambda^-1, the mobility
        if np.linalg.cond(inverse) > 1e12:
            raise HapticlabError(
                f"task_mass: the posture q = {np.asarray(q, dtype=float).tolist()} is "
                "singular (J(q) loses rank): the mass at the TCP is unbounded there")
        return np.linalg.inv(inverse)

    def count_displacement(self, q) -> np.ndarray:
        """The TCP's move for one encoder count of each joint, ``J(q) diag(dq)`` (m;
        column ``j`` is joint ``j``'s count)."""
        return self.jacobian(q) * self.position_quanta

    def encoder_resolution(self, q) -> np.ndarray:
        """Per task axis, the largest TCP error from the quantisation of all the joints,
        ``sum_j |J[a, j]| dq_j`` (m, task_dim,)."""
        return np.abs(self.jacobian(q)) @ self.position_quanta

    # -- parameters as a name space ----------------------------------------------------------
    def describe(self) -> dict[str, Any]:
        """Mechanism and per-joint parameters with units, and figures at ``q = 0``."""

        def fields(obj, **extra):
            out = []
            for f in declared_fields(obj):
                value = getattr(obj, f.name)
                out.append({**extra, "name": f.name, "unit": f.metadata["unit"],
                            "doc": f.metadata["doc"],
                            "value": None if isinstance(value, float) and math.isinf(value)
                            else value})
            return out

        joints = []
        for index, joint in enumerate(self.joints):
            params = []
            for cname, comp in joint.components().items():
                params += fields(comp, component=cname)
            joints.append({"joint": index, "parameters": params})
        home = np.zeros(self.dof)
        warnings = []
        try:
            home_mass = np.linalg.eigvalsh(self.task_mass(home)).tolist()
        except HapticlabError as err:  # a mechanism singular at q = 0: no number to show
            home_mass = None
            warnings.append(str(err))
        return {
            "name": self.name, "description": self.description, "dof": self.dof,
            "mechanism": type(self.mechanism).__name__,
            "mechanism_parameters": fields(self.mechanism),
            "joints": joints,
            "has_force_sensor": self.force_sensor is not None,
            "derived_at_home": {
                "task_mass_eigenvalues_kg": home_mass,
                "encoder_resolution_m": self.encoder_resolution(home).tolist(),
            },
            "warnings": warnings,
        }

    def with_overrides(self, overrides: dict[str, Any], where: str = "device") -> ArticulatedDevice:
        """A copy with parameters changed by name, each checked again.

        A mechanism's field by its name (``l1``); a joint's by ``joint.<j>.<name>``
        (``joint.0.resistance``); ``force_sensor`` true or false.
        """
        mech_changes: dict[str, Any] = {}
        joint_changes: dict[int, dict[str, Any]] = {}
        force_sensor = self.force_sensor
        mech_names = ({f.name for f in declared_fields(self.mechanism)}
                      if dataclasses.is_dataclass(self.mechanism) else set())
        joint_names = sorted(self.joints[0].parameters()) if self.joints else []
        allowed = (f"force_sensor, {', '.join(sorted(mech_names))}, joint.<0..{self.dof - 1}>."
                   f"<{'|'.join(joint_names)}>")
        for key, value in overrides.items():
            parts = key.split(".")
            if key == "force_sensor":
                if value is not True and value is not False:
                    raise ParameterError(
                        f"{where}.force_sensor = {value!r} is not allowed: must be true or false")
                force_sensor = (force_sensor or ForceSensor(force_filter_cutoff=0.0)) if value \
                    else None
            elif key in mech_names:
                mech_changes[key] = value
            elif (len(parts) == 3 and parts[0] == "joint" and parts[1].isdigit()
                  and int(parts[1]) < self.dof and parts[2] in joint_names):
                joint_changes.setdefault(int(parts[1]), {})[parts[2]] = value
            else:
                raise ParameterError(f"{where}: unknown parameter {key!r}; allowed: {allowed}")
        mechanism = self.mechanism
        if mech_changes:
            try:
                mechanism = dataclasses.replace(self.mechanism, **mech_changes)
            except ParameterError as err:
                raise ParameterError(f"{where}.{err}") from None
        joints = list(self.joints)
        for index, changes in joint_changes.items():
            comps = joints[index].components()
            owner = {f.name: cname for cname, c in comps.items() for f in declared_fields(c)}
            new = dict(comps)
            for name, value in changes.items():
                try:
                    new[owner[name]] = dataclasses.replace(new[owner[name]], **{name: value})
                except ParameterError as err:
                    raise ParameterError(f"{where}.joint.{index}.{err}") from None
            joints[index] = dataclasses.replace(joints[index], **new)
        return dataclasses.replace(self, mechanism=mechanism, joints=tuple(joints),
                                   force_sensor=force_sensor)
