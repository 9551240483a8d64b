"""Replay of recordings through the offline engine.

The "live" recordings here are offline runs written with the recording
writer: a scenario file whose ``[simulation]`` says directly what the live
run did (period 0.5 ms, 5 sub-steps, seed 7, start ramp 50 ms, start at
1 mm), while the meta carries the user's original file (period 1 ms, 5 s,
none of the rest) and the live run's settings as meta keys. The replay must
apply the meta to reproduce the reference; each of those settings moves the
positions by far more than the 1e-12 m tolerance (checked when the test was
written: seed 4.5e-6 m, ramp 4.5e-6 m, sub-steps 2e-10 m on the true
position, start 1e-3 m). The shifted recordings' reference figures (1 mm at
tick 500, 2 mm after a fault at tick 300) are the shifts the tests apply.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from hapticlab.errors import HapticlabError
from hapticlab.runtime.layout import BASE_COLUMNS
from hapticlab.runtime.recording import RecordingWriter
from hapticlab.runtime.replay import replay
from hapticlab.scenario import scenario_from_dict

SCENARIO = """
[device]
preset = "kth-ballscrew"
current_filter_cutoff = 1000.0
current_noise = 0.02

[controller]
architecture = "current-loop-impedance"
omega1 = 300.0
omega2 = 250.0

[environment]
objects = [{ type = "wall", position = 0.002, side = 1, stiffness = 1.0e5, damping = 0.0 }]

[operator]
{operator}

[simulation]
"""
HAND = """type = "hand"
stiffness = 2.0e4
damping = 50.0
motion = { type = "sine", amplitude = 0.01, frequency = 2.0 }"""
USER_FILE = SCENARIO.replace("{operator}", HAND) + "duration = 5.0\nperiod = 0.001\n"
PERIOD = 0.0005
TICKS = 1200
LIVE_SIMULATION = (f"duration = {TICKS * PERIOD}\nperiod = {PERIOD}\nsubsteps = 5\nseed = 7\n"
                   "force_ramp_time = 0.05\ninitial_position = {start}\n")


def _meta(tmp_path, device_url="sim", start=0.001):
    return {
        "scenario_toml": USER_FILE, "scenario_dir": str(tmp_path), "device_url": device_url,
        "rate_hz": 1.0 / PERIOD, "period_s": PERIOD, "substeps": 5, "seed": 7,
        "initial_position_m": start, "force_ramp_time_s": 0.05,
        "architecture": "current-loop-impedance", "delay_samples": 0,
        "started_utc": "2024-01-01T00:00:00Z", "hapticlab_version": "0.1.0",
    }


def _rows(result, sim=True):
    """A live row per tick (runtime/layout.py) from an offline run's signals."""
    s = result.signals
    n = len(s["time_s"])
    internal = [k for k in s if k.startswith("controller.") and k != "controller.duty_command"]
    columns = BASE_COLUMNS + tuple(internal) + ("stamp",)
    nan = np.full(n, np.nan)
    values = {
        "tick": np.arange(n), "time_s": s["time_s"], "wall_time_s": s["time_s"],
        "tick_duration_s": np.zeros(n), "measured_position_m": s["measured_position_m"],
        "measured_velocity_m_per_s": s["measured_velocity_m_per_s"],
        "measured_current_A": s["measured_current_A"], "measured_force_N": s["measured_force_N"],
        "measured_environment_force_N": s["environment_force_N"],
        "environment_force_N": s["environment_force_N"] if sim else nan,
        "controller.duty_command": s["controller.duty_command"],
        "duty_commanded": s["duty_applied"],
        "duty_applied_before": np.r_[0.0, s["duty_applied"][:-1]], "duty_mismatch": np.zeros(n),
        "force_scale": np.minimum(1.0, s["time_s"] / 0.05), "fresh": np.ones(n),
        "fault": np.zeros(n), "overruns": np.zeros(n),
        "position_m": s["position_m"] if sim else nan,
        "velocity_m_per_s": s["velocity_m_per_s"] if sim else nan,
        "current_A": s["current_A"] if sim else nan,
        "hand_force_N": s["hand_force_N"] if sim else nan,
        "hand_position_m": s["hand_position_m"] if sim else nan,
        "stamp": np.arange(n),
    }
    values.update({k: s[k] for k in internal})
    return columns, np.column_stack([values[c] for c in columns])


