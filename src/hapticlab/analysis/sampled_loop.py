"""The sampled loop the engine runs, linearized at an operating point.

The closed loop of a controller, its sensors and the device is, per tick, a map
``s_{k+1} = f(s_k, d_k, F)`` of the whole state ``s`` (plant position, velocity and
current; the controller's state; the sensor conditioning's state) under the duty
``d_k`` held over the tick and the hand's reference force ``F`` at the tick's
sub-step boundaries; the controller's command ``c_k`` is computed at ``t_k``
from ``s_k`` (and the force it measures then). This module evaluates that map
with the engine's own compiled loop (:func:`hapticlab.engine.tick.run_loop`,
one tick at a time), so the model has everything the engine has: the sample
period, the zero-order hold, the current loop, the sensor filters, back-EMF and
the virtual environment.

**The loop broken at the actuator** (:func:`linearise_loop`). A tick run with a
computation delay of one sample applies the duty held from before (0 in a fresh
buffer) and puts the command it computed into the buffer: the loop is open
exactly where the delay buffer sits, between the controller's command and the
amplifier. Central differences of that tick, and of the plant's own period
(:func:`hapticlab.engine.tick.plant_period`) in the duty, give

.. math::

    s_{k+1} = A s_k + b_d d_k + \\sum_{j=0}^{N} B_j F_{k,j}, \\qquad
    c_k = c_c s_k + \\sum_j d_j F_{k,j}, \\qquad x_k = e_0^T s_k

(``F_{k,j}`` the hand's reference force at ``t_k + j T/N``, ``N`` the engine's
sub-steps; only ``F_{k,0}`` reaches the command, through the force sensor). The
loop the engine runs closes it with ``d_k = c_{k-n}``, ``n`` the controller's
declared delay (:meth:`LinearLoop.closed_loop`); its eigenvalues ``z_i`` are
the loop's poles: it is linearly stable when every ``|z_i| < 1``;
``s_i = ln(z_i) / T`` are the equivalent continuous poles (rad/s).

What is left out, and why: dry friction (the device's Coulomb and static levels
are set to zero for the model: a complementarity law has no derivative at rest)
and the encoder's quantization (an ideal encoder: a staircase has zero slope).
A law's own Coulomb compensation enters with its slope at rest. The result is
the loop's small-signal model at the operating point; the engine's own runs
(:mod:`.impedance_identification`) check what the model cannot, growth,
saturation and harmonic content.

The operating point is where a constant force ``F`` holds the TCP (pushed into
the wall, or at rest in free space): the loop is marched from
``initial_position_m`` under ``F`` for about a second (the command applied at
once), and the last state that is in the linear region (no amplifier
saturation, no current limit, in contact with the wall when there is one, the
central differences symmetric) is used. The map is piecewise linear, so any
state in the region gives the same Jacobian.

States that a tick leaves exactly as they are (flags, the grip position of
user-contact compensation, an idle passivity observer, the force filter of a
device without a force sensor, which holds NaN) are constants, not dynamics,
and are dropped; an eigenvalue at ``z = 1`` (within ``1e-6``) is a free
integrator (the position in free space) and is neither unstable nor a settling
time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..controllers.base import kernel_address
from ..device.sensors import MEASUREMENT_SIZE, SENSOR_STATE_SIZE
from ..engine.setup import NO_WORK, plant_model, sensor_parameters
from ..engine.tick import (
    D_CURRENT_LIMITED,
    D_SATURATED,
    DRIVE_LOG_SIZE,
    PERIOD_DRIVE_SIZE,
    W_CURRENT_LIMITED,
    W_SATURATED,
    plant_period,
    run_loop,
)
from ..operator import ForceOperator, HandOperator

#: ``|z - 1|`` below this is a free integrator
INTEGRATOR_TOLERANCE = 1e-6
#: ``|z| > 1 +`` this is unstable (a growth rate of 1e-4 /s at 1 kHz)
UNSTABLE_TOLERANCE = 1e-7
#: the engine's default plant sub-steps per period (hapticlab.engine.Simulation)
SUBSTEPS = 10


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


class _PlantTick:
    """The engine's plant over one period (dry friction off), for a linear model.

    ``hand_stiffness``/``hand_damping``: the hand's grasp ``F_u = F_ref - k x - b v``,
    which the engine puts into the plant's linear part (:mod:`hapticlab.operator`)."""

    def __init__(self, device, period: float, substeps: int = SUBSTEPS,
                 hand_stiffness: float = 0.0, hand_damping: float = 0.0) -> None:
        dev = device.with_overrides(
            {"coulomb_friction": 0.0, "static_friction": 0.0, "counts_per_rev": 0})
        self.device = dev
        self.period = float(period)
        self.n_sub = int(substeps)
        operator = (ForceOperator() if hand_stiffness == 0.0 and hand_damping == 0.0 else
                    HandOperator(stiffness=hand_stiffness, damping=hand_damping))
        # the engine's own run set-up (engine/setup.py), unlocked, no ramp, no port work
        plant = plant_model(dev, operator, self.period, self.n_sub)
        self.phi, self.g0, self.g1, self.plant_p = plant.phi, plant.g0, plant.g1, plant.plant_p
        self.no_work = NO_WORK

    def plant(self, z: np.ndarray, forces: np.ndarray, duty: float
              ) -> tuple[np.ndarray, bool]:
        """``z(t_k+1)`` from ``z(t_k)`` with ``duty`` held and ``forces`` at the sub-step
        boundaries, and whether the amplifier stayed linear (no saturation, no limit)."""
        z1 = np.array(z[:3], dtype=float)
        drive = np.zeros(PERIOD_DRIVE_SIZE)
        plant_period(self.plant_p, self.phi, self.g0, self.g1, self.no_work, self.n_sub,
                     self.period, z1, np.ascontiguousarray(forces, dtype=float), 0,
                     float(duty), drive)
        return z1, bool(drive[W_SATURATED] == 0.0 and drive[W_CURRENT_LIMITED] == 0.0)


