"""Nasty input through the command line: a one-line message and exit status 2, never a
traceback (each case one a reviewer found giving a traceback)."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

from hapticlab.analysis.metrics import summarize
from hapticlab.cli import main

GOOD = {
    "device": 'preset = "kth-ballscrew"',
    "controller": 'architecture = "current-loop-impedance"',
    "operator": 'type = "hand"\nmotion = { type = "sine", amplitude = 0.03, frequency = 0.5 }',
    "simulation": "duration = 0.2\nperiod = 0.001",
}


def scenario(tmp_path, **sections):
    parts = {**GOOD, **sections}
    text = "\n".join(f"[{name}]\n{textwrap.dedent(body)}\n" for name, body in parts.items())
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


CASES = {
    "preset list": {"device": 'preset = ["a"]'},
    "architecture list": {"controller": 'architecture = ["a"]'},
    "transmission list": {"device": 'preset = "kth-ballscrew"\ntransmission = [1]'},
    "signal type list": {"operator": 'type = "hand"\nmotion = { type = ["sine"] }'},
    "operator type number": {"operator": "type = 3"},
    "motion not a table": {"operator": 'type = "hand"\nmotion = "sine"'},
    "profile string": {"controller": 'architecture = "voltage-profile"\nprofile = "abc"'},
    "profile number": {"controller": 'architecture = "voltage-profile"\nprofile = 5'},
    "duration huge": {"simulation": "duration = 1e9\nperiod = 0.001"},
    "substeps huge": {"simulation": "duration = 1.0\nperiod = 0.001\nsubsteps = 1e9"},
    "delay huge": {"simulation": "duration = 1.0\nperiod = 0.001\ndelay = 1e12"},
    "profile duration huge": {"controller": 'architecture = "voltage-profile"\n'
                                            'duration = 1e12'},
    "pitch underflow": {"device": 'preset = "kth-ballscrew"\npitch = 1e-300'},
    "omega overflow": {"controller": 'architecture = "current-loop-impedance"\n'
                                     "omega1 = 1e200\nomega2 = 1e200"},
    "string for a number": {"device": 'preset = "kth-ballscrew"\nresistance = "2"'},
    "bool for a number": {"device": 'preset = "kth-ballscrew"\nresistance = true'},
    "inf": {"device": 'preset = "kth-ballscrew"\ninductance = inf'},
    "period too long": {"simulation": "duration = 10.0\nperiod = 10.0"},
    "number for a flag": {"simulation": "duration = 0.2\nperiod = 0.001\nlocked = 1"},
    "string for a flag": {"controller": 'architecture = "current-loop-impedance"\n'
                                        'filtered = "yes"'},
}


@pytest.mark.parametrize("name", CASES)
def test_scenario_errors_are_messages(name, tmp_path, capsys):
    path = scenario(tmp_path, **CASES[name])
    assert main(["simulate", str(path), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("hapticlab: error: ")
    assert captured.err.count("\n") == 1
    assert captured.out == ""


def test_non_utf8_files(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"[device]\npreset = \"\xff\xfe\"\n")
    assert main(["simulate", str(bad)]) == 2
    assert "not UTF-8" in capsys.readouterr().err
    (tmp_path / "t.csv").write_bytes(b"0,0\n1,\xff\n")
    path = scenario(tmp_path, operator='type = "hand"\nmotion = { type = "csv", path = "t.csv" }')
    assert main(["simulate", str(path)]) == 2
    assert "not UTF-8" in capsys.readouterr().err


@pytest.mark.parametrize("args", [
    ["--omega1", "1e200", "--omega2", "1e200"],
    ["--omega1", "300", "--omega2", "250", "--period", "1e300"],
    ["--omega1", "300", "--omega2", "250", "--period", "1e-300"],
    ["--omega1", "nan", "--omega2", "250"],
])
def test_design_errors_are_messages(args, capsys):
    with pytest.raises(SystemExit) if "nan" in args else _no_exit():
        rc = main(["design", "current-loop", *args])
        assert rc == 2
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err


class _no_exit:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_an_overflowing_plant_is_refused(tmp_path, capsys):
    path = scenario(tmp_path, operator='type = "hand"\nstiffness = 1e300\n'
                                       'motion = { type = "hold", level = 0.01 }')
    assert main(["simulate", str(path), "--json"]) == 2
    assert "discretization" in capsys.readouterr().err


def test_summary_of_a_diverged_run_is_valid_json():
    """Non-finite values become null and the run is unstable (``json.dumps`` with
    ``allow_nan=False`` would refuse NaN)."""
    from hapticlab.scenario import load_scenario

    res = load_scenario(__import__("pathlib").Path(__file__).parent.parent
                        / "examples" / "free_space.toml").run()
    res.signals["position_m"][-10:] = np.nan
    res.signals["current_A"][-10:] = np.inf
    summary = summarize(res)
    assert summary["stable"] is False
    assert summary["max_current_A"] is None
    json.dumps(summary, allow_nan=False)


# -- outputs and options: refused before any run, one line, exit status 2 -------------
def _output_cases(tmp_path):
    good = scenario(tmp_path)
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    missing = tmp_path / "no_such_folder"
    return {
        "plot format": ["simulate", good, "--plot", tmp_path / "r.xyz"],
        "plot folder missing": ["simulate", good, "--plot", missing / "r.png"],
        "csv folder missing": ["simulate", good, "--csv", missing / "r.csv"],
        "csv is a folder": ["simulate", good, "--csv", tmp_path],
        "plot and csv one path": ["simulate", good, "--plot", tmp_path / "r.png",
                                  "--csv", tmp_path / "r.png"],
        "report is a file": ["compare", "--report", a_file],
        "architectures empty": ["compare", "--architecture", ""],
        "architectures commas": ["compare", "--architecture", ",,"],
        "zwidth plot format": ["zwidth", "--plot", tmp_path / "z.gif2"],
        "zwidth excitation": ["zwidth", "--architecture", "voltage-profile"],
        "impedance plot folder": ["impedance", "open-loop-impedance", "--plot",
                                  missing / "i.png"],
        "impedance excitation": ["impedance", "voltage-profile"],
        "wall damping without a wall": ["impedance", "open-loop-impedance",
                                        "--wall-damping", "5"],
        "zeta without filtered": ["design", "current-loop", "--omega1", "300", "--omega2",
                                  "250", "--zeta", "0.5"],
    }


OUTPUT_CASES = ("plot format", "plot folder missing", "csv folder missing", "csv is a folder",
                "plot and csv one path", "report is a file", "architectures empty",
                "architectures commas", "zwidth plot format", "zwidth excitation",
                "impedance plot folder", "impedance excitation", "wall damping without a wall",
                "zeta without filtered")


def test_the_case_names_are_the_cases(tmp_path):
    assert set(OUTPUT_CASES) == set(_output_cases(tmp_path))


@pytest.mark.parametrize("case", OUTPUT_CASES)
def test_bad_outputs_and_ignored_options_are_one_line(case, tmp_path, capsys):
    """Each case ends with exit status 2 and one line naming the flag, before anything
    runs (the report folder is not made, no file is written)."""
    args = [str(a) for a in _output_cases(tmp_path)[case]]
    before = sorted(p.name for p in tmp_path.rglob("*"))
    assert main(args) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("hapticlab: error: ")
    assert captured.err.count("\n") == 1
    assert "Traceback" not in captured.err
    flag = next((a for a in args if a.startswith("--") and a[2:] in captured.err), None)
    assert flag is not None or "architecture" in captured.err, captured.err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_bad_output_as_a_real_process_prints_no_traceback(tmp_path):
    """The same through a real process (what a user sees): one line on stderr."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "hapticlab.cli", "simulate",
                           str(scenario(tmp_path)), "--plot", str(tmp_path / "x" / "r.png")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


