"""The 1-DoF route's memo of its last set-up (engine/one_dof_route.py, ``_LAST``).

A run of the same device and operator objects as the run before takes what it can of the
last set-up. The attack: after a first run, change one thing at a time (each field of the
simulation, the law, the operator, the device), and check the run that took the memo is,
to the bit, the run made with the memo cleared. That cold run is the same code with
nothing taken from another run, so any part taken where it should not be (a table of
another duration, another sub-step, another seed, a locked run's missing hand, another
operator's motion) shows as a difference in some signal.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from golden import make_golden

from hapticlab.engine import one_dof_route
from hapticlab.engine.one_dof_route import one_dof_setup, simulate_on_tick
from hapticlab.engine.simulate import simulate_one_dof_loop
from hapticlab.errors import ParameterError
from hapticlab.operator import ForceOperator, HandOperator
from hapticlab.scenario import load_scenario
from hapticlab.signals import Sine, Table


@pytest.fixture(scope="module")
def wall():
    sc = load_scenario(make_golden.EXAMPLES / "wall.toml")
    # a noisy current sensor, so that the seed matters
    device = sc.device.with_overrides({"current_noise": 0.02})
    sim = dataclasses.replace(sc.simulation, duration=0.12)
    return sc, device, sim


def _law(sc, device, params=None):
    return sc.architecture(sc.controller_params if params is None else params, device,
                           sc.environment, sc.period, sc.controller().delay)


def _bits(result) -> dict:
    return {name: np.asarray(v, dtype=float).view(np.int64).copy()
            for name, v in result.signals.items()}


def _cold(*args):
    one_dof_route._LAST[0] = None
    return simulate_on_tick(*args)


def _same(a, b):
    assert a.signals.keys() == b.signals.keys()
    bits_a, bits_b = _bits(a), _bits(b)
    for name in bits_a:
        assert np.array_equal(bits_a[name], bits_b[name]), name
    assert np.array_equal(a.context["final_state"], b.context["final_state"])


_CHANGES = {
    "nothing": {},
    "duration": {"duration": 0.07},
    "substeps": {"substeps": 4},
    "seed": {"seed": 7},
    "port_work": {"port_work": True},
    "locked": {"locked": True},
    "start": {"initial_position": 0.004},
    "ramp": {"force_ramp_time": 0.02},
}


@pytest.mark.parametrize("change", sorted(_CHANGES))
def test_a_run_after_another_is_the_run_made_alone(wall, change):
    """Same device, law and operator; one simulation field changed (or none): the run that
    may take the first's set-up is the cold run, to the bit; and a locked run then an
    unlocked one (the locked set-up holds no hand) is the unlocked run made alone."""
    sc, device, sim = wall
    law = _law(sc, device)
    other = dataclasses.replace(sim, **_CHANGES[change])
    first = _cold(device, law, sc.operator, sim)
    _same(simulate_on_tick(device, law, sc.operator, other), _cold(device, law, sc.operator,
                                                                    other))
    # and back: the first simulation after the changed one
    simulate_on_tick(device, law, sc.operator, other)
    _same(simulate_on_tick(device, law, sc.operator, sim), first)


def test_the_memo_is_taken_for_the_same_device_and_operator(wall):
    """It is used: the second run's tables are the first's objects; another operator
    object, even one equal to it, or another device object, takes nothing."""
    sc, device, sim = wall
    law = _law(sc, device)
    one_dof_route._LAST[0] = None
    first = one_dof_setup(device, law, sc.operator, sim)
    again = one_dof_setup(device, law, sc.operator, sim)
    assert again.coef is first.coef and again.hand_ticks is first.hand_ticks
    assert again.device is first.device and again.noise is first.noise
    twin = dataclasses.replace(sc.operator)  # equal, another object
    assert twin == sc.operator and twin is not sc.operator
    third = one_dof_setup(device, law, twin, sim)
    assert third.coef is not again.coef and third.hand_ticks is not again.hand_ticks
    clone = device.with_overrides({})
    law_clone = _law(sc, clone)
    fourth = one_dof_setup(clone, law_clone, twin, sim)
    assert fourth.device is not third.device and fourth.coef is not third.coef


def test_another_law_operator_or_device_after_a_run_is_its_run_alone(wall):
    """A law of other gains, a stiffer hand, a force operator and a
    device of another damping, each after a run of the first: each is its cold run to
    the bit."""
    sc, device, sim = wall
    law = _law(sc, device)
    simulate_on_tick(device, law, sc.operator, sim)
    other_law = _law(sc, device, dataclasses.replace(sc.controller_params, omega1=180.0))
    _same(simulate_on_tick(device, other_law, sc.operator, sim),
          _cold(device, other_law, sc.operator, sim))
    stiffer = dataclasses.replace(sc.operator, stiffness=3.0 * sc.operator.stiffness)
    simulate_on_tick(device, law, sc.operator, sim)
    _same(simulate_on_tick(device, law, stiffer, sim), _cold(device, law, stiffer, sim))
    push = ForceOperator(force=Sine(amplitude=2.0, frequency=3.0))
    simulate_on_tick(device, law, sc.operator, sim)
    _same(simulate_on_tick(device, law, push, sim), _cold(device, law, push, sim))
    damped = device.with_overrides({"motor_damping": 0.05})
    damped_law = _law(sc, damped)
    simulate_on_tick(device, law, sc.operator, sim)
    _same(simulate_on_tick(damped, damped_law, sc.operator, sim),
          _cold(damped, damped_law, sc.operator, sim))


class _Wave:
    """A plug-in motion whose numbers live in an array a user may change in place."""

    def __init__(self):
        self.amplitude_m = np.array([0.004])

    def value(self, t):
        return self.amplitude_m[0] * np.sin(2 * np.pi * np.asarray(t, dtype=float))

    def rate(self, t):
        return self.amplitude_m[0] * 2 * np.pi * np.cos(2 * np.pi * np.asarray(t, dtype=float))


def test_a_plug_in_motion_runs_and_is_never_taken_from_the_memo(wall):
    """A user's motion (any object with value(t) and rate(t)) runs on the one tick as it
    ran on the 1-DoF loop (within 1e-12 m of simulate_one_dof_loop); its numbers may change
    in place between two runs, so the second run feels the change: it is the cold run of
    the changed motion to the bit, never the memo's."""
    sc, device, sim = wall
    law = _law(sc, device)
    wave = _Wave()
    hand = HandOperator(motion=wave, stiffness=sc.operator.stiffness,
                        damping=sc.operator.damping)
    first = _cold(device, law, hand, sim)
    one = simulate_one_dof_loop(device, law, hand, sim)
    assert np.max(np.abs(first["position_m"] - one["position_m"])) < 1e-12
    wave.amplitude_m[0] = 0.009
    second = simulate_on_tick(device, law, hand, sim)
    _same(second, _cold(device, law, hand, sim))
    assert not np.array_equal(first.signals["hand_force_N"], second.signals["hand_force_N"])


