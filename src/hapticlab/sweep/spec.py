"""Sweep files: a base scenario, axes over its fields, the metrics per run.

Schema (every field checked when loaded)::

    scenario = "wall.toml"          # the base scenario, relative to this file; or give
                                    # its sections ([device], [controller], ...) inline
    seed = 0                        # needed when an axis is random
    metrics = ["stable", "max_penetration_m", "max(position_m)"]   # hapticlab.sweep.metrics

    [axes]
    "controller.omega1" = [200.0, 300.0, 400.0]                  # a list of values
    "environment.objects[0].stiffness" = { from = 1e3, to = 1e6, count = 31, scale = "log" }
    "device.screw_inertia" = { distribution = "normal", mean = 8e-4, std = 4e-5, count = 50 }
    "simulation.period" = { distribution = "uniform", from = 5e-4, to = 2e-3, count = 50 }
    # distribution = "latin-hypercube": { from, to, count, scale = "linear" | "log" }

An axis key is a field path into the scenario: a section, then field names and list
indices (``environment.objects[0].stiffness``; ``environment.objects.0.stiffness`` is the
same path: a dotted number indexes a list of the base scenario, and names a table's key
elsewhere, so that an n-joint device's ``device.joints.1.motor.resistance`` reaches the
``[device.joints.1.motor]`` table of :mod:`hapticlab.scenario_articulated`). On an
n-joint device an index may also follow a list the base file leaves to its default
(``controller.viscous_compensation.1``, ``operator.stiffness.0``,
``simulation.initial_joint_angles.2``): each point is given the list that point's
scenario uses (:mod:`hapticlab.sweep.joint_fields`: the law's own derived default), and
then the entry is set (:func:`apply_values`). An index past a list's end, or after a
field that is not a list, is refused in one line naming the axis, its value and the
indices or lists allowed. A hand's per-axis list takes the task axis's name as well as
its index (``operator.stiffness.z`` is ``operator.stiffness.2`` on the PHANToM). A range is
``numpy.linspace(from, to, count)`` (``scale = "linear"``, the default) or
``numpy.geomspace`` (``"log"``, both ends > 0). Random axes share one ``count`` and are
sampled jointly, ``count`` points in all: ``uniform`` draws ``from + (to - from) u``
(``"log"``: ``from (to/from)^u``), ``normal`` draws ``mean + std z``, and the
``latin-hypercube`` axes are the columns of one :class:`scipy.stats.qmc.LatinHypercube`
design (McKay, Beckman and Conover, Technometrics 21(2), 1979: each axis's range cut in
``count`` equal strata, one sample in each), scaled the same way; every draw comes from
``numpy.random.default_rng(seed)``, the hypercube first. The runs are the product of the
list and range axes, in the order written (the last fastest), each with every random point
(fastest of all).

A base scenario on an n-joint device (:mod:`hapticlab.scenario_articulated`) takes the
n-DoF metrics (:mod:`hapticlab.sweep.ndof_metrics`) and runs through the n-joint batch
(:mod:`hapticlab.engine.articulated_batch`).

Each axis is checked up front, every value of a list or range and the smallest and
largest sample of a random axis applied to the base scenario alone and validated with
:func:`hapticlab.scenario.scenario_from_dict`, so that an unknown field, a value out of
a parameter's bounds, an empty axis or a bad scale fails with one line naming the axis.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import re
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HapticlabError, ParameterError
from ..params import read_toml
from ..scenario import SECTIONS, scenario_from_dict
from . import ndof_metrics
from .metrics import DEFAULT, check_metric

TOP_KEYS = ("scenario", "axes", "metrics", "seed", *SECTIONS)
SCALES = ("linear", "log")
DISTRIBUTIONS = ("uniform", "normal", "latin-hypercube")
_RANDOM_KEYS = {"uniform": ("from", "to", "scale"), "normal": ("mean", "std"),
                "latin-hypercube": ("from", "to", "scale")}
_PATH = re.compile(r"^[A-Za-z_]\w*(?:\.[A-Za-z_]\w*|\.\d+|\[\d+\])*$")
#: the sections whose lists a file may leave to their defaults (:mod:`.joint_fields`); a
#: dotted number elsewhere indexes a list the file writes or names a table's key
_FILLED_SECTIONS = ("controller", "operator", "simulation")
_TOKEN = re.compile(r"\.?([A-Za-z_]\w*)|\[(\d+)\]|\.(\d+)")


class SweepError(ParameterError):
    """A sweep file that cannot be run as written."""


@dataclass(frozen=True)
class Axis:
    """One swept field: ``values`` for a list or range, else a random ``distribution``
    with its ``options`` (``from``, ``to``, ``scale`` or ``mean``, ``std``). ``scale``:
    ``"linear"`` or ``"log"`` as written for a range or a uniform or Latin-hypercube
    axis, None for a list or a normal axis (what a plot's axis follows)."""

    path: str
    tokens: tuple
    values: tuple | None = None
    distribution: str | None = None
    options: tuple = ()
    count: int = 0
    scale: str | None = None
    #: the path of the list this axis sets one entry of, where the base scenario leaves
    #: that list to its default (:mod:`.joint_fields`): each point is given the list in
    #: use first; None where the base writes what the axis sets
    fill: tuple | None = None

    @property
    def random(self) -> bool:
        return self.distribution is not None


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: the base scenario as data, its axes, metrics and seed."""

    base: dict
    axes: tuple[Axis, ...]
    metrics: tuple[str, ...]
    seed: int | None = None
    base_dir: Path | None = None
    source: str = ""
    #: the base scenario's number of joints when it is an n-joint device, else 0 (1-DoF)
    dof: int = 0
    #: the table's metric columns, in order (a per-joint metric is one column a joint,
    #: ``joint.0.max_current_A`` ...); the metric names themselves when 1-DoF
    metric_columns: tuple[str, ...] = ()

    @property
    def articulated(self) -> bool:
        """Whether the base scenario is an n-joint device's."""
        return self.dof > 0

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if not a.random)

    @property
    def random_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.random)

    @property
    def n_runs(self) -> int:
        n = math.prod(len(a.values) for a in self.grid_axes)
        return n * (self.random_axes[0].count if self.random_axes else 1)

    @property
    def columns(self) -> list[str]:
        return [a.path for a in self.axes]

    def axis_unit(self, axis: Axis) -> str | None:
        """:func:`axis_unit` of one of this sweep's axes: the plots ask the spec, so that
        drawing (:mod:`hapticlab.plots`, a layer below the studies) never imports sweep."""
        return axis_unit(self, axis)

    def samples(self) -> np.ndarray:
        """The random points, ``count`` rows by one column per random axis (in the
        order of :attr:`random_axes`)."""
        return _sample(self.random_axes, self.seed)

    def points(self) -> Iterator[tuple]:
        """Each run's axis values, in the order of :attr:`axes`."""
        grid, rand = self.grid_axes, self.random_axes
        samples = self.samples() if rand else np.zeros((1, 0))
        where = [(False, grid.index(a)) if not a.random else (True, rand.index(a))
                 for a in self.axes]
        for point in itertools.product(*(a.values for a in grid)):
            for row in samples:
                yield tuple(float(row[i]) if is_random else point[i]
                            for is_random, i in where)

    def scenario_dict(self, values: tuple) -> dict:
        """The base scenario with ``values`` (one per axis) applied (a list the base leaves
        to its default first given the point's list in use, :func:`apply_values`)."""
        data = copy.deepcopy(self.base)
        apply_values(data, self.axes, values, self.base_dir)
        return data

    def runs(self) -> Iterator[tuple[tuple, dict]]:
        """``(values, scenario dict)`` of every run."""
        for values in self.points():
            yield values, self.scenario_dict(values)


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file."""
    path = Path(path)
    return sweep_from_dict(read_toml(path, "sweep"), base_dir=path.parent, source=str(path))


def sweep_from_dict(data: dict, base_dir: Path | None = None, source: str = "") -> SweepSpec:
    """Validate a sweep given as nested dicts (a parsed TOML file)."""
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise SweepError(f"sweep: unknown key(s) {', '.join(unknown)}; allowed: "
                         f"{', '.join(TOP_KEYS)}")
    base, scenario_dir = _base(data, base_dir)
    try:
        scenario = scenario_from_dict(copy.deepcopy(base), scenario_dir)
    except HapticlabError as err:
        raise SweepError(f"the base scenario: {err}") from None
    dof = _articulated_dof(scenario)
    metrics = data.get("metrics", list(ndof_metrics.DEFAULT if dof else DEFAULT))
    if not isinstance(metrics, list) or not metrics:
        raise SweepError(f"metrics = {metrics!r} is not allowed: must be a non-empty list of "
                         "metric names")
    check = ndof_metrics.check_metric if dof else check_metric
    metrics = tuple(check(m, f"metrics[{n}]") for n, m in enumerate(metrics))
    if len(set(metrics)) != len(metrics):
        raise SweepError(f"metrics = {list(metrics)!r}: a metric is named twice")
    axes_table = data.get("axes")
    if axes_table is None:
        raise SweepError("axes is missing: give an [axes] table whose keys are field paths "
                         "(a scenario file without one runs with hapticlab simulate)")
    if not isinstance(axes_table, dict) or not axes_table:
        raise SweepError(f"axes = {axes_table!r} is not allowed: give an [axes] table with at "
                         "least one field path")
    axes = tuple(_resolved(_axis(path, spec), base, scenario if dof else None)
                 for path, spec in axes_table.items())
    seed = data.get("seed")
    randoms = [a for a in axes if a.random]
    if randoms:
        if seed is None:
            raise SweepError(f"seed is missing: axis {randoms[0].path} is random, and a random "
                             "sweep needs a top-level seed (a whole number >= 0) to be "
                             "reproducible")
        counts = {a.count for a in randoms}
        if len(counts) > 1:
            raise SweepError("random axes are sampled jointly and must share one count; got "
                             + ", ".join(f"{a.path}: {a.count}" for a in randoms))
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise SweepError(f"seed = {seed!r} is not allowed: must be a whole number >= 0")
    columns = ndof_metrics.columns(metrics, dof) if dof else metrics
    spec = SweepSpec(base, axes, metrics, seed, scenario_dir, source, dof, columns)
    _check_axes(spec)
    return spec


def _articulated_dof(scenario) -> int:
    """The joints of an n-joint base scenario, 0 for a 1-DoF one."""
    # an n-joint scenario was made by hapticlab.scenario_articulated: where that module was
    # never imported, this is a 1-DoF one (as cli.common.one_dof_scenario asks: importing
    # it to ask loads the n-joint engine, which a 1-DoF sweep never runs)
    articulated = sys.modules.get("hapticlab.scenario_articulated")
    if articulated is not None and isinstance(scenario, articulated.ArticulatedScenario):
        return scenario.device.dof
    return 0


def _resolved(axis: Axis, base: dict, scenario=None) -> Axis:
    """``axis`` with each dotted number (kept as its text by :func:`_axis`) an index where
    the base scenario holds a list there, a table key elsewhere (a table the run adds,
    such as ``device.joints.1``). On an n-joint ``scenario`` an index may also follow a
    list the file leaves to its default (a law's per-joint field, a hand's per-axis one,
    the initial joint angles: :func:`.joint_fields.list_in_use`): the axis then carries
    the list's path as :attr:`Axis.fill`; an index after anything else that is not a list
    is refused in one line naming the lists allowed."""
    from .joint_fields import HAND_LISTS

    node: Any = base
    tokens: list = []
    fill = None
    for depth, token in enumerate(axis.tokens):
        if scenario is not None and depth == 2 and axis.tokens[0] == "operator" and \
                axis.tokens[1] in HAND_LISTS and isinstance(token, str) \
                and not token.isdigit():  # a hand's list indexed by its task axis's name
            names = scenario.device.task_axes
            if token not in names:
                raise SweepError(f"axes.{axis.path} = {_shown(axis)}: {token!r} is not a "
                                 f"task axis of device {scenario.device.name!r}: the axes are "
                                 f"{', '.join(names)} (or their indices 0..{len(names) - 1})")
            token = str(names.index(token))
        index_like = isinstance(token, int) or (isinstance(token, str) and token.isdigit())
        if index_like and scenario is not None and depth >= 2 and \
                axis.tokens[0] in _FILLED_SECTIONS and not isinstance(node, list | dict):
            prefix = tuple(tokens)
            if _in_use(scenario, prefix) is None:
                raise SweepError(f"axes.{axis.path} = {_shown(axis)}: {_prefix(prefix)} is "
                                 f"not a list, so {token} cannot index it; "
                                 f"{_indexable_text(scenario, base)}")
            if depth != len(axis.tokens) - 1:
                raise SweepError(f"axes.{axis.path} = {_shown(axis)}: "
                                 f"{_prefix(prefix)}[{token}] is a number; "
                                 f"end the path there ({_prefix(prefix)}.{token})")
            fill = prefix
            token = int(token)
        elif isinstance(token, str) and token.isdigit() and isinstance(node, list):
            token = int(token)
        tokens.append(token)
        if isinstance(token, int):
            node = node[token] if isinstance(node, list) and token < len(node) else None
        else:
            node = node.get(token) if isinstance(node, dict) else None
    return dataclasses.replace(axis, tokens=tuple(tokens), fill=fill)


def _shown(axis: Axis) -> str:
    """The axis's first value, or its distribution, for a refusal's line."""
    return repr(axis.values[0]) if axis.values else f"{{ distribution = {axis.distribution!r} }}"


def _in_use(scenario, prefix: tuple):
    from .joint_fields import list_in_use

    return list_in_use(scenario, prefix)


def _indexable_text(scenario, base: dict) -> str:
    """What an index may follow in this n-joint scenario (for a refusal's line)."""
    from .joint_fields import HAND_LISTS, joint_values

    law = scenario.law
    names = [f"controller.{f.name}" for f in dataclasses.fields(law.Params)
             if joint_values(law, f.name) is not None]
    if scenario.hand is not None:
        names += [f"operator.{n}" for n in HAND_LISTS]
    names.append("simulation.initial_joint_angles")
    objects = (base.get("environment") or {}).get("objects") \
        if isinstance(base.get("environment"), dict) else None
    if isinstance(objects, list) and objects:
        names.append(f"environment.objects (0..{len(objects) - 1})")
    return "a per-joint or per-axis index follows one of: " + ", ".join(names)


def _base(data: dict, base_dir: Path | None) -> tuple[dict, Path | None]:
    inline = {k: data[k] for k in SECTIONS if k in data}
    if "scenario" in data:
        if inline:
            raise SweepError(f"scenario = {data['scenario']!r} and inline section(s) "
                             f"{', '.join(inline)}: give one or the other")
        ref = data["scenario"]
        if not isinstance(ref, str) or not ref:
            raise SweepError(f"scenario = {ref!r} is not allowed: must be a path to a "
                             "scenario file, relative to the sweep file")
        path = Path(ref) if base_dir is None else Path(base_dir) / ref
        return read_toml(path, "scenario"), path.parent
    if not inline:
        raise SweepError("the sweep names no base scenario: give scenario = \"PATH\" or the "
                         "scenario's sections ([device], [controller], ...) inline")
    return copy.deepcopy(inline), base_dir


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or \
            not math.isfinite(value):
        raise SweepError(f"{where} = {value!r} is not allowed: must be a finite number")
    return float(value)


def _count(spec: dict, where: str) -> int:
    count = spec.get("count")
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise SweepError(f"{where}.count = {count!r} is not allowed: must be a whole number "
                         ">= 1")
    return count


def _scale(spec: dict, where: str, lo: float, hi: float) -> str:
    scale = spec.get("scale", "linear")
    if scale not in SCALES:
        raise SweepError(f"{where}.scale = {scale!r} is not allowed: must be one of "
                         f"{', '.join(SCALES)}")
    if scale == "log" and not (lo > 0 and hi > 0):
        raise SweepError(f"{where}: scale = \"log\" needs from and to > 0; got from = {lo!r}, "
                         f"to = {hi!r}")
    return scale


def _axis(path: str, spec: Any) -> Axis:
    where = f"axes.{path}"
    if not _PATH.match(path) or path.split(".")[0].split("[")[0] not in SECTIONS:
        raise SweepError(f"{where}: not a field path; write a section ({', '.join(SECTIONS)}) "
                         "then fields and list indices, e.g. environment.objects[0].stiffness")
    tokens = tuple(int(i) if i else (name or key) for name, i, key in _TOKEN.findall(path))
    if len(tokens) < 2:
        raise SweepError(f"{where}: names a whole section; name a field in it, e.g. "
                         f"{path}.{'omega1' if path == 'controller' else '...'}")
    if isinstance(spec, list):
        if not spec:
            raise SweepError(f"{where} = [] is empty: give at least one value")
        values = tuple(spec)
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values) \
                and any(isinstance(v, float) for v in values):
            values = tuple(float(v) for v in values)
        return Axis(path, tokens, values=values)
    if not isinstance(spec, dict):
        raise SweepError(f"{where} = {spec!r} is not allowed: must be a list of values, "
                         "{ from, to, count, scale } or { distribution, ..., count }")
    if "distribution" in spec:
        kind = spec["distribution"]
        if kind not in DISTRIBUTIONS:
            raise SweepError(f"{where}.distribution = {kind!r} is not allowed: must be one of "
                             f"{', '.join(DISTRIBUTIONS)}")
        allowed = {"distribution", "count", *_RANDOM_KEYS[kind]}
        _no_unknown(spec, allowed, where)
        count = _count(spec, where)
        if kind == "normal":
            missing = [k for k in ("mean", "std") if k not in spec]
            if missing:
                raise SweepError(f"{where}: a normal axis needs mean and std; "
                                 f"{', '.join(missing)} missing")
            mean, std = _number(spec["mean"], f"{where}.mean"), \
                _number(spec["std"], f"{where}.std")
            if not std > 0:
                raise SweepError(f"{where}.std = {std!r} is not allowed: must be > 0")
            return Axis(path, tokens, distribution=kind, options=(mean, std), count=count)
        lo, hi = _ends(spec, where)
        scale = _scale(spec, where, lo, hi)
        return Axis(path, tokens, distribution=kind, options=(lo, hi, scale), count=count,
                    scale=scale)
    _no_unknown(spec, {"from", "to", "count", "scale"}, where)
    lo, hi = _ends(spec, where)
    count = _count(spec, where)
    scale = _scale(spec, where, lo, hi)
    grid = np.linspace(lo, hi, count) if scale == "linear" else np.geomspace(lo, hi, count)
    return Axis(path, tokens, values=tuple(float(v) for v in grid), scale=scale)


