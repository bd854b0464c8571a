"""coverage-report: exact counts on hand-placed ground truth, the threshold rule, the oracle
floor, the outputs, and agreement with a direct computation on the real records."""

from __future__ import annotations

import json

import numpy as np

from tests.conftest import first_record, write_scenarios
from wayhome_prep.builder import ScenarioBuilder
from wayhome_prep.coverage import CoverageSpec, Counts, count, oracle, recommend, scenario_futures
from wayhome_prep.coverage_report import coverage_report
from wayhome_prep.geometry import agent_from_world
from wayhome_prep.parse import parse_record
from wayhome_prep.womd import ObjectType


def placed(points_by_step: dict[int, tuple[float, float]], valid_steps=None, object_type=ObjectType.VEHICLE,
           speed: float = 0.0, sid: str = "00000000000000c0"):
    """A target at the origin heading +x at the current step, whose future positions at the
    given track steps are placed by hand (agent frame = world frame here)."""
    xy = np.zeros((91, 2))
    for step, p in points_by_step.items():
        xy[step] = p
    valid = np.zeros(91, bool)
    valid[: 11] = True
    for step in valid_steps if valid_steps is not None else points_by_step:
        valid[step] = True
    vel = np.zeros((91, 2))
    vel[10] = (speed, 0.0)
    b = ScenarioBuilder(sid)
    b.track(xy, heading=0.0, velocity=vel, valid=valid, object_type=object_type, predict=1)
    return b.build()


SPEC = CoverageSpec(candidates=(1.0, 2.0), anchors=((128.0, 64.0),), steps=(10, 30, 50, 80), oracle_per_unit=0)


def test_exact_counts_at_the_grid_edge():
    # anchor col 64: at 1 px/m the grid covers x in [-64.5, 191.5) m, y in (-127.5, 128.5] m
    scn = placed({20: (191.4, 0.0),     # step 10 (1 s): just inside ahead
                  40: (191.6, 0.0),     # step 30: just outside ahead
                  60: (-64.4, 128.4),   # step 50: inside, behind and left (row 0)
                  90: (0.0, -127.6)},   # step 80: just outside on the right (row 255.6)
                 valid_steps=[20, 40, 60, 90], speed=12.0)
    fut = scenario_futures(scn, SPEC.object_types)
    c = count(fut, SPEC)
    veh = SPEC.object_types.index(1)
    assert c.n[veh].tolist() == [1, 1, 1, 1] and c.n.sum() == 4
    assert c.inside[0, 0, veh].tolist() == [1, 0, 1, 0]   # 1 px/m
    assert c.inside[0, 1, veh].tolist() == [0, 0, 0, 0]   # 2 px/m: all outside (x > 95.5 or behind)
    assert c.inside[0, 2, veh].tolist() == [1, 0, 1, 0]   # velocity rule at 12 m/s: gamma 1, 1 px/m
    slow = scenario_futures(placed({20: (95.7, 0.0), 40: (95.8, 0.0)}, speed=0.0), SPEC.object_types)
    assert count(slow, SPEC).inside[0, 2, veh].tolist() == [1, 0, 0, 0]  # at rest: 2 px/m, x < 95.75


def test_invalid_states_and_other_types_are_not_counted():
    scn = placed({20: (5.0, 0.0), 40: (300.0, 0.0)}, valid_steps=[20], object_type=ObjectType.PEDESTRIAN)
    c = count(scenario_futures(scn, SPEC.object_types), SPEC)
    ped = SPEC.object_types.index(2)
    assert c.n[ped].tolist() == [1, 0, 0, 0] and c.n.sum() == 1
    only_vehicles = CoverageSpec(**{**SPEC.__dict__, "object_types": (1,)})
    assert count(scenario_futures(scn, only_vehicles.object_types), only_vehicles).n.sum() == 0


def test_recommendation_follows_the_threshold():
    spec = CoverageSpec(candidates=(1.0, 2.0, 3.0), anchors=((128.0, 64.0),), steps=(30,), threshold=0.75,
                        oracle_per_unit=0)
    c = Counts.zeros(spec)
    c.n[0, 0] = 100
    c.inside[0, :, 0, 0] = [100, 76, 74, 90]  # 1, 2, 3 px/m, velocity
    assert recommend(c, spec)["time_table"] == [[3.0, 2.0]]
    c.inside[0, :, 0, 0] = [74, 10, 0, 0]
    assert recommend(c, spec)["time_table"] == [[3.0, None]]


