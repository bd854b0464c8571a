"""Pixels per metre of each top view and horizon (numpy only).

static: one ppm. time: a table horizon -> ppm, one top view per distinct value (in order of
first horizon). velocity: ppm = base / gamma(v), gamma being Waymo's speed scale of the
target's current speed, so ppm lies in [base, 2 base]; one top view.
"""

from __future__ import annotations

import numpy as np

from .metrics import speed_scale
from .specs import BuildSpec

__all__ = ["speed_scale", "topview_scales"]


def topview_scales(spec: BuildSpec, speed: float) -> np.ndarray:
    """float64 [S]: px/m of each top view of a sample whose target moves at ``speed`` m/s.
    ``spec.horizon_topview`` maps each horizon to one of them."""
    mode = spec.scaling.mode
    if mode == "static":
        return np.array([spec.scaling.ppm])
    if mode == "time":
        return np.array(spec.topview_ppm_static())
    return np.array([spec.scaling.base_ppm / float(speed_scale(speed))])
