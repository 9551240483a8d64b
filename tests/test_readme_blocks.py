"""Every code block of README.md runs, or is named here with the reason it cannot.

The blocks are read from the README itself, so a block added there is a block this
file must handle (:func:`test_every_block_has_a_runner`). What each kind does:

* ``sh`` blocks: each ``hapticlab ...`` command (a line, or a part of one between
  ``&&``) runs as a real process in a temporary folder where ``examples/`` is reachable
  under its own name, and must exit with status 0 (or the status the README gives
  for it). A command that runs until stopped (``hapticlab view``) runs until its ready
  line, is then stopped with SIGINT (its documented end) and must exit 0. The other
  lines of a shell block (making a virtual environment, installing, the test suite
  itself, starting a Dask cluster) are not hapticlab's commands: they are named in
  :data:`NOT_HAPTICLAB` with the reason.
* transcripts (an unlabelled block whose first line is ``$ COMMAND``): a ``hapticlab``
  command runs and its output must be the lines shown, exactly; a benchmark's
  (``$ python bench/...``) is a measurement of minutes on a given machine, named in
  :data:`BENCHMARKS`.
* ``toml`` blocks: a scenario is loaded (every field validated); the sweep block runs
  (``tests/test_readme_api.py`` runs it and checks its physics).
* ``python`` blocks run as scripts in the temporary folder (the API block: in
  ``tests/test_readme_api.py``, which checks what it prints against the spring law).
* the layout block: every path it names exists.

Flags a command is given beyond the block's own are in :data:`SHORTER`: only flags the
README documents for that command, to keep the suite fast (a 10 s live run in 2 s) or
to stay off a fixed port that another test may hold.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import subprocess
import sys
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
CLI = [sys.executable, "-m", "hapticlab.cli"]


@dataclass(frozen=True)
class Block:
    line: int  # the README line of its opening fence
    lang: str
    text: str

    @property
    def first(self) -> str:
        return self.text.splitlines()[0] if self.text else ""


def blocks() -> list[Block]:
    text = README.read_text()
    return [Block(text[:m.start()].count("\n") + 1, m.group(1), m.group(2))
            for m in re.finditer(r"^```(\w*)\n(.*?)^```", text, re.S | re.M)]


def _commands(block: Block) -> list[str]:
    """A shell block's commands: one a line, split at ``&&``, comments dropped."""
    out = []
    for line in block.text.splitlines():
        line = line.split("  #", 1)[0].strip()
        out += [part.strip() for part in line.split("&&") if part.strip()]
    return out


#: shell lines that are not hapticlab's commands, with why the test does not run them
NOT_HAPTICLAB = {
    "python3 -m venv .venv": "makes a virtual environment (the suite runs in one already)",
    ". .venv/bin/activate": "enters that environment",
    "pip install .": "installs the package (the suite runs on it installed)",
    "bash .ci/run": "runs the whole test suite, this test included",
    "dask scheduler": "starts a Dask scheduler, which runs until stopped, on a cluster",
    "dask worker tcp://10.0.0.5:8786": "a Dask worker on another machine of a cluster",
}

#: transcripts of benchmarks: measured figures, minutes long, of a given machine
BENCHMARKS = {"bench/bench_sweep.py", "bench/bench_rt.py", "bench/bench_view.py",
              "bench/bench_engine.py", "bench/bench_startup.py", "bench/bench_batch.py"}

#: python blocks that need what no test machine has
PYTHON_NEEDS = {"from dask_jobqueue import SLURMCluster": "a SLURM cluster (and "
                "dask-jobqueue); the README says so beside it"}

#: flags added to a README command, each one the README documents for that command:
#: a live run's --duration (the block's own 10 s is the scenario's; the test's 2 s run
#: the same loop) and the view's --port 0 ("--port 0 takes any free one"), so that the
#: test never meets another's server on the default port 8050
SHORTER = {
    "hapticlab run examples/wall_fast_current_filter.toml --duration 10 --record run.csv":
        ["--duration", "2"],
    "hapticlab run examples/wall_fast_current_filter.toml --view --record run.csv":
        ["--duration", "2", "--port", "0"],
    "hapticlab view run.csv": ["--port", "0"],
}

#: commands whose README gives another exit status than 0: the sweep on a scheduler at
#: an address no test machine reaches ("an unreachable scheduler is one line and exit
#: 2 after 3 s")
STATUS = {"hapticlab sweep big.toml --scheduler tcp://10.0.0.5:8786 --out big.parquet": 2}

