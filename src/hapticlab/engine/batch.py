"""Many runs at once: one compiled call for a batch of 1-DoF runs.

Parameter sweeps (Z-width maps, stability bisections, Monte Carlo over
device tolerances) run the same architecture on many (device, controller)
pairs under one operator. :func:`simulate_batch` checks every run
(:func:`check_batch`), sets each up as :func:`hapticlab.engine.simulate.simulate`
does and runs them all on the n-joint tick at n = 1 in one compiled call
(:func:`hapticlab.engine.one_dof_route.simulate_batch_on_tick`), so a batch run and a
single run agree exactly. It keeps per run only what sweeps read: the TCP position at
every tick and the share of ticks at an actuator limit, not the full logs (10,000 runs
of 2 s would need gigabytes).

The 1-DoF loop's batch (:func:`simulate_batch_one_dof_loop`: the runs stacked along a
leading axis, a numba ``prange`` loop whose iterations are the single-run loop of
:mod:`.tick`) is kept until the 1-DoF loop is deleted: the benches time it, and tests
compare the tick's batch with it as an independent implementation.

The engine of record for a cluster is the same function over chunks of the
batch axis, one chunk per worker (Dask's ``map_blocks`` or ``delayed``): a
chunk is self-contained arrays in and arrays out.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import types

from ..controllers.base import KERNEL_TYPE, Controller
from ..device.sensors import MEASUREMENT_SIZE, SENSOR_STATE_SIZE
from ..operator import ForceOperator, HandOperator

# the batch's result and checks, in a module of their own (the n-joint route imports
# them: engine/batch_result.py's docstring); importable from here as before
from .batch_result import BatchResult, check_batch
from .one_dof_loop import result_from_logs
from .setup import hand_reference, run_setup
from .simulation import Simulation
from .tick import D_CURRENT_LIMITED, D_SATURATED, DRIVE_LOG_SIZE, run_loop

_M2 = types.float64[:, ::1]
_M3 = types.float64[:, :, ::1]
# an explicit signature, so that numba's disk cache keys on the law's type rather
# than its identity (see hapticlab.controllers.base)
_BATCH_SIGNATURE = types.void(
    KERNEL_TYPE, types.Array(types.float64, 2, "C", readonly=True), _M2, _M3, _M2, _M2, _M3,
    _M3, _M3, types.int64, types.int64[::1], _M2, types.float64[::1], types.int64, _M2,
    types.float64[::1])


@nb.njit(_BATCH_SIGNATURE, parallel=True, cache=True)
def _run_batch(kernel, ctrl_p, ctrl_s, env, sens_p, plant_p, phi, g0, g1, n_sub, delays, z0,
               f_ref, n_out, positions, saturated):
    n_runs, n_ticks = positions.shape
    for r in nb.prange(n_runs):
        log_state = np.zeros((n_ticks, 3))
        log_meas = np.zeros((n_ticks, MEASUREMENT_SIZE))
        log_out = np.zeros((n_ticks, n_out))
        log_drive = np.zeros((n_ticks, DRIVE_LOG_SIZE))
        noise = np.zeros((n_ticks, 2))
        no_work = np.zeros((1, 1))  # sweeps read positions only: skip the port's work
        run_loop(kernel, ctrl_p[r], ctrl_s[r].copy(), env[r], sens_p[r],
                 np.zeros(SENSOR_STATE_SIZE), plant_p[r], phi[r], g0[r], g1[r], no_work, n_sub,
                 delays[r], z0[r], f_ref, noise, log_state, log_meas, log_out, log_drive)
        at_limit = 0.0
        for k in range(n_ticks):
            positions[r, k] = log_state[k, 0]
            if log_drive[k, D_SATURATED] > 0.0 or log_drive[k, D_CURRENT_LIMITED] > 0.0:
                at_limit += 1.0
        saturated[r] = at_limit / n_ticks


_LOGS_SIGNATURE = types.void(
    KERNEL_TYPE, types.Array(types.float64, 2, "C", readonly=True), _M2, _M3, _M2, _M2, _M3,
    _M3, _M3, _M3, types.int64, types.int64[::1], _M2, types.float64[::1], _M3, _M3, _M3, _M3,
    _M2)


@nb.njit(_LOGS_SIGNATURE, parallel=True, cache=True)
def _run_batch_logs(kernel, ctrl_p, ctrl_s, env, sens_p, plant_p, phi, g0, g1, gram, n_sub,
                    delays, z0, f_ref, log_state, log_meas, log_out, log_drive, z_end):
    # every run's full logs, as simulate() keeps them (noise off)
    n_runs, n_ticks = log_state.shape[0], log_state.shape[1]
    for r in nb.prange(n_runs):
        noise = np.zeros((n_ticks, 2))
        z = run_loop(kernel, ctrl_p[r], ctrl_s[r].copy(), env[r], sens_p[r],
                     np.zeros(SENSOR_STATE_SIZE), plant_p[r], phi[r], g0[r], g1[r], gram[r],
                     n_sub, delays[r], z0[r], f_ref, noise, log_state[r], log_meas[r],
                     log_out[r], log_drive[r])
        for i in range(3):
            z_end[r, i] = z[i]


def simulate_batch(controllers: list[Controller], operator: HandOperator | ForceOperator,
                   simulation: Simulation, initial_positions=None,
                   keep: str = "positions") -> BatchResult:
    """Run each controller on its own device under one operator and one simulation, on
    the n-joint tick at n = 1 (:func:`hapticlab.engine.one_dof_route.simulate_batch_on_tick`).

    Every controller must be of one architecture (one kernel, one packed size)
    and one period; the devices may differ. ``initial_positions`` (m), one per
    run, overrides ``simulation.initial_position``. Sensor noise is off.

    ``keep="positions"`` (the default) keeps per run the positions and the saturated
    share only; ``keep="results"`` keeps every run's full logs as well and returns
    them as ``results``, one :class:`SimulationResult` per run with the signals of
    :func:`hapticlab.engine.simulate.simulate` (``actuator_work_J`` when
    ``simulation.port_work``), equal to a ``simulate()`` of the same run with the
    sensors' noise off: the same tick on the same set-up. Its memory is the runs'
    whole logs, about ``8 (13 + 5 + 1 + internal signals)`` bytes a tick a run (the
    tick's joint and task logs, :data:`hapticlab.engine.articulated_tick.JOINT_LOG` and
    ``TASK_LOG`` at n = 1, and the law's output): batch in chunks.
    """
    # imported here: one_dof_route imports this module (BatchResult, check_batch)
    from .one_dof_route import simulate_batch_on_tick

    return simulate_batch_on_tick(controllers, operator, simulation, initial_positions, keep)


def simulate_batch_one_dof_loop(controllers: list[Controller],
                                operator: HandOperator | ForceOperator,
                                simulation: Simulation, initial_positions=None,
                                keep: str = "positions") -> BatchResult:
    """:func:`simulate_batch`'s runs on the 1-DoF loop (the module's docstring), as
    :func:`simulate_batch` ran them before it was put on the n-joint tick: the same
    arguments and :class:`BatchResult`, with ``keep="results"`` each run's result as
    :func:`hapticlab.engine.one_dof_loop.simulate_one_dof_loop` names it. Its memory with
    ``keep="results"``: about ``8 (3 + 5 + outputs + 8)`` bytes a tick a run.
    """
    x0 = check_batch(controllers, simulation, initial_positions, keep)
    first = controllers[0]
    period, sim = first.period, simulation
    n_runs = len(controllers)
    # the port's work is integrated only for whole runs that ask for it
    work = keep == "results" and sim.port_work
    # every run's set-up (.setup.run_setup), the plant's model made once per device
    plants: dict[int, object] = {}
    setups = []
    for r, c in enumerate(controllers):
        plant = plants.get(id(c.device))
        s = run_setup(c.device, c, operator, sim, initial_position=x0[r], plant=plant,
                      port_work=work)
        plants[id(c.device)] = s.plant
        setups.append(s)
    n_ticks = setups[0].n_ticks
    # as simulate(): a locked device feels no hand and starts at 0
    f_ref = hand_reference(operator, n_ticks, sim.substeps, period, sim.locked)

    ctrl_p = np.stack([c.packed for c in controllers])
    ctrl_p.setflags(write=False)
    delays = np.array([s.delay for s in setups], dtype=np.int64)
    # a law's state may grow with its delay (the passivity observer's force ring):
    # pad to the longest, the kernel reads only its own part
    states = [c.initial_state() for c in controllers]
    ctrl_s = np.zeros((n_runs, max(s.size for s in states)))
    for r, s0 in enumerate(states):
        ctrl_s[r, :s0.size] = s0
    env = np.ascontiguousarray(np.stack([c.environment_table for c in controllers]))
    sens_p = np.stack([s.sens_p for s in setups])
    plant_p = np.stack([s.plant.plant_p for s in setups])
    phi = np.stack([s.plant.phi for s in setups])
    g0 = np.stack([s.plant.g0 for s in setups])
    g1 = np.stack([s.plant.g1 for s in setups])
    gram = np.stack([s.plant.gram for s in setups])
    z0 = np.stack([s.z0 for s in setups])
    if keep == "results":
        return _with_results(controllers, operator, sim, ctrl_p, ctrl_s, env, sens_p, plant_p,
                             phi, g0, g1, gram, delays, z0, f_ref, n_ticks)
    positions = np.zeros((n_runs, n_ticks))
    saturated = np.zeros(n_runs)
    _run_batch(first.kernel, ctrl_p, ctrl_s, env, sens_p, plant_p, phi, g0, g1, sim.substeps,
               delays, z0, f_ref, first.output_size, positions, saturated)
    return BatchResult(np.arange(n_ticks) * period, positions, saturated)


def _with_results(controllers, operator, sim, ctrl_p, ctrl_s, env, sens_p, plant_p, phi, g0,
                  g1, gram, delays, z0, f_ref, n_ticks) -> BatchResult:
    """``keep="results"``: run with full logs, then name each run's signals as
    :func:`hapticlab.engine.one_dof_loop.simulate_one_dof_loop` does (:func:`result_from_logs`)."""
    n_runs, first = len(controllers), controllers[0]
    logs = [np.zeros((n_runs, n_ticks, w))
            for w in (3, MEASUREMENT_SIZE, first.output_size, DRIVE_LOG_SIZE)]
    z_end = np.zeros((n_runs, 3))
    _run_batch_logs(first.kernel, ctrl_p, ctrl_s, env, sens_p, plant_p, phi, g0, g1, gram,
                    sim.substeps, delays, z0, f_ref, *logs, z_end)
    results = [result_from_logs(c.device, c, operator, sim, tuple(log[r] for log in logs),
                                int(delays[r]), z_end[r]) for r, c in enumerate(controllers)]
    drive = logs[3]
    saturated = np.mean((drive[:, :, D_SATURATED] > 0.0) | (drive[:, :, D_CURRENT_LIMITED] > 0.0),
                        axis=1)
    return BatchResult(np.arange(n_ticks) * first.period, np.ascontiguousarray(logs[0][:, :, 0]),
                       saturated, results)
