"""python-control models of the device and of each law's sampled loop, from the engine.

Every model here is a discrete python-control ``StateSpace`` with ``dt`` the
sample period ``T`` (s): the loop the engine samples, not a continuous sketch
of it. Each is read off the engine's own one-tick map
(:mod:`.sampled_loop`), so it carries what the engine does within a tick: the
zero-order hold of the duty, the plant's exact discretization over its
sub-steps, the current loop, the sensor filters, back-EMF and the virtual
environment, linearized at an operating point (dry friction and encoder
quantization left out, as there).

* :func:`device_model`: the device alone over one period, inputs ``duty`` (held
  over the tick, ``u = d U_supply``) and ``force_N`` (the hand's reference force),
  output ``position_m`` at the ticks. It equals the zero-order-hold
  discretization of the continuous model ``Device.linear_model`` (Franklin,
  Powell and Workman, *Digital Control of Dynamic Systems*, 3rd ed., section
  6.3.2) with the duty scaled by the supply; the test checks it against
  ``scipy.signal.cont2discrete``.
* :func:`closed_loop_admittance`: the law's closed loop from the hand's reference
  force ``F`` to the position ``X`` (the admittance ``X/F``), with the
  controller's computation delay. Its inverse is the rendered impedance:
  :func:`closed_loop_impedance` evaluates ``F/X`` at given frequencies.
* :func:`loop_transfer` and :func:`loop_margins`: the controller's feedback loop
  broken at the actuator, and its gain and phase margins (python-control's
  ``stability_margins``).

**How the force is held between ticks.** The engine takes the hand's reference
force at its sub-step boundaries (``N`` a tick) and holds it linearly between
them. A discrete model of input samples ``F_k`` must say what happens between
ticks: ``force_hold="foh"`` (the default) holds it linearly from ``F_k`` to
``F_{k+1}`` (a triangle hold: Franklin, Powell and Workman, section 6.3.3;
the model then has a direct term, ``x_k`` depending on ``F_k``), ``"zoh"``
holds ``F_k`` over the tick (what a force held by a zero-order hold does).
:func:`closed_loop_impedance` needs neither: for a sinusoidal force
``F(t) = e^{j w t}`` it weights the model's sub-step inputs by
``e^{j w j T/N}``, which is the engine's own treatment of a smooth force at any
frequency below Nyquist.

**With a hand.** A hand that holds the handle through a spring-damper ``(k_u,
b_u)`` (:mod:`hapticlab.operator`) is part of the plant (``F_u = F_ref - k_u x -
b_u v``); the input is then its reference force ``F_ref = k_u x_h + b_u xdot_h``
and ``F_ref/X = Z_u + Z``, as in :func:`hapticlab.analysis.impedance.formula_impedance`.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import control as ct
import numpy as np

from ..errors import ParameterError
from .sampled_loop import SUBSTEPS, LinearLoop, _PlantTick, linearise_loop

Hold = Literal["foh", "zoh"]

#: what the margins' loop is, in words (the JSON's ``margins.loop``)
LOOP_WORDS = ("L(z) = -(c/d)(z) z^-n: the controller's feedback loop broken at the actuator "
              "(the duty d sent to the amplifier; c the command the controller computes "
              "from what it measures, n its computation delay), linearized at the operating "
              "point; the engine's loop closes it as L/(1 + L)")


#: the margins' frequency grid: log-spaced from this (Hz) to Nyquist
MARGIN_LOW_HZ = 1e-4
MARGIN_POINTS = 40_001


def _hold_weights(substeps: int, force_hold: Hold) -> tuple[np.ndarray, np.ndarray]:
    """``(p, q)``: the reference force at sub-step boundary ``j`` of tick ``k`` is
    ``p_j F_k + q_j F_{k+1}`` (``j = 0 .. N``)."""
    if force_hold not in ("foh", "zoh"):
        raise ParameterError(f"force_hold = {force_hold!r} is not allowed: must be 'foh' "
                             "(linear between ticks) or 'zoh' (held over the tick)")
    j = np.arange(substeps + 1) / substeps
    return (1.0 - j, j) if force_hold == "foh" else (np.ones_like(j), np.zeros_like(j))


def _held(A, B_other, B_force, C, D_other, substeps: int, force_hold: Hold):
    """``(A, B, C, D)`` with the sub-step force inputs ``B_force`` (n x N+1) replaced by
    one force of hold ``force_hold``: ``s_{k+1} = A s + P F_k + Q F_{k+1}`` becomes, in
    ``xi_k = s_k - Q F_k``, ``xi_{k+1} = A xi + (A Q + P) F_k``, ``y = C xi + C Q F_k``
    (the last input column). The position at ``t_k`` has no direct term of its own:
    the force at ``t_k`` moves it only from the next tick on."""
    p, q = _hold_weights(substeps, force_hold)
    P, Q = B_force @ p, B_force @ q
    B = np.column_stack([B_other, A @ Q + P])
    D = np.column_stack([D_other, C @ Q])
    return A, B, C, D


def device_model(device, period: float, substeps: int = SUBSTEPS,
                 hand_stiffness: float = 0.0, hand_damping: float = 0.0,
                 force_hold: Hold = "zoh") -> ct.StateSpace:
    """The device over one sample period ``period`` (s), from the engine's plant
    (:func:`hapticlab.engine.tick.plant_period`, dry friction off): a ``StateSpace``
    with ``dt = period``, states ``[x, v, i]`` (m, m/s, A), inputs ``duty`` (held over
    the tick) and ``force_N`` (held as ``force_hold`` says; the hand's reference force
    with a hand), output ``position_m``. Gravity, a constant, is left out (the model is
    the linear part: central differences about rest)."""
    if not (isinstance(period, int | float) and math.isfinite(period) and period > 0):
        raise ParameterError(f"period = {period!r} s is not allowed: must be a positive "
                             "number")
    plant = _PlantTick(device, period, substeps, hand_stiffness, hand_damping)
    n_f = plant.n_sub + 1
    z0, f0 = np.zeros(3), np.zeros(n_f)

    def diff(z, f, d, h):
        up, ok_up = plant.plant(z, f, d)
        down, ok_down = plant.plant(-z, -f, -d)
        if not (ok_up and ok_down):  # a step this small saturates nothing
            raise ParameterError("device_model: the amplifier limits a 1e-6 step")
        return (up - down) / (2 * h)

    h = 1e-6
    A = np.column_stack([diff(h * np.eye(3)[i], f0, 0.0, h) for i in range(3)])
    bd = diff(z0, f0, h, h)
    Bf = np.column_stack([diff(z0, h * np.eye(n_f)[j], 0.0, h) for j in range(n_f)])
    C = np.array([[1.0, 0.0, 0.0]])
    A, B, C, D = _held(A, bd[:, None], Bf, C, np.zeros((1, 1)), plant.n_sub, force_hold)
    return ct.ss(A, B, C, D, float(period), inputs=["duty", "force_N"],
                 outputs=["position_m"],
                 states=["position_m", "velocity_m_per_s", "current_A"],
                 name=f"{device.name} device")


def linear_loop(controller, hand_stiffness: float = 0.0, hand_damping: float = 0.0,
                force_N: float | None = None, position_m: float | None = None
                ) -> LinearLoop:
    """The controller's loop broken at the actuator, linearized
    (:func:`hapticlab.analysis.sampled_loop.linearise_loop`) where the constant reference
    force ``force_N`` holds the TCP, marched there from ``position_m``; both default to
    the impedance tool's operating point (pushed into the environment's one wall, at
    rest in free space: :func:`.impedance_identification.operating_point`). Raises
    ParameterError, with the reason, where there is no linear model."""
    from .impedance_identification import operating_point

    if force_N is None or position_m is None:
        _, push, start = operating_point(controller, None, 24, hand_stiffness)
        force_N = push if force_N is None else force_N
        position_m = start if position_m is None else position_m
    lin = linearise_loop(controller, force_N, position_m, hand_stiffness=hand_stiffness,
                         hand_damping=hand_damping)
    if isinstance(lin, str):
        raise ParameterError(f"{controller.name!r}: no linear model of its loop: {lin}")
    return lin


def admittance_of(loop: LinearLoop, force_hold: Hold = "foh") -> ct.StateSpace:
    """``X/F`` of a :class:`LinearLoop`, closed with its delay: a ``StateSpace``, ``dt =
    T``, input ``force_N``, output ``position_m`` (module docstring: the hold)."""
    closed = loop.closed_loop()
    pos = closed.output_labels.index("position_m")
    A, B, C, D = _held(closed.A, np.zeros((closed.nstates, 0)), closed.B,
                       closed.C[[pos]], np.zeros((1, 0)), loop.substeps, force_hold)
    return ct.ss(A, B, C, D, loop.period_s, inputs=["force_N"], outputs=["position_m"],
                 name="closed_loop_admittance")


def impedance_of(loop: LinearLoop, frequency_Hz) -> np.ndarray:
    """``F/X`` (N/m, complex) of a :class:`LinearLoop` for a sinusoidal force at each
    frequency (below the Nyquist frequency ``1/2T``): ``1 / sum_j G_j(z) e^{j w j T/N}``,
    ``G_j`` the closed loop's response to the force at sub-step boundary ``j``, ``z =
    e^{j w T}`` (module docstring)."""
    f = np.atleast_1d(np.asarray(frequency_Hz, dtype=float))
    T, N = loop.period_s, loop.substeps
    if not np.all((f > 0) & (f < 0.5 / T)):
        raise ParameterError(f"frequency_Hz must lie between 0 and the Nyquist frequency "
                             f"{0.5 / T:g} Hz (exclusive)")
    closed = loop.closed_loop()
    pos = closed.output_labels.index("position_m")
    w = 2 * np.pi * f
    g = closed.frequency_response(w, squeeze=False).complex[pos, :N + 1, :]  # (N + 1, frequencies)
    weights = np.exp(1j * np.outer(np.arange(N + 1) * T / N, w))
    return np.asarray(1.0 / np.sum(g * weights, axis=0))


def closed_loop_admittance(controller, hand_stiffness: float = 0.0, hand_damping: float = 0.0,
                           force_hold: Hold = "foh") -> ct.StateSpace:
    """The closed-loop admittance ``X/F`` (m/N) of ``controller`` in its environment,
    at the impedance tool's operating point (:func:`linear_loop`): a ``StateSpace``
    with ``dt`` the period, input ``force_N`` (the hand's reference force, held as
    ``force_hold`` says), output ``position_m``. The rendered impedance is its inverse,
    ``F/X(e^{j w T})``: :func:`closed_loop_impedance`."""
    return admittance_of(linear_loop(controller, hand_stiffness, hand_damping), force_hold)


def closed_loop_impedance(controller, frequency_Hz, hand_stiffness: float = 0.0,
                          hand_damping: float = 0.0) -> np.ndarray:
    """The impedance ``F/X`` (N/m, complex) that ``controller`` renders at each frequency
    (Hz), the inverse of its closed-loop admittance evaluated for a smooth sinusoidal
    force (:func:`impedance_of`)."""
    return impedance_of(linear_loop(controller, hand_stiffness, hand_damping), frequency_Hz)


def loop_transfer(controller, hand_stiffness: float = 0.0, hand_damping: float = 0.0
                  ) -> ct.StateSpace:
    """``L(z)`` of :data:`LOOP_WORDS`: a SISO ``StateSpace``, ``dt`` the period."""
    return linear_loop(controller, hand_stiffness, hand_damping).loop_transfer()


#: points of the margins' grid kept on each side of a crossing (:func:`_margins`)
MARGIN_WINDOW = 64


def _margins(mag, phase_deg, w):
    """``ct.stability_margins((mag, phase_deg, w))`` (python-control's FRD method: an
    interpolating cubic spline through the points, its crossings found by root finding
    between the points where the sampled values change sign), given only the points
    within :data:`MARGIN_WINDOW` of each place where one of its three searches can find
    something: a sign change of ``angle(-L)`` (the phase crossing), of ``|L| - 1`` (the
    gain crossing), or a local minimum of ``|1 + L|`` (the stability margin), and the
    grid's two ends.

    Why: python-control evaluates its spline one frequency at a time, three times over
    the whole grid (~3 s of CPU for :data:`MARGIN_POINTS` points, most of an ``impedance``
    command). An interpolating cubic spline's value at a point depends on a data point
    ``m`` knots away by a factor of about ``(2 - sqrt 3)^m = 0.27^m`` (the decay of its
    tridiagonal system's inverse), so the windowed spline is the whole grid's to ~1e-36
    at a window's centre, below double precision, and no sign change and no local minimum
    lies outside the windows. ``tests/test_margins_grid.py`` checks the result against
    ``stability_margins`` of the whole grid on loops with and without crossings."""
    mag, phase_deg, w = (np.asarray(a, dtype=float) for a in (mag, phase_deg, w))
    h = mag * np.exp(1j * phase_deg * math.pi / 180.0)
    at = np.zeros(w.size, dtype=bool)
    at[[0, -1]] = True
    for where in (np.flatnonzero(np.diff(np.sign(np.angle(-h)))),
                  np.flatnonzero(np.diff(np.sign(np.abs(h) - 1.0))),
                  np.flatnonzero(np.diff(np.sign(np.diff(np.abs(h + 1.0)))) > 0)):
        at[where] = True
    near = np.convolve(at, np.ones(2 * MARGIN_WINDOW + 3), mode="same") > 0
    if near.sum() >= w.size:
        return ct.stability_margins((mag, phase_deg, w))
    return ct.stability_margins((mag[near], phase_deg[near], w[near]))


def margins_of(loop: LinearLoop | ct.StateSpace) -> dict[str, Any]:
    """Gain and phase margins of ``L`` (:data:`LOOP_WORDS`), python-control's
    ``stability_margins``: the gain margin is the factor on the loop's gain (the
    duty per duty) at the phase crossover (``-180 deg``) that puts a closed-loop pole
    on the unit circle, the phase margin the phase lag at the gain crossover (``|L| =
    1``) that does; the stability margin is ``min |1 + L|``. Frequencies in Hz, up to
    Nyquist. A margin without its crossover (the loop never crosses) is None, said in
    ``notes``; so are all of them where the command does not depend on the loop's state
    (no feedback). ``open_loop_unstable_poles``: poles of ``L`` outside the unit circle;
    with any, a margin above 1 does not mean stable (Nyquist's encirclements decide), and
    ``notes`` says so."""
    L = loop.loop_transfer() if isinstance(loop, LinearLoop) else loop
    T = L.dt
    out: dict[str, Any] = {
        "loop": LOOP_WORDS, "gain_margin": None, "gain_margin_dB": None,
        "phase_crossover_Hz": None, "phase_margin_deg": None, "gain_crossover_Hz": None,
        "stability_margin": None, "open_loop_unstable_poles": 0, "notes": []}
    if not np.any(np.abs(L.C) > 0.0) or not np.any(np.abs(L.B) > 0.0):
        out["notes"].append("the command does not depend on the loop's state: there is no "
                            "feedback loop to break, so no margins")
        return out
    out["open_loop_unstable_poles"] = int(np.sum(np.abs(L.poles()) > 1.0 + 1e-9))
    # on a dense grid of the exact response, not python-control's polynomial method: the
    # loop's poles crowd z = 1 at a fast sample rate, and its polynomials lose the digits
    w = np.geomspace(2 * math.pi * MARGIN_LOW_HZ, math.pi / T, MARGIN_POINTS)
    r = L.frequency_response(w, squeeze=False).complex[0, 0]
    gm, pm, sm, wpc, wgc, _ = _margins(np.abs(r), np.degrees(np.unwrap(np.angle(r))), w)

    def finite(v):
        return float(v) if v is not None and math.isfinite(v) else None

    to_Hz = 1.0 / (2 * math.pi)
    if finite(gm) is not None and finite(wpc) is not None:
        out["gain_margin"] = float(gm)
        out["gain_margin_dB"] = 20 * math.log10(gm) if gm > 0 else None
        out["phase_crossover_Hz"] = float(wpc) * to_Hz
    else:
        out["notes"].append("the loop's phase never crosses -180 deg below Nyquist "
                            f"({0.5 / T:g} Hz): no gain margin")
    if finite(pm) is not None and finite(wgc) is not None:
        out["phase_margin_deg"] = float(pm)
        out["gain_crossover_Hz"] = float(wgc) * to_Hz
    else:
        out["notes"].append("the loop's gain never crosses 1 below Nyquist: no phase margin")
    out["stability_margin"] = finite(sm)
    if out["open_loop_unstable_poles"]:
        out["notes"].append(
            f"the broken loop itself has {out['open_loop_unstable_poles']} pole(s) outside "
            "the unit circle: the margins are read off its crossings, and a gain margin "
            "above 1 does not by itself mean the closed loop is stable (the poles say)")
    return out


def loop_margins(controller, hand_stiffness: float = 0.0, hand_damping: float = 0.0
                 ) -> dict[str, Any]:
    """:func:`margins_of` the controller's loop at the impedance tool's operating point."""
    return margins_of(linear_loop(controller, hand_stiffness, hand_damping))
