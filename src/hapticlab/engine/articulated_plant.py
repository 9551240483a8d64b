"""The n-joint plant over one period: each joint's drive, and the mechanism's rigid body.

Per joint ``j`` (state ``q_j``, ``qd_j``, ``i_j``; rad, rad/s, A)::

    L_j di_j/dt = u_j - R_j i_j - k_e,j r_j qd_j
    tau_j       = r_j k_t,j i_j - b_j qd_j + tau_ext,j

and the mechanism (:mod:`hapticlab.mechanism.base`), the rotors reflected through
their ratios ``r_j`` (motor radians per joint radian) added to its mass matrix::

    (M(q) + diag(J_rotor,j r_j^2)) qdd + c(q, qd) + g(q) = tau

``u_j`` is the amplifier's voltage (its duty held over the period, zero-order hold,
:func:`hapticlab.device.amplifier.duty_to_voltage`), ``b_j`` the joint's viscous
damping (N m s/rad), ``tau_ext`` a joint torque held over the period (``J^T F`` of
an external force, the caller's). Unlike today's 1-DoF plant
(:func:`hapticlab.engine.tick.plant_period`) nothing here is linear: ``M``, ``c``
and ``g`` change with the posture, so there is no constant transition matrix.

**Integrator**, chosen by measurement (the error-vs-cost table: the engine's report,
``bench/bench_engine.py``, tests/test_articulated_plant.py). The period is cut into
``n_sub`` equal sub-steps ``h``; over each, one of:

* ``METHOD_RK4`` (the default): the classical fourth-order Runge-Kutta method on
  ``(q, qd, i)``. At 10 sub-steps of a 1 ms period it holds the PHANToM's free swing
  to ~1e-11 of its travel against DOP853, and one joint of constant inertia to 3e-13
  rad of today's exact ZOH; its polynomial of ``-h R/L`` (0.92 on the PHANToM's
  RE25) misses the current's fast transients by about 1e-6 of the current;
* ``METHOD_ETD4``: the exponential fourth-order Runge-Kutta method of Cox and
  Matthews ("Exponential time differencing for stiff systems", J. Comput. Phys.
  176, 2002, eqs. 26-29), the linear part ``-R_j / L_j`` of each joint's current
  integrated exactly, the rigid body by the same RK4 stages. Measured, it is the
  worse of the two here: its stage currents feed the mechanics errors of low
  stiff order (Hochbruck and Ostermann, SIAM J. Numer. Anal. 43(3), 2005), 2e5
  times RK4's position error on one joint, for the same four evaluations;
* ``METHOD_ETD2``: Cox and Matthews' second-order ETD2RK (two evaluations), for
  the cost comparison: half the cost, 5e4 times RK4's error.

* ``METHOD_SPLIT``: a multi-rate split (the speed gate's method; measured in
  ``bench/bench_ndof.py``): the mechanics are evaluated 4 times a *period*, at
  RK4's stages with the period as its step, and only the electrical part and the
  events are sub-stepped. The mechanics are split as
  ``qdd = s(q, qd, i) + M_0^-1 k_t r i``, ``M_0`` the mass matrix (rotors in) at the
  period's start: the fast current's torque goes through the constant ``M_0^-1``
  and is integrated in closed form over each sub-step; the slow rest ``s`` (which
  carries the change of ``M`` from ``M_0``) is sampled at the four stages (their
  currents in closed form over the stage, limited as the sub-steps will be) and
  integrated over the sub-steps as the quadratic in time through ``s_1``,
  ``(s_2 + s_3) / 2`` and ``s_4``. Over a sub-step the current obeys
  ``L di/dt = u - R i - k_e r qd`` with ``qd`` taken linear in time (its slope the
  sub-step's start acceleration): ``i``, its integral and its first moment are
  closed forms, so the current's fast transient is integrated exactly but for that
  velocity. Without current (the free swing) the scheme *is* RK4 with one step a
  period (tests/test_articulated_plant.py: 4.1e-10 of the travel against DOP853);
  driven, the back-EMF's linear velocity adds ~1e-7 rad (the PHANToM over 0.3 s;
  8e-8 of the travel on one joint against today's exact ZOH). The current limit is
  exact per sub-step (the end current is affine in the held voltage); dry friction
  uses ``G = h M_0^-1`` for the whole period. Departures from the thesis's 1-DoF
  plant: an approximation, not an exact ZOH, like every method here.

  **A device held still by its friction** (:func:`_held_period`), the split scheme's
  first test each period: where every joint is at rest (``qd = 0``) and has dry
  friction, nothing but the currents can change while the torque each joint's
  friction must hold, ``tau_j(t) = k_t r i_j(t) + tau_ext,j - g_j(q)`` (``c(q, 0) =
  0``, no damping at rest), stays below its static level: a still joint's winding
  obeys ``L di/dt = u - R i`` (no back-EMF), so ``i(t) = u/R + (i_0 - u/R) e^(-t R/L)``
  is monotone and ``tau_j(t)`` with it, and the test at the period's two ends,
  ``|tau_j| < level_j`` and ``|i_j| <= I_max``, holds it at every instant. The period
  is then exact: ``q`` and ``qd`` unchanged (bit for bit what the sub-steps' own
  still-joint branch gives), each sub-step's current the exact ZOH ``i + (1 - e^z)
  (u/R - i)`` (the same expression as that branch), the friction torque each sub-step
  the one that holds, ``k_t r`` times the sub-step's mean current plus ``tau_ext - g``
  (the static balance; the sub-steps' all-stuck trial gives ``G^-1 v_free``, the same
  to first order), no port work (``qd = 0``). One evaluation of ``g(q)`` a period
  instead of four and no sub-step of mechanics: the PHANToM plane run
  (examples/phantom_plane.toml) is at rest on 99% of its ticks. Where the test fails
  (a joint moving, or about to break away, or at its current limit) the period is the
  split scheme's above.

* ``METHOD_EXACT``, for a *linear, decoupled* mechanism only (``M`` constant and
  diagonal, ``c = 0``, ``g`` constant: :class:`hapticlab.mechanism.slider.Slider`; the
  set-up refuses it otherwise and chooses it by default where it holds,
  :mod:`hapticlab.engine.articulated_exact`): each joint is then the 1-DoF engine's
  linear plant in joint units, ``z_j = [q_j, qd_j, i_j]``::

      (M_jj + J_rotor r^2) qdd = k_t r i - (b_j + B_q,jj) qd - K_q,jj q + tau_j - g_j
      L di/dt = u - R i - k_e r qd

  (``K_q = J^T K J``, ``B_q = J^T B J`` the task-space hand's stiffness and damping at
  the joints, :mod:`hapticlab.engine.articulated_tick`; ``tau_j`` the held torque),
  discretised once by the set-up with the 1-DoF engine's code (:mod:`.discretize`,
  :mod:`.port_work`) into ``coef``'s exact columns, and stepped by the 1-DoF engine's own
  kernel, :func:`hapticlab.engine.linear_plant.linear_substeps`: the exact zero-order
  hold, the current limit, dry friction and the end stops per sub-step exactly as
  :func:`hapticlab.engine.tick.plant_period` does; no Runge-Kutta, no dynamics kernel.
  A one-joint device's exact plant *is* the 1-DoF plant.

Each evaluation of the rates calls the mechanism's fused ``dynamics`` kernel (``M``,
``c`` and ``g`` in one call, their sines and cosines shared;
:func:`hapticlab.mechanism.base.dynamics_kernel`) and solves for ``qdd`` by a
Cholesky factorisation of ``M`` (symmetric positive definite), written out as loops
over ``n`` that allocate nothing.

**The sub-step's events**, in today's order (:mod:`hapticlab.engine.tick`):

1. the amplifier's current limit (:mod:`hapticlab.device.amplifier`): where a
   joint's end current would pass ``+-I_max``, its voltage is moved by
   ``(bound - i_end) / gain`` (``gain = (1 - exp(-h R/L)) / R``, the end current per
   volt held over the sub-step with the velocity frozen) within the supply, and the
   sub-step is integrated again with those voltages. The velocity's response
   makes the end current miss the bound by a second-order amount (today's 1-DoF
   plant is exact there; this one is not);
2. dry friction per joint (:mod:`hapticlab.device.friction`), the Stribeck level at
   the sub-step's start velocity: the held friction torques ``f`` change the end
   velocities by ``-G f``, ``G`` the mobility below, about ``h M^-1`` (``M`` with the
   rotors, at the sub-step's last stage), and the positions by about ``-(h/2) G f``;
   ``f`` solves the box
   complementarity problem of :func:`resolve_dry_friction` joint by joint,
   projected Gauss-Seidel until it settles (at most :data:`FRICTION_SWEEPS` sweeps;
   it converges for a symmetric positive definite ``G``; one sweep where ``M`` does
   not couple the joints), after a first trial where every joint has friction: all
   stuck, ``f = G^-1 v_free`` by a Cholesky solve, the problem's one solution where
   every ``|f_j| <= level_j`` (:func:`_stick_all`; a device held still, the common
   case, needed ~8 sweeps of ``n`` divisions); a joint at rest at the sub-step's start
   that sticks ends exactly where it was, at rest, with the current of its still winding
   (``L di/dt = u - R i``: ``i + g (u - R i)``, ``g`` the method's end current per
   volt, RK4's ``(h/L)(1 + z/2 + z^2/6 + z^3/24)`` or the exact ``(1 - e^z)/R``,
   ``z = -h R/L``; its fixed point is ``u/R``).

   The end currents see the velocity friction removes, through the back-EMF, as
   today's exact 1-DoF plant's do (:func:`hapticlab.engine.tick.plant_period`, ``i
   -= f2 f``), and the velocities and positions the torque that change of current
   and of the damping's make within the sub-step. Joint ``j``'s velocity removed,
   ``dv_j = (h M^-1 f)_j``, grows over the sub-step as ``dv_j t / h`` (a held torque,
   a constant acceleration); ``L di/dt = -R i - k_e r (-dv_j t / h)`` then gives
   ``di_j(t) = (k_e r / L) t^2 phi_2(-a t) dv_j / h`` (``a = R/L``; ``int_0^t e^(-a (t
   - s)) s ds = t^2 phi_2(-a t)``): at the end ``(k_e r / L) h phi_2(z) dv_j``, the
   exact response to the ramp (each scheme's own but classical RK4's, which has its
   polynomial ``1/2 + z/6 + z^2/24`` of ``phi_2``: measured, the exact one is the
   closer to today's exact plant); over the sub-step ``int di = (k_e r / L) h^2
   phi_3(z) dv_j`` and ``int (h - t) di = (k_e r / L) h^3 phi_4(z) dv_j``. Their
   torque ``k_t r di`` and the damping's ``b dv_j t / h`` give back ``h M^-1 D_v dv``
   of the velocity and ``h M^-1 D_q dv`` of the position, ``D_v = b/2 + k_t r k_e r h
   phi_3(z) / L``, ``D_q = b h/6 + k_t r k_e r h^2 phi_4(z) / L`` (diagonal; a share
   ``h M^-1 D_v`` of ``dv``, 5e-5 on the Rice paddle and 1.4e-4 on the PHANToM's joint
   2 as one joint). So the friction problem is solved with the mobility ``G = h M^-1
   - h M^-1 D_v h M^-1`` (symmetric, positive definite while that share is below 1),
   to first order in that share: the end velocity ``v - G f``, the position ``- (h/2)
   dv + h M^-1 D_q dv`` and the current ``+ (k_e r / L) h phi_2(z) dv``. Where that
   moves the end current past ``+-I_max``, the voltage is moved once more by ``du =
   (bound - i_end) / g`` within the supply, as today's plant does, and the current's
   change ``du (1 - e^(-a t)) / R`` adds its torque's integral and first moment, ``k_t
   r du (h - h phi_1(z)) / R`` and ``k_t r du (h^2/2 - h^2 phi_2(z)) / R``, to the
   velocity and position through ``M^-1`` (and to the port work). Measured on one
   joint against today's exact plant (tests/test_as_articulated.py): with friction,
   the frictionless accuracy; before, friction's velocity change reached the current
   one sub-step late (a first-order error: 2.5e-6 m and 6.3e-5 A on the Rice paddle).

   Neglected: the second order in the share ``h M^-1 D_v``; the change of ``M``, ``c``
   and ``g`` that the friction's displacement makes; a still joint whose voltage the
   current limit moves gets the torque change's velocity too (it is then no longer
   exactly still);
3. the end stops per joint (:mod:`hapticlab.device.end_stops`): a sub-step that
   ends past a stop ends on it, its velocity into the stop removed (plastic); then
   the device's coupled limits ``a . q <= b`` (a parallelogram's ``q2 - q3``,
   :attr:`hapticlab.device.articulated.ArticulatedDevice.coupled_limits`), each a
   plastic impact on its coordinate ``a . q`` (:func:`_end_stops`).

**Port work.** ``drive[D_WORK, j]`` is joint ``j``'s actuator work over the period,
``int k_t,j r_j i_j qd_j dt``, integrated with the trajectory to the scheme's order
(:func:`_events`; tests/test_articulated_plant.py against DOP853 carrying the integral
as a state).

**Divergence.** The kernels use numpy's error model: RK4 past its stability bound
(``h R / L > 2.79``) overflows to a state that is not finite, with no exception, for
the caller to flag.

Not yet done (said where it matters): friction's exact n-joint complementarity
problem, and a joint's stop and a coupled limit solved together.

**Calling the mechanism.** :func:`articulated_step` takes its fused kernel as a
numba first-class function of the type :data:`DYNAMICS_TYPE`;
a mechanism without a fused kernel gets the composition of its three
(:func:`hapticlab.mechanism.base.dynamics_kernel`). The first tranche's three-kernel
call (``articulated_period``) is gone: each eager entry point compiles the whole
period once more (the n-joint plant's cold compile went from 165 s to 72 s of CPU
without it), and nothing but its own test called it. So every loop here is compiled and cached once
for all mechanisms (as the control laws are, :mod:`hapticlab.controllers.base`: a
kernel closed over or passed as a dispatcher keys numba's on-disk cache by an
object a later process cannot find).

**Speed** (``bench/bench_ndof.py``): every vector of a period is a row of the
caller's ``work``, addressed by its :data:`WORK_ROWS` offset, never an array view
inside the loops (a numba view is reference counted); the helpers a period calls per
stage are inlined (measured: a compiled call with a dozen array arguments cost about
0.2 us, against 0.03 us for a fused PHANToM evaluation); the mechanism's sines and
cosines are computed once per evaluation, not once per kernel; the period's voltages
from the duty once, not per sub-step; ``L/R`` kept beside ``R/L`` to spare the closed
forms their divisions. ``_substep`` stays a call (inlined, RK4's three integrations of
a sub-step would compile its four stages twelve times). The period's compiled functions
(:func:`articulated_step`, ``_substep``, ``_events`` and the helpers) are compiled without
numba's reference counting (``_nrt=False``, as numba's own sort kernels are): they allocate
nothing, and every array they touch is the caller's, alive for the call; with it, the
inlined helpers' array arguments and views cost an atomic increment and decrement each
per use, 27% of the period's time in a profile (``perf``) of the PHANToM plane run.

**Compile time.** The helpers are inlined by LLVM, not by numba: each is compiled once,
for its explicit signature, with ``forceinline=True`` (LLVM's ``alwaysinline``), and LLVM
copies its optimised body into each call site. numba's own inlining (``inline="always"``)
types and lowers the body again at every call site, and a compiled function called with
module constants (the ``W_*`` rows, ``True``) is compiled once per distinct value, numba
typing them as literals (``_events`` was compiled twice so). Plain calls (no
``forceinline``) are not inlined by LLVM here: measured, the split period's fixed cost
1.5 -> 2.2 us. ``_period`` and :func:`exact_period` are inlined by numba into
:func:`articulated_step`, and ``_split_period`` and ``_stepped_period`` are calls (one a
period), not inlined: LLVM's time on one function grows faster than its size, and the
tick and the batch optimise the step's code again in their modules (inlined there, the
articulated share's cold compile was 114 s, the tick 40 s; as calls 83 s, the tick 28 s).
Fewer levels of compiled calls, because numba links every callee's module into its
caller's and optimises and generates the whole again (``CPUCodeLibrary.finalize``), so
each level of compiled calls repeats the LLVM work of all below it. For the same reason
:func:`run_open_loop` calls the step through its address (:data:`STEP_TYPE`). Measured,
the plant's cold import (its own compile, CPU, fresh ``NUMBA_CACHE_DIR``, load 1-8):
92-146 s with numba's inlining, 37 s so; the results are the same to the bit (every
method, the PHANToM with friction, current limit, saturation and stops): the same
arithmetic in the same order.
``_events`` is a call too, not inlined: inlined, the split and the stepped periods each
compiled it (measured, cold, the plant's import: 104 s of CPU inlined, 77 s as a call;
the PHANToM plane run's plant by split 42-44 -> 40 ms of CPU, by RK4 124-129 -> 151-154
ms, old and new interleaved at a load average of 2.3). The split scheme holds ``M_0^-1``
itself for the period (:func:`_invert_factored`: ``n`` solves once), so that its many
``M_0^-1`` products (five a sub-step, nine more a period) are mat-vecs rather than two
triangular solves each, its mobility ``G`` is formed from it, and ``G``'s factor for the
all-stuck trial is made once a period, not once a sub-step (:func:`_factor_mobility`).

**Three joints, n fixed at compile time.** The general code reads ``n`` from ``z`` at run
time, so every loop over the joints is a loop of unknown trip count. For three joints
(the PHANToM, the Delta) the split period and its events are compiled once more from the
same source with ``n = 3`` a compile-time constant (:func:`_specialised`: the module's
globals copied with :data:`FIXED_N` ``= 3``; every inlined helper takes ``n`` as an
argument for this, :func:`_slow_acceleration` and :func:`_held_period` included), and
LLVM unrolls the loops through the inlined helpers. The arithmetic and its order are the
same, so are the results, to the bit (tests/test_split_fixed_n.py against a fixture of
the general code, tests/golden/split_phantom.npz). Measured on the 10 s PHANToM run with a
moving hand (``bench/bench_articulated_tick.py``, its ``moving`` case; the whole run,
CPU, least of 5, alternated with the general code, load 2-5 on 2 cores): 47.4-50.8 ->
27.3-30.2 ms (~5.0 -> ~2.9 us a tick); the plane run's held periods (``_held_period``
with ``n = 3`` passed as a constant) 11.2-11.3 -> 10.5-11.3 ms (within the noise).
:func:`_events` stays a call in the variant: inlined (LLVM's alwaysinline) the moving
run measured the same, alternated (31.1-33.4 against 31.7-33.6 ms), for a longer compile.
Another ``n`` is one more line (``_specialised(n)``) and one more branch in
:func:`_period`; each costs a compile of the split period and its events at the plant's
cold compile (the two-joint five-bar does not run the split scheme by default).

**Three joints in locals** (issue 20, tranche 10). Unrolled, the variant still kept every
value of the period in rows of ``work``: numba cannot prove that ``z``, ``work``, ``M``,
``coef`` and ``drive`` do not overlap, so every store could change any of them, every
value went through memory, and nothing was hoisted out of the sub-step loop. The step's
3-joint branch now calls :func:`_split_period_3`, the split period and its events written
out for 3 joints with the period's values in locals (scalars and small tuples: ``M_0``'s
factor and inverse, the slow acceleration's quadratic, ``G`` and its factor, the
sub-step's end state, the drive's sums; ``z`` and ``drive`` written once, at the period's
end), its helpers the 3-joint forms of the general ones (:func:`_cholesky_3`,
:func:`_inverse_times_3`, ...). The same operations in the same order, so the same
results, to the bit: tests/test_split_fixed_n.py (the PHANToM, against the fixture of the
general code) and tests/test_split_period_3.py (the Falcon's delta, whose mass matrix
couples every joint, where the PHANToM's ``M_01 = M_02 = 0`` hides those terms; a fixture
of the general period, sliding and sticking). Measured (``bench/bench_articulated_tick.py``,
the moving run's inputs replayed, every period the full scheme, interleaved in one
process, least of 7, load 2-2.6 on 2 cores): the general code 5.09 us a period, the
variant 2.19, in locals 1.37; a sub-step 0.109 -> 0.059 us and a period's fixed part
1.06 -> 0.80 us (the same replay at 1 and 10 sub-steps, load ~1.9). Where the rest goes:
the fixed part is the four evaluations of the mechanism through its address and their four
3x3 Cholesky factorisations (three square roots and three divisions in series each), the
inverse, ``G`` and its factor and six closed-form stage currents; a sub-step of a sliding
PHANToM is mostly the friction problem's Gauss-Seidel sweeps (3.3 a sub-step on the moving
run, three divisions each, in series) after the all-stuck trial has failed.
:data:`_split_period_n3` is kept, compiled only where used (the bench's comparison).

**Compiled on first use, not at import** (:func:`_deferred`, for every function here with
a declared signature, the 3-joint variant among them): each is compiled for its signature
alone, or loaded from numba's disk cache, at its first use (a call from Python, a compiled
caller typed against it, a first-class function's address: a run's set-up takes the
step's), then closed to other types, as an eager ``nb.njit(signature)`` is
(tests/test_plant_deferred_compile.py). The live ``sim`` device (n = 1, the exact path)
imports this module and calls only :func:`electrical_coefficients`, in its set-up; the
eager signatures loaded all of the plant at every process start. Measured, warm cache
(``python -X importtime``, load 2-6 on 2 cores): this module's own import 0.47-0.78 s ->
0.03 s, ``hapticlab.runtime.sim_device``'s 2.0-2.7 s -> 1.1-1.2 s. Where it is used, the
first use pays the load instead: :func:`articulated_step` and its callees ~0.7 s, at the
set-up of the process's first n-joint run (its step's address), never inside a tick.
"""

