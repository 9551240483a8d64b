"""Recordings: bit-for-bit round trip, an independent reader, crash safety, .mat export.

Reference values: the floats the test itself generates (compared bit for bit),
Python's csv module and numpy.loadtxt as readers written by others, and
scipy.io.loadmat for the export. Crash safety is checked without timing luck:
the child reports each block only after ``write_rows`` has returned, so every
reported row must be in the file whenever the kill lands.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from hapticlab.errors import HapticlabError, ParameterError
from hapticlab.runtime.layout import BASE_COLUMNS
from hapticlab.runtime.recording import (
    FIRST_LINE,
    RecordingWriter,
    export_mat,
    matlab_name,
    read_recording,
)

# the live row's layout (runtime/layout.py) with a law's signals and one object
COLUMNS = BASE_COLUMNS + ("controller.x", "controller.observed_energy_J",
                          "environment.0.position_m", "stamp")
META = {"device_url": "sim", "rate_hz": 1000.0, "period_s": 0.001,
        "scenario_toml": "[device]\npreset = \"kth-ballscrew\"\n", "seed": 0}


def _awkward_floats(rng, shape):
    """Random bit patterns (every exponent), their NaNs made plain, plus the edge cases."""
    bits = rng.integers(np.iinfo(np.int64).min, np.iinfo(np.int64).max, size=shape,
                        dtype=np.int64, endpoint=True)
    x = bits.view(np.float64).copy()
    x[np.isnan(x)] = np.nan  # the text 'nan' keeps NaN, not its payload or sign
    special = [np.nan, np.inf, -np.inf, 0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308,
               1.7976931348623157e308, -1.7976931348623157e308, 0.1, 1e-300, 1e300, 1.0 / 3]
    flat = x.reshape(-1)
    flat[:len(special)] = special
    return x


def _same_bits(a, b):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    nan = np.isnan(a)
    return a.shape == b.shape and np.array_equal(nan, np.isnan(b)) and \
        np.array_equal(a[~nan].view(np.int64), b[~nan].view(np.int64))


def _written(tmp_path, blocks, events=()):
    path = tmp_path / "run.csv"
    w = RecordingWriter(path, COLUMNS, META)
    for n, block in enumerate(blocks):
        w.write_rows(block)
        for ev in events:
            if ev[0] == n:
                w.event(ev[1])
    w.close({"ticks": sum(len(b) for b in blocks)})
    return path


def test_round_trip_is_bit_for_bit(tmp_path):
    rng = np.random.default_rng(1)
    blocks = [_awkward_floats(rng, (n, len(COLUMNS))) for n in (1, 17, 300, 5)]
    event = {"tick": 18, "time_s": 0.018, "kind": "fault", "cause": "nan in force sensor"}
    path = _written(tmp_path, blocks, [(1, event)])
    rec = read_recording(path)
    expected = np.vstack(blocks)
    assert rec.columns == COLUMNS
    assert rec.meta == META
    assert rec.events == [event]
    assert rec.end == {"recorded_rows": len(expected), "ticks": len(expected)}
    assert not rec.truncated
    assert rec.rows == len(expected)
    assert _same_bits(rec.array(), expected)
    assert _same_bits(rec.data["controller.x"], expected[:, COLUMNS.index("controller.x")])


def test_independent_readers_see_the_same_numbers(tmp_path):
    """Python's csv module and numpy.loadtxt, skipping '#' lines, read what was written."""
    rng = np.random.default_rng(2)
    blocks = [_awkward_floats(rng, (40, len(COLUMNS))), _awkward_floats(rng, (3, len(COLUMNS)))]
    event = {"tick": 40, "time_s": 0.04, "kind": "scene", "cause": "wall moved"}
    path = _written(tmp_path, blocks, [(0, event)])
    expected = np.vstack(blocks)

    with open(path, newline="") as fh:
        lines = [line for line in fh if not line.startswith("#")]
    table = list(csv.reader(lines))
    assert tuple(table[0]) == COLUMNS
    assert _same_bits(np.array([[float(c) for c in row] for row in table[1:]]), expected)

    assert _same_bits(np.loadtxt(path, delimiter=",", comments="#", skiprows=3), expected)
    text = path.read_text().splitlines()
    assert text[0] == "# hapticlab recording 2"
    assert json.loads(text[1][len("# meta: "):]) == META


