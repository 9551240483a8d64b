"""The live view of the new environment objects: what /scene says of each, what a row
carries of their live state, and that the page draws them (Chromium) without an error.

References: each object's geometry worked out by hand from its fields; the colours the
page's drawing code gives each kind (view.js: the virtual mass's block #a5d6a7, the
friction patch's hatching rgba(255, 183, 77, .45)).
"""

from __future__ import annotations

import io
import textwrap

import numpy as np
import pytest
from PIL import Image

from hapticlab.environment import Button, Detents, Viscous, Wall
from hapticlab.view.frames import row_state
from hapticlab.view.sources import scene_object


def test_scene_objects_by_hand():
    d = scene_object(Detents(position=0.01, spacing=0.004, count=3, peak_force=1.0))
    assert d["kind"] == "detents" and d["side"] == 0.0 and d["count"] == 3
    assert d["lower_m"] == pytest.approx(0.008) and d["upper_m"] == pytest.approx(0.02)
    assert d["spacing_m"] == 0.004 and d["position_m"] == 0.01
    v = scene_object(Viscous(damping=1.0, upper=0.03))
    assert "lower_m" not in v and v["upper_m"] == 0.03 and v["position_m"] is None
    b = scene_object(Button(position=0.02, side=-1.0))
    assert b["side"] == -1.0 and b["bottom_depth_m"] == 0.005
    assert scene_object(Wall(0.025, 1.0)) == {"kind": "wall", "side": 1.0, "position_m": 0.025}


def test_a_rows_object_state_reaches_the_view():
    row = {"environment.0.position_m": 0.0, "environment.0.stiffness_N_per_m": 300.0,
           "environment.0.damping_N_s_per_m": 1.0, "environment.0.mass_offset_m": 0.004}
    state = row_state(row, [0.0])
    assert state["environment"][0]["mass_offset_m"] == 0.004
    assert "mass_offset_m" not in row_state({}, [0.0])["environment"][0]
    # every recorded field reaches the view: a region's live edges, a side that changed
    live = row_state({"environment.0.position_m": 0.001, "environment.0.upper_m": 0.03,
                      "environment.0.spacing_m": 0.004, "environment.1.side": -1.0,
                      "environment.1.position_m": 0.02}, [0.0, 1.0])["environment"]
    assert live[0]["upper_m"] == 0.03 and live[0]["spacing_m"] == 0.004
    assert live[0]["stiffness_N_per_m"] is None  # a field the row has not: null
    assert live[1]["side"] == -1.0 and live[1]["position_m"] == 0.02


SCENE = """\
[device]
preset = "phantom-premium"

[controller]
architecture = "open-loop-impedance"

[environment]
objects = [
  { type = "spring", position = 0.0, stiffness = 20.0, damping = 0.2 },
  { type = "viscous", damping = 1.0, lower = -0.12, upper = -0.09 },
  { type = "friction-patch", lower = -0.06, upper = -0.03, coulomb_force = 0.1 },
  { type = "detents", position = 0.03, spacing = 0.005, count = 4, peak_force = 0.1 },
  { type = "texture", lower = 0.06, upper = 0.08, wavelength = 0.004, amplitude = 0.1 },
  { type = "virtual-mass", position = -0.1, mass = 0.1, coupling_stiffness = 5.0 },
  { type = "button", position = 0.1, side = 1 },
]

[operator]
type = "hand"
stiffness = 500.0
damping = 5.0
motion = { type = "hold", level = 0.0 }

[simulation]
duration = 600.0
period = 0.001
"""


def _pixels_near(image: np.ndarray, rgb, tol=12) -> int:
    return int(np.count_nonzero(np.all(np.abs(image - np.array(rgb)) <= tol, axis=2)))


def test_the_page_draws_every_kind(tmp_path, chromium):
    pytest.importorskip("playwright")
    from view_support import serve_live

    path = tmp_path / "objects.toml"
    path.write_text(textwrap.dedent(SCENE))
    # sleep: a spinning loop would starve the browser; a stall of the loaded machine
    # must not fault the run (sim is stepped by ticks: a late tick changes nothing drawn)
    served = serve_live(path, None, "--wait", "sleep", "--max-missed", "1000000")
    try:
        served.wait_running()
        kinds = [o["kind"] for o in served.scene()["objects"]]
        assert kinds == ["spring", "viscous", "friction-patch", "detents", "texture",
                         "virtual-mass", "button"]
        shot, errors = _scene_shot(chromium, served.url, frames=5)
        assert errors == []
        assert _pixels_near(shot, (165, 214, 167)) > 200  # the mass's 24 px block, at least
        # the friction patch's hatching over the panel's background
        assert _pixels_near(shot, (255, 183, 77), tol=120) > 50
    finally:
        served.interrupt()


