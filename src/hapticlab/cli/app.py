"""The command line's parser and dispatch: the declared table of commands, ``main``.

:data:`COMMANDS` lists every command's module in the order ``hapticlab --help`` lists them;
each module (:mod:`hapticlab.cli.simulate` ... :mod:`hapticlab.cli.tune`) adds its own
sub-command with ``add_parser(sub)`` and imports its numerical modules only inside its
``command(args)``, so that building the whole parser (``--help``, and every command first)
stays cheap (``tests/test_cli_startup.py``). :func:`main` parses, prints the old spellings'
notices, runs the command and turns every refused input into one line and exit status 2,
and Ctrl-C into one line and 130.
"""

from __future__ import annotations

import argparse
import sys

from .. import _numba_cache, progress
from ..errors import HapticlabError
from . import (
    architectures,
    board_emulator,
    compare,
    design,
    device_server,
    export,
    impedance,
    presets,
    replay,
    run,
    simulate,
    stability,
    sweep,
    tune,
    view,
    zwidth,
)
from .common import Parser, add_quiet, pop_notices

#: the commands, in the order ``hapticlab --help`` lists them: each module's ``add_parser``
COMMANDS = (simulate, compare, stability, zwidth, impedance, architectures, presets, design,
            run, device_server, board_emulator, replay, export, view, sweep, tune)

#: the package's one-line description (``hapticlab --help``)
DESCRIPTION = "Design, simulate and analyse the control of 1-DoF haptic interfaces."


class _Version(argparse.Action):
    """``--version``: the installed distribution's version (importlib.metadata, read only
    when asked)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"hapticlab {installed_version()}")
        parser.exit()


def installed_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("hapticlab")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    """The ``hapticlab`` parser: every command of :data:`COMMANDS`, each taking ``--quiet``."""
    parser = Parser(
        prog="hapticlab", description=DESCRIPTION,
        epilog="With --json a command prints one JSON object on stdout and nothing else "
               "there. Progress bars go to stderr when it is a terminal "
               "(HAPTICLAB_PROGRESS=1 forces them, =0 or --quiet turns them off).")
    parser.add_argument("--version", action=_Version, help="print the installed version")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in COMMANDS:
        module.add_parser(sub)
    for name, command in sub.choices.items():
        # --quiet for every command, added here where a module did not add its own
        # ("design" only groups its tools, which take their own)
        if name != "design":
            try:
                add_quiet(command)
            except argparse.ArgumentError:  # the module added its own
                pass
    return parser


def main(argv: list[str] | None = None) -> int:
    command = None
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        command = args.command
        for dest, value, message in vars(args).pop("_aliased", []):
            if getattr(args, dest) != value:
                parser.error(message)
        quiet = bool(getattr(args, "quiet", False))
        progress.set_quiet(quiet)
        # before anything compiles: --quiet silences the first run's compile notice too
        _numba_cache.set_compile_notice(not quiet)
        for notice in pop_notices(args):  # the old spellings', queued while parsing
            progress.note(notice)
        return _run(args)
    except KeyboardInterrupt:
        return _interrupted(command)


def _interrupted(command: str | None) -> int:
    """Ctrl-C, whatever the command was doing: one line on stderr, exit status 130 (128 +
    SIGINT, the shell's convention), never a traceback. The outputs are written under a
    temporary name and renamed when whole (:func:`hapticlab.cli.common.staged`), so none is left
    half-written; a second Ctrl-C while this line prints is ignored, so that it cannot
    bring the traceback back."""
    import signal

    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # main() called outside the main thread: nothing to ignore there
        previous = None
    try:
        print(f"hapticlab: {command or 'start-up'} interrupted (Ctrl-C); no file is left "
              "half-written", file=sys.stderr, flush=True)
    except (OSError, ValueError):  # stderr already closed
        pass
    finally:
        if previous is not None:  # main() in a caller's process leaves its Ctrl-C as it was
            signal.signal(signal.SIGINT, previous)
    return 130


def _run(args: argparse.Namespace) -> int:
    import numpy as np

    try:
        with np.errstate(all="ignore"):
            return args.func(args)
    except np.linalg.LinAlgError as err:
        print(f"hapticlab: error: a linear-algebra step failed ({err}); the inputs are "
              "probably too extreme: bring them nearer the presets' values", file=sys.stderr)
        return 2
    except HapticlabError as err:
        print(f"hapticlab: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0
    except ArithmeticError as err:  # overflow, division by zero: inputs beyond what the
        # numbers can carry, which validation did not foresee; said in our words
        print(f"hapticlab: error: a computation overflowed or divided by zero "
              f"({type(err).__name__}: {err}); the inputs are probably too extreme: bring "
              "them nearer the presets' values", file=sys.stderr)
        return 2
    except OSError as err:  # a file that could not be written after all (disk full, ...)
        where = f" {err.filename!r}" if getattr(err, "filename", None) else ""
        print(f"hapticlab: error: cannot write{where}: {err.strerror or err}", file=sys.stderr)
        return 2


def entry() -> None:
    """The ``hapticlab`` command: :func:`main`, then the process ends at once
    (:func:`hapticlab.process_exit.exit_now`: no teardown of the loaded kernels)."""
    from ..process_exit import exit_now

    exit_now(main())


if __name__ == "__main__":  # pragma: no cover
    entry()
