"""Benchmark: the live loop's jitter with two browser tabs of the view open, against none.

One configuration, ``LiveRun`` with ``device="sim"`` on
examples/wall_fast_current_filter.toml at 1 kHz with the default wait (spin,
on the normal scheduler), run ``--seconds`` (default 30 s) at a time, back to
back in this one process, three ways:

- ``no view``: the run alone. This process's main thread only polls, every
  1/60 s, whether the run has ended (no snapshot, no JSON: the view's
  :class:`hapticlab.view.sources.LiveSource` is the consumer in the other two);
- ``view, no tab``: the same, and a :class:`hapticlab.view.server.ViewServer`
  on 127.0.0.1, port 0, serving a ``LiveSource`` of the run (bound before the
  run starts, as ``hapticlab run --view`` does); its broadcast task drains the
  row ring and makes a frame at 60 Hz whether or not a page listens;
- ``view, 2 tabs``: the same, and one headless Chromium (Debian's
  ``/usr/lib/chromium/chromium`` through Playwright, ``--no-sandbox``) with two
  pages on the page, each in its own browser context (two windows of one
  browser, both visible), launched and connected before the run starts and
  open until it has ended, each drawing the frames it receives.

The order is ``no view``, ``view, no tab``, ``view, 2 tabs``, then ``no view``
and ``view, 2 tabs`` again (``--repeats`` pairs in all, default 2): the
interleaving shows the shared machine's drift between runs of one kind.

Figures per run: the run summary's period jitter ``|t_k - t_(k-1) - T|``
(p50, p99, p99.9, max, in us: upper edges of 1 us bins, max exact), overruns
(a tick later than 1.5 T after the previous one), ticks and ``cpu_load`` (the
share of wall time in ticks' work); and, over the run's wall time less its last
0.2 s, from /proc (10 ms resolution), CPU time over wall time of: the loop's
process (``loop``: it spins, so about a whole core); this main process, every
thread (``main``: the run's consumer thread, the view server's thread, the
polling main thread); the view server's thread alone (``server``); the
Chromium processes (``browser``, summed over its processes, every core, and
by process type: the browser's main process, renderers, the GPU process that
composites in software here, utilities) and
Playwright's driver (``driver``, the node process that only relays, idle
between calls). Per tab: frames per second drawn, the increase of the page's
``#frame-count`` over that window (a tab whose count did not advance is a
warning: it was not receiving frames), and from the page's own counters
(``window.hapticlabView``) the frames received per second and the mean time
spent drawing one (ms); and the server's frames sent and skipped (a page whose
previous frame had not been sent yet skips one).

Summary: for each pair, p99.9 with tabs over p99.9 without, and the spread of
the ``no view`` runs among themselves (their largest p99.9 over their
smallest): a ratio inside that spread is not a measurable worsening. It is a
benchmark: nothing is asserted.

Run: ``python bench/bench_view.py`` (``--seconds S``; ``--quick``: 5 s each;
``--repeats N``: N >= 2 pairs; ``--json``: one JSON object on stdout, progress
on stderr). Two departures from the configuration, for finding out what costs
the loop its jitter, each applied to every run: ``--wait hybrid`` (the loop
sleeps, then spins the last 200 us, under SCHED_FIFO where granted, so that
no ordinary process preempts it) and ``--browser-cpu N`` (Playwright's driver
and every Chromium process pinned to core N; the loop has the last core).
``bench/bench_rt.py`` measures the loop's other configurations.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_rt import (  # noqa: E402 - bench/ is not a package
    ROOT,
    SCENARIO,
    cpu_seconds,
    fmt,
    foreign_realtime,
    from_summary,
    log,
    rt_budget,
    steal_s,
)

from hapticlab.analysis.estimate import jsonable  # noqa: E402
from hapticlab.runtime.live import LiveRun  # noqa: E402
from hapticlab.scenario import load_scenario  # noqa: E402

CHROMIUM = "/usr/lib/chromium/chromium"
TABS = 2
POLL_S = 1.0 / 60.0
CONNECT_TIMEOUT_MS = 60_000
# the contract's #frame-count, and the page's own diagnosis counters where it has them
COUNTERS_JS = """() => {
  const s = window.hapticlabView || {};
  return [Number(document.getElementById('frame-count').textContent),
          s.received ?? null, s.drawMs ?? null];
}"""


def children() -> dict[int, list[int]]:
    """Every process's children, by parent pid, from /proc."""
    tree: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        tree.setdefault(ppid, []).append(int(stat.parent.name))
    return tree


