"""Adaptive control: friction and gravity compensation with online estimates (section 1.2).

The compensation of :mod:`gravity_compensation` needs the device's damping,
Coulomb friction and weight; here they are estimated while the device is
used (the "adjustment block" of the thesis's fig. 1.11), by recursive least
squares with exponential forgetting (Astrom and Wittenmark, *Adaptive
Control*, 2nd ed., section 2.2) on the device's force balance:

.. math::

    m a + b v + F_c \\,\\mathrm{sat}(v / v_b) + g_0 = F_m + F_s,
    \\qquad \\theta = [m, b, F_c, g_0], \\quad
    \\varphi = [a, v, \\mathrm{sat}(v/v_b), 1]

with ``F_m = (k_t/P) i`` from the measured current, ``F_s`` the force
sensor and ``g_0 = -F_g`` the weight along the axis. The sensors filter the
current and the force with different first-order filters (37 and 10 rad/s on
the thesis device), so each side goes through the filters it has not yet
passed, and all through one more low-pass (``regressor_cutoff``) that smooths
the differenced velocity and acceleration: every term then sees the same
linear filter, and the linear-in-parameters equation still holds. The
estimate update, with forgetting factor ``lambda``:

.. math::

    K = \\frac{P \\varphi}{\\lambda + \\varphi^T P \\varphi}, \\quad
    \\theta \\leftarrow \\theta + K (y - \\varphi^T \\theta), \\quad
    P \\leftarrow (P - K \\varphi^T P) / \\lambda

The compensation then renders ``F_cmd = F_e + s_b b_hat v + F_c_hat sat(v/v_b)
+ g_0_hat`` (``s_b`` the share of damping cancelled, 0.9 as for the fixed
compensator), by a direct voltage drive with back-EMF compensation (through
the thesis device's PI loop and its 37 rad/s current filter the compensated
loop is not stable; ``current_loop = true`` uses it). Known bias: the
backward-difference velocity and acceleration lag the forces by half and one
sample, which biases the mass estimate by about ``b T / 2`` (2% on the thesis
device).
Estimates are clipped at zero for ``m``, ``b``, ``F_c`` before use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..device.sensors import CURRENT, FORCE, POSITION, VELOCITY
from ..environment import environment_slots, environment_step
from ..errors import ParameterError
from ..layout import Layout
from ..params import param
from .base import Controller, control_law, output_layout
from .current_loop import CURRENT_LOOP_SIZE, CURRENT_LOOP_STATE_SIZE, pack_current_loop
from .current_loop_impedance import CurrentLoopParams, refuse_passivity_control
from .force_stage import current_for_force, drive_voltage, force_stage_values, law_parameters
from .friction_compensation import DEFAULT_VISCOUS_SHARE

N_THETA = 4
#: the law's parameters
PARAMS = law_parameters(
    ("back_emf_compensation", (), "k_e / P (V*s/m)"),
    ("supply_V", (), "U"),
    ("period_s", (), "T"),
    ("current_filter", (), "a of the device's current filter, replayed on the sensed force "
                          "and the regressors"),
    ("force_filter", (), "a of the device's force filter, replayed on the motor force"),
    ("regressor_filter", (), "a of the common low-pass on both sides"),
    ("forgetting", (), "lambda of the least squares"),
    ("velocity_band", (), "v_b of the softened sign (m/s)"),
    ("viscous_share", (), "s_b, the share of the estimated damping cancelled"),
    ("compensate", (), "1: the estimates feed the compensation"),
    ("resistance_ohm", (), "R"),
    ("use_current_loop", (), "1: the PI current loop, 0: u = R i_ref"),
    ("initial_estimate", (N_THETA,), "theta(0): mass, damping, Coulomb, weight"),
    ("initial_covariance", (), "p0 of P(0) = p0 I"),
    ("current_loop", (CURRENT_LOOP_SIZE,), "the PI current loop"),
    name="adaptive compensation parameters")
#: the law's state
STATE = Layout.declare(
    ("current_loop", (CURRENT_LOOP_STATE_SIZE,), "the PI current loop's state"),
    ("estimate", (N_THETA,), "theta"),
    ("covariance", (N_THETA, N_THETA), "P, row-major"),
    ("output_filters", (4,), "the motor force through the force filter and the common "
                             "low-pass, then the sensed force through the current filter and "
                             "the common low-pass"),
    ("regressor_filters", (N_THETA, 3), "each regressor through the current, force and "
                                        "common filters"),
    ("previous_velocity", (), "v at the previous tick (m/s)"),
    ("started", (), "1 after the first tick"),
    name="adaptive compensation state")
_P = PARAMS.sized(n=1)
_RATIO = _P.offset("force_stage.ratio_m_per_rad")
_KT = _P.offset("force_stage.torque_constant_N_m_per_A")
_IMAX = _P.offset("force_stage.max_current_A")
_EMF = _P.offset("back_emf_compensation")
_SUPPLY = _P.offset("supply_V")
_PERIOD = _P.offset("period_s")
_A_I = _P.offset("current_filter")
_A_F = _P.offset("force_filter")
_A_H = _P.offset("regressor_filter")
_LAMBDA = _P.offset("forgetting")
_V_BAND = _P.offset("velocity_band")
_SHARE = _P.offset("viscous_share")
_USE = _P.offset("compensate")
_R = _P.offset("resistance_ohm")
_USE_LOOP = _P.offset("use_current_loop")
_THETA0 = _P.offset("initial_estimate")
_P0 = _P.offset("initial_covariance")
_LOOP = _P.offset("current_loop")
_S = STATE.sized()
_S_THETA = _S.offset("estimate")
_S_P = _S.offset("covariance")
_S_FILT = _S.offset("output_filters")
# the regressors' filters, from the start of the filter block the kernel slices
_F_REGRESSOR = _S.offset("regressor_filters") - _S_FILT
_S_PREV_V = _S.offset("previous_velocity")
_S_STARTED = _S.offset("started")
STATE_SIZE = _S.size

INTERNAL_SIGNALS = ("environment_force_N", "compensation_force_N", "mass_estimate_kg",
                    "damping_estimate_Ns_per_m", "coulomb_estimate_N", "weight_estimate_N")
_O = output_layout(INTERNAL_SIGNALS).sized()
_O_DUTY = _O.offset("duty_command")
_O_ENV = _O.offset("environment_force_N")
_O_COMP = _O.offset("compensation_force_N")
_O_MASS = _O.offset("mass_estimate_kg")
_O_DAMPING = _O.offset("damping_estimate_Ns_per_m")
_O_COULOMB = _O.offset("coulomb_estimate_N")
_O_WEIGHT = _O.offset("weight_estimate_N")


@dataclass(frozen=True)
class AdaptiveCompensationParams(CurrentLoopParams):
    """Current loop targets, the estimator's tuning and its initial guesses."""

    initial_mass: float = param("kg", "m at start", ge=0.0, default=100.0)
    initial_damping: float = param("N*s/m", "b at start", ge=0.0, default=1000.0)
    initial_coulomb: float = param("N", "F_c at start", ge=0.0, default=0.0)
    initial_weight: float = param("N", "g_0 at start", default=0.0)
    initial_covariance: float = param("1", "P(0) = p0 I", gt=0.0, default=1.0e6)
    forgetting: float = param("1", "forgetting factor lambda", gt=0.9, le=1.0, default=0.9995,
                              tune=(0.99, 1.0, "linear"))
    regressor_cutoff: float = param("rad/s", "the common low-pass on both sides", gt=0.0,
                                    default=30.0, tune=(1.0, 300.0, "log"))
    velocity_band: float = param("m/s", "v_b of the softened sign", gt=0.0, default=2e-4)
    viscous_share: float = param("1", "s_b, share of the estimated damping cancelled",
                                 ge=0.0, le=1.0, default=DEFAULT_VISCOUS_SHARE)
    compensate: bool = True
    current_loop: bool = False

    def _check(self) -> None:
        super()._check()
        refuse_passivity_control(self, "adaptive-compensated-impedance")


