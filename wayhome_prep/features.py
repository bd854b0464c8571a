"""Agent features and ground truth in the agent frame (numpy only).

Agent features: float32 [128, 11, 11] — x, y, valid, vx, vy, speed, width, length, yaw,
velocity yaw, object type — for the 11 history steps. Slot 0 is the target; then the
nearest other tracks (distance at the current step, else at their last valid history
step), nearest first, ties by track index; padding and invalid states are all zeros.
Ground truth: float32 [80, 6] — x, y, yaw, vx, vy, valid — for steps 11..90.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import wrap_angle
from .layout import AGENT_FEATURES
from .specs import MAX_AGENTS
from .womd import CURRENT_STEP, HEADING, LENGTH, NUM_HISTORY, VALID, VX, VY, WIDTH, X, Y


@dataclass(frozen=True)
class AgentFrame:
    """The target's frame: origin (world, m) and heading (world, rad) at the current step."""

    origin_world: np.ndarray
    heading_world: float

    @staticmethod
    def of(states: np.ndarray, track: int) -> "AgentFrame":
        s = states[track, CURRENT_STEP]
        return AgentFrame(s[[X, Y]].astype(np.float64), float(s[HEADING]))


def to_agent(states: np.ndarray, frame: AgentFrame) -> np.ndarray:
    """World states [..., 10] -> agent-frame (x, y, yaw, vx, vy) float64 [..., 5]."""
    c, s = np.cos(frame.heading_world), np.sin(frame.heading_world)
    dx = states[..., X] - frame.origin_world[0]
    dy = states[..., Y] - frame.origin_world[1]
    out = np.empty(states.shape[:-1] + (5,), np.float64)
    out[..., 0] = dx * c + dy * s
    out[..., 1] = -dx * s + dy * c
    out[..., 2] = wrap_angle(states[..., HEADING] - frame.heading_world)
    out[..., 3] = states[..., VX] * c + states[..., VY] * s
    out[..., 4] = -states[..., VX] * s + states[..., VY] * c
    return out


def neighbour_order(states: np.ndarray, target: int) -> np.ndarray:
    """Track indices of the other tracks with a valid history state, nearest first."""
    hist_valid = states[:, :NUM_HISTORY, VALID] > 0
    has = hist_valid.any(axis=1)
    has[target] = False
    cand = np.flatnonzero(has)
    last = NUM_HISTORY - 1 - np.argmax(hist_valid[cand, ::-1], axis=1)  # last valid step
    pos = states[cand, last][:, [X, Y]]
    d = np.hypot(pos[:, 0] - states[target, CURRENT_STEP, X], pos[:, 1] - states[target, CURRENT_STEP, Y])
    return cand[np.lexsort((cand, d))]


def agent_features(states: np.ndarray, object_types: np.ndarray, track_ids: np.ndarray,
                   target: int, frame: AgentFrame) -> tuple[np.ndarray, np.ndarray]:
    """(features float32 [128, 11, 11], track ids int32 [128], -1 = padding)."""
    slots = np.concatenate([[target], neighbour_order(states, target)])[:MAX_AGENTS]
    hist = states[slots, :NUM_HISTORY]
    a = to_agent(hist, frame)
    valid = hist[..., VALID] > 0
    f = np.zeros((MAX_AGENTS, NUM_HISTORY, len(AGENT_FEATURES)), np.float64)
    k = slots.size
    f[:k, :, 0:2] = a[..., 0:2]
    f[:k, :, 2] = 1.0
    f[:k, :, 3:5] = a[..., 3:5]
    f[:k, :, 5] = np.hypot(a[..., 3], a[..., 4])
    f[:k, :, 6] = hist[..., WIDTH]
    f[:k, :, 7] = hist[..., LENGTH]
    f[:k, :, 8] = a[..., 2]
    f[:k, :, 9] = np.arctan2(a[..., 4], a[..., 3])
    f[:k, :, 10] = object_types[slots][:, None]
    f[:k][~valid] = 0.0
    ids = np.full(MAX_AGENTS, -1, np.int32)
    ids[:k] = track_ids[slots]
    return f.astype(np.float32), ids


def ground_truth(states: np.ndarray, target: int, frame: AgentFrame) -> np.ndarray:
    """float32 [80, 6]: the target's future x, y, yaw, vx, vy, valid; invalid rows zero."""
    fut = states[target, CURRENT_STEP + 1 :]
    a = to_agent(fut, frame)
    valid = fut[:, VALID] > 0
    out = np.zeros((fut.shape[0], 6), np.float64)
    out[:, 0:5] = a
    out[:, 5] = 1.0
    out[~valid] = 0.0
    return out.astype(np.float32)
