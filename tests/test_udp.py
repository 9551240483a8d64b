"""The UDP device link: protocol v2's bytes, the driver, the device server.

Reference numbers come from outside the code under test:

* packet bytes are built here with ``struct`` and ``hashlib.blake2b`` (keyed,
  16-byte digest: RFC 7693) from the layout in docs/protocol-udp.md, never
  with the encoder;
* the device's rest position and current under a held duty come from the
  DC motor's static balance with the published figures of the PHANToM
  preset (Maxon RE 25 118743 datasheet: R = 2.18 ohm, k_t = 0.0234 N*m/A;
  Rice PHANToM model: capstan 5 mm / 56 mm drum and sector, 0.20955 m link;
  24 V supply): at rest the back-EMF is zero, so ``i = d U / R`` and the
  hand's spring balances the motor, ``k_h x = (k_t / P) i``, within the
  static-friction band ``F_s / k_h`` and one encoder count.

Real sockets on 127.0.0.1 and real server processes, which write their key
where a user's client finds it (udp_protocol.default_key_path); nothing is
timed: every wait polls against a generous deadline. That includes the handshake: a
driver that expects an answer waits for it up to WAIT_S (``hello_timeout_s``), not the
driver's default 1 s, which a loaded machine overran (the server prints its ready line,
then imports the view's aiohttp for its host check, 0.5 s quiet, before it serves;
4 failures at load 9). The default's own message is checked where nobody answers.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import zlib
from contextlib import contextmanager

import numpy as np
import pytest

from hapticlab.runtime import udp_protocol as proto
from hapticlab.runtime.driver import DriverError
from hapticlab.runtime.drivers.udp import UdpDriver

# the layout of docs/protocol-udp.md, written out again here
KIND = {"HELLO": 1, "HELLO_REPLY": 2, "COMMAND": 3, "STATE": 4, "BYE": 5, "BUSY": 6}
WAIT_S = 60.0  # the longest any poll waits (a cold numba cache compiles first)
KEY = bytes(range(100, 132))  # a 256-bit key for the tests that need no server process

# PHANToM Premium joint 2 (preset docstring's published figures)
R_OHM, KT_NM_PER_A, SUPPLY_V = 2.18, 0.0234, 24.0
P_M_PER_RAD = 0.20955 * 0.005 / 0.056
STATIC_FRICTION_N = 0.06
COUNTS_PER_REV = 4096
HAND_K = 2000.0


def tag(body: bytes, key: bytes = KEY) -> bytes:
    return hashlib.blake2b(body, key=key, digest_size=16).digest()


def packet(kind: str, seq: int, time_ns: int, payload: bytes = b"", version: int = 2,
           magic: bytes = b"HL", session: int = 0, key: bytes = KEY) -> bytes:
    body = magic + struct.pack("<BBIQQ", version, KIND[kind], seq, session, time_ns) + payload
    return body + tag(body, key)


def v1_packet(kind: str, seq: int, time_ns: int, payload: bytes = b"",
              version: int = 1) -> bytes:
    """Version 1's layout (16-byte header, CRC-32 trailer), as it was documented."""
    body = b"HL" + struct.pack("<BBIQ", version, KIND[kind], seq, time_ns) + payload
    return body + struct.pack("<I", zlib.crc32(body))


def state_packet(seq: int, position: float, current: float, force: float, flags: int = 0,
                 duty_applied: float = 0.0, command_seq: int = 0, **kw) -> bytes:
    return packet("STATE", seq, 1000 + seq, struct.pack(
        "<ddddII", position, current, force, duty_applied, command_seq, flags), **kw)


def command_packet(seq: int, duty: float, flags: int = 0, **kw) -> bytes:
    return packet("COMMAND", seq, 5 + seq, struct.pack("<dI", duty, flags), **kw)


def hello_reply_packet(seq: int, server_nonce: int, period: float, has_force: bool, name: str,
                       **kw) -> bytes:
    return packet("HELLO_REPLY", seq, 77, struct.pack("<QdB", server_nonce, period,
                                                      int(has_force))
                  + name.encode().ljust(32, b"\0"), **kw)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def poll(predicate, what: str, timeout: float = WAIT_S):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(1e-4)
    raise AssertionError(f"timed out waiting for {what}")


