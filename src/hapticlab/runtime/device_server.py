"""``hapticlab device-server``: the simulated device as a remote device over UDP.

The simulated device (:class:`hapticlab.runtime.sim_device.SimDevice`, the
engine's own plant and transducer kernels) runs in this process, in real time,
behind protocol v2 (:mod:`hapticlab.runtime.udp_protocol`, docs/protocol-udp.md),
as a hardware-in-the-loop rig would: the haptic loop reaches it only through
``udp://HOST:PORT`` (:class:`hapticlab.runtime.drivers.udp.UdpDriver`), with
the key this server made at its start (:func:`~.udp_protocol.write_key_file`).

Its loop, tick ``k`` at the deadline ``t0 + k T`` (``T = 1/rate``,
:func:`hapticlab.runtime.clock.wait_until`, spinning by default; a tick that
starts more than one period late re-bases the schedule, ``t0 + k T := now``,
rather than running the missed ticks in a burst, as the haptic loop does):

1. drain the waiting datagrams (at most :data:`MAX_DATAGRAMS_PER_TICK`). Anything
   without a valid tag is dropped and counted (``bad_mac``) before it is looked at
   further. Then:
   HELLO starts a session, *pending* until its first valid COMMAND (the
   server answers HELLO_REPLY with its own nonce, but sends no STATE yet: a
   HELLO replayed by someone without the key gets no readings); a HELLO while
   a session is *live* (it had a COMMAND within ``watchdog_s``) is refused
   (``session_busy``, answered BUSY); COMMAND and BYE count only from the
   client's address (``foreign_sender``), with the session's id
   (``wrong_session``), a sequence newer than the last accepted
   (``stale_or_duplicate``) and, for COMMAND, a finite duty in [-1, 1]
   (``bad_duty``). A dropped packet changes nothing, the sequence window
   included; BYE ends the session;
2. the server's own watchdog: no valid command for ``watchdog_s`` (or no
   live session) holds duty 0, and the next STATE says so (flag bit 1),
   until commands come again;
3. sense: the raw readings at ``t_k``; a STATE to a live session's client,
   with the duty held over ``[t_k-1, t_k)`` and the COMMAND it came from;
4. step the plant over ``[t_k, t_k+1)`` with the newest command's duty (0
   after a COMMAND with the zero flag).

The device runs from the server's start, client or not (a device exists
before anyone connects); the hand follows the scenario's ``[operator]`` from
``t = 0`` at the start, as offline. After a stall (the process stopped, the
machine overloaded) the device's time falls behind the wall clock's by the
ticks that were not run: a simulated plant cannot move while it is not
computed, and running those ticks late, in a burst, would show the client a
position that jumps within microseconds (a false velocity).
"""

from __future__ import annotations

import argparse
import errno
import secrets
import signal
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import HapticlabError
from ..params import check_number
from . import udp_protocol as proto
from .clock import WAIT_MODES, wait_until
from .driver import RAW_CURRENT, RAW_FORCE, RAW_POSITION, RAW_SIZE

if TYPE_CHECKING:  # the simulated device (and the engine's kernels, about 1 s to load)
    # is imported where one is made: every command's parser imports this module
    from .sim_device import SimDevice

DEFAULT_RATE_HZ = 1000.0
#: the fastest tick rate accepted (Hz); the issue asks for 4 kHz at least
MAX_RATE_HZ = 10_000.0
DEFAULT_WATCHDOG_S = 0.05
MAX_WATCHDOG_S = 10.0
_EXPECT = (proto.HELLO, proto.COMMAND, proto.BYE)
#: the most datagrams one tick reads: a flood (tagged or not, each costs a BLAKE2b check)
#: must not hold a tick, and with it the held duty, past its period. A local process
#: without the key sending junk as fast as it can held ticks for up to 136 ms here, the
#: server's 50 ms watchdog with them (a client got 315 STATEs/s, 163 with two such
#: processes; with the bound 995 and 814, the rest being CPU contention on 2 cores). The
#: rest waits in the kernel's buffer (which drops what overflows); the watchdogs catch
#: the denial of service. After a stall the client's queued commands (one a period) are
#: read over a few ticks: 4 after 200 ms (with 256 a tick, a flooded client got 2192)
MAX_DATAGRAMS_PER_TICK = 64


