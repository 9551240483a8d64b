"""``signals.on_grid_pair``: a signal's value and rate on the grid from one pass, the
numbers of :func:`hapticlab.signals.on_grid`'s two passes (``x``, and ``0 x + 1 x'``)
to the bit for every kind of signal, from a block's start (``first``) too, and the rate
within round-off of numpy's own ``rate`` (an independent formula of each signal)."""

from __future__ import annotations

import numpy as np
import pytest

from hapticlab.signals import (
    GRID_RELATIVE_ERROR,
    Chirp,
    Hold,
    Multisine,
    Ramp,
    Sine,
    on_grid,
    on_grid_pair,
)

STEP = 1e-4
SIGNALS = {
    "hold": Hold(level=-0.25),
    "ramp": Ramp(start=0.01, rate_of_change=-0.3, delay=0.002, ramp_time=0.01),
    "sine": Sine(amplitude=0.01, frequency=7.0, offset=0.002, phase=0.4),
    "chirp": Chirp(amplitude=0.003, start_frequency=0.5, end_frequency=40.0, sweep_time=0.3),
    "multisine": Multisine(amplitude=0.002, low=1.0, high=20.0, record=2.0),
}


@pytest.mark.parametrize("name", list(SIGNALS))
@pytest.mark.parametrize("first", [0, 37])
def test_the_pair_is_on_grids_two_passes_to_the_bit(name, first):
    signal = SIGNALS[name]
    count = 2_003  # not a multiple of the sine's four lanes nor of its anchor
    value, rate = np.full(count, np.nan), np.full(count, np.nan)
    on_grid_pair(signal, value, rate, STEP, first)
    assert np.array_equal(value, on_grid(signal, count, STEP, first=first))
    assert np.array_equal(rate, on_grid(signal, count, STEP, 0.0, 1.0, first))
    t = (first + np.arange(count)) * STEP
    scale = np.max(np.abs(signal.rate(t))) + 1.0
    np.testing.assert_allclose(rate, signal.rate(t), rtol=0,
                               atol=GRID_RELATIVE_ERROR * scale)
    np.testing.assert_allclose(value, signal.value(t), rtol=0,
                               atol=GRID_RELATIVE_ERROR * (np.max(np.abs(signal.value(t))) + 1))


def test_the_ramps_rate_is_its_slope_inside_and_zero_outside():
    """A closed form: the ramp rises at -0.3 /s over [2, 12) ms and is still elsewhere."""
    count = 200
    value, rate = np.empty(count), np.empty(count)
    on_grid_pair(SIGNALS["ramp"], value, rate, STEP)
    t = np.arange(count) * STEP
    inside = (t >= 0.002) & (t < 0.012)
    assert np.all(rate[inside] == -0.3) and not np.any(rate[~inside])