def descendants(pid: int, tree: dict[int, list[int]] | None = None) -> list[int]:
    tree, out, todo = tree if tree is not None else children(), [], [pid]
    while todo:
        for child in tree.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def process_type(pid: int) -> str:
    """A Chromium process's ``--type=`` (renderer, gpu-process, utility, zygote...);
    ``browser`` for the main one, ``other`` for any that is not Chromium's."""
    try:
        # Chromium rewrites its command line as one string (its process title)
        args = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").split()
    except OSError:
        return "gone"
    if not args or b"chrom" not in args[0]:
        return "other"
    for arg in args:
        if arg.startswith(b"--type="):
            return arg[7:].decode(errors="replace")
    return "browser"


def tree_cpu(pids: list[int]) -> dict[int, float]:
    """CPU seconds (utime + stime) of each pid still alive."""
    found = {}
    for pid in pids:
        cpu = cpu_seconds(f"/proc/{pid}/stat")
        if cpu is not None:
            found[pid] = cpu
    return found


class Tabs:
    """One headless Chromium with ``TABS`` pages on ``url`` (a browser context each), each
    connected; with ``cpu``, Playwright's driver and every Chromium process are pinned to
    that core."""

    def __init__(self, url: str, cpu: int | None = None) -> None:
        from playwright.sync_api import sync_playwright

        mine = os.sched_getaffinity(0)
        if cpu is not None:
            # the driver inherits this thread's affinity, and Chromium (the driver's child)
            # the driver's
            os.sched_setaffinity(0, {cpu})
        try:
            self._pw = sync_playwright().start()
        finally:
            os.sched_setaffinity(0, mine)
        try:
            self.browser = self._pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                                    args=["--no-sandbox"])
            self.errors: list[str] = []
            self.pages = []
            for n in range(TABS):
                # a context each (as two windows): in one context, on this loaded 2-core
                # machine, the page opened first drew 2-9 frames a second, the other 40-55
                page = self.browser.new_context().new_page()
                page.on("console", lambda m, n=n: m.type == "error" and self.errors.append(
                    f"tab {n}: console error: {m.text}"))
                page.on("pageerror", lambda e, n=n: self.errors.append(f"tab {n}: {e}"))
                page.goto(url)
                page.wait_for_function(
                    "document.getElementById('status').textContent === 'connected'",
                    timeout=CONNECT_TIMEOUT_MS)
                self.pages.append(page)
        except BaseException:
            self.close()
            raise

    def counters(self) -> list[list]:
        """Per tab: frames drawn (#frame-count), frames received and ms spent drawing
        (``window.hapticlabView``; None where the page does not count them)."""
        return [p.evaluate(COUNTERS_JS) for p in self.pages]

    def close(self) -> None:
        try:
            if getattr(self, "browser", None) is not None:
                self.browser.close()
        finally:
            self._pw.stop()


class Probe:
    """The CPU clocks and counters read at the start and the end of a run's window."""

    def __init__(self, run: LiveRun, server, tabs: Tabs | None) -> None:
        self.run, self.server, self.tabs = run, server, tabs
        thread = server._thread if server is not None else None
        self.server_stat = (f"/proc/self/task/{thread.native_id}/stat"
                            if thread is not None else None)

    def read(self) -> dict:
        tree = children()
        # Playwright's driver is this process's child beside the loop; Chromium its child
        driver = [p for p in tree.get(os.getpid(), []) if p != self.run._proc.pid]
        browser = [q for p in driver for q in descendants(p, tree)]
        loop_pid = self.run._proc.pid
        out = {"wall": time.perf_counter(), "loop": cpu_seconds(f"/proc/{loop_pid}/stat"),
               "main": cpu_seconds("/proc/self/stat")}
        if self.server_stat is not None:
            out["server"] = cpu_seconds(self.server_stat)
            out["frames_sent"] = self.server.frames_sent
            out["frames_skipped"] = self.server.frames_skipped
        if self.tabs is not None:
            out["browser"] = tree_cpu(browser)
            out["browser_types"] = {pid: process_type(pid) for pid in out["browser"]}
            out["driver"] = tree_cpu(driver)
            out["tab_counters"] = self.tabs.counters()
        return out


