"""Heatmap targets per horizon (numpy only).

For horizon h (track step 10 + 10 h) at that horizon's px/m: the continuous target pixel
(row, col) of the ground truth, whether it is observed and inside the grid, a heatmap —
``gaussian``: exp(-d^2 / 2 sigma^2) around the continuous target (peak-normalised: 1 at the
target itself, so <= 1 on pixel centres), cut to 0 beyond 3 sigma per axis; ``onehot``: 1 at
the target pixel — all zeros when the target is unobserved or outside the grid; and the
paper's sampling kernel ``floor(4 * gamma * lambda_h * ppm)`` px on the lateral (rows) and
longitudinal (cols) axes, with Waymo's lambda interpolated between 3/5/8 s, at least 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import in_grid, pixel_from_agent, pixel_index
from .metrics import miss_thresholds
from .specs import BuildSpec
from .womd import CURRENT_STEP


@dataclass(frozen=True, eq=False)
class Targets:
    heatmap: np.ndarray        # float16 [T, H, W]
    target_px: np.ndarray      # float32 [T, 2] continuous (row, col); 0 where unobserved
    target_valid: np.ndarray   # bool [T]
    target_in_grid: np.ndarray  # bool [T]
    kernel_px: np.ndarray      # int16 [T, 2] (rows = lateral, cols = longitudinal)


def kernel_size(gamma, horizon_s, ppm) -> np.ndarray:
    """int16 [..., 2]: floor(4 * gamma * (lambda_lat, lambda_lon)(h) * ppm), at least 1; the
    arguments broadcast."""
    lat, lon = miss_thresholds(np.asarray(horizon_s, np.float64))
    lam = np.stack(np.broadcast_arrays(lat, lon), axis=-1)
    scale = 4.0 * np.asarray(gamma, np.float64) * np.asarray(ppm, np.float64)
    # +1e-6: a size that is integral on paper (e.g. gamma * ppm = 1 for velocity scaling)
    # must not lose a pixel to floating-point rounding
    return np.maximum(np.floor(scale[..., None] * lam + 1e-6), 1).astype(np.int16)


def kernel_sizes(spec: BuildSpec, ppm_per_horizon: np.ndarray, gamma: float) -> np.ndarray:
    """int16 [T, 2] for the spec's horizons."""
    return kernel_size(gamma, np.asarray(spec.horizons), np.asarray(ppm_per_horizon))


def heatmap_targets(future: np.ndarray, spec: BuildSpec, ppm_per_topview: np.ndarray,
                    gamma: float, out: np.ndarray | None = None) -> Targets:
    """future: float32 [80, 6] agent-frame ground truth (``features.ground_truth``); out: an
    optional float16 [T, H, W] buffer for the heatmaps (overwritten)."""
    grid = spec.grid
    rows = np.array(spec.horizon_steps) - CURRENT_STEP - 1
    ppm = np.asarray(ppm_per_topview, np.float64)[list(spec.horizon_topview)]
    gt = future[rows].astype(np.float64)
    valid = gt[:, 5] > 0
    # float32 first: the stored target_px, the in-grid flag and the heatmap agree exactly
    rc = pixel_from_agent(gt[:, :2], ppm, grid.anchor).astype(np.float32).astype(np.float64)
    inside = valid & in_grid(rc, grid.height, grid.width)
    if out is None:
        heat = np.zeros((len(rows), grid.height, grid.width), np.float16)
    else:
        heat = out
        heat.fill(0)
    for t in np.flatnonzero(inside):
        _draw_target(heat[t], rc[t], spec)
    return Targets(
        heatmap=heat,
        target_px=np.where(valid[:, None], rc, 0.0).astype(np.float32),
        target_valid=valid,
        target_in_grid=inside,
        kernel_px=kernel_sizes(spec, ppm, gamma),
    )


def _draw_target(out: np.ndarray, rc: np.ndarray, spec: BuildSpec) -> None:
    if spec.target.kind == "onehot":
        r, c = pixel_index(rc)
        out[r, c] = 1.0
        return
    draw_gaussian(out, rc, spec.target.sigma_px)


def draw_gaussian(out: np.ndarray, rc: np.ndarray, sigma: float) -> None:
    """exp(-d^2 / 2 sigma^2) around continuous (row, col) into ``out`` [H, W], 0 beyond 3 sigma
    per axis (separable: only the window is computed)."""
    reach = 3.0 * sigma
    h, w = out.shape
    r0, r1 = max(int(np.ceil(rc[0] - reach)), 0), min(int(np.floor(rc[0] + reach)) + 1, h)
    c0, c1 = max(int(np.ceil(rc[1] - reach)), 0), min(int(np.floor(rc[1] + reach)) + 1, w)
    gr = np.exp(-0.5 * ((np.arange(r0, r1) - rc[0]) / sigma) ** 2)
    gc = np.exp(-0.5 * ((np.arange(c0, c1) - rc[1]) / sigma) ** 2)
    out[r0:r1, c0:c1] = np.outer(gr, gc)
