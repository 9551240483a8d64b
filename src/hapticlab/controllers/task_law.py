"""The contract of a control law on an n-joint device: what the n-joint tick calls.

A task-space law is the n-joint form of an architecture of the registry
(:mod:`hapticlab.controllers`). Like a 1-DoF law it is a compiled kernel of the one
signature :data:`hapticlab.controllers.base.KERNEL_SIGNATURE`::

    kernel(params, state, environment, measurement, out) -> None

so that the n-joint tick takes any of them as a first-class function, compiled and
cached once. What differs is what the vectors hold:

* ``measurement`` is laid out by :data:`TASK_MEASUREMENT`, sized by the joints
  ``n`` and the task axes ``task``: each joint's conditioned encoder angle, velocity
  and current, the F/T sensor's reading at the TCP, and, computed by the tick from
  the measured angles with the mechanism's kernels, the TCP's position and
  velocity ``x_m = f(q_m)``, ``v_m = J(q_m) qd_m``, the Jacobian ``J(q_m)`` and the
  holding torque ``g(q_m)``. A law therefore never calls the mechanism: the kinematics
  are measurements, computed once a tick for every law alike;
* ``environment`` is the task-space object table (today: planes,
  :data:`hapticlab.environment.plane.PLANE_ROW` rows);
* ``out`` is laid out by :func:`task_output_layout`: the ``n`` duties first
  (``duty``, one per joint, nominal range [-1, 1]), then the law's internal signals;
* ``params`` begins with the **address header** :data:`TASK_ADDRESS` (written by
  :class:`TaskLaw`, not by the law): ``n``, ``task`` and where each field of the
  measurement begins, MuJoCo's address arrays (``mjModel.jnt_qposadr``): the layouts
  are sized by ``n`` and ``task`` when the law is made, so a kernel compiled once for
  every device reads its offsets from there, ``q0 = int(p[A_JOINT_POSITION])``, never
  from a hand-written formula (so may a plug-in law; the tick itself writes the
  measurement through an address array of its own,
  :data:`hapticlab.engine.articulated_tick.TICK_ADDRESS`, made from the law's
  :attr:`TaskLaw.measurement_layout` by name, so that a law without this header, a 1-DoF
  kernel at n = 1, runs on it too: :mod:`hapticlab.engine.one_dof_route`). The law's own
  parameters (:meth:`TaskLaw.pack`) follow at :data:`LAW_PARAMS`; a law that writes
  internal signals, or whose parameters are sized by ``n``, packs their offsets (from
  :attr:`TaskLaw.output` and its own sized layout, by name) among its own parameters in
  the same way (:mod:`.task_admittance_law` does). Or, cheaper a tick, it reads only
  ``n`` and ``task`` and finds every field by :func:`offset_terms` (an offset is a
  polynomial in the dimensions, its coefficients read from the declared layout when the
  module is imported: :data:`M_JOINT_POSITION` ... for the measurement, the same numbers
  as the header's), which leaves no address to read a tick and, in a second kernel
  compiled for ``n = task = 1`` (:func:`kernel_for`), compiles to constants
  (:mod:`.task_impedance_law` shows how; the 1-DoF ``simulate`` on the n-joint tick is
  that case: 115-136 -> 71-75 ns a call of the impedance law, the 1-DoF law's 61-68,
  bench/bench_exact_n1.py).

The tick (:func:`hapticlab.engine.articulated_tick.articulated_loop`) calls the kernel
once a tick with the measurement filled and ``out`` as the previous tick left it; it
reads ``out[0:n]`` (the duties, before its start ramp and delay line) and logs the rest.

With ``n = 1`` and a mechanism whose joint is the motor shaft (``J = P``, TCP metres
per motor radian), a law must compute what the 1-DoF architecture of the same name
computes (``tau = J^T F = P F``, ``i_ref = tau / k_t``).

What a law declares (class attributes of :class:`TaskLaw`): its registry ``name``,
``family``, its ``Params`` (a frozen :class:`hapticlab.params.Validated` dataclass,
the ``[controller]`` table of an n-joint scenario), the internal signals it writes
(:attr:`TaskLaw.internal_signals`: ``(name, shape, meaning)``, shapes sized by
``n`` and ``task``), and its needs (:attr:`TaskLaw.needs_force_sensor`,
:attr:`TaskLaw.needs_current_sensor`, :attr:`TaskLaw.min_dof`), checked when it is
made, with one line naming what is missing; and its closed-loop impedance at a posture
(:meth:`TaskLaw.closed_loop_impedance`), the n-joint form of the 1-DoF laws' formula.
"""

