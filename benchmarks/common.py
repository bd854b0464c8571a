"""Shared helpers of the benchmark scripts: timing (medians, interleaved repeats), the real
records, realistic synthetic inputs, and the results file."""

from __future__ import annotations

import gc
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


def timed_call(fn) -> float:
    """Seconds of one ``fn()`` call with the garbage collector held off (a collection
    triggered by *another* function's garbage must not land in this measurement)."""
    gc.collect()
    gc.disable()
    try:
        t = time.perf_counter()
        fn()
        return time.perf_counter() - t
    finally:
        gc.enable()


def median_ms(fn, repeat: int = 30, warmup: int = 3) -> float:
    """Median wall time of ``fn()`` in milliseconds."""
    for _ in range(warmup):
        fn()
    return 1e3 * statistics.median([timed_call(fn) for _ in range(repeat)])


def interleaved_ms(fns: dict, repeat: int = 30, warmup: int = 2, block: int = 5) -> dict:
    """Medians of several functions measured in alternating blocks of ``block`` calls, so
    that slow and fast phases of a shared machine hit all of them alike."""
    for f in fns.values():
        for _ in range(warmup):
            f()
    ts = {k: [] for k in fns}
    for _ in range(max(1, repeat // block)):
        for k, f in fns.items():
            f()  # re-warm caches after the other function
            ts[k] += [timed_call(f) for _ in range(block)]
    return {k: 1e3 * statistics.median(v) for k, v in ts.items()}


REFERENCE_FROMSTRING_MS = 1.3  # shared/docs/measured.md: Scenario.FromString of the real record


def reference_call():
    """The machine-speed probe: protobuf's C parser on the real Scenario record (1.3 ms in
    shared/docs/measured.md, the machine the targets were set on)."""
    from wayhome_prep.parse.protos import scenario_pb2

    data = first_record(SCENARIO_FILE)
    parse = scenario_pb2().Scenario.FromString
    return lambda: parse(data)


def machine_factor(repeat: int = 40) -> float:
    """How much slower this machine is right now than the reference machine: the probe's
    median time over 1.3 ms. The shared 2-core machine drifts by 2x between phases a minute
    or so long; benchmarks print their numbers raw and divided by this factor, measured
    interleaved with the work where the work is short, before and after it otherwise."""
    return median_ms(reference_call(), repeat=repeat) / REFERENCE_FROMSTRING_MS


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
