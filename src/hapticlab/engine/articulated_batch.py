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
    KINEMATICS_TYPE,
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
_BATCH_SIGNATURE = types.void(
    types.int64, ap.DYNAMICS_TYPE, ap.GRAVITY_TORQUE_TYPE,
    FORWARD_KINEMATICS_TYPE, JACOBIAN_TYPE, _RO2, _M3, _M2, _M3, types.int64, types.float64,
    KERNEL_TYPE, _RO2, _M2, _M3, _M2, types.Array(types.int64, 1, "C", readonly=True), _M3,
    _M3, _M3, _M3, _M3, _M3, _M4, _RO3, types.float64[::1],
    types.int64[::1], types.boolean[::1], _M3, _M3, _M4, _M4, _M3, ap.STEP_TYPE,
    KINEMATICS_TYPE, types.boolean)


@nb.njit(_BATCH_SIGNATURE, cache=True)
def _run_batch(method, dynamics, gravity_torque, forward_kinematics,
               jacobian, mech_p, joint_p, limits, coef, n_sub, period, law, ctrl_p, ctrl_s, env,
               meas, addresses, planes, sens_p, sens_s, ft_p, ft_s, hand_p, hand_ticks,
               tau_grid, ramp_time, delay,
               held_start, z, noise, log_joint, log_task, log_out, step, kinematics, fused):
    # each run is the single run's loop on its own slice; the states are the runs' own
    # (fresh copies made by the caller), so no run reads another's numbers
    for r in range(z.shape[0]):
        articulated_loop(method, dynamics, gravity_torque,
                         forward_kinematics, jacobian, mech_p[r], joint_p[r], limits, coef[r],
                         n_sub,
                         period, law, ctrl_p[r], ctrl_s[r], env[r], meas[r], addresses,
                         planes[r], sens_p[r],
                         sens_s[r], ft_p[r], ft_s[r], hand_p[r], hand_ticks[r], tau_grid[r],
                         ramp_time[r],
                         delay[r],
                         held_start[r], z[r], noise[r], log_joint[r], log_task[r],
                         log_out[r], step, kinematics, fused)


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
    ``8 (12 n + 5 task + outputs)`` bytes a tick a run: batch in chunks."""
    check_batch(runs)
    setups = [articulated_setup(run.device, run.law, run.hand, duration, period, substeps,
                                run.initial_joint_angles, run.held_start, method,
                                run.force_ramp_time, run.seed) for run in runs]
    return [result_from_logs(s, logs) for s, logs in zip(setups, run_setups(setups),
                                                          strict=True)]


def run_setups(setups: Sequence) -> list[ArticulatedLogs]:
    """The runs of ``setups`` (:class:`.articulated_setup.ArticulatedSetup`, one mechanism,
    law kernel and sizes) in one compiled call: each run's logs, in order, each what its
    own ``setup.run()`` writes. The n-joint batch and the 1-DoF batch on the n-joint tick
    (:func:`hapticlab.engine.one_dof_route.simulate_batch_on_tick`) both run here."""
    first = setups[0]
    for r, s in enumerate(setups):
        if _shared(s) != _shared(first):
            raise ParameterError(f"simulate_articulated_batch: run {r} differs from run 0 in "
                                 "its mechanism's or law's sizes; a batch shares them")
    n, task, samples = first.device.dof, first.device.task_dim, first.samples
    law = first.law
    mech_p = _stack([s.mech_p for s in setups])
    ctrl_p = _stack([s.law.packed for s in setups])
    mech_p.setflags(write=False)
    ctrl_p.setflags(write=False)
    # a law's state may grow with its delay: pad to the longest
    states = [s.law_state for s in setups]
    ctrl_s = np.zeros((len(setups), max(s.size for s in states)))
    for r, s0 in enumerate(states):
        ctrl_s[r, :s0.size] = s0
    z = _stack([s.z0 for s in setups])  # fresh copies: the set-ups' z0 stay as made
    hand_ticks = _hand_ticks(setups)
    # the exact method's held torques on the longest grid (a held hand's one column
    # repeated, as its motion is); any other method reads none
    count = max(s.tau_grid.shape[1] for s in setups)
    tau_grids = _stack([np.broadcast_to(s.tau_grid, (n, count)) for s in setups])
    tau_grids.setflags(write=False)
    logs_joint = np.zeros((len(setups), samples) + _log_shape("joint", n))
    logs_task = np.zeros((len(setups), samples) + _log_shape("task", task))
    logs_out = np.zeros((len(setups), samples, law.output.size))
    # the first set-up's handles (articulated_setup.loop_functions): the runs share one
    # mechanism class and law kernel, and a handle's address is taken once, where a
    # dispatcher is converted at every call (~25 us apiece)
    dynamics, gravity, forward, jacobian, kernel, step, kinematics = first.functions
    _run_batch(
        first.method, dynamics, gravity, forward, jacobian, mech_p,
        _stack([s.joint_p for s in setups]), ap.coupled_limit_table(first.device),
        _stack([s.coef for s in setups]),
        first.substeps, first.period, kernel, ctrl_p, ctrl_s,
        _stack([s.law.environment_table for s in setups]),
        _stack([s.law.new_measurement() for s in setups]), first.addresses,
        _stack([s.planes for s in setups]),
        _stack([s.sens_p for s in setups]), _stack([initial_sensor_state(n) for _ in setups]),
        _stack([s.ft_p for s in setups]), _stack([initial_sensor_state(task) for _ in setups]),
        _stack([s.hand_p for s in setups]), hand_ticks, tau_grids,
        np.array([s.force_ramp_time for s in setups], dtype=np.float64),
        np.array([s.law.delay for s in setups], dtype=np.int64),
        np.array([s.held_start for s in setups], dtype=np.bool_), z,
        _stack([s.noise for s in setups]), logs_joint, logs_task, logs_out, step, kinematics,
        first.fused_kinematics)
    return [ArticulatedLogs(logs_joint[r], logs_task[r], logs_out[r], z[r])
            for r in range(len(setups))]


def _hand_ticks(setups) -> np.ndarray:
    """The runs' hand motions at the ticks stacked: where one moves, a hand that holds is
    repeated at every tick (and its held torque along the sub-step grid: the tick reads a
    longer grid with stride 1; the same number at every point, so its run is the single
    run's: the first-order hold's slope is an exact zero)."""
    count = max(s.hand_ticks.shape[0] for s in setups)
    return _stack([np.broadcast_to(s.hand_ticks, (count,) + s.hand_ticks.shape[1:])
                   for s in setups])


def _log_shape(which: str, width: int) -> tuple[int, int]:
    from .articulated_tick import JOINT_LOG_SIZE, TASK_LOG_SIZE

    return (JOINT_LOG_SIZE if which == "joint" else TASK_LOG_SIZE, width)
