"""Declared layouts: the names, shapes and offsets of every packed float64 vector.

Compiled kernels read flat float64 buffers (the ring, the mailbox ramps and batch
stacking rely on them being flat). What each entry means is declared once, here
in the form of a :class:`Layout`: an ordered list of fields, each with a name, a
shape whose dimensions may be sized by the number of joints ``n`` (or any other
named dimension), and its unit and meaning. Sizing it (:meth:`Layout.sized`)
gives a :class:`SizedLayout`, which is the address array of MuJoCo's model
(``mjModel.jnt_qposadr`` and its siblings): each field's offset into the flat
buffer, the buffer's size, the column names, and a numpy structured dtype for
reading and writing by name from Python.

A kernel module takes its offsets as module-level integers::

    PLANT = Layout.declare(("gravity_N", (), "weight along +x"),
                           ("max_current_A", ("n",), "current limit per joint"),
                           name="plant parameters")
    _PLANT = PLANT.sized(n=1)
    P_GRAVITY = _PLANT.offset("gravity_N")

numba freezes a module global integer into the compiled code as a constant, so a
kernel indexing ``p[P_GRAVITY]`` compiles to the same code as with a literal
(``bench/bench_layout.py`` times the two). Python packs by name,
``_PLANT.pack(gravity_N=9.8, max_current_A=2.0)``, and reads by name,
``_PLANT.view(p)["max_current_A"]``.

Rules (checked when a layout is declared or sized; a broken rule raises
:class:`LayoutError` with one line naming the layout, the field and what is
allowed):

* fields are packed contiguously, in the order declared, with no padding;
* a field's name is a Python identifier, unique in its layout, or a recorded column's
  dotted name (``controller.duty_command``, ``environment.0.position_m``: parts that
  are identifiers or indices, the first an identifier);
* a shape is a tuple of dimensions, each a positive integer or the name of a
  dimension given to :meth:`Layout.sized` (a dimension may also be 0 there: an
  empty field); a field whose shape is another :class:`Layout` is a sub-record,
  sized with the same dimensions, whose fields are named ``field.subfield``;
* columns: a scalar field is one column under its name; an array field gives one
  column per entry, ``name.i`` (``name.i.j`` for two dimensions). A dimension
  named by a symbol that is sized 1 adds no index, so that a field of shape
  ``("n",)`` of a 1-joint device keeps the plain name it had before joints.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .errors import HapticlabError

_NAME = re.compile(r"[A-Za-z_]\w*(\.(?:[A-Za-z_]\w*|\d+))*", re.ASCII)


class LayoutError(HapticlabError, ValueError):
    """A layout is declared, sized or packed against its rules (one line)."""


@dataclass(frozen=True)
class Field:
    """One declared field: its name, its shape (integers and dimension names, or a
    sub-:class:`Layout`) and its unit and meaning in words."""

    name: str
    shape: tuple | Layout
    meaning: str = ""


def _as_field(layout_name: str, entry) -> Field:
    if isinstance(entry, Field):
        field = entry
    elif isinstance(entry, tuple) and 2 <= len(entry) <= 3:
        field = Field(*entry)
    else:
        raise LayoutError(
            f"layout {layout_name!r}: field {entry!r} is not allowed: give (name, shape) or "
            "(name, shape, meaning)")
    name = field.name
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise LayoutError(
            f"layout {layout_name!r}: field name {name!r} is not allowed: must be a Python "
            "identifier, or dotted identifiers and indices (controller.duty_command)")
    shape = field.shape
    if isinstance(shape, Layout):
        return field
    if not isinstance(shape, tuple):
        raise LayoutError(
            f"layout {layout_name!r}: field {name!r} has shape {shape!r}, which is not "
            "allowed: must be a tuple of positive integers and dimension names, or a Layout")
    for dim in shape:
        ok = (isinstance(dim, str) and dim.isidentifier()) or (
            isinstance(dim, int | np.integer) and not isinstance(dim, bool) and dim >= 1)
        if not ok:
            raise LayoutError(
                f"layout {layout_name!r}: field {name!r} has shape {shape!r}, which is not "
                f"allowed: dimension {dim!r} must be a positive integer or a dimension name")
    shape = tuple(int(d) if not isinstance(d, str) else d for d in shape)
    # a Field declared once and reused keeps its identity (one field, several layouts)
    return field if shape == field.shape else Field(name, shape, field.meaning)


class Layout:
    """An ordered declaration of named fields; see the module docstring."""

    def __init__(self, fields: tuple[Field, ...], name: str) -> None:
        self.fields = fields
        self.name = name
        #: the sized layouts made so far, by their dimensions (:meth:`sized`)
        self._sized: dict[tuple[tuple[str, int], ...], SizedLayout] = {}

    @classmethod
    def declare(cls, *fields, name: str = "layout") -> Layout:
        """A layout of ``fields``, each ``(name, shape[, meaning])`` or a :class:`Field`."""
        checked = tuple(_as_field(name, f) for f in fields)
        seen: set[str] = set()
        for f in checked:
            if f.name in seen:
                raise LayoutError(
                    f"layout {name!r}: field {f.name!r} is declared twice: each name must "
                    "be unique")
            seen.add(f.name)
        return cls(checked, name)

    def extend(self, *fields, name: str | None = None) -> Layout:
        """This layout's fields, then ``fields`` (a kind-specific row after the common
        columns, say)."""
        return Layout.declare(*self.fields, *fields, name=name or self.name)

    def field(self, name: str) -> Field:
        """The declared field ``name`` (to declare the same field in another layout)."""
        for f in self.fields:
            if f.name == name:
                return f
        raise LayoutError(f"layout {self.name!r} has no field {name!r}: it has "
                          f"{', '.join(f.name for f in self.fields)}")

    @property
    def dimensions(self) -> frozenset[str]:
        """The dimension names its shapes use (sub-layouts' included)."""
        dims: set[str] = set()
        for f in self.fields:
            if isinstance(f.shape, Layout):
                dims |= f.shape.dimensions
            else:
                dims |= {d for d in f.shape if isinstance(d, str)}
        return frozenset(dims)

    def sized(self, **dims: int) -> SizedLayout:
        """The layout with every dimension name given its size (``n=3``).

        Made once for each set of sizes and then handed out again (a sized layout is
        immutable; making one, its offsets and its column names checked, is ~40-150 us,
        and a law's ``initial_state`` or a run's set-up asks for the same ones every run).
        Only sizes given as plain ``int`` are looked up: anything else is checked first
        (a ``True`` is equal to ``1`` as a key, and must be refused)."""
        key = tuple(sorted(dims.items()))
        if all(type(v) is int for v in dims.values()):
            made = self._sized.get(key)
            if made is not None:
                return made
        unknown = sorted(set(dims) - self.dimensions)
        if unknown:
            raise LayoutError(
                f"layout {self.name!r} has no dimension {unknown[0]!r}: its dimensions are "
                f"{sorted(self.dimensions) or 'none'}")
        missing = sorted(self.dimensions - set(dims))
        if missing:
            raise LayoutError(
                f"layout {self.name!r}: dimension {missing[0]!r} is not given: size it with "
                f"sized({missing[0]}=...)")
        for key, value in dims.items():
            if (not isinstance(value, int | np.integer) or isinstance(value, bool)
                    or value < 0):
                raise LayoutError(
                    f"layout {self.name!r}: {key} = {value!r} is not allowed: must be an "
                    "integer >= 0")
        made = SizedLayout(self, {k: int(v) for k, v in dims.items()})
        self._sized[tuple(sorted(made.dims.items()))] = made
        return made

    def __repr__(self) -> str:
        return f"Layout({self.name!r}, {[f.name for f in self.fields]})"


@dataclass(frozen=True)
class _Entry:
    name: str
    offset: int
    shape: tuple[int, ...]
    drop: tuple[bool, ...]  # per dimension: no index in the column names (a symbol sized 1)
    sub: SizedLayout | None
    meaning: str

    @property
    def size(self) -> int:
        # math.prod, not np.prod: the same integer at ~0.1 us a call against ~7 us, and a
        # PHANToM run's set-up asks ~125 times (0.04-0.09 us a tick of the 1,000x gate's 1 us)
        return self.sub.size if self.sub is not None else int(math.prod(self.shape))


class SizedLayout:
    """A :class:`Layout` with its dimensions sized: offsets, size, columns, dtype."""

    def __init__(self, layout: Layout, dims: dict[str, int]) -> None:
        self.layout = layout
        self.dims = dims
        entries = []
        offset = 0
        for f in layout.fields:
            if isinstance(f.shape, Layout):
                sub = f.shape.sized(**{k: v for k, v in dims.items()
                                       if k in f.shape.dimensions})
                entry = _Entry(f.name, offset, (), (), sub, f.meaning)
            else:
                shape = tuple(dims[d] if isinstance(d, str) else d for d in f.shape)
                drop = tuple(isinstance(d, str) and dims[d] == 1 for d in f.shape)
                entry = _Entry(f.name, offset, shape, drop, None, f.meaning)
            entries.append(entry)
            offset += entry.size
        self._entries = {e.name: e for e in entries}
        #: the buffer's length (float64 entries)
        self.size = offset
        columns = self.columns
        if len(set(columns)) != len(columns):
            twice = next(c for c in columns if columns.count(c) > 1)
            raise LayoutError(f"layout {self.name!r}: column {twice!r} comes twice "
                              f"({self._dims_text()}): each column name must be unique")

    @property
    def name(self) -> str:
        return self.layout.name

    @property
    def names(self) -> tuple[str, ...]:
        """The fields' names, in order."""
        return tuple(self._entries)

    def _entry(self, name: str) -> tuple[_Entry, int]:
        if name in self._entries:  # a dotted column name declared as one field
            return self._entries[name], self._entries[name].offset
        head, _, rest = name.partition(".")
        entry = self._entries.get(head)
        if entry is None:
            raise LayoutError(f"layout {self.name!r} has no field {head!r}: it has "
                              f"{', '.join(self._entries)}")
        if rest:
            if entry.sub is None:
                raise LayoutError(f"layout {self.name!r}: field {head!r} has no sub-fields "
                                  f"(asked for {name!r})")
            inner, base = entry.sub._entry(rest)
            return inner, entry.offset + base
        return entry, entry.offset

    def offset(self, name: str) -> int:
        """The offset of field ``name`` (``"sub.field"`` reaches into a sub-record)."""
        return self._entry(name)[1]

    def field_size(self, name: str) -> int:
        """How many float64 entries field ``name`` takes."""
        return self._entry(name)[0].size

    def shape(self, name: str) -> tuple[int, ...]:
        """The sized shape of field ``name`` (``()`` for a scalar or a sub-record)."""
        return self._entry(name)[0].shape

    def slice(self, name: str) -> slice:
        """``buffer[layout.slice(name)]`` is field ``name``, flat."""
        entry, offset = self._entry(name)
        return slice(offset, offset + entry.size)

    @property
    def columns(self) -> tuple[str, ...]:
        """One name per entry of the buffer, in order (see the module docstring)."""
        out: list[str] = []
        for e in self._entries.values():
            if e.sub is not None:
                out.extend(f"{e.name}.{c}" for c in e.sub.columns)
                continue
            for index in itertools.product(*(range(d) for d in e.shape)):
                parts = [str(i) for i, drop in zip(index, e.drop, strict=True) if not drop]
                out.append(".".join([e.name, *parts]))
        return tuple(out)

    @property
    def dtype(self) -> np.dtype:
        """A structured dtype over the buffer (one record per buffer), by field name."""
        names, formats, offsets = [], [], []
        for e in self._entries.values():
            names.append(e.name)
            formats.append(e.sub.dtype if e.sub is not None else np.dtype((np.float64, e.shape)))
            offsets.append(8 * e.offset)
        return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                         "itemsize": 8 * self.size})

    def view(self, buffer: np.ndarray) -> np.ndarray:
        """``buffer`` (float64, last axis of length :attr:`size`) seen by field name: a
        structured array of ``buffer.shape[:-1]`` sharing its memory (a 1-D buffer gives
        a 0-d record, ``view(p)["max_current_A"]``)."""
        buffer = np.asarray(buffer)
        if buffer.dtype != np.float64 or buffer.ndim < 1 or buffer.shape[-1] != self.size:
            raise LayoutError(
                f"layout {self.name!r}: a buffer of dtype {buffer.dtype} and shape "
                f"{buffer.shape} is not allowed: must be float64 with a last axis of "
                f"{self.size}")
        if not buffer.flags.c_contiguous:  # a copy would not share the memory
            raise LayoutError(f"layout {self.name!r}: the buffer is not C-contiguous, so no "
                              "view can share its memory: pass np.ascontiguousarray(it)")
        return buffer.view(self.dtype)[..., 0]

    def pack(self, **values) -> np.ndarray:
        """A fresh float64 buffer with every field written by name.

        Every field must be given (a forgotten field is an error, not a silent zero);
        a value has the field's sized shape, or is a scalar for a field of one entry;
        a sub-record takes a mapping of its fields or a flat array of its size."""
        buffer = np.zeros(self.size)
        self.write(buffer, _require_all=True, **values)
        return buffer

    def write(self, buffer: np.ndarray, _require_all: bool = False, **values) -> None:
        """Write the given fields of ``buffer`` in place, by name."""
        unknown = [k for k in values if k not in self._entries]
        if unknown:
            raise LayoutError(f"layout {self.name!r} has no field {unknown[0]!r}: it has "
                              f"{', '.join(self._entries)}")
        if _require_all:
            missing = [k for k in self._entries if k not in values]
            if missing:
                raise LayoutError(f"layout {self.name!r}: field {missing[0]!r} is not given: "
                                  "pack() needs every field")
        for key, value in values.items():
            e = self._entries[key]
            if e.sub is None and e.size == 1 and type(value) in (float, int):
                # a number into a one-entry field: what the general path below does for it
                # (np.asarray(value, float64) into the slice), at a tenth of the cost; a
                # set-up packs ~40 such fields a run
                buffer[e.offset] = value
                continue
            target = buffer[e.offset:e.offset + e.size]
            if e.sub is not None and isinstance(value, Mapping):
                e.sub.write(target, _require_all=_require_all, **value)
                continue
            array = np.asarray(value, dtype=np.float64)
            shape = (e.sub.size,) if e.sub is not None else e.shape
            if array.shape != shape and not (array.shape == () and e.size == 1):
                raise LayoutError(
                    f"layout {self.name!r}: field {key!r} = value of shape {array.shape} is "
                    f"not allowed: must have shape {shape} ({self._dims_text()})")
            target[:] = array.reshape(-1)

    def _dims_text(self) -> str:
        return ", ".join(f"{k} = {v}" for k, v in self.dims.items()) or "no dimensions"

    def table(self) -> list[tuple[str, int, int, str]]:
        """``(name, offset, size, meaning)`` per field, for documentation."""
        return [(e.name, e.offset, e.size, e.meaning) for e in self._entries.values()]

    def __repr__(self) -> str:
        return f"SizedLayout({self.name!r}, {self.dims}, size={self.size})"
