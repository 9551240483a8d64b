"""Scenario files for n-joint devices: TOML -> a validated n-DoF run.

Chosen by ``[device] preset`` naming an n-joint preset (``phantom-premium-1.5``,
``haply-2diy``); every 1-DoF scenario is read by :mod:`hapticlab.scenario`
exactly as before. Schema (SI units, every field checked with its name)::

    [device]
    preset = "phantom-premium-1.5"
    l1 = 0.215                        # a mechanism field, by name
    [device.force_sensor]             # an F/T sensor at the TCP (or force_sensor =
    force_filter_cutoff = 10.0        # true: an ideal one); rad/s, N, N
    force_offset = 0.0
    force_noise = 0.0
    [device.joints.1.motor]           # joint 1's motor (components: motor,
    resistance = 2.3                  # transmission, amplifier, encoder,
                                      # current_sensor, friction, limits)

    [controller]
    architecture = "open-loop-impedance"   # any n-DoF architecture
    gravity_compensation = true            # (hapticlab.controllers.task_registry);
    back_emf_compensation = false          # the rest: that law's Params fields

    [[environment.objects]]           # task-space objects; none: free space
    type = "plane"
    normal = [0.0, 1.0, 0.0]          # unit, one entry per task axis
    position = 0.08                   # m along the normal
    stiffness = 500.0                 # N/m
    damping = 0.0                     # N*s/m

    [operator]
    type = "task-hand"                # F = force + K (anchor - x) + B (anchor' - v), per axis
    force = [0.0, -1.0, 0.0]          # N; an entry may be a signal table (below)
    anchor = [0.057, 0.084, 0.066]    # m; likewise
    stiffness = [200.0, 0.0, 200.0]   # N/m
    damping = [2.0, 2.0, 2.0]         # N*s/m

    # a moving hand: any entry of force or anchor a signal of hapticlab.signals (the 1-DoF
    # operators' motion and force: hold, ramp, sine, chirp, multisine, csv), e.g.
    # anchor = [0.057, { type = "sine", offset = 0.084, amplitude = 0.002, frequency = 5.0 },
    #           0.066]
    # (a csv path is read relative to base_dir, the scenario's folder where the caller
    # gives it, else the working directory)

    [simulation]
    duration = 2.0                    # s
    period = 0.001                    # s (default: the preset's sample period)
    substeps = 10
    initial_joint_angles = [0.2, 0.3, 0.5]   # rad (default: zeros)
    held_start = true                 # windings start at the law's first current
    delay = 0                         # samples: c_k acts over [t_k+delay, t_k+delay+1)
    force_ramp_time = 0.0             # s: duties scaled by min(1, t / T_r); 0 = none
    seed = 0                          # the sensors' noise
    method = "rk4"                    # the plant's integrator (rk4, split, etd4, etd2; exact, the
                                      # default of a linear mechanism)

The run is :func:`hapticlab.engine.articulated_run.simulate_articulated`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from .controllers.task_law import TaskLaw
from .controllers.task_registry import get_task_law
from .device.articulated import ArticulatedDevice
from .device.sensors import ForceSensor
from .engine.articulated_exact import resolve_method
from .engine.articulated_run import simulate_articulated
from .engine.result import SimulationResult
from .environment.plane import Plane, planes_table
from .errors import ParameterError
from .operator import TaskSpaceHand
from .params import build, check_choice, check_number
from .signals import signal_from_dict
from .timing import PERIOD_BOUNDS, tick_count

SIMULATION_FIELDS = ("duration", "period", "substeps", "initial_joint_angles", "held_start",
                     "delay", "force_ramp_time", "seed", "method")


@dataclass(frozen=True)
class ArticulatedScenario:
    """A validated n-joint scenario (see the module's docstring)."""

    device: ArticulatedDevice
    law: TaskLaw
    planes: tuple[Plane, ...]
    hand: TaskSpaceHand | None
    duration: float
    period: float
    substeps: int
    initial_joint_angles: tuple[float, ...]
    held_start: bool = False
    source: str = ""
    force_ramp_time: float = 0.0
    seed: int = 0
    method: str = "rk4"

    def run(self) -> SimulationResult:
        """Simulate the scenario."""
        return simulate_articulated(self.device, self.law, self.hand, self.duration,
                                    self.period, self.substeps, self.initial_joint_angles,
                                    self.held_start, self.method, self.force_ramp_time,
                                    self.seed)

    @property
    def warnings(self) -> list[str]:
        """Nothing is checked across sections for n-DoF yet."""
        return []


def articulated_device(preset: ArticulatedDevice, dev: dict) -> ArticulatedDevice:
    """``[device]`` of an n-joint preset: mechanism fields by name, ``force_sensor`` (true,
    false, or a table of :class:`~hapticlab.device.sensors.ForceSensor`'s fields), and
    ``[device.joints.<j>.<component>]`` tables of that component's fields."""
    joints = dev.pop("joints", {})
    if not isinstance(joints, dict):
        raise ParameterError(f"device.joints = {joints!r} is not allowed: must be a table "
                             f"of joints 0..{preset.dof - 1}")
    drives = list(preset.joints)
    for key, components in joints.items():
        if not (key.isdigit() and int(key) < preset.dof):
            raise ParameterError(f"device.joints.{key} is not allowed: the joints are "
                                 f"0..{preset.dof - 1}")
        drive = drives[int(key)]
        comps = drive.components()
        if not isinstance(components, dict):
            raise ParameterError(f"device.joints.{key} = {components!r} is not allowed: must "
                                 f"be a table of components ({', '.join(comps)})")
        changed = {}
        for cname, fields in components.items():
            where = f"device.joints.{key}.{cname}"
            if cname not in comps:
                raise ParameterError(f"{where} is not allowed: the components are "
                                     f"{', '.join(comps)}")
            if not isinstance(fields, dict):
                raise ParameterError(f"{where} = {fields!r} is not allowed: must be a table")
            names = [f.name for f in dataclasses.fields(comps[cname])]
            for name in fields:
                if name not in names:
                    raise ParameterError(f"{where}.{name} is not allowed: {cname}'s fields "
                                         f"are {', '.join(names)}")
            # the table's fields replaced together, so that a pair bound by a cross-field
            # rule (static >= Coulomb friction) can be set at once; the component's message
            # names the field
            try:
                changed[cname] = dataclasses.replace(comps[cname], **fields)
            except ParameterError as err:
                raise ParameterError(f"{where}.{err}") from None
        drives[int(key)] = dataclasses.replace(drive, **changed)
    device = dataclasses.replace(preset, joints=tuple(drives))
    flat = dict(dev)
    if isinstance(flat.get("force_sensor"), dict):  # its filter, offset and noise
        device = dataclasses.replace(device, force_sensor=build(
            ForceSensor, flat.pop("force_sensor"), "device.force_sensor"))
    return device.with_overrides(flat)


def articulated_scenario(device: ArticulatedDevice, data: dict, source: str = "",
                         base_dir: Path | None = None) -> ArticulatedScenario:
    """The rest of an n-joint scenario (``data``: the parsed file, ``[device]`` done)."""
    env = data.get("environment", {"objects": []})
    if not isinstance(env, dict) or set(env) - {"objects"}:
        raise ParameterError("environment: allowed: objects (a list of task-space objects)")
    objects = env.get("objects", [])
    if not isinstance(objects, list):
        raise ParameterError(f"environment.objects = {objects!r} is not allowed: must be a list")
    planes = []
    for k, spec in enumerate(objects):
        where = f"environment.objects[{k}]"
        if not isinstance(spec, dict):
            raise ParameterError(f"{where} = {spec!r} is not allowed: must be a table")
        spec = dict(spec)
        check_choice(f"{where}.type", spec.pop("type", None), ("plane",))
        planes.append(build(Plane, spec, where))
        if planes[-1].task_dim != device.task_dim:
            raise ParameterError(
                f"{where}.normal has {planes[-1].task_dim} components: device "
                f"{device.name!r} has {device.task_dim} task axes ({', '.join(device.task_axes)})")

    op = dict(data.get("operator", {}))
    hand = None
    if op:
        check_choice("operator.type", op.pop("type", None), ("task-hand",))
        for name in ("force", "anchor"):
            if isinstance(op.get(name), list):  # a table entry is a signal of its axis
                op[name] = [signal_from_dict(c, f"operator.{name}[{a}]", base_dir) if isinstance(
                    c, dict) else c for a, c in enumerate(op[name])]
        hand = build(TaskSpaceHand, op, "operator")
        if len(hand.force) != device.task_dim:
            raise ParameterError(
                f"operator.force has {len(hand.force)} components: device {device.name!r} "
                f"has {device.task_dim} task axes ({', '.join(device.task_axes)})")
        if hand.anchor == (0.0,) * device.task_dim and "anchor" not in op and any(
                hand.stiffness):
            raise ParameterError("operator.anchor is missing: a hand with a stiffness needs "
                                 "the anchor its springs pull to (m)")

    sim = dict(data.get("simulation", {}))
    unknown = sorted(set(sim) - set(SIMULATION_FIELDS))
    if unknown:
        raise ParameterError(f"simulation: unknown field(s) {', '.join(unknown)}; allowed "
                             f"for an n-joint device: {', '.join(SIMULATION_FIELDS)}")
    duration = check_number("simulation.duration", sim.get("duration", 2.0),
                            {"gt": 0.0, "unit": "s"})
    period = check_number("simulation.period", sim.get("period", device.clock.sample_period),
                          PERIOD_BOUNDS)
    substeps = check_number("simulation.substeps", sim.get("substeps", 10),
                            {"ge": 1, "integer": True})
    tick_count(duration, period, substeps)
    angles = sim.get("initial_joint_angles", [0.0] * device.dof)
    if not isinstance(angles, list) or len(angles) != device.dof:
        raise ParameterError(f"simulation.initial_joint_angles = {angles!r} is not allowed: "
                             f"must be a list of {device.dof} angles (rad)")
    angles = tuple(check_number(f"simulation.initial_joint_angles[{j}]", a, {"unit": "rad"})
                   for j, a in enumerate(angles))
    held = sim.get("held_start", False)
    if not isinstance(held, bool):
        raise ParameterError(f"simulation.held_start = {held!r} is not allowed: must be true "
                             "or false")
    delay = check_number("simulation.delay", sim.get("delay", 0),
                         {"ge": 0, "le": 10_000, "integer": True, "unit": "samples"})
    ramp = check_number("simulation.force_ramp_time", sim.get("force_ramp_time", 0.0),
                        {"ge": 0.0, "unit": "s"})
    seed = check_number("simulation.seed", sim.get("seed", 0), {"ge": 0, "integer": True})
    # left out: exact for a linear, decoupled mechanism, rk4 otherwise; exact refused
    # where it does not apply (engine/articulated_exact.py)
    method = resolve_method(device, hand, sim.get("method"), angles)

    ctrl = dict(data.get("controller", {}))
    cls = get_task_law(ctrl.pop("architecture", None), "controller.architecture")
    law = cls(build(cls.Params, ctrl, "controller"), device,
              planes_table(planes, device.task_dim), period, delay)
    return ArticulatedScenario(device, law, tuple(planes), hand, duration, period, substeps,
                               angles, held, source, ramp, seed, method)