#: commands that run until stopped: the line on stderr that says they are ready
UNTIL_STOPPED = {"hapticlab view run.csv": r"^view: (http://\S+)"}

#: blocks run (and checked against physics) by tests/test_readme_api.py
ELSEWHERE = {"import numpy as np": "test_readme_python_api_block_runs_and_prints_spring_law",
             'scenario = "wall.toml"': "test_readme_sweep_block_runs_and_stiffer_walls_let_in_less"}


def _kind(block: Block) -> str:
    if block.lang == "sh":
        return "sh"
    if block.lang == "toml":
        return "elsewhere" if block.first.split("  #")[0].strip() in ELSEWHERE else "scenario"
    if block.lang == "python":
        if block.first in ELSEWHERE:
            return "elsewhere"
        return "needs" if block.first in PYTHON_NEEDS else "python"
    if block.lang == "" and block.first.startswith("$ hapticlab "):
        return "transcript"
    if block.lang == "" and block.first.startswith("$ python bench/"):
        return "benchmark"
    if block.lang == "" and block.first == "src/hapticlab/":
        return "layout"
    return "unknown"


def test_every_block_has_a_runner():
    """A block of a new kind, a shell line that is neither hapticlab's nor named, a
    benchmark not named: each fails here until this file handles it."""
    found = blocks()
    assert len(found) >= 15  # the parser finds them (19 when this was written)
    for block in found:
        assert _kind(block) != "unknown", f"README line {block.line}: {block.first!r}"
        if _kind(block) == "sh":
            for command in _commands(block):
                assert command.startswith("hapticlab ") or command in NOT_HAPTICLAB, command
        if _kind(block) == "benchmark":
            assert block.first.split()[2] in BENCHMARKS, block.first


def test_the_exclusions_are_few_and_name_what_they_need():
    """What is not run is small, each item with a reason, and each still in the README
    (a stale exclusion would hide nothing, but says what is not tested)."""
    text = README.read_text()
    assert len(NOT_HAPTICLAB) <= 6 and len(PYTHON_NEEDS) <= 1 and len(UNTIL_STOPPED) <= 2
    for item in [*NOT_HAPTICLAB, *PYTHON_NEEDS, *BENCHMARKS, *SHORTER, *STATUS,
                 *UNTIL_STOPPED]:
        assert item in text, item
    for reason in [*NOT_HAPTICLAB.values(), *PYTHON_NEEDS.values()]:
        assert len(reason) > 10
    # the added flags are the README's own for that command
    for command, extra in SHORTER.items():
        sub = command.split()[1]
        for flag in extra[::2]:
            assert re.search(rf"hapticlab {sub}\b[^\n|]*{re.escape(flag)}\b", text) or \
                f"`{flag} 0`" in text, (command, flag)


def test_the_elsewhere_blocks_are_run_there():
    import test_readme_api

    for name in ELSEWHERE.values():
        assert callable(getattr(test_readme_api, name))


@pytest.fixture
def folder(tmp_path):
    """A temporary working folder with examples/ reachable under its own name."""
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    return tmp_path


def _run(command: str, cwd: Path, timeout_s: float = 600.0) -> subprocess.CompletedProcess:
    argv = shlex.split(command)
    assert argv[0] == "hapticlab"
    argv = CLI + argv[1:] + SHORTER.get(command, [])
    return subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout_s)


def _until_ready(command: str, cwd: Path) -> tuple[int, str, str]:
    """Start ``command``, wait for its ready line, GET the URL it names (the page must
    answer 200), SIGINT it; ``(status, ready line, stderr)``."""
    argv = CLI + shlex.split(command)[1:] + SHORTER.get(command, [])
    proc = subprocess.Popen(argv, cwd=cwd, stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True)
    try:
        lines = []
        for line in proc.stderr:
            lines.append(line)
            if m := re.search(UNTIL_STOPPED[command], line):
                with urllib.request.urlopen(m.group(1), timeout=30) as page:
                    assert page.status == 200
                break
        else:
            raise AssertionError(f"no ready line: {''.join(lines)}")
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=60)[1]
        return proc.returncode, line.strip(), "".join(lines) + rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _sh_blocks() -> list[Block]:
    return [b for b in blocks() if _kind(b) == "sh"
            and any(c.startswith("hapticlab ") for c in _commands(b))]


