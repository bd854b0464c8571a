"""Synthetic WOMD scenarios: determinism, realistic counts and kinematics, and round trips
through real TFRecord files in both formats."""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

from wayhome_prep.errors import SettingsError
from wayhome_prep.io.tfrecord import iter_records
from wayhome_prep.parse import parse_record
from wayhome_prep.scenario import scenario_diff
from wayhome_prep.synth import generate_scenario, scenario_id, write_synthetic
from wayhome_prep.womd import (CURRENT_STEP, EXAMPLE_TRAFFIC_LIGHTS, HEADING, VX, VY, LaneType, MapKind,
                               ObjectType, RoadChannel, SignalState)

SEED = 7


@pytest.fixture(scope="module")
def scenarios():
    return [generate_scenario(SEED, k) for k in range(24)]


def _records(paths):
    return [data for p in paths for _, data in iter_records(p)]


def _speed(s):
    return np.hypot(s.states[..., VX], s.states[..., VY])


def _is_freeway(s):
    rm = s.roadmap
    return bool(np.any(rm.subtypes[rm.kinds == MapKind.LANE] == LaneType.FREEWAY))


# ---------------------------------------------------------------------------- determinism

def test_same_arguments_same_scenario():
    a, b = generate_scenario(SEED, 3), generate_scenario(SEED, 3)
    assert scenario_diff(a, b) == []
    c = generate_scenario(SEED, 4)
    assert c.scenario_id != a.scenario_id and "states" in scenario_diff(a, c)


def test_scenario_ids_look_like_womd():
    ids = {scenario_id(s, k) for s in (0, 1) for k in range(50)}
    assert len(ids) == 100
    assert all(re.fullmatch(r"[0-9a-f]{16}", i) for i in ids)
    assert generate_scenario(SEED, 2).scenario_id == scenario_id(SEED, 2)


def test_files_are_byte_identical_and_independent_of_the_split(tmp_path):
    one = write_synthetic(str(tmp_path / "a"), 4, files=1, seed=SEED)
    again = write_synthetic(str(tmp_path / "b"), 4, files=1, seed=SEED)
    three = write_synthetic(str(tmp_path / "c"), 4, files=3, seed=SEED)
    assert open(one[0], "rb").read() == open(again[0], "rb").read()
    assert [os.path.basename(p) for p in three] == [f"synthetic.tfrecord-0000{i}-of-00003" for i in range(3)]
    assert _records(three) == _records(one)  # scenario k is the same whatever the split


def test_progress_counts_every_scenario(tmp_path):
    seen = []
    paths = write_synthetic(str(tmp_path), 3, files=2, fmt="tf_example", seed=SEED, progress=seen.append)
    assert seen == [1, 2, 3] and len(paths) == 2


def test_bad_arguments_raise():
    with pytest.raises(SettingsError):
        generate_scenario(SEED, 0, num_tracks=1)
    with pytest.raises(SettingsError):
        generate_scenario(SEED, 0, max_tracks=4)
    with pytest.raises(ValueError):
        write_synthetic("unused", 1, fmt="proto")
    with pytest.raises(ValueError):
        write_synthetic("unused", 1, files=0)


# ------------------------------------------------------------------------------- counts

def test_counts_in_womd_ranges(scenarios):
    for s in scenarios:
        assert 80 <= s.num_tracks <= 250
        assert 10_000 <= s.roadmap.points.shape[0] <= 20_000  # tf.Example keeps 30000 samples
        assert 1 <= len(s.predict_indices) <= 8
        assert set(s.predict_difficulty.tolist()) <= {1, 2}
        assert set(s.interest_ids.tolist()) <= set(s.track_ids.tolist())
        assert len(np.unique(s.track_ids)) == s.num_tracks
        assert s.lights.valid.sum(1).max(initial=0) <= EXAMPLE_TRAFFIC_LIGHTS


def test_all_road_channels_present(scenarios):
    for s in scenarios:
        have = {c for c in RoadChannel if s.roadmap.channel_mask(c).any()}
        want = set(RoadChannel) - ({RoadChannel.CROSSWALKS} if _is_freeway(s) else set())
        assert have >= want, (s.scenario_id, want - have)
    layouts = {int((s.roadmap.kinds == MapKind.CROSSWALK).sum()) for s in scenarios}
    assert len(layouts) >= 3  # 4-way (4 crosswalks), T (3), arterial (1), freeway (0)


def test_num_tracks_and_max_tracks():
    assert generate_scenario(SEED, 1, num_tracks=2).num_tracks == 2
    assert generate_scenario(SEED, 1, num_tracks=300).num_tracks == 300
    full = generate_scenario(SEED, 1, num_tracks=200)
    cut = generate_scenario(SEED, 1, num_tracks=200, max_tracks=128)
    assert cut.num_tracks == 128
    p = len(cut.predict_indices)
    assert cut.predict_indices.tolist() == list(range(p)) and cut.sdc_index == p
    by_id = dict(zip(full.track_ids.tolist(), full.states))
    assert all(np.array_equal(by_id[t], st) for t, st in zip(cut.track_ids.tolist(), cut.states))
    xy = cut.states[p + 1:, CURRENT_STEP, :2] - cut.states[p, CURRENT_STEP, :2]
    d = np.where(cut.valid[p + 1:, CURRENT_STEP], np.hypot(*xy.T), np.inf)
    fin = np.isfinite(d)  # the others nearest the SDC first, those not seen now last
    assert fin[:fin.sum()].all() and np.all(np.diff(d[fin]) > -0.01)  # float32 rounding


