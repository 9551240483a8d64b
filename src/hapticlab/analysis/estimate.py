"""A figure that says what it is: exact, a bound from a search, or undecided.

A search (a bisection on a wall's stiffness, a grid of walls) can end in three
ways besides finding its answer: the answer lies beyond the top of the range
searched ("at least"), below its bottom ("below"), or the test could not tell
("undecided"). Writing the range's end as if it were the answer, or ``null``,
or a 0 that then vanishes from a log plot, would show a plausible-looking
number that is not a measurement. An :class:`Estimate` carries the relation
with the value, in the JSON, in text and on plots.

Every analysis output (``stability``, ``impedance``, ``zwidth``, ``design``,
``compare`` rows, ``simulate``) also carries a ``warnings`` list of plain
sentences: empty when every figure is valid, otherwise each saying what is
wrong and what to do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

#: the relations an estimate can have to the true value
RELATIONS = {
    "=": "exact (within the method's stated tolerance)",
    ">=": "at least: the true value lies at or beyond the top of the range searched",
    "<": "below: the true value lies under the bottom of the range searched",
    "undecided": "the method could not decide; no value is given",
}


@dataclass(frozen=True)
class Estimate:
    """``value`` (in ``unit``) and its ``relation`` to the true value (:data:`RELATIONS`).

    ``note`` says, in words, why a value is not exact.
    """

    value: float | None
    unit: str
    relation: str = "="
    note: str = ""

    def __post_init__(self) -> None:
        if self.relation not in RELATIONS:
            raise ValueError(f"relation {self.relation!r}: must be one of {', '.join(RELATIONS)}")
        if (self.value is None) != (self.relation == "undecided"):
            raise ValueError("an undecided estimate has no value, and every other one has one")
        if self.value is not None and not math.isfinite(self.value):
            raise ValueError(f"value {self.value!r} is not finite")

    @property
    def exact(self) -> bool:
        return self.relation == "="

    def to_json(self) -> dict[str, Any]:
        return {"value": self.value, "unit": self.unit, "relation": self.relation,
                "note": self.note}

    def text(self, spec: str = ".4g") -> str:
        """``732.1 N/m``, ``>= 1e+09 N/m``, ``< 10 N/m`` or ``undecided``."""
        if self.relation == "undecided":
            return "undecided"
        number = f"{self.value:{spec}} {self.unit}"
        return number if self.exact else f"{self.relation} {number}"

    def warning(self, what: str) -> str | None:
        """A sentence for the ``warnings`` list when the estimate is not exact."""
        if self.exact:
            return None
        return f"{what} is {self.text()}, not an exact value: {self.note}"


def jsonable(value: Any) -> Any:
    """``value`` with every :class:`Estimate` in it turned into its JSON object."""
    if isinstance(value, Estimate):
        return value.to_json()
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    return value
