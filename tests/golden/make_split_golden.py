"""Golden fixture of the split scheme's moving periods, before the 3-joint specialised
period (issue 20, tranche 8).

Provenance: ``split_phantom.npz`` beside this file was written by this script on commit
9c9fed8 of hapticlab (``PYTHONPATH=src python tests/golden/make_split_golden.py``),
whose split scheme was itself checked against DOP853 (the free swing, the driven PHANToM)
and against today's exact 1-DoF plant (tests/test_articulated_plant.py,
tests/test_as_articulated.py). It is not an oracle of the physics: tests/test_split_fixed_n.py
is a *refactoring regression*, which says that the plant compiled with the number of
joints fixed (:mod:`hapticlab.engine.articulated_plant`, ``_specialised``) gives the
periods the general-n code gave, to the bit.

What is recorded, per period at full float64, for the PHANToM Premium 1.5 by the split
scheme (10 sub-steps of a 1 ms period):

* ``moving_*``: the whole closed-loop run of examples/phantom_plane.toml with the hand's
  anchor moving along x (``MOVING_ANCHOR``: a 10 mm, 1 Hz sine), 2 s: each joint's
  position, velocity, current, voltage and friction torque (keys ``moving_<signal>``,
  (ticks, 3));
* ``plane_*``: the same for the plane run as it is (at rest on most ticks: the held
  period);
* ``open_*``: the plant alone (``run_open_loop``) under duties that saturate, pass the
  current limit and drive joint 0 into its stop (``OPEN_DUTY``), 0.3 s: the state log
  (ticks + 1, 3, 3) and the drive log (ticks, 6, 3).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from hapticlab.engine import articulated_plant as ap
from hapticlab.mechanism.base import dynamics_kernel
from hapticlab.scenario import load_scenario
from hapticlab.signals import Sine

HERE = Path(__file__).resolve().parent
EXAMPLE = HERE.parent.parent / "examples" / "phantom_plane.toml"
SIGNALS = ("position_rad", "velocity_rad_per_s", "current_A", "voltage_V", "friction_N_m")
DURATION_S = 2.0
OPEN_TICKS = 300


def moving_scenario(duration=DURATION_S):
    """examples/phantom_plane.toml, split, its anchor's x a 10 mm 1 Hz sine about the
    TCP's start: the joints move on every tick but the sine's turns."""
    base = load_scenario(EXAMPLE)
    x0 = base.hand.anchor[0]
    hand = dataclasses.replace(
        base.hand, anchor=(Sine(amplitude=0.01, frequency=1.0, offset=x0),)
        + tuple(base.hand.anchor[1:]))
    return dataclasses.replace(base, hand=hand, duration=duration, method="split")


def plane_scenario(duration=DURATION_S):
    """examples/phantom_plane.toml as it is, split."""
    return dataclasses.replace(load_scenario(EXAMPLE), duration=duration, method="split")


def open_duty(ticks=OPEN_TICKS, period=1e-3):
    """Duties past the supply on joint 0 (saturated, into its upper stop), a square wave
    at half the supply on joint 1 (the current limit on its edges), a sine on joint 2."""
    t = np.arange(ticks) * period
    duty = np.stack([np.full(ticks, 1.5), 0.5 * np.sign(np.sin(2 * np.pi * 20.0 * t)),
                     0.2 * np.sin(2 * np.pi * 7.0 * t)], axis=1)
    return np.ascontiguousarray(duty)


def open_loop(device, duty, n_sub=10, period=1e-3, z0=None):
    """The split plant alone under ``duty``: the state log and the drive log."""
    mech = device.mechanism
    n = device.dof
    z = np.zeros((3, n)) if z0 is None else z0.copy()
    if z0 is None:
        z[ap.Z_Q] = [0.2, 0.3, 0.5]
    log = np.zeros((duty.shape[0] + 1, 3, n))
    drive = np.zeros((duty.shape[0], len(ap.DRIVE_ROWS), n))
    ap.run_open_loop(ap.METHOD_SPLIT, dynamics_kernel(mech), mech.parameters(),
                     ap.device_joint_table(device), ap.coupled_limit_table(device), n_sub,
                     period, z, duty, np.zeros_like(duty), log, drive)
    return log, drive


def record() -> dict[str, np.ndarray]:
    out = {}
    for name, scenario in (("moving", moving_scenario()), ("plane", plane_scenario())):
        result = scenario.run()
        for s in SIGNALS:
            out[f"{name}_{s}"] = np.stack([result[f"joint.{j}.{s}"] for j in range(3)],
                                          axis=1)
    log, drive = open_loop(plane_scenario().device, open_duty())
    out["open_state"], out["open_drive"] = log, drive
    return out


if __name__ == "__main__":
    np.savez_compressed(HERE / "split_phantom.npz", **record())
