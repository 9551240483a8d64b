"""The sliders' ranges: declared, widened to take in a scene's own value, and enforced.

References: the declarations themselves (environment.py's wall stiffness, 10 to
1e7 N/m on a log scale; current_loop_impedance.py's omega1, 20 to 3000 rad/s)
and the rule of hapticlab.tunables: a scene's value outside the declared range
widens it to that value (a log scale that would have to hold zero becomes linear),
so that a slider never moves a number on its own when it first appears.
"""

import pytest

from hapticlab.controllers import get_architecture
from hapticlab.device.presets import get_preset
from hapticlab.environment import Environment, Wall
from hapticlab.errors import ParameterError
from hapticlab.tunables import find_tunable, scene_tunables


def controller(wall: Wall, **params):
    cls = get_architecture("current-loop-impedance")
    return cls(cls.Params(**params), get_preset("kth-ballscrew"), Environment((wall,)), 0.001)


def test_a_scene_value_inside_the_declared_range_leaves_it_as_declared():
    t = find_tunable(scene_tunables(controller(Wall(stiffness=2e3))), "environment.0.stiffness")
    assert (t.lower, t.upper, t.scale, t.value) == (10.0, 1e7, "log", 2e3)
    assert t.unit == "N/m" and t.label == "wall 0 stiffness"


def test_a_scene_value_beyond_the_declared_range_widens_it_to_that_value():
    ctrl = controller(Wall(stiffness=3e7), omega1=5.0)
    stiff = find_tunable(scene_tunables(ctrl), "environment.0.stiffness")
    assert (stiff.lower, stiff.upper, stiff.scale) == (10.0, 3e7, "log")
    omega = find_tunable(scene_tunables(ctrl), "controller.omega1")
    assert (omega.lower, omega.upper, omega.scale) == (5.0, 3000.0, "log")
    # a stiffness of zero cannot sit on a log scale: the slider becomes linear from 0
    zero = find_tunable(scene_tunables(controller(Wall(stiffness=0.0))), "environment.0.stiffness")
    assert (zero.lower, zero.upper, zero.scale) == (0.0, 1e7, "linear")


def test_values_outside_the_range_are_refused_with_target_value_and_range():
    t = find_tunable(scene_tunables(controller(Wall(stiffness=2e3))), "environment.0.stiffness")
    assert t.check(1e7) == 1e7 and t.check(10) == 10.0
    for bad in (9.99, 1.0000001e7, -1.0, float("nan"), 10**400, True, "5"):
        with pytest.raises(ParameterError) as err:
            t.check(bad)
        text = str(err.value)
        assert text.startswith("environment.0.stiffness = ") and "from 10 to 1e+07 N/m" in text
    with pytest.raises(ParameterError, match="controller.omega1, controller.omega2"):
        find_tunable(scene_tunables(controller(Wall())), "controller.zeta")


def test_derived_defaults_show_the_value_the_law_uses():
    """friction-compensated-impedance leaves b_hat out: its slider starts at the law's
    90% of the device's damping (friction_compensation.DEFAULT_VISCOUS_SHARE)."""
    cls = get_architecture("friction-compensated-impedance")
    device = get_preset("kth-ballscrew")
    ctrl = cls(cls.Params(), device, Environment(()), 0.001)
    t = find_tunable(scene_tunables(ctrl), "controller.viscous_compensation")
    assert t.value == pytest.approx(0.9 * device.damping, rel=1e-15)
    assert (t.lower, t.upper) == (0.0, pytest.approx(1.5 * device.damping, rel=1e-15))
    assert [x.target for x in scene_tunables(ctrl)][:2] == ["controller.omega1",
                                                            "controller.omega2"]


def test_an_admittance_laws_derived_model_and_gains_are_the_documented_ones():
    """AdmittanceParams: m_v = m / 4, b_v = b / 4 (left out); the servo's
    K_p = m w^2, K_d = 2 (0.7) m w - b with w = 2 pi servo_frequency."""
    import math

    cls = get_architecture("position-admittance")
    device = get_preset("kth-ballscrew")
    ctrl = cls(cls.Params(), device, Environment(()), 0.001)
    assert ctrl.resolved("virtual_mass") == pytest.approx(device.mass / 4, rel=1e-15)
    assert ctrl.resolved("virtual_damping") == pytest.approx(device.damping / 4, rel=1e-15)
    w = 2 * math.pi * 8.0
    assert ctrl.resolved("position_gain") == pytest.approx(device.mass * w**2, rel=1e-12)
    assert ctrl.resolved("velocity_gain") == pytest.approx(
        max(0.0, 1.4 * device.mass * w - device.damping), rel=1e-12)
    slider = find_tunable(scene_tunables(ctrl), "controller.virtual_mass")
    assert slider.value == ctrl.resolved("virtual_mass")


def test_a_stability_bound_ends_the_range_and_the_refusal_says_so():
    """``check(value, bound)``: the slider's range is the declared one ended at the bound
    (runtime/stability_guard.py gives it), and a refusal names that range and why."""
    t = find_tunable(scene_tunables(controller(Wall(stiffness=2e3))), "environment.0.stiffness")
    bound = (None, 2.5e6, "linearised poles")
    assert t.check(2.5e6, bound) == 2.5e6 and t.check(10.0, bound) == 10.0
    with pytest.raises(ParameterError) as err:
        t.check(2.6e6, bound)
    assert str(err.value) == (
        "environment.0.stiffness = 2600000.0 is not allowed: must be a number from 10 to "
        "2.5e+06 N/m (the range declared for it, ended at the stability bound (linearised "
        "poles))")
    with pytest.raises(ParameterError, match=r"from 20 to 1e\+07 N/m \(the range declared for "
                                             r"it, ended at the stability bound \(exact"):
        t.check(19.0, (20.0, None, "exact sampled-loop bound"))
    # a bound beyond the declared range changes nothing
    with pytest.raises(ParameterError, match=r"from 10 to 1e\+07 N/m \(the range declared for "
                                             r"it\)$"):
        t.check(2e7, (1.0, 5e7, "linearised poles"))
