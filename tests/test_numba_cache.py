"""numba's disk cache is keyed to the package's sources: an edited helper is never stale.

The hazard (issue 7): numba stamps a cached kernel with its own file only, so a
kernel that inlines a helper from another file is read back unchanged after the
helper is edited. Each test here runs a copy of the package in a subprocess
(``PYTHONPATH`` first, a private ``NUMBA_CACHE_DIR``), edits the helper
``current_for_force`` in ``controllers/force_stage.py`` and reads the current
reference that ``impedance_law`` (in ``controllers/impedance_law.py``, which is
not edited) computes through it.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import hapticlab

PACKAGE = Path(hapticlab.__file__).resolve().parent

PROBE = """
import json, hapticlab
from hapticlab.controllers import REGISTRY
from hapticlab.controllers.impedance_law import impedance_law
from hapticlab.device import get_preset
from hapticlab.environment import Environment
device = get_preset("kth-ballscrew")
cls = REGISTRY["open-loop-impedance"]
ctrl = cls(cls.Params(), device, Environment.thesis_walls(), 1e-3)
meas = ctrl.new_measurement()
meas[1] = 0.0255  # 0.5 mm into the upper wall at +25 mm: 13.6 A, below the limit
out = ctrl.step(ctrl.initial_state(), meas)
print(json.dumps({"file": hapticlab.__file__, "cache": hapticlab.NUMBA_CACHE_DIR,
                  "i_ref": out[3], "hits": sum(impedance_law.stats.cache_hits.values()),
                  "ratio": device.ratio, "kt": device.motor.torque_constant}))
"""

#: the compile notice's probe: one small hapticlab kernel compiled on its first call, for
#: two signatures (two compilations in one process, so the notice is seen said once), in
#: place of PROBE's law: the notice needs a compilation, not the engine's (about a second
#: on an empty cache instead of PROBE's several)
NOTICE_PROBE = """
import json, numpy as np, hapticlab
from hapticlab.analysis.metrics import turning_points
for dtype in (np.float64, np.float32):
    turning_points(np.array([0.0, 1.0, 0.0, 1.0], dtype=dtype), 0.5)
print(json.dumps({"file": hapticlab.__file__, "cache": hapticlab.NUMBA_CACHE_DIR,
                  "hits": sum(turning_points.stats.cache_hits.values())}))