def _scene_shot(chromium, url, frames, settle_ms=0):
    """The page at ``url`` connected and past ``frames`` frames (then ``settle_ms`` more):
    its scene panel as an RGB float array, and the page's errors meanwhile."""
    from playwright.sync_api import expect

    page = chromium.new_page(viewport={"width": 1280, "height": 900})
    try:
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url)
        expect(page.locator("#status")).to_have_text("connected", timeout=60e3)
        page.wait_for_function(
            "n => Number(document.querySelector('#frame-count').textContent) > n",
            arg=frames, timeout=60e3)
        if settle_ms:
            page.wait_for_timeout(settle_ms)
        shot = np.asarray(Image.open(io.BytesIO(
            page.locator("#scene").screenshot())).convert("RGB"), float)
    finally:
        page.close()
    return shot, errors


REGION = SCENE.replace('''objects = [
  { type = "spring", position = 0.0, stiffness = 20.0, damping = 0.2 },
  { type = "viscous", damping = 1.0, lower = -0.12, upper = -0.09 },
  { type = "friction-patch", lower = -0.06, upper = -0.03, coulomb_force = 0.1 },
  { type = "detents", position = 0.03, spacing = 0.005, count = 4, peak_force = 0.1 },
  { type = "texture", lower = 0.06, upper = 0.08, wavelength = 0.004, amplitude = 0.1 },
  { type = "virtual-mass", position = -0.1, mass = 0.1, coupling_stiffness = 5.0 },
  { type = "button", position = 0.1, side = 1 },
]''', '''objects = [ { type = "viscous", damping = 1.0, lower = 0.0, upper = 0.01 } ]''')


def test_the_page_draws_a_region_where_the_row_puts_it(tmp_path, chromium):
    """A live change moves the drawing: a recording whose scenario declares a viscous
    region [0, 10 mm] but whose rows say the loop renders it over [5, 30] mm (a live
    change, set_object(lower=0.005, upper=0.03)). The page must shade [5, 30] mm: x maps to
    ``(x - a) / (b - a) w`` over the PHANToM's travel +-150 mm widened by 6% each side
    (a = -0.168, b = 0.168 m; view.js's worldRange)."""
    pytest.importorskip("playwright")
    from view_support import serve_recording

    from hapticlab.runtime.live import live_layout
    from hapticlab.runtime.recording import RecordingWriter
    from hapticlab.scenario import scenario_from_dict

    sc = scenario_from_dict(__import__("tomllib").loads(REGION))
    layout = live_layout(sc.controller())
    assert "environment.0.upper_m" in layout.columns
    n = 200
    rows = np.zeros((n, layout.size))
    k = np.arange(n)
    rows[:, 0] = rows[:, -1] = k
    rows[:, layout.index("time_s")] = k * 1e-3
    # the TCP well left of the region (the page draws the measured position; the sim's
    # true one agrees)
    rows[:, layout.index("measured_position_m")] = rows[:, layout.index("position_m")] = -0.12
    rows[:, layout.index("hand_position_m")] = -0.12
    rows[:, layout.index("environment.0.position_m")] = 0.005  # its lower edge
    rows[:, layout.index("environment.0.upper_m")] = 0.03
    rows[:, layout.index("environment.0.damping_N_s_per_m")] = 1.0
    path = tmp_path / "region.csv"
    meta = {"scenario_toml": REGION, "scenario_dir": str(tmp_path), "device_url": "sim",
            "rate_hz": 1000.0, "period_s": 1e-3, "architecture": "open-loop-impedance"}
    with RecordingWriter(path, layout.columns, meta) as w:
        w.write_rows(rows)
        w.close({})
    served = serve_recording(path)
    try:
        shot, errors = _scene_shot(chromium, served.url, frames=0, settle_ms=500)
    finally:
        served.interrupt()
    assert errors == []
    w = shot.shape[1]

    def px(x):
        return int(round((x + 0.168) / 0.336 * w))

    y = 40  # below the label, above the track: only the region's shade and streamlines
    background = shot[y, px(0.1)]
    shaded = np.any(np.abs(shot[y] - background) > 4, axis=1)
    assert shaded[px(0.007):px(0.028)].all()  # shaded from its live lower edge to 30 mm
    assert not shaded[px(0.032):px(0.09)].any()  # and no further
    assert not shaded[px(-0.05):px(0.003)].any()  # nor from the declared 0
