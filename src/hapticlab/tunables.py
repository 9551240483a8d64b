"""Tunables: the numbers a person may move while a scene runs, within declared ranges.

A tunable is a declared parameter (:func:`hapticlab.params.param`) that also
declares ``tune``: the range a slider (or, later, an automatic tuner) moves
it in. Those fields are an architecture's main gains; each wall's stiffness
and damping are tunable too. A tunable is named by its place in the
scenario:

* ``environment.N.FIELD``: object ``N`` of the environment (``stiffness``,
  ``damping``);
* ``controller.FIELD``: a field of the architecture's parameters.

The range is the declared one, widened to take in the scene's own value
where the scenario set one outside it (so that a slider never moves a
number on its own when it first appears). A value outside the range is
refused with a message that names the target, the value and the range:
the validation of the field itself (its ``ge``/``gt`` bounds, and the
controller's design made anew) comes after, when the change is applied.

The value of a field left out of the scenario (``None``: "derive it from
the device") is the controller's derived one (:meth:`Controller.resolved`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from .errors import ParameterError
from .params import declared_fields

SCALES = ("linear", "log")


@dataclass(frozen=True)
class Tunable:
    """One slider: where it acts, its unit and meaning, its range and value now."""

    target: str
    label: str  # short: "wall 0 stiffness", "omega1"
    doc: str    # the field's one-line meaning
    unit: str
    lower: float
    upper: float
    scale: str
    value: float

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    def check(self, value, bound=None) -> float:
        """``value`` as a float if it lies in ``[lower, upper]``; a clear error otherwise.

        ``bound``: the stability bound's ``(lower, upper, method)`` (None on a side it does
        not end; :func:`hapticlab.runtime.stability_guard.tunable_bounds`): the range is
        then the slider's, the declared one ended at the bound, and the error says so."""
        lower, upper, why = self.lower, self.upper, "the range declared for it"
        if bound is not None:
            b_lower, b_upper, method = bound
            lower = lower if b_lower is None else max(lower, b_lower)
            upper = upper if b_upper is None else min(upper, b_upper)
            if (lower, upper) != (self.lower, self.upper):
                why += f", ended at the stability bound ({method})"
        allowed = (f"a number from {lower:.6g} to {upper:.6g}"
                   + (f" {self.unit}" if self.unit and self.unit != "1" else ""))
        if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 1e308:
            raise ParameterError(f"{self.target} = {value!r} is not allowed: must be {allowed}")
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            raise ParameterError(f"{self.target} = {value!r} is not allowed: must be {allowed}")
        if not lower <= value <= upper:
            raise ParameterError(f"{self.target} = {value!r} is not allowed: must be {allowed} "
                                 f"({why})")
        return float(value)


def declared_range(meta: dict, device) -> tuple[float, float, str] | None:
    """The ``tune`` range of a field's metadata, evaluated for ``device`` (None: not tunable)."""
    tune = meta.get("tune")
    if tune is None:
        return None
    lower, upper, scale = tune(device) if callable(tune) else tune
    if scale not in SCALES or not (math.isfinite(lower) and math.isfinite(upper)) \
            or not lower < upper or (scale == "log" and lower <= 0.0):
        raise ValueError(f"a bad tune range {(lower, upper, scale)!r}")  # a declaration's bug
    return float(lower), float(upper), scale


def _widened(lower: float, upper: float, scale: str, value: float) -> tuple[float, float, str]:
    if scale == "log" and value <= 0.0:
        scale = "linear"  # a log slider cannot show zero or less: the scene set such a value
    return min(lower, value), max(upper, value), scale


def _tunable(target: str, label: str, field, device, value) -> Tunable | None:
    rng = declared_range(field.metadata, device)
    if rng is None or value is None:
        return None
    lower, upper, scale = _widened(*rng, float(value))
    return Tunable(target, label, field.metadata["doc"], field.metadata["unit"], lower, upper,
                   scale, float(value))


def scene_tunables(controller) -> list[Tunable]:
    """Every tunable of a controller's scene: each object's, then the controller's."""
    out: list[Tunable] = []
    device = controller.device
    for n, obj in enumerate(controller.environment.objects):
        for f in declared_fields(obj):
            t = _tunable(f"environment.{n}.{f.name}", f"{obj.kind} {n} {f.name}", f, device,
                         getattr(obj, f.name))
            if t is not None:
                out.append(t)
    for f in declared_fields(controller.params):
        t = _tunable(f"controller.{f.name}", f.name.replace("_", " "), f, device,
                     controller.resolved(f.name))
        if t is not None:
            out.append(t)
    return out


def find_tunable(tunables, target) -> Tunable:
    """The tunable named ``target`` among ``tunables``; a clear error listing the names
    otherwise."""
    tunables = list(tunables)
    for t in tunables:
        if t.target == target:
            return t
    names = ", ".join(t.target for t in tunables) or "none"
    raise ParameterError(f"target = {target!r} is not allowed: must be one of the scene's "
                         f"tunables ({names})")
