"""Mutants of the run set-up's hand pass (issue 20, tranche 11).

``python tools/mutate_hand/run.py [--from DIR] [index ...]`` from the repository root:
each mutant of mutants.py (DIR's: ``--from tools/mutate_blocks`` for the blocked pass's)
runs the tests in ``FILES`` with the module as pure Python (mutant_plugin.py) and prints
KILLED (the first failing test) or SURVIVED; index -1 is the baseline.
"""

import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
args = sys.argv[1:]
MUTANTS_DIR = os.path.abspath(args[1]) if args[:1] == ["--from"] else HERE
args = args[2:] if args[:1] == ["--from"] else args
sys.path.insert(0, MUTANTS_DIR)

from mutants import MUTANTS  # noqa: E402 (beside this file, or in --from's folder)

FILES = [["tests/test_run_hand.py"],
         ["tests/test_hand_tables.py", "tests/test_batch_setup_shared.py"]]
env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.join(ROOT, "src"), HERE]),
           MUTANTS_DIR=MUTANTS_DIR)
which = [int(a) for a in args] or range(-1, len(MUTANTS))
for i in which:
    if i >= 0:
        import importlib
        import inspect
        m, old, new, note = MUTANTS[i]
        assert inspect.getsource(importlib.import_module(m)).count(old) == 1, (i, note)
    note = "baseline" if i < 0 else MUTANTS[i][3]
    killed = None
    t0 = time.time()
    for files in FILES:
        r = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p",
                            "no:cacheprovider", "-n", "0", "-p", "mutant_plugin", *files],
                           env=dict(env, MUTANT=str(i)), capture_output=True, text=True,
                           cwd=ROOT)
        if r.returncode != 0:
            lines = [line for line in r.stdout.splitlines()
                     if line.startswith(("FAILED", "ERROR"))]
            killed = lines[0] if lines else r.stdout[-300:]
            break
    verdict = "KILLED " + killed if killed else "SURVIVED"
    print(f"{i:3d} {note!r}: {verdict} ({time.time() - t0:.0f} s)", flush=True)
