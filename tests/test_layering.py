"""The package's import layers, read from the source: no circles, and every import points
down the declared order (docs/architecture.md draws the same table).

Every ``import`` and ``from ... import`` of every module under ``src/hapticlab`` is read
with :mod:`ast`: module-level, inside functions and methods, under ``if TYPE_CHECKING:``
alike (an import deferred into a function is still a dependency: it only moves the cost to
the first call). A relative import is resolved against the importing module's package,
and ``from PACKAGE import NAME`` names the module ``PACKAGE.NAME`` where that is a module.
The units are the package's top-level modules and subpackages (``hapticlab.engine``,
``hapticlab.compare``, ...); the root ``hapticlab/__init__.py`` is the public facade, which
may reach any layer below the command line, and which only the command line and the live
half (for the version) import.

A unit is a node, an import between two units an edge. The test asserts:

- (a) the graph has no cycle (a strongly connected component of more than one unit is
  reported with the module-level imports that close it);
- (b) every edge goes from a unit to one in a lower layer of :data:`LAYERS`, or within one
  layer between units that the layer lists in order (a unit may import those listed before
  it in its own layer, never after);
- (c) no unit imports ``hapticlab.cli``, whatever its layer: the command line is the top.

The graph is built here from the files alone (nothing of hapticlab is imported), a separate
reading of the code from the one Python does when it runs it.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src"
PACKAGE = "hapticlab"

#: the layers, lowest first; within a layer, a unit may import only those listed before it.
#: Each row: (layer name, its units, what the layer is for).
LAYERS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    ("foundation", ("errors", "_numba_cache", "_blas", "params", "timing", "progress",
                    "layout", "process_exit", "compiled"),
     "errors, declared parameters, periods, packed layouts, progress bars, the numba cache, "
     "the processes' exit, jitted functions by their address"),
    ("models", ("mechanism", "device", "signals", "operator", "environment", "tunables"),
     "the mechanism and device models, the hand and its signals, the environment"),
    ("control", ("controllers",), "the laws, architectures and their registry"),
    ("engine", ("engine", "scenario_checks", "scenario_articulated", "scenario"),
     "the offline engine and batch engine, scenario files"),
    ("drawing", ("plots", "plotting"), "matplotlib figures of results and studies"),
    ("analysis", ("analysis",), "stability bounds, impedance, Z-width, loop models"),
    ("studies", ("compare", "compare_report", "sweep", "tune"),
     "compare, its report, sweeps, tuning"),
    ("live", ("runtime", "view"), "the live loop, drivers, servers, recordings; its view"),
    ("facade", ("__init__",), "hapticlab's public names (get_preset, __version__)"),
    ("command line", ("cli", "__main__"), "the parser, one module per command, common"),
)

#: the one import from below the facade into it: the live run stamps its recordings with
#: the package's version (runtime/live.py, ``from .. import __version__``)
FACADE_READERS = {("runtime", "__init__")}

LAYER_OF = {unit: i for i, (_, units, _) in enumerate(LAYERS) for unit in units}
ORDER_IN_LAYER = {unit: j for _, units, _ in LAYERS for j, unit in enumerate(units)}


def module_files(root: Path = SRC / PACKAGE) -> dict[str, Path]:
    """``{dotted module name: file}`` of every module of the package (a package is its
    ``__init__.py``)."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imports_of(name: str, path: Path, modules: set[str]) -> list[tuple[str, int]]:
    """``(imported module, line)`` for every import in the file, module-level or not,
    resolved to a module of the package where it names one (others dropped)."""
    is_package = path.name == "__init__.py"
    package = name if is_package else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                if node.level > 1:
                    base = base[:-(node.level - 1)]
                base_name = ".".join(base + ([node.module] if node.module else []))
            else:
                base_name = node.module or ""
            # `from P import M` names the module P.M where there is one, else P itself
            targets = [f"{base_name}.{a.name}" if f"{base_name}.{a.name}" in modules
                       else base_name for a in node.names]
        else:
            continue
        for target in targets:
            if target == PACKAGE or target.startswith(PACKAGE + "."):
                # `import hapticlab.a.b` loads hapticlab.a.b: its nearest known module
                while target not in modules and "." in target:
                    target = target.rpartition(".")[0]
                found.append((target, node.lineno))
    return sorted(set(found))


