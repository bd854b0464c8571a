"""The 27-channel top view (uint8, 0 / 255). The only cv2 import.

Channels: 5 road channels (lane centres, white lines, yellow lines, road edges, crosswalks),
then the target's oriented box at each of the 11 history steps, then every other track's
box at each history step. Only valid states are drawn. Drawing is sub-pixel accurate
(cv2 fixed-point coordinates, ``shift`` = 4 bits); cv2 clips what leaves the grid.

Per scenario, ``SceneRaster`` keeps the map points relative to a reference point in float32
(precise to < 0.1 mm over a WOMD map) and the per-polyline views cv2 needs; per sample, one
affine (``cv2.transform``) maps them to fixed-point pixels in place.
"""

from __future__ import annotations

import cv2
import numpy as np

from .geometry import box_corners
from .layout import OTHERS_CHANNEL0, TARGET_CHANNEL0
from .scenario import Scenario
from .womd import HEADING, LENGTH, NUM_HISTORY, VALID, WIDTH, X, Y, RoadChannel

SHIFT = 4                      # fixed-point fraction bits for cv2
ONE = float(1 << SHIFT)


def pixel_affine(origin_world, heading_world, ppm, anchor_rc, ref_world) -> np.ndarray:
    """2x3 float64 matrix taking (x, y) relative to ``ref_world`` to fixed-point cv2 pixel
    coordinates (col, row) * 2**SHIFT of the agent frame at origin / heading and scale ppm."""
    c, s = np.cos(heading_world), np.sin(heading_world)
    dx, dy = np.asarray(ref_world, np.float64) - np.asarray(origin_world, np.float64)
    r0, c0 = anchor_rc
    # col = c0 + ppm * (c*(x+dx) + s*(y+dy));  row = r0 + ppm * (s*(x+dx) - c*(y+dy))
    m = np.array([[c, s, c * dx + s * dy], [s, -c, s * dx - c * dy]]) * ppm
    m[0, 2] += c0
    m[1, 2] += r0
    return m * ONE


class SceneRaster:
    """Per-scenario drawing state: map points, polyline views, agent box corners."""

    def __init__(self, scn: Scenario, ref_world: np.ndarray):
        rm = scn.roadmap
        self.ref_world = np.asarray(ref_world, np.float64)
        self.map_rel = (rm.points[:, :2] - self.ref_world).astype(np.float32).reshape(-1, 1, 2)
        self._map_px = np.zeros((rm.points.shape[0], 2), np.int32)
        self._map_f = np.zeros((rm.points.shape[0], 1, 2), np.float32)
        self.road: list[list[np.ndarray]] = []
        for ch in RoadChannel:
            idx = np.flatnonzero(rm.channel_mask(ch) & (np.diff(rm.offsets) > 0))
            self.road.append([self._map_px[rm.offsets[i] : rm.offsets[i + 1]] for i in idx])
        hist = scn.states[:, :NUM_HISTORY]
        corners = box_corners(hist[..., [X, Y]] - self.ref_world, hist[..., HEADING],
                              hist[..., LENGTH], hist[..., WIDTH])
        self.box_rel = corners.astype(np.float32).reshape(-1, 1, 2)      # [N*11*4, 1, 2]
        self.box_valid = hist[..., VALID] > 0                             # [N, 11]
        self.num_tracks = scn.num_tracks

    def render(self, out: np.ndarray, affine: np.ndarray, target: int, antialias: bool = False) -> np.ndarray:
        """Draw every channel into ``out`` uint8 [27, H, W] (zeroed here)."""
        out[...] = 0
        line = cv2.LINE_AA if antialias else cv2.LINE_8
        if self._map_px.shape[0]:
            cv2.transform(self.map_rel, affine, dst=self._map_f)
            np.rint(self._map_f[:, 0], out=self._map_f[:, 0])
            self._map_px[...] = self._map_f[:, 0]
            for ch in (RoadChannel.LANE_CENTERS, RoadChannel.WHITE_LINES,
                       RoadChannel.YELLOW_LINES, RoadChannel.ROAD_EDGES):
                if self.road[ch]:
                    cv2.polylines(out[ch], self.road[ch], False, 255, 1, line, SHIFT)
            if self.road[RoadChannel.CROSSWALKS]:
                cv2.fillPoly(out[RoadChannel.CROSSWALKS], self.road[RoadChannel.CROSSWALKS], 255, line, SHIFT)
        self._render_boxes(out, affine, target, line)
        return out

    def _render_boxes(self, out, affine, target, line) -> None:
        n = self.num_tracks
        if n == 0:
            return
        px = np.rint(cv2.transform(self.box_rel, affine)).astype(np.int32).reshape(n, NUM_HISTORY, 4, 2)
        h, w = out.shape[1:]
        # cull boxes far outside the grid (cv2 would clip them anyway): the centre is the
        # midpoint of opposite corners; the margin covers a 12 m box at 8 px/m
        centre2 = px[:, :, 0] + px[:, :, 2]  # twice the centre, fixed point
        m = 2 * ONE * 96
        near = self.box_valid & (centre2[..., 0] > -m) & (centre2[..., 0] < 2 * ONE * w + m) \
            & (centre2[..., 1] > -m) & (centre2[..., 1] < 2 * ONE * h + m)
        others = near.copy()
        others[target] = False
        for t in range(NUM_HISTORY):
            if near[target, t]:
                cv2.fillPoly(out[TARGET_CHANNEL0 + t], px[target, t][None], 255, line, SHIFT)
            sel = others[:, t]
            if sel.any():
                cv2.fillPoly(out[OTHERS_CHANNEL0 + t], px[sel, t], 255, line, SHIFT)
