"""Attacks on the UDP device server by a local process without the key: a flood.

A plain socket sending 52-byte COMMANDs with a wrong tag as fast as Python can (one
process; two) cut the STATEs a real client received from 1000/s to 315/s and 163/s,
with gaps of 40 and 136 ms, on this 2-core machine: the server read every waiting
datagram each tick, so a flood held the tick, and with it the held duty, past the
server's own 50 ms watchdog. A tick now reads at most ``MAX_DATAGRAMS_PER_TICK``; the
rest waits in the kernel's buffer. The server is ticked by hand on a real socket
(no clock), the packets are built here from docs/protocol-udp.md's layout.
"""

from __future__ import annotations

import hashlib
import math
import select
import socket
import struct
from types import SimpleNamespace

import pytest

from hapticlab.runtime.device_server import MAX_DATAGRAMS_PER_TICK, DeviceServer

KEY = bytes(range(32))
T_NS = 1_000_000
HELLO, HELLO_REPLY, COMMAND = 1, 2, 3


def packet(kind: int, seq: int, session: int, payload: bytes = b"", key: bytes = KEY) -> bytes:
    head = b"HL" + struct.pack("<BBIQQ", 2, kind, seq, session, 0) + payload
    return head + hashlib.blake2b(head, key=key, digest_size=16).digest()


def command(seq: int, session: int, duty: float, flags: int = 0, key: bytes = KEY) -> bytes:
    return packet(COMMAND, seq, session, struct.pack("<dI", duty, flags), key)


class Plant:
    period = T_NS * 1e-9
    has_force_sensor = False
    at_end_stop = False
    device = SimpleNamespace(name="plant")

    def __init__(self) -> None:
        self.duties: list[float] = []

    def sense(self, raw) -> None:
        raw[:] = (0.0, 0.0, math.nan)

    def step(self, duty: float) -> None:
        self.duties.append(duty)


@pytest.fixture
def served():
    plant = Plant()
    server = DeviceServer(plant, watchdog_s=0.05, key=KEY)
    server.bind()
    socks = []

    def connect() -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        s.connect(("127.0.0.1", server.port))
        s.setblocking(False)
        socks.append(s)
        return s

    yield server, plant, connect
    for s in socks:
        s.close()
    server.close()


def queued(server) -> None:
    assert select.select([server._sock], [], [], 5.0)[0]


def test_a_flood_without_the_key_cannot_hold_a_tick_or_the_duty(served):
    server, plant, connect = served
    server._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    now = [0]

    def tick(n: int = 1) -> None:
        for _ in range(n):
            now[0] += T_NS
            server.tick(now[0])

    client, attacker = connect(), connect()
    client.send(packet(HELLO, 1, 77))
    queued(server)
    tick()
    reply = client.recv(256)
    assert reply[3] == HELLO_REPLY
    session = 77 ^ struct.unpack_from("<Q", reply, 24)[0]
    client.send(command(2, session, 0.5))
    queued(server)
    tick()
    assert plant.duties[-1] == 0.5
    # the flood: three ticks' worth of forgeries, then the client's own zero behind them
    junk = command(10**6, session, 1.0, key=bytes(32))
    for _ in range(3 * MAX_DATAGRAMS_PER_TICK):
        attacker.send(junk)
    client.send(command(3, session, 0.0, flags=1))
    queued(server)
    before = server.counters.get("bad_mac", 0)
    tick()
    assert server.counters["bad_mac"] - before == MAX_DATAGRAMS_PER_TICK
    assert server.counters["backlog"] == 1 and plant.duties[-1] == 0.5
    tick(3)  # the forgeries are read and dropped, the client's zero is taken, none lost
    assert server.counters["bad_mac"] - before == 3 * MAX_DATAGRAMS_PER_TICK
    assert plant.duties[-1] == 0.0 and server.live
    # a flood that never lets up: every tick still steps the device, and the server's
    # own watchdog zeroes a session whose commands stopped (here, a command of 0.5
    # followed by silence) after its 50 ms, as without the flood
    client.send(command(4, session, 0.5))
    queued(server)
    tick()
    assert plant.duties[-1] == 0.5
    stepped = len(plant.duties)
    for _ in range(60):
        for _ in range(2 * MAX_DATAGRAMS_PER_TICK):
            try:
                attacker.send(junk)
            except BlockingIOError:
                break
        tick()
    assert len(plant.duties) == stepped + 60
    watchdog_ticks = round(0.05 / (T_NS * 1e-9))
    assert plant.duties[stepped + watchdog_ticks + 1:] == [0.0] * (60 - watchdog_ticks - 1)


def test_the_loops_driver_keys_with_the_guards_key_not_a_file_replaced_since(tmp_path):
    """The orphan guard (main process) read the key; the loop's driver opens a second later.
    If the key file is replaced in between (a server restarted on the port), a driver that
    read the file again would hold another key than the guard, whose zero on the loop's
    death would then be dropped as a bad tag. Here the file is replaced by another key
    before the driver opens: the handshake succeeds only under the guard's key, and the
    guard's zero then ends the session with no bad tag counted."""
    import threading
    import time

    from hapticlab.runtime import udp_protocol as proto
    from hapticlab.runtime.drivers import make_driver, orphan_guard, parse_device_url

    server = DeviceServer(Plant(), watchdog_s=10.0, key=KEY)
    server.bind()
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            server.tick(time.perf_counter_ns())
            time.sleep(0.0005)

    ticking = threading.Thread(target=serve, daemon=True)
    ticking.start()
    key_file = tmp_path / "k.key"
    proto.write_key_file(key_file, KEY)
    url = parse_device_url(f"udp://127.0.0.1:{server.port}", key_file=key_file)
    guard = orphan_guard(url, None, T_NS * 1e-9)
    try:
        key_file.unlink()
        proto.write_key_file(key_file, bytes(range(100, 132)))  # another server's key
        driver = make_driver(url, None, T_NS * 1e-9, **guard.driver_kwargs)
        driver.open()
        deadline = time.monotonic() + 10.0
        while server.applied_duty != 0.5 and time.monotonic() < deadline:
            driver.write(0.5)
            time.sleep(0.002)
        assert server.applied_duty == 0.5
        guard.zero()
        while server.client is not None and time.monotonic() < deadline:
            time.sleep(0.002)
        assert server.client is None and server.applied_duty == 0.0
        assert server.counters.get("bad_mac", 0) == 0
    finally:
        stop.set()
        ticking.join(5.0)
        guard.close()
        server.close()
