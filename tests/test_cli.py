"""The command line, run as a user runs it: a real process, stdout and stderr apart (every
example's simulate in this process, its document the subject)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_support import in_process
from scipy.io import loadmat

ROOT = Path(__file__).resolve().parent.parent
# scenario files; the sweep files (sweep_*.toml) run in tests/test_sweep_cli.py
# the n-joint examples have their own summary and no plot yet (tests/test_phantom_plane.py)
EXAMPLES = sorted(p for p in (ROOT / "examples").glob("*.toml") if not p.stem.startswith("sweep_")
                  and p.stem not in ("phantom_plane", "five_bar_plane", "falcon_plane"))


def run(*args, check=True):
    proc = subprocess.run([sys.executable, "-m", "hapticlab.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


@pytest.mark.parametrize("example", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_examples_simulate_and_write_their_files(example, tmp_path, capsys, monkeypatch):
    """``hapticlab simulate`` of every example, in this process (``main()``: the
    command's document is the subject; the process is, in the next test's own run)."""
    csv, mat, png = tmp_path / "r.csv", tmp_path / "r.mat", tmp_path / "r.png"
    proc = in_process(capsys, monkeypatch, "simulate", example, "--json", "--csv", csv,
                      "--mat", mat, "--plot", png)
    summary = json.loads(proc.stdout)  # stdout is one JSON object and nothing else
    for key in ("duration_s", "samples", "max_penetration_m", "max_hand_force_N",
                "max_current_A", "saturated_fraction", "stable"):
        assert key in summary
    # wall.toml chatters against the wall (its comment says why); the others hold
    assert summary["stable"] is (example.stem != "wall")
    header = csv.read_text().splitlines()[0].split(",")
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == (summary["samples"], len(header))
    m = loadmat(mat)
    np.testing.assert_allclose(m["position_m"].ravel(), data[:, header.index("position_m")])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_wall_example_penetration_is_reported_from_the_positions(tmp_path):
    csv = tmp_path / "w.csv"
    summary = json.loads(run("simulate", ROOT / "examples/wall.toml", "--json",
                             "--csv", csv).stdout)
    data = np.genfromtxt(csv, delimiter=",", names=True)
    x = data["position_m"]
    independent = max(np.max(x - 0.025), np.max(-0.025 - x), 0.0)
    assert summary["max_penetration_m"] == pytest.approx(independent, rel=1e-12)
    assert summary["max_penetration_m"] > 0  # the hand does reach the wall


def test_presets_json_has_the_thesis_values():
    presets = {p["name"]: p for p in json.loads(run("presets", "--json").stdout)["presets"]}
    kth = {p["name"]: p["value"] for p in presets["kth-ballscrew"]["parameters"]}
    listing = {"pitch": 0.009, "torque_constant": 52.5e-3, "back_emf_constant": 0.0524,
               "motor_damping": 0.03, "max_current": 20.3, "rotor_inertia": 7.2e-6,
               "coupling_inertia": 7.2e-6, "screw_inertia": 800e-6, "moving_mass": 0.511,
               "resistance": 2.07, "inductance": 0.620e-3, "coulomb_friction": 0.005,
               "supply_voltage": 15.4, "current_filter_cutoff": 37.0,
               "force_filter_cutoff": 10.0, "sample_period": 1e-3}
    for name, value in listing.items():
        assert kth[name] == value, name
    P = 0.009 / (2 * np.pi)
    jtot = 0.511 * P**2 + 800e-6 + 7.2e-6 + 7.2e-6  # the listing's Jtot
    derived = presets["kth-ballscrew"]["derived"]
    assert derived["reflected_mass_kg"] == pytest.approx(jtot / P**2, rel=1e-12)
    assert len(presets) >= 3


def test_design_current_loop_json():
    out = json.loads(run("design", "current-loop", "--omega1", "300", "--omega2", "250",
                         "--period", "0.001", "--json").stdout)
    R, L = 2.07, 0.620e-3  # thesis listing; s1, s0 as its Maple session solves them
    assert out["s1"] == pytest.approx(L * 550 - R, rel=1e-12)
    assert out["s0"] == pytest.approx(L * 300 * 250, rel=1e-12)
    assert out["t0"] == pytest.approx(L * 250, rel=1e-12)
    assert sorted(p[0] for p in out["closed_loop_poles"]) == pytest.approx([-300, -250])
    assert "discrete_loop_poles_with_current_filter" in out
    out = json.loads(run("design", "current-loop", "--omega1", "3000", "--omega2", "2000",
                         "--zeta", "0.5", "--filtered", "--json").stdout)
    assert out["r0"] == pytest.approx(3000 + 2 * 0.5 * 2000 - R / L, rel=1e-12)


@pytest.mark.parametrize("args,needle", [
    (("design", "current-loop", "--omega1", "-3", "--omega2", "250"), "omega1 = -3.0"),
    (("design", "current-loop", "--omega1", "3", "--omega2", "2", "--device", "nope"),
     "--device = 'nope'"),
    (("design", "current-loop", "--omega1", "300", "--omega2", "250", "--filtered"), "r0 ="),
    (("simulate", "no-such-file.toml"), "cannot read scenario"),
])
def test_bad_input_is_a_message_not_a_traceback(args, needle, capsys, monkeypatch):
    """The first in a real process (its stderr alone, its exit status); the others are
    the same words of the same entry point, in this process (tests/cli_support.py)."""
    if args[:4] == ("design", "current-loop", "--omega1", "-3"):
        proc = run(*args, check=False)
    else:
        proc = in_process(capsys, monkeypatch, *args, check=False)
    assert proc.returncode == 2
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