def _write(path, columns, table, meta, events=(), close=True):
    w = RecordingWriter(path, columns, meta)
    for start in range(0, len(table), 37):  # blocks, as the recorder thread hands them over
        w.write_rows(table[start:start + 37])
        for ev in events:
            if start <= ev["tick"] < start + 37:
                w.event(ev)
    if close:
        w.close({"ticks": len(table)})
    else:
        w.abort()
    return path


@pytest.fixture(scope="module")
def sim_run():
    live = SCENARIO.replace("{operator}", HAND) + LIVE_SIMULATION.replace("{start}", "0.001")
    return scenario_from_dict(tomllib.loads(live)).run()


def test_sim_recording_is_reproduced(tmp_path, sim_run):
    columns, table = _rows(sim_run)
    assert np.ptp(table[:, columns.index("position_m")]) > 1e-3  # it moves
    path = _write(tmp_path / "run.csv", columns, table, _meta(tmp_path))
    out = replay(path)
    assert out["ticks"] == TICKS and out["device_url"] == "sim"
    assert out["max_position_difference_m"] <= 1e-12
    assert out["max_true_position_difference_m"] <= 1e-12
    assert out["departure_tick"] is None and out["max_position_difference_before_event_m"] is None
    assert out["warnings"] == []


def test_a_shift_of_1_mm_from_tick_500_is_found(tmp_path, sim_run):
    columns, table = _rows(sim_run)
    for name in ("measured_position_m", "position_m"):
        table[500:, columns.index(name)] += 1e-3
    out = replay(_write(tmp_path / "shifted.csv", columns, table, _meta(tmp_path)))
    assert out["max_position_difference_m"] == pytest.approx(1e-3, abs=1e-9)
    assert out["max_true_position_difference_m"] == pytest.approx(1e-3, abs=1e-9)
    assert out["tick_of_max"] == 500


def test_a_fault_event_is_warned_and_compared_before_it(tmp_path, sim_run):
    columns, table = _rows(sim_run)
    table[300:, columns.index("measured_position_m")] -= 2e-3  # what zero force would have changed
    fault = {"tick": 300, "time_s": 300 * PERIOD, "kind": "fault", "cause": "watchdog"}
    clear = {"tick": 700, "time_s": 700 * PERIOD, "kind": "clear", "cause": "operator"}
    out = replay(_write(tmp_path / "fault.csv", columns, table, _meta(tmp_path),
                        [fault, clear]))
    assert out["departure_tick"] == 300
    assert out["max_position_difference_m"] == pytest.approx(2e-3, abs=1e-9)
    assert out["tick_of_max"] == 300
    assert out["max_position_difference_before_event_m"] <= 1e-12
    (warning,) = out["warnings"]
    assert "fault" in warning and "tick 300" in warning and "watchdog" in warning


@pytest.mark.parametrize("column, tick, value, words", [
    ("overruns", 400, 1.0, "overrun count rose at tick 400"),
    ("force_scale", 600, 0.0, "force scale departs from the start ramp at tick 600"),
    ("fresh", 250, 0.0, "no fresh reading at tick 250"),
])
def test_a_departure_seen_only_in_the_rows_is_warned(tmp_path, sim_run, column, tick, value,
                                                     words):
    """No event was written, but the row says the loop acted (a missed deadline zeroed the
    duty): the replay departs from the next tick, and the figure before it stays exact."""
    columns, table = _rows(sim_run)
    table[tick:, columns.index(column)] = value
    table[tick + 1:, columns.index("measured_position_m")] += 5e-4
    out = replay(_write(tmp_path / "dep.csv", columns, table, _meta(tmp_path)))
    assert out["departure_tick"] == tick
    assert out["max_position_difference_m"] == pytest.approx(5e-4, abs=1e-9)
    assert out["tick_of_max"] == tick + 1
    assert out["max_position_difference_before_event_m"] <= 1e-12
    (warning,) = out["warnings"]
    assert words in warning


