"""The in-memory scenario: one representation for both WOMD formats.

Every array is numpy, in the **world frame** of the scenario (metres, radians, m/s).
Parsers build a ``Scenario`` and call ``validate()`` once; the pure stages downstream
trust it. Invalid track states are canonical: every field is 0 (``valid`` = 0), whatever
sentinel the input used (absent proto fields, tf.Example's -1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ScenarioError
from .womd import (
    NUM_STEPS,
    STATE_FIELDS,
    VALID,
    WHITE_LINE_TYPES,
    YELLOW_LINE_TYPES,
    MapKind,
    RoadChannel,
)


def _check(name: str, arr: np.ndarray, dtype, shape: tuple) -> None:
    """Raise ScenarioError unless ``arr`` has ``dtype`` and ``shape`` (None = any size)."""
    if not isinstance(arr, np.ndarray):
        raise ScenarioError(f"{name}: expected a numpy array, got {type(arr).__name__}")
    if arr.dtype != np.dtype(dtype):
        raise ScenarioError(f"{name}: dtype {arr.dtype}, expected {np.dtype(dtype)}")
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        want = "[" + ", ".join("*" if s is None else str(s) for s in shape) + "]"
        raise ScenarioError(f"{name}: shape {list(arr.shape)}, expected {want}")


@dataclass(frozen=True, eq=False)
class RoadMap:
    """Map polylines and polygons, flattened.

    points: float64 [M, 3] world x, y, z (m).
    offsets: int64 [F + 1]; polyline f is ``points[offsets[f]:offsets[f + 1]]``.
    feature_ids: int64 [F] the WOMD map feature id.
    kinds: int8 [F] ``MapKind`` (which proto oneof).
    subtypes: int8 [F] the Waymo type within that kind (lane / road line / road edge type; 0 else).

    Every map kind is kept (stop signs as one-point polylines; speed bumps and driveways as
    polygons); the rasterizer draws the five WayHome road categories only.
    """

    points: np.ndarray
    offsets: np.ndarray
    feature_ids: np.ndarray
    kinds: np.ndarray
    subtypes: np.ndarray

    @staticmethod
    def empty() -> "RoadMap":
        return RoadMap(
            points=np.zeros((0, 3), np.float64),
            offsets=np.zeros(1, np.int64),
            feature_ids=np.zeros(0, np.int64),
            kinds=np.zeros(0, np.int8),
            subtypes=np.zeros(0, np.int8),
        )

    @property
    def num_features(self) -> int:
        return int(self.feature_ids.shape[0])

    def validate(self) -> "RoadMap":
        f = self.feature_ids.shape[0] if isinstance(self.feature_ids, np.ndarray) else -1
        _check("roadmap.points", self.points, np.float64, (None, 3))
        _check("roadmap.offsets", self.offsets, np.int64, (f + 1,))
        _check("roadmap.feature_ids", self.feature_ids, np.int64, (f,))
        _check("roadmap.kinds", self.kinds, np.int8, (f,))
        _check("roadmap.subtypes", self.subtypes, np.int8, (f,))
        if self.offsets[0] != 0 or self.offsets[-1] != self.points.shape[0]:
            raise ScenarioError(
                f"roadmap.offsets: must run from 0 to {self.points.shape[0]}, "
                f"got {int(self.offsets[0])}..{int(self.offsets[-1])}"
            )
        if np.any(np.diff(self.offsets) < 0):
            raise ScenarioError("roadmap.offsets: not non-decreasing")
        if f and (self.kinds.min() < 0 or self.kinds.max() > max(MapKind)):
            raise ScenarioError(f"roadmap.kinds: values outside MapKind: {np.unique(self.kinds)}")
        return self

    def channel_mask(self, channel: RoadChannel) -> np.ndarray:
        """bool [F]: which polylines belong to one of the five WayHome road channels."""
        k, t = self.kinds, self.subtypes
        if channel == RoadChannel.LANE_CENTERS:
            return k == MapKind.LANE
        if channel == RoadChannel.WHITE_LINES:
            return (k == MapKind.ROAD_LINE) & np.isin(t, WHITE_LINE_TYPES)
        if channel == RoadChannel.YELLOW_LINES:
            return (k == MapKind.ROAD_LINE) & np.isin(t, YELLOW_LINE_TYPES)
        if channel == RoadChannel.ROAD_EDGES:
            return k == MapKind.ROAD_EDGE
        if channel == RoadChannel.CROSSWALKS:
            return k == MapKind.CROSSWALK
        raise ValueError(f"unknown road channel {channel!r}")

    def polylines(self, mask: np.ndarray | None = None) -> list[np.ndarray]:
        """The selected polylines as a list of float64 [n_i, 3] views."""
        idx = range(self.num_features) if mask is None else np.flatnonzero(mask)
        return [self.points[self.offsets[i] : self.offsets[i + 1]] for i in idx]


@dataclass(frozen=True, eq=False)
class TrafficLights:
    """Traffic signal states per step, padded to the most lanes seen at one step.

    lane_ids: int64 [91, L]; states: int8 [91, L] (``SignalState``);
    stop_points: float64 [91, L, 3] world (m); valid: bool [91, L].
    """

    lane_ids: np.ndarray
    states: np.ndarray
    stop_points: np.ndarray
    valid: np.ndarray

    @staticmethod
    def empty(num_lanes: int = 0) -> "TrafficLights":
        return TrafficLights(
            lane_ids=np.zeros((NUM_STEPS, num_lanes), np.int64),
            states=np.zeros((NUM_STEPS, num_lanes), np.int8),
            stop_points=np.zeros((NUM_STEPS, num_lanes, 3), np.float64),
            valid=np.zeros((NUM_STEPS, num_lanes), bool),
        )

    def validate(self) -> "TrafficLights":
        n = self.lane_ids.shape[1] if isinstance(self.lane_ids, np.ndarray) and self.lane_ids.ndim == 2 else None
        _check("lights.lane_ids", self.lane_ids, np.int64, (NUM_STEPS, n))
        _check("lights.states", self.states, np.int8, (NUM_STEPS, n))
        _check("lights.stop_points", self.stop_points, np.float64, (NUM_STEPS, n, 3))
        _check("lights.valid", self.valid, np.bool_, (NUM_STEPS, n))
        return self


@dataclass(frozen=True, eq=False)
class Scenario:
    """One WOMD scenario.

    track_ids: int64 [N]; object_types: int8 [N] (``ObjectType``);
    states: float64 [N, 91, 10], columns ``STATE_FIELDS`` (x, y, z, length, width, height,
    heading, vx, vy, valid), world frame; invalid states are all zeros.
    predict_indices: int32 [P] indices into the tracks; predict_difficulty: int8 [P].
    sdc_index: index of the autonomous vehicle's track, -1 if unknown.
    interest_ids: int64 [K] track *ids* of the objects of interest.
    source / record_index: where it came from (for messages and provenance).
    """

    scenario_id: str
    track_ids: np.ndarray
    object_types: np.ndarray
    states: np.ndarray
    predict_indices: np.ndarray
    predict_difficulty: np.ndarray
    sdc_index: int
    interest_ids: np.ndarray
    roadmap: RoadMap = field(default_factory=RoadMap.empty)
    lights: TrafficLights = field(default_factory=TrafficLights.empty)
    source: str = ""
    record_index: int = -1

    @property
    def num_tracks(self) -> int:
        return int(self.track_ids.shape[0])

    @property
    def valid(self) -> np.ndarray:
        """bool [N, 91]."""
        return self.states[:, :, VALID] > 0

    def validate(self, strict: bool = False) -> "Scenario":
        """Check every shape, dtype and index; raise ScenarioError naming the field.
        ``strict`` also checks the parsers' canonical form (invalid states all zero), which
        every parser guarantees by construction (tests run it)."""
        if not isinstance(self.scenario_id, str):
            raise ScenarioError(f"scenario_id: expected str, got {type(self.scenario_id).__name__}")
        n = self.track_ids.shape[0] if isinstance(self.track_ids, np.ndarray) else None
        _check("track_ids", self.track_ids, np.int64, (n,))
        _check("object_types", self.object_types, np.int8, (n,))
        if isinstance(self.states, np.ndarray) and self.states.ndim == 3 and self.states.shape[1] != NUM_STEPS:
            raise ScenarioError(
                f"states: {self.states.shape[1]} steps per track, WOMD has {NUM_STEPS}"
            )
        _check("states", self.states, np.float64, (n, NUM_STEPS, len(STATE_FIELDS)))
        p = self.predict_indices.shape[0] if isinstance(self.predict_indices, np.ndarray) else None
        _check("predict_indices", self.predict_indices, np.int32, (p,))
        _check("predict_difficulty", self.predict_difficulty, np.int8, (p,))
        _check("interest_ids", self.interest_ids, np.int64, (None,))
        if p and (self.predict_indices.min() < 0 or self.predict_indices.max() >= n):
            raise ScenarioError(
                f"predict_indices: values {self.predict_indices.tolist()} outside 0..{n - 1}"
            )
        if p and len(np.unique(self.predict_indices)) != p:
            raise ScenarioError(f"predict_indices: duplicates in {self.predict_indices.tolist()}")
        if not -1 <= self.sdc_index < max(n, 0):
            raise ScenarioError(f"sdc_index: {self.sdc_index} outside -1..{n - 1}")
        v = self.states[:, :, VALID]
        if not np.all((v == 0) | (v == 1)):
            raise ScenarioError("states[..., valid]: values other than 0 and 1")
        if not np.isfinite(self.states).all():
            raise ScenarioError("states: non-finite values")
        if strict and np.any(self.states[v == 0] != 0):
            raise ScenarioError("states: invalid states must be all zeros (canonical form)")
        self.roadmap.validate()
        self.lights.validate()
        return self


def canonical_states(states: np.ndarray) -> np.ndarray:
    """Zero every field of invalid states (in place) and return the array.

    Sentinels differ between formats (absent proto fields read as 0 with center_z = -1;
    tf.Example writes -1); downstream code must never see them.
    """
    states[states[:, :, VALID] == 0] = 0.0
    return states


def scenario_diff(a: Scenario, b: Scenario) -> list[str]:
    """Names of the fields where two scenarios differ (arrays compared exactly, NaN-aware)."""
    out: list[str] = []

    def cmp(name, x, y):
        if isinstance(x, np.ndarray):
            if x.dtype != y.dtype or x.shape != y.shape or not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
                out.append(name)
        elif x != y:
            out.append(name)

    for f in ("scenario_id", "track_ids", "object_types", "states", "predict_indices",
              "predict_difficulty", "sdc_index", "interest_ids"):
        cmp(f, getattr(a, f), getattr(b, f))
    for f in ("points", "offsets", "feature_ids", "kinds", "subtypes"):
        cmp(f"roadmap.{f}", getattr(a.roadmap, f), getattr(b.roadmap, f))
    for f in ("lane_ids", "states", "stop_points", "valid"):
        cmp(f"lights.{f}", getattr(a.lights, f), getattr(b.lights, f))
    return out
