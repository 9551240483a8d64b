"""pytest plugin: applies MUTANT (an index into mutants.MUTANTS, or -1: none) to the
module's source and runs articulated_hand in pure Python (its njit stripped); the mutants
are MUTANTS_DIR's mutants.py (default: this folder's)."""
import importlib
import inspect
import os
import sys

sys.path.insert(0, os.environ.get("MUTANTS_DIR") or os.path.dirname(os.path.abspath(__file__)))
from mutants import MUTANTS

index = int(os.environ.get("MUTANT", "-1"))
hand = importlib.import_module("hapticlab.engine.articulated_hand")
setup = importlib.import_module("hapticlab.engine.articulated_setup")
source = {m: inspect.getsource(importlib.import_module(m)) for m in (hand.__name__, setup.__name__)}
if index >= 0:
    module, old, new, note = MUTANTS[index]
    assert source[module].count(old) == 1, (index, note, source[module].count(old))
    source[module] = source[module].replace(old, new)
if os.environ.get("PURE", "1") == "1":
    text = source[hand.__name__].replace("@nb.njit(cache=True)\n", "")
    exec(compile(text, hand.__file__, "exec"), hand.__dict__)
    for name in ("HandMotion", "hand_tables", "held_torque_grid", "motion_torque", "run_hand"):
        setattr(setup, name, getattr(hand, name))
if index >= 0 and MUTANTS[index][0] == setup.__name__:
    fn = inspect.getsource(setup._parts)
    module, old, new, note = MUTANTS[index]
    exec(compile(fn.replace(old, new), setup.__file__, "exec"), setup.__dict__)