@control_law
def _adaptive_kernel(p, s, env, meas, out):
    x = meas[POSITION]
    v = meas[VELOCITY]
    T = p[_PERIOD]
    th = s[_S_THETA:_S_P]
    P = s[_S_P:_S_FILT].reshape((N_THETA, N_THETA))
    f = s[_S_FILT:_S_PREV_V]  # the output filters, then the regressors' (STATE)
    if s[_S_STARTED] == 0.0:
        th[:] = p[_THETA0:_P0]
        P[:, :] = 0.0
        for k in range(N_THETA):
            P[k, k] = p[_P0]
        s[_S_PREV_V] = v
        s[_S_STARTED] = 1.0
    acc = (v - s[_S_PREV_V]) / T
    s[_S_PREV_V] = v
    band = p[_V_BAND]
    r = v / band
    sgn = 1.0 if r > 1.0 else (-1.0 if r < -1.0 else r)

    a_i, a_f, a_h = p[_A_I], p[_A_F], p[_A_H]
    motor = p[_KT] / p[_RATIO] * meas[CURRENT]
    # y: motor force (already through the current filter) -> force filter -> common
    f[0] = a_f * f[0] + (1.0 - a_f) * motor
    f[1] = a_h * f[1] + (1.0 - a_h) * f[0]
    f[2] = a_i * f[2] + (1.0 - a_i) * meas[FORCE]
    f[3] = a_h * f[3] + (1.0 - a_h) * f[2]
    y = f[1] + f[3]
    phi = np.empty(N_THETA)
    raw = (acc, v, sgn, 1.0)
    for k in range(N_THETA):
        base = _F_REGRESSOR + 3 * k
        f[base] = a_i * f[base] + (1.0 - a_i) * raw[k]
        f[base + 1] = a_f * f[base + 1] + (1.0 - a_f) * f[base]
        f[base + 2] = a_h * f[base + 2] + (1.0 - a_h) * f[base + 1]
        phi[k] = f[base + 2]
    # recursive least squares with forgetting
    lam = p[_LAMBDA]
    Pphi = P @ phi
    gain = Pphi / (lam + phi @ Pphi)
    err = y - phi @ th
    for k in range(N_THETA):
        th[k] += gain[k] * err
    for i in range(N_THETA):
        for j in range(N_THETA):
            P[i, j] = (P[i, j] - gain[i] * Pphi[j]) / lam

    f_env = environment_step(env, s[environment_slots(s, env):], x, v)
    comp = 0.0
    if p[_USE] > 0.0:
        comp = (p[_SHARE] * max(th[1], 0.0) * v + max(th[2], 0.0) * sgn + th[3])
    force = f_env + comp
    i_ref = current_for_force(p, force)
    u = drive_voltage(p[_USE_LOOP], p[_LOOP:], s, i_ref, meas[CURRENT], p[_R], p[_EMF] * v)
    out[_O_DUTY] = u / p[_SUPPLY]
    out[_O_ENV] = f_env
    out[_O_COMP] = comp
    out[_O_MASS] = th[0]
    out[_O_DAMPING] = th[1]
    out[_O_COULOMB] = th[2]
    out[_O_WEIGHT] = th[3]