# -- the encoder's bytes against the documented layout --------------------------------
def test_packets_have_the_documented_bytes():
    buf, key = proto.new_buffer(), proto.PacketKey(KEY)
    n = proto.pack_command(buf, key, 7, 0xABCD, 12, -0.25, 1)
    assert n == 52 and bytes(buf[:n]) == packet("COMMAND", 7, 12, struct.pack("<dI", -0.25, 1),
                                    session=0xABCD)
    n = proto.pack_state(buf, key, 2**32 - 1, 2**64 - 1, 2**63, 0.0125, -1.5, math.nan, 0.75,
                         41, 3)
    expect = packet("STATE", 2**32 - 1, 2**63, struct.pack(
        "<ddddII", 0.0125, -1.5, math.nan, 0.75, 41, 3), session=2**64 - 1)
    assert n == 80 and bytes(buf[:n]) == expect
    n = proto.pack_hello(buf, key, 0, 0x1122334455667788, 99)
    assert n == 40 and bytes(buf[:n]) == packet("HELLO", 0, 99, session=0x1122334455667788)
    n = proto.pack_bye(buf, key, 4, 5, 99)
    assert n == 40 and bytes(buf[:n]) == packet("BYE", 4, 99, session=5)
    n = proto.pack_busy(buf, key, 4, 5, 99)
    assert n == 40 and bytes(buf[:n]) == packet("BUSY", 4, 99, session=5)
    n = proto.pack_hello_reply(buf, key, 1, 9, 77, 2**64 - 2, 0.00025, True, "kth-ballscrew")
    assert n == 89 and bytes(buf[:n]) == hello_reply_packet(1, 2**64 - 2, 0.00025, True,
                                                            "kth-ballscrew", session=9)
    # the first bytes spelled out once, independent of struct
    assert bytes(buf[:4]) == b"HL\x02\x02" and bytes(buf[4:8]) == b"\x01\x00\x00\x00"
    assert bytes(buf[8:16]) == b"\x09" + bytes(7)
    # the tag's primitive is RFC 7693's keyed BLAKE2b: the reference implementation's
    # first keyed known answer (blake2b-kat.txt: key 00..3f, empty message) holds here
    assert hashlib.blake2b(b"", key=bytes(range(64))).hexdigest().startswith("10ebb677")


def test_decoder_reads_hand_built_packets_and_names_each_fault():
    key = proto.PacketKey(KEY)
    mv = memoryview(bytearray(state_packet(9, 0.001, 2.0, -3.5, 1, 0.25, 8, session=77)))
    assert proto.decode_header(mv, 80, (KIND["STATE"],), key) == (KIND["STATE"], 9, 77, 1009)
    assert proto.unpack_state(mv) == (0.001, 2.0, -3.5, 0.25, 8, 1)
    good = state_packet(9, 0.001, 2.0, -3.5)
    corrupt = bytearray(good)
    corrupt[30] ^= 0x01
    cases = {
        "bad_mac": bytes(corrupt),
        "bad_mac ": state_packet(9, 0.001, 2.0, -3.5, key=bytes(32)),  # another key
        "wrong_version": state_packet(9, 0.0, 0.0, 0.0, version=3),
        "wrong_version ": v1_packet("STATE", 9, 1, struct.pack("<dddI", 0, 0, 0, 0)),
        "wrong_version  ": v1_packet("STATE", 9, 1, struct.pack("<dddI", 0, 0, 0, 0),
                                     version=0) + bytes(32),
        "malformed": good[:70],
        # too long, and tagged whole: the length is the kind's, exactly
        "malformed ": (lambda b: b + tag(b))(good[:-16] + bytes(8)),
        "wrong_kind": command_packet(9, 0.5),
    }
    for cause, data in cases.items():
        buf = bytearray(128)
        buf[:len(data)] = data
        with pytest.raises(proto.ProtocolError) as err:
            proto.decode_header(memoryview(buf), len(data), (KIND["STATE"],), key)
        assert err.value.cause == cause.strip()
    with pytest.raises(proto.ProtocolError) as err:
        proto.decode_header(memoryview(bytearray(state_packet(1, 0, 0, 0, magic=b"XX"))), 80,
                            (KIND["STATE"],), key)
    assert err.value.cause == "malformed"


def test_sequence_numbers_wrap_as_rfc1982_says():
    # RFC 1982 section 3.2, SERIAL_BITS = 32: i1 > i2 when 0 < (i1 - i2) mod 2^32 < 2^31
    assert proto.seq_newer(0, 2**32 - 1)
    assert proto.seq_newer(5, 4) and not proto.seq_newer(4, 5) and not proto.seq_newer(4, 4)
    assert not proto.seq_newer(2**31 + 4, 4)
    assert proto.seq_newer(2**31 + 3, 4)


# -- the key file ---------------------------------------------------------------------
def test_key_file_is_written_for_its_user_only_and_read_back(tmp_path):
    path = tmp_path / "sub" / "k.key"
    proto.write_key_file(path, KEY)
    assert os.stat(path).st_mode & 0o777 == 0o600
    assert os.stat(path.parent).st_mode & 0o777 == 0o700
    assert path.read_text() == KEY.hex() + "\n"
    assert proto.read_key_file(path) == KEY
    proto.write_key_file(path, bytes(32))  # a stale key is replaced whole
    assert proto.read_key_file(path) == bytes(32)
    assert os.listdir(path.parent) == ["k.key"]  # no temporary file left


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o620, 0o644])
def test_a_key_file_others_may_read_is_refused_in_one_line(tmp_path, mode):
    path = tmp_path / "k.key"
    path.write_text(KEY.hex())
    os.chmod(path, mode)
    with pytest.raises(DriverError) as err:
        UdpDriver("127.0.0.1", 5000, 0.001, key_file=path)
    message = str(err.value)
    assert "\n" not in message
    assert message == (f"udp://127.0.0.1:5000: key file {str(path)!r} has mode {mode:04o}: "
                       "others may read or change it, so the key is not secret; allowed is "
                       f"0600 (chmod 600 {path})")


