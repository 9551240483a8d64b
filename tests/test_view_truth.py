"""The page tells the truth: what a person reads in Chromium against figures from elsewhere.

* A saturated drive: the page says the drive is at the PWM's limit and shows the force
  the motor applied, the stall force ``(k_t/P) U/R`` worked out here from the thesis's
  listing (tests/test_view_drive.py), not the 22 kN the law asks; after an emergency
  stop it shows the zero force asked and why "clear fault" cannot act.
* A recording opens on its data: every time scope spans its first to its last row (read
  here from the CSV with numpy), and the scene change it recorded is marked.
* Sliders end at a stability bound when the run gives one (contract C4's
  ``bound_upper``/``bound_lower``/``bound_method``) and at the declared range when not.

Servers run in this process (:class:`hapticlab.view.server.ViewServer` over a real
LiveRun on ``sim`` and a real recording), so that the two tests that need a run share
one; the page is Debian's Chromium. Nothing is timed: every wait polls a condition.
"""

from __future__ import annotations

import json
import math
import time

import pytest
from playwright.sync_api import expect
from test_view_drive import FORCE_PER_CURRENT, SCENARIO, STALL_FORCE_N
from view_support import read_csv_rows

from hapticlab.runtime.live import LiveRun
from hapticlab.runtime.safety import SafetyLimits
from hapticlab.scenario import load_scenario
from hapticlab.view.server import ViewServer
from hapticlab.view.sources import LiveSource, RecordingSource

LOAD_MS = 60e3  # a bound on a page load on a loaded machine, never a timing
#: a late tick (a loaded machine) carries on, computed with the ticks that passed; a run of
#: 20 late periods (the default --max-missed) is a fault, which on this project's loaded
#: 2-core machine a 40 ms stall of the loop's process made, zeroing the force these tests
#: predict. On sim the physics advances by ticks (the device is stepped with the loop), so a
#: stall changes nothing measured here: no run of missed periods faults these runs
HOLD = SafetyLimits(max_missed=1_000_000)


@pytest.fixture(scope="module")
def browser(chromium):
    """The run's one Chromium (tests/conftest.py)."""
    return chromium


def open_page(browser, url):
    page = browser.new_page(viewport={"width": 1280, "height": 1000})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("console", lambda m: m.type == "error" and errors.append(m.text))
    page.errors = errors
    page.goto(url)
    expect(page.locator("#status")).to_have_text("connected", timeout=LOAD_MS)
    return page


def data_value(page, selector):
    text = page.locator(selector).get_attribute("data-value")
    return None if text in (None, "") else float(text)


@pytest.fixture(scope="module")
def saturated(tmp_path_factory):
    """A run whose hand presses the TCP into a 1e6 N/m wall the motor cannot hold; its
    recording; the stiffness is changed once (a scene event), then the run is stopped."""
    folder = tmp_path_factory.mktemp("saturated")
    scenario = folder / "press.toml"
    scenario.write_text(SCENARIO)
    record = folder / "press.csv"
    run = LiveRun(load_scenario(scenario), device="sim", duration=30.0, wait="sleep", safety=HOLD,
                  record=record)
    server = ViewServer(LiveSource(run), port=0)
    server.start()
    run.start()
    try:
        yield run, server, record
    finally:
        run.emergency_stop()
        run.stop()
        run.wait(30.0)
        server.stop()


