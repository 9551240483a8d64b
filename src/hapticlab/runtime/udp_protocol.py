"""The UDP device protocol, version 1: the bytes a device server and its client exchange.

Every packet is one UDP datagram, little-endian (docs/protocol-udp.md gives the
layout byte by byte)::

    offset  size  field
    0       2     magic     b"HL"
    2       1     version   u8, 1
    3       1     kind      u8: HELLO 1, HELLO_REPLY 2, COMMAND 3, STATE 4, BYE 5
    4       4     sequence  u32, per sender, +1 each packet it sends
    8       8     time_ns   u64, the sender's monotonic clock (ns)
    16      n     payload   (by kind, below)
    16+n    4     crc32     u32, zlib.crc32 of bytes 0 .. 16+n-1 (IEEE 802.3 CRC-32)

Payloads:

* HELLO, BYE: none (20-byte packets);
* COMMAND: duty f64 (1, in [-1, 1], positive pushes +x), flags u32 (bit 0:
  zero the force now);
* STATE: position_m f64 (encoder-quantized TCP position), current_A f64,
  force_N f64 (NaN without a force sensor), flags u32 (bit 0: at an end stop;
  bit 1: the server's own watchdog has zeroed the command);
* HELLO_REPLY: period_s f64 (the server's tick period), has_force_sensor u8,
  device name (32 bytes, UTF-8, NUL padded).

Decoding checks, in this order, and raises :class:`ProtocolError` with the
``cause`` of the first that fails: at least 20 bytes and the magic
(``"malformed"``); the version (``"wrong_version"``); a known kind, one the
receiver expects (``"wrong_kind"``); the length the kind has (``"malformed"``:
a truncated packet is malformed, not a checksum error); the CRC
(``"bad_checksum"``). The header is read before the checksum on purpose: a
newer version may lay its trailer out otherwise, and should be told as a
version mismatch.

Sequence numbers are compared in serial-number arithmetic (RFC 1982, with
``SERIAL_BITS = 32``): ``a`` is newer than ``b`` when ``0 < (a - b) mod 2^32 <
2^31``, so the counter may wrap (after 12 days at 4 kHz) without a reset.

The hot path allocates no buffers: encoders ``pack_into`` a caller's
preallocated bytearray and return the length; decoders ``unpack_from`` a
memoryview of the receive buffer.
"""

from __future__ import annotations

import struct
import zlib

from ..errors import HapticlabError

MAGIC = b"HL"
VERSION = 1
HELLO, HELLO_REPLY, COMMAND, STATE, BYE = 1, 2, 3, 4, 5
KIND_NAMES = {HELLO: "HELLO", HELLO_REPLY: "HELLO_REPLY", COMMAND: "COMMAND", STATE: "STATE",
              BYE: "BYE"}

#: COMMAND flags
COMMAND_ZERO = 1 << 0
#: STATE flags
STATE_AT_END_STOP = 1 << 0
STATE_WATCHDOG = 1 << 1

DEVICE_NAME_BYTES = 32

_MAGIC_U16 = int.from_bytes(MAGIC, "little")
HEADER = struct.Struct("<HBBIQ")
CRC = struct.Struct("<I")
_COMMAND = struct.Struct("<dI")
_STATE = struct.Struct("<dddI")
_HELLO_REPLY = struct.Struct(f"<dB{DEVICE_NAME_BYTES}s")

HEADER_SIZE = HEADER.size  # 16
TRAILER_SIZE = CRC.size  # 4
PAYLOAD_SIZE = {HELLO: 0, BYE: 0, COMMAND: _COMMAND.size, STATE: _STATE.size,
                HELLO_REPLY: _HELLO_REPLY.size}
#: the whole packet's length, by kind (bytes)
PACKET_SIZE = {k: HEADER_SIZE + n + TRAILER_SIZE for k, n in PAYLOAD_SIZE.items()}
MIN_PACKET_SIZE = HEADER_SIZE + TRAILER_SIZE
#: a receive buffer this large holds any packet and shows an oversized one as such
MAX_PACKET_SIZE = 128

CAUSES = ("malformed", "bad_checksum", "wrong_version", "wrong_kind")


class ProtocolError(HapticlabError):
    """A packet that must be dropped; ``cause`` is one of :data:`CAUSES`."""

    def __init__(self, cause: str, message: str) -> None:
        super().__init__(message)
        self.cause = cause


def new_buffer() -> bytearray:
    """A send or receive buffer large enough for any packet."""
    return bytearray(MAX_PACKET_SIZE)


def seq_newer(seq: int, last: int) -> bool:
    """Whether ``seq`` is after ``last`` in 32-bit serial-number arithmetic (RFC 1982)."""
    d = (seq - last) & 0xFFFFFFFF
    return 0 < d < 0x80000000