"""

HELPER = "i_ref = p[_RATIO] * force / p[_KT]"
FLIPPED = "i_ref = -p[_RATIO] * force / p[_KT]"


def _probe(src: Path, cache: Path, extra_env: dict | None = None) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update({"PYTHONPATH": str(src), "NUMBA_CACHE_DIR": str(cache)}, **(extra_env or {}))
    run = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                         text=True, timeout=600, cwd=src)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1])


@pytest.fixture
def tree(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(PACKAGE, src / "hapticlab", ignore=shutil.ignore_patterns("__pycache__"))
    helper = src / "hapticlab" / "controllers" / "force_stage.py"
    assert helper.read_text().count(HELPER) == 1
    return src, helper, tmp_path / "cache"


def _flip(helper: Path) -> None:
    helper.write_text(helper.read_text().replace(HELPER, FLIPPED))


def test_an_edited_helper_reaches_the_cached_kernel_of_another_file(tree):
    src, helper, cache = tree
    first = _probe(src, cache)
    assert Path(first["file"]).is_relative_to(src)  # the copy ran, not the installed tree
    # J^T f / k_t of the wall force -k * depth, 1e6 N/m and 0.5 mm (environment docstring)
    expected = first["ratio"] * (-1.0e6 * (0.0255 - 0.025)) / first["kt"]
    assert first["i_ref"] == pytest.approx(expected, rel=1e-12)
    assert first["hits"] == 0
    folder = Path(first["cache"])
    assert folder.parent == cache / "hapticlab"  # a hashed subfolder of NUMBA_CACHE_DIR
    assert len(folder.name) == 16 and int(folder.name, 16) >= 0
    os.utime(helper, (0, 0))  # a new mtime alone changes nothing: the key is the content
    again = _probe(src, cache)
    # the kernel really came from the disk cache: a stale read was possible
    assert again["hits"] >= 1 and again["cache"] == first["cache"]
    _flip(helper)
    edited = _probe(src, cache)
    assert edited["cache"] != first["cache"]
    assert edited["i_ref"] == pytest.approx(-expected, rel=1e-12)
    assert math.copysign(1.0, edited["i_ref"]) == -math.copysign(1.0, first["i_ref"])


def test_without_the_keyed_cache_the_same_edit_is_stale(tree):
    """The control experiment: numba's own in-tree locator serves the kernel compiled
    before the edit, so the test above would catch the hazard if the keying went away.
    (If a future numba invalidates it itself, this control fails and may be dropped.)"""
    src, helper, cache = tree
    numba_only = {"NUMBA_CACHE_LOCATOR_CLASSES": "numba.core.caching.InTreeCacheLocator"}
    first = _probe(src, cache, numba_only)
    _flip(helper)
    stale = _probe(src, cache, numba_only)
    assert stale["hits"] >= 1
    assert stale["i_ref"] == first["i_ref"]



def _run_probe(src: Path, cache: Path, prelude: str = "", notice: str | None = None):
    """Run NOTICE_PROBE with stderr on a terminal (a pseudo-terminal), as a person would see it;
    returns (stdout, what the terminal received)."""
    import pty

    env = {k: v for k, v in os.environ.items()
           if not k.startswith("NUMBA_") and k != "HAPTICLAB_COMPILE_NOTICE"}
    env.update({"PYTHONPATH": str(src), "NUMBA_CACHE_DIR": str(cache)})
    if notice is not None:
        env["HAPTICLAB_COMPILE_NOTICE"] = notice
    leader, follower = pty.openpty()
    try:
        run = subprocess.run([sys.executable, "-c", prelude + NOTICE_PROBE], env=env,
                             stdout=subprocess.PIPE, stderr=follower, text=True, timeout=600,
                             cwd=src)
        os.close(follower)
        follower = -1
        chunks = []
        while True:
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # EIO: the terminal's other end is closed and drained
                break
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        if follower >= 0:
            os.close(follower)
        os.close(leader)
    terminal = b"".join(chunks).decode(errors="replace")
    assert run.returncode == 0, terminal
    return json.loads(run.stdout.strip().splitlines()[-1]), terminal


def test_a_cold_cache_says_it_compiles_once_and_a_warm_one_says_nothing(tree, tmp_path):
    """Issue 10: numba's first compilation (7-13 s) must not be silence. With stderr on a
    terminal, a fresh NUMBA_CACHE_DIR compiles and the notice is on stderr once (stdout
    keeps the JSON); the second process finds every kernel in the cache (the probe's
    cache hits) and prints nothing. Off a terminal it is silent unless
    HAPTICLAB_COMPILE_NOTICE=1, and set_compile_notice(False) silences it."""
    from hapticlab._numba_cache import COMPILE_NOTICE

    src, _, cache = tree
    out, terminal = _run_probe(src, cache)
    assert out["hits"] == 0
    assert terminal.count(COMPILE_NOTICE) == 1, terminal
    out, terminal = _run_probe(src, cache)
    assert out["hits"] >= 1
    assert COMPILE_NOTICE not in terminal, terminal
    out, terminal = _run_probe(src, tmp_path / "cache2", notice="0")
    assert out["hits"] == 0 and COMPILE_NOTICE not in terminal
    out, terminal = _run_probe(
        src, tmp_path / "cache3", "import hapticlab._numba_cache as c\n"
        "c.set_compile_notice(False)\n")
    assert out["hits"] == 0 and COMPILE_NOTICE not in terminal


def test_off_a_terminal_the_notice_is_printed_only_when_asked(tree, tmp_path):
    from hapticlab._numba_cache import COMPILE_NOTICE

    src, _, _ = tree
    for notice, expected in ((None, 0), ("1", 1)):
        env = {k: v for k, v in os.environ.items()
               if not k.startswith("NUMBA_") and k != "HAPTICLAB_COMPILE_NOTICE"}
        env.update({"PYTHONPATH": str(src), "NUMBA_CACHE_DIR": str(tmp_path / str(notice))})
        if notice is not None:
            env["HAPTICLAB_COMPILE_NOTICE"] = notice
        run = subprocess.run([sys.executable, "-c", NOTICE_PROBE], env=env,
                             capture_output=True, text=True, timeout=600, cwd=src)
        assert run.returncode == 0, run.stderr
        assert run.stderr.count(COMPILE_NOTICE) == expected, run.stderr
