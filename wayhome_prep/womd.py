"""WOMD constants and enums. No logic.

Enum values mirror ``waymo_open_dataset/protos/scenario.proto`` and ``map.proto``
(tag of 2025-04) and the tf.Example roadgraph codes of the motion dataset docs.
"""

from __future__ import annotations

from enum import IntEnum

NUM_STEPS = 91          # 9.1 s at 10 Hz
CURRENT_STEP = 10       # ``Scenario.current_time_index``
NUM_HISTORY = 11        # steps 0..10, current included
NUM_FUTURE = 80         # steps 11..90
STEP_HZ = 10

# Column order of ``Scenario.states`` [num_tracks, 91, 10] (world frame, metres, radians, m/s).
STATE_FIELDS = ("x", "y", "z", "length", "width", "height", "heading", "vx", "vy", "valid")
X, Y, Z, LENGTH, WIDTH, HEIGHT, HEADING, VX, VY, VALID = range(10)


class ObjectType(IntEnum):
    """``Track.ObjectType``."""

    UNSET = 0
    VEHICLE = 1
    PEDESTRIAN = 2
    CYCLIST = 3
    OTHER = 4


class Difficulty(IntEnum):
    """``RequiredPrediction.DifficultyLevel``."""

    NONE = 0
    LEVEL_1 = 1
    LEVEL_2 = 2


class MapKind(IntEnum):
    """Which ``MapFeature.feature_data`` oneof a polyline came from (our numbering)."""

    LANE = 0
    ROAD_LINE = 1
    ROAD_EDGE = 2
    STOP_SIGN = 3
    CROSSWALK = 4
    SPEED_BUMP = 5
    DRIVEWAY = 6


class LaneType(IntEnum):
    """``LaneCenter.LaneType``."""

    UNDEFINED = 0
    FREEWAY = 1
    SURFACE_STREET = 2
    BIKE_LANE = 3


class RoadLineType(IntEnum):
    """``RoadLine.RoadLineType``."""

    UNKNOWN = 0
    BROKEN_SINGLE_WHITE = 1
    SOLID_SINGLE_WHITE = 2
    SOLID_DOUBLE_WHITE = 3
    BROKEN_SINGLE_YELLOW = 4
    BROKEN_DOUBLE_YELLOW = 5
    SOLID_SINGLE_YELLOW = 6
    SOLID_DOUBLE_YELLOW = 7
    PASSING_DOUBLE_YELLOW = 8


class RoadEdgeType(IntEnum):
    """``RoadEdge.RoadEdgeType``."""

    UNKNOWN = 0
    BOUNDARY = 1
    MEDIAN = 2


class SignalState(IntEnum):
    """``TrafficSignalLaneState.State``."""

    UNKNOWN = 0
    ARROW_STOP = 1
    ARROW_CAUTION = 2
    ARROW_GO = 3
    STOP = 4
    CAUTION = 5
    GO = 6
    FLASHING_STOP = 7
    FLASHING_CAUTION = 8


class RoadChannel(IntEnum):
    """The five road channels of the WayHome top view, in channel order."""

    LANE_CENTERS = 0
    WHITE_LINES = 1
    YELLOW_LINES = 2
    ROAD_EDGES = 3
    CROSSWALKS = 4


ROAD_CHANNEL_NAMES = ("lane_centers", "white_lines", "yellow_lines", "road_edges", "crosswalks")

WHITE_LINE_TYPES = (1, 2, 3)
YELLOW_LINE_TYPES = (4, 5, 6, 7, 8)

# tf.Example ``roadgraph_samples/type`` code -> (MapKind, Waymo type within that kind).
# Code 4 is never used; -1 is padding.
EXAMPLE_ROADGRAPH_CODES: dict[int, tuple[MapKind, int]] = {
    0: (MapKind.LANE, 0), 1: (MapKind.LANE, 1), 2: (MapKind.LANE, 2), 3: (MapKind.LANE, 3),
    5: (MapKind.ROAD_LINE, 0),
    6: (MapKind.ROAD_LINE, 1), 7: (MapKind.ROAD_LINE, 2), 8: (MapKind.ROAD_LINE, 3),
    9: (MapKind.ROAD_LINE, 4), 10: (MapKind.ROAD_LINE, 5), 11: (MapKind.ROAD_LINE, 6),
    12: (MapKind.ROAD_LINE, 7), 13: (MapKind.ROAD_LINE, 8),
    14: (MapKind.ROAD_EDGE, 0), 15: (MapKind.ROAD_EDGE, 1), 16: (MapKind.ROAD_EDGE, 2),
    17: (MapKind.STOP_SIGN, 0), 18: (MapKind.CROSSWALK, 0), 19: (MapKind.SPEED_BUMP, 0),
    20: (MapKind.DRIVEWAY, 0),
}
EXAMPLE_CODE_FROM_KIND = {v: k for k, v in EXAMPLE_ROADGRAPH_CODES.items()}

# tf.Example fixed sizes.
EXAMPLE_AGENT_SLOTS = 128
EXAMPLE_PAST_STEPS = 10
EXAMPLE_FUTURE_STEPS = 80
EXAMPLE_TRAFFIC_LIGHTS = 16

# Waymo motion metrics, challenge configuration (metrics/motion_metrics_utils.cc).
METRIC_HORIZONS_S = (3.0, 5.0, 8.0)
# (lateral, longitudinal) miss thresholds in metres at 3, 5 and 8 s.
MISS_THRESHOLDS_M = {3.0: (1.0, 2.0), 5.0: (1.8, 3.6), 8.0: (3.0, 6.0)}
SPEED_SCALE_LOW_MPS = 1.4
SPEED_SCALE_HIGH_MPS = 11.0
SPEED_SCALE_LOWER = 0.5
SPEED_SCALE_UPPER = 1.0
