"""Attacks by killing processes: the loop's process killed with SIGKILL in a UDP run.

The main process zeroes the device through the udp driver's orphan guard (a COMMAND of
duty 0, then BYE), yet the summary's fault said "only the device's own watchdog stops
it", which tells the person holding the handle that the device went on for the
server's watchdog. The message now says who zeroed it. The server is a real
``device-server`` process whose own watchdog is 10 s, so that only the guard's BYE
can end the session at once; a HELLO built here from the key file then gets a
HELLO_REPLY (a new session), not BUSY (the old one still live).
"""

from __future__ import annotations

import hashlib
import os
import select
import signal
import socket
import struct
import subprocess
import sys
from pathlib import Path

from hapticlab.runtime.live import LiveRun
from hapticlab.runtime.safety import SafetyLimits
from hapticlab.scenario import load_scenario

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "wall_fast_current_filter.toml"
WAIT_S = 30.0
HELLO, HELLO_REPLY, BUSY = 1, 2, 6


def hello(seq: int, nonce: int, key: bytes) -> bytes:
    head = b"HL" + struct.pack("<BBIQQ", 2, HELLO, seq, nonce, 0)
    return head + hashlib.blake2b(head, key=key, digest_size=16).digest()


def test_a_killed_loop_on_udp_is_zeroed_by_the_guard_and_the_fault_says_so(tmp_path):
    key_file = tmp_path / "udp.key"
    server = subprocess.Popen([sys.executable, "-m", "hapticlab.runtime.device_server",
                               "--port", "0", "--wait", "sleep", "--watchdog", "10",
                               "--key-file", str(key_file)],
                              stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        assert select.select([server.stderr], [], [], WAIT_S)[0]
        port = int(server.stderr.readline().split("udp://127.0.0.1:")[1].split(" ")[0])
        # a loaded machine's late STATE is not what this tests: a 1 s watchdog
        limits = SafetyLimits(watchdog=1.0, max_missed=1_000_000)
        run = LiveRun(load_scenario(EXAMPLE), device=f"udp://127.0.0.1:{port}",
                      key_file=key_file, duration=60.0, safety=limits, wait="sleep")
        with run:
            os.kill(run._proc.pid, signal.SIGKILL)
            summary = run.wait(WAIT_S)
        died = [f["cause"] for f in summary["faults"] if "process died" in f["cause"]]
        assert died == ["the haptic loop's process died (exit status -9) before it could "
                        "zero the device: this process sent it a zero through the "
                        "driver's orphan guard"], summary["faults"]
        assert summary["orphan_zero_ms"] is not None
        # the guard's BYE reached the server: its session (watchdog 10 s) is over
        key = bytes.fromhex(key_file.read_text().strip())
        sock.connect(("127.0.0.1", port))
        sock.settimeout(WAIT_S)
        sock.send(hello(1, 12345, key))
        reply = sock.recv(256)
        assert reply[3] == HELLO_REPLY, reply[3]
    finally:
        sock.close()
        server.send_signal(signal.SIGINT)
        server.wait(WAIT_S)


def test_a_killed_sim_loop_is_not_said_to_wait_for_a_device_watchdog():
    limits = SafetyLimits(max_missed=1_000_000)
    with LiveRun(load_scenario(EXAMPLE), duration=60.0, safety=limits, wait="sleep") as run:
        os.kill(run._proc.pid, signal.SIGKILL)
        summary = run.wait(WAIT_S)
    died = [f["cause"] for f in summary["faults"] if "process died" in f["cause"]]
    assert died == ["the haptic loop's process died (exit status -9) before it could zero "
                    "the device: the simulated device ended with it"], summary["faults"]
