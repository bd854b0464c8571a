"""``coverage-report``: inputs -> per-unit counts (serial or Dask) -> coverage.json / .md / .png.

Inputs are raw TFRecords (either format; tracks only are parsed) or one converted store (its
agent-frame ``future`` is used directly). Units are record ranges of files, or parts of the
store; their counts simply add up, so any number of workers gives the same report.
"""

from __future__ import annotations

import functools
import json
import os
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from .coverage import (
    ORACLE_HORIZONS,
    TYPE_NAMES,
    VELOCITY,
    Counts,
    CoverageSpec,
    Oracle,
    count,
    coverage_fraction,
    oracle,
    recommend,
    records,
    scenario_futures,
    store_futures,
)
from .errors import MissingDependencyError, RecordError
from .execute import execute
from .parse import detect_format, parse_record
from .plan import Unit
from .womd import STEP_HZ


@dataclass
class UnitResult:
    counts: Counts
    oracle: Oracle
    records: int = 0
    scenarios: int = 0
    failed: Counter = field(default_factory=Counter)
    messages: list = field(default_factory=list)


def _is_store(path: str) -> bool:
    meta = os.path.join(path, "zarr.json")
    if "://" in path or not os.path.isfile(meta):
        return False
    try:
        with open(meta) as f:
            return bool(json.load(f).get("attributes", {}).get("wayhome_prep"))
    except (OSError, json.JSONDecodeError):
        return False


def count_records_unit(unit: Unit, spec: CoverageSpec) -> UnitResult:
    """Counts of one record range (tracks only; bad records are counted, not fatal)."""
    from .part import Tally, error_reason, unit_records  # noqa: PLC0415

    res = UnitResult(Counts.zeros(spec), Oracle.zeros(spec))
    tally = Tally()
    budget = spec.oracle_per_unit
    for idx, data in unit_records(unit, tally, "skip"):
        res.records += 1
        try:
            fmt = unit.fmt or detect_format(data, unit.path, idx)
            scn = parse_record(data, fmt, unit.path, idx, tracks_only=True)
        except MissingDependencyError:
            raise
        except RecordError as e:
            res.failed[error_reason(e)] += 1
            res.messages.append(str(e))
            continue
        res.scenarios += 1
        fut = scenario_futures(scn, spec.object_types)
        res.counts = res.counts.add(count(fut, spec))
        if budget > 0 and fut.xy.shape[0]:
            part = oracle(fut, CoverageSpec(**{**asdict(spec), "oracle_per_unit": budget}))
            res.oracle = res.oracle.add(part)
            budget -= min(budget, fut.xy.shape[0])
    res.failed.update(tally.failed)
    res.messages += tally.messages
    return res


def count_store_unit(unit: Unit, spec: CoverageSpec) -> UnitResult:
    """Counts of one part of a converted store (its tracks to predict only)."""
    from .reader import open_store  # noqa: PLC0415

    ds = open_store(unit.path, fields=["future", "object_type", "speed", "is_predict"], allow_incomplete=True)
    part = next(p for p in ds.parts if p.part_id == unit.part_id)
    n = part.num_samples
    future = np.stack([part.read("future", j) for j in range(n)]) if n else np.zeros((0, 80, 6), np.float32)
    fut = store_futures(future, part.tiny("object_type")[:n], part.tiny("speed")[:n],
                        part.tiny("is_predict")[:n], spec.object_types)
    return UnitResult(count(fut, spec), oracle(fut, spec))


def plan_coverage(inputs: Sequence[str], limit: int | None, records_per_unit: int = 256):
    """(units, count function kind): the parts of one store, or record ranges of files."""
    from .convert import ConvertOptions, plan_inputs  # noqa: PLC0415

    if len(inputs) == 1 and _is_store(str(inputs[0])):
        from .store.fs import StoreFS  # noqa: PLC0415
        from .store.store import scan_parts  # noqa: PLC0415

        complete, _ = scan_parts(StoreFS(str(inputs[0])))
        units = [Unit(p.part_id, str(inputs[0]), 0, 0, None) for p in complete]
        return units, "store"
    _, units, _ = plan_inputs(inputs, ConvertOptions(limit=limit, records_per_part=records_per_unit))
    return units, "records"


def coverage_report(inputs: Sequence[str], out_dir: str, spec: CoverageSpec, workers: int = 1,
                    scheduler: str | None = None, limit: int | None = None,
                    on_progress: Callable[[int, int, int], None] | None = None) -> dict:
    """Compute and write coverage.json, coverage.md and coverage.png; returns the JSON."""
    units, kind = plan_coverage(inputs, limit)
    fn = functools.partial(count_store_unit if kind == "store" else count_records_unit, spec=spec)
    total = UnitResult(Counts.zeros(spec), Oracle.zeros(spec))
    done = [0]

    def on_done(unit, res: UnitResult) -> None:
        total.counts = total.counts.add(res.counts)
        total.oracle = total.oracle.add(res.oracle)
        total.records += res.records
        total.scenarios += res.scenarios
        total.failed.update(res.failed)
        total.messages.extend(res.messages[: max(0, 20 - len(total.messages))])
        done[0] += 1
        if on_progress:
            on_progress(done[0], len(units), total.counts.targets)

    if on_progress:
        on_progress(0, len(units), 0)
    execute(units, fn, on_done, workers, scheduler)
    doc = report_document(total, spec, inputs, kind)
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "coverage.json"), "w") as f:
        json.dump(doc, f, indent=1)
    with open(os.path.join(out_dir, "coverage.md"), "w") as f:
        f.write(markdown(doc, total, spec))
    plot(total, spec, os.path.join(out_dir, "coverage.png"))
    return doc


