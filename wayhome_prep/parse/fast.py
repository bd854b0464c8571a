"""Scenario proto bytes -> Scenario with a vectorised wire-format decoder.

Why: protobuf attribute access costs 0.7-1.9 us per ObjectState (7-30 ms per scenario);
the bytes of the 91 x N states and of the map points are so regular that numpy can
decode them in one pass. The result is identical, array for array, to the reference path
(``reference.py``; a hypothesis test proves it, including shuffled field orders, absent
fields and unknown enum values).

How (the generic machinery is in ``records.py``):
1. One tight Python pass over the top-level fields; the headers of all tracks and map
   features (ids, types, where the states / points begin) in vectorised passes.
2. Follow the 91 states of every track with numpy, one step for all tracks at once; the
   lane states of the signal steps with a tight Python loop.
3. Decode every state with the layout of the most common record (the full, valid one)
   through strided views, check each record's tag bytes against it, and decode the others
   by their own layouts, so any mix of field orders and presences decodes exactly.
4. Map points: the run of equal-layout point records of every feature is found in one
   vectorised pass; anything irregular (a point without z, a second polyline field later
   in the message, ...) is decoded by the generic Python path for that feature only.
Anything the decoder does not expect at all (groups, a repeated oneof, two-byte tags)
raises ``Fallback`` and the whole record goes through the reference path.
"""

from __future__ import annotations

import numpy as np

from ..scenario import RoadMap, Scenario, TrafficLights, canonical_states
from ..womd import NUM_STEPS, MapKind
from .common import check_current_index, check_steps
from .records import (
    Fallback,
    chain91,
    chain_py,
    decode_msg_py,
    decode_records,
    fill_block,
    layout,
    layout_ok,
    nonzero_flag,
    prefix_walk,
    records_at,
    skip_to,
    tag_byte,
    vvarint,
)
from .wire import FIXED32, FIXED64, LEN, VARINT, WireError, as_int32, as_int64, fields, read_varint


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


def _decode_states(buf: bytes, arr: np.ndarray, rec: np.ndarray, out: np.ndarray) -> None:
    """ObjectState records at ``rec`` into the zeroed ``out`` [M, 10]; invalid states stay 0.

    One pass decodes every record with the layout of the most common record length (the
    full, valid state) straight into ``out``; rows that do not have that layout are zeroed
    and decoded by ``decode_records`` (invalid states: only their layout is checked)."""
    if rec.size == 0:
        return
    lengths = arr[rec + 1]
    main = int(np.argmax(np.bincount(lengths)))
    size = main + 2
    fits = rec + size <= arr.size
    cand = np.flatnonzero((lengths == main) & fits)
    if cand.size == 0:
        decode_records(buf, arr, rec, _OBJECT_STATE, out, zero_unless=VALID_COL)
        return
    recs = records_at(buf, np.where(fits, rec, 0), size)
    first = int(rec[cand[0]])
    eq_off, eq_val, cont, fin, values = layout(buf, first + 2, first + size, _OBJECT_STATE, first)
    rows = recs.view(np.uint8).reshape(-1, size)
    ok = fits & (lengths == main) & layout_ok(rows, eq_off + [0], eq_val + [buf[first]], cont, fin)
    with np.errstate(invalid="ignore", over="ignore"):  # rows of other layouts hold garbage
        fill_block(recs, values, out.shape[1], 0, fblock=out)
    out[~(ok & nonzero_flag(rows, values, VALID_COL))] = 0.0
    rest = np.flatnonzero(~ok)
    if rest.size:  # other layouts (mostly invalid states: only checked, left zero)
        decode_records(buf, arr, rec[rest], _OBJECT_STATE, out, zero_unless=VALID_COL, out_rows=rest)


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
    first_state, ok, (ids[:], types[:]) = prefix_walk(
        arr, starts, ends, tag_byte(3, LEN),
        [(tag_byte(1, VARINT), None), (tag_byte(2, VARINT), max(_OBJECT_TYPES))])
    for i in np.flatnonzero(~ok).tolist():  # unusual headers: Python
        s, e = spans[i]
        first_state[i] = e
        for fn, wt, vs, ve, v in fields(buf, s, e):
            if fn == 3 and wt == LEN:
                first_state[i] = _tag_start(buf, vs)
                break
            _track_scalar(fn, wt, v, i, ids, types)
    rec, stop, fast = chain91(arr, first_state, ends, tag_byte(3, LEN))
    for i in np.flatnonzero(fast & (stop < ends)):  # fields after the run of states
        for fn, wt, vs, ve, v in fields(buf, int(stop[i]), int(ends[i])):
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
    return p - 1  # one-byte tags only (tag_byte checks the fields we chain)


def _track_scalar(fn, wt, v, i, ids, types):
    if wt != VARINT:
        return
    if fn == 1:
        ids[i] = as_int32(v)
    elif fn == 2 and as_int32(v) in _OBJECT_TYPES:
        types[i] = as_int32(v)


