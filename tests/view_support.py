"""Helpers for the browser-view tests: a served run or recording, its HTTP API, Chromium.

Everything runs for real: ``hapticlab run SCENARIO --view --port 0`` (or
``hapticlab view RECORDING --port 0``) as a subprocess of the command line,
its URL read from the ``view: URL`` line it prints on stderr, and Debian's
Chromium driven by Playwright. Nothing here is timed: every wait polls a
condition with a generous bound (a cold numba cache compiles the loop's
kernels first, 20 s on a 2-core machine), and a test that waits in vain
fails with what it last saw.

A test's expectation never comes from here: :func:`read_csv_rows` parses a
recording with numpy on its own (``#`` lines skipped), not with hapticlab's
reader, so that a test compares the view with an independent reading.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

CLI = [sys.executable, "-m", "hapticlab.cli"]
CHROMIUM_HINT = ("no Chromium found for the browser tests: install Debian's package "
                 "(`apt-get install -y chromium`, which .ci/run does) or set HAPTICLAB_CHROMIUM "
                 "to its executable; never `playwright install`")
#: a cold numba cache compiles the loop's kernels before the first tick
START_TIMEOUT_S = 300.0
URL_LINE = re.compile(r"view: (http://127\.0\.0\.1:(\d+)/)")


def chromium_executable() -> str:
    """Chromium's executable: $HAPTICLAB_CHROMIUM, Debian's path, or on PATH; else FAIL.

    A missing browser fails the test (never skips it): CI installs Chromium, and a
    skipped browser test would go green without having looked at the page.
    """
    env = os.environ.get("HAPTICLAB_CHROMIUM")
    if env:
        if not Path(env).is_file():
            pytest.fail(f"HAPTICLAB_CHROMIUM = {env!r} is not a file. {CHROMIUM_HINT}")
        return env
    for candidate in ("/usr/lib/chromium/chromium", shutil.which("chromium")):
        if candidate and Path(candidate).is_file():
            return candidate
    pytest.fail(CHROMIUM_HINT)


def launch_chromium(playwright):
    """Headless Chromium from Debian's package (no sandbox: CI runs as root)."""
    return playwright.chromium.launch(executable_path=chromium_executable(), headless=True,
                                      args=["--no-sandbox"])


def scenario_toml(path: Path, wall_position_m: float = 0.02, wall_stiffness: float = 2.0e4,
                  hand_stiffness: float = 2.0e4, hand_damping: float = 50.0,
                  motion: str = '{ type = "hold", level = 0.0 }', duration_s: float = 600.0,
                  walls: bool = True) -> Path:
    """A small scenario on the thesis's device, stable against its walls, written to ``path``.

    The current filter is at 1000 rad/s (examples/wall_fast_current_filter.toml: the
    thesis's 37 rad/s leaves the current loop a lightly damped pair that bounces off a
    stiff wall). One wall at ``wall_position_m`` blocking +x, soft enough that a hand
    pressing into it visibly penetrates (the rest position is the two springs'
    balance); nothing blocks -x inside the travel.
    """
    objects = (f'{{ type = "wall", position = {wall_position_m!r}, side = 1, '
               f'stiffness = {wall_stiffness!r}, damping = 0.0 }}') if walls else ""
    path.write_text(f"""\
[device]
preset = "kth-ballscrew"
current_filter_cutoff = 1000.0

[controller]
architecture = "current-loop-impedance"
omega1 = 300.0
omega2 = 250.0

[environment]
objects = [{objects}]

[operator]
type = "hand"
stiffness = {hand_stiffness!r}
damping = {hand_damping!r}
motion = {motion}

[simulation]
duration = {duration_s!r}
period = 0.001
""")
    return path


def numba_env() -> dict:
    """The environment for a subprocess: the tests' own numba cache unless one is set."""
    env = dict(os.environ)
    env.setdefault("NUMBA_CACHE_DIR", "/tmp/numba-tests")
    return env


