"""Sweep files: the runs they enumerate, their random samples, their errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from hapticlab.errors import HapticlabError
from hapticlab.sweep import load_sweep, sweep_from_dict

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
WALL = str(EXAMPLES / "wall.toml")
STIFFNESS = "environment.objects[0].stiffness"


def sweep(axes, **top):
    return sweep_from_dict({"scenario": WALL, "axes": axes, **top})


def test_grid_is_the_product_of_lists_and_ranges_in_the_order_written():
    spec = sweep({"controller.omega1": [200, 300.0],
                  STIFFNESS: {"from": 1e3, "to": 1e6, "count": 4, "scale": "log"},
                  "simulation.duration": {"from": 0.5, "to": 2.0, "count": 3}})
    assert spec.n_runs == 2 * 4 * 3
    points = np.array(list(spec.points()))
    assert points.shape == (24, 3)
    log = np.geomspace(1e3, 1e6, 4)
    lin = np.linspace(0.5, 2.0, 3)
    expected = np.array([(a, b, c) for a in (200.0, 300.0) for b in log for c in lin])
    np.testing.assert_allclose(points, expected, rtol=1e-12)


def test_a_run_is_the_base_scenario_with_its_values_applied():
    spec = sweep({"controller.omega1": [210.0], STIFFNESS: [5e4],
                  "device.screw_inertia": [9e-4], "simulation.period": [5e-4]})
    (values, data), = list(spec.runs())
    assert values == (210.0, 5e4, 9e-4, 5e-4)
    assert data["controller"]["omega1"] == 210.0
    assert data["environment"]["objects"][0]["stiffness"] == 5e4
    assert data["environment"]["objects"][1]["stiffness"] == 1.0e6  # the other wall, kept
    assert data["device"] == {"preset": "kth-ballscrew", "screw_inertia": 9e-4}
    assert data["simulation"]["period"] == 5e-4
    assert spec.base["controller"]["omega1"] == 300.0  # the base is not changed


def test_scenario_path_is_relative_to_the_sweep_file(tmp_path):
    (tmp_path / "scenarios").mkdir()
    shutil.copy(EXAMPLES / "wall.toml", tmp_path / "scenarios" / "w.toml")
    (tmp_path / "sweeps").mkdir()
    path = tmp_path / "sweeps" / "s.toml"
    path.write_text('scenario = "../scenarios/w.toml"\nmetrics = ["max(position_m)"]\n'
                    '[axes]\n"controller.omega2" = [100.0, 200.0]\n')
    spec = load_sweep(path)
    assert spec.n_runs == 2 and spec.metrics == ("max(position_m)",)


def test_inline_sections_are_a_base_scenario():
    spec = sweep_from_dict({"controller": {"architecture": "open-loop-impedance"},
                            "environment": {"objects": []},
                            "axes": {"simulation.duration": [0.1, 0.2]}})
    assert [d["simulation"]["duration"] for _, d in spec.runs()] == [0.1, 0.2]


def random_spec(seed, count=50):
    return sweep({"controller.omega1": {"distribution": "uniform", "from": 100.0, "to": 400.0,
                                        "count": count},
                  "device.screw_inertia": {"distribution": "normal", "mean": 8e-4,
                                           "std": 4e-5, "count": count},
                  "controller.omega2": [200.0, 250.0]}, seed=seed)


def test_a_seeded_random_sweep_is_reproducible():
    a = np.array(list(random_spec(7).points()))
    b = np.array(list(random_spec(7).points()))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (100, 3)
    assert not np.array_equal(a, np.array(list(random_spec(8).points())))
    # random axes are sampled once and crossed with every grid point
    np.testing.assert_array_equal(a[:50, 0], a[50:, 0])
    assert set(a[:, 2]) == {200.0, 250.0}
    assert np.all((a[:, 0] >= 100.0) & (a[:, 0] <= 400.0))


def test_normal_axis_has_its_mean_and_spread():
    """4,000 draws: the sample mean lies within 4 standard errors (std / sqrt(n)) of the
    mean, the sample std within 4 of its own (std / sqrt(2 (n - 1)))."""
    x = random_spec(3, count=4000).samples()[:, 1]
    assert abs(x.mean() - 8e-4) < 4 * 4e-5 / np.sqrt(4000)
    assert abs(x.std(ddof=1) - 4e-5) < 4 * 4e-5 / np.sqrt(2 * 3999)


@pytest.mark.parametrize("scale", ["linear", "log"])
def test_latin_hypercube_puts_one_sample_in_each_stratum_of_each_axis(scale):
    """McKay et al. (1979): each axis's range cut in count equal strata (equal in log for
    a log scale), exactly one sample per stratum."""
    count = 20
    spec = sweep({"controller.omega1": {"distribution": "latin-hypercube", "from": 100.0,
                                        "to": 400.0, "count": count, "scale": scale},
                  "controller.omega2": {"distribution": "latin-hypercube", "from": 50.0,
                                        "to": 800.0, "count": count, "scale": scale}},
                 seed=11)
    samples = spec.samples()
    for column, (lo, hi) in zip(samples.T, ((100.0, 400.0), (50.0, 800.0)), strict=True):
        u = (column - lo) / (hi - lo) if scale == "linear" else \
            np.log(column / lo) / np.log(hi / lo)
        strata = np.floor(u * count).astype(int)
        assert sorted(strata) == list(range(count))
    # jointly: the two columns are not the same permutation of strata
    assert not np.array_equal(np.argsort(samples[:, 0]), np.argsort(samples[:, 1]))


@pytest.mark.parametrize("axes, top, words", [
    ({"controller.omegaX": [1.0]}, {}, "axes.controller.omegaX = 1.0: controller: unknown "
     "field(s) omegaX"),
    ({"device.no_such_thing": [1.0]}, {}, "axes.device.no_such_thing = 1.0: device: unknown "
     "parameter 'no_such_thing'"),
    ({"gizmo.x": [1.0]}, {}, "axes.gizmo.x: not a field path"),
    ({"controller.omega1": [300.0, -5.0]}, {}, "axes.controller.omega1 = -5.0: "
     "controller.omega1 = -5.0 is not allowed: must be a finite number > 0"),
    ({STIFFNESS: {"from": -1.0, "to": 1e3, "count": 3}}, {},
     f"axes.{STIFFNESS} = -1.0: environment.objects[0].stiffness = -1.0 is not allowed"),
    ({"simulation.period": {"distribution": "uniform", "from": -1e-3, "to": 1e-3,
                            "count": 5}}, {"seed": 1}, "axes.simulation.period = -"),
    ({"controller.omega1": []}, {}, "axes.controller.omega1 = [] is empty"),
    ({"controller.omega1": {"from": 1.0, "to": 2.0, "count": 0}}, {},
     "axes.controller.omega1.count = 0 is not allowed: must be a whole number >= 1"),
    ({"controller.omega1": {"from": 1.0, "to": 2.0, "count": 3, "scale": "cubic"}}, {},
     "axes.controller.omega1.scale = 'cubic' is not allowed: must be one of linear, log"),
    ({"controller.omega1": {"from": 0.0, "to": 2.0, "count": 3, "scale": "log"}}, {},
     "axes.controller.omega1: scale = \"log\" needs from and to > 0"),
    ({"controller.omega1": {"from": 1.0, "count": 3}}, {},
     "axes.controller.omega1: a range needs from and to; to missing"),
    ({"controller.omega1": {"from": 1.0, "to": 2.0, "count": 3, "step": 1}}, {},
     "axes.controller.omega1: unknown key(s) step"),
    ({"controller.omega1": {"distribution": "cauchy", "count": 3}}, {"seed": 1},
     "axes.controller.omega1.distribution = 'cauchy' is not allowed"),
    ({"controller.omega1": {"distribution": "uniform", "from": 1.0, "to": 2.0, "count": 3}},
     {}, "seed is missing: axis controller.omega1 is random"),
    ({"controller.omega1": {"distribution": "uniform", "from": 1.0, "to": 2.0, "count": 3},
      "controller.omega2": {"distribution": "uniform", "from": 1.0, "to": 2.0, "count": 4}},
     {"seed": 1}, "must share one count"),
    ({"controller.omega1": {"distribution": "normal", "mean": 300.0, "std": 0.0,
                            "count": 3}}, {"seed": 1},
     "axes.controller.omega1.std = 0.0 is not allowed: must be > 0"),
    ({"environment.objects[2].stiffness": [1.0]}, {},
     "axes.environment.objects[2].stiffness = 1.0: environment.objects[2] is not in the "
     "base scenario (environment.objects has 2 entries); the indices allowed: 0..1"),
    ({"controller": [1.0]}, {}, "axes.controller: names a whole section"),
    ({"controller.omega1": [300.0]}, {"seed": -1}, "seed = -1 is not allowed"),
    ({"controller.omega1": [300.0]}, {"metrics": []}, "metrics = [] is not allowed"),
    ({"controller.omega1": [300.0]}, {"metrics": ["stiffest"]},
     "metrics[0] = 'stiffest' is not allowed: unknown metric"),
    ({"controller.omega1": [300.0]}, {"metrics": ["stable", "apparent_mass"]},
     "metrics[1] = 'apparent_mass' is not allowed: unknown metric"),
    ({"controller.omega1": [300.0]}, {"metrics": ["rms(force_N)"]},
     "metrics[0] = 'rms(force_N)' is not allowed: no signal 'force_N'"),
    ({"controller.omega1": [300.0]}, {"colour": "red"}, "sweep: unknown key(s) colour"),
    ({}, {}, "axes = {} is not allowed"),
])
def test_bad_input_is_one_clear_line_naming_the_axis(axes, top, words):
    with pytest.raises(HapticlabError) as err:
        sweep(axes, **top)
    message = str(err.value)
    assert words in message
    assert "\n" not in message


def test_a_sweep_needs_one_base_scenario():
    with pytest.raises(HapticlabError, match="names no base scenario"):
        sweep_from_dict({"axes": {"controller.omega1": [1.0]}})
    with pytest.raises(HapticlabError, match="give one or the other"):
        sweep_from_dict({"scenario": WALL, "controller": {"architecture": "x"},
                         "axes": {"controller.omega1": [1.0]}})
    with pytest.raises(HapticlabError, match="cannot read scenario"):
        sweep_from_dict({"scenario": "no/such.toml", "axes": {"controller.omega1": [1.0]}})
    with pytest.raises(HapticlabError, match="the base scenario: controller.omega1"):
        sweep_from_dict({"controller": {"architecture": "current-loop-impedance",
                                        "omega1": -1.0},
                         "axes": {"controller.omega2": [1.0]}})