def test_json_lines_hold_nan_as_text(tmp_path):
    path = tmp_path / "nan.csv"
    with RecordingWriter(path, ("tick", "stamp"), {"initial_position_m": float("nan")}) as w:
        w.write_rows(np.zeros((2, 2)))
        w.event({"tick": 1, "kind": "fault", "value": float("inf")})
    rec = read_recording(path)
    assert rec.meta == {"initial_position_m": "nan"}
    assert rec.events == [{"tick": 1, "kind": "fault", "value": "inf"}]
    assert rec.end == {"recorded_rows": 2}


def test_partial_last_line_is_dropped_and_flagged(tmp_path):
    rows = np.arange(3 * len(COLUMNS), dtype=float).reshape(3, -1)
    path = tmp_path / "cut.csv"
    w = RecordingWriter(path, COLUMNS, META)
    w.write_rows(rows)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND)
    os.write(fd, b"3,0.00300000000000000006,1.5")  # what a kill mid-write leaves
    os.close(fd)
    rec = read_recording(path)
    assert rec.truncated and rec.partial_line_dropped and rec.end is None
    assert _same_bits(rec.array(), rows)
    assert any("partial line" in s for s in rec.warnings())
    w.abort()


def test_abort_leaves_a_truncated_file_and_close_is_idempotent(tmp_path):
    path = tmp_path / "a.csv"
    w = RecordingWriter(path, COLUMNS, META)
    w.write_rows(np.ones((4, len(COLUMNS))))
    w.abort()
    rec = read_recording(path)
    assert rec.truncated and rec.end is None and rec.rows == 4
    assert not rec.partial_line_dropped
    w.close()  # after abort: nothing more, no error
    assert read_recording(path).end is None
    with pytest.raises(HapticlabError, match="closed"):
        w.write_rows(np.ones((1, len(COLUMNS))))

    path2 = tmp_path / "b.csv"
    w2 = RecordingWriter(path2, COLUMNS, META)
    w2.close({"a": 1})
    w2.close({"a": 2})
    rec2 = read_recording(path2)
    assert rec2.end == {"recorded_rows": 0, "a": 1} and rec2.rows == 0 and not rec2.truncated
    assert path2.read_text().count("# end:") == 1


_CHILD = r"""
import signal, sys
import numpy as np
from hapticlab.runtime.recording import RecordingWriter
path, mode = sys.argv[1], sys.argv[2]
cols = tuple(f"c{j}" for j in range(25))
stop = []
if mode == "int":
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
w = RecordingWriter(path, cols, {"device_url": "sim"})
n, block = 0, 37
col = np.arange(25) / 7.0
while not stop and n < 2_000_000:
    rows = np.arange(n, n + block, dtype=float)[:, None] + col
    w.write_rows(rows)
    n += block
    print(n, flush=True)   # only after write_rows returned
    import time; time.sleep(0.002)
w.close({"stopped": "SIGINT"})
print("closed", flush=True)
"""


def _run_child_and_signal(path, mode, sig):
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(path), mode],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    reported = []
    try:
        while len(reported) < 5:
            line = proc.stdout.readline()
            assert line, f"the child ended early: {proc.stderr.read()}"
            reported.append(int(line))
        proc.send_signal(sig)
        rest, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    lines = rest.split()
    reported += [int(x) for x in lines if x.isdigit()]
    return max(reported), lines, proc.returncode, err


def _expected_rows(n):
    return np.arange(n, dtype=float)[:, None] + np.arange(25) / 7.0


def test_sigkill_leaves_every_reported_row(tmp_path):
    path = tmp_path / "killed.csv"
    reported, _, rc, _ = _run_child_and_signal(path, "kill", signal.SIGKILL)
    assert rc == -signal.SIGKILL
    rec = read_recording(path)
    assert rec.rows >= reported
    assert _same_bits(rec.array(), _expected_rows(rec.rows))  # whole rows, none garbled
    assert rec.truncated and rec.end is None


