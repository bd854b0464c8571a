"""The reader: fields, batches, epochs, ranks, pickling across real processes, lightness, and
decoding a sample's own heatmap back to the world."""

from __future__ import annotations

import multiprocessing as mp
import pickle
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import small_scene, write_scenarios
from wayhome_prep.convert import ConvertOptions, convert
from wayhome_prep.errors import StoreError
from wayhome_prep.io.tfrecord import iter_records
from wayhome_prep.parse import parse_record
from wayhome_prep.reader import open_store
from wayhome_prep.specs import BuildSpec, load_spec
from wayhome_prep.store.schema import NAMES


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    d = tmp_path_factory.mktemp("reader")
    scenes = [small_scene(seed=i, scenario_id=f"{i:016x}").build() for i in range(12)]
    write_scenarios(d / "in.tfrecord", scenes)
    out = d / "store"
    convert([str(d / "in.tfrecord")], str(out), BuildSpec(), ConvertOptions(records_per_part=5, shard_size=4))
    return out


def test_fields_batches_and_items_agree(store):
    ds = open_store(str(store))
    assert len(ds) == 36 and len(ds.parts) == 3
    idx = [35, 0, 17, 4, 4]
    b = ds.batch(idx)
    for k, i in enumerate(idx):
        one = ds[i]
        for name in NAMES:
            assert np.array_equal(b[name][k], one[name]), name
    assert b["scenario_id"].dtype == np.dtype("S16") and b["scenario_id"][1] == b"0000000000000000"
    assert ds[-1]["track_id"] == ds[35]["track_id"]
    with pytest.raises(IndexError):
        ds[36]
    sub = open_store(str(store), fields=["heatmap", "future"])
    assert set(sub[3]) == {"heatmap", "future"}
    assert np.array_equal(sub[3]["future"], ds[3]["future"])
    with pytest.raises(StoreError, match="unknown field"):
        open_store(str(store), fields=["image"])
    cfg = ds.config
    assert cfg["horizons_s"] == [3.0, 5.0, 8.0] and cfg["grid"]["anchor_rc"] == [128.0, 64.0]
    assert BuildSpec.from_dict(cfg["spec"]) == BuildSpec()


