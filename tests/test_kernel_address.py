"""A law passed to the compiled loop by its address (hapticlab.compiled.CompiledFunction)
computes what the same law passed as its dispatcher computes, bit for bit, over 200
ticks in contact, for three laws of three kernels (so an address of another law fails
the comparison; docs/mutation.md)."""

import pickle
from pathlib import Path

import numpy as np
import pytest

from hapticlab.analysis.sampled_loop import _OneTick
from hapticlab.compiled import CompiledFunction
from hapticlab.controllers.base import kernel_address
from hapticlab.device.sensors import MEASUREMENT_SIZE
from hapticlab.engine.tick import DRIVE_LOG_SIZE, run_loop
from hapticlab.scenario import load_scenario

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _ticks(ctrl, kernel, ticks=200):
    """``ticks`` ticks of the engine's loop from rest 1 mm inside the example's wall,
    pushed by 2 N, with the law given as ``kernel``: the logs and the final state (an
    absent sensor logs NaN, hence equal_nan below)."""
    o = _OneTick(ctrl)
    s = o.initial(0.001)
    z = np.ascontiguousarray(s[:3])
    cs = np.array(s[3:3 + o.n_ctrl])
    ss = np.array(s[3 + o.n_ctrl:])
    logs = (np.zeros((ticks, 3)), np.zeros((ticks, MEASUREMENT_SIZE)),
            np.zeros((ticks, ctrl.output_size)), np.zeros((ticks, DRIVE_LOG_SIZE)))
    z1 = run_loop(kernel, ctrl.packed, cs, ctrl.environment_table, o.sens_p, ss, o.plant_p,
                  o.phi, o.g0, o.g1, o.no_work, o.n_sub, 0, z,
                  np.full(ticks * o.n_sub + 1, 2.0), np.zeros((ticks, 2)), *logs)
    return np.concatenate([z1, *(a.ravel() for a in logs)])


#: three laws of three kernels (the impedance family's, the disturbance observer's, the
#: adaptive law's)
LAWS = ["current-loop-impedance", "disturbance-observer-impedance",
        "adaptive-compensated-impedance"]


@pytest.mark.parametrize("architecture", LAWS)
def test_the_address_runs_the_same_law_as_the_dispatcher(architecture, tmp_path):
    text = (EXAMPLES / "wall.toml").read_text()
    assert 'architecture = "current-loop-impedance"' in text
    path = tmp_path / "wall.toml"
    path.write_text(text.replace('architecture = "current-loop-impedance"',
                                 f'architecture = "{architecture}"'))
    ctrl = load_scenario(path).controller()
    by_dispatcher = _ticks(ctrl, ctrl.kernel)
    by_address = _ticks(ctrl, kernel_address(ctrl.kernel))
    assert np.array_equal(by_dispatcher, by_address, equal_nan=True)
    # another process looks the address up again: the copy runs the same law
    again = pickle.loads(pickle.dumps(kernel_address(ctrl.kernel)))
    assert isinstance(again, CompiledFunction)
    assert np.array_equal(_ticks(ctrl, again), by_dispatcher, equal_nan=True)
