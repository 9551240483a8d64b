"""numba's disk cache keyed to hapticlab's sources, so that no one ever runs a stale kernel.

numba stamps each cached kernel with its *own* source file only. A kernel that
inlines a helper from another file (every control law inlines the force stage,
the engine's loop inlines the plant and the sensors) is read back from the cache
after that helper was edited: a flipped friction sign once passed 16 engine
tests until the cache was cleared by hand.

Here every hapticlab kernel is cached under a folder named by a hash of the
*content* (not the mtime) of every ``.py`` file of the package::

    <root>/<sha256 of the sources, 16 hex digits>/<numba's per-folder subpath>

so any edit anywhere in the package selects a fresh, empty folder, and going
back to an earlier tree finds its kernels again. ``<root>`` is
``$NUMBA_CACHE_DIR/hapticlab`` when the user set ``NUMBA_CACHE_DIR`` (their
choice of place is respected), else the user's cache directory
(``$XDG_CACHE_HOME/hapticlab/numba``, ``~/.cache/hapticlab/numba``, or
``%LOCALAPPDATA%/hapticlab/numba`` on Windows), else, if that cannot be
written, the temporary directory. Old folders are not pruned: another process
may be running that tree.

How it is hooked in: numba asks a list of cache *locators*, in order, where a
function's cache lives, when the function's dispatcher enables caching (at
decoration for an eager ``njit(signature, cache=True)``). A locator for files
inside this package is put first in that list (``CacheImpl._locator_classes``
in ``numba/core/caching.py``); functions of other packages are left to numba's
own locators, so nothing outside hapticlab changes. (Setting
``numba.config.CACHE_DIR`` instead would move every package's cache, and
numba's compiler resets it whenever a ``NUMBA_*`` environment variable changes.)
So that ``import hapticlab`` stays cheap (numba takes about 0.25 s to import),
the locator is installed when ``numba.core.caching`` is imported, through a
one-shot import hook, or at once if numba is already loaded. A user who sets
``NUMBA_CACHE_LOCATOR_CLASSES`` keeps numba's choice.

First run. On a cold cache numba compiles every kernel (7-13 s) before the
first result; so that this is not silence, a listener on numba's
``numba:compile`` event (which numba raises only after a cache lookup missed,
just before it compiles: ``Dispatcher.compile`` in ``numba/core/dispatcher.py``)
prints :data:`COMPILE_NOTICE` to stderr, once per process, when the function to
compile is one of hapticlab's. A warm cache raises no such event and prints
nothing. It is for a person waiting at a terminal, so it is printed when stderr
is one (a pipe, a log or a test capturing stderr gets no extra line);
``HAPTICLAB_COMPILE_NOTICE=1`` prints it anywhere (a notebook), ``=0`` never,
and :func:`set_compile_notice` turns it off (``--quiet``).

Cost at import: hashing the sources, about 1 ms (measured by
``python -X importtime -c "import hapticlab"``; see ``docs/mutation.md``).
"""

from __future__ import annotations

