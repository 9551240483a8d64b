"""The compiled n-joint tick (engine/articulated_tick.py) against an independent
reference, the same run as a plain Python loop (tests/articulated_reference.py), with
every stage switched on: encoder quantisation, velocity and current filters, seeded
current noise, an F/T sensor with offset, noise and filter, delay 1, a start ramp and
back-EMF compensation (the velocity reaches the duty); on the PHANToM and the five-bar,
each pushed into its plane. Then the F/T sensor against closed forms, the delay and the
ramp against their rules, the plane kernel against its closed form, and the registry."""

import dataclasses
import math

import numpy as np
import pytest
from articulated_reference import reference_run

import hapticlab
from hapticlab.controllers import task_registry
from hapticlab.controllers.base import control_law
from hapticlab.controllers.task_law import A_JOINTS, A_TIME, LAW_PARAMS, TaskLaw
from hapticlab.device.sensors import ForceSensor
from hapticlab.engine.articulated_run import simulate_articulated
from hapticlab.environment.plane import Plane, planes_force_into, planes_table
from hapticlab.errors import ParameterError
from hapticlab.operator import TaskSpaceHand

PERIOD = 1e-3


def open_loop(device, planes, delay=0, **switches):
    """The registry's ``open-loop-impedance`` (whichever module declares it)."""
    cls = task_registry.get_task_law("open-loop-impedance")
    switches = {"gravity_compensation": True, "back_emf_compensation": False, **switches}
    return cls(cls.Params(**switches), device, planes_table(planes, device.task_dim), PERIOD,
               delay)
#: (preset, initial angles, the plane's height: 2 mm below the TCP's start, hand anchor)
DEVICES = {
    "phantom-premium-1.5": ((0.2, 0.3, 0.5), 0.08234781, (0.05699817, 0.08434781, 0.06618079)),
    "haply-2diy": ((2.6, 0.5), 0.07459375, (0.00138599, 0.07659375)),
}


def sensed(name, force_sensor):
    """The preset with filters, noise and an F/T sensor on every joint and axis."""
    device = hapticlab.get_preset(name)
    device = device.with_overrides({
        **{f"joint.{j}.velocity_filter_cutoff": 300.0 + 50 * j for j in range(device.dof)},
        **{f"joint.{j}.current_filter_cutoff": 500.0 for j in range(device.dof)},
        **{f"joint.{j}.current_noise": 0.01 for j in range(device.dof)}})
    return dataclasses.replace(device, force_sensor=force_sensor)


def plane_run(name, force_sensor, delay=1, duration=0.25, **run):
    q0, height, anchor = DEVICES[name]
    device = sensed(name, force_sensor)
    dim = device.task_dim
    normal = (0.0, 1.0, 0.0)[:dim]
    law = open_loop(device, [Plane(normal, height, 500.0, 2.0)], delay,
                    back_emf_compensation=True)
    hand = TaskSpaceHand(force=tuple(-c for c in normal), anchor=anchor,
                         stiffness=(200.0, 0.0, 200.0)[:dim], damping=(2.0,) * dim)
    args = (device, law, hand, duration, PERIOD, 10, q0)
    return args, simulate_articulated(*args, **run)


@pytest.mark.parametrize("name", sorted(DEVICES))
def test_compiled_loop_matches_the_python_reference(name):
    sensor = ForceSensor(force_filter_cutoff=60.0, force_offset=0.05, force_noise=0.02)
    run = {"held_start": True, "force_ramp_time": 0.02, "seed": 7}
    args, result = plane_run(name, sensor, **run)
    ref = reference_run(*args, **run)
    device = args[0]
    assert set(ref) == set(result.signals)
    for key, expected in ref.items():
        got = result[key]
        scale = max(1.0, float(np.max(np.abs(expected))))
        assert np.max(np.abs(got - expected)) <= 1e-12 * scale, key
    # the run did what it is meant to show: in contact, quantised, noisy, delayed
    assert np.max(result["environment_force_N.y"]) > 0.5
    for j in range(device.dof):
        quantum = device.position_quanta[j]
        counts = result[f"joint.{j}.measured_position_rad"] / quantum
        assert np.allclose(counts, np.round(counts), atol=1e-6)
    assert np.std(np.diff(result["measured_force_N.y"][-50:])) > 1e-4  # noise got through
    assert result["joint.0.duty"][0] == 0.0  # delay 1: nothing before the first command


