"""Where the view's frames come from: a live run, or a recording played back.

Both sources have one interface, which the server (:mod:`.server`) calls from
its one asyncio thread only (so neither needs a lock), but for ``scene()``:

* ``scene()``: the static description (``GET /scene``), called from the server's
  scene thread (a live run's sliders' ranges take seconds to search): it only reads;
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
from ..tunables import scene_tunables
from .frames import (
    CHANNELS,
    COLUMNS,
    FORCE_CONVENTION,
    LIMIT_WORDS,
    SCOPES,
    Drive,
    binned_points,
    clean,
    drive_limits,
    empty_state,
    envelope,
    force_asked,
    limit_names,
    motor_current,
    motor_force,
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
#: the most scope points a recording's history holds (its whole span, binned)
HISTORY_POINTS = 2000
#: what a recording must hold (the view's names, :data:`.frames.COLUMNS`); others the view
#: shows where present
REQUIRED = ("tick", "time_s", "position_m", "force_N", "environment_force_N", "current_A",
            "duty")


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


def channel_block(get, drive: Drive | None) -> tuple[np.ndarray, np.ndarray]:
    """The scope channels (rows by :data:`CHANNELS`) and each row's drive-limit bits, from
    ``get(name)``: the column the view calls ``name`` (a key of COLUMNS) as an array."""
    current = motor_current(get("true_current_A"), get("current_A"))
    derived = {"motor_force_N": motor_force(current, drive),
               "force_asked_N": force_asked(get("environment_force_N"), get("force_scale"),
                                            get("fault"))}
    values = np.column_stack([derived[c] if c in derived else get(c) for c in CHANNELS])
    bits = drive_limits(get("duty"), get("duty_controller"), current, get("fault"), drive)
    return values, bits


def drive_summary(bits: np.ndarray) -> dict:
    """STATE's ``drive`` figures over the rows since the previous frame: the limits any row
    was at, how many rows were at one, and how many rows there were."""
    union = int(np.bitwise_or.reduce(bits)) if bits.size else 0
    return {"limits_since_last_frame": limit_names(union),
            "rows_at_limit": int(np.count_nonzero(bits)), "rows": int(bits.size)}


#: the recorded event kinds the scopes mark, and what each mark says
MARKED_EVENTS = {"scene": "scene change", "fault": "fault", "clear": "fault cleared",
                 "hand": "hand"}


def marker(event: dict, label: str | None = None) -> dict | None:
    """A scope marker (``time_s``, ``kind``, ``label``) for a run's event; None if not one
    the scopes mark."""
    kind = event.get("kind")
    if kind not in MARKED_EVENTS or number(event.get("time_s")) is None:
        return None
    if label is None:
        label = MARKED_EVENTS[kind]
        if kind == "scene" and number(event.get("ramp_s")) is not None:
            label += f" (ramped over {event['ramp_s']:g} s)"
        elif event.get("cause"):
            label += f": {event['cause']}"
    return {"time_s": number(event["time_s"]), "kind": kind, "label": label}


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
        self._index = {name: columns.index(col) for name, col in COLUMNS.items()
                       if col in columns}
        self._drive = Drive.of(run.controller.device, run.safety.force_limit)
        self._block = np.empty((CHUNK_ROWS, len(columns)))
        self._drive_now = drive_summary(np.zeros(0, np.int64))
        self._labels: dict[int, str] = {}  # a scene event's tick: what the view changed
        self._cursor = 0
        self._lost = 0
        self._seq = 0
        self._last_row: dict | None = None
        self._points: collections.deque[dict] = collections.deque()
        self._health: dict | None = None
        self._health_at = -math.inf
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
            "tunables": self.tunables(),
            "scopes": [dict(s) for s in SCOPES], "channels": list(CHANNELS),
            "scope_window_s": self.scope_window_s,
            "hand_draggable": bool(run.hand_draggable),
            "hand_not_draggable_why": None if run.hand_draggable else _why_not_draggable(run),
            "frame_hz": self.frame_hz,
            "drive": self._drive.to_json(), "limit_words": dict(LIMIT_WORDS),
            "force_convention": FORCE_CONVENTION,
        }

    def tunables(self) -> list[dict]:
        """The sliders with their ranges ended at the stability bound around the scene as
        it is now (``LiveRun.tunables``): a search per tunable, 1-3 s for a new scene on
        this project's machines, so only ``scene()`` asks for it (a page reads it once, on
        load), never a change or a frame."""
        return clean(self.run.tunables())

    def params(self) -> dict[str, float | None]:
        """Each tunable's value in the scene now (``state()['params']``): read from the
        controller, no bound computed, so a slider's change costs its own validation only
        (the bounds of every tunable around each new scene once held /state ~1 s a change)."""
        return {t.target: number(t.value) for t in scene_tunables(self.run.controller)}

    def frame(self) -> dict | None:
        """The rows published since the last call, as one frame (None if there are none)."""
        views = self.run.views
        if views is None:  # the run has not started yet (the server binds first)
            return None
        count = 0
        low = high = last = None
        all_bits: list[np.ndarray] = []
        while True:
            n, lost = views.rows.drain(self._cursor, self._block)
            self._lost += lost
            self._cursor += lost + n
            if n == 0:
                break
            block = self._block[:n]
            rows, bits = channel_block(self._get(block), self._drive)
            all_bits.append(bits)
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
        self._drive_now = drive_summary(np.concatenate(all_bits))
        t = self._last_row[COLUMNS["time_s"]]
        p = point(t, last, low, high)
        self._points.append(p)
        while self._points and self._points[0]["time_s"] < t - self.scope_window_s:
            self._points.popleft()
        self._seq += 1
        return {"type": "frame", "seq": self._seq, "state": self.state(), "scope": p}

    def _get(self, block: np.ndarray):
        """``get(name)`` over ``block``'s rows: the column the view calls ``name``, NaN
        where the layout has none (a layout without a column the view names)."""
        def get(name: str) -> np.ndarray:
            n = self._index.get(name)
            return block[:, n] if n is not None else np.full(len(block), np.nan)
        return get

    def markers(self) -> list[dict]:
        """The run's scene changes and faults (and the hand taken or given back) within the
        scope window: each a ``time_s``, ``kind`` and ``label``."""
        # LiveRun notes its events in a list (appended to by the threads that make them;
        # a copy of a list is safe to take from another thread)
        events = list(getattr(self.run, "_events", ()))
        newest = number(self._last_row[COLUMNS["time_s"]]) if self._last_row else None
        out = []
        for event in events:
            m = marker(event, self._labels.get(event.get("tick")) if event.get("kind")
                       == "scene" else None)
            if m is not None and (newest is None or m["time_s"] >= newest - self.scope_window_s):
                out.append(m)
        return out

    def history(self) -> dict:
        return {"type": "history", "points": list(self._points), "state": self.state()}

    def _health_now(self) -> dict | None:
        now = time.monotonic()
        if self.run.views is None:
            return None
        if self._health is None or now - self._health_at > HEALTH_INTERVAL_S or self.ended:
            self._health = clean(self.run.summary if self.ended else self.run.health())
            self._health_at = now
        return self._health

    def state(self) -> dict:
        run = self.run
        if self._last_row is None:
            state = empty_state(self.mode, self._sides)
        else:
            state = row_state(self._last_row, self._sides, self._drive)
            state["drive"].update(self._drive_now)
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
        state["params"] = self.params()
        state["running"] = self._last_row is not None and not self.ended  # ticking
        state["markers"] = self.markers()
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
            events = getattr(run, "_events", [])
            if events and events[-1].get("kind") == "scene":  # the change just made
                self._labels[events[-1].get("tick")] = f"{target} = {value:g}"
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
        missing = [COLUMNS[c] for c in REQUIRED if COLUMNS[c] not in rec.data]
        if missing:
            raise HapticlabError(f"{name!r} lacks the column(s) {', '.join(missing)}: it is not "
                                 "a recording of hapticlab run")
        if rec.rows == 0:
            raise HapticlabError(f"{name!r} holds no rows (the run ended before its first "
                                 "tick): there is nothing to view")
        self.time_s = rec.data[COLUMNS["time_s"]]
        if np.any(np.diff(self.time_s) <= 0) or not np.all(np.isfinite(self.time_s)):
            raise HapticlabError(f"{name!r}: its time_s column does not increase row by row; "
                                 "the file is damaged")
        self.period = _period(rec, self.time_s)
        self.duration_s = float(self.time_s[-1] - self.time_s[0])
        self.warnings = list(rec.warnings())
        self._n_objects = sum(1 for c in rec.columns if c.startswith("environment.")
                              and c.endswith(".position_m"))
        self._objects: list[dict] | None = None  # the scenario's, where it can be rebuilt
        self._device = None  # the scenario's device, where it can be rebuilt
        self._travel, self._sides = self._geometry()
        force_limit = _summary_number(rec.meta.get("force_limit_N"))
        self._drive = None if self._device is None else Drive.of(self._device, force_limit)

        def get(name: str) -> np.ndarray:
            col = COLUMNS[name]
            return rec.data[col] if col in rec.data else np.full(rec.rows, np.nan)

        self._values, self._bits = channel_block(get, self._drive)
        self._markers = [m for m in (marker(e) for e in rec.events) if m is not None]
        self._whole: list[dict] | None = None  # the whole span's points, made once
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
        self._drive_now = drive_summary(self._bits[:1])

    def _geometry(self) -> tuple[list[float | None], list[float]]:
        """The travel and the walls' sides, from the scenario the meta holds; failing that,
        from the rows, with a warning."""
        from ..scenario import scenario_from_dict

        meta = self.recording.meta
        objects0 = [number(self.recording.data[f"environment.{n}.position_m"][0])
                    for n in range(self._n_objects)]
        try:
            text = meta.get("scenario_toml")
            if not isinstance(text, str):  # a run of a scenario made in Python, not a file
                raise HapticlabError("its meta holds no scenario file")
            data = tomllib.loads(text)
            base = Path(str(meta.get("scenario_dir") or "."))
            scenario = scenario_from_dict(data, base_dir=base, source="recording meta")
            stops = scenario.device.end_stops
            sides = [float(getattr(o, "side", 0.0)) for o in scenario.environment.objects]
            if len(sides) != self._n_objects:
                raise HapticlabError(f"the scenario has {len(sides)} object(s), the rows "
                                     f"{self._n_objects}")
            self._objects = [scene_object(o) for o in scenario.environment.objects]
            self._device = scenario.device
            return [number(stops.lower_end_stop), number(stops.upper_end_stop)], sides
        except (HapticlabError, KeyError, TypeError, tomllib.TOMLDecodeError) as err:
            pos = self.recording.data[COLUMNS["position_m"]]
            finite = pos[np.isfinite(pos)]
            walls = [p for p in objects0 if p is not None]
            span = [*finite.tolist(), *walls] or [0.0]
            lo, hi = min(span), max(span)
            margin = max(0.1 * (hi - lo), 1e-3)
            self.warnings.append(
                f"the recording's scenario could not be rebuilt ({err}): the travel drawn is "
                "the recorded positions' span, not the device's end stops, and each wall's "
                "side is guessed from its position's sign; without the device's figures "
                "the motor's force and its limits are not shown")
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
            "drive": None if self._drive is None else self._drive.to_json(),
            "limit_words": dict(LIMIT_WORDS), "force_convention": FORCE_CONVENTION,
            # a recording's scopes show all of it, the playhead marked (docs/view.md)
            "scope_span_s": [float(self.time_s[0]), float(self.time_s[-1])],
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
        self._drive_now = drive_summary(self._bits[first:k + 1])
        self._sent_index = k
        self._seq += 1
        return {"type": "frame", "seq": self._seq, "state": self.state(),
                "scope": point(self.time_s[k], last, low, high)}

    def history(self) -> dict:
        """The whole recording as scope points (each the envelope of the rows of one of at
        most :data:`HISTORY_POINTS` bins, at least a period wide), and the state at the
        playhead: a recording opens on all of its data, whatever its length."""
        if self._whole is None:
            span = float(self.time_s[-1] - self.time_s[0])
            self._whole = binned_points(self.time_s, self._values,
                                        max(self.period, span / HISTORY_POINTS))
        return {"type": "history", "points": self._whole, "state": self.state()}

    def state(self) -> dict:
        rec = self.recording
        k = self._index
        row = {c: rec.data[c][k] for c in rec.columns}
        state = row_state(row, self._sides, self._drive)
        state["drive"].update(self._drive_now)
        tick = state["tick"]
        state.update({
            "mode": self.mode, "hand_target_m": None,
            "faults": [f for f in self._faults if f["tick"] is not None and f["tick"] <= tick],
            "jitter_us": dict(self._jitter),
            "overruns": None if number(row.get(COLUMNS["overruns"])) is None
            else int(row[COLUMNS["overruns"]]),
            "cpu_load": self._cpu_load,
            "measured_rate_hz": self._measured_rate,
            "rate_hz": _summary_number(rec.meta.get("rate_hz")),
            "params": {}, "running": False, "playing": self._playing,
            "markers": self._markers,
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
                    "tick": int(self.recording.data[COLUMNS["tick"]][self._index])}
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
