"""Scenario -> bytes of either WOMD format (for ``synth``, tests and benchmarks).

A hand-written encoder, no protobuf runtime and no TensorFlow: the bytes follow the WOMD
protos exactly (tests parse them with ``scenario_pb2`` and ``tf.train.Example``), and the
field order / presence of ObjectState records can be varied to exercise the decoders.
Values written to tf.Example are float32: a Scenario whose values are float32-representable
(the builder's are) survives both formats exactly.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from ..scenario import Scenario
from ..womd import (
    CURRENT_STEP,
    EXAMPLE_AGENT_SLOTS,
    EXAMPLE_CODE_FROM_KIND,
    EXAMPLE_PAST_STEPS,
    NUM_STEPS,
    MapKind,
)

# ----------------------------------------------------------------- wire primitives


def varint(v: int) -> bytes:
    v &= (1 << 64) - 1
    out = bytearray()
    while v >= 0x80:
        out.append((v & 0x7F) | 0x80)
        v >>= 7
    out.append(v)
    return bytes(out)


def field_varint(fn: int, v: int) -> bytes:
    return varint(fn << 3) + varint(v)


def field_bytes(fn: int, payload: bytes) -> bytes:
    return varint(fn << 3 | 2) + varint(len(payload)) + payload


def field_double(fn: int, v: float) -> bytes:
    return varint(fn << 3 | 1) + struct.pack("<d", v)


def field_float(fn: int, v: float) -> bytes:
    return varint(fn << 3 | 5) + struct.pack("<f", v)


def packed_varints(values: np.ndarray) -> bytes:
    """int64 values -> concatenated varints (vectorised; negatives take 10 bytes)."""
    v = np.asarray(values, np.int64).view(np.uint64).ravel()
    if v.size == 0:
        return b""
    k = np.arange(10, dtype=np.uint64)
    nbytes = 1 + ((v[:, None] >> (7 * k[1:])) > 0).sum(axis=1)
    groups = ((v[:, None] >> (7 * k)) & 0x7F).astype(np.uint8)
    more = k[None, :].astype(np.int64) < (nbytes[:, None] - 1)
    groups[more] |= 0x80
    return groups[k[None, :].astype(np.int64) < nbytes[:, None]].tobytes()


# --------------------------------------------------------------- Scenario protos

# ObjectState: field number, state column, struct format ("d" double, "f" float)
_STATE_FIELDS = ((2, 0, "d"), (3, 1, "d"), (4, 2, "d"), (5, 3, "f"), (6, 4, "f"),
                 (7, 5, "f"), (8, 6, "f"), (9, 7, "f"), (10, 8, "f"))
_STATE_VALID = 11


def _state_dtype(order: Sequence[int]):
    """Structured dtype of a full ObjectState record (tag | len | fields in ``order``)."""
    names, formats, offsets = ["tag", "len"], ["u1", "u1"], [0, 1]
    off = 2
    by_fn = {fn: (col, f) for fn, col, f in _STATE_FIELDS}
    for fn in order:
        if fn == _STATE_VALID:
            names += ["t11", "valid"]
            formats += ["u1", "u1"]
            offsets += [off, off + 1]
            off += 2
            continue
        col, f = by_fn[fn]
        names += [f"t{fn}", f"v{fn}"]
        formats += ["u1", "<f8" if f == "d" else "<f4"]
        offsets += [off, off + 1]
        off += 9 if f == "d" else 5
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": off})


def encode_states(states: np.ndarray, order: Sequence[int] | None = None,
                  invalid_z: float = -1.0) -> list[bytes]:
    """Per track, the bytes of its 91 ObjectState fields (``1a len payload`` each).

    Valid states carry every field (in ``order``, default by field number); invalid ones,
    like WOMD's, only ``center_z`` (= ``invalid_z``) and ``valid: false``.
    """
    order = list(order or [fn for fn, _, _ in _STATE_FIELDS] + [_STATE_VALID])
    dt = _state_dtype(order)
    n = states.shape[0]
    recs = np.zeros(n * NUM_STEPS, dt)
    flat = states.reshape(-1, states.shape[-1])
    recs["tag"] = 0x1A
    recs["len"] = dt.itemsize - 2
    by_fn = {fn: (col, f) for fn, col, f in _STATE_FIELDS}
    for fn in order:
        if fn == _STATE_VALID:
            recs["t11"] = _STATE_VALID << 3
            recs["valid"] = 1
        else:
            col, f = by_fn[fn]
            recs[f"t{fn}"] = fn << 3 | (1 if f == "d" else 5)
            recs[f"v{fn}"] = flat[:, col]
    full = recs.tobytes()
    size = dt.itemsize
    invalid = b"\x1a\x0b" + field_double(4, invalid_z) + field_varint(_STATE_VALID, 0)
    valid = flat[:, 9] > 0
    out = []
    for t in range(n):
        parts = []
        for k in range(NUM_STEPS):
            i = t * NUM_STEPS + k
            parts.append(full[i * size : (i + 1) * size] if valid[i] else invalid)
        out.append(b"".join(parts))
    return out


def _map_point(p) -> bytes:
    return field_double(1, float(p[0])) + field_double(2, float(p[1])) + field_double(3, float(p[2]))


_POINT = np.dtype({"names": ["tag", "len", "tx", "x", "ty", "y", "tz", "z"],
                   "formats": ["u1", "u1", "u1", "<f8", "u1", "<f8", "u1", "<f8"],
                   "offsets": [0, 1, 2, 3, 11, 12, 20, 21], "itemsize": 29})


def _points(fn: int, pts: np.ndarray) -> bytes:
    """Repeated MapPoint field ``fn``: fixed 29-byte records, written in one numpy pass."""
    rec = np.zeros(len(pts), _POINT)
    rec["tag"], rec["len"] = fn << 3 | 2, 27
    rec["tx"], rec["ty"], rec["tz"] = 0x09, 0x11, 0x19
    if len(pts):
        rec["x"], rec["y"], rec["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    return rec.tobytes()


def _map_feature(fid: int, kind: int, subtype: int, pts: np.ndarray) -> bytes:
    kind = MapKind(kind)
    if kind == MapKind.LANE:
        inner = field_varint(2, subtype) + _points(8, pts)
        oneof = 3
    elif kind in (MapKind.ROAD_LINE, MapKind.ROAD_EDGE):
        inner = field_varint(1, subtype) + _points(2, pts)
        oneof = 4 if kind == MapKind.ROAD_LINE else 5
    elif kind == MapKind.STOP_SIGN:
        inner = field_bytes(2, _map_point(pts[0])) if len(pts) else b""
        oneof = 7
    else:
        inner = _points(1, pts)
        oneof = {MapKind.CROSSWALK: 8, MapKind.SPEED_BUMP: 9, MapKind.DRIVEWAY: 10}[kind]
    return field_varint(1, fid) + field_bytes(oneof, inner)


def encode_scenario(scn: Scenario, state_order: Sequence[int] | None = None) -> bytes:
    """Scenario -> ``waymo.open_dataset.Scenario`` bytes (field order as WOMD writes it)."""
    out = [b"".join(field_double(1, k / 10.0) for k in range(NUM_STEPS))]
    for tid, typ, sbytes in zip(scn.track_ids.tolist(), scn.object_types.tolist(),
                                encode_states(scn.states, state_order)):
        out.append(field_bytes(2, field_varint(1, tid) + field_varint(2, typ) + sbytes))
    out.append(field_bytes(5, scn.scenario_id.encode()))
    if scn.sdc_index >= 0:
        out.append(field_varint(6, scn.sdc_index))
    lights = scn.lights
    for t in range(NUM_STEPS):
        lanes = []
        for j in np.flatnonzero(lights.valid[t]).tolist():
            lanes.append(field_bytes(1, field_varint(1, int(lights.lane_ids[t, j]))
                                     + field_varint(2, int(lights.states[t, j]))
                                     + field_bytes(3, _map_point(lights.stop_points[t, j]))))
        out.append(field_bytes(7, b"".join(lanes)))
    rm = scn.roadmap
    for f in range(rm.num_features):
        pts = rm.points[rm.offsets[f] : rm.offsets[f + 1]]
        out.append(field_bytes(8, _map_feature(int(rm.feature_ids[f]), int(rm.kinds[f]),
                                               int(rm.subtypes[f]), pts)))
    out.append(field_varint(10, CURRENT_STEP))
    for ti, d in zip(scn.predict_indices.tolist(), scn.predict_difficulty.tolist()):
        out.append(field_bytes(11, field_varint(1, ti) + field_varint(2, d)))
    out.extend(field_varint(4, i) for i in scn.interest_ids.tolist())
    return b"".join(out)


# -------------------------------------------------------------------- tf.Example


def _feature(value) -> bytes:
    if isinstance(value, (bytes, list)):
        items = value if isinstance(value, list) else [value]
        return field_bytes(1, b"".join(field_bytes(1, v) for v in items))
    arr = np.asarray(value)
    if arr.dtype.kind == "f":
        return field_bytes(2, field_bytes(1, arr.astype("<f4").tobytes()))
    return field_bytes(3, field_bytes(1, packed_varints(arr.astype(np.int64))))


def encode_example_features(features: dict) -> bytes:
    """{key: float array | int array | bytes} -> tf.Example bytes."""
    entries = b"".join(
        field_bytes(1, field_bytes(1, k.encode()) + field_bytes(2, _feature(v)))
        for k, v in features.items()
    )
    return field_bytes(1, entries)


def example_features(scn: Scenario, roadgraph_samples: int = 30000) -> dict:
    """The WOMD tf.Example features of a scenario (<= 128 tracks; map truncated to N)."""
    n = scn.num_tracks
    if n > EXAMPLE_AGENT_SLOTS:
        raise ValueError(f"tf.Example holds {EXAMPLE_AGENT_SLOTS} agents, the scenario has {n}")
    slots = EXAMPLE_AGENT_SLOTS
    st = np.full((slots, NUM_STEPS, 10), -1.0)
    st[:n] = scn.states
    valid = np.zeros((slots, NUM_STEPS), np.int64)
    valid[:n] = scn.valid
    st[valid == 0] = -1.0
    speed = np.where(valid > 0, np.hypot(st[..., 7], st[..., 8]), -1.0)
    vel_yaw = np.where(valid > 0, np.arctan2(st[..., 8], st[..., 7]), -1.0)
    ts = np.where(valid > 0, np.arange(NUM_STEPS)[None, :] * 100000, -1)
    f: dict = {}
    periods = (("past", slice(0, EXAMPLE_PAST_STEPS)), ("current", slice(CURRENT_STEP, CURRENT_STEP + 1)),
               ("future", slice(CURRENT_STEP + 1, NUM_STEPS)))
    cols = {"x": 0, "y": 1, "z": 2, "length": 3, "width": 4, "height": 5, "bbox_yaw": 6,
            "velocity_x": 7, "velocity_y": 8}
    for name, sl in periods:
        for key, c in cols.items():
            f[f"state/{name}/{key}"] = st[:, sl, c].astype(np.float32).ravel()
        f[f"state/{name}/speed"] = speed[:, sl].astype(np.float32).ravel()
        f[f"state/{name}/vel_yaw"] = vel_yaw[:, sl].astype(np.float32).ravel()
        f[f"state/{name}/valid"] = valid[:, sl].ravel()
        f[f"state/{name}/timestamp_micros"] = ts[:, sl].ravel()
    ids = np.full(slots, -1.0, np.float32)
    ids[:n] = scn.track_ids
    types = np.full(slots, -1.0, np.float32)
    types[:n] = scn.object_types
    f["state/id"] = ids
    f["state/type"] = types
    flags = {k: np.zeros(slots, np.int64) for k in ("tracks_to_predict", "difficulty_level",
                                                      "is_sdc", "objects_of_interest")}
    flags["tracks_to_predict"][scn.predict_indices] = 1
    flags["difficulty_level"][scn.predict_indices] = scn.predict_difficulty
    if scn.sdc_index >= 0:
        flags["is_sdc"][scn.sdc_index] = 1
    flags["objects_of_interest"][:n] = np.isin(scn.track_ids, scn.interest_ids)
    for k, v in flags.items():
        f[f"state/{k}"] = v
    f.update(_roadgraph(scn, roadgraph_samples))
    f.update(_example_lights(scn))
    f["scenario/id"] = scn.scenario_id.encode()
    return f


def _roadgraph(scn: Scenario, n: int) -> dict:
    rm = scn.roadmap
    m = min(rm.points.shape[0], n)
    xyz = np.full((n, 3), -1.0, np.float32)
    typ = np.full(n, -1, np.int64)
    fid = np.full(n, -1, np.int64)
    valid = np.zeros(n, np.int64)
    direction = np.zeros((n, 3), np.float32)
    counts = np.diff(rm.offsets)
    codes = np.array([EXAMPLE_CODE_FROM_KIND[(int(k), int(t))] for k, t in zip(rm.kinds, rm.subtypes)],
                     np.int64)
    xyz[:m] = rm.points[:m]
    typ[:m] = np.repeat(codes, counts)[:m]
    fid[:m] = np.repeat(rm.feature_ids, counts)[:m]
    valid[:m] = 1
    if m > 1:
        d = np.diff(xyz[:m], axis=0)
        direction[: m - 1] = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    return {"roadgraph_samples/xyz": xyz.ravel(), "roadgraph_samples/dir": direction.ravel(),
            "roadgraph_samples/type": typ, "roadgraph_samples/id": fid,
            "roadgraph_samples/valid": valid}


def _example_lights(scn: Scenario) -> dict:
    lights = scn.lights
    width = 16  # WOMD's tf.Example holds 16 signals per step
    out = {}
    blocks = (("past", slice(0, EXAMPLE_PAST_STEPS)), ("current", slice(CURRENT_STEP, CURRENT_STEP + 1)),
              ("future", slice(CURRENT_STEP + 1, NUM_STEPS)))
    for name, sl in blocks:
        v = lights.valid[sl][:, :width]
        steps, w = v.shape
        pad = lambda a, fill: np.concatenate([a, np.full((steps, width - w) + a.shape[2:], fill, a.dtype)], axis=1)  # noqa: E731
        valid = pad(v.astype(np.int64), 0)
        out[f"traffic_light_state/{name}/valid"] = valid.ravel()
        out[f"traffic_light_state/{name}/id"] = np.where(valid > 0, pad(lights.lane_ids[sl][:, :width], -1), -1).ravel()
        out[f"traffic_light_state/{name}/state"] = np.where(valid > 0, pad(lights.states[sl][:, :width].astype(np.int64), -1), -1).ravel()
        for c, axis in zip("xyz", range(3)):
            val = pad(lights.stop_points[sl][:, :width, axis].astype(np.float32), np.float32(-1))
            out[f"traffic_light_state/{name}/{c}"] = np.where(valid > 0, val, np.float32(-1)).ravel()
    return out


def encode_example(scn: Scenario, roadgraph_samples: int = 30000) -> bytes:
    """Scenario -> WOMD tf.Example bytes."""
    return encode_example_features(example_features(scn, roadgraph_samples))
