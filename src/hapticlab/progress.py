"""Progress bars and notes for the command line, on stderr only.

A bar is drawn (with tqdm, imported only when one is drawn) when stderr is a
terminal, or when the environment variable ``HAPTICLAB_PROGRESS=1`` forces it
(for tests and for logs that want it); ``HAPTICLAB_PROGRESS=0`` or ``--quiet``
turns bars off, and ``--quiet`` notes too. On a terminal a bar appears only once
its work has run for :data:`TERMINAL_DELAY_S`, so a command that ends sooner
prints none; a forced bar appears at once and draws every step. Nothing here
writes to stdout except :meth:`Progress.write`, which prints a result line above
the bar (``--json`` documents go straight to stdout and never pass through here).

Library functions do not import this module: they take a plain callback
``progress(done, total, label)`` (:data:`Callback`), and the command line
passes :meth:`Progress.callback`.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from typing import Any

#: ``progress(done, total, label)``: ``done`` of ``total`` units finished, the last one
#: called ``label``
Callback = Callable[[int, int, str], None]

#: s: how long a bar waits on a terminal before it is drawn
TERMINAL_DELAY_S = 1.0

_state = {"quiet": False}


def set_quiet(quiet: bool) -> None:
    """``--quiet``: no bars and no notes from now on (errors, warnings and results still
    print)."""
    _state["quiet"] = bool(quiet)


def quiet() -> bool:
    return _state["quiet"]


def _forced() -> str | None:
    value = os.environ.get("HAPTICLAB_PROGRESS", "").strip()
    return value if value in ("0", "1") else None


def bars_enabled() -> bool:
    """Whether a bar is drawn: not ``--quiet``, and forced or stderr a terminal."""
    if _state["quiet"]:
        return False
    forced = _forced()
    if forced is not None:
        return forced == "1"
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # stderr closed or replaced by an object without it
        return False


def note(text: str) -> None:
    """A line of chatter on stderr ("compiling kernels", "wrote FILE"), unless ``--quiet``."""
    if not _state["quiet"]:
        print(text, file=sys.stderr, flush=True)


class Progress:
    """A bar over ``total`` units of work (a context manager); inert when bars are off.

    ``update(label)`` finishes one unit; ``callback`` is the library's
    :data:`Callback`; ``write(text)`` prints a result line on stdout without
    breaking the bar.
    """

    def __init__(self, total: int, desc: str, unit: str = "run") -> None:
        self._bar: Any = None
        self._started, self._delay_s = time.monotonic(), 0.0
        if bars_enabled():
            from tqdm import tqdm  # 20 ms; only when a bar is drawn

            forced = _forced() == "1"
            # forced (a log, a test): at once, and every update drawn, so that the
            # stream shows each step in order; on a terminal tqdm's own pacing
            pace = {"delay": 0.0, "mininterval": 0.0, "miniters": 1} if forced else {
                "delay": TERMINAL_DELAY_S}
            self._delay_s = pace["delay"]
            self._bar = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr,
                             dynamic_ncols=True, leave=False, **pace)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def update(self, label: str = "", n: int = 1) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(label, refresh=False)
            self._bar.update(n)

    def label(self, text: str) -> None:
        """Name the work under way (shown after the count); drawn at once only once the
        bar is due (tqdm's refresh draws even a bar still in its terminal delay)."""
        if self._bar is not None:
            due = time.monotonic() - self._started >= self._delay_s
            self._bar.set_postfix_str(text, refresh=due)

    def set(self, done: int, total: int, label: str = "") -> None:
        """Move the bar to ``done`` of ``total`` (a total may grow as work is found)."""
        if self._bar is not None:
            if total != self._bar.total:
                self._bar.total = total
            self._bar.set_postfix_str(label, refresh=False)
            self._bar.update(done - self._bar.n)

    def callback(self, offset: int = 0, total: int | None = None,
                 prefix: str = "") -> Callback:
        """The library's callback, shifted by ``offset`` units into a bar of ``total``
        (default: the library's own total), its labels prefixed by ``prefix``."""
        def report(done: int, of: int, label: str) -> None:
            self.set(offset + done, of if total is None else total,
                     f"{prefix}{label}")

        return report

    def write(self, text: str) -> None:
        """Print ``text`` on stdout above the bar (a table as soon as it is ready)."""
        if self._bar is not None:
            from tqdm import tqdm

            tqdm.write(text, file=sys.stdout)
        else:
            print(text)
        sys.stdout.flush()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
