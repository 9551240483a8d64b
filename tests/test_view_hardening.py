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
                    first = await ws.receive(timeout=10)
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


def test_view_options_without_view_are_refused_and_the_view_waits_the_hybrid_way():
    import subprocess
    import sys

    cli = [sys.executable, "-m", "hapticlab.cli", "run",
           str(EXAMPLES / "wall_fast_current_filter.toml")]
    refused = subprocess.run(cli + ["--port", "9000"], capture_output=True, text=True,
                             timeout=120)
    assert refused.returncode == 2 and "add --view" in refused.stderr
    assert "Traceback" not in refused.stderr
    # with --view and no --wait, the loop sleeps then spins (a browser shares the machine)
    viewed = subprocess.run(cli + ["--view", "--port", "0", "--duration", "0.3", "--json"],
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
             "'hapticlab.runtime.sim_device', 'hapticlab.engine.kernel')))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=120)
    assert out.stdout.split() == ["False"] * 4, out.stderr
