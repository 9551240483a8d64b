"""Golden fixture of the split scheme on a 3-joint mechanism whose mass matrix couples
every joint (the Novint Falcon's delta), by the general-n split period.

Provenance: ``split_falcon.npz`` beside this file was written by this script on commit
336672b of hapticlab (``PYTHONPATH=src python tests/golden/make_split_falcon_golden.py``)
with ``articulated_plant._split_period``, the general-n code (``n`` read from the state;
unchanged since d836d41), called period by period as ``articulated_plant._period`` calls
the split scheme (the duty's voltages, the drive zeroed, the held-period test first). Since
336672b the step's 3-joint branch calls ``_split_period_3`` instead (the same arithmetic
written out in locals); tests/test_split_period_3.py runs the step on the same inputs and
compares to the bit. The PHANToM's fixture (split_phantom.npz) cannot see the coupling
terms between its joint 0 and joints 1, 2: its mass matrix has ``M_01 = M_02 = 0``; the
Falcon's has none zero. A refactoring regression, not an oracle of the physics.

What is recorded: the plant alone from ``home_q`` at rest, 10 sub-steps of 1 ms, 300
periods, the state log (301, 3, 3: the state at each ``t_k``, then the last) and the drive
log (300, 6, 3) (``articulated_plant.STATE_ROWS``, ``DRIVE_ROWS``) of three runs:

* ``state``, ``drive``: the preset under ``duty()``, every joint sliding;
* ``low_state``, ``low_drive``: the same under ``low_duty()``, joint 2 into its lower
  stop;
* ``stick_state``, ``stick_drive``: the preset with 20 times its dry friction
  (``sticking_joints``) under ``stick_duty()``, a 30 ms push, then none: the joints stop
  and stick within the split periods (its all-stuck trial, whose factor of ``G`` couples
  every joint), then rest (the held period).
"""

from __future__ import annotations

from pathlib import Path

import numba as nb
import numpy as np

from hapticlab import get_preset
from hapticlab.device.amplifier import duty_to_voltage
from hapticlab.engine import articulated_plant as ap
from hapticlab.mechanism.base import dynamics_kernel

HERE = Path(__file__).resolve().parent
TICKS = 300
N_SUB = 10
PERIOD_S = 1e-3


def duty(ticks=TICKS, period=PERIOD_S):
    """Joint 0 past the supply for 30 ms (saturated, at the current limit, into its upper
    stop), then a small pull back; a square wave at 5% of the supply on joint 1 and a sine
    at 3% on joint 2 (sliding with dry friction, every joint coupled to the others)."""
    t = np.arange(ticks) * period
    return np.ascontiguousarray(np.stack(
        [np.where(t < 0.03, 1.5, -0.05), 0.05 * np.sign(np.sin(2 * np.pi * 20.0 * t)),
         0.03 * np.sin(2 * np.pi * 7.0 * t)], axis=1))


def low_duty(ticks=TICKS, period=PERIOD_S):
    """:func:`duty`, joint 2's pulled down from 150 ms on (10% of the supply): into its
    lower stop."""
    d = duty(ticks, period)
    d[np.arange(ticks) * period >= 0.15, 2] = -0.1
    return d


def stick_duty(ticks=TICKS, period=PERIOD_S):
    """A 30 ms push on every joint, then no duty."""
    t = np.arange(ticks) * period
    push = t < 0.03
    return np.ascontiguousarray(np.stack(
        [np.where(push, 0.05, 0.0), np.where(push, -0.03, 0.0), np.where(push, 0.02, 0.0)],
        axis=1))


def sticking_joints(device):
    """The device's joint table with 20 times its Coulomb and static friction: enough to
    hold the arms against gravity."""
    joints = ap.device_joint_table(device)
    joints[:, ap.J_COULOMB] *= 20.0
    joints[:, ap.J_STATIC] *= 20.0
    return joints


def start_state(device):
    z = np.zeros((3, 3))
    z[ap.Z_Q] = device.mechanism.home_q
    return z


@nb.njit
def _general_periods(kernels, p, joints, limits, n_sub, period, z, duty, tau, zlog, dlog):
    n = z.shape[1]
    coef = np.empty((n, len(ap.COEF_FIELDS)))
    ap.electrical_coefficients(joints, period / n_sub, coef)
    M = np.empty((n, n))
    work = np.zeros((ap.WORK_SIZE + n, n))
    drive = np.zeros((len(ap.DRIVE_ROWS), n))
    for k in range(duty.shape[0]):
        for r in range(3):
            for j in range(n):
                zlog[k, r, j] = z[r, j]
        for j in range(n):
            for r in range(drive.shape[0]):
                drive[r, j] = 0.0
            volts, saturated = duty_to_voltage(duty[k, j], joints[j, ap.J_SUPPLY])
            work[ap.W_U0, j] = volts
            drive[ap.D_SATURATED, j] = 1.0 if saturated else 0.0
        if not ap._held_period(kernels, p, joints, limits, coef, n_sub, period, z, tau[k], M,
                               work, drive, work[ap.W_QS], work[ap.W_VS], work[ap.W_C],
                               work[ap.W_G], n):
            ap._split_period(kernels, p, joints, limits, coef, n_sub, period, z, tau[k], M,
                             work, drive, work[ap.W_QS], work[ap.W_VS], work[ap.W_C],
                             work[ap.W_G], work[ap.WORK_SIZE:ap.WORK_SIZE + n])
        for r in range(drive.shape[0]):
            for j in range(n):
                dlog[k, r, j] = drive[r, j]
    for r in range(3):
        for j in range(n):
            zlog[duty.shape[0], r, j] = z[r, j]


def periods(device, joints, duty):
    """The general code's periods from ``home_q`` at rest: the state log, the drive log."""
    mech = device.mechanism
    zlog = np.zeros((duty.shape[0] + 1, 3, 3))
    dlog = np.zeros((duty.shape[0], len(ap.DRIVE_ROWS), 3))
    _general_periods((dynamics_kernel(mech),), mech.parameters(), joints,
                     ap.coupled_limit_table(device), N_SUB, PERIOD_S, start_state(device), duty,
                     np.zeros_like(duty), zlog, dlog)
    return zlog, dlog


def record() -> dict[str, np.ndarray]:
    device = get_preset("novint-falcon")
    out = {}
    out["state"], out["drive"] = periods(device, ap.device_joint_table(device), duty())
    out["low_state"], out["low_drive"] = periods(device, ap.device_joint_table(device),
                                                 low_duty())
    out["stick_state"], out["stick_drive"] = periods(device, sticking_joints(device),
                                                     stick_duty())
    return out


if __name__ == "__main__":
    np.savez_compressed(HERE / "split_falcon.npz", **record())
