"""tune's trials measured in batches: the same figures as one by one, to the bit."""

from __future__ import annotations

import pytest

from hapticlab.device import get_preset
from hapticlab.tunables import Tunable
from hapticlab.tune import objectives, search
from hapticlab.tune.batch_measure import measure_batch


@pytest.mark.parametrize("architecture, values", [
    # the thesis's gains, a fast loop, a slow one and one reading the search's top
    ("current-loop-impedance", [{"controller.omega1": a, "controller.omega2": b}
                                for a, b in ((300.0, 250.0), (1225.0, 2368.0), (27.1, 83.4),
                                             (22.45, 2775.0))]),
    ("friction-compensated-impedance", [{"controller.viscous_compensation": b,
                                         "controller.coulomb_compensation": c}
                                        for b, c in ((0.0, 0.0), (13000.0, 20.0))]),
])
def test_batched_and_one_by_one_give_identical_trials(architecture, values):
    device = get_preset("kth-ballscrew")
    one = [objectives.measure(device, architecture, v) for v in values]
    many = measure_batch(device, architecture, values)
    assert many == one  # every figure, the rows, the relations and bounds: equal, not close
    # the bisection's trials end in different places: the lockstep really ran them apart
    assert len({m["stiffness"] for m in one}) == len(one)


def test_the_batched_study_asks_and_tells_every_trial():
    """ask/tell in batches of 3 over 7 trials: every trial measured once, its record the
    function's value at its own parameters (f = -(x - 2)^2, feasible for x < 3)."""
    tunable = [Tunable("controller.x", "x", "", "1", 0.0, 4.0, "linear", 1.0)]
    calls = []

    def evaluate(values):
        x = values["controller.x"]
        return -(x - 2.0) ** 2, x < 3.0, {}

    def evaluate_batch(values_list):
        calls.append(len(values_list))
        return [evaluate(v) for v in values_list]

    records = search.run_study(tunable, evaluate, 7, "max", 0, evaluate_batch, 3)
    assert calls == [3, 3, 1] and len(records) == 7
    for r in records:
        x = r["values"]["controller.x"]
        assert r["objective"] == -(x - 2.0) ** 2 and r["feasible"] == (x < 3.0)
