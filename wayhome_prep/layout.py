"""Names of the channels and feature columns of a sample (constants only, no imports
beyond the WOMD step counts): shared by the sample builders and the store schema."""

from __future__ import annotations

from .womd import NUM_HISTORY, ROAD_CHANNEL_NAMES

NUM_ROAD_CHANNELS = len(ROAD_CHANNEL_NAMES)


def _step_name(prefix: str, t: int) -> str:
    rel = t - (NUM_HISTORY - 1)  # -10 .. 0, 0 = the current step
    return f"{prefix}_t{rel:+d}" if rel else f"{prefix}_t0"


# Top view: 5 road channels, the target's box per history step, every other track's box.
CHANNEL_NAMES: tuple[str, ...] = (
    tuple(ROAD_CHANNEL_NAMES)
    + tuple(_step_name("target", t) for t in range(NUM_HISTORY))
    + tuple(_step_name("others", t) for t in range(NUM_HISTORY))
)
NUM_CHANNELS = len(CHANNEL_NAMES)
TARGET_CHANNEL0 = NUM_ROAD_CHANNELS
OTHERS_CHANNEL0 = NUM_ROAD_CHANNELS + NUM_HISTORY

AGENT_FEATURES = ("x", "y", "valid", "vx", "vy", "speed", "width", "length", "yaw",
                  "velocity_yaw", "object_type")
FUTURE_FEATURES = ("x", "y", "yaw", "vx", "vy", "valid")
