"""A small builder of synthetic scenarios, for tests and for ``synth``.

Every value is rounded to float32 on the way in, so a built scenario survives both WOMD
formats exactly (tf.Example stores float32). Tracks are kept in the order WOMD's tf.Example
uses: tracks to predict first (``build`` reorders and remaps indices).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .scenario import RoadMap, Scenario, TrafficLights, canonical_states
from .womd import NUM_STEPS, MapKind, ObjectType

DEFAULT_SIZES = {  # length, width, height (m)
    ObjectType.VEHICLE: (4.6, 2.0, 1.6),
    ObjectType.PEDESTRIAN: (0.7, 0.7, 1.8),
    ObjectType.CYCLIST: (1.9, 0.7, 1.7),
    ObjectType.OTHER: (1.0, 1.0, 1.0),
    ObjectType.UNSET: (1.0, 1.0, 1.0),
}


def f32(a):
    """Round to the nearest float32, returned as float64."""
    return np.asarray(a, np.float64).astype(np.float32).astype(np.float64)


@dataclass
class _Track:
    track_id: int
    object_type: int
    states: np.ndarray  # [91, 10]
    predict: int | None
    interest: bool
    sdc: bool


@dataclass
class ScenarioBuilder:
    """Collect tracks, map features and signals, then ``build()`` a validated Scenario."""

    scenario_id: str = "synthetic"
    tracks: list[_Track] = field(default_factory=list)
    features: list[tuple[int, int, int, np.ndarray]] = field(default_factory=list)
    lights: dict[int, list[tuple[int, int, tuple[float, float, float]]]] = field(default_factory=dict)
    _next_id: int = 1

    # ------------------------------------------------------------------ tracks
    def track(self, xy, heading=None, velocity=None, *, object_type: int = ObjectType.VEHICLE,
              size=None, valid=None, z: float = 0.0, track_id: int | None = None,
              predict: int | None = None, interest: bool = False, sdc: bool = False) -> int:
        """Add a track from positions [91, 2]; heading [91] and velocity [91, 2] default to
        the direction of motion and finite differences at 10 Hz. valid: bool [91] (default
        all). predict: the difficulty (0, 1, 2) if it is a track to predict. Returns its id."""
        xy = np.asarray(xy, np.float64).reshape(NUM_STEPS, 2)
        if velocity is None:
            velocity = np.gradient(xy, 0.1, axis=0)
        velocity = np.asarray(velocity, np.float64).reshape(NUM_STEPS, 2)
        if heading is None:
            heading = np.arctan2(velocity[:, 1], velocity[:, 0])
        heading = np.broadcast_to(np.asarray(heading, np.float64), (NUM_STEPS,))
        valid = np.ones(NUM_STEPS, bool) if valid is None else np.asarray(valid, bool)
        length, width, height = size or DEFAULT_SIZES[ObjectType(object_type)]
        st = np.zeros((NUM_STEPS, 10))
        st[:, 0:2] = xy
        st[:, 2] = z
        st[:, 3], st[:, 4], st[:, 5] = length, width, height
        st[:, 6] = (heading + np.pi) % (2 * np.pi) - np.pi
        st[:, 7:9] = velocity
        st[:, 9] = valid
        tid = self._next_id if track_id is None else int(track_id)
        self._next_id = max(self._next_id, tid) + 1
        self.tracks.append(_Track(tid, int(object_type), f32(st), predict, interest, sdc))
        return tid

    def moving(self, start, heading: float, speed: float, *, yaw_rate: float = 0.0,
               accel: float = 0.0, **kw) -> int:
        """A track moving from ``start`` (position at the current step) with constant
        acceleration and yaw rate; steps before the current one are extrapolated back."""
        t = (np.arange(NUM_STEPS) - 10) * 0.1
        v = np.maximum(speed + accel * t, 0.0)
        yaw = heading + yaw_rate * t
        # integrate from the current step in both directions (trapezoid on 0.1 s steps)
        vel = np.stack([v * np.cos(yaw), v * np.sin(yaw)], axis=-1)
        disp = np.zeros((NUM_STEPS, 2))
        disp[1:] = np.cumsum((vel[1:] + vel[:-1]) * 0.05, axis=0)
        xy = disp - disp[10] + np.asarray(start, np.float64)
        return self.track(xy, heading=yaw, velocity=vel, **kw)

    # --------------------------------------------------------------------- map
    def polyline(self, kind: int, points, subtype: int = 0, feature_id: int | None = None) -> int:
        pts = np.asarray(points, np.float64)
        if pts.ndim == 1:
            pts = pts[None, :]
        if pts.shape[1] == 2:
            pts = np.concatenate([pts, np.zeros((pts.shape[0], 1))], axis=1)
        fid = self._next_id if feature_id is None else int(feature_id)
        self._next_id = max(self._next_id, fid) + 1
        self.features.append((fid, int(kind), int(subtype), f32(pts)))
        return fid

    def lane(self, points, lane_type: int = 2, **kw) -> int:
        return self.polyline(MapKind.LANE, points, lane_type, **kw)

    def road_line(self, points, line_type: int = 1, **kw) -> int:
        return self.polyline(MapKind.ROAD_LINE, points, line_type, **kw)

    def road_edge(self, points, edge_type: int = 1, **kw) -> int:
        return self.polyline(MapKind.ROAD_EDGE, points, edge_type, **kw)

    def crosswalk(self, polygon, **kw) -> int:
        return self.polyline(MapKind.CROSSWALK, polygon, 0, **kw)

    def stop_sign(self, point, **kw) -> int:
        return self.polyline(MapKind.STOP_SIGN, point, 0, **kw)

    def signal(self, step: int, lane_id: int, state: int, stop_point) -> None:
        p = tuple(f32(np.asarray(stop_point, np.float64).tolist() + [0.0] * (3 - len(stop_point))))
        self.lights.setdefault(step, []).append((int(lane_id), int(state), p))

    # ------------------------------------------------------------------- build
    def build(self) -> Scenario:
        order = sorted(range(len(self.tracks)), key=lambda i: self.tracks[i].predict is None)
        tracks = [self.tracks[i] for i in order]
        n = len(tracks)
        states = np.stack([t.states for t in tracks]) if n else np.zeros((0, NUM_STEPS, 10))
        pred = [(i, t.predict) for i, t in enumerate(tracks) if t.predict is not None]
        sdc = [i for i, t in enumerate(tracks) if t.sdc]
        return Scenario(
            scenario_id=self.scenario_id,
            track_ids=np.array([t.track_id for t in tracks], np.int64),
            object_types=np.array([t.object_type for t in tracks], np.int8),
            states=canonical_states(states.astype(np.float64)),
            predict_indices=np.array([i for i, _ in pred], np.int32),
            predict_difficulty=np.array([d for _, d in pred], np.int8),
            sdc_index=sdc[0] if sdc else -1,
            interest_ids=np.array([t.track_id for t in tracks if t.interest], np.int64),
            roadmap=self._roadmap(),
            lights=self._lights(),
        ).validate()

    def _roadmap(self) -> RoadMap:
        if not self.features:
            return RoadMap.empty()
        counts = [f[3].shape[0] for f in self.features]
        return RoadMap(
            points=np.concatenate([f[3] for f in self.features]),
            offsets=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            feature_ids=np.array([f[0] for f in self.features], np.int64),
            kinds=np.array([f[1] for f in self.features], np.int8),
            subtypes=np.array([f[2] for f in self.features], np.int8),
        )

    def _lights(self) -> TrafficLights:
        width = max((len(v) for v in self.lights.values()), default=0)
        out = TrafficLights.empty(width)
        for t, entries in self.lights.items():
            for j, (lane, state, p) in enumerate(entries):
                out.lane_ids[t, j], out.states[t, j] = lane, state
                out.stop_points[t, j] = p
                out.valid[t, j] = True
        return out
