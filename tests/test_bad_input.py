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
