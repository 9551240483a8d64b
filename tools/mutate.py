#!/usr/bin/env python
"""One-line mutation testing for hapticlab's control laws and analysis (issue 7).

Each mutant changes one token on one line of one file: a ``+`` becomes ``-`` (and
back), ``*`` becomes ``/``, a number is doubled (a float also multiplied by 10),
a comparison is replaced (``<`` by ``<=`` or ``>``, ``==`` by ``!=``), a unary
minus is dropped, ``+=`` becomes ``-=``, ``max`` becomes ``min``, ``True``
becomes ``False``. Docstrings, comments and strings are never touched. Each
mutant runs, in a temporary copy of the tree (never the working tree), the
fast tests chosen for its file with ``pytest -x``. By default only the lines of
the functions that compute a law or its coefficients are mutated (the kernels,
``terms``, ``pack*``, the designs), less validation that only raises;
``--all-lines`` mutates everything: a failure kills it, a pass
means it survived. The survivors are written as a Markdown table and a JSON
file.

Stale kernels are impossible: a mutant in a file that a file with compiled code
imports from (its helpers are inlined, its constants frozen into the kernels)
runs with a fresh, private numba cache keyed by the sources' hash
(:mod:`hapticlab._numba_cache`); a mutant in any other file cannot change
another file's kernel and shares a cache warmed once by the unmutated tree,
under numba's own per-file stamp (a hash of the file's content), which
recompiles the mutated file's own kernels.

Usage (from the repository root)::

    python tools/mutate.py                          # controllers/ and analysis/
    python tools/mutate.py src/hapticlab/controllers --jobs 2 --budget 1800
    python tools/mutate.py --list                   # the mutants, without running

``--budget`` (s) stops starting new mutants when spent (the table says how many
ran); ``--timeout`` (s) per mutant counts a hung mutant as killed ("timeout").
"""

from __future__ import annotations

import argparse
import ast
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tokenize
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "src" / "hapticlab"
DEFAULT_PATHS = ("src/hapticlab/controllers", "src/hapticlab/analysis")

