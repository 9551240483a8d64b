"""One run of a scenario: check and allocate once, then the compiled loop.

Why exact discretization plus sub-steps (and not a general ODE solver): the
plant is linear apart from dry friction and the current limit, and its
electrical pole (``R/L``, 3300 rad/s on the thesis device) is faster than the
1 kHz sampling. The exponential of the linear part is exact at any step, so
the engine matches the ZOH discretization of the linear plant to round-off
and stays stable however stiff the hand or light the device; the sub-steps
(default 10 per period) only resolve friction sticking, the current limit
and the hand's trajectory. An adaptive solver would spend most of its steps on
the electrical pole and cannot hold a device exactly still under stiction.

Which tick runs it (issue 20: one tick, one run set-up): :func:`simulate` runs the
n-joint tick at n = 1 (:func:`hapticlab.engine.one_dof_route.simulate_on_tick`: the
device as one joint, stepped by the exact method, its signals named as below, and
``meta["engine"] = "articulated_tick"``), equal to the frozen b215c8a runs to the
route's round-off (1e-12 m, tests/test_one_dof_route.py; that module's docstring lists
each source of round-off). The 1-DoF loop (:func:`hapticlab.engine.tick.run_loop`) is
kept, until it is deleted, in :mod:`.one_dof_loop` (:func:`simulate_one_dof_loop`, its
set-up :func:`loop_inputs`, its naming :func:`result_from_logs`, importable from here as
before): the benches' "today's 1-DoF" figures time it, and tests compare the tick with it
as an independent implementation.
"""

from __future__ import annotations

from ..controllers.base import Controller
from ..device.device import Device
from ..operator import ForceOperator, HandOperator

# the 1-DoF loop's run (kept until it is deleted: one_dof_loop's docstring), importable
# from here as before: the benches and tests import it so
from .one_dof_loop import LoopInputs, loop_inputs, result_from_logs, simulate_one_dof_loop
from .result import SimulationResult
from .setup import plant_parameters, run_delay
from .simulation import Simulation

#: ``plant_parameters`` and ``run_delay`` live in :mod:`.setup` (the one run set-up), the
#: 1-DoF loop's names in :mod:`.one_dof_loop`; this module re-exports them for their callers
__all__ = ["LoopInputs", "Simulation", "loop_inputs", "plant_parameters", "result_from_logs",
           "run_delay", "simulate", "simulate_one_dof_loop"]


def simulate(device: Device, controller: Controller, operator: HandOperator | ForceOperator,
             simulation: Simulation | None = None) -> SimulationResult:
    """Run ``controller`` on ``device`` with ``operator`` on the n-joint tick at n = 1
    (:func:`hapticlab.engine.one_dof_route.simulate_on_tick`, the module's docstring); see
    :mod:`.tick` for timing, which both ticks share.

    Two duty signals (1, the fraction of the supply voltage): ``duty_commanded`` is
    the command held over each period ``[t_k, t_k+1)``, the controller's
    ``controller.duty_command`` after the start ramp and the computation delay (the
    duty the bridge is sent; it may exceed +-1 when the law asks for more than the
    supply); ``duty_applied`` is what the bridge applies, ``duty_commanded`` clipped to
    ``[-1, 1]``. The amplifier's current limit may lower the voltage within a period
    further: ``voltage_V`` is the mean voltage really applied, ``current_limited`` says
    when. A live recording's ``duty`` column is the live counterpart of
    ``duty_applied`` (sent after the safety stage), its ``duty_controller`` of
    ``controller.duty_command``. ``actuator_work_J``, the motor's work on the TCP, is
    integrated only when ``simulation.port_work`` asks for it.
    """
    # imported on a run's first call: the n-joint tick's modules are ~0.3 s of CPU to load,
    # which an import of this module for its other names (run_delay, plant_parameters)
    # does not pay
    from .one_dof_route import simulate_on_tick

    return simulate_on_tick(device, controller, operator, simulation)
