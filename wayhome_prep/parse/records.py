"""Vectorised protobuf sub-record decoding (numpy): the machinery of ``fast.py``.

A *spec* maps a message's field numbers to (kind, column): "f8" double, "f4" float, "bool",
"i64", ("enum", known values) or ("msg", spec) for a nested message. Records of one byte
layout (derived from a first record, then checked byte for byte on all of them) are decoded
through strided views; anything the vectorised path does not expect raises ``Fallback``.
All functions keep upb's semantics: last value wins, fields with a wrong wire type and
unknown enum values are ignored, absent fields read 0.
"""

from __future__ import annotations

import struct

import numpy as np

from ..womd import NUM_STEPS
from .wire import FIXED32, FIXED64, LEN, VARINT, WireError, as_int32, as_int64, fields, read_varint

_WIRE = {"f8": FIXED64, "f4": FIXED32, "bool": VARINT, "i64": VARINT}


class Fallback(Exception):
    """Bytes outside what the vectorised path handles: use the reference decoder."""


def kind_wire(kind) -> int:
    if isinstance(kind, tuple):
        return LEN if kind[0] == "msg" else VARINT
    return _WIRE[kind]


def tag_byte(field: int, wire: int) -> int:
    tag = field << 3 | wire
    if tag >= 0x80:
        raise Fallback(f"two-byte tag for field {field}")
    return tag


# ------------------------------------------------------------- generic Python decoding
def skip_to(buf: bytes, pos: int, end: int, watch: frozenset) -> int:
    """Position of the first field at or after ``pos`` whose tag byte is in ``watch``,
    or ``end``. A tight loop: the tails of map features are walked with it."""
    while pos < end:
        tag = buf[pos]
        if tag in watch:
            return pos
        if tag >= 0x80:
            raise Fallback("two-byte tag")
        wt = tag & 7
        if wt == LEN:
            n = buf[pos + 1]
            if n < 0x80:
                pos += 2 + n
            else:
                n, q = read_varint(buf, pos + 1)
                pos = q + n
        elif wt == VARINT:
            pos += 1
            while buf[pos] >= 0x80:
                pos += 1
            pos += 1
        elif wt == FIXED64:
            pos += 9
        elif wt == FIXED32:
            pos += 5
        else:
            raise Fallback(f"wire type {wt}")
    if pos > end:
        raise WireError("field runs past the end of its message")
    return end


def decode_msg_py(buf: bytes, pos: int, end: int, spec: dict, out: list, base: int = 0) -> list:
    """Decode one message into ``out`` (a list of column values) with upb semantics:
    last value wins, fields with the wrong wire type or unknown enum values are ignored."""
    for fn, wt, s, e, v in fields(buf, pos, end):
        entry = spec.get(fn)
        if entry is None:
            continue
        kind, col = entry
        if wt != kind_wire(kind):
            continue
        if kind == "f8":
            out[base + col] = struct.unpack_from("<d", buf, s)[0]
        elif kind == "f4":
            out[base + col] = struct.unpack_from("<f", buf, s)[0]
        elif kind == "bool":
            out[base + col] = 1.0 if v else 0.0
        elif kind == "i64":
            out[base + col] = as_int64(v)
        elif kind[0] == "enum":
            if as_int32(v) in kind[1]:
                out[base + col] = as_int32(v)
        else:  # nested message: merged field by field
            decode_msg_py(buf, s, e, kind[1], out, base + col)
    return out


