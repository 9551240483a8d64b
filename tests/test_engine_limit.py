"""The engine against bench/bench_limit.py: a separate, hand-written loop of one closed loop.

bench_limit.py is the speed limit that bench/bench_engine.py reads its figures
against. It is also an independent implementation of the same physics: the
hand's sine as two states of the exact transition matrix (the engine holds the
hand's force linearly between sub-steps), its own matrices from the device's
parameters, the PI loop discretized by hand from the pole-placement
coefficients, the walls, sensors, current limit and friction written out again.
The two must agree to round-off (plus the hold's ``O((w h)^2)``, far below it).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from hapticlab.engine import Simulation, simulate
from hapticlab.scenario import scenario_from_dict

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
from bench_limit import limit_run  # noqa: E402


def _wall_scenario(amplitude=0.035, frequency=0.1, stiffness=1.0e6):
    return scenario_from_dict({
        "device": {"preset": "kth-ballscrew"},
        "controller": {"architecture": "current-loop-impedance", "omega1": 300.0,
                       "omega2": 250.0},
        "environment": {"objects": [
            {"type": "wall", "position": 0.025, "side": 1, "stiffness": stiffness,
             "damping": 0.0},
            {"type": "wall", "position": -0.025, "side": -1, "stiffness": stiffness,
             "damping": 0.0}]},
        "operator": {"type": "hand", "stiffness": 2.0e4, "damping": 50.0,
                     "motion": {"type": "sine", "amplitude": amplitude,
                                "frequency": frequency}},
        "simulation": {"duration": 3.0, "period": 0.001},
    })


@pytest.mark.parametrize("amplitude,frequency,stiffness", [
    (0.035, 0.1, 1.0e6),   # examples/wall.toml: into the wall and bouncing, saturated
    (0.01, 2.0, 1.0e6),    # free space only, faster
    (0.04, 0.5, 2.0e4),    # a soft wall, deep in
])
def test_engine_agrees_with_the_hand_written_loop(amplitude, frequency, stiffness):
    sc = _wall_scenario(amplitude, frequency, stiffness)
    duration = 3.0
    state, duty = limit_run(sc, duration)
    res = simulate(sc.device, sc.controller(), sc.operator, Simulation(duration=duration))
    x = res["position_m"]
    assert np.max(np.abs(x)) > 1e-3  # it moved
    # the engine holds the hand's force linearly over each sub-step h: a relative error
    # of order (w h)^2 that the limit's exact sine does not make; round-off beside it
    h = sc.period / sc.simulation.substeps
    hold = (2 * np.pi * frequency * h) ** 2
    for ours, theirs in ((state[:, 0], x), (state[:, 1], res["velocity_m_per_s"]),
                         (state[:, 2], res["current_A"]),
                         (duty, res["controller.duty_command"])):
        tol = np.max(np.abs(theirs)) * (1e-9 + 20 * hold)
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=tol)
