"""Many n-joint runs in one call: the batch engine of the n-DoF sweeps and tune.

The 1-DoF batch (:mod:`.batch`) stacks its runs along a leading axis and runs the
single-run loop (:func:`.tick.run_loop`) on each in a numba ``prange``, so a batch run
and a single run agree exactly. :func:`simulate_articulated_batch` is the same for
n-joint devices: each run's set-up is the single run's own
(:func:`.articulated_setup.articulated_setup`, every check included), the set-ups are
stacked along a leading axis, and one compiled loop over the runs calls the single run's
compiled loop (:func:`.articulated_tick.articulated_loop`) on each run's slice, one after
another: a ``prange`` (numba's ``parallel=True``) tripled this kernel's cold compile
(31 s of CPU against about 10), which every fresh machine pays, while the sweeps already
spread their points over processes (Dask). The logs are named by the single run's own function
(``articulated_run.result_from_logs``), so every signal of every run is the single
run's bit for bit (``tests/test_sweep_ndof.py`` checks each with ``np.array_equal``).

What the runs of one call share (the sweep groups its runs so): one mechanism class (one
set of compiled kinematics and dynamics kernels) with one number of joints and of task
axes, one law kernel with one packed size and one output size, one number of planes,
and the duration, period, sub-steps and integrator. Per run: the device's parameters
(mechanism and joints), the law's parameters and delay, the planes' rows, the hand (or
none: its rows are zeros), the start posture, ``held_start``, the start ramp and the
noise seed. A law's state may grow with its delay: the states are padded to the
longest, each law reads its own part (as the 1-DoF batch does).

What the compiled call reads and writes (:func:`_run_batch`): the large read-only tables
(the hand's motion at the ticks, the exact method's held torque on the sub-step grid, the
noise draws) once a distinct object, each run reading its own by index (the runs of one
device, or of one hand, share one: :func:`.articulated_setup.articulated_setup`'s
``shared``), where stacking a copy a run cost more than a run's ticks at 3 s; and the logs
either a set a run (:func:`run_setups`, every signal) or one set written by each run in
turn, from which its TCP positions and its share of ticks at a drive limit are taken
(:func:`run_setups_positions`, what a sweep reads: the 1-DoF batch's ``keep="positions"``).
Measured (``python bench/bench_batch.py --route``, eight 3 s wall.toml runs, load 2-3 on
the shared 2-core machine): the route's compiled call 10.4 -> ~6 ms CPU for one device,
about its runs' cost one at a time through the route (~0.72 ms a run against ~0.9 ms for
``setup.run(logs)``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np
from numba import types

from ..controllers.base import KERNEL_TYPE
from ..device.joint_sensors import initial_sensor_state
from ..errors import ParameterError
from . import articulated_plant as ap

# the single run's naming of its logs (private there: asked to be made public)
from .articulated_run import result_from_logs
from .articulated_setup import ArticulatedLogs, articulated_setup
from .articulated_tick import (
    FORWARD_KINEMATICS_TYPE,
    JACOBIAN_TYPE,
    JOINT_LOG,
    JOINT_LOG_SIZE,
    KINEMATICS_TYPE,
    TASK_LOG,
    TASK_LOG_SIZE,
    articulated_loop,
)
from .result import SimulationResult


@dataclass(frozen=True)
class ArticulatedRun:
    """One run of a batch: what may differ between the runs of one call."""

    device: object  # an ArticulatedDevice
    law: object  # a TaskLaw made for that device, its planes in its environment table
    hand: object | None = None  # a TaskSpaceHand, or None (hand off)
    initial_joint_angles: tuple[float, ...] | None = None  # rad; None: zeros
    held_start: bool = False
    force_ramp_time: float = 0.0  # s
    seed: int = 0  # the sensors' noise


_RO2 = types.Array(types.float64, 2, "C", readonly=True)
_RO3 = types.Array(types.float64, 3, "C", readonly=True)
_M2, _M3, _M4 = types.float64[:, ::1], types.float64[:, :, ::1], types.float64[:, :, :, ::1]
_INDEX = types.Array(types.int64, 1, "C", readonly=True)
_BATCH_SIGNATURE = types.void(
    types.int64, ap.DYNAMICS_TYPE, ap.GRAVITY_TORQUE_TYPE,
    FORWARD_KINEMATICS_TYPE, JACOBIAN_TYPE, _RO2, _M3, _M2, _M3, types.int64, types.float64,
    KERNEL_TYPE, _RO2, _M2, _M3, _M2, _INDEX, _M3,
    _M3, _M3, _M3, _M3, _M3, _M4, _RO3, types.float64[::1],
    types.int64[::1], types.boolean[::1], _M3, _M3, _INDEX, _INDEX, _INDEX,
    _M4, _M4, _M3, _M3, types.float64[::1], ap.STEP_TYPE, KINEMATICS_TYPE, types.boolean)
_JL, _TL = JOINT_LOG.sized(), TASK_LOG.sized()
_L_SATURATED = _JL.offset("saturated")
_L_CURRENT_LIMITED = _JL.offset("current_limited")
_L_TCP = _TL.offset("tcp_position_m")


@nb.njit(_BATCH_SIGNATURE, cache=True)
def _run_batch(method, dynamics, gravity_torque, forward_kinematics,
               jacobian, mech_p, joint_p, limits, coef, n_sub, period, law, ctrl_p, ctrl_s, env,
               meas, addresses, planes, sens_p, sens_s, ft_p, ft_s, hand_p, hand_ticks,
               tau_grid, ramp_time, delay, held_start, z, noise, hand_of, tau_of, noise_of,
               log_joint, log_task, log_out, positions, limited, step, kinematics, fused):
    """Each run ``r`` is the single run's loop on its own slice (its states fresh copies
    made by the caller, so no run reads another's numbers); the large read-only tables
    (the hand's motion, the held torque grid, the noise draws) are read where the run's
    index says (``hand_of[r]``, ``tau_of[r]``, ``noise_of[r]``: runs of one device share
    one). The logs are run ``r``'s where ``log_joint`` holds a set a run, else one set
    that every run writes in turn (what ``keep="positions"`` needs is taken from it after
    the run: the logs of one run stay in the cache, where a set a run is ~0.5 MB a 3 s
    run to be zeroed and faulted in). After each run: ``positions[r, k, a]``, the TCP
    ``x_a`` at ``t_k``, and ``limited[r]``, the share of its ticks where some joint's
    duty was beyond [-1, 1] or its amplifier limited the current (the 1-DoF batch's
    count, :func:`hapticlab.engine.batch._run_batch`)."""
    n_ticks = positions.shape[1]
    task = positions.shape[2]
    n = z.shape[2]
    for r in range(z.shape[0]):
        s = r if log_joint.shape[0] > 1 else 0
        articulated_loop(method, dynamics, gravity_torque, forward_kinematics, jacobian,
                         mech_p[r], joint_p[r], limits, coef[r], n_sub, period, law, ctrl_p[r],
                         ctrl_s[r], env[r], meas[r], addresses, planes[r], sens_p[r],
                         sens_s[r], ft_p[r], ft_s[r], hand_p[r], hand_ticks[hand_of[r]],
                         tau_grid[tau_of[r]], ramp_time[r], delay[r], held_start[r], z[r],
                         noise[noise_of[r]], log_joint[s], log_task[s], log_out[s], step,
                         kinematics, fused)
        joint_log = log_joint[s]
        task_log = log_task[s]
        at_limit = 0
        for k in range(n_ticks):
            for a in range(task):
                positions[r, k, a] = task_log[k, _L_TCP, a]
            hit = False
            for j in range(n):
                if joint_log[k, _L_SATURATED, j] > 0.0 or joint_log[k, _L_CURRENT_LIMITED, j] > 0.0:
                    hit = True
            if hit:
                at_limit += 1
        limited[r] = at_limit / n_ticks


def _shared(setup) -> tuple:
    device, law = setup.device, setup.law
    return (type(device.mechanism), device.dof, device.task_dim, law.kernel,
            law.packed.size, law.output.size, law.environment_table.shape,
            setup.mech_p.size)


def check_batch(runs: Sequence[ArticulatedRun]) -> None:
    """One line naming the first run that cannot share the batch of run 0 (before any
    set-up: the cheap checks)."""
    if not runs:
        raise ParameterError("simulate_articulated_batch: no runs")
    what = ("mechanism", "number of joints", "number of task axes", "law (its kernel)",
            "number of planes")

    def kind(run):
        d, law = run.device, run.law
        return (type(d.mechanism), d.dof, d.task_dim, law.kernel,
                law.environment_table.shape)

    first = kind(runs[0])
    for r, run in enumerate(runs):
        for name, a, b in zip(what, kind(run), first, strict=True):
            if a is not b and a != b:
                raise ParameterError(f"simulate_articulated_batch: run {r} differs from run 0 "
                                     f"in its {name}; a batch shares it (group the runs)")


def _stack(arrays, dtype=np.float64) -> np.ndarray:
    return np.ascontiguousarray(np.stack(arrays), dtype=dtype)


def simulate_articulated_batch(runs: Sequence[ArticulatedRun], duration: float,
                               period: float, substeps: int = 10,
                               method: str = "rk4") -> list[SimulationResult]:
    """Run every :class:`ArticulatedRun` for ``duration`` s at ``period`` s with
    ``substeps`` plant sub-steps a period; one
    :class:`~hapticlab.engine.result.SimulationResult` per run, in order, each equal to
    :func:`~hapticlab.engine.articulated_run.simulate_articulated` of that run (the
    module's docstring). Memory: every run's full logs, about
    ``8 (13 n + 7 task + outputs)`` bytes a tick a run: batch in chunks."""
    check_batch(runs)
    setups = [articulated_setup(run.device, run.law, run.hand, duration, period, substeps,
                                run.initial_joint_angles, run.held_start, method,
                                run.force_ramp_time, run.seed) for run in runs]
    return [result_from_logs(s, logs) for s, logs in zip(setups, run_setups(setups),
                                                          strict=True)]


def run_setups(setups: Sequence, quiet: bool = False) -> list[ArticulatedLogs]:
    """The runs of ``setups`` (:class:`.articulated_setup.ArticulatedSetup`, one mechanism,
    law kernel and sizes) in one compiled call: each run's logs, in order, each what its
    own ``setup.run()`` writes (``quiet``: with its sensors' noise off, every draw zero, as
    the 1-DoF batch runs). The n-joint batch and the 1-DoF batch on the n-joint tick
    (:func:`hapticlab.engine.one_dof_route.simulate_batch_on_tick`, ``keep="results"``)
    both run here. Memory: every run's full logs, about ``8 (13 n + 7 task + outputs)``
    bytes a tick a run."""
    logs, _positions, _limited = _run(setups, quiet, full_logs=True)
    return logs


def run_setups_positions(setups: Sequence, quiet: bool = False
                         ) -> tuple[np.ndarray, np.ndarray]:
    """The runs of ``setups`` as :func:`run_setups` runs them, keeping of each only what a
    sweep reads: ``positions[r, k, a]``, run ``r``'s TCP ``x_a`` at ``t_k`` (the number
    its logs' ``tcp_position_m`` holds, to the bit), and ``limited[r]``, the share of its
    ticks where some joint's duty was beyond [-1, 1] or its amplifier limited the current
    (its logs' ``saturated`` or ``current_limited``). The runs write one set of logs in
    turn (one run's, ~0.5 MB for 3 s of one joint), not a set a run: the 1-DoF batch's
    ``keep="positions"`` (:func:`hapticlab.engine.one_dof_route.simulate_batch_on_tick`)."""
    _logs, positions, limited = _run(setups, quiet, full_logs=False)
    return positions, limited


def _unique(arrays: list[np.ndarray], shape=None, read_only: bool = False
            ) -> tuple[np.ndarray, np.ndarray]:
    """The distinct arrays of ``arrays`` (by identity: the runs of one device share one
    object, :func:`.articulated_setup.articulated_setup`'s ``shared``) stacked, each
    broadcast to ``shape(array)`` where given, and each run's index into the stack (the
    loop's types: the held torque's stack read-only, the others not)."""
    index: dict[int, int] = {}
    distinct = []
    of = np.empty(len(arrays), dtype=np.int64)
    for r, array in enumerate(arrays):
        i = index.setdefault(id(array), len(distinct))
        if i == len(distinct):
            distinct.append(array if shape is None else np.broadcast_to(array, shape(array)))
        of[r] = i
    stack = _stack(distinct)
    if read_only:
        stack.setflags(write=False)
    of.setflags(write=False)
    return stack, of


def _run(setups: Sequence, quiet: bool, full_logs: bool):
    """:func:`run_setups` (``full_logs``) and :func:`run_setups_positions`: the set-ups
    checked and stacked, one compiled call (:func:`_run_batch`)."""
    first = setups[0]
    for r, s in enumerate(setups):
        if _shared(s) != _shared(first):
            raise ParameterError(f"simulate_articulated_batch: run {r} differs from run 0 in "
                                 "its mechanism's or law's sizes; a batch shares them")
        if (s.samples, s.period, s.substeps, s.method) != (first.samples, first.period,
                                                            first.substeps, first.method):
            raise ParameterError(f"simulate_articulated_batch: run {r} differs from run 0 in "
                                 "its length, period, sub-steps or integrator; a batch shares "
                                 "them")
        if s.limits is not first.limits and not np.array_equal(s.limits, first.limits):
            raise ParameterError(f"simulate_articulated_batch: run {r} differs from run 0 in "
                                 "its device's coupled joint limits; a batch shares them")
    n, task, samples = first.device.dof, first.device.task_dim, first.samples
    runs, law = len(setups), first.law
    mech_p = _stack([s.mech_p for s in setups])
    ctrl_p = _stack([s.law.packed for s in setups])
    mech_p.setflags(write=False)
    ctrl_p.setflags(write=False)
    # a law's state may grow with its delay: pad to the longest
    states = [s.law_state for s in setups]
    ctrl_s = np.zeros((runs, max(s.size for s in states)))
    for r, s0 in enumerate(states):
        ctrl_s[r, :s0.size] = s0
    z = _stack([s.z0 for s in setups])  # fresh copies: the set-ups' z0 stay as made
    # the large tables once a distinct object: where one hand moves, a held hand's motion
    # is repeated at every tick, and the exact method's held torques lie on the longest
    # grid (a held hand's one column repeated, as its motion is; its run is the single
    # run's: the first-order hold's slope is an exact zero); any other method reads none
    ticks = max(s.hand_ticks.shape[0] for s in setups)
    hand_ticks, hand_of = _unique([s.hand_ticks for s in setups],
                                  lambda a: (ticks,) + a.shape[1:])
    count = max(s.tau_grid.shape[1] for s in setups)
    tau_grid, tau_of = _unique([s.tau_grid for s in setups], lambda a: (n, count), True)
    if quiet:
        noise, noise_of = _unique([np.zeros((samples, n + task))] * runs)
    else:
        noise, noise_of = _unique([s.noise for s in setups])
    sets = runs if full_logs else 1
    logs_joint = np.zeros((sets, samples, JOINT_LOG_SIZE, n))
    logs_task = np.zeros((sets, samples, TASK_LOG_SIZE, task))
    logs_out = np.zeros((sets, samples, law.output.size))
    positions = np.zeros((runs, samples, task))
    limited = np.zeros(runs)
    # the first set-up's handles (articulated_setup.loop_functions): the runs share one
    # mechanism class and law kernel, and a handle's address is taken once, where a
    # dispatcher is converted at every call (~25 us apiece)
    dynamics, gravity, forward, jacobian, kernel, step, kinematics = first.functions
    _run_batch(
        first.method, dynamics, gravity, forward, jacobian, mech_p,
        _stack([s.joint_p for s in setups]), first.limits,
        _stack([s.coef for s in setups]),
        first.substeps, first.period, kernel, ctrl_p, ctrl_s,
        _stack([s.law.environment_table for s in setups]),
        _stack([s.law.new_measurement() for s in setups]), first.addresses,
        _stack([s.planes for s in setups]),
        _stack([s.sens_p for s in setups]), np.stack([initial_sensor_state(n)] * runs),
        _stack([s.ft_p for s in setups]),
        np.stack([initial_sensor_state(task)] * runs),
        _stack([s.hand_p for s in setups]), hand_ticks, tau_grid,
        np.array([s.force_ramp_time for s in setups], dtype=np.float64),
        np.array([s.law.delay for s in setups], dtype=np.int64),
        np.array([s.held_start for s in setups], dtype=np.bool_), z, noise, hand_of, tau_of,
        noise_of, logs_joint, logs_task, logs_out, positions, limited, step, kinematics,
        first.fused_kinematics)
    logs = None
    if full_logs:
        logs = [ArticulatedLogs(logs_joint[r], logs_task[r], logs_out[r], z[r])
                for r in range(runs)]
    return logs, positions, limited
