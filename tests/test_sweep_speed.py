"""The sweep's fast paths give what the full way gives: each run rebuilt from its scenario
(scenario_from_dict, then controller(), as the sweep did before), through simulate_batch,
with the metrics written out here in numpy from their definitions."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hapticlab.controllers import REGISTRY
from hapticlab.device import get_preset
from hapticlab.engine.batch import simulate_batch
from hapticlab.environment import Environment, Spring, Wall
from hapticlab.errors import HapticlabError
from hapticlab.scenario import scenario_from_dict
from hapticlab.sweep import run_sweep, sweep_from_dict
from hapticlab.sweep.metrics import compute, growth_stable

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def reference_growth(x):
    """metrics.py's docstring test in numpy (the sweep's previous form)."""
    finite = np.all(np.isfinite(x), axis=1)
    with np.errstate(invalid="ignore"):
        travel = np.max(np.abs(x - x[:, :1]), axis=1) <= 1.0
        q = max(x.shape[1] // 4, 1)
        dev = np.abs(x - np.mean(x[:, -q:], axis=1, keepdims=True))
        grows = dev[:, -q:].max(axis=1) > dev[:, :q].max(axis=1) + 1e-9
    return finite & travel & ~grows


def reference_penetration(environments, x):
    return np.array([float(np.max(env.penetration(row))) if env.objects else 0.0
                     for env, row in zip(environments, x, strict=True)])


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_packed_parameters_do_not_read_the_environment(name):
    """The builder reuses a controller's packed parameters across environments."""
    arch = REGISTRY[name]
    device = get_preset("kth-ballscrew")
    one = arch(arch.Params(), device, Environment((Wall(0.0, 1.0, 1e3, 0.0),)), 1e-3)
    two = arch(arch.Params(), device, Environment((Wall(0.01, -1.0, 5e5, 20.0),)), 1e-3)
    np.testing.assert_array_equal(one.packed, two.packed)


def test_compiled_metrics_equal_numpys_forms_with_nan_and_inf():
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 1e-3, (7, 41))
    x[1, 30] = np.nan
    x[2, 5:] = np.inf
    x[3] *= np.linspace(1.0, 5.0, 41)  # growing
    x[4] += 2.0  # beyond the travel
    np.testing.assert_array_equal(growth_stable(x), reference_growth(x))
    envs = [Environment((Wall(0.0, 1.0, 1e3, 0.0), Wall(-1e-3, -1.0, 1e3, 0.0)))
            for _ in range(7)]
    got = compute("max_penetration_m", x, np.zeros(7), envs)
    np.testing.assert_array_equal(got, reference_penetration(envs, x))
    mixed = [Environment((Spring(0.0, 10.0, 0.0),))] * 7  # not walls: the general path
    np.testing.assert_array_equal(compute("max_penetration_m", x, np.zeros(7), mixed),
                                  np.zeros(7))


@pytest.mark.parametrize("axes", [
    {"environment.objects[0].stiffness": [300.0, 2500.0],
     "environment.objects[0].damping": [0.0, -0.5, 2.0]},
    {"controller.passivity_control": [False, True],
     "environment.objects[0].position": [0.0, 1e-3],
     "device.motor_damping": [1.0, 2.0]},
    {"environment.objects": [[{"type": "wall", "position": 0.0, "side": 1,
                               "stiffness": 3000.0}], []],
     "simulation.period": [1e-3, 5e-4]},
])
def test_fast_builder_equals_the_full_rebuild(axes):
    data = tomllib.loads((EXAMPLES / "sweep_wall_stiffness.toml").read_text())
    data["simulation"]["duration"] = 0.5
    data.update(axes=axes, metrics=["zwidth_stable", "max_penetration_m", "saturated_fraction",
                                    "final(position_m)"])
    spec = sweep_from_dict(data, base_dir=EXAMPLES)
    table = run_sweep(spec, chunk_size=4)
    for n, (values, scenario_data) in enumerate(spec.runs()):
        scenario = scenario_from_dict(scenario_data, EXAMPLES)
        res = simulate_batch([scenario.controller()], scenario.operator, scenario.simulation)
        row = table.loc[n]
        if not any(isinstance(v, list) for v in values):
            assert tuple(row[list(spec.columns)]) == values
        assert row["zwidth_stable"] == reference_growth(res.position_m)[0]
        assert row["max_penetration_m"] == reference_penetration([scenario.environment],
                                                                 res.position_m)[0]
        assert row["saturated_fraction"] == res.saturated_fraction[0]
        assert row["final(position_m)"] == res.position_m[0, -1]
    assert isinstance(table, pd.DataFrame)


def test_a_clash_inside_one_object_fails_as_the_full_rebuild_does():
    """A viscous field's edges: each value alone valid with the base (0 to 0.015 m),
    together 0.012 and 0.01 put the upper edge below the lower one. The message is the
    one scenario_from_dict gives for that run's scenario."""
    data = tomllib.loads((EXAMPLES / "sweep_wall_stiffness.toml").read_text())
    data["environment"]["objects"] = [{"type": "viscous", "damping": 1.0, "lower": 0.0,
                                       "upper": 0.015}]
    data["simulation"]["duration"] = 0.2
    data.update(metrics=["max(position_m)"],
                axes={"environment.objects[0].lower": [0.0, 0.012],
                      "environment.objects[0].upper": [0.015, 0.01]})
    spec = sweep_from_dict(data, base_dir=EXAMPLES)
    values, scenario_data = list(spec.runs())[3]
    with pytest.raises(HapticlabError) as full:
        scenario_from_dict(scenario_data, EXAMPLES)
    with pytest.raises(HapticlabError) as swept:
        run_sweep(spec, chunk_size=2)
    assert str(swept.value) == (f"run 3 (environment.objects[0].lower = 0.012, "
                                f"environment.objects[0].upper = 0.01): {full.value}")
