"""The n-joint laws' offsets without an address record (controllers/task_law.py's
``offset_terms``), the n = 1 copies' constants, and the planes on offsets
(environment/plane.py's ``planes_force_at``).

The truth each is held to is another code path: a field's offset is what
:meth:`hapticlab.layout.Layout.sized` says at that size (the layout's own packing, not the
polynomial); the admittance law's n = 1 constants are what its packing writes for a
one-joint device; the planes' force on offsets is the numpy ``planes_force`` on the
slices. The laws' numbers themselves are checked against the 1-DoF laws
(test_task_impedance_law.py, test_task_admittance_law.py, test_task_robust_laws.py) and
against the Python oracle of the tick (test_articulated_tick.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hapticlab.controllers import task_admittance_law as adm
from hapticlab.controllers import task_impedance_law as imp
from hapticlab.controllers import task_voltage_profile as prof
from hapticlab.controllers.task_admittance_family import (
    TaskAdmittanceParams,
    TaskPositionAdmittance,
)
from hapticlab.controllers.task_law import (
    LAW_PARAMS,
    TASK_ADDRESS,
    TASK_MEASUREMENT,
    offset_at,
    offset_terms,
    offset_value,
)
from hapticlab.device import get_preset
from hapticlab.device.as_articulated import as_articulated
from hapticlab.environment.plane import Plane, planes_force, planes_force_at, planes_table
from hapticlab.layout import Layout

SIZES = [(1, 1, 1), (2, 2, 1), (3, 3, 2), (3, 2, 4), (6, 1, 3), (2, 5, 7)]


def _fields(layout):
    return [f.name for f in layout.fields]


@pytest.mark.parametrize("n, task, ring", SIZES)
def test_every_offset_is_the_layouts_own(n, task, ring):
    """Each module constant of the impedance law and the voltage profile, and the
    measurement's, evaluated at a size, is where the sized layout puts the field
    (every field of the four layouts, Python's polynomial and the compiled one)."""
    cases = [(TASK_MEASUREMENT, {"n": n, "task": task}, None, 0),
             (imp.PARAMS, {"n": n, "task": task, "loops": n}, None, LAW_PARAMS),
             (imp.STATE, {"n": n, "task": task, "ring": ring}, "ring", 0),
             (imp.OUTPUT, {"n": n, "task": task}, None, 0),
             (prof.PROFILE_PARAMS, {"n": n, "samples": 11}, None, LAW_PARAMS)]
    for layout, dims, extra, base in cases:
        sized = layout.sized(**dims)
        e = dims.get(extra, 0)
        for name in _fields(layout):
            terms = offset_terms(layout, name, extra, base=base)
            assert offset_value(terms, n, task, e) == base + sized.offset(name), name
            assert offset_at(terms, n, task, e) == base + sized.offset(name), name


def test_the_kernels_constants_are_the_fields_they_name():
    """The constants the impedance kernel reads name the fields they say (an offset
    one off, or a neighbour's, would read another field)."""
    for n, task, ring in SIZES:
        state = imp.state_layout(n, task, ring - 1)
        params = imp.PARAMS.sized(n=n, task=task, loops=0)
        output = imp.OUTPUT.sized(n=n, task=task)
        for const, field in ((imp.S_RESERVED, "reserved_J"), (imp.S_RING, "port_force_N"),
                             (imp.S_TICK, "tick"), (imp.S_PREV_X, "previous_position")):
            assert offset_value(const, n, task, ring) == state.offset(field)
        for const, field in ((imp.P_KU, "user_stiffness_N_per_m"), (imp.P_DQ,
                             "position_quantum_rad"), (imp.P_LOOPS, "current_loop")):
            assert offset_value(const, n, task) == LAW_PARAMS + params.offset(field)
        for const, field in ((imp.O_ENERGY, "observed_energy_J"),
                             (imp.O_ALPHA, "passivity_damping_Ns_per_m")):
            assert offset_value(const, n, task) == output.offset(field)


def test_a_layout_no_polynomial_places_is_refused():
    """``n x n`` gains before a field make its offset quadratic in n: refused when the
    module is imported, with the layout and the field named, not a wrong offset."""
    layout = Layout.declare(("gain", ("n", "n"), "K"), ("after", ("task",), "x"),
                            name="square")
    with pytest.raises(ValueError, match="square.*'after'.*not multilinear"):
        offset_terms(layout, "after")
    # a dimension sized after the field may not move it; one before it must be declared
    moved = Layout.declare(("ring", ("r",), "a"), ("after", (), "b"), name="moved")
    with pytest.raises(ValueError, match="moved.*'after'"):
        offset_terms(moved, "after")
    assert offset_terms(moved, "after", "r")[4] == 1


def test_admittance_one_joint_constants_are_what_its_packing_writes():
    """``_ONE_JOINT`` (made when the module is imported) against the address header and
    the head of a one-joint law's packed parameters: entry by entry."""
    device = get_preset("kth-ballscrew")  # the thesis device: an F/T sensor
    law = TaskPositionAdmittance(TaskAdmittanceParams(), as_articulated(device),
                                 np.zeros((0, 4)), 1e-3)
    header = TASK_ADDRESS.sized().view(law.packed[:LAW_PARAMS])
    head = adm.LAW_PARAMS_HEAD.sized().view(law.packed[LAW_PARAMS:LAW_PARAMS
                                                       + adm.LAW_PARAMS_HEAD.sized().size])
    packed = ([int(header[f"{name}_at"]) for name in adm._MEASURED]
              + [int(head[name]) for name in adm._OFFSETS])
    assert list(adm._ONE_JOINT) == packed
    assert len(set(adm._OFFSETS)) == len(adm._OFFSETS)
    # every head entry that is an offset is among them, once
    assert sorted(adm._OFFSETS) == sorted(f.name for f in adm.LAW_PARAMS_HEAD.fields
                                          if f.name.endswith("_at"))


@pytest.mark.parametrize("task", [1, 2, 3])
def test_planes_force_at_offsets_is_the_numpy_law(task):
    """The planes' force written at an offset of a buffer, read at offsets of two others,
    equals numpy's ``planes_force`` on the slices; nothing else in the buffer moves."""
    rng = np.random.default_rng(task)
    normals = [v / np.linalg.norm(v) for v in rng.normal(size=(3, task))]
    planes = [Plane(normal=tuple(nv), position=0.01 * k, stiffness=1e3 * (k + 1),
                    damping=5.0 * k) for k, nv in enumerate(normals)]
    table = planes_table(planes, task)
    for _ in range(20):
        x = rng.normal(scale=0.02, size=task)
        v = rng.normal(scale=0.2, size=task)
        xbuf = np.concatenate([rng.normal(size=3), x, rng.normal(size=2)])
        vbuf = np.concatenate([rng.normal(size=5), v])
        fbuf = rng.normal(size=4 + task + 3)
        before = fbuf.copy()
        planes_force_at(table, xbuf, 3, vbuf, 5, fbuf, 4, task)
        np.testing.assert_array_equal(fbuf[4:4 + task], planes_force(table, x, v))
        np.testing.assert_array_equal(np.delete(fbuf, range(4, 4 + task)),
                                      np.delete(before, range(4, 4 + task)))


def test_voltage_profile_records_the_planes_force_at_the_measured_tcp():
    """The profile's ``environment_force_N`` (recorded, not used) is numpy's
    ``planes_force`` at the measured TCP, on one joint (the n = 1 copy) and on three; the
    duties stay the table's."""
    from hapticlab.controllers.task_registry import get_task_law
    from hapticlab.params import build
    from hapticlab.signals import Hold

    cls = get_task_law("voltage-profile")
    rng = np.random.default_rng(7)
    for device in (as_articulated(get_preset("kth-ballscrew")), get_preset("phantom-premium-1.5")):
        task = device.task_dim
        normal = np.zeros(task)
        normal[0] = -1.0
        planes = [Plane(normal=tuple(normal), position=0.0, stiffness=2e3, damping=3.0)]
        table = planes_table(planes, task)
        law = cls(build(cls.Params, {"profile": Hold(0.25), "duration": 0.01}, "controller"),
                  device, table, 1e-3)
        layout = law.measurement_layout
        touched = 0
        for _ in range(20):
            m = law.new_measurement()
            x = rng.normal(scale=0.02, size=task)
            v = rng.normal(scale=0.1, size=task)
            m[layout.slice("tcp_position_m")] = x
            m[layout.slice("tcp_velocity_m_per_s")] = v
            out = law.step(law.initial_state(), m)
            np.testing.assert_array_equal(out[law.output.slice("environment_force_N")],
                                          planes_force(table, x, v))
            np.testing.assert_array_equal(out[law.output.slice("duty")], 0.25)
            touched += bool(np.any(out[law.output.slice("environment_force_N")] != 0.0))
        assert touched >= 2  # the plane was pushed into, not only free space
