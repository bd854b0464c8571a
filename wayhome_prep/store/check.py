"""``inspect`` and ``validate``: what a store holds, and whether it is sound."""

from __future__ import annotations

from collections import Counter

import numpy as np

from ..errors import StoreError
from ..layout import FUTURE_FEATURES
from ..specs import BuildSpec
from .fs import StoreFS
from .read import PartReader
from .schema import ARRAYS, NAMES, ROOT_KEYS, sample_shapes
from .store import read_root, scan_parts

_VALID = FUTURE_FEATURES.index("valid")


def inspect_store(url: str) -> dict:
    """Samples, parts, settings, bytes on disk per array and per sample, skip reasons."""
    fs = StoreFS(url)
    attrs = read_root(fs)
    complete, leftovers = scan_parts(fs)
    planned = [u["part_id"] for u in attrs.get("plan") or []]
    per_array: Counter = Counter()
    for p in complete:
        per_array.update(p.attrs.get("bytes_per_array", {}))
    samples = sum(p.num_samples for p in complete)
    total = sum(per_array.values())
    return {
        "store": url,
        "samples": samples,
        "parts_complete": len(complete),
        "parts_planned": len(planned),
        "parts_incomplete": len(leftovers) + len(set(planned) - {p.part_id for p in complete}),
        "inputs": len(attrs.get("inputs") or []),
        "spec": attrs["spec"],
        "num_topviews": attrs["num_topviews"],
        "horizons_s": attrs["horizons_s"],
        "horizon_topview": attrs["horizon_topview"],
        "bytes_per_array": dict(per_array.most_common()),
        "bytes_total": total,
        "bytes_on_disk": fs.tree_size(""),
        "bytes_per_sample": total / samples if samples else 0.0,
        "summary": attrs.get("summary"),
    }


def validate_store(url: str, full: bool = True, on_part=None) -> list[str]:
    """Problems found (empty list = valid): metadata, schema, completeness, counts and, with
    ``full``, every sample's values (no NaN, flags consistent, heatmaps in range).
    ``on_part(done, total)`` is called after each part (for a progress line)."""
    fs = StoreFS(url)
    try:
        attrs = read_root(fs)
    except StoreError as e:
        return [str(e)]
    problems = [f"root metadata: missing {k!r}" for k in ROOT_KEYS if k not in attrs]
    try:
        spec = BuildSpec.from_dict(attrs["spec"])
    except Exception as e:  # noqa: BLE001 - reported, not raised
        return problems + [f"root metadata: the build spec does not load ({e})"]
    complete, leftovers = scan_parts(fs)
    planned = [u["part_id"] for u in attrs.get("plan") or []]
    have = {p.part_id for p in complete}
    problems += [f"part {p}: planned but not complete" for p in planned if p not in have]
    problems += [f"part {p}: not in the plan" for p in sorted(have - set(planned))]
    problems += [f"parts/{name}: incomplete leftover (rerun convert to clean it up)" for name in leftovers]
    shapes = sample_shapes(spec)
    summary = attrs.get("summary") or {}
    n_total = 0
    for done, p in enumerate(complete, 1):
        problems += _check_part(fs, p, shapes, spec, full)
        n_total += p.num_samples
        if on_part:
            on_part(done, len(complete))
    if summary and summary.get("samples") != n_total:
        problems.append(f"summary: {summary.get('samples')} samples, the parts hold {n_total}")
    if summary and not summary.get("accounted", True):
        problems.append("summary: tracks to predict written + skipped != tracks to predict")
    return problems


def _check_part(fs: StoreFS, p, shapes: dict, spec: BuildSpec, full: bool) -> list[str]:
    try:
        reader = PartReader(fs, p, shapes, NAMES)
    except StoreError as e:
        return [str(e)]
    out = []
    st = p.attrs.get("stats", {})
    if st.get("predict_written", 0) + st.get("extra_written", 0) != p.num_samples:
        out.append(f"part {p.part_id}: stats count {st.get('predict_written')} + "
                   f"{st.get('extra_written')} samples, the arrays hold {p.num_samples}")
    if full:
        out += _check_values(reader, spec)
    reader.close()
    return out


def _check_values(reader: PartReader, spec: BuildSpec) -> list[str]:
    out: list[str] = []
    where = f"part {reader.part_id}"
    for j in range(reader.num_samples):
        s = {a.name: reader.read(a.name, j) for a in ARRAYS}
        out += [f"{where} sample {j}: {m}" for m in _sample_problems(s)]
        if len(out) > 50:
            out.append(f"{where}: too many problems, stopping")
            break
    return out


def _sample_problems(s: dict) -> list[str]:
    out = []
    for a in ARRAYS:
        if a.dtype.startswith("float") and not np.all(np.isfinite(s[a.name].astype(np.float64))):
            out.append(f"{a.name} has NaN or inf")
    valid, inside = s["target_valid"], s["target_in_grid"]
    if np.any(inside & ~valid):
        out.append("target_in_grid set where target_valid is not")
    heat = s["heatmap"].astype(np.float32)
    if heat.min() < 0 or heat.max() > 1:
        out.append(f"heatmap values outside [0, 1] ({heat.min()}..{heat.max()})")
    empty = heat.reshape(heat.shape[0], -1).max(axis=1) <= 0
    if np.any(empty & inside):
        out.append("heatmap empty where the target is inside the grid")
    if np.any(~empty & ~inside):
        out.append("heatmap non-zero where the target is unobserved or outside the grid")
    if np.any(s["ppm"] <= 0):
        out.append("ppm <= 0")
    if not 0.5 <= float(s["gamma"]) <= 1.0:
        out.append(f"gamma {float(s['gamma'])} outside [0.5, 1]")
    if np.any(s["kernel_px"] < 1):
        out.append("kernel_px < 1")
    if int(s["agent_track_ids"][0]) != int(s["track_id"]):
        out.append("agent slot 0 is not the target")
    fv = s["future"][:, _VALID]
    if not np.all((fv == 0) | (fv == 1)):
        out.append("future valid flags other than 0 / 1")
    tv = s["topview"]
    if not np.all((tv == 0) | (tv == 255)) and not np.any((tv > 0) & (tv < 255)):
        out.append("topview values outside 0..255")
    return out
