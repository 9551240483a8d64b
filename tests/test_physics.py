"""Physical laws a run must obey: wall statics and the energy balance."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import frictionless, ideal_sensors
from scipy.integrate import simpson

from hapticlab.analysis.metrics import summarize
from hapticlab.controllers import (
    CurrentLoopImpedance,
    CurrentLoopParams,
    OpenLoopImpedance,
    OpenLoopImpedanceParams,
)
from hapticlab.device import STANDARD_GRAVITY, get_preset
from hapticlab.engine import Simulation, simulate
from hapticlab.environment import Environment, Wall
from hapticlab.operator import ForceOperator, HandOperator
from hapticlab.signals import Hold, Ramp, Sine


@pytest.mark.parametrize("arch", ["open-loop", "current-loop"])
@pytest.mark.parametrize("incline", [0.0, 0.4])
def test_steady_wall_penetration_is_force_over_stiffness(arch, incline):
    """A constant push F into a spring wall k settles at ``p = (F + F_g)/k`` (Hooke; ``F_g``
    the gravity component along the axis), to within the encoder's resolution: quantized
    position feedback may hunt by up to two counts about the equilibrium."""
    device = frictionless(get_preset("kth-ballscrew"), inclination=incline)
    k, push = 1.0e5, 150.0
    env = Environment((Wall(position=0.0, side=1.0, stiffness=k),))
    if arch == "open-loop":
        ctrl = OpenLoopImpedance(OpenLoopImpedanceParams(), device, env, 1e-3)
    else:
        ctrl = CurrentLoopImpedance(CurrentLoopParams(), device, env, 1e-3)
    op = ForceOperator(Ramp(0.0, push / 0.2, ramp_time=0.2))
    res = simulate(device, ctrl, op, Simulation(duration=4.0))
    grav = -device.load.moving_mass * STANDARD_GRAVITY * np.sin(incline)
    want = (push + grav) / k
    got = res["position_m"][-200:]
    assert np.all(np.abs(got - want) <= 2.0 * device.position_quantum)


def test_light_device_wall_statics_with_ideal_encoder():
    device = ideal_sensors(frictionless(get_preset("rice-haptic-paddle")))
    k, push = 2000.0, 2.0
    env = Environment((Wall(position=0.01, side=1.0, stiffness=k, damping=5.0),))
    ctrl = OpenLoopImpedance(OpenLoopImpedanceParams(), device, env, 1e-3)
    res = simulate(device, ctrl, ForceOperator(Hold(push)), Simulation(duration=3.0))
    np.testing.assert_allclose(res["position_m"][-100:], 0.01 + push / k, rtol=1e-6)


def test_energy_balance_of_a_passive_run():
    """Hand drives the PHANToM joint in free space, motor terminals at 0 V (open-loop
    impedance, no object): the work the hand does equals kinetic + magnetic energy
    stored plus what viscous damping, dry friction and the winding dissipate (1%)."""
    device = get_preset("phantom-premium")
    period = 1e-4
    ctrl = OpenLoopImpedance(OpenLoopImpedanceParams(), device, Environment(()), period)
    hand = HandOperator(Sine(0.03, 1.5), stiffness=400.0, damping=2.0)
    res = simulate(device, ctrl, hand, Simulation(duration=2.0, substeps=4))
    t, v, i = res.time, res["velocity_m_per_s"], res["current_A"]
    assert np.all(res["voltage_V"] == 0.0)
    work_in = simpson(res["hand_force_N"] * v, x=t)
    stored = (0.5 * device.mass * (v[-1] ** 2 - v[0] ** 2)
              + 0.5 * device.motor.inductance * (i[-1] ** 2 - i[0] ** 2))
    dissipated = simpson(device.damping * v**2 + res["friction_force_N"] * v
                         + device.motor.resistance * i**2, x=t)
    assert work_in > 0
    np.testing.assert_allclose(stored + dissipated, work_in, rtol=0.01)


def test_stability_decision_on_walls_either_side_of_the_passivity_bound():
    """Colgate and Schenkel (1997): a sampled spring wall on a device of damping b is
    passive for ``K < 2 b / T``. The PHANToM joint (b = 0.0114 N*s/m at the tip) pressed
    into a 1e5 N/m wall is 4000 times past it and chatters: unstable. The same wall on the
    thesis device (b = 1.46e4 N*s/m, bound 2.9e7 N/m) settles: stable."""
    op = ForceOperator(Hold(0.5))
    for preset, want in (("phantom-premium", False), ("kth-ballscrew", True)):
        device = get_preset(preset)
        env = Environment((Wall(position=0.0, side=1.0, stiffness=1.0e5),))
        ctrl = OpenLoopImpedance(OpenLoopImpedanceParams(), device, env, 1e-3)
        res = simulate(device, ctrl, op, Simulation(duration=2.0))
        assert (2 * device.damping / 1e-3 > 1e5) == want
        assert summarize(res)["stable"] is want