def test_oracle_floor():
    spec = CoverageSpec(candidates=(1.0, 2.0), anchors=((128.0, 64.0),), oracle_per_unit=8)
    inside = placed({40: (20.3, 1.7), 60: (35.2, -2.4), 90: (60.7, 4.1)}, speed=6.0)
    o = oracle(scenario_futures(inside, spec.object_types), spec)
    assert o.measured.sum() == 3 * len(spec.scales)
    assert o.misses.sum() == 0  # well inside, the kernel covers the ground truth: no miss
    outside = placed({40: (-80.0, 0.0), 60: (300.0, 0.0), 90: (0.0, 200.0)}, speed=6.0)
    o = oracle(scenario_futures(outside, spec.object_types), spec)
    assert o.misses.sum() == o.measured.sum() == 3 * len(spec.scales)  # every out-of-grid position misses


def test_report_outputs_and_convert_accepts_the_table(tmp_path):
    from wayhome_prep.convert import ConvertOptions, convert
    from wayhome_prep.reader import open_store
    from wayhome_prep.specs import BuildSpec, ScalingSpec, load_time_table

    scenes = [placed({40: (10.0 + i, 0.0), 60: (20.0 + i, 1.0), 90: (30.0 + i, 2.0)}, speed=5.0,
                     sid=f"{i:016x}") for i in range(4)]
    src = write_scenarios(tmp_path / "in.tfrecord", scenes)
    out = tmp_path / "cov"
    doc = coverage_report([str(src)], str(out), CoverageSpec(oracle_per_unit=2), workers=1)
    assert {p.name for p in out.iterdir()} == {"coverage.json", "coverage.md", "coverage.png"}
    loaded = json.loads((out / "coverage.json").read_text())
    assert loaded["input"]["targets"] == 4
    rows = [r for r in loaded["records"] if r["object_type"] == "all" and r["step"] == 30 and r["ppm"] == 4.0]
    assert rows[0]["n"] == 4 and rows[0]["inside"] == 4
    table = load_time_table(str(out / "coverage.json"))
    assert dict(table)[3.0] == 4.0 and dict(table)[8.0] == 4.0
    import cv2

    img = cv2.imread(str(out / "coverage.png"))
    assert img is not None and img.shape[0] > 300
    assert "| 3 s |" in (out / "coverage.md").read_text()
    # convert --time-scales coverage.json: the store uses the recommended table
    store = tmp_path / "s"
    spec = BuildSpec(scaling=ScalingSpec("time", time_table=table))
    convert([str(src)], str(store), spec, ConvertOptions())
    assert open_store(str(store))[0]["ppm"].tolist() == [4.0]
    assert doc["recommended"]["time_table"] == loaded["recommended"]["time_table"]


def test_real_records_agree_with_a_direct_computation(tmp_path, scenario_file, example_file):
    spec = CoverageSpec(oracle_per_unit=0)
    doc = coverage_report([str(scenario_file), str(example_file)], str(tmp_path / "c"), spec, workers=1)
    want = {}
    for path, fmt in ((scenario_file, "scenario"), (example_file, "tf_example")):
        scn = parse_record(first_record(path), fmt)
        for t in scn.predict_indices.tolist():
            if not scn.valid[t, 10]:
                continue
            st = scn.states[t]
            rel = agent_from_world(st[11:, :2], st[10, :2], st[10, 6])
            for k in range(80):
                if not scn.valid[t, 11 + k]:
                    continue
                for ppm in spec.candidates:
                    col = 64 + rel[k, 0] * ppm
                    row = 128 - rel[k, 1] * ppm
                    ok = 0 <= np.floor(row + 0.5) < 256 and 0 <= np.floor(col + 0.5) < 256
                    key = (ppm, k + 1)
                    n, i = want.get(key, (0, 0))
                    want[key] = (n + 1, i + int(ok))
    got = {(r["ppm"], r["step"]): (r["n"], r["inside"]) for r in doc["records"]
           if r["object_type"] == "all" and r["anchor"] == [128.0, 64.0] and r["ppm"] != "velocity"}
    assert got == want
    assert doc["input"]["targets"] == 11


def test_store_input_gives_the_same_counts(tmp_path, scenario_file, example_file):
    from wayhome_prep.convert import ConvertOptions, convert
    from wayhome_prep.specs import BuildSpec

    store = tmp_path / "s"
    convert([str(scenario_file), str(example_file)], str(store), BuildSpec(), ConvertOptions())
    spec = CoverageSpec(oracle_per_unit=0)
    a = coverage_report([str(scenario_file), str(example_file)], str(tmp_path / "a"), spec, workers=1)
    b = coverage_report([str(store)], str(tmp_path / "b"), spec, workers=1)
    assert b["input"]["kind"] == "store"
    ra = {(tuple(r["anchor"]), str(r["ppm"]), r["step"], r["object_type"]): (r["n"], r["inside"]) for r in a["records"]}
    rb = {(tuple(r["anchor"]), str(r["ppm"]), r["step"], r["object_type"]): (r["n"], r["inside"]) for r in b["records"]}
    # the store's futures are float32: a position within float32 rounding of the edge may flip
    diff = [k for k in ra if ra[k] != rb[k]]
    assert len(diff) <= 2, diff
