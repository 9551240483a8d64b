"""The 1-DoF device as one plant: motor + transmission + load + friction.

State ``z = [x, v, i]``: TCP position (m), TCP velocity (m/s), motor current
(A). Inputs: terminal voltage ``u`` (V) and the external force on the TCP
``F`` (N: the hand, plus gravity and dry friction, which the engine adds).
Reflecting the motor to the TCP through the linear transmission
``x = P theta`` (:mod:`hapticlab.device.transmission`):

.. math::

    m_{eq} \\dot v = \\frac{k_t}{P} i - b_{eq} v + F, \\qquad
    L \\dot i = u - R i - \\frac{k_e}{P} v

    m_{eq} = \\frac{M P^2 + J_s + J_r + J_c}{P^2}, \\qquad
    b_{eq} = \\frac{d_m}{P^2} + b_v

Gravity on an axis inclined by ``alpha`` (0 = horizontal, +x pointing up the
slope) pulls the moving mass ``M`` (not the rotating parts) with
``-M g sin(alpha)``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..params import Validated, build, check_choice, declared_fields, param
from .amplifier import PwmAmplifier
from .end_stops import EndStops
from .friction import Friction
from .motor import DCMotor
from .sensors import CurrentSensor, Encoder, ForceSensor
from .transmission import TRANSMISSIONS, BallScrew, Capstan

STANDARD_GRAVITY = 9.80665  # m/s^2, CGPM 1901 conventional value


@dataclass(frozen=True)
class Load(Validated):
    """What moves linearly with the TCP."""

    moving_mass: float = param("kg", "linearly moving mass M (load, nut, handle)", ge=0.0)
    inclination: float = param(
        "rad", "axis angle above horizontal, +x up the slope", ge=-math.pi / 2, le=math.pi / 2,
        default=0.0,
    )


@dataclass(frozen=True)
class SampleClock(Validated):
    """The rate of the device's digital controller hardware (the thesis: dSpace at 1 kHz)."""

    sample_period: float = param("s", "controller sample period T_s the device runs at",
                                 gt=0.0, default=1e-3)


