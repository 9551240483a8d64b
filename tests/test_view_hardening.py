"""The view's server against other sites' pages and odd requests.

Other sites' pages cannot move the device through the view.

A browser sends a request on behalf of a page with that page's ``Origin``
(the Fetch standard, "Origin header"; RFC 6455 section 4.1 for the WebSocket
handshake). A control request or a WebSocket from a foreign origin, and any
request whose ``Host`` is not a name of this machine (DNS rebinding), is
refused with 403 and changes nothing; a script without ``Origin`` is served.
The run is never started: the e-stop request is read back from the LiveRun.

Odd requests (malformed Host and Origin headers, numbers too long for
Python's int parser, nesting too deep, an id that is not JSON's, an integer
beyond any float) get a 4xx and a sentence, change nothing, and log no
error (a traceback on the server's stderr is aiohttp logging one).
"""

import asyncio
import json
import urllib.error
import urllib.request
from pathlib import Path

import aiohttp
import pytest

from hapticlab.runtime.live import LiveRun
from hapticlab.scenario import load_scenario
from hapticlab.view.server import ViewServer
from hapticlab.view.sources import LiveSource

EXAMPLES = Path(__file__).parent.parent / "examples"


@pytest.fixture
def served():
    run = LiveRun(load_scenario(EXAMPLES / "wall_fast_current_filter.toml"), duration=1.0)
    server = ViewServer(LiveSource(run), port=0)
    server.start()
    try:
        yield run, server
    finally:
        server.stop()


def post(url, body, headers):
    request = urllib.request.Request(url + "control", data=json.dumps(body).encode(),
                                     headers=headers, method="POST")
    try:
        with urllib.request.urlopen(request, timeout=10) as reply:
            return reply.status, reply.read().decode()
    except urllib.error.HTTPError as err:
        return err.code, err.read().decode()


def test_a_control_from_another_sites_page_is_refused(served):
    run, server = served
    status, text = post(server.url, {"type": "estop"}, {"Origin": "http://evil.example"})
    assert status == 403 and "evil.example" in text
    assert not run._estop_requested
    # the page's own origin, and a script with none, are served
    own = f"http://127.0.0.1:{server.port}"
    status, _ = post(server.url, {"type": "estop"}, {"Origin": own})
    assert status == 200 and run._estop_requested


@pytest.mark.parametrize("origin", [
    "http://127.0.0.1:{other}",      # another server on this machine: another site
    "https://127.0.0.1:{port}",      # another scheme: another origin (RFC 6454)
    "http://127.0.0.1",              # no port: 80, not the view's
    "http://127.0.0.1:{port}/page",  # not an origin at all (a path)
])
def test_an_origin_must_match_in_scheme_host_and_port(served, origin):
    run, server = served
    other = server.port + 1 if server.port < 65535 else server.port - 1
    origin = origin.format(port=server.port, other=other)
    status, text = post(server.url, {"type": "estop"}, {"Origin": origin})
    assert status == 403 and origin in text, (status, text)
    assert not run._estop_requested

    async def handshake():
        async with aiohttp.ClientSession() as session:
            try:
                async with session.ws_connect(server.url + "ws", headers={"Origin": origin}):
                    return 101
            except aiohttp.WSServerHandshakeError as err:
                return err.status

    assert asyncio.run(handshake()) == 403
    # the same origin, the host name in capitals (a host name is case-insensitive)
    status, _ = post(server.url, {"type": "estop"},
                     {"Origin": f"HTTP://127.0.0.1:{server.port}"})
    assert status == 200 and run._estop_requested


def raw_request(port: int, text: bytes) -> bytes:
    """``text`` sent as it is over a plain TCP socket; everything the server answers."""
    import socket

    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(text)
        chunks = []
        while True:
            try:
                chunk = sock.recv(65536)
            except TimeoutError:
                break
            if not chunk:
                break
            chunks.append(chunk)
    return b"".join(chunks)


@pytest.mark.parametrize("request_text", [
    b"GET /state HTTP/1.1\r\n\r\n",                       # HTTP/1.1 without a Host
    b"POST /control HTTP/1.1\r\nContent-Length: 17\r\n\r\n{\"type\": \"estop\"}",
    b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03\r\n\r\n",  # TLS sent to the port
])
def test_a_request_without_a_host_is_refused_with_400_and_no_traceback(served, capfd,
                                                                     caplog, request_text):
    run, server = served
    caplog.set_level("DEBUG")
    answer = raw_request(server.port, request_text)
    assert answer.split(b"\r\n", 1)[0].split(b" ")[1] == b"400", answer[:200]
    import time

    time.sleep(0.2)  # aiohttp logs after it answers
    err = capfd.readouterr().err
    assert "Traceback" not in err and err.strip() == "", err
    # nor through logging (which pytest captures; a terminal would show it)
    assert [r.getMessage() for r in caplog.records if r.exc_info or r.levelno >= 40] == []
    assert not run._estop_requested


