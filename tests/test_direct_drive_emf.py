"""The general impedance law's direct drive (no current loop): the voltage is the one
that makes the reference current through the winding at the measured speed,

    u = R i_ref + (k_e_hat / P) v

(the DC motor's voltage equation at steady current, thesis section 1.6, ``u = R i +
k_e w`` with ``w = v / P``). No architecture of the registry drives that way with a
back-EMF term today, so the law's own branch is checked here with explicit terms.
"""

from __future__ import annotations

import numpy as np

from hapticlab.controllers.impedance_law import (
    ImpedanceTerms,
    impedance_law,
    initial_state,
    pack_impedance_law,
)
from hapticlab.device import get_preset
from hapticlab.device.sensors import CURRENT, MEASUREMENT_SIZE, POSITION, VELOCITY
from hapticlab.environment import ENV_COLUMNS


def test_direct_drive_adds_the_back_emf_voltage_of_the_measured_speed():
    device = get_preset("kth-ballscrew")
    emf = 7.5  # V*s/m, any value: the law must add exactly emf * v
    terms = ImpedanceTerms(back_emf_compensation=emf, viscous_compensation=3.0)
    p = pack_impedance_law(device, terms, 0.001)
    p.setflags(write=False)
    env = np.zeros((0, ENV_COLUMNS))
    for v in (0.02, -0.013):
        s = initial_state(0)
        meas = np.zeros(MEASUREMENT_SIZE)
        meas[POSITION], meas[VELOCITY], meas[CURRENT] = 0.001, v, 0.4
        out = np.zeros(9)
        impedance_law(p, s, env, meas, out)
        i_ref, u = out[3], out[4]
        # the force asked is the viscous compensation 3 v; i_ref = F P / k_t
        assert np.isclose(i_ref, 3.0 * v * device.ratio / device.motor.torque_constant,
                          rtol=1e-12)
        assert np.isclose(u, device.motor.resistance * i_ref + emf * v, rtol=1e-12)
        assert np.isclose(out[0], u / device.amplifier.supply_voltage, rtol=1e-12)