#: the fast tests that pin each file (by path relative to src/hapticlab); first match wins
TESTS = (
    ("controllers/current_loop", ["test_law_terms.py", "test_current_loop.py"]),
    ("controllers/disturbance_observer", ["test_law_terms.py", "test_robust_optimal.py"]),
    ("controllers/lqr_admittance", ["test_law_terms.py", "test_robust_optimal.py"]),
    ("controllers/adaptive", ["test_law_terms.py", "test_adaptive.py"]),
    ("controllers/filters", ["test_filters.py", "test_law_terms.py"]),
    ("controllers/voltage_profile", ["test_voltage_profile.py", "test_law_terms.py"]),
    ("controllers/impedance_law", ["test_law_terms.py", "test_passivity_control.py",
                                   "test_task_passivity_branches.py"]),
    ("controllers/base", ["test_law_terms.py", "test_packed_law.py"]),
    # issue 20: the n-joint laws, each mapped to the tests that import it (or, for a
    # helper no test imports, to those of the laws built on it)
    ("controllers/task_port", ["test_task_closed_loop_impedance.py"]),
    ("controllers/task_impedance_law", ["test_task_passivity_branches.py",
                                        "test_task_impedance_law.py"]),
    ("controllers/task_impedance_family", ["test_task_closed_loop_impedance.py",
                                           "test_task_impedance_law.py",
                                           "test_task_passivity_branches.py"]),
    ("controllers/task_admittance", ["test_task_closed_loop_impedance.py",
                                     "test_task_admittance_law.py"]),
    ("controllers/task_robust_laws", ["test_task_closed_loop_impedance.py",
                                      "test_task_robust_laws.py"]),
    ("controllers/task_joint_common", ["test_task_robust_laws.py"]),
    ("controllers/task_voltage_profile", ["test_task_robust_laws.py"]),
    ("controllers/task_law", ["test_packed_law.py", "test_articulated_tick.py",
                              "test_task_closed_loop_impedance.py"]),
    ("controllers/task_registry", ["test_task_space.py", "test_phantom_plane.py"]),
    ("controllers/", ["test_law_terms.py"]),
    ("layout", ["test_layout.py"]),
    ("analysis/metrics", ["test_turning_points.py", "test_metrics.py", "test_run_verdict.py"]),
    ("analysis/stability", ["test_stability.py", "test_simulated_bound.py"]),
    ("analysis/loop_damping", ["test_loop_damping.py"]),
    ("analysis/environment_passivity", ["test_environment_passivity.py",
                                        "test_environment_runs.py"]),
    ("analysis/passivity_cost", ["test_passivity_control.py"]),
    ("analysis/zwidth", ["test_zwidth_area.py", "test_batch_zwidth.py"]),
    ("analysis/impedance", ["test_impedance.py"]),
    ("analysis/task_impedance", ["test_task_closed_loop_impedance.py"]),
    ("analysis/models", ["test_models.py"]),
    ("analysis/sampled_loop", ["test_models.py", "test_stability_guard.py"]),
    ("analysis/estimate", ["test_stability.py", "test_batch_zwidth.py"]),
    ("analysis/", ["test_stability.py", "test_metrics.py"]),
    ("environment/objects", ["test_environment_objects.py", "test_environment_passivity.py"]),
    ("environment/force", ["test_environment_objects.py"]),
    ("device/friction", ["test_stribeck_level.py", "test_engine_exact.py"]),
    # issue 20: the n-joint device, its per-joint sensors (read by the n-joint tick,
    # whose oracle test checks them bit for bit), the 1-DoF preset as one joint
    ("device/as_articulated", ["test_as_articulated.py", "test_slider.py"]),
    ("device/joint_sensors", ["test_articulated_tick.py"]),
    ("device/articulated", ["test_phantom_model.py", "test_slider.py",
                            "test_articulated_tick.py"]),
    ("mechanism/slider", ["test_slider.py", "test_mechanism_layouts.py"]),
    ("mechanism/phantom", ["test_phantom_model.py", "test_mechanism_layouts.py"]),
    ("mechanism/five_bar", ["test_five_bar.py", "test_mechanism_layouts.py"]),
    ("mechanism/delta", ["test_delta_layout.py", "test_delta.py", "test_delta_dynamics.py",
                         "test_delta_preset.py"]),
    ("mechanism/", ["test_phantom_model.py", "test_five_bar.py", "test_slider.py"]),
    ("environment/plane", ["test_phantom_plane.py", "test_task_impedance_law.py"]),
    ("engine/articulated_plant", ["test_articulated_plant.py", "test_as_articulated.py"]),
    ("engine/articulated_batch", ["test_sweep_ndof.py"]),
    ("engine/articulated_", ["test_articulated_tick.py", "test_phantom_plane.py"]),
    ("scenario_articulated", ["test_phantom_plane.py", "test_tune_ndof.py"]),
    # the live runtime (issue 18): fast harnesses only, no real-time live run where a
    # lock-step one exists (tests/test_loop_lockstep.py steps the loop by hand)
    ("runtime/safety", ["test_runtime_safety.py", "test_loop_lockstep.py"]),
    ("runtime/loop", ["test_loop_lockstep.py"]),
    ("runtime/udp_protocol", ["test_udp.py", "test_udp_auth.py"]),  # the codec tests first
    ("runtime/drivers/udp", ["test_udp_auth.py", "test_udp.py"]),
    ("runtime/device_server", ["test_udp_auth.py", "test_udp.py"]),
    ("runtime/serial_protocol", ["test_serial.py"]),
    ("runtime/drivers/serial", ["test_serial.py"]),
    ("runtime/board_emulator", ["test_serial.py"]),
    ("runtime/stability_guard", ["test_stability_guard.py"]),
    ("runtime/shared", ["test_runtime_shared.py", "test_live.py"]),
    ("runtime/sim_device", ["test_live.py"]),
    ("runtime/drivers/sim", ["test_live.py"]),
    ("engine/tick", ["test_one_tick.py", "test_engine_exact.py", "test_live.py"]),
    # issue 20: the one run set-up and the live loop's one compiled call
    ("engine/setup", ["test_one_tick.py", "test_engine_exact.py", "test_n1_reproduces.py"]),
    ("runtime/live_tick", ["test_one_tick.py", "test_loop_lockstep.py"]),
    # issue 19: the scenario's unit-slip checks, tune's selection, the sweep's plot labels
    ("scenario_checks", ["test_scenario_checks.py"]),
    ("tune/tuner", ["test_tune_constraint.py", "test_tune_exact.py"]),
    ("tune/ndof", ["test_tune_ndof.py"]),
    ("tune/", ["test_tune_constraint.py", "test_tune_zwidth.py", "test_tune_exact.py"]),
    ("plots/sweep_plot", ["test_sweep_plot.py", "test_sweep_plot_ndof.py"]),
    ("plots/tune_plot", ["test_tune_plot.py"]),
    ("sweep/ndof_", ["test_sweep_ndof.py", "test_sweep_plot_ndof.py"]),
    ("sweep/spec", ["test_sweep_spec.py", "test_sweep_plot.py", "test_scenario_checks.py"]),
    ("sweep/", ["test_sweep_spec.py", "test_sweep_run.py", "test_sweep_metrics.py"]),
)

