"""The n-joint closed-loop impedance formula (analysis/task_impedance.py,
``TaskLaw.closed_loop_impedance``) against the engine: ``Z(j w)`` identified from simulated
steady states of the n-joint tick (engine/articulated_tick.py) with a moving hand.

How it is identified. The device sits at a posture ``q0``, held there by a task-space hand
(K = 200-260 N/m, B = 2-3 N*s/m, a different figure per axis so that ``F X^-1`` and ``X^-1
F`` differ, operator.TaskSpaceHand) and, in contact, pushed 2 mm
into a plane through the TCP's start (2000 N/m, 5 N*s/m; the hand's anchor set back so
that its spring balances the plane's 4 N there, so ``q0`` is the equilibrium and the
plane's static force and the hand's cancel in the torque's posture gradient). In run
``a`` the hand adds a multisine force along task axis ``a`` (2, 6 and 20 Hz, 0.05 N
each, whole cycles in 1 s); after 2 s (every pole has decayed) the TCP's displacement
``X`` and the force the hand applied ``F`` are fitted by least squares at each
frequency over 1 s. The hand's force is held over each period (the stepped methods
sample the hand at ``t_k``), so its phasor is the samples' times the zero-order hold's
``sinc(w T / 2) e^(-j w T / 2)``. One run per axis gives the columns: ``Z = F X^-1``
(the hand's own K and B are outside it: ``F`` is what the hand applied, so ``Z`` is the
device and law alone, the formula's ``hand_stiffness = 0``).

The device is made ideal where the formula is (its ``label``: the drive ideal, the
sensors exact): no dry friction, no back-EMF, an inductance of 1 uH (the split method
takes the windings' linear part exactly), an encoder of 1e12 counts, no current or
voltage limit that binds, an ideal F/T sensor. What is left between the two is the
sampling alone: the law reads ``x(t_k)`` and its backward-difference velocity and its
command is held over the period.

The tolerance, derived. The formula is continuous-time; the sampled loop differs from
it by the hold (the law's force acts on average ``T / 2`` late: a factor ``e^(-j w T /
2)`` on the law's part ``Z_c``) and the velocity estimate (``T / 2`` more on its
velocity terms). To first order, ``|Z_id - Z| / |Z| ~ (w T / 2) |Z_c| / |Z|``, which is
``w T / 2`` where the law's rendering dominates (the plane), and it is linear in ``T``.
Measured: ``err / (w T / 2)`` = 1.00-1.42 for the open-loop law on three devices,
0.5-1.3 for the admittance law, 1.0-2.9 for the disturbance observer (its Tustin
filters and delay add their own ``O(T)``); halving ``T`` halves the error (ratio
1.97-2.04). So the test asserts, at each frequency (``w T`` <= 0.126, well below
Nyquist's ``pi``): (1) the error falls as ``T``: ``err(T) / err(T / 2)`` within [1.9,
2.1] (a formula off by a fixed amount would give 1: the laws whose formula the engine
does not reproduce show 0.8-1.1, noticed below); (2) it is at most ``1.5 w T``; (3) the
Richardson extrapolation ``2 Z_id(T/2) - Z_id(T)`` (the sampled loop's ``T -> 0``
limit) equals the formula to ``2 (w T)^2``, the second-order remainder (measured 0.09-
0.15 ``(w T)^2`` for the open-loop and admittance laws, up to 1.1 for the observer);
(4) for the open-loop law, whose whole part is the plane it renders, the first-order
error is the sampled-data one and has its sign: the formula's free-space ``Z`` plus the
plane ``(k + b jw e^(-jwT/2) sinc(wT/2)) e^(-jwT/2) sinc(wT/2) n n^T`` (the position
read at ``t_k``, the backward-difference velocity half a period late, the command held)
leaves at most 5% of the identified ``Z``'s distance from the formula (measured 0.04-1%;
what is left is the gravity compensation's own sampling, ``O(T)`` and small), so a
phase error of the identification's hold (``e^(+jwT/2)``, a lead, which (1)-(3) cannot
tell from the lag) is seen.
The amplitude, 0.05 N, moves the TCP 0.2-0.4 mm: the mechanism's nonlinearity (M(q),
c, J(q) over 0.4 mm of a 0.2 m arm) enters at ``(X / l)^2`` ~ 1e-5, below every bound
(a 5x smaller amplitude changes the errors in the fourth digit).

In contact an admittance law rests where its servo's error holds the hand's push (3 cm
from the start here), and its formula is taken there with that push (:func:`settled`):
the push's lever adds ``K_p J0^-1 D(w) - E(F_h0)`` to its stiffness. Left out, the
formula missed by 6%, not falling with ``T``.

Not covered, noticed: with these ideal devices, several laws at their defaults do not
settle about the posture in the engine (current-loop-impedance, gravity-compensated-,
motion-feedback-, hybrid- and force-feedforward-impedance in contact run away by 2-17
cm: controllers/task_drive_model.py's model of the loop with its drives finds a growing
pole for each, the current loop's lag ``w2 / (s + w2)`` taking ``k / w2`` of damping
from the 2000 N/m plane, and the default warnings say so); position-admittance in free
space moves more than 1 mm under the excitation (the linear regime's bound) and is not
identified.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import hapticlab
from hapticlab.analysis.task_impedance import task_formula_impedance
from hapticlab.controllers.task_registry import task_laws
from hapticlab.engine.articulated_run import simulate_articulated
from hapticlab.environment.plane import Plane, planes_table
from hapticlab.operator import TaskSpaceHand
from hapticlab.signals import Multisine

LAWS = task_laws()
HAND_K, HAND_B = np.array([200.0, 260.0, 230.0]), np.array([2.0, 3.0, 2.5])
EXCITATION = Multisine(amplitude=0.05, low=2.0, high=20.0, count=3, record=1.0)
PERIODS = (1e-3, 5e-4)
DURATION_S, FIT_FROM_S = 3.0, 2.0


def ideal(preset: str):
    """The preset with the drive and sensors the formula assumes (the module's docstring)."""
    device = hapticlab.get_preset(preset)
    overrides = {"force_sensor": True}
    for j in range(device.dof):
        overrides.update({
            f"joint.{j}.coulomb_torque": 0.0, f"joint.{j}.static_torque": 0.0,
            f"joint.{j}.back_emf_constant": 0.0, f"joint.{j}.inductance": 1e-6,
            f"joint.{j}.counts_per_rev": 1e12, f"joint.{j}.max_current": 1e3,
            f"joint.{j}.supply_voltage": 1e4})
    return device.with_overrides(overrides)


def settled(device, law, posture, wall, period):
    """The posture and the hand's static force where the unexcited loop of
    :func:`identified` comes to rest. An admittance law holds the hand's push (4 N here)
    with its servo's error, centimetres on the PHANToM's 8 Hz servo, so it rests away
    from ``posture``, and its formula is linearised there, with that push
    (:meth:`TaskAdmittanceArchitecture.closed_loop_impedance`'s ``F_h0``)."""
    m = device.task_dim
    x0 = device.forward_kinematics(posture)
    normal = np.asarray(wall.normal)
    anchor = x0 - wall.stiffness * (wall.position - x0 @ normal) * normal / HAND_K[:m]
    hand = TaskSpaceHand(force=(0.0,) * m, anchor=tuple(anchor),
                         stiffness=tuple(HAND_K[:m]), damping=tuple(HAND_B[:m]))
    run = simulate_articulated(device, law, hand, DURATION_S, period, 10, posture,
                               held_start=True, method="split")
    q = np.array([run[f"joint.{j}.position_rad"][-1] for j in range(device.dof)])
    qd = np.array([run[f"joint.{j}.velocity_rad_per_s"][-1] for j in range(device.dof)])
    assert np.max(np.abs(qd)) < 1e-6  # at rest
    return q, np.array([run[f"hand_force_N.{a}"][-1] for a in device.task_axes])


def fit_phasor(t: np.ndarray, y: np.ndarray, w: float) -> complex:
    """``Y`` of ``y = Re(Y e^(j w t)) + c``, least squares."""
    basis = np.column_stack([np.cos(w * t), -np.sin(w * t), np.ones_like(t)])
    (re, im, _c), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(re, im)


def identified(device, law, posture, wall, period) -> np.ndarray:
    """``Z(j w)`` (F, m, m) at EXCITATION's frequencies, one run per task axis."""
    m = device.task_dim
    x0 = device.forward_kinematics(posture)
    anchor = x0.copy()
    if wall is not None:  # the hand's spring balances the plane's k d0 n at x0
        normal = np.asarray(wall.normal)
        anchor = x0 - wall.stiffness * (wall.position - x0 @ normal) * normal / HAND_K[:m]
    w = 2.0 * np.pi * EXCITATION.frequencies()
    X = np.zeros((w.size, m, m), complex)
    F = np.zeros((w.size, m, m), complex)
    for a in range(m):
        force = [0.0] * m
        force[a] = EXCITATION
        hand = TaskSpaceHand(force=tuple(force), anchor=tuple(anchor),
                             stiffness=tuple(HAND_K[:m]), damping=tuple(HAND_B[:m]))
        run = simulate_articulated(device, law, hand, DURATION_S, period, 10, posture,
                                   held_start=True, method="split")
        t = run["time_s"]
        keep = t >= FIT_FROM_S
        for i, wi in enumerate(w):
            hold = math.sin(wi * period / 2.0) / (wi * period / 2.0) * np.exp(
                -0.5j * wi * period)
            for b, axis in enumerate(device.task_axes):
                X[i, b, a] = fit_phasor(t[keep], run[f"tcp_position_m.{axis}"][keep], wi)
                F[i, b, a] = fit_phasor(t[keep], run[f"hand_force_N.{axis}"][keep], wi) * hold
    assert np.max(np.abs(X)) < 1e-3  # small: the linearisation's regime
    return F @ np.linalg.inv(X)


def relative(Z: np.ndarray, Z_ref: np.ndarray) -> np.ndarray:
    return np.linalg.norm(Z - Z_ref, axis=(1, 2)) / np.linalg.norm(Z_ref, axis=(1, 2))


#: (device, posture, the plane's normal, law, its parameters, contact or free)
CASES = [
    ("phantom-premium-1.5", (0.25, 0.5, 0.8), (0.3, 0.8, -0.5), "open-loop-impedance",
     {"gravity_compensation": True}, "contact"),
    ("phantom-premium-1.5", (0.25, 0.5, 0.8), (0.3, 0.8, -0.5),
     "disturbance-observer-impedance", {}, "contact"),
    ("phantom-premium-1.5", (0.25, 0.5, 0.8), (0.3, 0.8, -0.5), "hapticmaster-admittance",
     {}, "free"),
    ("phantom-premium-1.5", (0.25, 0.5, 0.8), (0.3, 0.8, -0.5), "hapticmaster-admittance",
     {}, "contact"),
    ("novint-falcon", (0.4, 0.5, 0.45), (0.6, -0.48, 0.64), "open-loop-impedance",
     {"gravity_compensation": True}, "contact"),
    ("haply-2diy", (2.2, 0.9), (0.6, -0.8), "open-loop-impedance", {}, "contact"),
]


@pytest.mark.parametrize("preset, posture, normal, name, params, scene", CASES,
                         ids=[f"{c[0].split('-')[0]}-{c[3]}-{c[5]}" for c in CASES])
def test_the_identified_impedance_converges_to_the_formula(preset, posture, normal, name,
                                                           params, scene):
    device = ideal(preset)
    q0 = np.asarray(posture, dtype=float)
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    x0 = device.forward_kinematics(q0)
    wall = (Plane(normal=tuple(n), position=float(x0 @ n) + 0.002, stiffness=2000.0,
                  damping=5.0) if scene == "contact" else None)
    cls = LAWS[name]
    f = EXCITATION.frequencies()
    assert np.array_equal(f, [2.0, 6.0, 20.0])
    errors, ids, free = {}, {}, {}
    for period in PERIODS:
        law = cls(cls.Params(**params), device,
                  planes_table([] if wall is None else [wall], device.task_dim), period)
        posture, push = q0, None
        if wall is not None and law.family == "admittance":
            posture, push = settled(device, law, q0, wall, period)
        formula = task_formula_impedance(law, posture, f, wall=wall,
                                         hand_force=push).impedance
        free[period] = task_formula_impedance(law, q0, f).impedance
        ids[period] = identified(device, law, q0, wall, period)
        errors[period] = relative(ids[period], formula)
    wT = 2.0 * np.pi * f * PERIODS[0]
    ratio = errors[PERIODS[0]] / errors[PERIODS[1]]
    assert np.all((ratio > 1.9) & (ratio < 2.1)), (name, ratio)  # (1) first order in T
    assert np.all(errors[PERIODS[0]] <= 1.5 * wT), (name, errors[PERIODS[0]] / wT)  # (2)
    extrapolated = 2.0 * ids[PERIODS[1]] - ids[PERIODS[0]]  # (3) T -> 0
    remainder = relative(extrapolated, formula)
    assert np.all(remainder <= 2.0 * wT**2), (name, remainder / wT**2)
    if name == "open-loop-impedance":  # (4) the first-order error is the sampling's
        T, w = PERIODS[0], 2.0 * np.pi * f
        hold = np.sin(w * T / 2.0) / (w * T / 2.0) * np.exp(-0.5j * w * T)
        plane = (wall.stiffness + wall.damping * 1j * w * hold) * hold
        sampled = free[T] + plane[:, None, None] * np.outer(n, n)
        distance = np.linalg.norm(ids[T] - formula, axis=(1, 2))
        assert np.all(np.linalg.norm(ids[T] - sampled, axis=(1, 2)) <= 0.05 * distance)
    # along the plane's normal: u^T Z u, the number a user reads, to the same bound
    along = np.einsum("a,fab,b->f", n, extrapolated, n)
    expected = np.einsum("a,fab,b->f", n, formula, n)
    assert np.all(np.abs(along - expected) <= 2.0 * wT**2 * np.linalg.norm(
        formula, axis=(1, 2))), (along, expected)
