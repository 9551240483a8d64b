"""tune --plot: the Pareto front drawn is the JSON's pareto table."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import run_tune

from hapticlab.errors import HapticlabError
from hapticlab.plots.tune_plot import tune_figure

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "tune_current_loop.toml"


def _line(fig, gid):
    return next(line for line in fig.axes[0].get_lines() if line.get_gid() == gid)


def test_plot_draws_the_json_pareto_table(tmp_path, capsys):
    png = tmp_path / "front.png"
    code, out = run_tune([str(EXAMPLE), "--objective", "stiffness=1,free-space-force=-1",
                         "--budget", "4", "--plot", str(png), "--json"], capsys)
    data = json.loads(out)
    assert code == 0 and png.stat().st_size > 0 and data["plot"] == str(png)
    fig = tune_figure(data)
    front = _line(fig, "pareto-front")
    table = np.array([[p["free_space_force_rms_N"], p["stiffness_N_per_m"]]
                      for p in data["pareto"]])
    assert np.asarray(front.get_xydata()) == pytest.approx(table, rel=1e-12)
    # the front is the undominated feasible trials: none of them is both stiffer and freer
    feasible = [t for t in data["trials"] if t["feasible"]]
    for f, k in table:
        assert not any(t["stiffness_N_per_m"] > k and t["free_space_force_rms_N"] < f
                       for t in feasible)
    assert len(_line(fig, "feasible-trials").get_xdata()) == len(feasible)
    for gid, which in (("tuned", "tuned"), ("defaults", "default")):
        x, y = _line(fig, gid).get_xydata()[0]
        m = data["metrics"][which]
        assert (x, y) == pytest.approx((m["free_space_force"], m["stiffness"]), rel=1e-12)


def test_a_plot_that_cannot_be_written_is_refused_before_the_trials(tmp_path, capsys):
    with pytest.raises(HapticlabError) as err:
        run_tune([str(EXAMPLE), "--objective", "stiffness", "--plot", str(tmp_path / "f.xyz")],
                capsys)
    assert "--plot" in str(err.value) and "\n" not in str(err.value)