# -- every float option of every command: nan and inf are one line, exit status 2 --------
def _commands():
    """``(argv prefix, sub-parser)`` for every command, ``design``'s tools included."""
    from hapticlab.cli import build_parser

    root = build_parser()._subparsers._group_actions[0].choices
    for name, parser in root.items():
        if parser._subparsers is not None:  # a group of tools
            for tool, sub in parser._subparsers._group_actions[0].choices.items():
                yield [name, tool], sub
        else:
            yield [name], parser


def _required(parser, skip) -> list[str]:
    """Placeholders for the required arguments (parsing never reads the files)."""
    argv: list[str] = []
    for action in parser._actions:
        if action is skip:
            continue
        if not action.option_strings and action.nargs in (None, "?") and \
                action.dest not in ("help",) and action.nargs != "?":
            argv.append("x.toml")
        elif action.option_strings and action.required:
            argv += [action.option_strings[0], "300"]
    return argv


def _float_options():
    """Every option whose converter turns "0.5" into a float, whatever its ``type=``
    (a test that walks the parser, not a list kept by hand)."""
    found = []
    for prefix, parser in _commands():
        for action in parser._actions:
            if not action.option_strings or action.type is None or action.nargs == 0:
                continue
            try:
                probe = action.type("0.5")
            except Exception:  # an int, a port, a path-like: not a float option
                continue
            if isinstance(probe, float):
                found.append((prefix, parser, action))
    return found