# ------------------------------------------------------------ vectorised sub-records
def chain91(arr: np.ndarray, starts: np.ndarray, ends: np.ndarray, tag: int):
    """Positions [91, n] of 91 consecutive ``tag | len(1 byte) | payload`` records from
    each start, the position after them, and whether each chain is well formed."""
    length = arr[1:]  # the length byte follows the tag byte
    out = np.empty((NUM_STEPS + 1, starts.size), np.int64)
    out[0] = starts
    for k in range(NUM_STEPS):  # 2 numpy calls per step for all tracks at once
        np.add(out[k], length.take(out[k], mode="clip"), out=out[k + 1])
        out[k + 1] += 2
    rec, pos = out[:-1], out[-1]
    safe = np.minimum(rec, arr.size - 2)
    ok = (arr[safe] == tag).all(axis=0) & (arr[safe + 1] < 0x80).all(axis=0)
    ok &= (rec < ends).all(axis=0) & (pos <= ends)
    return rec, pos, ok


def chain_py(buf: bytes, pos: int, end: int, tag: int, out: list) -> int:
    """Append the positions of a run of ``tag | len(1 byte) | payload`` records; returns
    the position where the run stopped."""
    while pos < end and buf[pos] == tag:
        n = buf[pos + 1]
        if n >= 0x80 or pos + 2 + n > end:
            break
        out.append(pos)
        pos += 2 + n
    return pos


def layout(buf: bytes, pos: int, end: int, spec: dict, rec0: int, base: int = 0):
    """Byte layout of the record starting at ``rec0`` whose payload is buf[pos:end].

    Returns (eq_offsets, eq_values, cont_offsets, fin_offsets, values): the bytes that must
    be equal in every record of this layout (tags, lengths), the varint bytes that must
    continue / finish, and the values as (kind, column, offset, nbytes) in field order;
    offsets are relative to ``rec0``.
    """
    eq_off, eq_val, cont, fin, values = [], [], [], [], []
    p = pos
    for fn, wt, s, e, _v in fields(buf, pos, end):
        eq_off.extend(range(p - rec0, s - rec0))  # tag (and length) bytes
        eq_val.extend(buf[p:s])
        entry = spec.get(fn)
        if wt == VARINT:
            cont.extend(range(s - rec0, e - 1 - rec0))
            fin.append(e - 1 - rec0)
        if entry is not None and wt == kind_wire(entry[0]):
            kind, col = entry
            if isinstance(kind, tuple) and kind[0] == "msg":
                sub = layout(buf, s, e, kind[1], rec0, base + col)
                for acc, part in zip((eq_off, eq_val, cont, fin, values), sub):
                    acc.extend(part)
            else:
                values.append((kind, base + col, s - rec0, e - s))
        p = e
    return eq_off, eq_val, cont, fin, values


def varint_values(rows: np.ndarray, off: int, n: int) -> np.ndarray:
    """int64 values of the n-byte varints at column ``off`` of ``rows`` [M, size] uint8."""
    if n == 1:
        return rows[:, off].astype(np.int64)
    v = np.zeros(rows.shape[0], np.uint64)
    for i in range(n):
        v |= (rows[:, off + i] & 0x7F).astype(np.uint64) << np.uint64(7 * i)
    return v.view(np.int64)


def as_int32_array(v: np.ndarray) -> np.ndarray:
    v = v & 0xFFFFFFFF
    return np.where(v >= 1 << 31, v - (1 << 32), v)


NUMPY = {"f8": "<f8", "f4": "<f4"}


def records_at(buf: bytes, pos: np.ndarray, size: int) -> np.ndarray:
    """The ``size``-byte records starting at byte positions ``pos``, as an opaque (void)
    array [len(pos)]: one gather through an every-byte strided view, which numpy copies
    with a memcpy per record (much faster than a 2-D byte gather)."""
    n = len(buf) // size
    base = np.frombuffer(buf, np.dtype((np.void, size)), n)
    every = np.lib.stride_tricks.as_strided(base, shape=(len(buf) - size + 1,), strides=(1,),
                                            writeable=False)
    return every[pos]


def strided(recs: np.ndarray, dtype: str, offset: int, count: int, step: int) -> np.ndarray:
    """[M, count] view of the values at ``offset``, ``offset + step``, ... of each record."""
    return np.ndarray((recs.shape[0], count), dtype=dtype, buffer=recs, offset=offset,
                      strides=(recs.dtype.itemsize, step))