class Served:
    """A ``hapticlab`` subprocess that serves the view; its URL, HTTP API and output.

    Its stderr is drained by a thread (a status line comes a few times a second and
    would fill a pipe); :attr:`stderr` is everything so far.
    """

    def __init__(self, args: list[str], cwd: Path | None = None) -> None:
        self.args = [str(a) for a in args]
        self.proc = subprocess.Popen(CLI + self.args, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, env=numba_env(),
                                     cwd=cwd)
        self._err: list[str] = []
        self._out: list[str] = []
        self._threads = [threading.Thread(target=self._pump, args=(s, b), daemon=True)
                         for s, b in ((self.proc.stderr, self._err),
                                      (self.proc.stdout, self._out))]
        for t in self._threads:
            t.start()
        self.url: str | None = None
        self.port: int | None = None

    @staticmethod
    def _pump(stream, sink: list[str]) -> None:
        for line in iter(stream.readline, ""):
            sink.append(line)

    @property
    def stderr(self) -> str:
        return "".join(self._err)

    @property
    def stdout(self) -> str:
        return "".join(self._out)

    def wait_url(self, timeout: float = 120.0) -> str:
        """The URL from the ``view: URL`` line (the real port when 0 was asked)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = URL_LINE.search(self.stderr)
            if m:
                self.url, self.port = m.group(1), int(m.group(2))
                return self.url
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"no 'view: http://127.0.0.1:PORT/' line on stderr "
                             f"(exit status {self.proc.poll()}); stderr:\n{self.stderr}")

    # -- the HTTP API --------------------------------------------------------------
    def get(self, path: str) -> dict:
        try:
            with urllib.request.urlopen(self.url + path.lstrip("/"), timeout=30) as r:
                assert r.status == 200
                return json.loads(r.read())
        except urllib.error.URLError as err:
            raise AssertionError(f"GET /{path}: {err} (the view's process: exit status "
                                 f"{self.proc.poll()}); stderr:\n{self.stderr[-3000:]}"
                                 ) from None

    def state(self) -> dict:
        return self.get("state")

    def scene(self) -> dict:
        return self.get("scene")

    def control(self, message: dict) -> tuple[int, dict]:
        """POST /control: (HTTP status, the JSON reply)."""
        req = urllib.request.Request(self.url + "control", data=json.dumps(message).encode(),
                                     headers={"Content-Type": "application/json"},
                                     method="POST")
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as err:
            return err.code, json.loads(err.read())

    def wait_state(self, predicate, timeout: float = 30.0, what: str = "a state") -> dict:
        """Poll /state until ``predicate(state)``; fail with the last state seen."""
        end = time.monotonic() + timeout
        last = None
        while time.monotonic() < end:
            assert self.proc.poll() is None, (
                f"the view's process ended (exit status {self.proc.returncode}) while waiting "
                f"for {what}; stderr:\n{self.stderr}")
            last = self.state()
            if predicate(last):
                return last
            time.sleep(0.05)
        raise AssertionError(f"{what} not reached within {timeout} s; last /state: {last}")

    def wait_running(self) -> dict:
        """The first state with a tick (the loop's process started and ticks)."""
        return self.wait_state(lambda s: s.get("tick") is not None and s.get("running"),
                               START_TIMEOUT_S, "the first tick")

    # -- the end -------------------------------------------------------------------
    def interrupt(self, timeout: float = 30.0) -> int:
        """SIGINT (the run's Ctrl-C: an emergency stop, then the end); its exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(30)
        for t in self._threads:
            t.join(5)
        return self.proc.returncode

    def close(self) -> None:
        """End the process whatever state it is in (for a fixture's finally)."""
        if self.proc.poll() is None:
            self.interrupt(30.0)
        if self.proc.poll() is None:  # pragma: no cover - a stuck process
            self.proc.kill()
            self.proc.wait(30)


def _served(args: list) -> Served:
    """A served command, once its URL is known (closed if it never says it)."""
    served = Served(args)
    try:
        served.wait_url()
    except BaseException:
        served.close()
        raise
    return served


def serve_live(scenario: Path, record: Path | None = None, *extra) -> Served:
    """``hapticlab run SCENARIO --view --port 0 [--record F]``, its URL known."""
    args = ["run", scenario, "--view", "--port", "0", *extra]
    if record is not None:
        args += ["--record", record]
    return _served(args)


def serve_recording(recording: Path, *extra) -> Served:
    """``hapticlab view RECORDING --port 0``, its URL known."""
    return _served(["view", recording, "--port", "0", *extra])


def read_csv_rows(path: Path) -> dict[str, np.ndarray]:
    """A recording's rows by column, parsed here with numpy (not hapticlab's reader).

    ``#`` lines (format, meta, events, end) are skipped; the first other line holds the
    column names; a last line without its newline (a write cut short) is dropped.
    """
    text = path.read_text()
    lines = text.split("\n")
    if not text.endswith("\n"):
        lines = lines[:-1]
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    header = lines[0].split(",")
    data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]], dtype=float)
    data = data.reshape(-1, len(header))
    return {name: data[:, n] for n, name in enumerate(header)}


def write_truncated(source: Path, dest: Path, keep_fraction: float = 0.6) -> Path:
    """``source`` cut in the middle of a row line, as a crash would leave it (no end line)."""
    raw = source.read_bytes()
    cut = int(len(raw) * keep_fraction)
    # move the cut into a row, away from its ends, so the file ends mid-line
    while raw[cut - 1:cut] in (b"\n", b",") or raw[cut:cut + 1] in (b"\n", b","):
        cut += 1
    dest.write_bytes(raw[:cut])
    assert not dest.read_bytes().endswith(b"\n")
    return dest


def numbers_in(text: str) -> list[float]:
    """Every number written in ``text`` (1e+07, 10000000, 1.5e-3, -2 ...)."""
    return [float(m) for m in re.findall(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", text)]


def mentions_number(text: str, value: float, rel: float = 1e-3) -> bool:
    """Whether ``text`` writes ``value`` (to ``rel``, for a %g-style rounding)."""
    return any(abs(v - value) <= rel * max(abs(value), 1e-300) for v in numbers_in(text))


def last_row(path: Path, column: str) -> float | None:
    """``column`` of the last whole row of a recording being written (None before one).

    Reads the header from the start and only the file's tail for the row, so that a
    long run's growing file costs nothing to poll.
    """
    with open(path, "rb") as f:
        header = None
        for raw in f:
            if not raw.startswith(b"#"):
                header = raw.decode().rstrip("\n").split(",")
                break
        if header is None:
            return None
        f.seek(0, os.SEEK_END)
        size = f.tell()
        f.seek(max(0, size - 65536))
        tail = f.read().decode(errors="replace")
    lines = [ln for ln in tail.split("\n")[1:-1] if ln and not ln.startswith("#")]
    for ln in reversed(lines):
        values = ln.split(",")
        if len(values) == len(header) and values != header:
            return float(values[header.index(column)])
    return None
