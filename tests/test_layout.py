"""Declared layouts (hapticlab.layout, issue 20).

References, each written out here rather than taken from the code under test:

* the offsets of a small declared layout for n = 1 and n = 3, worked by hand from the
  rule "fields packed contiguously in declaration order" (MuJoCo's address arrays);
* the packed vectors' offsets and names as the hand-written ``range()`` tables of
  commit b215c8a had them, for the vectors whose offsets are a contract outside the
  process (fault codes in recordings, the tick row's columns, the measurement and raw
  vectors a plugin law or a driver indexes, the environment row a scenario's objects
  fill); for the others a swapped pair is invisible by design (packer and kernel read
  the same declaration) and tests/test_n1_reproduces.py checks that the runs stay
  identical;
* the device's published figures (the KTH ball screw's 20.3 A current limit, its
  preset's citation) for what is packed by name.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from hapticlab.layout import Field, Layout, LayoutError

# -- the object itself -------------------------------------------------------------------

STAGE = Layout.declare(("ratio", ("n",), "m/rad"), ("max_current_A", ("n",), "A"),
                       name="stage")
LAW = Layout.declare(
    ("stage", STAGE, "sub-record"),
    ("gravity", (), "N"),
    ("mass_matrix", ("n", "n"), "kg"),
    ("filters", (2, 3), "fixed shape"),
    name="law")

# (name, offset, size) worked by hand: stage = 2 n, then 1, then n^2, then 6
EXPECTED_N1 = [("stage", 0, 2), ("gravity", 2, 1), ("mass_matrix", 3, 1), ("filters", 4, 6)]
EXPECTED_N3 = [("stage", 0, 6), ("gravity", 6, 1), ("mass_matrix", 7, 9), ("filters", 16, 6)]


@pytest.mark.parametrize(("n", "expected", "size"), [(1, EXPECTED_N1, 10),
                                                     (3, EXPECTED_N3, 22)])
def test_offsets_follow_the_declaration(n, expected, size):
    sized = LAW.sized(n=n)
    assert [(name, sized.offset(name), sized.field_size(name)) for name in sized.names] \
        == expected
    assert sized.size == size
    assert sized.offset("stage.max_current_A") == n  # after n ratios
    assert sized.slice("mass_matrix") == slice(expected[2][1], expected[2][1] + n * n)


def test_columns_keep_plain_names_for_one_joint():
    assert LAW.sized(n=1).columns == (
        "stage.ratio", "stage.max_current_A", "gravity", "mass_matrix",
        "filters.0.0", "filters.0.1", "filters.0.2", "filters.1.0", "filters.1.1",
        "filters.1.2")
    cols = LAW.sized(n=2).columns
    assert cols[:5] == ("stage.ratio.0", "stage.ratio.1", "stage.max_current_A.0",
                        "stage.max_current_A.1", "gravity")
    assert cols[5:9] == ("mass_matrix.0.0", "mass_matrix.0.1", "mass_matrix.1.0",
                         "mass_matrix.1.1")


def test_pack_and_view_round_trip_by_name():
    sized = LAW.sized(n=3)
    m = np.arange(9.0).reshape(3, 3) + 0.5
    p = sized.pack(stage={"ratio": [1.0, 2.0, 3.0], "max_current_A": [4.0, 5.0, 6.0]},
                   gravity=-9.81, mass_matrix=m, filters=np.full((2, 3), 7.0))
    assert p.dtype == np.float64 and p.shape == (22,)
    # the flat buffer, read at the hand-worked offsets
    np.testing.assert_array_equal(p[0:6], [1, 2, 3, 4, 5, 6])
    assert p[6] == -9.81
    np.testing.assert_array_equal(p[7:16], m.ravel())
    view = sized.view(p)
    np.testing.assert_array_equal(view["stage"]["max_current_A"], [4.0, 5.0, 6.0])
    np.testing.assert_array_equal(view["mass_matrix"], m)
    view["gravity"] = 1.25  # the view shares the buffer
    assert p[6] == 1.25
    sized.write(p, gravity=3.5)  # one field in place, by name; the others untouched
    assert p[6] == 3.5 and p[5] == 6.0
    # a log of rows: one record per row
    rows = np.tile(p, (4, 1))
    assert sized.view(rows)["gravity"].shape == (4,)
    assert sized.dtype.itemsize == 8 * 22


def test_a_scalar_is_accepted_for_a_one_entry_field_only():
    one = STAGE.sized(n=1)
    np.testing.assert_array_equal(one.pack(ratio=0.5, max_current_A=2.0), [0.5, 2.0])
    with pytest.raises(LayoutError, match=r"field 'ratio' = value of shape \(\) is not "
                                          r"allowed: must have shape \(3,\) \(n = 3\)"):
        STAGE.sized(n=3).pack(ratio=0.5, max_current_A=[1.0, 2.0, 3.0])


def test_a_fixed_dimension_keeps_its_index_even_of_length_one():
    sized = Layout.declare(("a", (1,)), ("b", ("n",)), name="fixed").sized(n=1)
    assert sized.columns == ("a.0", "b")  # only a dimension sized by a symbol drops it
    assert sized.offset("b") == 1


def test_generated_offsets_are_compile_time_constants_in_numba():
    sized = LAW.sized(n=1)
    gravity = sized.offset("gravity")
    imax = sized.offset("stage.max_current_A")

    @nb.njit
    def read(p):
        return p[gravity] * 10.0 + p[imax]

    p = sized.pack(stage={"ratio": 1.0, "max_current_A": 3.0}, gravity=2.0,
                   mass_matrix=1.0, filters=np.zeros((2, 3)))
    assert read(p) == 23.0


@pytest.mark.parametrize(("fields", "sizes", "message"), [
    ((("a", ()), ("a", ("n",))), {"n": 1},
     r"layout 'bad': field 'a' is declared twice: each name must be unique"),
    ((("a", (0,)),), {}, r"field 'a' has shape \(0,\), which is not allowed: dimension 0"),
    ((("a", (-2,)),), {}, r"dimension -2 must be a positive integer"),
    ((("a", (2.5,)),), {}, r"dimension 2.5 must be a positive integer"),
    ((("a", 3),), {}, r"field 'a' has shape 3, which is not allowed"),
    ((("2a", ()),), {}, r"field name '2a' is not allowed"),
    ((("a", (), "m", "extra"),), {}, r"is not allowed: give \(name, shape\)"),
    ((("a", ("n",)),), {}, r"dimension 'n' is not given: size it with sized\(n=...\)"),
    ((("a", ()),), {"n": 3}, r"layout 'bad' has no dimension 'n'"),
    ((("a", ("n",)),), {"n": -1}, r"n = -1 is not allowed: must be an integer >= 0"),
    ((("x", ()), ("a", ("n",)), ("a.1", ())), {"n": 2}, r"column 'a.1' comes twice"),
])
def test_bad_declarations_raise_one_clear_line(fields, sizes, message):
    with pytest.raises(LayoutError, match=message) as err:
        Layout.declare(*fields, name="bad").sized(**sizes)
    assert "\n" not in str(err.value)


def test_bad_packing_names_the_field():
    sized = STAGE.sized(n=1)
    with pytest.raises(LayoutError, match="field 'max_current_A' is not given"):
        sized.pack(ratio=1.0)
    with pytest.raises(LayoutError, match="layout 'stage' has no field 'max_current'"):
        sized.pack(ratio=1.0, max_current_A=1.0, max_current=2.0)
    with pytest.raises(LayoutError, match="has no field 'gravity'"):
        sized.offset("gravity")
    with pytest.raises(LayoutError, match="float64 with a last axis of 2"):
        sized.view(np.zeros(3))
    with pytest.raises(LayoutError, match="not C-contiguous"):
        sized.view(np.zeros((2, 4))[:, ::2])


def test_extend_and_field_reuse_one_declaration():
    shared = Field("max_current_A", ("n",), "A")
    a = Layout.declare(("x", ()), shared, name="a")
    b = a.extend(("y", ()), name="b")
    assert b.sized(n=2).offset("y") == 3
    assert (b.name, a.extend(("z", ())).name) == ("b", "a")
    assert a.field("max_current_A") is shared


# -- the house's layouts at n = 1: the contracts outside the process --------------------

def _offsets(sized):
    return [(name, sized.offset(name)) for name in sized.names]


def test_fault_codes_are_those_recordings_hold():
    from hapticlab.runtime import safety

    # b215c8a: FAULT_NONE ... FAULT_LIMIT_CYCLE = range(11); a recording's "fault" column
    # holds these codes, so they may not move
    assert _offsets(safety.FAULTS.sized()) == [
        ("none", 0), ("watchdog", 1), ("nonfinite", 2), ("current", 3), ("velocity", 4),
        ("estop", 5), ("deadline", 6), ("driver", 7), ("implausible", 8), ("device", 9),
        ("limit_cycle", 10)]
    assert safety.FAULT_CAUSES[3] == "current limit exceeded"
    assert 0 not in safety.FAULT_CAUSES


def test_measurement_and_raw_vectors_keep_their_indices():
    from hapticlab.device import sensors

    # b215c8a: TIME, POSITION, VELOCITY, CURRENT, FORCE = range(5); RAW_* = range(3)
    assert _offsets(sensors.MEASUREMENT.sized(n=1)) == [
        ("time", 0), ("position", 1), ("velocity", 2), ("current", 3), ("force", 4)]
    assert sensors.MEASUREMENT_NAMES == ("time", "position", "velocity", "current", "force")
    assert _offsets(sensors.RAW.sized(n=1)) == [("position", 0), ("current", 1),
                                                ("force", 2)]
    # n joints: per-joint position, velocity and current
    assert sensors.MEASUREMENT.sized(n=3).columns == (
        "time", "position.0", "position.1", "position.2", "velocity.0", "velocity.1",
        "velocity.2", "current.0", "current.1", "current.2", "force")


def test_environment_rows_keep_their_columns():
    from hapticlab.environment import table

    # b215c8a: KIND, POSITION, AUX, STIFFNESS, DAMPING = range(5); PITCH, AMPLITUDE = 5, 6;
    # MASS ... PHI, GAMMA = 5, 6, 7, 8, 12; button 5-9; 16 columns
    assert [table.KIND, table.POSITION, table.AUX, table.STIFFNESS, table.DAMPING] == \
        [0, 1, 2, 3, 4]
    assert [table.PITCH, table.AMPLITUDE, table.COULOMB, table.MODEL, table.STICK_BAND] == \
        [5, 6, 5, 6, 7]
    assert [table.MASS, table.MASS_STIFFNESS, table.MASS_DAMPING, table.PHI, table.GAMMA] \
        == [5, 6, 7, 8, 12]
    assert [table.PEAK_DEPTH, table.PEAK_FORCE, table.SNAP_DEPTH, table.SNAP_FORCE,
            table.BOTTOM_DEPTH] == [5, 6, 7, 8, 9]
    assert table.ENV_COLUMNS == 16


def test_tick_row_columns_are_the_recorded_ones():
    from hapticlab.runtime.layout import TickLayout, row_layout

    # b215c8a's BASE_COLUMNS, written out: recordings are read by these names in order
    base = (
        "tick", "time_s", "wall_time_s", "tick_duration_s",
        "measured_position_m", "measured_velocity_m_per_s", "measured_current_A",
        "measured_force_N", "measured_environment_force_N", "environment_force_N",
        "controller.duty_command", "duty_commanded", "duty_applied_before", "duty_mismatch",
        "force_scale", "fresh", "fault", "overruns",
        "position_m", "velocity_m_per_s", "current_A", "hand_force_N", "hand_position_m")
    layout = TickLayout.for_run(("force_N",), 1)
    assert layout.columns == base + (
        "controller.force_N", "environment.0.position_m", "environment.0.stiffness_N_per_m",
        "environment.0.damping_N_s_per_m", "stamp")
    assert row_layout(("force_N",), 1).sized().offset("stamp") == layout.size - 1


def _device(force_sensor: bool = False):
    from hapticlab.device import get_preset

    device = get_preset("kth-ballscrew")  # 20.3 A: presets.py cites the KTH device's data
    return device.with_overrides({"force_sensor": True}) if force_sensor else device


def _controllers():
    from hapticlab.controllers import REGISTRY
    from hapticlab.environment import Environment

    for name in REGISTRY:
        cls = REGISTRY[name]
        yield name, cls(cls.Params(), _device(cls.needs_force_sensor), Environment(()), 0.001)


def test_every_law_declares_its_parameters():
    """Each architecture's kernel module declares PARAMS; the packed vector is that
    layout (sized by the law's own table) plus, where the law says so, the current loop."""
    import importlib

    from hapticlab.controllers.current_loop import CURRENT_LOOP_SIZE

    for name, ctrl in _controllers():
        module = importlib.import_module(ctrl.kernel.py_func.__module__)
        layout = module.PARAMS
        assert isinstance(layout, Layout), name
        dims = {d: 1 for d in layout.dimensions}
        if "samples" in dims:  # the profile's table: the rest of the buffer
            dims["samples"] = ctrl.packed.size - layout.sized(samples=0).size
        sized = layout.sized(**dims)
        view = sized.view(np.ascontiguousarray(ctrl.packed[:sized.size]))
        loop = "use_current_loop" in sized.names and view["use_current_loop"] > 0.0
        tail = CURRENT_LOOP_SIZE if loop and "current_loop" not in sized.names else 0
        assert ctrl.packed.size == sized.size + tail, name
        if "force_stage" in sized.names:
            assert view["force_stage"]["max_current_A"] == 20.3, name
            assert view["force_stage"]["torque_constant_N_m_per_A"] == \
                ctrl.device.motor.torque_constant, name


def test_max_current_is_one_declared_field_read_from_the_device():
    from hapticlab.controllers.force_stage import FORCE_STAGE, MAX_CURRENT
    from hapticlab.engine.plant_layout import PLANT_PARAMS
    from hapticlab.engine.simulate import plant_parameters
    from hapticlab.operator import HandOperator

    assert PLANT_PARAMS.field("max_current_A") is MAX_CURRENT
    assert FORCE_STAGE.field("max_current_A") is MAX_CURRENT
    plant = PLANT_PARAMS.sized(n=1).view(
        plant_parameters(_device(), HandOperator(), False))
    assert plant["max_current_A"] == 20.3


# -- every layout at n = 1 is b215c8a's table, entry for entry ---------------------------

#: the module constants of commit b215c8a, as its ``range()`` tables (and the filter's and
#: the current loop's literal offsets) defined them. n = 1 keeps today's packed vectors
#: entry for entry, not only today's runs: a batch's stacked parameters, a recorded row, a
#: plugin law built against these offsets all read the same. (Within one process a swap
#: of two declared fields is invisible by design, since packer and kernel read the same
#: declaration; this table is what a swap or a resized field breaks.)
B215C8A = {
    "hapticlab.controllers.adaptive_compensation": (
        "_RATIO=0 _KT=1 _IMAX=2 _S_THETA=2 _EMF=3 _SUPPLY=4 _PERIOD=5 _A_I=6 _S_P=6 "
        "_A_F=7 _A_H=8 _LAMBDA=9 _V_BAND=10 _SHARE=11 _USE=12 _R=13 _USE_LOOP=14 "
        "_THETA0=15 _P0=19 _LOOP=20 _S_FILT=22 _S_PREV_V=38 _S_STARTED=39 STATE_SIZE=40"
    ),
    "hapticlab.controllers.admittance_law": (
        "_RATIO=0 _KT=1 _IMAX=2 _S_XV=2 _MV=3 _S_VV=3 _BV=4 _S_AV=4 _KP=5 _S_STARTED=5 "
        "STATE_SIZE=6 _KD=6 _MFF=7 _BFF=8 _BFB=9 _FG=10 _EMF=11 _LOOP=12 _R=13 "
        "_SUPPLY=14 _PERIOD=15 _HEADER=16"
    ),
    "hapticlab.controllers.current_loop": (
        "_ORDER=0 _AD=1 _BD=5 _CD=11 _DD=13 _ULIM=16 CURRENT_LOOP_SIZE=17"
    ),
    # one departure, on purpose: the observer's state gained a slot at its end, ``started``
    # (it starts at rest at the first position: tests/test_observer_start.py), so its
    # STATE_SIZE is 8, not b215c8a's 7; every offset b215c8a had is kept
    "hapticlab.controllers.disturbance_observer": (
        "_RATIO=0 _KT=1 _IMAX=2 _S_QX=2 _EMF=3 _SUPPLY=4 _S_QF=4 _R=5 _S_FM=6 "
        "_USE_LOOP=6 STATE_SIZE=8 _QX=7 _QF=17 _LOOP=27 _S_STARTED=7 _REST=44"
    ),
    "hapticlab.controllers.filters": (
        "_ORDER=0 _A=1 _B=5 _C=7 _D=9 FILTER_SIZE=10"
    ),
    "hapticlab.controllers.force_stage": (
        "_RATIO=0 _KT=1 _IMAX=2"
    ),
    "hapticlab.controllers.impedance_law": (
        "_RATIO=0 _KT=1 _IMAX=2 _S_PREV_V=2 _G_ENV=3 _S_ACC=3 _K_FF=4 _S_GRIP=4 "
        "_B_FRIC=5 _S_STARTED=5 _F_COULOMB=6 _S_ENERGY=6 _S_TICK=7 _V_BAND=7 _F_GRAV=8 "
        "_S_PREV_X=8 STATE_SIZE=9 _K_USER=9 _S_RING=9 _B_USER=10 _M_MOTION=11 "
        "_B_MOTION=12 _A_ACC=13 _EMF=14 _LOOP=15 _R=16 _SUPPLY=17 _PERIOD=18 _PC=19 "
        "_DELAY=20 _PC_MARGIN=21 _HEADER=22"
    ),
    "hapticlab.device.sensors": (
        "SENSOR_STATE_PREVIOUS_POSITION=0 TIME=0 _P_QUANTUM=0 _S_PREV_POS=0 POSITION=1 "
        "_P_PERIOD=1 _S_VEL=1 VELOCITY=2 _P_A_VEL=2 _S_CUR=2 CURRENT=3 _P_A_CUR=3 "
        "_S_FORCE=3 FORCE=4 SENSOR_STATE_STARTED=4 _P_A_FORCE=4 _S_STARTED=4 "
        "MEASUREMENT_SIZE=5 SENSOR_STATE_SIZE=5 _P_OFFSET=5 _P_NOISE_F=6 _P_NOISE_I=7 "
        "_P_HAS_FORCE=8 SENSOR_PARAM_SIZE=9"
    ),
    "hapticlab.engine.tick": (
        "D_DUTY=0 P_GRAVITY=0 W_VOLTAGE=0 D_VOLTAGE=1 P_COULOMB=1 W_FRICTION=1 "
        "D_HAND_FORCE=2 P_STATIC=2 W_SATURATED=2 D_FRICTION=3 P_STRIBECK=3 "
        "W_CURRENT_LIMITED=3 D_SATURATED=4 P_SUPPLY=4 W_END_STOP=4 D_CURRENT_LIMITED=5 "
        "P_IMAX=5 W_WORK=5 D_WORK=6 PERIOD_DRIVE_SIZE=6 P_HAND_K=6 D_END_STOP=7 "
        "P_HAND_B=7 DRIVE_LOG_SIZE=8 P_LOCKED=8 P_LOWER_STOP=9 P_UPPER_STOP=10 "
        "P_RAMP_TIME=11 PLANT_PARAM_SIZE=12"
    ),
    "hapticlab.environment.table": (
        "KIND=0 POSITION=1 AUX=2 STIFFNESS=3 DAMPING=4 COULOMB=5 MASS=5 PEAK_DEPTH=5 "
        "PITCH=5 AMPLITUDE=6 MASS_STIFFNESS=6 MODEL=6 PEAK_FORCE=6 MASS_DAMPING=7 "
        "SNAP_DEPTH=7 STICK_BAND=7 PHI=8 SNAP_FORCE=8 BOTTOM_DEPTH=9 GAMMA=12 "
        "ENV_COLUMNS=16"
    ),
    "hapticlab.runtime.driver": (
        "RAW_POSITION=0 RAW_FORCE=2 RAW_SIZE=3"
    ),
    "hapticlab.runtime.safety": (
        "FAULT_NONE=0 L_WATCHDOG=0 S_LAST_FRESH=0 FAULT_WATCHDOG=1 L_DUTY_MAX=1 "
        "S_FAULT=1 FAULT_NONFINITE=2 L_CURRENT=2 S_SCALE=2 FAULT_CURRENT=3 L_VELOCITY=3 "
        "S_RAMP_TICKS=3 FAULT_VELOCITY=4 L_RAMP=4 S_MISSED=4 FAULT_ESTOP=5 "
        "L_HAS_FORCE=5 S_LC_SIGN=5 FAULT_DEADLINE=6 L_HAS_CURRENT=6 S_LC_START=6 "
        "FAULT_DRIVER=7 L_PERIOD=7 S_LC_LAST=7 FAULT_IMPLAUSIBLE=8 L_MAX_MISSED=8 "
        "S_LC_REVERSED=8 FAULT_DEVICE=9 L_LC_TIME=9 S_LAST_DUTY=9 FAULT_LIMIT_CYCLE=10 "
        "L_LC_GAP=10 S_CLAMPED=10 L_DUTY_LIMIT=11 SAFETY_STATE_SIZE=11 L_LC_VELOCITY=12 "
        "LIMITS_SIZE=13"
    ),
}


@pytest.mark.parametrize("module", sorted(B215C8A))
def test_n1_layouts_are_the_b215c8a_tables(module):
    import importlib

    mod = importlib.import_module(module)
    expected = dict(item.split("=") for item in B215C8A[module].split())
    got = {name: getattr(mod, name) for name in expected}
    assert got == {name: int(value) for name, value in expected.items()}


def test_a_sized_layout_is_made_once_for_its_sizes_and_a_bad_size_is_still_refused():
    """``sized`` hands out the layout it made for the same sizes (the same object), another
    for other sizes; a size that is not a plain int is checked every time, so a ``True``
    (equal to 1 as a key) or a negative numpy integer is refused even after ``n=1`` was
    made, and a numpy integer gives the same offsets as the int."""
    layout = Layout.declare(("a", ("n",)), ("b", ("m", "n")), name="memo")
    one = layout.sized(n=1, m=2)
    assert layout.sized(m=2, n=1) is one
    other = layout.sized(n=2, m=2)
    assert other is not one and other.size == 6 and one.size == 3
    for bad in (True, np.int64(-1), 1.0):
        with pytest.raises(LayoutError, match=r"n = .* is not allowed: must be an integer"):
            layout.sized(n=bad, m=2)
    assert layout.sized(n=np.int64(1), m=2).size == 3
    assert layout.sized(n=1, m=2).offset("b") == 1
