"""``hapticlab run`` end to end: recordings that survive signals, replay, a dying
device server, and bad input.

Real processes, real signals and real UDP sockets; nothing timed (waits poll with
generous bounds). References: the offline engine (replay), the watchdog rule, and
the command line's contract (one line, exit status 2).
"""

import json
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from cli_support import in_process

from hapticlab.runtime.live import LiveRun
from hapticlab.runtime.recording import read_recording
from hapticlab.runtime.safety import SafetyLimits
from hapticlab.scenario import load_scenario

EXAMPLES = Path(__file__).parent.parent / "examples"
STABLE_WALL = EXAMPLES / "wall_fast_current_filter.toml"
CLI = [sys.executable, "-m", "hapticlab.cli"]


def cli(*args, timeout=180):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True,
                          timeout=timeout)


def wait_for_rows(path: Path, rows: int, proc, timeout=120.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, proc.stderr.read()
        # data lines only: a loaded machine's overruns add "# event" lines as well
        if path.exists() and sum(1 for line in path.read_bytes().splitlines()
                                 if line and not line.startswith(b"#")) > rows + 1:
            return
        time.sleep(0.05)
    raise AssertionError("the recording did not grow")


def start_run(tmp_path, *extra):
    record = tmp_path / "run.csv"
    proc = subprocess.Popen(CLI + ["run", str(STABLE_WALL), "--duration", "60", "--record",
                                   str(record), "--json", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc, record


def test_sigint_ends_the_run_with_an_emergency_stop_and_a_whole_recording(tmp_path):
    proc, record = start_run(tmp_path)
    try:
        wait_for_rows(record, 500, proc)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    summary = json.loads(out)
    assert [f["cause"] for f in summary["faults"]] == ["emergency stop"]
    rec = read_recording(record)
    assert rec.end is not None and not rec.truncated
    n = rec.data["tick"].size
    assert n == summary["ticks"] and n > 500
    assert np.array_equal(rec.data["tick"], np.arange(n))
    stop = summary["faults"][0]["tick"]
    assert np.all(rec.data["duty_commanded"][stop:] == 0.0)


def test_sigkill_leaves_a_readable_recording(tmp_path):
    proc, record = start_run(tmp_path)
    try:
        wait_for_rows(record, 500, proc)
        proc.kill()
        proc.wait(30)
    finally:
        proc.kill()
    rec = read_recording(record)
    assert rec.truncated and rec.end is None
    n = rec.data["tick"].size
    assert n > 500
    assert np.array_equal(rec.data["tick"], np.arange(n))  # whole rows, in order
    assert np.all(np.isfinite(rec.data["measured_position_m"]))


def test_a_replayed_sim_recording_reproduces_the_run(tmp_path):
    record = tmp_path / "run.csv"
    run = cli("run", STABLE_WALL, "--duration", "1.5", "--record", record,
              "--max-missed", "1000000", "--json")
    assert run.returncode == 0, run.stderr
    replay = cli("replay", record, "--json")
    assert replay.returncode == 0, replay.stderr
    result = json.loads(replay.stdout)
    assert result["ticks"] == 1500
    assert result["max_position_difference_m"] <= 1e-12
    assert result["max_true_position_difference_m"] <= 1e-12
    assert result["warnings"] == []
    # the comparison has teeth: the device really moved during the run
    assert np.ptp(read_recording(record).data["position_m"]) > 1e-3


def server_port(server) -> int:
    line = server.stderr.readline()
    found = re.search(r"udp://[\d.]+:(\d+)", line)
    assert found, f"device-server said {line!r} (exit status {server.poll()})"
    return int(found.group(1))


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_device_server_killed_mid_run_faults_to_zero_within_the_watchdog(tmp_path):
    server = subprocess.Popen(CLI + ["device-server", "--port", "0", str(STABLE_WALL)],
                              stderr=subprocess.PIPE, text=True)
    try:
        port = server_port(server)
        # long enough that a busy shared machine does not trip it before the kill
        watchdog = 0.25
        run = LiveRun(load_scenario(STABLE_WALL), device=f"udp://127.0.0.1:{port}",
                      duration=3.0, keep=True,
                      safety=SafetyLimits(watchdog=watchdog, max_missed=1_000_000))
        killed = None
        with run:
            end = time.monotonic() + 60
            while (run.snapshot() or {}).get("tick", 0) < 500 and time.monotonic() < end:
                time.sleep(0.01)
            killed = run.snapshot()["tick"]
            server.kill()
            server.wait(10)
    finally:
        server.kill()
    rows = run.rows()
    faults = run.summary["faults"]
    assert faults and faults[0]["cause"].startswith("watchdog")
    k = faults[0]["tick"]
    assert k > killed
    fresh = np.flatnonzero(rows["fresh"][:k] == 1)
    last = fresh[-1]
    age = rows["wall_time_s"][k] - rows["wall_time_s"][last]
    assert age > watchdog  # never early
    assert rows["wall_time_s"][k - 1] - rows["wall_time_s"][last] <= watchdog
    assert np.all(rows["duty_commanded"][k:] == 0.0)
    assert np.all(rows["fresh"][k:] == 0)


BAD = [
    (["--device", "tcp://1.2.3.4:5"], r"unknown device scheme 'tcp'"),
    (["--device", "udp://localhost"], r"needs a host and a port"),
    (["--rate", "0"], r"--rate = 0(\.0)? is not allowed"),
    (["--rate", "20000"], r"--rate = 20000(\.0)? is not allowed: must be .*<= 10000"),
    (["--device", "serial:/dev/no-such-board"], r"serial:/dev/no-such-board: no such device"),
]


@pytest.mark.parametrize(("extra", "message"), BAD)
def test_bad_input_gives_one_line_and_status_2(extra, message, capsys, monkeypatch):
    """The first refusal in a real process (its exit status, its stderr alone); the others
    are the same command's words, so they call ``main()`` here (tests/cli_support.py):
    a process start costs more than the refusal."""
    args = ("run", STABLE_WALL, "--duration", "0.2", *extra)
    if extra == BAD[0][0]:
        result = cli(*args)
    else:
        result = in_process(capsys, monkeypatch, *args, check=False)
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hapticlab: error: "), result.stderr
    assert re.search(message, lines[0]), lines[0]


def test_an_unreachable_server_gives_one_line_and_status_2(capsys, monkeypatch):
    """The command's words and status, in this process (tests/cli_support.py)."""
    port = _free_udp_port()
    result = in_process(capsys, monkeypatch, "run", STABLE_WALL, "--duration", "0.2",
                        "--device", f"udp://127.0.0.1:{port}", check=False)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    # protocol v2: no server there has published its key, which is told before any HELLO
    assert len(lines) == 1 and "does not exist" in lines[0], result.stderr
    assert f"start one with `hapticlab device-server --port {port}`" in lines[0]


def test_an_architecture_needing_a_missing_force_sensor_is_refused(tmp_path, capsys,
                                                                 monkeypatch):
    """The command's words and status, in this process (tests/cli_support.py)."""
    scenario = tmp_path / "no_sensor.toml"
    scenario.write_text(STABLE_WALL.read_text().replace(
        'architecture = "current-loop-impedance"', 'architecture = "force-feedforward-impedance"'
    ).replace('preset = "kth-ballscrew"', 'preset = "kth-ballscrew"\nforce_sensor = false'))
    result = in_process(capsys, monkeypatch, "run", scenario, "--duration", "0.2", check=False)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "needs a force sensor" in lines[0], result.stderr


def test_a_remote_device_without_the_force_sensor_is_refused(tmp_path):
    bare = tmp_path / "bare.toml"
    bare.write_text(STABLE_WALL.read_text().replace(
        'preset = "kth-ballscrew"', 'preset = "kth-ballscrew"\nforce_sensor = false'))
    needs = tmp_path / "needs.toml"
    needs.write_text(STABLE_WALL.read_text().replace(
        'architecture = "current-loop-impedance"', 'architecture = "force-feedforward-impedance"'))
    server = subprocess.Popen(CLI + ["device-server", "--port", "0", str(bare)],
                              stderr=subprocess.PIPE, text=True)
    try:
        port = server_port(server)
        # (its 1e6 N/m walls are beyond this law's stability bound: allowed, to reach the
        # device's refusal)
        result = cli("run", needs, "--duration", "0.2", "--device", f"udp://127.0.0.1:{port}",
                     "--allow-unstable")
    finally:
        server.kill()
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "needs a force sensor" in lines[0], result.stderr


def test_a_live_run_over_the_serial_link_to_the_board_emulator(tmp_path):
    board = subprocess.Popen(CLI + ["board-emulator", str(STABLE_WALL), "--wait", "hybrid"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = board.stdout.readline().strip()
        assert path.startswith("/dev/"), (path, board.poll())
        record = tmp_path / "serial.csv"
        # a long watchdog: two free-running clocks on a busy shared machine. And no
        # limit-cycle guard: the board adds a sample of delay and, on a loaded machine,
        # misses readings (14-26% of ticks), and this stiff wall then bounces; the guard
        # rightly ended two clean-clone runs with "sustained saturated limit cycle" at
        # 0.518 s. Its fault is tested where it is the point (tests/test_runtime_safety.py,
        # tests/test_loop_lockstep.py); here the point is the serial link
        result = cli("run", STABLE_WALL, "--device", f"serial:{path}", "--duration", "1.5",
                     "--watchdog", "0.25", "--max-missed", "1000000", "--record", record,
                     "--limit-cycle-time", "0", "--json")
    finally:
        board.terminate()
        board.wait(30)
    # the summary (stdout) says which fault ended a run with status 1
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr
    summary = json.loads(result.stdout)
    assert summary["ticks"] == 1500 and summary["faults"] == []
    # the scenario declares no delay, which a board adds: the summary says so
    assert any("delay = 1" in w for w in summary["warnings"])
    assert not any(summary["dropped"].get(k) for k in
                   ("bad_checksum", "malformed", "wrong_version", "stale_or_duplicate"))
    rec = read_recording(record)
    fresh = rec.data["fresh"] == 1
    assert fresh.sum() > 500
    # positions come as encoder counts: whole multiples of the preset's quantum
    quantum = load_scenario(STABLE_WALL).device.position_quantum
    counts = rec.data["measured_position_m"][fresh] / quantum
    assert np.allclose(counts, np.round(counts), atol=1e-6)
    assert np.ptp(rec.data["measured_position_m"][fresh]) > 10 * quantum  # the hand moved it


def test_the_status_line_says_when_less_force_was_rendered():
    """The status line warns as the summary will: overruns beyond 0.1% of the ticks, a
    force scale below 1 on more than 1% of the ticks after the ramp (a run's health()
    gives the shares; here given, so that the line's rule is what is tested)."""
    from hapticlab.cli.run import status_line as _status_line

    class Run:
        def __init__(self, overrun_share, scaled_share):
            self.figures = {"jitter_us": {"p999": 12.0}, "overruns": 3, "faults": [],
                            "overrun_share": overrun_share, "scaled_share": scaled_share}

        def health(self):
            return self.figures

    snap = {"time_s": 1.0, "measured_position_m": 0.001, "measured_force_N": 2.0, "fault": 0}
    assert "LESS FORCE" not in _status_line(Run(0.001, 0.01), snap)
    line = _status_line(Run(0.0013, 0.02), snap)
    assert "LESS FORCE (overruns 0.13%, scaled 2.0%: try --wait hybrid)" in line
    assert "x    1.000 mm" in line and "F     2.00 N" in line
    assert "LESS FORCE (scaled 1.5%" in _status_line(Run(None, 0.015), snap)
