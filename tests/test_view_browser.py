"""The browser view in a real browser: Debian's headless Chromium driven by Playwright.

Each test drives the page as a person would (keys on a slider, a mouse drag on the
scene, a click on the emergency stop, the timeline moved) and checks the effect
where the page cannot fake it: the haptic loop's own rows, read back from
``GET /state`` of the same server and from the run's recording (parsed here with
numpy, not hapticlab's reader). The expected numbers come from outside the view:
the static balance of the hand's spring and the wall's spring (both declared in
the scenario this file writes), the recording's CSV row, the value the slider
shows.

One live run (``hapticlab run --view --port 0``, the command line itself) and one
Chromium serve the first tests (module-scoped fixtures, to stay within about a
minute and a half on a 2-core machine). They do not depend on each other: each
reads the state it starts from (the slider test the old stiffness, the drag test
the wall's stiffness now), and the drag test gives the hand back at its end. The
emergency stop latches for the rest of a run, so its test has a run of its own;
the recording view serves a recording made for it.
"""

from __future__ import annotations

import io
import math
import re
import subprocess
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from playwright.sync_api import expect
from view_support import (
    CLI,
    Served,
    last_row,
    numba_env,
    read_csv_rows,
    scenario_toml,
    serve_live,
    serve_recording,
)

#: the hand's contact stiffness in the scenarios written here (N/m)
HAND_STIFFNESS = 2.0e4
WALL_POSITION_M = 0.02
TARGET = "environment.0.stiffness"
#: how the live runs here wait and meet a late tick. A spinning wait holds one of this
#: project's two cores for the whole run, which starves the browser under test; and a run
#: of 20 late periods (the default --max-missed) is a fault (safety, and right), which on
#: this loaded machine a 40 ms stall of the loop's process made, zeroing the force and
#: taking the TCP away from the springs' balance the drag test predicts. On ``sim`` the
#: physics advances by ticks (the device is stepped with the loop), so a stall changes
#: nothing these tests measure: no run of missed periods faults these runs.
RUN_FLAGS = ("--wait", "sleep", "--max-missed", "1000000")
LOAD_S = 60.0  # bound on a page load / first frame (a loaded machine), never a timing


# -- fixtures ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """One live run on ``sim`` serving the view: the hand holds at 0, a soft wall at +20 mm."""
    folder = tmp_path_factory.mktemp("live")
    scenario = scenario_toml(folder / "scene.toml", wall_position_m=WALL_POSITION_M,
                             hand_stiffness=HAND_STIFFNESS)
    served = serve_live(scenario, folder / "live.csv", *RUN_FLAGS)
    served.record = folder / "live.csv"
    try:
        served.wait_running()
        yield served
    finally:
        code = served.interrupt()
    # the run ends as Ctrl-C ends it (an emergency stop, exit status 130), promptly and
    # without a traceback, whatever the tests did to it
    assert "Traceback" not in served.stderr, served.stderr
    assert code == 130, f"exit status {code}; stderr:\n{served.stderr[-3000:]}"


@pytest.fixture(scope="module")
def browser(chromium):
    """The run's one Chromium (tests/conftest.py)."""
    return chromium


class Watch:
    """What a page reported: console errors, uncaught exceptions, failed and foreign requests."""

    def __init__(self, page, origin_host: str = "127.0.0.1") -> None:
        self.console_errors: list[str] = []
        self.page_errors: list[str] = []
        self.failed: list[str] = []
        self.foreign: list[str] = []
        page.on("console", lambda m: m.type == "error" and self.console_errors.append(m.text))
        page.on("pageerror", lambda e: self.page_errors.append(str(e)))
        page.on("requestfailed", lambda r: self.failed.append(f"{r.url}: {r.failure}"))

        def request(r):
            url = r.url
            if url.startswith(("data:", "blob:", "about:")):
                return
            host = url.split("//", 1)[-1].split("/", 1)[0].rsplit(":", 1)[0]
            if host != origin_host:
                self.foreign.append(url)

        page.on("request", request)

    def assert_clean(self) -> None:
        assert self.console_errors == [], f"console errors: {self.console_errors}"
        assert self.page_errors == [], f"uncaught exceptions: {self.page_errors}"
        assert self.failed == [], f"failed requests: {self.failed}"
        assert self.foreign == [], f"requests to other hosts: {self.foreign}"