COMPARISONS = {"<": ["<=", ">"], "<=": ["<", ">"], ">": [">=", "<"], ">=": [">", "<"],
               "==": ["!="], "!=": ["=="]}
SWAPS = {"+": "-", "-": "+", "*": "/", "/": "*", "+=": "-=", "-=": "+=", "*=": "/=",
         "/=": "*=", "max": "min", "min": "max", "True": "False", "False": "True",
         "and": "or", "or": "and"}


@dataclass
class Mutant:
    file: str        # relative to the repository root
    line: int
    col: int
    operator: str
    original: str    # the line before
    mutated: str     # the line after
    status: str = "pending"  # killed, survived, timeout, error
    seconds: float = 0.0
    failed_test: str = ""


def _docstring_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and isinstance(
                body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
            lines.update(range(body[0].lineno, body[0].end_lineno + 1))
    return lines


def _is_binary(prev: tokenize.TokenInfo | None) -> bool:
    if prev is None:
        return False
    return prev.type in (tokenize.NAME, tokenize.NUMBER) and prev.string not in (
        "return", "else", "if", "and", "or", "not", "in", "is", "lambda", "yield") or (
        prev.string in (")", "]"))


def _number(text: str, factor: float) -> str | None:
    try:
        value = int(text, 0)
    except ValueError:
        try:
            value = float(text)
        except ValueError:  # a complex literal
            return None
    if value == 0:
        return None
    if isinstance(value, int) and factor == int(factor):
        return str(value * int(factor))
    return repr(float(value) * factor)


#: the functions that compute a law or its coefficients (the rest is validation, text)
LAW_FUNCTIONS = re.compile(r"^(terms|pack\w*|\w*_terms|gains|virtual_model|nominal|q_filter|"
                           r"\w*_design|design_\w+|controller_state_space|discretize|"
                           r"discrete_loop_poles|characteristic_polynomial|\w*_law|_\w+_kernel|"
                           r"current_for_force|drive_voltage|current_loop_step|filter_step)$")


def _law_lines(tree: ast.AST, everything: bool, functions: str = "",
               checks: bool = False) -> set[int]:
    """Lines inside law functions (all code lines with ``everything``; only the lines of
    the functions and methods whose name matches the regular expression ``functions``,
    when one is given), less the validation that only raises. With ``checks`` the
    condition of such validation is kept (a protocol's or a key file's check is what
    is under test there) and only its ``raise`` statements are left alone."""
    keep: set[int] = set()
    only = re.compile(functions) if functions else None
    for node in ast.walk(tree):
        if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        if only is not None:
            chosen = only.fullmatch(node.name) is not None
        else:
            chosen = everything or LAW_FUNCTIONS.match(node.name) or any(
                "njit" in ast.unparse(d) or "control_law" in ast.unparse(d)
                for d in node.decorator_list)
        if chosen:
            keep.update(range(node.lineno + 1, node.end_lineno + 1))
    if everything and only is None:
        keep.update(range(1, len(ast.unparse(tree).splitlines()) * 4))
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) or (not checks and isinstance(node, ast.If) and all(
                isinstance(b, ast.Raise) for b in node.body) and not node.orelse):
            keep.difference_update(range(node.lineno, node.end_lineno + 1))
    return keep


