"""Fill numba's kernel cache once, before the pytest workers start (``.ci/run``).

On a cold cache every process that imports a module with an eagerly compiled kernel
(``nb.njit(signature, cache=True)``: the control laws, the tick, batch, the live step,
the n-joint plant) compiles it at import. Each pytest-xdist worker imports every test
module while it collects, so the two workers compiled the same kernels side by side, and
every ``hapticlab`` subprocess a test started before a worker had written them compiled
them a third time. Measured on this project's 2-core machine (load ~17, user CPU): a
cold ``pytest --collect-only`` 109 s, a warm one 10.4 s; of the 109 s, importing
``hapticlab.engine.articulated_plant`` alone takes 66 s.

``python tests/warm_kernels.py SHARE`` imports the modules of one share, so that two
processes fill the cache side by side without compiling the same kernel twice:

* ``articulated``: the n-joint plant and what imports it (the larger share);
* ``rest``: every other module of the package;
* ``all``: both, in one process.

A kernel compiled lazily (on its first call, for the types of that call) is compiled by
the first test that calls it, as before. Nothing is asserted here: the tests run on the
cache this fills exactly as on one they fill themselves (numba keys each kernel by the
package's sources, ``hapticlab._numba_cache``).
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

import hapticlab

#: the modules of the ``articulated`` share: the n-joint plant and its importers
ARTICULATED = ("hapticlab.engine.articulated_plant", "hapticlab.engine.articulated_run",
               "hapticlab.scenario_articulated")


def modules(share: str) -> list[str]:
    """The package's modules in ``share`` (module docstring), sorted."""
    names = sorted(m.name for m in pkgutil.walk_packages(hapticlab.__path__, "hapticlab.")
                   if not m.name.endswith("__main__"))
    if share == "articulated":
        return [n for n in ARTICULATED if n in names]
    if share == "rest":
        return [n for n in names if n not in ARTICULATED]
    if share == "all":
        return names
    raise SystemExit(f"warm_kernels: share = {share!r} is not allowed: must be one of "
                     "articulated, rest, all")


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python tests/warm_kernels.py articulated|rest|all", file=sys.stderr)
        return 2
    for name in modules(argv[0]):
        importlib.import_module(name)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