def test_a_missing_or_broken_key_file_is_one_line(tmp_path):
    with pytest.raises(DriverError, match=r"does not exist \(is a device server of this user on "
                                          r"port 5000\? start one with"):
        UdpDriver("127.0.0.1", 5000, 0.001, key_file=tmp_path / "none.key")
    short = tmp_path / "short.key"
    short.write_text("abcd\n")
    os.chmod(short, 0o600)
    with pytest.raises(DriverError, match=r"does not hold a key: allowed is one line of 32 to "
                                          r"128 hex digits"):
        UdpDriver("127.0.0.1", 5000, 0.001, key_file=short)


def test_default_key_path_follows_xdg_runtime_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    assert proto.default_key_path(5005) == tmp_path / "hapticlab" / "udp-5005.key"
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path / "absent"))
    assert proto.default_key_path(5005) == (
        __import__("pathlib").Path.home() / ".config" / "hapticlab" / "udp-5005.key")


# -- the driver against a raw socket --------------------------------------------------
SERVER_NONCE = 0x0123456789ABCDEF


@pytest.fixture
def fake_server():
    """A bare UDP socket that answers one HELLO with a hand-built HELLO_REPLY."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(WAIT_S)
    got = {}

    def answer():
        data, addr = sock.recvfrom(128)
        got["hello"], got["addr"] = data, addr
        nonce = struct.unpack_from("<Q", data, 8)[0]
        got["nonce"], got["session"] = nonce, nonce ^ SERVER_NONCE
        sock.sendto(hello_reply_packet(3, SERVER_NONCE, 0.001, True, "fake", session=nonce),
                    addr)

    thread = threading.Thread(target=answer, daemon=True)
    thread.start()
    try:
        yield sock, got, thread
    finally:
        sock.close()


def test_driver_drops_and_counts_bad_packets_without_touching_raw(fake_server):
    sock, got, thread = fake_server
    driver = UdpDriver("127.0.0.1", sock.getsockname()[1], 0.001, key=KEY,
                       hello_timeout_s=WAIT_S)
    driver.open()
    thread.join()
    try:
        nonce, session = got["nonce"], got["session"]
        assert got["hello"] == packet("HELLO", 0, struct.unpack_from("<Q", got["hello"], 16)[0],
                                      session=nonce)
        assert driver.has_force_sensor and driver.device_name == "fake"
        # open() made the session live with a zero COMMAND, sequence 1
        data = sock.recv(128)
        assert data[:16] == command_packet(1, 0.0, 1, session=session)[:16]
        assert struct.unpack_from("<dI", data, 24) == (0.0, 1) and data[-16:] == tag(data[:-16])
        raw = np.zeros(3)
        sock.sendto(state_packet(10, 0.002, 1.25, -4.0, session=session), got["addr"])
        poll(lambda: driver.read(raw), "the first STATE")
        np.testing.assert_array_equal(raw, [0.002, 1.25, -4.0])
        corrupt = bytearray(state_packet(11, 9.0, 9.0, 9.0, session=session))
        corrupt[-1] ^= 0xFF
        bad = [
            ("bad_mac", bytes(corrupt)),
            ("bad_mac", state_packet(11, 9.0, 9.0, 9.0, session=session, key=bytes(32))),
            ("wrong_version", state_packet(11, 9.0, 9.0, 9.0, version=1, session=session)),
            ("wrong_version", v1_packet("STATE", 11, 1, struct.pack("<dddI", 9, 9, 9, 0))),
            ("malformed", state_packet(11, 9.0, 9.0, 9.0, session=session)[:36]),  # truncated
            ("wrong_session", state_packet(11, 9.0, 9.0, 9.0, session=session ^ 1)),
            ("wrong_session", state_packet(11, 9.0, 9.0, 9.0, session=nonce)),
            ("stale_or_duplicate", state_packet(10, 9.0, 9.0, 9.0, session=session)),
            ("stale_or_duplicate", state_packet(8, 9.0, 9.0, 9.0, session=session)),
            ("wrong_kind", command_packet(11, 0.5, session=session)),
        ]
        expected: dict[str, int] = {}
        for cause, data in bad:
            expected[cause] = expected.get(cause, 0) + 1
            sock.sendto(data, got["addr"])

            def counted(cause=cause):
                assert not driver.read(raw)
                return driver.counters.get(cause, 0) == expected[cause]

            poll(counted, f"the {cause} packet to be counted")
            np.testing.assert_array_equal(raw, [0.002, 1.25, -4.0])
        assert driver.counters == expected
        # the drops moved no window: sequence 11, which each of them carried, is taken now
        sock.sendto(state_packet(11, -0.003, 0.5, 1.0, flags=2, session=session), got["addr"])
        poll(lambda: driver.read(raw), "the next good STATE")
        np.testing.assert_array_equal(raw, [-0.003, 0.5, 1.0])
        assert driver.state_flags == 2
        # several waiting: the newest wins, one True
        for seq in (13, 14, 15):
            sock.sendto(state_packet(seq, seq * 1e-3, 0.0, 0.0, session=session), got["addr"])
        poll(lambda: driver.read(raw) and raw[0] == 0.015, "the newest of three")
        assert not driver.read(raw)
        # a late second HELLO_REPLY (a HELLO sent again during the handshake) is no fault
        sock.sendto(hello_reply_packet(16, SERVER_NONCE, 0.001, True, "fake", session=nonce),
                    got["addr"])
        sock.sendto(state_packet(17, 0.017, 0.0, 0.0, session=session), got["addr"])
        poll(lambda: driver.read(raw) and raw[0] == 0.017, "the STATE after a late reply")
        assert driver.counters == expected
        # what the driver sends: hand-decoded COMMANDs and BYE
        driver.write(0.375)
        data = sock.recv(128)
        assert data[:4] == b"HL\x02\x03" and len(data) == 52
        assert struct.unpack_from("<Q", data, 8)[0] == session
        assert struct.unpack_from("<dI", data, 24) == (0.375, 0)
        assert data[36:] == tag(data[:36])
        first_seq = struct.unpack_from("<I", data, 4)[0]
        driver.zero()
        data = sock.recv(128)
        assert struct.unpack_from("<dI", data, 24) == (0.0, 1)
        assert struct.unpack_from("<I", data, 4)[0] == first_seq + 1
        # the applied duty the device reports, and the command it names
        sock.sendto(state_packet(18, 0.0, 0.0, 0.0, duty_applied=0.125, command_seq=first_seq,
                                 session=session), got["addr"])
        poll(lambda: driver.read(raw), "a STATE naming the COMMAND applied")
        assert driver.duty_applied == 0.125 and driver.duty_commanded_for_applied == 0.375
        assert driver.device_fault == ""
    finally:
        driver.close()
    assert sock.recv(128)[:4] == b"HL\x02\x03"  # close: zero first
    bye = sock.recv(128)
    assert bye[:4] == b"HL\x02\x05" and len(bye) == 40 and bye[-16:] == tag(bye[:-16])
    driver.close()  # idempotent


def test_each_open_draws_a_new_nonce(fake_server):
    """The client's half of the session's freshness: two sessions, two nonces (64 random
    bits: equal by chance once in 2^64)."""
    sock, got, thread = fake_server
    driver = UdpDriver("127.0.0.1", sock.getsockname()[1], 0.001, key=KEY,
                       hello_timeout_s=WAIT_S)
    driver.open()
    thread.join()
    first = got["nonce"]
    driver.close()
    sock.setblocking(False)
    while True:  # everything of the first session (its HELLOs, COMMANDs, BYE) goes
        try:
            sock.recv(128)
        except BlockingIOError:
            break
    sock.settimeout(WAIT_S)
    thread = threading.Thread(target=lambda: got.update(
        nonce=struct.unpack_from("<Q", sock.recvfrom(128)[0], 8)[0]), daemon=True)
    thread.start()
    driver.hello_timeout_s = 0.2
    with pytest.raises(DriverError):
        driver.open()  # nobody answers this time: the HELLO is all we need
    thread.join()
    assert got["nonce"] != first


def test_driver_refuses_a_server_with_another_period(fake_server):
    sock, _got, thread = fake_server
    driver = UdpDriver("127.0.0.1", sock.getsockname()[1], 0.0005, key=KEY,
                       hello_timeout_s=WAIT_S)
    with pytest.raises(DriverError, match=r"period 0\.001 s \(1000 Hz\).*0\.0005 s \(2000 Hz\)"):
        driver.open()
    thread.join()


def test_driver_ignores_a_reply_to_another_hello_and_one_under_another_key():
    """The client's nonce binds the reply to its HELLO: a HELLO_REPLY recorded earlier (or
    signed with another key) does not open a session; the real one then does."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(WAIT_S)
    got = {}

    def answer():
        data, addr = sock.recvfrom(128)
        nonce = struct.unpack_from("<Q", data, 8)[0]
        sock.sendto(hello_reply_packet(3, 5, 0.001, True, "old", session=nonce ^ 1), addr)
        sock.sendto(hello_reply_packet(4, 5, 0.001, True, "forged", session=nonce,
                                       key=bytes(32)), addr)
        sock.sendto(hello_reply_packet(5, 5, 0.001, True, "real", session=nonce), addr)
        got["nonce"] = nonce

    thread = threading.Thread(target=answer, daemon=True)
    thread.start()
    driver = UdpDriver("127.0.0.1", sock.getsockname()[1], 0.001, key=KEY,
                       hello_timeout_s=WAIT_S)
    try:
        driver.open()
        thread.join()
        assert driver.device_name == "real"
        assert driver.counters == {"wrong_session": 1, "bad_mac": 1}
    finally:
        driver.close()
        sock.close()


