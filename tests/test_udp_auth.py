"""Who may drive a UDP device: protocol v2's key, sessions and sequence window, attacked.

A lock-step harness: a real :class:`DeviceServer` on a real socket, ticked by
hand with a clock the test owns (so a watchdog's expiry is a tick number, not
a race), in front of a stand-in plant that records the duty of every step.
The clients are the test's own: plain sockets that build each packet with
``struct`` and ``hashlib.blake2b`` from docs/protocol-udp.md, with the key
(a user's process that can read the key file) or without it (anyone else).

Expected numbers come from the protocol's rules: a dropped packet leaves
every duty the plant was stepped with equal to the last accepted command's;
a watchdog of ``W`` at ticks of ``T`` zeroes the first tick more than ``W``
after the last command, ``floor(W / T) + 1`` ticks later.
"""

from __future__ import annotations

import hashlib
import math
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import zlib
from types import SimpleNamespace

import numpy as np
import pytest
from cli_support import in_process

from hapticlab.runtime import udp_protocol as proto
from hapticlab.runtime.device_server import DeviceServer
from hapticlab.runtime.driver import DriverError
from hapticlab.runtime.drivers import make_driver, orphan_guard, parse_device_url
from hapticlab.runtime.drivers.udp import WATCHDOG_FAULT, UdpDriver

KIND = {"HELLO": 1, "HELLO_REPLY": 2, "COMMAND": 3, "STATE": 4, "BYE": 5, "BUSY": 6}
KEY = bytes(range(7, 39))
T_NS = 1_000_000  # the harness's tick, 1 ms
WAIT_S = 30.0


def tagged(kind: str, seq: int, session: int, payload: bytes = b"", key: bytes = KEY,
           version: int = 2) -> bytes:
    body = b"HL" + struct.pack("<BBIQQ", version, KIND[kind], seq, session, 0) + payload
    return body + hashlib.blake2b(body, key=key, digest_size=16).digest()


def command(seq: int, session: int, duty: float, flags: int = 0, key: bytes = KEY) -> bytes:
    return tagged("COMMAND", seq, session, struct.pack("<dI", duty, flags), key)


class Plant:
    """A stand-in for SimDevice: it records the duty of each step, reads a fixed ramp."""

    period = T_NS * 1e-9
    has_force_sensor = False
    at_end_stop = False
    device = SimpleNamespace(name="plant")

    def __init__(self) -> None:
        self.duties: list[float] = []

    def sense(self, raw) -> None:
        raw[:] = (len(self.duties) * 1e-6, 0.0, math.nan)

    def step(self, duty: float) -> None:
        self.duties.append(duty)


class Rig:
    """A device server ticked by hand: ``tick(n)`` runs n ticks, T apart."""

    def __init__(self, watchdog_s: float = 0.05) -> None:
        self.plant = Plant()
        self.server = DeviceServer(self.plant, watchdog_s=watchdog_s, key=KEY)
        self.server.bind()
        self.now = 0
        self.sockets: list[socket.socket] = []

    def tick(self, n: int = 1) -> None:
        for _ in range(n):
            self.now += T_NS
            self.server.tick(self.now)

    def socket(self) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.connect(("127.0.0.1", self.server.port))
        s.setblocking(False)
        self.sockets.append(s)
        return s

    def send(self, sock: socket.socket, *packets: bytes) -> None:
        """Send, and wait until the server's socket holds them (loopback queues at once)."""
        for data in packets:
            sock.send(data)
        assert select.select([self.server._sock], [], [], WAIT_S)[0]

    def close(self) -> None:
        for s in self.sockets:
            s.close()
        self.server.close()


def received(sock: socket.socket) -> list[bytes]:
    out = []
    while True:
        try:
            out.append(sock.recv(256))
        except BlockingIOError:
            return out


