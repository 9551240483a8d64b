"""A hapticlab process ends without the interpreter's teardown (hapticlab.process_exit),
and loses nothing the interpreter's own exit would have done first: its threads finish,
its ``atexit`` functions run, its buffered output reaches the reader, and its status is
the one given. Each is checked in a real process against what Python's own exit does."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

#: a process that leaves each kind of exit work undone when its last line is reached
SCRIPT = textwrap.dedent('''
    import atexit, sys, tempfile, threading, time, pathlib
    out = pathlib.Path(sys.argv[1])
    atexit.register(lambda: (out / "atexit").write_text("ran"))
    # a temporary directory left to its finalizer (weakref.finalize, run at exit)
    left = tempfile.TemporaryDirectory(dir=out)
    (out / "tmpdir").write_text(left.name)
    def late():
        time.sleep(0.3)
        (out / "thread").write_text("done")
    threading.Thread(target=late).start()
    # more than a pipe holds (64 KiB), in small writes: the tail is left in the buffer
    for _ in range(1000):
        sys.stdout.write("x" * 201)
    {end}
''')


@pytest.mark.parametrize("end", ["sys.exit(3)", "from hapticlab.process_exit import "
                                 "exit_now; exit_now(3)"])
def test_the_fast_exit_does_what_pythons_exit_does_first(end, tmp_path):
    # buffered, as a user's shell runs it (this machine sets PYTHONUNBUFFERED)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    proc = subprocess.run([sys.executable, "-c", SCRIPT.format(end=end), str(tmp_path)],
                          capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 3
    assert proc.stdout == "x" * 201_000
    assert (tmp_path / "atexit").read_text() == "ran"
    assert (tmp_path / "thread").read_text() == "done"
    assert not Path((tmp_path / "tmpdir").read_text()).exists()


def test_the_command_line_ends_through_it_with_its_status(tmp_path):
    """``python -m hapticlab.cli`` and the ``hapticlab`` script keep main's status: 0 for
    a listing, 2 for bad input with its one line."""
    ok = subprocess.run([sys.executable, "-m", "hapticlab.cli", "presets", "--json"],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and ok.stdout.lstrip().startswith("{")
    bad = subprocess.run([sys.executable, "-m", "hapticlab.cli", "simulate",
                          str(tmp_path / "absent.toml")], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
