"""End a hapticlab process without the interpreter's teardown of its modules.

A ``hapticlab`` command that has run its kernels spends ~0.5 s of CPU after ``main``
returns, tearing down the interpreter: numba's compiled code is disposed of module by
module (measured: ``hapticlab simulate examples/wall.toml --json`` 1.41-1.64 s of user
CPU against 0.86-1.03 s when it ends here, this project's 2-core machine at load 7; a
bare ``import numba`` alone 0.40-0.55 s against 0.29-0.32 s). Nothing observable is in
that teardown; what is, :func:`exit_now` does first, in the interpreter's own order
(``Py_FinalizeEx``): it waits for the threads that are not daemons, runs the ``atexit``
functions (logging's flush, multiprocessing's clean-up of its children,
``weakref.finalize``'s, such as a temporary directory's removal), flushes ``stdout`` and
``stderr``, and only then ends the process with ``os._exit``.

Used by the process entry points only (``hapticlab``, ``python -m hapticlab.cli``, the
live loop's process, the device server): ``main`` itself still returns its status, so a
caller in the same process (a test, a notebook) is never ended.
"""

from __future__ import annotations

import atexit
import os
import sys
import threading
from typing import NoReturn


def exit_now(status: int | None) -> NoReturn:
    """End the process with ``status`` (``None`` is 0, as ``sys.exit`` reads it) once the
    threads, the ``atexit`` functions and the standard streams are done (module
    docstring). A stream that cannot be flushed (a closed pipe) does not change the
    status, as the interpreter's own exit would not."""
    code = 0 if status is None else int(status)
    main = threading.main_thread()
    for thread in threading.enumerate():
        if thread is not main and not thread.daemon:
            thread.join()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):  # a reader gone, a stream closed
            pass
    os._exit(code)