def test_unreachable_server_is_one_clear_line():
    port = free_port()
    driver = UdpDriver("127.0.0.1", port, 0.001, key=KEY)
    with pytest.raises(DriverError) as err:
        driver.open()
    assert str(err.value) == (
        f"udp://127.0.0.1:{port}: no answer from a device server within 1 s "
        f"(start one with `hapticlab device-server --port {port}`; a server that drops every "
        "packet as bad_mac has another key: check --key-file)")
    driver.zero()  # works after a failed open
    driver.close()


def test_bad_driver_arguments_name_the_field():
    with pytest.raises(Exception, match=r"udp port = 70000 is not allowed"):
        UdpDriver("127.0.0.1", 70000, 0.001, key=KEY)
    with pytest.raises(Exception, match=r"period = 0 is not allowed"):
        UdpDriver("127.0.0.1", 5000, 0, key=KEY)


# -- a real device server --------------------------------------------------------------
def _read_line(stream, timeout: float) -> str:
    ready, _, _ = select.select([stream], [], [], timeout)
    if not ready:
        raise AssertionError("the device server printed nothing in time")
    return stream.readline()


@contextmanager
def device_server(*args: str, wait: str = "hybrid"):
    """A ``device-server`` process on a free port; yields ``(process, port)``; always ended
    (SIGTERM first, so that it removes its key file, as it does for a user)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "hapticlab", "device-server", "--port", "0",
         "--wait", wait, *args],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=os.environ.copy())
    match = None
    try:
        line = _read_line(proc.stderr, WAIT_S * 2)
        match = re.fullmatch(r"device-server: (\S+) on udp://127\.0\.0\.1:(\d+) at (\S+) Hz, "
                             r"key in (\S+)\n", line)
        assert match, line
        port = int(match.group(2))
        assert match.group(4) == str(proto.default_key_path(port))
        yield proc, port
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(WAIT_S)
            except subprocess.TimeoutExpired:
                proc.kill()
        if proc.wait() < 0 and match:  # killed: it could not remove its key; the test does
            proto.default_key_path(int(match.group(2))).unlink(missing_ok=True)
        proc.stderr.close()


def client(port: int, period: float = 0.001) -> UdpDriver:
    """A driver of the server on ``port`` that waits for the server's reply up to WAIT_S
    (the module's docstring): it returns the moment the reply comes."""
    return UdpDriver("127.0.0.1", port, period, hello_timeout_s=WAIT_S)


def server_key(port: int) -> bytes:
    """The key a user's own tool would read: the hex line in the default key file."""
    return bytes.fromhex(proto.default_key_path(port).read_text().strip())


def phantom_scenario(tmp_path) -> str:
    path = tmp_path / "phantom.toml"
    path.write_text(
        '[device]\npreset = "phantom-premium"\n'
        '[controller]\narchitecture = "open-loop-impedance"\n'
        "[environment]\nobjects = []\n"
        f'[operator]\ntype = "hand"\nstiffness = {HAND_K}\ndamping = 10.0\n'
        'motion = { type = "hold", level = 0.0 }\n')
    return str(path)


def settle(driver: UdpDriver, duty: float, raw: np.ndarray, clean: int = 500) -> None:
    """Command ``duty`` until ``clean`` STATEs in a row say the server's watchdog is quiet."""
    run = [0]

    def settled():
        driver.write(duty)
        if driver.read(raw):
            run[0] = 0 if driver.state_flags & proto.STATE_WATCHDOG else run[0] + 1
        return run[0] >= clean

    poll(settled, f"{clean} commanded ticks at duty {duty}")


def test_server_readings_follow_the_motor_balance(tmp_path):
    quantum = P_M_PER_RAD * 2 * math.pi / COUNTS_PER_REV
    band = STATIC_FRICTION_N / HAND_K + quantum
    with device_server(phantom_scenario(tmp_path)) as (_proc, port):
        driver = client(port)
        driver.open()
        try:
            assert driver.device_name == "phantom-premium" and not driver.has_force_sensor
            raw = np.zeros(3)
            settle(driver, 0.0, raw)  # the hand at rest, no drive: it stays put
            assert abs(raw[0]) <= quantum and raw[1] == 0.0 and math.isnan(raw[2])
            for duty in (0.05, -0.05):
                settle(driver, duty, raw)
                current = duty * SUPPLY_V / R_OHM
                assert raw[1] == pytest.approx(current, rel=1e-6)
                assert raw[0] == pytest.approx(KT_NM_PER_A / P_M_PER_RAD * current / HAND_K,
                                               abs=band)
        finally:
            driver.close()


def test_server_watchdog_zeroes_a_silent_client(tmp_path):
    with device_server(phantom_scenario(tmp_path), "--watchdog", "0.05") as (_proc, port):
        driver = client(port)
        driver.open()
        try:
            raw = np.zeros(3)
            settle(driver, 0.05, raw, clean=200)
            assert raw[1] > 0.5  # driven
            # silence: reads only; the flag comes, and the current decays to zero at rest
            poll(lambda: driver.read(raw) and driver.state_flags & proto.STATE_WATCHDOG,
                 "the server's watchdog flag")
            poll(lambda: driver.read(raw) and raw[1] == 0.0 and abs(raw[0]) < 1e-4,
                 "the device back at rest without drive")
            assert driver.state_flags & proto.STATE_WATCHDOG
            settle(driver, 0.05, raw, clean=200)  # commands again: the flag clears, it drives
            assert raw[1] == pytest.approx(0.05 * SUPPLY_V / R_OHM, rel=1e-6)
        finally:
            driver.close()


def test_server_drops_bad_commands(tmp_path):
    """A raw client with the key: every bad COMMAND is ignored, so the watchdog stays set and
    no current flows; then a good one drives (the check can see a command that acts)."""
    with device_server(phantom_scenario(tmp_path)) as (_proc, port):
        key = server_key(port)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.settimeout(WAIT_S)
            sock.connect(("127.0.0.1", port))
            nonce = 0x5EED
            sock.send(packet("HELLO", 100, 1, session=nonce, key=key))
            data = sock.recv(128)  # the reply, hand-decoded
            assert len(data) == 89 and data[:4] == b"HL\x02\x02"
            assert data[-16:] == tag(data[:-16], key)
            assert struct.unpack_from("<Q", data, 8)[0] == nonce
            server_nonce, period, has_force, name = struct.unpack_from("<QdB32s", data, 24)
            assert (period, has_force, name.rstrip(b"\0")) == (0.001, 0, b"phantom-premium")
            session = nonce ^ server_nonce

            def cmd(s, duty, **kw):
                return command_packet(s, duty, session=session, key=key, **kw)

            def states(count: int, send) -> list[tuple[float, float, int]]:
                seen = []
                while len(seen) < count:
                    send(len(seen))
                    data = sock.recv(128)
                    if data[3] == KIND["STATE"]:
                        pos, cur, _f, _d, _c, flags = struct.unpack_from("<ddddII", data, 24)
                        seen.append((pos, cur, flags))
                return seen

            seq = [101]

            def sending(make):
                def send(_i):
                    seq[0] += 1
                    sock.send(make(seq[0]))
                return send

            def corrupt(s):
                data = bytearray(cmd(s, 0.05))
                data[26] ^= 0x10
                return bytes(data)

            sock.send(cmd(101, 0.0))  # the session goes live: STATE streams from now on
            bad = {
                "bad tag": corrupt,
                "another key": lambda s: command_packet(s, 0.05, session=session,
                                                        key=bytes(32)),
                "wrong version": lambda s: cmd(s, 0.05, version=9),
                "version 1": lambda s: v1_packet("COMMAND", s, 1, struct.pack("<dI", 0.05, 0)),
                "another session": lambda s: command_packet(s, 0.05, session=session ^ 1,
                                                            key=key),
                "truncated": lambda s: cmd(s, 0.05)[:50],
                "duty above 1": lambda s: cmd(s, 1.5),
                "duty below -1": lambda s: cmd(s, -1.5),
                "NaN duty": lambda s: cmd(s, math.nan),
            }
            for what, make in bad.items():
                for _pos, cur, flags in states(120, sending(make))[-40:]:
                    assert flags & 2 and cur == 0.0, what
            # no dropped packet moved the window: the newest accepted sequence is still 101;
            # send it again, and older ones
            for what, make in (("duplicate", lambda s: cmd(101, 0.05)),
                               ("older", lambda s: cmd(100 - s % 50, 0.05))):
                for _pos, cur, flags in states(120, lambda i, make=make: sock.send(make(i)))[-40:]:
                    assert flags & 2 and cur == 0.0, what
            # the next sequence after 101 is taken: it drives (0.05 duty: 0.55 A)
            seq[0] = 101
            seen = states(300, sending(lambda s: cmd(s, 0.05)))
            assert not seen[-1][2] & 2 and seen[-1][1] > 0.5
            # the first HELLO again, then old commands with a large duty: a server that
            # took the repeated HELLO would reset its window and obey them (0.9 duty
            # drives about 18 times the 0.55 A of duty 0.05); it must drop both
            sock.send(packet("HELLO", 100, 1, session=nonce, key=key))
            stale = cmd(102, 0.9)
            seen = states(300, lambda i: sock.send(stale))
            assert max(cur for _pos, cur, _flags in seen) < 0.6
            assert seen[-1][2] & 2  # no valid command: its watchdog zeroed the duty
            sock.send(packet("BYE", seq[0] + 1, 1, session=session, key=key))


def test_handshake_and_force_sensor_of_the_default_device():
    with device_server("--rate", "2000") as (_proc, port):
        with pytest.raises(DriverError, match="0.0005 s"):
            client(port).open()
        driver = client(port, 0.0005)
        driver.open()
        try:
            assert driver.device_name == "kth-ballscrew" and driver.has_force_sensor
            raw = np.full(3, np.nan)
            settle(driver, 0.0, raw, clean=20)
            assert np.all(np.isfinite(raw))  # the force sensor reads a number
        finally:
            driver.close()


def test_server_killed_mid_run_reads_false_and_never_raises(tmp_path):
    with device_server(phantom_scenario(tmp_path)) as (proc, port):
        driver = client(port)
        driver.open()
        raw = np.zeros(3)
        settle(driver, 0.02, raw, clean=20)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        driver.read(raw)  # what the server sent before it died
        kept = raw.copy()

        def refused():
            driver.write(0.02)
            assert not driver.read(raw)
            return driver.counters.get("unreachable", 0) > 0

        poll(refused, "the kernel's port-unreachable")
        for _ in range(100):
            driver.write(0.02)
            assert not driver.read(raw)
        np.testing.assert_array_equal(raw, kept)
        driver.close()


# -- the command line ------------------------------------------------------------------
def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hapticlab", "device-server", *args],
                          capture_output=True, text=True, timeout=WAIT_S * 2)