from __future__ import annotations

import math
import types as pytypes

import numba as nb
import numpy as np
from numba import types
from numba.extending import overload

from ..device.amplifier import duty_to_voltage
from ..device.friction import dry_friction_level, resolve_dry_friction
from ..layout import Layout
from .linear_plant import MODEL_SIZE, linear_substeps

READONLY_VECTOR = types.Array(types.float64, 1, "C", readonly=True)
VECTOR = types.float64[::1]
MATRIX = types.float64[:, ::1]
#: ``mass_matrix(p, q, M)``, ``bias_torque(p, q, qd, c)``, ``gravity_torque(p, q, g)``
MASS_MATRIX_TYPE = types.FunctionType(types.void(READONLY_VECTOR, VECTOR, MATRIX))
BIAS_TORQUE_TYPE = types.FunctionType(types.void(READONLY_VECTOR, VECTOR, VECTOR, VECTOR))
GRAVITY_TORQUE_TYPE = types.FunctionType(types.void(READONLY_VECTOR, VECTOR, VECTOR))
#: the fused ``dynamics(p, q, qd, M, c, g)`` (:class:`hapticlab.mechanism.base.MechanismKernels`)
DYNAMICS_TYPE = types.FunctionType(
    types.void(READONLY_VECTOR, VECTOR, VECTOR, MATRIX, VECTOR, VECTOR))
#: the period's ``kernels``: ``(dynamics,)``
KERNELS = types.UniTuple(DYNAMICS_TYPE, 1)

#: the integrators (see the module's docstring)
METHOD_RK4, METHOD_ETD4, METHOD_ETD2, METHOD_SPLIT, METHOD_EXACT = 0, 1, 2, 3, 4
METHODS = {"rk4": METHOD_RK4, "etd4": METHOD_ETD4, "etd2": METHOD_ETD2, "split": METHOD_SPLIT,
           "exact": METHOD_EXACT}
#: mechanism evaluations per sub-step, by method (the split scheme's are per tick:
#: :func:`evaluations_per_tick`)
EVALUATIONS = {METHOD_RK4: 4, METHOD_ETD4: 4, METHOD_ETD2: 2}


def evaluations_per_tick(method: int, n_sub: int) -> int:
    """The mechanism evaluations (``M``, ``c``, ``g`` and a Cholesky solve) one period
    costs, without the current limit's re-integrations; the split scheme's held period
    (a device held still by its friction, :func:`_held_period`) costs one."""
    if method == METHOD_EXACT:
        return 0  # a linear mechanism: its M and g are in the joints' transition matrices
    if method == METHOD_SPLIT:
        return 4
    return EVALUATIONS[method] * n_sub
#: at most this many Gauss-Seidel sweeps of the per-joint friction problem (it stops
#: once no torque changes by more than 1e-15 of the largest level)
FRICTION_SWEEPS = 60
#: the number of joints the general code reads from its state ``z`` (0); a variant that
#: :func:`_specialised` makes sees its own fixed ``n`` in its place, a compile-time
#: constant, so that LLVM unrolls every loop over the joints of the period's code
FIXED_N = 0


#: the columns of the joint table ``joint_p`` (one row per joint), SI units
JOINT_TABLE = Layout.declare(
    ("resistance_ohm", (), "the winding's resistance R"),
    ("inductance_H", (), "the winding's inductance L"),
    ("emf_V_s_per_rad", (), "the back-EMF constant k_e, per motor radian per second"),
    ("torque_N_m_per_A", (), "the torque constant k_t, at the motor"),
    ("ratio", (), "the transmission's ratio r, motor radians per joint radian"),
    ("rotor_inertia_kg_m2", (), "the rotor's inertia, at the motor"),
    ("damping_N_m_s_per_rad", (), "the joint's viscous damping b"),
    ("supply_voltage_V", (), "the amplifier's supply"),
    ("max_current_A", (), "the amplifier's current limit I_max"),
    ("coulomb_friction_N_m", (), "dry friction's Coulomb level"),
    ("static_friction_N_m", (), "dry friction's static level"),
    ("stribeck_velocity_rad_per_s", (), "the Stribeck curve's velocity"),
    ("lower_end_stop_rad", (), "the joint's lower end stop"),
    ("upper_end_stop_rad", (), "the joint's upper end stop"),
    name="n-joint plant: joint table columns")
_JT = JOINT_TABLE.sized()
JOINT_FIELDS = _JT.names
JOINT_PARAM_SIZE = _JT.size
# module-level ints, compile-time constants to numba
J_R, J_L, J_KE, J_KT, J_RATIO = (
    _JT.offset("resistance_ohm"), _JT.offset("inductance_H"), _JT.offset("emf_V_s_per_rad"),
    _JT.offset("torque_N_m_per_A"), _JT.offset("ratio"))
J_ROTOR, J_DAMPING, J_SUPPLY, J_IMAX = (
    _JT.offset("rotor_inertia_kg_m2"), _JT.offset("damping_N_m_s_per_rad"),
    _JT.offset("supply_voltage_V"), _JT.offset("max_current_A"))
J_COULOMB, J_STATIC, J_STRIBECK = (
    _JT.offset("coulomb_friction_N_m"), _JT.offset("static_friction_N_m"),
    _JT.offset("stribeck_velocity_rad_per_s"))
J_LOWER, J_UPPER = _JT.offset("lower_end_stop_rad"), _JT.offset("upper_end_stop_rad")

#: the rows of the state ``z`` (3, n), each a row of n joints
STATE = Layout.declare(
    ("position_rad", (), "q (m for a linear joint)"),
    ("velocity_rad_per_s", (), "qd"),
    ("current_A", (), "the winding's current i"),
    name="n-joint plant: state rows")
_ST = STATE.sized()
STATE_ROWS = _ST.names
Z_Q, Z_V, Z_I = (_ST.offset("position_rad"), _ST.offset("velocity_rad_per_s"),
                 _ST.offset("current_A"))

#: the rows of a period's ``drive`` (rows, n): means over the sub-steps, flags, and the
#: actuator's work over the period
DRIVE = Layout.declare(
    ("voltage_V", (), "the amplifier's voltage, mean over the sub-steps"),
    ("friction_N_m", (), "the dry friction torque, mean over the sub-steps"),
    ("saturated", (), "1.0 where the duty passed the supply"),
    ("current_limited", (), "1.0 where the current limit moved the voltage"),
    ("end_stop", (), "1.0 where an end stop or a coupled limit moved the joint"),
    ("port_work_J", (), "the actuator's work over the period, int k_t r i qd dt"),
    name="n-joint plant: drive rows")
_DR = DRIVE.sized()
DRIVE_ROWS = _DR.names
D_VOLTAGE, D_FRICTION, D_SATURATED, D_LIMITED, D_END_STOP, D_WORK = (
    _DR.offset(name) for name in DRIVE_ROWS)

#: the columns of the electrical coefficients ``coef`` (one row per joint), for ``h``
#: (:func:`electrical_coefficients` says what each is)
COEF = Layout.declare(
    ("E", (), "e^z, z = -h R/L"), ("E_half", (), "e^(z/2)"),
    ("Q_half", (), "(h/2) phi_1(z/2), s"), ("f1", (), "ETD4's f1, s"),
    ("f2", (), "ETD4's f2, s"), ("f3", (), "ETD4's f3, s"), ("Q_full", (), "h phi_1(z), s"),
    ("phi2_h", (), "h phi_2(z), s"), ("gain_A_per_V", (), "the end current per volt held"),
    ("rk4_gain_A_per_V", (), "RK4's own end current per volt held"),
    ("inv_L", (), "1/L, 1/H"), ("R_over_L", (), "R/L, 1/s"),
    ("emf_ratio", (), "k_e r, V s/rad"), ("torque_ratio", (), "k_t r, N m/A"),
    ("rotor_reflected", (), "J_rotor r^2, kg m^2"), ("L_over_R", (), "L/R, s"),
    ("friction_current_A_s_per_rad", (), "end current per rad/s friction removes"),
    ("friction_velocity_drag_N_m_s_per_rad", (), "D_v"),
    ("friction_position_drag_N_m_s2_per_rad", (), "D_q"),
    name="n-joint plant: electrical coefficients")
_CO = COEF.sized()
COEF_FIELDS = _CO.names
(C_E, C_E2, C_Q2, C_F1, C_F2, C_F3, C_Q1, C_P2, C_GAIN, C_GAIN_RK4,
 C_INV_L, C_R_L, C_EMF, C_TORQUE, C_ROTOR, C_L_R, C_FRIC_I, C_DRAG_V,
 C_DRAG_Q) = (_CO.offset(name) for name in COEF_FIELDS)
#: :data:`METHOD_EXACT`'s columns of ``coef``, after :data:`COEF_FIELDS`: each joint's
#: exact model, :data:`hapticlab.engine.linear_plant.MODEL_SIZE` numbers in the order of
#: :func:`hapticlab.engine.linear_plant.model_of` (its parameters, its sub-step's
#: transition, its port-work form), written by
#: :func:`hapticlab.engine.articulated_exact.exact_coefficients`
C_EXACT = _CO.size
#: the width of a ``coef`` table that serves every method
COEF_SIZE = C_EXACT + MODEL_SIZE

#: the rows of the scratch ``work`` (rows, n), then an (n, n) block: every vector the
#: period needs is a row here, addressed by these offsets (no array views in the loops:
#: each costs numba two atomic reference counts)
_WORK_ROW_NAMES = (
    "q_stage", "v_stage", "i_stage", "bias", "gravity", "rhs",
    "dq1", "dv1", "ni1", "dq2", "dv2", "ni2", "dq3", "dv3", "ni3", "dq4", "dv4", "ni4",
    "i_a", "voltage_held", "voltage", "q_end", "v_end", "i_end", "friction", "level",
    "free_velocity", "bound", "u_first", "i_first", "x", "di", "dm", "ki", "km",
    "i_half", "int_half", "power", "limit_a", "limit_w", "friction_pivot",
    "inverse_mass_diagonal")
WORK = Layout.declare(
    *((name, ()) for name in _WORK_ROW_NAMES),
    ("block", ("n",), "n rows: the friction's mobility G (and its factor), the split "
                      "scheme's stage mass matrix"),
    name="n-joint plant: scratch rows")
_WK = WORK.sized(n=1)
WORK_ROWS = _WORK_ROW_NAMES
WORK_SIZE = _WK.offset("block")
(W_QS, W_VS, W_IS, W_C, W_G, W_RHS,
 W_DQ1, W_DV1, W_NI1, W_DQ2, W_DV2, W_NI2, W_DQ3, W_DV3, W_NI3, W_DQ4, W_DV4, W_NI4,
 W_IA, W_U0, W_U, W_QE, W_VE, W_IE, W_F, W_LEVEL,
 W_FREE, W_BOUND, W_U_FIRST, W_I_FIRST, W_X, W_DI, W_DM, W_KI, W_KM,
 W_IHALF, W_INTHALF, W_POWER, W_LIMA, W_LIMW, W_PIVOT, W_MINV) = (
    _WK.offset(name) for name in _WORK_ROW_NAMES)
