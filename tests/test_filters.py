"""The packed discrete filters of the control laws, against python-control's own
simulation of the same sampled systems (first and second order)."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from hapticlab.controllers.filters import FILTER_STATE_SIZE, filter_step, pack_filter

T = 1e-3


@pytest.mark.parametrize("tf", [
    ct.tf([60.0], [1.0, 60.0]),  # first order, the observer's Q-filter form
    ct.tf([400.0**2], [1.0, 2 * 0.3 * 400.0, 400.0**2]),  # a resonant second order
    ct.tf([1.0, 20.0, 0.0], [1.0, 50.0, 900.0]),  # second order with a direct term
])
@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_filter_step_is_the_sampled_system(tf, method):
    """A random input through ``filter_step``, sample by sample, equals
    ``control.forced_response`` of ``sample_system(tf)`` from rest, to round-off."""
    u = np.random.default_rng(1).standard_normal(400)
    p = pack_filter(tf, T, method)
    s = np.zeros(FILTER_STATE_SIZE)
    mine = np.array([filter_step(p, s, float(x)) for x in u])
    ref = ct.forced_response(ct.sample_system(tf, T, method=method), U=u).outputs
    np.testing.assert_allclose(mine, np.ravel(ref), rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)))


def test_filter_step_with_a_full_state_matrix():
    """python-control's realizations are canonical (``A[1, 0] = B[0] = 1``,
    ``A[1, 1] = B[1] = 0``), which would hide a mixed-up index; a packed filter with
    every entry distinct, against ``control.forced_response`` of the same system."""
    A = np.array([[0.5, 0.2], [-0.1, 0.3]])
    B, C, D = np.array([0.7, -0.4]), np.array([1.5, 0.25]), 0.05
    p = np.concatenate([[2.0], A.ravel(), B, C, [D]])
    u = np.random.default_rng(2).standard_normal(200)
    s = np.zeros(FILTER_STATE_SIZE)
    mine = np.array([filter_step(p, s, float(x)) for x in u])
    sys = ct.ss(A, B.reshape(2, 1), C.reshape(1, 2), [[D]], dt=T)
    np.testing.assert_allclose(mine, np.ravel(ct.forced_response(sys, U=u).outputs),
                               rtol=1e-12, atol=1e-12)
