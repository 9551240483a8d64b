"""Each run's controller, rebuilding only what the run's axis values change.

Building a run from scratch (:func:`hapticlab.scenario.scenario_from_dict`, then
``controller()``) costs about 0.8 ms for the PI current loop, more than the 2 s run itself
on the batch engine (0.3 ms a core): the device preset, every section's checks and the
controller's discretisation (the Tustin matrices of the current loop) are redone per run,
and ``scenario_from_dict`` makes one controller only to throw it away. A sweep's runs
differ only in the fields their axes name, so :class:`RunBuilder` builds each part of a
run from the sections it reads, and reuses it while the values of the axes on those
sections repeat:

=================  ===========================================
part               rebuilt when an axis on these changes
=================  ===========================================
device             ``device``
simulation, period ``device`` (the default period), ``simulation``
environment        ``environment``
operator           ``operator``
controller params  ``controller``
controller         ``device``, ``simulation``, ``controller``
environment table  ``environment``, ``device``, ``simulation``
=================  ===========================================

A controller whose device, parameters, period and delay repeat is the cached one with the
run's environment table put in (:func:`with_environment`): its packed parameters do not
read the environment (:meth:`hapticlab.controllers.base.Controller.pack`;
``tests/test_sweep_speed.py`` checks it for every registered architecture). The parts come
from the same section builders as ``scenario_from_dict`` with the same data, so every value
is the one a full rebuild gives. The common sweep, axes on environment objects' fields
(with or without axes on other sections), takes a shorter way
(:meth:`RunBuilder._build_objects`): each value checked once, the changed objects' rows
put in the table of the controller cached for the run's other axis values, about 3 us
of Python a run. A run that fails is rebuilt the full way and fails there,
so its error is word for word a full rebuild's. Each cache keeps at most
:data:`CACHE_SIZE` parts, so memory does not grow with the run count.
"""

from __future__ import annotations

import copy
import dataclasses
import pickle
from pathlib import Path

import numpy as np

from ..environment import Environment
from ..errors import HapticlabError
from ..params import declared_fields
from ..scenario import (
    Scenario,
    controller_section,
    device_section,
    environment_section,
    operator_section,
    scenario_from_dict,
    simulation_section,
)
from .spec import SweepSpec, _apply

#: the most parts one cache keeps (then it starts again empty)
CACHE_SIZE = 4096
_MISSING = object()
_READS = {"device": ("device",), "simulation": ("device", "simulation"),
          "environment": ("environment",), "operator": ("operator",),
          "params": ("controller",), "controller": ("device", "simulation", "controller"),
          "table": ("device", "simulation", "environment")}


def with_environment(controller, environment, table: np.ndarray):
    """``controller`` with another environment (and its table at the controller's period);
    the packed parameters are shared, as they do not read the environment."""
    clone = _shallow(controller)
    clone.environment = environment
    clone._table = table
    return clone


def _shallow(obj):
    """``copy.copy`` of a plain object (its ``__dict__`` shared), without the pickle
    protocol's round trip (a few microseconds a run)."""
    if not hasattr(obj, "__dict__"):  # slots: the ordinary way
        return copy.copy(obj)
    clone = object.__new__(type(obj))
    clone.__dict__.update(obj.__dict__)
    return clone


def _holds(node, token) -> bool:
    if isinstance(token, int):
        return isinstance(node, list) and token < len(node)
    return isinstance(node, dict) and token in node


def _has_nan(value) -> bool:
    if isinstance(value, float):
        return value != value
    if isinstance(value, dict):
        return any(_has_nan(v) for v in value.values())
    if isinstance(value, list | tuple):
        return any(_has_nan(v) for v in value)
    return False