from __future__ import annotations

import contextlib
import copy
from abc import ABCMeta, abstractmethod
from typing import Any, ClassVar

import numba as nb
import numpy as np

from ..errors import ParameterError
from ..layout import Layout
from ..params import check_number
from ..timing import PERIOD_BOUNDS
from .base import DELAY_BOUNDS, KERNEL_SIGNATURE, PackedLaw, control_law

#: what an n-joint law reads every tick (``n`` joints, ``task`` task axes)
TASK_MEASUREMENT = Layout.declare(
    ("time", (), "sample time t_k (s)"),
    ("joint_position_rad", ("n",), "each joint's encoder angle q_m, quantised (rad)"),
    ("joint_velocity_rad_per_s", ("n",), "backward difference of q_m, optionally "
                                         "low-passed (rad/s)"),
    ("current_A", ("n",), "each motor's filtered current (A); NaN without a sensor"),
    ("force_N", ("task",), "the F/T sensor's filtered reading at the TCP, hand on TCP, "
                           "task axes (N); NaN when the device has none"),
    ("tcp_position_m", ("task",), "x_m = f(q_m) (m)"),
    ("tcp_velocity_m_per_s", ("task",), "v_m = J(q_m) qd_m (m/s)"),
    ("jacobian", ("task", "n"), "J(q_m), row a = task axis, column j = joint (m/rad)"),
    ("gravity_torque_N_m", ("n",), "g(q_m): the joint torques that hold the measured "
                                   "posture (N*m)"),
    name="task-space measurement")


#: the address header at the front of every n-joint law's packed parameters
TASK_ADDRESS = Layout.declare(
    ("joints", (), "n, the number of joints"),
    ("task_axes", (), "task, the number of task-space axes"),
    *((f"{f.name}_at", (), f"where {f.name} begins in the measurement")
      for f in TASK_MEASUREMENT.fields),
    name="task-space law address header")
_ADDRESS = TASK_ADDRESS.sized()
A_JOINTS = _ADDRESS.offset("joints")
A_TASK = _ADDRESS.offset("task_axes")
A_TIME = _ADDRESS.offset("time_at")
A_JOINT_POSITION = _ADDRESS.offset("joint_position_rad_at")
A_JOINT_VELOCITY = _ADDRESS.offset("joint_velocity_rad_per_s_at")
A_CURRENT = _ADDRESS.offset("current_A_at")
A_FORCE = _ADDRESS.offset("force_N_at")
A_TCP_POSITION = _ADDRESS.offset("tcp_position_m_at")
A_TCP_VELOCITY = _ADDRESS.offset("tcp_velocity_m_per_s_at")
A_JACOBIAN = _ADDRESS.offset("jacobian_at")
A_GRAVITY_TORQUE = _ADDRESS.offset("gravity_torque_N_m_at")
#: where a law's own parameters (:meth:`TaskLaw.pack`) begin in ``params``
LAW_PARAMS = _ADDRESS.size