def test_a_saturated_drive_shows_its_limit_and_what_it_applied_then_a_stop_shows_zero(
        browser, saturated):
    run, server, _ = saturated
    page = open_page(browser, server.url)
    try:
        # at rest against the wall (the hand's spring balances the stall force): the
        # applied force is -(k_t/P) U/R, pushing the hand back (-x, on the TCP). The applied
        # force is at the stall force as soon as the TCP all but stops in the wall, while it
        # still creeps to where the hand's spring balances it: the listing's device is
        # overdamped there, its slow pole at -8.4/s (397 kg of screw inertia reflected,
        # 15 kN*s/m of motor damping, the hand's 1e5 N/m), and the sensed force lags that
        # creep (a run here: 1.5% above the stall force at t = 1.04 s, when the applied force
        # was within 0.1% of it). So wait, too, for the run's own clock (the sim's time,
        # which advances by ticks: no wall-clock timing) to pass 3 s: the TCP met the wall
        # before 0.6 s, so more than 20 of the slow pole's 0.12 s time constants later
        page.wait_for_function(
            "s => Math.abs(Number(document.querySelector('#readout-force-applied')"
            ".dataset.value) + s) < 0.002 * s && Number(document.querySelector("
            "'#readout-time').dataset.value) > 3.0", arg=STALL_FORCE_N, timeout=LOAD_MS)
        expect(page.locator("#readout-drive")).to_have_attribute("data-limits", "pwm",
                                                                 timeout=LOAD_MS)
        assert "AT LIMIT" in page.locator("#readout-drive").text_content()
        assert "PWM" in page.locator("#readout-drive").text_content()
        assert "the force applied is less than the force asked" in \
            page.locator("#readout-drive").get_attribute("title")
        # the most it can make at rest, written beside it: 273 N from the listing
        assert f"\u00b1{STALL_FORCE_N:.0f} N" in page.locator("#readout-force-max").text_content()
        # the law asks for 22 kN: shown as asked, not as what the device does
        assert data_value(page, "#readout-force-asked") < -10 * STALL_FORCE_N
        # one convention: the sensed hand force on the TCP balances the applied one
        assert data_value(page, "#readout-force") == pytest.approx(STALL_FORCE_N, rel=0.01)
        assert "+" in page.locator("#readout-force").text_content()
        convention = page.locator("#force-convention").text_content()
        assert "on the TCP" in convention and "+x" in convention
        # "clear fault" says why it is grey
        assert page.locator("#clear-fault").is_disabled()
        expect(page.locator("#clear-why")).to_have_text("no fault to clear")
        assert page.locator("#clear-fault").get_attribute("title") == "no fault to clear"

        # a change from the view: a scene event, marked on the scopes with what changed
        status, reply = post_control(server.url, {"type": "set", "value": 5.0e5,
                                                  "target": "environment.0.stiffness"})
        assert status == 200, reply
        marks = json.loads(urlopen(server.url + "state"))["markers"]
        assert [m["label"] for m in marks if m["kind"] == "scene"] == \
            ["environment.0.stiffness = 500000"]
        time.sleep(0.7)
        page.locator("#estop").click()
        expect(page.locator("#readout-force-asked")).to_have_text("0 N (fault)",
                                                                  timeout=LOAD_MS)
        assert data_value(page, "#readout-force-asked") == 0.0
        # the law's own figure is still there, said not to be sent
        law = page.locator("#readout-force-law").text_content()
        assert "not sent" in law and data_value(page, "#readout-force-law") < -1000.0
        why = page.locator("#clear-why").text_content()
        assert "emergency stop" in why and "cannot be cleared" in why
        assert page.locator("#clear-fault").get_attribute("title") == why
        assert page.locator("#readout-drive").text_content() == "zero: fault"
        page.wait_for_function("() => Math.abs(Number(document.querySelector("
                               "'#readout-force-applied').dataset.value)) < 1.0",
                               timeout=LOAD_MS)
        assert page.errors == []
    finally:
        page.close()


def test_a_recording_opens_on_all_of_its_data_with_its_scene_change_marked(browser,
                                                                          saturated):
    run, server, record = saturated
    if not any(m["kind"] == "scene" for m in json.loads(urlopen(server.url + "state"))["markers"]):
        run.set_object(0, stiffness=5.0e5)  # the test above did not get as far as its change
    run.stop()
    run.wait(30.0)
    rows = read_csv_rows(record)
    events = [json.loads(line.split(":", 1)[1]) for line in record.read_text().splitlines()
              if line.startswith("# event:")]
    scene_times = [e["time_s"] for e in events if e["kind"] == "scene"]
    assert len(scene_times) == 1
    server = ViewServer(RecordingSource(record), port=0)
    server.start()
    page = None
    try:
        page = open_page(browser, server.url)
        page.wait_for_function("() => Object.keys(window.hapticlabView.scopeRanges()).length"
                               " === 4 && window.hapticlabView.scopeRanges().position[1] > 0",
                               timeout=LOAD_MS)
        ranges = page.evaluate("() => window.hapticlabView.scopeRanges()")
        first, last = float(rows["time_s"][0]), float(rows["time_s"][-1])
        for scope, (lo, hi) in ranges.items():
            assert (lo, hi) == (pytest.approx(first, abs=1e-9), pytest.approx(last, abs=1e-9)),\
                scope
        state = json.loads(urlopen(server.url + "state"))
        marks = [m for m in state["markers"] if m["kind"] == "scene"]
        assert [m["time_s"] for m in marks] == scene_times
        # the motor's force in the recording: (k_t/P) times the recorded true current
        # (current_A; measured_current_A is the filtered reading, which lags it)
        k = len(rows["time_s"]) // 3
        page.locator("#pause").click()
        page.eval_on_selector(
            "#timeline", "(el, v) => { el.value = v; el.dispatchEvent(new Event('change',"
            " {bubbles: true})); }", repr(float(rows["time_s"][k])))
        page.wait_for_function(
            "k => Number(document.querySelector('#readout-tick').dataset.value) === k",
            arg=int(rows["tick"][k]), timeout=LOAD_MS)
        assert data_value(page, "#readout-force-applied") == pytest.approx(
            FORCE_PER_CURRENT * rows["current_A"][k], rel=1e-12)
        assert page.errors == []
    finally:
        if page is not None:
            page.close()
        server.stop()