def test_cli_port_in_use_is_one_line_and_exit_2(capsys, monkeypatch):
    """The command's words and status, in this process (tests/cli_support.py); the
    server's real processes are the tests above and below."""
    from cli_support import in_process

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        result = in_process(capsys, monkeypatch, "device-server", "--port", str(port),
                            check=False)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "already in use" in result.stderr
    assert result.stderr.startswith(f"hapticlab: error: --port = {port}:")


@pytest.mark.parametrize("args, words", [
    (("--rate", "0"), "--rate = 0.0 is not allowed: must be a finite number > 0 and <= 10000 "
                      "(Hz)"),
    (("--rate", "20000"), "--rate = 20000.0 is not allowed"),
    (("--rate", "nan"), "--rate = nan is not allowed"),
    (("--watchdog", "-1"), "--watchdog = -1.0 is not allowed"),
    (("--port", "70000"), "--port = 70000 is not allowed"),
    (("--device", "nope"), "device.preset"),
    (("--preset", "nope"), "device.preset"),  # the old spelling
    (("SCENARIO", "--device", "phantom-premium"), "not both"),
])
def test_cli_bad_input_is_one_line_and_exit_2(args, words, tmp_path, capsys):
    """In this process (the same entry point as ``python -m``, without its start-up)."""
    from hapticlab.cli import main

    args = [phantom_scenario(tmp_path) if a == "SCENARIO" else a for a in args]
    argv = args if "--port" in args else ["--port", "0", *args]
    assert main(["device-server", *argv]) == 2
    err = capsys.readouterr().err
    if "--preset" in argv:  # the old spelling: its one-line notice, then the error
        note, err = err.split("\n", 1)
        assert note == "hapticlab: note: --preset is deprecated; use --device (same meaning)"
    assert err.startswith("hapticlab: error: ") and words in err
    assert err.count("\n") == 1, err


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_cli_stops_quietly_on_a_signal(sig):
    with device_server(wait="spin") as (proc, _port):
        proc.send_signal(sig)
        assert proc.wait(timeout=WAIT_S) == 0
        assert proc.stderr.read() == ""