def value_runs(values):
    """Group consecutive fixed-width values of one kind, in consecutive columns at a constant
    byte spacing: each run is copied through one 2-D strided view (measured 2x faster than a
    field-by-field structured view)."""
    runs: list[list] = []
    for v in values:
        cur = runs[-1] if runs else None
        if (cur and v[0] in NUMPY and cur[0][0] == v[0] and v[1] == cur[-1][1] + 1
                and (len(cur) == 1 and v[2] > cur[0][2] or len(cur) > 1 and v[2] - cur[-1][2] == cur[1][2] - cur[0][2])):
            cur.append(v)
        else:
            runs.append([v])
    return runs


def fill_block(recs: np.ndarray, values, nf: int, ni: int, fblock=None):
    """Decode one layout's value columns from records ``recs`` (void [M], contiguous) into
    fresh float64 [M, nf] (or the zeroed ``fblock`` given) and int64 [M, ni] blocks (defaults
    0; entries in field order, so the last one wins)."""
    m = recs.shape[0]
    size = recs.dtype.itemsize
    if fblock is None:
        fblock = np.zeros((m, nf), np.float64)
    iblock = np.zeros((m, ni), np.int64)
    if m == 0:
        return fblock, iblock
    rows = None
    for run in value_runs(values):
        kind, col, off, nbytes = run[0]
        if kind in NUMPY:
            step = run[1][2] - off if len(run) > 1 else nbytes
            fblock[:, col : col + len(run)] = strided(recs, NUMPY[kind], off, len(run), step)
            continue
        if rows is None:
            rows = recs.view(np.uint8).reshape(m, size)
        if kind == "bool":
            fblock[:, col] = varint_values(rows, off, nbytes) != 0
        elif kind == "i64":
            iblock[:, col] = varint_values(rows, off, nbytes)
        else:  # closed enum: an unknown value leaves the previous one
            raw = as_int32_array(varint_values(rows, off, nbytes))
            known = np.isin(raw, list(kind[1]))
            iblock[:, col] = np.where(known, raw, iblock[:, col])
    return fblock, iblock


def layout_ok(rows: np.ndarray, eq_off, eq_val, cont, fin) -> np.ndarray:
    """bool [M]: which byte rows [M, size] have the layout's fixed bytes (one gather of the
    checked columns; measured faster than strided slices)."""
    ok = (rows[:, eq_off] == np.array(eq_val, np.uint8)).all(axis=1)
    if cont:
        ok &= (rows[:, cont] >= 0x80).all(axis=1)
    if fin:
        ok &= (rows[:, fin] < 0x80).all(axis=1)
    return ok


def decode_records(buf: bytes, arr: np.ndarray, rec: np.ndarray, spec: dict,
                    fout: np.ndarray, iout: np.ndarray | None = None,
                    zero_unless: int | None = None, out_rows: np.ndarray | None = None) -> None:
    """Decode sub-records ``tag | len (1 byte) | payload`` at positions ``rec`` into the rows
    of ``fout`` [len(rec), nf] (floats) and ``iout`` [len(rec), ni] (ints), upb semantics
    (``out_rows``: the rows of ``fout`` / ``iout`` that receive record k, default k).

    zero_unless: a float column (the ``valid`` flag); records where it decodes to 0 are left
    as they are (zero), since the scenario zeroes invalid states anyway (their layout is
    still checked).
    """
    if rec.size == 0:
        return
    if out_rows is None:
        out_rows = np.arange(rec.size)
    ni = 0 if iout is None else iout.shape[1]
    lengths = arr[rec + 1]
    for length in np.flatnonzero(np.bincount(lengths)).tolist():
        group = np.flatnonzero(lengths == length)
        size = length + 2
        recs = records_at(buf, rec[group], size)
        layouts = 0
        while group.size:
            layouts += 1
            if layouts > 64:  # pathological: every record laid out differently
                raise Fallback("too many record layouts")
            first = int(rec[group[0]])
            eq_off, eq_val, cont, fin, values = layout(buf, first + 2, first + size, spec, first)
            eq_off.append(0)
            eq_val.append(buf[first])
            rows = recs.view(np.uint8).reshape(-1, size)
            ok = layout_ok(rows, eq_off, eq_val, cont, fin)
            whole = bool(ok.all())
            use = ok if zero_unless is None else ok & nonzero_flag(rows, values, zero_unless)
            if use.any():
                all_used = bool(use.all())
                fblock, iblock = fill_block(recs if all_used else recs[use], values,
                                             fout.shape[1], ni)
                sel = out_rows[group if all_used else group[use]]
                fout[sel] = fblock
                if ni:
                    iout[sel] = iblock
            if whole:
                break
            group, recs = group[~ok], recs[~ok]


