"""One scenario -> its WayHome samples: the per-scenario composition of the pure stages.

select -> agent frame -> scales -> top view(s) / agent features / ground truth / targets.
A sample is a dict of numpy arrays named and typed as the store's arrays (``store.schema``).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator

import numpy as np

from .features import AgentFrame, agent_features, ground_truth
from .layout import NUM_CHANNELS
from .rasterize import SceneRaster, pixel_affine
from .scale import speed_scale, topview_scales
from .scenario import Scenario
from .select import select_targets
from .specs import BuildSpec
from .targets import heatmap_targets
from .womd import CURRENT_STEP, VX, VY, X, Y

SCENARIO_ID_BYTES = 16


def encode_scenario_id(sid: str) -> np.ndarray:
    """uint8 [16]: the ASCII scenario id, NUL-padded (Zarr v3 has no stable string type)."""
    raw = sid.encode("ascii", "replace")[:SCENARIO_ID_BYTES]
    out = np.zeros(SCENARIO_ID_BYTES, np.uint8)
    out[: len(raw)] = np.frombuffer(raw, np.uint8)
    return out


def decode_scenario_id(codes: np.ndarray) -> str:
    return bytes(np.asarray(codes, np.uint8)).rstrip(b"\0").decode("ascii", "replace")


class ScenarioSamples:
    """Builds the samples of one scenario; the per-scenario work is done once."""

    def __init__(self, scn: Scenario, spec: BuildSpec, reuse_buffers: bool = False):
        """reuse_buffers: the big arrays (top views, heatmaps) of ``build`` are reused by the
        next call, which saves allocating and page-faulting ~2 MB per sample; for callers
        that consume each sample before building the next (the store writer)."""
        self.scn = scn
        self.spec = spec
        self.reuse = reuse_buffers
        self._buffers: dict[str, np.ndarray] = {}
        self.selection = select_targets(scn, spec.select)
        cur = scn.states[self.selection.track_indices, CURRENT_STEP][:, [X, Y]]
        ref = np.round(cur.mean(axis=0)) if cur.size else np.zeros(2)
        self.raster = SceneRaster(scn, ref) if cur.size else None

    @property
    def skipped(self) -> Counter:
        return self.selection.skipped

    def __len__(self) -> int:
        return int(self.selection.track_indices.size)

    def __iter__(self) -> Iterator[dict[str, np.ndarray]]:
        for k in range(len(self)):
            yield self.build(k)

    def build(self, k: int) -> dict[str, np.ndarray]:
        """The k-th selected target's sample."""
        scn, spec, sel = self.scn, self.spec, self.selection
        track = int(sel.track_indices[k])
        frame = AgentFrame.of(scn.states, track)
        now = scn.states[track, CURRENT_STEP]
        speed = float(np.hypot(now[VX], now[VY]))
        gamma = float(speed_scale(speed))
        ppm = topview_scales(spec, speed)
        g = spec.grid
        topview = self._buffer("topview", (ppm.size, NUM_CHANNELS, g.height, g.width), np.uint8)
        for s, p in enumerate(ppm):
            affine = pixel_affine(frame.origin_world, frame.heading_world, p, g.anchor, self.raster.ref_world)
            self.raster.render(topview[s], affine, track, spec.raster.antialias)
        agents, agent_ids = agent_features(scn.states, scn.object_types, scn.track_ids, track, frame)
        future = ground_truth(scn.states, track, frame)
        heat = self._buffer("heatmap", (len(spec.horizons), g.height, g.width), np.float16)
        tg = heatmap_targets(future, spec, ppm, gamma, out=heat)
        return {
            "topview": topview,
            "ppm": ppm.astype(np.float32),
            "heatmap": tg.heatmap,
            "target_px": tg.target_px,
            "target_valid": tg.target_valid,
            "target_in_grid": tg.target_in_grid,
            "kernel_px": tg.kernel_px,
            "agents": agents,
            "agent_track_ids": agent_ids,
            "future": future,
            "origin_world": frame.origin_world.astype(np.float64),
            "heading_world": np.float64(frame.heading_world),
            "speed": np.float32(speed),
            "gamma": np.float32(gamma),
            "scenario_id": encode_scenario_id(scn.scenario_id),
            "track_id": np.int32(scn.track_ids[track]),
            "track_index": np.int32(track),
            "object_type": np.int8(scn.object_types[track]),
            "difficulty": np.int8(sel.difficulty[k]),
            "is_predict": np.bool_(sel.is_predict[k]),
            "source_record": np.int32(scn.record_index),
        }


    def _buffer(self, name: str, shape: tuple, dtype) -> np.ndarray:
        buf = self._buffers.get(name) if self.reuse else None
        if buf is None or buf.shape != shape:
            buf = np.empty(shape, dtype)
            if self.reuse:
                self._buffers[name] = buf
        return buf


def build_samples(scn: Scenario, spec: BuildSpec) -> tuple[list[dict[str, np.ndarray]], Counter]:
    """All samples of a scenario and the skipped tracks to predict by reason."""
    s = ScenarioSamples(scn, spec)
    return list(s), s.skipped
