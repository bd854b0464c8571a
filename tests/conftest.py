"""Shared fixtures: the real WOMD records (required: fail loudly, never skip) and small
synthetic scenarios written to real TFRecords."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from wayhome_prep.builder import ScenarioBuilder
from wayhome_prep.io.encode import encode_example, encode_scenario
from wayhome_prep.io.tfrecord import iter_records, write_records
from wayhome_prep.womd import ObjectType

ROOT = Path(__file__).resolve().parents[1]
WOMD_DIR = Path(os.environ.get("WAYHOME_WOMD_DIR", ROOT.parent / "shared" / "data" / "womd"))
SCENARIO_FILE = WOMD_DIR / "motion_data_one_scenario.tfrecord"
EXAMPLE_FILE = WOMD_DIR / "motion_data_one_example.tfrecord"


def _require(path: Path) -> Path:
    if not path.is_file():
        pytest.fail(f"real WOMD test data missing: {path} (CI has ../shared beside the checkout)")
    return path


@pytest.fixture(scope="session")
def scenario_file() -> Path:
    return _require(SCENARIO_FILE)


@pytest.fixture(scope="session")
def example_file() -> Path:
    return _require(EXAMPLE_FILE)


def first_record(path: Path) -> bytes:
    return next(iter_records(str(path)))[1]


def small_scene(seed: int = 0, scenario_id: str = "00000000000000aa") -> "ScenarioBuilder":
    """A small intersection-free road with a few agents (deterministic)."""
    rng = np.random.default_rng(seed)
    b = ScenarioBuilder(scenario_id)
    xs = np.linspace(-60, 120, 361)
    for k, y in enumerate((-1.75, 1.75)):
        b.lane(np.stack([xs, np.full_like(xs, y)], 1), feature_id=100 + k)
    b.road_line(np.stack([xs, np.zeros_like(xs)], 1), 1, feature_id=110)
    b.road_line(np.stack([xs, np.full_like(xs, 3.6)], 1), 7, feature_id=111)
    b.road_edge(np.stack([xs, np.full_like(xs, -3.6)], 1), feature_id=120)
    b.crosswalk([[20, -3.6], [24, -3.6], [24, 3.6], [20, 3.6]], feature_id=130)
    b.moving((0.0, -1.75), 0.0, 8.0, predict=1, sdc=True, track_id=1)
    b.moving((15.0, -1.75), 0.0, 5.0 + rng.uniform(0, 1), predict=2, track_id=2)
    b.moving((-10.0, 1.75), np.pi, 6.0, track_id=3)
    b.moving((22.0, 0.0), np.pi / 2, 1.2, object_type=ObjectType.PEDESTRIAN, predict=1, track_id=4)
    return b


def write_scenarios(path: Path, scenarios, fmt: str = "scenario") -> Path:
    enc = encode_scenario if fmt == "scenario" else encode_example
    write_records(str(path), [enc(s) for s in scenarios])
    return path
