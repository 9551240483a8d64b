"""A sweep on Dask: the same rows as the local sweep, bit for bit; bad targets exit 2."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pandas as pd
import pytest

from hapticlab.cli import main
from hapticlab.sweep import run_sweep, sweep_from_dict
from hapticlab.sweep.spec import SweepError

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def small_sweep():
    """examples/sweep_wall_stiffness.toml over 1 s: 24 walls either side of the 2000 N/m
    bound and two dampings, 48 runs, chunks of 5 (so the chunks cut across groups)."""
    data = tomllib.loads((EXAMPLES / "sweep_wall_stiffness.toml").read_text())
    data["simulation"]["duration"] = 1.0
    data["axes"] = {"environment.objects[0].stiffness": {"from": 500.0, "to": 4000.0,
                                                         "count": 24},
                    "environment.objects[0].damping": [0.0, 0.4]}
    return sweep_from_dict(data, base_dir=EXAMPLES)


def test_a_two_worker_cluster_gives_the_local_rows_exactly(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = small_sweep()
    local = run_sweep(spec, chunk_size=5)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=50) as cluster:
        out = tmp_path / "dask.parquet"
        remote = run_sweep(spec, chunk_size=5, out=out, scheduler=cluster.scheduler_address)
    pd.testing.assert_frame_equal(remote, local, check_exact=True)
    pd.testing.assert_frame_equal(pd.read_parquet(out).sort_index(), local, check_exact=True)
    started = run_sweep(spec, chunk_size=7, workers=2)  # --workers: a cluster of its own
    pd.testing.assert_frame_equal(started, local, check_exact=True)
    # the edge, as locally: 2 b / T = 2000 N/m undamped (Colgate and Schenkel 1997)
    undamped = local[local["environment.objects[0].damping"] == 0.0]
    k = undamped["environment.objects[0].stiffness"]
    stable = undamped["zwidth_stable"]
    assert k[stable].max() < 2000.0 < k[~stable].min()


def test_an_unreachable_scheduler_is_one_line_and_exit_2(capsys):
    code = main(["sweep", str(EXAMPLES / "sweep_wall_stiffness.toml"), "--scheduler",
                 "tcp://127.0.0.1:9"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(lines) == 1 and "cannot reach the Dask scheduler" in lines[0]
    assert "tcp://127.0.0.1:9" in lines[0]


@pytest.mark.parametrize("extra", [["--workers", "0"],
                                   ["--workers", "2", "--scheduler", "tcp://127.0.0.1:9"]])
def test_bad_worker_options_exit_2(extra, capsys):
    assert main(["sweep", str(EXAMPLES / "sweep_wall_stiffness.toml"), *extra]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.parametrize("kwargs, words", [
    ({"scheduler": "tcp://127.0.0.1:9", "workers": 2}, "give one"),
    ({"scheduler": "127.0.0.1"}, "must be a Dask scheduler address"),
    ({"workers": 0}, "must be a whole number from 1"),
])
def test_bad_targets_are_refused_before_anything_runs(kwargs, words):
    with pytest.raises(SweepError, match=words):
        run_sweep(small_sweep(), **kwargs)
