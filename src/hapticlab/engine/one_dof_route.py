"""The 1-DoF run on the n-joint tick: any 1-DoF law, device, environment and hand at n = 1.

Issue 20 asks for one tick, with n = 1 reproducing the 1-DoF runs. This module runs a
1-DoF :class:`~hapticlab.engine.simulation.Simulation` of a 1-DoF
:class:`~hapticlab.controllers.base.Controller` (any of the registry's architectures, or
a user's plug-in law: :mod:`hapticlab.controllers.base`'s kernel contract) on
:func:`hapticlab.engine.articulated_tick.articulated_loop`, and names its signals as
:func:`hapticlab.engine.simulate.simulate` does. What it composes:

* the device as one joint (:func:`hapticlab.device.as_articulated.as_articulated`: the
  motor shaft ``q``, the linear slider ``x = P q``), integrated by the exact method, whose
  joint model is the 1-DoF device's ``(A, B)`` in joint units, stepped by the 1-DoF
  plant's own kernel (:mod:`.linear_plant`, :mod:`.articulated_exact`); a locked run
  clamps that model as :meth:`hapticlab.device.device.Device.linear_model` does;
* the hand: a :class:`~hapticlab.operator.HandOperator` (``F_ref = k x_h + b xdot_h``)
  as the :class:`~hapticlab.operator.TaskSpaceHand` of anchor ``x_h``, ``K = k``, ``B =
  b``; a :class:`~hapticlab.operator.ForceOperator` as its ``force``;
* the law, through :class:`OneDofLaw`: the 1-DoF kernel with its own packed parameters,
  state and environment table (its 1-D objects, rendered by the kernel as in the 1-DoF
  loop), and a measurement buffer laid out by :data:`ROUTE_MEASUREMENT`: the 1-DoF
  measurement (:data:`hapticlab.device.sensors.MEASUREMENT` at n = 1, ``time``,
  ``position``, ``velocity``, ``current``, ``force``) first, where the tick writes ``t_k``,
  ``x_m = P q_m``, ``v_m = P qd_m``, the current and the F/T reading, then the joint's
  own quantities, which a 1-DoF kernel does not read. The tick finds them through its
  address array (:func:`hapticlab.engine.articulated_tick.measurement_addresses`), so no
  law needs an address header.

Where the two ticks differ, to round-off only (tests/test_one_dof_route.py compares every
golden case with the b215c8a runs, tests/golden/make_golden.py): the state in joint units
(the transition matrices of ``z_q = S^-1 z_x``, ``S = diag(P, P, 1)``), the encoder read
as ``floor(q / dq) dq`` times ``P`` against ``floor(x / dx) dx``, the velocity's backward
difference in joint units, the hand's reference through ``P`` (``P (k x_h + b xdot_h)``
against ``k x_h + b xdot_h``) and its force ``K (x_h - x) + B (xdot_h - v)`` against
``F_ref - k x - b v``, the port work's form in joint units.

Speed (bench/bench_exact_n1.py's whole-call section, wall.toml's sine hand, CPU least and
median of interleaved rounds, issue 20 tranche 11, one process, a machine at a load
average of ~1; the same code moves by ~10% from one process to the next): the compiled
tick, its n = 1 copy (:mod:`.articulated_tick`), 1.00-1.09x of the 1-DoF loop's. The whole
call, set-up and naming included, against the 1-DoF engine's (its set-up, loop and
naming, :func:`hapticlab.engine.simulate.simulate_one_dof_loop`): *warm*, a run of the
same device and operator objects as the run before (:data:`_LAST`: a sweep's next point,
``compare``'s next architecture, ``tune``'s next trial), 0.88-0.92x for 60 s and 0.69-0.73x
for 1 s; *cold*, a first run or one of another device, 1.13-1.26x for 60 s and 1.46-1.57x
for 1 s. What a cold run makes that the 1-DoF set-up does not: the device as one joint
(four validated objects), the joint's exact model through the n-joint checks, and the
hand on the sub-step grid as anchor, rate and held torque (three arrays where the 1-DoF
set-up writes one ``F_ref``: memory, :func:`.articulated_hand.run_hand`); naming reads
the joint log's spread columns (friction, duty). :func:`hapticlab.engine.simulate.simulate`
runs this route.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from ..controllers.base import Controller
from ..controllers.task_law import task_output_layout
from ..device.as_articulated import as_articulated
from ..device.device import Device
from ..device.sensors import CURRENT, FORCE, MEASUREMENT, POSITION, TIME, VELOCITY
from ..environment import environment_forces
from ..environment.plane import PLANE_ROW
from ..layout import Layout
from ..operator import TASK_SIGNALS, ForceOperator, HandOperator
from .articulated_batch import run_setups, run_setups_positions
from .articulated_hand import task_hand  # noqa: F401 (importable from here, as before)
from .articulated_setup import ArticulatedSetup, articulated_setup
from .articulated_tick import JOINT_LOG, TASK_LOG
from .batch_result import BatchResult, check_batch
from .result import SimulationResult
from .setup import check_initial_position, run_delay
from .simulation import Simulation

#: the 1-DoF route's measurement buffer: the 1-DoF law's measurement first (the offsets
#: its kernel reads, :data:`hapticlab.device.sensors.MEASUREMENT`), under the n-joint
#: tick's names (:data:`hapticlab.controllers.task_law.TASK_MEASUREMENT`), then what the
#: tick also writes and a 1-DoF law does not read
ROUTE_MEASUREMENT = Layout.declare(
    ("time", (), "sample time t_k (s): the 1-DoF measurement's time"),
    ("tcp_position_m", ("task",), "x_m = P q_m (m): the 1-DoF measurement's position"),
    ("tcp_velocity_m_per_s", ("task",), "v_m = P qd_m (m/s): the 1-DoF measurement's velocity"),
    ("current_A", ("n",), "the filtered current (A): the 1-DoF measurement's current"),
    ("force_N", ("task",), "the F/T reading (N), NaN without one: the 1-DoF measurement's force"),
    ("joint_position_rad", ("n",), "q_m (rad), not read by a 1-DoF law"),
    ("joint_velocity_rad_per_s", ("n",), "qd_m (rad/s), not read by a 1-DoF law"),
    ("jacobian", ("task", "n"), "J = P (m/rad), not read by a 1-DoF law"),
    ("gravity_torque_N_m", ("n",), "g (N*m), not read by a 1-DoF law"),
    name="1-DoF route measurement")
_RM = ROUTE_MEASUREMENT.sized(n=1, task=1)  # shaped as TASK_MEASUREMENT's fields, at n = 1
# the 1-DoF kernel reads its measurement by the sensors' offsets: they must be these
_ONE = MEASUREMENT.sized(n=1)
assert [_RM.offset(name) for name in ("time", "tcp_position_m", "tcp_velocity_m_per_s",
                                      "current_A", "force_N")] == [
    TIME, POSITION, VELOCITY, CURRENT, FORCE] and _ONE.size == 5, "1-DoF measurement moved"


#: the n-joint tick's logs' layouts, sized once (~0.1 ms apiece)
_JOINT, _TASK = JOINT_LOG.sized(), TASK_LOG.sized()

#: the route's (empty) plane table, one for every run (writable: the loop's signature's)
_NO_PLANES = np.zeros((0, PLANE_ROW.sized(task=1).size))


class OneDofLaw:
    """A 1-DoF :class:`~hapticlab.controllers.base.Controller` as the n-joint tick's law at
    n = 1 (the module's docstring): its kernel, packed parameters, state, environment
    table and delay, a :data:`ROUTE_MEASUREMENT` buffer, no planes (its environment is
    the kernel's 1-D objects), and an output of the duty then its internal signals."""

    def __init__(self, controller: Controller, device) -> None:
        self.controller = controller
        self.device = device
        self.name = controller.name
        self.period = controller.period
        self.delay = controller.delay
        self.kernel = controller.kernel
        self.packed = controller.packed
        self.environment_table = controller.environment_table
        #: no task-space planes: the tick logs no plane force (the run names the 1-D
        #: objects' force after it, as the 1-DoF engine does)
        self.planes = _NO_PLANES
        self.measurement_layout = _RM
        self.output = _output_layout(tuple(controller.internal_signals))

    def initial_state(self) -> np.ndarray:
        return self.controller.initial_state()

    def new_measurement(self) -> np.ndarray:
        return np.zeros(_RM.size)

    def step(self, state: np.ndarray, measurement: np.ndarray,
             out: np.ndarray | None = None) -> np.ndarray:
        """One tick from Python (the test oracle's call): the 1-DoF law's, on the first
        five entries of the buffer, which are its measurement."""
        return self.controller.step(state, measurement[:_ONE.size], out)


@functools.lru_cache(maxsize=64)
def _output_layout(internal_signals: tuple[str, ...]):
    """The route's output layout for a law of these internal signals: the duty, then
    them; made once for each set of names (a batch's runs share it; a sized layout is
    ~0.15 ms to make)."""
    return task_output_layout(tuple((name, (), "the 1-DoF law's internal signal")
                                    for name in internal_signals)).sized(n=1)


def one_dof_setup(device: Device, controller: Controller,
                  operator: HandOperator | ForceOperator,
                  simulation: Simulation | None = None,
                  shared: ArticulatedSetup | None = None) -> ArticulatedSetup:
    """The n-joint tick's set-up of a 1-DoF run, checked as the 1-DoF set-up checks it
    (:func:`hapticlab.engine.setup.run_setup`: the controller made for this device, the
    delay, the start within the travel).

    ``shared``: the set-up of an earlier run of one batch (the same ``operator`` and
    simulation but for the start): where it was made for this device object, its device
    as one joint, its hand and its tables are this run's
    (:func:`hapticlab.engine.articulated_setup.articulated_setup`'s ``shared``), as the
    1-DoF batch makes one plant model a device; its function handles are taken where
    the law's kernel is the same."""
    from ..errors import ParameterError

    sim = simulation or Simulation()
    if controller.device is not device:
        raise ParameterError("the controller was made for another device object")
    run_delay(controller, sim)
    check_initial_position(device, sim.initial_position)
    if shared is None:
        shared = _last_setup(device, operator)
    if shared is not None and shared.law.controller.device is device:
        # a locked run's set-up holds no hand (it feels none): this run's is the operator's
        joint = shared.device
        hand = shared.hand if shared.hand is not None else task_hand(operator)
    else:
        joint, hand = as_articulated(device), task_hand(operator)
    setup = articulated_setup(
        joint, OneDofLaw(controller, joint), hand, sim.duration,
        controller.period, sim.substeps, [sim.initial_position / device.ratio], False,
        "exact", sim.force_ramp_time, sim.seed, sim.port_work, sim.locked, shared)
    # one tuple, replaced whole: a thread beside reads this run's entry or the one before
    _LAST[0] = (device, operator, setup) if _frozen_operator(operator) else None
    return setup


#: the last set-up :func:`one_dof_setup` made, with its device and operator objects: the
#: next run of the same two takes what it can of it, as a batch's runs share theirs
#: (:func:`hapticlab.engine.articulated_setup.articulated_setup`'s ``shared``: the device
#: as one joint and its tables, the hand's tables, the noise draws and the function
#: handles, each only where made of this run's very inputs, every check run again). Why:
#: a sweep of a law's gains, ``compare``'s architectures and ``tune`` run one device and
#: one operator again and again, and a 1 s run's set-up on the one tick was 1.5x the
#: 1-DoF engine's (as_articulated's four validated objects, the exact method's
#: discretisation, the hand's tables). One entry, so a process holds at most one run's
#: tables beside its own (a minute's run: ~15 MB); a thread that runs beside another
#: takes a whole entry, its own or the other's, both sound: each part is checked against the
#: run that takes it. The same objects are the same inputs only where they are frozen: a
#: device, and an operator of :func:`_frozen_operator` (a user's operator or plug-in
#: signal may change in place between two runs: it is never kept).
_LAST: list = [None]


def _frozen_operator(operator) -> bool:
    """Whether ``operator`` is a :class:`HandOperator` or :class:`ForceOperator` whose motion
    (force) is a number or one of :data:`hapticlab.operator.TASK_SIGNALS` (not a subclass:
    every field of these is frozen), so that the same object is the same input."""
    if type(operator) is HandOperator:
        entry = operator.motion
    elif type(operator) is ForceOperator:
        entry = operator.force
    else:
        return False
    return type(entry) in (int, float) or type(entry) in TASK_SIGNALS


def _last_setup(device, operator) -> ArticulatedSetup | None:
    """The last set-up (:data:`_LAST`) where it was made for this very device and operator
    object, else None."""
    last = _LAST[0]
    return last[2] if last is not None and last[0] is device and last[1] is operator else None


def simulate_on_tick(device: Device, controller: Controller,
                     operator: HandOperator | ForceOperator,
                     simulation: Simulation | None = None) -> SimulationResult:
    """:func:`hapticlab.engine.simulate.simulate`'s run on the n-joint tick (the module's
    docstring), with its signals, meta and context."""
    sim = simulation or Simulation()
    setup = one_dof_setup(device, controller, operator, sim)
    return _named(device, controller, operator, sim, setup, setup.run())


def simulate_batch_on_tick(controllers: list[Controller],
                           operator: HandOperator | ForceOperator, simulation: Simulation,
                           initial_positions=None, keep: str = "positions") -> BatchResult:
    """:func:`hapticlab.engine.batch.simulate_batch`'s runs on the n-joint tick, in one
    compiled call (:func:`.articulated_batch.run_setups_positions`; with
    ``keep="results"``, :func:`.articulated_batch.run_setups`): the same checks, each run's
    set-up as :func:`simulate_on_tick` makes it with its start from
    ``initial_positions``, the sensors' noise off, and the same :class:`BatchResult`
    (``keep="results"``: each run's :class:`SimulationResult` as :func:`simulate_on_tick`
    names it; the port's work only there, as the 1-DoF batch integrates it)."""
    x0 = check_batch(controllers, simulation, initial_positions, keep)
    sim = dataclasses.replace(simulation, port_work=keep == "results" and simulation.port_work)
    # each run's simulation (a start of its own; the batch's own where the start is its,
    # as a sweep's are: a replaced Simulation is validated again, ~15 us a run)
    sims = [sim if float(start) == sim.initial_position
            else dataclasses.replace(sim, initial_position=float(start)) for start in x0]
    # one set-up's tables a device (the 1-DoF batch's one plant model a device) and one
    # hand's a batch (every device's hand is the operator's, the same motion object), the
    # function handles shared by all; the noise is off in the compiled call (quiet)
    setups, made = [], {}
    for c, run_sim in zip(controllers, sims, strict=True):
        s = one_dof_setup(c.device, c, operator, run_sim,
                          made.get(id(c.device), setups[0] if setups else None))
        made.setdefault(id(c.device), s)
        setups.append(s)
    period = controllers[0].period
    if keep == "results":
        logs = run_setups(setups, quiet=True)
        positions = np.stack([log.task[:, _TASK.offset("tcp_position_m"), 0] for log in logs])
        limited = np.mean(np.stack([(log.joint[:, _JOINT.offset("saturated"), 0] > 0.0)
                                    | (log.joint[:, _JOINT.offset("current_limited"), 0] > 0.0)
                                    for log in logs]), axis=1)
        results = [_named(c.device, c, operator, run_sim, s, log)
                   for c, run_sim, s, log in zip(controllers, sims, setups, logs, strict=True)]
    else:
        # the TCP's position and the limited share only, the runs writing one set of logs
        # in turn (articulated_batch.run_setups_positions)
        positions, limited = run_setups_positions(setups, quiet=True)
        positions, results = positions[:, :, 0], None
    return BatchResult(np.arange(positions.shape[1]) * period, positions, limited, results)


def _named(device: Device, controller: Controller, operator: HandOperator | ForceOperator,
           sim: Simulation, setup: ArticulatedSetup, logs) -> SimulationResult:
    """One run's logs under :func:`hapticlab.engine.simulate.simulate`'s names, meta and
    context. Every signal is a view of the logs (which the result then owns) but those
    the 1-DoF naming also makes (the time, the hand's position, the walls' force, the
    clipped duty) and the friction force."""
    P = device.ratio

    # views of the logs, as the 1-DoF engine's signals are of its logs (a copy of each
    # was ~0.15 ms of a minute's run, ~4 ms in all); the logs are this run's own
    def j(name):
        return logs.joint[:, _JOINT.offset(name), 0]

    def a(name):
        return logs.task[:, _TASK.offset(name), 0]

    n_ticks, period = setup.samples, controller.period
    x, v = a("tcp_position_m"), a("tcp_velocity_m_per_s")
    duty = j("duty")
    signals = {
        "time_s": np.arange(n_ticks) * period,
        "position_m": x,
        "velocity_m_per_s": v,
        "current_A": j("current_A"),
        "hand_position_m": operator.hand_position_on_grid(n_ticks, period) if not sim.locked
        else np.full(n_ticks, np.nan),
        "hand_force_N": a("hand_force_N"),
        "environment_force_N": environment_forces(controller.environment_table, x, v),
        # the joint's friction torque is the TCP's force times P (virtual work). Divided
        # into a new array: what costs is the pass over the joint log's strided column
        # (each entry on a cache line of its own), not the array; dividing in place saved
        # 0.015 ms of 0.28 (60 s, least of 41) and would have consumed the logs
        "friction_force_N": j("friction_N_m") / P,
        "duty_commanded": duty,
        "duty_applied": np.clip(duty, -1.0, 1.0),
        "voltage_V": j("voltage_V"),
        "saturated": j("saturated"),
        "current_limited": j("current_limited"),
        "at_end_stop": j("end_stop"),
    }
    if sim.port_work:
        # k_t i qd on the shaft is (k_t / P) i (P qd) at the TCP: the same work
        signals["actuator_work_J"] = j("actuator_work_J")
    # what the law read, as the tick logged it from the law's measurement: x_m = 0 + P q_m
    # and v_m = 0 + P qd_m, the tick's sums (P q_m and P qd_m to the bit)
    signals["measured_position_m"] = a("measured_tcp_position_m")
    signals["measured_velocity_m_per_s"] = a("measured_tcp_velocity_m_per_s")
    signals["measured_current_A"] = j("measured_current_A")
    signals["measured_force_N"] = a("measured_force_N")
    signals["controller.duty_command"] = logs.out[:, 0]
    for col, name in enumerate(controller.internal_signals, start=1):
        signals[f"controller.{name}"] = logs.out[:, col]
    z = logs.z[:, 0]
    meta = {
        "device": device.name, "architecture": controller.name, "period_s": period,
        "duration_s": n_ticks * period, "samples": n_ticks, "substeps": setup.substeps,
        "delay_samples": controller.delay, "seed": sim.seed, "operator": operator.kind,
        "locked": sim.locked, "engine": "articulated_tick",
    }
    context = {
        "device": device, "controller": controller, "operator": operator,
        "environment": controller.environment,
        "final_state": np.array([P * z[0], P * z[1], z[2]]),
        "walls": tuple(o.position for o in controller.environment.objects),
    }
    return SimulationResult(signals=signals, meta=meta, context=context)