def offset_terms(layout: Layout, name: str, extra: str | None = None,
                 base: int = 0) -> tuple[int, ...]:
    """Field ``name``'s offset in ``layout`` (plus ``base``) as the polynomial in the
    dimensions ``n``, ``task`` and ``e`` (the dimension ``extra``; none: ``e = 0``)

    .. math:: c_0 + c_1 n + c_2 t + c_3 n t + e (c_4 + c_5 n + c_6 t + c_7 n t),

    its eight coefficients, for :func:`offset_at`. A declared layout packs its fields one
    after the other, so an offset is a sum of the sizes before it, each a product of
    dimensions: multilinear in them while no shape repeats a dimension. The coefficients
    are read from the layout itself, sized at the eight corners of ``{0, 1}^3`` (Moebius
    inversion of the corner values), and checked at four other sizings; every other
    dimension of the layout (``loops``, sized after the field) must leave the offset
    where it is, also checked. Why: a kernel compiled once for every device reads ``n``
    and ``task`` and finds each field at a few integer operations, with no read of an
    address record a tick, and when ``n`` and ``task`` are known (the n = 1 fast path of
    :func:`.task_impedance_law.task_impedance_law`) the offsets are compile-time constants;
    and no offset is a hand-written formula."""
    axes = ("n", "task", extra)
    dims = layout.dimensions
    for d in (extra,) if extra is not None else ():
        if d not in dims:
            raise ValueError(f"layout {layout.name!r} has no dimension {d!r}")
    others = sorted(dims - {"n", "task", extra})

    def offset(n: int, task: int, e: int, other: int = 0) -> int:
        size = dict(zip(axes, (n, task, e), strict=True))
        given = {d: v for d, v in size.items() if d in dims}
        given.update({d: other for d in others})
        return layout.sized(**given).offset(name) + base

    corner = {(i, j, k): offset(i, j, k) for i in (0, 1) for j in (0, 1) for k in (0, 1)}
    terms = []
    for k in (0, 1):  # the order of the docstring's polynomial
        for i, j in ((0, 0), (1, 0), (0, 1), (1, 1)):
            c = 0
            for a in range(i + 1):
                for b in range(j + 1):
                    for d in range(k + 1):
                        c += (-1) ** (i - a + j - b + k - d) * corner[(a, b, d)]
            terms.append(c)
    terms = tuple(terms)
    for n, task, e in ((2, 3, 5), (3, 2, 4), (6, 1, 2), (1, 7, 3)):
        for other in (0, 1, 4) if others else (0,):
            e_used = e if extra is not None else 0
            got = offset(n, task, e_used, other)
            if offset_value(terms, n, task, e_used) != got:
                raise ValueError(
                    f"layout {layout.name!r}: the offset of {name!r} is not multilinear in "
                    f"(n, task, {extra}) or moves with {others}: {got} at n={n}, task={task}, "
                    f"{extra}={e_used}, {others}={other}")
    return terms


def offset_value(c: tuple[int, ...], n: int, task: int, e: int = 0) -> int:
    """:func:`offset_terms`' polynomial at ``n``, ``task``, ``e`` (Python's; the kernels
    use :func:`offset_at`)."""
    return (c[0] + c[1] * n + c[2] * task + c[3] * n * task
            + e * (c[4] + c[5] * n + c[6] * task + c[7] * n * task))


@nb.njit(cache=True, inline="always")
def offset_at(c, n, task, e):
    """:func:`offset_terms`' polynomial at ``n``, ``task``, ``e``, compiled: ``c`` a module
    constant tuple, so each term is a constant times a dimension (0: folded away)."""
    return (c[0] + c[1] * n + c[2] * task + c[3] * n * task
            + e * (c[4] + c[5] * n + c[6] * task + c[7] * n * task))


