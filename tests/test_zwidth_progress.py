"""zwidth() reports its progress one value of B at a time, and the map it builds from those
separate batches is still the map the exact bound predicts."""

from __future__ import annotations

from hapticlab.analysis.stability import reduced_device, stable_max_stiffness
from hapticlab.analysis.zwidth import zwidth


def test_progress_per_B_and_the_boundary_one_grid_step_under_the_exact_bound():
    """The 1 kg, 1 N*s/m mass under an ideal force drive at T = 1 ms: for each B the
    largest stable wall of the grid is the last grid stiffness below the exact bound of the
    ZOH-sampled loop (its poles, stability.stable_max_stiffness: about 2 b / T = 2000 N/m at
    B = 0, Colgate and Schenkel 1997). A batch run with another row's B moves these points
    (checked: every batch at the first B fails here)."""
    calls = []
    m, b, period = 1.0, 1.0, 1e-3
    z = zwidth(reduced_device(m, b, period), "open-loop-impedance", n_stiffness=16,
               n_damping=3, progress=lambda done, total, label: calls.append(
                   (done, total, label)))
    damping = z["damping_grid"]
    assert [(d, t) for d, t, _ in calls] == [(1, 3), (2, 3), (3, 3)]
    assert [label for _, _, label in calls] == [f"B = {B:.3g} N*s/m" for B in damping]
    grid = z["stiffness_grid"]
    step = grid[1] / grid[0]
    for point, B in zip(z["boundary"], damping, strict=True):
        exact = stable_max_stiffness(m, b, period, B).value
        found = point["max_stiffness"]
        assert found.relation == "="
        assert found.value < exact < found.value * step * (1 + 1e-9), (B, found, exact)
    # 2 b / T to first order in b T / m (the exact root lies 0.02% above it here)
    assert abs(stable_max_stiffness(m, b, period).value / (2 * b / period) - 1) < 1e-3


def test_a_map_moved_down_reports_its_rows_again_labelled():
    """b + B < 0: nothing is stable, the map moves three decades down once (see
    test_batch_zwidth) and its second pass reports from 1 again, labelled so."""
    calls = []
    zwidth(reduced_device(1.0, 1.0, 1e-3), "open-loop-impedance", n_stiffness=4, n_damping=2,
           damping_range=(-3.0, -2.0), progress=lambda *a: calls.append(a))
    assert [(d, t) for d, t, _ in calls] == [(1, 2), (2, 2), (1, 2), (2, 2)]
    assert all(label.startswith("three decades lower, B = ") for _, _, label in calls[2:])


def test_zwidth_json_carries_the_grid_its_boundary_was_found_on():
    """Every boundary point found on the grid (relation "=") is a stiffness of the grid
    the JSON gives, and every B of the boundary is one of its damping values."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "hapticlab.cli", "zwidth", "--json", "--quiet"],
                         capture_output=True, text=True, check=True)
    doc = json.loads(out.stdout)
    grid_k, grid_b = doc["stiffness_grid"], doc["damping_grid"]
    assert len(grid_k) > 1 and grid_k == sorted(grid_k)
    found = [p for p in doc["boundary"] if p["max_stiffness"]["relation"] == "="]
    assert found
    for point in found:
        assert min(abs(point["max_stiffness"]["value"] - k) / k for k in grid_k) < 1e-12
    assert {p["virtual_damping_Ns_per_m"] for p in doc["boundary"]} <= set(grid_b)
