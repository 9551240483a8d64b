"""Memory the haptic loop shares with its consumers, and how each side uses it.

The haptic loop runs in its own process (docs/runtime.md); the consumers
(graphics, recorder, status line) run in the main process. They share one
memory-mapped file (:class:`SharedBlock`), made before the loop starts (so
nothing is allocated while it runs), holding:

* **rows**, a ring of the last ``capacity`` ticks' rows (:mod:`.layout`). The
  loop publishes a tick by writing its row into slot ``k % capacity`` and
  then raising the ``written`` counter. Every row is a seqlock: the loop
  first sets column 0 to -1, then writes the rest (the last column holds k
  again), then sets column 0 to k. A reader copies the row and then reads
  column 0 again: the copy is whole only if column 0 read k both before and
  after and the last column is k too. Otherwise the loop was writing that
  very row, and the reader takes the row again (:meth:`RowRing.latest`).
  This relies on stores becoming visible in program order, which x86-64
  guarantees (total store order) and the separate C calls of numpy keep the
  compiler from reordering; an ARM port would need explicit fences.
* **control**, int64 counters and flags (:data:`CONTROL_FIELDS`): a single
  aligned 8-byte store is atomic on x86-64.
* **histogram**, period deviations ``|t_k - t_{k-1} - T|`` in 1 us bins, and
  **faults**, the fault log.
* **inputs**, float64 values a consumer sets for the loop to read each tick
  (:data:`INPUT_FIELDS`: the hand's target dragged in a view); a single
  aligned 8-byte store is atomic, and the target is written before the flag
  that makes it count.
* **mailbox**, scene changes from a consumer to the loop: a consumer writes a
  whole change into a slot and only then raises ``commands_written``; the loop
  takes a change only after it sees the counter move, so it never sees half a
  change (:meth:`Mailbox.post`, :meth:`Mailbox.take`).
"""

from __future__ import annotations

import mmap
import os
import tempfile
import threading
from dataclasses import dataclass

import numpy as np

#: int64 control block: one name per slot
CONTROL_FIELDS = (
    "written",           # rows published so far
    "state",             # LOOP_* below
    "estop",             # 1: a consumer asked for an emergency stop
    "stop",              # 1: a consumer asked the run to end
    "clear",             # requests to clear a latched fault, counted
    "commands_written",  # scene changes posted
    "commands_taken",    # scene changes the loop has applied
    "faults",            # entries in the fault log
    "overruns",          # ticks started later than 1.5 periods after the previous one
    "max_deviation_ns",  # the largest |period - T| so far (ns)
    "busy_ns",           # time spent in ticks' work, waits excluded (ns)
    "elapsed_ns",        # time from the first tick's start to the last one's end (ns)
    "fault",             # the latched fault's code, 0 when none
    "clamped",           # ticks whose duty the force limit clipped
    "stale",             # ticks without fresh readings
    "cpu_ns",            # CPU time the loop's process used since its first tick (ns)
    "missed_run_max",    # the longest run of consecutive missed periods
    "duty_mismatch",     # ticks whose device-reported duty was not the one commanded
    "after_ramp",        # fault-free ticks after the start ramp first reached 1
    "scaled_down",       # of those, ticks whose force scale was below 1
    "saturated",         # of those, ticks where the drive was at a limit (PWM, force limit)
)
C = {name: n for n, name in enumerate(CONTROL_FIELDS)}

#: float64 inputs, consumer -> loop, read every tick
INPUT_FIELDS = (
    "hand_active",    # 1: the simulated hand follows hand_target_m, 0: the scenario's motion
    "hand_target_m",  # where a view's pointer put the hand's target (m)
)
I = {name: n for n, name in enumerate(INPUT_FIELDS)}
LOOP_STARTING, LOOP_RUNNING, LOOP_ENDED = 0, 1, 2