def _ends(spec: dict, where: str) -> tuple[float, float]:
    missing = [k for k in ("from", "to") if k not in spec]
    if missing:
        raise SweepError(f"{where}: a range needs from and to; {', '.join(missing)} missing")
    return _number(spec["from"], f"{where}.from"), _number(spec["to"], f"{where}.to")


def _no_unknown(spec: dict, allowed: set, where: str) -> None:
    unknown = sorted(set(spec) - allowed)
    if unknown:
        raise SweepError(f"{where}: unknown key(s) {', '.join(unknown)}; allowed: "
                         f"{', '.join(sorted(allowed))}")


def _sample(axes: tuple[Axis, ...], seed: int | None) -> np.ndarray:
    if not axes:
        return np.zeros((1, 0))
    count = axes[0].count
    rng = np.random.default_rng(seed)
    lhs = [a for a in axes if a.distribution == "latin-hypercube"]
    out = np.empty((count, len(axes)))
    if lhs:
        from scipy.stats import qmc

        design = qmc.LatinHypercube(d=len(lhs), seed=rng).random(count)
        for j, a in enumerate(lhs):
            out[:, axes.index(a)] = _scaled(a, design[:, j])
    for i, a in enumerate(axes):
        if a.distribution == "uniform":
            out[:, i] = _scaled(a, rng.random(count))
        elif a.distribution == "normal":
            mean, std = a.options
            out[:, i] = mean + std * rng.standard_normal(count)
    return out