def mutants_of(path: Path, everything: bool = False, functions: str = "",
               checks: bool = False) -> list[Mutant]:
    """Every one-token mutant of a Python file's law lines (see the module docstring);
    ``functions``, a regular expression, limits them to the functions it names;
    ``checks`` adds the conditions of the checks that only raise."""
    source = path.read_text()
    tree = ast.parse(source)
    skip = _docstring_lines(tree)
    keep = _law_lines(tree, everything, functions, checks)
    lines = source.splitlines(keepends=True)
    rel = str(path.relative_to(ROOT))
    out: list[Mutant] = []
    prev = None
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type in (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT,
                        tokenize.DEDENT, tokenize.STRING, tokenize.ENDMARKER):
            if tok.type != tokenize.COMMENT:
                prev = tok if tok.type == tokenize.STRING else prev
            continue
        (row, col), (erow, ecol) = tok.start, tok.end
        if row in skip or row not in keep or row != erow:
            prev = tok
            continue
        line = lines[row - 1]
        if line.lstrip().startswith(("import ", "from ", "@", "__all__")):
            prev = tok
            continue
        replacements: list[tuple[str, str]] = []
        s = tok.string
        if tok.type == tokenize.NUMBER:
            for factor, name in ((2, "double"), (10, "times-10")):
                if factor == 10 and not re.search(r"[.eE]", s):
                    continue
                new = _number(s, factor)
                if new is not None:
                    replacements.append((new, f"{name} {s}"))
        elif tok.type == tokenize.OP and s in COMPARISONS:
            replacements += [(r, f"{s} -> {r}") for r in COMPARISONS[s]]
        elif tok.type == tokenize.OP and s in ("+", "-", "*", "/") and _is_binary(prev):
            replacements.append((SWAPS[s], f"{s} -> {SWAPS[s]}"))
        elif tok.type == tokenize.OP and s == "-":  # unary minus
            replacements.append(("", "drop unary -"))
        elif tok.type == tokenize.OP and s in ("+=", "-=", "*=", "/="):
            replacements.append((SWAPS[s], f"{s} -> {SWAPS[s]}"))
        elif tok.type == tokenize.NAME and s in ("max", "min", "True", "False", "and", "or"):
            replacements.append((SWAPS[s], f"{s} -> {SWAPS[s]}"))
        for new, name in replacements:
            mutated = line[:col] + new + line[ecol:]
            out.append(Mutant(rel, row, col, name, line.rstrip("\n"), mutated.rstrip("\n")))
        prev = tok
    return out


def _relative_imports(path: Path) -> set[Path]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level > 0:
            base = path.parent
            for _ in range(node.level - 1):
                base = base.parent
            target = base.joinpath(*node.module.split(".")) if node.module else base
            for cand in (target.with_suffix(".py"), target / "__init__.py"):
                if cand.exists():
                    out.add(cand)
    return out


def _compiled_files() -> set[Path]:
    """Files whose edit can make *another* file's cached kernel stale: those a file with
    numba code imports from (its helpers are inlined or linked in, its constants frozen),
    and, through files that hold numba code themselves, what those import. A file no
    kernel elsewhere imports may share the warm cache: numba's own stamp (a hash of the
    file's content) recompiles its kernels after an edit. A file counts as holding numba
    code when it names a compiling decorator or call (``njit``, ``jit``, ``cfunc``,
    ``vectorize``, ``@control_law``), not when it only says "numba" in a comment: that
    made every import of ``runtime/live.py`` (the loop, the safety stage, the protocols,
    the stability guard) recompile the whole package for each mutant (issue 18)."""
    numba_files = {p for p in PACKAGE.rglob("*.py") if re.search(
        r"\bnjit\b|\bnb\.jit\b|\bnumba\.jit\b|\bcfunc\b|\bvectorize\b|@control_law",
        p.read_text())}
    out: set[Path] = set()
    todo = list(numba_files)
    seen = set(todo)
    while todo:
        path = todo.pop()
        for dep in _relative_imports(path) - {path}:
            out.add(dep)
            if dep in numba_files and dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return out


