"""Signals: each rate is the derivative of its value (central differences)."""

from __future__ import annotations

import numpy as np
import pytest

from hapticlab.errors import ParameterError
from hapticlab.signals import Chirp, Hold, Multisine, Ramp, Sine, Table


@pytest.mark.parametrize("sig", [
    Hold(0.2), Ramp(0.1, 0.5, delay=0.3, ramp_time=1.0), Sine(0.02, 1.3, 0.01, 0.4),
    Chirp(0.01, 0.5, 5.0, 2.0), Table((0.0, 0.5, 1.2, 2.0), (0.0, 0.01, -0.02, 0.0)),
    Multisine(0.01, 0.5, 8.0, 12, 4.0),
])
def test_rate_is_the_derivative_of_value(sig):
    t = np.linspace(0.05, 1.95, 97) + 1.234e-4  # away from the kinks of ramp and table
    h = 1e-6
    numeric = (sig.value(t + h) - sig.value(t - h)) / (2 * h)
    np.testing.assert_allclose(sig.rate(t), numeric, rtol=1e-5, atol=1e-8)


def test_chirp_frequency_sweeps_linearly():
    c = Chirp(1.0, 1.0, 9.0, 4.0)
    # instantaneous frequency f(t) = f0 + (f1 - f0) t / T; zero crossings of the phase
    # at t with f0 t + (f1-f0) t^2/(2T) = n/2
    t_half = (-1.0 + np.sqrt(1.0 + 4 * 1.0 * 0.5)) / 2.0  # n = 1, k = 2 Hz/s
    assert abs(c.value(t_half)) < 1e-12


def test_table_checks_its_rows():
    with pytest.raises(ParameterError, match="increase strictly"):
        Table((0.0, 0.0), (1.0, 2.0))
    with pytest.raises(ParameterError, match="at least two"):
        Table((0.0,), (1.0,))


def test_multisine_repeats_every_record_and_has_its_lines():
    """Each component makes a whole number of cycles in a record: the signal repeats, and
    its discrete Fourier transform over one record is zero off the lines."""
    m = Multisine(1.0, 0.5, 8.0, 12, 4.0)
    t = np.arange(4000) * 1e-3
    np.testing.assert_allclose(m.value(t), m.value(t + 4.0), atol=1e-9)
    spectrum = np.abs(np.fft.rfft(m.value(t)))
    lines = np.round(m.frequencies() * 4.0).astype(int)
    off = np.ones(spectrum.size, bool)
    off[lines] = False
    assert spectrum[off].max() < 1e-9 * spectrum[lines].min()
    np.testing.assert_allclose(spectrum[lines], 2000.0, rtol=1e-9)  # a N / 2 per line


_GRID_SIGNALS = [
    Hold(0.2), Hold(-0.0), Ramp(0.1, 0.5, delay=0.3, ramp_time=1.0), Ramp(-0.02, 0.05),
    Ramp(0.0, 2.0, delay=0.1111, ramp_time=0.0), Sine(0.02, 1.3, 0.01, 0.4), Sine(0.035, 0.1),
    Sine(3.0, 250.0, -1.0, -2.5), Chirp(0.01, 0.5, 5.0, 2.0), Chirp(2.0, 7.0, 0.3, 0.7, 0.1),
    Table((0.0, 0.5, 1.2, 2.0), (0.0, 0.01, -0.02, 0.0)), Multisine(0.01, 0.5, 8.0, 12, 4.0),
]


def _closed_form(sig, count, step, k, b):
    """``k x(t) + b x'(t)`` of a sine or chirp at ``t = j step`` in long double (x86: a
    64-bit mantissa; ``j step`` is not rounded to float64 first), from the closed forms
    of the classes' docstrings, written out here, not by the package."""
    t = np.arange(count, dtype=np.longdouble) * np.longdouble(step)
    pi = np.longdouble(np.pi)
    if isinstance(sig, Sine):
        w = 2 * pi * np.longdouble(sig.frequency)
        angle = w * t + np.longdouble(sig.phase)
        rate = np.longdouble(sig.amplitude) * w * np.cos(angle)
    else:
        f0 = np.longdouble(sig.start_frequency)
        slope = (np.longdouble(sig.end_frequency) - f0) / np.longdouble(sig.sweep_time)
        angle = 2 * pi * (f0 * t + slope * t * t / 2)
        rate = np.longdouble(sig.amplitude) * np.cos(angle) * 2 * pi * (f0 + slope * t)
    value = np.longdouble(sig.offset) + np.longdouble(sig.amplitude) * np.sin(angle)
    return value if k is None else k * value + b * rate


