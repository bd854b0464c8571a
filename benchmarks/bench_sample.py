"""Sample building speed on one core: top view + agent features + ground truth + heatmaps.

    python benchmarks/bench_sample.py [--repeat 30]

Per sample: the median time of ``ScenarioSamples.build`` (velocity scaling, 3 gaussian
heatmaps; and with all 80 horizons), plus the per-scenario set-up amortised over the
scenario's samples. The baseline, measured in the same run, is the straightforward way:
transform and split the map per sample, one cv2 call per polyline and per box, full-frame
``np.exp`` heatmaps, a Python loop over agents. Targets: <= 3 ms (3 horizons), <= 6 ms (80).
"""

from __future__ import annotations

import argparse
import statistics
import time

import cv2
import numpy as np
from common import (
    EXAMPLE_FILE,
    REFERENCE_FROMSTRING_MS,
    SCENARIO_FILE,
    first_record,
    reference_call,
    save,
    table,
    timed_call,
)

from wayhome_prep.parse import parse_record
from wayhome_prep.sample import ScenarioSamples
from wayhome_prep.scale import speed_scale
from wayhome_prep.specs import BuildSpec, parse_horizons
from wayhome_prep.synth import generate_scenario
from wayhome_prep.womd import RoadChannel


def naive_sample(scn, track: int, spec: BuildSpec) -> dict:
    """The obvious implementation, for comparison (same content, no precomputation)."""
    h, w = spec.grid.height, spec.grid.width
    r0, c0 = spec.grid.anchor
    st = scn.states
    o, hd = st[track, 10, :2], st[track, 10, 6]
    speed = float(np.hypot(*st[track, 10, 7:9]))
    ppm = 1.0 / float(speed_scale(speed))
    c, s = np.cos(hd), np.sin(hd)

    def px(xy):
        d = xy - o
        x, y = d[..., 0] * c + d[..., 1] * s, -d[..., 0] * s + d[..., 1] * c
        return np.stack([c0 + x * ppm, r0 - y * ppm], -1)

    top = np.zeros((27, h, w), np.uint8)
    rm = scn.roadmap
    for ch in RoadChannel:
        for f in np.flatnonzero(rm.channel_mask(ch)):
            pts = np.round(px(rm.points[rm.offsets[f]:rm.offsets[f + 1], :2]) * 16).astype(np.int32)
            if ch == RoadChannel.CROSSWALKS:
                cv2.fillPoly(top[ch], [pts], 255, cv2.LINE_8, 4)
            else:
                cv2.polylines(top[ch], [pts], False, 255, 1, cv2.LINE_8, 4)
    for a in range(scn.num_tracks):
        for t in range(11):
            if st[a, t, 9] == 0:
                continue
            x, y, yaw, ln, wd = st[a, t, 0], st[a, t, 1], st[a, t, 6], st[a, t, 3], st[a, t, 4]
            cc, ss = np.cos(yaw), np.sin(yaw)
            corners = np.array([[x + cc * ln / 2 - ss * wd / 2, y + ss * ln / 2 + cc * wd / 2],
                                [x + cc * ln / 2 + ss * wd / 2, y + ss * ln / 2 - cc * wd / 2],
                                [x - cc * ln / 2 + ss * wd / 2, y - ss * ln / 2 - cc * wd / 2],
                                [x - cc * ln / 2 - ss * wd / 2, y - ss * ln / 2 + cc * wd / 2]])
            ch = 5 + t if a == track else 16 + t
            cv2.fillPoly(top[ch], [np.round(px(corners) * 16).astype(np.int32)], 255, cv2.LINE_8, 4)
    feats = np.zeros((128, 11, 11), np.float32)
    order = sorted((a for a in range(scn.num_tracks) if a != track and st[a, :11, 9].any()),
                   key=lambda a: np.hypot(*(st[a, 10, :2] - o)))
    for slot, a in enumerate([track] + order[:127]):
        for t in range(11):
            if st[a, t, 9]:
                d = st[a, t, :2] - o
                feats[slot, t, :3] = (d[0] * c + d[1] * s, -d[0] * s + d[1] * c, 1)
                feats[slot, t, 3:5] = (st[a, t, 7] * c + st[a, t, 8] * s, -st[a, t, 7] * s + st[a, t, 8] * c)
                feats[slot, t, 5:8] = (np.hypot(*st[a, t, 7:9]), st[a, t, 4], st[a, t, 3])
                feats[slot, t, 8:11] = (st[a, t, 6] - hd, np.arctan2(*st[a, t, 7:9][::-1]) - hd, scn.object_types[a])
    rows, cols = np.mgrid[0:h, 0:w]
    heat = np.zeros((len(spec.horizons), h, w), np.float16)
    for k, step in enumerate(spec.horizon_steps):
        if st[track, step, 9]:
            rc = px(st[track, step, :2])
            heat[k] = np.exp(-((rows - rc[1]) ** 2 + (cols - rc[0]) ** 2) / (2 * spec.target.sigma_px ** 2))
    return {"topview": top, "agents": feats, "heatmap": heat}


def case_times(scn, spec: BuildSpec, repeat: int, naive: bool) -> dict:
    t = time.perf_counter()
    ss = ScenarioSamples(scn, spec)
    setup_ms = 1e3 * (time.perf_counter() - t)
    n = len(ss)
    fast, slow, ref = [], [], []
    probe = reference_call()
    for _ in range(repeat):
        for k in range(n):
            ss.build(k)  # warm
            fast += [timed_call(lambda: ss.build(k)) for _ in range(3)]
            ref.append(timed_call(probe))
            if naive:
                slow.append(timed_call(lambda: naive_sample(scn, int(ss.selection.track_indices[k]), spec)))
    med = 1e3 * statistics.median(fast)
    return {"samples": n, "build_ms": med, "setup_ms": setup_ms, "amortised_ms": med + setup_ms / max(n, 1),
            "naive_ms": 1e3 * statistics.median(slow) if slow else None,
            "machine_factor": 1e3 * statistics.median(ref) / REFERENCE_FROMSTRING_MS}


def main() -> dict:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=10)
    args = ap.parse_args()
    scenes = {
        "real Scenario record": parse_record(first_record(SCENARIO_FILE), "scenario"),
        "real tf.Example record": parse_record(first_record(EXAMPLE_FILE), "tf_example"),
        "synthetic (250 tracks)": generate_scenario(5, 1, num_tracks=250),
    }
    rows, out = [], {}
    for horizons, target in (("3,5,8", 3.0), ("all", 6.0)):
        spec = BuildSpec(horizons=parse_horizons(horizons))
        for name, scn in scenes.items():
            r = case_times(scn, spec, args.repeat, naive=horizons == "3,5,8")
            out[f"{name} / {horizons}"] = r
            rows.append([name, horizons, r["samples"], f"{r['build_ms']:.2f}", f"{r['amortised_ms']:.2f}",
                         f"{r['amortised_ms'] / r['machine_factor']:.2f}",
                         "-" if r["naive_ms"] is None else f"{r['naive_ms']:.1f}",
                         "-" if r["naive_ms"] is None else f"{r['naive_ms'] / r['build_ms']:.1f}x",
                         "yes" if r["amortised_ms"] <= target else "NO"])
    print(table(rows, ["scene", "horizons", "samples", "ms/sample", "+setup", "at ref.", "naive ms", "speedup", "target"]))
    print("at ref. = (ms/sample + setup) / machine factor (the probe measured interleaved; see common.py)")
    save("sample", out)
    return out


if __name__ == "__main__":
    main()