@pytest.mark.parametrize("origin, host, same", [
    ("http://127.0.0.1:80", "127.0.0.1", True),       # the default port, written or not
    ("http://127.0.0.1", "127.0.0.1:80", True),
    ("http://LOCALHOST:8050", "localhost:8050", True),
    ("http://[::1]:8050", "[::1]:8050", True),
    ("https://127.0.0.1:443", "127.0.0.1", False),     # 443 is https's default, not 80
    ("https://127.0.0.1", "127.0.0.1:443", False),    # same port, another scheme
    ("http://127.0.0.1:8051", "127.0.0.1:8050", False),
    ("http://127.0.0.2:8050", "127.0.0.1:8050", False),
    ("null", "127.0.0.1:8050", False),                 # an opaque origin (a sandboxed page)
    ("http://127.0.0.1:99999", "127.0.0.1:8050", False),
    ("http://user@127.0.0.1:8050", "127.0.0.1:8050", False),
])
def test_same_origin_by_rfc_6454(origin, host, same):
    from hapticlab.view.server import same_origin

    assert same_origin(origin, host) is same


def test_a_rebound_host_name_is_refused(served):
    run, server = served
    status, text = post(server.url, {"type": "estop"}, {"Host": f"evil.example:{server.port}",
                                                         "Origin": "http://evil.example"})
    assert status == 403 and "not a name of this machine" in text
    request = urllib.request.Request(server.url + "state",
                                     headers={"Host": f"evil.example:{server.port}"})
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(request, timeout=10)
    assert err.value.code == 403
    assert not run._estop_requested


def test_a_websocket_from_another_origin_is_refused(served):
    run, server = served

    async def handshake(origin):
        async with aiohttp.ClientSession() as session:
            try:
                async with session.ws_connect(server.url + "ws",
                                              headers={"Origin": origin}) as ws:
                    # (a long wait only when it is broken: at load 11 it once took > 10 s)
                    first = await ws.receive(timeout=60)
                    return json.loads(first.data)["type"]
            except aiohttp.WSServerHandshakeError as err:
                return err.status

    assert asyncio.run(handshake("http://evil.example")) == 403
    assert asyncio.run(handshake(f"http://localhost:{server.port}")) == 403  # not the host
    assert asyncio.run(handshake(f"http://127.0.0.1:{server.port}")) == "scene"


def test_odd_requests_get_a_sentence_change_nothing_and_log_no_error(served, caplog):
    run, server = served
    caplog.set_level("ERROR")
    for headers in ({"Host": "[bad"}, {"Origin": "http://[bad"}):
        status, _ = post(server.url, {"type": "estop"}, headers)
        assert status in (400, 403)
    for body in ('{"type": "seek", "time_s": ' + "9" * 5000 + "}", "[" * 100_000,
                 b"\xff\xfe", '{"type": "set", "target": "environment.0.stiffness", '
                 '"value": ' + "9" * 400 + "}"):
        data = body.encode() if isinstance(body, str) else body
        request = urllib.request.Request(server.url + "control", data=data, method="POST")
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(request, timeout=10)
        assert err.value.code == 400
        reply = json.loads(err.value.read())
        assert reply["ok"] is False and len(reply["error"]) > 10
        assert "Overflow" not in reply["error"] and "Traceback" not in reply["error"]

    async def over_the_socket(text):
        async with aiohttp.ClientSession() as session:
            async with session.ws_connect(server.url + "ws") as ws:
                await ws.send_str(text)
                while True:
                    msg = json.loads((await ws.receive(timeout=10)).data)
                    if msg["type"] == "reply":
                        return msg

    for ident in ("NaN", "1e999", "true", "[1]"):
        reply = asyncio.run(over_the_socket('{"type": "estop", "id": ' + ident + "}"))
        assert reply["ok"] is False and '"id"' in reply["error"]
    assert not run._estop_requested  # refused for its id: not applied
    assert not [r for r in caplog.records if r.levelname == "ERROR"]


def test_view_options_without_view_are_refused_and_the_view_waits_the_hybrid_way(capsys,
                                                                                monkeypatch):
    """The refusal is the command's words and status, in this process (tests/cli_support.py);
    the run with --view a real process (its loop and its server)."""
    import subprocess
    import sys

    from cli_support import in_process

    cli = [sys.executable, "-m", "hapticlab.cli", "run",
           str(EXAMPLES / "wall_fast_current_filter.toml")]
    refused = in_process(capsys, monkeypatch, *cli[3:], "--port", "9000", check=False)
    assert refused.returncode == 2 and "add --view" in refused.stderr
    assert "Traceback" not in refused.stderr
    # with --view and no --wait, the loop sleeps then spins (a browser shares the machine)
    viewed = subprocess.run(cli + ["--view", "--port", "0", "--duration", "0.3", "--json",
                                   "--max-missed", "1000000"],
                            capture_output=True, text=True, timeout=300)
    assert viewed.returncode == 0, viewed.stderr
    assert json.loads(viewed.stdout)["wait"] == "hybrid"
    assert "view: http://127.0.0.1:" in viewed.stderr


def test_the_command_line_imports_the_server_and_the_simulated_device_only_to_use_them():
    """Every command builds the whole parser; aiohttp (0.3 s to import) must wait for a
    view to be served, and the simulated device (the engine's kernels, about 1 s) for a
    device server or a board emulator to make one."""
    import subprocess
    import sys

    probe = ("import sys, hapticlab.cli as c; c.build_parser(); "
             "print(*(m in sys.modules for m in ('aiohttp', 'hapticlab.view.server', "
             "'hapticlab.runtime.sim_device', 'hapticlab.engine.tick')))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=120)
    assert out.stdout.split() == ["False"] * 4, out.stderr
