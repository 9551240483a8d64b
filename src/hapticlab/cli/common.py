"""What every command of the command line shares: its parser, its argument types and
options, its checks of outputs and names, its JSON and warnings printing, the old
spellings' action, and outputs written whole or not at all.

This is the public helper module of :mod:`hapticlab.cli`: a command module (one per
command, :mod:`hapticlab.cli.app` lists them) imports what it needs from here, and nothing
here imports a command module or :mod:`~hapticlab.cli.app`. It loads no numerical module
at import (building the parser, which every command and ``--help`` do, imports it): each
helper imports what it uses when called.

Outputs written whole (:func:`staged`, :func:`staged_dir`): a command's file (a plot, a
CSV, a ``.mat``) or report folder is written under a temporary name beside it and
renamed onto its own name only once it is whole, so that Ctrl-C (or any error) in the
middle leaves nothing half-written: the partial file or folder is removed on the way
out, and an older file of that name is kept untouched until the new one replaces it. On
one file system a rename is atomic (POSIX ``rename(2)``), so a reader sees the old file
or the new one, never a mix. A run killed outright (SIGKILL, power loss) can leave the
temporary file, hidden (its name starts with a dot) and named ``.NAME.partial-PID...``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import secrets
import shutil
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..errors import HapticlabError


# -- printing, argument types, the parser -----------------------------------------
def print_json(obj: Any) -> None:
    from ..analysis.estimate import jsonable

    print(json.dumps(jsonable(obj), indent=2, allow_nan=False, default=_jsonable))


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON serializable: {value!r}")


def whole(text: str) -> int:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: it is not a whole "
                                         "number >= 0") from None
    if not math.isfinite(value) or value != int(value) or value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: it is not a whole "
                                         "number >= 0")
    return int(value)


def finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: must be a finite "
                                         "number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: must be a finite number "
                                         "(not nan or inf)")
    return value


#: what argparse's own ``type=`` converters allow, in our words
_TYPE_ALLOWED = {int: "must be a whole number", float: "must be a finite number"}


class Parser(argparse.ArgumentParser):
    """argparse with the command line's one-line errors.

    A bad value prints ``hapticlab: error: FLAG = 'VALUE' is not allowed: must be ...``
    (the flag, the value and what is allowed) and exits with status 2, as every other
    bad input does; argparse's usage block is for ``--help``. A float option's type is
    :func:`finite` (nan and inf refused here), or ``float`` where the command checks the
    value against its range itself (``check_number``: "must be a finite number > 0 and
    <= 10000 (Hz)" says more than this parser could); ``tests/test_bad_input.py`` walks
    every option of every command with nan and inf.
    """

    def _flag(self, action: argparse.Action) -> str:
        return action.option_strings[-1] if action.option_strings else \
            (action.metavar if isinstance(action.metavar, str) else action.dest).upper()

    def _get_value(self, action, arg_string):
        try:
            value = super()._get_value(action, arg_string)
        except argparse.ArgumentError as err:
            message = err.message
            if not message.startswith(repr(arg_string)):  # argparse's "invalid int value"
                why = _TYPE_ALLOWED.get(action.type, message)
                message = f"{arg_string!r} is not allowed: {why}"
            raise argparse.ArgumentError(None, f"{self._flag(action)} = {message}") from None
        return value

    def _check_value(self, action, value):
        if action.choices is not None and value not in action.choices:
            allowed = ", ".join(map(str, action.choices))
            raise argparse.ArgumentError(None, f"{self._flag(action)} = {value!r} is not "
                                               f"allowed: must be one of {allowed}")

    def error(self, message: str):
        self.exit(2, f"hapticlab: error: {message}; see {self.prog} --help\n")


# -- one spelling for each option ------------------------------------------------------
def one_dof_scenario(path: Path, command: str):
    """The scenario at ``path`` for a command that takes 1-DoF scenarios only (the live
    loop, the 1-DoF analyses): an n-joint one is refused in one line that names the file,
    its device and the commands that take it (it would otherwise end in a traceback)."""
    from ..scenario import load_scenario

    scenario = load_scenario(path)
    # an n-joint scenario was loaded by hapticlab.scenario_articulated: where that module
    # was never imported, this is a 1-DoF one (importing it to ask costs 0.9 s: the
    # n-joint plant's kernels, which a 1-DoF command never runs)
    articulated = sys.modules.get("hapticlab.scenario_articulated")
    if articulated is not None and isinstance(scenario, articulated.ArticulatedScenario):
        raise HapticlabError(
            f"{path}: an n-joint scenario (device {scenario.device.name!r}, "
            f"{scenario.device.dof} joints) is not allowed here: `hapticlab {command}` "
            "takes 1-DoF scenarios only; `hapticlab simulate`, `sweep` and `tune` take "
            "n-joint ones")
    return scenario


def load_device(name: str | None):
    """The ``--device`` preset (default: the package's default preset), an error told in
    the flag's name."""
    from ..device import DEFAULT_PRESET, get_preset
    from ..errors import ParameterError

    try:
        return get_preset(name or DEFAULT_PRESET)
    except ParameterError as err:
        raise ParameterError(str(err).replace("device.preset = ", "--device = ", 1)) from None


def add_device(p: argparse.ArgumentParser, help: str = "device preset (default: "
                "kth-ballscrew; hapticlab presets lists them)") -> None:
    p.add_argument("--device", metavar="PRESET", help=help)


def add_architecture(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--architecture", action="append", metavar="NAME",
                   help=f"architecture to run; repeat it, or give a comma list, for several "
                        f"(default: {default}; hapticlab architectures lists them)")


def add_output(p: argparse.ArgumentParser, json_help: str = "print one JSON object on "
                "stdout and nothing else there") -> None:
    p.add_argument("--json", action="store_true", help=json_help)
    add_quiet(p)


def add_quiet(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", "-q", action="store_true",
                   help="no progress bars or notes on stderr (results, warnings and errors "
                        "still print)")


# -- output paths, warnings, flag names ----------------------------------------------
# -- output paths, warnings, flag names ----------------------------------------------
def plot_formats() -> set[str]:
    import matplotlib

    matplotlib.use("Agg")  # only the command line chooses a backend
    from matplotlib.figure import Figure

    return set(Figure().canvas.get_supported_filetypes())


def check_outputs(files: dict[str, tuple[Path | None, str]]) -> None:
    """Refuse, before any run, an output that could not be written.

    ``files`` maps a flag to ``(path, kind)``, kind ``"plot"`` (a picture whose
    format is its suffix), ``"file"``, a suffix such as ``".csv"`` (a file whose format
    is fixed: its name must end so, or a ``.mat`` name would hold CSV text) or ``"dir"``
    (a report folder, made if missing). Two outputs on one path are refused too.
    """
    seen: dict[Path, str] = {}
    for flag, (path, kind) in files.items():
        if path is None:
            continue
        resolved = path.resolve()
        if resolved in seen:
            raise HapticlabError(f"{seen[resolved]} and {flag} name the same path "
                                 f"{str(path)!r}: give each its own file")
        seen[resolved] = flag
        if kind == "dir":
            if path.exists() and not path.is_dir():
                raise HapticlabError(f"{flag} {str(path)!r}: is a file, not a folder "
                                     "(give a folder for the report)")
            parent = next((p for p in (path, *path.parents) if p.exists()), Path("."))
            if not parent.is_dir() or not os.access(parent, os.W_OK):
                raise HapticlabError(f"{flag} {str(path)!r}: cannot make a folder in "
                                     f"{str(parent)!r}")
            continue
        if path.is_dir():
            raise HapticlabError(f"{flag} {str(path)!r}: is a folder; give a file name")
        parent = path.parent
        if not parent.is_dir():
            raise HapticlabError(f"{flag} {str(path)!r}: the folder {str(parent)!r} does not "
                                 "exist")
        if not os.access(parent, os.W_OK):
            raise HapticlabError(f"{flag} {str(path)!r}: the folder {str(parent)!r} is not "
                                 "writable")
        if kind.startswith(".") and path.suffix.lower() != kind:
            raise HapticlabError(f"{flag} {str(path)!r} is not allowed: "
                                 f"{_suffix_why(flag, kind)}")
        if kind == "plot":
            formats = plot_formats()
            suffix = path.suffix.lower().lstrip(".")
            if suffix not in formats:
                raise HapticlabError(f"{flag} {str(path)!r}: the file name must end in one of "
                                     f"{', '.join('.' + f for f in sorted(formats))} (the "
                                     "plot's format)")


def _suffix_why(flag: str, suffix: str) -> str:
    """Why a file name must end in ``suffix``: a name's suffix says its format, and a
    reader (MATLAB, a spreadsheet) goes by it."""
    if flag == "--record":
        from ..runtime.recording import CSV_ONLY

        return CSV_ONLY
    other = {"--csv": " (it holds CSV text; --mat writes MATLAB)",
             "--mat": " (it holds MATLAB data; --csv writes CSV)"}
    return f"the file name must end in {suffix}" + other.get(flag, " (the file's format)")


def print_warnings(warnings: list[str]) -> None:
    for w in warnings:
        print(f"warning: {w}")


def flag_words(message: str, flags: dict[str, str]) -> str:
    """``mass = -1.0 is not allowed`` as ``--mass = -1.0 is not allowed``: an error the
    library raises in its field names, told in the command's flags."""
    import re

    for field, flag in sorted(flags.items(), key=lambda kv: -len(kv[0])):
        message = re.sub(rf"(?<![\w.-]){re.escape(field)} = ", f"{flag} = ", message)
    return message


def refuse_unused(pairs: list[tuple[bool, str]]) -> None:
    """``(condition, reason)``: an option that would be ignored or do nothing."""
    for ignored, reason in pairs:
        if ignored:
            raise HapticlabError(reason)

# -- architecture names -------------------------------------------------------------
def architecture_names(flag: str, given: list[str]) -> list[str]:
    """The names of a repeatable ``--architecture``, each occurrence a name or a comma
    list; a name given twice runs once."""
    names: list[str] = []
    for text in given:
        found = [n.strip() for n in text.split(",") if n.strip()]
        if not found:
            raise HapticlabError(f"{flag} = {text!r} is not allowed: give one or more names, "
                                 "comma-separated or repeating the flag (hapticlab "
                                 "architectures lists them)")
        names += [n for n in found if n not in names]
    return names


def check_architectures(flag: str, names: list[str], device) -> list[str]:
    """Check every name before anything prints or runs: each must be a haptic
    architecture (the families of :data:`hapticlab.controllers.FAMILIES`) that runs on
    ``device`` (one that needs a force sensor, on a device with one). One message form
    for every command: ``FLAG = 'NAME' is not allowed: [why; ]must be one of the
    architectures that run on DEVICE: NAMES``, those the command accepts there. Imports
    only the named architectures' modules unless a name is refused."""
    from ..controllers import FAMILIES, PYTHON_PREFIX, REGISTRY, describe_architectures
    from ..errors import ParameterError

    for name in names:
        why = ""  # an unknown name needs no reason
        try:
            # python:MODULE:CLASS: from sys.path, then the current folder
            cls = REGISTRY.resolve(name, Path.cwd()) if name.startswith(PYTHON_PREFIX) \
                else REGISTRY[name] if name in REGISTRY else None
        except ParameterError as err:  # a python:MODULE:CLASS or an entry point that fails
            raise ParameterError(str(err).replace("controller.architecture", flag, 1)) \
                from None
        if cls is None:
            pass
        elif cls.family not in FAMILIES:
            why = f"it is an {cls.family} controller and renders no wall or impedance; "
        elif cls.needs_force_sensor and device.force_sensor is None:
            why = f"it needs a force sensor and device {device.name!r} has none; "
        else:
            continue
        accepted = [a["name"] for a in describe_architectures()
                    if device.force_sensor is not None
                    or not REGISTRY[a["name"]].needs_force_sensor]
        raise HapticlabError(f"{flag} = {name!r} is not allowed: {why}must be one of the "
                             f"architectures that run on {device.name}: {', '.join(accepted)}")
    return names

# -- sub-commands ---------------------------------------------------------------------
def add_command(sub, name: str, help: str, **kwargs) -> argparse.ArgumentParser:
    """A sub-command whose ``--help`` opens with its one-line help as description."""
    return sub.add_parser(name, help=help, description=kwargs.pop("description",
                                                                   sentence(help)), **kwargs)


def sentence(text: str) -> str:
    text = text[:1].upper() + text[1:]
    return text if text.endswith(".") else text + "."




# -- old spellings ---------------------------------------------------------------------
#: the namespace attribute that holds the notices of the old spellings parsed
NOTICES = "_notices"


class DeprecatedOption(argparse.Action):
    """An option's old spelling: accepted, with a one-line notice naming the new one, and
    hidden from ``--help``. ``append``: the new option is repeatable.

    The notice is queued on the namespace (:func:`pop_notices`), not printed: it is
    parsed before ``--quiet`` is known, and ``--quiet`` silences it."""

    def __init__(self, option_strings, dest, instead: str, append: bool = False, **kwargs):
        super().__init__(option_strings, dest, help=argparse.SUPPRESS, **kwargs)
        self.instead, self.append = instead, append

    def __call__(self, parser, namespace, values, option_string=None):
        namespace.__dict__.setdefault(NOTICES, []).append(
            f"hapticlab: note: {option_string} is deprecated; use {self.instead} (same "
            "meaning)")
        if self.append:
            values = [*(getattr(namespace, self.dest, None) or []), values]
        elif getattr(namespace, self.dest, None) is not None:
            parser.error(self.twice(option_string))
        else:  # the new spelling given after it would overwrite it: main() checks
            namespace.__dict__.setdefault("_aliased", []).append(
                (self.dest, values, self.twice(option_string)))
        setattr(namespace, self.dest, values)

    def twice(self, option_string: str) -> str:
        return f"{option_string} is the old spelling of {self.instead}: give {self.instead} once"


def pop_notices(namespace: argparse.Namespace) -> list[str]:
    """The old spellings' notices queued while ``namespace`` was parsed, removed from it
    (the command line prints them unless ``--quiet``)."""
    return vars(namespace).pop(NOTICES, [])


# -- outputs whole or not at all ---------------------------------------------------------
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