def unit_of(module: str) -> str:
    """``hapticlab.engine.tick`` -> ``engine``; the root package -> ``__init__``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def import_graph(root: Path = SRC / PACKAGE) -> dict[tuple[str, str], list[str]]:
    """``{(importing unit, imported unit): ["module:line -> module", ...]}`` between
    distinct units."""
    files = module_files(root)
    edges: dict[tuple[str, str], list[str]] = defaultdict(list)
    for name, path in files.items():
        for target, line in imports_of(name, path, set(files)):
            a, b = unit_of(name), unit_of(target)
            if a != b:
                edges[(a, b)].append(f"{name}:{line} -> {target}")
    return dict(edges)


def strongly_connected(nodes, edges) -> list[list[str]]:
    """Tarjan's strongly connected components of the directed graph (Tarjan 1972), those
    of more than one node: each one a circle of imports."""
    succ = defaultdict(list)
    for a, b in edges:
        succ[a].append(b)
    index, low, on_stack, stack, out, counter = {}, {}, set(), [], [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in succ[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return out


def cycles(graph) -> list[str]:
    nodes = {u for edge in graph for u in edge}
    found = []
    for component in strongly_connected(nodes, graph):
        inside = [f"  {a} -> {b}: {graph[(a, b)][0]}" for a, b in sorted(graph)
                  if a in component and b in component]
        found.append(f"circle {{{', '.join(component)}}}:\n" + "\n".join(inside))
    return found


def violations(graph) -> list[str]:
    """Edges that point up the layers, or sideways to a unit listed later in the layer,
    or into the command line; and units the table does not place."""
    out = []
    for (a, b), where in sorted(graph.items()):
        for unit in (a, b):
            if unit not in LAYER_OF:
                out.append(f"{unit} is in no layer of LAYERS (test_layering.py): place it")
        if a not in LAYER_OF or b not in LAYER_OF:
            continue
        if b == "cli" and a not in ("cli", "__main__"):
            out.append(f"{a} imports the command line: {where[0]}")
        elif (a, b) in FACADE_READERS:
            continue
        elif LAYER_OF[b] > LAYER_OF[a] or (LAYER_OF[b] == LAYER_OF[a]
                                           and ORDER_IN_LAYER[b] > ORDER_IN_LAYER[a]):
            out.append(f"{a} ({LAYERS[LAYER_OF[a]][0]}) imports {b} "
                       f"({LAYERS[LAYER_OF[b]][0]}), above it: {where[0]}")
    return sorted(set(out))


@pytest.fixture(scope="module")
def graph():
    return import_graph()


def test_the_reader_finds_imports_at_every_depth(tmp_path):
    """The reader on a package written here: a module-level import, a relative one two
    levels up, one inside a method and one under TYPE_CHECKING, and ``from P import M``
    naming a module."""
    pkg = tmp_path / PACKAGE
    (pkg / "a").mkdir(parents=True)
    (pkg / "b").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a" / "__init__.py").write_text("")
    (pkg / "b" / "__init__.py").write_text("")
    (pkg / "b" / "deep.py").write_text("X = 1\n")
    (pkg / "c.py").write_text("")
    (pkg / "a" / "m.py").write_text(
        "from typing import TYPE_CHECKING\nimport os\n"
        "from ..b import deep\n"
        "if TYPE_CHECKING:\n    from hapticlab import c\n"
        "class K:\n    def f(self):\n        from ..b.deep import X\n        return X\n")
    graph = import_graph(pkg)
    assert sorted(graph) == [("a", "b"), ("a", "c")]
    assert sorted(graph[("a", "b")]) == ["hapticlab.a.m:3 -> hapticlab.b.deep",
                                         "hapticlab.a.m:8 -> hapticlab.b.deep"]
    assert graph[("a", "c")] == ["hapticlab.a.m:5 -> hapticlab.c"]


def test_tarjan_finds_the_circles_and_only_them():
    """A graph drawn by hand: one circle of three, one of two, a tail into each."""
    edges = {("a", "b"), ("b", "c"), ("c", "a"), ("c", "d"), ("d", "e"), ("e", "d"),
             ("f", "a")}
    nodes = {u for e in edges for u in e}
    assert sorted(strongly_connected(nodes, edges)) == [["a", "b", "c"], ["d", "e"]]
    assert strongly_connected(nodes, edges - {("c", "a"), ("e", "d")}) == []


def test_the_rules_on_edges_drawn_by_hand():
    """Down a layer, and back along a row, are allowed; up a layer, forward along a row,
    into the command line, and into an unplaced unit are not."""
    allowed = {("engine", "controllers"): ["e"], ("tune", "sweep"): ["t"],
               ("compare_report", "compare"): ["r"], ("runtime", "__init__"): ["v"],
               ("__main__", "cli"): ["m"]}
    assert violations(allowed) == []
    assert violations({("sweep", "tune"): ["s:1 -> t"]}) == [
        "sweep (studies) imports tune (studies), above it: s:1 -> t"]
    assert violations({("controllers", "engine"): ["c:2 -> e"]}) == [
        "controllers (control) imports engine (engine), above it: c:2 -> e"]
    assert violations({("view", "cli"): ["v:3 -> c"]}) == [
        "view imports the command line: v:3 -> c"]
    assert violations({("analysis", "nowhere"): ["a:4 -> n"]}) == [
        "nowhere is in no layer of LAYERS (test_layering.py): place it"]


def test_the_package_has_no_circles(graph):
    assert cycles(graph) == [], "\n".join(cycles(graph))


def test_every_import_points_down_the_layers(graph):
    assert violations(graph) == [], "\n".join(violations(graph))


def test_nothing_below_the_command_line_imports_it(graph):
    """runtime, sweep, tune and view (and every other unit) never import the cli package:
    their command-line entry points live in hapticlab.cli's command modules."""
    into_cli = [w for (a, b), where in graph.items() if b == "cli" and a != "__main__"
                for w in where]
    assert into_cli == []