class Client:
    """A key holder written from the documented layout (not the UdpDriver)."""

    def __init__(self, rig: Rig, nonce: int, key: bytes = KEY) -> None:
        self.rig, self.nonce, self.key = rig, nonce, key
        self.sock = rig.socket()
        self.seq = 0
        self.session = 0
        self.server_nonce = 0

    def next_seq(self) -> int:
        self.seq += 1
        return self.seq

    def hello(self) -> bytes:
        data = tagged("HELLO", self.next_seq(), self.nonce, key=self.key)
        self.rig.send(self.sock, data)
        self.rig.tick()
        replies = received(self.sock)
        reply = replies[-1]
        assert reply[3] == KIND["HELLO_REPLY"] and reply[-16:] == hashlib.blake2b(
            reply[:-16], key=self.key, digest_size=16).digest()
        assert struct.unpack_from("<Q", reply, 8)[0] == self.nonce
        self.server_nonce = struct.unpack_from("<Q", reply, 24)[0]
        self.session = self.nonce ^ self.server_nonce
        return data

    def command(self, duty: float, flags: int = 0) -> bytes:
        data = command(self.next_seq(), self.session, duty, flags, self.key)
        self.rig.send(self.sock, data)
        return data

    def bye(self) -> None:
        self.rig.send(self.sock, tagged("BYE", self.next_seq(), self.session, key=self.key))


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def forgeries(session: int = 0) -> list[tuple[str, bytes]]:
    """What a process without the key can send: guesses, other keys, older versions."""
    other = bytes(32)
    return [
        ("bad_mac", tagged("HELLO", 1, 42, key=other)),
        ("bad_mac", tagged("HELLO", 2, 42)[:-16] + bytes(16)),
        ("bad_mac", command(10**6, session, 1.0, key=other)),
        ("bad_mac", tagged("BYE", 10**6, session, key=other)),
        ("wrong_version", b"HL" + struct.pack("<BBIQ", 1, 1, 3, 0)
         + struct.pack("<I", zlib.crc32(b"HL" + struct.pack("<BBIQ", 1, 1, 3, 0)))),
        ("malformed", b"hello"),
    ]


# -- a process without the key ----------------------------------------------------------
def test_without_the_key_no_state_and_no_motion_while_the_device_is_idle(rig):
    attacker = rig.socket()
    expected: dict[str, int] = {}
    for _ in range(20):
        for cause, data in forgeries():
            expected[cause] = expected.get(cause, 0) + 1
            rig.send(attacker, data)
        rig.tick()
    assert received(attacker) == []  # no HELLO_REPLY, no STATE: nothing at all
    assert rig.server.counters == expected
    assert rig.server.client is None and not rig.server.live
    assert rig.plant.duties == [0.0] * 20


def test_without_the_key_no_state_and_no_motion_while_a_run_is_active(rig):
    client = Client(rig, nonce=0xC0FFEE)
    client.hello()
    attacker = rig.socket()
    expected: dict[str, int] = {}
    for _ in range(50):
        client.command(0.3)
        for cause, data in forgeries(client.session):
            expected[cause] = expected.get(cause, 0) + 1
            rig.send(attacker, data)
        rig.tick()
    assert received(attacker) == []
    assert rig.server.counters == expected
    # every step after the first command held the client's duty, not the attacker's 1.0
    assert rig.plant.duties[1:] == [0.3] * 50
    states = [p for p in received(client.sock) if p[3] == KIND["STATE"]]
    assert len(states) == 50
    applied = [struct.unpack_from("<ddddII", p, 24)[3] for p in states]
    assert applied == [0.0] + [0.3] * 49  # the period before each STATE: 0 before the first


# -- one session at a time ---------------------------------------------------------------
def test_a_hello_while_a_session_is_live_is_refused_until_bye_or_its_watchdog(rig):
    first = Client(rig, nonce=1111)
    first.hello()
    first.command(0.2)
    rig.tick()
    second = Client(rig, nonce=2222)
    rig.send(second.sock, tagged("HELLO", 1, 2222))
    rig.tick()
    busy = received(second.sock)
    assert [p[3] for p in busy] == [KIND["BUSY"]] and len(busy[0]) == 40
    assert struct.unpack_from("<Q", busy[0], 8)[0] == 2222
    assert rig.server.counters == {"session_busy": 1}
    assert rig.plant.duties[-1] == 0.2 and rig.server.client == first.sock.getsockname()
    # the refused one's commands are a foreign sender's
    rig.send(second.sock, command(2, 2222, 0.9))
    rig.tick()
    assert rig.server.counters["foreign_sender"] == 1 and rig.plant.duties[-1] == 0.2
    # BYE ends the session: the next HELLO opens one
    first.bye()
    rig.tick()
    second.seq = 2
    second.hello()
    second.command(-0.4)
    rig.tick()
    assert rig.plant.duties[-1] == -0.4
    # the live one falls silent: a HELLO is refused while its watchdog (50 ms) has not run
    # out, and taken once it has
    third = Client(rig, nonce=3333)
    rig.tick(49)
    rig.send(third.sock, tagged("HELLO", 1, 3333))
    rig.tick()
    assert rig.server.counters["session_busy"] == 2
    rig.tick(1)
    third.seq = 1
    third.hello()
    assert rig.server.client == third.sock.getsockname()


