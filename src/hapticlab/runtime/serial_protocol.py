"""Framed serial protocol v1 between the host and a Hapkit-style board.

Byte by byte in docs/protocol-serial.md. Every frame, little-endian::

    offset  size  field
    0       2     sync 0xA5 0x5A
    2       1     version (u8) = 1
    3       1     kind (u8): HELLO 1, INFO 2, COMMAND 3, STATE 4
    4       1     length (u8) of the payload, bytes
    5       2     sequence (u16), per sender, +1 per frame, wrapping at 2**16
    7       n     payload
    7+n     2     CRC-16/CCITT-FALSE of bytes 2 .. 7+n-1 (version through payload):
                  ``binascii.crc_hqx(data, 0xFFFF)`` (poly 0x1021, init 0xFFFF, no
                  reflection, no final xor)

Payloads: HELLO (host -> board) none; INFO (board -> host) ``counts_per_rev``
u32, ``has_current`` u8, ``has_force`` u8, ``name`` 16 bytes (ASCII, NUL
padded); COMMAND (host -> board) ``duty`` i16 (duty * 32767, rounded; the
board clips to +-32767), ``flags`` u8 (bit 0: zero force); STATE (board ->
host) ``counts`` i32 (since power-up, index at x = 0), ``current_mA`` i32,
``force_mN`` i32 (each :data:`NO_READING` = INT32_MIN where the board has no
such sensor), ``flags`` u8 (:data:`STATE_ZEROED`, :data:`STATE_TIMED_OUT`).

:class:`FrameDecoder` is a streaming decoder: bytes go into its fixed buffer,
whole frames come out, and it resynchronizes on the sync bytes after
garbage. What it drops it counts, by cause, in a dict shared with the
driver's :attr:`~hapticlab.runtime.driver.Driver.counters`:

* ``skipped_bytes``: bytes before a sync pair (garbage, a torn frame's tail);
* ``malformed``: a version-1 header whose kind is unknown, whose length is not
  that kind's, or a kind that this end does not receive; a length above
  :data:`MAX_PAYLOAD` in any version;
* ``bad_checksum``: the CRC does not match;
* ``wrong_version``: a frame with a good CRC and a version other than 1;
* ``stale_or_duplicate``: a sequence number not ahead of the last accepted one,
  compared with wrap-around (``0 < (seq - last) mod 2**16 < 2**15``);
* ``lost`` (not a drop): frames missing between two accepted ones, from the
  sequence gap.

A HELLO or an INFO starts a session: it is accepted whatever its sequence
number and restarts the sequence comparison from its own (a board that was
reset, a host that reconnects).

Allocation. Frames are packed into preallocated bytearrays with
``struct.pack_into`` and parsed in place with ``unpack_from``; what remains
per frame are the small transient objects CPython makes for any call (the
int a CRC returns, the tuple ``unpack_from`` returns, a memoryview slice), each
freed at once by reference counting, so nothing accumulates for the garbage
collector.
"""

from __future__ import annotations

import binascii
import struct

SYNC = b"\xa5\x5a"
VERSION = 1
#: the line rate, 8 data bits, no parity, 1 stop bit
BAUD = 1_000_000

HELLO, INFO, COMMAND, STATE = 1, 2, 3, 4
KIND_NAMES = {HELLO: "HELLO", INFO: "INFO", COMMAND: "COMMAND", STATE: "STATE"}

HEADER = struct.Struct("<2sBBBH")      # sync, version, kind, length, sequence
CRC = struct.Struct("<H")
_SEQUENCE = struct.Struct("<H")
_SEQUENCE_AT = 5
HEADER_SIZE = HEADER.size              # 7
OVERHEAD = HEADER_SIZE + CRC.size      # 9 bytes around every payload

INFO_PAYLOAD = struct.Struct("<IBB16s")
COMMAND_PAYLOAD = struct.Struct("<hB")
STATE_PAYLOAD = struct.Struct("<iiiB")
PAYLOAD_SIZES = {HELLO: 0, INFO: INFO_PAYLOAD.size, COMMAND: COMMAND_PAYLOAD.size,
                 STATE: STATE_PAYLOAD.size}
