"""What a live process pays before its first tick (issue 20, tranche 9).

What is checked, in one fresh process (as the loop's is):

* the live loop's process (:mod:`hapticlab.runtime.loop` with the ``sim`` driver's
  :mod:`hapticlab.runtime.sim_device`) imports what it runs, and not the offline engines:
  the 1-DoF engine's compiled loop (:mod:`hapticlab.engine.tick`), the batches, the
  n-joint tick (:mod:`hapticlab.engine.articulated_tick`, compiled at import, ~15 s of CPU
  on an empty cache) or the presets' mechanisms. Each was part of every live start;
* what the loop's tick calls is compiled, or loaded from the cache, by its warm-up
  (:meth:`hapticlab.runtime.loop.LoopCore.warm`), before the clock starts: ticks after the
  warm-up neither compile (numba's ``numba:compile`` event, raised on a cache miss only)
  nor add a signature to any of hapticlab's compiled functions (a cache load in a tick is
  a stall too). The real tick runs in lock step (tests/loop_harness.py);
* a 1-DoF command's check of its scenario file does not import the n-joint scenarios'
  module.

The lazy public names of :mod:`hapticlab.engine` are checked there too:
``from hapticlab.engine import simulate`` is the function, also after the submodule of
that name was imported.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: what the live loop's process must not import: none of it runs there
NOT_LIVE = ("hapticlab.engine.simulate", "hapticlab.engine.tick", "hapticlab.engine.batch",
            "hapticlab.engine.articulated_batch", "hapticlab.engine.articulated_tick",
            "hapticlab.engine.articulated_setup", "hapticlab.engine.one_dof_route",
            "hapticlab.device.presets", "hapticlab.mechanism.phantom",
            "hapticlab.mechanism.delta", "hapticlab.mechanism.five_bar",
            "hapticlab.scenario", "hapticlab.scenario_articulated")

#: a fresh process, as the loop's is: its imports, the engine's names, then the real tick
#: in lock step after its warm-up (every signature count of hapticlab's compiled functions
#: before and after, and numba's compile events during the ticks)
PROBE = f"""
import json, sys
sys.path.insert(0, {str(ROOT / "tests")!r})
import hapticlab.runtime.loop
import hapticlab.runtime.drivers.sim
import hapticlab.runtime.sim_device
loaded = [m for m in {list(NOT_LIVE)!r} if m in sys.modules]
live = "hapticlab.engine.articulated_period" in sys.modules
import hapticlab.engine.simulate
import hapticlab.engine as engine
from hapticlab.engine import Simulation, SimulationResult, simulate
same = [simulate is sys.modules["hapticlab.engine.simulate"].simulate,
        engine.simulate is simulate,
        Simulation is sys.modules["hapticlab.engine.simulation"].Simulation,
        SimulationResult is sys.modules["hapticlab.engine.result"].SimulationResult]

from numba.core import event
from numba.core.dispatcher import Dispatcher
from loop_harness import LockStep
from hapticlab.runtime.safety import SafetyLimits
from hapticlab.runtime.shared import I
from hapticlab.scenario import load_scenario

def signatures():
    return {{f"{{name}}.{{attr}}": len(value.overloads)
             for name, module in list(sys.modules.items()) if name.startswith("hapticlab")
             for attr, value in list(vars(module).items()) if isinstance(value, Dispatcher)}}

# a wall under a current loop, a hand that moves, then a view's drag
scenario = load_scenario({str(ROOT / "examples" / "wall_fast_current_filter.toml")!r})
h = LockStep(scenario, safety=SafetyLimits(max_missed=1_000_000))
before = signatures()
with event.install_recorder("numba:compile") as compiles:
    h.step(n=30)
    h.run.views.inputs[I["hand_target_m"]] = 0.005
    h.run.views.inputs[I["hand_active"]] = 1.0
    # past tick 250: the sim device makes its next 0.25 s block of the hand's tables and
    # held torque (SimDevice._make_block, compiled helpers) inside a tick
    h.step(n=260)
after = signatures()
ticks = h.core.k
h.close()

# the live command's check of its scenario file: a 1-DoF one, read without the n-joint
# scenarios' module (and the n-joint plant it imports)
from hapticlab.cli.common import one_dof_scenario
one_dof_scenario({str(ROOT / "examples" / "wall.toml")!r}, "run")
n_joint = "hapticlab.scenario_articulated" in sys.modules
print(json.dumps({{"n_joint": n_joint, "loaded": loaded, "live": live,
                  "same": same, "ticks": ticks,
                  "compiles": len(compiles.buffer),
                  "added": {{k: v for k, v in after.items() if before.get(k) != v}},
                  "warmed": [before.get("hapticlab.engine.articulated_period." + f, 0)
                             for f in ("period_step_exact", "sense_tick_exact")]}}))
"""


@pytest.fixture(scope="module")
def probe() -> dict:
    run = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         cwd=ROOT, timeout=600)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_the_live_process_imports_no_offline_engine_and_the_engine_names_stay(probe):
    assert probe["live"]  # the probe did import the live pieces
    assert probe["loaded"] == []
    assert probe["same"] == [True, True, True, True]


def test_ticks_after_the_warm_up_compile_nothing(probe):
    """290 ticks of the real tick and the simulated device after :meth:`LoopCore.warm`: a
    hand that moves, then a view's drag, past the tick that makes the sim device's second
    block (its default 0.25 s at 1 kHz: tick 250)."""
    assert probe["ticks"] == 290
    assert probe["warmed"][0] >= 1 and probe["warmed"][1] >= 1  # loaded by the warm-up
    assert probe["compiles"] == 0
    assert probe["added"] == {}


def test_a_one_dof_command_reads_its_scenario_without_the_n_joint_module(probe):
    """``hapticlab run``'s (and the 1-DoF analyses') check that the file is not an n-joint
    scenario: 0.9 s of CPU a command when it imported the n-joint module to ask; an
    n-joint file is still refused (tests/test_bad_input.py)."""
    assert probe["n_joint"] is False