def tests_for(rel: str) -> list[str]:
    inner = rel.split("src/hapticlab/", 1)[-1]
    for prefix, tests in TESTS:
        if inner.startswith(prefix):
            return [t for t in tests if (ROOT / "tests" / t).exists()]
    return ["test_law_terms.py"]


def _copy_tree(dest: Path) -> None:
    ignore = shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc", ".pytest_cache")
    shutil.copytree(ROOT / "src", dest / "src", ignore=ignore)
    shutil.copytree(ROOT / "tests", dest / "tests", ignore=ignore)
    for name in ("pyproject.toml", "examples"):
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=ignore)
        elif src.exists():
            shutil.copy2(src, dest / name)


def _env(tree: Path, cache: Path, shared: bool) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env["PYTHONPATH"] = str(tree / "src")
    env["NUMBA_CACHE_DIR"] = str(cache)
    if shared:  # numba's own per-file stamps: valid, since no compiled source changed
        env["NUMBA_CACHE_LOCATOR_CLASSES"] = "numba.core.caching.UserProvidedCacheLocator"
    return env


#: a pytest ``-k`` expression for every run (``-k`` on the command line): a faster subset
SELECT = ""


def _pytest(tree: Path, tests: list[str], env: dict, timeout: float):
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-o",
           "addopts=", *(["-k", SELECT] if SELECT else []), *[f"tests/{t}" for t in tests]]
    try:
        run = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True,
                             timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, ""
    failed = re.findall(r"^FAILED (\S+)", run.stdout, re.M)
    return run.returncode, failed[0] if failed else run.stdout.strip().splitlines()[-1:]


def run_mutant(m: Mutant, tree: Path, shared_cache: Path, compiled: set[Path],
               timeout: float) -> Mutant:
    target = tree / m.file
    original = target.read_text()
    lines = original.splitlines(keepends=True)
    end = "\n" if lines[m.line - 1].endswith("\n") else ""
    lines[m.line - 1] = m.mutated + end
    shared = (ROOT / m.file) not in compiled
    private = Path(tempfile.mkdtemp(prefix="mutant-cache-"))
    start = time.perf_counter()
    try:
        target.write_text("".join(lines))
        env = _env(tree, shared_cache if shared else private, shared)
        code, failed = _pytest(tree, tests_for(m.file), env, timeout)
    finally:
        target.write_text(original)
        shutil.rmtree(private, ignore_errors=True)
    m.seconds = round(time.perf_counter() - start, 1)
    if code is None:
        m.status = "timeout"
    elif code == 0:
        m.status = "survived"
    elif code == 1:
        m.status, m.failed_test = "killed", str(failed)
    elif code in (4, 5):  # a usage error or no test collected: the tool's fault, not a kill
        m.status, m.failed_test = "error", f"pytest exit {code}"
    else:  # collection error, import error: the mutant broke the module
        m.status, m.failed_test = "killed", f"pytest exit {code}"
    return m