# the split scheme's slow accelerations s1..s4 (then the quadratic's coefficients in s2, s3)
W_S1, W_S2, W_S3, W_S4 = W_DV1, W_DV2, W_DV3, W_DV4


def pack_joints(**columns) -> np.ndarray:
    """The joint table ``(n, JOINT_PARAM_SIZE)`` from one sequence per field of
    :data:`JOINT_FIELDS` (all required, each of length n)."""
    missing = [name for name in JOINT_FIELDS if name not in columns]
    unknown = [name for name in columns if name not in JOINT_FIELDS]
    if missing or unknown:
        raise ValueError(f"pack_joints: missing {missing}, unknown {unknown}; the fields are "
                         f"{', '.join(JOINT_FIELDS)}")
    arrays = [np.atleast_1d(np.asarray(columns[name], dtype=float)) for name in JOINT_FIELDS]
    n = arrays[0].size
    if any(a.size != n for a in arrays):
        raise ValueError("pack_joints: every field needs one value per joint")
    return np.ascontiguousarray(np.stack(arrays, axis=1))


@nb.njit(cache=True)
def _phi(z):
    """``phi_1, phi_2, phi_3`` of ``z``: ``phi_k(z) = sum_m z^m / (m + k)!`` (the series
    where ``|z| <= 1``, where the closed forms cancel; else the recursion
    ``phi_(k+1) = (phi_k - 1/k!) / z``)."""
    if abs(z) <= 1.0:
        p1 = p2 = p3 = 0.0
        term = 1.0  # z^m / m!
        for m in range(30):
            p1 += term / (m + 1)
            p2 += term / ((m + 1) * (m + 2))
            p3 += term / ((m + 1) * (m + 2) * (m + 3))
            term *= z / (m + 1)
        return p1, p2, p3
    p1 = (math.exp(z) - 1.0) / z
    p2 = (p1 - 1.0) / z
    p3 = (p2 - 0.5) / z
    return p1, p2, p3


def _deferred(signature, **options):
    """``nb.njit(signature, **options)`` with its compile, or its load from numba's disk
    cache, moved from the import to the first use: the first call from Python, the first
    compiled caller typed against it (a caller loaded from its own cache needs none: its
    machine code holds its callees'), or the first address taken of it as a first-class
    function (:class:`hapticlab.compiled.CompiledFunction`, a run's set-up). Then it is
    compiled for ``signature`` alone and closed to other types, as an eager
    ``nb.njit(signature)`` is. Why: the live ``sim`` device (n = 1, the exact path)
    imports this module and calls only :func:`electrical_coefficients`, in its set-up,
    while the eager signatures loaded every function here at every process start
    (~0.75 s of the import; the report of issue 20, tranche 9, has the figures)."""

    def decorate(fn):
        dispatcher = nb.njit(**options)(fn)
        if not hasattr(dispatcher, "disable_compile"):  # NUMBA_DISABLE_JIT: the function
            return dispatcher

        def ensure():
            if dispatcher._can_compile:
                dispatcher.compile(signature)
                dispatcher.disable_compile()

        typing, compile_result = dispatcher.get_call_template, dispatcher.get_compile_result

        def get_call_template(args, kws):  # a compiled caller's typing
            ensure()
            return typing(args, kws)

        def get_compile_result(sig):  # a first-class function's address
            ensure()
            return compile_result(sig)

        def compile_for_args(*args, **kws):  # a call from Python without a match yet
            # numba calls what this returns with the call's arguments: the dispatcher
            # again, now closed to other types (it converts the arguments, or says why not)
            ensure()
            return dispatcher

        dispatcher.get_call_template = get_call_template
        dispatcher.get_compile_result = get_compile_result
        dispatcher._compile_for_args = compile_for_args
        dispatcher.deferred_signature = signature
        return dispatcher

    return decorate


@_deferred(types.void(MATRIX, types.float64, MATRIX), cache=True)
def electrical_coefficients(joint_p, h, coef):
    """Each joint's ETD coefficients for a sub-step ``h`` (s) into ``coef`` (n, COEF):
    ``z = -h R/L``; Cox and Matthews' ``E = e^z``, ``E_half = e^(z/2)``,
    ``Q_half = (h/2) phi_1(z/2)``, ``f1 = h (phi_1 - 3 phi_2 + 4 phi_3)``,
    ``f2 = h (phi_2 - 2 phi_3)``, ``f3 = h (4 phi_3 - phi_2)``; ETD2's ``h phi_1(z)``
    and ``h phi_2(z)``; the end current per volt held, ``(1 - e^z) / R``; and the
    drive's constants the rates read (``1/L``, ``R/L``, ``k_e r``, ``k_t r``,
    ``J_rotor r^2``, ``L/R``); for dry friction (the module docstring's step 2) the
    end current per rad/s that a torque held over the sub-step removes, ``k_e r h
    phi_2(z) / L``, and the drags ``D_v = b/2 + k_t r k_e r h phi_3(z) / L`` and ``D_q
    = b h/6 + k_t r k_e r h^2 phi_4(z) / L``."""
    for j in range(joint_p.shape[0]):
        R = joint_p[j, J_R]
        L = joint_p[j, J_L]
        z = -h * R / L
        p1, p2, p3 = _phi(z)
        q1, _q2, _q3 = _phi(0.5 * z)
        coef[j, C_E] = math.exp(z)
        coef[j, C_E2] = math.exp(0.5 * z)
        coef[j, C_Q2] = 0.5 * h * q1
        coef[j, C_F1] = h * (p1 - 3.0 * p2 + 4.0 * p3)
        coef[j, C_F2] = h * (p2 - 2.0 * p3)
        coef[j, C_F3] = h * (4.0 * p3 - p2)
        coef[j, C_Q1] = h * p1
        coef[j, C_P2] = h * p2
        coef[j, C_GAIN] = h * p1 / L
        # RK4's own: its stability polynomial's (R(z) - 1) / z, times h / L
        coef[j, C_GAIN_RK4] = h / L * (1.0 + z / 2.0 + z * z / 6.0 + z * z * z / 24.0)
        r = joint_p[j, J_RATIO]
        coef[j, C_INV_L] = 1.0 / L
        coef[j, C_R_L] = R / L
        coef[j, C_L_R] = L / R
        coef[j, C_EMF] = joint_p[j, J_KE] * r  # back-EMF per joint velocity (V s/rad)
        coef[j, C_TORQUE] = joint_p[j, J_KT] * r  # joint torque per ampere (N m/A)
        coef[j, C_ROTOR] = joint_p[j, J_ROTOR] * r * r  # the rotor at the joint (kg m^2)
        # the end current per unit of velocity that a torque held over the sub-step
        # removes by its end, ramped linearly (the module docstring's step 2)
        coef[j, C_FRIC_I] = coef[j, C_EMF] * h * p2 / L
        # the torque that change of current and the damping's make within the sub-step,
        # per rad/s removed: integrated (velocity) and its first moment (position)
        if abs(z) <= 1.0:
            p4 = 0.0
            term = 1.0
            for m in range(30):
                p4 += term / ((m + 1) * (m + 2) * (m + 3) * (m + 4))
                term *= z / (m + 1)
        else:
            p4 = (p3 - 1.0 / 6.0) / z
        b = joint_p[j, J_DAMPING]
        coupling = coef[j, C_TORQUE] * coef[j, C_EMF] / L
        coef[j, C_DRAG_V] = 0.5 * b + coupling * h * p3
        coef[j, C_DRAG_Q] = b * h / 6.0 + coupling * h * h * p4


@_deferred(types.void(MATRIX, types.int64), cache=True, error_model="numpy", _nrt=False,
         forceinline=True)
def _cholesky(M, n):
    """Overwrite ``M``'s lower triangle (symmetric positive definite) by its Cholesky
    factor ``F`` (``M = F F^T``), with the *reciprocals* of ``F``'s diagonal on the
    diagonal (a division costs several multiplications). A zero or negative pivot (a
    diverged run's) gives inf or NaN, never an exception: the caller sees a state that
    is not finite."""
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= M[j, k] * M[j, k]
        inv_d = 1.0 / math.sqrt(s)
        M[j, j] = inv_d
        for r in range(j + 1, n):
            t = M[r, j]
            for k in range(j):
                t -= M[r, k] * M[j, k]
            M[r, j] = t * inv_d