# ----------------------------------------------------------------------------- validity

def test_validity_like_womd(scenarios):
    gt, missing, invalid_now = 0, 0, 0
    for s in scenarios:
        v = s.valid
        assert v.any(axis=1).all()
        assert v[s.sdc_index].all() and s.object_types[s.sdc_index] == ObjectType.VEHICLE
        assert 0.3 < v.mean() < 0.8  # freeway tracks pass by quickly
        assert v[~v.all(1)].any()  # tracks enter late / leave early
        pv = v[s.predict_indices]
        assert pv[:, [40, 60, 90]].all(1).any(), s.scenario_id  # ground truth at 3, 5 and 8 s
        gt += int(pv[:, [40, 60, 90]].all(1).sum())
        missing += int((~pv[:, CURRENT_STEP + 1:]).any(1).sum())
        invalid_now += int((~pv[:, CURRENT_STEP]).sum())
    assert missing > 0 and gt > len(scenarios)
    assert 0.5 < np.mean([s.valid.mean() for s in scenarios]) < 0.7  # real WOMD records: 0.53, 0.61
    assert 1 <= invalid_now <= len(scenarios) // 4  # rare, and counted as skipped downstream


def test_tracks_stay_in_sensor_range(scenarios):
    for s in scenarios:
        st, v = s.states, s.valid
        d = np.hypot(*(st[..., :2] - st[s.sdc_index, :, :2]).transpose(2, 0, 1))
        assert d[v].max() < 100.0  # real WOMD: all within ~80 m of the SDC
        assert np.abs(st[s.sdc_index, :, :2]).max() < 8500  # world frame, offset like WOMD


# ---------------------------------------------------------------------------- kinematics

def test_speeds_and_sizes_per_object_type(scenarios):
    speed = {t: [] for t in ObjectType}
    length = {t: [] for t in ObjectType}
    for s in scenarios:
        sp, v = _speed(s), s.valid
        for t in ObjectType:
            m = (s.object_types == t)[:, None] & v
            speed[t].append(sp[m])
            length[t].append(s.states[..., 3][m])
    sp = {t: np.concatenate(x) for t, x in speed.items()}
    ln = {t: np.concatenate(x) for t, x in length.items()}
    assert np.percentile(sp[ObjectType.VEHICLE], 99) < 30
    assert np.mean(sp[ObjectType.VEHICLE] < 0.1) > 0.2  # parked and waiting vehicles
    assert np.percentile(sp[ObjectType.PEDESTRIAN], 99) < 3
    assert 2 < np.median(sp[ObjectType.CYCLIST]) < 8
    assert sp[ObjectType.OTHER].max() < 0.5
    assert 4.0 < np.median(ln[ObjectType.VEHICLE]) < 5.5 and ln[ObjectType.VEHICLE].max() <= 12.5
    assert ln[ObjectType.PEDESTRIAN].max() <= 1.0 and 1.5 < np.median(ln[ObjectType.CYCLIST]) < 2.1


def test_heading_follows_velocity_for_moving_vehicles(scenarios):
    err = []
    for s in scenarios:
        st = s.states
        m = (s.object_types == ObjectType.VEHICLE)[:, None] & s.valid & (_speed(s) > 2)
        d = st[..., HEADING] - np.arctan2(st[..., VY], st[..., VX])
        err.append(np.abs((d + np.pi) % (2 * np.pi) - np.pi)[m])
    err = np.concatenate(err)
    assert err.size > 10_000 and np.percentile(err, 99) < 0.1


def test_traffic_signals(scenarios):
    signalled = [s for s in scenarios if s.lights.valid.any()]
    assert len(signalled) >= len(scenarios) // 2
    states = set()
    for s in signalled:
        lanes = set(s.roadmap.feature_ids[s.roadmap.kinds == MapKind.LANE].tolist())
        assert set(s.lights.lane_ids[s.lights.valid].tolist()) <= lanes
        assert 4 <= s.lights.valid.sum(1).max() <= 16
        states |= set(s.lights.states[s.lights.valid].tolist())
    assert {SignalState.GO, SignalState.STOP} <= states <= set(SignalState)


# ---------------------------------------------------------------------------- round trips

@pytest.mark.parametrize("fast", [True, False])
def test_round_trip_scenario_protos(tmp_path, fast):
    paths = write_synthetic(str(tmp_path), 3, files=2, fmt="scenario", seed=SEED)
    k = 0
    for path in paths:
        for i, data in iter_records(path):
            got = parse_record(data, "scenario", path, i, fast=fast)
            assert scenario_diff(got, generate_scenario(SEED, k)) == []
            k += 1
    assert k == 3


def test_round_trip_tf_example(tmp_path):
    paths = write_synthetic(str(tmp_path), 3, files=1, fmt="tf_example", seed=SEED)
    for i, data in iter_records(paths[0]):
        got = parse_record(data, "tf_example", paths[0], i)
        want = generate_scenario(SEED, i, max_tracks=128)
        assert want.num_tracks <= 128 and want.roadmap.points.shape[0] < 30_000
        assert scenario_diff(got, want) == []
