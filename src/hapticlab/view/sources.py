"""Where the view's frames come from: a live run, or a recording played back.

Both sources have one interface, which the server (:mod:`.server`) calls from
its one asyncio thread only (so neither needs a lock):

* ``scene()``: the static description (``GET /scene``);
* ``frame()``: the next frame, or None when nothing new happened; called once
  per graphics tick by the server's broadcast task;
* ``history()``: the last ``scope_window_s`` of scope points, and the state;
* ``state()``: STATE (``GET /state``);
* ``control(msg)``: apply one control message; bad input raises
  :class:`hapticlab.errors.HapticlabError` with a sentence for the user;
* ``ended``, ``summary``, ``history_version`` (raised by a seek: the server
  sends the history again to every page).

The message formats are in docs/view.md; what a frame holds, and why it is an
envelope of every row rather than the newest one, in :mod:`.frames`.
"""

from __future__ import annotations

import collections
import math
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HapticlabError, ParameterError
from .frames import (
    CHANNELS,
    SCOPES,
    binned_points,
    clean,
    empty_state,
    envelope,
    number,
    point,
    row_state,
)

#: how often a live source reads the loop's health (s): its histogram is 800 kB, too much
#: to copy at every frame on a machine whose other core runs the loop
HEALTH_INTERVAL_S = 0.25
#: rows read from the ring at a time (a frame at 60 Hz holds about 17 at 1 kHz)
CHUNK_ROWS = 4096
SPEED_BOUNDS = (0.01, 100.0)


# -- messages --------------------------------------------------------------------------
def _type(msg: Any) -> str:
    if not isinstance(msg, dict):
        raise ParameterError(f"control message {msg!r} is not allowed: must be a JSON object "
                             'with a "type"')
    kind = msg.get("type")
    if not isinstance(kind, str):
        raise ParameterError(f'control message "type" = {kind!r} is not allowed: must be a '
                             "string")
    return kind


def _number_field(msg: dict, name: str, nullable: bool = False) -> float | None:
    kind = msg["type"]
    if name not in msg:
        raise ParameterError(f'"{kind}" message: the field "{name}" is missing')
    value = msg[name]
    if value is None and nullable:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or (isinstance(value, int) and abs(value) > 1e308) or not math.isfinite(value):
        allowed = "a finite number or null" if nullable else "a finite number"
        raise ParameterError(f'"{kind}" message: "{name}" = {value!r} is not allowed: must '
                             f"be {allowed}")
    return float(value)


def _unknown(kind: str, allowed: tuple[str, ...]) -> ParameterError:
    return ParameterError(f'control message type "{kind}" is not allowed here: must be one '
                          f"of {', '.join(allowed)}")