def open_page(browser, served: Served):
    """A new tab on the served view, connected and drawing; (page, watch)."""
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    watch = Watch(page)
    page.goto(served.url)
    expect(page.locator("#status")).to_have_text("connected", timeout=LOAD_S * 1e3)
    page.wait_for_function("() => Number(document.querySelector('#frame-count').textContent)"
                           " > 0", timeout=LOAD_S * 1e3)
    return page, watch


@pytest.fixture
def page(browser, live):
    page, watch = open_page(browser, live)
    page.watch = watch
    try:
        yield page
    finally:
        page.close()


def frames_and_clock(page) -> tuple[int, float]:
    """#frame-count and the page's own clock (ms), read in one evaluation."""
    return page.evaluate("() => [Number(document.querySelector('#frame-count').textContent),"
                         " performance.now()]")


def data_value(page, selector: str) -> float:
    text = page.locator(selector).get_attribute("data-value")
    assert text is not None, f"{selector} has no data-value"
    return float(text)


def trace_pixels(page, scope: str) -> dict[str, int]:
    """Per channel of ``#scope-SCOPE``: how many pixels of the scope's canvas are drawn in
    that channel's line colour (read from its legend marker), within a small distance
    for antialiasing. A scope whose canvas was never drawn has none."""
    markers = page.eval_on_selector_all(
        f"#scope-{scope} .u-legend .u-series:not(.band)",
        "rows => rows.slice(1).map(r => [r.querySelector('.u-label').textContent,"
        " getComputedStyle(r.querySelector('.u-marker')).borderTopColor])")
    image = np.asarray(Image.open(io.BytesIO(
        page.locator(f"#scope-{scope} canvas").first.screenshot())).convert("RGB"), float)
    out = {}
    for label, colour in markers:
        rgb = np.array([float(v) for v in re.findall(r"[\d.]+", colour)[:3]])
        out[label] = int(np.sum(np.linalg.norm(image - rgb, axis=2) < 40.0))
    return out


def assert_scopes_drawn(page) -> None:
    for scope in ("position", "force", "current", "duty"):
        pixels = trace_pixels(page, scope)
        # one line may hide another (sensed and rendered force both 0 in free space)
        assert pixels and max(pixels.values()) >= 30, \
            f"#scope-{scope} shows no trace: {pixels} (pixels in each line's colour)"


# -- the tests -----------------------------------------------------------------------
def test_the_page_loads_with_no_console_error_and_nothing_from_elsewhere(page):
    # a second and a half of frames after the first, so late errors (a scope that fails
    # on its first data, a favicon 404) have had their chance
    page.wait_for_timeout(1500)
    page.watch.assert_clean()
    for scope in ("position", "force", "current", "duty"):
        assert page.locator(f"#scope-{scope} .uplot").count() == 1, f"#scope-{scope}"
    for element in ("#scene", "#estop", "#clear-fault", "#health-p999", "#readout-position"):
        assert page.locator(element).count() == 1, element


def test_the_scene_draws_the_frames_it_receives(page):
    """#frame-count counts scene draws of new frames (the server sends 60 a second); the
    page's counters (``window.hapticlabView``) count the frames received. Over 3 s of the
    page's own clock every animation frame that found a new frame drew it: the count
    advanced, and by no more than the frames received (a page draws a frame once).

    How many a second is the machine's, not the page's: on this project's 2-core machine
    the haptic loop spins one core and other work may hold the other, and a starved
    renderer coalesces frames. So the rate is measured by ``bench/bench_view.py`` and
    here only warned of below 30 a second, never failed on (tests never fail on timing).
    """
    n0, t0 = frames_and_clock(page)
    r0 = page.evaluate("() => window.hapticlabView.received")
    page.wait_for_timeout(3000)
    n1, t1 = frames_and_clock(page)
    r1 = page.evaluate("() => window.hapticlabView.received")
    assert t1 - t0 >= 2900.0
    assert n1 > n0, "no frame was drawn in 3 s"
    assert n1 - n0 <= r1 - r0 + 1, (n1 - n0, r1 - r0)
    rate = (n1 - n0) / ((t1 - t0) / 1e3)
    if rate < 30.0:
        warnings.warn(f"the page drew {rate:.1f} frames a second over 3 s (below 30: a "
                      "loaded machine; bench/bench_view.py measures it)", stacklevel=1)
    assert_scopes_drawn(page)  # after 3 s or more of frames every scope has a trace
    page.watch.assert_clean()