HISTOGRAM_BINS = 100_001  # 1 us bins up to 100 ms; the last bin holds everything beyond
FAULT_LOG_SIZE = 256
FAULT_TEXT_BYTES = 160
MAILBOX_SLOTS = 8


def _layout(row_size: int, capacity: int, table_size: int, packed_size: int):
    """(name, dtype, shape) of each section, in file order; every one 8-byte aligned."""
    return (
        ("rows", np.float64, (capacity, row_size)),
        ("control", np.int64, (len(CONTROL_FIELDS),)),
        ("histogram", np.int64, (HISTOGRAM_BINS,)),
        ("faults", np.float64, (FAULT_LOG_SIZE, 3)),
        # a fault's cause in the device's words (UTF-8, NUL-padded), beside its entry
        ("fault_texts", np.float64, (FAULT_LOG_SIZE, FAULT_TEXT_BYTES // 8)),
        ("inputs", np.float64, (len(INPUT_FIELDS),)),
        ("mailbox", np.float64, (MAILBOX_SLOTS,
                                 Mailbox.slot_size(table_size, packed_size))),
    )


def _shm_dir() -> str:
    return "/dev/shm" if os.path.isdir("/dev/shm") else tempfile.gettempdir()


@dataclass
class SharedBlock:
    """The shared memory of one run: a file in ``/dev/shm`` both processes map.

    (A file mapped by path, rather than ``multiprocessing`` arrays, lets the loop
    run as a plain ``python -m`` subprocess that never re-imports the user's script.)
    """

    path: str
    row_size: int
    capacity: int
    table_size: int
    packed_size: int

    @classmethod
    def make(cls, row_size: int, capacity: int, table_size: int,
             packed_size: int) -> SharedBlock:
        size = sum(int(np.prod(shape)) * 8
                   for _, _, shape in _layout(row_size, capacity, table_size, packed_size))
        fd, path = tempfile.mkstemp(prefix="hapticlab-", suffix=".shm", dir=_shm_dir())
        try:
            os.ftruncate(fd, size)  # zero-filled
        finally:
            os.close(fd)
        return cls(path, row_size, capacity, table_size, packed_size)

    def views(self) -> SharedViews:
        with open(self.path, "r+b") as f:
            buf = mmap.mmap(f.fileno(), 0)
        arrays = {}
        offset = 0
        for name, dtype, shape in _layout(self.row_size, self.capacity, self.table_size,
                                          self.packed_size):
            count = int(np.prod(shape))
            arrays[name] = np.frombuffer(buf, dtype=dtype, count=count,
                                         offset=offset).reshape(shape)
            offset += count * 8
        control = arrays["control"]
        return SharedViews(RowRing(arrays["rows"], control), control, arrays["histogram"],
                           arrays["faults"],
                           Mailbox(arrays["mailbox"], control, self.table_size,
                                   self.packed_size), arrays["inputs"],
                           arrays["fault_texts"].view(np.uint8))

    def unlink(self) -> None:
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass


@dataclass
class SharedViews:
    rows: RowRing
    control: np.ndarray
    histogram: np.ndarray
    faults: np.ndarray
    mailbox: Mailbox
    inputs: np.ndarray
    fault_texts: np.ndarray  # uint8 (FAULT_LOG_SIZE, FAULT_TEXT_BYTES)

    def fault_text(self, n: int) -> str:
        """Fault ``n``'s cause as the device gave it ("" when it gave none)."""
        return bytes(self.fault_texts[n]).rstrip(b"\0").decode("utf-8", "replace")

    def set_fault_text(self, n: int, text: str) -> None:
        data = text.encode("utf-8", "replace")[:FAULT_TEXT_BYTES]
        self.fault_texts[n, :] = 0
        self.fault_texts[n, :len(data)] = np.frombuffer(data, np.uint8)


class RowRing:
    """The ring of published rows: the loop :meth:`publish` es, consumers read."""

    def __init__(self, rows: np.ndarray, control: np.ndarray) -> None:
        self.rows = rows
        self.control = control
        self.capacity = rows.shape[0]
        self._w = C["written"]

    # -- the loop's side ------------------------------------------------------------
    def publish(self, k: int, row: np.ndarray) -> None:
        """Publish tick ``k``'s ``row`` (its first and last entries are set to k here)."""
        slot = self.rows[k % self.capacity]
        slot[0] = -1.0                 # 1. the row is being written
        row[-1] = k
        slot[1:] = row[1:]             # 2. the data, and the stamp at the end
        slot[0] = k                    # 3. whole again
        self.control[self._w] = k + 1  # 4. published

    # -- the consumers' side --------------------------------------------------------
    @property
    def written(self) -> int:
        return int(self.control[self._w])

    def read(self, k: int, out: np.ndarray) -> bool:
        """Copy tick ``k``'s row into ``out``; False if it is torn, overwritten or unwritten."""
        slot = self.rows[k % self.capacity]
        first = slot[0]
        out[:] = slot
        again = slot[0]
        return first == k and again == k and out[-1] == k

    def latest(self, out: np.ndarray, tries: int = 1000) -> int:
        """Copy the newest whole row into ``out``; return its tick (-1 if none yet)."""
        for _ in range(tries):
            k = self.written - 1
            if k < 0:
                return -1
            if self.read(k, out):
                return k
        return -1

    def drain(self, start: int, out: np.ndarray) -> tuple[int, int]:
        """Copy rows ``start, start + 1, ...`` that are published into ``out`` (at most
        ``len(out)``); return ``(count, lost)``, ``lost`` the rows already overwritten
        (the consumer fell more than ``capacity`` rows behind), skipped."""
        end = self.written
        lost = max(0, end - start - (self.capacity - 16))  # keep clear of the writer
        start += lost
        n = min(end - start, out.shape[0])
        if n <= 0:
            return 0, lost
        first = start % self.capacity
        part = min(n, self.capacity - first)
        out[:part] = self.rows[first:first + part]
        if part < n:
            out[part:n] = self.rows[:n - part]
        return n, lost


class Mailbox:
    """Scene changes, consumer -> loop: ``[ramp_s, table..., packed...]`` per slot."""

    def __init__(self, slots: np.ndarray, control: np.ndarray, table_size: int,
                 packed_size: int) -> None:
        self.slots = slots
        self.control = control
        self.table_size = table_size
        self.packed_size = packed_size
        self._lock = threading.Lock()  # consumers may post from several threads

    @staticmethod
    def slot_size(table_size: int, packed_size: int) -> int:
        return 1 + table_size + packed_size

    def post(self, ramp_s: float, table: np.ndarray, packed: np.ndarray) -> bool:
        """Queue a change; False when the loop has not yet taken the last
        :data:`MAILBOX_SLOTS` ones."""
        with self._lock:
            written = int(self.control[C["commands_written"]])
            if written - int(self.control[C["commands_taken"]]) >= self.slots.shape[0]:
                return False
            slot = self.slots[written % self.slots.shape[0]]
            slot[0] = ramp_s
            slot[1:1 + self.table_size] = table.ravel()
            slot[1 + self.table_size:] = packed
            self.control[C["commands_written"]] = written + 1  # only now visible
            return True

    def pending(self) -> bool:
        return self.control[C["commands_written"]] != self.control[C["commands_taken"]]

    def take(self, table_out: np.ndarray, packed_out: np.ndarray) -> float:
        """The loop's side: copy the oldest change out, mark it taken; its ramp time (s)."""
        taken = int(self.control[C["commands_taken"]])
        slot = self.slots[taken % self.slots.shape[0]]
        ramp_s = float(slot[0])
        table_out.ravel()[:] = slot[1:1 + self.table_size]
        packed_out[:] = slot[1 + self.table_size:]
        self.control[C["commands_taken"]] = taken + 1
        return ramp_s
