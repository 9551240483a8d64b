"""The test lists CI schedules by (tests/conftest.py) name tests that exist: a renamed or
deleted test would otherwise move silently to another phase, or out of one."""

from __future__ import annotations

import ast
from pathlib import Path

import conftest

HERE = Path(__file__).parent


def _test_names(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    return {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}


def test_every_named_file_and_test_exists():
    files = conftest.REALTIME_FILES | conftest.OWN_CACHE_FILES
    for name in files:
        assert (HERE / name).is_file(), name
    for name, test in conftest.OFF_CLOCK_TESTS | conftest.OWN_CACHE_TESTS:
        assert test in _test_names(HERE / name), (name, test)
    # an off-clock test is one of a real-clock file's (elsewhere it means nothing)
    assert {name for name, _ in conftest.OFF_CLOCK_TESTS} <= conftest.REALTIME_FILES
    # the files run beside the real-clock phase are real-clock files (.ci/run collects
    # only their tests that are not realtime there, and the workers skip them)
    assert conftest.BESIDE_CLOCK_FILES <= conftest.REALTIME_FILES
    for name in conftest.BESIDE_CLOCK_FILES:
        assert (HERE / name).is_file(), name


#: what a file beside the real-clock phase at the lowest priority must not use: a process,
#: a socket, the clock, a sleep, a cluster (a starved core would stretch any of them), nor
#: the in-process command runner (commands may start a loop)
BESIDE_WORKER_FORBIDDEN = ("subprocess", "Popen", "socket", "sleep", "perf_counter",
                           "time.time", "monotonic", "LocalCluster", "Client(",
                           "in_process", "cli import main", "runtime")


def test_the_workers_files_beside_the_clock_compute_only():
    assert not conftest.BESIDE_WORKER_FILES & (conftest.REALTIME_FILES
                                               | conftest.OWN_CACHE_FILES)
    for name in conftest.BESIDE_WORKER_FILES:
        text = (HERE / name).read_text()
        used = [word for word in BESIDE_WORKER_FORBIDDEN if word in text]
        assert not used, (name, used)