def nonzero_flag(rows: np.ndarray, values, col: int) -> np.ndarray:
    """bool [M]: the varint flag of column ``col`` is set (last occurrence wins)."""
    flag = np.zeros(rows.shape[0], bool)
    for kind, c, off, nbytes in values:
        if c == col:
            flag = varint_values(rows, off, nbytes) != 0
    return flag


# ------------------------------------------------------------ vectorised headers
def vvarint(arr: np.ndarray, pos: np.ndarray, nmax: int):
    """Varints at byte positions ``pos`` (at most ``nmax`` bytes each, nmax <= 9):
    (value int64, length, ok); ok is False where a varint is longer than nmax."""
    limit = arr.size - 1
    b = arr[np.minimum(pos, limit)].astype(np.int64)
    val = b & 0x7F
    length = np.ones(pos.shape, np.int64)
    cont = b >= 0x80
    for i in range(1, nmax):
        if not cont.any():
            break
        b = arr[np.minimum(pos + i, limit)].astype(np.int64)
        val |= np.where(cont, (b & 0x7F) << (7 * i), 0)
        length += cont
        cont &= b >= 0x80
    return val, length, ~cont


def prefix_walk(arr, pos, end, stop_tags, watches, steps: int = 6):
    """Walk the leading varint / fixed fields of many messages at once, until each reaches
    a field whose tag byte is ``stop_tags[i]`` (or its end).

    watches: [(tag bytes [n], highest known enum value [n] or None for int32)]; returns (stop
    positions, ok, the last value of each watched field, default 0). ok is False where a
    message needs the Python path (a LEN field before the stop, long varints, too many
    fields); its other outputs are then meaningless.
    """
    pos = pos.copy()
    ok = np.ones(pos.shape, bool)
    vals = [np.zeros(pos.shape, np.int64) for _ in watches]
    for _ in range(steps):
        tag = arr[np.minimum(pos, arr.size - 1)].astype(np.int64)
        active = ok & (pos < end) & (tag != stop_tags)
        if not active.any():
            return pos, ok, vals
        wt = tag & 7
        v, n, vok = vvarint(arr, pos + 1, 5)
        is_var = wt == VARINT
        for (wtag, kmax), out in zip(watches, vals):
            hit = active & is_var & vok & (tag == wtag)
            if kmax is not None:  # closed enum 0..kmax: unknown values are ignored
                hit &= v <= kmax
            else:
                v32 = v & 0xFFFFFFFF
                v = np.where(hit, np.where(v32 >= 1 << 31, v32 - (1 << 32), v32), v)
            out[hit] = v[hit]
        step = np.where(is_var, 1 + n, np.where(wt == FIXED64, 9, np.where(wt == FIXED32, 5, 0)))
        ok &= ~active | ((tag < 0x80) & (step > 0) & (~is_var | vok))
        pos = np.where(active & ok, pos + step, pos)
    tag = arr[np.minimum(pos, arr.size - 1)]
    ok &= (pos >= end) | (tag == stop_tags)
    return pos, ok, vals