def test_epochs_ranks_and_drop_last(store):
    ds = open_store(str(store))
    n = len(ds)
    e0 = ds.epoch_indices(seed=3, epoch=0)
    assert sorted(e0.tolist()) == list(range(n))
    assert np.array_equal(e0, ds.epoch_indices(seed=3, epoch=0))      # seeded
    assert not np.array_equal(e0, ds.epoch_indices(seed=3, epoch=1))  # differs per epoch
    assert not np.array_equal(e0, ds.epoch_indices(seed=4, epoch=0))
    ranks = [ds.epoch_indices(seed=3, epoch=2, rank=r, world_size=5) for r in range(5)]
    flat = np.concatenate(ranks)
    assert len(set(flat.tolist())) == len(flat) == n                  # disjoint, covering
    dl = [ds.epoch_indices(seed=3, epoch=2, rank=r, world_size=5, drop_last=True, batch_size=2) for r in range(5)]
    assert {len(x) for x in dl} == {6} and len(set(np.concatenate(dl).tolist())) == 30  # 36 // 10 * 10
    batches = list(ds.iter_batches(8, seed=1, drop_last=True, num_threads=2))
    assert len(batches) == n // 8 and all(len(b["track_id"]) == 8 for b in batches)
    batches = list(ds.iter_batches(8, seed=1, drop_last=False, num_threads=0))
    assert [len(b["track_id"]) for b in batches] == [8, 8, 8, 8, 4]
    shard = ds.epoch_indices(seed=1, order="shard")
    assert sorted(shard.tolist()) == list(range(n))
    # shard order: whole shards (4 samples) one after the other
    block = [(int(np.searchsorted(ds.offsets, i, "right")) - 1, (i - int(ds.offsets[np.searchsorted(ds.offsets, i, "right") - 1])) // 4)
             for i in shard.tolist()]
    changes = sum(a != b for a, b in zip(block, block[1:]))
    assert changes == len(set(block)) - 1 == 9  # parts of 15, 15, 6 samples: 4 + 4 + 2 shards
    assert not np.array_equal(shard, ds.epoch_indices(seed=2, order="shard"))
    threaded = [b["track_id"].tolist() for b in ds.iter_batches(5, seed=9, num_threads=3, prefetch=2)]
    plain = [b["track_id"].tolist() for b in ds.iter_batches(5, seed=9, num_threads=0)]
    assert threaded == plain


def _worker_read(args):
    ds, idx = args
    return [ds[i]["agents"].sum() for i in idx]


def test_pickled_dataset_in_worker_processes(store):
    ds = open_store(str(store), fields=["agents", "track_id"])
    ds[0]  # opened file descriptors and caches must not travel
    clone = pickle.loads(pickle.dumps(ds))
    assert len(clone) == len(ds)
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        got = pool.map(_worker_read, [(ds, list(range(k, len(ds), 2))) for k in range(2)])
    want = [[ds[i]["agents"].sum() for i in range(k, len(ds), 2)] for k in range(2)]
    assert got == want


def test_incomplete_store(store, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(store, copy)
    victim = sorted((copy / "parts").iterdir())[1]
    (victim / "zarr.json").unlink()  # as if killed before completing
    with pytest.raises(StoreError, match=r"1 of 3 parts are not complete \(f00000-r0000005\)"):
        open_store(str(copy))
    with pytest.warns(UserWarning, match="serving the complete parts only"):
        ds = open_store(str(copy), allow_incomplete=True)
    assert len(ds) == 21


def test_reader_imports_nothing_heavy():
    code = ("import sys, wayhome_prep.reader, wayhome_prep.decode, wayhome_prep.metrics\n"
            "bad = [m for m in ('tensorflow', 'cv2', 'dask', 'distributed', 'click', 'torch', 'matplotlib')\n"
            "       if m in sys.modules]\n"
            "assert not bad, bad\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_decoding_own_heatmaps_lands_on_the_ground_truth(tmp_path, scenario_file, example_file):
    """The paper's sampler on a sample's own heatmap, mapped back with only what the store
    holds, lands within half a pixel of the true world position."""
    from wayhome_prep.decode import pixels_to_world, sample_heatmap

    out = tmp_path / "real"
    spec = load_spec("time")
    convert([str(scenario_file), str(example_file)], str(out), spec, ConvertOptions())
    ds = open_store(str(out))
    truth = {}
    for path, fmt in ((scenario_file, "scenario"), (example_file, "tf_example")):
        scn = parse_record(next(iter_records(str(path)))[1], fmt)
        for t in range(scn.num_tracks):
            truth[(scn.scenario_id, int(scn.track_ids[t]))] = scn.states[t]
    cfg = ds.config
    anchor = tuple(cfg["grid"]["anchor_rc"])
    checked = 0
    for i in range(len(ds)):
        s = ds[i]
        states = truth[(s["scenario_id"].decode(), int(s["track_id"]))]
        rc, conf = sample_heatmap(s["heatmap"].astype(np.float32), s["kernel_px"])
        for h, step in enumerate(cfg["horizon_steps"]):
            if not s["target_in_grid"][h]:
                continue
            ppm = float(s["ppm"][cfg["horizon_topview"][h]])
            assert np.all(np.abs(rc[h, 0] - s["target_px"][h]) <= 0.5 + 1e-4), (i, h)  # half a pixel per axis
            world = pixels_to_world(rc[h, 0], ppm, anchor, s["origin_world"], s["heading_world"])
            err = np.hypot(*(world - states[step, :2]))
            assert err <= 0.5 / ppm * np.sqrt(2) + 1e-3, (i, h, err)
            checked += 1
    assert checked >= 25