def test_a_stiffness_slider_changes_the_stiffness_the_loop_renders(page, live):
    old = live.state()["environment"][0]["stiffness_N_per_m"]
    # the range the page built its slider from (it reads /scene once, on load): read now,
    # since the run's range ends at the stability bound around the scene as it is, which
    # moves when the stiffness does (2.1932e6 N/m at 2e4 N/m, 2.1941e6 at 2.556e4)
    declared = next(t for t in live.scene()["tunables"] if t["target"] == TARGET)
    slider = page.locator(f'input[type="range"].tunable[data-target="{TARGET}"]')
    number = page.locator(f'input[type="number"][data-number-for="{TARGET}"]')
    expect(slider).to_have_count(1)
    # a real interaction: the keyboard on the focused range input, as a person tabbing
    # to it would (each press fires input and change)
    slider.focus()
    for _ in range(20):
        page.keyboard.press("ArrowRight")
        page.wait_for_timeout(30)
    page.wait_for_timeout(300)  # the page's 10 Hz throttle, then the reply
    shown = float(number.input_value())
    assert shown > old * (1 + 1e-6), (old, shown)  # moving right makes the wall stiffer
    # the log scale, from the declared range in /scene and the HTML range input's 0..1000
    # steps: the start's step plus 20, mapped back as 10^(lo + step/1000 (hi - lo)), which
    # the page shows to 4 significant digits
    assert declared["scale"] == "log"
    lo, hi = math.log10(declared["lower"]), math.log10(declared["upper"])
    step = round(1000 * (math.log10(old) - lo) / (hi - lo)) + 20
    expected = 10 ** (lo + step / 1000 * (hi - lo))
    assert math.isclose(shown, float(f"{expected:.4g}"), rel_tol=1e-12), (shown, expected)
    assert page.locator("#message").text_content().strip() == "", \
        page.locator("#message").text_content()

    def reached(state):
        rendered = state["environment"][0]["stiffness_N_per_m"]
        return rendered is not None and math.isclose(rendered, shown, rel_tol=1e-9)

    state = live.wait_state(reached, 10.0, f"environment[0].stiffness_N_per_m = {shown}")
    assert math.isclose(state["params"][TARGET], shown, rel_tol=1e-9)
    assert state["fault"] == 0
    # and the recording the loop's rows go to says the same
    end = time.monotonic() + 10.0
    while time.monotonic() < end:
        recorded = last_row(live.record, "environment.0.stiffness_N_per_m")
        if recorded is not None and math.isclose(recorded, shown, rel_tol=1e-9):
            break
        time.sleep(0.1)
    assert recorded is not None and math.isclose(recorded, shown, rel_tol=1e-9), \
        (recorded, shown)


