"""WOMD tf.Example -> Scenario, with a hand-written ``tf.train.Example`` decoder.

No TensorFlow: ``Example{1: Features{1: map<string, Feature>}}`` is decoded directly, packed
float lists through ``np.frombuffer`` (a test checks it against ``tf.train.Example``).
Agent slots whose id is -1 and that are never valid are padding and are dropped; the
remaining slots keep their order, so tracks to predict (which WOMD puts first) come first.
"""

from __future__ import annotations

import numpy as np

from ..errors import ScenarioError
from ..scenario import RoadMap, Scenario, TrafficLights, canonical_states
from ..womd import (
    EXAMPLE_PAST_STEPS,
    EXAMPLE_ROADGRAPH_CODES,
    NUM_STEPS,
)
from .wire import FIXED32, LEN, VARINT, WireError, as_int64, decode_packed_varints, fields

_BYTES, _FLOAT, _INT64 = 1, 2, 3


def decode_example(buf: bytes) -> dict[str, np.ndarray | list[bytes]]:
    """tf.Example bytes -> {key: float32 array | int64 array | list of bytes}."""
    out: dict[str, np.ndarray | list[bytes]] = {}
    for fn, wt, s, e, _ in fields(buf, 0, len(buf)):
        if fn != 1 or wt != LEN:
            continue  # Example has only `features`
        for efn, ewt, es, ee, _ in fields(buf, s, e):
            if efn != 1 or ewt != LEN:
                continue
            key, value = None, None
            for kfn, kwt, ks, ke, _ in fields(buf, es, ee):
                if kfn == 1 and kwt == LEN:
                    key = buf[ks:ke].decode("utf-8", "replace")
                elif kfn == 2 and kwt == LEN:
                    value = _decode_feature(buf, ks, ke)
            if key is not None:
                out[key] = value if value is not None else np.zeros(0, np.float32)
    return out