class RunBuilder:
    """``build(values)``: the run's scenario parts, its controller and its batch group."""

    def __init__(self, spec: SweepSpec, base: Scenario) -> None:
        self.spec = spec
        sections = [a.tokens[0] for a in spec.axes]
        self._axes = {part: tuple(i for i, s in enumerate(sections) if s in reads)
                      for part, reads in _READS.items()}
        self._cache: dict[str, dict] = {part: {} for part in _READS}
        base_ctrl = base.controller()
        self._cache["device"][b""] = base.device
        self._cache["simulation"][b""] = (base.simulation, base.period,
                                          pickle.dumps(base.simulation))
        self._cache["environment"][b""] = base.environment
        self._cache["operator"][b""] = (base.operator, pickle.dumps(base.operator))
        self._cache["params"][b""] = (base.architecture, base.controller_params)
        self._cache["controller"][b""] = base_ctrl
        self._cache["table"][b""] = base_ctrl.environment_table
        self._source = base.source
        self._base_env = base.environment
        self._field_values: dict = {}
        self._object_axes = self._find_object_axes(spec, base.environment)
        self._base_rest = (base.operator, base.simulation,
                           (base_ctrl.kernel, base_ctrl.packed.size, base_ctrl.period,
                            base_ctrl.environment_table.shape,
                            self._cache["operator"][b""][1], self._cache["simulation"][b""][2]))
        if self._object_axes is not None:
            by_object: dict[int, list] = {}
            for i, field, j in self._object_axes:
                by_object.setdefault(i, []).append((field, j, {}))
            self._by_object = tuple((i, tuple(f)) for i, f in sorted(by_object.items()))
            self._one_row = len(base.environment.objects) == 1
            # the axes on other sections, and the run's controller, operator, simulation
            # and group per value of theirs (the objects' fields do not reach them)
            self._rest_axes = tuple(j for j, a in enumerate(spec.axes)
                                    if a.tokens[0] != "environment")
            self._rest = {b"": (base_ctrl, *self._base_rest)}

    @staticmethod
    def _find_object_axes(spec: SweepSpec, environment) -> tuple | None:
        """``(object, field, axis)`` per environment axis when each names a declared
        field of a base object; None when one does not (or when none is on the
        environment)."""
        found = []
        for j, axis in enumerate(spec.axes):
            t = axis.tokens
            if t[0] != "environment":
                continue
            if len(t) != 4 or t[1] != "objects" or not isinstance(t[2], int) or \
                    t[2] >= len(environment.objects) or not isinstance(t[3], str):
                return None
            names = {f.name for f in declared_fields(environment.objects[t[2]])}
            if t[3] not in names:
                return None
            found.append((t[2], t[3], j))
        return tuple(found) or None

    def _key(self, part: str, pickled: list) -> bytes:
        """The part's key: its axes' values pickled (pickles are self-delimiting, so
        joined they are one key; ``0.0``, ``-0.0``, ``1`` and ``True`` stay apart)."""
        where = self._axes[part]
        return b"".join([pickled[i] for i in where]) if where else b""

    def _data(self, values: tuple) -> dict:
        """The base scenario with the run's values: the tables and lists on each axis's
        path copied, the rest shared with the base (the section builders copy what they
        change, so the base is never written)."""
        data = dict(self.spec.base)
        for axis, value in zip(self.spec.axes, values, strict=True):
            node = data
            for token in axis.tokens[:-1]:
                inner = node[token] if _holds(node, token) else None
                if isinstance(inner, dict | list):
                    node[token] = inner = copy.copy(inner)
                else:
                    break
                node = inner
            _apply(data, axis, value)
        return data

    def build(self, values: tuple):
        """``(environment, controller, operator, simulation, group key)`` of one run; a
        run that cannot be built raises the error of a full rebuild."""
        try:
            if self._object_axes is not None:  # a NaN fails its field's check: full way
                return self._build_objects(values)
            if any(_has_nan(v) for v in values):  # scenario_from_dict's first check
                return self._full(values)
            return self._build(values)
        except HapticlabError:
            return self._full(values)

    def _build_objects(self, values: tuple):
        """The run of a sweep whose environment axes are all objects' fields: the base
        objects with the run's values set (each value checked once, as
        :meth:`_environment` does), the changed objects' rows put in the table of the
        controller made for the run's other axis values (the base's when there are none;
        else the first run with those values, built by :meth:`_build`), that controller
        with the table. About 3 us a run instead of 7 to 12 us: one pickle per other
        axis, no dictionaries of parts, one row made per changed object."""
        if self._rest_axes:
            key = b"".join([pickle.dumps(values[j]) for j in self._rest_axes])
            rest = self._rest.get(key)
            if rest is None:  # the first run with these values: every part the usual way
                if any(_has_nan(values[j]) for j in self._rest_axes):
                    return self._full(values)
                run = self._build(values)
                if len(self._rest) >= CACHE_SIZE:
                    self._rest.clear()
                self._rest[key] = (run[1], *run[2:])
                return run
        else:
            rest = self._rest[b""]
        template = rest[0]
        objects = list(self._base_env.objects)
        for i, fields in self._by_object:
            obj = _shallow(objects[i])
            for field, j, cache in fields:
                value = values[j]
                # a key per exact value: a nonzero float itself (equal ones are the same
                # bits), else its type and pickle (0.0 and -0.0, 1 and True stay apart)
                key = value if value.__class__ is float and value == value and value != 0.0 \
                    else (value.__class__, pickle.dumps(value))
                checked = cache.get(key, _MISSING)
                if checked is _MISSING:
                    if len(cache) >= CACHE_SIZE:
                        cache.clear()
                    checked = cache[key] = getattr(dataclasses.replace(
                        objects[i], **{field: value}), field)
                object.__setattr__(obj, field, checked)
            obj._check()
            objects[i] = obj
        environment = Environment(tuple(objects))
        if self._one_row:  # Environment.table's one row, without its zeros and copy
            table = np.ascontiguousarray(objects[0].row(template.period),
                                         dtype=np.float64).reshape(1, -1)
        else:  # the other rows as the template has them, at its period
            table = template.environment_table.copy()
            for i, _ in self._by_object:
                table[i] = objects[i].row(template.period)
        return (environment, with_environment(template, environment, table), *rest[1:])

    def _full(self, values: tuple):
        """The run built the full way, as before: its error, or the run when a part
        failed only alone (a field whose check needs another field's new value)."""
        scenario = scenario_from_dict(self.spec.scenario_dict(values), self.spec.base_dir,
                                      self.spec.source)
        ctrl = scenario.controller()
        group = (ctrl.kernel, ctrl.packed.size, ctrl.period, ctrl.environment_table.shape,
                 pickle.dumps(scenario.operator), pickle.dumps(scenario.simulation))
        return scenario.environment, ctrl, scenario.operator, scenario.simulation, group

    def _environment(self, values: tuple, pickled: list, run_data):
        """The run's environment: where every environment axis is a declared field of an
        object (``environment.objects[i].stiffness``), the base objects with those fields
        set, each value checked once (a build of its object with that field alone changed)
        and the object's cross-field ``_check`` run on the combination, which is what
        :class:`hapticlab.params.Validated` does when it is made; else a full build."""
        if self._object_axes is None:
            return environment_section(run_data())
        objects = list(self._base_env.objects)
        changed: dict[int, dict] = {}
        for i, field, j in self._object_axes:
            key = (i, field, pickled[j])
            if key not in self._field_values:
                if len(self._field_values) >= CACHE_SIZE:
                    self._field_values.clear()
                self._field_values[key] = getattr(dataclasses.replace(objects[i], **{
                    field: values[j]}), field)
            changed.setdefault(i, {})[field] = self._field_values[key]
        for i, fields in changed.items():
            obj = _shallow(objects[i])
            for field, value in fields.items():
                object.__setattr__(obj, field, value)
            obj._check()
            objects[i] = obj
        return Environment(tuple(objects))

    def _part(self, part: str, key: bytes, make):
        cache = self._cache[part]
        if key in cache:
            return cache[key]
        if len(cache) >= CACHE_SIZE:
            base = cache.get(b"")
            cache.clear()
            if base is not None:
                cache[b""] = base
        cache[key] = value = make()
        return value

    def _build(self, values: tuple):
        pickled = [pickle.dumps(v) for v in values]
        keys = {part: self._key(part, pickled) for part in _READS}
        data: list = []

        def run_data() -> dict:
            if not data:
                data.append(self._data(values))
            return data[0]

        base_dir: Path | None = self.spec.base_dir
        device = self._part("device", keys["device"], lambda: device_section(run_data()))

        def make_simulation():
            simulation, period = simulation_section(run_data(), device)
            return simulation, period, pickle.dumps(simulation)

        simulation, period, sim_bytes = self._part("simulation", keys["simulation"],
                                                   make_simulation)
        environment = self._part("environment", keys["environment"],
                                 lambda: self._environment(values, pickled, run_data))

        def make_operator():
            operator = operator_section(run_data(), base_dir)
            return operator, pickle.dumps(operator)

        operator, op_bytes = self._part("operator", keys["operator"], make_operator)
        arch, params = self._part("params", keys["params"],
                                  lambda: controller_section(run_data(), base_dir))
        delay = 0 if simulation.delay is None else simulation.delay
        ctrl_key = keys["controller"]
        if ctrl_key in self._cache["controller"]:
            template = self._cache["controller"][ctrl_key]
            table = self._part("table", keys["table"], lambda: np.ascontiguousarray(
                environment.table(template.period), dtype=np.float64))
            ctrl = (template if template.environment is environment
                    else with_environment(template, environment, table))
        else:
            ctrl = self._part("controller", ctrl_key,
                              lambda: arch(params, device, environment, period, delay))
            self._part("table", keys["table"], lambda: ctrl.environment_table)
        group = (ctrl.kernel, ctrl.packed.size, ctrl.period, ctrl.environment_table.shape,
                 op_bytes, sim_bytes)
        return environment, ctrl, operator, simulation, group
