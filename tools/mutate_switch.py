"""In-process mutants of the switch (helper "switch", issue 20 tranche 11).

Each mutant replaces one function's code object (``f.__code__``) with that of an edited
copy of its source, exec'd in the function's own module namespace, so every reference
to the function (``hapticlab.engine.simulate``, a test's ``from ... import``) runs the
mutant; then pytest runs the named tests in this process (no recompile: the edits are
in Python). Usage, from the repository root: ``PYTHONPATH=src python
tools/mutate_switch.py MUTANT_ID TEST...``; prints KILLED or SURVIVED.
"""

from __future__ import annotations

import importlib
import inspect
import sys
import textwrap

import pytest

MUTANTS = {
    # simulate(): the simulation dropped (the default one runs)
    "sim-drop": ("hapticlab.engine.simulate", "simulate",
                 "return simulate_on_tick(device, controller, operator, simulation)",
                 "return simulate_on_tick(device, controller, operator, None)"),
    # simulate(): the switch reverted (the 1-DoF loop runs)
    "sim-revert": ("hapticlab.engine.simulate", "simulate",
                   "return simulate_on_tick(device, controller, operator, simulation)",
                   "return simulate_one_dof_loop(device, controller, operator, simulation)"),
    # simulate(): the simulation's start dropped on the way
    "sim-start": ("hapticlab.engine.simulate", "simulate",
                  "return simulate_on_tick(device, controller, operator, simulation)",
                  "import dataclasses\n    return simulate_on_tick(device, controller, "
                  "operator, simulation and dataclasses.replace(simulation, "
                  "initial_position=0.0))"),
    # simulate(): each other field of the simulation dropped on the way (its default)
    **{f"sim-{field}": ("hapticlab.engine.simulate", "simulate",
                        "return simulate_on_tick(device, controller, operator, simulation)",
                        "import dataclasses\n    return simulate_on_tick(device, controller, "
                        "operator, simulation and dataclasses.replace(simulation, "
                        f"{field}={default!r}))")
       for field, default in (("substeps", 10), ("seed", 0), ("force_ramp_time", 0.0),
                              ("port_work", False), ("duration", 2.0))},
    # simulate_batch(): the starts dropped
    "batch-starts": ("hapticlab.engine.batch", "simulate_batch",
                     "simulation, initial_positions, keep)",
                     "simulation, None, keep)"),
    # simulate_batch(): keep fixed at its default
    "batch-keep-pos": ("hapticlab.engine.batch", "simulate_batch",
                       "simulation, initial_positions, keep)",
                       "simulation, initial_positions, 'positions')"),
    # simulate_batch(): keep fixed at results
    "batch-keep-res": ("hapticlab.engine.batch", "simulate_batch",
                       "simulation, initial_positions, keep)",
                       "simulation, initial_positions, 'results')"),
    # simulate_batch(): the simulation replaced by a default one of its duration
    "batch-sim": ("hapticlab.engine.batch", "simulate_batch",
                  "simulation, initial_positions, keep)",
                  "type(simulation)(duration=simulation.duration), initial_positions, keep)"),
    # simulate_batch(): the switch reverted (the 1-DoF loop's batch runs)
    "batch-revert": ("hapticlab.engine.batch", "simulate_batch",
                     "return simulate_batch_on_tick(",
                     "return simulate_batch_one_dof_loop("),
}


def apply(mutant: str) -> None:
    module_name, function_name, old, new = MUTANTS[mutant]
    module = importlib.import_module(module_name)
    function = getattr(module, function_name)
    source = textwrap.dedent(inspect.getsource(function))
    assert source.count(old) == 1, (mutant, old)
    namespace = dict(vars(module))
    exec(compile(source.replace(old, new), f"<mutant {mutant}>", "exec"), namespace)
    function.__code__ = namespace[function_name].__code__


if __name__ == "__main__":
    mutant, tests = sys.argv[1], sys.argv[2:]
    apply(mutant)
    code = pytest.main(["-q", "-x", "-p", "no:cacheprovider", "-n", "0", *tests])
    print(f"MUTANT {mutant}: {'KILLED' if code != 0 else 'SURVIVED'} (pytest exit {code})")