def test_no_force_sensor_reads_nan_and_is_not_a_signal():
    args, result = plane_run("haply-2diy", None, delay=0, duration=0.02)
    ref = reference_run(*args)
    assert np.all(np.isnan(ref["measured_force_N.y"]))
    assert "measured_force_N.y" not in result.signals
    for key in result.signals:
        np.testing.assert_allclose(result[key], ref[key], rtol=0, atol=1e-12)


def test_ideal_force_sensor_reads_the_hands_force_in_task_axes():
    """Filter 0, no offset, no noise: the reading is the hand's force on the TCP, which is
    ``force + K (anchor - x) - B v`` at the true TCP (written out here from the logged
    TCP position and velocity)."""
    _q0, _h, anchor = DEVICES["phantom-premium-1.5"]
    args, result = plane_run("phantom-premium-1.5", ForceSensor(force_filter_cutoff=0.0),
                             duration=0.1)
    for a, axis in enumerate("xyz"):
        x = result[f"tcp_position_m.{axis}"]
        v = result[f"tcp_velocity_m_per_s.{axis}"]
        k = (200.0, 0.0, 200.0)[a]
        expected = (-1.0 if axis == "y" else 0.0) + k * (anchor[a] - x) - 2.0 * v
        np.testing.assert_allclose(result[f"measured_force_N.{axis}"], expected, rtol=0,
                                   atol=1e-12)
        np.testing.assert_array_equal(result[f"measured_force_N.{axis}"],
                                      result[f"hand_force_N.{axis}"])
    assert np.ptp(result["measured_force_N.x"]) > 1e-3  # the springs did pull


def test_force_sensor_filter_step_response_is_the_first_order_lag():
    """A held hand force ``F`` (no springs, no damper) is a step at ``t = 0``; the
    sampled filter ``y_k = a y_(k-1) + (1 - a) u_k``, ``a = exp(-w_c T)``, is the
    continuous ``1 / (s / w_c + 1)`` with its input held over ``(t_(k-1), t_k]``
    (device/sensors.py), so ``y_k = F (1 - exp(-w_c (t_k + T)))``: the continuous step
    response one period on, the hold's half-period lead doubled by its sampling at the
    period's end."""
    w_c, force = 40.0, 0.8
    device = dataclasses.replace(hapticlab.get_preset("haply-2diy"),
                                 force_sensor=ForceSensor(force_filter_cutoff=w_c))
    law = open_loop(device, [])
    hand = TaskSpaceHand(force=(force, -0.5 * force))
    result = simulate_articulated(device, law, hand, 0.1, PERIOD, 2, (2.6, 0.5))
    t = result.time
    np.testing.assert_allclose(result["measured_force_N.x"],
                               force * (1.0 - np.exp(-w_c * (t + PERIOD))), rtol=1e-12)
    np.testing.assert_allclose(result["measured_force_N.y"],
                               -0.5 * force * (1.0 - np.exp(-w_c * (t + PERIOD))), rtol=1e-12)


def test_delay_and_ramp_follow_their_rules():
    """Delay 2 and a 30 ms ramp: the duty held over ``[t_k, t_k+1)`` is
    ``min(1, t_(k-2) / T_r) c_(k-2)``, 0 for ``k < 2`` (engine/tick.py, step 3)."""
    ramp = 0.03
    _args, result = plane_run("haply-2diy", None, delay=2, duration=0.06,
                              force_ramp_time=ramp)
    t = result.time
    for j in range(2):
        command = result[f"joint.{j}.duty_command"]
        held = result[f"joint.{j}.duty"]
        np.testing.assert_array_equal(held[:2], 0.0)
        np.testing.assert_allclose(held[2:], np.minimum(1.0, t[:-2] / ramp) * command[:-2],
                                   rtol=1e-15, atol=0)
        assert np.max(np.abs(command[40:])) > 1e-3


