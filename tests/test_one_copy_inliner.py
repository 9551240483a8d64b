"""controllers.task_law.one_copy_inliner: numba's inliner copies a callee with one memo
while it is open, and numba is as it was once it is closed."""

from __future__ import annotations

import copy

import numba as nb
import numpy as np
from numba.core import inline_closurecall as ic

from hapticlab.controllers.task_law import one_copy_inliner


@nb.njit(inline="always")
def _step(x, k):
    y = 0.0
    for j in range(k):
        if x[j] > 0.0:
            y += x[j] * (j + 1)
        else:
            y -= 0.5 * x[j]
    return y


def _body(x):
    return _step(x, 3) - 2.0 * _step(x, 2)


def test_a_kernel_compiled_inside_computes_what_the_closed_form_does_and_numba_is_restored():
    original = ic.InlineWorker.inline_ir
    with one_copy_inliner():
        assert ic.copy is not copy  # the shim is in place while it is open
        inside = nb.njit(_body)
        x = np.array([0.3, -0.7, 1.1])
        got = inside(x)
    assert ic.copy is copy and ic.InlineWorker.inline_ir is original
    # by hand: _step(x, 3) = 0.3 * 1 + 0.35 + 1.1 * 3; _step(x, 2) = 0.3 + 0.35
    assert abs(got - 2.65) < 1e-14
    assert nb.njit(_body)(x) == got  # the same function compiled outside it


def test_it_is_restored_after_an_error_inside():
    original = ic.InlineWorker.inline_ir
    try:
        with one_copy_inliner():
            raise RuntimeError("inside")
    except RuntimeError:
        pass
    assert ic.copy is copy and ic.InlineWorker.inline_ir is original