def _decode_feature(buf: bytes, start: int, stop: int):
    value = None
    for fn, wt, fs, fe, _ in fields(buf, start, stop):
        if wt != LEN:
            continue
        if fn == _BYTES:
            value = [buf[s:e] for f, w, s, e, _ in fields(buf, fs, fe) if f == 1 and w == LEN]
        elif fn == _FLOAT:
            parts = []
            for f, w, s, e, _ in fields(buf, fs, fe):
                if f != 1:
                    continue
                if w == LEN:  # packed
                    if (e - s) % 4:
                        raise WireError("packed float list length is not a multiple of 4")
                    parts.append(np.frombuffer(buf, "<f4", (e - s) // 4, s))
                elif w == FIXED32:
                    parts.append(np.frombuffer(buf, "<f4", 1, s))
            value = np.concatenate(parts).astype(np.float32) if parts else np.zeros(0, np.float32)
        elif fn == _INT64:
            parts = []
            for f, w, s, e, v in fields(buf, fs, fe):
                if f != 1:
                    continue
                if w == LEN:
                    parts.append(decode_packed_varints(buf, s, e))
                elif w == VARINT:
                    parts.append(np.array([as_int64(v)], np.int64))
            value = np.concatenate(parts) if parts else np.zeros(0, np.int64)
    return value


def looks_like_example(buf: bytes) -> bool:
    """True when the record decodes as a tf.Example with WOMD keys."""
    try:
        feats = decode_example(buf)
    except (WireError, IndexError, UnicodeDecodeError):
        return False
    return "state/current/x" in feats or "roadgraph_samples/xyz" in feats


class _Features:
    """Typed access to a decoded feature dict, with errors that name the key."""

    def __init__(self, feats: dict):
        self.f = feats

    def get(self, key: str, kind: str, shape: tuple[int, ...], required: bool = True):
        if key not in self.f:
            if required:
                raise ScenarioError(f"tf.Example feature {key!r} is missing")
            return None
        v = self.f[key]
        if kind == "bytes":
            if not isinstance(v, list):
                raise ScenarioError(f"tf.Example feature {key!r}: expected a bytes list")
            return v
        want = np.float32 if kind == "float" else np.int64
        if not isinstance(v, np.ndarray) or (v.dtype != want and v.size):
            raise ScenarioError(f"tf.Example feature {key!r}: expected a {kind} list")
        size = int(np.prod(shape)) if shape else v.size
        if shape and -1 in shape:
            known = -int(np.prod(shape))
            if v.size % known:
                raise ScenarioError(f"tf.Example feature {key!r}: {v.size} values, not a multiple of {known}")
            return v.astype(want, copy=False).reshape(shape)
        if v.size != size:
            raise ScenarioError(
                f"tf.Example feature {key!r}: {v.size} values, expected {size} "
                f"(shape {list(shape)})"
            )
        return v.astype(want, copy=False).reshape(shape)


_STATE_KEYS = (("x", "float"), ("y", "float"), ("z", "float"), ("length", "float"),
               ("width", "float"), ("height", "float"), ("bbox_yaw", "float"),
               ("velocity_x", "float"), ("velocity_y", "float"), ("valid", "int"))


def _agent_states(ft: _Features, slots: int) -> np.ndarray:
    """float64 [slots, 91, 10] from past / current / future."""
    parts = []
    for period, steps in (("past", EXAMPLE_PAST_STEPS), ("current", 1), ("future", None)):
        cols = []
        for name, kind in _STATE_KEYS:
            key = f"state/{period}/{name}"
            if steps is None:
                v = ft.get(key, kind, (slots, -1))
            else:
                v = ft.get(key, kind, (slots, steps))
            cols.append(v.astype(np.float64))
        parts.append(np.stack(cols, axis=-1))
    states = np.concatenate(parts, axis=1)
    if states.shape[1] != NUM_STEPS:
        raise ScenarioError(
            f"tf.Example agents have {states.shape[1]} steps (past + current + future), "
            f"WOMD has {NUM_STEPS}"
        )
    return states


def _roadmap(ft: _Features) -> RoadMap:
    xyz = ft.get("roadgraph_samples/xyz", "float", (-1, 3), required=False)
    if xyz is None or xyz.shape[0] == 0:
        return RoadMap.empty()
    n = xyz.shape[0]  # 20000 before WOMD v1.2, 30000 from v1.2: taken from the data
    code = ft.get("roadgraph_samples/type", "int", (n,))
    fid = ft.get("roadgraph_samples/id", "int", (n,))
    valid = ft.get("roadgraph_samples/valid", "int", (n,)) > 0
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        return RoadMap.empty()
    codes = code[idx]
    unknown = ~np.isin(codes, list(EXAMPLE_ROADGRAPH_CODES))
    if unknown.any():
        j = int(idx[np.argmax(unknown)])
        raise ScenarioError(f"roadgraph_samples/type: unknown code {int(code[j])} at sample {j}")
    # A polyline is a run of consecutive valid samples sharing an id (and a type).
    brk = np.ones(idx.size, bool)
    brk[1:] = (np.diff(idx) != 1) | (fid[idx[1:]] != fid[idx[:-1]]) | (codes[1:] != codes[:-1])
    starts = np.flatnonzero(brk)
    lut_kind = np.full(21, -1, np.int8)
    lut_sub = np.zeros(21, np.int8)
    for c, (k, t) in EXAMPLE_ROADGRAPH_CODES.items():
        lut_kind[c], lut_sub[c] = int(k), t
    first = codes[starts]
    return RoadMap(
        points=xyz[idx].astype(np.float64),
        offsets=np.append(starts, idx.size).astype(np.int64),
        feature_ids=fid[idx[starts]].astype(np.int64),
        kinds=lut_kind[first],
        subtypes=lut_sub[first],
    )


_LIGHT_PERIODS = (("past", EXAMPLE_PAST_STEPS), ("current", 1),
                  ("future", NUM_STEPS - EXAMPLE_PAST_STEPS - 1))


def _lights(ft: _Features) -> TrafficLights:
    """traffic_light_state/{past,current,future}/* [T, 16] -> TrafficLights [91, 16].

    A period that is absent (some WOMD versions have no future lights) stays invalid.
    Slots that are never valid at the end are dropped, as in the Scenario format, where a
    step lists only its signals.
    """
    blocks = []
    for period, steps in _LIGHT_PERIODS:
        key = f"traffic_light_state/{period}"
        valid = ft.get(f"{key}/valid", "int", (steps, -1), required=False)
        if valid is None or valid.size == 0:
            blocks.append(None)
            continue
        shape = valid.shape
        xyz = np.stack([ft.get(f"{key}/{c}", "float", shape) for c in "xyz"], axis=-1)
        blocks.append((valid > 0, ft.get(f"{key}/id", "int", shape),
                       ft.get(f"{key}/state", "int", shape), xyz))
    out = TrafficLights.empty(max((b[0].shape[1] for b in blocks if b), default=0))
    t = 0
    for (_, steps), block in zip(_LIGHT_PERIODS, blocks):
        if block is not None:
            valid, ids, state, xyz = block
            rows, w = slice(t, t + steps), valid.shape[1]
            out.valid[rows, :w] = valid
            out.lane_ids[rows, :w] = np.where(valid, ids, 0)
            out.states[rows, :w] = np.where(valid, state, 0)
            out.stop_points[rows, :w] = np.where(valid[..., None], xyz, 0.0)
        t += steps
    used = np.flatnonzero(out.valid.any(axis=0))
    width = int(used[-1]) + 1 if used.size else 0
    return TrafficLights(out.lane_ids[:, :width].copy(), out.states[:, :width].copy(),
                         out.stop_points[:, :width].copy(), out.valid[:, :width].copy())


def scenario_from_features(feats: dict, source: str = "", record_index: int = -1,
                           tracks_only: bool = False) -> Scenario:
    """Decoded tf.Example features -> Scenario (unvalidated)."""
    ft = _Features(feats)
    ids_f = ft.get("state/id", "float", (-1,))
    slots = ids_f.shape[0]
    states = _agent_states(ft, slots)
    types_f = ft.get("state/type", "float", (slots,))
    predict = ft.get("state/tracks_to_predict", "int", (slots,))
    difficulty = ft.get("state/difficulty_level", "int", (slots,), required=False)
    if difficulty is None:
        difficulty = np.zeros(slots, np.int64)
    is_sdc = ft.get("state/is_sdc", "int", (slots,), required=False)
    interest = ft.get("state/objects_of_interest", "int", (slots,), required=False)
    sid = ft.get("scenario/id", "bytes", ())
    if len(sid) != 1:
        raise ScenarioError(f"tf.Example feature 'scenario/id': {len(sid)} values, expected 1")

    valid = states[:, :, 9] > 0
    keep = (ids_f != -1) | valid.any(axis=1)
    slot_to_track = np.cumsum(keep) - 1
    pred_slots = np.flatnonzero((predict > 0) & keep)
    sdc_slots = np.flatnonzero((is_sdc > 0) & keep) if is_sdc is not None else np.zeros(0, int)
    interest_slots = np.flatnonzero(interest > 0) if interest is not None else np.zeros(0, int)
    types = types_f[keep]
    bad = (types < 0) | (types > 4) | (types != np.round(types))
    if bad.any():
        raise ScenarioError(f"state/type: value {float(types[np.argmax(bad)])} is not a Waymo object type")
    return Scenario(
        scenario_id=sid[0].decode("ascii", "replace"),
        track_ids=ids_f[keep].astype(np.int64),
        object_types=types.astype(np.int8),
        states=canonical_states(states[keep]),
        predict_indices=slot_to_track[pred_slots].astype(np.int32),
        predict_difficulty=difficulty[pred_slots].astype(np.int8),
        sdc_index=int(slot_to_track[sdc_slots[0]]) if sdc_slots.size else -1,
        interest_ids=ids_f[interest_slots].astype(np.int64),
        roadmap=RoadMap.empty() if tracks_only else _roadmap(ft),
        lights=TrafficLights.empty() if tracks_only else _lights(ft),
        source=source,
        record_index=record_index,
    )


def parse_example(data: bytes, source: str = "", record_index: int = -1,
                  tracks_only: bool = False) -> Scenario:
    return scenario_from_features(decode_example(data), source, record_index, tracks_only)
