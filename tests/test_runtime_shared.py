"""Shared memory between the haptic loop and its consumers: never a torn snapshot.

A writer process publishes rows with a known pattern at full speed into a ring
of only two slots, so that it rewrites the very slot a reader is copying most
of the time; the reader checks every snapshot it accepts against the pattern.
"""

import subprocess
import sys
import textwrap

import numpy as np

from hapticlab.runtime.shared import C, SharedBlock

ROW = 40
WRITER = textwrap.dedent("""
    import sys
    import numpy as np
    from hapticlab.runtime.shared import SharedBlock
    block = SharedBlock(sys.argv[1], int(sys.argv[2]), 2, 1, 1)
    views = block.views()
    row = np.zeros(block.row_size)
    cols = np.arange(block.row_size, dtype=float)
    for k in range(int(sys.argv[3])):
        np.multiply(cols, 0.0, out=row)
        row += k * 64.0
        row += cols          # the pattern: column j of tick k holds 64 k + j
        views.rows.publish(k, row)
""")


def pattern_ok(row: np.ndarray) -> bool:
    k = row[0]
    expected = 64.0 * k + np.arange(row.size)
    return bool(np.array_equal(row[1:-1], expected[1:-1]) and row[-1] == k)


def test_snapshots_are_never_torn():
    block = SharedBlock.make(ROW, 2, 1, 1)
    views = block.views()
    ticks = 200_000
    writer = subprocess.Popen([sys.executable, "-c", WRITER, block.path, str(ROW), str(ticks)])
    out = np.empty(ROW)
    accepted = refused = 0
    try:
        while writer.poll() is None or accepted == 0:
            k = views.rows.written - 1
            if k < 0:
                continue
            if views.rows.read(k, out):
                assert out[0] == k
                assert pattern_ok(out), f"torn snapshot accepted at tick {k}"
                accepted += 1
            else:
                refused += 1
            if writer.poll() is not None and accepted:
                break
        assert writer.wait(60) == 0
        # after the writer stopped, the newest row is whole and is the last tick
        assert views.rows.latest(out) == ticks - 1
        assert pattern_ok(out)
    finally:
        writer.kill()
        block.unlink()
    assert accepted > 0
    print(f"{accepted} snapshots checked, {refused} reads caught mid-write and retried")


def test_drain_returns_every_row_in_order_and_counts_lost_ones():
    block = SharedBlock.make(3, 64, 1, 1)
    views = block.views()
    row = np.zeros(3)
    for k in range(40):
        row[1] = 10.0 * k
        views.rows.publish(k, row)
    out = np.zeros((100, 3))
    n, lost = views.rows.drain(0, out)
    assert (n, lost) == (40, 0)
    assert np.array_equal(out[:40, 0], np.arange(40))
    assert np.array_equal(out[:40, 1], 10.0 * np.arange(40))
    for k in range(40, 200):  # the consumer falls 160 rows behind a ring of 64
        views.rows.publish(k, row)
    n, lost = views.rows.drain(40, out)
    assert lost + n == 160 and lost > 0
    assert out[n - 1, 0] == 199
    assert np.array_equal(np.diff(out[:n, 0]), np.ones(n - 1))  # contiguous, none torn
    block.unlink()


def test_a_scene_change_is_taken_whole_and_in_order():
    block = SharedBlock.make(3, 4, 2, 3)
    views = block.views()
    box = views.mailbox
    assert box.post(0.1, np.array([1.0, 2.0]), np.array([3.0, 4.0, 5.0]))
    assert box.post(0.2, np.array([6.0, 7.0]), np.array([8.0, 9.0, 10.0]))
    table, packed = np.zeros(2), np.zeros(3)
    assert box.pending()
    assert box.take(table, packed) == 0.1
    assert table.tolist() == [1.0, 2.0] and packed.tolist() == [3.0, 4.0, 5.0]
    assert box.take(table, packed) == 0.2
    assert table.tolist() == [6.0, 7.0] and packed.tolist() == [8.0, 9.0, 10.0]
    assert not box.pending()
    assert views.control[C["commands_taken"]] == 2
    block.unlink()


def test_a_row_being_written_or_with_a_wrong_stamp_is_refused():
    """The seqlock's two guards, set up by hand (no luck needed to catch the writer)."""
    block = SharedBlock.make(4, 8, 1, 1)
    views = block.views()
    row = np.array([0.0, 1.0, 2.0, 0.0])
    views.rows.publish(5, row)
    out = np.empty(4)
    assert views.rows.read(5, out) and out.tolist() == [5.0, 1.0, 2.0, 5.0]
    slot = views.rows.rows[5 % 8]
    slot[0] = -1.0                       # the writer is in the middle of this row
    assert not views.rows.read(5, out)
    slot[0] = 5.0
    slot[-1] = 4.0                       # the data is another tick's
    assert not views.rows.read(5, out)
    slot[-1] = 5.0
    assert views.rows.read(5, out)
    assert not views.rows.read(13, out)  # slot 13 % 8 holds tick 5, not 13
    block.unlink()


def test_jitter_percentiles_are_nearest_rank_bin_upper_edges():
    from hapticlab.runtime.live import jitter_percentiles
    from hapticlab.runtime.shared import HISTOGRAM_BINS

    hist = np.zeros(HISTOGRAM_BINS, dtype=np.int64)
    hist[3] = 989   # 989 periods off by 3.x us
    hist[7] = 10    # 10 by 7.x us: ranks 990-999
    hist[40] = 1    # the worst, 40.25 us: rank 1000
    jitter, warnings = jitter_percentiles(hist, 40_250)
    # nearest rank of 1000 values: p50 is the 500th (bin 3), p99 the 990th (bin 7), p99.9
    # the 999th (bin 7); each reported as its 1 us bin's upper edge
    assert jitter == {"p50": 4.0, "p99": 8.0, "p999": 8.0, "max": 40.25}
    assert warnings == []
    few, warnings = jitter_percentiles(hist * 0 + (np.arange(HISTOGRAM_BINS) == 5), 5_500)
    assert few["p50"] is None and few["p999"] is None and len(warnings) == 3