def _track_py(buf, s, e):
    tid, ttype, rows = 0, 0, []
    for fn, wt, vs, ve, v in fields(buf, s, e):
        if fn == 3 and wt == LEN:
            rows.append(decode_msg_py(buf, vs, ve, _OBJECT_STATE, [0.0] * 10))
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
    _tb = tag_byte(_fn, LEN)
    _ONEOF_LUT[_tb], _KIND_LUT[_tb], _REPEATED_LUT[_tb] = _fn, int(_k), _rep
    _PTAG_LUT[_tb] = tag_byte(_p, LEN)
    if _t:
        _TTAG_LUT[_tb], _TMAX_LUT[_tb] = tag_byte(_t, VARINT), max(_known)


def _feature_headers(arr, spans):
    """All MapFeature headers at once, for the usual ``id | oneof`` layout:
    (ids, oneof tag byte, inner start, inner end, ok) arrays; ok False -> Python."""
    s, e = (np.array(c, np.int64) for c in zip(*spans))
    fid, n1, ok = vvarint(arr, s + 1, 5)
    ok &= arr[s] == tag_byte(1, VARINT)
    p = s + 1 + n1
    tag = arr[np.minimum(p, arr.size - 1)]
    size, n2, ok2 = vvarint(arr, p + 1, 4)
    inner = p + 1 + n2
    ok &= ok2 & (_ONEOF_LUT[tag] > 0) & (inner + size == e)
    return fid, tag, inner, e, ok


def _feature_py(buf: bytes, pos: int, end: int):
    """The generic path for one MapFeature: (id, oneof field, subtype, xyz rows), or None
    when it has no feature_data (the reference path drops those too)."""
    fid, oneof, inner = 0, None, (0, 0)
    for fn, wt, vs, ve, v in fields(buf, pos, end):
        if fn == 1 and wt == VARINT:
            fid = as_int64(v)
        elif wt == LEN and fn in _FEATURES:
            if oneof is not None:
                raise Fallback("more than one feature_data field")
            oneof, inner = fn, (vs, ve)
    if oneof is None:
        return None
    _, pfield, repeated, tfield, known = _FEATURES[oneof]
    subtype, pts, point = 0, [], None
    for fn, wt, vs, ve, v in fields(buf, *inner):
        if fn == pfield and wt == LEN:
            if repeated:
                pts.append(decode_msg_py(buf, vs, ve, _MAP_POINT, [0.0] * 3))
            else:  # a singular message field seen twice is merged
                point = decode_msg_py(buf, vs, ve, _MAP_POINT, point or [0.0] * 3)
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
    first, pok, (subtype,) = prefix_walk(arr, inner, end, ptag, [(ttag, _TMAX_LUT[tag])])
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
        raise Fallback("map point longer than 127 bytes")
    size = 2 + buf[p0 + 1]
    eq_off, eq_val, cont, fin, values = layout(buf, p0 + 2, p0 + size, _MAP_POINT, p0)
    eq_off.append(1)
    eq_val.append(buf[p0 + 1])
    nmax = (end - start) // size
    total = int(nmax.sum())
    seg = np.repeat(np.arange(start.size), nmax)
    first = np.cumsum(nmax) - nmax
    local = np.arange(total) - first[seg]
    recs = records_at(buf, start[seg] + local * size, size)
    rows = recs.view(np.uint8).reshape(total, size)
    ok = layout_ok(rows, eq_off, eq_val, cont, fin) & (rows[:, 0] == ptag[seg])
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
            p = skip_to(buf, p, e, watch)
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
    fblock, _ = fill_block(recs[keep], values, 3, 0)
    return run, fblock, slow


_WATCH = {(int(p), int(t)): frozenset((int(p), int(t)))
          for p, t in zip(_PTAG_LUT.tolist(), _TTAG_LUT.tolist()) if p >= 0}


# ----------------------------------------------------------------- traffic signals
def _lights(buf, arr, spans) -> TrafficLights:
    spans = spans[:NUM_STEPS]
    if not spans:
        return TrafficLights.empty(0)
    tag = tag_byte(1, LEN)
    rec: list[int] = []
    counts = []
    for s, e in spans:
        before = len(rec)
        stop = chain_py(buf, s, e, tag, rec)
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
    rows = [[decode_msg_py(buf, vs, ve, _LANE_STATE, [0, 0, 0.0, 0.0, 0.0])
             for fn, wt, vs, ve, _ in fields(buf, s, e) if fn == 1 and wt == LEN]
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
    decode_records(buf, arr, rec, spec, flat, ints)


# ------------------------------------------------------------------------ top level
def parse_fast(data: bytes, source: str = "", record_index: int = -1,
               tracks_only: bool = False) -> Scenario:
    """Scenario proto bytes -> Scenario (unvalidated). Identical to ``parse_reference``
    (``tracks_only``: without map and signals)."""
    try:
        return _parse(data, source, record_index, tracks_only)
    except (Fallback, WireError, IndexError):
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
            raise Fallback("two-byte top-level tag")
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
            raise Fallback(f"wire type {wt}")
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
        for fn, wt, _, _, v in fields(buf, s, e):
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