FLOAT_OPTIONS = _float_options()


def test_the_walk_finds_the_float_options_of_every_family():
    """The walk is not empty: the live loop's, the offline commands' and the servers'."""
    names = {(" ".join(prefix), a.option_strings[-1]) for prefix, _, a in FLOAT_OPTIONS}
    for expected in [("run", "--rate"), ("run", "--duration"), ("run", "--watchdog"),
                     ("stability", "--mass"), ("zwidth", "--virtual-damping-range"),
                     ("design current-loop", "--omega1"), ("device-server", "--rate"),
                     ("board-emulator", "--command-timeout"), ("compare", "--wall-stiffness")]:
        assert expected in names, expected
    assert len(names) >= 25


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "NaN"])
@pytest.mark.parametrize("case", FLOAT_OPTIONS,
                         ids=[f"{' '.join(p)} {a.option_strings[-1]}" for p, _, a in FLOAT_OPTIONS])
def test_every_float_option_refuses_a_non_finite_value_in_one_line(case, value, capsys):
    """Refused while parsing (``_finite``), or by the command's own range check before it
    does anything (``type=float`` in device-server and board-emulator, whose message
    gives the range): one line naming the flag and the value, and what is allowed."""
    prefix, parser, action = case
    flag = action.option_strings[-1]
    n = action.nargs if isinstance(action.nargs, int) else 1
    # argparse reads a leading '-' as an option, and only FLAG=VALUE passes one, for a single
    # value: a two-value option given "-inf -inf" is refused for its count, still in one line
    by_count = value.startswith("-") and n > 1
    given = [f"{flag}={value}"] if n == 1 else [flag, *[value] * n]
    argv = [*prefix, *_required(parser, action), *given]
    try:
        code = main(argv)
    except SystemExit as stop:
        code = stop.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "usage:" not in err and "Traceback" not in err, err
    told = err.removeprefix("hapticlab: error: ")
    if by_count:
        assert flag in told and f"expected {n} arguments" in told, err
        return
    # the flag, or (board-emulator's --command-timeout) the field it sets
    named = (flag, action.dest + "_s")
    assert told.split(" = ")[0] in named, err
    assert told.split(" = ", 1)[1].split(" ")[0].strip("'").lower() == value.lower(), err
    assert "is not allowed: must be a finite number" in told, err