def test_a_pending_session_is_replaced_by_a_new_hello(rig):
    """Before its first COMMAND a session is not live: it holds nothing, so a HELLO from a
    key holder replaces it (no STATE was ever sent to the first)."""
    first = Client(rig, nonce=1)
    first.hello()
    second = Client(rig, nonce=2)
    second.hello()
    rig.send(first.sock, command(2, first.session, 0.5))
    second.command(0.1)
    rig.tick()
    assert rig.plant.duties[-1] == 0.1
    assert rig.server.counters == {"foreign_sender": 1}
    assert [p for p in received(first.sock) if p[3] == KIND["STATE"]] == []


# -- a dropped packet changes nothing ------------------------------------------------------
@pytest.mark.parametrize("cause, attack", [
    ("bad_duty", lambda c, s: command(s, c.session, math.nan)),
    ("bad_duty", lambda c, s: command(s, c.session, -1.5)),
    ("bad_duty", lambda c, s: command(s, c.session, 1.0000001)),
    ("bad_mac", lambda c, s: command(s, c.session, 0.9, key=bytes(32))),
    ("wrong_session", lambda c, s: command(s, c.session ^ 1, 0.9)),
])
def test_a_dropped_command_far_ahead_moves_no_window(rig, cause, attack):
    """The issue's attack: a COMMAND with a far-ahead sequence that is dropped (NaN duty:
    bad_duty) must not move the window, or every genuine command after it is stale."""
    client = Client(rig, nonce=77)
    client.hello()
    client.command(0.25)
    rig.tick()
    rig.send(client.sock, attack(client, client.seq + 1_000_000))
    rig.tick()
    assert rig.server.counters == {cause: 1}
    assert rig.plant.duties[-1] == 0.25
    for duty in (0.5, -0.5, 0.125):
        client.command(duty)  # the next genuine sequence numbers, all far behind the attack's
        rig.tick()
        assert rig.plant.duties[-1] == duty
    assert rig.server.counters == {cause: 1}


def test_a_duty_below_minus_one_is_never_obeyed(rig):
    client = Client(rig, nonce=5)
    client.hello()
    for duty in (-1.0, -1.5, -math.inf, 1.0, 1.5, math.inf):
        client.command(duty)
        rig.tick()
    assert rig.plant.duties[1:] == [-1.0, -1.0, -1.0, 1.0, 1.0, 1.0]
    assert rig.server.counters == {"bad_duty": 4}


# -- a previous session's packets ----------------------------------------------------------
def test_packets_of_a_previous_session_are_rejected(rig):
    client = Client(rig, nonce=0xAAAA)
    old_hello = client.hello()
    old_session = client.session
    old_ns = client.server_nonce
    client.command(0.2)
    rig.tick()
    client.bye()
    rig.tick()
    # the same user, the same socket, a new session
    client.nonce = 0xBBBB
    client.hello()
    assert client.server_nonce != old_ns
    client.command(0.1)
    rig.tick()
    # a COMMAND of the old session, tagged with the key and far ahead: the session id differs
    rig.send(client.sock, command(client.seq + 10**6, old_session, 0.9))
    rig.tick()
    assert rig.server.counters == {"wrong_session": 1} and rig.plant.duties[-1] == 0.1
    client.bye()
    rig.tick()
    # the old HELLO replayed while no session is live: it is answered (a new server nonce),
    # but no STATE follows, and the old session's commands do not act
    attacker = rig.socket()
    rig.send(attacker, old_hello)
    rig.tick()
    reply = received(attacker)
    assert [p[3] for p in reply] == [KIND["HELLO_REPLY"]]
    assert struct.unpack_from("<Q", reply[0], 24)[0] not in (old_ns, client.server_nonce)
    for s in range(3, 30):
        rig.send(attacker, command(s, old_session, 0.9))
        rig.tick()
    assert received(attacker) == []
    assert rig.plant.duties[-27:] == [0.0] * 27
    assert rig.server.counters["wrong_session"] == 28


