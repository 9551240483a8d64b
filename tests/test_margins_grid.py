"""The margins on windows of their grid (analysis.models._margins) are python-control's
``stability_margins`` of the whole grid to the bit: the thesis device's current loop in
walls of 1e4 and 1e5 N/m (test_models: at 1e5, a gain margin of 1.014 at 4.6 Hz, a phase
margin under 1 deg), and the open-loop impedance law of examples/push_wall.toml, whose
loop crosses neither -180 deg nor |L| = 1 (no margins). The reference is python-control
given all 40,001 points."""

import math
from pathlib import Path

import control as ct
import numpy as np
from test_models import _current_loop_in_wall

from hapticlab.analysis import models
from hapticlab.analysis.models import MARGIN_LOW_HZ, MARGIN_POINTS, linear_loop
from hapticlab.scenario import load_scenario

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _response(ctrl):
    L = linear_loop(ctrl).loop_transfer()
    w = np.geomspace(2 * math.pi * MARGIN_LOW_HZ, math.pi / L.dt, MARGIN_POINTS)
    r = L.frequency_response(w, squeeze=False).complex[0, 0]
    return np.abs(r), np.degrees(np.unwrap(np.angle(r))), w


def test_the_grid_frd_gives_python_controls_margins_to_the_bit():
    gm, pm = _same_margins(*_response(_current_loop_in_wall(1.0e5)))[:2]
    assert 1.0 < gm < 1.03 and 0.0 < pm < 1.0  # crossings found: the splines were read
    gm, pm = _same_margins(*_response(_current_loop_in_wall(1.0e4)))[:2]
    assert np.isfinite(gm) and np.isfinite(pm)
    gm, pm = _same_margins(*_response(load_scenario(EXAMPLES / "push_wall.toml")
                                      .controller()))[:2]
    assert gm == pm == float("inf")


def _same_margins(mag, phase, w):
    ours = models._margins(mag, phase, w)
    reference = ct.stability_margins((mag, phase, w))
    assert len(ours) == len(reference) == 6
    assert models.MARGIN_POINTS == w.size == 40_001
    for a, b in zip(ours, reference, strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    return reference
