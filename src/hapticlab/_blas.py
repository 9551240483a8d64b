"""One BLAS thread for the small matrices of discretization.

The engine's linear algebra is tiny: a 7 x 7 matrix exponential per run
(:mod:`hapticlab.engine.discretize`), a 14 x 14 one for the port's work
(:mod:`hapticlab.engine.port_work`), a few 1 x 1 to 3 x 3 solves for the
current loop's Tustin form. OpenBLAS runs each call on all its threads; on a
loaded machine the threads wait for a core, and a 7 x 7 ``expm`` took 7.6-16 ms
instead of 9-11 us on one thread (2 cores, load average 4, measured in one
process: ``scipy.linalg.expm`` of a 7 x 7 matrix, 200 calls each way). So
those calls run with the BLAS pools capped at one thread, through
threadpoolctl, and the caps are lifted again afterwards (a user's own large
products keep every core).

Cost: threadpoolctl is imported and its controller (which scans the loaded
libraries, about 7 ms) is made on the first use, once per process; each
capped block then costs about 12 us (setting and restoring the pools).
"""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext

_controller = None


def one_blas_thread() -> AbstractContextManager:
    """A context in which every BLAS pool runs one thread (see the module docstring)."""
    global _controller
    if _controller is None:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:  # declared in pyproject.toml; without it, run uncapped
            return nullcontext()
        _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas")