def _scaled(axis: Axis, u: np.ndarray) -> np.ndarray:
    lo, hi, scale = axis.options
    return lo + (hi - lo) * u if scale == "linear" else lo * (hi / lo) ** u


def _apply(data: dict, axis: Axis, value: Any) -> None:
    node: Any = data
    tokens = axis.tokens
    for depth, token in enumerate(tokens):
        here = axis.path if depth == len(tokens) - 1 else _prefix(tokens[:depth + 1])
        last = depth == len(tokens) - 1
        if isinstance(token, int):
            if not isinstance(node, list) or token >= len(node):
                size = len(node) if isinstance(node, list) else 0
                allowed = f"0..{size - 1}" if size else "none"
                raise SweepError(f"axes.{axis.path}: {here} is not in the base scenario "
                                 f"({_prefix(tokens[:depth])} has {size} entries); the "
                                 f"indices allowed: {allowed}")
            if last:
                node[token] = value
            else:
                node = node[token]
            continue
        if isinstance(node, list):
            raise SweepError(f"axes.{axis.path}: {_prefix(tokens[:depth])} is a list, so "
                             f"{token!r} cannot name an entry: index it by a number, "
                             f"0..{len(node) - 1}")
        if not isinstance(node, dict):
            raise SweepError(f"axes.{axis.path}: {_prefix(tokens[:depth])} is not a table")
        if last:
            node[token] = value
        else:
            if token not in node:
                if isinstance(tokens[depth + 1], int):
                    raise SweepError(f"axes.{axis.path}: {here} is not in the base scenario "
                                     "(give it there, with the entries to sweep)")
                node[token] = {}
            node = node[token]


