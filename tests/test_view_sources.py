"""The view's sources: the frames' envelope, and a recording's playhead.

References come from outside the code under test: numpy's own min and max of
the rows a frame covers (computed here, per channel, with plain slicing), and
the recording's rows read with the csv module on their own.
"""

from __future__ import annotations

import csv
import json
import math
import time
import tomllib

import numpy as np
import pytest

from hapticlab.errors import HapticlabError, ParameterError
from hapticlab.runtime.recording import RecordingWriter
from hapticlab.view.frames import CHANNELS, binned_points, envelope, numbers
from hapticlab.view.sources import RecordingSource, nearest_index

SCENARIO = """\
[device]
preset = "kth-ballscrew"

[controller]
architecture = "current-loop-impedance"
omega1 = 300.0
omega2 = 250.0

[environment]
objects = [{ type = "wall", position = 0.02, side = 1, stiffness = 2.0e4, damping = 0.0 }]

[operator]
type = "hand"
motion = { type = "hold", level = 0.0 }

[simulation]
duration = 1.0
period = 0.001
"""


def test_the_envelope_is_every_rows_min_and_max_so_a_fast_oscillation_is_not_aliased():
    # 200 Hz sampled at 1 kHz, frames at 60 Hz: the newest row of each frame alone
    # would show an alias; the envelope must hold the whole +-1 swing in each frame
    t = np.arange(1000) * 1e-3
    block = np.column_stack([np.sin(2 * np.pi * 200 * t + 0.3), 2 * t, np.full_like(t, np.nan)])
    block[5, 1] = np.nan  # a NaN row in a channel that has numbers is skipped
    last, low, high = envelope(block[:17])
    rows = block[:17]
    assert last.tolist()[:2] == rows[-1].tolist()[:2]
    finite = rows[:, 1][~np.isnan(rows[:, 1])]
    assert low[0] == rows[:, 0].min() and high[0] == rows[:, 0].max()
    assert low[1] == finite.min() and high[1] == finite.max()
    assert math.isnan(low[2]) and math.isnan(high[2])  # no numbers at all: NaN, sent as null
    assert numbers(low)[2] is None and numbers(np.array([np.inf]))[0] is None
    # 200 Hz at 1 kHz takes five phases, 0.3 + 2 pi k / 5, all inside a 17-row frame: the
    # band spans their extremes, where the newest row alone would be one phase
    phases = np.sin(0.3 + 2 * np.pi * np.arange(5) / 5)
    assert high[0] == pytest.approx(phases.max(), abs=1e-12)
    assert low[0] == pytest.approx(phases.min(), abs=1e-12)


def test_binned_points_cover_every_row_once_with_numpys_min_and_max():
    rng = np.random.default_rng(3)
    t = np.arange(500) * 1e-3
    values = rng.normal(size=(500, 3))
    points = binned_points(t, values, 1 / 60)
    # the bins by their own definition: floor((t - t0) * 60)
    bins = np.floor((t - t[0]) * 60).astype(int)
    assert len(points) == len(np.unique(bins))
    for p, b in zip(points, np.unique(bins), strict=True):
        rows = values[bins == b]
        assert p["min"] == rows.min(axis=0).tolist()
        assert p["max"] == rows.max(axis=0).tolist()
        assert p["last"] == rows[-1].tolist()
        assert p["time_s"] == t[bins == b][-1]


def _recording(path, n=1500, end=True):
    from hapticlab.runtime.layout import TickLayout

    layout = TickLayout.for_run((), 1)
    meta = {"scenario_toml": SCENARIO, "scenario_dir": str(path.parent), "device_url": "sim",
            "rate_hz": 1000.0, "period_s": 1e-3, "architecture": "current-loop-impedance"}
    rows = np.zeros((n, layout.size))
    k = np.arange(n)
    rows[:, 0] = rows[:, -1] = k
    rows[:, layout.index("time_s")] = k * 1e-3
    rows[:, layout.index("measured_position_m")] = 0.02 * np.sin(2 * np.pi * 3 * k * 1e-3)
    rows[:, layout.index("measured_force_N")] = np.where(k % 7 == 0, np.nan, np.cos(k * 1e-2))
    rows[:, layout.index("duty_commanded")] = k / n
    rows[:, layout.index("environment.0.position_m")] = 0.02
    rows[:, layout.index("environment.0.stiffness_N_per_m")] = 2.0e4
    with RecordingWriter(path, layout.columns, meta) as w:
        w.write_rows(rows)
        if end:
            w.close({"jitter_us": {"p50": 3.0, "p99": 9.0, "p999": float("nan"), "max": 20.5},
                     "cpu_load": 0.5})
        else:
            w.abort()
    return path