@pytest.mark.parametrize("sig", _GRID_SIGNALS)
@pytest.mark.parametrize("gains", [None, (2.0e4, 50.0), (1.0, 0.0), (-3.5, 1e-3)])
def test_the_compiled_grid_against_numpys_value_and_rate(sig, gains):
    """The engine takes the hand's force from on_grid. Hold, ramp, multisine, table:
    numpy's value/rate bit for bit, over a grid that crosses the ramps' corners (3 s at
    10 kHz, and a coarse step that lands exactly on the ramp's start). Sine and chirp
    (rotation between exact anchors, signals.on_grid's docstring): at every point within
    GRID_RELATIVE_ERROR (1e-12) of the signal's scale from a long-double closed form,
    beyond the error numpy's float64 evaluation itself makes there (its angle ``w t`` is
    rounded, ``eps |w t|``: 1e-11 of a 250 Hz sine after 60 s, more than the rotation's
    few ulps); and bit for bit numpy's at every anchor. 60 s at 10 kHz as the engine's
    bench, for the drift."""
    from hapticlab.signals import CHIRP_ANCHOR, GRID_RELATIVE_ERROR, SINE_ANCHOR, on_grid

    rotated = isinstance(sig, (Sine, Chirp))
    grids = ((30_001, 1e-4), (1_001, 0.1111 / 37)) + (((600_001, 1e-4),) if rotated else ())
    for count, step in grids:
        t = np.arange(count) * step
        if gains is None:
            want = sig.value(t)
            got = on_grid(sig, count, step)
        else:
            k, b = gains
            want = k * sig.value(t) + b * sig.rate(t)
            got = on_grid(sig, count, step, k, b)
        assert got.shape == want.shape
        if not rotated:
            assert np.array_equal(got, want), (sig, gains, np.max(np.abs(got - want)))
            continue
        k, b = (1.0, 0.0) if gains is None else gains
        scale = abs(k) * (abs(sig.offset) + abs(sig.amplitude)) + abs(b) * np.max(
            np.abs(sig.rate(t)))
        exact = _closed_form(sig, count, step, None if gains is None else k, b)
        numpy_error = float(np.max(np.abs(want - exact)))
        grid_error = float(np.max(np.abs(got - exact)))
        assert grid_error <= numpy_error + GRID_RELATIVE_ERROR * scale, (
            sig, gains, count, grid_error / scale, numpy_error / scale)
        anchor = SINE_ANCHOR if isinstance(sig, Sine) else CHIRP_ANCHOR
        assert np.array_equal(got[::anchor], want[::anchor])


@pytest.mark.parametrize("sig", [s for s in _GRID_SIGNALS if not isinstance(s, Hold)])
def test_a_block_of_the_grid_is_the_same_slice_of_the_whole(sig):
    """on_grid(first=n) is on_grid from 0 sliced at n, to the bit, wherever the block
    starts against the anchors (so that a simulated device evaluating the hand by blocks
    gets the offline run's numbers)."""
    from hapticlab.signals import on_grid

    step, count = 1e-4, 5_000
    whole = on_grid(sig, count, step, 2.0e4, 50.0)
    for first in (0, 1, 31, 32, 63, 64, 65, 1_000, 4_321):
        n = min(300, count - first)
        block = on_grid(sig, n, step, 2.0e4, 50.0, first=first)
        assert np.array_equal(block, whole[first:first + n]), (sig, first)
    with pytest.raises(ParameterError, match="first"):
        on_grid(sig, 10, step, first=-1)
