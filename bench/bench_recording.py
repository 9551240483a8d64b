"""What recording costs: formatting, writing and reading rows of a live run.

The recorder thread drains 30-60 blocks a second from the haptic loop's
shared memory (17-33 rows a block at 1 kHz, 67-133 at 4 kHz) and hands each
to :class:`hapticlab.runtime.recording.RecordingWriter`. Its budget is the
main process's, not the haptic loop's, but it must keep up with the loop
with room to spare: the target is well under 50 us a row.

Rows: 25 columns of random doubles of every magnitude (the worst case for
``%.17g``: 17 digits and an exponent for most of them), in blocks of 33 rows
(1 kHz drained at 30 Hz). Baseline in the same run: ``numpy.savetxt`` of the
same block with the same format into memory.

Run: ``python bench/bench_recording.py`` (``--quick`` for a short check).
"""

from __future__ import annotations

import argparse
import io
import tempfile
import time
from pathlib import Path

import numpy as np

from hapticlab.runtime.recording import RecordingWriter, read_recording


def _block(rows: int, cols: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.standard_normal((rows, cols)) * 10.0 ** rng.integers(-12, 12, (rows, cols))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    cols, rows, blocks = 25, 33, (300 if args.quick else 3000)
    block = _block(rows, cols)
    fmt = ",".join(["%.17g"] * cols) + "\n"

    t0 = time.perf_counter()
    for _ in range(blocks):
        (fmt * rows) % tuple(block.ravel().tolist())
    format_us = (time.perf_counter() - t0) / (blocks * rows) * 1e6

    t0 = time.perf_counter()
    for _ in range(blocks):
        np.savetxt(io.StringIO(), block, fmt="%.17g", delimiter=",")
    savetxt_us = (time.perf_counter() - t0) / (blocks * rows) * 1e6

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.csv"
        w = RecordingWriter(path, tuple(f"c{j}" for j in range(cols)), {"bench": True})
        t0 = time.perf_counter()
        for _ in range(blocks):
            w.write_rows(block)
        write_us = (time.perf_counter() - t0) / (blocks * rows) * 1e6
        w.close()
        size = path.stat().st_size
        t0 = time.perf_counter()
        rec = read_recording(path)
        read_us = (time.perf_counter() - t0) / rec.rows * 1e6

    n = blocks * rows
    print(f"{n} rows of {cols} columns in blocks of {rows}; {size / n:.0f} bytes a row")
    print(f"  format (the writer's %-format of a block): {format_us:6.2f} us/row")
    print(f"  numpy.savetxt, same format (baseline):    {savetxt_us:6.2f} us/row")
    print(f"  write_rows (format + os.write):           {write_us:6.2f} us/row")
    print(f"  read_recording:                           {read_us:6.2f} us/row")
    print(f"  at 4 kHz the writer takes {write_us * 4000 / 1e4:.1f} % of one core")


if __name__ == "__main__":
    main()
