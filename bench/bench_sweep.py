"""The sweep layer against the batch engine called directly, on the same runs.

The runs: the thesis device (kth-ballscrew), the PI current loop, one wall swept over
stiffness (log, 1e3 to 1e6 N/m) and damping (0 to 50 N*s/m), a constant 50 N push, 2 s
at 1 kHz with 10 plant sub-steps; ``--runs N`` of them (default 100,000, a multiple of
100 by the damping axis's 100 values).

* ``sweep``: ``run_sweep`` as a user calls it, everything in (enumerating the runs,
  building each run's controller, the batches, the metrics, the table).
* ``batch``: ``simulate_batch`` on the same runs in chunks of the same size, its
  controllers built beforehand outside the timing (the engine alone: the strictest
  baseline).
* ``dask``: the same sweep on a ``LocalCluster`` of 2 worker processes (``--workers 2``),
  the cluster's start included and apart.
* peak memory (``ru_maxrss``) of a whole process running the sweep to a Parquet file, at
  the run count and a tenth of it;
* ``compare's figures``: a twentieth of the runs with compare's figures (whole runs kept
  in sub-batches, :mod:`hapticlab.sweep.metrics`) against the positions' metrics on the
  same runs.

Run: ``python bench/bench_sweep.py [--runs N] [--no-dask]``.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHUNK = 1000


def sweep_data(runs: int) -> dict:
    damping = 100 if runs >= 100 else 1
    return {
        "metrics": ["zwidth_stable", "max_penetration_m", "saturated_fraction"],
        "axes": {"environment.objects[0].stiffness": {"from": 1e3, "to": 1e6,
                                                      "count": max(runs // damping, 1),
                                                      "scale": "log"},
                 "environment.objects[0].damping": {"from": 0.0, "to": 50.0,
                                                    "count": damping}},
        "device": {"preset": "kth-ballscrew"},
        "controller": {"architecture": "current-loop-impedance"},
        "environment": {"objects": [{"type": "wall", "position": 0.0, "side": 1,
                                     "stiffness": 1e4, "damping": 0.0}]},
        "operator": {"type": "force", "force": {"type": "hold", "level": 50.0}},
        "simulation": {"duration": 2.0},
    }


#: compare's figures, from whole runs (hapticlab.sweep.metrics): the slower route
WHOLE_RUN_METRICS = ["stable", "max_penetration_m", "saturated_fraction",
                     "rendered_stiffness_N_per_m", "max(hand_force_N)"]


def spec_for(runs: int, metrics: list[str] | None = None):
    from hapticlab.sweep import sweep_from_dict

    data = sweep_data(runs)
    if metrics is not None:
        data["metrics"] = metrics
    return sweep_from_dict(data)


def time_whole_runs(runs: int) -> tuple[float, float, int]:
    """The same runs with compare's figures (whole runs kept, compare's functions on each)
    and with the positions' metrics: ``(whole s, positions s, runs)``."""
    from hapticlab.sweep import run_sweep

    whole, fast = spec_for(runs, WHOLE_RUN_METRICS), spec_for(runs)
    run_sweep(spec_for(100, WHOLE_RUN_METRICS))  # load the logs' kernel first
    t0 = time.perf_counter()
    run_sweep(whole, chunk_size=CHUNK)
    w = time.perf_counter() - t0
    t0 = time.perf_counter()
    run_sweep(fast, chunk_size=CHUNK)
    return w, time.perf_counter() - t0, whole.n_runs


def time_batch(spec) -> tuple[float, float]:
    """simulate_batch alone on the sweep's runs, chunk by chunk: ``(wall s, CPU s)``."""
    from hapticlab.engine.batch import simulate_batch
    from hapticlab.environment import Environment, Wall
    from hapticlab.scenario import scenario_from_dict
    from hapticlab.sweep.build import with_environment

    base = scenario_from_dict(spec.base)
    template = base.controller()
    points = list(spec.points())
    engine = cpu = 0.0
    for start in range(0, len(points), CHUNK):
        ctrls = []
        for k, b in points[start:start + CHUNK]:
            # the controller with the run's wall put in (0.8 ms a run to build from
            # scratch: tests/test_sweep_speed.py shows the two agree)
            env = Environment((Wall(0.0, 1.0, k, b),))
            ctrls.append(with_environment(template, env, env.table(template.period)))
        t0, c0 = time.perf_counter(), time.process_time()
        simulate_batch(ctrls, base.operator, base.simulation)
        engine += time.perf_counter() - t0
        cpu += time.process_time() - c0
    return engine, cpu


