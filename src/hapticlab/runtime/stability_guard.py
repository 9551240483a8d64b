"""The stability guard: is this controller, on this device, in this scene, stable?

A live run checks every scene it is asked for (a slider, ``set_tunable``,
``set_scene``) with :func:`check_controller` before the loop receives it, and
ends each slider's range at :func:`tunable_bounds`. This module reads only the
models (controllers, device, environment, analysis); it does not import the
runtime around it.

The cases
---------
A scene is stable when its loop is stable in every place the handle can be.
Each is a *case*, the controller made anew with an environment of its own:

* free space: the scene's *field* objects alone (springs and viscous fields,
  which act everywhere, a viscous field taken as unbounded);
* in contact with each wall: that wall and the fields (walls that never
  overlap are never pushed into together); a button's stiff bottom counts as
  a wall of its ``bottom_stiffness`` at its ``bottom_depth`` (the snap's
  constant force does not change the loop's slopes there);
* coupled to each virtual mass: the mass and the fields.

The operator is a force (:class:`hapticlab.operator.ForceOperator`): the hand
that lets go. A hand's damping usually helps, but a person may hold lightly;
this is the same reduction as ``hapticlab stability`` and
:mod:`hapticlab.analysis.sampled_loop`.

Detents, textures and friction patches have no linear model (a sine of the
position, a stick-slip law): no method covers them. They render bounded
forces (their ``peak_force``, a Coulomb level), so the worst they can do is a
bounded limit cycle: the guard *allows* them and says so in the verdict's
``warnings`` (``uncovered``); the live loop's own limits (force, velocity,
current, the saturated limit-cycle fault) remain what stops them.

The methods, per case
---------------------
1. ``"exact sampled-loop bound"``: where
   :func:`hapticlab.tune.exact_bound.sampled_loop_case` covers the
   controller (an impedance law with no current loop and linear terms on an
   ideal force drive), the case's loop is the mass-damper under
   ``F_k = -K' x_(k-n) - B' (x_(k-n) - x_(k-n-1)) / T`` with
   ``K' = g_e K``, ``B' = g_e B - (b_f + b_u + b_c)`` (``K``, ``B``: the sums
   over the case's objects), and it is stable exactly when every eigenvalue
   of :func:`hapticlab.analysis.stability.loop_matrix` lies inside the unit
   circle. In free space (``K' = 0``) the position is a free integrator, the
   one eigenvalue at ``z = 1``, which is left out.
2. ``"linearised poles"``: otherwise, the engine's own one-tick map
   (:mod:`hapticlab.analysis.sampled_loop`: the device's linear model, the
   drive, the current loop, the sensor conditioning, the law and the
   environment, sampled at the period under a zero-order hold) linearised by
   central differences at an operating point in the linear region: pushed
   into the case's wall (:func:`hapticlab.analysis.impedance_identification.operating_point`),
   or at rest in free space. The computation delay ``n`` (samples) is carried
   here as in :func:`~hapticlab.analysis.sampled_loop.sampled_loop_poles`: the
   map is affine in the duty it applies, so with ``J_0``
   the Jacobian with the command applied at once and ``J_1`` with the duty
   held at zero, ``G C = J_0 - J_1`` (``C = dc/ds``, the command's row, read
   from the law's output; ``G`` the duty's column, by least squares over that
   rank-one difference), and the delayed loop is

   .. math:: s_{k+1} = J_1 s_k + G c_{k-n}, \\qquad c_k = C s_k

   with a shift register of the ``n`` commands in flight. Stable when every
   eigenvalue lies inside the unit circle (``|z| < 1 + 1e-7``; an eigenvalue
   at ``z = 1`` within ``1e-6`` in free space is the position's free
   integrator). Friction and quantization are left out (they add
   dissipation, or a bounded limit cycle), as in ``sampled_loop``.
3. ``"not covered"``: where neither applies (no state of the march is in the
   linear region; a switch of the law within ``1e-7`` of the operating point):
   allowed, with the reason in ``warnings``.

The verdict is stable when every covered case is. Each case's verdict is
cached by its controller's parameters, device, objects, period and delay, so
that a slider moving one wall re-checks one case, in a few milliseconds.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from ..environment import Environment
from ..environment.objects import Button, Spring, VirtualMass, Viscous, Wall

METHOD_EXACT = "exact sampled-loop bound"
METHOD_POLES = "linearised poles"
METHOD_NONE = "not covered"
#: ``|z| > 1 +`` this is unstable (as :data:`hapticlab.analysis.sampled_loop.UNSTABLE_TOLERANCE`)
UNSTABLE_TOLERANCE = 1e-7
#: ``|z - 1|`` below this, in free space, is the position's free integrator
INTEGRATOR_TOLERANCE = 1e-6
#: ticks the loop is marched from its start before it is linearised (the map is
#: piecewise linear: any state in the linear region gives the same Jacobian)
MARCH_TICKS = 100
#: relative resolution of a bound's bisection
BOUND_RTOL = 2e-3
#: points of the scan that looks for the first unstable value on each side
SCAN_POINTS = 10
_CACHE_SIZE = 4096


@dataclass(frozen=True)
class CaseVerdict:
    """One case (module docstring): where the handle is, which method, what it says.

    ``stable`` is None where no method covers the case (``method`` ``"not covered"``,
    ``detail`` says why). ``max_pole_magnitude``: the largest ``|z|`` of the loop's
    poles, the free integrator left out.
    """

    case: str
    stable: bool | None
    method: str
    detail: str
    max_pole_magnitude: float | None = None


@dataclass(frozen=True)
class GuardVerdict:
    """Whether a scene is stable, by which method, and why.

    ``stable``: no covered case is unstable. ``method``: the deciding case's (the
    first unstable one, else the one nearest the unit circle). ``detail``: one
    clause for a message. ``margin``: ``1 - max |z|`` over the covered cases (None
    when none is covered). ``cases``: every case's verdict. ``uncovered``: what the
    guard could not judge, in words (allowed; see the module docstring).
    """

    stable: bool
    method: str
    detail: str
    margin: float | None
    cases: tuple[CaseVerdict, ...] = ()
    uncovered: tuple[str, ...] = ()

    @property
    def max_pole_magnitude(self) -> float | None:
        return None if self.margin is None else 1.0 - self.margin

    @property
    def warnings(self) -> list[str]:
        return [f"the stability guard cannot judge {u}; it is allowed" for u in self.uncovered]


@dataclass(frozen=True)
class Bound:
    """The stable range of one tunable around the current scene.

    ``lower``/``upper``: the last stable value found on each side of the current one
    (None: stable to the end of the tunable's declared range, or not judged).
    Unpacks as ``lower, upper``. ``method``: the method that decided it (module
    docstring); ``detail``: what lies beyond it.
    """

    lower: float | None
    upper: float | None
    method: str
    detail: str = ""

    def __iter__(self):
        return iter((self.lower, self.upper))


# -- the cases ------------------------------------------------------------------
def _is_field(obj) -> bool:
    return isinstance(obj, Spring | Viscous)


def _field_of(obj):
    # a viscous field is taken as acting everywhere: the case is the loop inside it
    return dataclasses.replace(obj, lower=None, upper=None) if isinstance(obj, Viscous) else obj


@dataclass(frozen=True)
class _Case:
    label: str
    objects: tuple  # the case's environment
    contact: Wall | None  # the wall pushed into
    anchor: float | None = None  # where a free-space case rests (m)


def _cases(controller) -> tuple[list[_Case], list[str]]:
    objects = controller.environment.objects
    fields_ = tuple(_field_of(o) for o in objects if _is_field(o))
    cases = [_Case("in free space", fields_, None)]
    uncovered = []
    for n, obj in enumerate(objects):
        if isinstance(obj, Wall):
            cases.append(_Case(f"in contact with wall {n}", (obj, *fields_), obj))
        elif isinstance(obj, Button):
            bottom = Wall(position=obj.position + obj.side * obj.bottom_depth, side=obj.side,
                          stiffness=obj.bottom_stiffness, damping=0.0)
            cases.append(_Case(f"on the bottom of button {n}", (bottom, *fields_), bottom))
        elif isinstance(obj, VirtualMass):
            cases.append(_Case(f"coupled to virtual mass {n}", (obj, *fields_), None,
                               obj.position))
        elif not _is_field(obj):
            uncovered.append(f"object {n} (a {obj.kind}: no linear model; its force is "
                             "bounded)")
    return cases, uncovered


def _remade(controller, objects):
    return type(controller)(controller.params, controller.device, Environment(tuple(objects)),
                            controller.period, controller.delay)


# -- method 1: the exact bound ------------------------------------------------------
def _exact_verdict(case: _Case, sampled) -> CaseVerdict | None:
    """The exact bound's verdict for ``case``, or None where it does not cover it."""
    from ..analysis.stability import loop_poles

    if any(isinstance(o, VirtualMass) for o in case.objects):
        return None  # a dynamic object: another loop than the bound's
    k = sum(o.stiffness for o in case.objects if isinstance(o, Wall | Spring))
    b = sum(o.damping for o in case.objects)
    stiffness = sampled.stiffness_gain * k
    virtual = sampled.stiffness_gain * b - sampled.damping_shift
    z = loop_poles(sampled.mass, sampled.damping, sampled.period, stiffness, virtual,
                   sampled.delay)
    if stiffness == 0.0:
        z = _without_integrator(z)
    worst = float(np.max(np.abs(z))) if z.size else 0.0
    stable = worst < 1.0
    detail = (f"{case.label}: K' = {stiffness:.6g} N/m, B' = {virtual:.6g} N*s/m on "
              f"m = {sampled.mass:.6g} kg, b = {sampled.damping:.6g} N*s/m, "
              f"T = {sampled.period:g} s, {sampled.delay} sample(s) of delay: max |z| = "
              f"{worst:.6f}")
    return CaseVerdict(case.label, stable, METHOD_EXACT, detail, worst)


def _without_integrator(z: np.ndarray) -> np.ndarray:
    """``z`` less the one eigenvalue nearest ``z = 1`` when it lies within
    :data:`INTEGRATOR_TOLERANCE` (the free position)."""
    if not z.size:
        return z
    i = int(np.argmin(np.abs(z - 1.0)))
    return np.delete(z, i) if abs(z[i] - 1.0) < INTEGRATOR_TOLERANCE else z


# -- method 2: the linearised poles ---------------------------------------------------
class _Linearised:
    """The engine's one-tick map (sampled_loop's ``_OneTick``), with the duty applied at
    once (``delay`` 0) or held at zero (``delay`` 1: the command goes into the buffer)."""

    def __init__(self, controller) -> None:
        from ..analysis.sampled_loop import _OneTick

        self.one = _OneTick(controller)

    def tick(self, state, force_N, held: bool):
        from ..device.sensors import MEASUREMENT_SIZE
        from ..engine.tick import D_CURRENT_LIMITED, D_SATURATED, DRIVE_LOG_SIZE, run_loop

        o, c = self.one, self.one.ctrl
        z = np.ascontiguousarray(state[:3], dtype=float)
        cs = np.array(state[3:3 + o.n_ctrl], dtype=float)
        ss = np.array(state[3 + o.n_ctrl:], dtype=float)
        f = np.full(o.n_sub + 1, float(force_N))
        drive = np.zeros((1, DRIVE_LOG_SIZE))
        out = np.zeros((1, c.output_size))
        z1 = run_loop(o.kernel, c.packed, cs, c.environment_table, o.sens_p, ss, o.plant_p,
                      o.phi, o.g0, o.g1, o.no_work, o.n_sub, 1 if held else 0, z, f, o.noise,
                      np.zeros((1, 3)), np.zeros((1, MEASUREMENT_SIZE)), out, drive)
        linear = (drive[0, D_SATURATED] == 0.0 and drive[0, D_CURRENT_LIMITED] == 0.0
                  and abs(out[0, 0]) < 1.0)
        for w in c.environment.walls:
            linear = linear and w.side * (z[0] - w.position) > 0.0
        return np.concatenate([z1, cs, ss]), bool(linear), float(out[0, 0])

    def march(self, state, force_N, ticks: int):
        """``ticks`` ticks from ``state`` in one call of the compiled loop (the command
        applied at once): the state after them."""
        from ..device.sensors import MEASUREMENT_SIZE
        from ..engine.tick import DRIVE_LOG_SIZE, run_loop

        o, c = self.one, self.one.ctrl
        z = np.ascontiguousarray(state[:3], dtype=float)
        cs = np.array(state[3:3 + o.n_ctrl], dtype=float)
        ss = np.array(state[3 + o.n_ctrl:], dtype=float)
        z1 = run_loop(o.kernel, c.packed, cs, c.environment_table, o.sens_p, ss, o.plant_p,
                      o.phi, o.g0, o.g1, o.no_work, o.n_sub, 0, z,
                      np.full(ticks * o.n_sub + 1, float(force_N)), np.zeros((ticks, 2)),
                      np.zeros((ticks, 3)), np.zeros((ticks, MEASUREMENT_SIZE)),
                      np.zeros((ticks, c.output_size)), np.zeros((ticks, DRIVE_LOG_SIZE)))
        return np.concatenate([z1, cs, ss])


#: how deep the operating point of a contact case lies in its wall (m)
CONTACT_DEPTH_M = 1e-3


def _operating_point(controller, case: _Case) -> tuple[float, float]:
    """``(force_N, position_m)``: at rest :data:`CONTACT_DEPTH_M` deep in the case's wall
    (at most halfway to the end stop behind it, and pushed by at most half the stall
    force), or at rest in free space (at a virtual mass's anchor, or at 0). The map is
    piecewise linear, so the depth only has to keep the loop in contact and unsaturated."""
    stops = controller.device.end_stops
    w = case.contact
    if w is None:
        where = case.anchor if case.anchor is not None else 0.0
        return 0.0, min(max(where, stops.lower_end_stop), stops.upper_end_stop)
    stop = stops.upper_end_stop if w.side > 0 else stops.lower_end_stop
    room = w.side * (stop - w.position)
    if not room > 0.0:
        raise ValueError(f"the wall at {w.position:g} m lies at or beyond the device's end "
                         f"stop at {stop:g} m: the handle cannot reach into it")
    depth = min(CONTACT_DEPTH_M, 0.5 * room)
    if w.stiffness > 0.0:
        depth = min(depth, 0.5 * controller.device.stall_force / w.stiffness)
    return w.side * w.stiffness * depth, w.position + w.side * depth


def _wall_unfelt(controller, case: _Case, lin: _Linearised, start, state, force) -> bool:
    """Whether the wall moves the command of the tick from ``start`` (at rest in it) but
    not that from ``state``: the same loop with the wall's stiffness and damping doubled
    commands the same there, so the law's force is clipped at ``state``."""
    stiffer = _Linearised(_remade(controller, [
        dataclasses.replace(o, stiffness=2.0 * o.stiffness, damping=2.0 * o.damping)
        if o is case.contact else o for o in case.objects]))

    def felt(s) -> bool:
        return lin.tick(s, force, False)[2] != stiffer.tick(s, force, False)[2]

    return felt(start) and not felt(state)


def _jacobian(lin: _Linearised, state, force, held: bool):
    """``(J, C)``: the one-tick map's Jacobian and the command's row, by central
    differences; ``(None, None)`` where the map is not smooth there. A state that is not
    finite (an absent sensor's NaN) is a constant that nothing reads: its row is ``e_i``."""
    n = state.size
    J = np.eye(n)
    C = np.zeros(n)
    absent = ~np.isfinite(state)
    mid, _, _ = lin.tick(state, force, held)
    mid[absent] = 0.0
    for i in np.flatnonzero(~absent):
        h = 1e-7 * max(1.0, abs(state[i]))
        e = np.zeros(n)
        e[i] = h
        up, ok_up, c_up = lin.tick(state + e, force, held)
        down, ok_down, c_down = lin.tick(state - e, force, held)
        up[absent] = down[absent] = 0.0
        kink = np.abs((up - mid) - (mid - down)) > 1e-4 * np.abs(up - down) + 1e-12
        if np.any(kink) and ok_up and ok_down and state[i] == round(state[i]) \
                and abs(mid[i] - state[i] - round(mid[i] - state[i])) == 0.0:
            # a whole number that steps by whole numbers is an index (the slot of the
            # passivity observer's ring of forces), not a dynamic: the small-signal
            # model holds it where it is
            continue
        if not (ok_up and ok_down) or np.any(kink):
            return None, None
        J[:, i] = (up - down) / (2 * h)
        J[absent, i] = 0.0
        C[i] = (c_up - c_down) / (2 * h)
    return J, C


def loop_matrix_delayed(J0: np.ndarray, J1: np.ndarray, C: np.ndarray, delay: int
                        ) -> np.ndarray:
    """The delayed loop's state matrix (module docstring, item 2): ``[s, c_(k-1), ...,
    c_(k-n)]`` with ``s' = J_1 s + G c_(k-n)``, ``G = (J_0 - J_1) C^T / (C C^T)``."""
    if delay == 0:
        return J0
    n = J0.shape[0]
    cc = float(C @ C)
    G = (J0 - J1) @ C / cc if cc > 0.0 else np.zeros(n)
    A = np.zeros((n + delay, n + delay))
    A[:n, :n] = J1
    A[:n, n + delay - 1] = G  # the oldest command in flight acts now
    A[n, :n] = C  # c_k enters the register
    for j in range(1, delay):
        A[n + j, n + j - 1] = 1.0
    return A


def _dynamic_states(J0: np.ndarray, J1: np.ndarray | None) -> list[int]:
    """The states that are dynamics of the loop: not a constant (a row ``e_i``: flags,
    an idle observer), not an accumulator that nothing reads (a column ``e_i``: a log
    of the work done). Either makes the matrix block triangular with a lone eigenvalue
    ``1`` that is neither growth nor decay, so it is dropped, until none is left."""
    keep = list(range(J0.shape[0]))
    mats = [J0] if J1 is None else [J0, J1]
    while True:
        subs = [M[np.ix_(keep, keep)] for M in mats]
        eye = np.eye(len(keep))
        # every row and column at once (np.allclose of each row is its row of np.isclose
        # all true): the row-by-row test was a sixth of a live view's first scene
        close = [np.isclose(S, eye, rtol=0.0, atol=1e-9) for S in subs]
        constant = np.logical_and.reduce([c.all(axis=1) for c in close])
        unread = np.logical_and.reduce([c.all(axis=0) for c in close])
        drop = [i for j, i in enumerate(keep) if constant[j] or unread[j]]
        if not drop:
            return keep
        keep = [i for i in keep if i not in drop]


def _poles_verdict(controller, case: _Case) -> CaseVerdict:
    lin = _Linearised(controller)
    try:
        force, start = _operating_point(controller, case)
    except ValueError as err:  # a wall beyond the end stop: the handle cannot reach it
        return CaseVerdict(case.label, None, METHOD_NONE, f"{case.label}: {err}")
    one = lin.one
    state = one.initial(start)
    good = None
    # the march in one call when it ends in the linear region (the common case); tick by
    # tick otherwise, to keep the last linear state of it
    # a state that is NaN after the first tick (an absent force sensor's reading) stays
    # NaN and nothing finite reads it; any other that turns non-finite is a runaway
    first, _, _ = lin.tick(state, force, False)
    absent = ~np.isfinite(first)
    absent[:3] = False
    marched = lin.march(state, force, MARCH_TICKS)
    after, linear, _ = lin.tick(marched, force, False)
    if linear and np.all(np.isfinite(after[~absent])):
        good = marched
    for _ in range(0 if good is not None else MARCH_TICKS):
        nxt, linear, _ = lin.tick(state, force, False)
        if not np.all(np.isfinite(nxt[~absent])):
            break
        if linear:
            good = state
        state = nxt
    if good is None:
        return CaseVerdict(case.label, None, METHOD_NONE,
                           f"{case.label}: no state of the loop under the constant force is "
                           "in its linear region (the actuator saturates, the current is "
                           "limited or the handle is out of the wall)")
    delay = controller.delay
    J0, C = _jacobian(lin, good, force, False)
    J1 = None
    if J0 is not None and delay > 0:
        J1, _ = _jacobian(lin, good, force, True)
    if J0 is None or (delay > 0 and J1 is None):
        return CaseVerdict(case.label, None, METHOD_NONE,
                           f"{case.label}: the loop is not smooth at its operating point (a "
                           "limit or a switch of the law lies within 1e-7 of it)")
    keep = _dynamic_states(J0, J1)
    ix = np.ix_(keep, keep)
    A = loop_matrix_delayed(J0[ix], None if J1 is None else J1[ix], C[keep], delay)
    z = np.linalg.eigvals(A)
    if case.contact is None:
        z = _without_integrator(z)
    elif _wall_unfelt(controller, case, lin, one.initial(start), good, force):
        # a law that feels the wall at rest in it, where the push began, but not where it
        # was linearised (the state the march reached): its force is clipped there, so
        # these poles are a free mass's (max |z| = 1.000000), not the wall's. A 1e7 N/m
        # wall under motion feedback and a -1e5 N*s/m wall damping, which the engine
        # shows growing, passed as stable so. (A law that never feels the wall, the
        # voltage profile, keeps its verdict.)
        return CaseVerdict(case.label, False, METHOD_POLES,
                           f"{case.label}: where the loop was linearised its law does not "
                           "feel the wall that it feels at rest in it (its force is "
                           "clipped): taken as unstable", math.inf)
    worst = float(np.max(np.abs(z))) if z.size else 0.0
    stable = worst <= 1.0 + UNSTABLE_TOLERANCE
    detail = f"{case.label}: max |z| = {worst:.6f}"
    if not stable:
        p = z[np.argmax(np.abs(z))]
        hz = abs(np.angle(p)) / (2 * math.pi * controller.period)
        detail += (f" (a pole at {hz:.3g} Hz growing by e every "
                   f"{controller.period / math.log(abs(p)):.3g} s)")
    return CaseVerdict(case.label, stable, METHOD_POLES, detail, worst)


# -- the verdict --------------------------------------------------------------------
_case_cache: OrderedDict = OrderedDict()
# a live run asks from several threads (the API's, a view's): the cache's reads and
# writes hold this lock; the verdicts themselves are computed outside it
_cache_lock = threading.Lock()


def _case_key(controller, case: _Case):
    try:
        key = (type(controller), controller.params, controller.device, case.objects,
               controller.period, controller.delay)
        hash(key)
    except TypeError:
        return None
    return key


def _case_verdict(controller, case: _Case, sampled) -> CaseVerdict:
    key = _case_key(controller, case)
    key = None if key is None else (*key, sampled is None)
    if key is not None:
        with _cache_lock:
            found = _case_cache.get(key)
            if found is not None:
                _case_cache.move_to_end(key)
                return found
    verdict = _exact_verdict(case, sampled) if sampled is not None else None
    if verdict is None:
        verdict = _poles_verdict(_remade(controller, case.objects), case)
    if key is not None:
        with _cache_lock:
            _case_cache[key] = verdict
            while len(_case_cache) > _CACHE_SIZE:
                _case_cache.popitem(last=False)
    return verdict


def _sampled_case(controller):
    from ..tune.exact_bound import sampled_loop_case

    case, _ = sampled_loop_case(controller)
    return case


def check_controller(controller, method: str | None = None) -> GuardVerdict:
    """Whether ``controller`` (its device, period, delay and environment) is stable in
    every case of the module docstring; see :class:`GuardVerdict`. ``method``
    ``"linearised poles"`` uses the poles even where the exact bound covers a case (the
    two check each other in the tests); None: the exact bound where it covers."""
    if method not in (None, METHOD_POLES):
        raise ValueError(f"method = {method!r}: must be None or {METHOD_POLES!r}")
    cases, uncovered = _cases(controller)
    sampled = _sampled_case(controller) if method is None else None
    verdicts = tuple(_case_verdict(controller, c, sampled) for c in cases)
    uncovered = [*uncovered, *(f"the case {v.detail}" for v in verdicts if v.stable is None)]
    covered = [v for v in verdicts if v.stable is not None]
    if not covered:
        return GuardVerdict(True, METHOD_NONE, "no case of the scene is covered", None,
                            verdicts, tuple(uncovered))
    unstable = [v for v in covered if not v.stable]
    decider = unstable[0] if unstable else max(covered, key=lambda v: v.max_pole_magnitude)
    worst = max(v.max_pole_magnitude for v in covered)
    return GuardVerdict(not unstable, decider.method, decider.detail, 1.0 - worst, verdicts,
                        tuple(uncovered))


#: the fractions of a live ramp at which :func:`check_ramp` checks the loop
RAMP_FRACTIONS = tuple(k / 8 for k in range(1, 8))


def check_ramp(old, new, fractions=RAMP_FRACTIONS) -> tuple[float, CaseVerdict] | None:
    """The first fraction ``a`` of the live ramp from ``old`` to ``new`` at which the loop
    is unstable, with that case's verdict; None when every sampled point is stable.

    The haptic loop ramps a scene change by moving every packed parameter linearly,
    ``p = (1 - a) p_old + a p_new`` (``runtime/loop.py``). The packed parameters are not
    linear in the gains (a current loop's discrete coefficients), so the points between
    two stable designs are not designs at all and need not be stable: on the issue's
    example, ``omega1`` from 300 to 3000 rad/s, both stable, passes through a loop
    whose pole grows by e every 10 ms from 5 % to 70 % of the way (the engine agrees,
    ``tests/test_attack_guard.py``). Each case of both scenes is checked by its
    linearised poles with the packed parameters of that fraction (the environment's
    rows are linear in their fields, so only the controller's are interpolated)."""
    if np.array_equal(old.packed, new.packed):
        return None
    cases = _cases(new)[0]
    cases += [c for c in _cases(old)[0] if all(c.objects != d.objects for d in cases)]
    pairs = [(c, _remade(old, c.objects), _remade(new, c.objects)) for c in cases]
    for a in fractions:
        for case, before, after in pairs:
            mid = _remade(new, case.objects)
            packed = (1.0 - a) * before.packed + a * after.packed
            packed.setflags(write=False)  # the kernels take read-only parameters
            mid._packed = packed
            verdict = _poles_verdict(mid, case)
            if verdict.stable is False:
                return a, verdict
    return None


# -- the bounds ----------------------------------------------------------------------
def with_value(controller, target: str, value: float):
    """``controller`` made anew with tunable ``target`` (``environment.N.FIELD`` or
    ``controller.FIELD``) at ``value``."""
    kind, *rest = target.split(".")
    if kind == "environment":
        objects = list(controller.environment.objects)
        n = int(rest[0])
        objects[n] = dataclasses.replace(objects[n], **{rest[1]: value})
        return type(controller)(controller.params, controller.device,
                                Environment(tuple(objects)), controller.period,
                                controller.delay)
    params = dataclasses.replace(controller.params, **{rest[0]: value})
    return type(controller)(params, controller.device, controller.environment,
                            controller.period, controller.delay)


#: the fields of each object that enter a case of the guard (module docstring)
_CASE_FIELDS = {Wall: ("stiffness", "damping"), Spring: ("stiffness", "damping"),
                Viscous: ("damping",), Button: ("bottom_stiffness",),
                VirtualMass: ("mass", "stiffness", "damping", "coupling_stiffness",
                              "coupling_damping")}


def _judged(controller, target: str) -> bool:
    """Whether the guard's verdict depends on ``target``: a controller gain, or a field
    of an object that enters a case (:data:`_CASE_FIELDS`)."""
    kind, *rest = target.split(".")
    if kind != "environment":
        return True
    obj = controller.environment.objects[int(rest[0])]
    return rest[1] in _CASE_FIELDS.get(type(obj), ())


def _verdict_at(controller, target, value):
    """(stable, verdict) at ``value``; a value the design refuses counts as not stable."""
    from ..errors import HapticlabError

    try:
        v = check_controller(with_value(controller, target, value))
    except (HapticlabError, ValueError):
        return False, None
    return v.stable, v


def _grid(a: float, b: float, scale: str, count: int) -> np.ndarray:
    if scale == "log" and a > 0 and b > 0:
        return np.geomspace(a, b, count)
    return np.linspace(a, b, count)


def _edge(controller, target, good: float, end: float, scale: str):
    """The last stable value from ``good`` (stable) towards ``end``: None when ``end``
    and every point of a scan between are stable; else bisected to
    :data:`BOUND_RTOL`. Returns ``(value, verdict beyond it)``."""
    points = _grid(good, end, scale, SCAN_POINTS + 1)[1:]
    bad, beyond = None, None
    for p in points:
        ok, v = _verdict_at(controller, target, float(p))
        if not ok:
            bad, beyond = float(p), v
            break
        good = float(p)
    if bad is None:
        return None, None
    while abs(bad - good) > BOUND_RTOL * max(abs(good), abs(bad)) and abs(bad - good) > 1e-12:
        mid = math.sqrt(good * bad) if scale == "log" and good > 0 and bad > 0 \
            else 0.5 * (good + bad)
        ok, v = _verdict_at(controller, target, mid)
        if ok:
            good = mid
        else:
            bad, beyond = mid, v
    return good, beyond


def _exact_upper(controller, target: str) -> float | None:
    """A wall's stiffest stable ``K`` (N/m) in closed form where the exact bound covers
    its case: ``K_exact(m, b, T, B', n) / g_e`` less the fields' stiffness
    (:func:`hapticlab.analysis.stability.stable_max_stiffness`, to a relative 1e-9;
    only where it is an exact value with no stable band above an unstable one); None
    where it does not apply (then the bisection decides)."""
    from ..analysis.stability import stable_max_stiffness

    kind, *rest = target.split(".")
    if kind != "environment" or rest[1] != "stiffness":
        return None
    obj = controller.environment.objects[int(rest[0])]
    sampled = _sampled_case(controller)
    if not isinstance(obj, Wall) or sampled is None or sampled.stiffness_gain <= 0.0:
        return None
    fields_ = [_field_of(o) for o in controller.environment.objects if _is_field(o)]
    if any(isinstance(o, VirtualMass) for o in fields_):
        return None
    b = obj.damping + sum(o.damping for o in fields_)
    k_fields = sum(o.stiffness for o in fields_ if isinstance(o, Spring))
    virtual = sampled.stiffness_gain * b - sampled.damping_shift
    est = stable_max_stiffness(sampled.mass, sampled.damping, sampled.period, virtual,
                               sampled.delay, rtol=1e-9)
    if not est.exact or est.note:
        return None
    return est.value / sampled.stiffness_gain - k_fields


def tunable_bounds(controller, targets=None) -> dict[str, Bound]:
    """The stable range of each tunable of the scene (``targets``: those named, else
    every one) around its current value, within its declared range (what a slider
    reaches): :class:`Bound` per target.

    From the current value, a scan of :data:`SCAN_POINTS` points (on the tunable's own
    scale) towards each end of the range finds the first unstable value, and a bisection
    between it and the last stable one ends within :data:`BOUND_RTOL` of the boundary,
    on its stable side. Where the current value is itself unstable, the stable values of
    a scan of the range nearest to it take its place. A tunable the guard cannot judge
    (a detent's force) has no bound (method ``"not covered"``).
    """
    from ..tunables import scene_tunables

    out: dict[str, Bound] = {}
    for t in scene_tunables(controller):
        if targets is not None and t.target not in targets:
            continue
        if not _judged(controller, t.target):
            out[t.target] = Bound(None, None, METHOD_NONE,
                                  "the guard has no linear model of this object")
            continue
        ok, here = _verdict_at(controller, t.target, t.value)
        start = t.value
        if not ok:
            grid = _grid(t.lower, t.upper, t.scale, 4 * SCAN_POINTS + 1)
            stable = [float(g) for g in grid if _verdict_at(controller, t.target, float(g))[0]]
            if not stable:  # it does not decide: the scene is unstable whatever its value
                out[t.target] = Bound(None, None, here.method if here else METHOD_NONE,
                                      f"no value of {t.target} from {t.lower:g} to "
                                      f"{t.upper:g} makes the scene stable")
                continue
            start = min(stable, key=lambda g: abs(math.log(g / t.value))
                        if t.scale == "log" and g > 0 and t.value > 0 else abs(g - t.value))
        lo, lo_v = _edge(controller, t.target, start, t.lower, t.scale)
        closed = _exact_upper(controller, t.target) if ok else None
        if closed is not None:
            hi = closed if closed < t.upper else None
            hi_v = None if hi is None else CaseVerdict(
                "", False, METHOD_EXACT, f"the exact bound K < {closed:.8g} N/m on this wall")
        else:
            hi, hi_v = _edge(controller, t.target, start, t.upper, t.scale)
        if not ok:  # the current value lies beyond: the stable side's edge is the bound
            if start < t.value:
                hi, hi_v = (start if hi is None else hi), (hi_v or here)
            else:
                lo, lo_v = (start if lo is None else lo), (lo_v or here)
        decider = hi_v or lo_v or here
        method = decider.method if decider is not None else METHOD_NONE
        detail = "; ".join(f"{side} {v.detail}" for side, v in
                           (("above:", hi_v), ("below:", lo_v)) if v is not None)
        out[t.target] = Bound(lo, hi, method, detail)
    return out


@dataclass
class SceneBounds:
    """:func:`tunable_bounds` cached per scene and target (a live run's sliders: a
    slider's bounds are computed once per scene, and a refusal reuses them)."""

    size: int = 4096
    _cache: OrderedDict = field(default_factory=OrderedDict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def get(self, controller, targets=None) -> dict[str, Bound]:
        """The bounds of ``targets`` (every tunable when None) around ``controller``."""
        scene = _case_key(controller, _Case("", controller.environment.objects, None))
        if scene is None:
            return tunable_bounds(controller, targets)
        from ..tunables import scene_tunables

        names = [t.target for t in scene_tunables(controller)
                 if targets is None or t.target in targets]
        with self._lock:
            have = {n: self._cache[(scene, n)] for n in names if (scene, n) in self._cache}
        missing = [n for n in names if n not in have]
        if missing:
            fresh = tunable_bounds(controller, missing)
            have.update(fresh)
            with self._lock:
                for name, bound in fresh.items():
                    self._cache[(scene, name)] = bound
                while len(self._cache) > self.size:
                    self._cache.popitem(last=False)
        return {n: have[n] for n in names}