def table_value(data: dict, prefix: tuple):
    """The value at ``prefix`` in ``data`` (tables only), or None where it is not there."""
    node: Any = data
    for token in prefix:
        if not isinstance(node, dict) or token not in node:
            return None
        node = node[token]
    return node


def _set(data: dict, prefix: tuple, value) -> None:
    node = data
    for token in prefix[:-1]:
        if not isinstance(node.get(token), dict):
            node[token] = {}
        node = node[token]
    node[prefix[-1]] = value


def apply_values(data: dict, axes, values, base_dir: Path | None = None) -> None:
    """Write one point's ``values`` (one per axis) into ``data`` (a copy of the base).

    An axis with :attr:`Axis.fill` sets one entry of a list the file leaves to its
    default: the point's other values are written first, the point's scenario is built
    from them, each such list is set to the one that scenario uses
    (:func:`.joint_fields.list_in_use`: the law's own derived value, never a copy of its
    formula), and then the entries are set. A point whose own data already holds the
    list (another axis wrote it whole) is indexed as it stands."""
    pending = []
    for axis, value in zip(axes, values, strict=True):
        if axis.fill is not None and not isinstance(table_value(data, axis.fill), list):
            pending.append((axis, value))
        else:
            _apply(data, axis, value)
    if not pending:
        return
    from .joint_fields import list_in_use

    scenario = scenario_from_dict(copy.deepcopy(data), base_dir)
    for prefix in dict.fromkeys(a.fill for a, _ in pending):
        in_use = list_in_use(scenario, prefix)
        if in_use is None:  # the point's law has no such list (another axis changed it)
            raise SweepError(f"axes.{_prefix(prefix)}: not a list of this run's scenario")
        _set(data, prefix, in_use[0])
    for axis, value in pending:
        size, what = len(table_value(data, axis.fill)), list_in_use(scenario, axis.fill)[1]
        if axis.tokens[-1] >= size:
            raise SweepError(f"axes.{axis.path}: index {axis.tokens[-1]} is not allowed: "
                             f"{_prefix(axis.fill)} has one entry per {what}, indices "
                             f"0..{size - 1}")
        _apply(data, axis, value)