@pytest.mark.parametrize("block", _sh_blocks(), ids=lambda b: f"line{b.line}")
def test_shell_block_runs(block, folder):
    """Each hapticlab command of the block, in order, in one folder (a later command
    reads what an earlier wrote: ``replay run.csv``)."""
    for command in _commands(block):
        if not command.startswith("hapticlab "):
            continue
        if command.startswith("hapticlab sweep big.toml"):
            # big.toml is the reader's own sweep file: the README's sweep block stands in
            sweep = next(b for b in blocks() if b.first.startswith('scenario = "wall.toml"'))
            (folder / "big.toml").write_text(sweep.text.replace(
                '"wall.toml"', '"examples/wall.toml"'))
        if command in UNTIL_STOPPED:
            rc, ready, err = _until_ready(command, folder)
            assert rc == 0, err
            assert "Traceback" not in err
            continue
        proc = _run(command, folder)
        want = STATUS.get(command, 0)
        if command.startswith("hapticlab run ") and _faulted_on_timing_only(proc):
            want = 1  # a loaded machine's stall: the run said so and zeroed; not the README's
        assert proc.returncode == want, (command, proc.stderr[-3000:])
        assert "Traceback" not in proc.stderr
        if want == 2:
            assert proc.stderr.count("\n") == 1 and "scheduler" in proc.stderr, proc.stderr
        _check_what_it_says(command, proc, folder)


def _faulted_on_timing_only(proc) -> bool:
    """Whether a live run's only faults were its machine's timing (missed deadlines, the
    watchdog), each with its hint: on a shared 2-core machine a stall of 20 periods can come
    at any time, and the run is then right to fault (exit 1); the README's claim is about
    the command, not about the machine's load. Any other fault still fails the test."""
    line = next((x for x in proc.stdout.splitlines() if x.strip().startswith("faults:")), "")
    causes = line.split(":", 1)[1].strip() if line else "none"
    if proc.returncode != 1 or causes == "none":
        return False
    # each fault reads "CAUSE at T s", joined by "; " (a cause may hold "; " itself)
    faults = [c for c in re.split(r" at -?\d+\.\d{4} s(?:; |$)", causes) if c]
    return bool(faults) and all(c.startswith(("missed deadlines", "watchdog"))
                                and "--wait hybrid" in c for c in faults)


def _check_what_it_says(command: str, proc, folder: Path) -> None:
    """The claims the README makes beside the command."""
    if command == "hapticlab compare --report report":
        # "report/report.md with plots": each picture it links is there
        report = (folder / "report" / "report.md").read_text()
        pictures = re.findall(r"\]\(([^)]+\.png)\)", report)
        assert len(pictures) == 4 and all((folder / "report" / p).is_file() for p in pictures)
    if "--view" in command:
        # "serves a page on 127.0.0.1 ... and prints its URL"
        assert re.search(r"^view: http://127\.0\.0\.1:\d+/", proc.stderr, re.M), proc.stderr
    if command == "hapticlab replay run.csv":
        # "for sim the largest position difference is round-off, under 1e-12 m, unless the
        # run departed from the scenario, which replay reports as the tick where it did":
        # under 1e-12 m before that tick
        said = dict(line.split(": ", 1) for line in proc.stdout.splitlines()
                    if ": " in line and not line.startswith("warning"))
        key = "max_position_difference_m" if said["departure_tick"] == "null" else \
            "max_position_difference_before_event_m"
        assert said[key] == "null" or float(said[key]) < 1e-12, said


@pytest.mark.parametrize("block", [b for b in blocks() if _kind(b) == "transcript"],
                         ids=lambda b: f"line{b.line}")
def test_transcript_prints_what_the_readme_shows(block, folder):
    command = block.first[2:].split("  #")[0].strip()
    proc = _run(command, folder)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == block.text.splitlines()[1:]


@pytest.mark.parametrize("block", [b for b in blocks() if _kind(b) == "scenario"],
                         ids=lambda b: f"line{b.line}")
def test_scenario_block_loads_and_runs(block, folder):
    """The annotated scenario: every field validated on load, and it runs; the hand's
    sine (0.035 m at 0.1 Hz) pushes the TCP past the wall at 0.025 m, so it enters it."""
    from hapticlab.scenario import load_scenario

    path = folder / "scenario.toml"
    path.write_text(block.text)
    scenario = load_scenario(path)
    assert scenario.simulation.duration == 10.0 and scenario.period == 0.001
    result = scenario.run()
    assert result["position_m"].max() > 0.025


@pytest.mark.parametrize("block", [b for b in blocks() if _kind(b) == "python"],
                         ids=lambda b: f"line{b.line}")