def test_state_reports_the_applied_duty_its_command_and_the_watchdog(rig):
    """STATE at tick k describes [t_k-1, t_k): the duty held, the COMMAND it came from, and
    (flag bit 1) whether the watchdog zeroed it. With W = 50 ms and T = 1 ms the first
    zeroed period begins 51 ticks after the command's (50 ms is not yet "more than W")."""
    client = Client(rig, nonce=9)
    client.hello()
    client.command(0.75)
    seq = client.seq
    rig.tick()  # the command's tick: its STATE describes the period before it
    rig.tick(60)
    states = [struct.unpack_from("<ddddII", p, 24) for p in received(client.sock)
              if p[3] == KIND["STATE"]]
    duty = [s[3] for s in states]
    flags = [s[5] for s in states]
    assert [s[4] for s in states[1:]] == [seq] * 60
    # ticks j = 0 .. 60 after the command's: periods j = 0 .. 50 hold it (j T <= W), from
    # j = 51 on the watchdog zeroes; STATE j describes period j - 1
    assert duty[0] == 0.0 and duty[1:52] == [0.75] * 51 and duty[52:] == [0.0] * 9
    assert [f & 2 for f in flags] == [0] * 52 + [2] * 9
    assert rig.plant.duties[1:] == [0.75] * 51 + [0.0] * 10


# -- the schedule after a stall -----------------------------------------------------------
def test_the_server_rebases_after_a_stall_instead_of_bursting():
    """A clock the test owns; the wait at tick 10 stalls 2 s (as SIGSTOP would). Re-based,
    every tick after the stall starts a period after the one before; a burst would start
    the 2000 missed ticks at once (gap 0)."""
    plant = Plant()
    server = DeviceServer(plant, key=KEY)
    server.bind()
    clock = [5_000_000]
    starts: list[int] = []
    tick = server.tick

    def record(now_ns):
        starts.append(now_ns)
        tick(now_ns)

    server.tick = record

    def wait(deadline, _mode):
        clock[0] = max(clock[0], deadline)
        if len(starts) == 10:
            clock[0] += 2_000_000_000
        if len(starts) == 20:  # a short stall: 3.5 periods late
            clock[0] += 3_500_000
        if len(starts) == 40:
            server.stop()
        return clock[0]

    try:
        server.serve(now_ns=lambda: clock[0], wait=wait)
    finally:
        server.close()
    gaps = np.diff(starts)
    assert list(gaps[:9]) == [T_NS] * 9
    assert gaps[9] == T_NS + 2_000_000_000
    assert list(gaps[10:19]) == [T_NS] * 9
    assert gaps[19] == T_NS + 3_500_000  # any tick more than a period late re-bases
    assert list(gaps[20:]) == [T_NS] * (len(gaps) - 20)
    assert server.rebases == 2 and server.late_ticks == 2


def _read_lines(stream, count: int, timeout: float) -> list[str]:
    """``count`` lines off a binary pipe, read as they come (select on its descriptor,
    which a text wrapper's buffer would hide), within ``timeout`` seconds in all."""
    end = time.monotonic() + timeout
    data = b""
    while data.count(b"\n") < count:
        ready, _, _ = select.select([stream], [], [], max(0.0, end - time.monotonic()))
        chunk = os.read(stream.fileno(), 65536) if ready else b""
        assert chunk, f"the device server printed {data!r} and no more in time"
        data += chunk
    return [line + "\n" for line in data.decode().split("\n")[:count]]


def _read_line(stream, timeout: float) -> str:
    ready, _, _ = select.select([stream], [], [], timeout)
    assert ready, "the device server printed nothing in time"
    return stream.readline()


