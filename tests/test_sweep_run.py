"""Running sweeps: the stability edge, the metrics against the single-run engine's, the
streamed table."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hapticlab.analysis.metrics import summarize
from hapticlab.analysis.stability import stable_max_stiffness
from hapticlab.errors import HapticlabError
from hapticlab.scenario import scenario_from_dict
from hapticlab.sweep import run_sweep, sweep_from_dict

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
STIFFNESS = "environment.objects[0].stiffness"


def mass_damper(axes, **top):
    """examples/sweep_wall_stiffness.toml: the thesis preset overridden into a 1 kg,
    1 N*s/m mass and damper with an ideal force drive, pushed by 1 N into a wall."""
    data = tomllib.loads((EXAMPLES / "sweep_wall_stiffness.toml").read_text())
    data.update(axes=axes, **top)
    return sweep_from_dict(data, base_dir=EXAMPLES)


def test_the_stable_edge_is_the_exact_bound_within_a_grid_step():
    """A linear grid from 0.5 to 1.5 times the exact bound (the ZOH-sampled loop's poles),
    step 1/33 of it: by Z-width's growth test, the last stable wall and the first unstable
    one bracket the bound.
    The bound is also Colgate and Schenkel's b > K T / 2 (J. Robotic Systems 14(1),
    1997) at its low-frequency limit, 2 b / T = 2000 N/m, to 0.1%."""
    exact = stable_max_stiffness(1.0, 1.0, 1e-3).value
    assert exact == pytest.approx(2.0 * 1.0 / 1e-3, rel=1e-3)
    table = run_sweep(mass_damper({STIFFNESS: {"from": 0.5 * exact, "to": 1.5 * exact,
                                               "count": 34}}), chunk_size=8)
    k = table[STIFFNESS].to_numpy()
    stable = table["zwidth_stable"].to_numpy()
    np.testing.assert_allclose(k, np.linspace(0.5 * exact, 1.5 * exact, 34))
    edge = int(np.argmin(stable))  # the first unstable wall
    assert stable[:edge].all() and not stable[edge:].any()
    assert k[edge - 1] <= exact < k[edge]
    assert k[edge] - k[edge - 1] == pytest.approx(exact / 33)


def test_metrics_equal_the_single_run_engines_summary():
    """The thesis device against two walls pushed by a held hand, three wall stiffnesses
    at two periods (two batch groups): each run's penetration and saturated share equal
    summarize() of the single-run engine, and max, rms and final of position_m equal
    numpy's on its positions."""
    data = tomllib.loads((EXAMPLES / "wall.toml").read_text())
    data["operator"]["motion"] = {"type": "hold", "level": 0.03}
    data["simulation"] = {"duration": 0.3}
    metrics = ["zwidth_stable", "max_penetration_m", "saturated_fraction", "max(position_m)",
               "rms(position_m)", "final(position_m)"]
    spec = sweep_from_dict({**data, "metrics": metrics,
                            "axes": {"simulation.period": [1e-3, 5e-4],
                                     STIFFNESS: [1e4, 1e5, 1e6]}}, base_dir=EXAMPLES)
    table = run_sweep(spec, chunk_size=2)
    assert list(table.columns) == ["simulation.period", STIFFNESS, *metrics]
    assert list(table.index) == list(range(6))
    for (values, scenario_data), (_, row) in zip(spec.runs(), table.iterrows(), strict=True):
        assert (row["simulation.period"], row[STIFFNESS]) == values
        result = scenario_from_dict(scenario_data, EXAMPLES).run()
        summary = summarize(result)
        x = result["position_m"]
        assert row["max_penetration_m"] == pytest.approx(summary["max_penetration_m"],
                                                         rel=1e-12, abs=1e-15)
        assert row["saturated_fraction"] == pytest.approx(summary["saturated_fraction"])
        assert row["max(position_m)"] == pytest.approx(np.max(np.abs(x)), rel=1e-12)
        assert row["rms(position_m)"] == pytest.approx(np.sqrt(np.mean(x**2)), rel=1e-12)
        assert row["final(position_m)"] == pytest.approx(x[-1], rel=1e-12)


def test_chunk_size_changes_nothing_but_the_chunks():
    spec = mass_damper({STIFFNESS: [500.0, 1500.0, 2500.0, 3500.0],
                        "simulation.duration": [2.0, 3.0]})
    one = run_sweep(spec, chunk_size=1)
    many = run_sweep(spec, chunk_size=100)
    pd.testing.assert_frame_equal(one, many)


