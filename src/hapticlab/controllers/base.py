"""What every controller is: a law from sensor readings to a duty cycle.

A controller is made once, from its parameters, the device it drives, the
virtual environment it renders, its sample period and the computation delay
of the loop it runs in (``delay``, whole samples: the command computed at
``t_k`` acts over ``[t_{k+delay}, t_{k+delay+1})``). Sampling is declared on
the controller, not hidden in the engine: a law that must know when its
command acts (the passivity observer books the force that really acted over
each period) reads it from there, and the engine runs the loop with the
controller's declared delay. Making it validates
everything and computes every derived value once (the ros2_controllers
pattern: declare, validate, derive, then run). It then holds no mutable data:
its state lives in a float64 array the caller owns (the Drake pattern), so the
same controller object can serve many runs, a batch, or a live device.

The law itself is a compiled (numba) kernel, a pure function of flat arrays::

    kernel(params, state, environment, measurement, out) -> None

``params``: the packed float64 parameters (:meth:`Controller.pack`);
``state``: the controller's state, updated in place: the law's own state,
then the environment's (its dynamic objects, a virtual mass or a Dahl patch,
``ENV_STATE_PER_ROW`` slots per row of the table); a law that evaluates the
environment finds it at the tail,
``s[environment_slots(s, env):]`` (:func:`hapticlab.environment.environment_slots`),
and calls
:func:`hapticlab.environment.environment_step` on it once per tick;
``environment``: the environment's object table
(:mod:`hapticlab.environment`), made for the controller's period;
``measurement``: the measurement vector (:mod:`hapticlab.device.sensors`);
``out``: laid out by :func:`output_layout`: ``duty_command`` (``out[0]``) is the duty
cycle commanded to the PWM amplifier (nominal range [-1, 1]; beyond it the amplifier
saturates), then the controller's internal signals named by
:attr:`Controller.internal_signals`, in that order; a kernel writes them at the offsets
generated from that layout.

The kernel reads only the measurement vector, never the plant's true state.
The simulation engine calls the kernel from its own compiled loop; a live
runtime calls :meth:`Controller.step` from Python, which costs about a
microsecond (see ``bench/``).

Every kernel is compiled for the one signature :data:`KERNEL_SIGNATURE`
(decorate it with :data:`control_law`), so the engine's loop takes any of them
as a first-class function of type :data:`KERNEL_TYPE` and is compiled and
cached once for all architectures. (Passing kernels as plain dispatchers
instead makes numba key its on-disk cache by each dispatcher's identity,
which later processes cannot read back: "underlying object has vanished".)
The arrays must be float64 and C-contiguous; ``params`` is read-only.

What an architecture declares (class attributes, checked when it is registered or
named in a scenario: :func:`hapticlab.controllers.check_architecture`): its
``name``, ``family``, ``figure`` and ``description``; its parameters, a frozen
:class:`hapticlab.params.Validated` dataclass ``Params`` whose fields are declared
with :func:`hapticlab.params.param` (unit, meaning, bounds; ``hapticlab
architectures NAME`` lists them); the names of its internal signals; whether it
needs a force sensor; and its closed-loop impedance
(:meth:`Controller.closed_loop_impedance`). Nothing in hapticlab asks which class a
controller is: what differs between architectures is what they declare.
"""

from __future__ import annotations

import copyreg
from abc import ABCMeta, abstractmethod
from typing import Any, ClassVar

import numba as nb
import numpy as np
from numba import types

from ..compiled import CompiledFunction
from ..device.device import Device
from ..device.sensors import MEASUREMENT_SIZE
from ..environment import Environment, initial_environment_state
from ..errors import ParameterError
from ..layout import Layout
from ..params import check_number
from ..timing import PERIOD_BOUNDS

#: allowed computation delays (samples): ``c_k`` acts over ``[t_(k+n), t_(k+n+1))``
DELAY_BOUNDS = {"ge": 0, "le": 10_000, "integer": True, "unit": "samples"}

