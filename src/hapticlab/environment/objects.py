"""The objects of the virtual world, as validated parameters, and their table rows.

Each object is a frozen dataclass in SI units, checked when made, that gives
its table row (:mod:`.table`; some rows depend on the controller's period),
its penetration (walls only: the depth the metrics call penetration) and the
bounds of its force's slopes used by the passivity condition,
``K = max |dF/dx|`` (N/m) and ``B = max |dF/dv|`` (N*s/m)
(:func:`hapticlab.analysis.stability.environment_passivity`). The forces are
evaluated by :mod:`.force`; docs/environment.md has each equation with its
example.

Equations (``F``: the force on the TCP, +x; ``x`` the position, ``v`` the
velocity; ``[lo, hi]`` a region, outside which the object gives no force):

* wall: with ``p = side (x - x_w)``, ``F = -side max(0, k p + b side v)`` for
  ``p > 0``, else 0 (thesis section 1.6; unilateral, Colgate and Brown 1994);
* spring: ``F = -k (x - x0) - b v`` everywhere;
* viscous: ``F = -b v`` on ``[lo, hi]`` (default: everywhere);
* detents: ``F = -F_p sin(2 pi (x - x0) / s)`` on
  ``[x0 - s/2, x0 + (N - 1/2) s]``: the potential
  ``U = -(F_p s / 2 pi) cos(2 pi (x - x0)/s)`` has its ``N`` notches (minima) at
  ``x0 + n s`` and its hills on the region's edges, where the force is zero, so
  force and potential are continuous; each notch is ``F_p s / pi`` deep (J);
* texture: ``F = -A sin(2 pi (x - lo) / lambda)`` on ``[lo, hi]``, the region a
  whole number of half wavelengths so that the force is zero (continuous) at
  both edges;
* friction patch, on ``[lo, hi]``: Karnopp (1985), stateless:
  ``F = -F_c sgn(v)`` for ``|v| > v_s`` and ``-F_c v / v_s`` inside the stick
  band ``|v| <= v_s`` (Karnopp's band without its force balance, which needs
  the applied force); Dahl (1968), with the friction force ``F_d`` as state,
  ``dF_d/dx = sigma (1 - (F_d/F_c) sgn(dx))``, ``F = -F_d``, integrated exactly
  over each tick's displacement (:func:`.force.dahl_update`), reset to 0 off
  the patch;
* virtual mass (Colgate, Stanley and Brown, "Issues in the haptic display of
  tool use", IROS 1995): ``m a_m = -k_m (x_m - x0) - b_m v_m + k_c (x - x_m)
  + b_c (v - v_m)``, ``F = -k_c (x - x_m) - b_c (v - v_m)``;
* button: with the press depth ``p = side (x - x_b)``, a piecewise linear,
  continuous profile ``f(p)``: ``f = F_1 p / p_1`` up to the peak depth
  ``p_1``; down to the snap force ``F_2`` at the snap depth ``p_2``; flat at
  ``F_2`` to the bottom depth ``p_3``; then a stiff bottom ``F_2 + k_b (p - p_3)``;
  ``F = -side f(p)`` for ``p > 0``, else 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..params import Validated, param
from .table import (
    AMPLITUDE,
    AUX,
    BOTTOM_DEPTH,
    BUTTON,
    COULOMB,
    DAHL,
    DETENTS,
    ENV_COLUMNS,
    FRICTION,
    GAMMA,
    KARNOPP,
    MASS,
    MASS_DAMPING,
    MASS_STIFFNESS,
    MODEL,
    PEAK_DEPTH,
    PEAK_FORCE,
    PHI,
    PITCH,
    SNAP_DEPTH,
    SNAP_FORCE,
    SPRING,
    STICK_BAND,
    TEXTURE,
    UNBOUNDED,
    VIRTUAL_MASS,
    VISCOUS,
    WALL,
)


def _row(kind: float, **cols: float) -> np.ndarray:
    row = np.zeros(ENV_COLUMNS)
    row[0] = kind
    for index, value in cols.items():
        row[int(index[1:])] = value
    return row


class _Object(Validated):
    """What every object shares: no penetration (only walls have one), no state."""

    #: what code written for walls reads as the object's stiffness (N/m) beside its
    #: zero penetration (analysis.plausibility); objects with a stiffness field override it
    stiffness = 0.0
    #: whether the row's force depends on state kept in the controller's state array
    dynamic = False
    #: whether the row depends on the period (then it must be rebuilt, not ramped)
    period_dependent = False
    #: fields a live scene change must set at once (``ramp_s = 0``): their rows are not
    #: linear in them, so a linear ramp between two rows is not this object in between
    unramped_fields: tuple[str, ...] = ()
    #: table columns a live run records beyond position, stiffness and damping:
    #: ``(column, name with unit)``, recorded as ``environment.N.NAME``
    recorded: tuple[tuple[int, str], ...] = ()
    #: state slots a live run records: ``(slot, name with unit)``
    recorded_state: tuple[tuple[int, str], ...] = ()

    def penetration(self, position: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(position))

    def row(self, period: float | None = None) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def passivity_slopes(self) -> tuple[float, float]:  # pragma: no cover
        """``(K, B)``: bounds on ``|dF/dx|`` (N/m) and ``|dF/dv|`` (N*s/m)."""
        raise NotImplementedError


def _region(obj, lower: float | None, upper: float | None) -> tuple[float, float]:
    lo = -UNBOUNDED if lower is None else lower
    hi = UNBOUNDED if upper is None else upper
    if not lo < hi:
        raise ParameterError(f"{obj.kind}: lower = {lower!r}, upper = {upper!r} is not "
                             "allowed: lower must be below upper")
    return lo, hi


@dataclass(frozen=True)
class Wall(_Object):
    """A spring-damper wall. ``side`` +1 is a wall at x_max, -1 one at x_min."""

    position: float = param("m", "wall surface position", default=0.025)
    side: float = param("1", "+1: blocks +x (upper wall), -1: blocks -x (lower wall)",
                        default=1.0)
    stiffness: float = param("N/m", "wall stiffness k", ge=0.0, default=1.0e6,
                             tune=(10.0, 1.0e7, "log"))
    damping: float = param("N*s/m", "wall damping b; negative cancels some of the device's own "
                           "damping (the wall still only pushes)", default=0.0,
                           tune=lambda d: (0.0, max(2.0 * d.damping, 1.0), "linear"))

    kind = "wall"

    def _check(self) -> None:
        if self.side not in (1.0, -1.0):
            raise ParameterError(f"side = {self.side!r} is not allowed: must be +1 or -1")

    def row(self, period: float | None = None) -> np.ndarray:
        return _row(WALL, c1=self.position, c2=self.side, c3=self.stiffness, c4=self.damping)

    def penetration(self, position: np.ndarray) -> np.ndarray:
        """Depth inside the wall (m), zero outside."""
        return np.maximum(0.0, self.side * (np.asarray(position) - self.position))

    def passivity_slopes(self) -> tuple[float, float]:
        return self.stiffness, abs(self.damping)


@dataclass(frozen=True)
class Spring(_Object):
    """A centring spring-damper acting everywhere: ``F = -k (x - x0) - b v``."""

    position: float = param("m", "anchor x0, where the spring is relaxed", default=0.0)
    stiffness: float = param("N/m", "spring stiffness k", ge=0.0, default=100.0,
                             tune=(0.0, 1.0e4, "linear"))
    damping: float = param("N*s/m", "damping b (negative cancels some of the device's)",
                           default=0.0,
                           tune=lambda d: (0.0, max(2.0 * d.damping, 1.0), "linear"))

    kind = "spring"

    def row(self, period: float | None = None) -> np.ndarray:
        return _row(SPRING, c1=self.position, c3=self.stiffness, c4=self.damping)

    def passivity_slopes(self) -> tuple[float, float]:
        return self.stiffness, abs(self.damping)


@dataclass(frozen=True)
class Viscous(_Object):
    """A damping field ``F = -b v`` over ``[lower, upper]`` (default: everywhere)."""

    damping: float = param("N*s/m", "damping b (negative cancels some of the device's)",
                           default=10.0,
                           tune=lambda d: (0.0, max(4.0 * d.damping, 10.0), "linear"))
    lower: float | None = param("m", "region's lower edge; default unbounded", optional=True,
                                default=None)
    upper: float | None = param("m", "region's upper edge; default unbounded", optional=True,
                                default=None)

    kind = "viscous"
    recorded = ((AUX, "upper_m"),)

    def _check(self) -> None:
        _region(self, self.lower, self.upper)

    @property
    def position(self) -> float | None:
        return self.lower

    def row(self, period: float | None = None) -> np.ndarray:
        lo, hi = _region(self, self.lower, self.upper)
        return _row(VISCOUS, c1=lo, c2=hi, c4=self.damping)

    def passivity_slopes(self) -> tuple[float, float]:
        return 0.0, abs(self.damping)


@dataclass(frozen=True)
class Detents(_Object):
    """``count`` notches ``spacing`` apart from ``position``: ``F = -F_p sin(2 pi (x - x0)/s)``."""

    position: float = param("m", "the first notch x0", default=0.0)
    spacing: float = param("m", "distance s between notches", gt=0.0, default=0.005)
    count: int = param("1", "number of notches N", ge=1, le=100_000, integer=True, default=5)
    peak_force: float = param("N", "F_p, the largest force between notches", ge=0.0,
                              default=1.0, tune=(0.0, 10.0, "linear"))

    kind = "detents"
    recorded = ((AUX, "upper_m"), (PITCH, "spacing_m"), (AMPLITUDE, "peak_force_N"))

    @property
    def lower(self) -> float:
        return self.position - 0.5 * self.spacing

    @property
    def upper(self) -> float:
        return self.position + (self.count - 0.5) * self.spacing

    @property
    def depth(self) -> float:
        """Each notch's depth in potential energy, ``F_p s / pi`` (J)."""
        return self.peak_force * self.spacing / math.pi

    def row(self, period: float | None = None) -> np.ndarray:
        return _row(DETENTS, c1=self.position, c2=self.upper, c5=self.spacing,
                    c6=self.peak_force)

    def passivity_slopes(self) -> tuple[float, float]:
        return 2.0 * math.pi * self.peak_force / self.spacing, 0.0


