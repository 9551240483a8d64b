"""Scenario files: TOML -> validated objects -> a run.

Schema (every field checked when loaded; units SI)::

    [device]
    preset = "kth-ballscrew"          # hapticlab presets lists them
    # any preset parameter may be overridden by name beside it, e.g.
    # inclination = 0.5236            # rad
    # force_sensor = false            # remove (or add) the force sensor
    # transmission = "capstan"        # change kind: give all its fields

    [controller]
    architecture = "current-loop-impedance"   # hapticlab architectures; or your own,
                                              # "python:MODULE:CLASS" (docs/architectures.md)
    # the architecture's own parameters, e.g. omega1 = 300.0

    [environment]                     # absent: the thesis's walls at +-25 mm
    objects = [                       # [] is free space
      { type = "wall", position = 0.025, side = 1, stiffness = 1e6, damping = 0 },
    ]

    [operator]
    type = "hand"                     # or "force"
    stiffness = 2.0e4                 # N/m   (hand only)
    damping = 50.0                    # N*s/m (hand only)
    motion = { type = "sine", amplitude = 0.05, frequency = 0.25 }   # m (hand)
    # force = { type = "hold", level = 10.0 }                        # N (force)

    [simulation]
    duration = 8.0                    # s
    period = 0.001                    # s, the controller's sample period (default:
                                      # the preset's sample_period, 1 ms for the thesis)
    substeps = 10                     # plant sub-steps per period
    delay = 0                         # samples of computation delay, declared to the
                                      # controller (its law may depend on it)
    seed = 0                          # sensor noise seed
    initial_position = 0.0            # m
    locked = false                    # clamp the rotor (current-loop tests)
    port_work = false                 # true: integrate the motor's work (actuator_work_J)

Signals (``motion``, ``force``, a voltage ``profile``) are tables with a
``type``: ``hold`` (level), ``ramp`` (start, rate_of_change, delay,
ramp_time), ``sine`` (amplitude, frequency, offset, phase), ``chirp``
(amplitude, start_frequency, end_frequency, sweep_time, offset) or ``csv``
(path, relative to the scenario file: two columns, time and value).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .controllers import get_architecture
from .controllers.base import Controller
from .device import DEFAULT_PRESET, Device, get_preset
from .engine import Simulation, SimulationResult, simulate
from .environment import OBJECT_KINDS, Environment
from .errors import ParameterError, ScenarioError
from .operator import ForceOperator, HandOperator
from .params import build, check_choice, check_number, read_toml
from .signals import signal_from_dict
from .timing import PERIOD_BOUNDS, tick_count

SECTIONS = ("device", "controller", "environment", "operator", "simulation")


@dataclass(frozen=True)
class Scenario:
    """A complete, validated scenario."""

    device: Device
    architecture: type[Controller]
    controller_params: Any
    environment: Environment
    operator: HandOperator | ForceOperator
    simulation: Simulation
    period: float
    source: str = ""
    # the controller, made on first use: every field above is frozen, and a controller
    # holds no mutable data (controllers/base.py), so one object serves every run
    _controller: Controller | None = field(default=None, init=False, repr=False,
                                           compare=False)

    def controller(self) -> Controller:
        """The controller for this scenario (device, environment, period, and the
        ``[simulation] delay`` it runs with, 0 when left out), made once: the same object
        on every call."""
        if self._controller is None:
            delay = 0 if self.simulation.delay is None else self.simulation.delay
            # frozen: the cache is set the way a frozen dataclass's __init__ sets a field
            object.__setattr__(self, "_controller", self.architecture(
                self.controller_params, self.device, self.environment, self.period, delay))
        return self._controller

    def run(self) -> SimulationResult:
        """Simulate the scenario (:func:`hapticlab.engine.simulate`), with the controller
        made once per scenario. ``actuator_work_J`` is among the signals when
        ``[simulation] port_work = true``."""
        return simulate(self.device, self.controller(), self.operator, self.simulation)

    @property
    def warnings(self) -> list[str]:
        """What is wrong with the scenario as a whole (:mod:`hapticlab.scenario_checks`)."""
        from .scenario_checks import scenario_warnings

        samples = tick_count(self.simulation.duration, self.period, self.simulation.substeps)
        return scenario_warnings(self.device, self.environment, self.period, samples)


def _table(data: dict, key: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ScenarioError(f"[{key}] must be a table, not {value!r}")
    return dict(value)


def _no_nan(value: Any, where: str) -> None:
    """TOML allows nan; reject it everywhere with the field's name."""
    if isinstance(value, float) and math.isnan(value):
        raise ParameterError(f"{where} = nan is not allowed: must be a finite number")
    if isinstance(value, dict):
        for k, v in value.items():
            _no_nan(v, f"{where}.{k}")
    if isinstance(value, list):
        for n, v in enumerate(value):
            _no_nan(v, f"{where}[{n}]")


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    path = Path(path)
    return scenario_from_dict(read_toml(path, "scenario"), base_dir=path.parent,
                              source=str(path))


