"""``udp://HOST:PORT``: a device behind a UDP link (protocol v2, docs/protocol-udp.md).

The other end is a device server (``hapticlab device-server``: the simulated
device in real time, as hardware-in-the-loop would be) or any board that
speaks :mod:`hapticlab.runtime.udp_protocol`. Every packet is authenticated
with the server's key, read from ``key_file`` (default
:func:`~hapticlab.runtime.udp_protocol.default_key_path` of the port). The
driver keeps one connected, non-blocking UDP socket: a connected socket gets
the kernel's ICMP "port unreachable" as :class:`ConnectionRefusedError` when
the server has died, which :meth:`UdpDriver.read` counts and reports as no
fresh data (the haptic loop's watchdog then faults), never as an exception.

What it drops, counted in :attr:`Driver.counters` by cause: ``"malformed"``,
``"bad_mac"`` (no valid tag under the key: a forgery, or corruption),
``"wrong_version"``, ``"wrong_kind"`` (a packet the server should not send
now, e.g. a COMMAND), ``"wrong_session"`` (a STATE of another session: left
over from an earlier one, or replayed), ``"stale_or_duplicate"`` (a sequence
number not after the newest accepted one, RFC 1982 arithmetic); also
``"unreachable"`` (ICMP refused on a receive or send) and ``"send_failed"``
(any other failed send: the command was lost, the watchdogs will tell). A
dropped packet changes nothing: the sequence window moves only on a packet
accepted whole.

What the device reports (contract C1), after each :meth:`read` that returned
True: :attr:`duty_applied`, the duty the server held over its period that just
ended; :attr:`duty_commanded_for_applied`, the duty this driver sent in the
COMMAND that duty came from (NaN when that COMMAND is older than the last 256
sent), so that ``duty_applied != duty_commanded_for_applied`` says exactly
that the device did not apply what it was told, whatever the link's delay;
:attr:`device_fault`, "" or the cause in words (the server's watchdog zeroed
the command).

Loop death (contract C2): with ``sock_fd`` and ``shared_fd`` from a
:class:`UdpOrphanGuard` made in the main process, the driver uses the guard's
socket (so that both send from one address) and publishes its session id and
its newest sequence number in the guard's shared page, before each send, so
that the guard can zero the device with a COMMAND that the server takes as
the newest, the moment the loop process is dead.
"""

from __future__ import annotations

import math
import mmap
import select
import socket
import struct
import tempfile
import time
from pathlib import Path

import numpy as np

from ...errors import ParameterError
from .. import udp_protocol as proto
from ..driver import RAW_CURRENT, RAW_FORCE, RAW_POSITION, Driver, DriverError

#: the server's period must equal the run's to this relative tolerance
PERIOD_TOLERANCE = 1e-9
#: how often the HELLO is sent again while the handshake waits (s): a server
#: that is still starting, or a lost datagram, is given another chance
HELLO_RETRY_S = 0.05
#: COMMANDs remembered by sequence number, to name the duty the device reports it applied
SENT_RING = 256

_EXPECT_REPLY = (proto.HELLO_REPLY, proto.BUSY, proto.STATE)
# a HELLO_REPLY after the handshake answers a HELLO sent again while the first reply
# was on its way: expected, and skipped without being counted as a fault
_EXPECT_STATE = (proto.STATE, proto.HELLO_REPLY)
#: the guard's shared page: session id u64, newest sequence sent u32, open u32 (1: a
#: session the guard may end)
SHARED = struct.Struct("<QII")
WATCHDOG_FAULT = "the device's watchdog zeroed the command (no valid COMMAND reached it in time)"


def key_path_for(port: int, key_file: str | Path | None) -> Path:
    """The key file a client of ``port`` reads: ``key_file``, or the default path."""
    return proto.default_key_path(port) if key_file in (None, "") else Path(key_file)


def load_key(url: str, port: int, key_file: str | Path | None) -> bytes:
    """The server's key for a client of ``udp://...:port``; a :class:`DriverError` (one
    line, naming the file and what to do) when there is none to trust."""
    path = key_path_for(port, key_file)
    try:
        return proto.read_key_file(path)
    except proto.KeyFileError as err:
        hint = (f" (is a device server of this user on port {port}? start one with "
                f"`hapticlab device-server --port {port}`, or give --key-file)"
                if not path.exists() else "")
        raise DriverError(f"{url}: {err}{hint}") from None