READONLY_VECTOR = types.Array(types.float64, 1, "C", readonly=True)
VECTOR = types.float64[::1]
MATRIX = types.float64[:, ::1]
#: ``kernel(params, state, environment, measurement, out) -> None``
KERNEL_SIGNATURE = types.void(READONLY_VECTOR, VECTOR, MATRIX, VECTOR, VECTOR)
KERNEL_TYPE = types.FunctionType(KERNEL_SIGNATURE)
#: decorator that compiles (and caches) a control law for KERNEL_SIGNATURE
control_law = nb.njit(KERNEL_SIGNATURE, cache=True)


def kernel_address(kernel) -> CompiledFunction:
    """``kernel`` (a law compiled by :data:`control_law`) as a
    :class:`hapticlab.compiled.CompiledFunction` of :data:`KERNEL_TYPE`: its address looked
    up once, for a compiled loop called from Python again and again (the live loop's every
    tick, the stability guard's Jacobians)."""
    if isinstance(kernel, CompiledFunction):
        return kernel
    return CompiledFunction(kernel, KERNEL_TYPE)


def output_layout(internal_signals: tuple[str, ...]) -> Layout:
    """A law's output vector: ``duty_command`` (1), then ``internal_signals`` by name."""
    return Layout.declare(("duty_command", (), "the duty cycle commanded (1)"),
                          *((name, (), "an internal signal") for name in internal_signals),
                          name="controller output")


class ControllerType(ABCMeta):
    """The metaclass of every architecture: an ABC whose classes pickle through
    :func:`_reduce_class` (an architecture from a user's module is found again by its
    reference in another process: the live loop's, a sweep worker's)."""


#: architecture class -> ``(reference, folder)``, for the classes resolved from a
#: ``python:MODULE:CLASS`` reference (filled by :mod:`hapticlab.controllers`)
PLUGIN_ORIGINS: dict[type, tuple[str, str]] = {}


def _reduce_class(cls: type):
    """Pickle a built-in architecture by name, as any class; one resolved from
    ``python:MODULE:CLASS`` as that reference and the folder its module was found in,
    so that the unpickling process resolves it the same way (the folder need not be on
    its ``sys.path``, nor the module imported there)."""
    origin = PLUGIN_ORIGINS.get(cls)
    if origin is None:
        return cls.__qualname__
    from . import resolve_in_folder

    return resolve_in_folder, origin


copyreg.pickle(ControllerType, _reduce_class)


class PackedLaw:
    """What a made law hands its loop, shared by the 1-DoF :class:`Controller` and the
    n-joint :class:`hapticlab.controllers.task_law.TaskLaw`: the kernel's ``params``
    and ``environment`` arrays, which the subclass's ``__init__`` stores as
    ``self._packed`` (read-only) and ``self._table``."""

    _packed: np.ndarray
    _table: np.ndarray

    @property
    def packed(self) -> np.ndarray:
        """The kernel's packed parameters (read-only)."""
        return self._packed

    @property
    def environment_table(self) -> np.ndarray:
        """The kernel's environment table."""
        return self._table

    def __setstate__(self, state: dict) -> None:
        # numpy drops the read-only flag on unpickling; the kernel signature needs it
        self.__dict__.update(state)
        self._packed.setflags(write=False)