# -- encoding -------------------------------------------------------------------------
def _finish(buf: bytearray, kind: int, seq: int, time_ns: int) -> int:
    HEADER.pack_into(buf, 0, _MAGIC_U16, VERSION, kind, seq & 0xFFFFFFFF,
                     time_ns & 0xFFFFFFFFFFFFFFFF)
    end = PACKET_SIZE[kind] - TRAILER_SIZE
    with memoryview(buf) as mv:
        CRC.pack_into(buf, end, zlib.crc32(mv[:end]))
    return end + TRAILER_SIZE


def pack_hello(buf: bytearray, seq: int, time_ns: int) -> int:
    """A HELLO into ``buf``; returns its length (bytes)."""
    return _finish(buf, HELLO, seq, time_ns)


def pack_bye(buf: bytearray, seq: int, time_ns: int) -> int:
    """A BYE into ``buf``; returns its length (bytes)."""
    return _finish(buf, BYE, seq, time_ns)


def pack_command(buf: bytearray, seq: int, time_ns: int, duty: float, flags: int = 0) -> int:
    """A COMMAND (duty in [-1, 1], flags) into ``buf``; returns its length (bytes)."""
    _COMMAND.pack_into(buf, HEADER_SIZE, duty, flags)
    return _finish(buf, COMMAND, seq, time_ns)


def pack_state(buf: bytearray, seq: int, time_ns: int, position_m: float, current_A: float,
               force_N: float, flags: int = 0) -> int:
    """A STATE into ``buf``; returns its length (bytes)."""
    _STATE.pack_into(buf, HEADER_SIZE, position_m, current_A, force_N, flags)
    return _finish(buf, STATE, seq, time_ns)


def pack_hello_reply(buf: bytearray, seq: int, time_ns: int, period_s: float,
                     has_force_sensor: bool, device_name: str) -> int:
    """A HELLO_REPLY into ``buf``; the name is cut to 32 UTF-8 bytes (at a character)."""
    name = device_name.encode("utf-8")
    while len(name) > DEVICE_NAME_BYTES:  # cut whole characters only
        device_name = device_name[:-1]
        name = device_name.encode("utf-8")
    _HELLO_REPLY.pack_into(buf, HEADER_SIZE, period_s, 1 if has_force_sensor else 0, name)
    return _finish(buf, HELLO_REPLY, seq, time_ns)


# -- decoding -------------------------------------------------------------------------
def decode_header(mv: memoryview, n: int, expected: tuple[int, ...]) -> tuple[int, int, int]:
    """Check the packet in ``mv[:n]``; return ``(kind, sequence, time_ns)``.

    ``expected`` lists the kinds the receiver accepts; anything else is
    ``"wrong_kind"``. Raises :class:`ProtocolError` (see the module docstring
    for the order of the checks).
    """
    if n < MIN_PACKET_SIZE:
        raise ProtocolError("malformed", f"a {n}-byte packet is shorter than the "
                                         f"{MIN_PACKET_SIZE}-byte header and checksum")
    magic, version, kind, seq, time_ns = HEADER.unpack_from(mv, 0)
    if magic != _MAGIC_U16:
        raise ProtocolError("malformed", f"magic {bytes(mv[:2])!r} is not {MAGIC!r}")
    if version != VERSION:
        raise ProtocolError("wrong_version", f"protocol version {version}, expected {VERSION}")
    if kind not in expected:
        name = KIND_NAMES.get(kind, f"unknown kind {kind}")
        raise ProtocolError("wrong_kind", f"{name} where "
                            f"{' or '.join(KIND_NAMES[k] for k in expected)} was expected")
    if n != PACKET_SIZE[kind]:
        raise ProtocolError("malformed", f"{KIND_NAMES[kind]} of {n} bytes; it has "
                                         f"{PACKET_SIZE[kind]}")
    end = n - TRAILER_SIZE
    if zlib.crc32(mv[:end]) != CRC.unpack_from(mv, end)[0]:
        raise ProtocolError("bad_checksum", "CRC-32 does not match the packet's bytes")
    return kind, seq, time_ns


def unpack_command(mv: memoryview) -> tuple[float, int]:
    """``(duty, flags)`` of a COMMAND that :func:`decode_header` accepted."""
    return _COMMAND.unpack_from(mv, HEADER_SIZE)


def unpack_state(mv: memoryview) -> tuple[float, float, float, int]:
    """``(position_m, current_A, force_N, flags)`` of an accepted STATE."""
    return _STATE.unpack_from(mv, HEADER_SIZE)


def unpack_hello_reply(mv: memoryview) -> tuple[float, bool, str]:
    """``(period_s, has_force_sensor, device_name)`` of an accepted HELLO_REPLY."""
    period, has_force, name = _HELLO_REPLY.unpack_from(mv, HEADER_SIZE)
    return period, bool(has_force), name.rstrip(b"\0").decode("utf-8", errors="replace")