def test_sigint_closes_cleanly_with_the_end_line(tmp_path):
    path = tmp_path / "interrupted.csv"
    reported, lines, rc, err = _run_child_and_signal(path, "int", signal.SIGINT)
    assert rc == 0, err
    assert lines[-1] == "closed"
    rec = read_recording(path)
    assert not rec.truncated
    assert rec.end == {"recorded_rows": rec.rows, "stopped": "SIGINT"}
    assert rec.rows >= reported
    assert _same_bits(rec.array(), _expected_rows(rec.rows))


def test_export_mat_round_trip(tmp_path):
    from scipy.io import loadmat

    rng = np.random.default_rng(3)
    block = _awkward_floats(rng, (50, len(COLUMNS)))
    events = [{"tick": 3, "time_s": 0.003, "kind": "fault", "cause": "watchdog"},
              {"tick": 9, "time_s": 0.009, "kind": "clear", "cause": "operator"}]
    path = tmp_path / "run.csv"
    with RecordingWriter(path, COLUMNS, META) as w:
        w.write_rows(block)
        for ev in events:
            w.event(ev)
    out = export_mat(path, tmp_path / "run.mat")
    m = loadmat(out)
    for j, name in enumerate(COLUMNS):
        var = {"controller.x": "controller_x", "controller.duty_command": "controller_duty_command",
               "controller.observed_energy_J": "controller_observed_energy_J",
               "environment.0.position_m": "environment_0_position_m"}.get(name, name)
        assert m[var].shape == (50, 1)
        assert _same_bits(m[var][:, 0], block[:, j])
    assert [c[0] for c in m["columns"].ravel()] == list(COLUMNS)
    meta = m["meta"][0, 0]
    assert meta["device_url"][0] == "sim"
    assert meta["rate_hz"][0, 0] == 1000.0
    assert meta["scenario_toml"][0] == META["scenario_toml"]
    ev = [e[0, 0] for e in m["events"].ravel()]
    assert [e["kind"][0] for e in ev] == ["fault", "clear"]
    assert [int(e["tick"][0, 0]) for e in ev] == [3, 9]
    assert m["end_summary"][0, 0]["recorded_rows"][0, 0] == 50
    assert m["truncated"][0, 0] == 0


def test_export_of_a_truncated_recording_without_events(tmp_path):
    from scipy.io import loadmat

    path = tmp_path / "t.csv"
    w = RecordingWriter(path, ("tick", "position_m"), {"device_url": "sim"})
    w.write_rows(np.array([[0.0, 1e-3], [1.0, 2e-3]]))
    w.abort()
    m = loadmat(export_mat(path, tmp_path / "t.mat"))
    assert m["truncated"][0, 0] == 1
    assert m["events"].size == 0
    assert list(m["position_m"][:, 0]) == [1e-3, 2e-3]


def test_matlab_names():
    assert matlab_name("controller.x") == "controller_x"
    assert matlab_name("2nd") == "x2nd"
    assert matlab_name("_a") == "x_a"
    assert len(matlab_name("a" * 80)) == 63


# -- bad input --------------------------------------------------------------------------
def test_unwritable_path_names_the_path(tmp_path):
    bad = tmp_path / "no-such-folder" / "r.csv"
    with pytest.raises(HapticlabError, match="no-such-folder.*No such file"):
        RecordingWriter(bad, COLUMNS, META)


@pytest.mark.parametrize("columns, match", [
    ((), "at least one"), (("a", "a"), "repeat a"), (("a,b",), "commas"), (("#a",), "#"),
])
def test_bad_columns(tmp_path, columns, match):
    with pytest.raises(ParameterError, match=match):
        RecordingWriter(tmp_path / "r.csv", columns, META)


def test_bad_block_and_event(tmp_path):
    w = RecordingWriter(tmp_path / "r.csv", ("a", "b"), {})
    with pytest.raises(ParameterError, match=r"shape \(2, 3\).*2 columns"):
        w.write_rows(np.zeros((2, 3)))
    with pytest.raises(ParameterError, match="kind = 'boom'"):
        w.event({"tick": 0, "kind": "boom"})
    w.close()