def share(a: dict, b: dict, key: str, wall: float) -> float | None:
    if a.get(key) is None or b.get(key) is None:
        return None
    return (b[key] - a[key]) / wall


def tree_share(a: dict, b: dict, key: str, wall: float) -> tuple[float | None, int]:
    """CPU over wall of a process tree; processes born in the window count from zero; the
    second value counts processes that ended in it (their time is missing)."""
    if key not in a:
        return None, 0
    ended = sum(1 for pid in a[key] if pid not in b[key])
    used = sum(cpu - a[key].get(pid, 0.0) for pid, cpu in b[key].items())
    return used / wall, ended


def one_run(seconds: float, view: bool, tabs: bool, wait: str = "spin",
            browser_cpu: int | None = None) -> dict:
    """One run of the configuration (module docstring), ``view`` and ``tabs`` as asked."""
    from hapticlab.view.server import ViewServer
    from hapticlab.view.sources import LiveSource

    run = LiveRun(load_scenario(SCENARIO), device="sim", rate_hz=1000.0, duration=seconds,
                  wait=wait)
    server = browser = None
    warnings: list[str] = []
    try:
        if view:
            server = ViewServer(LiveSource(run), host="127.0.0.1", port=0)
            server.start()
        if tabs:
            browser = Tabs(server.url, browser_cpu)
        run.start()
        probe = Probe(run, server, browser)
        first = probe.read()
        own = {os.getpid(), run._proc.pid, *descendants(os.getpid())}
        rivals = foreign_realtime(own)
        last = None
        looked = time.perf_counter()
        while run.summary is None:
            now = time.perf_counter()
            if last is None and now - first["wall"] >= seconds - 0.2:
                last = probe.read()
            if now - looked >= 1.0:
                rivals |= foreign_realtime(own)
                looked = now
            time.sleep(POLL_S)
        if browser is not None:
            warnings += browser.errors
    finally:
        run.stop()
        summary = run.wait(60.0)
        if browser is not None:
            browser.close()
        if server is not None:
            server.stop()
    fig = from_summary(summary, None, rivals)
    fig["warnings"] = warnings + fig["warnings"]
    if last is None:
        fig["warnings"].append("the run ended before its window closed: no CPU figures")
        return fig
    wall = last["wall"] - first["wall"]
    fig.update(window_s=wall, core=share(first, last, "loop", wall),
               main=share(first, last, "main", wall), server=share(first, last, "server", wall))
    if view:
        fig["frames_sent"] = last["frames_sent"] - first["frames_sent"]
        fig["frames_skipped"] = last["frames_skipped"] - first["frames_skipped"]
    if tabs:
        fig["browser"], gone = tree_share(first, last, "browser", wall)
        fig["driver"], gone_driver = tree_share(first, last, "driver", wall)
        by_type: dict[str, float] = {}
        for pid, cpu in last["browser"].items():
            kind = last["browser_types"][pid]
            by_type[kind] = by_type.get(kind, 0.0) + (cpu - first["browser"].get(pid, 0.0)) / wall
        fig["browser_by_type"] = dict(sorted(by_type.items(), key=lambda kv: -kv[1]))
        if gone or gone_driver:
            fig["warnings"].append(f"{gone + gone_driver} browser or driver processes ended "
                                   "during the run: their CPU time is missing")
        fig["tab_fps"], fig["tab_received_fps"], fig["tab_draw_ms"] = [], [], []
        for a, b in zip(first["tab_counters"], last["tab_counters"], strict=True):
            drawn = b[0] - a[0]
            fig["tab_fps"].append(drawn / wall)
            fig["tab_received_fps"].append(None if None in (a[1], b[1])
                                           else (b[1] - a[1]) / wall)
            fig["tab_draw_ms"].append(None if None in (a[2], b[2]) or drawn <= 0
                                      else (b[2] - a[2]) / drawn)
        for n, fps in enumerate(fig["tab_fps"]):
            if fps <= 0.0:
                fig["warnings"].append(f"tab {n}: #frame-count did not advance: it received "
                                       "no frames, so this run does not measure open tabs")
    return fig


