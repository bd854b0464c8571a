"""Pixels per metre of each top view and horizon (numpy only).

static: one ppm. time: a table horizon -> ppm, one top view per distinct value (in order of
first horizon). velocity: ppm = base / gamma(v), gamma being Waymo's speed scale of the
target's current speed, so ppm lies in [base, 2 base]; one top view.
"""

from __future__ import annotations

import numpy as np

from .specs import BuildSpec
from .womd import (
    SPEED_SCALE_HIGH_MPS,
    SPEED_SCALE_LOW_MPS,
    SPEED_SCALE_LOWER,
    SPEED_SCALE_UPPER,
)


def speed_scale(speed) -> np.ndarray:
    """Waymo's miss-rate speed scale gamma(v) (metrics/motion_metrics_utils.cc):
    0.5 below 1.4 m/s, 1.0 above 11 m/s, linear between."""
    v = np.asarray(speed, np.float64)
    frac = (v - SPEED_SCALE_LOW_MPS) / (SPEED_SCALE_HIGH_MPS - SPEED_SCALE_LOW_MPS)
    return SPEED_SCALE_LOWER + (SPEED_SCALE_UPPER - SPEED_SCALE_LOWER) * np.clip(frac, 0.0, 1.0)


def topview_scales(spec: BuildSpec, speed: float) -> np.ndarray:
    """float64 [S]: px/m of each top view of a sample whose target moves at ``speed`` m/s.
    ``spec.horizon_topview`` maps each horizon to one of them."""
    mode = spec.scaling.mode
    if mode == "static":
        return np.array([spec.scaling.ppm])
    if mode == "time":
        return np.array(spec.topview_ppm_static())
    return np.array([spec.scaling.base_ppm / float(speed_scale(speed))])
