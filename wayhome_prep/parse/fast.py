"""Scenario proto bytes -> Scenario with a vectorised wire-format decoder.

Why: protobuf attribute access costs 0.7-1.9 us per ObjectState (7-30 ms per scenario);
the bytes of the 91 x N states and of the map points are so regular that numpy can
decode them in one pass. The result is identical, array for array, to the reference path
(``reference.py``; a hypothesis test proves it, including shuffled field orders, absent
fields and unknown enum values).

How:
1. Walk the top-level fields and each track / map feature / signal-state header in Python.
2. Follow the chain of repeated sub-records (states of every track, lane states of every
   step) with numpy, one step for all parents at once.
3. Group the sub-records by byte length; for each group derive the field layout from its
   first record, check every record's tag bytes against it in one vectorised comparison,
   and gather the values through a structured view. Records that do not match form the
   next group, so any mix of field orders and presences decodes exactly.
4. Map points: the run of equal-layout point records of every feature is found in one
   vectorised pass; anything irregular (a point without z, a second polyline field later
   in the message, ...) is decoded by the generic Python path for that feature only.
Anything the decoder does not expect at all (groups, a repeated oneof, two-byte tags)
raises ``_Fallback`` and the whole record goes through the reference path.
"""

from __future__ import annotations

import struct

import numpy as np

from ..scenario import RoadMap, Scenario, TrafficLights, canonical_states
from ..womd import NUM_STEPS, MapKind
from .common import check_current_index, check_steps
from .wire import FIXED32, FIXED64, LEN, VARINT, WireError, as_int32, as_int64, read_varint


class _Fallback(Exception):
    """Bytes outside what the vectorised path handles: use the reference decoder."""


# ----------------------------------------------------------------------------- specs
# A message spec maps field number -> (kind, column). Kinds: "f8" double, "f4" float,
# "bool", ("enum", known values), "i64" int64 varint, ("msg", spec) a nested message whose
# columns are offset by the given base.
_OBJECT_STATE = {2: ("f8", 0), 3: ("f8", 1), 4: ("f8", 2), 5: ("f4", 3), 6: ("f4", 4),
                 7: ("f4", 5), 8: ("f4", 6), 9: ("f4", 7), 10: ("f4", 8), 11: ("bool", 9)}
VALID_COL = 9
_MAP_POINT = {1: ("f8", 0), 2: ("f8", 1), 3: ("f8", 2)}
_SIGNAL_STATES = frozenset(range(9))
_LANE_STATE = {1: ("i64", 0), 2: (("enum", _SIGNAL_STATES), 1), 3: (("msg", _MAP_POINT), 2)}
_WIRE = {"f8": FIXED64, "f4": FIXED32, "bool": VARINT, "i64": VARINT}

_OBJECT_TYPES = frozenset(range(5))
_DIFFICULTIES = frozenset(range(3))
_LANE_TYPES = frozenset(range(4))
_ROAD_LINE_TYPES = frozenset(range(9))
_ROAD_EDGE_TYPES = frozenset(range(3))

# MapFeature oneof field -> (MapKind, points field, repeated?, type field, known types)
_FEATURES = {
    3: (MapKind.LANE, 8, True, 2, _LANE_TYPES),
    4: (MapKind.ROAD_LINE, 2, True, 1, _ROAD_LINE_TYPES),
    5: (MapKind.ROAD_EDGE, 2, True, 1, _ROAD_EDGE_TYPES),
    7: (MapKind.STOP_SIGN, 2, False, None, None),
    8: (MapKind.CROSSWALK, 1, True, None, None),
    9: (MapKind.SPEED_BUMP, 1, True, None, None),
    10: (MapKind.DRIVEWAY, 1, True, None, None),
}


def _kind_wire(kind) -> int:
    if isinstance(kind, tuple):
        return LEN if kind[0] == "msg" else VARINT
    return _WIRE[kind]


def _tag_byte(field: int, wire: int) -> int:
    tag = field << 3 | wire
    if tag >= 0x80:
        raise _Fallback(f"two-byte tag for field {field}")
    return tag