class _OneTick(_PlantTick):
    """The engine's loop, one tick from a given full state, for a linear model."""

    def __init__(self, controller, substeps: int = SUBSTEPS, hand_stiffness: float = 0.0,
                 hand_damping: float = 0.0) -> None:
        super().__init__(controller.device, controller.period, substeps, hand_stiffness,
                         hand_damping)
        self.ctrl = controller
        # looked up once: the analyses call the loop a tick at a time
        self.kernel = kernel_address(controller.kernel)
        dev = self.device
        self.sens_p = sensor_parameters(dev, controller.period)
        self.n_ctrl = controller.initial_state().size
        self.noise = np.zeros((1, 2))

    def initial(self, position_m: float) -> np.ndarray:
        return np.concatenate([[position_m, 0.0, 0.0], self.ctrl.initial_state(),
                               np.zeros(SENSOR_STATE_SIZE)])

    def step(self, state: np.ndarray, forces, held: bool
             ) -> tuple[np.ndarray, bool, float]:
        """The next state, whether the tick stayed in the linear region, and the command
        ``c_k``: applied at once (``held`` False) or, with ``held``, put into a
        one-sample delay buffer while the duty held is 0 (the loop broken at the
        actuator). ``forces``: the hand's reference force, a number (held over the tick)
        or its ``n_sub + 1`` values at the sub-step boundaries."""
        c = self.ctrl
        z = np.ascontiguousarray(state[:3], dtype=float)
        cs = np.ascontiguousarray(state[3:3 + self.n_ctrl], dtype=float).copy()
        ss = np.ascontiguousarray(state[3 + self.n_ctrl:], dtype=float).copy()
        f = np.array(np.broadcast_to(np.asarray(forces, dtype=float), (self.n_sub + 1,)))
        drive = np.zeros((1, DRIVE_LOG_SIZE))
        out = np.zeros((1, c.output_size))
        z1 = run_loop(self.kernel, c.packed, cs, c.environment_table, self.sens_p, ss,
                      self.plant_p, self.phi, self.g0, self.g1, self.no_work, self.n_sub,
                      1 if held else 0, z, f, self.noise, np.zeros((1, 3)),
                      np.zeros((1, MEASUREMENT_SIZE)), out, drive)
        linear = (drive[0, D_SATURATED] == 0.0 and drive[0, D_CURRENT_LIMITED] == 0.0
                  and abs(out[0, 0]) < 1.0)
        for w in c.environment.walls:
            linear = linear and w.side * (z[0] - w.position) > 0.0
        return np.concatenate([z1, cs, ss]), bool(linear), float(out[0, 0])

    def __call__(self, state: np.ndarray, force_N: float) -> tuple[np.ndarray, bool]:
        """The next state (the command applied at once), and whether the tick stayed in
        the linear region."""
        nxt, linear, _ = self.step(state, force_N, False)
        return nxt, linear