KINDS = {"no view": (False, False), "view, no tab": (True, False),
         "view, 2 tabs": (True, True)}


def plan(repeats: int) -> list[str]:
    order = ["no view", "view, no tab", "view, 2 tabs"]
    for _ in range(repeats - 1):
        order += ["no view", "view, 2 tabs"]
    return order


def compare(runs: list[dict]) -> dict:
    """p99.9 with tabs over without, per pair in order, and the no-view runs' own spread."""
    bare = [r["jitter_us"]["p999"] for r in runs if r["kind"] == "no view"]
    tabs = [r["jitter_us"]["p999"] for r in runs if r["kind"] == "view, 2 tabs"]
    pairs = [t / b if t is not None and b else None for b, t in zip(bare, tabs, strict=False)]
    valid_bare = [b for b in bare if b]
    valid_tabs = [t for t in tabs if t is not None]
    spread = max(valid_bare) / min(valid_bare) if valid_bare else None
    median_ratio = (statistics.median(valid_tabs) / statistics.median(valid_bare)
                    if valid_bare and valid_tabs else None)
    return {"p999_no_view_us": bare, "p999_tabs_us": tabs, "pair_ratios": pairs,
            "median_ratio": median_ratio, "no_view_spread": spread,
            # every tabs run worse than every no-view run: a worsening beyond the drift
            "every_tabs_run_worse": (min(valid_tabs) > max(valid_bare)
                                     if valid_bare and valid_tabs else None)}


