"""Ground truth inside the grid: the statistics that choose pixels per metre (numpy only).

For every candidate px/m (and the velocity rule px/m = base / gamma(v)), every anchor pixel,
every future step and every object type: how many valid ground-truth positions of the
tracks to predict there are, and how many fall inside the H x W grid (the paper's figure
"proportion of ground truth positions inside the image boundaries"). The out-of-grid share
is a floor of the miss rate at that scale; the recommended table takes, per horizon, the
largest candidate whose coverage meets the threshold.

Counting needs only agent-frame futures: from raw scenarios (tracks only, no map) or from a
converted store (its ``future`` is in the agent frame already).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .features import AgentFrame, to_agent
from .geometry import in_grid, pixel_from_agent
from .scale import speed_scale
from .scenario import Scenario
from .select import PREDICTABLE_TYPES
from .womd import CURRENT_STEP, NUM_FUTURE, STEP_HZ, VALID, VX, VY, ObjectType

TYPE_NAMES = {int(t): ObjectType(t).name.lower() for t in PREDICTABLE_TYPES}
VELOCITY = "velocity"
DEFAULT_CANDIDATES = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0)


@dataclass(frozen=True)
class CoverageSpec:
    """What to count. anchors: (row, col) pixels; default the product default (H/2, W/4)
    and the grid centre. steps: future steps 1..80 (step k = k / 10 s after now)."""

    height: int = 256
    width: int = 256
    candidates: tuple[float, ...] = DEFAULT_CANDIDATES
    base_ppm: float = 1.0
    anchors: tuple[tuple[float, float], ...] = ()
    steps: tuple[int, ...] = tuple(range(1, NUM_FUTURE + 1))
    threshold: float = 0.999
    object_types: tuple[int, ...] = tuple(int(t) for t in PREDICTABLE_TYPES)
    sigma_px: float = 2.0
    oracle_per_unit: int = 64

    def __post_init__(self):
        from .errors import SettingsError  # noqa: PLC0415

        if not self.anchors:
            object.__setattr__(self, "anchors", ((self.height / 2, self.width / 4), (self.height / 2, self.width / 2)))
        if not self.candidates or min(self.candidates) <= 0:
            raise SettingsError(f"candidates = {self.candidates!r}: need positive px/m values")
        if not 0 < self.threshold <= 1:
            raise SettingsError(f"threshold = {self.threshold!r}: must be in (0, 1]")
        bad = [s for s in self.steps if not 1 <= s <= NUM_FUTURE]
        if bad or not self.steps:
            raise SettingsError(f"steps = {bad or self.steps!r}: future steps are 1..{NUM_FUTURE}")
        unknown = [t for t in self.object_types if t not in TYPE_NAMES]
        if unknown:
            raise SettingsError(f"object_types = {unknown!r}: expected Waymo types 1, 2, 3")
        object.__setattr__(self, "candidates", tuple(sorted(float(c) for c in self.candidates)))
        object.__setattr__(self, "anchors", tuple((float(r), float(c)) for r, c in self.anchors))

    @property
    def scales(self) -> list:
        """Candidate px/m values, then the velocity rule."""
        return list(self.candidates) + [VELOCITY]


@dataclass
class Futures:
    """Agent-frame futures of tracks to predict: xy float64 [P, 80, 2], valid bool [P, 80],
    heading float64 [P, 80] (agent frame), object_type int [P], speed float64 [P]."""

    xy: np.ndarray
    valid: np.ndarray
    heading: np.ndarray
    object_type: np.ndarray
    speed: np.ndarray

    @staticmethod
    def empty() -> "Futures":
        return Futures(np.zeros((0, NUM_FUTURE, 2)), np.zeros((0, NUM_FUTURE), bool), np.zeros((0, NUM_FUTURE)),
                       np.zeros(0, np.int64), np.zeros(0))


def scenario_futures(scn: Scenario, object_types) -> Futures:
    """The tracks to predict valid at the current step, of the wanted types."""
    pred = scn.predict_indices.astype(np.int64)
    pred = pred[scn.valid[pred, CURRENT_STEP] & np.isin(scn.object_types[pred], object_types)]
    if pred.size == 0:
        return Futures.empty()
    xy, valid, heading = [], [], []
    for t in pred.tolist():
        a = to_agent(scn.states[t, CURRENT_STEP + 1:], AgentFrame.of(scn.states, t))
        xy.append(a[:, :2])
        heading.append(a[:, 2])
        valid.append(scn.states[t, CURRENT_STEP + 1:, VALID] > 0)
    now = scn.states[pred, CURRENT_STEP]
    return Futures(np.stack(xy), np.stack(valid), np.stack(heading),
                   scn.object_types[pred].astype(np.int64), np.hypot(now[:, VX], now[:, VY]))


def store_futures(future: np.ndarray, object_type: np.ndarray, speed: np.ndarray, keep: np.ndarray,
                  object_types) -> Futures:
    """From store arrays: future [N, 80, 6] (x, y, yaw, vx, vy, valid), object_type [N], speed [N]."""
    sel = keep & np.isin(object_type, object_types)
    f = future[sel].astype(np.float64)
    return Futures(f[..., :2], f[..., 5] > 0, f[..., 2], object_type[sel].astype(np.int64),
                   speed[sel].astype(np.float64))


@dataclass
class Counts:
    """n [types, steps]: valid positions; inside [anchors, scales, types, steps]."""

    n: np.ndarray
    inside: np.ndarray
    targets: int = 0

    @staticmethod
    def zeros(spec: CoverageSpec) -> "Counts":
        t, s = len(spec.object_types), len(spec.steps)
        return Counts(np.zeros((t, s), np.int64), np.zeros((len(spec.anchors), len(spec.scales), t, s), np.int64))

    def add(self, other: "Counts") -> "Counts":
        return Counts(self.n + other.n, self.inside + other.inside, self.targets + other.targets)


def count(fut: Futures, spec: CoverageSpec) -> Counts:
    """Counts of one batch of futures."""
    out = Counts.zeros(spec)
    if fut.xy.shape[0] == 0:
        return out
    cols = np.array(spec.steps) - 1
    xy, valid = fut.xy[:, cols], fut.valid[:, cols]
    onehot = (fut.object_type[:, None] == np.array(spec.object_types)[None, :]).astype(np.int64)  # [P, T]
    out.n[:] = onehot.T @ valid.astype(np.int64)
    velocity_ppm = spec.base_ppm / speed_scale(fut.speed)
    for a, anchor in enumerate(spec.anchors):
        for s, scale in enumerate(spec.scales):
            ppm = velocity_ppm[:, None] if scale == VELOCITY else scale
            inside = valid & in_grid(pixel_from_agent(xy, ppm, anchor), spec.height, spec.width)
            out.inside[a, s] = onehot.T @ inside.astype(np.int64)
    out.targets = int(fut.xy.shape[0])
    return out


def coverage_fraction(counts: Counts) -> np.ndarray:
    """inside / n over all types: float [anchors, scales, steps] (nan where n = 0)."""
    n = counts.n.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return counts.inside.sum(axis=2) / np.where(n > 0, n, np.nan)


def recommend(counts: Counts, spec: CoverageSpec) -> dict:
    """Per anchor and step: the largest candidate px/m with coverage >= threshold (None if
    none). The table of the first anchor is the one ``convert --time-scales`` reads."""
    frac = coverage_fraction(counts)[:, : len(spec.candidates)]
    per_anchor = []
    for a, anchor in enumerate(spec.anchors):
        table = []
        for k, step in enumerate(spec.steps):
            ok = [c for j, c in enumerate(spec.candidates) if frac[a, j, k] >= spec.threshold]
            table.append([step / STEP_HZ, max(ok) if ok else None])
        per_anchor.append({"anchor": list(anchor), "time_table": table})
    return {"threshold": spec.threshold, "anchor": list(spec.anchors[0]),
            "time_table": per_anchor[0]["time_table"], "per_anchor": per_anchor}


def records(counts: Counts, spec: CoverageSpec) -> list[dict]:
    """The flat list of counts: one record per anchor, scale, step and type (and "all")."""
    out = []
    for a, anchor in enumerate(spec.anchors):
        for s, scale in enumerate(spec.scales):
            for k, step in enumerate(spec.steps):
                for t, typ in enumerate(spec.object_types):
                    out.append({"anchor": list(anchor), "ppm": scale, "step": step,
                                "object_type": TYPE_NAMES[typ], "n": int(counts.n[t, k]),
                                "inside": int(counts.inside[a, s, t, k])})
                out.append({"anchor": list(anchor), "ppm": scale, "step": step, "object_type": "all",
                            "n": int(counts.n[:, k].sum()), "inside": int(counts.inside[a, s, :, k].sum())})
    return out


@dataclass
class Oracle:
    """Miss counts of the oracle (gt heatmap -> sampler -> Waymo miss) at 3, 5, 8 s:
    misses / measured [anchors, scales, types, 3]."""

    misses: np.ndarray
    measured: np.ndarray
    _spec: CoverageSpec | None = field(default=None, repr=False)

    @staticmethod
    def zeros(spec: CoverageSpec) -> "Oracle":
        shape = (len(spec.anchors), len(spec.scales), len(spec.object_types), 3)
        return Oracle(np.zeros(shape, np.int64), np.zeros(shape, np.int64))

    def add(self, other: "Oracle") -> "Oracle":
        return Oracle(self.misses + other.misses, self.measured + other.measured)


# ------------------------------------------------------------------------ the oracle
ORACLE_HORIZONS = (3.0, 5.0, 8.0)
_ORACLE_BATCH = 64


def oracle(fut: Futures, spec: CoverageSpec) -> Oracle:
    """Render each ground truth's gaussian heatmap at each scale, decode it with the paper's
    sampler (6 points), map the points back and score them with Waymo's miss rate; an
    out-of-grid ground truth is a miss. Uses the first ``spec.oracle_per_unit`` targets."""
    from .decode import pixels_to_agent, sample_heatmap  # noqa: PLC0415
    from .metrics import is_miss  # noqa: PLC0415
    from .targets import kernel_size  # noqa: PLC0415

    out = Oracle.zeros(spec)
    k = min(fut.xy.shape[0], spec.oracle_per_unit)
    if k == 0:
        return out
    type_idx = np.searchsorted(np.array(spec.object_types), fut.object_type[:k])
    gamma = speed_scale(fut.speed[:k])
    for hi, h in enumerate(ORACLE_HORIZONS):
        col = int(round(h * STEP_HZ)) - 1
        live = np.flatnonzero(fut.valid[:k, col])
        if live.size == 0:
            continue
        gt = fut.xy[live, col]
        for a, anchor in enumerate(spec.anchors):
            for s, scale in enumerate(spec.scales):
                ppm = spec.base_ppm / gamma[live] if scale == VELOCITY else np.full(live.size, scale)
                rc = pixel_from_agent(gt, ppm, anchor)
                inside = in_grid(rc, spec.height, spec.width)
                miss = np.ones(live.size, bool)
                for chunk in np.array_split(np.flatnonzero(inside), max(1, int(inside.sum()) // _ORACLE_BATCH + 1)):
                    if chunk.size == 0:
                        continue
                    heat = _gaussians(rc[chunk], spec)
                    kernel = kernel_size(gamma[live][chunk], h, ppm[chunk])
                    picks, _ = sample_heatmap(heat, kernel)
                    pred = pixels_to_agent(picks, ppm[chunk, None], anchor)
                    miss[chunk] = is_miss(pred, gt[chunk], fut.heading[live[chunk], col],
                                          fut.speed[live[chunk]], h)
                np.add.at(out.measured[a, s, :, hi], type_idx[live], 1)
                np.add.at(out.misses[a, s, :, hi], type_idx[live], miss.astype(np.int64))
    return out


def _gaussians(rc: np.ndarray, spec: CoverageSpec) -> np.ndarray:
    """float32 [B, H, W] peak-normalised gaussians at continuous (row, col), cut at 3 sigma,
    exactly as the targets module draws them."""
    from .targets import draw_gaussian  # noqa: PLC0415

    out = np.zeros((rc.shape[0], spec.height, spec.width), np.float32)
    for b in range(rc.shape[0]):
        draw_gaussian(out[b], rc[b], spec.sigma_px)
    return out
