"""The stability guard against numbers it does not make itself.

References, each independent of the guard's code:

* Jury's test on the closed loop ``F_k = -K x_k``, ``m x'' + b x' = F`` under a ZOH
  (Gillespie and Cutkosky, "Stable user-specific haptic rendering of the virtual
  wall", ASME IMECE 1996): ``K < min((1 - a) / g2, 2 (1 + a) / (g1 - g2))``;
  ``m = 1 kg, b = 150 N*s/m, T = 1 ms`` gives 307,689.35 N/m (tests/test_tune_exact.py).
* With delay, the exact loop of :func:`hapticlab.analysis.stability.loop_matrix` (the
  plant discretized by python-control, the delayed wall as a shift register), which
  the guard's linearised poles (the engine's loop, finite differences, the delay
  carried by a register of commands) must meet.
* The offline engine: a run pushed into the wall from rest, a 1 % kick, judged unstable
  when the handle leaves the wall in its second half or the swing of its last quarter
  exceeds that of its
  second (the growth test of ``hapticlab stability``'s simulated bound). Friction and
  quantization are taken off the device for it, as the guard's linear model leaves
  them out; where the issue's figures are checked (3e6 and 1e7 N/m) they are kept.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from hapticlab.analysis.stability import reduced_device, stable_max_stiffness
from hapticlab.controllers import REGISTRY, get_architecture
from hapticlab.controllers.impedance_law import ImpedanceArchitecture, ImpedanceTerms
from hapticlab.device.presets import get_preset
from hapticlab.engine import Simulation, simulate
from hapticlab.environment import Environment, Wall
from hapticlab.errors import ParameterError
from hapticlab.operator import ForceOperator
from hapticlab.params import Validated, param
from hapticlab.runtime import stability_guard as guard
from hapticlab.runtime.live import LiveRun
from hapticlab.runtime.safety import SafetyLimits
from hapticlab.scenario import load_scenario
from hapticlab.signals import Hold

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "wall_fast_current_filter.toml"
BOUNCING = ROOT / "examples" / "wall.toml"  # its own comment: "Expect stable: false"
STIFFNESS = "environment.0.stiffness"


def jury_max_stiffness(m: float, b: float, period: float) -> float:
    a = math.exp(-b * period / m)
    tau = m / b
    g1 = (period - tau * (1.0 - a)) / b
    g2 = (tau * (1.0 - a) - a * period) / b
    return min((1.0 - a) / g2, 2.0 * (1.0 + a) / (g1 - g2))


def ideal(device):
    """The device less what the linear model leaves out: dry friction, quantization."""
    return device.with_overrides({"coulomb_friction": 0.0, "static_friction": 0.0,
                                  "counts_per_rev": 0})


def grows(controller, wall: Wall, device=None, duration_s: float = 10.0) -> bool:
    """The offline engine's verdict: pushed ``depth`` into ``wall`` alone and released
    from 1 % deeper, does the handle leave the wall in the second half of the run, or
    swing more in the last quarter than in the second?"""
    device = controller.device if device is None else device
    depth = min(1e-3, 0.25 * device.stall_force / wall.stiffness)
    ctrl = type(controller)(controller.params, device, Environment((wall,)),
                            controller.period, controller.delay)
    rest = wall.position + wall.side * depth
    res = simulate(device, ctrl, ForceOperator(Hold(wall.side * wall.stiffness * depth)),
                   Simulation(duration=duration_s, delay=controller.delay,
                              initial_position=rest + wall.side * 0.01 * depth))
    x = res["position_m"]
    q = x.size // 4
    # out of the wall in the second half (a start-up transient may bounce off it once:
    # an observer starting from zero)
    if not np.all(np.isfinite(x)) or np.any(wall.side * (x[2 * q:] - wall.position) <= 0.0):
        return True
    # a swing below a millionth of the kick has decayed to round-off: not growth
    return bool(np.ptp(x[-q:]) > max(np.ptp(x[q:2 * q]), 1e-8 * depth))


def one_wall(name, device, stiffness, delay=0, damping=0.0, position=0.025):
    cls = get_architecture(name)
    return cls(cls.Params(), device, Environment((Wall(position=position, stiffness=stiffness,
                                                       damping=damping),)), 1e-3, delay)


# -- method 1: the exact bound, where it covers -------------------------------------------
def test_the_exact_bound_gives_jurys_closed_form_and_decides_at_it():
    ctrl = one_wall("open-loop-impedance", reduced_device(1.0, 150.0, 1e-3), 1e4, position=0.0)
    bound = guard.tunable_bounds(ctrl)[STIFFNESS]
    jury = jury_max_stiffness(1.0, 150.0, 1e-3)
    assert jury == pytest.approx(307_689.35, abs=0.01)
    assert bound.method == guard.METHOD_EXACT and bound.lower is None
    assert bound.upper == pytest.approx(jury, rel=1e-8)
    for factor, stable in ((0.999, True), (1.001, False)):
        verdict = guard.check_controller(guard.with_value(ctrl, STIFFNESS, factor * jury))
        assert verdict.stable is stable and verdict.method == guard.METHOD_EXACT
    assert "K' = 307382 N/m" in guard.check_controller(
        guard.with_value(ctrl, STIFFNESS, 0.999 * jury)).detail


@pytest.mark.parametrize("delay, damping", [(0, -100.0), (1, 0.0), (2, 30.0)])
def test_the_linearised_poles_meet_the_exact_loop_with_its_delay(delay, damping):
    """The engine's loop linearised, the delay carried by a register of commands, on the
    exact bound's own case: the same boundary as the shift-register loop matrix."""
    device = reduced_device(1.0, 150.0, 1e-3)
    exact = stable_max_stiffness(1.0, 150.0, 1e-3, damping, delay, rtol=1e-9).value
    ctrl = one_wall("open-loop-impedance", device, exact, delay, damping, position=0.0)
    for factor, stable in ((0.995, True), (1.005, False)):
        at = guard.with_value(ctrl, STIFFNESS, factor * exact)
        poles = guard.check_controller(at, method=guard.METHOD_POLES)
        assert poles.method == guard.METHOD_POLES and poles.stable is stable, factor
        assert guard.check_controller(at).method == guard.METHOD_EXACT
    # and the engine agrees
    assert not grows(guard.with_value(ctrl, STIFFNESS, 0.95 * exact), Wall(
        position=0.0, stiffness=0.95 * exact, damping=damping))
    assert grows(guard.with_value(ctrl, STIFFNESS, 1.05 * exact), Wall(
        position=0.0, stiffness=1.05 * exact, damping=damping))


