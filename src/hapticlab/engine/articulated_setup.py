"""The n-joint run set-up, made once: what :func:`.articulated_tick.articulated_loop`
reads (the n-joint form of :mod:`.setup`).

:func:`articulated_setup` checks the run (the law made for this device and period, the
initial angles, the hand's axes, the integrator) and builds the mechanism's kernels and
parameters, the joint table and its electrical coefficients for the sub-step, the
joint and F/T sensor rows (:mod:`hapticlab.device.joint_sensors`), the hand's rows and
its motion's table (:func:`hand_tables`: held, one column; moving, on the sub-step
grid), the noise draws (seeded; only when a sensor is noisy), the tick count and the logs.
:meth:`ArticulatedSetup.run` runs the loop on fresh copies of every state (the plant's,
the sensors', the law's), so one set-up can be run again with the same result. Nothing
here runs per tick.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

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
from .articulated_tick import (
    HAND_MOTION,
    HAND_ROWS,
    JOINT_LOG_SIZE,
    TASK_LOG_SIZE,
    articulated_loop,
)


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
    hand_grid: np.ndarray
    force_ramp_time: float
    held_start: bool
    z0: np.ndarray
    noise: np.ndarray

    def run(self) -> ArticulatedLogs:
        """Run the compiled loop once from the initial state."""
        n, task = self.device.dof, self.device.task_dim
        kernels = self.device.mechanism.kernels
        law = self.law
        z = self.z0.copy()
        logs = ArticulatedLogs(np.zeros((self.samples, JOINT_LOG_SIZE, n)),
                               np.zeros((self.samples, TASK_LOG_SIZE, task)),
                               np.zeros((self.samples, law.output.size)), z)
        articulated_loop(
            self.method, dynamics_kernel(self.device.mechanism), kernels.gravity_torque,
            kernels.forward_kinematics, kernels.jacobian, self.mech_p, self.joint_p,
            ap.coupled_limit_table(self.device), self.coef, self.substeps, self.period,
            law.kernel, law.packed,
            np.ascontiguousarray(law.initial_state(), dtype=np.float64),
            law.environment_table, law.new_measurement(), self.sens_p,
            initial_sensor_state(n), self.ft_p, initial_sensor_state(task), self.hand_p,
            self.hand_grid, self.force_ramp_time, law.delay, self.held_start, z, self.noise,
            logs.joint, logs.task, logs.out)
        return logs


def hand_tables(hand, task: int, samples: int, substeps: int, period: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """The hand's :data:`.articulated_tick.HAND_ROWS` (its ``K`` and ``B``, task columns)
    and its motion's :data:`.articulated_tick.HAND_MOTION` table (rows, task, grid): one
    column for a hand that holds (the tick reads it with stride 0), else ``force``,
    ``anchor`` and ``anchor'`` at every sub-step boundary ``t = g T / n_sub``, ``g = 0 ..
    samples n_sub``, the 1-DoF engine's grid for its hand's ``F_ref``
    (:func:`hapticlab.engine.setup.hand_reference`). Zeros: hand off. A motion that is
    not finite is refused, naming the field."""
    rows, motion = HAND_ROWS.sized(), HAND_MOTION.sized()
    table = np.zeros((rows.size, task))
    if hand is None:
        return table, np.zeros((motion.size, task, 1))
    table[rows.offset("stiffness_N_per_m")] = hand.stiffness
    table[rows.offset("damping_N_s_per_m")] = hand.damping
    count = samples * substeps + 1 if hand.moving else 1
    force, anchor, rate = hand.reference_on_grid(count, period / substeps)
    grid = np.zeros((motion.size, task, count))
    for name, value in (("force_N", force), ("anchor_m", anchor),
                        ("anchor_velocity_m_per_s", rate)):
        if not np.all(np.isfinite(value)):
            field = "force" if name == "force_N" else "anchor"
            raise ParameterError(f"operator.{field}: the hand's motion is not finite over the "
                                 "run")
        grid[motion.offset(name)] = value
    return table, grid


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
                      seed: int = 0) -> ArticulatedSetup:
    """The set-up of one n-joint run (arguments: :func:`.articulated_run.simulate_articulated`).

    ``method`` None: ``exact`` for a linear, decoupled mechanism (the slider of a 1-DoF
    device, :func:`.articulated_exact.resolve_method`), ``rk4`` otherwise; ``exact`` named
    where it does not apply is refused. The coefficient table is made wide enough for
    every method (:data:`.articulated_plant.COEF_SIZE`); the exact method's joint models
    are written into it here, without the port work (the tick does not log it)."""
    n, task = device.dof, device.task_dim
    q0 = check_run(device, law, hand, period, initial_joint_angles)
    substeps = int(check_number("simulation.substeps", substeps, {"ge": 1, "integer": True}))
    samples = tick_count(duration, period, substeps)
    name = resolve_method(device, hand, method, q0)
    code = ap.METHODS[name]
    ramp = float(check_number("simulation.force_ramp_time", force_ramp_time,
                              {"ge": 0.0, "unit": "s"}))
    seed = int(check_number("simulation.seed", seed, {"ge": 0, "integer": True}))
    joint_p = ap.device_joint_table(device)
    coef = np.zeros((n, ap.COEF_SIZE))
    ap.electrical_coefficients(joint_p, period / substeps, coef)
    if code == ap.METHOD_EXACT:
        exact_coefficients(device, hand, period, substeps, coef, q0)
    z0 = np.zeros((3, n))
    z0[ap.Z_Q] = q0
    noise = (np.random.default_rng(seed).standard_normal((samples, n + task))
             if draws_noise(device) else np.zeros((samples, n + task)))
    hand_p, hand_grid = hand_tables(hand, task, samples, substeps, float(period))
    return ArticulatedSetup(
        device, law, hand, samples, float(period), substeps, code,
        device.mechanism.parameters(), joint_p, coef, joint_sensor_parameters(device, period),
        force_sensor_parameters(device, period), hand_p, hand_grid, ramp,
        bool(held_start), z0, noise)
