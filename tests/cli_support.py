"""``main(ARGS)`` in the test's own process, as a user's ``hapticlab ARGS`` would run it:
for the tests whose subject is a command's document, not its process (a process start and
the kernels' load from the cache cost seconds each, the command's own work much less).
Every command still runs at least once in a process of its own (tests/test_cli_output.py)."""

from __future__ import annotations

import logging
import subprocess
import warnings
from pathlib import Path

from hapticlab import _numba_cache
from hapticlab import progress as progress_state
from hapticlab.cli import main

ROOT = Path(__file__).resolve().parent.parent


def in_process(capsys, monkeypatch, *args, progress_env: str | None = None,
               check: bool = True) -> subprocess.CompletedProcess:
    """``main(ARGS)`` here, as :func:`run` would run it (the same environment, the
    repository as the working folder): its exit status, stdout and stderr (capsys keeps
    them apart). main() sets --quiet's global switches on each call; they are put back
    to a plain run's afterwards, so that no later test inherits them."""
    monkeypatch.delenv("HAPTICLAB_PROGRESS", raising=False)
    if progress_env is not None:
        monkeypatch.setenv("HAPTICLAB_PROGRESS", progress_env)
    monkeypatch.chdir(ROOT)
    capsys.readouterr()  # what earlier steps printed is not this command's
    argv = [str(a) for a in args]
    records: list[logging.LogRecord] = []
    keep = logging.Handler(logging.WARNING)
    keep.emit = records.append
    root = logging.getLogger()
    root.addHandler(keep)
    with warnings.catch_warnings(record=True) as caught:
        _process_warning_filters()
        try:
            code = main(argv)
        except SystemExit as exit_:  # argparse's refusals
            code = exit_.code
        finally:
            root.removeHandler(keep)
            progress_state.set_quiet(False)
            _numba_cache.set_compile_notice(True)
    out, err = capsys.readouterr()
    # what a process of its own would also have put on its stderr, which capsys does not
    # see here: Python's warnings (shown there once per place under the interpreter's
    # default filters) and log records of WARNING and above (logging's last resort
    # handler prints those where none is configured). Left out: writes to file
    # descriptor 2 below sys.stderr, and what a process prints as it exits; each file
    # keeps one refusal in a real process for those.
    err += "".join(warnings.formatwarning(w.message, w.category, w.filename, w.lineno)
                   for w in caught)
    err += "".join(record.getMessage() + "\n" for record in records)
    if check:
        assert code == 0, err
    return subprocess.CompletedProcess(argv, code, out, err)


def _process_warning_filters() -> None:
    """The warning filters of a plain ``python`` process (the interpreter's defaults,
    ``python -W`` unset): shown once per place, the deprecation, import and resource
    warnings ignored outside ``__main__``."""
    warnings.resetwarnings()
    warnings.simplefilter("default")
    for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                     ResourceWarning):
        warnings.filterwarnings("ignore", category=category)
