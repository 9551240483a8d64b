"""What the view sends, as pure functions of rows: scopes, envelopes, the state.

A frame is what the browser draws once per graphics tick (30-60 Hz) while the
haptic loop publishes 1,000 rows or more a second. Sending only the newest row
would alias: a 200 Hz oscillation sampled at 60 Hz shows as a slow wave, or
not at all. So every frame carries, per scope channel, the newest value
(``last``) and the minimum and maximum of every row since the previous frame
(peak-detect decimation, as digital oscilloscopes do): the band between them
holds every sample, whatever the graphics rate.

Every number is sent exactly (Python's ``repr`` of the float, which reads
back bit for bit) and strict JSON has no NaN or infinity: those are sent as
``null``, which the page shows as "—", never as a plausible number.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..runtime.safety import FAULT_CAUSES, FAULT_ESTOP

#: the scopes, in page order; ``scale`` multiplies the SI value for display
SCOPES = (
    {"id": "position", "title": "Position", "unit": "mm",
     "channels": [{"column": "position_m", "label": "position", "scale": 1e3}]},
    {"id": "force", "title": "Force", "unit": "N",
     "channels": [{"column": "force_N", "label": "sensed (hand on TCP)", "scale": 1.0},
                  {"column": "environment_force_N", "label": "rendered (environment on TCP)",
                   "scale": 1.0}]},
    {"id": "current", "title": "Current", "unit": "A",
     "channels": [{"column": "current_A", "label": "current", "scale": 1.0}]},
    {"id": "duty", "title": "Duty", "unit": "1",
     "channels": [{"column": "duty", "label": "duty sent", "scale": 1.0}]},
)
#: the scope channels' columns, in POINT order
CHANNELS = tuple(ch["column"] for scope in SCOPES for ch in scope["channels"])

#: the row's columns that STATE repeats under the same name
STATE_COLUMNS = ("position_m", "velocity_m_per_s", "force_N", "environment_force_N",
                 "current_A", "duty", "hand_position_m")


def number(value: Any) -> float | None:
    """``value`` as a float for strict JSON: None where it is NaN, infinite or missing."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def numbers(values: np.ndarray) -> list[float | None]:
    """A float array as a list for strict JSON (NaN and infinities as None)."""
    return [v if math.isfinite(v) else None for v in np.asarray(values, float).tolist()]


def clean(obj: Any) -> Any:
    """Nested dicts and lists as strict-JSON data: numpy scalars to Python, NaN and
    infinities to None (not the strings a recording's JSON holds: ``"nan"`` stays text)."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return clean(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, bool) or obj is None or isinstance(obj, int | str):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return str(obj)


def envelope(block: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(last, min, max)`` per column of ``block`` (rows by channels, at least one row).

    NaN rows are skipped by the min and max (``np.fmin``): a channel that is NaN in
    every row (no force sensor) gives NaN, sent as null.
    """
    return block[-1].copy(), np.fmin.reduce(block, axis=0), np.fmax.reduce(block, axis=0)


def point(time_s: float, last: np.ndarray, low: np.ndarray, high: np.ndarray) -> dict:
    """One scope point (POINT in docs/view.md)."""
    return {"time_s": number(time_s), "last": numbers(last), "min": numbers(low),
            "max": numbers(high)}


def binned_points(time_s: np.ndarray, values: np.ndarray, bin_s: float) -> list[dict]:
    """Scope points over rows ``values`` (rows by channels) at times ``time_s``, one per
    ``bin_s`` of time: each the envelope of the rows in its bin, timed at its last row."""
    if len(time_s) == 0:
        return []
    bins = np.floor((time_s - time_s[0]) / bin_s).astype(np.int64)
    starts = np.flatnonzero(np.diff(bins, prepend=-1))
    ends = np.append(starts[1:], len(time_s)) - 1
    low = np.fmin.reduceat(values, starts, axis=0)
    high = np.fmax.reduceat(values, starts, axis=0)
    return [point(time_s[e], values[e], low[n], high[n]) for n, e in enumerate(ends)]


def fault_cause(code: float | None) -> str | None:
    """The fault code's cause in words; None for no fault."""
    if code is None or not math.isfinite(code) or code == 0:
        return None
    return FAULT_CAUSES.get(int(code), f"fault code {int(code)}")


#: what STATE gives every object, null where its row records none (a detent row has no
#: stiffness field): the three a wall has, which the page's sliders read
OBJECT_FIELDS = ("position_m", "stiffness_N_per_m", "damping_N_s_per_m")


def row_state(row: dict, sides: list[float]) -> dict:
    """The parts of STATE that come from one row (by column name) alone.

    Each object's entry carries every ``environment.N.*`` column of the row
    (:meth:`hapticlab.environment.Environment.recorded_columns`): its geometry as the loop
    renders it this tick (``position_m``, ``upper_m``, ``spacing_m``, ``wavelength_m``,
    ``side``, a button's depths ...) and its live state (``mass_offset_m``,
    ``dahl_force_N``), so that the page draws what a live scene change made, not the
    scene it was sent when it connected. ``sides`` gives ``side`` where the row has none.
    """
    state = {"tick": None if row.get("tick") is None else int(row["tick"]),
             "time_s": number(row.get("time_s"))}
    for name in STATE_COLUMNS:
        state[name] = number(row.get(name))
    force = state["force_N"]
    # what the user feels: the device's reaction to the sensed hand force where there is
    # a force sensor, else the force the environment renders on the TCP
    state["force_on_user_N"] = -force if force is not None else state["environment_force_N"]
    code = number(row.get("fault"))
    state["fault"] = 0 if code is None else int(code)
    state["fault_cause"] = fault_cause(code)
    state["estop"] = state["fault"] == FAULT_ESTOP
    objects = [dict({name: None for name in OBJECT_FIELDS}, side=side) for side in sides]
    for column, value in row.items():
        parts = column.split(".", 2)
        if len(parts) == 3 and parts[0] == "environment" and parts[1].isdigit():
            n = int(parts[1])
            if n < len(objects):
                objects[n][parts[2]] = number(value)
    state["environment"] = objects
    return state


def empty_state(mode: str, sides: list[float]) -> dict:
    """STATE before the first tick: every value null, said in ``warnings``."""
    state = row_state({}, sides)
    state.update(mode=mode, warnings=["no tick yet"])
    return state