# ------------------------------------------------------------- generic Python decoding
def _fields(buf: bytes, pos: int, end: int):
    """Yield (field, wire, value_start, value_end, varint_value) over buf[pos:end]."""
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
            n = buf[pos]
            if n < 0x80:
                pos += 1
            else:
                n, pos = read_varint(buf, pos)
            yield fn, wt, pos, pos + n, None
            pos += n
        elif wt == VARINT:
            start = pos
            v = buf[pos]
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
            raise _Fallback(f"wire type {wt}")
        if pos > end:
            raise WireError("field runs past the end of its message")


def _skip_to(buf: bytes, pos: int, end: int, watch: frozenset) -> int:
    """Position of the first field at or after ``pos`` whose tag byte is in ``watch``,
    or ``end``. A tight loop: the tails of map features are walked with it."""
    while pos < end:
        tag = buf[pos]
        if tag in watch:
            return pos
        if tag >= 0x80:
            raise _Fallback("two-byte tag")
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
            raise _Fallback(f"wire type {wt}")
    if pos > end:
        raise WireError("field runs past the end of its message")
    return end


def _decode_msg_py(buf: bytes, pos: int, end: int, spec: dict, out: list, base: int = 0) -> list:
    """Decode one message into ``out`` (a list of column values) with upb semantics:
    last value wins, fields with the wrong wire type or unknown enum values are ignored."""
    for fn, wt, s, e, v in _fields(buf, pos, end):
        entry = spec.get(fn)
        if entry is None:
            continue
        kind, col = entry
        if wt != _kind_wire(kind):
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
            _decode_msg_py(buf, s, e, kind[1], out, base + col)
    return out


# ------------------------------------------------------------ vectorised sub-records
def _chain91(arr: np.ndarray, starts: np.ndarray, ends: np.ndarray, tag: int):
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


def _chain_py(buf: bytes, pos: int, end: int, tag: int, out: list) -> int:
    """Append the positions of a run of ``tag | len(1 byte) | payload`` records; returns
    the position where the run stopped."""
    while pos < end and buf[pos] == tag:
        n = buf[pos + 1]
        if n >= 0x80 or pos + 2 + n > end:
            break
        out.append(pos)
        pos += 2 + n
    return pos


def _layout(buf: bytes, pos: int, end: int, spec: dict, rec0: int, base: int = 0):
    """Byte layout of the record starting at ``rec0`` whose payload is buf[pos:end].

    Returns (eq_offsets, eq_values, cont_offsets, fin_offsets, values): the bytes that must
    be equal in every record of this layout (tags, lengths), the varint bytes that must
    continue / finish, and the values as (kind, column, offset, nbytes) in field order;
    offsets are relative to ``rec0``.
    """
    eq_off, eq_val, cont, fin, values = [], [], [], [], []
    p = pos
    for fn, wt, s, e, _v in _fields(buf, pos, end):
        eq_off.extend(range(p - rec0, s - rec0))  # tag (and length) bytes
        eq_val.extend(buf[p:s])
        entry = spec.get(fn)
        if wt == VARINT:
            cont.extend(range(s - rec0, e - 1 - rec0))
            fin.append(e - 1 - rec0)
        if entry is not None and wt == _kind_wire(entry[0]):
            kind, col = entry
            if isinstance(kind, tuple) and kind[0] == "msg":
                sub = _layout(buf, s, e, kind[1], rec0, base + col)
                for acc, part in zip((eq_off, eq_val, cont, fin, values), sub):
                    acc.extend(part)
            else:
                values.append((kind, base + col, s - rec0, e - s))
        p = e
    return eq_off, eq_val, cont, fin, values


def _varint_values(rows: np.ndarray, off: int, n: int) -> np.ndarray:
    """int64 values of the n-byte varints at column ``off`` of ``rows`` [M, size] uint8."""
    if n == 1:
        return rows[:, off].astype(np.int64)
    v = np.zeros(rows.shape[0], np.uint64)
    for i in range(n):
        v |= (rows[:, off + i] & 0x7F).astype(np.uint64) << np.uint64(7 * i)
    return v.view(np.int64)


