"""The n-joint plant's compiled functions are compiled (or loaded from numba's disk cache)
on first use, not at import (``articulated_plant._deferred``): the live ``sim`` device
imports the module and calls only ``electrical_coefficients``. What an eager
``nb.njit(signature)`` guarantees must still hold once used: the function is compiled for
its declared signature alone, whichever way it is first reached (a call from Python, a
compiled caller, a first-class function's address), and is closed to other types.

Each check runs in a fresh interpreter: in this one, other tests may have used the
functions already (the state under test is a process's first use)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src"

SCRIPT = textwrap.dedent("""
    import numba as nb
    import numpy as np
    from numba import types

    from hapticlab.compiled import CompiledFunction
    from hapticlab.engine import articulated_plant as ap

    # the import compiled and loaded none of them
    deferred = [v for v in vars(ap).values() if hasattr(v, "deferred_signature")]
    assert len(deferred) >= 20, len(deferred)
    assert all(d.signatures == [] for d in deferred), [d for d in deferred if d.signatures]
    # the 3-joint variant too: compiled on first use of n = 3 only
    assert ap._split_period_n3.signatures == [] and ap._split_period_n3._can_compile
    assert ap._split_period_3.signatures == [] and ap._split_period_3._can_compile

    def declared(d):
        return [tuple(d.deferred_signature.args)]

    # 1. a call from Python: compiled for the declared signature, then closed
    coef = np.zeros((1, ap.COEF_SIZE))
    joints = np.ones((1, ap.JOINT_PARAM_SIZE))
    ap.electrical_coefficients(joints, 1e-4, coef)
    assert coef[0, 0] != 0.0
    assert ap.electrical_coefficients.signatures == declared(ap.electrical_coefficients)
    try:
        ap.electrical_coefficients(np.ones((1, 2 * ap.JOINT_PARAM_SIZE))[:, ::2], 1e-4, coef)
    except TypeError:
        pass
    else:
        raise AssertionError("a strided table was accepted: the function is not closed")
    assert ap.electrical_coefficients.signatures == declared(ap.electrical_coefficients)

    # 2. a compiled caller, with constants numba would type as literals: the declared
    # signature (a lazy dispatcher would compile one for Literal[bool](True), Literal[int])
    @nb.njit
    def caller(work):
        return ap._stick_all(work, 3, True)

    caller(np.zeros((ap.WORK_SIZE + 3, 3)))
    assert ap._stick_all.signatures == declared(ap._stick_all), ap._stick_all.signatures
    assert not ap._stick_all._can_compile

    # 3. a first-class function's address (a run's set-up takes the step's so)
    clamp_type = types.FunctionType(types.float64(types.float64, types.float64))
    handle = CompiledFunction(ap._clamp, clamp_type)
    assert handle.__wrapper_address__() > 0
    assert ap._clamp.signatures == declared(ap._clamp) and not ap._clamp._can_compile
    assert ap._clamp(5.0, 2.0) == 2.0 and ap._clamp(-5.0, 2.0) == -2.0
    print("deferred ok")
""")


@pytest.mark.skipif(bool(os.environ.get("NUMBA_DISABLE_JIT")),
                    reason="without numba's compiler there is nothing to defer")
def test_the_plant_compiles_on_first_use_for_its_signature_alone():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(SRC), *filter(None, [os.environ.get("PYTHONPATH")])]))
    done = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                          env=env, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "deferred ok" in done.stdout