def _csv_rows(path):
    with open(path, newline="") as f:
        lines = [line for line in f if not line.startswith("#")]
    reader = csv.reader(lines)
    header = next(reader)
    return header, [[float(v) for v in row] for row in reader]


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_a_seek_lands_on_the_row_nearest_the_time_asked(tmp_path):
    path = _recording(tmp_path / "rec.csv")
    header, rows = _csv_rows(path)
    times = np.array([r[header.index("time_s")] for r in rows])
    src = RecordingSource(path)
    for asked in (0.0, 0.73149, 0.7316, 1.2345, 1.499, 1.4995):
        reply = src.control({"type": "seek", "time_s": asked})
        want = int(np.argmin(np.abs(times - asked)))  # the nearest by brute force
        assert reply["tick"] == rows[want][0], asked
        state = src.state()
        assert state["tick"] == rows[want][0]
        # the view's position is the measured one (the encoder's), not the true one
        assert state["position_m"] == rows[want][header.index("measured_position_m")]
        f = src.frame()
        assert f["scope"]["last"][CHANNELS.index("position_m")] == \
            rows[want][header.index("measured_position_m")]
        assert json.loads(json.dumps(f, allow_nan=False)) == f  # strict JSON
    assert nearest_index(times, -5.0) == 0 and nearest_index(times, 99.0) == len(times) - 1


def test_playing_advances_by_wall_time_times_speed_and_each_frame_covers_its_rows(tmp_path):
    path = _recording(tmp_path / "rec.csv")
    header, rows = _csv_rows(path)
    force = np.array([r[header.index("measured_force_N")] for r in rows])
    clock = Clock()
    src = RecordingSource(path, clock=clock)
    src.control({"type": "seek", "time_s": 0.2})
    src.frame()
    src.control({"type": "speed", "factor": 0.5})
    src.control({"type": "play"})
    clock.now += 0.1  # half speed: 50 ms of the recording, ticks 201..250
    f = src.frame()
    assert f["state"]["tick"] == 250
    covered = force[201:251]
    i = CHANNELS.index("force_N")
    assert f["scope"]["min"][i] == np.nanmin(covered)
    assert f["scope"]["max"][i] == np.nanmax(covered)
    assert src.frame() is None  # no time passed: nothing new
    src.control({"type": "pause"})
    clock.now += 1.0
    assert src.frame() is None and src.state()["tick"] == 250
    # NaN force rows are sent as null, never as a number
    src.control({"type": "seek", "time_s": 0.7})
    assert src.frame()["state"]["force_N"] is None
    assert src.state()["jitter_us"] == {"p50": 3.0, "p99": 9.0, "p999": None, "max": 20.5}


@pytest.mark.parametrize("msg, words", [
    ({"type": "seek", "time_s": 7.0}, "within the recording"),
    ({"type": "seek", "time_s": "soon"}, "finite number"),
    ({"type": "seek"}, "missing"),
    ({"type": "speed", "factor": 0.0}, "from 0.01 to 100"),
    ({"type": "set", "target": "environment.0.stiffness", "value": 1.0}, "recording"),
    ({"type": "warp"}, "must be one of play, pause, seek, speed"),
    ([1, 2], "JSON object"),
])
def test_bad_messages_to_a_recording_are_refused_and_change_nothing(tmp_path, msg, words):
    src = RecordingSource(_recording(tmp_path / "rec.csv"))
    src.control({"type": "seek", "time_s": 0.5})
    with pytest.raises(ParameterError, match=words):
        src.control(msg)
    assert src.state()["tick"] == 500


def test_a_truncated_recording_is_viewed_with_a_warning_and_a_missing_one_refused(tmp_path):
    src = RecordingSource(_recording(tmp_path / "cut.csv", end=False))
    assert any("no end line" in w for w in src.state()["warnings"])
    assert src.state()["jitter_us"]["p50"] is None  # no end summary: no figure, not a guess
    with pytest.raises(HapticlabError, match="cannot read recording"):
        RecordingSource(tmp_path / "nothing.csv")


def test_the_scene_of_a_recording_comes_from_its_scenario(tmp_path):
    src = RecordingSource(_recording(tmp_path / "rec.csv"))
    scene = src.scene()
    # the thesis device's end stops (kth-ballscrew preset) and the scenario's one wall
    from hapticlab.device.presets import get_preset

    stops = get_preset("kth-ballscrew").end_stops
    assert scene["travel_m"] == [stops.lower_end_stop, stops.upper_end_stop]
    assert scene["objects"] == [{"kind": "wall", "side": 1.0, "position_m": 0.02}]
    assert scene["hand_draggable"] is False and scene["tunables"] == []