@dataclass(frozen=True)
class CompensatedParams(Validated):
    environment_gain: float = param("1", "g_e", gt=0.0, default=2.0, tune=(0.5, 5.0, "log"))
    viscous_compensation: float = param("N*s/m", "b_f", default=60.0,
                                        tune=(0.0, 100.0, "linear"))


class CompensatedImpedance(ImpedanceArchitecture):
    """Open loop, ``g_e F_e + b_f v``: the exact bound's loop with ``K' = g_e K`` and
    ``B' = g_e B - b_f`` (a test law, not registered)."""

    name = "compensated-impedance"
    figure = "-"
    description = "g_e F_e + b_f v, open loop"
    Params = CompensatedParams

    def current_loop(self):
        return None

    def terms(self) -> ImpedanceTerms:
        return ImpedanceTerms(environment_gain=self.params.environment_gain,
                              viscous_compensation=self.params.viscous_compensation)


@pytest.mark.parametrize("delay", [0, 1])
def test_the_exact_bound_with_its_gain_and_shift_meets_the_engines_poles(delay):
    """``K' = g_e K``, ``B' = g_e B - b_f`` with 1 sample of delay or none: the exact
    bound's wall stiffness (closed form) and verdicts against the engine's loop
    linearised, which runs the law's own kernel with its terms."""
    device = reduced_device(1.0, 150.0, 1e-3)
    ctrl = CompensatedImpedance(CompensatedParams(), device, Environment((
        Wall(position=0.0, stiffness=1e4, damping=10.0),)), 1e-3, delay)
    bound = guard.tunable_bounds(ctrl)[STIFFNESS]
    assert bound.method == guard.METHOD_EXACT
    for factor, stable in ((0.995, True), (1.005, False)):
        at = guard.with_value(ctrl, STIFFNESS, factor * bound.upper)
        exact = guard.check_controller(at)
        assert exact.method == guard.METHOD_EXACT and exact.stable is stable, factor
        assert guard.check_controller(at, method=guard.METHOD_POLES).stable is stable, factor