@dataclass(frozen=True)
class Texture(_Object):
    """A sinusoidal grating ``F = -A sin(2 pi (x - lower)/lambda)`` over ``[lower, upper]``."""

    lower: float = param("m", "region's lower edge", default=-0.01)
    upper: float = param("m", "region's upper edge: lower + a whole number of half wavelengths",
                         default=0.01)
    wavelength: float = param("m", "spatial period lambda", gt=0.0, default=0.002)
    amplitude: float = param("N", "force amplitude A", ge=0.0, default=0.5,
                             tune=(0.0, 5.0, "linear"))

    kind = "texture"
    # in between, the region would not be a whole number of half wavelengths
    unramped_fields = ("lower", "upper", "wavelength")
    recorded = ((AUX, "upper_m"), (PITCH, "wavelength_m"), (AMPLITUDE, "amplitude_N"))

    def _check(self) -> None:
        _region(self, self.lower, self.upper)
        halves = 2.0 * (self.upper - self.lower) / self.wavelength
        if abs(halves - round(halves)) > 1e-6 * max(1.0, halves):
            near = self.lower + max(1, round(halves)) * 0.5 * self.wavelength
            raise ParameterError(
                f"texture: upper = {self.upper!r} is not allowed: the region from lower = "
                f"{self.lower!r} must be a whole number of half wavelengths "
                f"({0.5 * self.wavelength:g} m), so that the force is continuous at its "
                f"edges (e.g. upper = {near:.10g})")

    @property
    def position(self) -> float:
        return self.lower

    def row(self, period: float | None = None) -> np.ndarray:
        return _row(TEXTURE, c1=self.lower, c2=self.upper, c5=self.wavelength,
                    c6=self.amplitude)

    def passivity_slopes(self) -> tuple[float, float]:
        return 2.0 * math.pi * self.amplitude / self.wavelength, 0.0


