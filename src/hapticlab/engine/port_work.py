"""The work through the actuator port over one sub-step, exactly, as a quadratic form.

The motor pushes the TCP with ``F_a = (k_t / P) i`` (N); its power into the
mechanism is ``F_a v`` (W). Over one sub-step of length ``h`` the engine's
plant is linear, ``z' = A z + B w`` with ``z = [x, v, i]`` and the input
``w = [u, F]`` (voltage held; external force = hand reference, gravity and
the sub-step's friction force, linear in time: :mod:`.discretize`). With the
augmented state ``y = [z, w, w']`` that is ``y' = M y``,
``M = [[A, B, 0], [0, 0, I], [0, 0, 0]]`` (the block matrix of
:func:`.discretize.first_order_hold`), and the power is ``y^T Q y`` with
``Q`` symmetric, ``Q[v, i] = Q[i, v] = k_t / (2 P)``. The work over the
sub-step is then

.. math:: W = \\int_0^h y(t)^T Q\\, y(t)\\, dt = y_0^T G\\, y_0, \\qquad
          G = \\int_0^h e^{M^T t} Q\\, e^{M t} dt

and ``G`` is read off one matrix exponential (Van Loan, "Computing integrals
involving the matrix exponential", IEEE Trans. Automatic Control 23(3),
1978, theorem 1): with ``C = [[-M^T, Q], [0, M]]`` and ``e^{C h} = [[F11,
F12], [0, F22]]``, ``G = F22^T F12``. A stiff winding (``R h / L`` of 100
on a device reduced to an ideal force drive) would make ``e^{-M^T h}`` huge
and that product lose every digit, so ``G`` is computed over
``tau = h / 2^s``, short enough that ``|M tau| <= 1/2``, and doubled ``s``
times with ``G(2 tau) = G(tau) + Phi(tau)^T G(tau) Phi(tau)``,
``Phi(2 tau) = Phi(tau)^2`` (the integral split at ``tau``), which only
multiplies decaying exponentials. The result is exact for the trajectory the
engine integrates, to round-off: no quadrature of the current's fast rise
inside a sub-step.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from .._blas import one_blas_thread

#: size of the augmented state ``[x, v, i, u, F, u', F']``
AUGMENTED_SIZE = 7


def port_work_gramian(A: np.ndarray, B: np.ndarray, force_per_current: float,
                      h: float) -> np.ndarray:
    """``G`` (J per squared augmented state) of the module docstring, for sub-step ``h`` (s)
    and the actuator's TCP force per ampere ``k_t / P`` (N/A)."""
    n, m = B.shape
    size = n + 2 * m
    M = np.zeros((size, size))
    M[:n, :n] = A
    M[:n, n:n + m] = B
    M[n:n + m, n + m:] = np.eye(m)
    Q = np.zeros((size, size))
    Q[1, 2] = Q[2, 1] = 0.5 * force_per_current
    norm = np.linalg.norm(M, 1) * h
    halvings = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    tau = h / 2.0**halvings
    C = np.zeros((2 * size, 2 * size))
    C[:size, :size] = -M.T
    C[:size, size:] = Q
    C[size:, size:] = M
    with one_blas_thread():  # 14 x 14 and 7 x 7: threads only wait (hapticlab._blas)
        E = expm(C * tau)
        phi = E[size:, size:]
        G = phi.T @ E[:size, size:]
        for _ in range(halvings):
            G = G + phi.T @ G @ phi
            phi = phi @ phi
    return np.ascontiguousarray(0.5 * (G + G.T))
