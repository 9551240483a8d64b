"""The batch engine equals the single-run engine; the Z-width map meets the exact boundary."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hapticlab.analysis.stability import reduced_device, stable_max_stiffness
from hapticlab.analysis.zwidth import zwidth
from hapticlab.cli import main
from hapticlab.controllers import CurrentLoopImpedance, CurrentLoopParams
from hapticlab.device import get_preset
from hapticlab.engine import Simulation, simulate
from hapticlab.engine.batch import simulate_batch
from hapticlab.environment import Environment, Wall
from hapticlab.errors import HapticlabError
from hapticlab.operator import ForceOperator
from hapticlab.signals import Hold


def test_batch_runs_equal_single_runs():
    """A second implementation of the driving loop (prange over runs, per-run arrays)
    must give the single engine's positions bit for bit."""
    device = get_preset("kth-ballscrew")
    op, sim = ForceOperator(Hold(50.0)), Simulation(duration=0.5)
    ctrls = [CurrentLoopImpedance(CurrentLoopParams(), device,
                                  Environment((Wall(0.0, 1.0, k),)), 1e-3)
             for k in (1e4, 1e5, 1e6, 1e7)]
    starts = [0.0, 1e-4, 2e-4, 3e-4]
    batch = simulate_batch(ctrls, op, sim, initial_positions=starts)
    for r, ctrl in enumerate(ctrls):
        single = simulate(device, ctrl, op, Simulation(duration=0.5,
                                                       initial_position=starts[r]))
        np.testing.assert_array_equal(batch.position_m[r], single["position_m"])
        sat = np.mean(np.maximum(single["saturated"], single["current_limited"]))
        assert batch.saturated_fraction[r] == pytest.approx(sat)


def test_batch_refuses_mixed_architectures():
    from hapticlab.controllers import OpenLoopImpedance, OpenLoopImpedanceParams

    device = get_preset("kth-ballscrew")
    env = Environment((Wall(0.0, 1.0, 1e5),))
    mixed = [CurrentLoopImpedance(CurrentLoopParams(), device, env, 1e-3),
             OpenLoopImpedance(OpenLoopImpedanceParams(), device, env, 1e-3)]
    with pytest.raises(HapticlabError, match="one architecture"):
        simulate_batch(mixed, ForceOperator(), Simulation(duration=0.1))


@pytest.fixture(scope="module")
def reduced_map():
    return zwidth(reduced_device(1.0, 1.0, 1e-3), "open-loop-impedance", n_stiffness=40,
                  n_damping=12)


@pytest.mark.parametrize("row", [0, 6])
def test_zwidth_boundary_meets_the_exact_linear_boundary(reduced_map, row):
    """On a device that is only a mass and a damper (1 kg, 1 N*s/m) with an ideal force
    drive, the simulated boundary lies within one grid step (x1.19) below the exact
    boundary of the sampled linear loop, at B = 0 and at a B > 0."""
    point = reduced_map["boundary"][row]
    exact = stable_max_stiffness(1.0, 1.0, 1e-3, point["virtual_damping_Ns_per_m"]).value
    assert point["max_stiffness"].exact
    assert exact / 1.2 <= point["max_stiffness"].value <= exact * 1.001


def test_zwidth_says_which_points_lie_beyond_its_grid():
    """Where the exact bound (about 2 (b + B) / T) lies above the grid's top (50 times
    the B = 0 bound), the point is "at least" the top, not a value, and the area is a
    lower bound; nothing is written as if it were measured."""
    zmap = zwidth(reduced_device(1.0, 1.0, 1e-3), "open-loop-impedance", n_stiffness=20,
                  n_damping=3, damping_range=(0.0, 80.0))
    grid_top = zmap["stiffness_grid"][-1]
    beyond = [p for p in zmap["boundary"]
              if stable_max_stiffness(1.0, 1.0, 1e-3, p["virtual_damping_Ns_per_m"]).value
              > 1.2 * grid_top]
    assert beyond
    for p in beyond:
        assert p["max_stiffness"].relation == ">="
        assert p["max_stiffness"].value == grid_top
    assert zmap["area"].relation == ">="
    assert any("outside the stiffness grid" in w for w in zmap["warnings"])


def test_zwidth_maps_negative_virtual_damping():
    """B from -1.5 to 0 on the 1 kg, 1 N*s/m device: where b + B < 0 nothing is stable
    (the free mass itself grows, exp(-(b + B) T / m) > 1), which the map says as
    "below the grid"; between, it meets the exact boundary within a grid step."""
    z = zwidth(reduced_device(1.0, 1.0, 1e-3), "open-loop-impedance", n_stiffness=30,
               n_damping=4, damping_range=(-1.5, 0.0))
    first, *_, last = z["boundary"]
    assert first["virtual_damping_Ns_per_m"] == -1.5
    assert first["max_stiffness"].relation == "<"
    assert first["stable_max_stiffness"].relation == "<"
    exact = stable_max_stiffness(1.0, 1.0, 1e-3, -0.5).value
    mid = z["boundary"][2]
    assert mid["virtual_damping_Ns_per_m"] == pytest.approx(-0.5)
    assert exact / 1.35 <= mid["max_stiffness"].value <= exact * 1.001


def test_zwidth_run_length_follows_the_period():
    """At T = 0.5 s a run covers at least 20 oscillations of the softest wall of the
    grid, 2 pi sqrt(m / K_min) each, not a fixed 2 s (4 samples)."""
    device = reduced_device(1.0, 1.0, 0.5)
    z = zwidth(device, "open-loop-impedance", n_stiffness=8, n_damping=2)
    k_min = z["stiffness_grid"][0]
    assert z["duration_s"] >= 20 * 2 * np.pi * np.sqrt(1.0 / k_min)


def test_zwidth_cli(tmp_path, capsys):
    png = tmp_path / "z.png"
    assert main(["zwidth", "--plot", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["boundary"] and out["area"]["value"] > 0
    assert {"value", "relation", "unit", "note"} <= set(out["boundary"][0]["max_stiffness"])
    assert isinstance(out["warnings"], list)
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert main(["zwidth", "--device", "rice-haptic-paddle", "--architecture",
                 "force-feedforward-impedance"]) == 2
    assert "needs a force sensor" in capsys.readouterr().err
    assert main(["zwidth", "--architecture", "voltage-profile"]) == 2
    assert "renders no wall" in capsys.readouterr().err
    assert main(["zwidth", "--architecture", ","]) == 2
    assert "--architecture" in capsys.readouterr().err


def test_a_map_with_nothing_stable_moves_down_once_and_says_so():
    """B from -3 to -2 N*s/m on the 1 kg, 1 N*s/m device: b + B < 0, so no wall is stable
    at any stiffness (the free mass grows as exp(-(b + B) t / m)). The map moves its grid
    three decades down once, says so, and still reports every point as below the grid."""
    z = zwidth(reduced_device(1.0, 1.0, 1e-3), "open-loop-impedance", n_stiffness=4,
               n_damping=2, damping_range=(-3.0, -2.0))
    assert any("three decades lower" in w for w in z["warnings"])
    assert all(p["max_stiffness"].relation == "<" for p in z["boundary"])
    exact = stable_max_stiffness(1.0, 1.0, 1e-3).value
    assert z["stiffness_grid"][0] == pytest.approx(0.05 * exact * 1e-3, rel=1e-9)
