"""What the n-joint set-up makes once and every run reads (engine/articulated_setup.py),
against numbers from elsewhere:

* the exact method's held joint torque on a moving hand's grid, ``tau(t) = J^T (force(t)
  + K (anchor(t) - f(0)) + B anchor'(t))`` (engine/articulated_exact.py's docstring),
  written here from the hand's signals in closed form (a sine anchor ``a sin(w t)``, its
  rate ``a w cos(w t)``, a force ramp) and the slider's ``x = P q`` (``J = P``, ``f(0) =
  0``): a flipped or dropped term of the hand's law fails it;
* a set-up run twice, into the same logs (filled with garbage first) and into new ones,
  against tests/articulated_reference.py (the plain Python loop), bit for bit: the logs
  a run is given are overwritten whole, and a run reads nothing a previous run left;
* the loop's first-class functions are address handles of the loop's own signature
  types, holding the functions they stand for;
* what the exact path writes once, or without computing it, is what a law reads at every
  tick: a law that echoes its measurement's F/T force, Jacobian and gravity torque reads
  NaN without a sensor (transduce's rule), the slider's ratio ``P`` (``x = P q``) and the
  device's own gravity torque.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from articulated_reference import reference_run

from hapticlab.compiled import CompiledFunction
from hapticlab.controllers.base import control_law
from hapticlab.controllers.task_law import (
    A_FORCE,
    A_GRAVITY_TORQUE,
    A_JACOBIAN,
    TaskLaw,
)
from hapticlab.controllers.task_registry import get_task_law
from hapticlab.device import get_preset
from hapticlab.device.as_articulated import as_articulated
from hapticlab.engine.articulated_plant import articulated_step
from hapticlab.engine.articulated_run import result_from_logs, simulate_articulated
from hapticlab.engine.articulated_setup import articulated_setup
from hapticlab.engine.articulated_tick import _LOOP_SIGNATURE, no_kinematics
from hapticlab.environment.plane import Plane, planes_table
from hapticlab.operator import TaskSpaceHand
from hapticlab.params import build
from hapticlab.signals import Ramp, Sine

PERIOD = 1e-3
N_SUB = 10
AMPLITUDE_M, FREQUENCY_HZ, OFFSET_M = 0.004, 7.0, 0.02
K_N_PER_M, B_N_S_PER_M = 300.0, 2.5
SLOPE_N_PER_S = 1.5


def slider_run(duration=0.2):
    """The thesis device as one joint, its law with a wall, a hand with a sine anchor and a
    force ramp (engine/articulated_run.py's n = 1 route)."""
    one = get_preset("kth-ballscrew")
    device = as_articulated(one)
    cls = get_task_law("open-loop-impedance")
    planes = planes_table([Plane(normal=(-1.0,), position=-0.022, stiffness=2e4,
                                 damping=5.0)], 1)
    law = cls(build(cls.Params, {}, "controller"), device, planes, PERIOD, 1)
    hand = TaskSpaceHand(
        force=(Ramp(rate_of_change=SLOPE_N_PER_S),),
        anchor=(Sine(amplitude=AMPLITUDE_M, frequency=FREQUENCY_HZ, offset=OFFSET_M),),
        stiffness=(K_N_PER_M,), damping=(B_N_S_PER_M,))
    q0 = [0.0225 / one.ratio]  # 0.5 mm into the wall
    return one, device, law, hand, q0, duration


def test_the_held_torque_grid_is_the_hands_law_at_the_joint():
    one, device, law, hand, q0, duration = slider_run()
    setup = articulated_setup(device, law, hand, duration, PERIOD, N_SUB, q0)
    assert setup.method == 0 or setup.tau_grid.shape[1] > 1  # the exact path, moving
    h = PERIOD / N_SUB
    t = np.arange(setup.tau_grid.shape[1]) * h
    w = 2.0 * math.pi * FREQUENCY_HZ
    anchor = OFFSET_M + AMPLITUDE_M * np.sin(w * t)
    rate = AMPLITUDE_M * w * np.cos(w * t)
    force = SLOPE_N_PER_S * t
    P = one.ratio  # x = P q: J = P, f(0) = 0
    expected = P * (force + K_N_PER_M * anchor + B_N_S_PER_M * rate)
    np.testing.assert_allclose(setup.tau_grid[0], expected, rtol=1e-12,
                               atol=1e-12 * np.max(np.abs(expected)))
    # the tick's table of the motion at the ticks is the grid's every n_sub-th point
    k = np.arange(setup.samples)
    np.testing.assert_allclose(setup.hand_ticks[:, 1, 0], anchor[k * N_SUB], rtol=1e-12)
    assert setup.hand_ticks.shape == (setup.samples, 3, 1)


def test_a_set_up_run_twice_into_the_same_logs_is_the_reference_run():
    one, device, law, hand, q0, duration = slider_run()
    setup = articulated_setup(device, law, hand, duration, PERIOD, N_SUB, q0)
    ref = reference_run(device, law, hand, duration, PERIOD, N_SUB, q0)
    logs = setup.new_logs()
    for array in (logs.joint, logs.task, logs.out, logs.z):
        array[...] = 1e300  # garbage a run must overwrite
    runs = []
    for _ in range(2):
        got = setup.run(logs)
        assert got is logs
        result = result_from_logs(setup, got)
        assert set(ref) == set(result.signals)
        for key, expected in ref.items():
            scale = max(1.0, float(np.max(np.abs(expected))))
            assert np.max(np.abs(result[key] - expected)) <= 1e-12 * scale, key
        runs.append([a.copy() for a in (got.joint, got.task, got.out, got.z)])
    fresh = setup.run()
    assert fresh.joint is not logs.joint
    for a, b, c in zip(runs[0], runs[1], (fresh.joint, fresh.task, fresh.out, fresh.z),
                       strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    assert np.max(np.abs(result["environment_force_N.x"])) > 1.0  # the run touched the wall


def test_the_loops_functions_are_handles_of_its_signature():
    device = as_articulated(get_preset("kth-ballscrew"))
    cls = get_task_law("open-loop-impedance")
    law = cls(build(cls.Params, {}, "controller"), device, planes_table([], 1), PERIOD, 0)
    setup = articulated_setup(device, law, None, 0.01, PERIOD, N_SUB)
    kernels = device.mechanism.kernels
    wanted = (None, kernels.gravity_torque, kernels.forward_kinematics, kernels.jacobian,
              law.kernel, articulated_step, no_kinematics)  # the ball screw has no fused one
    for handle, function, position in zip(setup.functions, wanted, (1, 2, 3, 4, 11, 33, 34),
                                          strict=True):
        assert isinstance(handle, CompiledFunction)
        assert handle.signature() == _LOOP_SIGNATURE.args[position].signature
        assert handle.__wrapper_address__() > 0
        if function is not None:
            assert handle.function is function
    assert setup.fused_kinematics is False  # the tick calls the three kernels


def test_a_mechanism_with_fused_kinematics_has_the_tick_call_them():
    # the PHANToM's fused kernel (f, J, g in one call) is the tick's: its handle, and the
    # flag that has the tick call it (the same numbers to the bit as its three kernels:
    # tests/test_kinematics_kernel.py; the PHANToM's closed-loop runs against the fixture
    # made before: tests/test_split_fixed_n.py)
    from hapticlab.mechanism.phantom import kinematics

    device = get_preset("phantom-premium-1.5")
    cls = get_task_law("open-loop-impedance")
    law = cls(build(cls.Params, {}, "controller"), device, planes_table([], 3), PERIOD, 0)
    setup = articulated_setup(device, law, None, 0.01, PERIOD, N_SUB)
    assert setup.fused_kinematics is True
    assert setup.functions[6].function is kinematics
    assert setup.functions[6].signature() == _LOOP_SIGNATURE.args[34].signature


@control_law
def _echo_kernel(p, s, env, m, out):
    """Duty 0; echoes the measurement's F/T force, J and g (one joint, one axis)."""
    out[0] = 0.0
    out[1] = m[int(p[A_FORCE])]
    out[2] = m[int(p[A_JACOBIAN])]
    out[3] = m[int(p[A_GRAVITY_TORQUE])]


@dataclasses.dataclass(frozen=True)
class _EchoParams:
    pass


class _EchoLaw(TaskLaw):
    name = "test-echo"
    family = "excitation"
    Params = _EchoParams
    internal_signals = (("force", ("n",), "the F/T force read"),
                        ("jacobian", ("n",), "J read"),
                        ("gravity", ("n",), "g read"))

    def pack(self):
        return np.zeros(1)

    def initial_state(self):
        return np.zeros(1)

    @property
    def kernel(self):
        return _echo_kernel


def test_a_law_reads_the_exact_paths_constants_and_no_sensors_nan_at_every_tick():
    one = get_preset("kth-ballscrew")
    device = dataclasses.replace(as_articulated(one), force_sensor=None)
    law = _EchoLaw(_EchoParams(), device, planes_table([], 1), PERIOD)
    result = simulate_articulated(device, law, None, 0.02, PERIOD, N_SUB, (0.01 / one.ratio,))
    assert result.meta["method"] == "exact"
    assert "measured_force_N.x" not in result.signals
    assert np.all(np.isnan(result["controller.force"]))
    np.testing.assert_array_equal(result["controller.jacobian"], one.ratio)
    np.testing.assert_array_equal(result["controller.gravity"],
                                  device.gravity_torque(np.zeros(1))[0])
