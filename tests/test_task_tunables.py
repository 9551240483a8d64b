"""The n-joint laws' tune ranges (``tune=`` on their Params, controllers/task_law.py's
task_tunables).

1. They are the 1-DoF laws' own: every field the 1-DoF form of an architecture declares
   tunable is tunable in its n-joint form (but the friction compensator's per-joint
   lists, which no scenario path reaches one joint of), with the same range, and a
   range scaled by the device gives at n = 1 (the 1-DoF device as one joint) the 1-DoF
   range on the 1-DoF device; no n-joint range has no 1-DoF counterpart.
2. Each range of each n-joint law on the PHANToM is accepted by ``hapticlab tune``'s
   n-joint parameters (``--parameter controller.FIELD=LOW:HIGH[:log]``), whose check
   builds the scenario at both ends as a sweep's axes are (tune/ndof.check_parameters);
   a value outside the field's bounds is refused there, naming the field.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

import hapticlab
from hapticlab.controllers import REGISTRY
from hapticlab.controllers.task_law import task_tunables
from hapticlab.controllers.task_registry import task_laws
from hapticlab.device.as_articulated import as_articulated
from hapticlab.environment.plane import planes_table
from hapticlab.errors import HapticlabError
from hapticlab.params import declared_fields
from hapticlab.tunables import declared_range
from hapticlab.tune.ndof import check_parameters, parse_parameter

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
LAWS = task_laws()
#: 1-DoF tunables whose n-joint fields are per-joint lists (one number per joint, in
#: joint units): a tune range is one interval, and no scenario path reaches one joint
PER_JOINT = {"viscous_compensation", "coulomb_compensation", "velocity_band"}


def _ranges(params_cls, device) -> dict:
    return {f.name: declared_range(f.metadata, device) for f in declared_fields(params_cls)
            if f.metadata.get("tune") is not None}


@pytest.mark.parametrize("preset", ["kth-ballscrew", "rice-haptic-paddle"])
def test_the_ranges_are_the_one_dof_ones(preset):
    device = hapticlab.get_preset(preset)
    articulated = as_articulated(device)
    checked = 0
    for name, cls in LAWS.items():
        one = _ranges(REGISTRY[name].Params, device)
        task = _ranges(cls.Params, articulated)
        per_joint = {f.name for f in declared_fields(cls.Params) if f.metadata.get("per_joint")}
        assert set(one) - PER_JOINT == set(task), name
        assert PER_JOINT & set(one) <= per_joint, name
        for field, (lo, hi, scale) in task.items():
            assert one[field][2] == scale
            assert one[field][:2] == pytest.approx((lo, hi), rel=1e-12, abs=0.0), (name, field)
            checked += 1
    assert checked >= 20


def _scenario(name: str) -> dict:
    data = tomllib.loads((EXAMPLES / "phantom_plane.toml").read_text())
    data["device"]["force_sensor"] = True
    data["controller"] = {"architecture": name}
    return data


def test_each_range_is_accepted_by_the_n_joint_tune():
    device = hapticlab.get_preset("phantom-premium-1.5").with_overrides({"force_sensor": True})
    seen = 0
    for name, cls in LAWS.items():
        law = cls(cls.Params(), device, planes_table([], 3), device.clock.sample_period)
        data = _scenario(name)
        for t in task_tunables(law):
            assert t.lower <= t.value <= t.upper
            parameter = parse_parameter(f"{t.target}={t.lower!r}:{t.upper!r}:{t.scale}")
            spec = check_parameters(data, EXAMPLES, [parameter], "max_current_A")
            assert spec is not None
            seen += 1
    assert seen >= 20
    # the check bites: an end outside the field's bounds is refused, the field named
    with pytest.raises(HapticlabError, match="controller.omega1"):
        check_parameters(_scenario("current-loop-impedance"), EXAMPLES,
                         [parse_parameter("controller.omega1=-5:3000")], "max_current_A")


def test_a_derived_default_is_the_tunable_value():
    device = hapticlab.get_preset("phantom-premium-1.5").with_overrides({"force_sensor": True})
    cls = LAWS["position-admittance"]
    law = cls(cls.Params(), device, planes_table([], 3), device.clock.sample_period)
    found = {t.target: t for t in task_tunables(law)}
    mv, bv = law.virtual_model()
    assert found["controller.virtual_mass"].value == mv
    assert found["controller.virtual_damping"].value == bv
    # the docstring's defaults: a quarter of the mean task mass, tuned from 1% to twice it
    lam = float(device.task_mass([0.0, 0.0, 0.0]).diagonal().mean())
    assert mv == pytest.approx(0.25 * lam, rel=1e-12)
    t = found["controller.virtual_mass"]
    assert (t.lower, t.upper) == pytest.approx((0.01 * lam, 2.0 * lam), rel=1e-12)
    assert t.scale == "log"
    # the motion-feedback mass's range ends at the heaviest axis's task mass at home
    # (the device's own (J M^-1 J^T)^-1; its default is half of each axis's)
    field = next(f for f in declared_fields(LAWS["motion-feedback-impedance"].Params)
                 if f.name == "motion_mass")
    heaviest = float(device.task_mass([0.0, 0.0, 0.0]).diagonal().max())
    assert declared_range(field.metadata, device) == pytest.approx((0.0, heaviest, "linear"))
