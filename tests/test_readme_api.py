"""The README's "Python API" block runs as written, and what it prints is physics.

The reference is the spring law: a 1 N push settles where the wall's force k p
balances it, less at most the paddle's static friction (0.2 N at the handle,
the preset's published estimate) and one position quantum of the 4096-count
sensor on the 11.4 mm/rad capstan (k * 2 pi r / 4096).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _api_block() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Python API", 1)[1].split("\n## ", 1)[0]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_python_api_block_runs_and_prints_spring_law(tmp_path):
    script = tmp_path / "api.py"
    script.write_text(_api_block())
    out = subprocess.run([sys.executable, str(script)], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout.splitlines()
    assert out[0].startswith("['time_s', 'position_m'")
    ratio = 0.00713 / 0.0625 * 0.10
    quantum = 2.0 * np.pi * ratio / 4096
    single = [float(v) for v in out[2].split()]
    assert abs(1.0 - 2.0e3 * single[0]) <= 0.2 + 2.0e3 * quantum
    numbers = [float(v) for v in re.findall(r"[-+0-9.e]+", out[3])]
    penetrations, nominal = np.array(numbers[:3]), np.array(numbers[3:])
    stiffness = np.array([500.0, 1000.0, 2000.0])
    np.testing.assert_allclose(nominal, 1.0 / stiffness)
    assert np.all(np.abs(1.0 - stiffness * penetrations) <= 0.2 + stiffness * quantum)


def test_readme_sweep_block_runs_and_stiffer_walls_let_in_less(tmp_path):
    """The "Sweeps" block, with its scenario path pointed at examples/: a grid of 5 x 2
    runs; for each current-loop design the penetration falls as the wall stiffens (a
    spring pushed by the same hand gives way less when stiffer)."""
    import pandas as pd

    text = (ROOT / "README.md").read_text().split("## Sweeps", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    block = block.replace('scenario = "wall.toml"',
                          f'scenario = "{(ROOT / "examples/wall.toml").as_posix()}"')
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(block)
    out = tmp_path / "sweep.csv"
    subprocess.run([sys.executable, "-m", "hapticlab.cli", "sweep", str(sweep), "--out",
                    str(out), "--quiet"], cwd=ROOT, check=True, capture_output=True)
    table = pd.read_csv(out)
    assert len(table) == 10
    stiffness = np.geomspace(1e4, 1e6, 5)
    for omega in (300.0, 600.0):
        rows = table[table["controller.omega1"] == omega].sort_values(
            "environment.objects[0].stiffness")
        np.testing.assert_allclose(rows["environment.objects[0].stiffness"], stiffness)
        assert np.all(np.diff(rows["max_penetration_m"].to_numpy()) < 0)