@dataclass(frozen=True)
class LinearLoop:
    """The loop broken at the actuator, linearized (module docstring), in the states
    that move (``kept``: their indices in the engine's full state, the plant's
    ``[x, v, i]`` first).

    ``A`` (n x n), ``duty_input`` ``b_d`` (n), ``force_inputs`` ``[B_0 .. B_N]``
    (n x N+1), ``command_output`` ``c_c`` (n), ``command_force`` ``[d_0 .. d_N]``
    (N+1); the position is state 0. ``delay``: the samples ``n`` of ``d_k =
    c_{k-n}``; ``operating_state``, ``force_N``: where it was linearized.
    """

    period_s: float
    delay: int
    substeps: int
    kept: tuple[int, ...]
    A: np.ndarray
    duty_input: np.ndarray
    force_inputs: np.ndarray
    command_output: np.ndarray
    command_force: np.ndarray
    operating_state: np.ndarray
    force_N: float

    def broken_loop(self):
        """The broken loop as a discrete python-control ``StateSpace`` (``dt = T``):
        inputs ``duty`` and ``force_0 .. force_N`` (the reference force at the tick's
        sub-step boundaries), outputs ``command`` and ``position_m``."""
        import control as ct

        n = self.A.shape[0]
        B = np.column_stack([self.duty_input, self.force_inputs])
        C = np.vstack([self.command_output, np.eye(n)[0]])
        D = np.zeros((2, B.shape[1]))
        D[0, 1:] = self.command_force
        return ct.ss(self.A, B, C, D, self.period_s, inputs=["duty"] + self._forces(),
                     outputs=["command", "position_m"], name="broken_loop")

    def _forces(self) -> list[str]:
        return [f"force_{j}" for j in range(self.substeps + 1)]

    def closed_loop(self):
        """The loop the engine runs, ``d_k = c_{k-n}``: a ``StateSpace`` (``dt = T``)
        from ``force_0 .. force_N`` to ``position_m`` and ``command``, closed with
        python-control's ``interconnect`` through ``z^-n`` (its ``n`` states are the
        delay buffer)."""
        import control as ct

        T = self.period_s
        buffer = (ct.ss([], [], [], [[1.0]], T) if self.delay == 0 else
                  ct.tf2ss(ct.tf([1.0], [1.0] + [0.0] * self.delay, T)))
        buffer = ct.ss(buffer, inputs=["command"], outputs=["duty"], name="delay_buffer")
        forces = self._forces()
        return ct.interconnect([self.broken_loop(), buffer], inplist=forces,
                               outlist=["position_m", "command"], inputs=forces,
                               outputs=["position_m", "command"], name="sampled_loop")

    def loop_transfer(self):
        """``L(z) = -(c/d)(z) z^-n``: the loop broken at the actuator, the duty that
        comes back per duty sent, less the sign of negative feedback, so that the engine's
        loop is ``L/(1 + L)``: a SISO ``StateSpace``, ``dt = T``."""
        import control as ct

        T = self.period_s
        g = ct.ss(self.A, self.duty_input[:, None], self.command_output[None, :], 0.0, T)
        if self.delay:
            g = g * ct.tf([1.0], [1.0] + [0.0] * self.delay, T)
        return ct.ss(-g, inputs=["duty"], outputs=["duty_returned"], name="loop_transfer")


def _kink(up, mid, down) -> bool:
    return bool(np.any(np.abs((up - mid) - (mid - down)) > 1e-4 * np.abs(up - down) + 1e-12))


