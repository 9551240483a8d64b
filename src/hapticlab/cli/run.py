"""``hapticlab run SCENARIO.toml``: the live haptic loop against a device
(:class:`hapticlab.runtime.live.LiveRun`), with its status line, its summary and, with
``--view``, the live view."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import HapticlabError
from .common import (
    add_command,
    add_output,
    check_outputs,
    finite,
    one_dof_scenario,
    print_json,
    print_warnings,
    refuse_unused,
)


def add_parser(sub) -> None:
    """Add ``run`` to the ``hapticlab`` sub-commands."""
    p = add_command(sub, "run", "run a scenario live: the haptic loop against a device")
    p.add_argument("scenario", type=Path, help="scenario TOML file")
    p.add_argument("--device", default="sim", metavar="LINK",
                   help="the device to drive: sim (default, the scenario's device simulated "
                        "in real time), udp://HOST:PORT or serial:PATH")
    p.add_argument("--key-file", type=Path, default=None,
                   help="udp:// only: the device server's key file (default: the one "
                        "device-server writes for that port, docs/protocol-udp.md)")
    p.add_argument("--duration", type=finite, help="s (default: the scenario's duration)")
    p.add_argument("--rate", type=finite, help="haptic loop rate, Hz (default: 1/period of "
                                               "the scenario, 1000 Hz for the thesis)")
    p.add_argument("--record", type=Path, help="stream every tick to this CSV recording")
    p.add_argument("--watchdog", type=finite, help="s without fresh data before a fault "
                                                    "(default 0.005)")
    p.add_argument("--force-limit", type=finite, help="largest stall force commanded, N")
    p.add_argument("--current-limit", type=finite, help="fault beyond this current, A")
    p.add_argument("--velocity-limit", type=finite, help="fault beyond this speed, m/s")
    p.add_argument("--ramp-time", type=finite, help="force ramp-up on start, s (default 0.2)")
    p.add_argument("--missed-deadline", choices=("zero", "hold", "ramp-down"),
                   help="deprecated: every value now acts as hold (a late tick is computed "
                        "with the time that passed); see --max-missed")
    p.add_argument("--max-missed", type=finite, help="fault after this many consecutive missed "
                                                  "periods (default 20)")
    p.add_argument("--limit-cycle-time", type=finite,
                   help="fault when the duty keeps reaching its limit with the handle "
                        "bouncing (3 Hz or faster) for this long, s (default 0.5; 0 = off)")
    p.add_argument("--wait", choices=("spin", "hybrid", "sleep"), default=None,
                   help="how the loop waits for a tick: spin (the default; holds a core), "
                        "hybrid (sleeps, then spins the last 200 us; real-time scheduler "
                        "where allowed; the default with --view) or sleep")
    p.add_argument("--allow-unstable", action="store_true",
                   help="start a scenario beyond the stability bound (refused without it; "
                        "the summary's warnings then say it ran beyond the bound)")
    p.add_argument("--view", action="store_true",
                   help="serve the live view (scene, scopes, controls) on a web page")
    from .view import add_view_arguments, frame_rate

    add_view_arguments(p)
    p.add_argument("--frame-rate", type=frame_rate, default=60.0,
                   help="with --view: frames a second sent to the page (default 60)")
    p.add_argument("--status", action="store_true",
                   help="print the status line even when stderr is not a terminal")
    add_output(p, "print one JSON summary object at the end")
    p.set_defaults(func=command)


def status_line(run, snap) -> str:
    health = run.health()
    jitter = health["jitter_us"]
    p999 = "-" if jitter["p999"] is None else f"{jitter['p999']:.0f}"
    fault = "" if not snap["fault"] else "  FAULT"
    # what the summary will warn of, said while it happens (issue 18)
    less = []
    if health["overrun_share"] is not None and health["overrun_share"] > 0.001:
        less.append(f"overruns {health['overrun_share']:.2%}")
    if health["scaled_share"] is not None and health["scaled_share"] > 0.01:
        less.append(f"scaled {health['scaled_share']:.1%}")
    ticks, stale = health.get("ticks"), health.get("stale_ticks", 0)
    if ticks and stale > 0.01 * ticks:  # the law not stepped: a command held on old readings
        less.append(f"stale {stale / ticks:.1%}")
    warn = f"  LESS FORCE ({', '.join(less)}: try --wait hybrid)" if less else ""
    saturated = health.get("saturated_share")
    if saturated is not None and saturated > 0.01:  # not the machine's: the scene's
        warn += f"  DRIVE AT LIMIT {saturated:.1%}"
    return (f"t {snap['time_s']:8.3f} s  x {snap['measured_position_m'] * 1e3:8.3f} mm  "
            f"F {snap['measured_force_N']:8.2f} N  jitter p99.9 {p999} us  overruns "
            f"{health['overruns']}  faults {len(health['faults'])}{fault}{warn}")


def command(args: argparse.Namespace) -> int:
    from ..runtime.live import LiveRun
    from ..runtime.safety import SafetyLimits

    check_outputs({"--record": (args.record, ".csv")})
    scenario = one_dof_scenario(args.scenario, "run")
    fields = {"watchdog": args.watchdog, "force_limit": args.force_limit,
              "force_ramp_time": args.ramp_time, "velocity_limit": args.velocity_limit,
              "current_limit": args.current_limit, "missed_deadline": args.missed_deadline,
              "max_missed": args.max_missed, "limit_cycle_time": args.limit_cycle_time}
    safety = SafetyLimits(**{k: v for k, v in fields.items() if v is not None})
    if safety.deprecation():
        print(f"hapticlab: {safety.deprecation()}", file=sys.stderr)
    duration = scenario.simulation.duration if args.duration is None else args.duration
    status = (sys.stderr.isatty() or args.status) and not args.quiet
    last = [0.0]

    def on_frame(snap) -> None:  # the consumer thread, 60 Hz: print a few times a second
        import time

        now = time.monotonic()
        if now - last[0] >= 0.25:
            last[0] = now
            print("\r" + status_line(run, snap), end="", file=sys.stderr, flush=True)

    # with a browser on the same machine, a spinning loop shares its core with the page's
    # renderers: on 2 cores two tabs took its p99.9 jitter from 20-71 us to 4-7 ms, while
    # the hybrid wait under the FIFO scheduler kept its own 1-1.8 ms (bench/bench_view.py)
    wait = args.wait or ("hybrid" if args.view else "spin")
    refuse_unused([(args.status and args.quiet, "--status and --quiet contradict each "
                     "other: give one")])
    run = LiveRun(scenario, device=args.device, rate_hz=args.rate, duration=duration,
                  record=args.record, safety=safety, wait=wait, key_file=args.key_file,
                  on_frame=on_frame if status else None, allow_unstable=args.allow_unstable)
    if not args.view and (args.port != 8050 or args.host != "127.0.0.1"
                          or args.frame_rate != 60.0):
        raise HapticlabError("--port, --host and --frame-rate set the live view: add --view")
    view = None
    if args.view:
        from .view import serve_live

        # bound before the loop starts: a port in use leaves the device untouched
        view = serve_live(run, args.host, args.port, args.frame_rate)
    try:
        try:
            run.start()
        except KeyboardInterrupt:
            print("hapticlab: interrupted before the run started; the device was not driven",
                  file=sys.stderr)
            return 130
        run.install_signal_handlers()
        summary = run.wait()
    finally:
        if view is not None:
            view.stop()
    if status:
        print(file=sys.stderr)
    if args.json:
        print_json(summary)
    else:
        jitter = summary["jitter_us"]
        print(f"{'ticks':>14}: {summary['ticks']} at {summary['rate_hz']:g} Hz on "
              f"{summary['device']} ({summary['architecture']})")
        print(f"{'jitter':>14}: " + ", ".join(
            f"{k} {'-' if v is None else f'{v:g}'} us" for k, v in jitter.items()))
        print(f"{'overruns':>14}: {summary['overruns']}")
        load, work = summary["cpu_load"], summary["work_share"]
        print(f"{'cpu load':>14}: {'-' if load is None else f'{load:.1%}'} of a core, "
              f"{'-' if work is None else f'{work:.1%}'} of it in ticks' work "
              f"({summary['scheduler']}, core {summary['cpu']}, wait {summary['wait']})")
        print(f"{'faults':>14}: " + ("none" if not summary["faults"] else "; ".join(
            f"{f['cause']} at {f['time_s']:.4f} s" for f in summary["faults"])))
        print(f"{'record':>14}: {summary['record'] or '-'}")
        print_warnings(summary["warnings"])
    if summary["interrupted_by"] == "SIGINT":
        return 130
    return 1 if summary["faults"] else 0