import hashlib
import importlib.abc
import os
import sys
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def source_hash(package_dir: Path = PACKAGE_DIR) -> str:
    """16 hex digits of the SHA-256 of every ``.py`` file's relative path and content."""
    digest = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        digest.update(path.relative_to(package_dir).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()[:16]


def cache_root() -> Path:
    """Where the hashed folders live (see the module docstring)."""
    explicit = os.environ.get("NUMBA_CACHE_DIR", "")
    if explicit:
        return Path(explicit) / "hapticlab"
    if sys.platform == "win32" and os.environ.get("LOCALAPPDATA"):
        return Path(os.environ["LOCALAPPDATA"]) / "hapticlab" / "numba"
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "hapticlab" / "numba"


def _fallback_root() -> Path:
    import tempfile  # only on this path: it costs 4 ms at import

    user = os.getuid() if hasattr(os, "getuid") else "user"  # one per user: shared /tmp
    return Path(tempfile.gettempdir()) / f"hapticlab-numba-{user}"


#: the folder every hapticlab kernel of this source tree is cached in
CACHE_DIR = cache_root() / source_hash()


def _install_locator(caching) -> None:
    """Put a locator for this package's files first in numba's list."""
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    mixin = getattr(caching, "_SourceFileBackedLocatorMixin", None)
    base = getattr(caching, "_CacheLocator", None)
    if impl is None or mixin is None or base is None:  # an unknown numba: say where we stand
        import warnings

        warnings.warn("hapticlab: this numba has no cache locator list; hapticlab's kernels "
                      "are cached by numba's default rules and may be stale after an edit "
                      "(delete the __pycache__ folders, or set NUMBA_CACHE_DIR)", stacklevel=2)
        return
    package = str(PACKAGE_DIR) + os.sep

    class HapticlabCacheLocator(mixin, base):
        """numba cache locator for hapticlab's files: the source-hashed folder."""


        def __init__(self, py_func, py_file, root):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(root, self.get_suitable_cache_subpath(py_file))

        def get_cache_path(self):
            return self._cache_path

        @classmethod
        def from_function(cls, py_func, py_file):
            if not os.path.abspath(py_file).startswith(package):
                return None  # not ours: numba's own locators decide
            for root in (CACHE_DIR, _fallback_root() / CACHE_DIR.name):
                self = cls(py_func, py_file, root)
                try:
                    self.ensure_cache_path()
                except OSError:
                    continue  # not writable: try the next root
                return self
            return None

    if not any(getattr(c, "__name__", "") == "HapticlabCacheLocator"
               for c in impl._locator_classes):
        impl._locator_classes.insert(0, HapticlabCacheLocator)


#: what a process prints to stderr before compiling hapticlab's kernels (cold cache)
COMPILE_NOTICE = "hapticlab: compiling kernels (once, about 10 s)"
_notice = {"enabled": True, "said": False, "installed": False}


def set_compile_notice(enabled: bool) -> None:
    """Print :data:`COMPILE_NOTICE` before a compilation (the default), or not."""
    _notice["enabled"] = bool(enabled)


def _wanted() -> bool:
    """Whether to print the notice here (see the module docstring)."""
    forced = os.environ.get("HAPTICLAB_COMPILE_NOTICE", "")
    if forced in ("0", "1"):
        return forced == "1"
    try:
        return sys.stderr is not None and sys.stderr.isatty()
    except (AttributeError, ValueError):  # a replaced or closed stderr
        return False


def _install_compile_notice() -> None:
    """Register the ``numba:compile`` listener of the module docstring (once)."""
    if _notice["installed"]:
        return
    from numba.core import event

    package = str(PACKAGE_DIR) + os.sep

    class CompileNotice(event.Listener):
        def on_start(self, ev):
            if _notice["said"] or not _notice["enabled"] or not _wanted():
                return
            func = getattr(ev.data.get("dispatcher"), "py_func", None)
            code = getattr(func, "__code__", None)
            if code is None or not os.path.abspath(code.co_filename).startswith(package):
                return
            _notice["said"] = True
            print(COMPILE_NOTICE, file=sys.stderr, flush=True)

        def on_end(self, ev):
            pass

    event.register("numba:compile", CompileNotice())
    _notice["installed"] = True


class _AfterCachingImport(importlib.abc.MetaPathFinder):
    """One-shot import hook: installs the locator right after ``numba.core.caching`` loads."""

    target = "numba.core.caching"

    def __init__(self, locator: bool = True) -> None:
        self.locator = locator  # False: numba's own locators (NUMBA_CACHE_LOCATOR_CLASSES)

    def find_spec(self, name, path, target=None):
        if name != self.target:
            return None
        sys.meta_path.remove(self)
        for finder in sys.meta_path:
            spec = finder.find_spec(name, path, target) if hasattr(finder, "find_spec") else None
            if spec is not None:
                break
        else:
            return None
        loader = spec.loader
        exec_module = loader.exec_module

        def exec_then_install(module):
            exec_module(module)
            if self.locator:
                _install_locator(module)
            _install_compile_notice()

        # wrap this one module's execution; the loader object is per spec
        try:
            loader.exec_module = exec_then_install
        except AttributeError:
            return spec
        return spec


def install() -> None:
    """Route hapticlab's numba caches to :data:`CACHE_DIR` (idempotent)."""
    caching = sys.modules.get("numba.core.caching")
    if os.environ.get("NUMBA_CACHE_LOCATOR_CLASSES"):
        if caching is not None:
            _install_compile_notice()
        elif not any(isinstance(f, _AfterCachingImport) for f in sys.meta_path):
            sys.meta_path.insert(0, _AfterCachingImport(locator=False))
        return
    if caching is not None:
        _install_locator(caching)
        _install_compile_notice()
    elif not any(isinstance(f, _AfterCachingImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterCachingImport())