def _prefix(tokens: tuple) -> str:
    text = ""
    for t in tokens:
        text += f"[{t}]" if isinstance(t, int) else (f".{t}" if text else t)
    return text


def _axis_values(spec: SweepSpec):
    """``(axis, values)``: every value of a list or range axis, the smallest and largest
    sample of a random one."""
    samples = spec.samples() if spec.random_axes else None
    for axis in spec.axes:
        if axis.random:
            column = samples[:, spec.random_axes.index(axis)]
            yield axis, sorted({float(column.min()), float(column.max())})
        else:
            yield axis, list(axis.values)


def scenario_warnings(spec: SweepSpec) -> list[str]:
    """:attr:`hapticlab.scenario.Scenario.warnings` of the sweep: the base scenario's, and
    per axis how many of its values (each applied alone to the base, as the axes are
    checked) add one, with the first. Axes are not combined (a period axis and a
    stiffness axis may warn only together): their product is the sweep itself."""
    base = scenario_from_dict(copy.deepcopy(spec.base), spec.base_dir).warnings
    out = [f"the base scenario: {w}" for w in base]
    for axis, values in _axis_values(spec):
        flagged = []
        for value in values:
            data = copy.deepcopy(spec.base)
            apply_values(data, (axis,), (value,), spec.base_dir)
            new = [w for w in scenario_from_dict(data, spec.base_dir).warnings
                   if w not in base]
            if new:
                flagged.append((value, new))
        if flagged:
            value, new = flagged[0]
            out.append(f"axes.{axis.path}: {len(flagged)} of {len(values)} values (each alone "
                       f"on the base scenario) make the scenario warn; at {value!r}: "
                       + "; ".join(new))
    return out


