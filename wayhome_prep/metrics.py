"""Waymo motion metrics: speed scale, miss thresholds, miss rate and minFDE. numpy only.

The rules follow the official metrics code (``metrics/motion_metrics_utils.cc`` and
``motion_metrics.cc`` of waymo-open-dataset, challenge configuration):

- measurement steps 3, 5 and 8 s after the current step;
- thresholds (lateral, longitudinal) lambda in metres per step, scaled by the speed scale
  gamma(v) of the object's speed at the *current* step;
- the error prediction - ground truth is rotated by minus the ground-truth heading *at the
  measured step*; a prediction hits iff |lat| <= gamma * lambda_lat and |lon| <= gamma *
  lambda_lon; an object misses iff none of its first 6 predictions hits;
- objects whose ground truth is invalid at a measured step give no measurement.

All positions are in metres in one frame (world or agent), headings in radians in that frame.
"""

from __future__ import annotations

import numpy as np

from .womd import (
    MISS_THRESHOLDS_M,
    SPEED_SCALE_HIGH_MPS,
    SPEED_SCALE_LOW_MPS,
    SPEED_SCALE_LOWER,
    SPEED_SCALE_UPPER,
    ObjectType,
)

# ``MotionMetricsConfig.max_predictions`` of the challenge: only the first 6 count.
MAX_PREDICTIONS = 6

# Object types reported by ``evaluate`` (Waymo enum value -> name); "all" pools every object.
TYPE_NAMES = {
    int(ObjectType.VEHICLE): "vehicle",
    int(ObjectType.PEDESTRIAN): "pedestrian",
    int(ObjectType.CYCLIST): "cyclist",
}

_HORIZONS = np.array(sorted(MISS_THRESHOLDS_M), np.float64)
_LAT = np.array([MISS_THRESHOLDS_M[h][0] for h in sorted(MISS_THRESHOLDS_M)], np.float64)
_LON = np.array([MISS_THRESHOLDS_M[h][1] for h in sorted(MISS_THRESHOLDS_M)], np.float64)


def speed_scale(speed) -> np.ndarray:
    """Waymo's speed scale gamma(v), float64, same shape as ``speed`` (m/s).

    0.5 below 1.4 m/s, 1.0 above 11 m/s, linear in between (motion_metrics_utils.cc /
    ``MotionMetricsConfig.speed_{lower,upper}_bound`` and ``speed_scale_{lower,upper}``).
    """
    v = np.asarray(speed, np.float64)
    frac = np.clip((v - SPEED_SCALE_LOW_MPS) / (SPEED_SCALE_HIGH_MPS - SPEED_SCALE_LOW_MPS), 0.0, 1.0)
    return SPEED_SCALE_LOWER + (SPEED_SCALE_UPPER - SPEED_SCALE_LOWER) * frac


def miss_thresholds(horizon_s) -> tuple[np.ndarray, np.ndarray]:
    """(lateral, longitudinal) lambda in metres for horizons in seconds, float64.

    Exact Waymo values at 3/5/8 s (``MISS_THRESHOLDS_M``), linear between them and clamped
    outside [3, 8] s. This is the continuous rule the sample builder uses for kernel sizes at
    arbitrary horizons; the metrics themselves only use the exact values.
    """
    h = np.asarray(horizon_s, np.float64)
    return np.interp(h, _HORIZONS, _LAT), np.interp(h, _HORIZONS, _LON)


def _exact_thresholds(horizon_s) -> tuple[float, float]:
    """Waymo's (lat, lon) thresholds at exactly 3, 5 or 8 s; ValueError otherwise."""
    h = np.asarray(horizon_s)
    if h.ndim != 0 or not np.issubdtype(h.dtype, np.number) or float(h) not in MISS_THRESHOLDS_M:
        raise ValueError(
            f"horizon_s must be one of the Waymo measurement horizons "
            f"{sorted(MISS_THRESHOLDS_M)} s, got {horizon_s!r}")
    return MISS_THRESHOLDS_M[float(h)]


def _check_shape(name: str, a: np.ndarray, shape: tuple) -> None:
    """Raise ValueError unless ``a.shape`` matches ``shape`` (None = any size)."""
    ok = a.ndim == len(shape) and all(s is None or s == d for s, d in zip(shape, a.shape))
    if not ok:
        want = "[" + ", ".join("*" if s is None else str(s) for s in shape) + "]"
        raise ValueError(f"{name} must have shape {want}, got {list(a.shape)}")


def _check_predictions(pred_xy, gt_xy) -> tuple[np.ndarray, np.ndarray]:
    """pred [N, K, 2] and gt [N, 2] as float64, the first min(K, 6) predictions kept."""
    pred = np.asarray(pred_xy, np.float64)
    gt = np.asarray(gt_xy, np.float64)
    _check_shape("pred_xy", pred, (None, None, 2))
    n = pred.shape[0]
    _check_shape("gt_xy", gt, (n, 2))
    if pred.shape[1] < 1:
        raise ValueError(f"pred_xy needs at least one prediction per object, got shape {list(pred.shape)}")
    return pred[:, :MAX_PREDICTIONS], gt


