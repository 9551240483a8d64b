"""The shipped examples do what their comments say.

The reference numbers come from the published device figures in the preset's
docstring (Rice haptic paddle: k_t = 0.0229 N*m/A, I_max = 1.8821 A, capstan
reduction drum 7.13 mm / sector 62.5 mm on a 100 mm handle) and from the
spring law F = k p, not from the engine.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_push_wall_holds_then_is_overpowered(tmp_path):
    csv = tmp_path / "push.csv"
    out = subprocess.run([sys.executable, "-m", "hapticlab.cli", "simulate",
                          str(ROOT / "examples/push_wall.toml"), "--json", "--csv", str(csv)],
                         capture_output=True, text=True, check=True)
    summary = json.loads(out.stdout)
    data = np.genfromtxt(csv, delimiter=",", names=True)
    # force at the current limit, at the handle: k_t I_max / (r_drum / r_sector * L_handle)
    ratio = 0.00713 / 0.0625 * 0.10
    max_force = 0.0229 * 1.8821 / ratio
    assert abs(max_force - 3.78) < 0.01  # the comment's figure
    # the ramp: 4 N/s for 1.5 s
    t = data["time_s"]
    np.testing.assert_allclose(data["hand_force_N"], np.minimum(4.0 * t, 6.0), atol=1e-9)
    # holds: at t = 0.5 s the hand pushes 2 N, the wall's spring law gives 1 mm
    k = int(round(0.5 / 0.001))
    assert abs(data["position_m"][k] - 2.0 / 2.0e3) < 0.1e-3
    # overpowered: once the push passes the device's force, the TCP ends at the end stop
    assert data["position_m"][-1] == 0.045
    assert summary["saturated_fraction"] > 0.5
    text = " ".join(summary["warnings"])
    assert "actuator is at its limit" in text and "end stop" in text