#: the longest payload a decoder waits for, in any version (bytes); a longer length
#: field is taken for corruption, so that one bad byte never stalls the stream
MAX_PAYLOAD = 64

#: a STATE reading the board does not have (INT32_MIN)
NO_READING = -(2**31)
#: full scale of the COMMAND duty (duty 1.0 = 32767)
DUTY_SCALE = 32767
#: COMMAND flags
COMMAND_ZERO_FORCE = 0x01
#: STATE flags: the board drives zero because the last COMMAND asked for it
STATE_ZEROED = 0x01
#: STATE flags: the board drives zero because no valid COMMAND came within its timeout
STATE_TIMED_OUT = 0x02

DROP_CAUSES = ("skipped_bytes", "malformed", "bad_checksum", "wrong_version",
               "stale_or_duplicate")

_SEQ_MOD = 1 << 16
_SEQ_HALF = 1 << 15


def crc16(data) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (poly 0x1021, init 0xFFFF): check value 0x29B1."""
    return binascii.crc_hqx(data, 0xFFFF)


def duty_to_counts(duty: float) -> int:
    """COMMAND duty field: ``round(duty * 32767)`` (Python's round, half to even)."""
    return int(round(duty * DUTY_SCALE))


def encode(kind: int, sequence: int, payload: bytes = b"", version: int = VERSION) -> bytes:
    """One whole frame (allocates: for handshakes and tests, not the per-tick path)."""
    body = struct.pack("<BBBH", version, kind, len(payload), sequence & 0xFFFF) + payload
    return SYNC + body + CRC.pack(crc16(body))


def encode_info(sequence: int, counts_per_rev: int, has_current: bool, has_force: bool,
                name: str) -> bytes:
    """An INFO frame; ``name`` is cut to 16 bytes of ASCII."""
    raw_name = name.encode("ascii", "replace")[:16]
    return encode(INFO, sequence, INFO_PAYLOAD.pack(counts_per_rev, int(has_current),
                                                    int(has_force), raw_name))


class FrameWriter:
    """A preallocated frame of one kind, repacked in place for every send."""

    def __init__(self, kind: int, payload: struct.Struct) -> None:
        self.payload = payload
        self.size = OVERHEAD + payload.size
        self.buffer = bytearray(self.size)
        self.view = memoryview(self.buffer)
        self._crc_region = self.view[2:HEADER_SIZE + payload.size]
        self._crc_at = HEADER_SIZE + payload.size
        HEADER.pack_into(self.buffer, 0, SYNC, VERSION, kind, payload.size, 0)

    def pack(self, sequence: int, *fields) -> memoryview:
        """Fill in ``sequence`` and the payload ``fields``; the whole frame's bytes."""
        _SEQUENCE.pack_into(self.buffer, _SEQUENCE_AT, sequence & 0xFFFF)
        self.payload.pack_into(self.buffer, HEADER_SIZE, *fields)
        CRC.pack_into(self.buffer, self._crc_at, crc16(self._crc_region))
        return self.view


class FrameDecoder:
    """Streaming decoder: :meth:`fill` (or :meth:`feed`) bytes, then :meth:`next` frames.

    ``accept`` are the kinds this end receives (a host: INFO and STATE; a
    board: HELLO and COMMAND). After :meth:`next` returns a kind, the frame's
    payload lies in :attr:`buffer` from :attr:`payload_at` and its sequence
    number is :attr:`sequence`, until the next call.
    """

    def __init__(self, accept: tuple[int, ...], counters: dict[str, int] | None = None,
                 capacity: int = 4096) -> None:
        if capacity < 2 * (OVERHEAD + MAX_PAYLOAD):
            raise ValueError(f"capacity = {capacity!r} is too small for two frames")
        self.accept = frozenset(accept)
        self.counters = counters if counters is not None else {}
        for cause in DROP_CAUSES + ("lost",):
            self.counters.setdefault(cause, 0)
        self.buffer = bytearray(capacity)
        self._view = memoryview(self.buffer)
        self._start = 0
        self._end = 0
        self._last_sequence = -1     # -1: no frame accepted yet
        self.sequence = 0
        self.payload_at = 0

    def reset_sequence(self) -> None:
        """Forget the last sequence number (a new session follows)."""
        self._last_sequence = -1

    def clear(self) -> None:
        """Drop every buffered byte (uncounted) and the sequence memory."""
        self._start = self._end = 0
        self.reset_sequence()

    def _make_room(self) -> None:
        if self._start > 0:
            n = self._end - self._start
            self.buffer[:n] = self._view[self._start:self._end]
            self._start, self._end = 0, n
        if self._end == len(self.buffer):
            # a full buffer without one whole frame in it is garbage: keep its last
            # byte, which may be the first of a sync pair
            self.counters["skipped_bytes"] += self._end - 1
            self.buffer[0] = self.buffer[self._end - 1]
            self._start, self._end = 0, 1

    def fill(self, readinto) -> int:
        """Read once with ``readinto(view) -> int | None`` (non-blocking); bytes read.

        ``None`` and 0 both mean "nothing waiting": a serial port that pyserial set to
        ``VMIN = 0`` answers 0, not EAGAIN, so a hang-up cannot be told from silence
        here (the next write fails instead).
        """
        if self._start == self._end:
            self._start = self._end = 0
        elif self._end == len(self.buffer):
            self._make_room()
        n = readinto(self._view[self._end:])
        if not n:
            return 0
        self._end += n
        return n

    def feed(self, data) -> None:
        """Append ``data`` (bytes-like; allocates: for tests and emulators).

        Call :meth:`next` between feeds: bytes beyond the buffer's capacity that
        hold no whole frame are dropped as ``skipped_bytes``.
        """
        data = memoryview(data)
        while len(data):
            if self._end == len(self.buffer):
                self._make_room()
            n = min(len(data), len(self.buffer) - self._end)
            self.buffer[self._end:self._end + n] = data[:n]
            self._end += n
            data = data[n:]

    def next(self) -> int:
        """The kind of the next good frame (0 when none is complete yet)."""
        buf, counters = self.buffer, self.counters
        while True:
            start, end = self._start, self._end
            at = buf.find(SYNC, start, end)
            if at < 0:
                # keep a trailing 0xA5: it may be the first half of a sync pair
                keep = 1 if end > start and buf[end - 1] == 0xA5 else 0
                counters["skipped_bytes"] += end - start - keep
                self._start = end - keep
                if self._start == self._end:
                    self._start = self._end = 0
                return 0
            if at > start:
                counters["skipped_bytes"] += at - start
                self._start = start = at
            if end - at < HEADER_SIZE:
                return 0
            version, kind, length = buf[at + 2], buf[at + 3], buf[at + 4]
            if length > MAX_PAYLOAD or (version == VERSION
                                        and PAYLOAD_SIZES.get(kind, -1) != length):
                counters["malformed"] += 1
                self._start = at + 1
                continue
            size = OVERHEAD + length
            if end - at < size:
                return 0
            crc_at = at + HEADER_SIZE + length
            if crc16(self._view[at + 2:crc_at]) != buf[crc_at] | (buf[crc_at + 1] << 8):
                counters["bad_checksum"] += 1
                self._start = at + 1      # the real frame may begin inside this one
                continue
            self._start = at + size       # a good frame: consumed whatever it holds
            if version != VERSION:
                counters["wrong_version"] += 1
                continue
            if kind not in self.accept:
                counters["malformed"] += 1
                continue
            sequence = buf[at + 5] | (buf[at + 6] << 8)
            if kind == HELLO or kind == INFO or self._last_sequence < 0:
                self._last_sequence = sequence
            else:
                ahead = (sequence - self._last_sequence) % _SEQ_MOD
                if ahead == 0 or ahead >= _SEQ_HALF:
                    counters["stale_or_duplicate"] += 1
                    continue
                counters["lost"] += ahead - 1
                self._last_sequence = sequence
            self.sequence = sequence
            self.payload_at = at + HEADER_SIZE
            return kind