@dataclass(frozen=True)
class Device:
    """A complete 1-DoF haptic device: plant, drive and sensors.

    Components are validated when made; :meth:`with_overrides` changes any
    declared field by its (unique) name, as a scenario's ``[device]`` section
    does beside ``preset``.
    """

    name: str
    motor: DCMotor
    transmission: BallScrew | Capstan
    load: Load
    friction: Friction
    amplifier: PwmAmplifier
    encoder: Encoder
    current_sensor: CurrentSensor
    force_sensor: ForceSensor | None
    clock: SampleClock = SampleClock()
    description: str = ""
    end_stops: EndStops = EndStops()

    def __post_init__(self) -> None:
        # each parameter was checked alone; their combinations must be usable too
        if not self.ratio**2 > 0.0:
            raise ParameterError(
                f"device {self.name!r}: transmission ratio {self.ratio!r} m/rad is too small "
                "(its square underflows); check the pitch or radii")
        derived = {"reflected mass (kg)": self.mass, "reflected damping (N*s/m)": self.damping,
                   "force per current (N/A)": self.force_per_current,
                   "back-EMF per velocity (V*s/m)": self.emf_per_velocity}
        for what, value in derived.items():
            if not math.isfinite(value):
                raise ParameterError(
                    f"device {self.name!r}: its {what} = {value!r} is not finite; check the "
                    "transmission (pitch or radii) and the inertias")
        if self.mass <= 0.0:
            raise ParameterError(
                f"device {self.name!r}: reflected mass = {self.mass!r} kg is not allowed: must "
                "be > 0 (give a moving mass or a rotating inertia)")

    # -- derived quantities (computed from parameters, never stored) --------
    @property
    def ratio(self) -> float:
        """Transmission ratio / Jacobian ``P = dx/dtheta`` (m/rad)."""
        return self.transmission.ratio

    @property
    def total_inertia(self) -> float:
        """``J_tot = M P^2 + J_s + J_r + J_c`` at the motor shaft (kg*m^2)."""
        p = self.ratio
        return self.load.moving_mass * p**2 + self.transmission.rotating_inertia + (
            self.motor.rotor_inertia
        )

    @property
    def mass(self) -> float:
        """Reflected mass at the TCP ``m_eq = J_tot / P^2`` (kg)."""
        return self.total_inertia / self.ratio**2

    @property
    def damping(self) -> float:
        """Reflected viscous damping at the TCP ``b_eq = d_m / P^2 + b_v`` (N*s/m)."""
        return self.motor.motor_damping / self.ratio**2 + self.friction.viscous_friction

    @property
    def force_per_current(self) -> float:
        """TCP force per ampere ``k_t / P`` (N/A)."""
        return self.motor.torque_constant / self.ratio

    @property
    def emf_per_velocity(self) -> float:
        """Back-EMF per TCP velocity ``k_e / P`` (V*s/m)."""
        return self.motor.back_emf_constant / self.ratio

    @property
    def gravity_force(self) -> float:
        """Gravity along +x on the moving mass, ``-M g sin(alpha)`` (N)."""
        return -self.load.moving_mass * STANDARD_GRAVITY * math.sin(self.load.inclination)

    @property
    def max_force(self) -> float:
        """TCP force at the current limit, ``k_t I_max / P`` (N)."""
        return self.force_per_current * self.motor.max_current

    @property
    def stall_force(self) -> float:
        """Largest force at rest, ``(k_t/P) min(I_max, U_supply/R)`` (N): the supply
        voltage, not the current limit, binds when ``U_supply/R < I_max``."""
        stall_current = self.amplifier.supply_voltage / self.motor.resistance
        return self.force_per_current * min(self.motor.max_current, stall_current)

    @property
    def position_quantum(self) -> float:
        """TCP travel per encoder count (m); 0 for an ideal encoder."""
        n = self.encoder.counts_per_rev
        return self.ratio * 2.0 * math.pi / n if n > 0 else 0.0

    # -- the n-joint API at n = 1 (hapticlab.device.articulated.ArticulatedDevice's names) --
    # Here the one joint q is the TCP's position x (m), a prismatic joint with J = 1, so the
    # "mass matrix" is the reflected mass m_eq (kg) and the holding "torque" a force (N).
    # as_articulated's joint is instead the motor shaft (rad): q_shaft = x / P, J = P.
    @property
    def dof(self) -> int:
        """The number of joints: 1 (the joint ``q`` is the TCP's position ``x``, m)."""
        return 1

    @property
    def task_dim(self) -> int:
        """The number of task-space axes: 1."""
        return 1

    @property
    def task_axes(self) -> tuple[str, ...]:
        """The task axis' name, ``("x",)``."""
        return ("x",)

    @staticmethod
    def _q(q) -> np.ndarray:
        q = np.ascontiguousarray(q, dtype=float).reshape(-1)
        if q.size != 1:
            raise ValueError(f"q has {q.size} entries; a 1-DoF device has 1 joint (its TCP "
                             "position, m)")
        return q

    def forward_kinematics(self, q) -> np.ndarray:
        """The TCP position ``x = q`` (m, shape (1,))."""
        return self._q(q).copy()

    def jacobian(self, q) -> np.ndarray:
        """``J = dx/dq = [[1]]`` (the joint is the TCP's travel)."""
        self._q(q)
        return np.ones((1, 1))

    def mass_matrix(self, q) -> np.ndarray:
        """``[[m_eq]]`` (kg): :attr:`mass`, the rotating parts included."""
        self._q(q)
        return np.full((1, 1), self.mass)

    def bias_torque(self, q, qd) -> np.ndarray:
        """No Coriolis or centrifugal force on a constant mass: ``[0]`` (N)."""
        self._q(q)
        self._q(qd)
        return np.zeros(1)

    def gravity_torque(self, q) -> np.ndarray:
        """The force that holds the TCP still against gravity, ``[-gravity_force]`` =
        ``[M g sin(alpha)]`` (N)."""
        self._q(q)
        return np.full(1, -self.gravity_force)

    def task_mass(self, q) -> np.ndarray:
        """``Lambda = (J M^-1 J^T)^-1 = [[m_eq]]`` (kg)."""
        return self.mass_matrix(q)

    def as_articulated(self):
        """This device as the one-joint :class:`~hapticlab.device.articulated.ArticulatedDevice`
        of the same physics, its joint the motor shaft (rad) and its mechanism the linear
        :class:`~hapticlab.mechanism.slider.Slider`: :mod:`hapticlab.device.as_articulated`."""
        from .as_articulated import as_articulated  # that module builds on this one

        return as_articulated(self)

    def linear_model(
        self, hand_stiffness: float = 0.0, hand_damping: float = 0.0, locked: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Continuous ``(A, B)`` of ``z' = A z + B [u, F]``, ``z = [x, v, i]``.

        A hand coupled by ``F_hand = k_h (x_h - x) + b_h (v_h - v)`` adds
        ``-k_h x - b_h v`` to the force balance; the hand's own motion then
        enters through ``F = k_h x_h + b_h v_h``. ``locked=True`` clamps the
        rotor (x and v stay zero), as in a locked-rotor current test.
        """
        m, b = self.mass, self.damping
        L, R = self.motor.inductance, self.motor.resistance
        A = np.zeros((3, 3))
        B = np.zeros((3, 2))
        A[2, 2] = -R / L
        B[2, 0] = 1.0 / L
        if not locked:
            A[0, 1] = 1.0
            A[1, 0] = -hand_stiffness / m
            A[1, 1] = -(b + hand_damping) / m
            A[1, 2] = self.force_per_current / m
            A[2, 1] = -self.emf_per_velocity / L
            B[1, 1] = 1.0 / m
        return A, B

    # -- parameters as a flat name space ------------------------------------
    def components(self) -> dict[str, Any]:
        """The parameter components by attribute name (force sensor if any)."""
        names = ("motor", "transmission", "load", "friction", "amplifier", "encoder",
                 "current_sensor", "force_sensor", "clock", "end_stops")
        return {n: getattr(self, n) for n in names if getattr(self, n) is not None}

    def parameters(self) -> dict[str, float]:
        """Every declared parameter by its unique name, with its value."""
        out: dict[str, float] = {}
        for comp in self.components().values():
            for f in declared_fields(comp):
                out[f.name] = getattr(comp, f.name)
        return out

    def describe(self) -> dict[str, Any]:
        """Parameters, units and derived quantities, for ``hapticlab presets``.

        An end stop that is absent (infinite) is described as ``None``: JSON has no
        infinity."""
        params = []
        for comp_name, comp in self.components().items():
            for f in declared_fields(comp):
                value = getattr(comp, f.name)
                params.append({
                    "component": comp_name, "name": f.name,
                    "value": None if isinstance(value, float) and math.isinf(value) else value,
                    "unit": f.metadata["unit"], "doc": f.metadata["doc"],
                })
        return {
            "name": self.name,
            "description": self.description,
            "transmission": self.transmission.kind,
            "has_force_sensor": self.force_sensor is not None,
            "parameters": params,
            "derived": {
                "ratio_m_per_rad": self.ratio,
                "reflected_mass_kg": self.mass,
                "reflected_damping_Ns_per_m": self.damping,
                "force_per_current_N_per_A": self.force_per_current,
                "max_force_N": self.max_force,
                "stall_force_N": self.stall_force,
                "position_quantum_m": self.position_quantum,
                "electrical_time_constant_s": self.motor.electrical_time_constant,
            },
        }

    def with_overrides(self, overrides: dict[str, Any], where: str = "device") -> Device:
        """A copy with parameters changed by name, each checked again.

        ``transmission`` may name another kind (``ball-screw``, ``capstan``),
        in which case all of that kind's fields must be given.
        """
        overrides = dict(overrides)
        comps = self.components()
        kind = overrides.pop("transmission", None)
        if kind is not None and kind != self.transmission.kind:
            cls = TRANSMISSIONS[check_choice(f"{where}.transmission", kind, TRANSMISSIONS)]
            fields = {f.name for f in declared_fields(cls)}
            given = {k: overrides.pop(k) for k in list(overrides) if k in fields}
            comps["transmission"] = build(cls, given, where)
        if "force_sensor" in overrides:
            flag = overrides.pop("force_sensor")
            if flag is False:
                comps.pop("force_sensor", None)
            elif flag is not True:
                raise ParameterError(
                    f"{where}.force_sensor = {flag!r} is not allowed: must be true or false"
                )
            elif "force_sensor" not in comps:
                comps["force_sensor"] = ForceSensor(force_filter_cutoff=0.0)
        owner = {}
        for cname, comp in comps.items():
            for f in declared_fields(comp):
                owner[f.name] = cname
        changes: dict[str, dict[str, Any]] = {}
        for key, value in overrides.items():
            if key not in owner:
                raise ParameterError(
                    f"{where}: unknown parameter {key!r}; allowed: preset, transmission, "
                    f"force_sensor, {', '.join(sorted(owner))}"
                )
            changes.setdefault(owner[key], {})[key] = value
        new = dict(comps)
        for cname, ch in changes.items():
            try:
                new[cname] = dataclasses.replace(comps[cname], **ch)
            except ParameterError as err:
                raise ParameterError(f"{where}.{err}") from None
        new.setdefault("force_sensor", None)  # removed, or the preset had none
        return dataclasses.replace(self, **new)
