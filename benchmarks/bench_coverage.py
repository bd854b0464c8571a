"""coverage-report speed on one core: the counting work a worker does per unit (tracks only
are parsed), with and without the oracle (which renders and decodes heatmaps), and the whole
command including writing coverage.json / .md / .png (a fixed ~1-2 s that a real dataset
amortises), on synthetic and real records.

    python benchmarks/bench_coverage.py [--scenarios 300]

Target: >= 200 scenarios/s per core for the counts.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from common import EXAMPLE_FILE, SCENARIO_FILE, first_record, machine_factor, save, table

from wayhome_prep.coverage import CoverageSpec
from wayhome_prep.coverage_report import count_records_unit, coverage_report, plan_coverage
from wayhome_prep.io.tfrecord import write_records
from wayhome_prep.synth import write_synthetic


def timed(inputs, out, spec) -> tuple[float, dict]:
    t = time.perf_counter()
    doc = coverage_report(inputs, str(out), spec, workers=1)
    return time.perf_counter() - t, doc


def counting(inputs, spec) -> tuple[float, int]:
    """Seconds and scenarios of the per-unit work alone (what each worker runs)."""
    units, _ = plan_coverage(inputs, None)
    t = time.perf_counter()
    n = sum(count_records_unit(u, spec).scenarios for u in units)
    return time.perf_counter() - t, n


def main() -> dict:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", type=int, default=300)
    ap.add_argument("--copies", type=int, default=150)
    args = ap.parse_args()
    factor_before = machine_factor()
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
            for label, k in (("counts", 0), ("counts + oracle (16 targets/unit)", 16)):
                spec = CoverageSpec(oracle_per_unit=k)
                dt, n = counting(paths, spec)
                total, doc = timed(paths, work / "out", spec)
                out[f"{name} / {label}"] = {"scenarios": n, "targets": doc["input"]["targets"],
                                            "unit_seconds": dt, "scenarios_per_s": n / dt,
                                            "command_seconds": total, "command_scenarios_per_s": n / total}
                rows.append([name, label, n, f"{n / dt:.0f}", f"{n / total:.0f}",
                             ("yes" if n / dt >= 200 else "NO") if not k else "-"])
        factor = (factor_before + machine_factor()) / 2
        for r in rows:
            r.insert(4, f"{float(r[3]) * factor:.0f}")
        print(table(rows, ["input", "what", "scenarios", "scen/s (work)", "at ref.", "scen/s (command)", ">= 200/s"]))
        print(f"machine factor {factor:.2f} (mean before / after); 'at ref.' = scenarios/s (work) x factor")
        out["machine_factor"] = factor
        save("coverage", out)
        return out
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
