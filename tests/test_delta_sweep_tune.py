"""``hapticlab sweep`` and ``hapticlab tune`` on the Falcon (examples/falcon_plane.toml,
0.3 s: the TCP is at rest on the plane from 0.25 s at every stiffness used here).

Each number asserted comes from elsewhere:

* a sweep row against a single run of the same point (the scenario file with that
  stiffness, ``scenario.run()``, what ``hapticlab simulate`` runs), its figures read off
  that run's signals by the definitions of :mod:`hapticlab.sweep.ndof_metrics` written
  out here (the plane's penetration ``max(0, p - n . x)``, ``n = +y``; the settled window
  the last quarter of the ticks);
* tune's best point re-simulated gives the figure and the objective it reported;
* each settled depth against ``F/k`` of the 1 N push, within the bound that
  tests/test_phantom_plane.py derives (the encoders' resolution along ``n``, the joints'
  static friction, the gravity compensation's one-count error), as
  tests/test_delta_preset.py checks the example.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_phantom_plane import settled_bound_and_residual

from hapticlab.cli import main
from hapticlab.scenario import scenario_from_dict

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "falcon_plane.toml"
STIFFNESS = "environment.objects.0.stiffness"
DURATION = 0.3
PUSH_N = 1.0


def falcon_text() -> str:
    text = EXAMPLE.read_text()
    assert "duration = 2.0" in text and "force = [0.0, -1.0, 0.0]" in text
    return text.replace("duration = 2.0", f"duration = {DURATION}")


def single_run(stiffness: float):
    """The example at ``stiffness`` (N/m) over :data:`DURATION`, run alone."""
    data = tomllib.loads(falcon_text())
    data["environment"]["objects"][0]["stiffness"] = stiffness
    scenario = scenario_from_dict(data)
    assert scenario.planes[0].stiffness == stiffness
    return scenario, scenario.run()


def depths(scenario, result) -> np.ndarray:
    """The plane's penetration at each tick, ``max(0, p - y)`` (its normal is +y)."""
    plane = scenario.planes[0]
    assert tuple(plane.normal) == (0.0, 1.0, 0.0)
    return np.maximum(0.0, plane.position - result["tcp_position_m.y"])


def settled_depth(scenario, result) -> float:
    d = depths(scenario, result)
    return float(np.mean(d[-max(len(d) // 4, 1):]))


def check_f_over_k(scenario, result, depth: float) -> None:
    """At rest, ``depth`` within the statics' bound of ``F/k``."""
    bound, _residual, _static, qd = settled_bound_and_residual(scenario, result)
    assert np.all(qd == 0.0)  # stuck in the joints' friction band: at rest
    k = scenario.planes[0].stiffness
    assert bound < 0.25 * PUSH_N / k  # a bound that tells
    assert abs(depth - PUSH_N / k) <= bound


def test_a_falcon_sweep_row_is_its_single_run(tmp_path):
    metrics = ["max_penetration_m", "settled_penetration_m", "static_penetration_m",
               "max_current_A", "saturated_fraction", "final(tcp_position_m.y)"]
    head = (f"metrics = {json.dumps(metrics)}\n\n[axes]\n"
            f'"{STIFFNESS}" = [400.0, 1000.0]\n\n')
    path = tmp_path / "sweep_falcon.toml"
    path.write_text(head + falcon_text())
    out = tmp_path / "table.parquet"
    assert main(["sweep", str(path), "--out", str(out), "--json", "--quiet"]) == 0
    table = pd.read_parquet(out)
    assert list(table[STIFFNESS]) == [400.0, 1000.0]
    for _, row in table.iterrows():
        scenario, single = single_run(row[STIFFNESS])
        y = single["tcp_position_m.y"]
        assert row["final(tcp_position_m.y)"] == y[-1]  # the batch is the single run
        assert row["max_penetration_m"] == pytest.approx(np.max(depths(scenario, single)),
                                                         rel=1e-14)
        settled = settled_depth(scenario, single)
        assert row["settled_penetration_m"] == pytest.approx(settled, rel=1e-12)
        for j in range(3):
            assert row[f"joint.{j}.max_current_A"] == np.max(
                np.abs(single[f"joint.{j}.current_A"]))
            # the share of ticks at a drive's limit (the fall onto the plane's impact)
            limited = np.mean((single[f"joint.{j}.saturated"] > 0)
                              | (single[f"joint.{j}.current_limited"] > 0))
            assert row[f"joint.{j}.saturated_fraction"] == pytest.approx(limited, rel=1e-12)
            # and its row says so, joint by joint
            assert (f"joint {j} was saturated" in row["warnings"]) == (limited > 0.0)
        # the hand pushes 1 N at rest (no spring along y, its damper still)
        assert row["static_penetration_m"] == pytest.approx(PUSH_N / row[STIFFNESS],
                                                            rel=1e-12)
        check_f_over_k(scenario, single, settled)


def test_a_falcon_tune_reports_what_its_best_point_gives(tmp_path, capsys):
    path = tmp_path / "falcon.toml"
    path.write_text(falcon_text())
    target = 0.0012  # m: k* = F / D = 833 N/m
    code = main(["tune", str(path), "--parameter", f"{STIFFNESS}=400:1500:log",
                 "--objective", f"settled-penetration={target}", "--budget", "3",
                 "--batch", "3", "--json", "--quiet"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["device"] == "novint-falcon" and out["dof"] == 3
    assert out["runs"] == 3 and out["feasible_trials"] == 3
    k_t = out["parameters"][STIFFNESS]
    assert 400.0 <= k_t <= 1500.0
    tuned = out["objective"]["tuned"]
    assert tuned == min(t["objective"] for t in out["trials"])  # the best trial
    scenario, single = single_run(k_t)
    settled = settled_depth(scenario, single)
    assert out["metrics"]["tuned"]["settled_penetration_m"] == pytest.approx(settled,
                                                                           rel=1e-12)
    assert tuned == pytest.approx(abs(settled - target), rel=1e-9)
    check_f_over_k(scenario, single, settled)
    # the base scenario's 500 N/m, reported beside
    assert out["defaults"][STIFFNESS] == 500.0
    base, base_run = single_run(500.0)
    assert out["objective"]["default"] == pytest.approx(
        abs(settled_depth(base, base_run) - target), rel=1e-9)
