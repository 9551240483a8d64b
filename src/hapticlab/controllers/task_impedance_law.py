"""The general impedance law on an n-joint device: one compiled kernel, eight architectures.

The n-joint form of :mod:`.impedance_law`. Each architecture of the impedance family
(:mod:`.task_impedance_family`) chooses its terms; the terms it leaves at zero cost a
multiply. Every tick, from the measurement (:data:`.task_law.TASK_MEASUREMENT`: the
joints' encoder angles ``q_m`` and velocities ``qd_m``, the currents ``i_m``, the F/T
sensor's ``F_s``, and the TCP's ``x_m = f(q_m)``, ``v_m = J(q_m) qd_m``, ``J(q_m)`` and
``g(q_m)``, all computed by the tick), the task-space force, per task axis ``a``:

.. math::

    F_a = g_e F_{e,a}(x_m, v_m) + K F_{s,a}
          + k_{u,a} (x_{m,a} - x_{0,a}) + b_{u,a} v_{m,a}
          + m_{c,a} \\hat a_a + b_{c,a} v_{m,a}

then each joint ``j``'s torque, current and voltage:

.. math::

    \\tau_j = (J(q_m)^T F)_j + c_g\\, g_j(q_m)
              + b_{f,j} \\dot q_{m,j} + F_{c,j}\\, \\mathrm{sat}(\\dot q_{m,j} / v_{b,j})

    i_{ref,j} = \\mathrm{clip}(\\tau_j / (n_{r,j} k_{t,j}),\\ \\pm I_{max,j}), \\qquad
    u_j = \\mathrm{PI}_j(i_{ref,j}, i_{m,j}) + k_{e,j} n_{r,j} \\dot q_{m,j}
          \\ \\text{or}\\ R_j i_{ref,j} + k_{e,j} n_{r,j} \\dot q_{m,j}, \\qquad
    d_j = u_j / U_j

=========================  ===========================================================
term                       meaning
=========================  ===========================================================
``g_e F_e``                the planes' force (:mod:`hapticlab.environment.plane`:
                           ``n max(0, k d - b n.v)`` inside) at the measured TCP
``K F_s``                  force feed-forward of the F/T sensor's reading
``k_u dx + b_u v``         user-contact compensation (thesis fig. 1.18), per axis,
                           ``x_0`` the first sample
``m_c a + b_c v``          positive motion feedback ``Z_c`` per axis (fig. 1.6a),
                           ``a`` from differencing ``v_m`` through a first-order
                           low-pass ``a_k = e^{-w_a T} a_{k-1} + (1 - e^{-w_a T})
                           (v_k - v_{k-1}) / T``, as the 1-DoF law
``c_g g(q_m)``             gravity compensation, ``c_g`` 1 or 0: the joint torques that
                           hold the measured posture
``b_f qd + F_c sat()``     per-joint friction compensation, the sign softened to a ramp
                           of width ``v_b`` (rad/s)
``k_e n_r qd``             per-joint back-EMF compensation fed forward in the voltage
``PI_j``                   joint ``j``'s PI current loop (:mod:`.current_loop`, one
                           state per joint), fed the back-EMF term as its feed-forward
=========================  ===========================================================

With ``n = 1`` and the joint the motor shaft (``J = P``, ``n_r = 1``) it is the 1-DoF
law: ``tau = P F``, ``i_ref = P F / k_t``; the 1-DoF law's TCP friction ``b_f v + F_c
sat(v / v_b)`` is ``P`` times the joint's with ``b_{f,j} = P^2 b_f``, ``F_{c,j} = P F_c``,
``v_{b,j} = v_b / P``; its ``k_e_hat / P`` times ``v`` is ``k_e qd``; its gravity force
``F_g`` is ``g / P``. tests/test_task_impedance_law.py checks the eight architectures
against the 1-DoF kernels to 1e-12 on the same measurements.

Departures from the 1-DoF law, and why: friction, gravity and back-EMF are compensated
at the joints, where they act (a joint's friction is a torque, the weight's holding
torque ``g(q)`` depends on the whole posture); the rest is task-space, per axis.

**Passivity control** (Hannaford and Ryu, IEEE Trans. Robotics and Automation 18(1),
2002; the 1-DoF law's form, :mod:`.impedance_law`, carried to vectors). The observer
books the work of the held port force over the measured displacement,

.. math:: E_k = E_{k-1} - F_{k-1-n} \\cdot (x_k - x_{k-1}),

``n`` the declared delay. The controller plans the coming displacement in the box
``d_k +- M`` (``d_k = x_k - x_{k-1}``, ``M_a`` per axis: ``passivity_margin`` (m), or by
default two counts of every joint's encoder at the TCP, ``2 sum_j |J_aj(q_m)| dq_j``,
which for ``n = 1`` is the 1-DoF law's two counts ``2 P dq``). Over the box a force ``F``
gives out at most ``w^+(F) = sum_a max(F_a lo_a, F_a hi_a)`` and at least ``w^-(F)``
(the ``min``). The force commanded is ``F = lambda F_e``, the environment's force
scaled, with ``lambda`` the point nearest 1 of the set

.. math:: \\{\\lambda : \\max_{d \\in box} \\lambda F_e \\cdot d \\le B_k,\\ \\
          |\\lambda (J^T F_e)_j| \\le n_{r,j} k_{t,j} I_{max,j}\\}, \\qquad
          B_k = E_k - \\sum_{j=k-n}^{k-1} R_j

(``max_box lambda F_e.d`` is ``lambda w^+(F_e)`` for ``lambda >= 0`` and ``lambda
w^-(F_e)`` below: piecewise linear and convex, so the set is an interval), 0 when the set
is empty; the force reserves ``R_k = max(0, w^+(F))``. With one axis the set is the
1-DoF law's interval ``[lower, upper]`` divided by ``F_e``, so the force is that law's
clip exactly. Scaling keeps the rendered force's direction, so the controller changes
only its magnitude (the largest ``lambda`` safe on the whole box); it does not search
the other directions for a larger safe force (a projection onto a polytope), which a
plane's force along its normal does not need. ``passivity_damping_Ns_per_m`` reports
Hannaford and Ryu's damper along the worst corner ``d_w`` of the box,
``(1 - lambda) (F_e . d_w) T / |d_w|^2`` (the 1-DoF ``(F_e - F) T / d_w``).
The guarantee is the 1-DoF one: if each displacement stays in its box, ``E_k >= 0``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..environment.plane import planes_force_at
from ..layout import Layout
from .current_loop import (
    CURRENT_LOOP_SIZE,
    CURRENT_LOOP_STATE_SIZE,
    current_loop_step_at,
    pack_current_loop,
)
from .impedance_law import displacement_box
from .task_law import (
    A_JOINTS,
    A_TASK,
    LAW_PARAMS,
    M_CURRENT,
    M_FORCE,
    M_GRAVITY_TORQUE,
    M_JACOBIAN,
    M_JOINT_VELOCITY,
    M_TCP_POSITION,
    M_TCP_VELOCITY,
    control_law_one_copy,
    offset_at,
    offset_terms,
    task_output_layout,
)

#: the law's parameters (after :data:`.task_law.TASK_ADDRESS`, which gives ``n`` and
#: ``task``): a fixed header (its offsets are module constants), then the fields sized by
#: the joints ``n``, the task axes ``task`` and ``loops`` (``n`` with the PI current
#: loops, else 0; last, so that no other offset moves with it), each found by
#: :func:`.task_law.offset_terms` from ``n`` and ``task``
PARAMS = Layout.declare(
    ("environment_gain", (), "g_e (1)"),
    ("force_gain", (), "K, on the F/T sensor's reading (1)"),
    ("gravity_gain", (), "c_g: 1 adds g(q_m), 0 leaves it out (1)"),
    ("acceleration_filter", (), "exp(-w_a T) of the acceleration low-pass (1)"),
    ("use_current_loop", (), "1: each joint's PI loop, 0: u = R i_ref"),
    ("period_s", (), "T"),
    ("passivity_control", (), "1: the passivity controller acts"),
    ("delay", (), "the loop's computation delay (samples)"),
    ("passivity_margin_counts", (), "encoder counts of every joint added to the margin"),
    ("torque_per_current_N_m_per_A", ("n",), "n_r k_t"),
    ("max_current_A", ("n",), "I_max: the current reference's clamp"),
    ("resistance_ohm", ("n",), "R: u = R i_ref without a current loop"),
    ("supply_V", ("n",), "U: d = u / U"),
    ("back_emf_compensation_V_s_per_rad", ("n",), "k_e n_r (0: none)"),
    ("viscous_compensation_N_m_s_per_rad", ("n",), "b_f"),
    ("coulomb_compensation_N_m", ("n",), "F_c"),
    ("velocity_band_rad_per_s", ("n",), "v_b of the softened sign"),
    ("user_stiffness_N_per_m", ("task",), "k_u"),
    ("user_damping_N_s_per_m", ("task",), "b_u"),
    ("motion_mass_kg", ("task",), "m_c"),
    ("motion_damping_N_s_per_m", ("task",), "b_c"),
    ("passivity_margin_m", ("task",), "a constant margin per axis"),
    ("position_quantum_rad", ("n",), "dq_j: joint angle per encoder count"),
    ("current_loop", ("loops", CURRENT_LOOP_SIZE), "each joint's packed PI loop"),
    name="task impedance law parameters")
#: the law's state (the rings of ``ring = delay + 1`` slots last)
STATE = Layout.declare(
    ("current_loop", ("n", CURRENT_LOOP_STATE_SIZE), "each joint's PI loop state"),
    ("previous_velocity", ("task",), "v_m at the previous tick (m/s)"),
    ("acceleration", ("task",), "the filtered acceleration estimate (m/s^2)"),
    ("grip_position", ("task",), "x_0, the first sample (m)"),
    ("started", (), "1 after the first tick"),
    ("energy_J", (), "passivity observer: the energy into the virtual environment"),
    ("tick", (), "ticks run, for the rings' slot"),
    ("previous_position", ("task",), "x_m at the previous tick (m)"),
    ("port_force_N", ("ring", "task"), "the port forces F_(k-1-n) .. F_(k-1), "
                                       "slot j % (n + 1)"),
    ("reserved_J", ("ring",), "each port force's reserved energy"),
    name="task impedance law state")
#: what the law writes after the duties
INTERNAL_SIGNALS = (
    ("environment_force_N", ("task",), "F_e after the passivity controller (N)"),
    ("force_command_N", ("task",), "F, the task-space force (N)"),
    ("torque_N_m", ("n",), "tau before the current clamp (N*m)"),
    ("current_reference_A", ("n",), "i_ref after the clamp (A)"),
    ("voltage_command_V", ("n",), "u (V)"),
    ("acceleration_estimate_m_per_s2", ("task",), "a (m/s^2)"),
    ("observed_energy_J", (), "E_k of the passivity observer (J)"),
    ("passivity_damping_Ns_per_m", (), "the passivity controller's damper (N*s/m)"),
)
OUTPUT = task_output_layout(INTERNAL_SIGNALS)

# every offset into ``params`` counts from its start: the address header comes first
_H = PARAMS.sized(n=0, task=0, loops=0)
_G_ENV = LAW_PARAMS + _H.offset("environment_gain")
_K_FF = LAW_PARAMS + _H.offset("force_gain")
_G_GRAV = LAW_PARAMS + _H.offset("gravity_gain")
_A_ACC = LAW_PARAMS + _H.offset("acceleration_filter")
_LOOP = LAW_PARAMS + _H.offset("use_current_loop")
_PERIOD = LAW_PARAMS + _H.offset("period_s")
_PC = LAW_PARAMS + _H.offset("passivity_control")
_DELAY = LAW_PARAMS + _H.offset("delay")
_PC_COUNTS = LAW_PARAMS + _H.offset("passivity_margin_counts")
# the sized fields, as polynomials in n and task (the state's in ring too); numba
# freezes module-level tuples as constants
P_TPC = offset_terms(PARAMS, "torque_per_current_N_m_per_A", base=LAW_PARAMS)
P_IMAX = offset_terms(PARAMS, "max_current_A", base=LAW_PARAMS)
P_R = offset_terms(PARAMS, "resistance_ohm", base=LAW_PARAMS)
P_U = offset_terms(PARAMS, "supply_V", base=LAW_PARAMS)
P_EMF = offset_terms(PARAMS, "back_emf_compensation_V_s_per_rad", base=LAW_PARAMS)
P_BF = offset_terms(PARAMS, "viscous_compensation_N_m_s_per_rad", base=LAW_PARAMS)
P_FC = offset_terms(PARAMS, "coulomb_compensation_N_m", base=LAW_PARAMS)
P_VB = offset_terms(PARAMS, "velocity_band_rad_per_s", base=LAW_PARAMS)
P_KU = offset_terms(PARAMS, "user_stiffness_N_per_m", base=LAW_PARAMS)
P_BU = offset_terms(PARAMS, "user_damping_N_s_per_m", base=LAW_PARAMS)
P_MC = offset_terms(PARAMS, "motion_mass_kg", base=LAW_PARAMS)
P_BC = offset_terms(PARAMS, "motion_damping_N_s_per_m", base=LAW_PARAMS)
P_MARGIN = offset_terms(PARAMS, "passivity_margin_m", base=LAW_PARAMS)
P_DQ = offset_terms(PARAMS, "position_quantum_rad", base=LAW_PARAMS)
P_LOOPS = offset_terms(PARAMS, "current_loop", base=LAW_PARAMS)
S_LOOP = offset_terms(STATE, "current_loop", "ring")
S_PREV_V = offset_terms(STATE, "previous_velocity", "ring")
S_ACC = offset_terms(STATE, "acceleration", "ring")
S_GRIP = offset_terms(STATE, "grip_position", "ring")
S_STARTED = offset_terms(STATE, "started", "ring")
S_ENERGY = offset_terms(STATE, "energy_J", "ring")
S_TICK = offset_terms(STATE, "tick", "ring")
S_PREV_X = offset_terms(STATE, "previous_position", "ring")
S_RING = offset_terms(STATE, "port_force_N", "ring")
S_RESERVED = offset_terms(STATE, "reserved_J", "ring")
O_DUTY = offset_terms(OUTPUT, "duty")
O_ENV = offset_terms(OUTPUT, "environment_force_N")
O_FORCE = offset_terms(OUTPUT, "force_command_N")
O_TORQUE = offset_terms(OUTPUT, "torque_N_m")
O_I_REF = offset_terms(OUTPUT, "current_reference_A")
O_VOLTAGE = offset_terms(OUTPUT, "voltage_command_V")
O_ACC = offset_terms(OUTPUT, "acceleration_estimate_m_per_s2")
O_ENERGY = offset_terms(OUTPUT, "observed_energy_J")
O_ALPHA = offset_terms(OUTPUT, "passivity_damping_Ns_per_m")


def state_layout(n: int, task: int, delay: int):
    """The state sized for ``n`` joints, ``task`` axes and ``delay`` samples."""
    return STATE.sized(n=n, task=task, ring=delay + 1)


def pack_task_impedance_law(*, joints: dict, task: dict, gains: dict, loops, period: float,
                            delay: int, supply) -> np.ndarray:
    """Flat parameters of :func:`task_impedance_law`.

    ``joints``: per-joint arrays (``torque_per_current``, ``max_current``,
    ``resistance``, ``supply``, ``back_emf``, ``viscous``, ``coulomb``, ``band``,
    ``quanta``); ``task``: per-axis arrays (``user_stiffness``, ``user_damping``,
    ``motion_mass``, ``motion_damping``, ``margin``); ``gains``: ``environment_gain``,
    ``force_gain``, ``gravity_gain``, ``acceleration_cutoff`` (rad/s),
    ``passivity_control`` (bool), ``margin_counts``; ``loops``: one
    :class:`.current_loop.CurrentLoopDesign` per joint, or None for ``u = R i_ref``;
    ``supply``: each joint's supply (V), the loops' voltage limits."""
    n = len(joints["torque_per_current"])
    m = len(task["user_stiffness"])
    packed_loops = (np.zeros((0, CURRENT_LOOP_SIZE)) if loops is None else
                    np.array([pack_current_loop(d, period, u) for d, u in zip(loops, supply,
                                                                             strict=True)]))
    layout = PARAMS.sized(n=n, task=m, loops=packed_loops.shape[0])
    return layout.pack(
        environment_gain=gains["environment_gain"], force_gain=gains["force_gain"],
        gravity_gain=gains["gravity_gain"],
        acceleration_filter=math.exp(-gains["acceleration_cutoff"] * period),
        use_current_loop=0.0 if loops is None else 1.0, period_s=period,
        passivity_control=1.0 if gains["passivity_control"] else 0.0, delay=float(delay),
        passivity_margin_counts=gains["margin_counts"],
        torque_per_current_N_m_per_A=joints["torque_per_current"],
        max_current_A=joints["max_current"], resistance_ohm=joints["resistance"],
        supply_V=joints["supply"], back_emf_compensation_V_s_per_rad=joints["back_emf"],
        viscous_compensation_N_m_s_per_rad=joints["viscous"],
        coulomb_compensation_N_m=joints["coulomb"], velocity_band_rad_per_s=joints["band"],
        user_stiffness_N_per_m=task["user_stiffness"],
        user_damping_N_s_per_m=task["user_damping"], motion_mass_kg=task["motion_mass"],
        motion_damping_N_s_per_m=task["motion_damping"],
        passivity_margin_m=task["margin"], position_quantum_rad=joints["quanta"],
        current_loop=packed_loops)


@nb.njit(cache=True, inline="always")
def _box(p, s, meas, a, n, m, aj, ax, s_prev_x):
    """The ends ``(lo, hi)`` of axis ``a``'s coming displacement, ``d_k -+ M_a``, by the
    1-DoF law's rule (:func:`.impedance_law.displacement_box`: an end that should be
    zero is zero, not its round-off)."""
    margin = p[offset_at(P_MARGIN, n, m, 0) + a]
    counts = p[_PC_COUNTS]
    a_dq = offset_at(P_DQ, n, m, 0)
    for j in range(n):
        margin += counts * abs(meas[aj + a * n + j]) * p[a_dq + j]
    return displacement_box(meas[ax + a] - s[s_prev_x + a], margin)


@nb.njit(cache=True, inline="always")
def _law(p, s, env, meas, out, n, m):
    """One tick on ``n`` joints and ``m`` task axes; every offset from
    :func:`.task_law.offset_at`."""
    ring_size = int(p[_DELAY]) + 1
    aqd = offset_at(M_JOINT_VELOCITY, n, m, 0)
    ai = offset_at(M_CURRENT, n, m, 0)
    afs = offset_at(M_FORCE, n, m, 0)
    ax = offset_at(M_TCP_POSITION, n, m, 0)
    av = offset_at(M_TCP_VELOCITY, n, m, 0)
    aj = offset_at(M_JACOBIAN, n, m, 0)
    ag = offset_at(M_GRAVITY_TORQUE, n, m, 0)
    s_prev_v = offset_at(S_PREV_V, n, m, ring_size)
    s_acc = offset_at(S_ACC, n, m, ring_size)
    s_grip = offset_at(S_GRIP, n, m, ring_size)
    s_started = offset_at(S_STARTED, n, m, ring_size)
    s_energy = offset_at(S_ENERGY, n, m, ring_size)
    s_tick = offset_at(S_TICK, n, m, ring_size)
    s_prev_x = offset_at(S_PREV_X, n, m, ring_size)
    s_ring = offset_at(S_RING, n, m, ring_size)
    s_res = offset_at(S_RESERVED, n, m, ring_size)
    o_env = offset_at(O_ENV, n, m, 0)
    o_force = offset_at(O_FORCE, n, m, 0)
    o_acc = offset_at(O_ACC, n, m, 0)
    if s[s_started] == 0.0:
        for a in range(m):
            s[s_grip + a] = meas[ax + a]
            s[s_prev_v + a] = meas[av + a]
            s[s_prev_x + a] = meas[ax + a]
        s[s_started] = 1.0
    aa = p[_A_ACC]
    period = p[_PERIOD]
    for a in range(m):
        v = meas[av + a]
        a_raw = (v - s[s_prev_v + a]) / period
        s[s_prev_v + a] = v
        s[s_acc + a] = aa * s[s_acc + a] + (1.0 - aa) * a_raw
        out[o_acc + a] = s[s_acc + a]

    planes_force_at(env, meas, ax, meas, av, out, o_env, m)

    # -- the passivity observer (always) and controller (when on): module docstring ----
    size = ring_size
    slot = int(s[s_tick]) % size
    ring = s_ring + slot * m
    for a in range(m):
        s[s_energy] -= s[ring + a] * (meas[ax + a] - s[s_prev_x + a])
    alpha = 0.0
    reserved = 0.0
    if p[_PC] > 0.0:
        budget = s[s_energy]
        for j in range(size):
            if j != slot:
                budget -= s[s_res + j]
        # w+ and w-: the most and least F_e gives out over the box d_k +- M
        w_hi = 0.0
        w_lo = 0.0
        for a in range(m):
            lo, hi = _box(p, s, meas, a, n, m, aj, ax, s_prev_x)
            fe = out[o_env + a]
            w_hi += max(fe * lo, fe * hi)
            w_lo += min(fe * lo, fe * hi)
        # the current limit: |lambda (J^T F_e)_j| <= n_r k_t I_max
        limit = math.inf
        a_tpc = offset_at(P_TPC, n, m, 0)
        a_imax = offset_at(P_IMAX, n, m, 0)
        for j in range(n):
            tj = 0.0
            for a in range(m):
                tj += meas[aj + a * n + j] * out[o_env + a]
            if tj != 0.0:
                limit = min(limit, p[a_tpc + j] * p[a_imax + j] / abs(tj))
        # the feasible lambda: [low, high] of the budget's set (module docstring)
        empty = False
        if budget >= 0.0:
            high = budget / w_hi if w_hi > 0.0 else math.inf
            low = budget / w_lo if w_lo < 0.0 else -math.inf
        elif w_hi < 0.0:
            low = budget / w_hi
            high = math.inf
        elif w_lo > 0.0:
            low = -math.inf
            high = budget / w_lo
        else:
            empty = True
            low = 0.0
            high = 0.0
        lam = 1.0
        worst_hi = True  # the corner that binds: w+'s (True) or w-'s
        binding = False
        if empty or low > limit or high < -limit:
            lam = 0.0
            worst_hi = empty or low > limit
            binding = True
        elif high < 1.0:
            if high < limit:
                lam = high
                worst_hi = high >= 0.0
                binding = True
            else:
                lam = limit
        elif low > 1.0:
            if low <= limit:
                lam = low
                worst_hi = True
                binding = True
            else:
                lam = limit
        elif limit < 1.0:
            lam = limit
        if binding:
            # Hannaford-Ryu's damper along the worst corner d_w of the box
            fd = 0.0
            dd = 0.0
            for a in range(m):
                lo, hi = _box(p, s, meas, a, n, m, aj, ax, s_prev_x)
                fe = out[o_env + a]
                d = hi if (fe * hi >= fe * lo) == worst_hi else lo
                fd += fe * d
                dd += d * d
            if dd > 0.0:
                alpha = (1.0 - lam) * fd * period / dd
        w_f = 0.0
        for a in range(m):
            lo, hi = _box(p, s, meas, a, n, m, aj, ax, s_prev_x)
            f = lam * out[o_env + a]
            out[o_env + a] = f
            w_f += max(f * lo, f * hi)
        reserved = max(0.0, w_f)
    for a in range(m):
        s[ring + a] = out[o_env + a]  # F_k: the port force commanded now
        s[s_prev_x + a] = meas[ax + a]
    s[s_res + slot] = reserved
    s[s_tick] += 1.0

    # -- the task-space force ------------------------------------------------------------
    g_env = p[_G_ENV]
    k_ff = p[_K_FF]
    a_ku = offset_at(P_KU, n, m, 0)
    a_bu = offset_at(P_BU, n, m, 0)
    a_mc = offset_at(P_MC, n, m, 0)
    a_bc = offset_at(P_BC, n, m, 0)
    for a in range(m):
        v = meas[av + a]
        f = g_env * out[o_env + a]
        f += p[a_ku + a] * (meas[ax + a] - s[s_grip + a]) + p[a_bu + a] * v
        f += p[a_mc + a] * s[s_acc + a] + p[a_bc + a] * v
        if k_ff != 0.0:  # F_s is NaN without a sensor: read only when used
            f += k_ff * meas[afs + a]
        out[o_force + a] = f

    # -- each joint: J^T F, the joint terms, the current and the voltage ----------------
    g_grav = p[_G_GRAV]
    use_loop = p[_LOOP] > 0.0
    a_tpc = offset_at(P_TPC, n, m, 0)
    a_imax = offset_at(P_IMAX, n, m, 0)
    a_r = offset_at(P_R, n, m, 0)
    a_u = offset_at(P_U, n, m, 0)
    a_emf = offset_at(P_EMF, n, m, 0)
    a_bf = offset_at(P_BF, n, m, 0)
    a_fc = offset_at(P_FC, n, m, 0)
    a_vb = offset_at(P_VB, n, m, 0)
    a_loops = offset_at(P_LOOPS, n, m, 0)
    s_loop = offset_at(S_LOOP, n, m, ring_size)
    o_duty = offset_at(O_DUTY, n, m, 0)
    o_torque = offset_at(O_TORQUE, n, m, 0)
    o_i_ref = offset_at(O_I_REF, n, m, 0)
    o_voltage = offset_at(O_VOLTAGE, n, m, 0)
    for j in range(n):
        qd = meas[aqd + j]
        tau = 0.0
        for a in range(m):
            tau += meas[aj + a * n + j] * out[o_force + a]
        tau += g_grav * meas[ag + j] + p[a_bf + j] * qd
        fc = p[a_fc + j]
        if fc != 0.0:
            r = qd / p[a_vb + j]
            tau += fc * (1.0 if r > 1.0 else (-1.0 if r < -1.0 else r))
        i_ref = tau / p[a_tpc + j]
        imax = p[a_imax + j]
        if i_ref > imax:
            i_ref = imax
        elif i_ref < -imax:
            i_ref = -imax
        u_ff = p[a_emf + j] * qd
        if use_loop:
            so = s_loop + j * CURRENT_LOOP_STATE_SIZE
            u = current_loop_step_at(p, a_loops + j * CURRENT_LOOP_SIZE,
                                     s[so:so + CURRENT_LOOP_STATE_SIZE], i_ref,
                                     meas[ai + j], u_ff)
        else:
            u = p[a_r + j] * i_ref + u_ff
        out[o_duty + j] = u / p[a_u + j]
        out[o_torque + j] = tau
        out[o_i_ref + j] = i_ref
        out[o_voltage + j] = u
    out[offset_at(O_ENERGY, n, m, 0)] = s[s_energy]
    out[offset_at(O_ALPHA, n, m, 0)] = alpha


@control_law_one_copy
def task_impedance_law(p, s, env, meas, out):
    """The law of the module docstring (signature of a control law): :func:`_law` with
    ``n`` and ``task`` from the address header."""
    _law(p, s, env, meas, out, int(p[A_JOINTS]), int(p[A_TASK]))


@control_law_one_copy
def task_impedance_law_one_joint(p, s, env, meas, out):
    """:func:`task_impedance_law` for one joint and one task axis only (the 1-DoF
    ``simulate`` on the n-joint tick; :func:`.task_law.kernel_for` picks it): ``n`` and
    ``task`` are constants, so the offsets and loops fold (bench/bench_exact_n1.py)."""
    _law(p, s, env, meas, out, 1, 1)
