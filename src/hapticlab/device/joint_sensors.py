"""The sensors of an n-joint device, packed for the n-joint tick: one row per joint, one
row per axis of the F/T sensor, each a 1-DoF sensor's packed parameters.

The n-joint tick (:mod:`hapticlab.engine.articulated_tick`) senses joint by joint with
the 1-DoF sensor kernels :func:`.sensors.transduce` and :func:`.sensors.condition`, so
the encoder, the velocity estimate, the filters and the noise are written once for
every device. Each joint ``j`` has a row of :data:`.sensors.SENSOR_PARAMS` in **joint
units**: ``position_quantum_m`` holds the joint angle per count ``dq_j = 2 pi / (N_j
n_r,j)`` (rad; the motor-shaft encoder seen at the joint), the velocity filter is the
joint encoder's, the current filter and noise its current sensor's; its force entries
are off. The F/T sensor at the TCP is read the same way, one row per task axis ``a``,
whose force entries are the :class:`.sensors.ForceSensor`'s (the hand's force on the
TCP along ``a``, plus ``force_offset``, plus ``force_noise`` times a standard normal
draw, then the first-order filter ``1 / (s / w_c + 1)`` sampled as ``y_k = a y_(k-1) +
(1 - a) u_k``, ``a = exp(-w_c T)``) and whose encoder and current entries are ideal and
unused. Departure: one ``force_offset`` and one ``force_noise`` for every axis (the
1-DoF sensor's fields; a real F/T sensor's differ per axis and couple the axes through
its calibration matrix, not modelled). A device without an F/T sensor reads NaN there.
"""

from __future__ import annotations

import numpy as np

from .sensors import (
    SENSOR_PARAMS,
    SENSOR_STATE_SIZE,
    CurrentSensor,
    Encoder,
    pack_sensors,
)

_SP = SENSOR_PARAMS.sized()
#: an ideal encoder and current path, for the F/T rows
_IDEAL_ENCODER = Encoder(counts_per_rev=0)
_IDEAL_CURRENT = CurrentSensor(current_filter_cutoff=0.0)


def joint_sensor_parameters(device, period: float) -> np.ndarray:
    """``(n, SENSOR_PARAMS size)``: each joint's sensors (the module's docstring)."""
    rows = []
    for drive in device.joints:
        row = pack_sensors(drive.encoder, drive.current_sensor, None, 1.0, period)
        _SP.write(row, position_quantum_m=drive.position_quantum)
        rows.append(row)
    return np.ascontiguousarray(np.array(rows).reshape(device.dof, _SP.size))


def force_sensor_parameters(device, period: float) -> np.ndarray:
    """``(task, SENSOR_PARAMS size)``: the F/T sensor's rows, one per task axis (the
    module's docstring); ``has_force_sensor = 0`` in each without one."""
    row = pack_sensors(_IDEAL_ENCODER, _IDEAL_CURRENT, device.force_sensor, 1.0, period)
    return np.ascontiguousarray(np.tile(row, (device.task_dim, 1)))


def initial_sensor_state(rows: int) -> np.ndarray:
    """A fresh conditioning state for ``rows`` sensor rows (zero: filters at rest)."""
    return np.zeros((rows, SENSOR_STATE_SIZE))


def draws_noise(device) -> bool:
    """Whether a run must draw the sensors' noise (a current or force noise above 0)."""
    return any(j.current_sensor.current_noise > 0 for j in device.joints) or (
        device.force_sensor is not None and device.force_sensor.force_noise > 0)
