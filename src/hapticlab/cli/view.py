"""``hapticlab view RECORDING`` and the view of ``hapticlab run --view``."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

# the server (and aiohttp, 0.3 s to import) only when a view is served: building the
# command line's parser, which every command does, imports this module
DEFAULT_PORT = 8050


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number (0 to 65535; 0: any "
                                         "free port)") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: must be from 0 to 65535 "
                                         "(0: any free port)")
    return value


def frame_rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number (Hz)") from None
    if not 1.0 <= value <= 240.0:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: must be from 1 to 240 Hz")
    return value


def add_view_arguments(p: argparse.ArgumentParser) -> None:
    """``--port`` and ``--host``, shared with ``hapticlab run --view``."""
    p.add_argument("--port", type=_port, default=DEFAULT_PORT,
                   help=f"the page's port (default {DEFAULT_PORT}; 0: any free port)")
    p.add_argument("--host", default="127.0.0.1",
                   help="the address to serve on (default 127.0.0.1, this machine only; "
                        "anyone who can reach another address can move the device)")


def add_parser(subparsers) -> None:
    """Add ``hapticlab view RECORDING [--port P] [--host H] [--frame-rate HZ]``."""
    p = subparsers.add_parser(
        "view", help="a recording in the browser: scene, scopes, timeline",
        description="Serve the live view's page over a recording (hapticlab run --record F), "
                    "with a timeline to play, pause and scrub; Ctrl-C ends it.")
    p.add_argument("recording", type=Path, help="the recording (CSV, docs/recording.md)")
    add_view_arguments(p)
    p.add_argument("--frame-rate", type=frame_rate, default=60.0,
                   help="frames a second sent to the page (default 60)")
    p.set_defaults(func=command)


def _announce(server, host: str) -> None:
    from ..view.server import is_local

    print(f"view: {server.url}", file=sys.stderr, flush=True)
    if not is_local(host):
        print(f"warning: the view is served on {host}, not only on this machine: anyone who "
              "can reach that address can change the scene and move the device",
              file=sys.stderr, flush=True)


def command(args: argparse.Namespace) -> int:
    from ..view.server import ViewServer
    from ..view.sources import RecordingSource

    source = RecordingSource(args.recording, frame_hz=args.frame_rate)
    server = ViewServer(source, host=args.host, port=args.port, frame_hz=args.frame_rate)
    server.start()
    done = threading.Event()
    # from the start on, Ctrl-C ends the view (status 0, sockets closed), wherever it
    # lands: a Ctrl-C sent on the URL line once came before the wait below and ended the
    # command as interrupted (130) without stopping the server
    try:
        _announce(server, args.host)
        for sentence in source.warnings:
            print(f"warning: {sentence}", file=sys.stderr)
        if not getattr(args, "quiet", False):  # the URL above is the result; this is a note
            print(f"{source.recording.rows} rows, {source.duration_s:g} s; Ctrl-C ends the "
                  "view", file=sys.stderr, flush=True)
        # SIGTERM (a service manager, `timeout`) ends the view as Ctrl-C does
        signal.signal(signal.SIGTERM, lambda signum, frame: done.set())
        while not done.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0


def serve_live(run, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
               frame_hz: float = 60.0):
    """Bind and serve the view of ``run`` (a :class:`hapticlab.runtime.live.LiveRun`, before
    or after its start); print its URL (and the warning for a non-local host) on stderr.

    Bad input (a port in use, a host that is not this machine's) raises
    :class:`hapticlab.errors.HapticlabError` before anything is served. Returns the
    :class:`hapticlab.view.server.ViewServer`.
    """
    from ..view.server import ViewServer
    from ..view.sources import LiveSource

    server = ViewServer(LiveSource(run, frame_hz=frame_hz), host=host, port=port,
                        frame_hz=frame_hz)
    server.start()
    _announce(server, host)
    return server