def scenario_from_dict(data: dict, base_dir: Path | None = None, source: str = ""):
    """Validate a scenario given as nested dicts (a parsed TOML file): a
    :class:`Scenario`, or for an n-joint preset an
    :class:`hapticlab.scenario_articulated.ArticulatedScenario`."""
    unknown = sorted(set(data) - set(SECTIONS))
    if unknown:
        raise ScenarioError(
            f"unknown section(s) {', '.join(unknown)}; allowed: {', '.join(SECTIONS)}"
        )
    for name in SECTIONS:
        _no_nan(data.get(name, {}), name)
    articulated = _articulated(data, source, base_dir)
    if articulated is not None:
        return articulated

    device = device_section(data)
    simulation, period = simulation_section(data, device)
    environment = _environment(data)
    operator = _operator(_table(data, "operator"), base_dir)
    arch, params = controller_section(data, base_dir)
    scenario = Scenario(device, arch, params, environment, operator, simulation, period, source)
    scenario.controller()  # make it once now, so that every check runs at load time
    return scenario


# The sections, each built and checked on its own, in the order scenario_from_dict
# builds them (a sweep rebuilds only the sections its axes touch: hapticlab.sweep.build).
def device_section(data: dict) -> Device:
    """``[device]``: the preset with the fields given beside it."""
    dev = _table(data, "device")
    return get_preset(dev.pop("preset", DEFAULT_PRESET)).with_overrides(dev)


def simulation_section(data: dict, device: Device) -> tuple[Simulation, float]:
    """``[simulation]`` and the period (s), by default the device's sample period."""
    sim = _table(data, "simulation")
    period = check_number("simulation.period",
                          sim.pop("period", device.clock.sample_period), PERIOD_BOUNDS)
    simulation = build(Simulation, sim, "simulation")
    tick_count(simulation.duration, period, simulation.substeps)
    return simulation, period


def environment_section(data: dict) -> Environment:
    """``[environment]``; absent, the thesis's walls."""
    return _environment(data)


def operator_section(data: dict, base_dir: Path | None) -> HandOperator | ForceOperator:
    """``[operator]``: a hand or a force."""
    return _operator(_table(data, "operator"), base_dir)


def controller_section(data: dict, base_dir: Path | None) -> tuple[type[Controller], Any]:
    """``[controller]``: the architecture and its parameters. ``architecture`` is a
    registered name or ``python:MODULE:CLASS`` (docs/architectures.md), ``MODULE``
    imported from ``sys.path`` or, failing that, from the scenario file's folder
    (``base_dir``)."""
    ctrl = _table(data, "controller")
    if "architecture" not in ctrl:
        raise ParameterError("controller.architecture is missing; `hapticlab architectures` "
                             "lists the names")
    arch = get_architecture(ctrl.pop("architecture"), folder=base_dir)
    if "profile" in ctrl:
        ctrl["profile"] = signal_from_dict(ctrl["profile"], "controller.profile", base_dir)
    return arch, build(arch.Params, ctrl, "controller")


def _articulated(data: dict, source: str, base_dir: Path | None = None):
    """The n-joint scenario when ``[device] preset`` names an n-joint preset, else None
    (every 1-DoF scenario goes on exactly as before)."""
    from .device.presets import ARTICULATED_PRESETS

    dev = _table(data, "device")
    name = dev.pop("preset", DEFAULT_PRESET)
    if not isinstance(name, str) or name not in ARTICULATED_PRESETS:
        return None
    # imported only now: it loads the n-joint plant's kernels (0.4 s of CPU a process),
    # which a 1-DoF scenario never runs
    from .scenario_articulated import articulated_device, articulated_scenario

    device = articulated_device(get_preset(name), dev)
    return articulated_scenario(device, data, source, base_dir)


def _environment(data: dict) -> Environment:
    if "environment" not in data:
        return Environment.thesis_walls()
    env = _table(data, "environment")
    if "objects" not in env:
        raise ParameterError("environment.objects is missing: give a list of objects "
                             "([] for free space), or leave out [environment] for the "
                             "thesis's walls")
    objects = env.pop("objects")
    if env:
        raise ParameterError(f"environment: unknown field(s) {', '.join(sorted(env))}; "
                             "allowed: objects")
    if not isinstance(objects, list):
        raise ParameterError(f"environment.objects = {objects!r} is not allowed: must be a list")
    built = []
    for n, spec in enumerate(objects):
        where = f"environment.objects[{n}]"
        if not isinstance(spec, dict):
            raise ParameterError(f"{where} = {spec!r} is not allowed: must be a table")
        spec = dict(spec)
        kind = check_choice(f"{where}.type", spec.pop("type", None), OBJECT_KINDS)
        built.append(build(OBJECT_KINDS[kind], spec, where))
    return Environment(tuple(built))


def _operator(op: dict, base_dir: Path | None) -> HandOperator | ForceOperator:
    kind = check_choice("operator.type", op.pop("type", "hand"), ("hand", "force"))
    cls, signal = (HandOperator, "motion") if kind == "hand" else (ForceOperator, "force")
    if signal in op:
        op[signal] = signal_from_dict(op[signal], f"operator.{signal}", base_dir)
    return build(cls, op, "operator")