def _as_int32(v: np.ndarray) -> np.ndarray:
    v = v & 0xFFFFFFFF
    return np.where(v >= 1 << 31, v - (1 << 32), v)


_NUMPY = {"f8": "<f8", "f4": "<f4"}


def _records_at(buf: bytes, pos: np.ndarray, size: int) -> np.ndarray:
    """The ``size``-byte records starting at byte positions ``pos``, as an opaque (void)
    array [len(pos)]: one gather through an every-byte strided view, which numpy copies
    with a memcpy per record (much faster than a 2-D byte gather)."""
    n = len(buf) // size
    base = np.frombuffer(buf, np.dtype((np.void, size)), n)
    every = np.lib.stride_tricks.as_strided(base, shape=(len(buf) - size + 1,), strides=(1,),
                                            writeable=False)
    return every[pos]


def _strided(recs: np.ndarray, dtype: str, offset: int, count: int, step: int) -> np.ndarray:
    """[M, count] view of the values at ``offset``, ``offset + step``, ... of each record."""
    return np.ndarray((recs.shape[0], count), dtype=dtype, buffer=recs, offset=offset,
                      strides=(recs.dtype.itemsize, step))


def _value_runs(values):
    """Group consecutive fixed-width values of one kind, in consecutive columns at a constant
    byte spacing: each run is copied through one 2-D strided view (measured 2x faster than a
    field-by-field structured view)."""
    runs: list[list] = []
    for v in values:
        cur = runs[-1] if runs else None
        if (cur and v[0] in _NUMPY and cur[0][0] == v[0] and v[1] == cur[-1][1] + 1
                and (len(cur) == 1 and v[2] > cur[0][2] or len(cur) > 1 and v[2] - cur[-1][2] == cur[1][2] - cur[0][2])):
            cur.append(v)
        else:
            runs.append([v])
    return runs


def _fill_block(recs: np.ndarray, values, nf: int, ni: int, fblock=None):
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
    for run in _value_runs(values):
        kind, col, off, nbytes = run[0]
        if kind in _NUMPY:
            step = run[1][2] - off if len(run) > 1 else nbytes
            fblock[:, col : col + len(run)] = _strided(recs, _NUMPY[kind], off, len(run), step)
            continue
        if rows is None:
            rows = recs.view(np.uint8).reshape(m, size)
        if kind == "bool":
            fblock[:, col] = _varint_values(rows, off, nbytes) != 0
        elif kind == "i64":
            iblock[:, col] = _varint_values(rows, off, nbytes)
        else:  # closed enum: an unknown value leaves the previous one
            raw = _as_int32(_varint_values(rows, off, nbytes))
            known = np.isin(raw, list(kind[1]))
            iblock[:, col] = np.where(known, raw, iblock[:, col])
    return fblock, iblock


def _layout_ok(rows: np.ndarray, eq_off, eq_val, cont, fin) -> np.ndarray:
    """bool [M]: which byte rows [M, size] have the layout's fixed bytes (one gather of the
    checked columns; measured faster than strided slices)."""
    ok = (rows[:, eq_off] == np.array(eq_val, np.uint8)).all(axis=1)
    if cont:
        ok &= (rows[:, cont] >= 0x80).all(axis=1)
    if fin:
        ok &= (rows[:, fin] < 0x80).all(axis=1)
    return ok