def test_a_stopped_server_process_resumes_at_its_rate(tmp_path):
    """Real process, real SIGSTOP for 2 s. The STATEs' own time stamps (the server's clock)
    after it resumes: at 1 kHz, about 200 in 200 ms; a burst would put the 2000 missed
    ticks' STATEs within a few ms of each other. Bounded generously (fewer than 700)."""
    proc = subprocess.Popen([sys.executable, "-m", "hapticlab", "device-server",
                             "--port", "0", "--wait", "sleep", "--watchdog", "5"],
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        line = _read_line(proc.stderr, WAIT_S * 2)
        port = int(line.split("udp://127.0.0.1:")[1].split(" ")[0])
        key = bytes.fromhex(proto.default_key_path(port).read_text().strip())
        sock.connect(("127.0.0.1", port))
        sock.settimeout(WAIT_S)
        sock.send(tagged("HELLO", 1, 99, key=key))
        reply = sock.recv(256)
        session = 99 ^ struct.unpack_from("<Q", reply, 24)[0]
        sock.send(command(2, session, 0.0, key=key))
        times = []
        while len(times) < 100:
            data = sock.recv(256)
            if data[3] == KIND["STATE"]:
                times.append(struct.unpack_from("<Q", data, 16)[0])
        proc.send_signal(signal.SIGSTOP)
        time.sleep(2.0)
        stopped_at = time.monotonic_ns()
        while received_nonblocking(sock):  # what was on its way before the stop
            pass
        proc.send_signal(signal.SIGCONT)
        after = []
        while not after or after[-1] - after[0] < 200_000_000:
            data = sock.recv(256)
            if data[3] == KIND["STATE"]:
                t = struct.unpack_from("<Q", data, 16)[0]
                if t > stopped_at:
                    after.append(t)
        assert len(after) < 700, len(after)
    finally:
        proc.terminate()
        proc.wait(WAIT_S)
        sock.close()


def received_nonblocking(sock: socket.socket) -> bool:
    sock.setblocking(False)
    try:
        sock.recv(256)
        return True
    except BlockingIOError:
        return False
    finally:
        sock.settimeout(WAIT_S)


# -- the driver's view: C1 ------------------------------------------------------------------
@pytest.fixture
def served():
    """A device server in a thread, in real time (sleeping), with the stand-in plant."""
    plant = Plant()
    server = DeviceServer(plant, watchdog_s=0.05, clock="sleep", key=KEY)
    server.bind()
    thread = threading.Thread(target=server.serve, daemon=True)
    thread.start()
    try:
        yield server, plant
    finally:
        server.stop()
        thread.join(WAIT_S)
        server.close()


def poll(predicate, what: str):
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(2e-4)
    raise AssertionError(f"timed out waiting for {what}")


def test_the_driver_reports_what_the_device_applied_and_its_watchdog(served):
    server, plant = served
    driver = UdpDriver("127.0.0.1", server.port, 0.001, key=KEY)
    driver.open()
    raw = np.zeros(3)
    try:
        poll(lambda: driver.read(raw), "the first STATE after open's zero")
        assert driver.duty_applied == 0.0 and driver.device_fault == ""
        # the loop still starting (no write yet) while the server's watchdog runs out: the
        # flag comes, but it zeroed nothing the loop asked for, so it is no fault
        poll(lambda: driver.read(raw) and driver.state_flags & proto.STATE_WATCHDOG,
             "the watchdog's flag before any write")
        assert driver.device_fault == ""

        def applied():
            driver.write(0.5)
            return driver.read(raw) and driver.duty_applied == 0.5

        poll(applied, "the device to report duty 0.5")
        assert driver.duty_commanded_for_applied == 0.5 and driver.device_fault == ""
        # silence: the server's watchdog zeroes, and the driver says so in words
        poll(lambda: driver.read(raw) and driver.device_fault, "the watchdog's report")
        assert driver.device_fault == WATCHDOG_FAULT
        assert driver.duty_applied == 0.0 and driver.duty_commanded_for_applied == 0.5
        assert 0.0 in plant.duties and 0.5 in plant.duties
    finally:
        driver.close()


def test_a_driver_gets_the_device_once_a_dead_sessions_watchdog_runs_out(served):
    """A client that died without BYE holds the session until the server's watchdog (50 ms)
    runs out; a new client keeps asking (a BUSY is not final) and gets it then."""
    server, _plant = served
    first = UdpDriver("127.0.0.1", server.port, 0.001, key=KEY)
    first.open()
    first.write(0.1)
    poll(lambda: server.applied_duty == 0.1, "the first session driving")
    first._drop_socket()  # dies: no zero, no BYE
    second = UdpDriver("127.0.0.1", server.port, 0.001, key=KEY, hello_timeout_s=WAIT_S)
    second.open()
    try:
        # the session is the second's as soon as its HELLO is answered ...
        assert server.client == second._sock.getsockname()
        # ... and the reply leaves within the tick that accepts it, before that tick
        # applies its duty (0: a new session starts from rest, not from the dead one's
        # 0.1), so the applied duty is read once that tick has ended, not at once (under
        # load the test read the previous tick's 0.1 in between)
        poll(lambda: server.applied_duty == 0.0, "the new session's first tick at duty 0")
        second.write(0.2)
        poll(lambda: server.applied_duty == 0.2, "the second session driving")
    finally:
        second.close()


def test_a_second_driver_is_told_the_device_is_busy(served):
    server, _plant = served
    server.watchdog_ns = 10 * 10**9  # the first session stays live however slow this is
    first = UdpDriver("127.0.0.1", server.port, 0.001, key=KEY)
    first.open()
    try:
        first.write(0.1)
        poll(lambda: server.applied_duty == 0.1, "the first session driving")
        second = UdpDriver("127.0.0.1", server.port, 0.001, key=KEY)
        with pytest.raises(DriverError) as err:
            second.open()
        assert str(err.value) == (
            f"udp://127.0.0.1:{server.port}: the device server is driven by another client "
            "(one session at a time): end that run, or wait until its watchdog has expired")
        assert server.applied_duty == 0.1
    finally:
        first.close()
    # asked again every 50 ms until its 1 s timeout, refused each time
    assert set(server.counters) == {"session_busy"} and server.counters["session_busy"] >= 2


# -- the loop's death: C2 -------------------------------------------------------------------
LOOP_LIKE = """
import sys, time
import numpy as np
from hapticlab.runtime.drivers import make_driver, parse_device_url
url = parse_device_url(sys.argv[1], key_file=sys.argv[2])
driver = make_driver(url, None, 0.001, sock_fd=int(sys.argv[3]), shared_fd=int(sys.argv[4]))
driver.open()
raw = np.zeros(3)
print("open", flush=True)
while True:
    driver.write(0.5)
    driver.read(raw)
    time.sleep(0.0005)
"""


def test_the_guard_zeroes_the_device_when_the_loop_process_is_killed(served, tmp_path):
    server, plant = served
    server.watchdog_ns = 10 * 10**9  # its own watchdog cannot be what zeroes it here
    key_file = tmp_path / "k.key"
    proto.write_key_file(key_file, KEY)
    url = parse_device_url(f"udp://127.0.0.1:{server.port}", key_file=key_file)
    guard = orphan_guard(url, None, 0.001)
    assert guard is not None
    try:
        fds = guard.driver_kwargs
        proc = subprocess.Popen(
            [sys.executable, "-c", LOOP_LIKE, url.text, str(key_file), str(fds["sock_fd"]),
             str(fds["shared_fd"])], pass_fds=guard.pass_fds, stdout=subprocess.PIPE,
            text=True)
        try:
            assert _read_line(proc.stdout, WAIT_S * 2) == "open\n"
            poll(lambda: server.applied_duty == 0.5, "the loop-like process driving 0.5")
            killed = time.perf_counter()
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(WAIT_S)
            dead = time.perf_counter()
            guard.zero()
            poll(lambda: server.applied_duty == 0.0 and server.client is None,
                 "the device zeroed and the session ended")
            zeroed = time.perf_counter()
        finally:
            proc.kill()
            proc.wait()
            proc.stdout.close()
    finally:
        guard.close()
    assert not server.applied_by_watchdog
    assert server.counters.get("stale_or_duplicate", 0) == 0
    # generous: one server period (1 ms) and the scheduler's latency, on a loaded machine
    assert zeroed - dead < 1.0
    print(f"\nloop death -> zero: {1e3 * (zeroed - killed):.2f} ms from SIGKILL, "
          f"{1e3 * (zeroed - dead):.2f} ms from the death being seen")
    assert plant.duties[-1] == 0.0


def test_serial_and_sim_need_no_guard():
    assert orphan_guard(parse_device_url("sim"), None, 0.001) is None
    assert orphan_guard(parse_device_url("serial:/dev/null"), None, 0.001) is None


def test_make_driver_passes_the_guards_kwargs(tmp_path):
    key_file = tmp_path / "k.key"
    proto.write_key_file(key_file, KEY)
    url = parse_device_url("udp://127.0.0.1:5999", key_file=key_file)
    with pytest.raises(TypeError):
        make_driver(url, None, 0.001, no_such_option=1)
    assert make_driver(url, None, 0.001).url == "udp://127.0.0.1:5999"


def test_a_key_file_for_a_device_that_is_not_udp_is_refused():
    with pytest.raises(Exception, match=r"--key-file = 'k' is not allowed with --device "
                                        r"'sim': a key file is for udp://HOST:PORT devices"):
        parse_device_url("sim", key_file="k")


def test_a_server_on_a_non_loopback_address_warns_as_the_view_does():
    proc = subprocess.Popen([sys.executable, "-m", "hapticlab", "device-server",
                             "--port", "0", "--host", "0.0.0.0", "--wait", "sleep"],
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL)
    try:
        # (read off the pipe itself, unbuffered: the two lines may come in one read)
        ready, warning = _read_lines(proc.stderr, 2, WAIT_S * 2)
        assert ready.startswith("device-server: kth-ballscrew on udp://0.0.0.0:")
        assert warning == (
            "warning: the device is served on 0.0.0.0, not only on this machine: anyone who "
            "can reach that address and holds the key file can move the device; anyone at "
            "all can see its packets and drop or delay them\n")
    finally:
        proc.terminate()
        assert proc.wait(WAIT_S) == 0
        proc.stderr.close()


def test_the_ready_line_comes_after_the_host_check(monkeypatch, capsys, tmp_path):
    """The ready line means "serving": the host check (it imports the view's aiohttp,
    0.5 s from the line to the first reply on a loaded machine) is made before it, so a
    client started on the line meets the server within its 1 s handshake; the warning
    still follows the line."""
    import hapticlab.view.server as view_server
    from hapticlab.cli import main
    from hapticlab.runtime.device_server import DeviceServer

    checked = view_server.is_local

    def is_local(host):
        print("host checked", file=sys.stderr, flush=True)
        return checked(host)

    monkeypatch.setattr(view_server, "is_local", is_local)
    monkeypatch.setattr(DeviceServer, "serve", lambda self: None)
    capsys.readouterr()
    assert main(["device-server", "--port", "0", "--host", "0.0.0.0", "--wait", "sleep",
                 "--key-file", str(tmp_path / "key")]) == 0
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == "host checked", lines
    assert lines[1].startswith("device-server: kth-ballscrew on udp://0.0.0.0:"), lines
    assert lines[2].startswith("warning: the device is served on 0.0.0.0"), lines


# -- hapticlab run --key-file --------------------------------------------------------------
EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "examples",
                       "wall_fast_current_filter.toml")


