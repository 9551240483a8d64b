"""The delta's packed parameters are a declared layout (hapticlab.layout), read here by
name, and its compiled kernels allocate nothing.

* Each field holds what its name and the module's docstring say, computed here from the
  mechanism's own fields (Codourey's lumping: ``I_theta = I_a + m_a r_a^2 + sigma m_f a^2``,
  ``m_a r_a + sigma m_f a``, ``m_x = m_p + 3 (1 - sigma) m_f``); the geometry as given.
  The kernels read the same offsets by name (tests/test_delta_dynamics.py checks them
  against MuJoCo).
* Allocation: numba's own counter of its runtime's allocations (NRT's statistics, the
  counter numba's tests read) stands still over calls of every kernel, the fused
  ``dynamics`` the engine calls four times a sub-step included.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba.core.runtime import _nrt_python, rtsys

from hapticlab.mechanism import delta
from hapticlab.mechanism.delta import FalconDelta
from hapticlab.mechanism.five_bar import PlanarLink


def test_delta_parameters_by_name():
    arm = PlanarLink(mass_kg=0.031, center_of_mass_m=0.019, inertia_kg_m2=3.7e-5)
    # every figure distinct, so that two fields swapped would show
    geometry = dict(a_m=0.061, b_m=0.103, c_m=0.013, d_m=0.012, e_m=0.011, f_m=-0.024,
                    r_m=0.038, s_m=-0.026)
    angles = (1.7, -0.3, -2.4)
    m_f, share, m_p = 0.017, 0.41, 0.093
    gravity = (0.7, -9.7, 1.9)
    fd = FalconDelta(**geometry, leg_angles_rad=angles, arm=arm, forearm_mass_kg=m_f,
                     forearm_knee_share=share, platform_mass_kg=m_p,
                     gravity_x_m_per_s2=gravity[0], gravity_y_m_per_s2=gravity[1],
                     gravity_z_m_per_s2=gravity[2])
    packed = fd.parameters()
    assert not packed.flags.writeable
    view = delta.PARAMETERS.sized().view(np.ascontiguousarray(packed))
    for name, value in geometry.items():
        assert view[name] == value, name
    assert tuple(view["leg_angles_rad"]) == angles
    a = geometry["a_m"]
    want = {"arm_inertia_kg_m2": arm.inertia_kg_m2 + arm.mass_kg * arm.center_of_mass_m**2
            + share * m_f * a**2,
            "arm_moment_kg_m": arm.mass_kg * arm.center_of_mass_m + share * m_f * a,
            "translating_mass_kg": m_p + 3.0 * (1.0 - share) * m_f}
    for name, value in want.items():
        assert view[name] == pytest.approx(value, rel=1e-15), name
    for axis, value in zip("xyz", gravity, strict=True):
        assert view[f"gravity_{axis}_m_per_s2"] == value
    # the order the kernels were written against before the layout (the same integers)
    assert delta.PARAMETERS.sized().columns == (
        "a_m", "b_m", "c_m", "d_m", "e_m", "f_m", "r_m", "s_m", "leg_angles_rad.0",
        "leg_angles_rad.1", "leg_angles_rad.2", "arm_inertia_kg_m2", "arm_moment_kg_m",
        "translating_mass_kg", "gravity_x_m_per_s2", "gravity_y_m_per_s2",
        "gravity_z_m_per_s2")


def test_the_kernels_allocate_nothing():
    fd = FalconDelta()
    k, p = fd.kernels, fd.parameters()
    q, qd = np.array([0.5, 0.2, -0.1]), np.array([1.0, -2.0, 0.7])
    x, J, M, c, g = np.empty(3), np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty(3)
    calls = (lambda: k.forward_kinematics(p, q, x), lambda: k.jacobian(p, q, J),
             lambda: k.mass_matrix(p, q, M), lambda: k.bias_torque(p, q, qd, c),
             lambda: k.gravity_torque(p, q, g), lambda: k.dynamics(p, q, qd, M, c, g))
    for call in calls:  # compiled (or read from the cache) before counting
        call()
    was_on = _nrt_python.memsys_stats_enabled()
    _nrt_python.memsys_enable_stats()
    try:
        for call in calls:
            before = rtsys.get_allocation_stats().alloc
            for _ in range(10):
                call()
            assert rtsys.get_allocation_stats().alloc == before
    finally:
        if not was_on:
            _nrt_python.memsys_disable_stats()
    assert np.all(np.isfinite(M)) and M[0, 0] > 0.0  # it ran, on a posture that closes
