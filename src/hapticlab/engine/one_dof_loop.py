"""The 1-DoF loop's run: :func:`hapticlab.engine.tick.run_loop`, set up, run and named.

This is how :func:`hapticlab.engine.simulate.simulate` ran every 1-DoF run before issue
20 put it on the n-joint tick (:mod:`.one_dof_route`): :func:`loop_inputs` checks a run
and builds what the loop reads (:func:`.setup.run_setup`, the hand's reference force at
every sub-step boundary, the noise, the logs), :func:`result_from_logs` names the logs'
signals, and :func:`simulate_one_dof_loop` does all three. It is the loop the frozen
golden runs (tests/golden/, b215c8a) were made with. It stays, until it is deleted, for
the benches' 1-DoF baseline (bench/bench_engine.py, bench/bench_exact_n1.py) and as the
tests' independent implementation of the same sampled-data run; its batch is
:func:`hapticlab.engine.batch.simulate_batch_one_dof_loop`.

Its own module, apart from :mod:`.simulate`: the batch names its runs' logs here, and
:mod:`.simulate` imports the n-joint route, which imports the batch (no circle).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..controllers.base import Controller
from ..device.device import Device
from ..device.sensors import (
    MEASUREMENT_NAMES,
    MEASUREMENT_SIZE,
)
from ..environment import environment_forces
from ..operator import ForceOperator, HandOperator
from .result import SimulationResult
from .setup import RunSetup, hand_reference, run_setup
from .simulation import Simulation
from .tick import (
    D_CURRENT_LIMITED,
    D_DUTY,
    D_END_STOP,
    D_FRICTION,
    D_HAND_FORCE,
    D_SATURATED,
    D_VOLTAGE,
    D_WORK,
    DRIVE_LOG_SIZE,
    run_loop,
)

__all__ = ["LoopInputs", "loop_inputs", "result_from_logs", "simulate_one_dof_loop"]

_MEASURED_NAMES = {
    "position": "measured_position_m", "velocity": "measured_velocity_m_per_s",
    "current": "measured_current_A", "force": "measured_force_N",
}


@dataclass(frozen=True)
class LoopInputs:
    """Everything :func:`hapticlab.engine.tick.run_loop` takes for one run: the run's
    :class:`.setup.RunSetup`, the hand's reference force at every sub-step boundary, the
    sensors' noise and the logs (see :func:`loop_inputs`)."""

    setup: RunSetup
    f_ref: np.ndarray
    noise: np.ndarray
    log_state: np.ndarray
    log_meas: np.ndarray
    log_out: np.ndarray
    log_drive: np.ndarray

    @property
    def delay(self) -> int:
        return self.setup.delay

    def arguments(self) -> tuple:
        """``run_loop``'s arguments in its order, with fresh controller and sensor states
        (a benchmark may run the loop again on them: the logs are overwritten)."""
        s = self.setup
        c, plant = s.controller, s.plant
        ctrl_s, sens_s = s.fresh_states()
        return (c.kernel, c.packed, ctrl_s, c.environment_table, s.sens_p, sens_s,
                plant.plant_p, plant.phi, plant.g0, plant.g1, plant.gram, plant.n_sub,
                s.delay, s.z0, self.f_ref, self.noise,
                self.log_state, self.log_meas, self.log_out, self.log_drive)


def loop_inputs(device: Device, controller: Controller, operator: HandOperator | ForceOperator,
                sim: Simulation) -> LoopInputs:
    """Check a run and build its :class:`LoopInputs`: its set-up (:func:`.setup.run_setup`:
    the plant's discretization, the port-work matrix, the sensors), the hand's reference
    force at every sub-step boundary, the noise and the logs."""
    setup = run_setup(device, controller, operator, sim)
    n_ticks, n_sub = setup.n_ticks, setup.plant.n_sub
    f_ref = hand_reference(operator, n_ticks, n_sub, controller.period, sim.locked)
    noise = (np.random.default_rng(sim.seed).standard_normal((n_ticks, 2)) if setup.noisy
             else np.zeros((n_ticks, 2)))
    log_state, log_meas, log_out, log_drive = _logs(
        n_ticks, (3, MEASUREMENT_SIZE, controller.output_size, DRIVE_LOG_SIZE))
    return LoopInputs(setup, f_ref, noise, log_state=log_state, log_meas=log_meas,
                      log_out=log_out, log_drive=log_drive)


