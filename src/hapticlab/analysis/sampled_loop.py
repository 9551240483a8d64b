"""The poles of the sampled loop the engine runs, linearized at an operating point.

The closed loop of a controller, its sensors and the device is, per tick, a map
``s_{k+1} = f(s_k, F)`` of the whole state ``s`` (plant position, velocity and
current; the controller's state; the sensor conditioning's state) under a
constant TCP force ``F``. This module evaluates that map with the engine's own
compiled loop (:func:`hapticlab.engine.kernel.run_loop`, one tick at a time), so
the model has everything the engine has: the sample period, the zero-order hold,
the current loop, the sensor filters, back-EMF and the virtual environment.
Its Jacobian ``A = df/ds`` by central differences, at an operating point in the
linear region, has eigenvalues ``z_i``: the loop is linearly stable when every
``|z_i| < 1``; ``s_i = ln(z_i) / T`` are the equivalent continuous poles (rad/s).

What is left out, and why: dry friction (the device's Coulomb and static levels
are set to zero for the model: a complementarity law has no derivative at rest)
and the encoder's quantization (an ideal encoder: a staircase has zero slope).
A law's own Coulomb compensation enters with its slope at rest. The result is
the loop's small-signal model at the operating point; the engine's own runs
(:mod:`.impedance_identification`) check what the model cannot, growth,
saturation and harmonic content.

The operating point is where a constant force ``F`` holds the TCP (pushed into
the wall, or at rest in free space): the loop is marched from
``initial_position_m`` under ``F`` for about a second, and the last state that
is in the linear region (no amplifier saturation, no current limit, in contact
with the wall when there is one, the central differences symmetric) is used.
The map is piecewise linear, so any state in the region gives the same
Jacobian.

States that a tick leaves exactly as they are (flags, the grip position of
user-contact compensation, an idle passivity observer) are constants, not
dynamics, and are dropped; an eigenvalue at ``z = 1`` (within ``1e-6``) is a
free integrator (the position in free space) and is neither unstable nor a
settling time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..device.sensors import MEASUREMENT_SIZE, SENSOR_STATE_SIZE, pack_sensors
from ..engine.discretize import first_order_hold
from ..engine.kernel import D_CURRENT_LIMITED, D_SATURATED, DRIVE_LOG_SIZE, run_loop
from ..engine.simulate import plant_parameters
from ..operator import ForceOperator

#: ``|z - 1|`` below this is a free integrator
INTEGRATOR_TOLERANCE = 1e-6
#: ``|z| > 1 +`` this is unstable (a growth rate of 1e-4 /s at 1 kHz)
UNSTABLE_TOLERANCE = 1e-7


@dataclass(frozen=True)
class LoopPoles:
    """Eigenvalues of the linearized one-tick map, and what they say.

    ``poles_z``: the discrete poles; ``poles_rad_per_s``: ``ln(z)/T`` (poles at
    ``z = 0`` left out); ``stable``: None when no linear model was found (then
    ``reason`` says why).
    """

    period_s: float
    poles_z: np.ndarray
    stable: bool | None
    reason: str = ""

    @property
    def poles_rad_per_s(self) -> np.ndarray:
        z = self.poles_z[np.abs(self.poles_z) > 1e-12].astype(complex)
        return np.log(z) / self.period_s

    def _dynamic(self) -> np.ndarray:
        s = self.poles_rad_per_s
        z = np.exp(s * self.period_s)
        return s[np.abs(z - 1.0) > INTEGRATOR_TOLERANCE]

    @property
    def unstable_poles_rad_per_s(self) -> np.ndarray:
        # every pole counts here, integrators included: one just outside the unit circle
        # within INTEGRATOR_TOLERANCE of 1 is a slow growth, not a free integrator
        s = self.poles_rad_per_s
        return s[s.real * self.period_s > np.log1p(UNSTABLE_TOLERANCE)]

    @property
    def max_pole_magnitude(self) -> float:
        return float(np.max(np.abs(self.poles_z))) if self.poles_z.size else 0.0

    @property
    def slowest_decay_rate_per_s(self) -> float | None:
        """``min(-Re s)`` over the stable poles that are not integrators (1/s)."""
        s = self._dynamic()
        s = s[s.real < 0.0]
        return float(np.min(-s.real)) if s.size else None

    def narrowest_resonance(self, low_Hz: float, high_Hz: float) -> complex | None:
        """The stable complex pole with its frequency ``|Im s|/2 pi`` in the band and the
        smallest decay rate, or None."""
        s = self._dynamic()
        f = np.abs(s.imag) / (2 * np.pi)
        s = s[(s.real < 0.0) & (f >= low_Hz) & (f <= high_Hz) & (np.abs(s.imag) > 0)]
        return complex(s[np.argmin(-s.real)]) if s.size else None


class _OneTick:
    """The engine's loop, one tick from a given full state, for a linear model."""

    def __init__(self, controller, substeps: int = 10) -> None:
        dev = controller.device.with_overrides(
            {"coulomb_friction": 0.0, "static_friction": 0.0, "counts_per_rev": 0})
        self.ctrl = controller
        self.n_sub = substeps
        A, B = dev.linear_model(0.0, 0.0)
        self.phi, self.g0, self.g1 = first_order_hold(A, B, controller.period / substeps)
        self.plant_p = plant_parameters(dev, ForceOperator(), False)
        self.sens_p = pack_sensors(dev.encoder, dev.current_sensor, dev.force_sensor,
                                   dev.ratio, controller.period)
        self.n_ctrl = controller.initial_state().size
        self.noise = np.zeros((1, 2))
        self.no_work = np.zeros((1, 1))  # the engine skips the port work with a 1 x 1 matrix

    def initial(self, position_m: float) -> np.ndarray:
        return np.concatenate([[position_m, 0.0, 0.0], self.ctrl.initial_state(),
                               np.zeros(SENSOR_STATE_SIZE)])

    def __call__(self, state: np.ndarray, force_N: float) -> tuple[np.ndarray, bool]:
        """The next state, and whether the tick stayed in the linear region."""
        c = self.ctrl
        z = np.ascontiguousarray(state[:3], dtype=float)
        cs = np.ascontiguousarray(state[3:3 + self.n_ctrl], dtype=float).copy()
        ss = np.ascontiguousarray(state[3 + self.n_ctrl:], dtype=float).copy()
        f = np.full(self.n_sub + 1, float(force_N))
        drive = np.zeros((1, DRIVE_LOG_SIZE))
        out = np.zeros((1, c.output_size))
        z1 = run_loop(c.kernel, c.packed, cs, c.environment_table, self.sens_p, ss,
                      self.plant_p, self.phi, self.g0, self.g1, self.no_work, self.n_sub, 0,
                      z, f,
                      self.noise, np.zeros((1, 3)), np.zeros((1, MEASUREMENT_SIZE)), out,
                      drive)
        linear = (drive[0, D_SATURATED] == 0.0 and drive[0, D_CURRENT_LIMITED] == 0.0
                  and abs(out[0, 0]) < 1.0)
        for w in c.environment.walls:
            linear = linear and w.side * (z[0] - w.position) > 0.0
        return np.concatenate([z1, cs, ss]), bool(linear)


