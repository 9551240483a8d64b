"""tune --objective zwidth-area: the Z-width area of a trial's parameters, censoring said."""

from __future__ import annotations

import numpy as np
import pytest

from hapticlab.analysis.zwidth import zwidth
from hapticlab.controllers import REGISTRY
from hapticlab.device import get_preset
from hapticlab.errors import HapticlabError
from hapticlab.tune import objectives
from hapticlab.tune.zwidth_area import N_DAMPING, N_STIFFNESS, zwidth_area


@pytest.mark.parametrize("architecture", ["current-loop-impedance",
                                          "friction-compensated-impedance"])
def test_area_at_the_defaults_is_zwidths_own_on_the_same_grid(architecture):
    """A second implementation: hapticlab.analysis.zwidth maps the defaults on the same
    10 x 4 grid; its boundary and its trapezoid area must come out the same (the current
    loop's grid moved three decades down, as zwidth moves it)."""
    device = get_preset("kth-ballscrew")
    cls = REGISTRY[architecture]
    area, ks = zwidth_area(device, cls, cls.Params())
    ref = zwidth(device, architecture, n_stiffness=N_STIFFNESS, n_damping=N_DAMPING)
    ref_ks = [0.0 if p["max_stiffness"].relation == "<" else p["max_stiffness"].value
              for p in ref["boundary"]]
    assert ks == pytest.approx(ref_ks, rel=1e-12)
    # the trapezoid rule written out by numpy over zwidth's boundary
    assert area.value == pytest.approx(np.trapezoid(ref_ks, ref["damping_grid"]), rel=1e-12)
    assert area.relation == ref["area"].relation
    assert area.value > 0.0


def test_a_censored_area_is_a_lower_bound_and_said_so():
    """Motion feedback's defaults on the default device are unstable at every wall of
    both grids: the area is '>= 0', a bound, and tune's warnings say so."""
    from types import SimpleNamespace

    from hapticlab.environment import Environment, Wall
    from hapticlab.tune.tuner import tune

    device = get_preset("kth-ballscrew")
    cls = REGISTRY["motion-feedback-impedance"]
    area, ks = zwidth_area(device, cls, cls.Params())
    assert area.relation == ">=" and area.value == 0.0 and ks == [0.0] * N_DAMPING
    scenario = SimpleNamespace(device=device, architecture=cls,
                               environment=Environment((Wall(0.0, 1.0, 2e4),)),
                               period=device.clock.sample_period)
    weights, sense = objectives.parse_objective("zwidth-area")
    out = tune(scenario, weights, sense, "zwidth-area", [], 1, seed=0)
    assert any("default Z-width area is a lower bound, >= 0" in w for w in out["warnings"])
    assert out["metrics"]["default"]["zwidth_area_estimate"].relation == ">="


def test_objective_parsing_and_weighted_sum_with_the_area():
    assert objectives.parse_objective("zwidth-area") == ({"zwidth-area": 1.0}, "max")
    weights, sense = objectives.parse_objective("zwidth-area=1,free-space-force=-1")
    m = {"zwidth_area": 3e9, "free_space_force": 2.0}
    ref = {"zwidth_area": 1e9, "free_space_force": 4.0}
    # 1 * 3e9/1e9 - 1 * 2/4 = 2.5
    assert sense == "max" and objectives.objective_value(weights, m, ref) == pytest.approx(2.5)
    with pytest.raises(HapticlabError, match="zwidth-area"):
        objectives.parse_objective("zwidth=1")
