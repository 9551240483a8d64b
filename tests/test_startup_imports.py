"""Start-up: a simulation imports what it runs, and nothing it does not (issue 10).

Measured by bench/bench_startup.py; here the modules a run leaves in
``sys.modules`` are checked in a fresh process, so that an import moved back to
module level (python-control with scipy.signal and matplotlib was 0.9 s of every
``simulate``) fails a test rather than slowing every command.
"""

from __future__ import annotations

import importlib
import inspect
import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import hapticlab.controllers as controllers
from hapticlab.controllers import REGISTRY
from hapticlab.controllers.base import Controller

ROOT = Path(__file__).resolve().parent.parent

PROBE = """
import json, sys
from hapticlab.cli import main
code = main(["simulate", sys.argv[1], "--json"])
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""


def _modules_after_simulate(tmp_path) -> set[str]:
    scenario = tmp_path / "wall.toml"
    scenario.write_text("""
[device]
preset = "kth-ballscrew"
[controller]
architecture = "current-loop-impedance"
[operator]
type = "hand"
motion = { type = "sine", amplitude = 0.035, frequency = 0.5 }
[simulation]
duration = 0.5
""")
    run = subprocess.run([sys.executable, "-c", PROBE, str(scenario)], capture_output=True,
                         text=True, timeout=600, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["code"] == 0
    return set(out["modules"])


def test_simulate_imports_neither_python_control_nor_plotting_nor_other_laws(tmp_path):
    modules = _modules_after_simulate(tmp_path)
    assert "hapticlab.controllers.current_loop_impedance" in modules  # it ran that one
    for heavy in ("control", "scipy.signal", "matplotlib", "scipy.optimize",
                  "scipy.integrate"):
        assert heavy not in modules, heavy
    for other in ("adaptive_compensation", "disturbance_observer", "lqr_admittance",
                  "admittance_law", "voltage_profile"):
        assert f"hapticlab.controllers.{other}" not in modules, other
    # the n-joint scenarios' module is not a 1-DoF run's. The n-joint plant's kernels
    # (hapticlab.engine.articulated_plant) are, since
    # issue 20 put simulate() on the n-joint tick (engine/one_dof_route.py): it steps the
    # 1-DoF device as one joint, so that cost is the switch's, not an import moved back
    # (measured: importing engine.one_dof_route after a scenario's load, ~0.3 s of CPU on
    # a warm kernel cache)
    assert "hapticlab.scenario_articulated" not in modules
    assert "hapticlab.engine.articulated_tick" in modules  # the tick it ran


def test_every_architecture_class_is_registered_under_its_name():
    """The registry's table is one line per architecture; every concrete controller class
    in the package must be in it, under the name the class declares."""
    found = {}
    for info in pkgutil.iter_modules(controllers.__path__):
        module = importlib.import_module(f"hapticlab.controllers.{info.name}")
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if (issubclass(cls, Controller) and cls.__module__ == module.__name__
                    and not inspect.isabstract(cls) and "name" in vars(cls)):
                found[cls.name] = cls
    assert found, "no controller classes found"
    assert set(found) == set(REGISTRY)
    for name, cls in found.items():
        assert REGISTRY[name] is cls
    assert "no-such-architecture" not in REGISTRY