@contextlib.contextmanager
def one_copy_inliner():
    """While it is open, numba's untyped inliner copies a callee's blocks with one memo.

    Why: numba 0.68's ``InlineWorker.inline_ir`` (``numba/core/inline_closurecall.py``,
    its ``copy_ir``) deep-copies the callee's blocks one by one, and each copy copies
    again the one scope they share (every variable of the function): quadratic in the
    callee's size. Inlining a law's body (``inline="always"``, some 200 blocks after its
    ~90 inlined :func:`offset_at`) took 5.5-6 s of CPU per kernel, half the kernel's
    cold compile (numba/numba#8989 and #9204, NVIDIA/numba-cuda#688 report the same
    copies). One memo gives the copy what a single deep copy of the blocks would: the
    same objects, the blocks sharing one copied scope, as numba's single-scope rule
    for a function's IR expects (numba/numba#7031). The IR after inlining, and so the
    compiled kernel, is unchanged (the law tests' bit-for-bit checks run on it).

    Scoped: numba's module is restored on leaving, so nothing else compiled in the
    process is touched; with an inliner of another shape (not ``copy`` in that module)
    it does nothing."""
    from numba.core import inline_closurecall as ic

    worker = getattr(ic, "InlineWorker", None)
    if getattr(ic, "copy", None) is not copy or worker is None:
        yield
        return
    state: dict = {"scope": None, "memo": None}

    def deepcopy(x, memo=None):
        scope = getattr(x, "scope", None)
        if memo is None and scope is not None:  # a block: one memo per scope copied
            if state["scope"] is not scope:
                state["scope"], state["memo"] = scope, {}
            return copy.deepcopy(x, state["memo"])
        return copy.deepcopy(x, memo)

    original = worker.inline_ir

    def inline_ir(self, *args, **kwargs):
        try:
            return original(self, *args, **kwargs)
        finally:
            state["scope"] = state["memo"] = None

    shim = type("_OneMemoCopy", (), {"deepcopy": staticmethod(deepcopy)})
    ic.copy, worker.inline_ir = shim, inline_ir
    try:
        yield
    finally:
        ic.copy, worker.inline_ir = copy, original


def control_law_one_copy(func):
    """:data:`.base.control_law` compiled under :func:`one_copy_inliner` (for a kernel
    that inlines a law's whole body)."""
    with one_copy_inliner():
        return control_law(func)


def kernel_for(device, general, one_joint):
    """``one_joint`` (a law's kernel compiled for ``n = task = 1``, its offsets and loops
    folded to constants) on a device with one joint and one task axis (the 1-DoF
    ``simulate`` on the n-joint tick), else ``general``. Two kernels, not one with both
    copies inlined: numba compiles the two apart in about the time of each (one kernel
    holding both took 3-7x the old law's compile)."""
    return one_joint if device.dof == 1 and device.task_dim == 1 else general


#: the measurement's fields as :func:`offset_terms` (what the header's ``*_at`` hold)
M_TIME = offset_terms(TASK_MEASUREMENT, "time")
M_JOINT_POSITION = offset_terms(TASK_MEASUREMENT, "joint_position_rad")
M_JOINT_VELOCITY = offset_terms(TASK_MEASUREMENT, "joint_velocity_rad_per_s")
M_CURRENT = offset_terms(TASK_MEASUREMENT, "current_A")
M_FORCE = offset_terms(TASK_MEASUREMENT, "force_N")
M_TCP_POSITION = offset_terms(TASK_MEASUREMENT, "tcp_position_m")
M_TCP_VELOCITY = offset_terms(TASK_MEASUREMENT, "tcp_velocity_m_per_s")
M_JACOBIAN = offset_terms(TASK_MEASUREMENT, "jacobian")
M_GRAVITY_TORQUE = offset_terms(TASK_MEASUREMENT, "gravity_torque_N_m")


def address_header(n: int, task: int) -> np.ndarray:
    """The :data:`TASK_ADDRESS` header for ``n`` joints and ``task`` axes, from the
    sized :data:`TASK_MEASUREMENT` by name."""
    meas = TASK_MEASUREMENT.sized(n=n, task=task)
    return _ADDRESS.pack(joints=n, task_axes=task,
                         **{f"{f.name}_at": meas.offset(f.name) for f in TASK_MEASUREMENT.fields})


def task_output_layout(internal_signals: tuple = ()) -> Layout:
    """An n-joint law's output: ``duty`` (``n``), then its internal signals
    (``(name, shape, meaning)``)."""
    return Layout.declare(("duty", ("n",), "each joint's duty cycle commanded (1)"),
                          *internal_signals, name="task-space controller output")


