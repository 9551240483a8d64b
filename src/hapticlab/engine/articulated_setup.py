"""The n-joint run set-up, made once: what :func:`.articulated_tick.articulated_loop`
reads (the n-joint form of :mod:`.setup`).

:func:`articulated_setup` checks the run (the law made for this device and period, the
initial angles, the hand's axes, the integrator) and builds the mechanism's kernels and
parameters, the joint table and its electrical coefficients for the sub-step, the
joint and F/T sensor rows (:mod:`hapticlab.device.joint_sensors`), the hand's rows, its
motion at the ticks and the exact method's held torque on the sub-step grid
(:func:`.articulated_hand.run_hand`, one compiled pass over the hand's compact motion:
held, one number an axis; moving, on the sub-step grid), the noise draws (seeded; only
when a sensor is noisy), the tick count and the logs.
:meth:`ArticulatedSetup.run` runs the loop on fresh copies of every state (the plant's,
the sensors', the law's), so one set-up can be run again with the same result. Nothing
here runs per tick.

What a run would otherwise remake each time is made here once (``bench/bench_exact_n1.py``
measured each on the 1-DoF twin's 10 s run, ~2.3 ms of CPU): the law's initial state
(its ``initial_state()``, ~65 us), the exact method's held torque on the hand's grid
(:func:`held_torque_grid`'s, n_sub points a tick of a moving hand: the 1-DoF
set-up makes its hand's ``F_ref`` so, :func:`hapticlab.engine.setup.hand_reference`),
and the loop's first-class functions as :class:`hapticlab.compiled.CompiledFunction`
handles: numba's call of a function that takes a jitted function converts each (its
compile result looked up, its address taken) at every call, ~25 us apiece, six of them;
a handle holds the address.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..compiled import CompiledFunction
from ..device.joint_sensors import (
    draws_noise,
    force_sensor_parameters,
    initial_sensor_state,
    joint_sensor_parameters,
)
from ..errors import ParameterError
from ..mechanism.base import dynamics_kernel
from ..params import check_number
from ..timing import tick_count
from . import articulated_plant as ap
from .articulated_exact import exact_coefficients, resolve_method
from .articulated_hand import (  # noqa: F401 (hand_tables, held_torque_grid: re-exported)
    HandMotion,
    hand_tables,
    held_torque_grid,
    motion_torque,
    run_hand,
)
from .articulated_tick import (
    _LOOP_SIGNATURE,
    JOINT_LOG_SIZE,
    TASK_LOG_SIZE,
    articulated_loop,
    measurement_addresses,
    no_kinematics,
)

#: the loop's first-class function arguments: (position in its signature, name)
_FUNCTION_ARGUMENTS = (1, 2, 3, 4, 11, 33, 34)


@dataclass(frozen=True)
class ArticulatedLogs:
    """What one run wrote: ``joint[k, row, j]`` (:data:`.articulated_tick.JOINT_LOG`),
    ``task[k, row, a]`` (:data:`.articulated_tick.TASK_LOG`), ``out[k]`` (the law's
    output), and the final plant state ``z`` (3, n)."""

    joint: np.ndarray
    task: np.ndarray
    out: np.ndarray
    z: np.ndarray


@dataclass(frozen=True)
class ArticulatedSetup:
    """Everything an n-joint run reads, made once (the module's docstring)."""

    device: Any
    law: Any
    hand: Any
    samples: int
    period: float
    substeps: int
    method: int
    mech_p: np.ndarray
    joint_p: np.ndarray
    coef: np.ndarray
    sens_p: np.ndarray
    ft_p: np.ndarray
    hand_p: np.ndarray
    hand_motion: HandMotion  # the hand's motion, compact: kept for another mechanism's tau
    hand_ticks: np.ndarray  # the motion at the ticks: (1 or samples, HAND_MOTION rows, task)
    force_ramp_time: float
    held_start: bool
    z0: np.ndarray
    noise: np.ndarray
    tau_grid: np.ndarray  # held_torque_grid's (n, grid); (n, 1) zeros off the exact path
    law_state: np.ndarray  # the law's initial state, copied for each run
    functions: tuple  # dynamics, gravity, kinematics, Jacobian, law, step, fused: handles
    limits: np.ndarray  # the coupled limit table
    addresses: np.ndarray  # the tick's measurement addresses (articulated_tick.TICK_ADDRESS)
    planes: np.ndarray  # the planes whose force the tick logs (tick_planes)
    port_work: bool  # the exact path integrates the port work (other methods always do)
    locked: bool  # the rotors clamped: q = qd = 0, no weight, no hand (exact path only)
    seed: int = 0  # the noise draws' seed

    @property
    def fused_kinematics(self) -> bool:
        """Whether the mechanism has a fused ``kinematics`` kernel, which the tick then calls
        in place of its three (:func:`.articulated_tick.articulated_loop`)."""
        return self.device.mechanism.kernels.kinematics is not None

    def new_logs(self) -> ArticulatedLogs:
        """Zeroed logs for one run, carved out of one buffer (as the 1-DoF engine's
        ``simulate._logs``: one allocation takes huge pages where the logs are 4 MB or
        more, where apart their first touches cost a page fault each 4 kB); ``z`` the
        initial state."""
        n, task = self.device.dof, self.device.task_dim
        widths = (JOINT_LOG_SIZE * n, TASK_LOG_SIZE * task, self.law.output.size)
        buffer = np.zeros(self.samples * sum(widths))
        parts, start = [], 0
        for w in widths:
            parts.append(buffer[start:start + self.samples * w])
            start += self.samples * w
        return ArticulatedLogs(parts[0].reshape(self.samples, JOINT_LOG_SIZE, n),
                               parts[1].reshape(self.samples, TASK_LOG_SIZE, task),
                               parts[2].reshape(self.samples, self.law.output.size),
                               self.z0.copy())

    def run(self, logs: ArticulatedLogs | None = None) -> ArticulatedLogs:
        """Run the compiled loop once from the initial state, into ``logs`` (from
        :meth:`new_logs`; overwritten, its ``z`` set to the initial state first) or new
        ones."""
        n, task = self.device.dof, self.device.task_dim
        law = self.law
        if logs is None:
            logs = self.new_logs()
        else:
            logs.z[...] = self.z0
        dynamics, gravity, forward, jacobian, kernel, step, kinematics = self.functions
        articulated_loop(
            self.method, dynamics, gravity, forward, jacobian, self.mech_p, self.joint_p,
            self.limits, self.coef, self.substeps, self.period, kernel, law.packed,
            self.law_state.copy(), law.environment_table, law.new_measurement(),
            self.addresses, self.planes, self.sens_p, initial_sensor_state(n), self.ft_p,
            initial_sensor_state(task), self.hand_p, self.hand_ticks, self.tau_grid,
            self.force_ramp_time, law.delay, self.held_start, logs.z, self.noise, logs.joint,
            logs.task, logs.out, step, kinematics, self.fused_kinematics)
        return logs


def tick_planes(law) -> np.ndarray:
    """The plane table whose force the tick logs (``environment_force_N``): a law's own
    ``planes`` where it declares them apart from its environment table (the 1-DoF route's
    law, whose table holds 1-D objects: none), else its environment table (an n-joint law's
    holds its planes)."""
    planes = getattr(law, "planes", None)
    return law.environment_table if planes is None else planes


def loop_functions(device, law, shared: tuple | None = None) -> tuple:
    """The loop's first-class functions (dynamics, gravity torque, forward kinematics,
    Jacobian, law, the plant's step, the fused kinematics or
    :func:`.articulated_tick.no_kinematics` where the mechanism has none) as
    :class:`CompiledFunction` handles of its signature's types; ``shared``'s handles
    (another run's) where they hold these very functions (each handle's address is a
    lookup, ~25 us)."""
    kernels = device.mechanism.kernels
    functions = (dynamics_kernel(device.mechanism), kernels.gravity_torque,
                 kernels.forward_kinematics, kernels.jacobian, law.kernel, ap.articulated_step,
                 kernels.kinematics or no_kinematics)
    if shared is not None and all(h.function is f for h, f in zip(shared, functions,
                                                                   strict=True)):
        return shared
    return tuple(_handle(f, _LOOP_SIGNATURE.args[i])
                 for f, i in zip(functions, _FUNCTION_ARGUMENTS, strict=True))


#: the handles made so far, by the function's id and type: a handle holds its function,
#: so an id is never reused while its entry lives; cleared past _HANDLES_KEPT entries
_HANDLES: dict[tuple[int, Any], CompiledFunction] = {}
_HANDLES_KEPT = 256


def _handle(function, function_type) -> CompiledFunction:
    """``function``'s :class:`CompiledFunction` of ``function_type``, made once a process
    (its address lookup ~25 us, its signature's normalisation more: what a run's set-up
    spent most of its time on before)."""
    key = (id(function), function_type)
    handle = _HANDLES.get(key)
    if handle is None:
        if len(_HANDLES) >= _HANDLES_KEPT:
            _HANDLES.clear()
        handle = _HANDLES[key] = CompiledFunction(function, function_type)
    return handle


def check_run(device, law, hand, period, initial_joint_angles) -> np.ndarray:
    """The checks every n-joint run makes before it starts; returns ``q0``."""
    n, dim = device.dof, device.task_dim
    if law.device is not device and (law.device.dof, law.device.task_dim) != (n, dim):
        raise ParameterError(f"controller: the law was made for device {law.device.name!r}, "
                             f"not {device.name!r}")
    if abs(law.period - period) > 1e-15 * period:
        raise ParameterError(f"simulation.period = {period!r} is not allowed: the law was "
                             f"made for period {law.period!r} s")
    q0 = np.zeros(n) if initial_joint_angles is None else np.asarray(initial_joint_angles,
                                                                     dtype=float)
    if q0.shape != (n,) or not np.all(np.isfinite(q0)):
        raise ParameterError(f"simulation.initial_joint_angles = {q0.tolist()} is not allowed: "
                             f"must be {n} finite angles (rad)")
    if hand is not None and len(hand.force) != dim:
        raise ParameterError(f"operator.force has {len(hand.force)} components: the device's "
                             f"task space has {dim} axes")
    return q0


def articulated_setup(device, law, hand, duration: float, period: float, substeps: int = 10,
                      initial_joint_angles=None, held_start: bool = False,
                      method: str | None = None, force_ramp_time: float = 0.0,
                      seed: int = 0, port_work: bool = False,
                      locked: bool = False,
                      shared: ArticulatedSetup | None = None) -> ArticulatedSetup:
    """The set-up of one n-joint run (arguments: :func:`.articulated_run.simulate_articulated`).

    ``method`` None: ``exact`` for a linear, decoupled mechanism (the slider of a 1-DoF
    device, :func:`.articulated_exact.resolve_method`), ``rk4`` otherwise; ``exact`` named
    where it does not apply is refused. The coefficient table is made wide enough for
    every method (:data:`.articulated_plant.COEF_SIZE`); the exact method's joint models
    are written into it here, with their port-work form where ``port_work`` (the tick
    logs each joint's cumulative work, ``actuator_work_J``; the other methods integrate
    it always). ``locked``: every rotor clamped at ``q = 0`` (a locked-rotor current
    test, the 1-DoF ``Simulation.locked``): no weight and no hand (the hand is taken
    off), the exact method only.

    ``shared``: the set-up of another run of a batch, whose parts this run takes where
    they are made of the same inputs (:func:`_parts`), rather than remaking them, as the
    1-DoF batch makes one plant model a device: of the same device object and hand, the
    joint table and its coefficients (the exact method's discretisation), the sensors'
    rows and the coupled limits; of the same hand (:func:`_same_hand`, whatever the
    device), its rows, motion and ticks, and its held torque where the mechanism's kernels
    and parameters are the same too (else made of the kept motion); of the same seed, the
    noise draws; the resolved integrator of the same device and hand
    (:func:`_shared_method`); and the function handles. Every check runs for every run."""
    n = device.dof
    q0 = check_run(device, law, hand, period, initial_joint_angles)
    if locked:
        hand, q0 = None, np.zeros(n)
    substeps = int(check_number("simulation.substeps", substeps, {"ge": 1, "integer": True}))
    samples = tick_count(duration, period, substeps)
    name = _shared_method(shared, device, hand, method)
    if name is None:
        name = resolve_method(device, hand, method, q0)
    code = ap.METHODS[name]
    if locked and code != ap.METHOD_EXACT:
        raise ParameterError(f"simulation.locked = true is not allowed with simulation.method "
                             f"= {name!r}: a locked run needs the exact method (a linear, "
                             "decoupled mechanism)")
    ramp = float(check_number("simulation.force_ramp_time", force_ramp_time,
                              {"ge": 0.0, "unit": "s"}))
    seed = int(check_number("simulation.seed", seed, {"ge": 0, "integer": True}))
    law_state = np.ascontiguousarray(law.initial_state(), dtype=np.float64)
    (mech_p, joint_p, coef, sens_p, ft_p, noise, limits, hand_p, hand_motion, hand_ticks,
     tau_grid) = _parts(shared, device, hand, samples, float(period), substeps, code, q0,
                        bool(port_work), bool(locked), seed)
    z0 = np.zeros((3, n))
    z0[ap.Z_Q] = q0
    return ArticulatedSetup(
        device, law, hand, samples, float(period), substeps, code, mech_p, joint_p, coef,
        sens_p, ft_p, hand_p, hand_motion, hand_ticks, ramp, bool(held_start), z0, noise,
        tau_grid, law_state,
        loop_functions(device, law, None if shared is None else shared.functions), limits,
        shared.addresses if shared is not None and (
            shared.law.measurement_layout is law.measurement_layout)
        else _read_only(measurement_addresses(law.measurement_layout)),
        np.ascontiguousarray(tick_planes(law), dtype=np.float64), bool(port_work),
        bool(locked), seed)


def _same_hand(a, b) -> bool:
    """Whether hands ``a`` and ``b`` are the same hand: one object, or two
    :class:`~hapticlab.operator.TaskSpaceHand` whose every entry is the same object or the
    same number (a 1-DoF batch makes its operator's hand once a device,
    :func:`hapticlab.engine.one_dof_route.one_dof_setup`: the same motion object, the same
    stiffness and damping). Entries are not compared by value beyond numbers: a signal is
    the same signal only as the same object (a table's arrays have no one truth value)."""
    if a is b:
        return True
    if a is None or b is None or type(a) is not type(b):
        return False
    for name in ("force", "anchor", "stiffness", "damping"):
        x, y = getattr(a, name), getattr(b, name)
        if x is y:
            continue
        if x is None or y is None or len(x) != len(y):
            return False
        for u, v in zip(x, y, strict=True):
            if u is not v and not (isinstance(u, int | float) and isinstance(v, int | float)
                                   and type(u) is type(v) and u == v):
                return False
    return True


def _shared_method(shared, device, hand, method) -> str | None:
    """``"exact"`` where ``shared`` resolved it for this very device and the same hand and
    ``method`` is None or ``"exact"`` (:func:`.articulated_exact.resolve_method` would
    say so again: whether the exact method applies is a property of the mechanism, its
    coupled limits and the hand's ``J^T K J``, none of which read the start, since the
    mechanism it applies to has a constant ``M`` and ``J``); else None (resolve it)."""
    if (shared is None or shared.method != ap.METHOD_EXACT or shared.device is not device
            or method not in (None, "exact") or not _same_hand(shared.hand, hand)):
        return None
    return "exact"


def _parts(shared, device, hand, samples, period, substeps, code, q0, port_work, locked,
           seed) -> tuple:
    """What one run reads of its device and hand, made once (the module's docstring): the
    mechanism's parameters, the joint table and its coefficients for the sub-step (the
    exact method's discretised joints, the hand's stiffness and damping in them), the
    joint and F/T sensor rows, the noise draws, the coupled limits, the hand's rows, its
    compact motion and its motion at the ticks (a row a tick) and the exact method's held
    torque on the hand's grid (:func:`.articulated_hand.run_hand`, in one pass); each part
    taken from ``shared`` where it was made of this run's very inputs, else made:

    * the device's tables (the mechanism's parameters, the joint table and its
      coefficients, the sensors' rows, the coupled limits): the same device object and
      the same hand (the exact method's joint models hold the hand's ``K`` and ``B``);
    * the hand's rows, motion and ticks: the same hand (:func:`_same_hand`), whatever the
      device;
    * the exact method's held torque: the same hand and a mechanism of the same kernels
      and parameters (it reads ``f(0)`` and ``J`` of them); the same hand and another
      mechanism, made of the kept motion (:func:`.articulated_hand.motion_torque`: the
      signals are not evaluated again);
    * the noise draws: the same seed and shape, drawn or zero alike (the draws read
      nothing of the device but whether it draws);

    all only where the run's length, period, sub-steps, integrator and flags are
    ``shared``'s. The start enters none of them: the exact method's coefficients are of
    a mechanism whose ``M``, ``J`` and ``g`` are constant (:mod:`.articulated_exact`),
    and no other method's coefficients read it."""
    same_run = shared is not None and (
        shared.samples, shared.period, shared.substeps, shared.method, shared.port_work,
        shared.locked) == (samples, period, substeps, code, port_work, locked)
    same_hand = same_run and _same_hand(shared.hand, hand)
    if same_hand and shared.device is device:
        device_tables = (shared.mech_p, shared.joint_p, shared.coef, shared.sens_p,
                         shared.ft_p, shared.limits)
    else:
        device_tables = _device_tables(device, hand, period, substeps, code, q0, port_work,
                                       locked)
    mech_p = device_tables[0]
    n, task = device.dof, device.task_dim
    exact = code == ap.METHOD_EXACT
    if not same_hand:
        hand_p, hand_motion, hand_ticks, tau = run_hand(hand, task, samples, substeps, period,
                                                        device if exact else None)
        tau_grid = _held_torque(tau, n)
    else:
        hand_p, hand_motion, hand_ticks = shared.hand_p, shared.hand_motion, shared.hand_ticks
        if shared.device is device or (
                shared.device.mechanism.kernels is device.mechanism.kernels
                and shared.mech_p.shape == mech_p.shape
                and np.array_equal(shared.mech_p, mech_p)):
            tau_grid = shared.tau_grid
        else:
            tau_grid = _held_torque(motion_torque(device, hand_p, hand_motion) if exact
                                    else None, n)
    draws = draws_noise(device)
    if same_run and shared.seed == seed and shared.noise.shape == (samples, n + task) and (
            shared.device is device or draws_noise(shared.device) == draws):
        noise = shared.noise
    else:
        noise = _noise(draws, seed, samples, n + task)
    return device_tables[:5] + (noise, device_tables[5], hand_p, hand_motion, hand_ticks,
                                tau_grid)


def _device_tables(device, hand, period, substeps, code, q0, port_work, locked) -> tuple:
    """The mechanism's parameters, the joint table and its coefficients for the sub-step,
    the joint and F/T sensor rows and the coupled limits (:func:`_parts`)."""
    n = device.dof
    joint_p = ap.device_joint_table(device)
    coef = np.zeros((n, ap.COEF_SIZE))
    ap.electrical_coefficients(joint_p, period / substeps, coef)
    if code == ap.METHOD_EXACT:
        exact_coefficients(device, hand, period, substeps, coef, q0, port_work, locked,
                           joint_p)
    return (device.mechanism.parameters(), joint_p, coef,
            joint_sensor_parameters(device, period), force_sensor_parameters(device, period),
            ap.coupled_limit_table(device))


def _held_torque(tau: np.ndarray | None, n: int) -> np.ndarray:
    """The exact method's held torque on the hand's grid, read-only; (n, 1) zeros for any
    other method (``tau`` None: unread)."""
    return _read_only(np.zeros((n, 1)) if tau is None else tau)


def _noise(draws: bool, seed: int, samples: int, columns: int) -> np.ndarray:
    """The sensors' standard normal draws, seeded (:func:`.articulated_tick.articulated_loop`
    reads joint ``j``'s current noise in column ``j``, the F/T axis ``a``'s in ``n + a``);
    zeros where no sensor is noisy."""
    return (np.random.default_rng(seed).standard_normal((samples, columns)) if draws
            else np.zeros((samples, columns)))


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array
