"""n = 1 through the n-joint tick, by the exact method, against the 1-DoF engine (issue 20:
"n = 1 as the same code").

The oracle is the 1-DoF engine (hapticlab.engine.simulate.simulate_one_dof_loop, the loop
`simulate` ran before it took the one tick, a separate implementation: its own plant and
sensors in metres; its exact ZOH plant was checked against scipy's solve_ivp and closed
forms in tests/test_engine*.py, which now check `simulate` on the tick, and its laws
against the thesis's formulas and python-control). The run under test is the same scenario as an
n-joint run: the device as one joint (hapticlab.device.as_articulated: the motor shaft, the
linear slider ``x = P q``), the n-joint law of the same name (the task registry), each wall
as the task-space plane of normal ``-side``, the hand as a TaskSpaceHand (a held hand
``x_h`` with ``k``, ``b``: anchor ``x_h``, K = k, B = b; a held force: ``force``), the
n-joint tick (hapticlab.engine.articulated_tick) and its plant's exact method. Each joint
of a linear mechanism is there discretised in joint units (``q = x / P``) by the 1-DoF
set-up's code and stepped by the 1-DoF plant's kernel (engine/linear_plant.py), the
hand's ``K_q = P^2 k``, ``B_q = P^2 b`` in its linear model. What differs is what the
two tick loops compose around the plant: joint units against TCP units (the transition
matrices of ``z_q = S^-1 z_x``, ``S = diag(P, P, 1)``, agree to round-off, not bit for
bit), the encoder read as ``floor(q / dq) dq`` against ``floor(x / dx) dx``, the
kinematic measurement ``x_m = P q_m``, the task law's arithmetic (equal to the 1-DoF
law's to 1e-12 of each signal, tests/test_task_*_law.py).

Checked per tick, the golden test's bounds (tests/test_n1_reproduces.py): the TCP
position within 1e-12 m (the issue's figure), the current within 1e-9 A, the duty held
within 1e-9; and, where the run touches a wall, that it did.

The 1-DoF examples the n-joint tick cannot express, and why (so they are not run here):

* every example's *moving* hand (a sine, a chirp, a ramp, a CSV trajectory, a force
  ramp) is not run here: the examples run here with the hand held (its anchor at a
  fixed point, or its force constant) and a start near the wall, so that 0.4 s reaches
  it; tests/test_moving_hand.py runs them with their own moving hands (the
  TaskSpaceHand's signals per axis);
* spring.toml, detents.toml, button.toml, texture.toml, virtual_mass.toml,
  viscous.toml, friction_patch.toml: 1-D environment objects; the n-joint laws render
  task-space planes only;
* plugin_wall.toml: a Python plug-in law has no n-joint kernel.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import pytest
from articulated_reference import reference_run

from hapticlab.cli import main
from hapticlab.controllers import REGISTRY
from hapticlab.controllers.task_registry import get_task_law
from hapticlab.device import get_preset
from hapticlab.device.as_articulated import as_articulated
from hapticlab.device.sensors import ForceSensor
from hapticlab.engine import articulated_plant as ap
from hapticlab.engine.articulated_exact import exact_coefficients, resolve_method
from hapticlab.engine.articulated_run import simulate_articulated
from hapticlab.engine.plant_layout import PERIOD_DRIVE_SIZE, W_CURRENT_LIMITED, W_WORK
from hapticlab.engine.setup import plant_model
from hapticlab.engine.simulate import simulate_one_dof_loop
from hapticlab.engine.tick import plant_period
from hapticlab.environment.objects import Wall
from hapticlab.environment.plane import Plane, planes_table
from hapticlab.errors import ParameterError
from hapticlab.mechanism.base import dynamics_kernel
from hapticlab.operator import ForceOperator, TaskSpaceHand
from hapticlab.params import build
from hapticlab.scenario import scenario_from_dict
from hapticlab.signals import Hold

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
POSITION_TOL_M = 1e-12
CURRENT_TOL_A = 1e-9
DUTY_TOL = 1e-9
DURATION_S = 0.4


def scenario_data(example: str, hold: float, x0: float, architecture: str | None = None
                  ) -> dict:
    """examples/EXAMPLE parsed, its hand held at ``hold`` (m; a force operator's force,
    N), its start at ``x0`` (m), DURATION_S long; ``architecture`` at its defaults."""
    with open(EXAMPLES / example, "rb") as f:
        data = tomllib.load(f)
    if architecture is not None:
        data["controller"] = {"architecture": architecture}
    operator = data["operator"]
    if operator["type"] == "force":
        operator["force"] = {"type": "hold", "level": hold}
    else:
        operator["motion"] = {"type": "hold", "level": hold}
    data.setdefault("simulation", {}).update(duration=DURATION_S, initial_position=x0)
    return data


def both_runs(data: dict, method: str | None = None):
    """The 1-DoF run of ``data`` and its n-joint twin (the module's docstring)."""
    scenario = scenario_from_dict(data, base_dir=EXAMPLES, source="test")
    controller = scenario.controller()
    one = simulate_one_dof_loop(scenario.device, controller, scenario.operator, scenario.simulation)
    device = as_articulated(scenario.device)
    params = dict(data["controller"])
    name = params.pop("architecture")
    cls = get_task_law(name)
    walls = scenario.environment.objects
    assert all(isinstance(w, Wall) for w in walls)
    planes = [Plane(normal=(-float(w.side),), position=-w.side * w.position,
                    stiffness=w.stiffness, damping=w.damping) for w in walls]
    params.update(same_law(name, controller.params, scenario.device.ratio))
    law = cls(build(cls.Params, params, "controller"), device, planes_table(planes, 1),
              scenario.period, controller.delay)
    op = scenario.operator
    if op.kind == "hand":
        hand = TaskSpaceHand(force=(0.0,), anchor=(op.motion.level,), stiffness=(op.stiffness,),
                             damping=(op.damping,))
    else:
        hand = TaskSpaceHand(force=(op.force.level,))
    sim = scenario.simulation
    twin = simulate_articulated(device, law, hand, sim.duration, scenario.period,
                                sim.substeps, [sim.initial_position / scenario.device.ratio],
                                method=method, force_ramp_time=sim.force_ramp_time,
                                seed=sim.seed)
    return one, twin, walls


def same_law(name: str, one_dof, P: float) -> dict:
    """The n-joint parameters that make the law of ``name`` the 1-DoF law ``one_dof``
    (its Params) where their defaults are not the same numbers: the adaptive law's
    initial estimates and covariance in joint units (tests/test_task_robust_laws.py's
    map: ``I = m P^2``, ``b P^2``, ``F P``, ``P(0) = p0 diag(P^2, P^2, 1, 1)``, ``v_b /
    P``; no gravity model, which the 1-DoF law has not), and LQR's force weight (the
    n-joint default keeps the pole-placement stiffness, the 1-DoF constant is its own:
    the closing note's choice). Every other law's defaults are the 1-DoF's."""
    if name == "adaptive-compensated-impedance":
        return {"initial_inertia": one_dof.initial_mass * P**2,
                "initial_damping": one_dof.initial_damping * P**2,
                "initial_coulomb": one_dof.initial_coulomb * P,
                "initial_offset": one_dof.initial_weight * P,
                "initial_covariance": [one_dof.initial_covariance * P**2] * 2
                + [one_dof.initial_covariance] * 2,
                "velocity_band": one_dof.velocity_band / P, "gravity_model": False}
    if name == "lqr-admittance":
        return {"force_weight": one_dof.force_weight}
    return {}


def deviations(one, twin) -> dict[str, float]:
    return {
        "position": float(np.max(np.abs(twin["tcp_position_m.x"] - one["position_m"]))),
        "current": float(np.max(np.abs(twin["joint.0.current_A"] - one["current_A"]))),
        "duty": float(np.max(np.abs(twin["joint.0.duty"] - one["duty_commanded"]))),
    }


#: where a law's two forms are equal to round-off only, and the loop sums that round-off:
#: the disturbance observer's filters are discretised by python-control in each form's
#: units, equal to 1e-12, not to the bit (python-control balances the realisation), and
#: its Q loop's pole at z = 1 integrates their last bits (tests/test_task_robust_laws.py:
#: about 1e-11 of the duty a tick). Measured on the wall: the TCP within 3.1e-13 m, the
#: duty 5.0e-10, the current 3.5e-9 A of its 9.3 A (3.7e-10 of it), growing after the
#: contact at 0.3 s. Its current is held to 1e-9 of its range, the position to 1e-12 m.
ROUND_OFF_SUMMED = {"disturbance-observer-impedance"}


def assert_same_run(one, twin, walls, label: str, contact: bool = True) -> None:
    assert twin.meta["method"] == "exact"
    dev = deviations(one, twin)
    assert dev["position"] <= POSITION_TOL_M, (label, dev)
    current_tol = CURRENT_TOL_A
    if label in ROUND_OFF_SUMMED:
        current_tol *= max(1.0, float(np.max(np.abs(one["current_A"]))))
    assert dev["current"] <= current_tol, (label, dev)
    assert dev["duty"] <= DUTY_TOL, (label, dev)
    # the run is no idle one: it moved, and where it is meant to it went into a wall
    x = one["position_m"]
    assert np.ptp(x) > 1e-4, label
    if contact:
        inside = [np.max(w.side * (x - w.position)) for w in walls]
        assert max(inside) > 0.0, (label, inside)


#: (example, the hand held at (m) or its force (N), the start (m), whether it reaches a
#: wall): the 1-DoF examples the n-joint tick can express, the hand held (the module's
#: docstring); between them every 1-DoF preset
EXPRESSIBLE = (
    ("wall.toml", 0.030, 0.024, True),  # the thesis device, current loop, 1e6 N/m walls
    ("wall_fast_current_filter.toml", 0.030, 0.024, True),
    ("tune_current_loop.toml", 0.030, 0.024, True),  # a 2e4 N/m wall
    ("push_wall.toml", 3.0, -0.002, True),  # the Rice paddle pushed by 3 N into 2e3 N/m
    ("free_space.toml", 0.010, 0.0, False),  # phantom-premium (1-DoF), open loop, no object
    ("inclined_ramp.toml", 0.004, 0.0, False),  # 30 degrees up: gravity's holding torque
)


@pytest.mark.parametrize("example, hold, x0, contact", EXPRESSIBLE)
def test_an_example_through_the_n_joint_tick_is_the_one_dof_run(example, hold, x0, contact):
    one, twin, walls = both_runs(scenario_data(example, hold, x0))
    assert_same_run(one, twin, walls, example, contact)


@pytest.mark.parametrize("architecture", list(REGISTRY))
def test_every_architecture_on_the_wall_is_the_one_dof_run(architecture):
    """examples/wall.toml (the thesis device, its force sensor and current filter), the
    hand's anchor held at 0.1 m, beyond the +25 mm wall, from rest at 0 (the observer's
    and the adaptive law's states start at 0: a start away from it is a transient the
    two forms start differently), every architecture at its defaults (:func:`same_law`):
    the hand's 2e4 N/m spring on the 397 kg reflected mass reaches the wall within the
    0.4 s."""
    one, twin, walls = both_runs(scenario_data("wall.toml", 0.1, 0.0, architecture))
    assert_same_run(one, twin, walls, architecture)


def test_gravity_compensation_on_the_incline_is_the_one_dof_run():
    """examples/inclined_ramp.toml (the thesis device 30 degrees up) under
    gravity-compensated-impedance, the hand held at 4 mm from a start at 0: the 1-DoF law
    compensates its device's weight, the n-joint law the measurement's ``g(q_m)``, which
    the exact path evaluates once (the slider's holding torque ``m g_0 sin(alpha) P``,
    constant); on wall.toml gravity is 0 and this term goes unseen (a mutant that left
    ``g(q_m)`` at 0 survived every other test here)."""
    one, twin, walls = both_runs(scenario_data("inclined_ramp.toml", 0.004, 0.0,
                                               "gravity-compensated-impedance"))
    assert_same_run(one, twin, walls, "gravity-compensated-impedance, inclined", contact=False)


def test_the_exact_tick_is_its_python_reference():
    """The compiled tick on the exact path against tests/articulated_reference.py (the
    held torque re-stated there), every stage on: a current filter and noise, an F/T
    sensor with filter, offset and noise, delay 1, a start ramp, a held start, a spring
    hand pulling into a plane; to 1e-12 of each signal (bit for bit in practice)."""
    device = as_articulated(get_preset("rice-haptic-paddle").with_overrides(
        {"current_filter_cutoff": 800.0, "current_noise": 0.01, "velocity_filter_cutoff": 300.0}))
    device = dataclasses.replace(device, force_sensor=ForceSensor(
        force_filter_cutoff=60.0, force_offset=0.05, force_noise=0.02))
    P = get_preset("rice-haptic-paddle").ratio
    plane = Plane(normal=(-1.0,), position=-0.01, stiffness=800.0, damping=1.0)
    cls = get_task_law("open-loop-impedance")
    law = cls(cls.Params(back_emf_compensation=True), device, planes_table([plane], 1), 1e-3,
              1)
    hand = TaskSpaceHand(force=(0.2,), anchor=(0.015,), stiffness=(300.0,), damping=(2.0,))
    args = (device, law, hand, 0.3, 1e-3, 10, [0.008 / P])
    run = {"held_start": True, "force_ramp_time": 0.02, "seed": 3}
    result = simulate_articulated(*args, **run)
    ref = reference_run(*args, **run)
    assert result.meta["method"] == "exact"
    for key, expected in ref.items():
        scale = max(1.0, float(np.max(np.abs(expected))))
        assert np.max(np.abs(result[key] - expected)) <= 1e-12 * scale, key
    assert np.min(result["environment_force_N.x"]) < -0.5  # in the plane, pushed back


# -- the plant alone: one joint's exact step is the 1-DoF plant's ---------------------------
@pytest.mark.parametrize("preset, overrides", [
    ("kth-ballscrew", {"max_current": 3.0, "inclination": 0.5}),  # limit binds, gravity
    ("rice-haptic-paddle", {}),  # dry friction, a light device
    ("phantom-premium", {}),
])
def test_one_joint_exact_step_is_the_one_dof_plant(preset, overrides):
    """Each 1-DoF preset as one joint under the same duties (a 3 Hz sine plus an 11 Hz
    square: current transients, the limit, friction's stick and slip) and a held 2 N:
    the TCP ``P q`` within 1e-14 m (measured: 1.4e-16 to 3.4e-15 m), the current within
    1e-13 A, the limit on the same ticks, the port work to 1e-12 of its total."""
    period, n_sub, force = 1e-3, 10, 2.0
    device = get_preset(preset).with_overrides(overrides)
    model = plant_model(device, ForceOperator(force=Hold(force)), period, n_sub,
                        port_work=True)
    joint = as_articulated(device)
    coef = np.zeros((1, ap.COEF_SIZE))
    joint_p = ap.device_joint_table(joint)
    exact_coefficients(joint, TaskSpaceHand(force=(force,)), period, n_sub, coef,
                       port_work=True)
    z1, z = np.zeros(3), np.zeros((3, 1))
    f_ref = np.full(n_sub + 1, force)
    drive1, drive = np.zeros(PERIOD_DRIVE_SIZE), np.zeros((len(ap.DRIVE_ROWS), 1))
    t = np.arange(300) * period
    duty = 0.8 * (np.sin(2 * np.pi * 3 * t) + 0.3 * np.sign(np.sin(2 * np.pi * 11 * t)))
    tau = np.array([device.ratio * force])
    worst_x = worst_i = 0.0
    work1 = work = 0.0
    limited1 = limited = 0
    for d in duty:
        plant_period(model.plant_p, model.phi, model.g0, model.g1, model.gram, n_sub, period,
                     z1, f_ref, 0, float(d), drive1)
        ap.articulated_step(ap.METHOD_EXACT, dynamics_kernel(joint.mechanism),
                            joint.mechanism.parameters(), joint_p, np.zeros((0, 2)), coef,
                            n_sub, period, z, np.array([float(d)]), tau, np.empty((1, 1)),
                            np.zeros((ap.WORK_SIZE + 1, 1)), drive)
        worst_x = max(worst_x, abs(device.ratio * z[ap.Z_Q, 0] - z1[0]))
        worst_i = max(worst_i, abs(z[ap.Z_I, 0] - z1[2]))
        work1 += drive1[W_WORK]
        work += drive[ap.D_WORK, 0]
        limited1 += int(drive1[W_CURRENT_LIMITED])
        limited += int(drive[ap.D_LIMITED, 0])
    assert worst_x < 1e-14 and worst_i < 1e-13
    assert limited == limited1 > 0
    assert abs(work - work1) <= 1e-12 * abs(work1) and abs(work1) > 0.1


def test_the_exact_step_without_its_models_is_not_finite():
    """run_open_loop makes the electrical coefficients only: the exact method has no
    models to read there and says so by a state that is not finite, not a wrong one."""
    joint = as_articulated(get_preset("rice-haptic-paddle"))
    z = np.zeros((3, 1))
    log = np.zeros((3, 3, 1))
    ap.run_open_loop(ap.METHOD_EXACT, dynamics_kernel(joint.mechanism),
                     joint.mechanism.parameters(), ap.device_joint_table(joint),
                     np.zeros((0, 2)), 10, 1e-3, z, np.full((2, 1), 0.1), np.zeros((2, 1)),
                     log, np.zeros((2, len(ap.DRIVE_ROWS), 1)))
    assert np.all(np.isnan(z))


# -- the method's choice -------------------------------------------------------------------
def test_the_set_up_chooses_exact_for_a_linear_mechanism_and_refuses_it_elsewhere():
    slider = as_articulated(get_preset("kth-ballscrew"))
    phantom = get_preset("phantom-premium-1.5")
    assert resolve_method(slider) == "exact"
    assert resolve_method(slider, method="split") == "split"  # asked for: kept
    assert resolve_method(phantom) == "rk4"
    with pytest.raises(ParameterError) as err:
        resolve_method(phantom, method="exact")
    message = str(err.value)
    assert message.startswith("simulation.method = 'exact' is not allowed: device "
                              "'phantom-premium-1.5' has a nonlinear mechanism")
    assert "\n" not in message


def test_exact_named_for_a_nonlinear_device_exits_2_in_one_line(tmp_path, capsys):
    text = (EXAMPLES / "phantom_plane.toml").read_text().replace(
        "held_start = true", 'held_start = true\nmethod = "exact"')
    path = tmp_path / "exact.toml"
    path.write_text(text)
    assert main(["simulate", str(path), "--json"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hapticlab: error: simulation.method = 'exact' is not allowed: "
                          "device 'phantom-premium-1.5' has a nonlinear mechanism")
    assert err.count("\n") == 1
