"""Fill numba's kernel cache once, before the pytest workers start (``.ci/run``).

On a cold cache every process that imports a module with an eagerly compiled kernel
(``nb.njit(signature, cache=True)``: the control laws, the tick, batch, the live step,
the n-joint plant) compiles it at import. Each pytest-xdist worker imports every test
module while it collects, so the two workers compiled the same kernels side by side, and
every ``hapticlab`` subprocess a test started before a worker had written them compiled
them a third time. Measured on this project's 2-core machine (load ~17, user CPU): a
cold ``pytest --collect-only`` 109 s, a warm one 10.4 s; of the 109 s, importing
``hapticlab.engine.articulated_plant`` alone took 66 s (when its functions were eager).

``python tests/warm_kernels.py SHARE`` imports the modules of one share, so that two
processes fill the cache side by side without compiling the same kernel twice:

* ``articulated``: the n-joint plant and what imports it (the larger share);
* ``rest``: every other module of the package;
* ``all``: both, in one process.

The n-joint plant's functions are compiled on first use for their declared signature
(``articulated_plant._deferred``: its import compiles nothing, so that a live process
loads only what it runs): each share compiles every such function of its modules too
(:func:`compile_deferred`), else every worker compiled the plant on its own at its first
n-joint run (~53 s of CPU cold; the reviewer's measurement, issue 20 tranche 9). A
kernel compiled lazily (on its first call, for the types of that call) is compiled by
the first test that calls it, as before. Nothing is asserted here: the tests run on the
cache this fills exactly as on one they fill themselves (numba keys each kernel by the
package's sources, ``hapticlab._numba_cache``).
"""

from __future__ import annotations

import ast
import importlib
import sys
from pathlib import Path

import hapticlab

#: the n-joint plant: the largest compile, which the ``articulated`` share makes first
PLANT = "hapticlab.engine.articulated_plant"


def _module_level_imports(name: str, path: Path, modules: set[str]) -> set[str]:
    """The package modules ``name`` imports when it is imported: its module-level
    ``import`` statements (under ``if``/``try`` too, but not ``if TYPE_CHECKING:``);
    imports inside functions run later and compile nothing at import."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()

    def visit(body):
        for node in body:
            if isinstance(node, ast.If):
                if "TYPE_CHECKING" not in ast.unparse(node.test):
                    visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                visit(node.body)
            elif isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")
                    parts = parts[:len(parts) - node.level + 1]
                    base = ".".join(parts + ([node.module] if node.module else []))
                for a in node.names:
                    found.add(f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base)

    visit(ast.parse(path.read_text(), str(path)).body)
    out = set()
    for target in found:
        while target not in modules and "." in target:
            target = target.rpartition(".")[0]
        if target in modules:
            out.add(target)
    return out


def _package_modules() -> dict[str, Path]:
    root = Path(hapticlab.__file__).parent
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if parts[-1] != "__main__":
            out[".".join(parts)] = path
    return out


def modules(share: str) -> list[str]:
    """The package's modules in ``share`` (module docstring): ``articulated`` is the
    plant and every module that imports it (directly or not) when imported, so that the
    ``rest`` share never compiles the plant beside it."""
    files = _package_modules()
    names = set(files)
    graph = {n: _module_level_imports(n, p, names) for n, p in files.items()}
    needs_plant: dict[str, bool] = {}

    def reaches(n, seen=()):
        if n == PLANT:
            return True
        if n not in needs_plant:
            needs_plant[n] = any(reaches(t, seen + (n,)) for t in graph[n] if t not in seen)
        return needs_plant[n]

    articulated = sorted(n for n in names if reaches(n))
    articulated.remove(PLANT)
    if share == "articulated":
        return [PLANT, *articulated]
    if share == "rest":
        return sorted(names - set(articulated) - {PLANT})
    if share == "all":
        return sorted(names)
    raise SystemExit(f"warm_kernels: share = {share!r} is not allowed: must be one of "
                     "articulated, rest, all")


def compile_deferred(module) -> int:
    """Compile (or load from the cache) each function of ``module`` whose compile waits for
    its first use (``deferred_signature``, ``articulated_plant._deferred``), for that
    signature; the number compiled."""
    count = 0
    for obj in list(vars(module).values()):
        signature = getattr(obj, "deferred_signature", None)
        if signature is not None and getattr(obj, "_can_compile", False):
            obj.compile(signature)
            obj.disable_compile()
            count += 1
    return count


def warm_route() -> None:
    """Short runs of ``simulate`` (the one tick at n = 1) on a moving hand, a force and a
    multisine grasp, so that what a route run compiles on its first call (the hand's pass,
    by blocks or on the grid, and its helpers: lazily compiled, ``cache=True``) is
    compiled here once, not in each worker and in each subprocess that starts before a
    worker has written it (tranche 11's CI: a worker's first route run took 16.6 s, and
    the workers' phase grew by a minute when the blocked pass came)."""
    import dataclasses

    from hapticlab.analysis.impedance_identification import GraspedForce
    from hapticlab.engine import simulate
    from hapticlab.scenario import load_scenario
    from hapticlab.signals import Multisine

    examples = Path(__file__).resolve().parent.parent / "examples"
    for name in ("wall.toml", "push_wall.toml"):
        sc = load_scenario(examples / name)
        sim = dataclasses.replace(sc.simulation, duration=0.02)
        simulate(sc.device, sc.controller(), sc.operator, sim)
    grasp = GraspedForce(Multisine(0.1, 1.0, 10.0, 4, 1.0), 100.0, 1.0)
    simulate(sc.device, sc.controller(), grasp, sim)


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python tests/warm_kernels.py articulated|rest|all", file=sys.stderr)
        return 2
    for name in modules(argv[0]):
        compile_deferred(importlib.import_module(name))
    if argv[0] in ("articulated", "all"):
        warm_route()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