#: what a signal's ``"signal"`` unit is, by the field that holds the signal
SIGNAL_UNITS = {"motion": "m", "force": "N", "profile": "1"}


def axis_unit(spec: SweepSpec, axis: Axis) -> str | None:
    """The unit of the field ``axis`` sweeps, as its parameter declares it
    (:func:`hapticlab.params.param`) on the base scenario's objects: a device parameter
    on the component that holds it, a controller's on its ``Params``, an object's on its
    kind, a signal's with ``"signal"`` read as what the signal is (:data:`SIGNAL_UNITS`:
    a hand's motion m, a force N, a duty 1); ``simulation.period`` s. None where the
    field declares no unit (a choice such as ``side`` of a string axis)."""
    if axis.tokens == ("simulation", "period"):
        return "s"
    scenario = scenario_from_dict(copy.deepcopy(spec.base), spec.base_dir)
    if spec.articulated:
        return _articulated_unit(scenario, axis.tokens)
    node: Any = {"device": scenario.device, "controller": scenario.controller_params,
                 "environment": scenario.environment, "operator": scenario.operator,
                 "simulation": scenario.simulation}.get(axis.tokens[0])
    signal = None
    for token in axis.tokens[1:-1]:
        signal = token if token in SIGNAL_UNITS else signal
        node = node[token] if isinstance(token, int) else getattr(node, token, None)
    name = axis.tokens[-1]
    owners = [node] if node is not scenario.device else list(node.components().values())
    for owner in owners:
        if not dataclasses.is_dataclass(owner):
            continue
        for f in dataclasses.fields(owner):
            if f.name == name and "unit" in f.metadata:
                unit = f.metadata["unit"]
                return unit.replace("signal", SIGNAL_UNITS[signal]) if signal else unit
    return None