def is_miss(pred_xy, gt_xy, gt_heading, speed, horizon_s) -> np.ndarray:
    """Waymo miss per object, bool [N].

    pred_xy: [N, K, 2] predicted positions (m), K >= 1; only the first min(K, 6) count.
    gt_xy: [N, 2] ground truth at the measured step, same frame as ``pred_xy``.
    gt_heading: [N] ground-truth heading (rad) at the *measured* step, same frame.
    speed: [N] speed (m/s) at the *current* step (hypot of the stored velocity).
    horizon_s: 3, 5 or 8 (the exact Waymo thresholds; anything else is a ValueError).
    Validity is the caller's business (``evaluate`` masks invalid ground truth).
    """
    lat_m, lon_m = _exact_thresholds(horizon_s)
    pred, gt = _check_predictions(pred_xy, gt_xy)
    n = pred.shape[0]
    heading = np.asarray(gt_heading, np.float64)
    v = np.asarray(speed, np.float64)
    _check_shape("gt_heading", heading, (n,))
    _check_shape("speed", v, (n,))
    err = pred - gt[:, None, :]
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    lon = err[..., 0] * c + err[..., 1] * s       # along the ground-truth heading
    lat = -err[..., 0] * s + err[..., 1] * c      # to its left
    scale = speed_scale(v)[:, None]
    hit = (np.abs(lat) <= scale * lat_m) & (np.abs(lon) <= scale * lon_m)
    return ~hit.any(axis=1)


def min_fde(pred_xy, gt_xy) -> np.ndarray:
    """float64 [N]: min over the first min(K, 6) predictions of the Euclidean error (m).

    pred_xy: [N, K, 2], gt_xy: [N, 2], one frame.
    """
    pred, gt = _check_predictions(pred_xy, gt_xy)
    return np.hypot(*np.moveaxis(pred - gt[:, None, :], -1, 0)).min(axis=1)


def _summary(miss: np.ndarray, fde: np.ndarray) -> dict:
    """JSON-friendly miss rate, mean minFDE and count over measured objects (nan if none)."""
    n = int(miss.size)
    if n == 0:
        return {"miss_rate": float("nan"), "min_fde": float("nan"), "n": 0}
    return {"miss_rate": float(miss.mean()), "min_fde": float(fde.mean()), "n": n}


def evaluate(pred_xy, gt_xy, gt_heading, gt_valid, speed, object_type,
             horizons_s=(3, 5, 8)) -> dict:
    """Miss rate and minFDE per measurement horizon and object type.

    pred_xy: [N, H, K, 2] predictions (m) per object and horizon, K >= 1 (first 6 count).
    gt_xy: [N, H, 2], gt_heading: [N, H] (rad) ground truth at each measured step, same frame.
    gt_valid: bool [N, H]; invalid ground truth gives no measurement (neither hit nor miss).
    speed: [N] current-step speed (m/s). object_type: int [N], Waymo enum (1/2/3).
    horizons_s: the H horizons, each 3, 5 or 8 s.

    Returns ``{float(h): {name: {"miss_rate": float, "min_fde": float, "n": int}}}`` for the
    names "vehicle", "pedestrian", "cyclist" and "all". "all" pools every measured object of
    any type; it is not the leaderboard's mean over types. Values are nan when n == 0.
    """
    horizons = [float(h) for h in horizons_s]
    if len(set(horizons)) != len(horizons):
        raise ValueError(f"horizons_s must be distinct, got {list(horizons_s)}")
    pred = np.asarray(pred_xy, np.float64)
    _check_shape("pred_xy", pred, (None, len(horizons), None, 2))
    n, nh = pred.shape[:2]
    gt = np.asarray(gt_xy, np.float64)
    heading = np.asarray(gt_heading, np.float64)
    valid = np.asarray(gt_valid)
    types = np.asarray(object_type)
    _check_shape("gt_xy", gt, (n, nh, 2))
    _check_shape("gt_heading", heading, (n, nh))
    _check_shape("gt_valid", valid, (n, nh))
    _check_shape("object_type", types, (n,))
    if valid.dtype != np.bool_:
        raise ValueError(f"gt_valid must be bool, got {valid.dtype}")
    result = {}
    for j, h in enumerate(horizons):
        miss = is_miss(pred[:, j], gt[:, j], heading[:, j], speed, h)
        fde = min_fde(pred[:, j], gt[:, j])
        measured = valid[:, j]
        per_type = {name: _summary(miss[measured & (types == t)], fde[measured & (types == t)])
                    for t, name in TYPE_NAMES.items()}
        per_type["all"] = _summary(miss[measured], fde[measured])
        result[h] = per_type
    return result
