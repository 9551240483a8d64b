"""Small discrete linear filters packed into flat arrays for compiled control laws.

A filter of order ``n <= 2`` is ``x+ = A x + B u``, ``y = C x + D u`` (SISO),
packed as ``[n, A (2x2), B (2), C (2), D]``: :data:`FILTER_SIZE` floats and
:data:`FILTER_STATE_SIZE` states. Designs are continuous transfer functions
discretized with python-control (``sample_system``), so nothing here solves
a design by hand.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from ..errors import ParameterError

if TYPE_CHECKING:  # python-control is imported where used: the live loop never needs it
    import control as ct

FILTER_SIZE = 1 + 4 + 2 + 2 + 1
FILTER_STATE_SIZE = 2


def pack_filter(tf: ct.TransferFunction, period: float, method: str = "tustin") -> np.ndarray:
    """Discretize a continuous SISO transfer function of order <= 2 and pack it."""
    import control as ct
    sys = ct.ss(ct.sample_system(tf, period, method=method))
    n = sys.nstates
    if n > 2:
        raise ParameterError(f"filter of order {n} is not allowed: must be <= 2")
    p = np.zeros(FILTER_SIZE)
    p[0] = n
    a = np.zeros((2, 2))
    a[:n, :n] = sys.A
    p[1:5] = a.ravel()
    p[5:5 + n] = sys.B[:, 0]
    p[7:7 + n] = sys.C[0]
    p[9] = sys.D[0, 0]
    return p


@nb.njit(cache=True, inline="always")
def filter_step(p, s, u):
    """One sample of the packed filter ``p`` with state ``s`` (2 floats): returns y."""
    n = int(p[0])
    y = p[9] * u
    for k in range(n):
        y += p[7 + k] * s[k]
    x0 = s[0]
    x1 = s[1]
    for k in range(n):
        s[k] = p[1 + 2 * k] * x0 + p[2 + 2 * k] * x1 + p[5 + k] * u
    return y