@pytest.mark.parametrize("n", [24, 39])
def test_a_short_packet_is_malformed_before_its_kind_is_read(n):
    """docs/protocol-udp.md, validation order: check 3 (at least 40 bytes, the header and
    the tag) comes before check 4 (the kind). A v2 header of a kind the receiver does not
    take, cut below 40 bytes, is malformed, whatever lies in the receive buffer behind
    it."""
    buf = bytearray(128)
    buf[:24] = b"HL" + struct.pack("<BBIQQ", 2, KIND["STATE"], 5, 0, 0)
    with pytest.raises(proto.ProtocolError) as err:
        proto.decode_header(memoryview(buf), n, (KIND["COMMAND"], KIND["HELLO"]),
                            proto.PacketKey(KEY))
    assert err.value.cause == "malformed"


def test_a_device_name_of_exactly_32_bytes_goes_whole_and_a_longer_one_is_cut_at_a_character():
    """docs/protocol-udp.md, HELLO_REPLY: the device name in 32 bytes, UTF-8, NUL padded."""
    key = proto.PacketKey(KEY)
    for name, sent in (("x" * 32, b"x" * 32), ("y" * 31 + "\u00e9", b"y" * 31 + b"\0"),
                       ("z" * 30 + "\u00e9", b"z" * 30 + "\u00e9".encode())):
        buf = proto.new_buffer()
        n = proto.pack_hello_reply(buf, key, 1, 5, 0, 7, 0.001, False, name)
        assert n == 24 + 49 + 16
        assert bytes(buf[24 + 17:24 + 49]) == sent


