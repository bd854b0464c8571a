"""Parse speed: bytes of one record -> validated Scenario, fast wire decoder vs the naive
protobuf attribute-access path, measured interleaved in the same run.

    python benchmarks/bench_parse.py [--repeat 40]

Cases: the real Scenario record (83 tracks, 19.6k map points), a synthetic scenario with 257
tracks (like the held-back record), the same with the ObjectState fields in another order,
and the real tf.Example record. Target: <= 6 ms median per Scenario record.
"""

from __future__ import annotations

import argparse

from common import (
    EXAMPLE_FILE,
    REFERENCE_FROMSTRING_MS,
    SCENARIO_FILE,
    first_record,
    interleaved_ms,
    reference_call,
    save,
    table,
)

from wayhome_prep.io.encode import encode_scenario
from wayhome_prep.parse import parse_record
from wayhome_prep.scenario import scenario_diff
from wayhome_prep.synth import generate_scenario


def main() -> dict:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=40)
    args = ap.parse_args()
    big = generate_scenario(11, 0, num_tracks=257)
    cases = {
        "real Scenario (83 tracks)": first_record(SCENARIO_FILE),
        "synthetic Scenario (257 tracks)": encode_scenario(big),
        "synthetic, other field order": encode_scenario(big, state_order=[11, 10, 9, 8, 7, 6, 5, 4, 3, 2]),
    }
    rows, out = [], {}
    probe = reference_call()
    for name, data in cases.items():
        fast = parse_record(data, "scenario", fast=True)
        naive = parse_record(data, "scenario", fast=False)
        assert scenario_diff(fast, naive) == [], name
        m = interleaved_ms({"fast": lambda: parse_record(data, "scenario", fast=True),
                            "naive": lambda: parse_record(data, "scenario", fast=False),
                            "probe": probe}, args.repeat)
        factor = m["probe"] / REFERENCE_FROMSTRING_MS
        out[name] = {"tracks": fast.num_tracks, "map_points": int(fast.roadmap.points.shape[0]),
                     "fast_ms": m["fast"], "naive_ms": m["naive"], "speedup": m["naive"] / m["fast"],
                     "machine_factor": factor}
        rows.append([name, fast.num_tracks, fast.roadmap.points.shape[0], f"{m['fast']:.2f}",
                     f"{m['fast'] / factor:.2f}", f"{m['naive']:.2f}",
                     f"{m['naive'] / m['fast']:.1f}x", "yes" if m["fast"] <= 6.0 else "NO"])
    ex = first_record(EXAMPLE_FILE)
    m = interleaved_ms({"fast": lambda: parse_record(ex, "tf_example"), "probe": probe}, args.repeat)
    factor = m["probe"] / REFERENCE_FROMSTRING_MS
    out["real tf.Example (128 agents)"] = {"fast_ms": m["fast"], "machine_factor": factor}
    rows.append(["real tf.Example (128 agents)", 128, 20000, f"{m['fast']:.2f}", f"{m['fast'] / factor:.2f}",
                 "-", "-", "-"])
    print(table(rows, ["case", "tracks", "map pts", "fast ms", "at ref.", "naive ms", "speedup", "<= 6 ms"]))
    print("at ref. = fast ms / machine factor, the factor being protobuf's own parse of the real record "
          "(measured interleaved with each case) over its 1.3 ms in shared/docs/measured.md")
    save("parse", out)
    return out


if __name__ == "__main__":
    main()
