"""Mechanical end stops: the travel is part of the device model."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from hapticlab.analysis.stability import reduced_device
from hapticlab.controllers import OpenLoopImpedance, OpenLoopImpedanceParams
from hapticlab.device import PRESETS, EndStops, get_preset
from hapticlab.engine import Simulation, simulate
from hapticlab.environment import Environment
from hapticlab.errors import ParameterError
from hapticlab.operator import ForceOperator
from hapticlab.signals import Hold


def _pushed_to_the_stop(stop=0.5, force=1.0):
    device = dataclasses.replace(reduced_device(1.0, 1.0, 1e-3),
                                 end_stops=EndStops(lower_end_stop=-stop, upper_end_stop=stop))
    ctrl = OpenLoopImpedance(OpenLoopImpedanceParams(), device, Environment(()), 1e-3)
    return simulate(device, ctrl, ForceOperator(Hold(force)), Simulation(duration=3.0))


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_a_pushed_mass_runs_free_then_rests_on_the_stop(side):
    """m = 1 kg, b = 1 N*s/m, F = 1 N from rest: ``x(t) = (F/b)(t - (m/b)(1 - e^{-bt/m}))``
    until it reaches the stop at 0.5 m (t* from that closed form), then it stays there,
    at rest, pressed by the force; the same, mirrored, towards the lower stop."""
    res = _pushed_to_the_stop(force=side)
    t, x, v = res.time, side * res["position_m"], side * res["velocity_m_per_s"]
    free = lambda s: s - (1.0 - math.exp(-s))  # noqa: E731
    t_hit = brentq(lambda s: free(s) - 0.5, 0.1, 3.0)
    before = t < t_hit - 2e-3
    np.testing.assert_allclose(x[before], [free(s) for s in t[before]], rtol=1e-6, atol=1e-9)
    after = t > t_hit + 2e-3
    assert np.all(x[after] == 0.5) and np.all(v[after] == 0.0)
    assert np.all(res["at_end_stop"][after] == 1.0) and np.all(res["at_end_stop"][before] == 0)
    assert np.max(x) <= 0.5


def test_a_pull_away_releases_the_stop():
    """Starting on the upper stop with the force pulling down, the mass leaves at once and
    follows the free closed form ``x = 0.5 - (F/b)(t - (m/b)(1 - e^{-bt/m}))``."""
    device = dataclasses.replace(reduced_device(1.0, 1.0, 1e-3),
                                 end_stops=EndStops(lower_end_stop=-0.5, upper_end_stop=0.5))
    ctrl = OpenLoopImpedance(OpenLoopImpedanceParams(), device, Environment(()), 1e-3)
    res = simulate(device, ctrl, ForceOperator(Hold(-1.0)),
                   Simulation(duration=1.0, initial_position=0.5))
    t = res.time
    np.testing.assert_allclose(res["position_m"], 0.5 - (t - (1.0 - np.exp(-t))), atol=1e-9)
    assert not np.any(res["at_end_stop"])


def test_a_start_outside_the_travel_is_refused():
    device = get_preset("kth-ballscrew")
    ctrl = OpenLoopImpedance(OpenLoopImpedanceParams(), device, Environment(()), 1e-3)
    with pytest.raises(ParameterError, match="initial_position.*travel"):
        simulate(device, ctrl, ForceOperator(), Simulation(duration=0.1,
                                                           initial_position=0.2))


@pytest.mark.parametrize("name", list(PRESETS))
def test_every_preset_has_a_finite_travel_around_its_walls(name):
    """The thesis's walls at +-25 mm lie inside the ball-screw's travel; every preset's
    travel is finite, centimetres to decimetres (a hand-held 1-DoF device)."""
    stops = get_preset(name).end_stops
    assert math.isfinite(stops.travel) and 0.05 <= stops.travel <= 0.5
    assert stops.lower_end_stop < 0.0 < stops.upper_end_stop


def test_overlapping_stops_are_refused():
    with pytest.raises(ParameterError, match="upper_end_stop"):
        get_preset("kth-ballscrew").with_overrides({"upper_end_stop": -0.1})