def test_python_block_runs(block, folder):
    script = folder / "block.py"
    script.write_text(block.text)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, str(script)], cwd=folder, capture_output=True,
                          text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    if "LiveRun" in block.text:
        # it prints the first snapshot's position (m), then the jitter and the last true
        # position: a position inside the thesis device's travel, and the recording made
        lines = proc.stdout.splitlines()
        assert abs(float(lines[0])) < 0.1
        assert (folder / "run.csv").is_file()
        jitter, _, last = lines[1].rpartition("} ")
        assert abs(float(last)) < 0.1 and "p999" in jitter


def test_layout_block_names_what_is_there():
    """Each path at the head of a line of the layout tree exists."""
    block = next(b for b in blocks() if _kind(b) == "layout")
    lines = block.text.splitlines()
    named = []
    for line in lines[1:]:
        if line.startswith("  ") and not line.startswith("   "):
            head = line.split()[0]
            named += [h for h in head.split(",") if h]
        elif not line.startswith(" "):
            named += [("../../" + h) for h in line.split()]
    base = ROOT / "src" / "hapticlab"
    missing = [n for n in named if not (base / n.rstrip("/")).exists()]
    assert named and missing == []



def _benchmark_command(block: Block) -> list[str]:
    return block.first[2:].split("  #")[0].split("  (")[0].split()


#: ``python SCRIPT --help`` for each script named, one after another in one process: the
#: script run as ``__main__`` (runpy) with its folder first on sys.path and ``[SCRIPT,
#: "--help"]`` as its argv, as ``python SCRIPT --help`` runs it; its exit status, stdout
#: and stderr, as JSON. One interpreter start and one import of the package for all the
#: scripts, where a process each cost 1.2-1.7 s of start-up for a help text
HELP_PROBE = """\
import contextlib, io, json, os, runpy, sys, traceback
found = {}
# each script as in a process of its own: the path as python SCRIPT makes it, and no
# module of the repository's bench/ or tests/ left from the script before (an import the
# script's own path would not find must fail here as it would there); hapticlab and the
# libraries, installed, stay loaded
path0 = [p for p in sys.path if p not in ("", os.getcwd())]  # python -c's own entry
mine = tuple(os.path.abspath(d) + os.sep for d in ("bench", "tests"))
for script in json.loads(sys.argv[1]):
    sys.path[:] = path0
    for name, module in list(sys.modules.items()):
        if os.path.abspath(getattr(module, "__file__", None) or "/").startswith(mine):
            del sys.modules[name]
    out, err = io.StringIO(), io.StringIO()
    sys.argv = [script, "--help"]
    sys.path.insert(0, os.path.dirname(os.path.abspath(script)))
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            runpy.run_path(script, run_name="__main__")
            code = 0
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else (exit_.code is not None)
        except BaseException:
            traceback.print_exc()
            code = 1
    found[script] = [code, out.getvalue(), err.getvalue()]
print(json.dumps(found))
"""


@pytest.fixture(scope="module")
def benchmark_help() -> dict[str, list]:
    """Each benchmark script's ``--help``: ``{script: [status, stdout, stderr]}``
    (:data:`HELP_PROBE`, in a process of its own, from the repository's root)."""
    scripts = sorted({_benchmark_command(b)[1] for b in blocks() if _kind(b) == "benchmark"
                      and (ROOT / _benchmark_command(b)[1]).is_file()})
    proc = subprocess.run([sys.executable, "-c", HELP_PROBE, json.dumps(scripts)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


@pytest.mark.parametrize("block", [b for b in blocks() if _kind(b) == "benchmark"],
                         ids=lambda b: f"line{b.line}")
def test_benchmark_transcript_names_a_script_that_takes_its_flags(block, benchmark_help):
    """A benchmark is not run (minutes of measurement on one machine), but its command
    is the reader's to copy: the script exists and its --help lists each flag shown."""
    command = _benchmark_command(block)
    assert command[0] == "python" and (ROOT / command[1]).is_file()
    code, stdout, stderr = benchmark_help[command[1]]
    assert code == 0, stderr
    for flag in (a for a in command[2:] if a.startswith("--")):
        assert flag in stdout, flag


def test_the_slurm_block_calls_the_api_as_it_is():
    """The SLURM block needs a cluster; what it calls of hapticlab is checked instead:
    it parses, and run_sweep takes the path and the two keywords it passes."""
    import ast
    import inspect

    from hapticlab.sweep import run_sweep

    block = next(b for b in blocks() if _kind(b) == "needs")
    tree = ast.parse(block.text)
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, "id", None) == "run_sweep"]
    assert len(calls) == 1
    inspect.signature(run_sweep).bind("big.toml", **{k.arg: None for k in calls[0].keywords})