class UdpDriver(Driver):
    """A device server at ``host:port``, ticking at ``period`` (s), keyed by ``key_file``."""

    scheme = "udp"

    def __init__(self, host: str, port: int, period: float, hello_timeout_s: float = 1.0,
                 key_file: str | Path | None = None, key: bytes | None = None,
                 sock_fd: int | None = None, shared_fd: int | None = None) -> None:
        super().__init__()
        if not isinstance(host, str) or not host:
            raise ParameterError(f"udp host = {host!r} is not allowed: must be a host name "
                                 "or an address")
        if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
            raise ParameterError(f"udp port = {port!r} is not allowed: must be a whole "
                                 "number from 1 to 65535")
        for name, value in (("period", period), ("hello_timeout_s", hello_timeout_s)):
            if isinstance(value, bool) or not isinstance(value, int | float) or not (
                    math.isfinite(value) and value > 0):
                raise ParameterError(f"{name} = {value!r} is not allowed: must be a finite "
                                     "number > 0 (s)")
        self.host = host
        self.port = port
        self.period = float(period)
        self.hello_timeout_s = float(hello_timeout_s)
        self.url = f"udp://{host}:{port}"
        self._key = proto.PacketKey(load_key(self.url, port, key_file) if key is None else key)
        #: the server's device name (from its HELLO_REPLY)
        self.device_name = ""
        #: the newest accepted STATE's flags (proto.STATE_AT_END_STOP, STATE_WATCHDOG)
        self.state_flags = 0
        #: the newest accepted STATE's time stamp (the server's clock, ns)
        self.state_time_ns = 0
        #: contract C1 (module docstring)
        self.duty_applied = math.nan
        self.duty_commanded_for_applied = math.nan
        self.device_fault = ""
        self._sock: socket.socket | None = None
        self._sock_fd = sock_fd
        self._shared = None if shared_fd is None else mmap.mmap(shared_fd, SHARED.size)
        self._tx = proto.new_buffer()
        self._rx = proto.new_buffer()
        self._rx_view = memoryview(self._rx)
        self._seq = 0
        self._last_seq = -1  # the newest accepted sequence number; -1: none yet
        self._nonce = 0
        self._session = 0
        self._sent = [math.nan] * SENT_RING
        self._first_write_seq = -1  # the first COMMAND of write()'s; -1: none yet
        self._applied_seq = 0

    # -- sending -----------------------------------------------------------------------
    def _send(self, n: int) -> None:
        self._seq = seq = (self._seq + 1) & 0xFFFFFFFF
        if self._shared is not None:  # published before it leaves: the guard's next
            # sequence number is then newer than anything this driver sent
            SHARED.pack_into(self._shared, 0, self._session, seq, 1 if self._session else 0)
        with memoryview(self._tx) as mv:
            self._sock.send(mv[:n])

    def _next_seq(self) -> int:
        return (self._seq + 1) & 0xFFFFFFFF

    # -- the contract ------------------------------------------------------------------
    def open(self) -> None:
        """Connect and shake hands; a :class:`DriverError` when nobody answers in time."""
        if self._sock_fd is not None:  # the guard's connected socket, inherited
            sock = socket.socket(fileno=self._sock_fd)
            sock.setblocking(False)
        else:
            sock = _connect(self.url, self.host, self.port)
        self._sock = sock
        self._seq = 0xFFFFFFFF  # the HELLO goes out as 0
        self._last_seq = -1
        self._session = 0
        self._first_write_seq = -1
        self._nonce = proto.new_nonce()
        try:
            reply = self._handshake()
        except BaseException:
            self._drop_socket()
            raise
        if reply is None:
            self._drop_socket()
            raise DriverError(
                f"{self.url}: no answer from a device server within {self.hello_timeout_s:g} s "
                f"(start one with `hapticlab device-server --port {self.port}`; a server "
                "that drops every packet as bad_mac has another key: check --key-file)")
        server_nonce, period, has_force, name = reply
        self._session = self._nonce ^ server_nonce
        if abs(period - self.period) > PERIOD_TOLERANCE * self.period:
            self._bye_quietly()
            self._drop_socket()
            raise DriverError(
                f"{self.url}: the device server {name!r} ticks at period {period:g} s "
                f"({1 / period:g} Hz) but this run at {self.period:g} s ({1 / self.period:g} "
                "Hz): give both the same rate")
        self.device_name = name
        self.has_force_sensor = has_force
        # the session is pending until a COMMAND: a zero one makes it live, so that STATE
        # streams before the loop's first tick
        self.zero()

    def _handshake(self) -> tuple[int, float, bool, str] | None:
        """Send HELLO (again every HELLO_RETRY_S) until a HELLO_REPLY or the timeout."""
        deadline = time.monotonic() + self.hello_timeout_s
        next_hello = 0.0
        busy = False
        while True:
            now = time.monotonic()
            if now >= deadline:
                if busy:
                    raise DriverError(
                        f"{self.url}: the device server is driven by another client (one "
                        "session at a time): end that run, or wait until its watchdog has "
                        "expired")
                return None
            if now >= next_hello:
                try:
                    self._send(proto.pack_hello(self._tx, self._key, self._next_seq(),
                                                self._nonce, time.monotonic_ns()))
                except OSError:  # refused: nobody there yet; keep asking until the timeout
                    pass
                next_hello = now + HELLO_RETRY_S
            ready, _, _ = select.select([self._sock], [], [],
                                        max(0.0, min(deadline, next_hello) - now))
            if not ready:
                continue
            try:
                n = self._sock.recv_into(self._rx)
            except (BlockingIOError, InterruptedError):
                continue
            except ConnectionRefusedError:
                continue
            try:
                kind, seq, session, _time_ns = proto.decode_header(
                    self._rx_view, n, _EXPECT_REPLY, self._key)
            except proto.ProtocolError as err:
                self.count(err.cause)
                continue
            if kind == proto.STATE or session != self._nonce:
                # a STATE before our reply, or an answer to another HELLO: of an earlier
                # session of ours, or replayed
                self.count("wrong_session")
                continue
            if kind == proto.BUSY:
                # asked again until the timeout: a session whose client died without BYE
                # ends when the server's watchdog runs out (50 ms by default)
                busy = True
                continue
            self._last_seq = seq
            return proto.unpack_hello_reply(self._rx_view)

    def read(self, raw: np.ndarray) -> bool:
        """Drain every waiting datagram; fill ``raw`` from the newest accepted STATE."""
        sock = self._sock
        if sock is None:
            return False
        fresh = False
        mv = self._rx_view
        while True:
            try:
                n = sock.recv_into(self._rx)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                self.count("unreachable")
                continue  # the error is reported once; the next recv tells what is left
            except OSError:
                self.count("unreachable")
                break
            try:
                kind, seq, session, time_ns = proto.decode_header(mv, n, _EXPECT_STATE,
                                                                  self._key)
            except proto.ProtocolError as err:
                self.count(err.cause)
                continue
            if session != (self._session if kind == proto.STATE else self._nonce):
                self.count("wrong_session")
                continue
            if self._last_seq >= 0 and not proto.seq_newer(seq, self._last_seq):
                self.count("stale_or_duplicate")
                continue
            self._last_seq = seq
            if kind != proto.STATE:
                continue
            (raw[RAW_POSITION], raw[RAW_CURRENT], raw[RAW_FORCE], self.duty_applied,
             command_seq, self.state_flags) = proto.unpack_state(mv)
            self._applied_seq = command_seq
            self.state_time_ns = time_ns
            self.reading_time_s = time_ns * 1e-9
            self.duty_commanded_for_applied = (
                self._sent[command_seq % SENT_RING]
                if (self._seq - command_seq) & 0xFFFFFFFF < SENT_RING else math.nan)
            fresh = True
        if fresh:
            # the watchdog's zero is a fault of the run once the period it zeroed was meant
            # to hold a command of write()'s: before that (open's zero, while the loop is
            # still starting) there was nothing to apply
            self.device_fault = (
                WATCHDOG_FAULT if self.state_flags & proto.STATE_WATCHDOG
                and self._first_write_seq >= 0
                and (self._applied_seq - self._first_write_seq) & 0xFFFFFFFF < 0x80000000
                else "")
        return fresh

    def write(self, duty: float) -> None:
        """A COMMAND with ``duty`` (1, in [-1, 1]); a lost send is counted, never raised."""
        if self._sock is None:
            return
        seq = self._next_seq()
        self._sent[seq % SENT_RING] = duty
        if self._first_write_seq < 0:
            self._first_write_seq = seq
        try:
            self._send(proto.pack_command(self._tx, self._key, seq, self._session,
                                          time.monotonic_ns(), duty, 0))
        except ConnectionRefusedError:
            self.count("unreachable")
        except OSError:
            self.count("send_failed")

    def zero(self) -> None:
        """A COMMAND of duty 0 with the zero-now flag; never raises."""
        if self._sock is None or not self._session:
            return
        seq = self._next_seq()
        self._sent[seq % SENT_RING] = 0.0
        try:
            self._send(proto.pack_command(self._tx, self._key, seq, self._session,
                                          time.monotonic_ns(), 0.0, proto.COMMAND_ZERO))
        except OSError:
            pass

    def close(self) -> None:
        """Zero, say BYE, close the socket; idempotent."""
        if self._sock is None:
            return
        self.zero()
        self._bye_quietly()
        if self._shared is not None:  # the session is over: nothing for the guard to end
            SHARED.pack_into(self._shared, 0, 0, self._seq, 0)
        self._drop_socket()

    def _bye_quietly(self) -> None:
        if not self._session:
            return
        try:
            self._send(proto.pack_bye(self._tx, self._key, self._next_seq(), self._session,
                                      time.monotonic_ns()))
        except OSError:
            pass

    def _drop_socket(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def _connect(url: str, host: str, port: int) -> socket.socket:
    try:
        infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except socket.gaierror as err:
        raise DriverError(f"{url}: cannot resolve the host {host!r} ({err.strerror})") from None
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.setblocking(False)
        sock.connect(infos[0][4])
    except OSError as err:
        sock.close()
        raise DriverError(f"{url}: cannot open a UDP socket to it "
                          f"({err.strerror or err})") from None
    return sock


class UdpOrphanGuard:
    """Zeroes a UDP device from the main process when the loop's process has died (C2).

    The main process opens the connected socket and a one-page shared file, and
    the loop's driver inherits both (:attr:`pass_fds`, :attr:`driver_kwargs`):
    both processes then send from one address, and the driver publishes its
    session id and newest sequence number ``q`` before each send. :meth:`zero`
    sends COMMAND(duty 0, zero flag) with ``q + 1`` and BYE with ``q + 2``, under
    the key: the server takes them as the client's newest (``0 < (q+1 - q) mod
    2^32 < 2^31``, RFC 1982), whatever ``q`` is and however long the run was, so no
    guess of how far ahead to jump is needed. A loop killed between publishing
    ``q`` and sending it leaves the guard's command one ahead of the last one the
    server saw, which is still newer.
    """

    def __init__(self, host: str, port: int, key_file: str | Path | None = None) -> None:
        url = f"udp://{host}:{port}"
        key = load_key(url, port, key_file)
        self._key = proto.PacketKey(key)
        self._sock = _connect(url, host, port)
        self._file = tempfile.TemporaryFile()
        self._file.truncate(mmap.PAGESIZE)
        self._shared = mmap.mmap(self._file.fileno(), SHARED.size)
        self._tx = proto.new_buffer()
        self.pass_fds = (self._sock.fileno(), self._file.fileno())
        # the key read here, not the file again in the loop's process a second later: a
        # server restarted on the port meanwhile would leave the two holding different keys,
        # and this guard's zero would then be dropped as a bad tag
        self.driver_kwargs = {"sock_fd": self._sock.fileno(), "shared_fd": self._file.fileno(),
                              "key": key}

    def zero(self) -> None:
        """Zero, then BYE, on the loop's own session and address; never raises."""
        try:
            session, seq, is_open = SHARED.unpack_from(self._shared, 0)
            if not is_open:
                return  # no session (never opened, or closed in order): nothing to end
            tx, key, now = self._tx, self._key, time.monotonic_ns()
            n = proto.pack_command(tx, key, seq + 1, session, now, 0.0, proto.COMMAND_ZERO)
            self._sock.send(memoryview(tx)[:n])
            n = proto.pack_bye(tx, key, seq + 2, session, now)
            self._sock.send(memoryview(tx)[:n])
            SHARED.pack_into(self._shared, 0, 0, (seq + 2) & 0xFFFFFFFF, 0)
        except Exception:  # noqa: BLE001 - zero() must never raise (contract C2)
            pass

    def close(self) -> None:
        for close in (self._sock.close, self._shared.close, self._file.close):
            try:
                close()
            except Exception:  # noqa: BLE001 - best effort, idempotent
                pass
