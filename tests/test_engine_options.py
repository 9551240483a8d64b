"""Leaving the port-work integral out changes nothing but that signal."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hapticlab.engine import Simulation, simulate
from hapticlab.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


def test_port_work_off_leaves_the_trajectory_bit_for_bit():
    sc = load_scenario(ROOT / "examples" / "wall.toml")
    runs = {on: simulate(sc.device, sc.controller(), sc.operator,
                         Simulation(duration=1.0, port_work=on)) for on in (True, False)}
    assert "actuator_work_J" in runs[True].signals
    assert "actuator_work_J" not in runs[False].signals
    for name in ("position_m", "velocity_m_per_s", "current_A", "duty"):
        np.testing.assert_array_equal(runs[True][name], runs[False][name])
