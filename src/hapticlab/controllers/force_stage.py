"""The stages every law ends with: TCP force to motor current through J^T, then voltage.

Packed at the head of every law's parameters as ``[P, k_t, I_max, ...]``.
"""

from __future__ import annotations

import numba as nb

from .current_loop import current_loop_step

_RATIO, _KT, _IMAX = 0, 1, 2


@nb.njit(cache=True, inline="always")
def current_for_force(p, force):
    """``i_ref = J^T f / k_t = P f / k_t`` limited to ``+-I_max`` (A), ``p`` the force stage."""
    i_ref = p[_RATIO] * force / p[_KT]
    imax = p[_IMAX]
    if i_ref > imax:
        return imax
    if i_ref < -imax:
        return -imax
    return i_ref


@nb.njit(cache=True, inline="always")
def drive_voltage(use_loop, loop_p, s, i_ref, i_meas, resistance, u_ff):
    """The voltage (V) for ``i_ref``: the PI current loop's (``loop_p`` packed, ``s``
    its state) when ``use_loop > 0``, else the direct drive ``R i_ref``; plus ``u_ff``.

    A law called every tick may write this branch in its own body instead, with
    :func:`.current_loop.current_loop_step_at` (as :mod:`.impedance_law` does): arrays
    passed into an inlined helper and used inside one of its branches pay an atomic
    reference count per call."""
    if use_loop > 0.0:
        u = current_loop_step(loop_p, s, i_ref, i_meas, u_ff)
    else:
        u = resistance * i_ref + u_ff
    return u
