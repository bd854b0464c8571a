"""Protocol-buffer wire format primitives (pure Python + numpy).

Used by the tf.Example decoder and the fast Scenario decoder. Raise ``WireError`` on any
malformed input; callers turn it into a RecordError naming the file and record.
"""

from __future__ import annotations

import numpy as np

VARINT, FIXED64, LEN, START_GROUP, END_GROUP, FIXED32 = 0, 1, 2, 3, 4, 5


class WireError(ValueError):
    """Bytes that are not a well-formed protobuf message."""


def read_varint(buf: bytes, pos: int) -> tuple[int, int]:
    """Decode an unsigned varint at ``pos``; returns (value, new position)."""
    result = 0
    shift = 0
    while True:
        try:
            b = buf[pos]
        except IndexError:
            raise WireError("message ends inside a varint") from None
        pos += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            return result, pos
        shift += 7
        if shift >= 70:
            raise WireError("varint longer than 10 bytes")


def as_int64(v: int) -> int:
    """Reinterpret a decoded varint as a two's-complement int64."""
    v &= (1 << 64) - 1
    return v - (1 << 64) if v >= 1 << 63 else v


def as_int32(v: int) -> int:
    v &= (1 << 32) - 1
    return v - (1 << 32) if v >= 1 << 31 else v


def iter_fields(buf: bytes, pos: int, end: int):
    """Yield ``(field_number, wire_type, value, pos_after)`` over ``buf[pos:end]``.

    value: the integer for varints, else the (start, stop) byte span of the payload.
    """
    while pos < end:
        tag = buf[pos]
        if tag < 0x80:
            pos += 1
        else:
            tag, pos = read_varint(buf, pos)
        wt = tag & 7
        fn = tag >> 3
        if fn == 0:
            raise WireError(f"field number 0 at byte {pos}")
        if wt == LEN:
            n = buf[pos] if pos < end else 0x80
            if n < 0x80:
                pos += 1
            else:
                n, pos = read_varint(buf, pos)
            stop = pos + n
            if stop > end:
                raise WireError(f"field {fn} runs past the end of its message")
            yield fn, wt, (pos, stop), stop
            pos = stop
        elif wt == VARINT:
            v, pos = read_varint(buf, pos)
            if pos > end:
                raise WireError(f"field {fn} runs past the end of its message")
            yield fn, wt, v, pos
        elif wt == FIXED64:
            stop = pos + 8
            if stop > end:
                raise WireError(f"field {fn} runs past the end of its message")
            yield fn, wt, (pos, stop), stop
            pos = stop
        elif wt == FIXED32:
            stop = pos + 4
            if stop > end:
                raise WireError(f"field {fn} runs past the end of its message")
            yield fn, wt, (pos, stop), stop
            pos = stop
        else:
            raise WireError(f"unsupported wire type {wt} (field {fn})")


def decode_packed_varints(buf: bytes, start: int, stop: int) -> np.ndarray:
    """A packed run of varints -> int64 array (two's complement, as protobuf int64)."""
    b = np.frombuffer(buf, np.uint8, stop - start, start)
    if b.size == 0:
        return np.zeros(0, np.int64)
    ends = b < 0x80
    if not ends[-1]:
        raise WireError("packed varints end inside a varint")
    if ends.all():  # the common case: every value < 128
        return b.astype(np.int64)
    group = np.concatenate(([0], np.cumsum(ends[:-1])))
    first = np.concatenate(([0], np.flatnonzero(ends[:-1]) + 1))
    pos_in = np.arange(b.size) - first[group]
    if pos_in.max() >= 10:
        raise WireError("varint longer than 10 bytes")
    parts = (b & 0x7F).astype(np.uint64) << (7 * pos_in).astype(np.uint64)
    # The 7-bit groups of one varint occupy disjoint bits, so their sum is their OR.
    return np.add.reduceat(parts, first).view(np.int64)
