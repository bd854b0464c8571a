"""Parsing both WOMD formats: exact facts of the real records, round trips through both
formats, and the fast wire decoder against the protobuf reference path."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.conftest import first_record, small_scene
from wayhome_prep.errors import RecordError
from wayhome_prep.io.encode import (
    encode_example,
    encode_scenario,
    field_bytes,
    field_double,
    field_float,
    field_varint,
)
from wayhome_prep.parse import detect_format, parse_record
from wayhome_prep.parse.example import decode_example
from wayhome_prep.parse.fast import parse_fast
from wayhome_prep.parse.reference import parse_reference
from wayhome_prep.scenario import scenario_diff
from wayhome_prep.womd import MapKind, RoadChannel


# ------------------------------------------------------------------ real records
def test_real_scenario_record_facts(scenario_file):
    data = first_record(scenario_file)
    assert detect_format(data) == "scenario"
    scn = parse_record(data, "scenario", str(scenario_file), 0)
    assert scn.scenario_id == "637f20cafde22ff8"
    assert scn.num_tracks == 83
    assert int(scn.valid[:, 10].sum()) == 50
    assert scn.predict_indices.tolist() == [72, 43, 42]
    assert scn.predict_difficulty.tolist() == [1, 1, 2]
    assert scn.sdc_index == 82
    assert np.bincount(scn.object_types, minlength=5).tolist() == [0, 70, 10, 3, 0]
    rm = scn.roadmap
    assert rm.num_features == 301 and rm.points.shape == (19636, 3)
    kinds = {k.name: int((rm.kinds == k).sum()) for k in MapKind}
    assert kinds == {"LANE": 199, "ROAD_LINE": 59, "ROAD_EDGE": 28, "STOP_SIGN": 8,
                     "CROSSWALK": 4, "SPEED_BUMP": 3, "DRIVEWAY": 0}
    per_channel = [int(rm.channel_mask(c).sum()) for c in RoadChannel]
    assert per_channel == [199, 42, 17, 28, 4]
    assert scn.lights.lane_ids.shape == (91, 12) and int(scn.lights.valid.sum()) == 1092
    t = 72
    assert int(scn.track_ids[t]) == 2320 and int(scn.object_types[t]) == 2
    np.testing.assert_array_equal(
        scn.states[t, 10],
        [-7780.203125, -6692.12939453125, -184.5312966791735, 0.9182738065719604,
         0.819157600402832, 1.5226998329162598, -3.2712490558624268, -1.572265625,
         0.21484375, 1.0])
    # invalid states are canonical zeros, whatever the proto carried (center_z)
    assert np.all(scn.states[~scn.valid] == 0)


def test_real_example_record_facts(example_file):
    data = first_record(example_file)
    assert detect_format(data) == "tf_example"
    scn = parse_record(data, "tf_example", str(example_file), 0)
    assert scn.scenario_id == "a3bb37c25ce56418"
    assert scn.num_tracks == 128
    assert int(scn.valid[:, 10].sum()) == 73
    assert scn.predict_indices.tolist() == list(range(8))
    assert scn.predict_difficulty.tolist() == [0] * 8
    assert scn.sdc_index == 8
    assert scn.interest_ids.tolist() == [7, 333]
    rm = scn.roadmap
    # a pre-v1.2 roadgraph: 20000 samples, all valid (truncated map, no crosswalks survive)
    assert rm.points.shape == (20000, 3) and rm.num_features == 254
    assert [int(rm.channel_mask(c).sum()) for c in RoadChannel] == [131, 66, 12, 45, 0]
    assert scn.lights.lane_ids.shape == (91, 16) and int(scn.lights.valid.sum()) == 1223
    np.testing.assert_array_equal(
        scn.states[0, 10],
        np.array([-348.28179931640625, -401.156005859375, -41.92109298706055, 4.5023193359375,
                  2.028244733810425, 1.5783957242965698, -1.9507771730422974, -3.302001953125,
                  -8.155517578125, 1.0]))
    assert int(scn.track_ids[0]) == 7 and int(scn.object_types[0]) == 1


def test_example_decoder_matches_tensorflow(example_file):
    tf = pytest.importorskip("tensorflow")
    data = first_record(example_file)
    ours = decode_example(data)
    ref = tf.train.Example.FromString(data).features.feature
    assert set(ours) == set(ref.keys())
    for key, feat in ref.items():
        kind = feat.WhichOneof("kind")
        if kind == "bytes_list":
            assert ours[key] == list(feat.bytes_list.value)
        else:
            np.testing.assert_array_equal(ours[key], np.array(getattr(feat, kind).value), err_msg=key)


def test_fast_equals_reference_on_real_record(scenario_file):
    data = first_record(scenario_file)
    fast = parse_fast(data, "x", 0)
    ref = parse_reference(data, "x", 0)
    assert scenario_diff(fast, ref) == []
    fast.validate(strict=True)


# -------------------------------------------------------------------- round trips
@pytest.mark.parametrize("fmt", ["scenario", "tf_example"])
@pytest.mark.parametrize("fast", [True, False])
def test_builder_round_trip(fmt, fast):
    b = small_scene()
    b.stop_sign([30.0, 4.0, 0.5])
    for t in range(91):
        b.signal(t, 100, 6 if t < 50 else 4, (40.0, -1.75))
    scn = b.build()
    data = encode_scenario(scn) if fmt == "scenario" else encode_example(scn)
    assert detect_format(data) == fmt
    got = parse_record(data, fmt, "mem", 3, fast=fast)
    got.validate(strict=True)  # canonical form: invalid states all zero
    assert scenario_diff(scn, got) == []
    assert got.record_index == 3 and got.source == "mem"


def test_scenario_without_map():
    b = small_scene()
    b.features.clear()
    scn = b.build()
    for fmt, enc in (("scenario", encode_scenario), ("tf_example", encode_example)):
        got = parse_record(enc(scn), fmt)
        assert got.roadmap.num_features == 0 and got.roadmap.points.shape == (0, 3)
        assert scenario_diff(scn, got) == []


# ------------------------------------------------- fast decoder vs reference (hypothesis)
STATE_FIELDS = {2: "d", 3: "d", 4: "d", 5: "f", 6: "f", 7: "f", 8: "f", 9: "f", 10: "f"}
finite = st.floats(-1e4, 1e4, allow_nan=False, width=32)


@st.composite
def object_state(draw):
    """ObjectState bytes: any subset of fields, any order, repeats, unknown fields."""
    fields = draw(st.lists(st.sampled_from(list(STATE_FIELDS) + [11, 11, 15]), max_size=14))
    if draw(st.booleans()):
        fields = sorted(set(fields)) or [11]  # the common, well-ordered case
    out = b""
    for fn in fields:
        if fn == 11:
            out += field_varint(11, draw(st.sampled_from([0, 1, 1, 1, 2])))
        elif fn == 15:
            out += field_varint(15, draw(st.integers(0, 1 << 40)))
        elif STATE_FIELDS[fn] == "d":
            out += field_double(fn, draw(finite))
        else:
            out += field_float(fn, draw(finite))
    return out


@st.composite
def map_point(draw, regular: bool):
    if regular:
        return b"".join(field_double(f, draw(finite)) for f in (1, 2, 3))
    fields = draw(st.lists(st.sampled_from([1, 2, 3]), max_size=4))
    return b"".join(field_double(f, draw(finite)) for f in fields)


@st.composite
def map_feature(draw, fid):
    oneof = draw(st.sampled_from([3, 4, 5, 7, 8, 9, 10]))
    regular = draw(st.booleans())
    pts = draw(st.lists(map_point(regular), max_size=6))
    pfield = {3: 8, 4: 2, 5: 2, 7: 2, 8: 1, 9: 1, 10: 1}[oneof]
    if oneof == 7:  # stop sign: at most one (maybe merged) position
        pts = pts[:draw(st.integers(0, 2))]
    body = b"".join(field_bytes(pfield, p) for p in pts)
    if oneof in (3, 4, 5):
        tfield = 2 if oneof == 3 else 1
        typ = field_varint(tfield, draw(st.integers(0, 10)))
        body = typ + body if draw(st.booleans()) else body + typ
        if oneof == 3 and draw(st.booleans()):  # lane tail fields: entry lanes, boundaries
            body += field_bytes(9, bytes([1, 2, 3])) + field_bytes(13, field_varint(1, 4))
    return field_varint(1, fid) + field_bytes(oneof, body)


@st.composite
def scenario_bytes(draw):
    n = draw(st.integers(0, 5))
    out = b"".join(field_double(1, k / 10) for k in range(91))
    for i in range(n):
        states = draw(st.lists(object_state(), min_size=91, max_size=91))
        track = field_varint(1, i + 1) + field_varint(2, draw(st.integers(0, 6)))
        track += b"".join(field_bytes(3, s) for s in states)
        out += field_bytes(2, track)
    out += field_bytes(5, b"0123456789abcdef")
    for t in range(draw(st.sampled_from([0, 91]))):
        lanes = b"".join(
            field_bytes(1, field_varint(1, draw(st.integers(0, 3000))) + field_varint(2, draw(st.integers(0, 9)))
                        + field_bytes(3, draw(map_point(True))))
            for _ in range(draw(st.integers(0, 3))))
        out += field_bytes(7, lanes)
    for f in range(draw(st.integers(0, 6))):
        out += field_bytes(8, draw(map_feature(1000 + f)))
    out += field_varint(10, 10)
    if n:
        out += field_bytes(11, field_varint(1, draw(st.integers(0, n - 1))) + field_varint(2, draw(st.integers(0, 3))))
    return out


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scenario_bytes())
def test_fast_decoder_equals_reference(data):
    try:
        ref = parse_reference(data)
    except Exception as e:  # the reference rejects it: so must the fast path
        with pytest.raises(type(e)):
            parse_fast(data)
        return
    fast = parse_fast(data)
    assert scenario_diff(fast, ref) == []
    if np.all(np.isfinite(ref.states)):
        assert not np.any(fast.states[~fast.valid])  # canonical: invalid states are zero


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.permutations(list(range(2, 12))))
def test_fast_decoder_any_state_field_order(seed, order):
    scn = small_scene(seed % 100).build()
    data = encode_scenario(scn, state_order=order)
    assert scenario_diff(parse_fast(data), scn) == []
    assert scenario_diff(parse_reference(data), scn) == []


# ---------------------------------------------------------------------- bad records
def test_wrong_number_of_steps():
    from wayhome_prep.io.encode import encode_states

    scn = small_scene().build()
    states = encode_states(scn.states[:1])[0]
    one_less = states[: len(states) - 61]  # 90 full (61-byte) ObjectState records
    track = field_varint(1, 1) + field_varint(2, 1) + one_less
    bad = field_bytes(2, track) + field_bytes(5, b"xx") + field_varint(10, 10)
    for fast in (True, False):
        with pytest.raises(RecordError, match=r"f\.tfrecord, record 7: track 0 \(id 1\) has 90 states"):
            parse_record(bad, "scenario", "f.tfrecord", 7, fast=fast)


def test_not_a_womd_record():
    with pytest.raises(RecordError, match=r"x, record 2: not a WOMD record"):
        detect_format(b"\x00\x01garbage\xff" * 10, "x", 2)
    with pytest.raises(RecordError, match="record 2"):
        parse_record(b"\x12\x05hello", "scenario", "x", 2)


def test_example_missing_feature():
    scn = small_scene().build()
    from wayhome_prep.io.encode import encode_example_features, example_features

    feats = example_features(scn)
    del feats["state/current/x"]
    with pytest.raises(RecordError, match=r"'state/current/x' is missing"):
        parse_record(encode_example_features(feats), "tf_example", "e.tfrecord", 0)