FRICTION_MODELS = {"karnopp": KARNOPP, "dahl": DAHL}


@dataclass(frozen=True)
class FrictionPatch(_Object):
    """Coulomb friction over ``[lower, upper]``: Karnopp's stick band or Dahl's model."""

    lower: float | None = param("m", "region's lower edge; default unbounded", optional=True,
                                default=None)
    upper: float | None = param("m", "region's upper edge; default unbounded", optional=True,
                                default=None)
    coulomb_force: float = param("N", "Coulomb level F_c", ge=0.0, default=1.0,
                                 tune=(0.0, 10.0, "linear"))
    model: str = "karnopp"
    stick_band: float = param("m/s", "Karnopp: half-width v_s of the stick band", gt=0.0,
                              default=0.005)
    stiffness: float = param("N/m", "Dahl: rest stiffness sigma (the slope at reversal)",
                             gt=0.0, default=1000.0)

    kind = "friction-patch"
    unramped_fields = ("model",)  # a model code between 1 and 2 is neither
    recorded = ((AUX, "upper_m"), (COULOMB, "coulomb_force_N"), (MODEL, "model"),
                (STICK_BAND, "stick_band_m_per_s"))
    recorded_state = ((0, "dahl_force_N"),)

    def _check(self) -> None:
        _region(self, self.lower, self.upper)
        if self.model not in FRICTION_MODELS:
            raise ParameterError(f"model = {self.model!r} is not allowed: must be one of "
                                 f"{', '.join(FRICTION_MODELS)}")

    @property
    def dynamic(self) -> bool:  # type: ignore[override]
        return self.model == "dahl"

    @property
    def position(self) -> float | None:
        return self.lower

    def row(self, period: float | None = None) -> np.ndarray:
        lo, hi = _region(self, self.lower, self.upper)
        dahl = self.model == "dahl"
        return _row(FRICTION, c1=lo, c2=hi, c3=self.stiffness if dahl else 0.0,
                    c5=self.coulomb_force, c6=FRICTION_MODELS[self.model],
                    c7=self.stick_band)

    def passivity_slopes(self) -> tuple[float, float]:
        if self.model == "dahl":
            # |dF/dx| = sigma |1 - (F/F_c) sgn(dx)| <= 2 sigma while |F| <= F_c
            return 2.0 * self.stiffness, 0.0
        return 0.0, self.coulomb_force / self.stick_band


