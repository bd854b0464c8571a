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


def fields(buf: bytes, pos: int, end: int):
    """Yield ``(field, wire, value_start, value_end, varint_value)`` over ``buf[pos:end]``;
    varint_value is None except for varints (whose value span is start..end too)."""
    while pos < end:
        tag = buf[pos]
        if tag < 0x80:
            pos += 1
        else:
            tag, pos = read_varint(buf, pos)
        fn, wt = tag >> 3, tag & 7
        if fn == 0:
            raise WireError("field number 0")
        if wt == LEN:
            n = buf[pos] if pos < end else 0x80
            if n < 0x80:
                pos += 1
            else:
                n, pos = read_varint(buf, pos)
            yield fn, wt, pos, pos + n, None
            pos += n
        elif wt == VARINT:
            start = pos
            v = buf[pos] if pos < end else 0x80
            if v < 0x80:
                pos += 1
            else:
                v, pos = read_varint(buf, pos)
            yield fn, wt, start, pos, v
        elif wt == FIXED64:
            yield fn, wt, pos, pos + 8, None
            pos += 8
        elif wt == FIXED32:
            yield fn, wt, pos, pos + 4, None
            pos += 4
        else:
            raise WireError(f"unsupported wire type {wt} (field {fn})")
        if pos > end:
            raise WireError(f"field {fn} runs past the end of its message")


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
