"""The WayHome sample: exact values on the real records, the contract's properties, a golden
top view, and the rendered picture."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import first_record, small_scene
from wayhome_prep.builder import ScenarioBuilder
from wayhome_prep.geometry import agent_from_world, pixel_index, wrap_angle
from wayhome_prep.layout import CHANNEL_NAMES, OTHERS_CHANNEL0, TARGET_CHANNEL0
from wayhome_prep.parse import parse_record
from wayhome_prep.sample import ScenarioSamples, build_samples, decode_scenario_id
from wayhome_prep.scale import speed_scale
from wayhome_prep.scenario import Scenario
from wayhome_prep.specs import BuildSpec, ScalingSpec, TargetSpec, load_spec
from wayhome_prep.store.schema import check_sample

GOLDEN = Path(__file__).parent / "golden"


def real(path, fmt) -> Scenario:
    return parse_record(first_record(path), fmt, str(path), 0)


# ---------------------------------------------------------------- real records
def test_real_scenario_samples(scenario_file):
    scn = real(scenario_file, "scenario")
    ss = ScenarioSamples(scn, BuildSpec())
    assert ss.selection.track_indices.tolist() == [42, 43, 72] and not ss.skipped
    expect = {  # track -> (speed, gamma, ppm, future (x, y) at 3/5/8 s or None, first agent ids)
        42: (5.090142, 0.692195, 1.444680, [(12.7430, -6.4154), (20.1756, -9.1184), (31.4911, -4.7356)],
             [1675, 1611, 1646, 1602, 1641]),
        43: (14.690098, 1.0, 1.0, [(42.9879, -0.4725), (71.4666, -0.6912), None],
             [1676, 1682, 1677, 1684, 1664]),
        72: (1.586877, 0.509733, 1.961811, [(4.0389, -0.0121), (6.8882, 0.2585), (11.1815, 0.7646)],
             [2320, 2313, 2401, 1584, 2406]),
    }
    for k, s in enumerate(ss):
        assert check_sample(s, ss.spec) == []
        t = int(s["track_index"])
        speed, gamma, ppm, fut, ids = expect[t]
        assert float(s["speed"]) == pytest.approx(speed, abs=1e-5)
        assert float(s["gamma"]) == pytest.approx(gamma, abs=1e-5)
        assert float(s["ppm"][0]) == pytest.approx(ppm, abs=1e-5)
        assert float(s["ppm"][0]) == pytest.approx(1.0 / float(speed_scale(s["speed"])), rel=1e-6)
        for h, row in enumerate((29, 49, 79)):
            if fut[h] is None:
                assert s["future"][row, 5] == 0 and not s["target_valid"][h]
            else:
                np.testing.assert_allclose(s["future"][row, :2], fut[h], atol=1e-3)
        assert s["agent_track_ids"][:5].tolist() == ids
        assert decode_scenario_id(s["scenario_id"]) == "637f20cafde22ff8"
        _check_against_direct_computation(scn, s)


def _check_against_direct_computation(scn: Scenario, s: dict) -> None:
    """Future and neighbour order recomputed here from the world-frame arrays."""
    t = int(s["track_index"])
    origin, heading = scn.states[t, 10, :2], scn.states[t, 10, 6]
    valid = scn.valid[t, 11:]
    fut = agent_from_world(scn.states[t, 11:, :2], origin, heading)
    np.testing.assert_allclose(s["future"][valid, :2], fut[valid], atol=1e-3)
    np.testing.assert_allclose(s["future"][valid, 2], wrap_angle(scn.states[t, 11:, 6] - heading)[valid], atol=1e-5)
    ids = s["agent_track_ids"]
    slots = [int(np.flatnonzero(scn.track_ids == i)[0]) for i in ids[1:] if i >= 0]
    d = []
    for j in slots:
        hv = np.flatnonzero(scn.valid[j, :11])
        d.append(np.hypot(*(scn.states[j, hv[-1], :2] - origin)))
    assert np.all(np.diff(d) >= -1e-9), "agents must be ordered nearest first"
    assert len(slots) == min(127, int((scn.valid[:, :11].any(axis=1)).sum()) - 1)


def test_real_example_samples(example_file):
    scn = real(example_file, "tf_example")
    samples, skipped = build_samples(scn, BuildSpec())
    assert len(samples) == 8 and not skipped
    s = samples[7]  # a nearly stationary vehicle: gamma 0.5, twice the pixels per metre
    assert float(s["gamma"]) == 0.5 and float(s["ppm"][0]) == 2.0
    np.testing.assert_allclose(s["future"][49, :2], (3.1805, -0.3021), atol=1e-3)
    assert s["agent_track_ids"][:5].tolist() == [333, 47, 63, 40, 46]
    empty = [CHANNEL_NAMES[c] for c in np.flatnonzero(s["topview"][0].reshape(27, -1).max(axis=1) == 0)]
    assert empty == ["crosswalks"]  # the truncated pre-v1.2 roadgraph has none
    assert samples[6]["target_valid"].tolist() == [False, True, True]


def test_channels_of_a_real_sample(scenario_file):
    s = ScenarioSamples(real(scenario_file, "scenario"), BuildSpec()).build(0)
    filled = s["topview"][0].reshape(27, -1).max(axis=1)
    assert filled.tolist() == [255] * 27
    assert set(np.unique(s["topview"])) <= {0, 255}


# ------------------------------------------------------------------ properties
def one_agent_scene(speed, heading, yaw_rate, x0, y0, spec_kw=None):
    b = ScenarioBuilder("0000000000000001")
    b.lane(np.stack([np.linspace(-100, 100, 201) + x0, np.full(201, y0)], 1))
    b.moving((x0, y0), heading, speed, yaw_rate=yaw_rate, predict=1, track_id=5)
    b.moving((x0 + 8, y0 + 3), heading + 0.3, 3.0, track_id=6)
    return b.build()


scene_args = dict(speed=st.floats(0.0, 25.0), heading=st.floats(-np.pi, np.pi), yaw_rate=st.floats(-0.3, 0.3),
                  x0=st.floats(-5000, 5000), y0=st.floats(-5000, 5000))


@settings(max_examples=30, deadline=None)
@given(**scene_args, kind=st.sampled_from(["gaussian", "onehot"]))
def test_target_properties(speed, heading, yaw_rate, x0, y0, kind):
    spec = BuildSpec(target=TargetSpec(kind, 2.0))
    scn = one_agent_scene(speed, heading, yaw_rate, x0, y0)
    s = ScenarioSamples(scn, spec).build(0)
    r0, c0 = spec.grid.anchor
    # the target's current box covers the anchor pixel
    assert s["topview"][0, TARGET_CHANNEL0 + 10, int(r0), int(c0)] == 255
    np.testing.assert_allclose(s["agents"][0, 10, :2], 0.0, atol=1e-6)  # slot 0 = target at the origin
    ppm = float(s["ppm"][0])
    gamma = float(speed_scale(float(s["speed"])))
    assert ppm == pytest.approx(1.0 / gamma) and 1.0 <= ppm <= 2.0
    for h in range(3):
        heat = s["heatmap"][h].astype(np.float32)
        if s["target_in_grid"][h]:
            r, c = pixel_index(s["target_px"][h])
            assert heat[r, c] == heat.max() > 0  # the ground-truth pixel holds the maximum
            assert heat.max() <= 1.0
            if kind == "onehot":
                assert heat.sum() == 1.0
        else:
            assert heat.max() == 0.0
        lam = {0: (1.0, 2.0), 1: (1.8, 3.6), 2: (3.0, 6.0)}[h]
        # from the stored float32 gamma and ppm: 1e-4 absorbs their rounding
        assert s["kernel_px"][h].tolist() == [max(1, int(np.floor(4 * gamma * lam[0] * ppm + 1e-4))),
                                             max(1, int(np.floor(4 * gamma * lam[1] * ppm + 1e-4)))]


def test_gaussian_is_symmetric_and_peak_normalised():
    # a target that moves exactly 3 px per 3 s along +x lands on a pixel centre
    spec = BuildSpec(scaling=ScalingSpec("static", ppm=1.0), target=TargetSpec("gaussian", 2.5))
    b = ScenarioBuilder("0000000000000002")
    b.track(np.stack([np.arange(91) * 0.1 - 1.0, np.zeros(91)], 1), heading=0.0, predict=1)
    s = ScenarioSamples(b.build(), spec).build(0)
    heat = s["heatmap"][0].astype(np.float64)
    r, c = s["target_px"][0]
    assert (r, c) == (128.0, 67.0) and heat[128, 67] == 1.0
    for dr, dc in [(1, 0), (0, 2), (3, 4), (5, 5)]:
        vals = {heat[128 + a * dr, 67 + bb * dc] for a in (-1, 1) for bb in (-1, 1)}
        assert len(vals) == 1
        assert np.isclose(vals.pop(), np.exp(-(dr**2 + dc**2) / (2 * 2.5**2)), atol=1e-3)


def test_static_and_time_scales(scenario_file):
    scn = real(scenario_file, "scenario")
    s = ScenarioSamples(scn, load_spec("time")).build(0)
    assert s["topview"].shape == (3, 27, 256, 256) and s["ppm"].tolist() == [3.0, 2.0, 1.0]
    gamma = float(s["gamma"])
    assert s["kernel_px"].tolist() == [[int(4 * gamma * 1.0 * 3), int(4 * gamma * 2.0 * 3)],
                                       [int(4 * gamma * 1.8 * 2), int(4 * gamma * 3.6 * 2)],
                                       [int(4 * gamma * 3.0 * 1), int(4 * gamma * 6.0 * 1)]]
    s = ScenarioSamples(scn, load_spec("static")).build(0)
    assert s["ppm"].tolist() == [1.0]


def rotate_world(scn: Scenario, angle: float, pivot=(123.0, -456.0)) -> Scenario:
    c, s_ = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s_], [s_, c]])
    st_ = scn.states.copy()
    p = np.asarray(pivot)
    st_[..., :2] = (st_[..., :2] - p) @ rot.T + p
    st_[..., 7:9] = st_[..., 7:9] @ rot.T
    st_[..., 6] = wrap_angle(st_[..., 6] + angle)
    st_[~scn.valid] = 0
    pts = scn.roadmap.points.copy()
    pts[:, :2] = (pts[:, :2] - p) @ rot.T + p
    from dataclasses import replace

    return replace(scn, states=st_, roadmap=replace(scn.roadmap, points=pts))


@pytest.mark.parametrize("angle", [0.7, -2.1, np.pi])
def test_rotating_the_world_leaves_the_sample_unchanged(angle):
    scn = small_scene().build()
    spec = BuildSpec()
    a = ScenarioSamples(scn, spec).build(0)
    b = ScenarioSamples(rotate_world(scn, angle), spec).build(0)
    for name in ("agents", "future", "target_px"):
        np.testing.assert_allclose(a[name], b[name], atol=2e-4, err_msg=name)
    assert a["agent_track_ids"].tolist() == b["agent_track_ids"].tolist()
    assert np.isclose(np.cos(a["heading_world"] + angle), np.cos(b["heading_world"]))
    for ch in range(27):
        x, y = a["topview"][0, ch] > 0, b["topview"][0, ch] > 0
        union = (x | y).sum()
        if union:
            assert (x & y).sum() / union > 0.7, f"channel {CHANNEL_NAMES[ch]} differs"
    # the gaussian is cut at 3 sigma: a pixel right on the cut may flip (exp(-4.5) = 0.011)
    np.testing.assert_allclose(a["heatmap"].astype(float), b["heatmap"].astype(float), atol=0.012)


def test_invalid_states_are_never_drawn_and_skips_are_counted():
    b = small_scene()
    valid = np.ones(91, bool)
    valid[3:6] = False
    b.moving((5.0, 1.75), np.pi, 4.0, valid=valid, track_id=9)
    gone = np.ones(91, bool)
    gone[10] = False
    b.moving((-20.0, -1.75), 0.0, 4.0, valid=gone, predict=2, track_id=10)
    scn = b.build()
    ss = ScenarioSamples(scn, BuildSpec())
    assert ss.skipped == {"invalid_at_current": 1}
    assert 10 not in scn.track_ids[ss.selection.track_indices]
    k = int(np.flatnonzero(scn.track_ids == 9)[0])
    s = ss.build(0)
    slot = int(np.flatnonzero(s["agent_track_ids"] == 9)[0])
    assert np.all(s["agents"][slot, 3:6] == 0) and np.all(s["agents"][slot, 6:, 2] == 1)
    alone = ScenarioSamples(_only(scn, [int(ss.selection.track_indices[0]), k]), BuildSpec()).build(0)
    for t in (3, 4, 5):
        assert alone["topview"][0, OTHERS_CHANNEL0 + t].max() == 0
    assert alone["topview"][0, OTHERS_CHANNEL0 + 6].max() == 255


def _only(scn: Scenario, keep: list[int]) -> Scenario:
    from dataclasses import replace

    keep = sorted(keep)
    idx = np.array(keep)
    pred = [keep.index(i) for i in scn.predict_indices.tolist() if i in keep]
    return replace(scn, track_ids=scn.track_ids[idx], object_types=scn.object_types[idx],
                   states=scn.states[idx], predict_indices=np.array(pred, np.int32),
                   predict_difficulty=np.ones(len(pred), np.int8), sdc_index=-1).validate()


def test_all_agents_option():
    scn = small_scene().build()
    base = ScenarioSamples(scn, BuildSpec())
    more = ScenarioSamples(scn, BuildSpec.from_dict({"select": {"all_agents": True}}))
    assert len(base) == 3 and len(more) == 4
    assert more.selection.is_predict.sum() == 3 and more.selection.difficulty[~more.selection.is_predict].tolist() == [0]


# ----------------------------------------------------------- golden image, render
def test_golden_top_view():
    """A small synthetic scene's top view against the committed golden image
    (tolerant to anti-aliasing and sub-pixel rounding differences between cv2 builds)."""
    import cv2

    s = ScenarioSamples(small_scene().build(), load_spec("static")).build(0)
    got = s["topview"][0]
    mosaic = np.concatenate([np.concatenate(list(got[r * 9:(r + 1) * 9]), axis=1) for r in range(3)], axis=0)
    path = GOLDEN / "small_scene_static.png"
    want = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    assert want is not None, f"golden image {path} missing"
    assert want.shape == mosaic.shape
    differ = (want > 127) != (mosaic > 127)
    assert differ.mean() < 2e-4, f"{int(differ.sum())} pixels differ from the golden image"
    for ch in range(27):
        tile = (slice((ch // 9) * 256, (ch // 9 + 1) * 256), slice((ch % 9) * 256, (ch % 9 + 1) * 256))
        assert (want[tile] > 127).any() == (mosaic[tile] > 127).any(), CHANNEL_NAMES[ch]


def test_render_png(tmp_path, scenario_file):
    from wayhome_prep.render import render_sample

    spec = load_spec("time")
    s = ScenarioSamples(real(scenario_file, "scenario"), spec).build(0)
    out = render_sample(s, spec.horizons, spec.horizon_topview, spec.grid.anchor, str(tmp_path / "x.png"), "t")
    import cv2

    img = cv2.imread(out)
    assert img is not None and img.shape[1] > 3 * img.shape[0] * 0.8  # three panels side by side
    assert img.std() > 20  # not blank