def _decode_records(buf: bytes, arr: np.ndarray, rec: np.ndarray, spec: dict,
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
        recs = _records_at(buf, rec[group], size)
        layouts = 0
        while group.size:
            layouts += 1
            if layouts > 64:  # pathological: every record laid out differently
                raise _Fallback("too many record layouts")
            first = int(rec[group[0]])
            eq_off, eq_val, cont, fin, values = _layout(buf, first + 2, first + size, spec, first)
            eq_off.append(0)
            eq_val.append(buf[first])
            rows = recs.view(np.uint8).reshape(-1, size)
            ok = _layout_ok(rows, eq_off, eq_val, cont, fin)
            whole = bool(ok.all())
            use = ok if zero_unless is None else ok & _nonzero_flag(rows, values, zero_unless)
            if use.any():
                all_used = bool(use.all())
                fblock, iblock = _fill_block(recs if all_used else recs[use], values,
                                             fout.shape[1], ni)
                sel = out_rows[group if all_used else group[use]]
                fout[sel] = fblock
                if ni:
                    iout[sel] = iblock
            if whole:
                break
            group, recs = group[~ok], recs[~ok]


def _nonzero_flag(rows: np.ndarray, values, col: int) -> np.ndarray:
    """bool [M]: the varint flag of column ``col`` is set (last occurrence wins)."""
    flag = np.zeros(rows.shape[0], bool)
    for kind, c, off, nbytes in values:
        if c == col:
            flag = _varint_values(rows, off, nbytes) != 0
    return flag


def _decode_states(buf: bytes, arr: np.ndarray, rec: np.ndarray, out: np.ndarray) -> None:
    """ObjectState records at ``rec`` into the zeroed ``out`` [M, 10]; invalid states stay 0.

    One pass decodes every record with the layout of the most common record length (the
    full, valid state) straight into ``out``; rows that do not have that layout are zeroed
    and decoded by ``_decode_records`` (invalid states: only their layout is checked)."""
    if rec.size == 0:
        return
    lengths = arr[rec + 1]
    main = int(np.argmax(np.bincount(lengths)))
    size = main + 2
    fits = rec + size <= arr.size
    cand = np.flatnonzero((lengths == main) & fits)
    if cand.size == 0:
        _decode_records(buf, arr, rec, _OBJECT_STATE, out, zero_unless=VALID_COL)
        return
    recs = _records_at(buf, np.where(fits, rec, 0), size)
    first = int(rec[cand[0]])
    eq_off, eq_val, cont, fin, values = _layout(buf, first + 2, first + size, _OBJECT_STATE, first)
    rows = recs.view(np.uint8).reshape(-1, size)
    ok = fits & (lengths == main) & _layout_ok(rows, eq_off + [0], eq_val + [buf[first]], cont, fin)
    with np.errstate(invalid="ignore", over="ignore"):  # rows of other layouts hold garbage
        _fill_block(recs, values, out.shape[1], 0, fblock=out)
    out[~(ok & _nonzero_flag(rows, values, VALID_COL))] = 0.0
    rest = np.flatnonzero(~ok)
    if rest.size:  # other layouts (mostly invalid states: only checked, left zero)
        _decode_records(buf, arr, rec[rest], _OBJECT_STATE, out, zero_unless=VALID_COL, out_rows=rest)


# ------------------------------------------------------------ vectorised headers
def _vvarint(arr: np.ndarray, pos: np.ndarray, nmax: int):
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


def _prefix_walk(arr, pos, end, stop_tags, watches, steps: int = 6):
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
        v, n, vok = _vvarint(arr, pos + 1, 5)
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


# --------------------------------------------------------------------------- tracks
def _tracks(buf, arr, spans):
    """Track spans -> ids, types, raw states [N, 91, 10], per-track state counts."""
    n = len(spans)
    ids = np.zeros(n, np.int64)
    types = np.zeros(n, np.int8)
    states = np.zeros((n, NUM_STEPS, 10), np.float64)
    if n == 0:
        return ids, types, states, []
    starts, ends = (np.array(c, np.int64) for c in zip(*spans))
    first_state, ok, (ids[:], types[:]) = _prefix_walk(
        arr, starts, ends, _tag_byte(3, LEN),
        [(_tag_byte(1, VARINT), None), (_tag_byte(2, VARINT), max(_OBJECT_TYPES))])
    for i in np.flatnonzero(~ok).tolist():  # unusual headers: Python
        s, e = spans[i]
        first_state[i] = e
        for fn, wt, vs, ve, v in _fields(buf, s, e):
            if fn == 3 and wt == LEN:
                first_state[i] = _tag_start(buf, vs)
                break
            _track_scalar(fn, wt, v, i, ids, types)
    rec, stop, fast = _chain91(arr, first_state, ends, _tag_byte(3, LEN))
    for i in np.flatnonzero(fast & (stop < ends)):  # fields after the run of states
        for fn, wt, vs, ve, v in _fields(buf, int(stop[i]), int(ends[i])):
            if fn == 3 and wt == LEN:
                fast[i] = False  # more states: the generic path counts and decodes them
                break
            _track_scalar(fn, wt, v, i, ids, types)
    if fast.all():  # decode straight into the states (track-major record order)
        _decode_states(buf, arr, rec.T.ravel(), states.reshape(-1, 10))
    else:
        flat = np.zeros((int(fast.sum()) * NUM_STEPS, 10), np.float64)
        _decode_states(buf, arr, rec[:, fast].T.ravel(), flat)
        states[fast] = flat.reshape(-1, NUM_STEPS, 10)
    counts = [NUM_STEPS] * n
    for i in np.flatnonzero(~fast):  # irregular tracks: generic path, made canonical here
        ids[i], types[i], rows = _track_py(buf, *spans[i])
        counts[i] = len(rows)
        if rows:
            states[i, : min(len(rows), NUM_STEPS)] = rows[:NUM_STEPS]
            canonical_states(states[i : i + 1])
    return ids, types, states, counts


def _tag_start(buf: bytes, value_start: int) -> int:
    """Position of the tag byte of a LEN field whose payload starts at ``value_start``."""
    p = value_start - 1  # last byte of the length varint
    while p > 0 and buf[p - 1] >= 0x80:
        p -= 1
    return p - 1  # one-byte tags only (_tag_byte checks the fields we chain)


def _track_scalar(fn, wt, v, i, ids, types):
    if wt != VARINT:
        return
    if fn == 1:
        ids[i] = as_int32(v)
    elif fn == 2 and as_int32(v) in _OBJECT_TYPES:
        types[i] = as_int32(v)


def _track_py(buf, s, e):
    tid, ttype, rows = 0, 0, []
    for fn, wt, vs, ve, v in _fields(buf, s, e):
        if fn == 3 and wt == LEN:
            rows.append(_decode_msg_py(buf, vs, ve, _OBJECT_STATE, [0.0] * 10))
        elif wt == VARINT and fn == 1:
            tid = as_int32(v)
        elif wt == VARINT and fn == 2 and as_int32(v) in _OBJECT_TYPES:
            ttype = as_int32(v)
    return tid, ttype, rows


# ----------------------------------------------------------------------------- map
# oneof tag byte -> lookup tables (0 / -1 where the tag is not a feature_data field)
_ONEOF_LUT = np.zeros(256, np.int64)
_KIND_LUT = np.zeros(256, np.int8)
_REPEATED_LUT = np.zeros(256, bool)
_PTAG_LUT = np.full(256, -1, np.int64)
_TTAG_LUT = np.full(256, -1, np.int64)
_TMAX_LUT = np.full(256, -1, np.int64)
for _fn, (_k, _p, _rep, _t, _known) in _FEATURES.items():
    _tb = _tag_byte(_fn, LEN)
    _ONEOF_LUT[_tb], _KIND_LUT[_tb], _REPEATED_LUT[_tb] = _fn, int(_k), _rep
    _PTAG_LUT[_tb] = _tag_byte(_p, LEN)
    if _t:
        _TTAG_LUT[_tb], _TMAX_LUT[_tb] = _tag_byte(_t, VARINT), max(_known)


def _feature_headers(arr, spans):
    """All MapFeature headers at once, for the usual ``id | oneof`` layout:
    (ids, oneof tag byte, inner start, inner end, ok) arrays; ok False -> Python."""
    s, e = (np.array(c, np.int64) for c in zip(*spans))
    fid, n1, ok = _vvarint(arr, s + 1, 5)
    ok &= arr[s] == _tag_byte(1, VARINT)
    p = s + 1 + n1
    tag = arr[np.minimum(p, arr.size - 1)]
    size, n2, ok2 = _vvarint(arr, p + 1, 4)
    inner = p + 1 + n2
    ok &= ok2 & (_ONEOF_LUT[tag] > 0) & (inner + size == e)
    return fid, tag, inner, e, ok


def _feature_py(buf: bytes, pos: int, end: int):
    """The generic path for one MapFeature: (id, oneof field, subtype, xyz rows), or None
    when it has no feature_data (the reference path drops those too)."""
    fid, oneof, inner = 0, None, (0, 0)
    for fn, wt, vs, ve, v in _fields(buf, pos, end):
        if fn == 1 and wt == VARINT:
            fid = as_int64(v)
        elif wt == LEN and fn in _FEATURES:
            if oneof is not None:
                raise _Fallback("more than one feature_data field")
            oneof, inner = fn, (vs, ve)
    if oneof is None:
        return None
    _, pfield, repeated, tfield, known = _FEATURES[oneof]
    subtype, pts, point = 0, [], None
    for fn, wt, vs, ve, v in _fields(buf, *inner):
        if fn == pfield and wt == LEN:
            if repeated:
                pts.append(_decode_msg_py(buf, vs, ve, _MAP_POINT, [0.0] * 3))
            else:  # a singular message field seen twice is merged
                point = _decode_msg_py(buf, vs, ve, _MAP_POINT, point or [0.0] * 3)
        elif fn == tfield and wt == VARINT and as_int32(v) in known:
            subtype = as_int32(v)
    if point is not None:
        pts = [point]
    return fid, oneof, subtype, np.array(pts, np.float64).reshape(-1, 3)


def _roadmap(buf, arr, spans) -> RoadMap:
    """Map features: headers, leading type field and the points run of every feature are
    decoded in vectorised passes; stop signs and anything irregular take ``_feature_py``."""
    if not spans:
        return RoadMap.empty()
    fid, tag, inner, end, ok = _feature_headers(arr, spans)
    ptag, ttag = _PTAG_LUT[tag], _TTAG_LUT[tag]
    first, pok, (subtype,) = _prefix_walk(arr, inner, end, ptag, [(ttag, _TMAX_LUT[tag])])
    fast = ok & pok & _REPEATED_LUT[tag] & (first < end)
    kind = _KIND_LUT[tag]
    fi = np.flatnonzero(fast)
    counts, fblock, slow = _point_runs(buf, arr, first[fi], end[fi], ptag[fi], ttag[fi],
                                       _TMAX_LUT[tag[fi]], subtype, fi)
    points_of = np.zeros(len(spans), np.int64)
    points_of[fi] = counts
    keep = fast.copy()
    small: dict[int, np.ndarray] = {}
    for i in np.flatnonzero(~fast).tolist() + slow:
        res = _feature_py(buf, *spans[i])
        if res is None:
            continue
        fid[i], oneof, subtype[i], small[i] = res
        kind[i] = _FEATURES[oneof][0]
        keep[i] = True
        points_of[i] = small[i].shape[0]
    offsets = np.zeros(int(keep.sum()) + 1, np.int64)
    np.cumsum(points_of[keep], out=offsets[1:])
    return RoadMap(
        points=_assemble_points(fblock, small, points_of),
        offsets=offsets,
        feature_ids=fid[keep],
        kinds=kind[keep].astype(np.int8),
        subtypes=subtype[keep].astype(np.int8),
    )


def _assemble_points(run_block, small: dict, counts: np.ndarray) -> np.ndarray:
    """Points in feature order: ``run_block`` holds the vectorised features' points in
    order, so it is copied in slices around the (few) features decoded in Python."""
    chunks, taken, seen = [], 0, 0
    for f in sorted(small):
        upto = int(counts[:f].sum()) - seen  # run points before feature f
        if upto > taken:
            chunks.append(run_block[taken:upto])
            taken = upto
        chunks.append(small[f])
        seen += small[f].shape[0]
    if run_block is not None and taken < run_block.shape[0]:
        chunks.append(run_block[taken:])
    return np.concatenate(chunks) if chunks else np.zeros((0, 3), np.float64)


def _point_runs(buf, arr, start, end, ptag, ttag, tmax, subtype, fi):
    """Decode the leading run of same-layout point records of every feature at once, then
    check each feature's remaining fields with a tight skip loop (updating ``subtype`` if a
    type field follows the points).

    Returns (points per feature, xyz [M, 3] of the regular features' points in order, the
    feature indices (``fi`` values) whose points are irregular and need the Python path).
    """
    counts = np.zeros(start.size, np.int64)
    if start.size == 0:
        return counts, None, []
    p0 = int(start[0])
    if buf[p0 + 1] >= 0x80:
        raise _Fallback("map point longer than 127 bytes")
    size = 2 + buf[p0 + 1]
    eq_off, eq_val, cont, fin, values = _layout(buf, p0 + 2, p0 + size, _MAP_POINT, p0)
    eq_off.append(1)
    eq_val.append(buf[p0 + 1])
    nmax = (end - start) // size
    total = int(nmax.sum())
    seg = np.repeat(np.arange(start.size), nmax)
    first = np.cumsum(nmax) - nmax
    local = np.arange(total) - first[seg]
    recs = _records_at(buf, start[seg] + local * size, size)
    rows = recs.view(np.uint8).reshape(total, size)
    ok = _layout_ok(rows, eq_off, eq_val, cont, fin) & (rows[:, 0] == ptag[seg])
    run = np.zeros(start.size, np.int64)
    has = nmax > 0
    if total:
        run[has] = np.minimum.reduceat(np.where(ok, nmax[seg], local), first[has])
    tail = start + run * size
    slow = []
    for j in np.flatnonzero((tail < end) | (run == 0)).tolist():  # fields after the points
        p, e, pt, tt = int(tail[j]), int(end[j]), int(ptag[j]), int(ttag[j])
        watch = _WATCH[pt, tt]
        while run[j] and p < e:
            p = _skip_to(buf, p, e, watch)
            if p >= e:
                break
            if buf[p] == pt:
                run[j] = 0  # more points after other fields: the Python path
            else:
                v, p = read_varint(buf, p + 1)
                if 0 <= as_int32(v) <= tmax[j]:
                    subtype[fi[j]] = as_int32(v)
        if run[j] == 0:
            slow.append(int(fi[j]))
    keep = local < run[seg]
    fblock, _ = _fill_block(recs[keep], values, 3, 0)
    return run, fblock, slow


_WATCH = {(int(p), int(t)): frozenset((int(p), int(t)))
          for p, t in zip(_PTAG_LUT.tolist(), _TTAG_LUT.tolist()) if p >= 0}


# ----------------------------------------------------------------- traffic signals
def _lights(buf, arr, spans) -> TrafficLights:
    spans = spans[:NUM_STEPS]
    if not spans:
        return TrafficLights.empty(0)
    tag = _tag_byte(1, LEN)
    rec: list[int] = []
    counts = []
    for s, e in spans:
        before = len(rec)
        stop = _chain_py(buf, s, e, tag, rec)
        if stop < e:
            return _lights_py(buf, spans)  # anything but a plain run of lane states
        counts.append(len(rec) - before)
    rec_a = np.array(rec, np.int64)
    flat = np.zeros((rec_a.size, 3), np.float64)
    ints = np.zeros((rec_a.size, 2), np.int64)
    _decode_lane_states(buf, arr, rec_a, flat, ints)
    counts_a = np.array(counts, np.int64)
    out = TrafficLights.empty(int(counts_a.max()))
    par = np.repeat(np.arange(len(spans)), counts_a)
    slot = np.arange(rec_a.size) - np.repeat(np.cumsum(counts_a) - counts_a, counts_a)
    out.lane_ids[par, slot] = ints[:, 0]
    out.states[par, slot] = ints[:, 1]
    out.stop_points[par, slot] = flat
    out.valid[par, slot] = True
    return out


def _lights_py(buf, spans) -> TrafficLights:
    rows = [[_decode_msg_py(buf, vs, ve, _LANE_STATE, [0, 0, 0.0, 0.0, 0.0])
             for fn, wt, vs, ve, _ in _fields(buf, s, e) if fn == 1 and wt == LEN]
            for s, e in spans]
    out = TrafficLights.empty(max(len(r) for r in rows))
    for t, r in enumerate(rows):
        for j, (lane, state, x, y, z) in enumerate(r):
            out.lane_ids[t, j], out.states[t, j] = lane, state
            out.stop_points[t, j] = (x, y, z)
            out.valid[t, j] = True
    return out


def _decode_lane_states(buf, arr, rec, flat, ints):
    """Lane states: lane id and state into ``ints`` [M, 2], stop point into ``flat`` [M, 3]."""
    spec = {1: ("i64", 0), 2: _LANE_STATE[2], 3: (("msg", _MAP_POINT), 0)}
    _decode_records(buf, arr, rec, spec, flat, ints)


# ------------------------------------------------------------------------ top level
def parse_fast(data: bytes, source: str = "", record_index: int = -1,
               tracks_only: bool = False) -> Scenario:
    """Scenario proto bytes -> Scenario (unvalidated). Identical to ``parse_reference``
    (``tracks_only``: without map and signals)."""
    try:
        return _parse(data, source, record_index, tracks_only)
    except (_Fallback, WireError, IndexError):
        from .reference import parse_reference  # noqa: PLC0415

        return parse_reference(data, source, record_index)


def _top_level(buf: bytes):
    """One tight pass over the Scenario's top-level fields: spans of the repeated messages
    (tracks 2, dynamic states 7, map features 8, tracks to predict 11), the other LEN
    fields, and the varints, each in order."""
    spans: dict[int, list] = {2: [], 7: [], 8: [], 11: []}
    other, varints = [], []
    pos, end = 0, len(buf)
    while pos < end:
        tag = buf[pos]
        if tag >= 0x80:
            raise _Fallback("two-byte top-level tag")
        pos += 1
        wt = tag & 7
        if wt == LEN:
            n = buf[pos]
            if n < 0x80:
                pos += 1
            else:
                n, pos = read_varint(buf, pos)
            lst = spans.get(tag >> 3)
            if lst is not None:
                lst.append((pos, pos + n))
            else:
                other.append((tag >> 3, pos, pos + n))
            pos += n
        elif wt == FIXED64:
            pos += 8
        elif wt == VARINT:
            v, pos = read_varint(buf, pos)
            varints.append((tag >> 3, v))
        elif wt == FIXED32:
            pos += 4
        else:
            raise _Fallback(f"wire type {wt}")
    if pos != end:
        raise WireError("the last top-level field runs past the end of the record")
    return spans, other, varints


def _parse(buf: bytes, source: str, record_index: int, tracks_only: bool = False) -> Scenario:
    arr = np.frombuffer(buf, np.uint8)
    sid, sdc, current = "", -1, None
    interest: list[int] = []
    spans, other, varints = _top_level(buf)
    tracks, dyn, feats, preds = spans[2], spans[7], spans[8], spans[11]
    for fn, s, e in other:
        if fn == 5:
            sid = buf[s:e].decode("utf-8")
        elif fn == 4:  # packed objects_of_interest
            p = s
            while p < e:
                x, p = read_varint(buf, p)
                interest.append(as_int32(x))
    for fn, v in varints:
        if fn == 6:
            sdc = as_int32(v)
        elif fn == 10:
            current = as_int32(v)
        elif fn == 4:
            interest.append(as_int32(v))
    if current is not None:
        check_current_index(current)
    ids, types, states, counts = _tracks(buf, arr, tracks)
    check_steps(counts, ids)
    pidx, pdiff = [], []
    for s, e in preds:
        ti, d = 0, 0
        for fn, wt, _, _, v in _fields(buf, s, e):
            if wt == VARINT and fn == 1:
                ti = as_int32(v)
            elif wt == VARINT and fn == 2 and as_int32(v) in _DIFFICULTIES:
                d = as_int32(v)
        pidx.append(ti)
        pdiff.append(d)
    return Scenario(
        scenario_id=sid,
        track_ids=ids,
        object_types=types,
        states=states,  # canonical already: invalid states are zero-filled as decoded
        predict_indices=np.array(pidx, np.int32),
        predict_difficulty=np.array(pdiff, np.int8),
        sdc_index=sdc,
        interest_ids=np.array(interest, np.int64),
        roadmap=RoadMap.empty() if tracks_only else _roadmap(buf, arr, feats),
        lights=TrafficLights.empty() if tracks_only else _lights(buf, arr, dyn),
        source=source,
        record_index=record_index,
    )