@_deferred(types.void(MATRIX, MATRIX, types.int64, types.int64, types.int64),
         cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _factor_solve(F, W, rb, rx, n):
    """``W[rx] = (F F^T)^-1 W[rb]``, ``F`` the factor of :func:`_cholesky` (the rows
    may be the same)."""
    for r in range(n):
        t = W[rb, r]
        for k in range(r):
            t -= F[r, k] * W[rx, k]
        W[rx, r] = t * F[r, r]
    for r in range(n - 1, -1, -1):
        t = W[rx, r]
        for k in range(r + 1, n):
            t -= F[k, r] * W[rx, k]
        W[rx, r] = t * F[r, r]


@_deferred(types.void(MATRIX, MATRIX, types.int64), cache=True, error_model="numpy", _nrt=False,
         forceinline=True)
def _invert_factored(M, work, n):
    """The split scheme's ``M_0^-1`` from the factor of :func:`_cholesky` in ``M``, by
    ``n`` column solves: its strict upper triangle into ``M``'s (the factor is the lower
    triangle, which the solves read; the upper is free), its diagonal into
    ``work[W_MINV]`` (rows ``W_RHS`` and ``W_C`` are scratch). The period's many
    ``M_0^-1`` products are then mat-vecs (:func:`_inverse_times`), not two triangular
    solves each."""
    for c in range(n):
        for r in range(n):
            work[W_RHS, r] = 0.0
        work[W_RHS, c] = 1.0
        _factor_solve(M, work, W_RHS, W_C, n)
        work[W_MINV, c] = work[W_C, c]
        for r in range(c):
            M[r, c] = work[W_C, r]


@_deferred(types.void(MATRIX, MATRIX, types.int64, types.int64, types.int64),
         cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _inverse_times(M, work, rb, rx, n):
    """``work[rx] = M_0^-1 work[rb]`` (rows distinct), ``M_0^-1`` as
    :func:`_invert_factored` left it (symmetric: its strict upper triangle in ``M``, its
    diagonal in ``work[W_MINV]``)."""
    for r in range(n):
        t = work[W_MINV, r] * work[rb, r]
        for k in range(r):
            t += M[k, r] * work[rb, k]
        for k in range(r + 1, n):
            t += M[r, k] * work[rb, k]
        work[rx, r] = t


def _evaluate(kernels, mech_p, qv, vv, M, cv, gv):
    """``M(q)``, ``c(q, v)``, ``g(q)`` at the stage rows ``qv``, ``vv``: ``kernels`` is
    ``(dynamics,)``, the fused kernel, or ``(mass_matrix, bias_torque,
    gravity_torque)``, called in turn (the three-kernel form; no entry point uses it now). Chosen
    when numba compiles the caller (:func:`_overload_evaluate`), not at run time; this
    body is the same in Python (``NUMBA_DISABLE_JIT``)."""
    if len(kernels) == 1:
        kernels[0](mech_p, qv, vv, M, cv, gv)
    else:
        kernels[0](mech_p, qv, M)
        kernels[1](mech_p, qv, vv, cv)
        kernels[2](mech_p, qv, gv)


@overload(_evaluate, inline="always")
def _overload_evaluate(kernels, mech_p, qv, vv, M, cv, gv):
    if len(kernels) == 1:
        def fused(kernels, mech_p, qv, vv, M, cv, gv):
            kernels[0](mech_p, qv, vv, M, cv, gv)
        return fused

    def three(kernels, mech_p, qv, vv, M, cv, gv):
        kernels[0](mech_p, qv, M)
        kernels[1](mech_p, qv, vv, cv)
        kernels[2](mech_p, qv, gv)
    return three


@_deferred(types.void(KERNELS, READONLY_VECTOR, MATRIX, MATRIX, VECTOR, MATRIX, MATRIX, VECTOR,
                    VECTOR, VECTOR, VECTOR, types.int64, types.int64, types.int64, types.float64),
         cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _rates(kernels, mech_p, joint_p, coef, tau_ext, M, work, qv, vv, cv, gv, r_dq, r_dv, r_ni,
           weight):
    """The rates at the stage state ``work[W_QS, W_VS, W_IS]``: ``dq = v``, ``dv = qdd``,
    ``ni`` the current's forcing ``(u - k_e r v) / L`` (its linear part ``-R i / L`` left
    to the method); the motors' power ``k_t r i v`` times the quadrature's ``weight``
    added to ``work[W_POWER]``."""
    n = work.shape[1]
    _evaluate(kernels, mech_p, qv, vv, M, cv, gv)
    for j in range(n):
        M[j, j] += coef[j, C_ROTOR]
        v = work[W_VS, j]
        torque = coef[j, C_TORQUE] * work[W_IS, j]
        work[W_RHS, j] = (torque - joint_p[j, J_DAMPING] * v + tau_ext[j] - work[W_C, j]
                          - work[W_G, j])
        work[r_dq, j] = v
        work[r_ni, j] = (work[W_U, j] - coef[j, C_EMF] * v) * coef[j, C_INV_L]
        work[W_POWER, j] += weight * torque * v
    _cholesky(M, n)
    _factor_solve(M, work, W_RHS, r_dv, n)


@_deferred(types.void(types.int64, KERNELS, READONLY_VECTOR, MATRIX, MATRIX, types.float64, MATRIX,
                    VECTOR, MATRIX, MATRIX, VECTOR, VECTOR, VECTOR, VECTOR),
         cache=True, error_model="numpy", _nrt=False)
def _substep(method, kernels, mech_p, joint_p, coef, h, z, tau_ext, M, work, qv, vv, cv, gv):
    """One sub-step from ``z`` with the voltages ``work[W_U]`` held: the end state into
    ``work[W_QE], work[W_VE], work[W_IE]`` (``z`` is left as it is), and the motors'
    work over it by the method's own quadrature of ``k_t r i v`` into
    ``work[W_POWER]`` (J: the augmented state ``w' = k_t r i v`` through the same
    stages)."""
    n = z.shape[1]
    for j in range(n):
        work[W_QS, j] = z[Z_Q, j]
        work[W_VS, j] = z[Z_V, j]
        work[W_IS, j] = z[Z_I, j]
        work[W_POWER, j] = 0.0
    _rates(kernels, mech_p, joint_p, coef,
           tau_ext, M, work, qv, vv, cv, gv, W_DQ1, W_DV1, W_NI1, 1.0)
    if method == METHOD_ETD2:
        # ETD2RK: a = E y + h phi1 N(y); y+ = a + h phi2 (N(a) - N(y))
        for j in range(n):
            work[W_QS, j] = z[Z_Q, j] + h * work[W_DQ1, j]
            work[W_VS, j] = z[Z_V, j] + h * work[W_DV1, j]
            work[W_IS, j] = coef[j, C_E] * z[Z_I, j] + coef[j, C_Q1] * work[W_NI1, j]
        _rates(kernels, mech_p, joint_p, coef, tau_ext, M, work, qv, vv, cv, gv, W_DQ2, W_DV2,
               W_NI2, 1.0)
        for j in range(n):
            work[W_QE, j] = work[W_QS, j] + 0.5 * h * (work[W_DQ2, j] - work[W_DQ1, j])
            work[W_VE, j] = work[W_VS, j] + 0.5 * h * (work[W_DV2, j] - work[W_DV1, j])
            work[W_IE, j] = work[W_IS, j] + coef[j, C_P2] * (work[W_NI2, j] - work[W_NI1, j])
            work[W_POWER, j] *= 0.5 * h  # the trapezoid over the two stages
        return
    etd = method == METHOD_ETD4
    half = 0.5 * h
    # stage a
    for j in range(n):
        work[W_QS, j] = z[Z_Q, j] + half * work[W_DQ1, j]
        work[W_VS, j] = z[Z_V, j] + half * work[W_DV1, j]
        i0 = z[Z_I, j]
        if etd:
            ia = coef[j, C_E2] * i0 + coef[j, C_Q2] * work[W_NI1, j]
        else:
            ia = i0 + half * (work[W_NI1, j] - coef[j, C_R_L] * i0)
        work[W_IS, j] = ia
        work[W_IA, j] = ia  # stage a's current: stage c and RK4's last slopes read it
    _rates(kernels, mech_p, joint_p, coef,
           tau_ext, M, work, qv, vv, cv, gv, W_DQ2, W_DV2, W_NI2, 2.0)
    # stage b (ETD's b = E_half i0 + Q_half N(a); RK4's i0 + h/2 k2)
    for j in range(n):
        work[W_QS, j] = z[Z_Q, j] + half * work[W_DQ2, j]
        work[W_VS, j] = z[Z_V, j] + half * work[W_DV2, j]
        if etd:
            work[W_IS, j] = coef[j, C_E2] * z[Z_I, j] + coef[j, C_Q2] * work[W_NI2, j]
        else:
            work[W_IS, j] = z[Z_I, j] + half * (work[W_NI2, j]
                                                 - coef[j, C_R_L] * work[W_IS, j])
    _rates(kernels, mech_p, joint_p, coef,
           tau_ext, M, work, qv, vv, cv, gv, W_DQ3, W_DV3, W_NI3, 2.0)
    # stage c (ETD's c = E_half a + Q_half (2 N(b) - N(y)); RK4's y + h k3)
    for j in range(n):
        work[W_QS, j] = z[Z_Q, j] + h * work[W_DQ3, j]
        work[W_VS, j] = z[Z_V, j] + h * work[W_DV3, j]
        if etd:
            work[W_IS, j] = coef[j, C_E2] * work[W_IA, j] + coef[j, C_Q2] * (
                2.0 * work[W_NI3, j] - work[W_NI1, j])
        else:
            work[W_IS, j] = z[Z_I, j] + h * (work[W_NI3, j] - coef[j, C_R_L] * work[W_IS, j])
    _rates(kernels, mech_p, joint_p, coef,
           tau_ext, M, work, qv, vv, cv, gv, W_DQ4, W_DV4, W_NI4, 1.0)
    sixth = h / 6.0
    for j in range(n):
        work[W_QE, j] = z[Z_Q, j] + sixth * (work[W_DQ1, j] + 2.0 * work[W_DQ2, j]
                                             + 2.0 * work[W_DQ3, j] + work[W_DQ4, j])
        work[W_VE, j] = z[Z_V, j] + sixth * (work[W_DV1, j] + 2.0 * work[W_DV2, j]
                                             + 2.0 * work[W_DV3, j] + work[W_DV4, j])
        work[W_POWER, j] *= sixth  # Simpson's weights 1, 2, 2, 1 over six, as RK4's
        i0 = z[Z_I, j]
        if etd:
            work[W_IE, j] = (coef[j, C_E] * i0 + coef[j, C_F1] * work[W_NI1, j]
                             + 2.0 * coef[j, C_F2] * (work[W_NI2, j] + work[W_NI3, j])
                             + coef[j, C_F3] * work[W_NI4, j])
        else:
            # the classical RK4 on di/dt = N - (R/L) i: its stage slopes, rebuilt from
            # the stage currents (ia for a; b's and c's are recomputed the same way)
            a_rl = coef[j, C_R_L]
            i_a = work[W_IA, j]
            k1 = work[W_NI1, j] - a_rl * i0
            k2 = work[W_NI2, j] - a_rl * i_a
            i_b = i0 + half * k2
            k3 = work[W_NI3, j] - a_rl * i_b
            i_c = i0 + h * k3
            k4 = work[W_NI4, j] - a_rl * i_c
            work[W_IE, j] = i0 + sixth * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@_deferred(types.void(MATRIX, MATRIX, MATRIX, types.float64, types.int64),
         cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _mobility(M, work, coef, h, n):
    """The friction's mobility ``G_eff = G - G D G`` into the scratch's last n rows (the
    friction solve reads its lower triangle; :func:`_stick_all` writes above it),
    ``G = h M^-1`` column by column from the Cholesky factor in ``M`` (rows ``W_RHS``
    and ``W_C`` are its scratch), ``D = diag(coef[:, C_DRAG_V])`` (the module
    docstring's step 2)."""
    for c in range(n):
        for r in range(n):
            work[W_RHS, r] = 0.0
        work[W_RHS, c] = 1.0
        _factor_solve(M, work, W_RHS, W_C, n)
        for r in range(n):
            work[WORK_SIZE + r, c] = h * work[W_C, r]
            work[W_RHS, r] = coef[r, C_DRAG_V] * h * work[W_C, r]
        _factor_solve(M, work, W_RHS, W_C, n)
        for r in range(n):
            work[WORK_SIZE + r, c] -= h * work[W_C, r]


@_deferred(types.void(MATRIX, MATRIX, MATRIX, types.float64, types.int64),
         cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _mobility_from_inverse(M, work, coef, h, n):
    """:func:`_mobility` from ``M_0^-1`` (:func:`_invert_factored`), the split scheme's:
    ``G = h M_0^-1 - h M_0^-1 D h M_0^-1`` entry by entry."""
    G0 = WORK_SIZE
    for r in range(n):
        for c in range(n):
            a_rc = work[W_MINV, r] if r == c else (M[r, c] if r < c else M[c, r])
            t = 0.0
            for k in range(n):
                a_rk = work[W_MINV, r] if r == k else (M[r, k] if r < k else M[k, r])
                a_kc = work[W_MINV, k] if k == c else (M[k, c] if k < c else M[c, k])
                t += a_rk * coef[k, C_DRAG_V] * a_kc
            work[G0 + r, c] = h * a_rc - h * h * t


@_deferred(types.void(MATRIX, types.int64), cache=True, error_model="numpy", _nrt=False,
         forceinline=True)
def _factor_mobility(work, n):
    """The Cholesky factor ``U`` (``G = U^T U``) of the friction's mobility ``G``
    (symmetric positive definite, read from the lower triangle of the scratch's last n
    rows) into their strict upper triangle, the reciprocals of its diagonal into
    ``work[W_PIVOT]``, for :func:`_stick_all`. The split scheme's ``G`` is the
    period's: it is factored once a period, the stepped methods' once a sub-step. A
    NaN (a diverged run) makes the trial fail; the caller then sweeps."""
    G0 = WORK_SIZE
    for j in range(n):
        s = work[G0 + j, j]
        for k in range(j):
            s -= work[G0 + k, j] * work[G0 + k, j]
        inv_d = 1.0 / math.sqrt(s)
        work[W_PIVOT, j] = inv_d
        for r in range(j + 1, n):
            t = work[G0 + r, j]
            for k in range(j):
                t -= work[G0 + k, j] * work[G0 + k, r]
            work[G0 + j, r] = t * inv_d


@_deferred(types.boolean(MATRIX, types.int64, types.boolean),
         cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _stick_all(work, n, factored):
    """The friction problem's all-stuck trial, where every joint has dry friction:
    ``f = G^-1 v_free`` (``G``'s factor by :func:`_factor_mobility`, here first unless
    ``factored``) into ``work[W_F]``. True where every ``|f_j| <= level_j``: then
    every joint sticks (its end velocity ``v_free - G f = 0``), which is the box
    problem's one solution, the one the Gauss-Seidel sweeps converge to (measured: ~8
    sweeps of ``n`` divisions each on the PHANToM held still, for one solve here). A
    NaN (a diverged run) fails the test; the caller then sweeps."""
    G0 = WORK_SIZE
    for j in range(n):
        if not work[W_LEVEL, j] > 0.0:
            return False
    if not factored:
        _factor_mobility(work, n)
    for r in range(n):
        t = work[W_FREE, r]
        for k in range(r):
            t -= work[G0 + k, r] * work[W_F, k]
        work[W_F, r] = t * work[W_PIVOT, r]
    for r in range(n - 1, -1, -1):
        t = work[W_F, r]
        for k in range(r + 1, n):
            t -= work[G0 + r, k] * work[W_F, k]
        work[W_F, r] = t * work[W_PIVOT, r]
    for j in range(n):
        if not abs(work[W_F, j]) <= work[W_LEVEL, j]:
            return False
    return True


@_deferred(types.void(MATRIX, MATRIX, types.int64, types.int64, MATRIX, MATRIX, MATRIX,
                    types.float64, types.int64, types.boolean),
         cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _resolve_friction(joint_p, coef, current_col, gain_col, M, work, z, h, n, factored):
    """The sub-step's held dry-friction torques ``work[W_F]`` (the module docstring's
    step 2), ``G = h M^-1`` in the scratch's last n rows (its factor there too where
    ``factored``: the split scheme's, :func:`_factor_mobility`), and their effect on the
    end state (``M`` holds the Cholesky factor of ``M``); ``coef[:, current_col]`` is the
    end current per rad/s of velocity so removed, ``coef[:, gain_col]`` the method's end
    current per volt held with the joint still."""
    G0 = WORK_SIZE
    for r in range(n):
        work[W_FREE, r] = work[W_VE, r]  # the end velocity without friction
    stuck = _stick_all(work, n, factored)
    if not stuck:
        for r in range(n):
            work[W_F, r] = 0.0
        for _sweep in range(FRICTION_SWEEPS):
            change = 0.0
            scale = 0.0
            for j in range(n):
                level = work[W_LEVEL, j]
                if level <= 0.0:
                    continue
                # joint j's end velocity with the others' torques held: free_j - sum_k!=j
                # G f (G read from its lower triangle: _stick_all's factor is above it)
                r_j = work[W_FREE, j]
                for k in range(j):
                    r_j -= work[G0 + j, k] * work[W_F, k]
                for k in range(j + 1, n):
                    r_j -= work[G0 + k, j] * work[W_F, k]
                f_new = resolve_dry_friction(level, r_j, work[G0 + j, j])
                change = max(change, abs(f_new - work[W_F, j]))
                scale = max(scale, level)
                work[W_F, j] = f_new
            # "not (<=)": a NaN (a diverged run) ends the sweeps too
            if not change > 1e-15 * scale:
                break
    # the torques' own velocity change h M^-1 f (W_X), and h M^-1 (D_q h M^-1 f) (W_C)
    for r in range(n):
        work[W_RHS, r] = h * work[W_F, r]
    if factored:
        _inverse_times(M, work, W_RHS, W_X, n)
    else:
        _factor_solve(M, work, W_RHS, W_X, n)
    for r in range(n):
        work[W_RHS, r] = h * coef[r, C_DRAG_Q] * work[W_X, r]
    if factored:
        _inverse_times(M, work, W_RHS, W_C, n)
    else:
        _factor_solve(M, work, W_RHS, W_C, n)
    for r in range(n):
        if stuck:
            work[W_VE, r] = 0.0  # v_free - G f, with f = G^-1 v_free
        else:
            dv = 0.0
            for k in range(r + 1):
                dv += work[G0 + r, k] * work[W_F, k]
            for k in range(r + 1, n):
                dv += work[G0 + k, r] * work[W_F, k]
            work[W_VE, r] = work[W_FREE, r] - dv
        work[W_QE, r] -= 0.5 * h * work[W_X, r] - work[W_C, r]
        # the back-EMF of the velocity removed: less back-EMF, more current
        work[W_IE, r] += coef[r, current_col] * work[W_X, r]
        level = work[W_LEVEL, r]
        if level > 0.0 and abs(work[W_F, r]) < level and z[Z_V, r] == 0.0:
            # stuck all through the sub-step: exactly still (the linear correction's
            # constant-acceleration travel differs from RK4's by round-off-sized terms,
            # which would creep over many sub-steps)
            work[W_QE, r] = z[Z_Q, r]
            work[W_VE, r] = 0.0
            # and its current that of a still joint, no back-EMF: L di/dt = u - R i over
            # the sub-step by the method's own step (RK4's or the exact one)
            i0 = z[Z_I, r]
            work[W_IE, r] = i0 + coef[r, gain_col] * (work[W_U, r] - joint_p[r, J_R] * i0)


@_deferred(types.void(MATRIX, MATRIX, MATRIX, MATRIX, MATRIX, types.int64),
         cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _end_stops(joint_p, limits, M, work, drive, n):
    """The module docstring's step 3 on the end state ``work[W_QE], work[W_VE]``: each
    joint's stops, then each coupled limit ``a . q <= b`` (a row of ``limits``).

    A coupled limit passed is a plastic impact on the coordinate ``s = a . q``: the
    constraint's impulse acts along ``a`` (``M dv = a lambda``), so the end state moves
    by ``M^-1 a`` times the multipliers that put ``s`` back on ``b`` and remove its
    velocity into the limit, ``dq = (b - s) M^-1 a / (a M^-1 a)`` and, where
    ``a . v > 0``, ``dv = -(a . v) M^-1 a / (a M^-1 a)`` (Gauss's least constraint: the
    smallest change of kinetic energy's metric; two free bodies so coupled end with
    their common momentum velocity). ``M`` (with the rotors) is the factor the period
    holds (RK4's last stage; the split scheme's ``M_0``). Limits are taken one after
    another; a joint's stop and a coupled limit pressed at once are not solved
    together (the PHANToM's are not: its coupled limits bind inside its joint range).
    Each joint a limit moves is flagged ``end_stop``."""
    for j in range(n):
        lower = joint_p[j, J_LOWER]
        upper = joint_p[j, J_UPPER]
        if work[W_QE, j] > upper:
            work[W_QE, j] = upper
            if work[W_VE, j] > 0.0:
                work[W_VE, j] = 0.0
            drive[D_END_STOP, j] = 1.0
        elif work[W_QE, j] < lower:
            work[W_QE, j] = lower
            if work[W_VE, j] < 0.0:
                work[W_VE, j] = 0.0
            drive[D_END_STOP, j] = 1.0
    for k in range(limits.shape[0]):
        s = 0.0
        for j in range(n):
            s += limits[k, j] * work[W_QE, j]
        bound = limits[k, n]
        if s > bound:
            for j in range(n):
                work[W_LIMA, j] = limits[k, j]
            _factor_solve(M, work, W_LIMA, W_LIMW, n)
            den = 0.0
            sv = 0.0
            for j in range(n):
                den += limits[k, j] * work[W_LIMW, j]
                sv += limits[k, j] * work[W_VE, j]
            mu = (bound - s) / den
            nu = -sv / den if sv > 0.0 else 0.0
            for j in range(n):
                work[W_QE, j] += mu * work[W_LIMW, j]
                work[W_VE, j] += nu * work[W_LIMW, j]
                if limits[k, j] != 0.0:
                    drive[D_END_STOP, j] = 1.0


_EVENTS_SIGNATURE = types.void(types.boolean, types.int64, types.int64, MATRIX, MATRIX, MATRIX,
                               types.int64, types.float64, MATRIX, MATRIX, MATRIX, MATRIX)


@_deferred(_EVENTS_SIGNATURE, cache=True, error_model="numpy", _nrt=False)
def _events(split, current_col, gain_col, joint_p, limits, coef, n_sub, h, z, M, work, drive):
    """The sub-step's events after its integration (the module docstring's steps 2
    and 3), the joint's port work, the drive's means, and the end state into ``z``.

    Port work, per joint, ``int k_t r i qd dt`` over the sub-step: the stepped methods'
    own quadrature of the stages (``work[W_POWER]``), less dry friction's share (its
    velocity change ``-G f`` grows linearly over the sub-step: ``k_t r (G f) h (i_0 / 6
    + i_end / 3)``, Simpson's rule on ``i t / h``); the split scheme's closed form of
    the current against the velocity taken linear between the sub-step's ends
    (``k_t r int i dt`` and ``k_t r int (h - t) i dt`` in ``work[W_KI], work[W_KM]``):
    ``v_b K_I - (v_b - v_a) K_M / h``. At an end stop's sub-step the end velocity is
    the stop's. ``n`` is :data:`FIXED_N` where the variant was made with it
    (:func:`_specialised`), else ``z``'s."""
    n = z.shape[1] if FIXED_N == 0 else FIXED_N
    any_friction = False
    for j in range(n):
        level = dry_friction_level(joint_p[j, J_COULOMB], joint_p[j, J_STATIC],
                                   joint_p[j, J_STRIBECK], z[Z_V, j])
        work[W_LEVEL, j] = level
        work[W_F, j] = 0.0
        if level > 0.0:
            any_friction = True
    if any_friction:
        if not split:
            _mobility(M, work, coef, h, n)  # the split scheme's is the period's, formed once
        _resolve_friction(joint_p, coef, current_col, gain_col, M, work, z, h, n, split)
        # the port work of friction's change of current (its integral and first moment,
        # k_t r int di = h (D_v - b/2) dv and k_t r int (h - t) di = h (D_q - b h/6) dv)
        for j in range(n):
            b = joint_p[j, J_DAMPING]
            k_int = h * (coef[j, C_DRAG_V] - 0.5 * b) * work[W_X, j]
            k_mom = h * (coef[j, C_DRAG_Q] - b * h / 6.0) * work[W_X, j]
            if split:
                work[W_KI, j] += k_int
                work[W_KM, j] += k_mom
            else:
                vb = work[W_VE, j]
                work[W_POWER, j] += vb * k_int - (vb - z[Z_V, j]) * k_mom / h
        # friction moved an end current past the limit (through back-EMF): move the
        # voltage once more, the end current affine in it (as today's 1-DoF plant), and
        # the torque of that current's change, its integral ``du (h - h phi_1) / R`` and
        # first moment ``du (h^2/2 - h^2 phi_2) / R``, on the velocity and position
        moved = False
        for j in range(n):
            work[W_RHS, j] = 0.0
            work[W_LIMA, j] = 0.0
            imax = joint_p[j, J_IMAX]
            ie = work[W_IE, j]
            if ie > imax or ie < -imax:
                bound = imax if ie > 0.0 else -imax
                du = (bound - ie) / coef[j, gain_col]
                u = work[W_U, j] + du
                if -joint_p[j, J_SUPPLY] <= u <= joint_p[j, J_SUPPLY]:
                    work[W_U, j] = u
                    work[W_IE, j] = bound
                    drive[D_LIMITED, j] = 1.0
                    scale = coef[j, C_TORQUE] * du / joint_p[j, J_R]
                    work[W_RHS, j] = scale * (h - coef[j, C_Q1])
                    work[W_LIMA, j] = scale * h * (0.5 * h - coef[j, C_P2])
                    moved = True
        if moved:
            for j in range(n):
                if split:
                    work[W_KI, j] += work[W_RHS, j]
                    work[W_KM, j] += work[W_LIMA, j]
                else:
                    vb = work[W_VE, j]
                    work[W_POWER, j] += (vb * work[W_RHS, j]
                                         - (vb - z[Z_V, j]) * work[W_LIMA, j] / h)
            _factor_solve(M, work, W_RHS, W_C, n)
            _factor_solve(M, work, W_LIMA, W_LIMW, n)
            for j in range(n):
                work[W_VE, j] += work[W_C, j]
                work[W_QE, j] += work[W_LIMW, j]
    if not split:
        for j in range(n):
            pw = work[W_POWER, j]
            if any_friction:
                pw -= (coef[j, C_TORQUE] * (work[W_FREE, j] - work[W_VE, j]) * h
                       * (z[Z_I, j] / 6.0 + work[W_IE, j] / 3.0))
            drive[D_WORK, j] += pw
    _end_stops(joint_p, limits, M, work, drive, n)
    inv_sub = 1.0 / n_sub
    for j in range(n):
        if split:
            vb = work[W_VE, j]
            drive[D_WORK, j] += vb * work[W_KI, j] - (vb - z[Z_V, j]) * work[W_KM, j] / h
        drive[D_VOLTAGE, j] += work[W_U, j] * inv_sub
        drive[D_FRICTION, j] += work[W_F, j] * inv_sub
        z[Z_Q, j] = work[W_QE, j]
        z[Z_V, j] = work[W_VE, j]
        z[Z_I, j] = work[W_IE, j]


@_deferred(types.float64(types.float64, types.float64), cache=True, error_model="numpy", _nrt=False,
         forceinline=True)
def _clamp(u, supply):
    """``u`` within the supply, ``[-supply, supply]``."""
    if u > supply:
        return supply
    if u < -supply:
        return -supply
    return u


@_deferred(types.void(types.int64, KERNELS, READONLY_VECTOR, MATRIX, MATRIX, MATRIX, types.int64,
                    types.float64, MATRIX, VECTOR, MATRIX, MATRIX, MATRIX, VECTOR, VECTOR, VECTOR,
                    VECTOR),
         cache=True, error_model="numpy", _nrt=False)
def _stepped_period(method, kernels, mech_p, joint_p, limits, coef, n_sub, period, z, tau_ext, M,
                    work, drive, qv, vv, cv, gv):
    """RK4, ETD4, ETD2 over one period: ``n_sub`` sub-steps, each with its events."""
    n = z.shape[1]
    h = period / n_sub
    gain_col = C_GAIN_RK4 if method == METHOD_RK4 else C_GAIN
    for _s in range(n_sub):
        for j in range(n):
            work[W_U, j] = work[W_U0, j]
        _substep(method, kernels, mech_p, joint_p, coef, h, z, tau_ext, M, work, qv, vv, cv, gv)
        # 1. the current limit: move the limited joints' voltages, integrate again; then
        # one secant step on what the second integration missed (the end current is
        # affine in the voltage but for the mechanism's change with the displacement)
        again = False
        for j in range(n):
            imax = joint_p[j, J_IMAX]
            ie = work[W_IE, j]
            work[W_BOUND, j] = 0.0
            if ie > imax or ie < -imax:
                bound = imax if ie > 0.0 else -imax
                work[W_BOUND, j] = bound
                work[W_U_FIRST, j] = work[W_U, j]
                work[W_I_FIRST, j] = ie
                work[W_U, j] = _clamp(work[W_U, j] + (bound - ie) / coef[j, gain_col],
                                      joint_p[j, J_SUPPLY])
                drive[D_LIMITED, j] = 1.0
                again = True
        if again:
            _substep(method, kernels, mech_p, joint_p, coef, h, z, tau_ext, M, work, qv, vv, cv, gv)
            again = False
            for j in range(n):
                bound = work[W_BOUND, j]
                ie = work[W_IE, j]
                if bound != 0.0 and abs(ie - bound) > 1e-12 * abs(bound):
                    du = work[W_U, j] - work[W_U_FIRST, j]
                    slope = (ie - work[W_I_FIRST, j]) / du if du != 0.0 else coef[j, gain_col]
                    work[W_U, j] = _clamp(work[W_U, j] + (bound - ie) / slope,
                                          joint_p[j, J_SUPPLY])
                    again = True
            if again:
                _substep(method, kernels, mech_p, joint_p, coef, h, z, tau_ext, M, work, qv, vv, cv,
                         gv)
        _events(False, C_FRIC_I, gain_col, joint_p, limits, coef, n_sub, h, z, M, work, drive)


@_deferred(types.UniTuple(types.float64, 3)(MATRIX, types.int64, types.float64, types.float64,
                                          types.float64, types.float64, types.float64,
                                          types.float64),
         cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _current_moments(coef, j, tau, decay, i0, u, v0, w):
    """Joint ``j``'s current over ``tau`` s from ``i0`` with ``u`` held and the joint's
    velocity ``v0 + w t`` in the back-EMF, in closed form: ``di/dt = -a i + (u - k_e r
    v) / L``, ``a = R/L``, has ``i = A + B t + (i0 - A) e^(-a t)``, ``B = -k_e r w /
    (L a)``, ``A = ((u - k_e r v0) / L - B) / a``. Returns the end current, its integral
    over ``tau`` and its first moment ``int (tau - t) i dt``; ``decay`` is
    ``e^(-a tau)``."""
    inv_a = coef[j, C_L_R]
    inv_l = coef[j, C_INV_L]
    b = -coef[j, C_EMF] * w * inv_l * inv_a
    big_a = ((u - coef[j, C_EMF] * v0) * inv_l - b) * inv_a
    rest = i0 - big_a
    phi1_tau = (1.0 - decay) * inv_a  # tau phi_1(-a tau)
    end = big_a + b * tau + rest * decay
    integral = big_a * tau + 0.5 * b * tau * tau + rest * phi1_tau
    moment = (0.5 * big_a * tau * tau + b * tau * tau * tau / 6.0
              + rest * (tau - phi1_tau) * inv_a)
    return end, integral, moment


@_deferred(types.UniTuple(types.float64, 3)(MATRIX, MATRIX, types.int64, types.float64,
                                          types.float64, types.float64, types.float64,
                                          types.float64, types.float64),
         cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _stage_current(coef, joint_p, j, tau, decay, i0, u, v0, w):
    """:func:`_current_moments` over a stage of ``tau`` s, its voltage moved as the
    sub-steps' current limit moves it where the end current would pass ``+-I_max``
    (the end current is affine in the voltage: ``(1 - e^(-a tau)) / R`` per volt),
    so that a limited period's stages see about the current the sub-steps will."""
    end, integral, moment = _current_moments(coef, j, tau, decay, i0, u, v0, w)
    imax = joint_p[j, J_IMAX]
    if end > imax or end < -imax:
        bound = imax if end > 0.0 else -imax
        gain = (1.0 - decay) / joint_p[j, J_R]
        u_lim = _clamp(u + (bound - end) / gain, joint_p[j, J_SUPPLY])
        end, integral, moment = _current_moments(coef, j, tau, decay, i0, u_lim, v0, w)
    return end, integral, moment


@_deferred(types.void(KERNELS, READONLY_VECTOR, MATRIX, MATRIX, VECTOR, MATRIX, MATRIX, MATRIX,
                    VECTOR, VECTOR, VECTOR, VECTOR, types.int64, types.int64, types.int64),
         cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _slow_acceleration(kernels, mech_p, joint_p, coef, tau_ext, Ms, M, work, qv, vv, cv, gv, r_i,
                       r_out, n):
    """The split scheme's slow acceleration at ``(work[W_QS], work[W_VS], work[r_i])``:
    ``M(q)^-1 (k_t r i + tau_ext - b v - c - g) - M_0^-1 k_t r i`` (``M`` with the
    rotors, into ``Ms``; ``M`` holds the Cholesky factor of ``M_0``, the tick's first)
    into ``work[r_out]``. The second term is what the sub-steps integrate. ``n``: the
    joints (the caller's, a constant where its ``n`` is fixed at compile time)."""
    _evaluate(kernels, mech_p, qv, vv, Ms, cv, gv)
    for j in range(n):
        Ms[j, j] += coef[j, C_ROTOR]
        work[W_RHS, j] = (coef[j, C_TORQUE] * work[r_i, j]
                          - joint_p[j, J_DAMPING] * work[W_VS, j] + tau_ext[j]
                          - work[W_C, j] - work[W_G, j])
    _cholesky(Ms, n)
    _factor_solve(Ms, work, W_RHS, r_out, n)
    for j in range(n):
        work[W_RHS, j] = coef[j, C_TORQUE] * work[r_i, j]
    _inverse_times(M, work, W_RHS, W_C, n)
    for j in range(n):
        work[r_out, j] -= work[W_C, j]


_SPLIT_SIGNATURE = types.void(KERNELS, READONLY_VECTOR, MATRIX, MATRIX, MATRIX, types.int64,
                              types.float64, MATRIX, VECTOR, MATRIX, MATRIX, MATRIX, VECTOR, VECTOR,
                              VECTOR, VECTOR, MATRIX)


@_deferred(_SPLIT_SIGNATURE, cache=True, error_model="numpy", _nrt=False)
def _split_period(kernels, mech_p, joint_p, limits, coef, n_sub, period, z, tau_ext, M, work, drive,
                  qv, vv, cv, gv, Ms):
    """:data:`METHOD_SPLIT` over one period (see the module's docstring); ``n`` is
    :data:`FIXED_N` where the variant was made with it (:func:`_specialised`), else
    ``z``'s."""
    n = z.shape[1] if FIXED_N == 0 else FIXED_N
    H = period
    h = H / n_sub
    # stage 1: M_0 (factor kept in M all period) and the slow acceleration at y0
    for j in range(n):
        work[W_QS, j] = z[Z_Q, j]
        work[W_VS, j] = z[Z_V, j]
    _evaluate(kernels, mech_p, qv, vv, M, cv, gv)
    for j in range(n):
        M[j, j] += coef[j, C_ROTOR]
        work[W_RHS, j] = (-joint_p[j, J_DAMPING] * z[Z_V, j] + tau_ext[j] - work[W_C, j]
                          - work[W_G, j])
    _cholesky(M, n)
    for j in range(n):
        work[W_IS, j] = work[W_RHS, j]  # kept: the inversion's solves use W_RHS
    _invert_factored(M, work, n)
    _inverse_times(M, work, W_IS, W_S1, n)
    # x = M_0^-1 k_t r i0: the current's share of the start acceleration
    for j in range(n):
        work[W_RHS, j] = coef[j, C_TORQUE] * z[Z_I, j]
    _inverse_times(M, work, W_RHS, W_X, n)
    # stages 2 and 3 (t = H/2) and 4 (t = H): RK4's states for (q, v); the current's
    # integral over the stage in closed form, the velocity's slope the stage's
    for j in range(n):
        decay = 1.0
        for _s in range(n_sub):
            decay *= coef[j, C_E]
        work[W_IE, j] = decay  # e^(-a H), kept for stage 4
        i_half, int_half, _m = _stage_current(coef, joint_p, j, 0.5 * H, math.sqrt(decay),
                                              z[Z_I, j], work[W_U0, j], z[Z_V, j],
                                              work[W_S1, j] + work[W_X, j])
        work[W_IHALF, j] = i_half
        work[W_KI, j] = coef[j, C_TORQUE] * int_half
    _inverse_times(M, work, W_KI, W_DI, n)
    for j in range(n):
        work[W_QS, j] = z[Z_Q, j] + 0.5 * H * z[Z_V, j]
        work[W_VS, j] = z[Z_V, j] + 0.5 * H * work[W_S1, j] + work[W_DI, j]
    _slow_acceleration(kernels, mech_p, joint_p, coef, tau_ext, Ms, M, work, qv, vv, cv, gv,
                       W_IHALF, W_S2, n)
    for j in range(n):
        # q3 from v2 (still in W_VS), then v3 over it
        work[W_QS, j] = z[Z_Q, j] + 0.5 * H * work[W_VS, j]
        work[W_VS, j] = z[Z_V, j] + 0.5 * H * work[W_S2, j] + work[W_DI, j]
    _slow_acceleration(kernels, mech_p, joint_p, coef, tau_ext, Ms, M, work, qv, vv, cv, gv,
                       W_IHALF, W_S3, n)
    for j in range(n):
        i_end, integral, _m = _stage_current(coef, joint_p, j, H, work[W_IE, j], z[Z_I, j],
                                             work[W_U0, j], z[Z_V, j],
                                             work[W_S3, j] + work[W_X, j])
        work[W_IS, j] = i_end
        work[W_KI, j] = coef[j, C_TORQUE] * integral
    _inverse_times(M, work, W_KI, W_DI, n)
    for j in range(n):
        work[W_QS, j] = z[Z_Q, j] + H * work[W_VS, j]
        work[W_VS, j] = z[Z_V, j] + H * work[W_S3, j] + work[W_DI, j]
    _slow_acceleration(kernels, mech_p, joint_p, coef, tau_ext, Ms, M, work, qv, vv, cv, gv, W_IS,
                       W_S4, n)
    # the slow acceleration over the period: the quadratic p(theta), theta = t / H,
    # through s1 at 0, (s2 + s3) / 2 at 1/2, s4 at 1 (RK4's weights when integrated)
    for j in range(n):
        s1 = work[W_S1, j]
        s4 = work[W_S4, j]
        mid = 0.5 * (work[W_S2, j] + work[W_S3, j])
        work[W_S2, j] = -3.0 * s1 + 4.0 * mid - s4  # s2, s3 now hold p's coefficients
        work[W_S3, j] = 2.0 * s1 - 4.0 * mid + 2.0 * s4
    _mobility_from_inverse(M, work, coef, h, n)  # G = h M_0^-1 - ..., held over the period
    _factor_mobility(work, n)  # and its factor, for the all-stuck trials
    inv_sub = 1.0 / n_sub
    HH = H * H
    for _k in range(n_sub):
        ta = _k * inv_sub
        tb = (_k + 1) * inv_sub
        ta2, tb2 = ta * ta, tb * tb
        ta3, tb3 = ta2 * ta, tb2 * tb
        # int p d theta and int (tb - theta) p d theta over [ta, tb], per coefficient
        w0, w1, w2 = tb - ta, 0.5 * (tb2 - ta2), (tb3 - ta3) / 3.0
        m0 = 0.5 * (tb - ta) * (tb - ta)
        m1 = tb * w1 - w2
        m2 = tb * w2 - 0.25 * (tb2 * tb2 - ta2 * ta2)
        for j in range(n):
            work[W_RHS, j] = coef[j, C_TORQUE] * z[Z_I, j]
        _inverse_times(M, work, W_RHS, W_X, n)
        for j in range(n):
            slope = work[W_S1, j] + ta * work[W_S2, j] + ta2 * work[W_S3, j] + work[W_X, j]
            vj = z[Z_V, j]
            u = work[W_U0, j]
            end, integral, moment = _current_moments(coef, j, h, coef[j, C_E], z[Z_I, j],
                                                     u, vj, slope)
            # 1. the current limit: the end current is affine in the held voltage
            imax = joint_p[j, J_IMAX]
            if end > imax or end < -imax:
                bound = imax if end > 0.0 else -imax
                u = _clamp(u + (bound - end) / coef[j, C_GAIN], joint_p[j, J_SUPPLY])
                end, integral, moment = _current_moments(coef, j, h, coef[j, C_E],
                                                         z[Z_I, j], u, vj, slope)
                drive[D_LIMITED, j] = 1.0
            work[W_U, j] = u
            work[W_IE, j] = end
            work[W_KI, j] = coef[j, C_TORQUE] * integral
            work[W_KM, j] = coef[j, C_TORQUE] * moment
        _inverse_times(M, work, W_KI, W_DI, n)
        _inverse_times(M, work, W_KM, W_DM, n)
        for j in range(n):
            s1, b1, b2 = work[W_S1, j], work[W_S2, j], work[W_S3, j]
            work[W_VE, j] = z[Z_V, j] + H * (w0 * s1 + w1 * b1 + w2 * b2) + work[W_DI, j]
            work[W_QE, j] = (z[Z_Q, j] + h * z[Z_V, j] + HH * (m0 * s1 + m1 * b1 + m2 * b2)
                             + work[W_DM, j])
        _events(True, C_FRIC_I, C_GAIN, joint_p, limits, coef, n_sub, h, z, M, work, drive)


#: the 3-joint split period's scalar types (:func:`_split_period_3`)
F8 = types.float64
T3 = types.UniTuple(F8, 3)
T6 = types.UniTuple(F8, 6)


@_deferred(T6(F8, F8, F8, F8, F8, F8),
           cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _cholesky_3(a00, a10, a11, a20, a21, a22):
    """:func:`_cholesky` of a 3x3 ``M`` from its lower triangle, as scalars: the factor
    ``(1/F00, F10, 1/F11, F20, F21, 1/F22)``, the same operations in the same order."""
    d0 = 1.0 / math.sqrt(a00)
    l10 = a10 * d0
    l20 = a20 * d0
    s = a11
    s -= l10 * l10
    d1 = 1.0 / math.sqrt(s)
    t = a21
    t -= l20 * l10
    l21 = t * d1
    s = a22
    s -= l20 * l20
    s -= l21 * l21
    d2 = 1.0 / math.sqrt(s)
    return d0, l10, d1, l20, l21, d2


@_deferred(T3(T6, F8, F8, F8),
           cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _factor_solve_3(F, b0, b1, b2):
    """:func:`_factor_solve` for 3 joints: ``(F F^T)^-1 b``, ``F`` from
    :func:`_cholesky_3`."""
    d0, l10, d1, l20, l21, d2 = F
    x0 = b0 * d0
    t = b1
    t -= l10 * x0
    x1 = t * d1
    t = b2
    t -= l20 * x0
    t -= l21 * x1
    x2 = t * d2
    x2 = x2 * d2
    t = x1
    t -= l21 * x2
    x1 = t * d1
    t = x0
    t -= l10 * x1
    t -= l20 * x2
    x0 = t * d0
    return x0, x1, x2


@_deferred(T6(T6),
           cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _invert_factored_3(F):
    """:func:`_invert_factored` for 3 joints: ``M_0^-1`` as ``(a00, a01, a02, a11, a12,
    a22)`` (symmetric), from its factor, by the same three column solves."""
    c0 = _factor_solve_3(F, 1.0, 0.0, 0.0)
    c1 = _factor_solve_3(F, 0.0, 1.0, 0.0)
    c2 = _factor_solve_3(F, 0.0, 0.0, 1.0)
    # (a00, a01, a02, a11, a12, a22)
    return c0[0], c1[0], c2[0], c1[1], c2[1], c2[2]


@_deferred(T3(T6, F8, F8, F8),
           cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _inverse_times_3(A, x0, x1, x2):
    """:func:`_inverse_times` for 3 joints: ``M_0^-1 x``, the sums in its order."""
    a00, a01, a02, a11, a12, a22 = A
    y0 = a00 * x0
    y0 += a01 * x1
    y0 += a02 * x2
    y1 = a11 * x1
    y1 += a01 * x0
    y1 += a12 * x2
    y2 = a22 * x2
    y2 += a02 * x0
    y2 += a12 * x1
    return y0, y1, y2


@_deferred(F8(F8, F8, F8, F8, F8, F8, F8, F8, F8, F8, F8),
           cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _mobility_entry(ar0, ar1, ar2, a0c, a1c, a2c, arc, e0, e1, e2, h):
    """One entry of :func:`_mobility_from_inverse`: ``h a_rc - h^2 sum_k a_rk D_k a_kc``."""
    t = 0.0
    t += ar0 * e0 * a0c
    t += ar1 * e1 * a1c
    t += ar2 * e2 * a2c
    return h * arc - h * h * t


@_deferred(T6(T6, F8, F8, F8, F8),
           cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _mobility_3(A, e0, e1, e2, h):
    """:func:`_mobility_from_inverse` for 3 joints: ``G``'s lower triangle ``(g00, g10,
    g11, g20, g21, g22)`` from ``M_0^-1``, entry by entry in its order (only the lower
    triangle is read: by the factor, the sweeps and the end velocities)."""
    a00, a01, a02, a11, a12, a22 = A
    g00 = _mobility_entry(a00, a01, a02, a00, a01, a02, a00, e0, e1, e2, h)
    g10 = _mobility_entry(a01, a11, a12, a00, a01, a02, a01, e0, e1, e2, h)
    g11 = _mobility_entry(a01, a11, a12, a01, a11, a12, a11, e0, e1, e2, h)
    g20 = _mobility_entry(a02, a12, a22, a00, a01, a02, a02, e0, e1, e2, h)
    g21 = _mobility_entry(a02, a12, a22, a01, a11, a12, a12, e0, e1, e2, h)
    g22 = _mobility_entry(a02, a12, a22, a02, a12, a22, a22, e0, e1, e2, h)
    return g00, g10, g11, g20, g21, g22


@_deferred(T6(T6),
           cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _factor_mobility_3(G):
    """:func:`_factor_mobility` for 3 joints: ``(1/U00, U01, U02, 1/U11, U12, 1/U22)``
    (``G = U^T U``)."""
    g00, g10, g11, g20, g21, g22 = G
    p0 = 1.0 / math.sqrt(g00)
    u01 = g10 * p0
    u02 = g20 * p0
    s = g11
    s -= u01 * u01
    p1 = 1.0 / math.sqrt(s)
    t = g21
    t -= u01 * u02
    u12 = t * p1
    s = g22
    s -= u02 * u02
    s -= u12 * u12
    p2 = 1.0 / math.sqrt(s)
    return p0, u01, u02, p1, u12, p2


@_deferred(T3(KERNELS, READONLY_VECTOR, MATRIX, MATRIX, VECTOR, MATRIX, MATRIX, VECTOR,
                VECTOR, VECTOR, VECTOR, T6, F8, F8, F8, F8, F8, F8, F8, F8, F8),
           cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _slow_acceleration_3(kernels, mech_p, joint_p, coef, tau_ext, Ms, work, qv, vv, cv, gv, A,
           qs0, qs1, qs2, vs0, vs1, vs2, c0, c1, c2):
    """:func:`_slow_acceleration` for 3 joints at the stage ``(qs, vs)`` with the currents
    ``c``: ``M(q)^-1 (k_t r c + tau_ext - b v - c(q, v) - g) - M_0^-1 k_t r c`` (``M`` into
    ``Ms``; the stage rows of ``work`` for the mechanism's kernel)."""
    work[W_QS, 0] = qs0
    work[W_QS, 1] = qs1
    work[W_QS, 2] = qs2
    work[W_VS, 0] = vs0
    work[W_VS, 1] = vs1
    work[W_VS, 2] = vs2
    _evaluate(kernels, mech_p, qv, vv, Ms, cv, gv)
    r0 = (coef[0, C_TORQUE] * c0 - joint_p[0, J_DAMPING] * vs0 + tau_ext[0] - work[W_C, 0]
          - work[W_G, 0])
    r1 = (coef[1, C_TORQUE] * c1 - joint_p[1, J_DAMPING] * vs1 + tau_ext[1] - work[W_C, 1]
          - work[W_G, 1])
    r2 = (coef[2, C_TORQUE] * c2 - joint_p[2, J_DAMPING] * vs2 + tau_ext[2] - work[W_C, 2]
          - work[W_G, 2])
    F = _cholesky_3(Ms[0, 0] + coef[0, C_ROTOR], Ms[1, 0], Ms[1, 1] + coef[1, C_ROTOR], Ms[2, 0],
               Ms[2, 1], Ms[2, 2] + coef[2, C_ROTOR])
    o0, o1, o2 = _factor_solve_3(F, r0, r1, r2)
    x0, x1, x2 = _inverse_times_3(A, coef[0, C_TORQUE] * c0, coef[1, C_TORQUE] * c1,
                       coef[2, C_TORQUE] * c2)
    return o0 - x0, o1 - x1, o2 - x2


@_deferred(types.Tuple((F8, F8, F8, F8, types.boolean))(MATRIX, MATRIX, types.int64, F8, F8,
                                                       F8, F8, F8),
           cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _substep_current(coef, joint_p, j, h, i, u0, v, slope):
    """Joint ``j``'s sub-step current in closed form (:func:`_current_moments`) and its
    current limit (the module docstring's event 1), as :func:`_split_period`'s sub-step
    loop: the voltage held, the end current, ``k_t r`` times its integral and first
    moment, and whether the limit moved the voltage."""
    end, integral, moment = _current_moments(coef, j, h, coef[j, C_E], i, u0, v, slope)
    u = u0
    limited = False
    imax = joint_p[j, J_IMAX]
    if end > imax or end < -imax:
        bound = imax if end > 0.0 else -imax
        u = _clamp(u + (bound - end) / coef[j, C_GAIN], joint_p[j, J_SUPPLY])
        end, integral, moment = _current_moments(coef, j, h, coef[j, C_E], i, u, v, slope)
        limited = True
    kt = coef[j, C_TORQUE]
    return u, end, kt * integral, kt * moment, limited


@_deferred(F8(MATRIX, types.int64, F8),
           cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _joint_level(joint_p, j, v):
    """Joint ``j``'s Stribeck level at ``v`` (:func:`dry_friction_level`)."""
    return dry_friction_level(joint_p[j, J_COULOMB], joint_p[j, J_STATIC],
                              joint_p[j, J_STRIBECK], v)


@_deferred(types.Tuple((F8, F8, types.boolean))(MATRIX, types.int64, F8, F8),
           cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _joint_stop(joint_p, j, qe, ve):
    """Joint ``j``'s end stops on its end state (:func:`_end_stops`' first loop): the
    position, the velocity, and whether a stop moved it."""
    lower = joint_p[j, J_LOWER]
    upper = joint_p[j, J_UPPER]
    if qe > upper:
        if ve > 0.0:
            ve = 0.0
        return upper, ve, True
    if qe < lower:
        if ve < 0.0:
            ve = 0.0
        return lower, ve, True
    return qe, ve, False


@_deferred(types.Tuple((types.boolean, F8, F8, F8, F8))(MATRIX, types.int64, F8, F8, MATRIX, F8),
           cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _joint_over_limit(joint_p, j, ie, u, coef, h):
    """Friction's change of current past the limit (:func:`_events`): whether the
    voltage was moved, the voltage, the end current, and the integral and first moment
    of that current change's torque (``work[W_RHS], work[W_LIMA]`` there)."""
    imax = joint_p[j, J_IMAX]
    if ie > imax or ie < -imax:
        bound = imax if ie > 0.0 else -imax
        du = (bound - ie) / coef[j, C_GAIN]
        un = u + du
        if -joint_p[j, J_SUPPLY] <= un <= joint_p[j, J_SUPPLY]:
            scale = coef[j, C_TORQUE] * du / joint_p[j, J_R]
            return True, un, bound, scale * (h - coef[j, C_Q1]), scale * h * (
                0.5 * h - coef[j, C_P2])
    return False, u, ie, 0.0, 0.0


@_deferred(T3(MATRIX, MATRIX, types.int64, F8, F8, F8, F8, F8, F8, F8, F8, F8),
           cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _joint_still(joint_p, coef, j, level, f, v_start, q_start, i_start, u, qe, ve, ie):
    """A joint stuck all through the sub-step from rest ends exactly still, with its
    still winding's current (:func:`_resolve_friction`'s last branch)."""
    if level > 0.0 and abs(f) < level and v_start == 0.0:
        return q_start, 0.0, i_start + coef[j, C_GAIN] * (u - joint_p[j, J_R] * i_start)
    return qe, ve, ie


@_deferred(_SPLIT_SIGNATURE, cache=True, error_model="numpy", _nrt=False)
def _split_period_3(kernels, mech_p, joint_p, limits, coef, n_sub, period, z, tau_ext, M, work,
                   drive, qv, vv, cv, gv, Ms):
    """:func:`_split_period` for 3 joints, written out with every value of the period in
    locals (scalars and tuples: the state, ``M_0``'s factor and inverse, the slow
    acceleration's quadratic, ``G`` and its factor, the sub-step's end state, the
    drive's sums), not in rows of ``work``: the same operations in the same order as
    :func:`_split_period` and its :func:`_events` (so the same results, to the bit:
    tests/test_split_fixed_n.py), but numba cannot prove that ``z``, ``work``, ``M`` and
    ``coef`` do not overlap, so there every value went through memory, every store could
    change any array and nothing was hoisted out of the sub-step loop. Here the loop
    stores nothing: ``z`` and ``drive`` are written once, at the period's end; ``work``'s
    stage rows and ``M``, ``Ms`` are only the mechanism kernel's arguments and results.
    Measured (``bench/bench_articulated_tick.py``, the moving run's periods replayed,
    every period the full scheme): the module docstring's "Three joints" paragraph."""
    H = period
    h = H / n_sub
    q0, q1, q2 = z[Z_Q, 0], z[Z_Q, 1], z[Z_Q, 2]
    v0, v1, v2 = z[Z_V, 0], z[Z_V, 1], z[Z_V, 2]
    i0, i1, i2 = z[Z_I, 0], z[Z_I, 1], z[Z_I, 2]
    u00, u01, u02 = work[W_U0, 0], work[W_U0, 1], work[W_U0, 2]
    kt0, kt1, kt2 = coef[0, C_TORQUE], coef[1, C_TORQUE], coef[2, C_TORQUE]
    # stage 1: M_0, its factor and inverse, the slow acceleration at y0
    work[W_QS, 0] = q0
    work[W_QS, 1] = q1
    work[W_QS, 2] = q2
    work[W_VS, 0] = v0
    work[W_VS, 1] = v1
    work[W_VS, 2] = v2
    _evaluate(kernels, mech_p, qv, vv, M, cv, gv)
    b0 = -joint_p[0, J_DAMPING] * v0 + tau_ext[0] - work[W_C, 0] - work[W_G, 0]
    b1 = -joint_p[1, J_DAMPING] * v1 + tau_ext[1] - work[W_C, 1] - work[W_G, 1]
    b2 = -joint_p[2, J_DAMPING] * v2 + tau_ext[2] - work[W_C, 2] - work[W_G, 2]
    F = _cholesky_3(M[0, 0] + coef[0, C_ROTOR], M[1, 0], M[1, 1] + coef[1, C_ROTOR], M[2, 0],
               M[2, 1], M[2, 2] + coef[2, C_ROTOR])
    A = _invert_factored_3(F)
    s10, s11, s12 = _inverse_times_3(A, b0, b1, b2)
    x0, x1, x2 = _inverse_times_3(A, kt0 * i0, kt1 * i1, kt2 * i2)
    # stages 2, 3 (t = H/2) and 4 (t = H)
    e0 = e1 = e2 = 1.0
    for _s in range(n_sub):
        e0 *= coef[0, C_E]
    for _s in range(n_sub):
        e1 *= coef[1, C_E]
    for _s in range(n_sub):
        e2 *= coef[2, C_E]
    ih0, ni0, _m = _stage_current(coef, joint_p, 0, 0.5 * H, math.sqrt(e0), i0, u00, v0,
                                  s10 + x0)
    ih1, ni1, _m = _stage_current(coef, joint_p, 1, 0.5 * H, math.sqrt(e1), i1, u01, v1,
                                  s11 + x1)
    ih2, ni2, _m = _stage_current(coef, joint_p, 2, 0.5 * H, math.sqrt(e2), i2, u02, v2,
                                  s12 + x2)
    di0, di1, di2 = _inverse_times_3(A, kt0 * ni0, kt1 * ni1, kt2 * ni2)
    half = 0.5 * H
    qs0, qs1, qs2 = q0 + half * v0, q1 + half * v1, q2 + half * v2
    vs0, vs1, vs2 = v0 + half * s10 + di0, v1 + half * s11 + di1, v2 + half * s12 + di2
    s20, s21, s22 = _slow_acceleration_3(kernels, mech_p, joint_p, coef, tau_ext, Ms, work, qv,
                                           vv, cv, gv, A,
                                           qs0, qs1, qs2, vs0, vs1, vs2, ih0, ih1, ih2)
    qs0, qs1, qs2 = q0 + half * vs0, q1 + half * vs1, q2 + half * vs2
    vs0, vs1, vs2 = v0 + half * s20 + di0, v1 + half * s21 + di1, v2 + half * s22 + di2
    s30, s31, s32 = _slow_acceleration_3(kernels, mech_p, joint_p, coef, tau_ext, Ms, work, qv,
                                           vv, cv, gv, A,
                                           qs0, qs1, qs2, vs0, vs1, vs2, ih0, ih1, ih2)
    ie0, ni0, _m = _stage_current(coef, joint_p, 0, H, e0, i0, u00, v0, s30 + x0)
    ie1, ni1, _m = _stage_current(coef, joint_p, 1, H, e1, i1, u01, v1, s31 + x1)
    ie2, ni2, _m = _stage_current(coef, joint_p, 2, H, e2, i2, u02, v2, s32 + x2)
    di0, di1, di2 = _inverse_times_3(A, kt0 * ni0, kt1 * ni1, kt2 * ni2)
    qs0, qs1, qs2 = q0 + H * vs0, q1 + H * vs1, q2 + H * vs2
    vs0, vs1, vs2 = v0 + H * s30 + di0, v1 + H * s31 + di1, v2 + H * s32 + di2
    s40, s41, s42 = _slow_acceleration_3(kernels, mech_p, joint_p, coef, tau_ext, Ms, work, qv,
                                           vv, cv, gv, A,
                                           qs0, qs1, qs2, vs0, vs1, vs2, ie0, ie1, ie2)
    # the quadratic p(theta): s1, and its coefficients c1, c2
    mid = 0.5 * (s20 + s30)
    c10, c20 = -3.0 * s10 + 4.0 * mid - s40, 2.0 * s10 - 4.0 * mid + 2.0 * s40
    mid = 0.5 * (s21 + s31)
    c11, c21 = -3.0 * s11 + 4.0 * mid - s41, 2.0 * s11 - 4.0 * mid + 2.0 * s41
    mid = 0.5 * (s22 + s32)
    c12, c22 = -3.0 * s12 + 4.0 * mid - s42, 2.0 * s12 - 4.0 * mid + 2.0 * s42
    G = _mobility_3(A, coef[0, C_DRAG_V], coef[1, C_DRAG_V], coef[2, C_DRAG_V], h)
    g00, g10, g11, g20, g21, g22 = G
    p0, w01, w02, p1, w12, p2 = _factor_mobility_3(G)
    inv_sub = 1.0 / n_sub
    HH = H * H
    # the drive's sums and flags, as the general code's events keep them
    dv0, dv1, dv2 = drive[D_VOLTAGE, 0], drive[D_VOLTAGE, 1], drive[D_VOLTAGE, 2]
    df0, df1, df2 = drive[D_FRICTION, 0], drive[D_FRICTION, 1], drive[D_FRICTION, 2]
    dw0, dw1, dw2 = drive[D_WORK, 0], drive[D_WORK, 1], drive[D_WORK, 2]
    lim0 = lim1 = lim2 = False
    stop0 = stop1 = stop2 = False
    for _k in range(n_sub):
        ta = _k * inv_sub
        tb = (_k + 1) * inv_sub
        ta2, tb2 = ta * ta, tb * tb
        ta3, tb3 = ta2 * ta, tb2 * tb
        w0, w1, w2 = tb - ta, 0.5 * (tb2 - ta2), (tb3 - ta3) / 3.0
        m0 = 0.5 * (tb - ta) * (tb - ta)
        m1 = tb * w1 - w2
        m2 = tb * w2 - 0.25 * (tb2 * tb2 - ta2 * ta2)
        x0, x1, x2 = _inverse_times_3(A, kt0 * i0, kt1 * i1, kt2 * i2)
        ua0, ie0, ki0, km0, l0 = _substep_current(coef, joint_p, 0, h, i0, u00, v0,
                                              s10 + ta * c10 + ta2 * c20 + x0)
        ua1, ie1, ki1, km1, l1 = _substep_current(coef, joint_p, 1, h, i1, u01, v1,
                                              s11 + ta * c11 + ta2 * c21 + x1)
        ua2, ie2, ki2, km2, l2 = _substep_current(coef, joint_p, 2, h, i2, u02, v2,
                                              s12 + ta * c12 + ta2 * c22 + x2)
        lim0 = lim0 or l0
        lim1 = lim1 or l1
        lim2 = lim2 or l2
        di0, di1, di2 = _inverse_times_3(A, ki0, ki1, ki2)
        dm0, dm1, dm2 = _inverse_times_3(A, km0, km1, km2)
        ve0 = v0 + H * (w0 * s10 + w1 * c10 + w2 * c20) + di0
        ve1 = v1 + H * (w0 * s11 + w1 * c11 + w2 * c21) + di1
        ve2 = v2 + H * (w0 * s12 + w1 * c12 + w2 * c22) + di2
        qe0 = q0 + h * v0 + HH * (m0 * s10 + m1 * c10 + m2 * c20) + dm0
        qe1 = q1 + h * v1 + HH * (m0 * s11 + m1 * c11 + m2 * c21) + dm1
        qe2 = q2 + h * v2 + HH * (m0 * s12 + m1 * c12 + m2 * c22) + dm2
        # events: 2. dry friction
        lv0 = _joint_level(joint_p, 0, v0)
        lv1 = _joint_level(joint_p, 1, v1)
        lv2 = _joint_level(joint_p, 2, v2)
        f0 = f1 = f2 = 0.0
        if lv0 > 0.0 or lv1 > 0.0 or lv2 > 0.0:
            fr0, fr1, fr2 = ve0, ve1, ve2
            stuck = False
            if lv0 > 0.0 and lv1 > 0.0 and lv2 > 0.0:
                t = fr0
                f0 = t * p0
                t = fr1
                t -= w01 * f0
                f1 = t * p1
                t = fr2
                t -= w02 * f0
                t -= w12 * f1
                f2 = t * p2
                f2 = f2 * p2
                t = f1
                t -= w12 * f2
                f1 = t * p1
                t = f0
                t -= w01 * f1
                t -= w02 * f2
                f0 = t * p0
                stuck = abs(f0) <= lv0 and abs(f1) <= lv1 and abs(f2) <= lv2
            if not stuck:
                f0 = f1 = f2 = 0.0
                for _sweep in range(FRICTION_SWEEPS):
                    change = 0.0
                    scale = 0.0
                    if not lv0 <= 0.0:
                        r = fr0
                        r -= g10 * f1
                        r -= g20 * f2
                        fn = resolve_dry_friction(lv0, r, g00)
                        change = max(change, abs(fn - f0))
                        scale = max(scale, lv0)
                        f0 = fn
                    if not lv1 <= 0.0:
                        r = fr1
                        r -= g10 * f0
                        r -= g21 * f2
                        fn = resolve_dry_friction(lv1, r, g11)
                        change = max(change, abs(fn - f1))
                        scale = max(scale, lv1)
                        f1 = fn
                    if not lv2 <= 0.0:
                        r = fr2
                        r -= g20 * f0
                        r -= g21 * f1
                        fn = resolve_dry_friction(lv2, r, g22)
                        change = max(change, abs(fn - f2))
                        scale = max(scale, lv2)
                        f2 = fn
                    if not change > 1e-15 * scale:
                        break
            X0, X1, X2 = _inverse_times_3(A, h * f0, h * f1, h * f2)
            C0, C1, C2 = _inverse_times_3(A, h * coef[0, C_DRAG_Q] * X0, h * coef[1, C_DRAG_Q] * X1,
                               h * coef[2, C_DRAG_Q] * X2)
            if stuck:
                ve0 = ve1 = ve2 = 0.0
            else:
                d = 0.0
                d += g00 * f0
                d += g10 * f1
                d += g20 * f2
                ve0 = fr0 - d
                d = 0.0
                d += g10 * f0
                d += g11 * f1
                d += g21 * f2
                ve1 = fr1 - d
                d = 0.0
                d += g20 * f0
                d += g21 * f1
                d += g22 * f2
                ve2 = fr2 - d
            qe0 -= 0.5 * h * X0 - C0
            qe1 -= 0.5 * h * X1 - C1
            qe2 -= 0.5 * h * X2 - C2
            ie0 += coef[0, C_FRIC_I] * X0
            ie1 += coef[1, C_FRIC_I] * X1
            ie2 += coef[2, C_FRIC_I] * X2
            qe0, ve0, ie0 = _joint_still(joint_p, coef, 0, lv0, f0, v0, q0, i0, ua0, qe0, ve0, ie0)
            qe1, ve1, ie1 = _joint_still(joint_p, coef, 1, lv1, f1, v1, q1, i1, ua1, qe1, ve1, ie1)
            qe2, ve2, ie2 = _joint_still(joint_p, coef, 2, lv2, f2, v2, q2, i2, ua2, qe2, ve2, ie2)
            bd = joint_p[0, J_DAMPING]
            ki0 += h * (coef[0, C_DRAG_V] - 0.5 * bd) * X0
            km0 += h * (coef[0, C_DRAG_Q] - bd * h / 6.0) * X0
            bd = joint_p[1, J_DAMPING]
            ki1 += h * (coef[1, C_DRAG_V] - 0.5 * bd) * X1
            km1 += h * (coef[1, C_DRAG_Q] - bd * h / 6.0) * X1
            bd = joint_p[2, J_DAMPING]
            ki2 += h * (coef[2, C_DRAG_V] - 0.5 * bd) * X2
            km2 += h * (coef[2, C_DRAG_Q] - bd * h / 6.0) * X2
            # friction moved an end current past the limit: the voltage once more
            mv0, ua0, ie0, ra0, la0 = _joint_over_limit(joint_p, 0, ie0, ua0, coef, h)
            mv1, ua1, ie1, ra1, la1 = _joint_over_limit(joint_p, 1, ie1, ua1, coef, h)
            mv2, ua2, ie2, ra2, la2 = _joint_over_limit(joint_p, 2, ie2, ua2, coef, h)
            lim0 = lim0 or mv0
            lim1 = lim1 or mv1
            lim2 = lim2 or mv2
            if mv0 or mv1 or mv2:
                ki0 += ra0
                km0 += la0
                ki1 += ra1
                km1 += la1
                ki2 += ra2
                km2 += la2
                y0, y1, y2 = _factor_solve_3(F, ra0, ra1, ra2)
                ve0 += y0
                ve1 += y1
                ve2 += y2
                y0, y1, y2 = _factor_solve_3(F, la0, la1, la2)
                qe0 += y0
                qe1 += y1
                qe2 += y2
        # 3. the end stops, then the coupled limits
        qe0, ve0, hit = _joint_stop(joint_p, 0, qe0, ve0)
        stop0 = stop0 or hit
        qe1, ve1, hit = _joint_stop(joint_p, 1, qe1, ve1)
        stop1 = stop1 or hit
        qe2, ve2, hit = _joint_stop(joint_p, 2, qe2, ve2)
        stop2 = stop2 or hit
        for k in range(limits.shape[0]):
            a0, a1, a2 = limits[k, 0], limits[k, 1], limits[k, 2]
            s = 0.0
            s += a0 * qe0
            s += a1 * qe1
            s += a2 * qe2
            bound = limits[k, 3]
            if s > bound:
                y0, y1, y2 = _factor_solve_3(F, a0, a1, a2)
                den = 0.0
                sv = 0.0
                den += a0 * y0
                sv += a0 * ve0
                den += a1 * y1
                sv += a1 * ve1
                den += a2 * y2
                sv += a2 * ve2
                mu = (bound - s) / den
                nu = -sv / den if sv > 0.0 else 0.0
                qe0 += mu * y0
                ve0 += nu * y0
                qe1 += mu * y1
                ve1 += nu * y1
                qe2 += mu * y2
                ve2 += nu * y2
                stop0 = stop0 or a0 != 0.0
                stop1 = stop1 or a1 != 0.0
                stop2 = stop2 or a2 != 0.0
        dw0 += ve0 * ki0 - (ve0 - v0) * km0 / h
        dw1 += ve1 * ki1 - (ve1 - v1) * km1 / h
        dw2 += ve2 * ki2 - (ve2 - v2) * km2 / h
        dv0 += ua0 * inv_sub
        dv1 += ua1 * inv_sub
        dv2 += ua2 * inv_sub
        df0 += f0 * inv_sub
        df1 += f1 * inv_sub
        df2 += f2 * inv_sub
        q0, q1, q2 = qe0, qe1, qe2
        v0, v1, v2 = ve0, ve1, ve2
        i0, i1, i2 = ie0, ie1, ie2
    z[Z_Q, 0], z[Z_Q, 1], z[Z_Q, 2] = q0, q1, q2
    z[Z_V, 0], z[Z_V, 1], z[Z_V, 2] = v0, v1, v2
    z[Z_I, 0], z[Z_I, 1], z[Z_I, 2] = i0, i1, i2
    drive[D_VOLTAGE, 0], drive[D_VOLTAGE, 1], drive[D_VOLTAGE, 2] = dv0, dv1, dv2
    drive[D_FRICTION, 0], drive[D_FRICTION, 1], drive[D_FRICTION, 2] = df0, df1, df2
    drive[D_WORK, 0], drive[D_WORK, 1], drive[D_WORK, 2] = dw0, dw1, dw2
    if lim0:
        drive[D_LIMITED, 0] = 1.0
    if lim1:
        drive[D_LIMITED, 1] = 1.0
    if lim2:
        drive[D_LIMITED, 2] = 1.0
    if stop0:
        drive[D_END_STOP, 0] = 1.0
    if stop1:
        drive[D_END_STOP, 1] = 1.0
    if stop2:
        drive[D_END_STOP, 2] = 1.0


def _variant(dispatcher, signature, fixed_n, names):
    """``dispatcher``'s Python function compiled again with :data:`FIXED_N` ``=
    fixed_n`` and the globals ``names`` (its callees' variants) in its own copy of the
    module's globals (numba reads a global as a compile-time constant), named
    ``<name>_n<fixed_n>`` so that its disk cache is its own."""
    py = getattr(dispatcher, "py_func", dispatcher)  # NUMBA_DISABLE_JIT: the function
    scope = dict(py.__globals__)
    scope.update(FIXED_N=fixed_n, **names)
    fn = pytypes.FunctionType(py.__code__, scope, f"{py.__name__}_n{fixed_n}",
                              py.__defaults__, py.__closure__)
    fn.__qualname__ = f"{py.__qualname__}_n{fixed_n}"
    fn.__doc__ = py.__doc__
    return _deferred(signature, cache=True, error_model="numpy", _nrt=False)(fn)


def _specialised(fixed_n: int):
    """The split period (:func:`_split_period` and its :func:`_events`) compiled for
    ``fixed_n`` joints: the same source, the same arithmetic in the same order (its
    results are the general code's to the bit: tests/test_split_fixed_n.py), every loop
    over the joints of known trip count, which LLVM unrolls through the inlined helpers
    (each takes ``n`` as an argument for this). :func:`_period` calls it where ``z`` has
    ``fixed_n`` joints. Each variant costs a compile of the split period and its events,
    at the first compile of a caller that calls it (:func:`articulated_step`'s, cold), or
    a load from the disk cache at its first use (:func:`_deferred`): a process that never
    compiles :func:`articulated_step` (it loads it from the cache, its machine code holding
    the variant's) and never calls the variant itself never loads it."""
    # _events stays a call: inlined into the variant (LLVM's alwaysinline), the moving run
    # measured the same (31.1-33.4 against 31.7-33.6 ms of CPU, alternated, load 3.5)
    events = _variant(_events, _EVENTS_SIGNATURE, fixed_n, {})
    return _variant(_split_period, _SPLIT_SIGNATURE, fixed_n, {"_events": events})


#: the split period for 3 joints by :func:`_specialised` (the general source, n = 3 a
#: compile-time constant): no longer what the step calls (:func:`_split_period_3`), kept
#: as the bench's second implementation of the same arithmetic (compiled only if used)
_split_period_n3 = _specialised(3)



@_deferred(types.boolean(KERNELS, READONLY_VECTOR, MATRIX, MATRIX, MATRIX, types.int64,
                       types.float64, MATRIX, VECTOR, MATRIX, MATRIX, MATRIX, VECTOR, VECTOR,
                       VECTOR, VECTOR, types.int64),
         cache=True, error_model="numpy", _nrt=False, forceinline=True)
def _held_period(kernels, mech_p, joint_p, limits, coef, n_sub, period, z, tau_ext, M, work,
                 drive, qv, vv, cv, gv, n):
    """The period of a device held still by its friction (the module docstring's
    ``METHOD_SPLIT``, last paragraph), if it is one: True with ``z`` and ``drive``
    advanced, else False with ``z`` and ``drive`` untouched (the period's voltages in
    ``work[W_U0]``; ``coef`` for the sub-step). A posture outside a joint's stops or past
    a coupled limit (a start set there) is not held: the sub-steps' events put it back.
    ``n``: ``z``'s joints (a constant where the caller fixes it: LLVM inlines this and
    unrolls its loops for it)."""
    for j in range(n):
        if z[Z_V, j] != 0.0 or not joint_p[j, J_STATIC] > 0.0:
            return False
        if not joint_p[j, J_LOWER] <= z[Z_Q, j] <= joint_p[j, J_UPPER]:
            return False
    for k in range(limits.shape[0]):
        s = 0.0
        for j in range(n):
            s += limits[k, j] * z[Z_Q, j]
        if s > limits[k, n]:
            return False
    for j in range(n):
        work[W_QS, j] = z[Z_Q, j]
        work[W_VS, j] = 0.0
    _evaluate(kernels, mech_p, qv, vv, M, cv, gv)
    for j in range(n):
        # at rest the Stribeck level is the static one
        level = dry_friction_level(joint_p[j, J_COULOMB], joint_p[j, J_STATIC],
                                   joint_p[j, J_STRIBECK], 0.0)
        decay = 1.0
        for _s in range(n_sub):
            decay *= coef[j, C_E]
        i0 = z[Z_I, j]
        i_rest = work[W_U0, j] / joint_p[j, J_R]
        i_end = i_rest + (i0 - i_rest) * decay
        imax = joint_p[j, J_IMAX]
        held = tau_ext[j] - work[W_G, j] - work[W_C, j]
        kt = coef[j, C_TORQUE]
        if not (abs(i0) <= imax and abs(i_end) <= imax and abs(kt * i0 + held) < level
                and abs(kt * i_end + held) < level):
            return False
        work[W_F, j] = held  # kept: the sub-steps' friction torque is kt i_mean + held
    inv_sub = 1.0 / n_sub
    inv_h = n_sub / period
    for _s in range(n_sub):
        for j in range(n):
            i0 = z[Z_I, j]
            u = work[W_U0, j]
            i_rest = u / joint_p[j, J_R]
            # the sub-step's mean current: (i_rest h + (i0 - i_rest) h phi_1(z)) / h
            mean = i_rest + (i0 - i_rest) * coef[j, C_Q1] * inv_h
            drive[D_FRICTION, j] += (coef[j, C_TORQUE] * mean + work[W_F, j]) * inv_sub
            drive[D_VOLTAGE, j] += u * inv_sub
            z[Z_I, j] = i0 + coef[j, C_GAIN] * (u - joint_p[j, J_R] * i0)
    return True


@nb.njit(cache=True, inline="always", error_model="numpy")
def _period(method, kernels, mech_p, joint_p, limits, coef, n_sub, period, z, duty, tau_ext, M,
            work, drive):
    """The one period of :func:`articulated_step`."""
    n = z.shape[1]
    # the only array views of the period: the stage rows and the stage matrix the
    # mechanism's kernels write (each view costs two atomic reference counts)
    qv = work[W_QS]
    vv = work[W_VS]
    cv = work[W_C]
    gv = work[W_G]
    for j in range(n):
        drive[D_VOLTAGE, j] = 0.0
        drive[D_FRICTION, j] = 0.0
        drive[D_LIMITED, j] = 0.0
        drive[D_END_STOP, j] = 0.0
        drive[D_WORK, j] = 0.0
        volts, saturated = duty_to_voltage(duty[j], joint_p[j, J_SUPPLY])
        work[W_U0, j] = volts
        drive[D_SATURATED, j] = 1.0 if saturated else 0.0
    if method == METHOD_SPLIT:
        # three joints (the PHANToM, the Delta): the held test with n = 3 a constant, and
        # the split period written out for 3 in locals (_split_period_3); the same
        # arithmetic, to the bit
        if n == 3:
            if _held_period(kernels, mech_p, joint_p, limits, coef, n_sub, period, z, tau_ext,
                            M, work, drive, qv, vv, cv, gv, 3):
                return
            Ms = work[WORK_SIZE:WORK_SIZE + n]
            _split_period_3(kernels, mech_p, joint_p, limits, coef, n_sub, period, z, tau_ext, M,
                            work, drive, qv, vv, cv, gv, Ms)
        else:
            if _held_period(kernels, mech_p, joint_p, limits, coef, n_sub, period, z, tau_ext,
                            M, work, drive, qv, vv, cv, gv, n):
                return
            Ms = work[WORK_SIZE:WORK_SIZE + n]
            _split_period(kernels, mech_p, joint_p, limits, coef, n_sub, period, z, tau_ext, M,
                          work, drive, qv, vv, cv, gv, Ms)
    else:
        _stepped_period(method, kernels, mech_p, joint_p, limits, coef, n_sub, period, z, tau_ext,
                        M, work, drive, qv, vv, cv, gv)


@nb.njit(cache=True, inline="always")
def _six(coef, j, b):
    """Six consecutive entries of ``coef``'s row ``j`` from column ``b``, as a tuple."""
    return (coef[j, b], coef[j, b + 1], coef[j, b + 2], coef[j, b + 3], coef[j, b + 4],
            coef[j, b + 5])


@nb.njit(cache=True, inline="always")
def _joint_model(coef, j):
    """Joint ``j``'s exact model from its row of ``coef`` (:data:`C_EXACT` on), as the
    tuple :func:`hapticlab.engine.linear_plant.model_of` makes of the 1-DoF arrays: read
    entry by entry, no array view (each would cost two atomic reference counts)."""
    b = C_EXACT
    params = (coef[j, b], coef[j, b + 1], coef[j, b + 2], coef[j, b + 3], coef[j, b + 4],
              coef[j, b + 5], coef[j, b + 6], coef[j, b + 7], coef[j, b + 8])
    t = b + 9
    transition = (coef[j, t], coef[j, t + 1], coef[j, t + 2], coef[j, t + 3],
                  coef[j, t + 4], coef[j, t + 5], coef[j, t + 6], coef[j, t + 7],
                  coef[j, t + 8], coef[j, t + 9], coef[j, t + 10], coef[j, t + 11],
                  coef[j, t + 12], coef[j, t + 13], coef[j, t + 14], coef[j, t + 15],
                  coef[j, t + 16], coef[j, t + 17])
    w = t + 18
    form = (coef[j, w], _six(coef, j, w + 1), _six(coef, j, w + 7), _six(coef, j, w + 13),
            _six(coef, j, w + 19), _six(coef, j, w + 25), _six(coef, j, w + 31))
    return params, transition, form


@nb.njit(cache=True, inline="always")
def exact_period(coef, n_sub, period, z, duty, tau_ext, drive):
    """:data:`METHOD_EXACT` over one period: each joint by the 1-DoF engine's exact
    kernel (:func:`hapticlab.engine.linear_plant.linear_substeps`), its model from its
    row of ``coef``, the torque ``tau_ext[j]`` held over the period (``stride = 0``). A
    ``coef`` without the exact columns (:data:`COEF_SIZE`) gives a state that is not
    finite, never an exception (the step's contract). Inlined where it is called: the
    n-joint tick calls it directly on the exact path (a call of :func:`articulated_step`
    a tick cost ~15% of a 1-DoF run's time, ``bench/bench_exact_n1.py``)."""
    n = z.shape[1]
    if coef.shape[1] < COEF_SIZE:
        for j in range(n):
            z[Z_Q, j] = np.nan
            z[Z_V, j] = np.nan
            z[Z_I, j] = np.nan
        return
    for j in range(n):
        q, qd, i, voltage, friction, saturated, limited, at_stop, work = linear_substeps(
            _joint_model(coef, j), n_sub, period, z[Z_Q, j], z[Z_V, j], z[Z_I, j], tau_ext,
            j, 0, duty[j])
        z[Z_Q, j] = q
        z[Z_V, j] = qd
        z[Z_I, j] = i
        drive[D_VOLTAGE, j] = voltage
        drive[D_FRICTION, j] = friction
        drive[D_SATURATED, j] = saturated
        drive[D_LIMITED, j] = limited
        drive[D_END_STOP, j] = at_stop
        drive[D_WORK, j] = work


_STEP_SIGNATURE = types.void(
    types.int64, DYNAMICS_TYPE, READONLY_VECTOR, MATRIX, MATRIX, MATRIX, types.int64,
    types.float64, MATRIX, VECTOR, VECTOR, MATRIX, MATRIX, MATRIX)


@_deferred(_STEP_SIGNATURE, cache=True, error_model="numpy", _nrt=False)
def articulated_step(method, dynamics, mech_p, joint_p, limits, coef, n_sub, period, z, duty,
                     tau_ext, M, work, drive):
    """Integrate the plant over one period with each joint's ``duty`` held.

    ``dynamics``: the mechanism's fused kernel
    (:func:`hapticlab.mechanism.base.dynamics_kernel`); ``limits`` (K, n + 1): the
    coupled limits (:func:`coupled_limit_table`; K may be 0); ``z`` (3, n;
    :data:`STATE_ROWS`) goes from ``z(t_k)`` to ``z(t_k+1)`` in place; ``coef``:
    :func:`electrical_coefficients` for ``h = period / n_sub``; ``tau_ext`` (n,): a
    joint torque held over the period; ``M`` (n, n) and ``work`` (:data:`WORK_SIZE` +
    n, n): scratch; ``drive`` (:data:`DRIVE_ROWS`, n) receives the means over the
    sub-steps of the voltage (V) and the dry friction torque (N m), the flags (1.0 or
    0.0) saturated, current-limited, at an end stop, and each joint's port work over
    the period (J). A run that diverges (RK4 on the current past its stability
    bound) gives a state that is not finite, never an exception.

    :data:`METHOD_EXACT` (a linear, decoupled mechanism; the module's docstring) reads
    only ``coef``'s exact columns (:data:`C_EXACT`: the joints' discretised models, the
    hand's stiffness and damping in them), ``duty`` and ``tau_ext``; the dynamics kernel,
    ``joint_p``, ``limits``, ``M`` and ``work`` are not used, and ``drive``'s port work
    is 0 where the models were made without it.
    """
    if method == METHOD_EXACT:
        exact_period(coef, n_sub, period, z, duty, tau_ext, drive)
    else:
        _period(method, (dynamics,), mech_p, joint_p, limits, coef, n_sub, period, z, duty,
                tau_ext, M, work, drive)


#: :func:`articulated_step` as a first-class function type: a compiled loop that takes
#: the step as an argument calls it through its address, rather than linking the whole
#: plant into its own machine code (numba re-optimises and re-generates every linked
#: library in each caller's module: run_open_loop's compile was 21 s of LLVM that way)
STEP_TYPE = types.FunctionType(_STEP_SIGNATURE)

_RUN_SIGNATURE = types.void(
    STEP_TYPE, types.int64, DYNAMICS_TYPE, READONLY_VECTOR, MATRIX, MATRIX, types.int64,
    types.float64, MATRIX, MATRIX, MATRIX, types.float64[:, :, ::1], types.float64[:, :, ::1])


def run_open_loop(method, dynamics, mech_p, joint_p, limits, n_sub, period, z, duty, tau_ext,
                  log, drive_log):
    """Step the plant ``duty.shape[0]`` periods with ``duty[k]`` and ``tau_ext[k]`` held
    over period ``k``; ``log[k]`` receives ``z(t_k)`` (``log`` has one more row, the
    final state), ``drive_log[k]`` period ``k``'s ``drive``. No sensors, no controller:
    the plant alone (tests, bench)."""
    _run_open_loop(articulated_step, method, dynamics, mech_p, joint_p, limits, n_sub, period,
                   z, duty, tau_ext, log, drive_log)


@_deferred(_RUN_SIGNATURE, cache=True)
def _run_open_loop(step, method, dynamics, mech_p, joint_p, limits, n_sub, period, z, duty,
                   tau_ext, log, drive_log):
    """:func:`run_open_loop`'s loop, :func:`articulated_step` called as ``step``."""
    n = z.shape[1]
    coef = np.empty((n, len(COEF_FIELDS)))
    electrical_coefficients(joint_p, period / n_sub, coef)
    M = np.empty((n, n))
    work = np.zeros((WORK_SIZE + n, n))
    drive = np.zeros((len(DRIVE_ROWS), n))
    # element loops, not ``log[k] = z``: numba's broadcasting assignment compiles its
    # shape-mismatch message (string formatting), ~4 s of this loop's cold compile
    for k in range(duty.shape[0] + 1):
        for r in range(z.shape[0]):
            for j in range(n):
                log[k, r, j] = z[r, j]
        if k == duty.shape[0]:
            break
        step(method, dynamics, mech_p, joint_p, limits, coef, n_sub, period, z, duty[k],
             tau_ext[k], M, work, drive)
        for r in range(drive.shape[0]):
            for j in range(n):
                drive_log[k, r, j] = drive[r, j]


def device_joint_table(device) -> np.ndarray:
    """The joint table of an :class:`hapticlab.device.articulated.ArticulatedDevice`
    (its :class:`hapticlab.device.joint.JointDrive` s, in joint order): the joint's
    viscous damping is the friction's plus the motor's shaft damping reflected,
    ``b_m r^2``."""
    columns: dict[str, list[float]] = {name: [] for name in JOINT_FIELDS}
    for drive in device.joints:
        motor, r = drive.motor, drive.reduction
        values = {
            "resistance_ohm": motor.resistance, "inductance_H": motor.inductance,
            "emf_V_s_per_rad": motor.back_emf_constant,
            "torque_N_m_per_A": motor.torque_constant, "ratio": r,
            "rotor_inertia_kg_m2": motor.rotor_inertia,
            "damping_N_m_s_per_rad": drive.friction.viscous_damping + motor.motor_damping * r * r,
            "supply_voltage_V": drive.amplifier.supply_voltage,
            "max_current_A": motor.max_current,
            "coulomb_friction_N_m": drive.friction.coulomb_torque,
            "static_friction_N_m": drive.friction.static_torque,
            "stribeck_velocity_rad_per_s": drive.friction.stribeck_speed,
            "lower_end_stop_rad": drive.limits.lower_limit,
            "upper_end_stop_rad": drive.limits.upper_limit,
        }
        for name in JOINT_FIELDS:
            columns[name].append(float(values[name]))
    return pack_joints(**columns)


def coupled_limit_table(device) -> np.ndarray:
    """The device's coupled limits (:attr:`hapticlab.device.articulated.ArticulatedDevice.
    coupled_limits`, each ``sum_j a_j q_j <= b``) as the table ``limits`` of
    :func:`articulated_step`: one row per limit, its ``n`` coefficients then ``b``
    (K, n + 1); (0, n + 1) where it has none."""
    n = device.dof
    rows = [[*map(float, coefficients), float(upper)]
            for coefficients, upper in device.coupled_limits]
    return np.array(rows, dtype=float).reshape(len(rows), n + 1)