@pytest.mark.parametrize("device, mode, words", [
    ("udp://127.0.0.1:5999", 0o644, "has mode 0644: others may read or change it, so the key "
                                    "is not secret; allowed is 0600"),
    ("sim", 0o600, "--key-file = '{path}' is not allowed with --device 'sim': a key file is "
                   "for udp://HOST:PORT devices only"),
])
def test_run_refuses_a_bad_key_file_in_one_line(tmp_path, device, mode, words, capsys,
                                                 monkeypatch):
    """The first refusal in a real process (its exit status, its stderr alone); the second
    is the same command's words, so it calls ``main()`` here (tests/cli_support.py)."""
    path = tmp_path / "k.key"
    path.write_text(KEY.hex() + "\n")
    os.chmod(path, mode)
    args = ["run", EXAMPLE, "--duration", "0.1", "--device", device, "--key-file", str(path)]
    if device == "sim":
        result = in_process(capsys, monkeypatch, *args, check=False)
    else:
        result = subprocess.run([sys.executable, "-m", "hapticlab.cli", *args],
                                capture_output=True, text=True, timeout=180)
    assert result.returncode == 2 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hapticlab: error: "), result.stderr
    assert words.format(path=path) in lines[0]


def test_steady_state_ticks_keep_no_memory(rig):
    """The hot path, tag included, keeps nothing: 1000 ticks of a live session (a COMMAND
    through the server, a STATE through the driver's decoder) leave the interpreter's count
    of allocated blocks where it was (what the tag makes per packet is freed at once)."""
    client = Client(rig, nonce=3)
    client.hello()
    key = proto.PacketKey(KEY)
    buf = proto.new_buffer()
    rx = bytearray(256)
    mv = memoryview(rx)
    expect = (proto.STATE,)

    def ticks(n):
        for _ in range(n):
            client.seq += 1
            k = proto.pack_command(buf, key, client.seq, client.session, 0, 0.25)
            client.sock.send(memoryview(buf)[:k])
            select.select([rig.server._sock], [], [], WAIT_S)
            rig.tick()
            select.select([client.sock], [], [], WAIT_S)
            n_rx = client.sock.recv_into(rx)
            proto.decode_header(mv, n_rx, expect, key)

    rig.plant.duties = [0.0] * 3000  # preallocated list growth is the stand-in's, not ours
    rig.plant.step = lambda duty: None
    ticks(500)  # warm up
    blocks = sys.getallocatedblocks()
    ticks(1000)
    assert sys.getallocatedblocks() - blocks < 50
    assert rig.server.applied_duty == 0.25


