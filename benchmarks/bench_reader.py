"""Reader throughput: shuffled batches of 64 full samples (top view, agents, heatmaps, ground
truth) from a warm page cache, against the peer-style one-npz-per-sample layout read the
same way (background threads filling batches), and zarr-python on the same store.

    python benchmarks/bench_reader.py [--scenarios 400] [--threads 4]

Target: >= 1500 samples/s on this 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from common import machine_factor, save, table

from wayhome_prep.convert import ConvertOptions, convert
from wayhome_prep.reader import open_store
from wayhome_prep.specs import BuildSpec
from wayhome_prep.synth import write_synthetic

FIELDS = ["topview", "agents", "heatmap", "future"]


def ours(store: str, batch: int, threads: int, epochs: int) -> float:
    ds = open_store(store, fields=FIELDS)
    n = 0
    t = time.perf_counter()
    for e in range(epochs):
        for b in ds.iter_batches(batch, shuffle=True, seed=0, epoch=e, num_threads=threads, prefetch=2 * threads):
            n += len(b["future"])
    return n / (time.perf_counter() - t)


def ours_shard_order(store: str, batch: int, threads: int, epochs: int) -> float:
    ds = open_store(store, fields=FIELDS)
    n = 0
    t = time.perf_counter()
    for e in range(epochs):
        for b in ds.iter_batches(batch, seed=0, epoch=e, num_threads=threads, prefetch=2 * threads, order="shard"):
            n += len(b["future"])
    return n / (time.perf_counter() - t)


def npz_reader(files: list[str], batch: int, threads: int, epochs: int) -> float:
    def load(idx):
        out = {f: [] for f in FIELDS}
        for i in idx:
            with np.load(files[i]) as z:
                for f in FIELDS:
                    out[f].append(z[f])
        return {f: np.stack(v) for f, v in out.items()}

    n = 0
    t = time.perf_counter()
    with ThreadPoolExecutor(threads) as pool:
        for e in range(epochs):
            perm = np.random.default_rng([0, e]).permutation(len(files))
            chunks = [perm[k:k + batch] for k in range(0, len(perm), batch)]
            for b in pool.map(load, chunks):
                n += len(b["future"])
    return n / (time.perf_counter() - t)


def zarr_python(store: str, batch: int, samples: int) -> float:
    """zarr-python 3 reading the same store, sample by sample (no batch API is faster:
    orthogonal selection on sharded arrays was measured at ~7 samples/s)."""
    import zarr

    root = zarr.open_group(store, mode="r")
    parts = [root["parts"][k] for k in sorted(root["parts"].group_keys())]
    index = [(p, j) for p, g in enumerate(parts) for j in range(g.attrs["num_samples"])]
    perm = np.random.default_rng(0).permutation(len(index))[:samples]
    arrs = [{f: g[f] for f in FIELDS} for g in parts]
    t = time.perf_counter()
    for i in perm:
        p, j = index[i]
        for f in FIELDS:
            arrs[p][f][j]
    return len(perm) / (time.perf_counter() - t)


def main() -> dict:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", type=int, default=400)
    ap.add_argument("--threads", type=int, default=4)
    ap.add_argument("--epochs", type=int, default=2)
    ap.add_argument("--batch", type=int, default=64)
    args = ap.parse_args()
    factor_before = machine_factor()
    work = Path(tempfile.mkdtemp(prefix="wayhome-read-"))
    try:
        paths = write_synthetic(str(work / "in"), args.scenarios, files=4, seed=5)
        store = str(work / "store")
        convert(paths, store, BuildSpec(), ConvertOptions(workers=2))
        ds = open_store(store, fields=FIELDS)
        npz_dir = work / "npz"
        npz_dir.mkdir()
        files = []
        for i in range(len(ds)):
            f = str(npz_dir / f"{i:08d}.npz")
            np.savez_compressed(f, **ds[i])
            files.append(f)
        # warm the page cache for both layouts
        ours(store, args.batch, args.threads, 1)
        npz_reader(files, args.batch, args.threads, 1)
        res = {"samples": len(ds), "batch": args.batch, "threads": args.threads,
               "ours_random": ours(store, args.batch, args.threads, args.epochs),
               "ours_shard_order": ours_shard_order(store, args.batch, args.threads, args.epochs),
               "ours_1_thread": ours(store, args.batch, 1, 1),
               "npz_per_sample": npz_reader(files, args.batch, args.threads, args.epochs),
               "zarr_python": zarr_python(store, args.batch, min(300, len(ds)))}
        base = res["npz_per_sample"]
        factor = res["machine_factor"] = (factor_before + machine_factor()) / 2
        rows = [[k, f"{res[k]:.0f}", f"{res[k] * factor:.0f}", f"{res[k] / base:.2f}x"] for k in
                ("ours_random", "ours_shard_order", "ours_1_thread", "npz_per_sample", "zarr_python")]
        print(f"{len(ds)} samples, batches of {args.batch}, {args.threads} threads, warm page cache")
        print(table(rows, ["reader", "samples/s", "at ref.", "vs npz"]))
        print(f"machine factor {factor:.2f} (mean before / after); 'at ref.' = samples/s x factor")
        print("target >= 1500 samples/s:", "yes" if res["ours_random"] >= 1500 else "NO")
        res["disk_bytes_store"] = sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(store) for f in fs)
        res["disk_bytes_npz"] = sum(os.path.getsize(f) for f in files)
        save("reader", res)
        return res
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
