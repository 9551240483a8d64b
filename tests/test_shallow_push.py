"""A stiffest stable wall pushed in less deep than the verdict can see is flagged.

Compare's verdict counts a reversal only beyond max(10 encoder counts, 10 um)
(analysis/metrics.py, rule (c)). On the thesis device (2000 counts a turn on a 9 mm
lead: 4.5 um a count) slow-push's 136 N into a 1e9 N/m wall is 0.14 um deep, so the
open loop can chatter there by a few counts, the drive at its limit, and read stable:
the reference is the run itself, its position's peak-to-peak over the last second
against the counts.
"""

from __future__ import annotations

import math

import numpy as np

from hapticlab.analysis.metrics import summarize
from hapticlab.compare import design_criteria, shallow_push_warning, table1, table1_notes
from hapticlab.controllers import REGISTRY
from hapticlab.device import get_preset
from hapticlab.engine import Simulation, simulate
from hapticlab.environment import Environment, Wall
from hapticlab.operator import ForceOperator
from hapticlab.signals import Ramp


def test_the_open_loop_wall_at_the_search_top_chatters_unseen_and_is_flagged():
    device = get_preset("kth-ballscrew")
    count = 2.0 * math.pi * device.ratio / device.encoder.counts_per_rev  # m
    assert count == device.position_quantum
    k, final = 1e9, 0.5 * device.stall_force
    cls = REGISTRY["open-loop-impedance"]
    ctrl = cls(cls.Params(), device, Environment((Wall(0.0, 1.0, k),)),
               device.clock.sample_period)
    res = simulate(device, ctrl, ForceOperator(Ramp(0.0, final / 2.0, ramp_time=2.0)),
                   Simulation(duration=3.0))
    tail = res["position_m"][-1000:]
    chatter = np.ptp(tail)
    assert summarize(res)["stable"]  # the verdict sees no oscillation...
    assert 3 * count < chatter < 10 * count  # ...in a chatter of several counts
    assert final / k < count  # the push's equilibrium lies inside one count

    rows = {r["architecture"]: r for r in design_criteria(
        device, ["open-loop-impedance", "current-loop-impedance"])}
    flagged = [w for w in rows["open-loop-impedance"]["warnings"] if "pushed only" in w]
    assert len(flagged) == 1
    assert f"pushed only {final / k * 1e6:.3g} um deep" in flagged[0]
    assert f"under the {10 * count * 1e6:.3g} um a swing must exceed" in flagged[0]
    # the PI loop's 1.41e5 N/m wall is pushed 0.97 mm in: far beyond 45 um, no flag
    assert not any("pushed only" in w for w in rows["current-loop-impedance"]["warnings"])


def test_the_flag_starts_where_the_push_is_as_deep_as_the_threshold():
    """min(F_stall / 2, K d / 2) / K against max(10 counts, 10 um): 3.03e6 N/m here."""
    from hapticlab.analysis.estimate import Estimate

    device = get_preset("kth-ballscrew")
    edge = 0.5 * device.stall_force / (10 * device.position_quantum)
    assert shallow_push_warning(device, Estimate(0.99 * edge, "N/m", "=")) is None
    assert shallow_push_warning(device, Estimate(1.01 * edge, "N/m", "=")) is not None
    assert shallow_push_warning(device, Estimate(1e9, "N/m", "<")) is None


def test_table_1_does_not_compare_figures_the_encoder_bounds():
    """Impedance (>= 1e9 N/m) and admittance (3.9e8 N/m) on the thesis device are both
    flagged: the note does not say which renders the stiffer wall."""
    rows = table1(get_preset("kth-ballscrew"), get_preset("phantom-premium"))
    heavy = [r for r in rows if r["device"] == "kth-ballscrew"]
    assert all(r["encoder_bounded"] for r in heavy)
    note = next(n for n in table1_notes(rows) if "renders a stiffer wall" in n)
    assert "the searches cannot tell which is stiffer: the admittance and impedance " \
           "figures are the verdict's at the encoder's resolution" in note


def test_tune_and_compare_tuned_say_a_stiffness_the_encoder_bounds():
    """tune's measurement carries the flag (position admittance's 3.9e8 N/m on the thesis
    device: 0.35 um deep; the PI loop's 1.4e5 N/m: 0.97 mm), and compare --tuned's choice
    line says it when the chosen figure is so bounded."""
    from hapticlab.tune import objectives
    from hapticlab.tune.compare_tuned import choose
    from hapticlab.tune.tuner import kept

    device = get_preset("kth-ballscrew")
    adm = kept(objectives.measure(device, "position-admittance", {}))
    pi = kept(objectives.measure(device, "current-loop-impedance", {}))
    assert adm["stiffness_encoder_bounded"] and not pi["stiffness_encoder_bounded"]
    assert 0.5 * device.stall_force / adm["stiffness"] < 10 * device.position_quantum
    rows = [{"architecture": a, "stable": True}
            for a in ("position-admittance", "current-loop-impedance") for _ in range(4)]
    tuning = [{"architecture": "position-admittance", "tuned": False,
               "metrics": {"default": adm}},
              {"architecture": "current-loop-impedance", "tuned": False,
               "metrics": {"default": {**pi, "stable": True}}}]
    weights, sense = objectives.parse_objective("stiffness")
    pick = choose(rows, tuning, weights, sense, "stiffness")
    assert pick["architecture"] == "position-admittance"
    assert "pushed in less deep than the swing the verdict can see" in pick["line"]