class Controller(PackedLaw, metaclass=ControllerType):
    """Base of every control architecture; see the module docstring."""

    #: registry name, e.g. ``"open-loop-impedance"``
    name: ClassVar[str]
    #: ``impedance``, ``admittance``, ``adaptive``, ``robust`` or ``optimal``
    family: ClassVar[str]
    #: the thesis figure it implements
    figure: ClassVar[str]
    #: one line for ``hapticlab architectures``
    description: ClassVar[str]
    #: names (with units) of ``out[1:]``
    internal_signals: ClassVar[tuple[str, ...]] = ()
    #: the frozen dataclass of this architecture's parameters
    Params: ClassVar[type]
    #: the measurement entries this architecture needs (see sensors)
    needs_force_sensor: ClassVar[bool] = False

    def __init__(self, params: Any, device: Device, environment: Environment,
                 period: float, delay: int = 0) -> None:
        if not isinstance(params, self.Params):
            raise ParameterError(
                f"controller parameters for {self.name!r} must be {self.Params.__name__}"
            )
        period = check_number("simulation.period", period, PERIOD_BOUNDS)
        delay = check_number("simulation.delay", delay, DELAY_BOUNDS)
        if self.needs_force_sensor and device.force_sensor is None:
            raise ParameterError(
                f"controller.architecture = {self.name!r} needs a force sensor, and device "
                f"{device.name!r} has none (set device.force_sensor = true to add one)"
            )
        self.params = params
        self.device = device
        self.environment = environment
        self.period = float(period)
        #: computation delay of the loop it runs in (samples)
        self.delay = int(delay)
        self._packed = np.array(self.pack(), dtype=np.float64, order="C")
        self._packed.setflags(write=False)
        self._table = np.ascontiguousarray(environment.table(self.period), dtype=np.float64)
        self._check_kernel()

    def _check_kernel(self) -> None:
        """The kernel must be compiled for :data:`KERNEL_SIGNATURE` (:data:`control_law`):
        the engine's compiled loop takes nothing else, and says so in numba's words."""
        signatures = getattr(self.kernel, "signatures", None) or ()
        if KERNEL_SIGNATURE.args not in [tuple(sig) for sig in signatures]:
            raise ParameterError(
                f"controller.architecture = {self.name!r}: its kernel "
                f"{getattr(self.kernel, '__name__', self.kernel)!r} is not allowed: it must "
                "be compiled with hapticlab.controllers.base.control_law (the signature "
                "kernel(params, state, environment, measurement, out))")

    # -- what each architecture provides -------------------------------------
    @abstractmethod
    def pack(self) -> np.ndarray:
        """Flat float64 parameters of :attr:`kernel`, derived values included."""

    def _law_state(self) -> np.ndarray:
        """A fresh state of the law itself, without the environment's."""
        raise NotImplementedError(f"{type(self).__name__} must define _law_state()")

    def initial_state(self) -> np.ndarray:
        """A fresh state array for one run: the law's state, then the environment's
        (:func:`hapticlab.environment.initial_environment_state`)."""
        return np.concatenate([self._law_state(), initial_environment_state(self._table)])

    @property
    @abstractmethod
    def kernel(self):
        """The compiled control law (see the module docstring)."""

    # -- using it -------------------------------------------------------------
    @property
    def output_size(self) -> int:
        return 1 + len(self.internal_signals)

    def step(self, state: np.ndarray, measurement: np.ndarray,
             out: np.ndarray | None = None) -> np.ndarray:
        """One tick from Python: update ``state`` in place, return ``out``.

        ``measurement`` is the vector laid out in
        :mod:`hapticlab.device.sensors`. Pass a preallocated ``out`` in a
        real-time loop to avoid allocating every tick.
        """
        if out is None:
            out = np.zeros(self.output_size)
        try:
            self.kernel(self._packed, state, self._table, measurement, out)
        except TypeError:  # only on the failing path: the hot path pays nothing
            raise ParameterError(
                "controller.step: state, measurement and out must be C-contiguous float64 "
                f"vectors (sizes {self.initial_state().size}, {MEASUREMENT_SIZE}, "
                f"{self.output_size})"
            ) from None
        return out

    def resolved(self, name: str):
        """The value of parameter ``name`` in use: the given one, or the one derived
        from the device where the field was left out (None where it is not known here;
        architectures that derive values say how)."""
        return getattr(self.params, name, None)

    def closed_loop_impedance(self, zm, ze, zu):
        """The impedance the user feels, ``F/X(s)`` (position form), as a python-control
        ``TransferFunction``: given the device ``zm = m s^2 + b s``, the rendered wall
        ``ze = k_e + b_e s`` (0 in free space) and the hand ``zu = k_u + b_u s`` (0: a
        force source), each a ``TransferFunction``. None where the law has no such
        formula (a nonlinear or adaptive law; :func:`hapticlab.analysis.impedance.
        formula_impedance` then says so). Sampling, the drive and the sensors are left
        out, as the thesis's formulas leave them out (section 1.2)."""
        return None

    def thesis_closed_loop_impedance(self, zm, ze, zu):
        """The thesis's own formula where it differs from :meth:`closed_loop_impedance`
        in contact with a wall (a labelled extra in ``hapticlab impedance``); None
        elsewhere."""
        return None

    def new_measurement(self) -> np.ndarray:
        """A zeroed measurement vector of the right size."""
        return np.zeros(MEASUREMENT_SIZE)
