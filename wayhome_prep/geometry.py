"""Frames and the grid: world <-> agent frame <-> pixel coordinates. numpy only.

Agent frame: origin at the target's centre at the current step, +x along its heading at
the current step, +y to its left (metres). Pixel coordinates are continuous
(row, col): ``col = c0 + x * ppm``, ``row = r0 - y * ppm``, where (r0, c0) is the anchor pixel
whose *centre* is the target's current position and ppm is pixels per metre. Pixel (r, c)
covers [r - 1/2, r + 1/2) x [c - 1/2, c + 1/2), so a continuous coordinate maps to the
integer pixel ``floor(coord + 1/2)``.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(a):
    """Wrap radians to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def agent_from_world(xy_world: np.ndarray, origin_world: np.ndarray, heading_world: float) -> np.ndarray:
    """World points [..., 2] -> agent frame [..., 2] (float64)."""
    c, s = np.cos(heading_world), np.sin(heading_world)
    d = np.asarray(xy_world, np.float64) - np.asarray(origin_world, np.float64)
    x = d[..., 0] * c + d[..., 1] * s
    y = -d[..., 0] * s + d[..., 1] * c
    return np.stack([x, y], axis=-1)


def world_from_agent(xy_agent: np.ndarray, origin_world: np.ndarray, heading_world: float) -> np.ndarray:
    """Agent-frame points [..., 2] -> world [..., 2] (float64)."""
    c, s = np.cos(heading_world), np.sin(heading_world)
    p = np.asarray(xy_agent, np.float64)
    o = np.asarray(origin_world, np.float64)
    x = p[..., 0] * c - p[..., 1] * s + o[..., 0]
    y = p[..., 0] * s + p[..., 1] * c + o[..., 1]
    return np.stack([x, y], axis=-1)


def rotate_vectors(v: np.ndarray, angle: float) -> np.ndarray:
    """Rotate vectors [..., 2] by ``angle`` radians (counter-clockwise)."""
    c, s = np.cos(angle), np.sin(angle)
    v = np.asarray(v, np.float64)
    return np.stack([v[..., 0] * c - v[..., 1] * s, v[..., 0] * s + v[..., 1] * c], axis=-1)


def pixel_from_agent(xy_agent: np.ndarray, ppm, anchor_rc: tuple[float, float]) -> np.ndarray:
    """Agent-frame metres [..., 2] -> continuous pixel (row, col) [..., 2].

    ppm: pixels per metre, a scalar or an array broadcasting against ``xy_agent[..., 0]``.
    """
    p = np.asarray(xy_agent, np.float64)
    r0, c0 = anchor_rc
    return np.stack([r0 - p[..., 1] * ppm, c0 + p[..., 0] * ppm], axis=-1)


def agent_from_pixel(rc: np.ndarray, ppm, anchor_rc: tuple[float, float]) -> np.ndarray:
    """Continuous pixel (row, col) [..., 2] -> agent-frame metres [..., 2]."""
    q = np.asarray(rc, np.float64)
    r0, c0 = anchor_rc
    return np.stack([(q[..., 1] - c0) / ppm, (r0 - q[..., 0]) / ppm], axis=-1)


def pixel_index(rc: np.ndarray) -> np.ndarray:
    """Continuous (row, col) -> integer pixel index (int64), pixel centres at integers."""
    return np.floor(np.asarray(rc, np.float64) + 0.5).astype(np.int64)


def in_grid(rc: np.ndarray, height: int, width: int) -> np.ndarray:
    """bool [...]: the pixel index of a continuous (row, col) lies in [0, H) x [0, W)."""
    idx = pixel_index(rc)
    return (idx[..., 0] >= 0) & (idx[..., 0] < height) & (idx[..., 1] >= 0) & (idx[..., 1] < width)


def box_corners(xy: np.ndarray, yaw: np.ndarray, length: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Oriented boxes -> corners [..., 4, 2] (front-left, front-right, rear-right, rear-left)."""
    xy = np.asarray(xy, np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    hl, hw = np.asarray(length) / 2.0, np.asarray(width) / 2.0
    fx, fy = c * hl, s * hl      # half-length along heading
    lx, ly = -s * hw, c * hw     # half-width to the left
    corners = np.stack([
        np.stack([fx + lx, fy + ly], -1),
        np.stack([fx - lx, fy - ly], -1),
        np.stack([-fx - lx, -fy - ly], -1),
        np.stack([-fx + lx, -fy + ly], -1),
    ], axis=-2)
    return corners + xy[..., None, :]