# -- method 2 on every architecture --------------------------------------------------------
@pytest.mark.parametrize("stiffness", [1e5, 1e6])
def test_every_architecture_is_judged_and_agrees_with_the_engine(stiffness):
    """Every registered architecture on the thesis device (current filter at 1000
    rad/s): each case covered is stable exactly when the engine's run does not grow;
    each case not covered is named in ``uncovered`` and allowed. A law that renders no
    wall (a pole at z = 1 in contact: nothing pushes back) is not judged by growth."""
    device = ideal(get_preset("kth-ballscrew").with_overrides({"current_filter_cutoff": 1e3}))
    judged = 0
    for name, cls in REGISTRY.items():
        dev = device.with_overrides({"force_sensor": True}) if cls.needs_force_sensor \
            else device
        ctrl = one_wall(name, dev, stiffness)
        verdict = guard.check_controller(ctrl)
        assert verdict.method in (guard.METHOD_EXACT, guard.METHOD_POLES, guard.METHOD_NONE)
        contact = [c for c in verdict.cases if c.case == "in contact with wall 0"]
        assert len(contact) == 1 and [c.case for c in verdict.cases][0] == "in free space"
        case = contact[0]
        if case.stable is None:
            assert any(case.case in u for u in verdict.uncovered) and verdict.warnings
            continue
        if abs(case.max_pole_magnitude - 1.0) < 1e-6:
            continue
        judged += 1
        assert case.stable is not grows(ctrl, ctrl.environment.objects[0]), name
        assert verdict.stable is all(c.stable is not False for c in verdict.cases)
    assert judged >= len(REGISTRY) - 3


def test_a_case_no_method_covers_is_allowed_and_named():
    """A wall beyond the end stop has no operating point: the case is not covered, the
    scene (stable in free space) is allowed and the warning names the case."""
    cls = get_architecture("open-loop-impedance")
    ctrl = cls(cls.Params(), get_preset("kth-ballscrew"),
               Environment((Wall(position=0.06, stiffness=1e5),)), 1e-3)
    verdict = guard.check_controller(ctrl)
    assert verdict.stable is True and verdict.method == guard.METHOD_POLES
    assert [c.stable for c in verdict.cases] == [True, None]
    assert verdict.warnings == [
        "the stability guard cannot judge the case in contact with wall 0: the wall at "
        "0.06 m lies at or beyond the device's end stop at 0.05 m: the handle cannot reach "
        "into it; it is allowed"]


def test_objects_without_a_linear_model_are_allowed_and_said():
    from hapticlab.environment.objects import Detents

    ctrl = one_wall("open-loop-impedance", get_preset("kth-ballscrew"), 1e3)
    ctrl = type(ctrl)(ctrl.params, ctrl.device, Environment((Detents(),)), 1e-3)
    verdict = guard.check_controller(ctrl)
    assert verdict.stable and verdict.uncovered == (
        "object 0 (a detents: no linear model; its force is bounded)",)
    assert guard.tunable_bounds(ctrl)["environment.0.peak_force"] == guard.Bound(
        None, None, guard.METHOD_NONE, "the guard has no linear model of this object")


# -- the example ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def example():
    ctrl = load_scenario(EXAMPLE).controller()
    return ctrl, guard.tunable_bounds(ctrl)


def test_the_examples_wall_bound_is_the_engines(example):
    ctrl, bounds = example
    bound = bounds[STIFFNESS]
    assert bound.method == guard.METHOD_POLES and bound.lower is None
    assert 1e6 < bound.upper < 3e6
    device = ideal(ctrl.device)
    for factor, unstable in ((0.9, False), (1.0, False), (1.02, True), (1.1, True)):
        k = factor * bound.upper
        assert grows(guard.with_value(ctrl, STIFFNESS, k), Wall(stiffness=k), device) \
            is unstable, factor
    # the figures, on the device as it is (friction and quantization kept)
    for k in (3e6, 1e7):
        at = guard.with_value(ctrl, STIFFNESS, k)
        assert grows(at, Wall(stiffness=k))
        assert not guard.check_controller(at).stable