def _logs(n_ticks: int, widths: tuple[int, ...]) -> list[np.ndarray]:
    """Zeroed C-contiguous logs of ``n_ticks`` rows, carved out of one buffer.

    Why one buffer: the loop touches every page of its logs for the first time, and
    for a minute of the thesis device those are 12 MB. numpy asks Linux for huge pages
    for an allocation of 4 MB or more, and the logs apart are mostly under that (3.8,
    2.4, 1.4 MB): their 3,000 page faults cost 3 ms of a 24 ms run (this machine); one
    buffer takes six huge pages."""
    buffer = np.zeros(n_ticks * sum(widths))
    out, start = [], 0
    for w in widths:
        out.append(buffer[start:start + n_ticks * w].reshape(n_ticks, w))
        start += n_ticks * w
    return out


def simulate_one_dof_loop(device: Device, controller: Controller,
                          operator: HandOperator | ForceOperator,
                          simulation: Simulation | None = None) -> SimulationResult:
    """:func:`hapticlab.engine.simulate.simulate`'s run on the 1-DoF loop
    (:func:`hapticlab.engine.tick.run_loop`, set up by :func:`loop_inputs`), as it ran
    before it was put on the n-joint tick: the same signals, meta without ``engine``
    (the module's docstring)."""
    sim = simulation or Simulation()
    inputs = loop_inputs(device, controller, operator, sim)
    z_end = run_loop(*inputs.arguments())
    logs = (inputs.log_state, inputs.log_meas, inputs.log_out, inputs.log_drive)
    return result_from_logs(device, controller, operator, sim, logs, inputs.setup.delay, z_end)


def result_from_logs(device: Device, controller: Controller,
                     operator: HandOperator | ForceOperator, sim: Simulation,
                     logs: tuple[np.ndarray, ...], delay: int,
                     z_end: np.ndarray) -> SimulationResult:
    """The :class:`SimulationResult` of one run from :func:`run_loop`'s four logs
    ``(state, measurements, controller outputs, drive)`` and its final state: the one
    place the 1-DoF loop's signals are named, for :func:`simulate_one_dof_loop` and for its
    batch that keeps its runs' logs (:func:`hapticlab.engine.batch.simulate_batch_one_dof_loop`
    with ``keep="results"``).
    ``actuator_work_J`` is included when ``sim.port_work``."""
    period, n_sub = controller.period, sim.substeps
    log_state, log_meas, log_out, log_drive = logs
    n_ticks = log_state.shape[0]

    time = np.arange(n_ticks) * period
    duty = log_drive[:, D_DUTY]
    x, v = log_state[:, 0], log_state[:, 1]
    table = controller.environment_table
    env_force = environment_forces(table, x, v)
    signals = {
        "time_s": time,
        "position_m": x,
        "velocity_m_per_s": v,
        "current_A": log_state[:, 2],
        "hand_position_m": operator.hand_position_on_grid(n_ticks, period) if not sim.locked
        else np.full(n_ticks, np.nan),
        "hand_force_N": log_drive[:, D_HAND_FORCE],
        "environment_force_N": env_force,
        "friction_force_N": log_drive[:, D_FRICTION],
        # the duty held over [t_k, t_k+1): the controller's command after the start ramp
        # and the computation delay, as sent; it may lie beyond +-1
        "duty_commanded": duty,
        # what the bridge makes of it: clipped to [-1, 1] (amplifier.duty_to_voltage);
        # the current limit may lower the voltage further (voltage_V is what was applied)
        "duty_applied": np.clip(duty, -1.0, 1.0),
        "voltage_V": log_drive[:, D_VOLTAGE],
        "saturated": log_drive[:, D_SATURATED],
        "current_limited": log_drive[:, D_CURRENT_LIMITED],
        "at_end_stop": log_drive[:, D_END_STOP],
    }
    if sim.port_work:
        # the work the motor's force k_t i / P has done on the TCP up to t_k (J), exact
        # for the integrated trajectory: see engine/tick.py and engine/port_work.py
        signals["actuator_work_J"] = log_drive[:, D_WORK]
    for col, name in enumerate(MEASUREMENT_NAMES):
        if name in _MEASURED_NAMES:
            signals[_MEASURED_NAMES[name]] = log_meas[:, col]
    signals["controller.duty_command"] = log_out[:, 0]
    for col, name in enumerate(controller.internal_signals, start=1):
        signals[f"controller.{name}"] = log_out[:, col]
    meta = {
        "device": device.name, "architecture": controller.name, "period_s": period,
        "duration_s": n_ticks * period, "samples": n_ticks, "substeps": n_sub,
        "delay_samples": delay, "seed": sim.seed, "operator": operator.kind,
        "locked": sim.locked,
    }
    context = {
        "device": device, "controller": controller, "operator": operator,
        "environment": controller.environment, "final_state": z_end,
        "walls": tuple(o.position for o in controller.environment.objects),
    }
    return SimulationResult(signals=signals, meta=meta, context=context)
