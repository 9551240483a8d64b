"""What the command line prints and where: --json alone on stdout, progress on stderr,
--quiet changes no document, --version, a help line for every option, one spelling for
each option, and compare's tables printed as each scenario ends.

Every command runs at least once as a user runs it, in its own process, stdout and stderr
apart (:func:`run`); a second run of the same command whose subject is its document, not
the process (the --quiet twin, a refusal's words), calls ``main()`` in this process
(:func:`in_process`), stdout and stderr held apart by capsys: a process start and the
kernels' load from the cache cost seconds each, the command's own work much less."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest
from cli_support import in_process

from hapticlab.cli import build_parser, main

ROOT = Path(__file__).resolve().parent.parent
WALL = ROOT / "examples" / "wall.toml"
#: wall.toml is beyond the stability bound, which a live run refuses (runtime/stability_guard)
STABLE_WALL = ROOT / "examples" / "wall_fast_current_filter.toml"


def run(*args, progress: str | None = None, merge: bool = False, check: bool = True):
    env = {k: v for k, v in os.environ.items() if k != "HAPTICLAB_PROGRESS"}
    if progress is not None:
        env["HAPTICLAB_PROGRESS"] = progress
    proc = subprocess.run([sys.executable, "-m", "hapticlab.cli", *map(str, args)],
                          stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT if merge else subprocess.PIPE,
                          text=True, cwd=ROOT, env=env, timeout=600)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


# -- walking the parser (argparse has no public walk; these attributes are stable) ------
def commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """``(path, parser)`` for every command that runs something (groups left out)."""
    groups = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not groups:
        yield path, parser
    for group in groups:
        for name, child in group.choices.items():
            yield from commands(child, (*path, name))


def options(parser: argparse.ArgumentParser):
    return [a for a in parser._actions
            if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))]


#: the old spellings, hidden from --help and accepted with a notice on stderr
DEPRECATED = {("compare", "--architectures"): "--architecture",
              ("design current-loop", "--preset"): "--device",
              ("device-server", "--preset"): "--device",
              ("board-emulator", "--preset"): "--device",
              ("device-server", "--clock"): "--wait",
              ("board-emulator", "--wait-mode"): "--wait"}


def test_every_option_and_command_has_a_plain_help_line():
    parser = build_parser()
    markup = ("``", "`", ":func:", ":class:", ":mod:", ":data:", "**", "  ")
    seen_hidden = set()
    texts = [parser.description, *(a.help for a in options(parser))]
    for path, command in commands(parser):
        name = " ".join(path)
        texts.append(command.description)
        for action in options(command):
            flag = action.option_strings[-1] if action.option_strings else action.dest
            if action.help == argparse.SUPPRESS:
                seen_hidden.add((name, flag))
                continue
            assert action.help and action.help.strip(), f"{name} {flag} has no help"
            texts.append(action.help)
        assert "--quiet" in command.format_help(), f"{name} takes no --quiet"
    assert seen_hidden == set(DEPRECATED)  # nothing else is hidden
    for text in filter(None, texts):
        for mark in markup:
            assert mark not in text, f"markup {mark!r} in help text {text!r}"


def test_version_is_the_installed_distribution():
    proc = run("--version")
    assert proc.stdout == f"hapticlab {version('hapticlab')}\n"


# -- --json, --quiet and progress: every command that takes --json -------------------
@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.csv"
    run("run", STABLE_WALL, "--duration", "0.2", "--wait", "sleep", "--record", path, "--json",
        "--quiet", "--max-missed", "1000000")
    return path


#: arguments of each command that takes --json, small enough to run quickly
JSON_COMMANDS = {
    "simulate": lambda tmp, rec: ["simulate", WALL, "--csv", tmp / "r.csv"],
    "compare": lambda tmp, rec: ["compare", "--architecture", "open-loop-impedance",
                                 "--low-inertia", ""],
    "stability": lambda tmp, rec: ["stability", "--device", "kth-ballscrew"],
    "zwidth": lambda tmp, rec: ["zwidth"],
    "impedance": lambda tmp, rec: ["impedance", "open-loop-impedance"],
    "architectures": lambda tmp, rec: ["architectures"],
    "presets": lambda tmp, rec: ["presets"],
    "design current-loop": lambda tmp, rec: ["design", "current-loop", "--omega1", "300",
                                             "--omega2", "250", "--period", "0.001"],
    "run": lambda tmp, rec: ["run", STABLE_WALL, "--duration", "0.2", "--wait", "sleep",
                             "--max-missed", "1000000"],
    "replay": lambda tmp, rec: ["replay", rec],
    "sweep": lambda tmp, rec: ["sweep", ROOT / "examples" / "sweep_wall_stiffness.toml"],
    "tune": lambda tmp, rec: ["tune", ROOT / "examples" / "tune_current_loop.toml",
                              "--objective", "free-space-force", "--budget", "1"],
}

#: the bar's name on stderr, for the commands that draw one
BARS = {"simulate": "simulate:", "compare": "compare:", "zwidth": "zwidth:",
        "impedance": "impedance:", "stability": "stability:", "sweep": "sweep:"}

#: keys of a live run's summary that the machine's timing sets, not the command's flags:
#: two runs differ in them whatever the flags
TIMING_KEYS = {"jitter_us", "overruns", "measured_rate_hz", "cpu_load", "work_share", "cpu",
               "scheduler", "scheduler_note", "stale_ticks", "clamped_ticks", "dropped",
               "faults", "warnings", "overrun_share", "missed_run_max"}


def test_the_json_commands_are_every_command_that_takes_json():
    taking = {" ".join(path) for path, command in commands(build_parser())
              if any("--json" in a.option_strings for a in options(command))}
    assert taking == set(JSON_COMMANDS)


#: keys of a sweep's summary that the machine's speed sets
SWEEP_TIMING_KEYS = {"seconds", "runs_per_s"}


def without_timing(command: str, doc: dict) -> dict:
    keys = {"run": TIMING_KEYS, "sweep": SWEEP_TIMING_KEYS}.get(command, set())
    return {k: v for k, v in doc.items() if k not in keys}


#: commands whose --quiet twin runs in a process of its own too: a live run starts its
#: loop in a child process, pins and locks it; that is not for a test worker to host
QUIET_IN_A_PROCESS = {"run"}


@pytest.mark.parametrize("command", JSON_COMMANDS)
def test_json_is_alone_on_stdout_and_unchanged_by_quiet(command, tmp_path, recording, capsys,
                                                        monkeypatch):
    """The loud run is a real process (what reaches its stdout pipe is the document
    alone); its --quiet twin, whose subject is the document and the silence on stderr,
    runs in this process unless :data:`QUIET_IN_A_PROCESS`."""
    args = [*JSON_COMMANDS[command](tmp_path, recording), "--json"]
    loud = run(*args, progress="1")  # a bar forced even though stderr is a pipe
    if command in QUIET_IN_A_PROCESS:
        quiet = run(*args, "--quiet", progress="1")
    else:
        quiet = in_process(capsys, monkeypatch, *args, "--quiet", progress_env="1")
    doc = json.loads(loud.stdout)
    # stdout is the document and nothing else: it is exactly its own JSON text
    assert loud.stdout == json.dumps(doc, indent=2) + "\n"
    assert quiet.stdout == json.dumps(json.loads(quiet.stdout), indent=2) + "\n"
    assert without_timing(command, json.loads(quiet.stdout)) == without_timing(command, doc)
    if command == "run":
        assert set(json.loads(quiet.stdout)) == set(doc)
    if command in BARS:  # the bar went to stderr, and --quiet silenced it
        assert BARS[command] in loud.stderr and "%|" in loud.stderr
    assert "%|" not in quiet.stderr
    for name in BARS.values():
        assert name not in quiet.stderr


def test_without_a_terminal_no_bar_is_drawn():
    """Nothing forces it and stderr is a pipe: no bar, and the text output as usual."""
    proc = run("simulate", WALL)
    assert "%|" not in proc.stderr
    assert "samples: 10000" in proc.stdout  # the scenario: 10 s at 1 kHz


def test_quiet_drops_the_notes_not_the_results_or_warnings(tmp_path, capsys, monkeypatch):
    """The loud run a real process, the quiet one in this process (its text is the
    subject)."""
    csv = tmp_path / "r.csv"
    loud = run("simulate", WALL, "--csv", csv)
    quiet = in_process(capsys, monkeypatch, "simulate", WALL, "--csv", csv, "--quiet")
    assert f"wrote csv: {csv}" in loud.stdout
    assert "wrote" not in quiet.stdout
    assert quiet.stdout == "".join(line + "\n" for line in loud.stdout.splitlines()
                                   if "wrote" not in line)
    assert "warning: the run is judged unstable" in quiet.stdout  # wall.toml chatters


# -- one spelling for each option ---------------------------------------------------
def test_the_old_spellings_give_a_notice_and_mean_the_same(capsys, monkeypatch):
    from hapticlab.cli.common import pop_notices

    parser = build_parser()
    old = parser.parse_args(["compare", "--architectures", "a,b", "--architecture", "c"])
    assert old.architecture == ["a,b", "c"]
    # queued while parsing (--quiet is not known yet), printed by main()
    assert capsys.readouterr().err == ""
    assert pop_notices(old) == ["hapticlab: note: --architectures is deprecated; use "
                                "--architecture (same meaning)"]
    assert pop_notices(old) == []
    parsed = parser.parse_args(["design", "current-loop", "--omega1", "1", "--omega2", "2",
                                "--preset", "phantom-premium"])
    assert parsed.device == "phantom-premium"
    assert pop_notices(parsed) == ["hapticlab: note: --preset is deprecated; use --device "
                                   "(same meaning)"]
    # the alias a real process (its stderr is the notice alone); the rest in this one
    new = in_process(capsys, monkeypatch, "design", "current-loop", "--omega1", "300",
                     "--omega2", "250", "--device", "phantom-premium", "--json")
    aliased = run("design", "current-loop", "--omega1", "300", "--omega2", "250", "--preset",
                  "phantom-premium", "--json")
    assert aliased.stdout == new.stdout
    assert json.loads(new.stdout)["preset"] == "phantom-premium"
    assert aliased.stderr == ("hapticlab: note: --preset is deprecated; use --device (same "
                              "meaning)\n")
    quiet = in_process(capsys, monkeypatch, "design", "current-loop", "--omega1", "300",
                       "--omega2", "250", "--preset", "phantom-premium", "--json", "--quiet")
    assert quiet.stdout == new.stdout and quiet.stderr == ""  # --quiet silences the notice
    for both in (["--device", "kth-ballscrew", "--preset", "phantom-premium"],
                 ["--preset", "phantom-premium", "--device", "kth-ballscrew"]):
        with pytest.raises(SystemExit) as exit_:
            main(["design", "current-loop", "--omega1", "3", "--omega2", "2", *both])
        assert exit_.value.code == 2
        assert "--preset is the old spelling of --device: give --device once" in \
            capsys.readouterr().err


def test_architecture_is_repeatable_or_a_comma_list_in_compare_and_zwidth(capsys):
    from hapticlab.cli.common import architecture_names as _names

    assert _names("--architecture", ["a,b", "c", "a"]) == ["a", "b", "c"]
    for command in ("compare", "zwidth"):
        parser = build_parser()
        args = parser.parse_args([command, "--architecture", "x,y", "--architecture", "z"])
        assert args.architecture == ["x,y", "z"]
        assert main([command, "--architecture", "no-such-law"]) == 2
        err = capsys.readouterr().err
        assert "no-such-law" in err and err.count("\n") == 1


def test_device_is_the_preset_flag_of_every_command_that_takes_one(capsys):
    for args in (["compare"], ["zwidth"], ["impedance", "open-loop-impedance"],
                 ["stability"], ["design", "current-loop", "--omega1", "3", "--omega2", "2"]):
        assert main([*args, "--device", "nope"]) == 2
        err = capsys.readouterr().err
        assert "--device = 'nope' is not allowed: must be one of kth-ballscrew" in err, err


# -- compare streams its tables ------------------------------------------------------
def test_compare_prints_each_table_as_its_scenario_ends():
    """stdout and stderr in one pipe, the bar forced so that it draws every run: the
    slow-push table (the first scenario) comes before the bar reaches the runs of
    exploration (the last), and each table after its own runs. Read line by line from
    the running process (universal newlines turn the bar's carriage returns into lines)."""
    env = {**os.environ, "HAPTICLAB_PROGRESS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "hapticlab.cli", "compare", "--architecture",
                             "open-loop-impedance", "--architecture", "current-loop-impedance",
                             "--low-inertia", ""], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=ROOT, env=env)
    lines = []
    for line in proc.stdout:
        lines.append(line.rstrip("\n"))
    assert proc.wait(timeout=600) == 0
    scenarios = ["slow-push", "free-motion", "fast-impact", "exploration"]
    title = {s: lines.index(s) for s in scenarios}  # a table's title is the name alone
    # the bar's frames as (line, runs done): "compare:  20%|##  | 2/10 [..., label]"
    frames = [(i, int(line.split("|")[2].split("/")[0])) for i, line in enumerate(lines)
              if line.startswith("compare:") and line.count("|") >= 2]
    per_scenario = 2  # architectures
    for k, s in enumerate(scenarios):
        last_run = (k + 1) * per_scenario  # the bar's count when the scenario's runs end
        assert min(i for i, n in frames if n == last_run) < title[s]  # drawn, then the table
        assert all(i > title[s] for i, n in frames if n > last_run)  # the table, then on
    assert title["slow-push"] < min(i for i, line in enumerate(lines)
                                    if "exploration: " in line)
    assert [title[s] for s in scenarios] == sorted(title.values())