def post_control(url: str, message: dict) -> tuple[int, dict]:
    import urllib.error
    import urllib.request

    request = urllib.request.Request(url + "control", data=json.dumps(message).encode(),
                                     method="POST")
    try:
        with urllib.request.urlopen(request, timeout=30) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read())


def urlopen(url: str) -> str:
    import urllib.request

    with urllib.request.urlopen(url, timeout=30) as r:
        return r.read().decode()


def test_a_slider_ends_at_the_stability_bound_and_shows_it(browser, tmp_path):
    """A run (never started: the page's sliders come from /scene) whose tunables carry
    contract C4's keys: a bound, set here, on the wall's stiffness and the controller's
    omega1, and none (null) on the wall's damping.

    The run's own guard already ends the stiffness slider at its bound (2.19e6 N/m for this
    scene, linearised poles); the bound set here lies inside that range, so that the page
    must cut the range it is given at ``bound_upper``, not only show ``upper``."""
    scenario = tmp_path / "press.toml"
    scenario.write_text(SCENARIO)
    run = LiveRun(load_scenario(scenario), device="sim", duration=1.0, wait="sleep", safety=HOLD)
    bound, method = 1.6e6, "exact sampled-loop bound"
    plain = run.tunables

    def tunables():
        out = []
        for t in plain():
            t = dict(t)
            if t["target"] == "environment.0.stiffness":
                t.update(bound_upper=bound, bound_lower=None, bound_method=method)
            elif t["target"] == "controller.omega1":  # a lower bound only
                t.update(bound_upper=None, bound_lower=50.0, bound_method="linearised poles")
            out.append(t)
        return out

    run.tunables = tunables
    declared = {t["target"]: t for t in plain()}
    assert declared["environment.0.stiffness"]["upper"] > bound  # the bound cuts the range
    server = ViewServer(LiveSource(run), port=0)
    server.start()
    page = None
    try:
        page = open_page(browser, server.url)
        stiff = 'input[type="range"].tunable[data-target="environment.0.stiffness"]'
        expect(page.locator(stiff)).to_have_count(1, timeout=LOAD_MS)
        number = page.locator('input[data-number-for="environment.0.stiffness"]')
        assert float(number.get_attribute("max")) == bound
        # the slider's far end is the bound: End on the focused range shows it exactly
        page.locator(stiff).focus()
        page.keyboard.press("End")
        assert float(number.input_value()) == bound
        mark = page.locator('.bound-mark[data-bound-for="environment.0.stiffness"]')
        assert mark.count() == 1 and method in mark.get_attribute("title")
        text = page.locator('.bound[data-bound-for="environment.0.stiffness"]').text_content()
        assert "1.60e+6" in text and method in text
        # a lower bound: the slider's near end, its mark before the slider
        omega = page.locator('input[type="range"].tunable[data-target="controller.omega1"]')
        omega.focus()
        page.keyboard.press("Home")
        num_w = page.locator('input[data-number-for="controller.omega1"]')
        assert float(num_w.input_value()) == 50.0 and float(num_w.get_attribute("min")) == 50.0
        marks = page.locator('.bound-mark[data-bound-for="controller.omega1"]')
        assert marks.count() == 1 and "linearised poles" in marks.get_attribute("title")
        assert page.evaluate("() => { const m = document.querySelector('.bound-mark"
                             "[data-bound-for=\"controller.omega1\"]'); return "
                             "m.nextElementSibling.dataset.target; }") == "controller.omega1"
        # the damping has no bound (bound_upper and bound_lower null): its declared range
        damping = declared["environment.0.damping"]
        num_d = page.locator('input[data-number-for="environment.0.damping"]')
        assert float(num_d.get_attribute("max")) == damping["upper"]
        assert page.locator('.bound-mark[data-bound-for="environment.0.damping"]').count() == 0
        page.locator('input[type="range"].tunable[data-target="environment.0.damping"]').focus()
        page.keyboard.press("End")
        assert math.isclose(float(num_d.input_value()), damping["upper"], rel_tol=1e-12)
        assert page.errors == []
    finally:
        if page is not None:
            page.close()
        server.stop()