@pytest.mark.parametrize("argv, words", [
    (["run", "x.toml", "--wait", "fast"], "--wait = 'fast' is not allowed: must be one of "
                                          "spin, hybrid, sleep"),
    (["tune", "x.toml", "--objective", "stiffness", "--budget", "2.5"],
     "--budget = '2.5' is not allowed: must be a whole number"),
    (["compare", "--budget", "-1"],
     "--budget = '-1' is not allowed: it is not a whole number >= 0"),
    (["stability", "--mass", "heavy"],
     "--mass = 'heavy' is not allowed: must be a finite number"),
    (["run"], "the following arguments are required: scenario"),
])
def test_other_parse_errors_are_one_line_too(argv, words, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "usage:" not in err
    assert err.startswith(f"hapticlab: error: {words}"), err


def test_nan_rate_and_duration_in_a_real_process():
    """What the issue saw, as a user sees it: one line, status 2, no usage block."""
    import subprocess
    import sys

    for flag in ("--rate", "--duration"):
        proc = subprocess.run([sys.executable, "-m", "hapticlab.cli", "run",
                               "examples/wall.toml", flag, "nan"], capture_output=True,
                              text=True, timeout=120, cwd=__import__("pathlib").Path(
                                  __file__).parents[1])
        assert proc.returncode == 2
        assert proc.stderr == (f"hapticlab: error: {flag} = 'nan' is not allowed: must be a "
                               "finite number (not nan or inf); see hapticlab run --help\n")


# -- a file's name says its format --------------------------------------------------
@pytest.mark.parametrize("argv, flag", [
    (["run", "SCENARIO", "--record", "OUT/r.mat"], "--record"),
    (["run", "SCENARIO", "--record", "OUT/r.parquet"], "--record"),
    (["run", "SCENARIO", "--record", "OUT/r.json"], "--record"),
    (["simulate", "SCENARIO", "--csv", "OUT/r.mat"], "--csv"),
    (["simulate", "SCENARIO", "--mat", "OUT/r.csv"], "--mat"),
    (["simulate", "SCENARIO", "--mat", "OUT/r"], "--mat"),
])
def test_a_name_whose_suffix_is_not_its_format_is_refused(argv, flag, tmp_path, capsys):
    """``run --record x.mat`` once wrote CSV text under a .mat name: refused before the
    run (a recording is streamed CSV so that a killed run leaves it readable; `hapticlab
    export` makes the .mat), and nothing is written."""
    argv = [str(scenario(tmp_path)) if a == "SCENARIO" else a.replace("OUT", str(tmp_path))
            for a in argv]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"hapticlab: error: {flag} ") and err.count("\n") == 1
    assert "is not allowed" in err and "must end in ." in err
    if flag == "--record":
        assert "hapticlab export" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_the_recording_api_refuses_a_mat_name_too(tmp_path):
    """``LiveRun(record="x.mat")`` reaches the same writer: refused, no file made."""
    from hapticlab.errors import ParameterError
    from hapticlab.runtime.recording import RecordingWriter

    with pytest.raises(ParameterError, match=r"record = '.*x\.mat' is not allowed: .*\.csv"):
        RecordingWriter(tmp_path / "x.mat", ("tick",), {})
    assert list(tmp_path.iterdir()) == []


def test_simulate_mat_and_csv_hold_the_same_numbers(tmp_path):
    """The .mat that simulate writes is MATLAB (scipy's reader opens it) with the columns
    and values of its CSV (read by numpy's text reader): the two formats agree."""
    from scipy.io import loadmat

    csv, mat = tmp_path / "r.csv", tmp_path / "r.mat"
    assert main(["simulate", str(scenario(tmp_path)), "--csv", str(csv), "--mat", str(mat),
                 "--quiet", "--json"]) == 0
    header = csv.read_text().splitlines()[0].split(",")
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    m = loadmat(mat)
    for i, name in enumerate(header):
        np.testing.assert_array_equal(m[name.replace(".", "_")].ravel(), data[:, i])


def test_a_scheduler_address_that_answers_in_another_protocol_is_one_line(tmp_path, capsys):
    """Found by running the README's cluster line: an address where something else
    answers (here a real socket that replies as a web server would) read as a Dask frame
    of exabytes, and the sweep died with a MemoryError traceback."""
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()

    def answer() -> None:
        conn, _ = server.accept()
        conn.recv(65536)
        conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n" * 8)
        conn.close()

    threading.Thread(target=answer, daemon=True).start()
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(f'scenario = "{scenario(tmp_path).as_posix()}"\nmetrics = ["stable"]\n'
                     '[axes]\n"controller.omega1" = [300.0, 600.0]\n')
    try:
        rc = main(["sweep", str(sweep), "--scheduler",
                   f"tcp://127.0.0.1:{server.getsockname()[1]}", "--quiet"])
    finally:
        server.close()
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1, err
    assert err.startswith("hapticlab: error: --scheduler 'tcp://127.0.0.1:") and \
        "Dask scheduler" in err


@pytest.mark.parametrize("argv", [
    ["run", "{f}"], ["impedance", "--scenario", "{f}"], ["compare", "--scenario", "{f}"],
    ["stability", "--scenario", "{f}"]])
def test_a_command_of_1_dof_scenarios_refuses_an_n_joint_one_in_one_line(argv, capsys):
    """The live loop and the 1-DoF analyses ended in a traceback (AttributeError) on the
    PHANToM's example; now one line names the file, its device and what takes it."""
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "examples" / "phantom_plane.toml"
    assert main([a.format(f=path) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert str(path) in err[0] and "'phantom-premium-1.5', 3 joints" in err[0]
    assert f"`hapticlab {argv[0]}` takes 1-DoF scenarios only" in err[0]