def write_report(mutants: list[Mutant], out: Path, elapsed: float, planned: int) -> None:
    done = [m for m in mutants if m.status != "pending"]
    survivors = [m for m in done if m.status == "survived"]
    out.parent.mkdir(parents=True, exist_ok=True)
    summary = {"planned": planned, "run": len(done), "killed": sum(
        m.status in ("killed", "timeout") for m in done), "survived": len(survivors),
        "elapsed_s": round(elapsed, 1)}
    out.with_suffix(".json").write_text(json.dumps(
        {"summary": summary, "mutants": [asdict(m) for m in done]}, indent=1))
    rows = ["| file:line | mutation | line after |", "| --- | --- | --- |"]
    rows += [f"| {m.file}:{m.line} | {m.operator} | `{m.mutated.strip()}` |"
             for m in survivors]
    out.with_suffix(".md").write_text(
        f"{summary['run']} of {planned} mutants run in {summary['elapsed_s']} s: "
        f"{summary['killed']} killed, {summary['survived']} survived.\n\n"
        + "\n".join(rows) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="*", default=list(DEFAULT_PATHS))
    ap.add_argument("--jobs", type=int, default=1, help="mutants run at once (default 1)")
    ap.add_argument("--timeout", type=float, default=300.0, help="s per mutant")
    ap.add_argument("--budget", type=float, default=float("inf"),
                    help="s after which no new mutant starts")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "mutation",
                    help="report path without suffix (.md and .json are written)")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--match", default="", help="only files whose path contains this")
    ap.add_argument("--all-lines", action="store_true",
                    help="mutate every code line, not only the law functions")
    ap.add_argument("--functions", default="", metavar="REGEX",
                    help="only the lines of the functions and methods whose whole name "
                         "matches this regular expression (e.g. 'decode_header|_drain')")
    ap.add_argument("--checks", action="store_true",
                    help="also mutate the conditions of checks that only raise (a "
                         "protocol's checks); their raise statements are never mutated")
    ap.add_argument("--lines", default="", metavar="N,M-K",
                    help="only the mutants on these lines (to rerun survivors)")
    ap.add_argument("-k", dest="select", default="", metavar="EXPR",
                    help="pass -k EXPR to pytest: run a subset of the mapped tests")
    args = ap.parse_args(argv)
    global SELECT
    SELECT = args.select
    files = sorted(p for path in args.paths for p in (
        [ROOT / path] if (ROOT / path).is_file() else (ROOT / path).rglob("*.py"))
        if args.match in str(p) and p.name != "__init__.py")
    mutants = [m for f in files for m in mutants_of(f, args.all_lines, args.functions,
                                                            args.checks)]
    if args.lines:
        wanted = set()
        for part in args.lines.split(","):
            a, _, b = part.partition("-")
            wanted.update(range(int(a), int(b or a) + 1))
        mutants = [m for m in mutants if m.line in wanted]
    if args.list:
        for m in mutants:
            print(f"{m.file}:{m.line}: {m.operator}: {m.mutated.strip()}")
        print(f"{len(mutants)} mutants in {len(files)} files")
        return 0
    compiled = _compiled_files()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hapticlab-mutate-") as tmp:
        tmp = Path(tmp)
        shared_cache = tmp / "shared-cache"
        trees = []
        for j in range(max(1, args.jobs)):
            tree = tmp / f"tree{j}"
            _copy_tree(tree)
            trees.append(tree)
        # the unmutated tree must pass, and warms the shared cache
        tests = sorted({t for f in files for t in tests_for(str(f.relative_to(ROOT)))})
        code, failed = _pytest(trees[0], tests, _env(trees[0], shared_cache, True),
                               args.timeout * 4)
        if code != 0:
            print(f"the unmutated tree fails its tests ({failed}); fix that first")
            return 2
        print(f"baseline passes ({time.perf_counter() - start:.0f} s); "
              f"{len(mutants)} mutants, {args.jobs} at a time", flush=True)
        free = list(trees)

        def work(m):
            if time.perf_counter() - start > args.budget:
                return m
            tree = free.pop()
            try:
                run_mutant(m, tree, shared_cache, compiled, args.timeout)
            finally:
                free.append(tree)
            print(f"{m.status:9s} {m.seconds:6.1f}s {m.file}:{m.line} {m.operator}",
                  flush=True)
            return m

        with ThreadPoolExecutor(max_workers=len(trees)) as pool:
            list(pool.map(work, mutants))
    write_report(mutants, args.out, time.perf_counter() - start, len(mutants))
    print(args.out.with_suffix(".md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