@pytest.mark.parametrize("n", [4, 7])
def test_a_few_bytes_of_another_version_are_told_as_a_version(n):
    """docs/protocol-udp.md, validation: check 1 needs only 4 bytes (the magic), and
    check 2 tells version 0 and 1 as such whatever their length: a 4- or 7-byte v1
    packet is wrong_version, not malformed."""
    buf = bytearray(128)
    buf[:4] = b"HL\x01\x03"
    with pytest.raises(proto.ProtocolError) as err:
        proto.decode_header(memoryview(buf), n, (KIND["COMMAND"],), proto.PacketKey(KEY))
    assert err.value.cause == "wrong_version"


def test_a_key_file_goes_into_folders_made_for_it_and_a_symlink_is_named(tmp_path):
    """write_key_file makes the missing folders (mode 0700), however deep: the default
    path's ~/.config/hapticlab may not exist yet. read_key_file refuses a symbolic link
    and says that it is one."""
    path = tmp_path / "a" / "b" / "k.key"
    proto.write_key_file(path, KEY)
    assert proto.read_key_file(path) == KEY
    assert os.stat(tmp_path / "a" / "b").st_mode & 0o777 == 0o700
    link = tmp_path / "link.key"
    link.symlink_to(path)
    with pytest.raises(proto.KeyFileError, match="is a symbolic link: give the file itself"):
        proto.read_key_file(link)