#: the units of an n-joint scenario's fields that their classes do not declare
#: (:mod:`hapticlab.scenario_articulated`'s schema)
ARTICULATED_UNITS = {
    "environment": {"normal": "1", "position": "m", "stiffness": "N/m", "damping": "N*s/m"},
    "operator": {"force": "N", "anchor": "m", "stiffness": "N/m", "damping": "N*s/m"},
    "simulation": {"duration": "s", "period": "s", "initial_joint_angles": "rad"}}


def _declared_unit(owner, name: str) -> str | None:
    if dataclasses.is_dataclass(owner):
        for f in dataclasses.fields(owner):
            if f.name == name and "unit" in f.metadata:
                return f.metadata["unit"]
    return None


def _articulated_unit(scenario, tokens: tuple) -> str | None:
    """:func:`axis_unit` on an n-joint scenario: a joint's field on its component
    (``device.joints.1.motor.resistance``), a mechanism's on the mechanism, the other
    sections' from :data:`ARTICULATED_UNITS`; None for a switch."""
    section, name = tokens[0], next((t for t in reversed(tokens) if isinstance(t, str)
                                     and not t.isdigit()), None)
    if section == "device":
        device = scenario.device
        if len(tokens) == 5 and tokens[1] == "joints" and str(tokens[2]).isdigit() \
                and int(tokens[2]) < device.dof:
            comps = device.joints[int(tokens[2])].components()
            return _declared_unit(comps.get(tokens[3]), name)
        return _declared_unit(device.mechanism, name)
    if section == "controller":  # the law's Params field (a per-joint list's unit too)
        return _declared_unit(scenario.law.params, name)
    return ARTICULATED_UNITS.get(section, {}).get(name)


def _check_axes(spec: SweepSpec) -> None:
    for axis, values in _axis_values(spec):
        for value in values:
            data = copy.deepcopy(spec.base)
            try:
                apply_values(data, (axis,), (value,), spec.base_dir)
            except SweepError as err:  # the path itself: its line, with the value
                text = str(err).removeprefix(f"axes.{axis.path}: ")
                raise SweepError(f"axes.{axis.path} = {value!r}: {text}") from None
            try:
                scenario_from_dict(data, spec.base_dir)
            except HapticlabError as err:
                raise SweepError(f"axes.{axis.path} = {value!r}: {err}") from None