def _summary_number(value: Any) -> float | None:
    """A number from a recording's JSON, where NaN and infinities are strings."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return number(value)


# -- live ------------------------------------------------------------------------------
#: the geometry the view draws, where an object has it (m; ``count`` a number)
_GEOMETRY = ("lower", "upper", "spacing", "wavelength", "count", "peak_depth", "snap_depth",
             "bottom_depth")


def scene_object(obj) -> dict:
    """How the view draws one environment object: its ``kind``, ``side`` (+1/-1 for a
    wall or button, else 0), ``position_m`` and the geometry it has (``lower_m``,
    ``upper_m``, ``spacing_m``, ``wavelength_m``, ``count``, ``peak_depth_m`` ...)."""
    out = {"kind": obj.kind, "side": float(getattr(obj, "side", 0.0)),
           "position_m": number(getattr(obj, "position", None))}
    for name in _GEOMETRY:
        value = getattr(obj, name, None)
        if value is not None:
            out[name if name == "count" else f"{name}_m"] = number(value)
    return out


class LiveSource:
    """Frames of a running :class:`hapticlab.runtime.live.LiveRun`.

    It reads the run's row ring with its own cursor (the run's consumer thread,
    which records, keeps its own), so the view never holds the recorder back and
    the loop never waits for either: it only ever writes.
    """

    mode = "live"
    CONTROLS = ("set", "estop", "clear_fault", "hand")

    def __init__(self, run, frame_hz: float = 60.0, scope_window_s: float = 10.0) -> None:
        self.run = run
        self.frame_hz = float(frame_hz)
        self.scope_window_s = float(scope_window_s)
        columns = run.layout.columns
        self._columns = columns
        self._channels = np.array([columns.index(c) for c in CHANNELS])
        self._block = np.empty((CHUNK_ROWS, len(columns)))
        self._cursor = 0
        self._lost = 0
        self._seq = 0
        self._last_row: dict | None = None
        self._points: collections.deque[dict] = collections.deque()
        self._health: dict | None = None
        self._health_at = -math.inf
        self._tunables: list[dict] | None = None
        self._sides = [float(getattr(o, "side", 0.0)) for o in run.controller.environment.objects]
        self.history_version = 0

    # -- reading ----------------------------------------------------------------------
    def scene(self) -> dict:
        run = self.run
        stops = run.controller.device.end_stops
        return {
            "mode": self.mode, "architecture": run.controller.name,
            "device_url": run.url.text, "rate_hz": number(run.rate_hz),
            "travel_m": [number(stops.lower_end_stop), number(stops.upper_end_stop)],
            "objects": [scene_object(o) for o in run.controller.environment.objects],
            "tunables": self.tunables(refresh=True),
            "scopes": [dict(s) for s in SCOPES], "channels": list(CHANNELS),
            "scope_window_s": self.scope_window_s,
            "hand_draggable": bool(run.hand_draggable),
            "hand_not_draggable_why": None if run.hand_draggable else _why_not_draggable(run),
            "frame_hz": self.frame_hz,
        }

    def tunables(self, refresh: bool = False) -> list[dict]:
        if refresh or self._tunables is None:
            self._tunables = clean(self.run.tunables())
        return self._tunables

    def frame(self) -> dict | None:
        """The rows published since the last call, as one frame (None if there are none)."""
        views = self.run.views
        if views is None:  # the run has not started yet (the server binds first)
            return None
        count = 0
        low = high = last = None
        while True:
            n, lost = views.rows.drain(self._cursor, self._block)
            self._lost += lost
            self._cursor += lost + n
            if n == 0:
                break
            rows = self._block[:n, self._channels]
            last_c, low_c, high_c = envelope(rows)
            low = low_c if low is None else np.fmin(low, low_c)
            high = high_c if high is None else np.fmax(high, high_c)
            last = last_c
            self._last_row = dict(zip(self._columns, self._block[n - 1].tolist(), strict=True))
            count += n
            if n < CHUNK_ROWS:
                break
        if count == 0:
            return None
        t = self._last_row["time_s"]
        p = point(t, last, low, high)
        self._points.append(p)
        while self._points and self._points[0]["time_s"] < t - self.scope_window_s:
            self._points.popleft()
        self._seq += 1
        return {"type": "frame", "seq": self._seq, "state": self.state(), "scope": p}

    def history(self) -> dict:
        return {"type": "history", "points": list(self._points), "state": self.state()}

    def _health_now(self) -> dict | None:
        now = time.monotonic()
        if self.run.views is None:
            return None
        if self._health is None or now - self._health_at > HEALTH_INTERVAL_S or self.ended:
            self._health = clean(self.run.summary if self.ended else self.run.health())
            self._health_at = now
            self.tunables(refresh=True)
        return self._health

    def state(self) -> dict:
        run = self.run
        if self._last_row is None:
            state = empty_state(self.mode, self._sides)
        else:
            state = row_state(self._last_row, self._sides)
            state["mode"] = self.mode
            state["warnings"] = []
        health = self._health_now() or {}
        state["hand_target_m"] = number(run.hand_target_m)
        state["faults"] = health.get("faults", [])
        state["jitter_us"] = health.get("jitter_us", {"p50": None, "p99": None, "p999": None,
                                                     "max": None})
        state["overruns"] = health.get("overruns")
        state["cpu_load"] = health.get("cpu_load")
        state["rate_hz"] = number(run.rate_hz)
        state["measured_rate_hz"] = number(health.get("measured_rate_hz"))
        state["params"] = {t["target"]: t["value"] for t in self.tunables()}
        state["running"] = self._last_row is not None and not self.ended  # ticking
        state["warnings"] = state["warnings"] + list(health.get("warnings", []))
        if self._lost:
            state["warnings"].append(f"the view fell behind and skipped {self._lost} row(s); "
                                     "the scopes miss them (the recording does not)")
        return state

    @property
    def ended(self) -> bool:
        return self.run.summary is not None

    @property
    def summary(self) -> dict | None:
        return None if self.run.summary is None else clean(self.run.summary)

    # -- control ----------------------------------------------------------------------
    def control(self, msg: Any) -> dict:
        kind = _type(msg)
        run = self.run
        if kind == "set":
            target = msg.get("target")
            if not isinstance(target, str):
                raise ParameterError(f'"set" message: "target" = {target!r} is not allowed: '
                                     "must be a tunable's name (GET /scene lists them)")
            value = _number_field(msg, "value")
            run.set_tunable(target, value)
            self.tunables(refresh=True)
            return {"ok": True, "target": target, "value": value}
        if kind == "estop":
            run.emergency_stop()
            return {"ok": True}
        if kind == "clear_fault":
            run.clear_fault()
            return {"ok": True}
        if kind == "hand":
            position = _number_field(msg, "position_m", nullable=True)
            run.set_hand_target(position)
            return {"ok": True, "position_m": position}
        if kind in RecordingSource.CONTROLS:
            raise ParameterError(f'"{kind}" is for a recording\'s view; this view is of a live '
                                 "run")
        raise _unknown(kind, self.CONTROLS)


def _why_not_draggable(run) -> str:
    if run.url.scheme != "sim":
        return (f"the hand can be dragged on the sim device only; this run drives "
                f"{run.url.text}, whose hand is a real one")
    return ("the hand can be dragged only when the scenario's operator is a hand; this "
            f"scenario's operator is a {getattr(run.scenario.operator, 'kind', 'force')} input")


# -- recording -------------------------------------------------------------------------
class RecordingSource:
    """Frames of a recording (``hapticlab run --record``) played back.

    One playhead per server, shared by every page: play, pause, seek and speed
    messages move it for everyone. While playing it advances by wall time times
    the speed; at the end it stops. ``clock`` (s, monotonic) is the wall clock.
    """

    mode = "recording"
    CONTROLS = ("play", "pause", "seek", "speed")

    def __init__(self, path: str | Path, frame_hz: float = 60.0, scope_window_s: float = 10.0,
                 clock=time.monotonic) -> None:
        from ..runtime.recording import read_recording

        self.recording = rec = read_recording(path)
        self.frame_hz = float(frame_hz)
        self.scope_window_s = float(scope_window_s)
        self._clock = clock
        name = str(rec.path)
        missing = [c for c in ("tick", "time_s", *CHANNELS) if c not in rec.data]
        if missing:
            raise HapticlabError(f"{name!r} lacks the column(s) {', '.join(missing)}: it is not "
                                 "a recording of hapticlab run")
        if rec.rows == 0:
            raise HapticlabError(f"{name!r} holds no rows (the run ended before its first "
                                 "tick): there is nothing to view")
        self.time_s = rec.data["time_s"]
        if np.any(np.diff(self.time_s) <= 0) or not np.all(np.isfinite(self.time_s)):
            raise HapticlabError(f"{name!r}: its time_s column does not increase row by row; "
                                 "the file is damaged")
        self._values = np.column_stack([rec.data[c] for c in CHANNELS])
        self.period = _period(rec, self.time_s)
        self.duration_s = float(self.time_s[-1] - self.time_s[0])
        self.warnings = list(rec.warnings())
        self._n_objects = sum(1 for c in rec.columns if c.startswith("environment.")
                              and c.endswith(".position_m"))
        self._objects: list[dict] | None = None  # the scenario's, where it can be rebuilt
        self._travel, self._sides = self._geometry()
        self._index = 0
        self._sent_index: int | None = None
        self._playing = False
        self._speed = 1.0
        self._wall = clock()
        self._t = float(self.time_s[0])
        self._seq = 0
        self.history_version = 0
        end = rec.end or {}
        self._jitter = {k: _summary_number((end.get("jitter_us") or {}).get(k))
                        for k in ("p50", "p99", "p999", "max")}
        self._cpu_load = _summary_number(end.get("cpu_load"))
        self._measured_rate = _summary_number(end.get("measured_rate_hz"))  # newer recordings
        self._faults = [clean({"time_s": _summary_number(e.get("time_s")),
                               "tick": e.get("tick"), "cause": e.get("cause")})
                        for e in rec.events if e.get("kind") == "fault"]
        self.ended = False
        self.summary = None

    def _geometry(self) -> tuple[list[float | None], list[float]]:
        """The travel and the walls' sides, from the scenario the meta holds; failing that,
        from the rows, with a warning."""
        from ..scenario import scenario_from_dict

        meta = self.recording.meta
        objects0 = [number(self.recording.data[f"environment.{n}.position_m"][0])
                    for n in range(self._n_objects)]
        try:
            data = tomllib.loads(meta["scenario_toml"])
            base = Path(str(meta.get("scenario_dir") or "."))
            scenario = scenario_from_dict(data, base_dir=base, source="recording meta")
            stops = scenario.device.end_stops
            sides = [float(getattr(o, "side", 0.0)) for o in scenario.environment.objects]
            if len(sides) != self._n_objects:
                raise HapticlabError(f"the scenario has {len(sides)} object(s), the rows "
                                     f"{self._n_objects}")
            self._objects = [scene_object(o) for o in scenario.environment.objects]
            return [number(stops.lower_end_stop), number(stops.upper_end_stop)], sides
        except (HapticlabError, KeyError, TypeError, tomllib.TOMLDecodeError) as err:
            pos = self.recording.data["position_m"]
            finite = pos[np.isfinite(pos)]
            walls = [p for p in objects0 if p is not None]
            span = [*finite.tolist(), *walls] or [0.0]
            lo, hi = min(span), max(span)
            margin = max(0.1 * (hi - lo), 1e-3)
            self.warnings.append(
                f"the recording's scenario could not be rebuilt ({err}): the travel drawn is "
                "the recorded positions' span, not the device's end stops, and each wall's "
                "side is guessed from its position's sign")
            return [lo - margin, hi + margin], [1.0 if (p or 0.0) >= 0 else -1.0
                                                for p in objects0]

    # -- reading ----------------------------------------------------------------------
    def scene(self) -> dict:
        meta = self.recording.meta
        objects = [dict(self._objects[n] if self._objects else {"kind": "wall", "side": side},
                        position_m=number(
                            self.recording.data[f"environment.{n}.position_m"][0]))
                   for n, side in enumerate(self._sides)]
        return {
            "mode": self.mode, "architecture": meta.get("architecture"),
            "device_url": meta.get("device_url"), "rate_hz": _summary_number(
                meta.get("rate_hz")) or number(1.0 / self.period),
            "travel_m": self._travel, "objects": objects, "tunables": [],
            "scopes": [dict(s) for s in SCOPES], "channels": list(CHANNELS),
            "scope_window_s": self.scope_window_s, "hand_draggable": False,
            "hand_not_draggable_why": "a recording's hand cannot be moved",
            "duration_s": self.duration_s, "start_time_s": float(self.time_s[0]),
            "period_s": self.period, "frame_hz": self.frame_hz,
            "warnings": list(self.warnings),
        }

    def _advance(self) -> None:
        now = self._clock()
        if self._playing:
            self._t += (now - self._wall) * self._speed
            if self._t >= self.time_s[-1]:
                self._t = float(self.time_s[-1])
                self._playing = False
            # the row nearest the playhead, as a seek lands (wall time is not a whole
            # number of periods)
            self._index = nearest_index(self.time_s, self._t)
        self._wall = now

    def frame(self) -> dict | None:
        self._advance()
        k = self._index
        if self._sent_index == k:
            return None
        # the rows since the last frame when playing forward; after a seek, the one row
        first = k if self._sent_index is None or self._sent_index > k \
            else self._sent_index + 1
        last, low, high = envelope(self._values[first:k + 1])
        self._sent_index = k
        self._seq += 1
        return {"type": "frame", "seq": self._seq, "state": self.state(),
                "scope": point(self.time_s[k], last, low, high)}

    def history(self) -> dict:
        # the playhead as the last frame left it (advancing it here would skip rows in
        # the frames of the pages already open)
        k = self._index
        lo = int(np.searchsorted(self.time_s, self.time_s[k] - self.scope_window_s, "right"))
        points = binned_points(self.time_s[lo:k + 1], self._values[lo:k + 1],
                               1.0 / self.frame_hz)
        return {"type": "history", "points": points, "state": self.state()}

    def state(self) -> dict:
        rec = self.recording
        k = self._index
        row = {c: rec.data[c][k] for c in rec.columns}
        state = row_state(row, self._sides)
        tick = state["tick"]
        state.update({
            "mode": self.mode, "hand_target_m": None,
            "faults": [f for f in self._faults if f["tick"] is not None and f["tick"] <= tick],
            "jitter_us": dict(self._jitter),
            "overruns": None if number(row.get("overruns")) is None else int(row["overruns"]),
            "cpu_load": self._cpu_load,
            "measured_rate_hz": self._measured_rate,
            "rate_hz": _summary_number(rec.meta.get("rate_hz")),
            "params": {}, "running": False, "playing": self._playing,
            "speed": self._speed, "duration_s": self.duration_s,
            "warnings": list(self.warnings),
        })
        return state

    # -- control ----------------------------------------------------------------------
    def control(self, msg: Any) -> dict:
        kind = _type(msg)
        self._advance()
        if kind == "play":
            if self._index >= len(self.time_s) - 1:  # at the end: play from the start
                self._seek_index(0)
            self._playing = True
            return {"ok": True, "playing": True}
        if kind == "pause":
            self._playing = False
            return {"ok": True, "playing": False}
        if kind == "seek":
            t = _number_field(msg, "time_s")
            first, final = float(self.time_s[0]), float(self.time_s[-1])
            if not first - self.period <= t <= final + self.period:
                raise ParameterError(f'"seek" message: "time_s" = {t!r} is not allowed: must '
                                     f"be within the recording, {first:g} to {final:g} s")
            self._seek_index(nearest_index(self.time_s, t))
            return {"ok": True, "time_s": float(self.time_s[self._index]),
                    "tick": int(self.recording.data["tick"][self._index])}
        if kind == "speed":
            factor = _number_field(msg, "factor")
            lo, hi = SPEED_BOUNDS
            if not lo <= factor <= hi:
                raise ParameterError(f'"speed" message: "factor" = {factor!r} is not allowed: '
                                     f"must be from {lo:g} to {hi:g}")
            self._speed = factor
            return {"ok": True, "factor": factor}
        if kind in LiveSource.CONTROLS:
            raise ParameterError(f'"{kind}" acts on a live run; this view is of a recording, '
                                 "which cannot be changed")
        raise _unknown(kind, self.CONTROLS)

    def _seek_index(self, k: int) -> None:
        self._index = k
        self._t = float(self.time_s[k])
        self._sent_index = None  # the next frame is this one row
        self.history_version += 1


def nearest_index(time_s: np.ndarray, t: float) -> int:
    """The index of the row whose time is nearest ``t`` (the earlier one on a tie)."""
    right = int(np.searchsorted(time_s, t, "left"))
    if right <= 0:
        return 0
    if right >= len(time_s):
        return len(time_s) - 1
    return right - 1 if t - time_s[right - 1] <= time_s[right] - t else right


def _period(rec, time_s: np.ndarray) -> float:
    period = _summary_number(rec.meta.get("period_s"))
    if period is not None and period > 0:
        return period
    return float(np.median(np.diff(time_s))) if len(time_s) > 1 else 1e-3