def test_a_server_removes_its_own_key_file_and_leaves_a_newer_one(tmp_path):
    """remove_key_file removes the file only while it still holds this server's key: a
    newer server on the same port wrote its own, which stays."""
    path = tmp_path / "k.key"
    proto.write_key_file(path, bytes(32))  # a newer server's key
    proto.remove_key_file(path, KEY)
    assert proto.read_key_file(path) == bytes(32)
    proto.remove_key_file(path, bytes(32))
    assert not path.exists()


@pytest.mark.parametrize("mode, allowed", [(0o601, False), (0o610, False), (0o700, True)])
def test_only_the_group_and_other_bits_make_a_key_file_public(tmp_path, mode, allowed):
    """read_key_file refuses any of the mode bits 0o077 (another user may do something
    with the file: even execute is a bit the owner did not keep), and nothing else:
    the owner's own bits (0700) are the owner's business."""
    path = tmp_path / "k.key"
    path.write_text(KEY.hex() + "\n")
    os.chmod(path, mode)
    if allowed:
        assert proto.read_key_file(path) == KEY
    else:
        with pytest.raises(proto.KeyFileError, match=f"has mode {mode:04o}"):
            proto.read_key_file(path)


@pytest.mark.parametrize("size, allowed", [(15, False), (16, True), (64, True), (65, False)])
def test_a_key_file_holds_16_to_64_bytes_of_hex(tmp_path, size, allowed):
    """docs/protocol-udp.md: a key file with anything but 16 to 64 bytes of hex is
    refused (32 to 128 hex digits)."""
    path = tmp_path / "k.key"
    path.write_text(bytes(range(size)).hex() + "\n")
    os.chmod(path, 0o600)
    if allowed:
        assert proto.read_key_file(path) == bytes(range(size))
    else:
        with pytest.raises(proto.KeyFileError, match="does not hold a key"):
            proto.read_key_file(path)


def test_a_driver_without_a_socket_reads_nothing_fresh():
    """Before open() (and after close()) there is no socket: read() reports no fresh
    reading and leaves ``raw`` as it was, so the loop holds and its watchdog counts."""
    driver = UdpDriver("127.0.0.1", 5000, 0.001, key=KEY)
    raw = np.array([1.5, -2.5, 3.5])
    assert driver.read(raw) is False
    assert raw.tolist() == [1.5, -2.5, 3.5]


def test_after_a_reply_with_sequence_0_the_next_state_is_still_checked_for_staleness():
    """The UDP sibling of the serial bug the issue names: the window starts at the
    HELLO_REPLY's sequence, whatever it is, 0 included (RFC 1982 has no "none" value).
    A server that answers with sequence 0 and then repeats 0 in a STATE: the STATE is
    stale_or_duplicate; sequence 1 is taken."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(WAIT_S)
    got = {}

    def answer():
        data, got["addr"] = sock.recvfrom(128)
        nonce = struct.unpack_from("<Q", data, 8)[0]
        got["session"] = nonce ^ SERVER_NONCE
        sock.sendto(hello_reply_packet(0, SERVER_NONCE, 0.001, True, "zero", session=nonce),
                    got["addr"])

    thread = threading.Thread(target=answer, daemon=True)
    thread.start()
    driver = UdpDriver("127.0.0.1", sock.getsockname()[1], 0.001, key=KEY,
                       hello_timeout_s=WAIT_S)
    try:
        driver.open()
        thread.join()
        raw = np.zeros(3)
        sock.sendto(state_packet(0, 9.0, 9.0, 9.0, session=got["session"]), got["addr"])
        poll(lambda: driver.counters.get("stale_or_duplicate", 0) == 1 or driver.read(raw),
             "the repeated sequence 0")
        assert driver.counters.get("stale_or_duplicate", 0) == 1
        assert raw.tolist() == [0.0, 0.0, 0.0]
        sock.sendto(state_packet(1, 0.001, 0.5, 1.0, session=got["session"]), got["addr"])
        poll(lambda: driver.read(raw), "sequence 1")
        assert raw.tolist() == [0.001, 0.5, 1.0]
    finally:
        driver.close()
        sock.close()