@pytest.mark.parametrize("name", ["t.parquet", "t.csv"])
def test_the_table_is_written_chunk_by_chunk_and_reads_back(tmp_path, name):
    spec = mass_damper({STIFFNESS: [500.0, 1500.0, 2500.0]})
    calls = []
    table = run_sweep(spec, chunk_size=2, out=tmp_path / name,
                      progress=lambda done, total, label: calls.append((done, total)))
    assert calls == [(2, 3), (3, 3)]
    back = pd.read_parquet(tmp_path / name) if name.endswith("parquet") else \
        pd.read_csv(tmp_path / name, index_col="run")
    pd.testing.assert_frame_equal(back, table, check_dtype=False)


def test_an_interrupted_sweep_keeps_the_chunks_already_written(tmp_path):
    spec = mass_damper({STIFFNESS: [500.0, 1000.0, 1500.0, 2500.0, 3000.0]})

    def stop(done, total, label):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, chunk_size=2, out=tmp_path / "t.parquet", progress=stop)
    kept = pd.read_parquet(tmp_path / "t.parquet")
    assert list(kept[STIFFNESS]) == [500.0, 1000.0]


def test_zwidth_stable_is_refused_under_a_moving_hand():
    spec = sweep_from_dict({"scenario": str(EXAMPLES / "wall.toml"), "metrics": ["zwidth_stable"],
                            "axes": {"controller.omega1": [300.0]}})
    with pytest.raises(HapticlabError, match="metric zwidth_stable is not allowed for a moving "
                       "operator"):
        run_sweep(spec)


def test_compares_verdict_is_stricter_than_the_linear_bound():
    """Below the exact bound the mass-damper's wall still rings for the whole run: with
    no damping, b - K T / 2 (Colgate and Schenkel 1997) is under 5% of b at 1900 N/m, so
    its oscillation decays by e^(-(b - K T / 2) t / (2 m)) = 0.6 over 20 s. compare's
    verdict calls a swing that does not die out within the run unstable (its rule (c)),
    where Z-width's growth test calls it stable: both are reported, under two names."""
    table = run_sweep(mass_damper({STIFFNESS: [1900.0]}, metrics=["zwidth_stable", "stable"]))
    assert bool(table["zwidth_stable"].iloc[0]) and not bool(table["stable"].iloc[0])
    assert "oscillates faster than it is driven" in table["warnings"].iloc[0]


def test_a_run_whose_values_clash_names_the_run_and_its_values():
    """Each value alone is valid with the base (end stops at -0.05 and 0.05 m); together
    0.01 and 0.02 put the upper stop below the lower one."""
    spec = mass_damper({"device.upper_end_stop": [0.1, 0.01],
                        "device.lower_end_stop": [-0.1, 0.02]})
    with pytest.raises(HapticlabError, match=r"run 3 \(device.upper_end_stop = 0.01, "
                       r"device.lower_end_stop = 0.02\): .*upper_end_stop = 0.01 is not "
                       "allowed"):
        run_sweep(spec)


def test_bad_chunk_size_and_output_name(tmp_path):
    spec = mass_damper({STIFFNESS: [500.0]})
    with pytest.raises(HapticlabError, match="chunk_size = 0 is not allowed"):
        run_sweep(spec, chunk_size=0)
    with pytest.raises(HapticlabError, match="must end in .parquet, .pq, .csv"):
        run_sweep(spec, out=tmp_path / "t.xlsx")


def test_the_edge_follows_the_exact_bound_as_the_wall_gains_damping():
    """Over wall stiffness and damping: for each wall damping B, the last wall passing
    Z-width's growth test and the first failing it bracket the exact bound of the sampled
    loop with that B (stable_max_stiffness, from the loop's poles)."""
    dampings = [0.0, 0.3, 0.6]
    table = run_sweep(mass_damper({STIFFNESS: {"from": 1000.0, "to": 6000.0, "count": 61,
                                               "scale": "log"},
                                   "environment.objects[0].damping": dampings},
                                  metrics=["zwidth_stable"]))
    for b in dampings:
        rows = table[table["environment.objects[0].damping"] == b]
        k, ok = rows[STIFFNESS].to_numpy(), rows["zwidth_stable"].to_numpy()
        edge = int(np.argmin(ok))
        assert ok[:edge].all() and not ok[edge:].any(), b
        exact = stable_max_stiffness(1.0, 1.0, 1e-3, virtual_damping=b).value
        assert k[edge - 1] <= exact < k[edge], (b, k[edge - 1], exact, k[edge])
