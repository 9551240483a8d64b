"""Exact discretization of the plant's linear part over one sub-step.

For ``z' = A z + B w`` with the input ``w`` linear in time across a sub-step
of length ``h`` (a first-order hold, exact for a piecewise-linear hand
trajectory) the state after the sub-step is

.. math:: z(h) = \\Phi z(0) + \\Gamma_0 w(0) + \\Gamma_1 (w(h) - w(0))

    \\Phi = e^{A h}, \\quad \\Gamma_0 = \\int_0^h e^{A s} ds\\, B, \\quad
    \\Gamma_1 = \\frac{1}{h}\\int_0^h e^{A (h - s)}\\, s\\, ds\\, B

all read off one matrix exponential of the block matrix
``h [[A, B, 0], [0, 0, I], [0, 0, 0]]`` (Franklin, Powell and Workman,
*Digital Control of Dynamic Systems*, 3rd ed., section 6.3.2). A constant
input (the zero-order-held voltage) takes only ``Gamma_0``; for it the result
is the exact ZOH discretization, whatever the number of sub-steps.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from .._blas import one_blas_thread


def first_order_hold(A: np.ndarray, B: np.ndarray, h: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Phi, Gamma0, Gamma1)`` for sub-step ``h`` (s); see the module docstring."""
    n, m = B.shape
    big = np.zeros((n + 2 * m, n + 2 * m))
    big[:n, :n] = A
    big[:n, n:n + m] = B
    big[n:n + m, n + m:] = np.eye(m)
    with one_blas_thread():  # a 7 x 7 exponential: threads only wait (hapticlab._blas)
        e = expm(big * h)
    phi = e[:n, :n]
    gamma0 = e[:n, n:n + m]
    gamma1 = e[:n, n + m:] / h
    return np.ascontiguousarray(phi), np.ascontiguousarray(gamma0), np.ascontiguousarray(gamma1)