#: the columns of a format-1 recording (hapticlab before issue 18), written out here: the
#: live names then, when ``position_m`` was the MEASURED position and ``true_current_A`` the
#: true current
FORMAT_1_COLUMNS = (
    "tick", "time_s", "wall_time_s", "tick_duration_s", "position_m", "velocity_m_per_s",
    "current_A", "force_N", "environment_force_N", "duty_controller", "duty", "force_scale",
    "fresh", "fault", "overruns", "true_position_m", "true_velocity_m_per_s", "true_current_A",
    "hand_force_N", "hand_position_m", "environment.0.position_m",
    "environment.0.stiffness_N_per_m", "environment.0.damping_N_s_per_m", "stamp")


@pytest.mark.parametrize("true_current", [True, False])
def test_a_format_1_recording_is_viewed_with_its_measured_readings_as_measured(tmp_path,
                                                                               true_current):
    """A recording of format 1, written here by hand: the view shows its ``position_m``,
    ``force_N`` and ``duty`` (the measured position, the force sensor, the duty sent), not
    its true position, and the motor's force from its ``true_current_A`` (k_t/P = 52.5e-3 /
    (0.009 / 2 pi) N/A, the thesis's listing), or from its measured ``current_A`` where
    the true one is NaN (a real device)."""
    n = 50
    k = np.arange(n, dtype=float)
    cols = {c: np.zeros(n) for c in FORMAT_1_COLUMNS}
    cols["tick"] = cols["stamp"] = k
    cols["time_s"] = k * 1e-3
    cols["position_m"] = 0.01 + 1e-5 * k          # measured
    cols["true_position_m"] = 0.03 - 1e-5 * k     # true: elsewhere, so the two differ
    cols["force_N"] = 2.0 + 0.1 * k
    cols["duty"] = 0.005 * k
    cols["duty_controller"] = 0.007 * k
    cols["current_A"] = 0.5 + 0.01 * k            # measured
    cols["true_current_A"] = 1.5 + 0.02 * k if true_current else np.full(n, np.nan)
    cols["environment_force_N"] = -3.0 * k
    cols["force_scale"] = np.ones(n)
    cols["environment.0.position_m"] = np.full(n, 0.02)
    cols["environment.0.stiffness_N_per_m"] = np.full(n, 2.0e4)
    meta = {"scenario_toml": SCENARIO, "scenario_dir": str(tmp_path), "device_url": "sim",
            "rate_hz": 1000.0, "period_s": 1e-3}
    lines = ["# hapticlab recording 1", "# meta: " + json.dumps(meta), ",".join(FORMAT_1_COLUMNS)]
    lines += [",".join(repr(float(cols[c][i])) for c in FORMAT_1_COLUMNS) for i in range(n)]
    lines.append("# end: " + json.dumps({"recorded_rows": n}))
    path = tmp_path / "old.csv"
    path.write_text("\n".join(lines) + "\n")
    src = RecordingSource(path)
    src.control({"type": "seek", "time_s": 0.03})
    state = src.state()
    assert state["tick"] == 30
    assert state["position_m"] == cols["position_m"][30]
    assert state["force_N"] == cols["force_N"][30]
    assert state["current_A"] == cols["current_A"][30]
    assert state["duty"] == cols["duty"][30]
    assert state["duty_controller"] == cols["duty_controller"][30]
    assert state["environment_force_N"] == cols["environment_force_N"][30]
    kfc = 52.5e-3 / (0.009 / (2 * math.pi))
    current = cols["true_current_A" if true_current else "current_A"][30]
    assert state["motor_force_N"] == pytest.approx(kfc * current, rel=1e-12)
    assert state["drive"]["motor_force_from"] == ("true current" if true_current
                                                   else "measured current")


