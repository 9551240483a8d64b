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
from hapticlab.sweep.build import RunBuilder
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


#: two objects, so that a fast path writing the wrong object's row or field shows
TWO_OBJECTS = [{"type": "wall", "position": 0.0, "side": 1, "stiffness": 1000.0},
               {"type": "viscous", "damping": 1.0, "lower": -0.02, "upper": 0.02}]
ONE_OBJECT_AXES = {"environment.objects[0].stiffness": [300.0, 2500.0],
                   "environment.objects[0].damping": [0.0, -0.0, -0.5, 2.0]}
TWO_OBJECT_AXES = {"environment.objects[1].damping": [0.5, 3.0],
                   "environment.objects[0].stiffness": [300.0, 2500.0],
                   "environment.objects[1].upper": [0.02, 1e-4]}


def sweep_spec(axes, metrics=("max(position_m)",), objects=None, duration=0.5):
    data = tomllib.loads((EXAMPLES / "sweep_wall_stiffness.toml").read_text())
    data["simulation"]["duration"] = duration
    if objects is not None:
        data["environment"]["objects"] = objects
    data.update(axes=axes, metrics=list(metrics))
    return sweep_from_dict(data, base_dir=EXAMPLES)


#: a virtual mass's row depends on the period: a table's unchanged rows must be made at
#: the run's period, not the base's
MASS = {"type": "virtual-mass", "position": 0.0, "mass": 0.5, "stiffness": 50.0,
        "damping": 0.5, "coupling_stiffness": 500.0, "coupling_damping": 1.0}


@pytest.mark.parametrize(("axes", "objects", "objects_path"), [
    (ONE_OBJECT_AXES, None, True),
    (TWO_OBJECT_AXES, TWO_OBJECTS, True),
    ({"controller.passivity_control": [False, True], "device.motor_damping": [1.0, 2.0],
      "environment.objects[0].stiffness": [500.0, 3000.0, 500.0]}, None, True),
    ({"environment.objects[1].lower": [-0.02, 0.0], "simulation.period": [1e-3, 5e-4],
      "environment.objects[0].damping": [0.0, 1.5]}, [*TWO_OBJECTS, MASS], True),
    ({"environment.objects": [TWO_OBJECTS, [MASS]], "device.motor_damping": [1.0, 2.0]},
     None, False),
])
def test_each_built_run_is_the_full_rebuild_to_the_bit(axes, objects, objects_path):
    """Every run the builder makes (objects' fields on a cached controller, the cached
    parts' path) against scenario_from_dict of the run's whole scenario: the same table
    and packed parameters (bytes, so that -0.0 and 0.0 differ), the same environment, and
    through simulate_batch the same positions and saturated share at every tick, bit for
    bit."""
    spec = sweep_spec(axes, objects=objects)
    builder = RunBuilder(spec, scenario_from_dict(spec.base, spec.base_dir, spec.source))
    # the path under test is the one taken
    assert (builder._object_axes is not None) is objects_path
    fast, full = [], []
    for values, data in spec.runs():
        fast.append(builder.build(values))
        scenario = scenario_from_dict(data, EXAMPLES)
        full.append((scenario.environment, scenario.controller(), scenario.operator,
                     scenario.simulation))
    for f, g in zip(fast, full, strict=True):
        assert f[0] == g[0]
        assert f[1].environment_table.tobytes() == g[1].environment_table.tobytes()
        assert f[1].environment_table.shape == g[1].environment_table.shape
        assert f[1].packed.tobytes() == g[1].packed.tobytes()
        assert (f[1].kernel, f[1].period, f[1].delay) == (g[1].kernel, g[1].period,
                                                           g[1].delay)
        assert (f[2], f[3]) == (g[2], g[3])
    groups: dict = {}
    for n, f in enumerate(fast):
        groups.setdefault(f[4], []).append(n)
    for runs in groups.values():
        got = simulate_batch([fast[n][1] for n in runs], fast[runs[0]][2], fast[runs[0]][3])
        for n, row, share in zip(runs, got.position_m, got.saturated_fraction, strict=True):
            ref = simulate_batch([full[n][1]], full[n][2], full[n][3])
            assert row.tobytes() == ref.position_m[0].tobytes()
            assert share == ref.saturated_fraction[0]


@pytest.mark.parametrize(("axes", "objects", "run", "label"), [
    # the viscous field's upper edge 1e-4 m below a lower edge of 0.01 m: each value
    # alone is valid with the base (-0.02 to 0.02 m), together they clash
    ({"environment.objects[0].stiffness": [300.0, 2500.0],
      "environment.objects[1].lower": [-0.02, 0.01],
      "environment.objects[1].upper": [0.02, 1e-4]}, TWO_OBJECTS, 3,
     "environment.objects[0].stiffness = 300.0, environment.objects[1].lower = 0.01, "
     "environment.objects[1].upper = 0.0001"),
    # a texture over 0 to 0.02 m, 0.004 m wavelength: 0.008 m fits it (5 half waves) and
    # so does an upper edge of 0.006 m (3), together 1.5 half waves clash in its _check
    ({"environment.objects[1].wavelength": [0.004, 0.008],
      "environment.objects[1].upper": [0.02, 0.006]},
     [TWO_OBJECTS[0], {"type": "texture", "lower": 0.0, "upper": 0.02, "wavelength": 0.004,
                       "amplitude": 0.5}], 3,
     "environment.objects[1].wavelength = 0.008, environment.objects[1].upper = 0.006"),
    # end stops: the lower one above the upper one (each alone is valid with the
    # base's infinite stops); a device axis, the cached parts' path
    ({"device.lower_end_stop": [-1.0, 0.5], "device.upper_end_stop": [1.0, 0.2]}, None, 3,
     "device.lower_end_stop = 0.5, device.upper_end_stop = 0.2"),
])
def test_a_clash_between_axes_fails_as_the_full_rebuild_does(axes, objects, run, label):
    spec = sweep_spec(axes, objects=objects, duration=0.2)
    values, scenario_data = list(spec.runs())[run]
    with pytest.raises(HapticlabError) as full:
        scenario_from_dict(scenario_data, EXAMPLES)
    with pytest.raises(HapticlabError) as swept:
        run_sweep(spec, chunk_size=2)
    assert str(swept.value) == f"run {run} ({label}): {full.value}"
    assert "\n" not in str(swept.value)


@pytest.mark.parametrize("axes", [
    ONE_OBJECT_AXES,
    TWO_OBJECT_AXES,
    {"controller.passivity_control": [False, True],
     "environment.objects[0].position": [0.0, 1e-3],
     "device.motor_damping": [1.0, 2.0]},
    {"environment.objects": [[{"type": "wall", "position": 0.0, "side": 1,
                               "stiffness": 3000.0}], []],
     "simulation.period": [1e-3, 5e-4]},
])
def test_fast_builder_equals_the_full_rebuild(axes):
    """Every metric of the table against the full rebuild's run, in numpy's forms."""
    objects = TWO_OBJECTS if axes is TWO_OBJECT_AXES else None
    spec = sweep_spec(axes, ("zwidth_stable", "max_penetration_m", "saturated_fraction",
                             "final(position_m)", "max(position_m)", "rms(position_m)"),
                      objects)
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
        assert row["max(position_m)"] == np.max(np.abs(res.position_m[0]))
        assert row["rms(position_m)"] == np.sqrt(np.mean(res.position_m[0] ** 2))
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