def test_plane_kernel_is_the_closed_form():
    """Three planes at once (two in contact, one going in with its damper, one leaving too
    fast to push): their sum against ``n max(0, k d - b n.v)`` written out here."""
    n1, n2 = np.array([0.6, 0.0, 0.8]), np.array([0.0, 1.0, 0.0])
    planes = [Plane(tuple(n1), 0.01, 400.0, 3.0), Plane(tuple(n2), 0.2, 100.0, 50.0),
              Plane((0.0, 0.0, -1.0), -0.5, 1e4, 0.0)]
    x, v = np.array([0.002, 0.19, 0.004]), np.array([0.01, 0.3, -0.02])
    expected = n1 * (400.0 * (0.01 - n1 @ x) - 3.0 * (n1 @ v))  # 5.6 mm in, going in
    # plane 2: 10 mm in, leaving at 0.3 m/s: 1.0 - 15 < 0, no pull; plane 3: outside
    f = np.full(3, np.nan)
    planes_force_into(planes_table(planes, 3), x, v, f)
    np.testing.assert_allclose(f, expected, rtol=1e-13)
    planes_force_into(planes_table([], 3), x, v, f)
    np.testing.assert_array_equal(f, 0.0)


def test_registry_names_every_n_dof_architecture_in_one_line(monkeypatch):
    laws = task_registry.task_laws()
    assert "open-loop-impedance" in laws
    assert all(issubclass(cls, TaskLaw) and cls.name == name for name, cls in laws.items())
    with pytest.raises(ParameterError) as err:
        task_registry.get_task_law("no-such-law", "controller.kind")
    assert str(err.value) == ("controller.kind = 'no-such-law' is not allowed for an n-joint "
                              "device: the n-DoF architectures are " + ", ".join(laws))
    first = task_registry.TASK_LAW_MODULES[0]
    monkeypatch.setattr(task_registry, "TASK_LAW_MODULES", (first, first))
    with pytest.raises(TypeError, match="declared twice"):
        task_registry.task_laws()


def test_run_refuses_a_law_made_for_another_period():
    device = hapticlab.get_preset("haply-2diy")
    cls = task_registry.get_task_law("open-loop-impedance")
    law = cls(cls.Params(), device, planes_table([], 2), 2e-3)
    with pytest.raises(ParameterError, match=r"^simulation.period = 0.001 is not allowed"):
        simulate_articulated(device, law, None, 0.01, PERIOD)
    law = open_loop(device, [])
    with pytest.raises(ParameterError, match=r"^simulation.method = 'euler' is not allowed"):
        simulate_articulated(device, law, None, 0.01, PERIOD, method="euler")
    assert math.isfinite(simulate_articulated(device, law, None, 0.01, PERIOD,
                                              method="split")["joint.0.position_rad"][-1])


@control_law
def _ramp_kernel(p, s, env, m, out):
    """A law for the contract alone: joint j's duty is ``c_j t`` (``c_j`` its one
    parameter), and it echoes the sample time per joint after the duties."""
    n = int(p[A_JOINTS])
    s[0] += 1.0
    for j in range(n):
        out[j] = p[LAW_PARAMS + j] * m[int(p[A_TIME])]
        out[n + j] = s[0]


@dataclasses.dataclass(frozen=True)
class _RampParams:
    slope: tuple = (1.0, -2.0)


class _RampLaw(TaskLaw):
    name = "test-ramp"
    family = "excitation"
    Params = _RampParams
    internal_signals = (("ticks", ("n",), "the law's own tick count, per joint"),)

    def pack(self):
        return np.array(self.params.slope, dtype=float)

    def initial_state(self):
        return np.zeros(1)

    @property
    def kernel(self):
        return _ramp_kernel


def test_any_task_law_runs_in_the_loop_even_one_without_task_signals():
    """The loop drives any kernel of the contract: a law whose outputs are all per joint
    (its output layout has no task axis) gets the time it was sampled at, keeps its own
    state across ticks, and its duties are held, delayed by none."""
    device = hapticlab.get_preset("haply-2diy")
    law = _RampLaw(_RampParams(), device, planes_table([], 2), PERIOD)
    result = simulate_articulated(device, law, None, 0.01, PERIOD, 2, (2.6, 0.5))
    t = result.time
    np.testing.assert_array_equal(result["joint.0.duty"], 1.0 * t)
    np.testing.assert_array_equal(result["joint.1.duty"], -2.0 * t)
    np.testing.assert_array_equal(result["controller.ticks.1"], np.arange(1, t.size + 1))