def mass_transition(mass: float, stiffness: float, damping: float, coupling_stiffness: float,
                    coupling_damping: float, period: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Gamma)``: the exact ZOH discretization of the virtual mass.

    State ``z = (x_m - x0, v_m)``, inputs ``u = (x - x0, v)`` held over the period:
    ``z' = A z + B u`` with ``A = [[0, 1], [-(k_m + k_c)/m, -(b_m + b_c)/m]]``,
    ``B = [[0, 0], [k_c/m, b_c/m]]``; ``Phi = e^(A T)``, ``Gamma = int_0^T e^(A s) ds B``,
    both read off the exponential of the augmented matrix ``[[A, B], [0, 0]] T``.
    """
    from scipy.linalg import expm

    m = mass
    aug = np.zeros((4, 4))
    aug[0, 1] = 1.0
    aug[1, 0] = -(stiffness + coupling_stiffness) / m
    aug[1, 1] = -(damping + coupling_damping) / m
    aug[1, 2] = coupling_stiffness / m
    aug[1, 3] = coupling_damping / m
    e = expm(aug * period)
    return e[:2, :2].copy(), e[:2, 2:].copy()


@dataclass(frozen=True)
class VirtualMass(_Object):
    """A mass on a spring and damper to an anchor, pushed through a virtual coupling."""

    position: float = param("m", "anchor x0: the mass's rest position (and its start)",
                            default=0.0)
    mass: float = param("kg", "the virtual mass m", gt=0.0, default=0.5)
    stiffness: float = param("N/m", "k_m, the mass's spring to its anchor", ge=0.0,
                             default=100.0)
    damping: float = param("N*s/m", "b_m, the mass's damper to its anchor", ge=0.0,
                           default=1.0)
    coupling_stiffness: float = param("N/m", "k_c, the virtual coupling's stiffness", gt=0.0,
                                      default=2000.0)
    coupling_damping: float = param("N*s/m", "b_c, the virtual coupling's damping", ge=0.0,
                                    default=2.0)

    kind = "virtual-mass"
    # its row holds exp(A T), not linear in any of its dynamic fields
    unramped_fields = ("mass", "stiffness", "damping", "coupling_stiffness",
                       "coupling_damping")
    recorded = ((MASS, "mass_kg"), (MASS_STIFFNESS, "mass_stiffness_N_per_m"),
                (MASS_DAMPING, "mass_damping_N_s_per_m"))
    recorded_state = ((0, "mass_offset_m"), (1, "mass_velocity_m_per_s"))
    dynamic = True
    period_dependent = True

    def transition(self, period: float) -> tuple[np.ndarray, np.ndarray]:
        return mass_transition(self.mass, self.stiffness, self.damping,
                               self.coupling_stiffness, self.coupling_damping, period)

    def row(self, period: float | None = None) -> np.ndarray:
        if period is None:
            raise ParameterError("virtual-mass: its table row needs the controller's period "
                                 "(Environment.table(period))")
        phi, gamma = self.transition(period)
        row = _row(VIRTUAL_MASS, c1=self.position, c3=self.coupling_stiffness,
                   c4=self.coupling_damping, c5=self.mass, c6=self.stiffness,
                   c7=self.damping)
        row[PHI:PHI + 4] = phi.ravel()
        row[GAMMA:GAMMA + 4] = gamma.ravel()
        return row

    def passivity_slopes(self) -> tuple[float, float]:
        # the device sees at most the coupling (Colgate, Stanley and Brown 1995)
        return self.coupling_stiffness, self.coupling_damping


@dataclass(frozen=True)
class Button(_Object):
    """A push button with a snap-through profile along its press depth."""

    position: float = param("m", "button surface x_b", default=0.0)
    side: float = param("1", "+1: pressed towards +x, -1: towards -x", default=1.0)
    peak_depth: float = param("m", "p_1, depth of the peak force", gt=0.0, default=0.002)
    peak_force: float = param("N", "F_1, the force to snap it", gt=0.0, default=3.0,
                              tune=(0.1, 20.0, "linear"))
    snap_depth: float = param("m", "p_2, depth where the force has dropped to F_2", gt=0.0,
                              default=0.003)
    snap_force: float = param("N", "F_2, the force after the snap", ge=0.0, default=1.0)
    bottom_depth: float = param("m", "p_3, depth of the stiff bottom", gt=0.0, default=0.005)
    bottom_stiffness: float = param("N/m", "k_b, the bottom's stiffness", ge=0.0,
                                    default=2.0e4, tune=(100.0, 1.0e6, "log"))

    kind = "button"
    recorded = ((AUX, "side"), (PEAK_DEPTH, "peak_depth_m"), (PEAK_FORCE, "peak_force_N"),
                (SNAP_DEPTH, "snap_depth_m"), (SNAP_FORCE, "snap_force_N"),
                (BOTTOM_DEPTH, "bottom_depth_m"))

    def _check(self) -> None:
        if self.side not in (1.0, -1.0):
            raise ParameterError(f"side = {self.side!r} is not allowed: must be +1 or -1")
        if not self.peak_depth < self.snap_depth <= self.bottom_depth:
            raise ParameterError(
                f"button: peak_depth = {self.peak_depth!r}, snap_depth = {self.snap_depth!r}, "
                f"bottom_depth = {self.bottom_depth!r} is not allowed: must have "
                "peak_depth < snap_depth <= bottom_depth")
        if not self.snap_force < self.peak_force:
            raise ParameterError(f"button: snap_force = {self.snap_force!r} is not allowed: "
                                 f"must be below peak_force = {self.peak_force!r}")

    def row(self, period: float | None = None) -> np.ndarray:
        return _row(BUTTON, c1=self.position, c2=self.side, c3=self.bottom_stiffness,
                    c5=self.peak_depth, c6=self.peak_force, c7=self.snap_depth,
                    c8=self.snap_force, c9=self.bottom_depth)

    def passivity_slopes(self) -> tuple[float, float]:
        rise = self.peak_force / self.peak_depth
        snap = (self.peak_force - self.snap_force) / (self.snap_depth - self.peak_depth)
        return max(rise, snap, self.bottom_stiffness), 0.0


OBJECT_KINDS = {cls.kind: cls for cls in (Wall, Spring, Viscous, Detents, Texture,
                                          FrictionPatch, VirtualMass, Button)}