def table(runs: list[dict]) -> str:
    head = (f"{'run':<18} {'p50':>5} {'p99':>5} {'p99.9':>6} {'max':>7} {'overruns':>8} "
            f"{'ticks':>6} {'cpu_load':>8} {'loop':>5} {'main':>5} {'server':>6} "
            f"{'browser':>7} {'driver':>6} {'fps per tab':>12} {'skipped':>7}")
    lines = [head, "-" * len(head)]
    for n, r in enumerate(runs, 1):
        j = r["jitter_us"]
        fps = "/".join(f"{f:.1f}" for f in r["tab_fps"]) if "tab_fps" in r else "-"
        lines.append(
            f"{f'{n}. ' + r['kind']:<18} {fmt(j['p50'], '5.0f')} {fmt(j['p99'], '5.0f')} "
            f"{fmt(j['p999'], '6.0f')} {fmt(j['max'], '7.0f')} {r['overruns']:>8d} "
            f"{r['ticks']:>6d} {fmt(r['work'], '8.3f')} {fmt(r.get('core'), '5.2f')} "
            f"{fmt(r.get('main'), '5.3f')} {fmt(r.get('server'), '6.3f')} "
            f"{fmt(r.get('browser'), '7.3f')} {fmt(r.get('driver'), '6.3f')} {fps:>12} "
            f"{fmt(r.get('frames_skipped'), '7d')}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="length of each run, s")
    parser.add_argument("--quick", action="store_true", help="5 s each: a smoke run")
    parser.add_argument("--repeats", type=int, default=2,
                        help="pairs of no-view and two-tab runs (at least 2)")
    parser.add_argument("--wait", choices=("spin", "hybrid"), default="spin",
                        help="the loop's wait in every run (default spin, the default)")
    parser.add_argument("--browser-cpu", type=int, default=None,
                        help="pin the browser (and Playwright's driver) to this core "
                             "(default: not pinned)")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args()
    seconds = 5.0 if args.quick else args.seconds
    if not 2.0 <= seconds <= 3600.0:
        parser.error(f"--seconds = {seconds!r} is not allowed: must be from 2 to 3600 s")
    if not 2 <= args.repeats <= 20:
        parser.error(f"--repeats = {args.repeats!r} is not allowed: must be from 2 to 20 "
                     "(one pair cannot show the machine's drift)")
    allowed = sorted(os.sched_getaffinity(0))
    if args.browser_cpu is not None and args.browser_cpu not in allowed:
        parser.error(f"--browser-cpu = {args.browser_cpu!r} is not allowed: must be one of "
                     f"this process's cores {allowed}")
    if not Path(CHROMIUM).is_file():
        raise SystemExit(f"bench_view: no Chromium at {CHROMIUM}: install Debian's package "
                         "(apt-get install -y chromium), never `playwright install`")

    load_before, steal_before = os.getloadavg(), steal_s()
    runs = []
    for n, kind in enumerate(plan(args.repeats), 1):
        log(f"bench_view: {n}. {kind}, {seconds:g} s ...")
        gc.collect()
        fig = one_run(seconds, *KINDS[kind], wait=args.wait, browser_cpu=args.browser_cpu)
        runs.append({"kind": kind, **fig})
    load_after = os.getloadavg()
    steal = [round(b - a, 2) for a, b in zip(steal_before, steal_s(), strict=True)]

    warnings = [f"{n}. {r['kind']}: {w}" for n, r in enumerate(runs, 1) for w in r["warnings"]]
    cores = os.cpu_count()
    if max(load_before[0], load_after[0]) > cores:
        warnings.append(f"the machine was loaded beyond its {cores} cores (1-minute load "
                        f"average {load_before[0]:.2f} before, {load_after[0]:.2f} after): "
                        "the figures include other processes' interference")
    result = {"seconds": seconds, "scenario": str(SCENARIO.relative_to(ROOT)),
              "rate_hz": 1000.0, "wait": args.wait, "tabs": TABS, "browser": CHROMIUM,
              "browser_cpu": args.browser_cpu,
              "cpu_count": cores, "rt_throttling": rt_budget(),
              "loadavg_before": load_before, "loadavg_after": load_after,
              "steal_s_per_cpu": steal, "runs": runs, "comparison": compare(runs),
              "warnings": warnings}
    if args.json:
        print(json.dumps(jsonable(result), indent=2))
        return
    print(report(result))


def report(result: dict) -> str:
    """The text output: the table, each tabs run's details, the comparison, the machine."""
    runs, cpu = result["runs"], result["browser_cpu"]
    pinned = "not pinned" if cpu is None else f"pinned to core {cpu}"
    schedulers = sorted({str(r.get("scheduler")) for r in runs})
    out = [f"bench_view: {result['seconds']:g} s each, {result['scenario']}, sim 1 kHz "
           f"{result['wait']} ({', '.join(schedulers)}); jitter |t_k - t_(k-1) - T| in us; "
           "cpu_load: tick work / wall time; loop, main, server, browser, driver: CPU time / "
           f"wall time (1.0 = one core); browser: one Chromium, {result['tabs']} tabs, "
           f"{pinned}", table(runs)]
    for n, r in enumerate(runs, 1):
        if "tab_fps" in r:
            got = "/".join(fmt(f, ".1f") for f in r["tab_received_fps"])
            ms = "/".join(fmt(f, ".1f") for f in r["tab_draw_ms"])
            kinds = ", ".join(f"{k} {v:.3f}" for k, v in r["browser_by_type"].items())
            out.append(f"  {n}. {r['kind']}: per tab, frames received per second {got}, "
                       f"ms per frame drawn {ms}; server frames sent {r['frames_sent']}, "
                       f"skipped {r['frames_skipped']}; browser by process type: {kinds}")
    c = result["comparison"]
    pairs = ", ".join(fmt(p, ".2f") for p in c["pair_ratios"])
    out.append(f"p99.9 with 2 tabs / without, per pair: {pairs}; medians' ratio "
               f"{fmt(c['median_ratio'], '.2f')}; the no-view runs' own spread (largest "
               f"p99.9 / smallest) {fmt(c['no_view_spread'], '.2f')}; every tabs run worse "
               f"than every no-view run: {c['every_tabs_run_worse']}")
    before, after = (tuple(round(x, 2) for x in result[k])
                     for k in ("loadavg_before", "loadavg_after"))
    out.append(f"machine: os.cpu_count() = {result['cpu_count']}; {result['rt_throttling']}; "
               f"load average (1, 5, 15 min) before {before}, after {after}; hypervisor "
               f"steal per core over the run {result['steal_s_per_cpu']} s")
    out += [f"warning: {w}" for w in result["warnings"]]
    return "\n".join(out)


if __name__ == "__main__":
    main()
