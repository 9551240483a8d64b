"""``hapticlab presets [NAME]``: the 1-DoF listing as before, the n-joint presets after it,
one preset by name; and the five-bar's home posture. In process (main()), fast."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from hapticlab.cli.app import main
from hapticlab.device.presets import ARTICULATED_PRESETS, PRESETS, get_preset

#: `hapticlab presets` as it printed before the n-joint presets joined it (commit 9bfaba2)
ONE_DOF_LISTING = (Path(__file__).parent / "golden" / "presets_one_dof.txt").read_text()


def presets(capsys, *args) -> tuple[int, str, str]:
    code = main(["presets", *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_listing_keeps_the_one_dof_blocks_first_and_adds_the_n_joint_ones(capsys):
    code, out, _ = presets(capsys)
    assert code == 0
    assert out.startswith(ONE_DOF_LISTING)  # the 1-DoF blocks byte for byte, then the rest
    blocks = out.split("\n\n")
    names = [b.split(":", 1)[0] for b in blocks if b.strip()]
    assert names == [*PRESETS, *ARTICULATED_PRESETS]
    phantom = blocks[names.index("phantom-premium-1.5")]
    assert "    3 joints, task axes x, y, z, mechanism PhantomPremium15" in phantom
    # the published capstan reductions (mahilab/Phantom PhantomModel.hpp, Eta), by joint
    assert [line.split()[2:5] for line in phantom.splitlines()
            if line.split()[:1] == ["reduction"]] == [["13.3", "11.2", "11.2"]]
    haply = blocks[names.index("haply-2diy")]
    assert "    2 joints, task axes x, y, mechanism FiveBar" in haply
    assert "lower_limit = none" in haply  # no end stops: said, not shown as a number
    # the links, assumed (haply_2diy_links: a 6.8 g bar, a 3 g bearing, a 5 g hub; 8.7 g)
    links = {line.split()[0]: float(line.split()[2]) for line in haply.splitlines()
             if line.split()[:1] in (["proximal.mass_kg"], ["distal.mass_kg"])}
    assert links == pytest.approx({"proximal.mass_kg": 0.0148, "distal.mass_kg": 0.0087},
                                  rel=1e-12)


def test_phantom_task_mass_at_home_is_the_closed_form(capsys):
    """At q = 0 Cavusoglu et al.'s M is diagonal and J = diag(l1, l1, l2), so the task mass
    is diag(M11 / l1^2, M22 / l1^2, M33 / l2^2), the rotors J_r n_r^2 added to M."""
    ma, mc, l1, l2, l3 = 0.0202, 0.0249, 0.215, 0.170, 0.0325
    iayy, iazz, icyy, iczz = 0.001843e-4, 0.4864e-4, 0.959e-4, 0.0051e-4
    ibeyy, ibezz, idfyy, idfzz, ibase = 10.06e-4, 0.591e-4, 0.629e-4, 6.246e-4, 11.87e-4
    a0 = (4 * iayy + 4 * iazz + 8 * ibase + 4 * ibeyy + 4 * ibezz + 4 * icyy + 4 * iczz
          + 4 * idfyy + 4 * idfzz + 4 * l1**2 * ma + l2**2 * ma + l1**2 * mc + 4 * l3**2 * mc) / 8
    a2 = (4 * ibeyy - 4 * ibezz + 4 * icyy - 4 * iczz + l1**2 * (4 * ma + mc)) / 8
    a3 = (4 * iayy - 4 * iazz + 4 * idfyy - 4 * idfzz - l2**2 * ma - 4 * l3**2 * mc) / 8
    m11 = a0 + a2 + a3 + 1.03e-6 * 13.3**2
    m22 = 11.09e-4 + 0.959e-4 + l1**2 * ma + l1**2 * mc / 4 + 1.03e-6 * 11.2**2
    m33 = 0.4864e-4 + 7.11e-4 + l2**2 * ma / 4 + l3**2 * mc + 1.03e-6 * 11.2**2
    expected = sorted([m11 / l1**2, m22 / l1**2, m33 / l2**2])
    code, out, _ = presets(capsys, "phantom-premium-1.5", "--json")
    assert code == 0
    described = json.loads(out)["preset"]
    assert described["home_q"] == [0.0, 0.0, 0.0] and described["warnings"] == []
    np.testing.assert_allclose(described["derived_at_home"]["task_mass_eigenvalues_kg"],
                               expected, rtol=1e-12)


def test_one_preset_by_name(capsys):
    _, listing, _ = presets(capsys)
    blocks = listing.split("\n\n")
    for name in ("kth-ballscrew", "haply-2diy"):
        code, out, _ = presets(capsys, name)
        assert code == 0
        assert out == blocks[[*PRESETS, *ARTICULATED_PRESETS].index(name)] + "\n\n"


def test_json_lists_the_n_joint_presets_beside_the_one_dof_ones(capsys):
    code, out, _ = presets(capsys, "--json")
    assert code == 0
    listed = json.loads(out)
    assert [p["name"] for p in listed["presets"]] == list(PRESETS)
    assert "dof" not in listed["presets"][0]  # the 1-DoF entries as they were
    art = {p["name"]: p for p in listed["articulated_presets"]}
    assert (art["phantom-premium-1.5"]["dof"], art["phantom-premium-1.5"]["task_axes"]) == (
        3, ["x", "y", "z"])
    assert (art["haply-2diy"]["dof"], art["haply-2diy"]["task_axes"]) == (2, ["x", "y"])


def test_an_unknown_preset_is_one_line_and_status_2(capsys):
    code, out, err = presets(capsys, "no-such-device")
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "device.preset" in err and "'no-such-device'" in err
    assert "haply-2diy" in err and "kth-ballscrew" in err


@pytest.mark.parametrize("version", ["v3.1", "v2"])
def test_five_bar_home_is_elbow_out_and_regular(version):
    """home_q = (3 pi/4, pi/4): the elbows at (-(d/2 + l/sqrt 2), l/sqrt 2) and its mirror,
    the TCP above the base's middle at y = l/sqrt 2 + sqrt(L^2 - (d/2 + l/sqrt 2)^2);
    elbow-out (each elbow outside the TCP) and J regular (q = 0 is not regular for v2:
    its elbows coincide there)."""
    from hapticlab.device.preset_haply import haply_2diy

    device = haply_2diy(version)
    mech = device.mechanism
    l, L, d = mech.proximal_length_m, mech.distal_length_m, mech.base_separation_m
    home = np.array(mech.home_q)
    half = d / 2 + l / math.sqrt(2)
    np.testing.assert_allclose(mech.forward_kinematics(home),
                               [0.0, l / math.sqrt(2) + math.sqrt(L**2 - half**2)], atol=1e-15)
    elbow_x = -d / 2 + l * math.cos(home[0]), d / 2 + l * math.cos(home[1])
    assert elbow_x[0] < 0.0 < elbow_x[1]
    assert np.linalg.cond(mech.jacobian(home)) < 2.0
    assert device.describe()["warnings"] == []
    assert device.describe()["home_q"] == home.tolist()
    assert get_preset("haply-2diy").describe()["home_q"] == home.tolist()


def test_a_home_the_geometry_cannot_reach_is_a_warning_not_a_number():
    """Motors 0.2 m apart: at home the elbows are 2 (0.1 + 0.07/sqrt 2) = 0.30 m apart, more
    than the distal links' 2 L = 0.18 m reach: no figure, a warning that says why."""
    device = get_preset("haply-2diy").with_overrides({"base_separation_m": 0.2})
    described = device.describe()
    assert described["derived_at_home"] == {"task_mass_eigenvalues_kg": None,
                                            "encoder_resolution_m": None}
    assert len(described["warnings"]) == 1 and "apart" in described["warnings"][0]
