"""Sensors: what the controller can know of the device.

A sensor has two halves, kept apart on purpose:

* the **transducer** (simulation only): true quantity -> raw reading, with
  the encoder's quantization, the force sensor's offset and seeded noise;
* the **signal conditioning** (runs on a live device too): raw readings ->
  the measurement vector a controller sees, with the velocity estimate and the
  thesis's first-order filters. A live runtime feeds its hardware's raw
  readings through the same :func:`condition` kernel.

Measurement vector (float64, indices below) that every controller reads:

=========  ===========================================================
index      meaning
=========  ===========================================================
TIME       sample time t_k (s)
POSITION   TCP position from the encoder (m)
VELOCITY   backward-difference velocity of POSITION, optionally low-passed (m/s)
CURRENT    filtered motor current (A)
FORCE      filtered force-sensor reading (N), hand on TCP, +x positive;
           NaN when the device has no force sensor
=========  ===========================================================

Discrete filters. The thesis's filters ``1/(s/w_c + 1)`` (``w_c = 37`` rad/s
for the current, 10 rad/s for the force) run at the sample rate as

.. math:: y_k = a\\,y_{k-1} + (1 - a)\\,u_k, \\qquad a = e^{-w_c T}

which is the continuous filter's exact response when its input is held at
``u_k`` over ``(t_{k-1}, t_k]``: unit DC gain and no added sample of delay.
Filter states start at zero (Simulink's default), and the velocity estimate
is zero at the first sample, which has no predecessor.

Encoder. An incremental encoder with ``N`` counts per motor revolution
reports ``floor(theta / (2 pi / N))`` counts from its index at ``x = 0``; the
position quantum at the TCP is ``dx = ratio * 2 pi / N``. (A position lying
exactly on a count edge may read one count low through round-off of
``x / dx``, as a real encoder's edge is equally arbitrary.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..params import Validated, param

TIME, POSITION, VELOCITY, CURRENT, FORCE = range(5)
MEASUREMENT_SIZE = 5
MEASUREMENT_NAMES = ("time", "position", "velocity", "current", "force")


@dataclass(frozen=True)
class Encoder(Validated):
    """Incremental encoder on the motor shaft."""

    counts_per_rev: float = param(
        "1", "encoder counts per motor revolution (after quadrature); 0 = ideal", ge=0.0,
        integer=True,
    )
    velocity_filter_cutoff: float = param(
        "rad/s", "low-pass cutoff on the backward-difference velocity; 0 = none", ge=0.0,
        default=0.0,
    )


@dataclass(frozen=True)
class CurrentSensor(Validated):
    """Shunt current sensor with the thesis's filter ``1/(s/37+1)``."""

    current_filter_cutoff: float = param("rad/s", "filter cutoff w_c; 0 = none", ge=0.0)
    current_noise: float = param("A", "standard deviation of white noise", ge=0.0, default=0.0)


@dataclass(frozen=True)
class ForceSensor(Validated):
    """Force sensor between handle and TCP with the thesis's filter ``1/(s/10+1)``."""

    force_filter_cutoff: float = param("rad/s", "filter cutoff w_c; 0 = none", ge=0.0)
    force_offset: float = param("N", "constant offset of the reading", default=0.0)
    force_noise: float = param("N", "standard deviation of white noise", ge=0.0, default=0.0)


# Layout of the packed sensor parameters and state (see pack_sensors).
_P_QUANTUM, _P_PERIOD, _P_A_VEL, _P_A_CUR, _P_A_FORCE = range(5)
_P_OFFSET, _P_NOISE_F, _P_NOISE_I, _P_HAS_FORCE = range(5, 9)
SENSOR_PARAM_SIZE = 9
_S_PREV_POS, _S_VEL, _S_CUR, _S_FORCE, _S_STARTED = range(5)
SENSOR_STATE_SIZE = 5
#: the conditioning state's previous position (m), which the live loop corrects when
#: readings were skipped (hapticlab.runtime.loop)
SENSOR_STATE_PREVIOUS_POSITION = _S_PREV_POS
SENSOR_STATE_STARTED = _S_STARTED


def filter_coefficient(cutoff: float, period: float) -> float:
    """``a = exp(-w_c T)`` of the discrete first-order filter; 0 when ``w_c = 0``."""
    return math.exp(-cutoff * period) if cutoff > 0.0 else 0.0


def pack_sensors(
    encoder: Encoder,
    current: CurrentSensor,
    force: ForceSensor | None,
    ratio: float,
    period: float,
) -> np.ndarray:
    """Flat float64 parameters of the sensor kernels for one sample period."""
    p = np.zeros(SENSOR_PARAM_SIZE)
    n = encoder.counts_per_rev
    p[_P_QUANTUM] = ratio * 2.0 * math.pi / n if n > 0 else 0.0
    p[_P_PERIOD] = period
    p[_P_A_VEL] = filter_coefficient(encoder.velocity_filter_cutoff, period)
    p[_P_A_CUR] = filter_coefficient(current.current_filter_cutoff, period)
    p[_P_NOISE_I] = current.current_noise
    if force is not None:
        p[_P_A_FORCE] = filter_coefficient(force.force_filter_cutoff, period)
        p[_P_OFFSET] = force.force_offset
        p[_P_NOISE_F] = force.force_noise
        p[_P_HAS_FORCE] = 1.0
    return p


@nb.njit(cache=True, inline="always")
def transduce(p, position, current, force, noise_current, noise_force, raw):
    """True values -> raw readings ``raw = [position, current, force]``.

    ``noise_*`` are standard normal draws for this sample (seeded by the
    caller, so runs repeat exactly).
    """
    q = p[_P_QUANTUM]
    raw[0] = math.floor(position / q) * q if q > 0.0 else position
    raw[1] = current + p[_P_NOISE_I] * noise_current
    if p[_P_HAS_FORCE] > 0.0:
        raw[2] = force + p[_P_OFFSET] + p[_P_NOISE_F] * noise_force
    else:
        raw[2] = np.nan


@nb.njit(cache=True, inline="always")
def condition(p, s, t, raw, meas):
    """Raw readings -> measurement vector; updates the conditioning state ``s``."""
    pos = raw[0]
    if s[_S_STARTED] > 0.0:
        velocity = (pos - s[_S_PREV_POS]) / p[_P_PERIOD]
        a = p[_P_A_VEL]
        s[_S_VEL] = a * s[_S_VEL] + (1.0 - a) * velocity
    else:
        s[_S_VEL] = 0.0
        s[_S_STARTED] = 1.0
    s[_S_PREV_POS] = pos
    a = p[_P_A_CUR]
    s[_S_CUR] = a * s[_S_CUR] + (1.0 - a) * raw[1]
    a = p[_P_A_FORCE]
    s[_S_FORCE] = a * s[_S_FORCE] + (1.0 - a) * raw[2]
    meas[TIME] = t
    meas[POSITION] = pos
    meas[VELOCITY] = s[_S_VEL]
    meas[CURRENT] = s[_S_CUR]
    meas[FORCE] = s[_S_FORCE]
