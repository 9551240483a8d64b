"""One in-process mutant: ``PYTHONPATH=src python tools/mutate_inproc.py MODULE FUNC 'OLD'
'NEW' TEST...`` replaces OLD by NEW once in FUNC's source (``Class.method`` for a method),
executes the edited source into its module (or class), and runs the tests in this process:
the compiled kernels stay cached, since no file changes. Prints ``MUTANT rc=...``: rc 0 is
a survivor."""
import importlib
import inspect
import sys
import textwrap

import pytest

mod_name, func, old, new, *tests = sys.argv[1:]
mod = importlib.import_module(mod_name)
obj = mod
for part in func.split("."):
    obj = getattr(obj, part)
src = textwrap.dedent(inspect.getsource(obj))
assert src.count(old) >= 1, f"not found: {old}"
src = src.replace(old, new, 1)
if "." in func:
    owner, method = func.split(".")
    namespace = dict(vars(mod))
    exec(src, namespace)
    setattr(getattr(mod, owner), method, namespace[method])
else:
    exec(src, mod.__dict__)
rc = pytest.main(["-x", "-q", "-p", "no:cacheprovider", "-n", "0", *tests])
print(f"MUTANT rc={rc} :: {func}: {old} -> {new}")