def test_a_live_request_beyond_the_bound_is_refused_and_the_slider_ends_there(example):
    ctrl, bounds = example
    bound = bounds[STIFFNESS].upper
    hold = SafetyLimits(max_missed=1_000_000)  # a loaded machine's stall is not tested here
    with LiveRun(load_scenario(EXAMPLE), duration=60.0, safety=hold, wait="sleep") as run:
        sliders = {t["target"]: t for t in run.tunables()}
        s = sliders[STIFFNESS]
        assert s["bound_upper"] == bound and s["upper"] == bound and s["upper"] < 1e7
        assert s["bound_method"] == guard.METHOD_POLES and s["bound_lower"] is None
        assert sliders["environment.0.damping"]["bound_upper"] is None
        with pytest.raises(ParameterError) as err:
            run.set_tunable(STIFFNESS, 1e7)
        text = str(err.value)
        assert "\n" not in text
        assert text == (f"{STIFFNESS} = 10000000.0 is not allowed: must be a number from 10 "
                        f"to {bound:.6g} N/m (the range declared for it, ended at the "
                        "stability bound (linearised poles))")
        with pytest.raises(ParameterError, match=r"environment\.1\.stiffness = 3000000\.0 "
                                                 r"is not allowed: must be at most"):
            run.set_object(1, stiffness=3e6)
        below = bounds["controller.omega2"].lower
        with pytest.raises(ParameterError, match=rf"controller\.omega2 = {0.5 * below!r} is "
                                                 rf"not allowed: must be at least {below:.6g}"):
            run.set_params(omega2=0.5 * below)
        objects = list(run.controller.environment.objects)
        objects[0] = Wall(position=0.025, side=1, stiffness=1e7)
        with pytest.raises(ParameterError, match="stability bound"):
            run.set_scene(Environment(tuple(objects)))
        assert run.controller.environment.objects[0].stiffness == 1e6  # nothing changed
        run.set_tunable(STIFFNESS, 0.99 * bound, ramp_s=0.0)  # just under: accepted
        assert run.controller.environment.objects[0].stiffness == 0.99 * bound
        run.stop()
    assert run.summary["faults"] == []


def test_a_scenario_beyond_the_bound_needs_allow_unstable():
    hold = SafetyLimits(max_missed=1_000_000)  # a loaded machine's stall is not tested here
    run = LiveRun(load_scenario(BOUNCING), duration=0.2, safety=hold, wait="sleep")
    with pytest.raises(ParameterError, match=r"^the scenario is beyond the stability bound "
                                             r"\(linearised poles: in contact with wall \d: "
                                             r"max \|z\| = 1\.0\d+.*--allow-unstable"):
        run.start()
    assert run.views is None  # nothing was started
    with LiveRun(load_scenario(BOUNCING), duration=60.0, safety=hold, wait="sleep",
                 allow_unstable=True) as run:
        # beyond the bound it may move towards it (wall 1 keeps its largest pole) ...
        run.set_tunable(STIFFNESS, 1e5, ramp_s=0.0)
        assert run.controller.environment.objects[0].stiffness == 1e5
        # ... and not farther out
        with pytest.raises(ParameterError, match="environment.0.stiffness = 3000000.0 is not "
                                                 "allowed: .*stability bound"):
            run.set_tunable(STIFFNESS, 3e6)
        run.stop()
    assert any("it ran beyond the bound (allow_unstable)" in w
               for w in run.summary["warnings"])


def test_run_refuses_a_bouncing_scenario_in_one_line_and_runs_it_with_allow_unstable(
        capsys, monkeypatch):
    """The refusal is the command's words and status, in this process (tests/cli_support.py);
    the run it allows a real process (its loop)."""
    from cli_support import in_process

    env = dict(os.environ)
    cli = [sys.executable, "-m", "hapticlab.cli"]
    args = ["run", str(BOUNCING), "--duration", "0.2", "--wait", "sleep", "--max-missed", "1000000"]
    refused = in_process(capsys, monkeypatch, *args, check=False)
    assert refused.returncode == 2 and refused.stdout == ""
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1 and "beyond the stability bound" in lines[0]
    allowed = subprocess.run(cli + args + ["--allow-unstable", "--json"], capture_output=True,
                             text=True, env=env, timeout=300)
    assert allowed.returncode == 0, allowed.stderr
    summary = json.loads(allowed.stdout)
    assert any("beyond the bound" in w for w in summary["warnings"])