def child(runs: int, out: str) -> None:
    """One whole process: the sweep to a Parquet file; prints seconds and peak RSS."""
    from hapticlab.sweep import run_sweep

    spec = spec_for(runs)
    t0 = time.perf_counter()
    run_sweep(spec, chunk_size=CHUNK, out=out)
    seconds = time.perf_counter() - t0
    print(json.dumps({"runs": spec.n_runs, "seconds": seconds,
                      "max_rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))


def whole_process(runs: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "sweep.parquet")
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, __file__, "--child", str(runs), out],
                              capture_output=True, text=True, check=True)
        result = json.loads(proc.stdout.strip().splitlines()[-1])
        result["process_s"] = time.perf_counter() - t0
        return result


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=100_000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--no-dask", action="store_true")
    parser.add_argument("--child", nargs=2, metavar=("RUNS", "OUT"))
    args = parser.parse_args()
    if args.child:
        child(int(args.child[0]), args.child[1])
        return
    from hapticlab.sweep import run_sweep

    spec = spec_for(args.runs)
    n = spec.n_runs
    run_sweep(spec_for(200), chunk_size=100)  # compile (or load) every kernel first
    sweep_t, batch_t, sweep_c, batch_c = [], [], [], []
    for _ in range(args.rounds):  # interleaved: the machine's load falls on both
        t0, c0 = time.perf_counter(), time.process_time()
        run_sweep(spec, chunk_size=CHUNK)
        sweep_t.append(time.perf_counter() - t0)
        sweep_c.append(time.process_time() - c0)
        wall, cpu = time_batch(spec)
        batch_t.append(wall)
        batch_c.append(cpu)
    s, b = float(np.median(sweep_t)), float(np.median(batch_t))
    per_round = np.array(sweep_t) / np.array(batch_t)
    cpu_ratio = float(np.median(sweep_c)) / float(np.median(batch_c))
    print(f"{n} runs of 2 s, chunks of {CHUNK}, median of {args.rounds} interleaved rounds")
    print(f"  batch engine alone: {b:8.2f} s  {n / b:9.0f} runs/s")
    print(f"  sweep (run_sweep):  {s:8.2f} s  {n / s:9.0f} runs/s")
    print(f"  sweep / batch:      {s / b:8.3f}  (overhead {100 * (s / b - 1):.1f} %; per round "
          f"{per_round.min():.3f} to {per_round.max():.3f})")
    # CPU time (every thread) suffers less from other processes on a shared machine; it
    # understates the wall overhead on an idle one, as the sweep's Python is serial
    print(f"  CPU sweep / batch:  {cpu_ratio:8.3f}")
    print(f"  rounds: sweep {[round(t, 2) for t in sweep_t]}, "
          f"batch {[round(t, 2) for t in batch_t]}")
    w, f, m = time_whole_runs(max(args.runs // 20, 100))
    print(f"  compare's figures:  {w:8.2f} s  {m / w:9.0f} runs/s  over {m} runs, "
          f"{w / f:.2f} x the positions' metrics on the same runs ({', '.join(WHOLE_RUN_METRICS)})")
    if not args.no_dask:
        t0 = time.perf_counter()
        run_sweep(spec, chunk_size=CHUNK, workers=2)
        d = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_sweep(spec_for(100), chunk_size=CHUNK, workers=2)
        start = time.perf_counter() - t0
        print(f"  dask, 2 workers:    {d:8.2f} s  {n / d:9.0f} runs/s  dask / local sweep "
              f"{d / s:.3f} (of which the cluster's start and a 100-run sweep: {start:.2f} s)")
    small = max(args.runs // 10, 100)
    for runs in (small, args.runs):
        r = whole_process(runs)
        print(f"  whole process, {r['runs']:>7} runs: {r['process_s']:7.2f} s, "
              f"sweep {r['seconds']:.2f} s, peak RSS {r['max_rss_MiB']:.0f} MiB")


if __name__ == "__main__":
    main()