@pytest.mark.parametrize("text, match", [
    ("", "not a hapticlab recording"),
    ("time,value\n0,1\n", "not a hapticlab recording"),
    ("# hapticlab recording 7\n", "version '7'"),
    (FIRST_LINE + "\n", "header is incomplete"),
    (FIRST_LINE + "\n# meta: {nope\na,b\n", "not valid JSON"),
    (FIRST_LINE + "\n# meta: {}\na,b\n1,2,3\n", "line 4: 3 fields"),
    (FIRST_LINE + "\n# meta: {}\na,b\n1,x\n", "not a number"),
    (FIRST_LINE + "\n# meta: {}\na,b\n# end: {}\n1,2\n", "after the end line"),
])
def test_not_a_recording_gives_one_line(tmp_path, text, match):
    path = tmp_path / "x.csv"
    path.write_text(text)
    with pytest.raises(HapticlabError, match=match) as err:
        read_recording(path)
    assert "\n" not in str(err.value)


def test_binary_and_missing_files(tmp_path):
    path = tmp_path / "x.bin"
    path.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(HapticlabError, match="not a hapticlab recording"):
        read_recording(path)
    with pytest.raises(HapticlabError, match="cannot read recording.*No such file"):
        read_recording(tmp_path / "missing.csv")


def test_export_command(tmp_path, capsys, monkeypatch):
    """The export a real process; its refusal the same command's words, in this process
    (tests/cli_support.py)."""
    from cli_support import in_process

    path = _written(tmp_path, [np.zeros((3, len(COLUMNS)))])
    out = tmp_path / "r.mat"
    run = subprocess.run([sys.executable, "-m", "hapticlab", "export",
                          str(path), str(out)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "3 rows" in run.stdout and out.exists()
    bad = in_process(capsys, monkeypatch, "export", path, tmp_path / "r.txt", check=False)
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "must end in .mat" in bad.stderr


def test_export_progress_on_stderr_and_quiet(tmp_path):
    """A forced bar goes to stderr, stdout keeps the result line; --quiet drops both."""
    import os

    path = _written(tmp_path, [np.zeros((3, len(COLUMNS)))])
    env = dict(os.environ, HAPTICLAB_PROGRESS="1")
    cmd = [sys.executable, "-m", "hapticlab.cli", "export", str(path)]
    loud = subprocess.run(cmd + [str(tmp_path / "a.mat")], capture_output=True, text=True,
                          env=env, check=True)
    assert loud.stdout.startswith("wrote ") and "3 rows" in loud.stdout
    assert "export" in loud.stderr and "2/2" in loud.stderr
    quiet = subprocess.run(cmd + [str(tmp_path / "b.mat"), "--quiet"], capture_output=True,
                           text=True, env=env, check=True)
    assert quiet.stdout == "" and quiet.stderr == "" and (tmp_path / "b.mat").exists()


def test_a_format_1_recording_reads_under_the_offline_names(tmp_path):
    """Format 1 named the measured position position_m and the true one true_position_m;
    read today, each column carries the name it has in simulate()'s results."""
    path = tmp_path / "old.csv"
    path.write_text("# hapticlab recording 1\n# meta: {}\n"
                    "tick,position_m,true_position_m,force_N,duty,duty_controller,stamp\n"
                    "0,0.001,0.002,3.5,0.25,0.5,0\n# end: {}\n")
    rec = read_recording(path)
    assert rec.columns == ("tick", "measured_position_m", "position_m", "measured_force_N",
                           "duty_commanded", "controller.duty_command", "stamp")
    assert rec.data["measured_position_m"][0] == 0.001 and rec.data["position_m"][0] == 0.002


def test_every_column_of_a_live_row_and_of_simulate_is_in_the_one_vocabulary():
    """A name means one thing in every file: the live row's base columns and simulate()'s
    signals are all entries of hapticlab.signals.COLUMNS (the law's own and the
    environment's columns are named by their owners)."""
    import dataclasses
    from pathlib import Path

    from hapticlab.engine import simulate
    from hapticlab.scenario import load_scenario
    from hapticlab.signals import COLUMNS

    assert set(BASE_COLUMNS) - {"stamp"} <= set(COLUMNS)
    sc = load_scenario(Path(__file__).parent.parent / "examples" / "wall.toml")
    result = simulate(sc.device, sc.controller(), sc.operator,
                      dataclasses.replace(sc.simulation, duration=0.01))
    offline = {n for n in result.names if not n.startswith("controller.")
               or n == "controller.duty_command"}
    assert offline <= set(COLUMNS)
