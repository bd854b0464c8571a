"""Scenario proto -> Scenario through protobuf attribute access: the reference path.

Slow (7-30 ms per real scenario, almost all of it in ObjectState attribute access) but
obviously right; the fast wire decoder in ``fast.py`` must give identical arrays, and
falls back to this module for any record whose bytes it does not recognise.
"""

from __future__ import annotations

import numpy as np

from ..scenario import RoadMap, Scenario, TrafficLights, canonical_states
from ..womd import NUM_STEPS, MapKind
from .common import check_current_index, check_steps
from .protos import scenario_pb2

_STATE_ATTRS = ("center_x", "center_y", "center_z", "length", "width", "height",
                "heading", "velocity_x", "velocity_y", "valid")

# MapFeature oneof name -> (MapKind, attribute holding the points, has a `type`)
MAP_ONEOFS = {
    "lane": (MapKind.LANE, "polyline", True),
    "road_line": (MapKind.ROAD_LINE, "polyline", True),
    "road_edge": (MapKind.ROAD_EDGE, "polyline", True),
    "stop_sign": (MapKind.STOP_SIGN, "position", False),
    "crosswalk": (MapKind.CROSSWALK, "polygon", False),
    "speed_bump": (MapKind.SPEED_BUMP, "polygon", False),
    "driveway": (MapKind.DRIVEWAY, "polygon", False),
}


def raw_tracks(proto) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
    """(ids int64 [N], types int8 [N], states float64 [N, S, 10] as read, steps per track).

    States are returned before canonicalisation so tests can compare sentinels too; when a
    track does not have exactly 91 states, ``states`` is None-padded to 91 and the counts
    tell the caller.
    """
    n = len(proto.tracks)
    ids = np.empty(n, np.int64)
    types = np.empty(n, np.int8)
    states = np.zeros((n, NUM_STEPS, 10), np.float64)
    counts = []
    for i, t in enumerate(proto.tracks):
        ids[i] = t.id
        types[i] = t.object_type
        counts.append(len(t.states))
        for j, s in enumerate(t.states[:NUM_STEPS]):
            states[i, j] = [getattr(s, a) for a in _STATE_ATTRS]
    return ids, types, states, counts


def raw_roadmap(proto) -> RoadMap:
    pts, offsets, ids, kinds, subtypes = [], [0], [], [], []
    for f in proto.map_features:
        which = f.WhichOneof("feature_data")
        if which is None:
            continue  # a feature with no data: nothing to draw or keep
        kind, attr, has_type = MAP_ONEOFS[which]
        msg = getattr(f, which)
        val = getattr(msg, attr)
        if attr == "position":
            val = [val] if msg.HasField("position") else []
        pts.extend((p.x, p.y, p.z) for p in val)
        offsets.append(len(pts))
        ids.append(f.id)
        kinds.append(int(kind))
        subtypes.append(msg.type if has_type else 0)
    return RoadMap(
        points=np.array(pts, np.float64).reshape(-1, 3),
        offsets=np.array(offsets, np.int64),
        feature_ids=np.array(ids, np.int64),
        kinds=np.array(kinds, np.int8),
        subtypes=np.array(subtypes, np.int8),
    )


def raw_lights(proto) -> TrafficLights:
    steps = list(proto.dynamic_map_states)[:NUM_STEPS]
    width = max((len(s.lane_states) for s in steps), default=0)
    out = TrafficLights.empty(width)
    for t, s in enumerate(steps):
        for j, ls in enumerate(s.lane_states):
            out.lane_ids[t, j] = ls.lane
            out.states[t, j] = ls.state
            p = ls.stop_point
            out.stop_points[t, j] = (p.x, p.y, p.z)
            out.valid[t, j] = True
    return out


def from_proto(proto, source: str = "", record_index: int = -1) -> Scenario:
    """Build an (unvalidated) Scenario from a parsed ``scenario_pb2.Scenario``."""
    if proto.HasField("current_time_index"):
        check_current_index(proto.current_time_index)
    ids, types, states, counts = raw_tracks(proto)
    check_steps(counts, ids)
    return Scenario(
        scenario_id=proto.scenario_id,
        track_ids=ids,
        object_types=types,
        states=canonical_states(states),
        predict_indices=np.array([r.track_index for r in proto.tracks_to_predict], np.int32),
        predict_difficulty=np.array([r.difficulty for r in proto.tracks_to_predict], np.int8),
        sdc_index=int(proto.sdc_track_index) if proto.HasField("sdc_track_index") else -1,
        interest_ids=np.array(list(proto.objects_of_interest), np.int64),
        roadmap=raw_roadmap(proto),
        lights=raw_lights(proto),
        source=source,
        record_index=record_index,
    )


def parse_reference(data: bytes, source: str = "", record_index: int = -1) -> Scenario:
    """Scenario proto bytes -> Scenario (unvalidated), via ``Scenario.FromString``."""
    proto = scenario_pb2().Scenario.FromString(data)
    return from_proto(proto, source, record_index)