class AdaptiveCompensatedImpedance(Controller):
    """Friction and gravity compensation with recursive least-squares estimates."""

    name = "adaptive-compensated-impedance"
    family = "adaptive"
    figure = "1.11 (adaptive control), on the compensation of 1.15-1.17"
    description = "RLS estimates of mass, damping, Coulomb friction and weight feed compensation"
    internal_signals = INTERNAL_SIGNALS
    Params = AdaptiveCompensationParams
    needs_force_sensor = True

    def pack(self) -> np.ndarray:
        d, prm, T = self.device, self.params, self.period
        fs = d.force_sensor

        def coef(cutoff):
            return math.exp(-cutoff * T) if cutoff > 0 else 0.0

        if d.encoder.velocity_filter_cutoff > 0:
            raise ParameterError(
                "adaptive-compensated-impedance: the device's velocity filter "
                f"({d.encoder.velocity_filter_cutoff:g} rad/s) is not equalized in the "
                "regression yet; set velocity_filter_cutoff = 0")
        self.design = prm.design(d)
        return _P.pack(
            force_stage=force_stage_values(d),
            back_emf_compensation=d.emf_per_velocity,
            supply_V=d.amplifier.supply_voltage,
            period_s=T,
            current_filter=coef(d.current_sensor.current_filter_cutoff),
            force_filter=coef(fs.force_filter_cutoff if fs is not None else 0.0),
            regressor_filter=coef(prm.regressor_cutoff),
            forgetting=prm.forgetting,
            velocity_band=prm.velocity_band,
            viscous_share=prm.viscous_share,
            compensate=1.0 if prm.compensate else 0.0,
            resistance_ohm=d.motor.resistance,
            use_current_loop=1.0 if prm.current_loop else 0.0,
            initial_estimate=[prm.initial_mass, prm.initial_damping, prm.initial_coulomb,
                              prm.initial_weight],
            initial_covariance=prm.initial_covariance,
            current_loop=pack_current_loop(self.design, T, d.amplifier.supply_voltage))

    def _law_state(self) -> np.ndarray:
        return np.zeros(STATE_SIZE)

    @property
    def kernel(self):
        return _adaptive_kernel