#: circles between modules inside one unit, known and left for that unit's owners: the
#: controllers package's __init__ imports base (its Controller), and base imports the
#: package back inside ``_reduce_class`` (``resolve_in_folder``, to unpickle a plug-in)
KNOWN_MODULE_CIRCLES = [["hapticlab.controllers", "hapticlab.controllers.base",
                         "hapticlab.controllers.current_loop_impedance",
                         "hapticlab.controllers.impedance_law",
                         "hapticlab.controllers.open_loop_impedance",
                         "hapticlab.controllers.voltage_profile"]]


def module_circles(root: Path = SRC / PACKAGE) -> list[list[str]]:
    """The strongly connected components of the graph of modules (not units)."""
    files = module_files(root)
    edges = {(name, target) for name, path in files.items()
             for target, _ in imports_of(name, path, set(files)) if target != name}
    return strongly_connected(set(files), edges)


def test_no_new_circles_between_modules():
    """Inside a unit too (sweep.run and sweep.dist imported each other): no circle of
    modules but the known one of :data:`KNOWN_MODULE_CIRCLES`."""
    found = module_circles()
    assert [c for c in found if c not in KNOWN_MODULE_CIRCLES] == []


def test_every_unit_is_placed_once():
    placed = [u for _, units, _ in LAYERS for u in units]
    assert len(placed) == len(set(placed))
    present = {unit_of(m) for m in module_files()}
    assert present - set(placed) == set(), "place these units in LAYERS"


def test_the_docs_draw_the_same_layers():
    """docs/architecture.md's table lists the layers of :data:`LAYERS`, in order, with
    their units."""
    text = (SRC.parent / "docs" / "architecture.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| ") and "`" in line]
    for (name, units, _), row in zip(reversed(LAYERS), rows, strict=False):
        assert row.split("|")[1].strip() == name, row
        for unit in units:
            assert f"`{unit}`" in row, (unit, row)
    assert len(rows) >= len(LAYERS)


@pytest.mark.parametrize("module,command", [
    ("device_server", "device-server"), ("board_emulator", "board-emulator"),
    ("replay", "replay"), ("recording", "export")])
def test_a_runtime_module_run_as_a_script_names_its_command(module, command):
    """The runtime modules no longer start the command line (which would be an import of
    it): ``python -m hapticlab.runtime.MODULE`` says which command to run, in one line,
    with the command line's status for bad use, 2; and the command it names exists."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", f"hapticlab.runtime.{module}", "--help"],
                         capture_output=True, text=True, timeout=120)
    assert (out.returncode, out.stdout) == (2, "")
    assert out.stderr.count("\n") == 1 and out.stderr.startswith("hapticlab: error: ")
    assert f"`hapticlab {command} ...`" in out.stderr
    named = subprocess.run([sys.executable, "-m", "hapticlab", command, "--help"],
                           capture_output=True, text=True, timeout=120)
    assert named.returncode == 0 and named.stdout.startswith(f"usage: hapticlab {command}")
