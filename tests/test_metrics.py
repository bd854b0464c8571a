"""Waymo miss rate / minFDE: hand-worked cases on each axis, speed scale, frames, aggregation."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from wayhome_prep.metrics import evaluate, is_miss, min_fde, miss_thresholds, speed_scale
from wayhome_prep.womd import MISS_THRESHOLDS_M

FAST = 20.0   # m/s: gamma = 1
SLOW = 0.0    # m/s: gamma = 0.5
EPS = 1e-6


def miss1(err_xy, horizon_s, heading=0.0, speed=FAST, gt=(0.0, 0.0)) -> bool:
    """is_miss for one object with one prediction at gt + err."""
    gt = np.asarray(gt, np.float64)
    pred = (gt + np.asarray(err_xy, np.float64))[None, None, :]
    return bool(is_miss(pred, gt[None], np.array([heading]), np.array([speed]), horizon_s)[0])


# ----------------------------------------------------------------------------- speed scale

@pytest.mark.parametrize("v, gamma", [
    (0.0, 0.5), (1.0, 0.5), (1.4, 0.5), (6.2, 0.75), (11.0, 1.0), (30.0, 1.0),
    (1.4 + 9.6 / 4, 0.625),
])
def test_speed_scale_bounds_and_between(v, gamma):
    assert speed_scale(v) == pytest.approx(gamma, abs=1e-12)


def test_speed_scale_vectorised_float64():
    out = speed_scale(np.array([[0.0, 1.4], [11.0, 12.0]], np.float32))
    assert out.dtype == np.float64 and out.shape == (2, 2)
    np.testing.assert_allclose(out, [[0.5, 0.5], [1.0, 1.0]])


# ----------------------------------------------------------------------------- thresholds

@pytest.mark.parametrize("h, lat, lon", [
    (3, 1.0, 2.0), (5, 1.8, 3.6), (8, 3.0, 6.0),          # Waymo's values
    (4, 1.4, 2.8), (6.5, 2.4, 4.8),                       # linear between
    (0.1, 1.0, 2.0), (1, 1.0, 2.0), (9.1, 3.0, 6.0), (20, 3.0, 6.0),  # clamped outside
])
def test_miss_thresholds_interpolate_and_clamp(h, lat, lon):
    got = miss_thresholds(h)
    assert got[0] == pytest.approx(lat) and got[1] == pytest.approx(lon)


def test_miss_thresholds_vectorised():
    lat, lon = miss_thresholds(np.array([3.0, 4.0, 8.0, 10.0]))
    np.testing.assert_allclose(lat, [1.0, 1.4, 3.0, 3.0])
    np.testing.assert_allclose(lon, [2.0, 2.8, 6.0, 6.0])


# ----------------------------------------------------------------------------- is_miss, one axis at a time

@pytest.mark.parametrize("h", [3, 5, 8])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_lateral_threshold(h, sign):
    lat = MISS_THRESHOLDS_M[float(h)][0]
    assert not miss1((0.0, sign * (lat - EPS)), h)     # heading 0: +y is lateral
    assert miss1((0.0, sign * (lat + EPS)), h)


@pytest.mark.parametrize("h", [3, 5, 8])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_longitudinal_threshold(h, sign):
    lon = MISS_THRESHOLDS_M[float(h)][1]
    assert not miss1((sign * (lon - EPS), 0.0), h)     # heading 0: +x is longitudinal
    assert miss1((sign * (lon + EPS), 0.0), h)


@pytest.mark.parametrize("h", [3, 5, 8])
def test_both_axes_must_hold(h):
    lat, lon = MISS_THRESHOLDS_M[float(h)]
    assert not miss1((lon * 0.99, lat * 0.99), h)
    assert miss1((lon * 1.01, lat * 0.5), h)
    assert miss1((lon * 0.5, lat * 1.01), h)


def test_exactly_on_threshold_is_a_hit():
    # gamma(0) = 0.5, so at 3 s the lateral bound is exactly 0.5 m and the longitudinal 1 m.
    assert not miss1((0.0, 0.5), 3, speed=SLOW)
    assert not miss1((1.0, 0.0), 3, speed=SLOW)
    assert miss1((0.0, 0.5 + EPS), 3, speed=SLOW)


@pytest.mark.parametrize("speed, gamma", [(0.0, 0.5), (1.4, 0.5), (6.2, 0.75), (11.0, 1.0), (25.0, 1.0)])
def test_speed_scales_the_thresholds(speed, gamma):
    lat, lon = MISS_THRESHOLDS_M[5.0]
    assert not miss1((0.0, gamma * lat - EPS), 5, speed=speed)
    assert miss1((0.0, gamma * lat + EPS), 5, speed=speed)
    assert not miss1((gamma * lon - EPS, 0.0), 5, speed=speed)
    assert miss1((gamma * lon + EPS, 0.0), 5, speed=speed)


def test_ground_truth_heading_rotates_the_axes():
    # 1.5 m along world +y: lateral (miss) at heading 0, longitudinal (hit) at heading pi/2.
    assert miss1((0.0, 1.5), 3, heading=0.0)
    assert not miss1((0.0, 1.5), 3, heading=math.pi / 2)
    # 1.5 m along world +x: longitudinal at heading 0 (hit), lateral at heading pi/2 (miss).
    assert not miss1((1.5, 0.0), 3, heading=0.0)
    assert miss1((1.5, 0.0), 3, heading=math.pi / 2)
    # heading pi: same axes, opposite sign; heading -pi/2 like pi/2.
    assert not miss1((-1.9, 0.0), 3, heading=math.pi)
    assert not miss1((0.0, -1.9), 3, heading=-math.pi / 2)


def test_heading_at_measured_step_not_current():
    # An object that turned left by 90 degrees: current heading 0, heading at 3 s pi/2.
    # A 1.8 m error along world +y is along its measured-step heading: a hit, although it is
    # lateral to the current heading.
    current, measured = 0.0, math.pi / 2
    assert miss1((0.0, 1.8), 3, heading=current)
    assert not miss1((0.0, 1.8), 3, heading=measured)


def test_diagonal_heading_hand_worked():
    # heading 45 deg, error (1, 1): lon = sqrt 2 = 1.414 <= 2, lat = 0 -> hit at 3 s.
    assert not miss1((1.0, 1.0), 3, heading=math.pi / 4)
    # error (-1, 1): lon = 0, lat = 1.414 > 1 -> miss at 3 s, hit at 5 s (1.8).
    assert miss1((-1.0, 1.0), 3, heading=math.pi / 4)
    assert not miss1((-1.0, 1.0), 5, heading=math.pi / 4)


def test_offset_ground_truth_position():
    assert not miss1((0.5, 0.5), 3, gt=(1000.0, -2000.0))
    assert miss1((0.0, 3.0), 3, gt=(1000.0, -2000.0))


def _far_preds(k: int) -> np.ndarray:
    """k predictions all 100 m from the ground truth at the origin."""
    return np.tile([[100.0, 100.0]], (k, 1))


def _miss_preds(preds) -> bool:
    return bool(is_miss(np.asarray(preds)[None], np.zeros((1, 2)), np.zeros(1), np.array([FAST]), 3)[0])


def test_k_less_than_six():
    assert _miss_preds(_far_preds(1))
    assert not _miss_preds([[0.1, 0.1]])
    p = _far_preds(3)
    p[2] = (0.5, 0.5)
    assert not _miss_preds(p)


def test_only_sixth_hits_counts_and_seventh_is_ignored():
    p = _far_preds(6)
    p[5] = (0.0, 0.0)
    assert not _miss_preds(p)
    p7 = _far_preds(7)
    p7[6] = (0.0, 0.0)
    assert _miss_preds(p7)


def test_vectorised_over_objects():
    pred = np.array([[[0.0, 0.5]], [[0.0, 1.5]], [[1.5, 0.0]], [[0.0, 1.5]]])
    gt = np.zeros((4, 2))
    heading = np.array([0.0, 0.0, 0.0, math.pi / 2])
    speed = np.array([FAST, FAST, FAST, FAST])
    np.testing.assert_array_equal(is_miss(pred, gt, heading, speed, 3.0), [False, True, False, False])


@pytest.mark.parametrize("h", [4, 3.5, 0, 9, "3", None, [3]])
def test_non_waymo_horizon_raises_naming_it(h):
    with pytest.raises(ValueError, match="horizon_s"):
        is_miss(np.zeros((1, 1, 2)), np.zeros((1, 2)), np.zeros(1), np.zeros(1), h)
    with pytest.raises(ValueError, match=repr(h).replace("[", r"\[").replace("]", r"\]")):
        is_miss(np.zeros((1, 1, 2)), np.zeros((1, 2)), np.zeros(1), np.zeros(1), h)


@pytest.mark.parametrize("pred, gt, heading, speed, name", [
    (np.zeros((2, 6)), np.zeros((2, 2)), np.zeros(2), np.zeros(2), "pred_xy"),
    (np.zeros((2, 6, 3)), np.zeros((2, 2)), np.zeros(2), np.zeros(2), "pred_xy"),
    (np.zeros((2, 0, 2)), np.zeros((2, 2)), np.zeros(2), np.zeros(2), "pred_xy"),
    (np.zeros((2, 6, 2)), np.zeros((3, 2)), np.zeros(2), np.zeros(2), "gt_xy"),
    (np.zeros((2, 6, 2)), np.zeros((2, 2)), np.zeros(3), np.zeros(2), "gt_heading"),
    (np.zeros((2, 6, 2)), np.zeros((2, 2)), np.zeros(2), np.zeros((2, 1)), "speed"),
])
def test_shape_errors_name_the_argument(pred, gt, heading, speed, name):
    with pytest.raises(ValueError, match=name):
        is_miss(pred, gt, heading, speed, 3)


@settings(max_examples=100, deadline=None)
@given(st.floats(-10, 10), st.floats(-10, 10), st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi),
       st.floats(0, 20), st.sampled_from([3, 5, 8]))
def test_invariant_under_rotating_the_frame(ex, ey, heading, turn, speed, h):
    """Rotating prediction, ground truth and heading together changes nothing."""
    gamma = float(speed_scale(speed))
    lat_m, lon_m = MISS_THRESHOLDS_M[float(h)]
    lon = ex * math.cos(heading) + ey * math.sin(heading)
    lat = -ex * math.sin(heading) + ey * math.cos(heading)
    assume(abs(abs(lat) - gamma * lat_m) > 1e-6 and abs(abs(lon) - gamma * lon_m) > 1e-6)
    c, s = math.cos(turn), math.sin(turn)
    rotated = (c * ex - s * ey, s * ex + c * ey)
    gt = (3.0, -4.0)
    gt_rot = (c * gt[0] - s * gt[1], s * gt[0] + c * gt[1])
    expected = not (abs(lat) <= gamma * lat_m and abs(lon) <= gamma * lon_m)
    assert miss1((ex, ey), h, heading=heading, speed=speed, gt=gt) == expected
    assert miss1(rotated, h, heading=heading + turn, speed=speed, gt=gt_rot) == expected


# ----------------------------------------------------------------------------- minFDE

def test_min_fde_hand_worked_and_seventh_ignored():
    pred = np.array([[[3.0, 4.0], [6.0, 8.0], [1.0, 0.0], [9, 9], [9, 9], [9, 9], [0.0, 0.0]]])
    assert min_fde(pred, np.zeros((1, 2)))[0] == pytest.approx(1.0)
    assert min_fde(pred[:, :2], np.zeros((1, 2)))[0] == pytest.approx(5.0)
    assert min_fde(pred[:, :2], np.array([[3.0, 0.0]]))[0] == pytest.approx(4.0)


# ----------------------------------------------------------------------------- evaluate

def _toy():
    """Five objects, horizons 3/5/8 s, six predictions each, all far unless set below.

    object  type        3 s                5 s                    8 s
    0       vehicle     hit  (fde 0.5)     miss (fde 2.0)         hit  (fde 1.0)
    1       vehicle     miss (fde 3.0)     invalid                hit  (fde 0.0)
    2       pedestrian  hit  (fde 0.4)     hit  (fde 0.6)         invalid
    3       cyclist     miss (fde 1.5)     miss (fde 4.0)         miss (fde 10.0)
    4       other (4)   hit  (fde 0.0)     miss (fde 50.0)        hit  (fde 0.0)
    Speeds are fast (gamma 1), headings 0; errors along y (lateral) unless noted.
    """
    n, nh, k = 5, 3, 6
    gt = np.arange(n * nh * 2, dtype=np.float64).reshape(n, nh, 2) * 10.0
    pred = np.repeat(gt[:, :, None, :], k, axis=2) + 1000.0
    heading = np.zeros((n, nh))
    valid = np.ones((n, nh), bool)
    errors = {  # (object, horizon index) -> error of the best prediction (x, y)
        (0, 0): (0.0, 0.5), (0, 1): (0.0, 2.0), (0, 2): (1.0, 0.0),
        (1, 0): (0.0, 3.0), (1, 2): (0.0, 0.0),
        (2, 0): (0.0, 0.4), (2, 1): (0.0, 0.6),
        (3, 0): (0.0, 1.5), (3, 1): (4.0, 0.0), (3, 2): (0.0, 10.0),
        (4, 0): (0.0, 0.0), (4, 1): (0.0, 50.0), (4, 2): (0.0, 0.0),
    }
    for (i, j), e in errors.items():
        pred[i, j, 3] = gt[i, j] + e
    valid[1, 1] = valid[2, 2] = False
    gt[1, 1] = gt[2, 2] = np.nan        # invalid entries may hold anything
    speed = np.full(n, FAST)
    types = np.array([1, 1, 2, 3, 4])
    return pred, gt, heading, valid, speed, types


def test_evaluate_per_type_hand_computed():
    res = evaluate(*_toy())
    assert list(res) == [3.0, 5.0, 8.0]
    assert set(res[3.0]) == {"vehicle", "pedestrian", "cyclist", "all"}
    r3, r5, r8 = res[3.0], res[5.0], res[8.0]
    assert r3["vehicle"] == {"miss_rate": 0.5, "min_fde": pytest.approx(1.75), "n": 2}
    assert r3["pedestrian"] == {"miss_rate": 0.0, "min_fde": pytest.approx(0.4), "n": 1}
    assert r3["cyclist"] == {"miss_rate": 1.0, "min_fde": pytest.approx(1.5), "n": 1}
    assert r3["all"] == {"miss_rate": 0.4, "min_fde": pytest.approx((0.5 + 3 + 0.4 + 1.5 + 0) / 5), "n": 5}
    # 5 s: object 1 invalid; object 3's 4 m longitudinal error is a miss (3.6 m).
    assert r5["vehicle"] == {"miss_rate": 1.0, "min_fde": pytest.approx(2.0), "n": 1}
    assert r5["pedestrian"]["miss_rate"] == 0.0
    assert r5["cyclist"]["miss_rate"] == 1.0
    assert r5["all"]["n"] == 4 and r5["all"]["miss_rate"] == 0.75
    # 8 s: the pedestrian is invalid: no measurement.
    assert r8["vehicle"] == {"miss_rate": 0.0, "min_fde": pytest.approx(0.5), "n": 2}
    assert r8["pedestrian"]["n"] == 0
    assert math.isnan(r8["pedestrian"]["miss_rate"]) and math.isnan(r8["pedestrian"]["min_fde"])
    assert r8["all"] == {"miss_rate": 0.25, "min_fde": pytest.approx(11.0 / 4), "n": 4}


def test_evaluate_json_friendly_types():
    res = evaluate(*_toy())
    for per_type in res.values():
        for v in per_type.values():
            assert type(v["miss_rate"]) is float and type(v["min_fde"]) is float and type(v["n"]) is int
    json.dumps(res)


def test_evaluate_invalid_ground_truth_is_not_measured_even_if_it_would_hit():
    pred, gt, heading, valid, speed, types = _toy()
    gt[1, 1] = pred[1, 1, 0]               # a perfect prediction, but invalid ground truth
    res = evaluate(pred, gt, heading, valid, speed, types)
    assert res[5.0]["vehicle"]["n"] == 1 and res[5.0]["vehicle"]["miss_rate"] == 1.0


def test_evaluate_uses_measured_step_heading_and_speed():
    pred = np.zeros((2, 1, 1, 2))
    pred[:, 0, 0] = (0.0, 1.5)            # 1.5 m along world +y
    gt = np.zeros((2, 1, 2))
    heading = np.array([[0.0], [math.pi / 2]])
    valid = np.ones((2, 1), bool)
    res = evaluate(pred, gt, heading, valid, np.array([FAST, FAST]), np.array([1, 1]), horizons_s=(3,))
    assert res[3.0]["vehicle"]["miss_rate"] == 0.5
    res = evaluate(pred, gt, heading, valid, np.array([SLOW, SLOW]), np.array([1, 1]), horizons_s=(3,))
    assert res[3.0]["vehicle"]["miss_rate"] == 1.0       # 1.5 > 0.5 * 2 m longitudinally too


def test_evaluate_shape_and_horizon_errors():
    pred, gt, heading, valid, speed, types = _toy()
    with pytest.raises(ValueError, match="pred_xy"):
        evaluate(pred, gt, heading, valid, speed, types, horizons_s=(3, 5))
    with pytest.raises(ValueError, match="gt_valid"):
        evaluate(pred, gt, heading, valid.astype(int), speed, types)
    with pytest.raises(ValueError, match="object_type"):
        evaluate(pred, gt, heading, valid, speed, types[:3])
    with pytest.raises(ValueError, match="horizon_s"):
        evaluate(pred, gt, heading, valid, speed, types, horizons_s=(3, 5, 7))


def test_evaluate_rejects_duplicate_horizons():
    pred, gt, heading, valid, speed, types = _toy()
    with pytest.raises(ValueError, match="distinct"):
        evaluate(pred, gt, heading, valid, speed, types, horizons_s=(3, 3, 8))