def test_dragging_the_hand_into_the_wall_moves_the_device_to_the_springs_balance(page, live):
    """Press on #scene, drag to 10 mm beyond the wall's surface, release.

    Where the TCP comes to rest: the hand's contact spring ``k_h`` (this file's
    scenario, 2e4 N/m) pulls it towards the hand at ``x_h``; the wall's spring ``K``
    (its stiffness now, from /state) pushes it back out of the surface at ``x_w``.
    At rest, with the dampers idle and the device's 5 mN of friction negligible
    (0.1 um of the balance), ``k_h (x_h - x) = K (x - x_w)``, so
    ``x = (k_h x_h + K x_w) / (k_h + K)``: half-way for equal springs, about 5 mm
    short of the hand, which also tells it apart from a TCP that ignores the wall.
    """
    scene = live.scene()
    assert scene["hand_draggable"] is True
    wall = scene["objects"][0]
    assert wall["side"] == 1 and wall["position_m"] == WALL_POSITION_M
    start = live.state()
    x0 = start["position_m"]
    assert abs(x0) < 2e-3 and start["hand_target_m"] is None, start

    box = page.locator("#scene").bounding_box()
    y = box["y"] + box["height"] / 2

    def target_after(move, previous):
        move()
        state = live.wait_state(lambda s: s["hand_target_m"] is not None
                                and s["hand_target_m"] != previous, 10.0,
                                "a new hand_target_m")
        return state["hand_target_m"]

    # calibrate the page's pixel-to-metre map with two points (the page may leave
    # margins around the travel), then drag to the chosen target
    px_a, px_b = box["x"] + 0.45 * box["width"], box["x"] + 0.55 * box["width"]
    try:
        t_a = target_after(lambda: (page.mouse.move(px_a, y), page.mouse.down()), None)
        t_b = target_after(lambda: page.mouse.move(px_b, y, steps=4), t_a)
        assert t_b > t_a, "dragging to the right must move the target to +x"
        m_per_px = (t_b - t_a) / (px_b - px_a)
        wanted = WALL_POSITION_M + 0.010
        px = px_a + (wanted - t_a) / m_per_px
        assert box["x"] < px < box["x"] + box["width"], "the target is off the canvas"
        t_c = target_after(lambda: page.mouse.move(px, y, steps=6), t_b)
        page.mouse.up()
        # the map is linear: the target lands within a pixel of the one chosen
        assert abs(t_c - wanted) <= 1.5 * m_per_px, (t_c, wanted, m_per_px)
        page.wait_for_timeout(200)
        held = live.state()["hand_target_m"]
        assert held == t_c, "pointerup must keep the target"

        stiffness = live.state()["environment"][0]["stiffness_N_per_m"]
        rest = (HAND_STIFFNESS * held + stiffness * WALL_POSITION_M) / (HAND_STIFFNESS
                                                                        + stiffness)
        assert rest > WALL_POSITION_M

        # within 0.05 mm: 11 encoder counts (4.5 um each), far beyond the friction's
        # 0.1 um, and well inside the 1.7 mm by which a doubled spring (either) would move
        # the balance. The TCP creeps in (time constant about (b_device + b_h) / (k_h + K)
        # = 0.37 s; it is within 20 um after 2.5 s here): poll until it is there, which a
        # wrong law never reaches
        def at_rest(s):
            return (abs(s["position_m"] - rest) < 5e-5
                    and s["hand_position_m"] is not None
                    and abs(s["hand_position_m"] - held) < 1e-4)

        state = live.wait_state(at_rest, 20.0, f"the TCP at rest at {rest * 1e3:.2f} mm")
        assert state["position_m"] > x0 + 0.02  # it moved, and towards the target
        assert state["fault"] == 0
        # the sensed force, on the TCP (+x): the hand spring's pull k_h (x_h - x) towards
        # +x; the sensor reads it through its 10 rad/s filter, settled by now (0.1 % off
        # when measured); the page shows it with its sign
        spring_N = HAND_STIFFNESS * (held - state["position_m"])
        assert state["force_N"] == pytest.approx(spring_N, rel=0.02)
        assert page.locator("#readout-force").text_content().startswith("+")
        # dragged off the travel's left end (the canvas shows 6 % beyond each stop), the
        # target stays on the lower end stop: exactly it, never beyond
        lower = scene["travel_m"][0]
        page.mouse.move(px_a, y)
        page.mouse.down()
        t_edge = target_after(lambda: page.mouse.move(box["x"] + 1, y, steps=6), held)
        page.mouse.up()
        assert t_edge == lower, (t_edge, lower)
        page.locator("#hand-release").click()
        live.wait_state(lambda s: s["hand_target_m"] is None, 10.0, "the hand given back")
    finally:
        page.mouse.up()
        # give the hand back whatever failed above, so the next test starts from the
        # scenario's motion (the message the release button sends)
        live.control({"type": "hand", "position_m": None})