def test_the_server_makes_a_fresh_256_bit_key():
    """docs/protocol-udp.md: a fresh 256-bit key (32 bytes) for each server, written as
    one line of 64 hex digits."""
    a, b = DeviceServer(Plant()), DeviceServer(Plant())
    try:
        assert len(a.key) == 32 and len(b.key) == 32
        assert a.key != b.key
    finally:
        a.close()
        b.close()


def test_state_flag_bit_0_is_the_end_stop_and_bit_1_stays_clear(rig):
    """docs/protocol-udp.md, STATE flags: bit 0 at an end stop, bit 1 the server's own
    watchdog. A plant at its end stop, commanded every tick: flags == 1 exactly."""
    rig.plant.at_end_stop = True
    client = Client(rig, nonce=11)
    client.hello()
    for _ in range(5):
        client.command(0.1)
        rig.tick()
    flags = [struct.unpack_from("<ddddII", p, 24)[5] for p in received(client.sock)
             if p[3] == KIND["STATE"]]
    assert flags == [1] * 5


@pytest.mark.parametrize("size, allowed", [(15, False), (16, True), (64, True), (65, False)])
def test_a_key_has_16_to_64_bytes(size, allowed):
    """docs/protocol-udp.md: a key of 16 to 64 bytes (at least 128 bits, at most BLAKE2b's
    64-byte key); anything else is refused in one line naming its length."""
    if allowed:
        proto.PacketKey(bytes(range(size)))
    else:
        with pytest.raises(proto.KeyFileError, match=f"a key of {size} bytes"):
            proto.PacketKey(bytes(range(size)))


