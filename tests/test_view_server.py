"""The view's server without a browser: bad input, and several clients on one run.

The command line itself (``hapticlab run --view``, ``hapticlab view``) in
subprocesses; HTTP with urllib and the WebSocket with aiohttp's client. The
contract (docs of issue 9): bad input gets one clear sentence naming what was
wrong, the value and what is allowed; nothing changes, the loop runs on without a
fault, and no traceback appears anywhere. The bounds a refusal must name come
from ``GET /scene``'s tunables (the declared ranges), the values from this file.

One live run serves every test that needs one (module-scoped: the refusals leave
it as it was, which is what they check, and the one accepted change is read back
by value, not assumed by the others).
"""

from __future__ import annotations

import asyncio
import json
import math
import re
import socket
import subprocess
import time

import aiohttp
import pytest
from cli_support import in_process
from view_support import (
    CLI,
    Served,
    mentions_number,
    numba_env,
    read_csv_rows,
    scenario_toml,
    serve_live,
    serve_recording,
    write_truncated,
)

TARGET = "environment.0.stiffness"


def cli(*args, timeout=300):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True,
                          timeout=timeout, env=numba_env())


def one_clear_line(stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one line on stderr, got:\n{stderr}"
    return lines[0]


#: what aiohttp's logger writes of a request it failed to handle (a bare request without a
#: Host once gave "Error handling request" and a traceback naming the header)
LOGGED_ERROR = re.compile(r"Traceback|Error handling|\bHost\b")


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    return scenario_toml(tmp_path_factory.mktemp("scene") / "scene.toml")


@pytest.fixture(scope="module")
def live(scenario):
    # a loaded machine's stall must not fault the run these refusals are checked on
    served = serve_live(scenario, None, "--max-missed", "1000000")
    try:
        served.wait_running()
        yield served
    finally:
        served.close()
    assert not LOGGED_ERROR.search(served.stderr), served.stderr


@pytest.fixture(scope="module")
def recording(scenario, tmp_path_factory):
    record = tmp_path_factory.mktemp("rec") / "run.csv"
    done = cli("run", scenario, "--duration", "1", "--record", record, "--json",
               "--max-missed", "1000000")
    assert done.returncode == 0, done.stderr
    return record


def stiffness_tunable(live) -> dict:
    tunables = {t["target"]: t for t in live.scene()["tunables"]}
    assert TARGET in tunables, list(tunables)
    t = tunables[TARGET]
    assert t["scale"] == "log" and 0.0 < t["lower"] < t["upper"]
    return t


def assert_unchanged_and_running(live, before: dict) -> None:
    """The parameter as it was, the rendered wall too, and the loop ticking without a fault."""
    after = live.wait_state(lambda s: s["tick"] > before["tick"] + 50, 10.0, "50 more ticks")
    assert after["params"][TARGET] == before["params"][TARGET]
    assert after["environment"][0]["stiffness_N_per_m"] == \
        before["environment"][0]["stiffness_N_per_m"]
    assert after["running"] is True and after["fault"] == 0 and after["faults"] == []


def assert_names(error: str, target: str, value, tunable: dict | None) -> None:
    assert target in error, error
    if isinstance(value, float):
        assert mentions_number(error, value), f"{error!r} does not give the value {value}"
    elif value is not None:
        assert str(value) in error, error
    if tunable is not None:
        for bound in ("lower", "upper"):
            assert mentions_number(error, tunable[bound]), \
                f"{error!r} does not give the {bound} bound {tunable[bound]}"


# -- the command line's refusals -----------------------------------------------------
def test_a_port_in_use_is_refused_before_the_device_is_touched(scenario, tmp_path, capsys,
                                                                monkeypatch):
    """The command's words and status, in this process (tests/cli_support.py); the view's
    real processes are this file's other tests."""
    record = tmp_path / "never.csv"
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = in_process(capsys, monkeypatch, "run", scenario, "--view", "--port", port,
                          "--record", record, "--json", "--duration", "5", check=False)
    assert done.returncode == 2, done.stderr
    line = one_clear_line(done.stderr)
    assert str(port) in line and "in use" in line, line
    assert done.stdout == ""  # no summary: the run never started
    assert not record.exists()  # the recorder opens when the run starts: it never did


def test_a_recording_that_does_not_exist_is_named(tmp_path):
    missing = tmp_path / "nothing-here.csv"
    done = cli("view", missing, "--port", "0", timeout=60)
    assert done.returncode == 2, done.stderr
    line = one_clear_line(done.stderr)
    assert "nothing-here.csv" in line, line


def test_a_truncated_recording_is_served_with_a_warning(recording, tmp_path):
    cut = write_truncated(recording, tmp_path / "cut.csv")
    whole_rows = read_csv_rows(cut)  # this file's own reading: the last partial row dropped
    served = serve_recording(cut)
    try:
        state = served.state()
        scene = served.scene()
    finally:
        served.close()
    assert not LOGGED_ERROR.search(served.stderr), served.stderr
    assert state["mode"] == "recording"
    assert any("truncated" in w.lower() or "cut short" in w.lower()
               for w in state["warnings"]), state["warnings"]
    # what it serves is the whole rows before the cut, no more
    assert scene["duration_s"] == pytest.approx(whole_rows["time_s"][-1], abs=1.5e-3)


def test_a_port_in_use_is_refused_for_a_recording_too(recording, capsys, monkeypatch):
    """In this process, as the test above."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = in_process(capsys, monkeypatch, "view", recording, "--port", port, check=False)
    assert done.returncode == 2, done.stderr
    line = one_clear_line(done.stderr)
    assert str(port) in line and "in use" in line, line


# -- bad control messages over HTTP --------------------------------------------------
@pytest.mark.parametrize("side", ["above", "below"])
def test_a_slider_value_outside_its_bounds_is_refused_over_http(live, side):
    t = stiffness_tunable(live)
    value = t["upper"] * 10.0 if side == "above" else t["lower"] / 10.0
    before = live.state()
    status, reply = live.control({"type": "set", "target": TARGET, "value": value})
    assert status == 400 and reply["ok"] is False, (status, reply)
    assert_names(reply["error"], TARGET, value, t)
    assert_unchanged_and_running(live, before)


@pytest.mark.parametrize("message, named", [
    ({"type": "set", "target": "environment.7.stiffness", "value": 1e3},
     "environment.7.stiffness"),
    ({"type": "set", "target": TARGET, "value": "stiff"}, "stiff"),
    ({"type": "set", "target": TARGET, "value": None}, "value"),
    ({"type": "set", "target": TARGET}, "value"),
    ({"type": "warp", "factor": 9}, "warp"),
])
def test_an_unknown_target_a_non_number_and_an_unknown_message_are_refused(live, message,
                                                                            named):
    before = live.state()
    status, reply = live.control(message)
    assert status == 400 and reply["ok"] is False, (status, reply)
    assert named in reply["error"], reply["error"]
    assert_unchanged_and_running(live, before)


def test_a_body_that_is_not_json_is_refused(live):
    import urllib.error
    import urllib.request

    req = urllib.request.Request(live.url + "control", data=b"{not json", method="POST",
                                 headers={"Content-Type": "application/json"})
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(req, timeout=30)
    assert err.value.code == 400
    reply = json.loads(err.value.read())
    assert reply["ok"] is False and reply["error"]


# -- the WebSocket -------------------------------------------------------------------
async def _ws_exchange(url: str, messages: list[dict]) -> list[dict]:
    """Send each message with an id; return the replies by id, in order."""
    replies = {}
    async with aiohttp.ClientSession() as session:
        async with session.ws_connect(url + "ws") as ws:
            for n, m in enumerate(messages):
                await ws.send_str(json.dumps({**m, "id": n}))
            end = time.monotonic() + 20.0
            while len(replies) < len(messages) and time.monotonic() < end:
                msg = await ws.receive(timeout=20.0)
                assert msg.type == aiohttp.WSMsgType.TEXT, msg
                data = json.loads(msg.data)
                if data.get("type") == "reply":
                    replies[data["id"]] = data
    return [replies.get(n) for n in range(len(messages))]


def test_bad_messages_over_the_websocket_get_a_reply_and_change_nothing(live):
    t = stiffness_tunable(live)
    before = live.state()
    too_stiff = t["upper"] * 10.0
    bad = [
        {"type": "set", "target": TARGET, "value": too_stiff},
        {"type": "set", "target": TARGET, "value": -5.0},
        {"type": "set", "target": "controller.no_such_gain", "value": 1.0},
        {"type": "set", "target": TARGET, "value": "stiff"},
        {"type": "hand", "position_m": "left"},
        {"type": "seek", "time_s": 1.0},  # a recording's message, on a live run
        {"type": "warp"},
    ]
    replies = asyncio.run(_ws_exchange(live.url, bad))
    for message, reply in zip(bad, replies, strict=True):
        assert reply is not None, f"no reply to {message}"
        assert reply["ok"] is False and reply["error"], (message, reply)
    assert_names(replies[0]["error"], TARGET, too_stiff, t)
    assert_names(replies[1]["error"], TARGET, -5.0, t)
    assert "controller.no_such_gain" in replies[2]["error"]
    assert "stiff" in replies[3]["error"]
    assert "left" in replies[4]["error"] or "position_m" in replies[4]["error"]
    assert "warp" in replies[6]["error"]
    assert_unchanged_and_running(live, before)


def test_run_view_refuses_a_request_without_a_host_and_prints_no_traceback(live):
    """``hapticlab run --view`` itself: HTTP/1.1 without a ``Host`` over a plain socket
    gets a 400; the command's stderr shows nothing of it (aiohttp logged a traceback)."""
    before = live.stderr
    with socket.create_connection(("127.0.0.1", live.port), timeout=10) as sock:
        sock.sendall(b"GET /state HTTP/1.1\r\n\r\n")
        answer = sock.recv(65536)
    assert answer.startswith(b"HTTP/1.1 400") or answer.startswith(b"HTTP/1.0 400"), answer
    # a request after it is served (the server's one event loop handled the bad one first,
    # logging included), and the loop still runs
    assert live.state()["fault"] == 0
    time.sleep(0.3)  # the drain thread's read of what came before that answer
    assert not LOGGED_ERROR.search(live.stderr[len(before):]), live.stderr[len(before):]
    # (the module's fixture checks the whole of stderr again once the command has ended
    # and every byte is read: off a terminal no status line comes to wait for)


def test_the_hands_target_is_refused_beyond_either_end_stop_and_taken_at_it(live):
    """The end stops from the device preset (kth-ballscrew: +-50 mm, presets.py), not from
    the view: a target a micrometre beyond either is refused with both named, and the
    target stays as it was; one exactly at a stop is taken."""
    lower, upper = -0.050, 0.050
    assert live.scene()["travel_m"] == [lower, upper]
    try:
        for beyond in (lower - 1e-6, upper + 1e-6, -1.0):
            status, reply = live.control({"type": "hand", "position_m": beyond})
            assert status == 400 and reply["ok"] is False, reply
            assert "hand.position_m" in reply["error"]
            assert mentions_number(reply["error"], lower) and \
                mentions_number(reply["error"], upper), reply["error"]
            assert live.state()["hand_target_m"] is None
        for at in (lower, upper):
            status, reply = live.control({"type": "hand", "position_m": at})
            assert status == 200 and reply["position_m"] == at
            assert live.state()["hand_target_m"] == at
    finally:
        live.control({"type": "hand", "position_m": None})
    assert live.state()["hand_target_m"] is None


def test_a_value_inside_the_bounds_is_taken(live):
    """The positive control for the refusals above: a value in range is applied."""
    t = stiffness_tunable(live)
    old = live.state()["params"][TARGET]
    value = math.sqrt(t["lower"] * t["upper"])
    if math.isclose(value, old):
        value *= 2.0
    (reply,) = asyncio.run(_ws_exchange(live.url, [{"type": "set", "target": TARGET,
                                                    "value": value}]))
    assert reply["ok"] is True, reply
    live.wait_state(lambda s: s["params"][TARGET] == value and math.isclose(
        s["environment"][0]["stiffness_N_per_m"], value, rel_tol=1e-9), 10.0,
        "the new stiffness rendered")


async def _watch(url: str, frames: int) -> list[dict]:
    out = []
    async with aiohttp.ClientSession() as session:
        async with session.ws_connect(url + "ws") as ws:
            while len([m for m in out if m["type"] == "frame"]) < frames:
                msg = await ws.receive(timeout=30.0)
                assert msg.type == aiohttp.WSMsgType.TEXT, msg
                out.append(json.loads(msg.data))
    return out


def test_two_clients_watching_one_run_both_receive_frames(live):
    async def both():
        return await asyncio.gather(_watch(live.url, 30), _watch(live.url, 30))

    for messages in asyncio.run(both()):
        assert messages[0]["type"] == "scene" and messages[1]["type"] == "history"
        frames = [m for m in messages if m["type"] == "frame"]
        ticks = [f["state"]["tick"] for f in frames]
        seqs = [f["seq"] for f in frames]
        assert all(b > a for a, b in zip(seqs, seqs[1:], strict=False)), seqs
        assert ticks[-1] > ticks[0], ticks  # the run goes on while both watch
        n_channels = len(messages[0]["channels"])
        for f in frames:
            point = f["scope"]
            assert len(point["last"]) == len(point["min"]) == len(point["max"]) == n_channels
            for lo, last, hi in zip(point["min"], point["last"], point["max"], strict=True):
                if None not in (lo, last, hi):  # peak-detect: the band holds the last row
                    assert lo <= last <= hi, point


def test_a_host_beyond_this_machine_is_served_with_a_warning(recording):
    """Only 127.0.0.1 unless --host says otherwise; then a warning that anyone who can
    reach the address can move the device (the issue's rule)."""
    served = Served(["view", recording, "--host", "0.0.0.0", "--port", "0"])
    try:
        end = time.monotonic() + 60.0
        while "warning" not in served.stderr and time.monotonic() < end \
                and served.proc.poll() is None:
            time.sleep(0.05)
    finally:
        served.close()
    assert not LOGGED_ERROR.search(served.stderr), served.stderr
    warning = [ln for ln in served.stderr.splitlines() if ln.startswith("warning")]
    assert warning and "0.0.0.0" in warning[0] and "move the device" in warning[0], \
        served.stderr


def listening_addresses(port: int) -> list[str]:
    """The local addresses (hex, as the kernel writes them) of sockets listening on
    ``port``: Linux's /proc/net/tcp and tcp6, read here, not asked of the server."""
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = open(table).read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            address, hex_port = fields[1].rsplit(":", 1)
            if int(hex_port, 16) == port and fields[3] == "0A":  # 0A: LISTEN
                out.append(address)
    return out


def test_the_default_view_listens_on_loopback_only(live):
    assert live.url.startswith("http://127.0.0.1:")
    # 127.0.0.1 in the kernel's little-endian hex; a wildcard bind would be 00000000
    assert listening_addresses(live.port) == ["0100007F"]


def test_a_ctrl_c_as_the_view_announces_its_url_ends_it_cleanly(recording, monkeypatch):
    """``hapticlab view``: a Ctrl-C sent on the URL line (as a user or a script reading it
    does) may land before the command's wait; it still ends the view as Ctrl-C does,
    status 0 and the server stopped, not as an interrupted command (130)."""
    from hapticlab.cli import build_parser
    from hapticlab.cli import view as view_cli
    from hapticlab.view.server import ViewServer

    def interrupted(server, host):
        raise KeyboardInterrupt

    stopped = []
    stop = ViewServer.stop
    monkeypatch.setattr(view_cli, "_announce", interrupted)
    monkeypatch.setattr(ViewServer, "stop", lambda self: (stopped.append(self), stop(self)))
    args = build_parser().parse_args(["view", str(recording), "--port", "0"])
    try:
        status = view_cli.command(args)
    except KeyboardInterrupt:
        pytest.fail("the Ctrl-C escaped the view command (the CLI would exit 130)")
    assert status == 0
    assert len(stopped) == 1


def test_a_scene_being_made_holds_up_no_other_page(recording):
    """A live run's scene searches every slider's stable range (1-3 s after a change); it
    is made in the server's scene thread, so meanwhile ``/state`` is answered and a
    WebSocket page gets its frames. Here the scene is held for as long as the test needs
    (an event, not a time): ``/state`` must answer while a ``/scene`` request waits; made
    on the server's one asyncio thread, that request would hold ``/state`` until the
    30 s timeout and the event would never be set."""
    import threading
    import urllib.request

    from hapticlab.view.server import ViewServer
    from hapticlab.view.sources import RecordingSource

    release, entered = threading.Event(), threading.Event()

    class HeldScene(RecordingSource):
        def scene(self):
            entered.set()
            release.wait(60.0)
            return super().scene()

    server = ViewServer(HeldScene(recording), port=0)
    url = server.start()
    try:
        got: dict = {}

        def fetch_scene():
            with urllib.request.urlopen(url + "scene", timeout=90) as r:
                got["scene"] = json.loads(r.read())

        waiting = threading.Thread(target=fetch_scene, daemon=True)
        waiting.start()
        assert entered.wait(60.0), "the /scene request never reached the source"
        with urllib.request.urlopen(url + "state", timeout=30) as r:
            state = json.loads(r.read())
        assert r.status == 200 and state["mode"] == "recording"
        assert "scene" not in got  # /state was answered while the scene was still held
        release.set()
        waiting.join(90.0)
        assert got["scene"]["mode"] == "recording"
    finally:
        release.set()
        server.stop()
