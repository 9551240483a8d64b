"""Outputs the command line writes whole or not at all.

A command's file (a plot, a CSV, a ``.mat``) or report folder is written under a
temporary name beside it and renamed onto its own name only once it is whole, so
that Ctrl-C (or any error) in the middle leaves nothing half-written: the partial
file or folder is removed on the way out, and an older file of that name is kept
untouched until the new one replaces it. On one file system a rename is atomic
(POSIX ``rename(2)``), so a reader sees the old file or the new one, never a mix.
A run killed outright (SIGKILL, power loss) can leave the temporary file, hidden
(its name starts with a dot) and named ``.NAME.partial-PID...``.
"""

from __future__ import annotations

import os
import secrets
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import HapticlabError


def _told_as(err: HapticlabError, tmp: Path, path: Path) -> HapticlabError:
    """The writer's error in the name the user gave, not the temporary one."""
    return HapticlabError(str(err).replace(str(tmp), str(path)))


@contextmanager
def staged(path: Path) -> Iterator[Path]:
    """A temporary sibling of ``path`` (same folder, same suffix: a plot's format is its
    suffix) to write; renamed onto ``path`` when the block ends normally, removed when it
    raises (KeyboardInterrupt included)."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")
    try:
        yield tmp
    except HapticlabError as err:
        tmp.unlink(missing_ok=True)
        raise _told_as(err, tmp, path) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if tmp.exists():
        os.replace(tmp, path)


@contextmanager
def staged_dir(path: Path) -> Iterator[Path]:
    """A temporary folder beside ``path`` (in its nearest existing ancestor) to fill;
    when the block ends normally its files move into ``path`` (made if missing, each
    file renamed over one of the same name), and when it raises the folder is removed
    with everything in it."""
    path = Path(path)
    base = next((p for p in path.parents if p.exists()), Path("."))
    # made as mkdir makes any folder (the umask's mode, not mkdtemp's 0700): the report
    # folder it becomes keeps the permissions a folder made in place would have
    tmp = base / f".{path.name}.partial-{os.getpid()}-{secrets.token_hex(4)}"
    tmp.mkdir()
    try:
        yield tmp
    except HapticlabError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise _told_as(err, tmp, path) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp, path)
        return
    for entry in tmp.iterdir():
        os.replace(entry, path / entry.name)
    tmp.rmdir()