class TaskLaw(PackedLaw, metaclass=ABCMeta):
    """Base of every n-joint law (the module's docstring).

    Made once from its parameters, the device (an
    :class:`~hapticlab.device.articulated.ArticulatedDevice`), the task-space object
    table, the sample period and the computation delay; it then holds no mutable data
    (its state lives in an array the caller owns, as for the 1-DoF laws). Its
    :attr:`packed` (:class:`~hapticlab.controllers.base.PackedLaw`) is
    :data:`TASK_ADDRESS`, then :meth:`pack`."""

    #: the registry name of the architecture it is the n-joint form of
    name: ClassVar[str]
    #: ``impedance``, ``admittance``, ``adaptive``, ``robust``, ``optimal``, ``excitation``
    family: ClassVar[str]
    #: the frozen dataclass of its parameters
    Params: ClassVar[type]
    #: ``(name, shape, meaning)`` of ``out`` after the duties
    internal_signals: ClassVar[tuple] = ()
    needs_force_sensor: ClassVar[bool] = False
    needs_current_sensor: ClassVar[bool] = False
    min_dof: ClassVar[int] = 1

    def __init__(self, params: Any, device, environment_table: np.ndarray, period: float,
                 delay: int = 0) -> None:
        if not isinstance(params, self.Params):
            raise ParameterError(f"controller parameters for {self.name!r} must be "
                                 f"{self.Params.__name__}")
        self.period = float(check_number("simulation.period", period, PERIOD_BOUNDS))
        self.delay = int(check_number("simulation.delay", delay, DELAY_BOUNDS))
        if device.dof < self.min_dof:
            raise ParameterError(f"controller.architecture = {self.name!r} needs at least "
                                 f"{self.min_dof} joints; device {device.name!r} has "
                                 f"{device.dof}")
        if self.needs_force_sensor and device.force_sensor is None:
            raise ParameterError(
                f"controller.architecture = {self.name!r} needs a force sensor at the TCP, "
                f"and device {device.name!r} has none (set device.force_sensor = true)")
        self.params = params
        self.device = device
        self.measurement_layout = TASK_MEASUREMENT.sized(n=device.dof, task=device.task_dim)
        output = task_output_layout(self.internal_signals)
        # sized by the dimensions its fields use (a law whose signals are all per joint
        # has no task-shaped field, and Layout.sized refuses an unused dimension)
        self.output = output.sized(**{k: v for k, v in (("n", device.dof),
                                                        ("task", device.task_dim))
                                      if k in output.dimensions})
        self._table = np.ascontiguousarray(environment_table, dtype=np.float64)
        self._packed = np.ascontiguousarray(np.concatenate(
            [address_header(device.dof, device.task_dim),
             np.asarray(self.pack(), dtype=np.float64).reshape(-1)]))
        self._packed.setflags(write=False)
        signatures = getattr(self.kernel, "signatures", None) or ()
        if KERNEL_SIGNATURE.args not in [tuple(sig) for sig in signatures]:
            raise ParameterError(
                f"controller.architecture = {self.name!r}: its kernel is not compiled with "
                "hapticlab.controllers.base.control_law")

    @abstractmethod
    def pack(self) -> np.ndarray:
        """Flat float64 parameters of :attr:`kernel`: the law's own, which the kernel
        finds at ``params[LAW_PARAMS:]`` (the base puts the address header first).
        :attr:`measurement_layout` and :attr:`output` are sized when it is called."""

    @abstractmethod
    def initial_state(self) -> np.ndarray:
        """A fresh state array for one run (at least one slot)."""

    @property
    @abstractmethod
    def kernel(self):
        """The compiled law (:data:`hapticlab.controllers.base.control_law`)."""

    def new_measurement(self) -> np.ndarray:
        return np.zeros(self.measurement_layout.size)

    def resolved(self, name: str):
        """The value of parameter ``name`` in use: the given one, or the one derived from the
        device where the field was left out and one number says it (None otherwise: a
        default derived per joint or per axis)."""
        return getattr(self.params, name, None)

    def closed_loop_impedance(self, port, s):
        """The impedance the user feels at the TCP, ``F = Z(s) X`` (position form, a task
        matrix at each ``s``: complex, shape ``(len(s), task, task)``), about the held
        posture of ``port`` (a :class:`hapticlab.controllers.task_port.TaskPort`: the device
        linearised there, the wall touched and the hand), as the 1-DoF
        :meth:`hapticlab.controllers.base.Controller.closed_loop_impedance` is about its
        axis: the continuous law, its drive ideal, its sensors exact, no dry friction.
        None where the law has no such formula (an adaptive law, an open-loop excitation);
        :func:`hapticlab.analysis.task_impedance.task_formula_impedance` then says so."""
        return None

    def joint_values(self, name: str):
        """The per-joint field ``name`` as this law uses it, one number per joint: the list
        given, or the default it derives from the device where the file leaves the field
        out. None where ``name`` is no per-joint field of the law. A sweep's or a tune's
        path to one joint's entry (``controller.FIELD.J``) starts from it
        (:mod:`hapticlab.sweep.joint_fields`), so each law answers from its own
        derivation. The base law has no per-joint field."""
        return None

    def default_warnings(self, posture, hand=None) -> tuple[str, ...]:
        """Sentences saying where this law's parameters do not suit its device, the run's
        start ``posture`` (rad, one per joint) and its ``hand`` (a
        :class:`hapticlab.operator.TaskSpaceHand` or None): each names the parameter, what
        it does there and what to set instead. The run's summary shows them in words and
        in its JSON ``warnings``. The base law has none."""
        return ()

    def formula_notes(self) -> tuple[str, ...]:
        """What this law's :meth:`closed_loop_impedance` leaves out beyond what every
        formula leaves out (a nonlinear term, a sampled filter written as its continuous
        form), each a sentence: they go to the result's ``warnings``."""
        return ()

    def step(self, state: np.ndarray, measurement: np.ndarray,
             out: np.ndarray | None = None) -> np.ndarray:
        """One tick from Python: update ``state`` in place, return ``out``."""
        if out is None:
            out = np.zeros(self.output.size)
        self.kernel(self._packed, state, self._table, measurement, out)
        return out


