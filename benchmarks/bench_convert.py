"""End-to-end ``convert`` throughput, size on disk and memory, against a peer-style baseline.

    python benchmarks/bench_convert.py [--synthetic 240] [--copies 60]

Inputs: the two real records replicated (``--copies`` each) and synthetic WOMD files. For
each: ``convert`` with 1 worker (in process) and 2 workers (a local Dask cluster, start-up
included), default settings (velocity scaling, 3 gaussian heatmaps); and, in the same run,
the MotionCNN-style baseline: the same samples written as one ``np.savez_compressed`` file
each. Targets: >= 150 samples/s on 1 worker, >= 1.7x that on 2, <= 32 KB per sample.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from common import EXAMPLE_FILE, SCENARIO_FILE, first_record, machine_factor, save, table

from wayhome_prep.convert import ConvertOptions, convert
from wayhome_prep.io.tfrecord import iter_records, write_records
from wayhome_prep.parse import detect_format, parse_record
from wayhome_prep.sample import ScenarioSamples
from wayhome_prep.specs import BuildSpec
from wayhome_prep.store.check import inspect_store
from wayhome_prep.synth import write_synthetic


def replicated(dirpath: Path, copies: int) -> list[str]:
    out = []
    for src, name in ((SCENARIO_FILE, "real-scenario.tfrecord"), (EXAMPLE_FILE, "real-example.tfrecord")):
        write_records(str(dirpath / name), [first_record(src)] * copies)
        out.append(str(dirpath / name))
    return out


def run_convert(inputs, store: Path, workers: int) -> dict:
    shutil.rmtree(store, ignore_errors=True)
    t = time.perf_counter()
    summary, prog = convert(inputs, str(store), BuildSpec(), ConvertOptions(workers=workers, records_per_part=16))
    dt = time.perf_counter() - t
    info = inspect_store(str(store))
    return {"samples": summary["samples"], "seconds": dt, "samples_per_s": summary["samples"] / dt,
            "bytes_per_sample": info["bytes_on_disk"] / max(summary["samples"], 1),
            "data_bytes_per_sample": info["bytes_per_sample"], "bytes_on_disk": info["bytes_on_disk"],
            "bytes_per_array_per_sample": {k: v / max(summary["samples"], 1) for k, v in info["bytes_per_array"].items()},
            "peak_rss_mb": prog.peak_rss_mb}


def run_npz(inputs, out: Path) -> dict:
    """The peer-style prerender: the same samples, one compressed .npz each."""
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    t = time.perf_counter()
    n = 0
    spec = BuildSpec()
    for path in inputs:
        for idx, data in iter_records(path):
            scn = parse_record(data, detect_format(data), path, idx)
            for s in ScenarioSamples(scn, spec):
                np.savez_compressed(out / f"{n:08d}.npz", **s)
                n += 1
    dt = time.perf_counter() - t
    size = sum(os.path.getsize(out / f) for f in os.listdir(out))
    return {"samples": n, "seconds": dt, "samples_per_s": n / dt, "bytes_per_sample": size / n, "files": n}


def main() -> dict:
    ap = argparse.ArgumentParser()
    ap.add_argument("--synthetic", type=int, default=240, help="synthetic scenarios")
    ap.add_argument("--copies", type=int, default=60, help="copies of each real record")
    ap.add_argument("--keep", action="store_true")
    args = ap.parse_args()
    factor_before = machine_factor()
    work = Path(tempfile.mkdtemp(prefix="wayhome-bench-"))
    try:
        real_dir, syn_dir = work / "real", work / "synthetic"
        real_dir.mkdir()
        inputs = {"real records replicated": replicated(real_dir, args.copies),
                  "synthetic": write_synthetic(str(syn_dir), args.synthetic, files=4, seed=3)}
        out, rows = {}, []
        for name, paths in inputs.items():
            r1 = run_convert(paths, work / "s1", 1)
            r2 = run_convert(paths, work / "s2", 2)
            npz = run_npz(paths, work / "npz")
            out[name] = {"workers_1": r1, "workers_2": r2, "npz_baseline": npz,
                         "scaling_2_over_1": r2["samples_per_s"] / r1["samples_per_s"]}
            for label, r in (("convert, 1 worker", r1), ("convert, 2 workers", r2), ("npz per sample", npz)):
                rows.append([name, label, r["samples"], f"{r['seconds']:.1f}", f"{r['samples_per_s']:.0f}",
                             f"{r['samples_per_s'] / npz['samples_per_s']:.2f}x", f"{r['bytes_per_sample'] / 1e3:.1f}",
                             f"{r.get('peak_rss_mb', 0):.0f}" if "peak_rss_mb" in r else "-"])
        factor = (factor_before + machine_factor()) / 2
        for r in rows:
            r.insert(5, f"{float(r[4]) * factor:.0f}")
        print(table(rows, ["input", "writer", "samples", "s", "samples/s", "at ref.", "vs npz", "KB/sample", "peak MB"]))
        for name, r in out.items():
            print(f"{name}: 2 workers / 1 worker = {r['scaling_2_over_1']:.2f}x")
        print(f"machine factor {factor:.2f} (mean before / after); 'at ref.' = samples/s x factor")
        out["machine_factor"] = factor
        save("convert", out)
        return out
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