def test_a_new_nonce_from_the_same_address_is_a_new_hello_not_a_repeat(rig):
    """A HELLO is the same session's again only when both its address and its nonce are
    the session's (docs/protocol-udp.md). From the session's own address with another
    nonce it is a new HELLO: while the session is pending it replaces it (the reply
    echoes the new N_c), and once the session is live it is refused with BUSY."""
    client = Client(rig, nonce=21)
    client.hello()
    client.nonce = 22
    client.hello()  # asserts a HELLO_REPLY echoing 22
    assert rig.server.counters == {}
    client.command(0.3)
    rig.tick()
    assert rig.plant.duties[-1] == 0.3
    rig.send(client.sock, tagged("HELLO", client.next_seq(), 23))
    rig.tick()
    replies = [p for p in received(client.sock) if p[3] == KIND["BUSY"]]
    assert len(replies) == 1 and struct.unpack_from("<Q", replies[0], 8)[0] == 23
    assert rig.server.counters == {"session_busy": 1}
    assert rig.plant.duties[-1] == 0.3


def test_the_clients_own_hello_again_is_answered_only_while_pending_and_newer(rig):
    """docs/protocol-udp.md, sessions: the client's own HELLO sent again (same nonce,
    newer sequence) while pending is answered again with the same N_s; the same HELLO
    replayed (not newer) is stale_or_duplicate, and so is a repeated HELLO in a live
    session, newer or not: no reply, and the session goes on."""
    client = Client(rig, nonce=31)
    first = client.hello()
    n_s = client.server_nonce
    client.hello()  # newer sequence, same nonce: the same answer
    assert client.server_nonce == n_s and rig.server.counters == {}
    rig.send(client.sock, first)  # the first HELLO replayed: not newer
    rig.tick()
    assert [p[3] for p in received(client.sock)] == []
    assert rig.server.counters == {"stale_or_duplicate": 1}
    client.command(0.4)
    rig.tick()
    received(client.sock)
    rig.send(client.sock, tagged("HELLO", client.next_seq(), 31))  # live: newer, same nonce
    rig.tick()
    assert [p[3] for p in received(client.sock)] == [KIND["STATE"]]
    assert rig.server.counters == {"stale_or_duplicate": 2}
    client.command(0.6)
    rig.tick()
    assert rig.plant.duties[-2:] == [0.4, 0.6]


def test_every_server_packet_carries_the_next_sequence_number_busy_included(rig):
    """docs/protocol-udp.md, the header: the sequence is per sender, +1 for each packet it
    sends. The server's STATEs and a BUSY to another client between two of them, in the
    order they were sent, count on by one with no gap and no repeat."""
    first = Client(rig, nonce=41)
    first.hello()
    first.command(0.2)
    rig.tick()
    second = Client(rig, nonce=42)
    rig.send(second.sock, tagged("HELLO", 1, 42))
    rig.tick()
    first.command(0.2)
    rig.tick()
    busy = received(second.sock)
    assert [p[3] for p in busy] == [KIND["BUSY"]]
    seqs = sorted(struct.unpack_from("<I", p, 4)[0] for p in received(first.sock) + busy)
    assert len(seqs) == 4  # three STATEs (hello() took the reply) and the BUSY
    assert seqs == list(range(seqs[0], seqs[0] + 4))
