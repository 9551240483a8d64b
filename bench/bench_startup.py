"""Start-up: a whole ``hapticlab simulate examples/wall.toml --json`` against the bare import.

The bare import, ``python -c "import numpy, scipy.linalg, numba"``, is what no
hapticlab command can avoid: the engine is numba kernels over numpy arrays,
discretized with scipy's matrix exponential. The target (issue 10) is a whole
``simulate`` of the example within twice that. Both are run as fresh
processes, alternately (so that a machine's load falls on both alike), with
the kernels' cache warm (one untimed run first), and the medians compared.

Also, with ``--imports``: the modules on the simulate path whose import took
longest, from ``python -X importtime``, to see what a change bought.

Run: ``python bench/bench_startup.py [--rounds N] [--imports]``.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BARE = [sys.executable, "-c", "import numpy, scipy.linalg, numba"]
SIMULATE = [sys.executable, "-m", "hapticlab.cli", "simulate", "examples/wall.toml", "--json"]


def wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def slowest_imports(count: int = 15) -> list[tuple[float, float, str]]:
    """``(self ms, cumulative ms, module)`` of the slowest imports of a simulate run."""
    run = subprocess.run([sys.executable, "-X", "importtime", *SIMULATE[1:]], cwd=ROOT,
                         capture_output=True, text=True, check=True)
    rows = []
    for line in run.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)", line)
        if m:
            rows.append((int(m.group(1)) / 1e3, int(m.group(2)) / 1e3, m.group(3) + m.group(4)))
    return sorted(rows, key=lambda r: -r[1])[:count]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--rounds", type=int, default=7, help="runs of each (default 7)")
    parser.add_argument("--imports", action="store_true", help="list the slowest imports")
    args = parser.parse_args()
    wall(SIMULATE)  # the kernels' cache warm, the files in the page cache
    bare, sim = [], []
    for _ in range(args.rounds):
        bare.append(wall(BARE))
        sim.append(wall(SIMULATE))
    b, s = statistics.median(bare), statistics.median(sim)
    print(f"python -c 'import numpy, scipy.linalg, numba'      : {b:.3f} s "
          f"(median of {args.rounds}; min {min(bare):.3f})")
    print(f"hapticlab simulate examples/wall.toml --json       : {s:.3f} s "
          f"(median of {args.rounds}; min {min(sim):.3f})")
    print(f"ratio: simulate takes {s / b:.2f} x the bare import (target: 2)")
    print(f"load average at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    if args.imports:
        print("slowest imports on the simulate path (cumulative ms, self ms):")
        for self_ms, cum_ms, name in slowest_imports():
            print(f"  {cum_ms:8.1f} {self_ms:8.1f}  {name}")


if __name__ == "__main__":
    main()