def test_a_table_keeps_its_own_numbers():
    """A Table made of arrays holds tuples of their numbers: writing the arrays afterwards
    changes nothing of it (the memo takes the same table as the same motion)."""
    t, v = np.array([0.0, 0.05, 0.1]), np.array([0.0, 0.002, 0.001])
    table = Table(t, v)
    v[:] = 5.0
    assert table.values == (0.0, 0.002, 0.001) and table.time == (0.0, 0.05, 0.1)
    assert float(table.value(np.array([0.05]))[0]) == 0.002


class _Duck:
    """A 1-DoF operator by the old duck-typed interface, with neither a motion nor a force
    nor its own task_hand()."""

    kind = "hand"
    stiffness = 1000.0
    damping = 1.0

    def reference_force_on_grid(self, count, step, first=0):
        return np.zeros(count)

    def hand_position_on_grid(self, count, step):
        return np.zeros(count)


def test_an_operator_the_engine_cannot_read_is_refused_in_one_line(wall):
    sc, device, sim = wall
    with pytest.raises(ParameterError) as err:
        simulate_on_tick(device, _law(sc, device), _Duck(), sim)
    assert str(err.value).startswith("operator: a _Duck of kind 'hand' is not allowed: ")
    assert "task_hand()" in str(err.value) and "\n" not in str(err.value)


class _Grip:
    """A user's operator with its own task_hand(), whose fields change in place."""

    kind = "hand"

    def __init__(self, stiffness):
        self.stiffness, self.damping = stiffness, 2.0

    def task_hand(self):
        from hapticlab.operator import TaskSpaceHand

        return TaskSpaceHand(force=(1.5,), anchor=(0.004,), stiffness=(self.stiffness,),
                             damping=(self.damping,))

    def hand_position_on_grid(self, count, step):
        return np.full(count, 0.004)


def test_a_users_operator_is_never_taken_from_the_memo(wall):
    """An operator of the user's own class may change in place: after it does, the run is
    the cold run of the changed operator to the bit."""
    sc, device, sim = wall
    law = _law(sc, device)
    grip = _Grip(2000.0)
    first = _cold(device, law, grip, sim)
    grip.stiffness = 3000.0
    second = simulate_on_tick(device, law, grip, sim)
    _same(second, _cold(device, law, grip, sim))
    assert not np.array_equal(first.signals["position_m"], second.signals["position_m"])


def test_a_hand_force_that_overflows_is_refused_as_the_one_dof_set_up_refused_it(wall):
    """A finite motion whose ``k x_h`` overflows (a ramp to 1e306 m, k = 2000 N/m): the
    1-DoF loop refused its reference force; the one tick refuses its held torque, in one
    line, rather than run into inf and NaN."""
    from hapticlab.signals import Ramp

    sc, device, sim = wall
    law = _law(sc, device)
    hand = HandOperator(motion=Ramp(0.0, 1e306, 0.0, np.inf), stiffness=2000.0, damping=10.0)
    with pytest.raises(ParameterError, match="reference force is not finite") as one:
        simulate_one_dof_loop(device, law, hand, sim)
    with pytest.raises(ParameterError, match=r"^operator: the hand's reference force is not "
                                             r"finite over the run \(") as tick:
        simulate_on_tick(device, law, hand, sim)
    assert "\n" not in str(one.value) + str(tick.value)