def sampled_loop_poles(controller, force_N: float = 0.0, initial_position_m: float = 0.0,
                       march_s: float = 1.0) -> LoopPoles:
    """Poles of the sampled loop linearized where ``force_N`` holds the TCP (module
    docstring). ``stable`` is None, with a ``reason``, when no state of the march is in
    the linear region."""
    T = controller.period
    if getattr(controller, "delay", 0):
        return LoopPoles(T, np.zeros(0), None,
                         "the loop has a computation delay, whose buffer the one-tick model "
                         "does not carry")
    tick = _OneTick(controller)
    state = tick.initial(initial_position_m)
    good = None
    for _ in range(max(3, int(round(march_s / T)))):
        nxt, linear = tick(state, force_N)
        if not np.all(np.isfinite(nxt)) or abs(nxt[0]) > 1.0:
            break
        if linear:
            good = state
        state = nxt
    if good is None:
        return LoopPoles(T, np.zeros(0), None,
                         "no state of the loop under the constant force is in its linear "
                         "region (the actuator saturates, the current is limited or the TCP "
                         "is out of the wall)")
    n = good.size
    J = np.zeros((n, n))
    mid, _ = tick(good, force_N)
    for i in range(n):
        h = 1e-7 * max(1.0, abs(good[i]))
        up, ok_up = tick(good + h * np.eye(n)[i], force_N)
        down, ok_down = tick(good - h * np.eye(n)[i], force_N)
        kink = np.abs((up - mid) - (mid - down)) > 1e-4 * np.abs(up - down) + 1e-12
        if not (ok_up and ok_down) or np.any(kink):
            return LoopPoles(T, np.zeros(0), None,
                             "the loop is not smooth at its operating point (a limit or a "
                             "switch of the law lies within 1e-7 of it)")
        J[:, i] = (up - down) / (2 * h)
    eye = np.eye(n)
    keep = [i for i in range(n) if not np.allclose(J[i], eye[i], rtol=0.0, atol=1e-9)]
    poles = np.linalg.eigvals(J[np.ix_(keep, keep)])
    out = LoopPoles(T, poles, True)
    return LoopPoles(T, poles, out.unstable_poles_rad_per_s.size == 0)
