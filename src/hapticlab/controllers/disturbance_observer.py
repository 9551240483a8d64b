"""Robust control: impedance rendering with a disturbance observer (thesis section 1.2).

The disturbance observer (DOB) of Ohnishi (Ohnishi, Shibata and Murakami,
"Motion control for advanced mechatronics", IEEE/ASME Trans. Mechatronics
1(1), 1996) makes the device behave like a nominal model ``P_n = 1/(m_n s^2 +
b_n s)`` whatever its friction and within a range of mass and damping error.
Everything that makes the measured motion differ from what the nominal model
and the known forces (the motor's command ``F_m``, the hand's ``F_s`` from
the force sensor, so that the user's force is *not* rejected) would give is
lumped into a disturbance, estimated through a low-pass ``Q`` and cancelled:

.. math::

    \\hat d = Q(s)\\,\\big[(m_n s^2 + b_n s) X - F_m - F_s\\big], \\qquad
    Q(s) = \\frac{w_q^2}{s^2 + 2 \\zeta_q w_q s + w_q^2}

    F_m = F_e - \\hat d

so that within ``Q``'s bandwidth the user feels
``X/F = 1/(Z_u + Z_n + Z_e)``: the nominal device, friction gone. ``F_m``
enters the observer one sample late (it is being computed), as the force
asked of the motor after its current limit, so the observer does not wind up
in saturation. Both filters, ``Q (m_n s^2 + b_n s)`` on the encoder position
and ``Q`` on the forces, are discretized by Tustin.

The observer starts at rest at the first measured position: the position filter's
state is its rest state under ``x_m(0)`` (``(I - A)^-1 B x_m(0)``), so a device held
still reads ``d = 0`` from the first tick, since ``Q Z_n`` has no DC gain. Started
from a zero state instead, it read ``x_m(0)`` as a step at ``t = 0`` and answered
with its impulse, the Tustin filter's direct term times ``x_m(0)``: a start 20 mm from
the origin on ``kth-ballscrew`` read a disturbance of 2.8e4 N at tick 0, decaying over
the filter's time constant, and the law asked the current limit for its cancellation
(found by comparing this law with its n-joint form, which starts at rest;
``tests/test_observer_start.py``). A start at ``x_m(0) = 0`` is unchanged.

The observer trusts that the motor produces the force asked of it. Through
the thesis device's PI current loop, which its 37 rad/s current filter leaves
a 4.5 Hz, zeta 0.1 pair, it does not, and the observer loop is unstable;
so by default the force is applied by a direct voltage drive (``R i_ref``
plus back-EMF compensation; the winding's L/R is 0.3 ms), as for the
admittance family. ``current_loop = true`` uses the PI loop instead.

Robust stability (small-gain theorem, e.g. Shim and Jo, Automatica 45,
2009): with the true plant ``P = P_n (1 + Delta)``, the loop stays stable
while ``|Q(jw) Delta(jw)| < 1`` at every frequency. For a mass and damping
error ``m = m_n (1 + e_m)``, ``b = b_n (1 + e_b)``,
``Delta = -(e_m m_n s + e_b b_n) / (m s + b)``. With ``zeta_q >= 1/sqrt(2)``
(``|Q| <= 1``; the default is 0.75) and equal errors ``|Delta| = |e| / (1 + e)``: the stated
range, mass and damping each between 0.6 and 2 times nominal, keeps the bound
at or below 0.67 (:func:`robustness_margin` computes it with python-control
over a frequency grid; the tests check every corner of the range).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..device.sensors import CURRENT, FORCE, POSITION, VELOCITY
from ..environment import environment_slots, environment_step
from ..layout import Layout
from ..params import param
from .base import Controller, control_law, output_layout
from .current_loop import CURRENT_LOOP_SIZE, CURRENT_LOOP_STATE_SIZE, pack_current_loop
from .current_loop_impedance import CurrentLoopParams, refuse_passivity_control
from .filters import (
    FILTER_SIZE,
    FILTER_STATE_SIZE,
    filter_rest_state,
    filter_step,
    pack_filter,
)
from .force_stage import current_for_force, drive_voltage, force_stage_values, law_parameters

if TYPE_CHECKING:  # python-control is imported where used: the live loop never needs it
    import control as ct

#: the law's parameters
PARAMS = law_parameters(
    ("back_emf_compensation", (), "k_e / P (V*s/m)"),
    ("supply_V", (), "U"),
    ("resistance_ohm", (), "R"),
    ("use_current_loop", (), "1: the PI current loop, 0: u = R i_ref"),
    ("position_filter", (FILTER_SIZE,), "Q Z_n, the nominal model through Q"),
    ("force_filter", (FILTER_SIZE,), "Q"),
    ("current_loop", (CURRENT_LOOP_SIZE,), "the PI current loop"),
    ("position_filter_rest", (FILTER_STATE_SIZE,),
     "(I - A)^-1 B of Q Z_n: its state at rest under 1 m"),
    name="disturbance observer parameters")
#: the law's state
STATE = Layout.declare(
    ("current_loop", (CURRENT_LOOP_STATE_SIZE,), "the PI current loop's state"),
    ("position_filter", (FILTER_STATE_SIZE,), "Q Z_n's state"),
    ("force_filter", (FILTER_STATE_SIZE,), "Q's state"),
    ("motor_force_N", (), "the force asked of the motor, after its limit"),
    ("started", (), "1 after the first tick"),
    name="disturbance observer state")
_P = PARAMS.sized(n=1)
_RATIO = _P.offset("force_stage.ratio_m_per_rad")
_KT = _P.offset("force_stage.torque_constant_N_m_per_A")
_IMAX = _P.offset("force_stage.max_current_A")
_EMF = _P.offset("back_emf_compensation")
_SUPPLY = _P.offset("supply_V")
_R = _P.offset("resistance_ohm")
_USE_LOOP = _P.offset("use_current_loop")
_QX = _P.offset("position_filter")
_QF = _P.offset("force_filter")
_LOOP = _P.offset("current_loop")
_REST = _P.offset("position_filter_rest")
_S = STATE.sized()
_S_QX = _S.offset("position_filter")
_S_QF = _S.offset("force_filter")
_S_FM = _S.offset("motor_force_N")
_S_STARTED = _S.offset("started")
STATE_SIZE = _S.size

INTERNAL_SIGNALS = ("environment_force_N", "disturbance_estimate_N", "force_command_N",
                    "current_reference_A")
_O = output_layout(INTERNAL_SIGNALS).sized()
_O_DUTY = _O.offset("duty_command")
_O_ENV = _O.offset("environment_force_N")
_O_D_HAT = _O.offset("disturbance_estimate_N")
_O_FORCE = _O.offset("force_command_N")
_O_I_REF = _O.offset("current_reference_A")


@dataclass(frozen=True)
class DisturbanceObserverParams(CurrentLoopParams):
    """Current loop targets plus the nominal model and the Q filter."""

    nominal_mass: float | None = param("kg", "m_n; default: the device's reflected mass",
                                       gt=0.0, optional=True, default=None)
    nominal_damping: float | None = param("N*s/m", "b_n; default: the device's", ge=0.0,
                                          optional=True, default=None)
    observer_bandwidth: float = param("rad/s", "w_q of the Q filter", gt=0.0, default=60.0,
                                      tune=(5.0, 500.0, "log"))
    observer_damping: float = param("1", "zeta_q of the Q filter", gt=0.0, default=0.75,
                                    tune=(0.2, 2.0, "linear"))
    current_loop: bool = False

    def _check(self) -> None:
        super()._check()
        refuse_passivity_control(self, "disturbance-observer-impedance")

    def nominal(self, device) -> tuple[float, float]:
        m = device.mass if self.nominal_mass is None else self.nominal_mass
        b = device.damping if self.nominal_damping is None else self.nominal_damping
        return m, b

    def q_filter(self) -> ct.TransferFunction:
        import control as ct
        w, z = self.observer_bandwidth, self.observer_damping
        return ct.tf([w * w], [1.0, 2.0 * z * w, w * w])


def robustness_margin(params: DisturbanceObserverParams, device, mass_error: float,
                      damping_error: float, frequencies=None) -> float:
    """``max_w |Q(jw) Delta(jw)|`` for a plant with relative mass and damping errors
    (python-control frequency response); below 1 the loop is robustly stable."""
    import control as ct
    m_n, b_n = params.nominal(device)
    m, b = m_n * (1 + mass_error), b_n * (1 + damping_error)
    delta = ct.tf([-mass_error * m_n, -damping_error * b_n], [m, b])
    w = np.logspace(-2, 5, 2000) if frequencies is None else frequencies
    resp = ct.frequency_response(params.q_filter() * delta, w)
    return float(np.max(np.abs(resp.complex)))


@control_law
def _dob_kernel(p, s, env, meas, out):
    x = meas[POSITION]
    v = meas[VELOCITY]
    f_env = environment_step(env, s[environment_slots(s, env):], x, v)
    if s[_S_STARTED] == 0.0:  # at rest at the first position: Q Z_n of a constant is 0
        s[_S_STARTED] = 1.0
        for k in range(FILTER_STATE_SIZE):
            s[_S_QX + k] = p[_REST + k] * x
    d_hat = (filter_step(p[_QX:_QF], s[_S_QX:_S_QF], x)
             - filter_step(p[_QF:_LOOP], s[_S_QF:_S_FM], s[_S_FM] + meas[FORCE]))
    force = f_env - d_hat
    i_ref = current_for_force(p, force)
    s[_S_FM] = i_ref * p[_KT] / p[_RATIO]  # the force asked of the motor, after its limit
    u = drive_voltage(p[_USE_LOOP], p[_LOOP:], s, i_ref, meas[CURRENT], p[_R], p[_EMF] * v)
    out[_O_DUTY] = u / p[_SUPPLY]
    out[_O_ENV] = f_env
    out[_O_D_HAT] = d_hat
    out[_O_FORCE] = force
    out[_O_I_REF] = i_ref


@functools.lru_cache(maxsize=256)
def _packed_observer(prm, d, period: float):
    """``(packed parameters, current-loop design)`` of the observer law for ``prm`` on
    device ``d`` at ``period`` (s): one design per distinct triple (all three are frozen
    and hashable). Its filters are python-control designs sampled by Tustin, ~0.12 s of
    CPU a controller: ``compare`` makes 31 of this law, the stability guard's bounds
    one per point they try."""
    import control as ct

    m_n, b_n = prm.nominal(d)
    q = prm.q_filter()
    qx = pack_filter(q * ct.tf([m_n, b_n, 0.0], [1.0]), period)
    qf = pack_filter(q, period)
    design = prm.design(d)
    loop = pack_current_loop(design, period, d.amplifier.supply_voltage)
    packed = _P.pack(
        force_stage=force_stage_values(d),
        back_emf_compensation=d.emf_per_velocity,
        supply_V=d.amplifier.supply_voltage,
        resistance_ohm=d.motor.resistance,
        use_current_loop=1.0 if prm.current_loop else 0.0,
        position_filter=qx, force_filter=qf, current_loop=loop,
        position_filter_rest=filter_rest_state(qx))
    packed.setflags(write=False)  # shared by every controller of the triple
    return packed, design


class DisturbanceObserverImpedance(Controller):
    """Impedance rendering with a disturbance observer; see the module docstring."""

    name = "disturbance-observer-impedance"
    family = "robust"
    figure = "1.12 (robust control: disturbance observer)"
    description = "disturbance observer on a nominal model cancels friction and model error"
    internal_signals = INTERNAL_SIGNALS
    Params = DisturbanceObserverParams
    needs_force_sensor = True

    def pack(self) -> np.ndarray:
        packed, self.design = _packed_observer(self.params, self.device, self.period)
        return packed  # (the base class copies it)

    def closed_loop_impedance(self, zm, ze, zu):
        """From ``F_m = -Q (Z_n X - F_m - F_s)`` and ``Z_m X = F_m + F_s`` (the wall's
        force in ``F_m``): ``Z = Z_u + (1 - Q) Z_m + Q Z_n + Z_e``, the nominal model
        within the observer's bandwidth."""
        import control as ct

        m_n, b_n = self.params.nominal(self.device)
        q = self.params.q_filter()
        zn = ct.tf([m_n, b_n, 0.0], [1.0])
        return zu + ct.minreal((1 - q) * zm + q * zn, verbose=False) + ze

    def _law_state(self) -> np.ndarray:
        return np.zeros(STATE_SIZE)

    @property
    def kernel(self):
        return _dob_kernel
