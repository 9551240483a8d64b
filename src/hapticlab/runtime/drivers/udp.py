"""``udp://HOST:PORT``: a device behind a UDP link (protocol v1, docs/protocol-udp.md).

The other end is a device server (``hapticlab device-server``: the simulated
device in real time, as hardware-in-the-loop would be) or any board that
speaks :mod:`hapticlab.runtime.udp_protocol`. The driver keeps one connected,
non-blocking UDP socket: a connected socket gets the kernel's ICMP "port
unreachable" as :class:`ConnectionRefusedError` when the server has died,
which :meth:`UdpDriver.read` counts and reports as no fresh data (the haptic
loop's watchdog then faults), never as an exception.

What it drops, counted in :attr:`Driver.counters` by cause: ``"malformed"``,
``"bad_checksum"``, ``"wrong_version"``, ``"wrong_kind"`` (a packet the server
should not send now, e.g. a COMMAND), ``"stale_or_duplicate"`` (a sequence
number not after the newest accepted one, RFC 1982 arithmetic); also
``"unreachable"`` (ICMP refused on a receive or send) and ``"send_failed"``
(any other failed send: the command was lost, the watchdogs will tell).
"""

from __future__ import annotations

import math
import select
import socket
import time

import numpy as np

from ...errors import ParameterError
from .. import udp_protocol as proto
from ..driver import RAW_CURRENT, RAW_FORCE, RAW_POSITION, Driver, DriverError

#: the server's period must equal the run's to this relative tolerance
PERIOD_TOLERANCE = 1e-9
#: how often the HELLO is sent again while the handshake waits (s): a server
#: that is still starting, or a lost datagram, is given another chance
HELLO_RETRY_S = 0.05

_EXPECT_REPLY = (proto.HELLO_REPLY, proto.STATE)
# a HELLO_REPLY after the handshake answers a HELLO sent again while the first reply
# was on its way: expected, and skipped without being counted as a fault
_EXPECT_STATE = (proto.STATE, proto.HELLO_REPLY)


class UdpDriver(Driver):
    """A device server at ``host:port``, ticking at ``period`` (s)."""

    scheme = "udp"

    def __init__(self, host: str, port: int, period: float, hello_timeout_s: float = 1.0) -> None:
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
        #: the server's device name (from its HELLO_REPLY)
        self.device_name = ""
        #: the newest accepted STATE's flags (proto.STATE_AT_END_STOP, STATE_WATCHDOG)
        self.state_flags = 0
        #: the newest accepted STATE's time stamp (the server's clock, ns)
        self.state_time_ns = 0
        self._sock: socket.socket | None = None
        self._tx = proto.new_buffer()
        self._rx = proto.new_buffer()
        self._rx_view = memoryview(self._rx)
        self._seq = 0
        self._last_seq = -1  # the newest accepted sequence number; -1: none yet

    # -- sending -----------------------------------------------------------------------
    def _send(self, n: int) -> None:
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        with memoryview(self._tx) as mv:
            self._sock.send(mv[:n])

    def _next_seq(self) -> int:
        return (self._seq + 1) & 0xFFFFFFFF

    # -- the contract ------------------------------------------------------------------
    def open(self) -> None:
        """Connect and shake hands; a :class:`DriverError` when nobody answers in time."""
        try:
            infos = socket.getaddrinfo(self.host, self.port, socket.AF_INET, socket.SOCK_DGRAM)
        except socket.gaierror as err:
            raise DriverError(f"{self.url}: cannot resolve the host {self.host!r} "
                              f"({err.strerror})") from None
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setblocking(False)
            sock.connect(infos[0][4])
        except OSError as err:
            sock.close()
            raise DriverError(f"{self.url}: cannot open a UDP socket to it "
                              f"({err.strerror or err})") from None
        self._sock = sock
        self._seq = 0xFFFFFFFF  # the HELLO goes out as 0
        self._last_seq = -1
        try:
            reply = self._handshake()
        except BaseException:
            self._drop_socket()
            raise
        if reply is None:
            self._drop_socket()
            raise DriverError(
                f"{self.url}: no answer from a device server within {self.hello_timeout_s:g} s "
                f"(start one with `hapticlab device-server --port {self.port}`)")
        period, has_force, name = reply
        if abs(period - self.period) > PERIOD_TOLERANCE * self.period:
            self._bye_quietly()
            self._drop_socket()
            raise DriverError(
                f"{self.url}: the device server {name!r} ticks at period {period:g} s "
                f"({1 / period:g} Hz) but this run at {self.period:g} s ({1 / self.period:g} "
                "Hz): give both the same rate")
        self.device_name = name
        self.has_force_sensor = has_force

    def _handshake(self) -> tuple[float, bool, str] | None:
        """Send HELLO (again every HELLO_RETRY_S) until a HELLO_REPLY or the timeout."""
        deadline = time.monotonic() + self.hello_timeout_s
        next_hello = 0.0
        while True:
            now = time.monotonic()
            if now >= deadline:
                return None
            if now >= next_hello:
                try:
                    self._send(proto.pack_hello(self._tx, self._next_seq(), time.monotonic_ns()))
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
                kind, seq, time_ns = proto.decode_header(self._rx_view, n, _EXPECT_REPLY)
            except proto.ProtocolError as err:
                self.count(err.cause)
                continue
            if kind == proto.HELLO_REPLY:
                self._last_seq = seq
                return proto.unpack_hello_reply(self._rx_view)
            # a STATE before our reply: from an earlier session of ours; ignore it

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
                return fresh
            except ConnectionRefusedError:
                self.count("unreachable")
                continue  # the error is reported once; the next recv tells what is left
            except OSError:
                self.count("unreachable")
                return fresh
            try:
                kind, seq, time_ns = proto.decode_header(mv, n, _EXPECT_STATE)
            except proto.ProtocolError as err:
                self.count(err.cause)
                continue
            if self._last_seq >= 0 and not proto.seq_newer(seq, self._last_seq):
                self.count("stale_or_duplicate")
                continue
            self._last_seq = seq
            if kind != proto.STATE:
                continue
            (raw[RAW_POSITION], raw[RAW_CURRENT], raw[RAW_FORCE],
             self.state_flags) = proto.unpack_state(mv)
            self.state_time_ns = time_ns
            self.reading_time_s = time_ns * 1e-9
            fresh = True

    def write(self, duty: float) -> None:
        """A COMMAND with ``duty`` (1, in [-1, 1]); a lost send is counted, never raised."""
        if self._sock is None:
            return
        try:
            self._send(proto.pack_command(self._tx, self._next_seq(), time.monotonic_ns(),
                                          duty, 0))
        except ConnectionRefusedError:
            self.count("unreachable")
        except OSError:
            self.count("send_failed")

    def zero(self) -> None:
        """A COMMAND of duty 0 with the zero-now flag; never raises."""
        if self._sock is None:
            return
        try:
            self._send(proto.pack_command(self._tx, self._next_seq(), time.monotonic_ns(),
                                          0.0, proto.COMMAND_ZERO))
        except OSError:
            pass

    def close(self) -> None:
        """Zero, say BYE, close the socket; idempotent."""
        if self._sock is None:
            return
        self.zero()
        self._bye_quietly()
        self._drop_socket()

    def _bye_quietly(self) -> None:
        try:
            self._send(proto.pack_bye(self._tx, self._next_seq(), time.monotonic_ns()))
        except OSError:
            pass

    def _drop_socket(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
