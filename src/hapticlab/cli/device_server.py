"""``hapticlab device-server``: the simulated device served over UDP in real time
(:class:`hapticlab.runtime.device_server.DeviceServer`, docs/protocol-udp.md), until SIGINT
or SIGTERM."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from ..errors import HapticlabError
from ..params import check_number
from ..runtime.clock import WAIT_MODES
from ..runtime.udp_protocol import DEFAULT_WATCHDOG_S
from .common import DeprecatedOption

# the command's own bounds and default: numbers of the command line, here so that building
# the parser (every command, --help) does not load the server and numpy with it
DEFAULT_RATE_HZ = 1000.0
#: the fastest tick rate accepted (Hz); the issue asks for 4 kHz at least
MAX_RATE_HZ = 10_000.0
MAX_WATCHDOG_S = 10.0


def add_parser(subparsers) -> None:
    """Add ``device-server`` to the ``hapticlab`` sub-commands."""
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
        from ..runtime import udp_protocol as proto
        from ..runtime.device_server import DeviceServer, sim_device

        sim = sim_device(args.scenario, args.preset, period)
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
            # the host is judged before the ready line (the check imports the view's
            # aiohttp, half a second on a loaded machine): a client started on that line
            # finds the server answering, within its 1 s handshake
            warning = _not_local_warning(args.host)
            print(f"device-server: {sim.device.name} on udp://{args.host}:{server.port} at "
                  f"{rate:g} Hz, key in {key_path}", file=sys.stderr, flush=True)
            if warning:
                print(warning, file=sys.stderr, flush=True)
            server.serve()
        finally:
            server.close()
            if written:
                proto.remove_key_file(key_path, server.key)
        return 0
    finally:
        for sig, old in handlers.items():
            signal.signal(sig, old)


def _not_local_warning(host: str) -> str | None:
    """The view's warning for a non-loopback address, in the same words (the key keeps
    others from driving the device; the warning says who can reach it at all), or None
    for this machine's own addresses."""
    from ..view.server import is_local

    if is_local(host):
        return None
    return (f"warning: the device is served on {host}, not only on this machine: anyone "
            "who can reach that address and holds the key file can move the device; "
            "anyone at all can see its packets and drop or delay them")