def task_tunables(law) -> list:
    """The law's tunables (:class:`hapticlab.tunables.Tunable`): each field of its
    ``Params`` that declares a ``tune`` range, as the 1-DoF laws declare them
    (:func:`hapticlab.tunables.scene_tunables`), the range evaluated for its n-joint
    device and widened to take in the value in use (:meth:`TaskLaw.resolved`); a field
    whose value is derived per task axis (no one number) is left out. A per-joint field
    that declares ``joint_tune`` (:func:`.task_impedance_family.joint_param`) gives one
    tunable per joint, ``controller.FIELD.J``, its range that joint's, widened to take in
    the joint's value in use (:meth:`TaskLaw.joint_values`). Each ``target`` is the
    field's path in an n-joint scenario, which ``hapticlab tune --parameter
    PATH=LOW:HIGH`` and a sweep's axes take."""
    from ..params import declared_fields
    from ..tunables import Tunable, declared_range

    def tunable(target, label, f, lower, upper, scale, value):
        value = float(value)
        if scale == "log" and value <= 0.0:
            scale = "linear"  # a log range cannot hold the scene's value: the 1-DoF rule
        return Tunable(target, label, f.metadata["doc"], f.metadata["unit"],
                       min(float(lower), value), max(float(upper), value), scale, value)

    out = []
    for f in declared_fields(law.params):
        joint_tune = f.metadata.get("joint_tune")
        values = law.joint_values(f.name) if joint_tune is not None else None
        if values is not None:
            lowers, uppers, scale = joint_tune(law.device)
            out.extend(tunable(f"controller.{f.name}.{j}", f"{f.name.replace('_', ' ')} {j}",
                               f, lo, hi, scale, v)
                       for j, (lo, hi, v) in enumerate(zip(lowers, uppers, values,
                                                           strict=True)))
            continue
        rng = declared_range(f.metadata, law.device)
        value = law.resolved(f.name)
        if rng is None or value is None:
            continue
        out.append(tunable(f"controller.{f.name}", f.name.replace("_", " "), f, *rng, value))
    return out
