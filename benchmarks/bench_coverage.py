"""coverage-report speed: scenarios per second on one core (tracks only are parsed), with and
without the oracle (which renders and decodes heatmaps), on synthetic and real records.

    python benchmarks/bench_coverage.py [--scenarios 300]

Target: >= 200 scenarios/s per core for the counts.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from common import EXAMPLE_FILE, SCENARIO_FILE, first_record, save, table

from wayhome_prep.coverage import CoverageSpec
from wayhome_prep.coverage_report import coverage_report
from wayhome_prep.io.tfrecord import write_records
from wayhome_prep.synth import write_synthetic


def timed(inputs, out, spec) -> tuple[float, dict]:
    t = time.perf_counter()
    doc = coverage_report(inputs, str(out), spec, workers=1)
    return time.perf_counter() - t, doc


def main() -> dict:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", type=int, default=300)
    ap.add_argument("--copies", type=int, default=150)
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="wayhome-cov-"))
    try:
        inputs = {
            "synthetic": write_synthetic(str(work / "syn"), args.scenarios, files=2, seed=9),
            "real records replicated": [],
        }
        for src, name in ((SCENARIO_FILE, "a.tfrecord"), (EXAMPLE_FILE, "b.tfrecord")):
            write_records(str(work / name), [first_record(src)] * args.copies)
            inputs["real records replicated"].append(str(work / name))
        rows, out = [], {}
        for name, paths in inputs.items():
            for label, k in (("counts only", 0), ("counts + oracle (16/unit)", 16)):
                dt, doc = timed(paths, work / "out", CoverageSpec(oracle_per_unit=k))
                rate = doc["input"]["scenarios"] / dt
                out[f"{name} / {label}"] = {"scenarios": doc["input"]["scenarios"], "targets": doc["input"]["targets"],
                                            "seconds": dt, "scenarios_per_s": rate}
                rows.append([name, label, doc["input"]["scenarios"], f"{dt:.2f}", f"{rate:.0f}",
                             "yes" if rate >= 200 or k else "NO"])
        print(table(rows, ["input", "what", "scenarios", "s", "scenarios/s", ">= 200/s"]))
        save("coverage", out)
        return out
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
