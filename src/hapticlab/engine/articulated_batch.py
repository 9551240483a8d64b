"""Many n-joint runs in one call: the batch engine of the n-DoF sweeps and tune.

The 1-DoF batch (:mod:`.batch`) stacks its runs along a leading axis and runs the
single-run loop (:func:`.tick.run_loop`) on each in a numba ``prange``, so a batch run
and a single run agree exactly. :func:`simulate_articulated_batch` is the same call for
n-joint devices: every run's set-up is checked once, then each run goes through the
single run's own loop, :func:`.articulated_run.simulate_articulated`, on the same
inputs, so its signals are a single run's bit for bit (``tests/test_sweep_ndof.py``
checks every signal of every run with ``np.array_equal``).

What the runs of one call share (the sweep groups its runs so): one device kind (one
mechanism class, so one set of compiled kernels, and one number of joints and of task
axes), one number of planes, a hand in every run or in none, and the duration, period,
sub-steps and integrator. The devices' parameters, the laws' switches, the planes'
rows, the hands' forces and springs and the start postures may differ per run.

**Not yet stacked.** The n-joint run loop is Python today (its docstring says what it
repeats of the one tick); a ``prange`` over it is not possible until it is compiled.
This call is therefore a loop over the runs, with no speed-up over single runs: its
job now is the contract (what a batch shares, its checks, its results), so that the
sweep and tune code against it. When the n-joint loop is compiled as a set-up plus one
``@njit`` per-run loop (asked of the n-joint tick's owner in issue 20), the body below
becomes a ``prange`` over stacked set-ups, as :func:`.batch.simulate_batch` does, and
the bit-equality test keeps it honest.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from ..errors import ParameterError
from ..timing import tick_count
from .articulated_run import simulate_articulated
from .result import SimulationResult


@dataclass(frozen=True)
class ArticulatedRun:
    """One run of a batch: what may differ between the runs of one call."""

    device: object  # an ArticulatedDevice
    law: object  # an n-joint law made for that device
    planes: tuple = ()
    hand: object | None = None  # a TaskSpaceHand, or None (hand off)
    initial_joint_angles: tuple[float, ...] | None = None  # rad; None: zeros
    held_start: bool = False


def _kind(run: ArticulatedRun) -> tuple:
    device = run.device
    return (type(device.mechanism), device.dof, device.task_dim, len(run.planes),
            run.hand is None)


def check_batch(runs: Sequence[ArticulatedRun]) -> None:
    """One line naming the first run that cannot share the batch of run 0."""
    if not runs:
        raise ParameterError("simulate_articulated_batch: no runs")
    first = _kind(runs[0])
    what = ("mechanism", "number of joints", "number of task axes", "number of planes",
            "hand (present in every run or in none)")
    for r, run in enumerate(runs):
        kind = _kind(run)
        for name, a, b in zip(what, kind, first, strict=True):
            if a != b:
                raise ParameterError(f"simulate_articulated_batch: run {r} differs from run 0 "
                                     f"in its {name}; a batch shares it (group the runs)")


def simulate_articulated_batch(runs: Sequence[ArticulatedRun], duration: float,
                               period: float, substeps: int = 10,
                               method: str = "rk4") -> list[SimulationResult]:
    """Run every :class:`ArticulatedRun` for ``duration`` s at ``period`` s with
    ``substeps`` plant sub-steps a period; one
    :class:`~hapticlab.engine.result.SimulationResult` per run, in order, each equal to
    :func:`~hapticlab.engine.articulated_run.simulate_articulated` of that run (the
    module's docstring)."""
    check_batch(runs)
    tick_count(duration, period, substeps)  # checked once for the batch
    return [simulate_articulated(run.device, run.law, run.planes, run.hand, duration, period,
                                 substeps, run.initial_joint_angles, run.held_start, method)
            for run in runs]
