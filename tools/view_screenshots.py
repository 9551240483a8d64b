"""Make the README's two screenshots of the browser view, from real runs.

    python tools/view_screenshots.py [--out docs/img] [--chromium PATH]

* ``view-live.png``: ``hapticlab run examples/wall_fast_current_filter.toml
  --view`` on the simulated device; a mouse drag on the scene takes the hand
  10 mm beyond the upper wall's surface (+25 mm, 1e6 N/m) and holds it there, so
  the TCP rests on the wall and the force arrow shows what the user feels.
* ``view-recording.png``: ``hapticlab view`` over a 6 s recording of the same
  scenario (its hand's sine carries the TCP into the upper wall), paused and
  scrubbed to the middle of its first contact with the wall.

The live run waits with ``--wait hybrid`` (sleep, then spin the last 200 us, on
the real-time scheduler where allowed): on this project's 2-core machine, a
loop spinning on the normal scheduler shares its core with the browser taking
the picture, and a first attempt so showed 1,504 overruns and a 7.7 ms p99
jitter, with the default missed-deadline policy zeroing the force on each (the
TCP sank 8 mm into the 1e6 N/m wall); with hybrid, 17 overruns and 72 us.
``--wait spin`` gives the default back.

Debian's Chromium (``apt-get install -y chromium``), driven by Playwright; about
30 s. Nothing here is a measurement: the pictures show what the page draws.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "examples" / "wall_fast_current_filter.toml"
CLI = [sys.executable, "-m", "hapticlab.cli"]
URL_LINE = re.compile(r"view: (http://127\.0\.0\.1:\d+/)")
VIEWPORT = {"width": 1440, "height": 960}


def chromium(path: str | None) -> str:
    for candidate in (path, os.environ.get("HAPTICLAB_CHROMIUM"), "/usr/lib/chromium/chromium",
                      shutil.which("chromium")):
        if candidate and Path(candidate).is_file():
            return candidate
    sys.exit("view_screenshots: no Chromium found: apt-get install -y chromium "
             "(or --chromium PATH)")


class Served:
    """A ``hapticlab`` subprocess serving the view; stderr drained by a thread."""

    def __init__(self, *args) -> None:
        self.proc = subprocess.Popen(CLI + [str(a) for a in args], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True)
        self.err: list[str] = []
        threading.Thread(target=lambda: [self.err.append(ln) for ln in
                                         iter(self.proc.stderr.readline, "")],
                         daemon=True).start()
        end = time.monotonic() + 120.0
        while not (m := URL_LINE.search("".join(self.err))):
            if self.proc.poll() is not None or time.monotonic() > end:
                self.close()
                sys.exit("view_screenshots: the view did not start:\n" + "".join(self.err))
            time.sleep(0.05)
        self.url = m.group(1)

    def state(self) -> dict:
        import json
        import urllib.request

        with urllib.request.urlopen(self.url + "state", timeout=30) as r:
            return json.loads(r.read())

    def wait(self, predicate, timeout: float, what: str) -> dict:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            s = self.state()
            if predicate(s):
                return s
            time.sleep(0.05)
        self.close()
        sys.exit(f"view_screenshots: {what} not reached in {timeout} s")

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(30)


def open_page(browser, url: str):
    page = browser.new_page(viewport=VIEWPORT, device_scale_factor=1)
    page.goto(url)
    page.wait_for_function("() => document.querySelector('#status').textContent"
                           " === 'connected'", timeout=60e3)
    return page


def drag_into_wall(page, served: Served, beyond_m: float = 0.010) -> None:
    """Press on the scene, calibrate pixels to metres on two points, drag past the wall."""
    wall = max(o["position_m"] for o in served_scene(served)["objects"] if o["side"] > 0)
    box = page.locator("#scene").bounding_box()
    y = box["y"] + box["height"] / 2
    xa, xb = box["x"] + 0.45 * box["width"], box["x"] + 0.55 * box["width"]
    page.mouse.move(xa, y)
    page.mouse.down()
    ta = served.wait(lambda s: s["hand_target_m"] is not None, 10, "a hand target")
    ta = ta["hand_target_m"]
    page.mouse.move(xb, y, steps=4)
    tb = served.wait(lambda s: s["hand_target_m"] not in (None, ta), 10, "a second target")
    tb = tb["hand_target_m"]
    goal = wall + beyond_m
    # a slow drag, as a hand would push (the scopes show the approach)
    page.mouse.move(xa + (goal - ta) / (tb - ta) * (xb - xa), y, steps=40)
    page.mouse.up()


def served_scene(served: Served) -> dict:
    import json
    import urllib.request

    with urllib.request.urlopen(served.url + "scene", timeout=30) as r:
        return json.loads(r.read())


def read_rows(path: Path) -> dict[str, np.ndarray]:
    lines = [ln for ln in path.read_text().splitlines() if ln and not ln.startswith("#")]
    header = lines[0].split(",")
    data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    return {name: data[:, n] for n, name in enumerate(header)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    parser.add_argument("--chromium", default=None)
    parser.add_argument("--wait", default="hybrid", choices=("spin", "hybrid", "sleep"),
                        help="the live run's wait (default hybrid: see the module docstring)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        record = Path(tmp) / "wall.csv"
        browser = p.chromium.launch(executable_path=chromium(args.chromium), headless=True,
                                    args=["--no-sandbox"])
        try:
            live = Served("run", SCENARIO, "--view", "--port", "0", "--duration", "120",
                          "--wait", args.wait)
            try:
                live.wait(lambda s: s.get("tick") is not None and s["tick"] > 2000, 300,
                          "the run's first 2 s")
                page = open_page(browser, live.url)
                page.wait_for_timeout(2000)
                drag_into_wall(page, live)
                live.wait(lambda s: s["environment_force_N"] is not None
                          and s["environment_force_N"] < -50.0, 30, "the TCP on the wall")
                page.wait_for_timeout(2500)
                page.screenshot(path=str(args.out / "view-live.png"), full_page=True)
                page.close()
            finally:
                live.close()
            # the recording: the scenario's own hand motion, its sine carrying the TCP
            # into the upper wall from about 2 s
            done = subprocess.run(CLI + ["run", str(SCENARIO), "--duration", "6", "--record",
                                         str(record)], capture_output=True, text=True)
            if done.returncode != 0:
                sys.exit("view_screenshots: the recorded run failed:\n" + done.stderr)
            rows = read_rows(record)
            # the middle of the first contact (the wall pushes -x; the law's force, at the
            # measured state, as the page shows it), so the scopes show the
            # approach, the impact and the press
            contact = np.flatnonzero(rows["measured_environment_force_N"] < 0.0)
            if contact.size == 0:
                sys.exit("view_screenshots: the recorded run never touched the wall")
            first = contact[: int(np.argmax(np.diff(contact, append=contact[-1] + 2) > 1)) + 1]
            k = int(first[first.size // 2])
            when = float(rows["time_s"][k])
            rec = Served("view", record, "--port", "0")
            try:
                page = open_page(browser, rec.url)
                page.locator("#pause").click()
                page.eval_on_selector(
                    "#timeline",
                    "(el, v) => { el.value = v; el.dispatchEvent(new Event('input',"
                    " {bubbles: true})); el.dispatchEvent(new Event('change',"
                    " {bubbles: true})); }", repr(when))
                page.wait_for_function(
                    "k => Number(document.querySelector('#readout-tick').dataset.value) === k",
                    arg=int(rows["tick"][k]), timeout=10e3)
                page.wait_for_timeout(1000)
                page.screenshot(path=str(args.out / "view-recording.png"), full_page=True)
            finally:
                rec.close()
        finally:
            browser.close()
    print(f"wrote {args.out / 'view-live.png'} and {args.out / 'view-recording.png'} "
          f"(recording scrubbed to {when:.3f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
