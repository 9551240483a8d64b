"""Start-up and chatter of the command line: building the parser (what ``hapticlab
--help`` does, and every command first) loads no numerical kernels, and ``--quiet``
silences the first run's compile notice and the old spellings' notices.

Each check runs in a fresh process, as a user starts the command."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from hapticlab._numba_cache import COMPILE_NOTICE

ROOT = Path(__file__).resolve().parent.parent

#: modules that building the parser must leave unimported: numba (0.2-0.3 s, ``python -X
#: importtime``) and the hapticlab modules that pull it in (the device models, the hand,
#: its signals), and numpy (0.1 s: the command modules import the library inside their
#: ``command``; hapticlab.cli.app lists them).
NOT_AT_START = ("numba", "numpy", "hapticlab.device", "hapticlab.device.device",
                "hapticlab.operator", "hapticlab.signals", "hapticlab.engine",
                "hapticlab.runtime.sim_device", "control", "scipy", "matplotlib")


def _fresh(code: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=600, env=env)


def test_building_the_parser_loads_no_kernels():
    probe = ("import json, sys\nfrom hapticlab.cli import build_parser\nbuild_parser()\n"
             f"print(json.dumps([m for m in {list(NOT_AT_START)!r} if m in sys.modules]))")
    out = _fresh(probe)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == []


def test_help_prints_without_loading_numba():
    """``hapticlab --help`` itself (argparse exits inside main): numba never loaded."""
    probe = ("import sys\nfrom hapticlab.cli import main\ntry:\n    main(['--help'])\n"
             "except SystemExit:\n    pass\nprint('numba' in sys.modules, file=sys.stderr)")
    out = _fresh(probe)
    assert out.returncode == 0, out.stderr
    assert "usage: hapticlab" in out.stdout
    assert out.stderr.strip().splitlines()[-1] == "False"


#: one small kernel of hapticlab's, compiled on its first call (about a second on an
#: empty cache): what :func:`_cold` compiles after the command, where a command that runs
#: the engine would compile all of it (tens of seconds on this project's 2-core machine)
SMALL_KERNEL = ("import numpy as np\nfrom hapticlab.analysis.metrics import turning_points\n"
                "turning_points(np.array([0.0, 1.0, 0.0, 1.0]), 0.5)\n")


def _cold(tmp_path: Path, name: str, *args: str) -> subprocess.CompletedProcess:
    """``hapticlab ARGS`` (``main()`` in a fresh process), then :data:`SMALL_KERNEL`
    compiled in that process, on an empty kernel cache of its own, the notice forced on
    even though stderr is a pipe."""
    env = {k: v for k, v in os.environ.items() if k not in ("HAPTICLAB_PROGRESS",)}
    env.update(NUMBA_CACHE_DIR=str(tmp_path / name), HAPTICLAB_COMPILE_NOTICE="1")
    code = ("import sys\nfrom hapticlab.cli import main\nstatus = main(sys.argv[1:])\n"
            + SMALL_KERNEL + "sys.exit(status)\n")
    return subprocess.run([sys.executable, "-c", code, *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=600, env=env)


def test_quiet_silences_the_compile_notice(tmp_path):
    """On an empty cache the process compiles a kernel after ``main()`` has read the
    flags, as a command that runs the engine does inside it (the same ``numba:compile``
    event, the same switch, :func:`hapticlab._numba_cache.set_compile_notice`): the notice
    comes once without --quiet and not with it, and the result is the same. The command
    is ``presets`` of one 1-DoF preset (it compiles nothing itself: the whole list would
    compile the n-joint presets' kinematics for their task masses, 10 s cold) and the
    kernel a small one, so that the check costs a second's compile, not the engine's; a
    real command's cold compile and
    its notice are test_cli_interrupt.py's (Ctrl-C while numba compiles) and
    test_numba_cache.py's."""
    args = ("presets", "kth-ballscrew", "--json")
    loud = _cold(tmp_path, "loud", *args)
    quiet = _cold(tmp_path, "quiet", *args, "--quiet")
    assert loud.returncode == 0 and quiet.returncode == 0, loud.stderr + quiet.stderr
    assert loud.stderr.splitlines().count(COMPILE_NOTICE) == 1
    assert COMPILE_NOTICE not in quiet.stderr
    assert quiet.stderr == ""
    assert json.loads(quiet.stdout) == json.loads(loud.stdout)
    # the quiet run compiled too: it filled its own cache
    assert any((tmp_path / "quiet").rglob("*.nbi"))
