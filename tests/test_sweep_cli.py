"""hapticlab sweep: the example finds the exact stability edge; bad input is one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hapticlab.analysis.stability import stable_max_stiffness
from hapticlab.cli import main

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "sweep_wall_stiffness.toml"
STIFFNESS = "environment.objects[0].stiffness"


def test_the_example_finds_the_exact_edge_within_its_grid_step(tmp_path, capsys):
    """examples/sweep_wall_stiffness.toml: walls from 150 to 15,000 N/m (41, log-spaced)
    on a 1 kg, 1 N*s/m mass and damper at 1 kHz. The last stable wall and the first
    unstable one bracket the exact bound of the sampled loop (its poles)."""
    out = tmp_path / "edge.parquet"
    assert main(["sweep", str(EXAMPLE), "--out", str(out), "--json", "--quiet"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert captured.err == ""
    assert set(summary) == {"runs", "seconds", "runs_per_s", "out", "warnings"}
    assert summary["runs"] == 41 and summary["out"] == str(out)
    assert summary["runs_per_s"] == pytest.approx(41 / summary["seconds"])
    table = pd.read_parquet(out)
    assert list(table.columns) == [STIFFNESS, "zwidth_stable", "max_penetration_m",
                                   "max(position_m)", "saturated_fraction"]
    k, stable = table[STIFFNESS].to_numpy(), table["zwidth_stable"].to_numpy()
    np.testing.assert_allclose(k, np.geomspace(150.0, 15000.0, 41))
    edge = int(np.argmin(stable))
    assert stable[:edge].all() and not stable[edge:].any()
    exact = stable_max_stiffness(1.0, 1.0, 1e-3).value
    assert k[edge - 1] <= exact < k[edge]
    assert summary["warnings"] == [f"{41 - edge} of 41 runs fail Z-width's growth test (column "
                                   "zwidth_stable): their other figures describe that growth, "
                                   "not the architecture"]


def test_text_output_is_the_table_and_a_summary_line(capsys):
    assert main(["sweep", str(EXAMPLE), "--quiet", "--chunk-size", "7"]) == 0
    out = capsys.readouterr().out
    assert STIFFNESS in out and "max(position_m)" in out
    assert "41 runs in" in out


def bad_sweep(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(f'scenario = "{EXAMPLE.parent / "wall.toml"}"\n' + text)
    return str(path)


@pytest.mark.parametrize("text, extra, words", [
    ('[axes]\n"controller.omega1" = []\n', [], "axes.controller.omega1 = [] is empty"),
    ('[axes]\n"controller.omegaX" = [1.0]\n', [], "unknown field(s) omegaX"),
    ('[axes]\n"controller.omega1" = [-1.0]\n', [], "controller.omega1 = -1.0 is not allowed"),
    ('[axes]\n"controller.omega1" = { from = 1.0, to = 2.0, count = 2, scale = "exp" }\n', [],
     "axes.controller.omega1.scale = 'exp' is not allowed"),
    ('metrics = ["zwidth_stable"]\n[axes]\n"controller.omega1" = [300.0]\n', [],
     "metric zwidth_stable is not allowed for a moving operator"),
    ('[axes]\n"controller.omega1" = [300.0]\n', ["--out", "t.xlsx"],
     "must end in .parquet, .pq, .csv"),
    ('[axes]\n"controller.omega1" = [300.0]\n', ["--chunk-size", "0"],
     "--chunk-size = 0 is not allowed"),
    ('[axes\n', [], "not valid TOML"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, text, extra, words):
    extra = [str(tmp_path / e) if e.endswith(".xlsx") else e for e in extra]
    assert main(["sweep", bad_sweep(tmp_path, text), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("hapticlab: error: ")
    assert words in err


def test_a_missing_sweep_file_exits_2(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "none.toml")]) == 2
    assert "cannot read sweep" in capsys.readouterr().err


def test_ctrl_c_says_how_many_runs_were_kept_and_exits_130(tmp_path, capsys, monkeypatch):
    import hapticlab.sweep.run as sweep_run

    def interrupted(spec, chunk_size, out, progress, **target):
        progress(7, spec.n_runs, "chunk 1")
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_run, "run_sweep", interrupted)
    out = tmp_path / "t.csv"
    assert main(["sweep", str(EXAMPLE), "--out", str(out), "--quiet"]) == 130
    err = capsys.readouterr().err
    assert err == (f"hapticlab: sweep interrupted after 7 of 41 runs; the 7 runs of the chunks "
                   f"finished are in {str(out)!r}\n")


def test_plot_is_written_and_named_in_the_text_and_json_output(tmp_path, capsys):
    """--plot beside --out: the text summary line names the plot; --json gains "plot"."""
    png = tmp_path / "edge.png"
    assert main(["sweep", str(EXAMPLE), "--quiet", "--plot", str(png)]) == 0
    assert f"; wrote plot {png}" in capsys.readouterr().out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    png.unlink()
    assert main(["sweep", str(EXAMPLE), "--quiet", "--json", "--plot", str(png),
                 "--plot-metric", "max_penetration_m"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary) == {"runs", "seconds", "runs_per_s", "out", "plot", "warnings"}
    assert summary["plot"] == str(png) and png.stat().st_size > 5000
