"""``convert`` end to end: equality with the pure builder, determinism across executors,
resume after SIGKILL, bad input under both error policies, accounting."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import small_scene, write_scenarios
from wayhome_prep.convert import ConvertOptions, convert
from wayhome_prep.errors import RecordError, SettingsMismatchError, StoreError
from wayhome_prep.io.tfrecord import iter_records, write_records
from wayhome_prep.parse import parse_record
from wayhome_prep.reader import open_store
from wayhome_prep.sample import ScenarioSamples
from wayhome_prep.specs import BuildSpec, load_spec
from wayhome_prep.store.check import validate_store
from wayhome_prep.store.schema import NAMES

CLI = [sys.executable, "-m", "wayhome_prep.cli"]


def scenes(n: int, offset: int = 0):
    out = []
    for i in range(n):
        b = small_scene(seed=i + offset, scenario_id=f"{i + offset:016x}")
        if i % 3 == 2:  # a track to predict that is invalid now: a counted skip
            v = np.ones(91, bool)
            v[8:12] = False
            b.moving((30.0, 1.75), np.pi, 3.0, valid=v, predict=1, track_id=50)
        out.append(b.build())
    return out


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("in")
    write_scenarios(d / "a.tfrecord", scenes(5))
    write_scenarios(d / "b.tfrecord", scenes(4, offset=10), fmt="tf_example")
    return d


def tree_bytes(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def expected_samples(paths, spec):
    out = []
    for p in paths:
        for i, data in iter_records(str(p)):
            fmt = "scenario" if p.name.startswith("a") else "tf_example"
            out.extend(ScenarioSamples(parse_record(data, fmt, str(p), i), spec))
    return out


def test_round_trip_equals_pure_builder(inputs, tmp_path):
    spec = load_spec("time")
    store = tmp_path / "s.zarr"
    summary, _ = convert([str(inputs)], str(store), spec, ConvertOptions(records_per_part=2))
    ds = open_store(str(store))
    want = expected_samples(sorted(inputs.glob("*.tfrecord")), spec)
    assert len(ds) == len(want) == summary["samples"]
    for i, w in enumerate(want):
        got = ds[i]
        for name in NAMES:
            g = got[name]
            if name == "scenario_id":
                g = np.frombuffer(g.ljust(16, b"\0"), np.uint8)
            assert np.array_equal(g, w[name]), f"sample {i} {name}"
    assert summary["accounted"] and summary["tracks_to_predict"] == summary["predict_written"] + sum(summary["skipped"].values())
    assert summary["skipped"] == {"invalid_at_current": 2}  # one per file (scene 2 of each)
    assert validate_store(str(store)) == []


def test_zarr_python_reads_the_store(inputs, tmp_path):
    import zarr

    store = tmp_path / "s.zarr"
    convert([str(inputs)], str(store), BuildSpec(), ConvertOptions())
    ds = open_store(str(store))
    root = zarr.open_group(str(store), mode="r")
    assert root.attrs["schema_version"] == 1
    k = 0
    for pid in sorted(root["parts"].group_keys()):
        g = root["parts"][pid]
        n = g.attrs["num_samples"]
        for name in NAMES:
            arr = g[name][:]
            for j in range(n):
                mine = ds.parts[[p.part_id for p in ds.parts].index(pid)].read(name, j)
                assert np.array_equal(arr[j], mine), (pid, name, j)
        k += n
    assert k == len(ds)


def test_same_bytes_with_1_and_2_workers_and_a_scheduler(inputs, tmp_path):
    from distributed import LocalCluster

    spec = BuildSpec()
    runs = {}
    for name, opts in (("serial", ConvertOptions(workers=1, records_per_part=1)),
                       ("local2", ConvertOptions(workers=2, records_per_part=1))):
        convert([str(inputs)], str(tmp_path / name), spec, opts)
        runs[name] = tree_bytes(tmp_path / name)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        r = subprocess.run(CLI + ["convert", str(inputs), "-o", str(tmp_path / "sched"), "--records-per-part", "1",
                                  "--scheduler", cluster.scheduler_address, "-q"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
    runs["sched"] = tree_bytes(tmp_path / "sched")
    assert runs["serial"].keys() == runs["local2"].keys() == runs["sched"].keys()
    for key in runs["serial"]:
        if key == "zarr.json":
            continue  # the root lists the output path in nothing else but is compared below
        assert runs["serial"][key] == runs["local2"][key] == runs["sched"][key], key
    import json

    roots = [json.loads(runs[k]["zarr.json"]) for k in runs]
    assert roots[0] == roots[1] == roots[2]


def test_resume_after_sigkill(tmp_path):
    src = tmp_path / "in"
    src.mkdir()
    for f in range(3):
        write_scenarios(src / f"x.tfrecord-{f:05d}-of-00003", scenes(8, offset=20 * f))
    clean = tmp_path / "clean"
    subprocess.run(CLI + ["convert", str(src), "-o", str(clean), "--workers", "1", "--records-per-part", "1", "-q"],
                   check=True, capture_output=True)
    killed = tmp_path / "killed"
    proc = subprocess.Popen(CLI + ["convert", str(src), "-o", str(killed), "--workers", "1",
                                   "--records-per-part", "1", "-q"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:
        parts = killed / "parts"
        done = [p for p in parts.iterdir() if (p / "zarr.json").exists() and not p.name.startswith(".")] if parts.exists() else []
        if len(done) >= 5:
            break
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert validate_store(str(killed), full=False) != []  # incomplete: planned parts missing
    with pytest.raises(StoreError, match="parts are not complete"):
        open_store(str(killed))
    r = subprocess.run(CLI + ["convert", str(src), "-o", str(killed), "--workers", "1", "--records-per-part", "1"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "resumed" in r.stdout
    assert tree_bytes(killed) == tree_bytes(clean)
    assert validate_store(str(killed)) == []


def test_resume_refuses_other_settings(inputs, tmp_path):
    store = tmp_path / "s"
    convert([str(inputs)], str(store), BuildSpec(), ConvertOptions())
    with pytest.raises(SettingsMismatchError, match=r"scaling\.mode: 'velocity' \(store\) vs 'static' \(now\)"):
        convert([str(inputs)], str(store), load_spec("static"), ConvertOptions())
    summary, prog = convert([str(inputs)], str(store), BuildSpec(), ConvertOptions())
    assert prog.parts_resumed == prog.parts_total  # nothing redone
    summary2, _ = convert([str(inputs)], str(store), load_spec("static"), ConvertOptions(overwrite=True))
    assert summary2["samples"] == summary["samples"]


@pytest.fixture()
def broken_inputs(tmp_path):
    d = tmp_path / "broken"
    d.mkdir()
    good = scenes(3)
    write_scenarios(d / "1-good.tfrecord", good)
    write_scenarios(d / "2-corrupt.tfrecord", scenes(3, offset=5))
    raw = bytearray((d / "2-corrupt.tfrecord").read_bytes())
    n0 = int.from_bytes(raw[:8], "little")
    raw[12 + n0 + 16 + 100] ^= 0x55  # a data byte of record 1
    (d / "2-corrupt.tfrecord").write_bytes(bytes(raw))
    write_scenarios(d / "3-truncated.tfrecord", scenes(3, offset=9))
    raw = (d / "3-truncated.tfrecord").read_bytes()
    (d / "3-truncated.tfrecord").write_bytes(raw[: len(raw) - 500])  # the last record is cut
    write_records(str(d / "4-notwomd.tfrecord"), [b"\x08\x01", b"hello"])
    return d


def test_bad_input_fail_policy(broken_inputs, tmp_path):
    store = tmp_path / "fail"
    with pytest.raises(RecordError, match=r"2-corrupt\.tfrecord, record 1: data CRC32C mismatch"):
        convert([str(broken_inputs)], str(store), BuildSpec(), ConvertOptions(records_per_part=1))
    # consistent: what completed is valid and readable; nothing half-written is visible
    with pytest.warns(UserWarning, match="serving the complete parts only"):
        ds = open_store(str(store), allow_incomplete=True)
    assert len(ds) > 0
    problems = validate_store(str(store))
    assert problems and all("planned but not complete" in p for p in problems)
    assert not [p for p in (store / "parts").iterdir() if p.name.startswith(".tmp")]


def test_bad_input_skip_policy(broken_inputs, tmp_path):
    store = tmp_path / "skip"
    summary, _ = convert([str(broken_inputs)], str(store), BuildSpec(),
                         ConvertOptions(on_error="skip", records_per_part=2))
    assert summary["records_failed"] == {"corrupt_record": 1, "not_womd": 2, "truncated_file": 1}
    assert summary["scenarios"] == 3 + 2 + 2
    errors = summary["errors_by_file"]
    assert any("2-corrupt.tfrecord, record 1: data CRC32C mismatch" in m for m in errors[str(broken_inputs / "2-corrupt.tfrecord")])
    assert any("3-truncated.tfrecord, record 2: file ends inside the record" in m
               for m in errors[str(broken_inputs / "3-truncated.tfrecord")])
    assert summary["accounted"]
    assert validate_store(str(store)) == []
    assert len(open_store(str(store))) == summary["samples"]


def test_memory_url_output(inputs):
    pytest.importorskip("fsspec")
    url = "memory://wayhome-test/store.zarr"
    summary, _ = convert([str(inputs)], url, BuildSpec(), ConvertOptions())
    ds = open_store(url)
    assert len(ds) == summary["samples"] > 0
    assert ds[0]["topview"].shape == (1, 27, 256, 256)
    assert validate_store(url, full=False) == []


def test_limit(inputs, tmp_path):
    summary, _ = convert([str(inputs)], str(tmp_path / "l"), BuildSpec(), ConvertOptions(limit=2))
    assert summary["records"] == 2
