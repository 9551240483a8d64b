"""The fused kinematics kernel (``MechanismKernels.kinematics``: ``f(q)``, ``J(q)``,
``g(q)`` in one call, :func:`hapticlab.mechanism.base.kinematics_kernel`) against the
three kernels it fuses, to the bit: the PHANToM's own (its sines and cosines shared, the
formulas and their order the same), and the composed fallback of a mechanism without one
(the five-bar). The three kernels are the ones tested against their oracles
(tests/test_phantom_model.py: the Jacobian against finite differences, ``g`` against the
potential's gradient; tests/test_five_bar.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hapticlab.mechanism.base import kinematics_kernel
from hapticlab.mechanism.five_bar import FiveBar, haply_2diy_links
from hapticlab.mechanism.phantom import PhantomPremium15


def five_bar():
    """The Haply 2DIY's links (tests/test_five_bar.py's), gravity along -y so that ``g``
    is not zero."""
    prox, dist, handle = haply_2diy_links()
    return FiveBar(proximal_length_m=0.07, distal_length_m=0.09, base_separation_m=0.038,
                   proximal=prox, distal=dist, tcp_mass_kg=handle, gravity_x_m_per_s2=0.0,
                   gravity_y_m_per_s2=-9.81)


@pytest.mark.parametrize("make", [PhantomPremium15, five_bar])
def test_the_fused_kinematics_are_the_three_kernels_to_the_bit(make):
    mech = make()
    k, p = mech.kernels, mech.parameters()
    n, task = mech.dof, mech.task_dim
    fused = kinematics_kernel(mech)
    home = np.zeros(n) if mech.home_q is None else np.array(mech.home_q, dtype=float)
    rng = np.random.default_rng(20)
    for q in home + rng.uniform(-0.3, 0.3, (50, n)):
        x, J, g = np.zeros(task), np.zeros((task, n)), np.zeros(n)
        k.forward_kinematics(p, q, x)
        k.jacobian(p, q, J)
        k.gravity_torque(p, q, g)
        x2, J2, g2 = np.full(task, np.nan), np.full((task, n), np.nan), np.full(n, np.nan)
        fused(p, q, x2, J2, g2)
        np.testing.assert_array_equal(x2, x)
        np.testing.assert_array_equal(J2, J)
        np.testing.assert_array_equal(g2, g)


def test_the_phantom_has_its_own_fused_kinematics():
    mech = PhantomPremium15()
    assert kinematics_kernel(mech) is mech.kernels.kinematics is not None