def test_run_refuses_status_with_quiet(capsys):
    """--status asks for the status line that --quiet silences: refused before the loop."""
    assert main(["run", str(WALL), "--status", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err == "hapticlab: error: --status and --quiet contradict each other: give one\n"


def test_the_tick_wait_is_wait_in_every_command_that_has_one(capsys):
    """run, device-server and board-emulator: one --wait over the same three words; the
    old spellings (--clock, --wait-mode) mean the same, with a notice that main()
    prints unless --quiet, and with --wait as well they are refused."""
    parser = build_parser()
    waits = {" ".join(path): a for path, command in commands(parser) for a in options(command)
             if a.dest == "wait" and a.help != argparse.SUPPRESS}
    assert set(waits) == {"run", "device-server", "board-emulator"}
    for action in waits.values():
        assert action.option_strings == ["--wait"]
        assert tuple(action.choices) == ("spin", "hybrid", "sleep")
    from hapticlab.cli.common import pop_notices

    for command, old in (("device-server", "--clock"), ("board-emulator", "--wait-mode")):
        extra = ["--port", "0"] if command == "device-server" else []
        new = parser.parse_args([command, *extra, "--wait", "sleep"])
        aliased = parser.parse_args([command, *extra, old, "sleep"])
        assert new.wait == aliased.wait == "sleep"
        assert pop_notices(aliased) == [f"hapticlab: note: {old} is deprecated; use --wait "
                                        "(same meaning)"]
        with pytest.raises(SystemExit):
            main([command, *extra, old, "sleep", "--wait", "spin"])
        assert f"{old} is the old spelling of --wait: give --wait once" in \
            capsys.readouterr().err


# -- names checked before anything prints or runs ------------------------------------
def architecture_list(err: str) -> list[str]:
    return err.rstrip("\n").split("must be one of the architectures that run on ")[1] \
        .split(": ", 1)[1].split(", ")


def test_a_bad_architecture_is_refused_before_anything_prints_in_one_form(capsys,
                                                                          monkeypatch):
    """compare and zwidth alike: nothing on stdout (compare's header was printed before),
    one line, the same words; impedance says it of its ARCH argument. The list is the
    haptic architectures that run on the device: never voltage-profile, and on a device
    without a force sensor none that needs one. The four refusals run one after another
    in one fresh process, which must not get as far as loading compare's module or the
    engine: it looks after each, so a refusal that loaded one is caught at that
    refusal, and every later one starts as clean as a fresh process would."""
    from hapticlab.controllers import REGISTRY

    haptic = [n for n in REGISTRY if n != "voltage-profile"]  # excitation: the one non-haptic
    cases = (
            (["compare", "--architecture", "open-loop-impedance,bogus"],
             "--architecture = 'bogus' is not allowed: must be one of the architectures that "
             "run on kth-ballscrew: "),
            (["zwidth", "--architecture", "bogus"],
             "--architecture = 'bogus' is not allowed: must be one of the architectures that "
             "run on kth-ballscrew: "),
            (["impedance", "nope"],
             "ARCH = 'nope' is not allowed: must be one of the architectures that run on "
             "kth-ballscrew: "),
            (["impedance", "voltage-profile"],
             "ARCH = 'voltage-profile' is not allowed: it is an excitation controller and "
             "renders no wall or impedance; must be one of the architectures that run on "
             "kth-ballscrew: "))
    # per refusal: its stderr between two markers, then [status, modules loaded, stdout]
    probe = ("import contextlib, io, json, sys\nfrom hapticlab.cli import main\n"
             "for argv in json.loads(sys.argv[1]):\n"
             "    out = io.StringIO()\n"
             "    print('<<<', file=sys.stderr, flush=True)\n"
             "    with contextlib.redirect_stdout(out):\n"
             "        code = main(argv)\n"
             "    print('>>>', file=sys.stderr, flush=True)\n"
             "    print(json.dumps([code, [m for m in ('hapticlab.compare', 'hapticlab.engine', "
             "'hapticlab.analysis.zwidth') if m in sys.modules], out.getvalue()]), "
             "file=sys.stderr, flush=True)\n")
    proc = subprocess.run([sys.executable, "-c", probe, json.dumps([a for a, _ in cases])],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert proc.returncode == 0 and proc.stdout == "", proc.stderr
    blocks = proc.stderr.split("<<<\n")[1:]
    assert len(blocks) == len(cases), proc.stderr
    for (args, head), block in zip(cases, blocks, strict=True):
        err, status = block.split(">>>\n")
        code, loaded, stdout = json.loads(status)
        assert stdout == ""
        assert [code, loaded] == [2, []], args
        assert err == "hapticlab: error: " + head + ", ".join(haptic) + "\n", err
    # the paddle has no force sensor: what needs one is neither accepted nor listed
    needs = {n for n in haptic if REGISTRY[n].needs_force_sensor}
    assert "force-feedforward-impedance" in needs and "open-loop-impedance" not in needs
    proc = in_process(capsys, monkeypatch, "compare", "--device", "rice-haptic-paddle",
                      "--architecture", "force-feedforward-impedance", check=False)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.startswith(
        "hapticlab: error: --architecture = 'force-feedforward-impedance' is not allowed: it "
        "needs a force sensor and device 'rice-haptic-paddle' has none; must be one of the "
        "architectures that run on rice-haptic-paddle: ")
    assert architecture_list(proc.stderr) == [n for n in haptic if n not in needs]


def test_stability_draws_a_bar_over_its_steps(capsys, monkeypatch):
    """Forced, the bar goes to stderr and counts the command's three steps (loading the
    analysis, the closed-form bounds, the simulated bound); the document is the same.
    The loud run a real process, its --quiet twin in this one."""
    args = ("stability", "--mass", "1", "--damping", "1", "--period", "0.001", "--json")
    loud = run(*args, progress="1")
    quiet = in_process(capsys, monkeypatch, *args, "--quiet", progress_env="1")
    assert json.loads(loud.stdout) == json.loads(quiet.stdout)
    frames = [line for line in loud.stderr.replace("\r", "\n").splitlines()
              if line.startswith("stability:") and "|" in line]
    assert [f.split("|")[2].split("[")[0].strip() for f in frames][-1] == "3/3"
    assert any("bisection on K with the engine" in f for f in frames)
    assert "%|" not in quiet.stderr
