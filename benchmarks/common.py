"""Shared helpers of the benchmark scripts: timing (medians, interleaved repeats), the real
records, realistic synthetic inputs, and the results file."""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

WOMD = Path(os.environ.get("WAYHOME_WOMD_DIR", ROOT.parent / "shared" / "data" / "womd"))
SCENARIO_FILE = WOMD / "motion_data_one_scenario.tfrecord"
EXAMPLE_FILE = WOMD / "motion_data_one_example.tfrecord"
RESULTS = ROOT / "benchmarks" / "results"


def median_ms(fn, repeat: int = 30, warmup: int = 3) -> float:
    """Median wall time of ``fn()`` in milliseconds."""
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts)


def interleaved_ms(fns: dict, repeat: int = 30, warmup: int = 2) -> dict:
    """Medians of several functions measured in alternation (shared machine noise hits all)."""
    for f in fns.values():
        for _ in range(warmup):
            f()
    ts = {k: [] for k in fns}
    for _ in range(repeat):
        for k, f in fns.items():
            t = time.perf_counter()
            f()
            ts[k].append(time.perf_counter() - t)
    return {k: 1e3 * statistics.median(v) for k, v in ts.items()}


def first_record(path: Path) -> bytes:
    from wayhome_prep.io.tfrecord import iter_records

    return next(iter_records(str(path)))[1]


def save(name: str, data: dict) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    p = RESULTS / f"{name}.json"
    p.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    return p


def table(rows: list[list], header: list[str]) -> str:
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]
    fmt = "  ".join(f"{{:{w}}}" for w in widths)
    return "\n".join([fmt.format(*header), fmt.format(*["-" * w for w in widths])] + [fmt.format(*map(str, r)) for r in rows])