def test_truncated_recording_missing_rows_and_column_are_warned(tmp_path, sim_run):
    columns, table = _rows(sim_run)
    keep = [i for i, c in enumerate(columns) if c != "position_m"]
    rows = np.r_[0:100, 110:TICKS - 200]  # ten rows lost, and the run killed
    path = _write(tmp_path / "cut.csv", tuple(columns[i] for i in keep),
                  table[np.ix_(rows, keep)], _meta(tmp_path), close=False)
    out = replay(path)
    assert out["ticks"] == len(rows)
    assert out["max_position_difference_m"] <= 1e-12
    assert out["max_true_position_difference_m"] is None
    text = " ".join(out["warnings"])
    assert "truncated" in text and "misses 10" in text and "no position_m column" in text


def test_other_devices_are_driven_by_the_measured_force(tmp_path):
    # the reference: the model driven by a force profile read from a csv file
    t = np.arange(TICKS) * PERIOD
    force = 300.0 * np.sin(2 * np.pi * 3.0 * t) + 150.0
    (tmp_path / "force.csv").write_text(
        "time_s,force_N\n" + "".join(f"{a!r},{b!r}\n" for a, b in
                                      zip(t.tolist(), force.tolist(), strict=True)))
    op = 'type = "force"\nforce = { type = "csv", path = "force.csv" }'
    live = SCENARIO.replace("{operator}", op) + LIVE_SIMULATION.replace("{start}", "0.0")
    reference = scenario_from_dict(tomllib.loads(live), base_dir=tmp_path).run()
    assert np.ptp(reference["position_m"]) > 1e-4

    columns, table = _rows(reference, sim=False)
    table[:, columns.index("measured_force_N")] = force  # the hand force the device measured
    meta = _meta(tmp_path, "udp://127.0.0.1:9000", start=0.0)
    out = replay(_write(tmp_path / "udp.csv", columns, table, meta))
    assert out["device_url"] == "udp://127.0.0.1:9000"
    assert out["max_position_difference_m"] <= 1e-12
    assert out["max_true_position_difference_m"] is None
    assert any("model's error" in w for w in out["warnings"])


def test_other_device_without_force_is_refused(tmp_path, sim_run):
    columns, table = _rows(sim_run)
    table[:, columns.index("measured_force_N")] = np.nan
    path = _write(tmp_path / "noforce.csv", columns, table,
                  _meta(tmp_path, "serial:/dev/ttyACM0"))
    with pytest.raises(HapticlabError, match="force_N is not a number"):
        replay(path)


def test_meta_without_the_scenario_is_refused(tmp_path, sim_run):
    columns, table = _rows(sim_run)
    meta = _meta(tmp_path)
    del meta["scenario_toml"]
    with pytest.raises(HapticlabError, match="no 'scenario_toml'"):
        replay(_write(tmp_path / "nometa.csv", columns, table[:10], meta))
    meta["scenario_toml"] = None  # a scenario made in Python, not read from a file
    with pytest.raises(HapticlabError, match="scenario_toml is null"):
        replay(_write(tmp_path / "nullmeta.csv", columns, table[:10], meta))


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "hapticlab", "replay", *args],
                          capture_output=True, text=True)


def test_replay_command(tmp_path, sim_run, capsys, monkeypatch):
    """The --json run a real process (its stdout the document); the text and the refusal
    are the same command's words, in this process (tests/cli_support.py)."""
    from cli_support import in_process

    columns, table = _rows(sim_run)
    path = _write(tmp_path / "run.csv", columns, table, _meta(tmp_path))
    run = _cli(str(path), "--json")
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert out["max_position_difference_m"] <= 1e-12 and out["warnings"] == []
    text = in_process(capsys, monkeypatch, "replay", path, check=False)
    assert text.returncode == 0
    assert "ticks: 1200" in text.stdout and "max_position_difference_m: " in text.stdout

    bad = tmp_path / "bad.csv"
    bad.write_text("time,value\n")
    run = in_process(capsys, monkeypatch, "replay", bad, check=False)
    assert run.returncode == 2
    assert run.stderr.startswith("hapticlab: error:") and run.stderr.count("\n") == 1
