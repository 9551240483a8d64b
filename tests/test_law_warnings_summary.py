"""A law's word on its own defaults reaches the run's summary (``TaskLaw.default_warnings``,
asked for and shown by ``engine.articulated_run.task_summary`` in words and JSON ``warnings``).

``examples/phantom_plane.toml`` under ``friction-compensated-impedance`` with its default
back-EMF compensation: the law's linear model with its drives finds the contact pair
growing and names ``back_emf_compensation`` (tests/test_task_drive_model.py checks the
sentence against the model), and the run itself shows what the sentence warns of: a
joint current-limited or saturated on more than a fifth of the ticks (~30%, closing note
of tranche 7). The example as written (open loop, compensation off) gets no such line."""

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np

from hapticlab.engine.articulated_run import law_warnings, task_summary
from hapticlab.scenario import load_scenario

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "phantom_plane.toml"


def _friction_compensated(tmp_path) -> Path:
    text = EXAMPLE.read_text()
    assert text.count('architecture = "open-loop-impedance"') == 1
    assert text.count("back_emf_compensation = false\n") == 1
    path = tmp_path / "plane_friction.toml"
    path.write_text(text.replace('architecture = "open-loop-impedance"',
                                 'architecture = "friction-compensated-impedance"')
                    .replace("back_emf_compensation = false\n", ""))
    return path


def test_the_laws_warning_is_in_the_summary_and_the_run_bears_it_out(tmp_path):
    result = load_scenario(_friction_compensated(tmp_path)).run()
    summary = task_summary(result)
    said = [w for w in summary["warnings"] if "back_emf_compensation" in w]
    assert len(said) == 1, summary["warnings"]
    assert said[0] in law_warnings(result)
    # asked at the start posture the file gives (its pole figures depend on the posture)
    posture = tomllib.loads(EXAMPLE.read_text())["simulation"]["initial_joint_angles"]
    assert said[0] in result.context["law"].default_warnings(np.array(posture),
                                                             result.context["hand"])
    assert max(summary["saturated_fraction"]) > 0.2  # the run shows the warned-of cycling


def test_the_example_as_written_has_no_word_from_its_law():
    result = load_scenario(EXAMPLE).run()
    assert law_warnings(result) == []
    assert not any("back_emf_compensation" in w or "user_damping" in w
                   for w in task_summary(result)["warnings"])


def test_simulate_json_lists_it(tmp_path):
    done = subprocess.run([sys.executable, "-m", "hapticlab.cli", "simulate",
                           str(_friction_compensated(tmp_path)), "--json"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    warnings = json.loads(done.stdout)["warnings"]
    assert sum("back_emf_compensation" in w for w in warnings) == 1, warnings