def test_the_emergency_stop_button_faults_the_loop_with_zero_force(browser, tmp_path):
    """The hand presses into the wall (so the loop commands a force), then #estop.

    From the fault's tick on (as /state's fault list gives it) the recording's duty,
    what the safety stage sent to the device, is exactly 0; before it, it was not.
    """
    scenario = scenario_toml(tmp_path / "press.toml", wall_position_m=WALL_POSITION_M,
                             motion='{ type = "hold", level = 0.03 }')
    record = tmp_path / "estop.csv"
    served = serve_live(scenario, record, *RUN_FLAGS)
    page = None
    try:
        served.wait_state(lambda s: s.get("tick") is not None and s["tick"] > 1500
                          and abs(s["environment_force_N"] or 0.0) > 1.0, 300.0,
                          "the TCP pressing into the wall")
        page, watch = open_page(browser, served)
        page.locator("#estop").click()
        # the row's fault code comes with the tick; the fault list from the consumer's
        # next pass (60 Hz): wait for both
        state = served.wait_state(lambda s: s["fault"] != 0 and s["faults"], 10.0,
                                  "a fault, listed")
        assert state["estop"] is True
        assert "emergency stop" in (state["fault_cause"] or "").lower(), state["fault_cause"]
        stops = [f for f in state["faults"] if "emergency stop" in f["cause"].lower()]
        assert len(stops) == 1, state["faults"]
        fault_tick = stops[0]["tick"]
        served.wait_state(lambda s: s["tick"] > fault_tick + 300, 10.0, "300 ticks more")
        expect(page.locator("#health-fault")).to_contain_text("emergency stop")
        watch.assert_clean()
    finally:
        if page is not None:
            page.close()
        served.interrupt()
    rows = read_csv_rows(record)
    k = np.flatnonzero(rows["tick"] == fault_tick)
    assert k.size == 1
    k = int(k[0])
    assert rows["tick"].size > k + 300
    # duty_commanded: what the safety stage sent to the device
    duty = rows["duty_commanded"]
    assert np.all(duty[k:] == 0.0), duty[k:][duty[k:] != 0.0][:5]
    assert np.all(rows["fault"][k:] != 0.0)
    assert np.any(duty[k - 100:k] != 0.0), "the loop commanded nothing before the stop"


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """3 s of a live run (no view): the hand holds 10 mm beyond the wall, the TCP follows
    it into the wall at about 0.8 s and settles there."""
    folder = tmp_path_factory.mktemp("recording")
    scenario = scenario_toml(folder / "press.toml", wall_position_m=WALL_POSITION_M,
                             motion='{ type = "hold", level = 0.03 }')
    record = folder / "press.csv"
    done = subprocess.run(CLI + ["run", str(scenario), "--duration", "3", "--record",
                                 str(record), "--json", *RUN_FLAGS], capture_output=True,
                          text=True, timeout=600, env=numba_env())
    assert done.returncode == 0, done.stderr
    return record


def test_the_recording_view_scrubs_to_a_time_and_shows_that_ticks_values(browser, recording):
    rows = read_csv_rows(recording)
    # a tick in contact, not on a round time: 1.7 s and a few ticks
    k = int(np.flatnonzero(rows["time_s"] >= 1.7)[0]) + 3
    # the page shows what the law saw: the measured readings (measured_*), the law's force
    # at the measured state and the duty sent; position_m and environment_force_N in the
    # row are the sim's true state
    law = rows["measured_environment_force_N"]
    assert law[k] != 0.0, "the chosen tick is not in contact"
    served = serve_recording(recording)
    page = None
    try:
        page, watch = open_page(browser, served)
        assert page.locator("input.tunable").count() == 0  # no sliders on a recording
        page.locator("#pause").click()
        page.eval_on_selector(
            "#timeline",
            "(el, v) => { el.value = v; el.dispatchEvent(new Event('input', {bubbles: true}));"
            " el.dispatchEvent(new Event('change', {bubbles: true})); }",
            repr(float(rows["time_s"][k])))
        page.wait_for_function(
            "k => Number(document.querySelector('#readout-tick').dataset.value) === k",
            arg=int(rows["tick"][k]), timeout=10e3)
        page.wait_for_timeout(300)  # paused: the readouts stay on that tick
        assert data_value(page, "#readout-tick") == rows["tick"][k]
        assert data_value(page, "#readout-time") == rows["time_s"][k]
        # the same doubles: the CSV's %.17g and the page's data-value both read back exactly
        assert data_value(page, "#readout-position") == rows["measured_position_m"][k]
        assert data_value(page, "#readout-force") == rows["measured_force_N"][k]
        # asked of the device: the law's force under the safety envelope (below 1 on the
        # start ramp, or after a cleared fault, runtime/safety.py's item 7), and the law's
        # own force beside it where they differ
        asked = law[k] * rows["force_scale"][k]
        assert data_value(page, "#readout-force-asked") == asked
        if asked != law[k]:
            assert data_value(page, "#readout-force-law") == law[k]
        assert data_value(page, "#readout-duty") == rows["duty_commanded"][k]
        # paused after a seek, one frame and a history came: every scope shows its trace
        assert_scopes_drawn(page)
        state = served.state()
        assert state["mode"] == "recording" and state["tick"] == rows["tick"][k]
        assert state["position_m"] == rows["measured_position_m"][k]
        watch.assert_clean()
    finally:
        if page is not None:
            page.close()
        served.close()