def linearise_loop(controller, force_N: float = 0.0, initial_position_m: float = 0.0,
                   march_s: float = 1.0, hand_stiffness: float = 0.0,
                   hand_damping: float = 0.0) -> LinearLoop | str:
    """The loop broken at the actuator, linearized where ``force_N`` (the hand's reference
    force) holds the TCP (module docstring); a reason (a clause) where no linear model
    is found."""
    T = controller.period
    tick = _OneTick(controller, hand_stiffness=hand_stiffness, hand_damping=hand_damping)
    state = tick.initial(initial_position_m)
    good = None
    for _ in range(max(3, int(round(march_s / T)))):
        nxt, linear = tick(state, force_N)
        if not np.all(np.isfinite(nxt[:3])) or abs(nxt[0]) > 1.0:
            break
        if linear:
            good = state
        state = nxt
    if good is None:
        return ("no state of the loop under the constant force is in its linear region "
                "(the actuator saturates, the current is limited or the TCP is out of the "
                "wall)")
    smooth = ("the loop is not smooth at its operating point (a limit or a switch of the "
              "law lies within 1e-7 of it)")
    finite = np.flatnonzero(np.isfinite(good))  # a NaN state is a constant (no sensor)
    n, n_f = good.size, tick.n_sub + 1
    forces = np.full(n_f, float(force_N))
    mid, _, c_mid = tick.step(good, forces, True)
    J = np.full((n, n), np.nan)
    cj = np.zeros(n)
    for i in finite:
        h = 1e-7 * max(1.0, abs(good[i]))
        e = np.zeros(n)
        e[i] = h
        up, ok_up, c_up = tick.step(good + e, forces, True)
        down, ok_down, c_down = tick.step(good - e, forces, True)
        if not (ok_up and ok_down) or _kink(up[finite], mid[finite], down[finite]) \
                or _kink(np.array([c_up]), np.array([c_mid]), np.array([c_down])):
            return smooth
        J[:, i] = (up - down) / (2 * h)
        cj[i] = (c_up - c_down) / (2 * h)
    Bf = np.zeros((n, n_f))
    df = np.zeros(n_f)
    h = 1e-7 * max(1.0, abs(force_N))
    for j in range(n_f):
        e = np.zeros(n_f)
        e[j] = h
        up, ok_up, c_up = tick.step(good, forces + e, True)
        down, ok_down, c_down = tick.step(good, forces - e, True)
        if not (ok_up and ok_down) or _kink(up[finite], mid[finite], down[finite]):
            return smooth
        Bf[:, j] = (up - down) / (2 * h)
        df[j] = (c_up - c_down) / (2 * h)
    # the duty reaches the plant alone, after the controller: the plant's own period
    duty = c_mid
    hd = 1e-7 * max(1.0, abs(duty))
    z_up, ok_up = tick.plant(good[:3], forces, duty + hd)
    z_down, ok_down = tick.plant(good[:3], forces, duty - hd)
    if not (ok_up and ok_down):
        return smooth
    bd = np.zeros(n)
    bd[:3] = (z_up - z_down) / (2 * hd)
    eye = np.eye(n)
    moving = [i for i in finite
              if not (np.allclose(J[i, finite], eye[i, finite], rtol=0.0, atol=1e-9)
                      and abs(bd[i]) <= 1e-12 and np.all(np.abs(Bf[i]) <= 1e-12))]
    keep = np.array(moving, dtype=int)
    return LinearLoop(
        period_s=T, delay=int(controller.delay), substeps=tick.n_sub,
        kept=tuple(int(i) for i in keep), A=J[np.ix_(keep, keep)], duty_input=bd[keep],
        force_inputs=Bf[keep], command_output=cj[keep], command_force=df,
        operating_state=good, force_N=float(force_N))


def poles_of(loop: LinearLoop | str, period_s: float) -> LoopPoles:
    """The :class:`LoopPoles` of a :func:`linearise_loop` result: the eigenvalues of its
    closed loop, the delay buffer included; ``stable`` None with the reason where it is
    a reason."""
    if isinstance(loop, str):
        return LoopPoles(period_s, np.zeros(0), None, loop)
    poles = np.linalg.eigvals(loop.closed_loop().A)
    out = LoopPoles(period_s, poles, True)
    return LoopPoles(period_s, poles, out.unstable_poles_rad_per_s.size == 0)


def sampled_loop_poles(controller, force_N: float = 0.0, initial_position_m: float = 0.0,
                       march_s: float = 1.0, hand_stiffness: float = 0.0,
                       hand_damping: float = 0.0) -> LoopPoles:
    """Poles of the sampled loop linearized where ``force_N`` holds the TCP, the
    controller's delay buffer included (module docstring). ``stable`` is None, with a
    ``reason``, when no state of the march is in the linear region."""
    return poles_of(linearise_loop(controller, force_N, initial_position_m, march_s,
                                   hand_stiffness, hand_damping), controller.period)
