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
    for name in ("position_m", "velocity_m_per_s", "current_A", "duty_commanded",
                 "duty_applied"):
        np.testing.assert_array_equal(runs[True][name], runs[False][name])


def test_duty_commanded_and_applied_mean_what_they_say():
    """duty_commanded is the command held (the controller's, delayed by the declared
    delay), beyond +-1 when the law asks for more than the supply; duty_applied is the
    bridge's: clipped to [-1, 1], so that the applied voltage is duty_applied * U_supply
    wherever the current limit did not act (the amplifier's model, u = d U)."""
    sc = load_scenario(ROOT / "examples" / "wall.toml")
    res = sc.run()
    commanded, applied = res["duty_commanded"], res["duty_applied"]
    np.testing.assert_array_equal(commanded, res["controller.duty_command"])  # delay 0
    assert np.max(np.abs(commanded)) > 1.05  # the wall asks for more than the supply
    assert np.max(np.abs(applied)) == 1.0
    np.testing.assert_array_equal(applied, np.clip(commanded, -1.0, 1.0))
    free = res["current_limited"] == 0.0
    assert free.sum() > 0.5 * free.size
    supply = sc.device.amplifier.supply_voltage
    np.testing.assert_allclose(res["voltage_V"][free], applied[free] * supply, rtol=1e-12,
                               atol=1e-12 * supply)
    assert "duty" not in res.signals  # one plain name each, no third spelling
