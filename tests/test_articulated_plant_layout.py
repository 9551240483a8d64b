"""The n-joint plant's tables (hapticlab.engine.articulated_plant) are declared layouts
(hapticlab.layout) with the offsets they had as index tables: the expected integers
below are the positions in the tuples of commit af38592 (before the declaration),
written out here, so that every caller's packed table and every compiled kernel's
index means what it meant (the scratch gained one row at its end since)."""

from __future__ import annotations

from hapticlab.engine import articulated_plant as ap
from hapticlab.layout import SizedLayout

JOINT = ("resistance_ohm", "inductance_H", "emf_V_s_per_rad", "torque_N_m_per_A", "ratio",
         "rotor_inertia_kg_m2", "damping_N_m_s_per_rad", "supply_voltage_V", "max_current_A",
         "coulomb_friction_N_m", "static_friction_N_m", "stribeck_velocity_rad_per_s",
         "lower_end_stop_rad", "upper_end_stop_rad")
COEF = ("E", "E_half", "Q_half", "f1", "f2", "f3", "Q_full", "phi2_h", "gain_A_per_V",
        "rk4_gain_A_per_V", "inv_L", "R_over_L", "emf_ratio", "torque_ratio",
        "rotor_reflected", "L_over_R", "friction_current_A_s_per_rad",
        "friction_velocity_drag_N_m_s_per_rad", "friction_position_drag_N_m_s2_per_rad")
WORK = ("q_stage", "v_stage", "i_stage", "bias", "gravity", "rhs",
        "dq1", "dv1", "ni1", "dq2", "dv2", "ni2", "dq3", "dv3", "ni3", "dq4", "dv4", "ni4",
        "i_a", "voltage_held", "voltage", "q_end", "v_end", "i_end", "friction", "level",
        "free_velocity", "bound", "u_first", "i_first", "x", "di", "dm", "ki", "km",
        "i_half", "int_half", "power", "limit_a", "limit_w", "friction_pivot",
        "inverse_mass_diagonal")  # the last row added with the split scheme's M_0^-1


def test_the_tables_keep_their_names_and_offsets():
    assert ap.JOINT_FIELDS == JOINT and ap.JOINT_PARAM_SIZE == 14
    assert (ap.J_R, ap.J_L, ap.J_KE, ap.J_KT, ap.J_RATIO, ap.J_ROTOR, ap.J_DAMPING,
            ap.J_SUPPLY, ap.J_IMAX, ap.J_COULOMB, ap.J_STATIC, ap.J_STRIBECK, ap.J_LOWER,
            ap.J_UPPER) == tuple(range(14))
    assert ap.STATE_ROWS == ("position_rad", "velocity_rad_per_s", "current_A")
    assert (ap.Z_Q, ap.Z_V, ap.Z_I) == (0, 1, 2)
    assert ap.DRIVE_ROWS == ("voltage_V", "friction_N_m", "saturated", "current_limited",
                             "end_stop", "port_work_J")
    assert (ap.D_VOLTAGE, ap.D_FRICTION, ap.D_SATURATED, ap.D_LIMITED, ap.D_END_STOP,
            ap.D_WORK) == tuple(range(6))
    assert ap.COEF_FIELDS == COEF
    assert (ap.C_E, ap.C_E2, ap.C_Q2, ap.C_F1, ap.C_F2, ap.C_F3, ap.C_Q1, ap.C_P2, ap.C_GAIN,
            ap.C_GAIN_RK4, ap.C_INV_L, ap.C_R_L, ap.C_EMF, ap.C_TORQUE, ap.C_ROTOR, ap.C_L_R,
            ap.C_FRIC_I, ap.C_DRAG_V, ap.C_DRAG_Q) == tuple(range(19))
    assert ap.C_EXACT == 19
    assert ap.WORK_ROWS == WORK and ap.WORK_SIZE == 42
    assert (ap.W_QS, ap.W_RHS, ap.W_DQ1, ap.W_NI4, ap.W_IA, ap.W_U0, ap.W_QE, ap.W_IE,
            ap.W_LEVEL, ap.W_FREE, ap.W_X, ap.W_KM, ap.W_POWER, ap.W_LIMW, ap.W_PIVOT,
            ap.W_MINV) == (0, 5, 6, 17, 18, 19, 21, 23, 25, 26, 30, 34, 37, 39, 40, 41)
    assert (ap.W_S1, ap.W_S2, ap.W_S3, ap.W_S4) == (7, 10, 13, 16)  # the dv rows


def test_each_table_reads_by_name():
    """The declared layouts serve Python by name: a packed joint table's row is a
    record of the joint's fields, and the scratch's block is n rows after the others."""
    joints = ap.pack_joints(**{name: [float(k), 10.0 + k] for k, name in enumerate(JOINT)})
    row = ap.JOINT_TABLE.sized().view(joints[1])
    assert float(row["ratio"]) == 14.0 and float(row["upper_end_stop_rad"]) == 23.0
    work = ap.WORK.sized(n=3)
    assert isinstance(work, SizedLayout)
    assert work.offset("block") == ap.WORK_SIZE and work.size == ap.WORK_SIZE + 3
