"""Declared, validated parameters.

Parameters are frozen dataclasses whose fields are declared with
:func:`param`: a unit, a one-line meaning and the bounds that a value must
respect. :class:`Validated` checks every field once, when the object is made,
so a bad value fails at once with a message that names the field, the value
and what is allowed (the pattern of the ros2_controllers admittance
controller's parameter file: declared with bounds, validated once).

Example
-------
>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Spring(Validated):
...     stiffness: float = param("N/m", "spring rate", gt=0.0, default=1.0)
>>> Spring(stiffness=-1.0)
Traceback (most recent call last):
...
hapticlab.errors.ParameterError: stiffness = -1.0 is not allowed: must be > 0 (N/m)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import MISSING, Field
from typing import Any

from .errors import ParameterError


def param(
    unit: str,
    doc: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    integer: bool = False,
    finite: bool = True,
    optional: bool = False,
    default: Any = MISSING,
    tune: Any = None,
) -> Any:
    """Declare a numeric dataclass field with its unit, meaning and bounds.

    Parameters
    ----------
    unit:
        SI unit of the value, as text (``"ohm"``, ``"N*s/m"``, ``"1"`` for
        dimensionless).
    doc:
        What the value means, one line.
    gt, ge, lt, le:
        Strict and non-strict lower and upper bounds.
    integer:
        The value must be a whole number.
    finite:
        Reject infinities (NaN is always rejected).
    optional:
        ``None`` is allowed and means "derive it" (from the device, say).
    default:
        Default value; leave out for a required field.
    tune:
        The range a person or a tuner may move it in (a live view's slider):
        ``(lower, upper, scale)`` with ``scale`` ``"linear"`` or ``"log"``, or a
        function of the device giving that triple (for ranges that scale with it,
        such as a compensated damping). Fields with a range are the architecture's
        main gains (:mod:`hapticlab.tunables`).
    """
    meta = {"unit": unit, "doc": doc, "gt": gt, "ge": ge, "lt": lt, "le": le, "integer": integer,
            "finite": finite, "optional": optional, "tune": tune}
    return dataclasses.field(default=default, metadata=meta)


def describe_bounds(meta: dict) -> str:
    """Text for the allowed range of a declared field, e.g. ``">= 0 and < 1"``."""
    parts = []
    for key, symbol in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if meta.get(key) is not None:
            parts.append(f"{symbol} {meta[key]:g}")
    if meta.get("integer"):
        kind = "a whole number"
    else:
        kind = "a finite number" if meta.get("finite", True) else "a number (inf allowed)"
    return kind + (" " + " and ".join(parts) if parts else "")


def check_number(name: str, value: Any, meta: dict) -> float | int:
    """Return ``value`` as float (or int) if it respects ``meta``; raise otherwise.

    The refusal's text (:func:`describe_bounds`) is made only for a refusal: every
    validated object's construction checks each of its fields here, and making the text
    for every accepted value was most of that cost (an n-joint set-up checks ~15)."""

    def refused() -> ParameterError:
        unit = meta.get("unit", "")
        allowed = describe_bounds(meta) + (f" ({unit})" if unit and unit != "1" else "")
        return ParameterError(f"{name} = {value!r} is not allowed: must be {allowed}")

    if isinstance(value, bool) or not isinstance(value, int | float):
        raise refused()
    if math.isnan(value) or (meta.get("finite", True) and not math.isfinite(value)):
        raise refused()
    if meta.get("integer"):
        if float(value) != int(value):
            raise refused()
        value = int(value)
    else:
        value = float(value)
    gt, ge, lt, le = meta.get("gt"), meta.get("ge"), meta.get("lt"), meta.get("le")
    if ((gt is not None and not value > gt) or (ge is not None and not value >= ge)
            or (lt is not None and not value < lt) or (le is not None and not value <= le)):
        raise refused()
    return value


def check_choice(name: str, value: Any, options) -> str:
    """Return ``value`` if it is one of the names ``options``; raise a clear error otherwise."""
    options = list(options)
    if not isinstance(value, str) or value not in options:
        raise ParameterError(
            f"{name} = {value!r} is not allowed: must be one of {', '.join(options)}")
    return value


def read_text(path, what: str) -> str:
    """A text file's content; a clear error if it cannot be read or is not UTF-8."""
    from pathlib import Path

    from .errors import HapticlabError

    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except OSError as err:
        raise HapticlabError(f"cannot read {what} {str(path)!r}: {err.strerror}") from None
    except UnicodeDecodeError:
        raise HapticlabError(f"cannot read {what} {str(path)!r}: not UTF-8 text") from None


def read_toml(path, what: str) -> dict:
    """A TOML file parsed (:func:`read_text`'s errors, and one naming the file when it is
    not valid TOML): scenario and sweep files alike."""
    import tomllib

    from .errors import ScenarioError

    try:
        return tomllib.loads(read_text(path, what))
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{path}: not valid TOML: {err}") from None


def declared_fields(cls_or_obj: Any) -> list[Field]:
    """The fields of a dataclass that were declared with :func:`param`."""
    return [f for f in dataclasses.fields(cls_or_obj) if "unit" in f.metadata]


class Validated:
    """Mixin for frozen dataclasses: checks every :func:`param` field when made.

    Numbers given as ``int`` are stored as ``float`` unless the field is
    declared ``integer``, so that packed parameter arrays are always float64.
    Fields annotated ``bool`` must be ``True`` or ``False`` (a scenario's
    ``1`` or ``"yes"`` is refused, not taken as true). Subclasses add
    cross-field checks by overriding :meth:`_check`.
    """

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.type in ("bool", bool) and not isinstance(getattr(self, f.name), bool):
                raise ParameterError(f"{f.name} = {getattr(self, f.name)!r} is not allowed: "
                                     "must be true or false")
        for f in declared_fields(self):
            value = getattr(self, f.name)
            if value is None and f.metadata.get("optional"):
                continue
            object.__setattr__(self, f.name, check_number(f.name, value, f.metadata))
        self._check()

    def _check(self) -> None:
        """Cross-field checks; raise :class:`ParameterError` on failure."""

    def replace(self, **changes: Any):
        """A copy with some fields changed, validated again."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def describe(cls) -> list[dict]:
        """Name, unit, meaning and allowed range of each declared field."""
        return [
            {
                "name": f.name,
                "unit": f.metadata["unit"],
                "doc": f.metadata["doc"],
                "allowed": describe_bounds(f.metadata),
            }
            for f in declared_fields(cls)
        ]


def build(cls: type, values: dict[str, Any], where: str) -> Any:
    """Make ``cls(**values)``, naming ``where`` (a scenario section) in errors.

    Unknown keys are reported with the list of known ones, so that a typo in a
    scenario file gets a message rather than a ``TypeError``.
    """
    known = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ParameterError(
            f"{where}: unknown field(s) {', '.join(unknown)}; allowed: {', '.join(sorted(known))}"
        )
    try:
        return cls(**values)
    except ParameterError as err:
        raise ParameterError(f"{where}.{err}") from None
    except TypeError as err:  # a missing required field
        raise ParameterError(f"{where}: {err}") from None