class DeviceServer:
    """``sim`` served on ``host:port``; :meth:`bind`, then :meth:`serve` until :meth:`stop`.

    ``key`` is the shared key (bytes; default: 32 fresh random bytes from
    :mod:`secrets`); :attr:`key` holds it for :func:`~.udp_protocol.write_key_file`.
    """

    def __init__(self, sim: SimDevice, host: str = "127.0.0.1", port: int = 0,
                 watchdog_s: float = DEFAULT_WATCHDOG_S, clock: str = "spin",
                 key: bytes | None = None) -> None:
        self.sim = sim
        self.host = host
        self.port = port
        self.period_ns = int(round(sim.period * 1e9))
        self.watchdog_ns = int(round(watchdog_s * 1e9))
        self.clock = clock
        self.key = secrets.token_bytes(proto.KEY_BYTES) if key is None else bytes(key)
        self._key = proto.PacketKey(self.key)
        #: what was dropped, by cause (as the driver's :attr:`Driver.counters`)
        self.counters: dict[str, int] = {}
        #: ticks that started more than half a period after their deadline
        self.late_ticks = 0
        #: times the schedule was re-based after a tick more than one period late
        self.rebases = 0
        self.ticks = 0
        #: the session's client address (pending or live), or None
        self.client: tuple | None = None
        #: whether the session had its first valid COMMAND (STATE streams only then)
        self.live = False
        #: the duty held over the period that just ended, and whether the watchdog zeroed it
        self.applied_duty = 0.0
        self.applied_by_watchdog = False
        self._applied_seq = 0
        self._client_nonce = 0
        self._server_nonce = 0
        self._session = 0
        self._client_seq = -1
        self._command_seq = 0
        self._duty = 0.0
        self._last_command_ns = 0
        self._seq = 0
        self._sock: socket.socket | None = None
        self._stopped = False
        self._tx = proto.new_buffer()
        self._tx_view = memoryview(self._tx)
        self._rx = proto.new_buffer()
        self._rx_view = memoryview(self._rx)
        self._raw = np.zeros(RAW_SIZE)

    def count(self, cause: str) -> None:
        self.counters[cause] = self.counters.get(cause, 0) + 1

    def bind(self) -> None:
        """Open the socket; a port in use or an address not here is one clear line."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.host, self.port))
        except OSError as err:
            sock.close()
            if err.errno == errno.EADDRINUSE:
                raise HapticlabError(f"--port = {self.port}: udp://{self.host}:{self.port} is "
                                     "already in use (another device server?); choose another "
                                     "port") from None
            raise HapticlabError(f"--host = {self.host!r}: cannot listen on "
                                 f"udp://{self.host}:{self.port} ({err.strerror or err})") from None
        except (socket.gaierror, OverflowError, TypeError) as err:
            sock.close()
            raise HapticlabError(f"--host = {self.host!r}: not an address to listen on "
                                 f"({err})") from None
        sock.setblocking(False)
        self.port = sock.getsockname()[1]
        self._sock = sock

    def stop(self, *_args) -> None:
        """End :meth:`serve` after the current tick (a signal handler, or any thread); a
        stop before :meth:`serve` began makes it return at once."""
        self._stopped = True

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    # -- one tick ------------------------------------------------------------------------
    def _send(self, n: int, addr) -> None:
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        try:
            self._sock.sendto(self._tx_view[:n], addr)
        except OSError:
            self.count("send_failed")

    def _expired(self, now_ns: int) -> bool:
        return now_ns - self._last_command_ns > self.watchdog_ns

    def _reply(self, addr) -> None:
        s = self.sim
        self._send(proto.pack_hello_reply(
            self._tx, self._key, self._seq + 1, self._client_nonce, time.monotonic_ns(),
            self._server_nonce, s.period, s.has_force_sensor, s.device.name), addr)

    def _hello(self, addr, seq: int, nonce: int, now_ns: int) -> None:
        if self.client is not None:
            if addr == self.client and nonce == self._client_nonce:
                if not self.live and proto.seq_newer(seq, self._client_seq):
                    # the client's HELLO sent again while the reply was on its way: the
                    # same answer again (a new server nonce would break the one it took)
                    self._client_seq = seq
                    self._reply(addr)
                else:  # a repeated or replayed HELLO of this session: acting on it would
                    # reset the sequence window and let stale commands in
                    self.count("stale_or_duplicate")
                return
            if self.live and not self._expired(now_ns):
                # one session at a time: the client that holds the device keeps it until
                # BYE or its watchdog; the refused one is told so at once (a key holder:
                # its HELLO had a valid tag), rather than left to time out
                self.count("session_busy")
                self._send(proto.pack_busy(self._tx, self._key, self._seq + 1, nonce,
                                           time.monotonic_ns()), addr)
                return
        # a new session, pending until its first valid COMMAND; it starts from duty 0,
        # with a watchdog period's grace for that command
        self.client = addr
        self.live = False
        self._client_nonce = nonce
        self._server_nonce = proto.new_nonce()
        self._session = nonce ^ self._server_nonce
        self._client_seq = seq
        self._duty = 0.0
        self._last_command_ns = now_ns
        self._reply(addr)

    def _drain(self, now_ns: int) -> None:
        sock, mv, key = self._sock, self._rx_view, self._key
        for _ in range(MAX_DATAGRAMS_PER_TICK):
            try:
                n, addr = sock.recvfrom_into(self._rx)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # an ICMP error from an earlier send to a client that left
                self.count("unreachable")
                continue
            try:
                kind, seq, session, _time_ns = proto.decode_header(mv, n, _EXPECT, key)
            except proto.ProtocolError as err:
                self.count(err.cause)
                continue
            if kind == proto.HELLO:
                self._hello(addr, seq, session, now_ns)
                continue
            if addr != self.client:
                self.count("foreign_sender")
                continue
            if session != self._session:
                self.count("wrong_session")
                continue
            if not proto.seq_newer(seq, self._client_seq):
                self.count("stale_or_duplicate")
                continue
            if kind == proto.BYE:
                self._client_seq = seq
                self.client = None
                self.live = False
                self._duty = 0.0
                continue
            duty, flags = proto.unpack_command(mv)
            if not -1.0 <= duty <= 1.0:  # NaN fails this too; the window does not move
                self.count("bad_duty")
                continue
            # accepted whole: only now does anything change
            self._client_seq = seq
            self.live = True
            self._duty = 0.0 if flags & proto.COMMAND_ZERO else duty
            self._command_seq = seq
            self._last_command_ns = now_ns
        self.count("backlog")  # this tick's share is read; the rest waits for the next tick

    def tick(self, now_ns: int) -> None:
        """Steps 1-4 of the module docstring for the tick that starts at ``now_ns``."""
        self._drain(now_ns)
        expired = not self.live or self._expired(now_ns)
        duty = 0.0 if expired else self._duty
        sim, raw = self.sim, self._raw
        sim.sense(raw)
        if self.live:
            flags = (proto.STATE_WATCHDOG if self.applied_by_watchdog else 0) | (
                proto.STATE_AT_END_STOP if sim.at_end_stop else 0)
            self._send(proto.pack_state(self._tx, self._key, self._seq + 1, self._session,
                                        time.monotonic_ns(), raw[RAW_POSITION],
                                        raw[RAW_CURRENT], raw[RAW_FORCE], self.applied_duty,
                                        self._applied_seq, flags), self.client)
        sim.step(duty)
        self.applied_duty = duty
        self.applied_by_watchdog = self.live and expired
        self._applied_seq = self._command_seq
        self.ticks += 1

    def serve(self, now_ns: Callable[[], int] = time.perf_counter_ns,
              wait: Callable[[int, str], int] = wait_until) -> None:
        """Tick at ``t0 + k T`` until :meth:`stop`; a tick that starts more than a period
        late re-bases ``t0 + k T`` to its start. ``now_ns`` and ``wait`` (the clock and
        :func:`~.clock.wait_until`) are parameters so that a test can drive the schedule."""
        period_ns, mode = self.period_ns, self.clock
        late_ns = period_ns // 2
        deadline = now_ns()
        while not self._stopped:
            now = wait(deadline, mode)
            if now - deadline > late_ns:
                self.late_ticks += 1
            if now - deadline > period_ns:
                deadline = now  # hopelessly late: re-base, do not burst
                self.rebases += 1
            self.tick(now)
            deadline += period_ns


# -- the command line ----------------------------------------------------------------------
def add_parser(subparsers) -> None:
    """Add ``device-server`` to the ``hapticlab`` sub-commands."""
    from ..cli_actions import DeprecatedOption

    p = subparsers.add_parser(
        "device-server", help="serve the simulated device over UDP in real time",
        description="Run the simulated device (a preset, or a scenario's device and hand) in "
                    "real time behind the UDP protocol v2 (docs/protocol-udp.md), until "
                    "SIGINT or SIGTERM. It makes a fresh key and writes it to --key-file "
                    "(default: $XDG_RUNTIME_DIR/hapticlab/udp-PORT.key, else "
                    "~/.config/hapticlab/udp-PORT.key), readable by this user only; only "
                    "a client holding the key can drive the device or read its state.")
    p.add_argument("scenario", nargs="?", type=Path,
                   help="scenario TOML: its device, [operator] hand and [simulation] seed, "
                        "substeps and initial_position (default: --device with the default hand)")
    p.add_argument("--device", dest="preset", metavar="PRESET",
                   help="device preset (default: kth-ballscrew)")
    p.add_argument("--preset", dest="preset", action=DeprecatedOption, instead="--device")
    p.add_argument("--port", type=int, required=True,
                   help="UDP port to listen on (0: any free one, told in the ready line)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--key-file", type=Path, default=None,
                   help="where to write the session key (default: "
                        "$XDG_RUNTIME_DIR/hapticlab/udp-PORT.key, else "
                        "~/.config/hapticlab/udp-PORT.key)")
    p.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ,
                   help=f"tick rate, Hz (default {DEFAULT_RATE_HZ:g}); the period is 1/rate")
    p.add_argument("--watchdog", type=float, default=DEFAULT_WATCHDOG_S,
                   help="hold duty 0 after this long without a valid command, s "
                        f"(default {DEFAULT_WATCHDOG_S:g})")
    p.add_argument("--wait", choices=WAIT_MODES, default=None,
                   help="how to wait for a tick (default spin: a core, but within a few us)")
    p.add_argument("--clock", dest="wait", choices=WAIT_MODES, action=DeprecatedOption,
                   instead="--wait")
    p.set_defaults(func=command)


def _sim_device(args: argparse.Namespace, period: float) -> SimDevice:
    from ..device import DEFAULT_PRESET, get_preset
    from ..operator import HandOperator
    from .sim_device import SimDevice

    if args.scenario is not None:
        if args.preset is not None:
            raise HapticlabError("give a scenario file or --device, not both (a scenario names "
                                 "its device in [device] preset)")
        from ..scenario import load_scenario

        scenario = load_scenario(args.scenario)
        sim = scenario.simulation
        device, operator = scenario.device, scenario.operator
        options = {"substeps": sim.substeps, "seed": sim.seed,
                   "initial_position": sim.initial_position}
    else:
        device = get_preset(DEFAULT_PRESET if args.preset is None else args.preset)
        operator = HandOperator()
        options = {}
    # compile the kernels on a throwaway copy, so that the first real tick is not late
    warm = SimDevice(device, operator, period, block_s=period, **options)
    warm.sense(np.zeros(RAW_SIZE))
    warm.step(0.0)
    return SimDevice(device, operator, period, **options)


def command(args: argparse.Namespace) -> int:
    """Run the device server until SIGINT or SIGTERM; 0 then, 2 on bad input (raised)."""
    stop_requested = []
    handlers = {}

    def early_stop(*_args) -> None:
        stop_requested.append(True)

    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            handlers[sig] = signal.signal(sig, early_stop)
        except ValueError:  # not the main thread: the caller stops us with server.stop()
            pass
    try:
        if not 0 <= args.port <= 65535:
            raise HapticlabError(f"--port = {args.port!r} is not allowed: must be a whole "
                                 "number from 0 to 65535 (0: any free port)")
        rate = check_number("--rate", args.rate, {"gt": 0.0, "le": MAX_RATE_HZ, "unit": "Hz"})
        watchdog = check_number("--watchdog", args.watchdog,
                                {"gt": 0.0, "le": MAX_WATCHDOG_S, "unit": "s"})
        period = 1.0 / rate
        sim = _sim_device(args, period)
        server = DeviceServer(sim, args.host, args.port, watchdog, args.wait or "spin")
        server.bind()
        key_path = (proto.default_key_path(server.port) if args.key_file is None
                    else args.key_file)
        written = False
        try:
            proto.write_key_file(key_path, server.key)
            written = True
            for sig in handlers:
                signal.signal(sig, server.stop)
            if stop_requested:
                return 0
            print(f"device-server: {sim.device.name} on udp://{args.host}:{server.port} at "
                  f"{rate:g} Hz, key in {key_path}", file=sys.stderr, flush=True)
            _warn_if_not_local(args.host)
            server.serve()
        finally:
            server.close()
            if written:
                proto.remove_key_file(key_path, server.key)
        return 0
    finally:
        for sig, old in handlers.items():
            signal.signal(sig, old)


def _warn_if_not_local(host: str) -> None:
    """The view's warning for a non-loopback address, in the same words (the key keeps
    others from driving the device; the warning says who can reach it at all)."""
    from ..view.server import is_local

    if not is_local(host):
        print(f"warning: the device is served on {host}, not only on this machine: anyone "
              "who can reach that address and holds the key file can move the device; "
              "anyone at all can see its packets and drop or delay them",
              file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    """``python -m hapticlab.runtime.device_server ARGS`` is ``hapticlab device-server ARGS``:
    the command line's own entry point, with its one-line errors and exit status 2."""
    from ..cli import main as cli_main

    return cli_main(["device-server", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