def report_document(total: UnitResult, spec: CoverageSpec, inputs, kind: str) -> dict:
    settings = asdict(spec)
    settings["anchors"] = [list(a) for a in spec.anchors]
    settings["steps"] = list(spec.steps)
    return {
        "settings": settings,
        "input": {"paths": [str(p) for p in inputs], "kind": kind, "records": total.records,
                  "scenarios": total.scenarios, "targets": total.counts.targets,
                  "records_failed": dict(total.failed), "errors": total.messages},
        "recommended": recommend(total.counts, spec),
        "oracle": oracle_rows(total.oracle, spec),
        "records": records(total.counts, spec),
    }


def oracle_rows(o: Oracle, spec: CoverageSpec) -> list[dict]:
    rows = []
    for a, anchor in enumerate(spec.anchors):
        for s, scale in enumerate(spec.scales):
            for hi, h in enumerate(ORACLE_HORIZONS):
                for t, typ in enumerate(list(spec.object_types) + ["all"]):
                    m = o.measured[a, s, :, hi].sum() if typ == "all" else o.measured[a, s, t, hi]
                    x = o.misses[a, s, :, hi].sum() if typ == "all" else o.misses[a, s, t, hi]
                    rows.append({"anchor": list(anchor), "ppm": scale, "horizon_s": h,
                                 "object_type": TYPE_NAMES.get(typ, "all"), "measured": int(m),
                                 "misses": int(x), "miss_rate": float(x / m) if m else None})
    return rows


def _pct(x: float) -> str:
    return "–" if x != x else f"{100 * x:.2f}"


def _label(scale) -> str:
    return "velocity" if scale == VELOCITY else f"{scale:g} px/m"


def markdown(doc: dict, total: UnitResult, spec: CoverageSpec) -> str:
    frac = coverage_fraction(total.counts)
    inp = doc["input"]
    lines = [f"# Ground truth inside a {spec.height}x{spec.width} grid",
             "",
             f"{inp['targets']} tracks to predict from {inp['scenarios']} scenarios"
             + (f" ({sum(inp['records_failed'].values())} records unreadable)" if inp["records_failed"] else "")
             + f"; threshold {100 * spec.threshold:g} %. Values: % of valid ground-truth positions inside the grid.",
             ""]
    secs = [k for k, s in enumerate(spec.steps) if s % STEP_HZ == 0] or list(range(len(spec.steps)))
    for a, anchor in enumerate(spec.anchors):
        lines += [f"## Anchor pixel (row {anchor[0]:g}, col {anchor[1]:g})", "",
                  "| horizon | " + " | ".join(_label(s) for s in spec.scales) + " | recommended px/m |",
                  "|---" * (len(spec.scales) + 2) + "|"]
        table = doc["recommended"]["per_anchor"][a]["time_table"]
        for k in secs:
            rec = table[k][1]
            lines.append(f"| {spec.steps[k] / STEP_HZ:g} s | " + " | ".join(_pct(frac[a, s, k]) for s in range(len(spec.scales)))
                         + f" | {'none' if rec is None else f'{rec:g}'} |")
        lines.append("")
    lines += ["## Oracle miss-rate floor (ground-truth heatmap -> 6 sampled points -> Waymo miss rate)", "",
              f"First {spec.oracle_per_unit} targets of each unit; gaussian sigma {spec.sigma_px:g} px. "
              "What discretisation and the grid's extent alone cost before any model is trained.", "",
              "| anchor | scale | " + " | ".join(f"{h:g} s" for h in ORACLE_HORIZONS) + " |",
              "|---|---|" + "---|" * len(ORACLE_HORIZONS)]
    for a, anchor in enumerate(spec.anchors):
        for s, scale in enumerate(spec.scales):
            cells = []
            for hi in range(len(ORACLE_HORIZONS)):
                m, x = total.oracle.measured[a, s, :, hi].sum(), total.oracle.misses[a, s, :, hi].sum()
                cells.append(f"{100 * x / m:.2f} % (n={m})" if m else "–")
            lines.append(f"| ({anchor[0]:g}, {anchor[1]:g}) | {_label(scale)} | " + " | ".join(cells) + " |")
    lines.append("")
    return "\n".join(lines)


def plot(total: UnitResult, spec: CoverageSpec, path: str) -> str:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    frac = coverage_fraction(total.counts)
    t = np.array(spec.steps) / STEP_HZ
    fig, axes = plt.subplots(1, len(spec.anchors), figsize=(6.2 * len(spec.anchors), 4.6), squeeze=False, sharey=True)
    lowest = np.nanmin(frac) if np.isfinite(frac).any() else 0.9
    for a, anchor in enumerate(spec.anchors):
        ax = axes[0, a]
        for s, scale in enumerate(spec.scales):
            style = dict(lw=2.2, ls="--", color="black") if scale == VELOCITY else dict(lw=1.6)
            ax.plot(t, 100 * frac[a, s], label=_label(scale), **style)
        ax.axhline(100 * spec.threshold, color="red", lw=1, ls=":", label=f"{100 * spec.threshold:g} %")
        ax.set_title(f"anchor (row {anchor[0]:g}, col {anchor[1]:g}), {spec.height}x{spec.width} grid", fontsize=10)
        ax.set_xlabel("prediction horizon (s)")
        ax.set_ylim(max(0.0, 100 * min(lowest, spec.threshold) - 1), 100.2)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("ground truth inside the grid (%)")
    axes[0, -1].legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