def test_a_live_sources_frames_cover_every_row_once_with_its_min_and_max(tmp_path):
    """Frames drained from a real run, against the rows the run's own consumer kept."""
    from hapticlab.runtime.live import LiveRun
    from hapticlab.scenario import scenario_from_dict
    from hapticlab.view.sources import LiveSource

    scenario = scenario_from_dict(tomllib.loads(SCENARIO.replace(
        '{ type = "hold", level = 0.0 }', '{ type = "sine", amplitude = 0.03, frequency = 2.0 }')))
    run = LiveRun(scenario, device="sim", duration=1.0, keep=True, wait="sleep")
    source = LiveSource(run)
    assert source.frame() is None and source.state()["warnings"] == ["no tick yet"]
    frames = []
    with run:
        while not source.ended:
            f = source.frame()
            if f is not None:
                frames.append(f)
            time.sleep(1 / 60)
    f = source.frame()
    if f is not None:
        frames.append(f)
    recorded = dict(run.rows())
    # each scope channel from the row's column of that meaning (hapticlab.signals.COLUMNS):
    # the view shows what the law saw, the measured readings, and the duties either side
    # of the safety stage
    rows = {"position_m": recorded["measured_position_m"],
            "force_N": recorded["measured_force_N"],
            "current_A": recorded["measured_current_A"],
            "duty": recorded["duty_commanded"],
            "duty_controller": recorded["controller.duty_command"]}
    # the applied force, worked out here from the thesis's listing (kth-ballscrew,
    # presets.py): k_t = 52.5e-3 N*m/A over the screw's P = 0.009 / (2 pi) m/rad, times
    # the sim device's true current (current_A: the true one, the measured one lags)
    assert np.all(np.isfinite(recorded["current_A"]))
    rows["motor_force_N"] = 52.5e-3 / (0.009 / (2 * math.pi)) * recorded["current_A"]
    # what the loop asked of the device: the law's force (at the measured state, the one
    # it renders) under the safety envelope
    rows["force_asked_N"] = recorded["measured_environment_force_N"] * recorded["force_scale"]
    ticks = recorded["tick"]
    assert frames[-1]["state"]["tick"] == ticks[-1]
    previous = -1
    for f in frames:
        tick = f["state"]["tick"]
        covered = (ticks > previous) & (ticks <= tick)
        assert covered.any()
        for n, column in enumerate(CHANNELS):
            values = rows[column][covered]
            finite = values[np.isfinite(values)]
            want = (finite.min(), finite.max()) if finite.size else (None, None)
            got = (f["scope"]["min"][n], f["scope"]["max"][n])
            last = rows[column][ticks == tick][0]
            if column in ("motor_force_N", "force_asked_N"):  # products: rounding may differ
                assert got == pytest.approx(want, rel=1e-12, abs=1e-12), (tick, column)
                assert f["scope"]["last"][n] == pytest.approx(last, rel=1e-12, abs=1e-12)
                continue
            assert got == want, (tick, column)
            assert f["scope"]["last"][n] == (last if math.isfinite(last) else None)
        assert f["state"]["position_m"] == rows["position_m"][ticks == tick][0]
        previous = tick
    # consecutive frames share no row and together hold them all
    assert sum(1 for _ in frames) <= len(ticks)
    assert [p["time_s"] for p in source.history()["points"]] == \
        [f["scope"]["time_s"] for f in frames]


def test_a_sliders_change_computes_no_bounds_and_the_next_scene_has_the_new_ones(monkeypatch):
    """A change from the page is validated (the guard judges the new scene and its ramp)
    but the sliders' stable ranges around it (a bisection search a tunable, ~1 s for a
    scene here) are not searched for until a page asks for /scene: searched at every
    change, they once held the view's server ~1 s a slider step, /state unanswered."""
    from hapticlab.runtime import stability_guard as guard
    from hapticlab.runtime.live import LiveRun
    from hapticlab.runtime.safety import SafetyLimits
    from hapticlab.scenario import scenario_from_dict
    from hapticlab.view.sources import LiveSource

    searched = []
    search = guard.tunable_bounds

    def counted(controller, targets=None):
        searched.append(targets)
        return search(controller, targets)

    monkeypatch.setattr(guard, "tunable_bounds", counted)
    scenario = scenario_from_dict(tomllib.loads(SCENARIO.replace("duration = 1.0",
                                                                 "duration = 60.0")))
    hold = SafetyLimits(max_missed=1_000_000)  # a loaded machine's stall is not tested here
    run = LiveRun(scenario, device="sim", safety=hold, wait="sleep")
    source = LiveSource(run)
    target = "environment.0.stiffness"
    with run:
        for value in (2.1e4, 2.2e4, 2.3e4):
            assert source.control({"type": "set", "target": target, "value": value})["ok"]
            # the value the message gave, read back through /state's params
            assert source.state()["params"][target] == value
        assert searched == []
        assert run.controller.environment.objects[0].stiffness == 2.3e4
        sliders = {t["target"]: t for t in source.scene()["tunables"]}
        assert searched  # /scene searched them, around the scene as it is now
        fresh = search(run.controller, [target])[target]
        assert sliders[target]["value"] == 2.3e4
        assert sliders[target]["bound_upper"] == fresh.upper
        run.stop()
