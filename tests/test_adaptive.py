"""The adaptive compensator's estimates converge to the device's true values."""

from __future__ import annotations

import numpy as np
import pytest

from hapticlab.analysis.metrics import summarize
from hapticlab.controllers import REGISTRY
from hapticlab.device import STANDARD_GRAVITY, get_preset
from hapticlab.engine import Simulation, simulate
from hapticlab.environment import Environment
from hapticlab.operator import HandOperator
from hapticlab.signals import Chirp

P = 0.009 / (2 * np.pi)
TRUE = {  # the listing's values, and the overrides below
    "mass_estimate_kg": (0.511 * P**2 + 814.4e-6) / P**2,
    "damping_estimate_Ns_per_m": 0.03 / P**2,
    "coulomb_estimate_N": 20.0,
    "weight_estimate_N": 0.511 * STANDARD_GRAVITY * np.sin(0.3),
}


@pytest.mark.parametrize("compensate,filters", [(False, 1000.0), (True, 1000.0),
                                                (True, None), (True, 0.0)])
def test_estimates_converge_within_five_percent(compensate, filters):
    """Noise-free run (ideal encoder, no sensor noise), 20 N of Coulomb friction, a
    0.3 rad slope; the hand sweeps a 1 mm chirp 0.2-2 Hz for 20 s. The estimator
    starts at 100 kg, 1000 N*s/m, 0 N, 0 N, and the compensation uses its estimates
    from the first tick. ``filters`` None keeps the thesis's 37 and 10 rad/s current and
    force filters, which the regression equalizes; 1000 moves both out of the way; 0 removes
    them (the regression's equalizing filters must then pass their input through)."""
    overrides = {"coulomb_friction": 20.0, "static_friction": 20.0, "counts_per_rev": 0,
                 "inclination": 0.3}
    if filters is not None:
        overrides.update(current_filter_cutoff=filters, force_filter_cutoff=filters)
    device = get_preset("kth-ballscrew").with_overrides(overrides)
    cls = REGISTRY["adaptive-compensated-impedance"]
    ctrl = cls(cls.Params(compensate=compensate), device, Environment(()), 1e-3)
    hand = HandOperator(Chirp(0.001, 0.2, 2.0, 20.0), stiffness=2e5, damping=500.0)
    res = simulate(device, ctrl, hand, Simulation(duration=20.0))
    assert summarize(res)["stable"]
    for name, true in TRUE.items():
        start = res[f"controller.{name}"][0]
        end = res[f"controller.{name}"][-1]
        assert abs(start - true) > 0.5 * abs(true)  # it did start wrong
        assert end == pytest.approx(true, rel=0.05), name
