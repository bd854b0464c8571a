"""The store schema: the one definition of every array (name, dtype, per-sample shape,
chunking, meaning) and of the metadata keys. numpy only.

The writer creates arrays from it, ``validate`` and the reader check stores against it, and
``schemas/store-v{SCHEMA_VERSION}.json`` publishes it (``python -m wayhome_prep.docgen``
regenerates it; a test fails when the two drift).

Per-sample shapes use symbols: S top views, T horizons, H x W grid. ``chunk = "sample"``
arrays are sharded (one sample per inner chunk, ``shard_size`` samples per shard file);
``chunk = "part"`` arrays are tiny per sample and stored as one zstd chunk per part.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..layout import AGENT_FEATURES, CHANNEL_NAMES, FUTURE_FEATURES
from ..specs import MAX_AGENTS, BuildSpec
from ..womd import NUM_FUTURE, NUM_HISTORY

SCHEMA_VERSION = 1
ZSTD_LEVEL = 3
DEFAULT_SHARD_SIZE = 64


@dataclass(frozen=True)
class ArraySpec:
    name: str
    dtype: str
    shape: tuple  # per sample; ints or the symbols "S", "T", "H", "W"
    chunk: str    # "sample" | "part"
    meaning: str

    def sample_shape(self, dims: dict[str, int]) -> tuple[int, ...]:
        return tuple(dims[d] if isinstance(d, str) else d for d in self.shape)


ARRAYS: tuple[ArraySpec, ...] = (
    ArraySpec("topview", "uint8", ("S", len(CHANNEL_NAMES), "H", "W"), "sample",
              "input raster(s), 0/255; channels in metadata channel_names; one per distinct scale"),
    ArraySpec("heatmap", "float16", ("T", "H", "W"), "sample",
              "target heatmap per horizon, at its top view's scale; zeros when unobserved or outside"),
    ArraySpec("agents", "float32", (MAX_AGENTS, NUM_HISTORY, len(AGENT_FEATURES)), "sample",
              "agent features in the agent frame (m, m/s, rad); slot 0 = target; padding zeros"),
    ArraySpec("agent_track_ids", "int32", (MAX_AGENTS,), "sample", "track id per agent slot, -1 = padding"),
    ArraySpec("future", "float32", (NUM_FUTURE, len(FUTURE_FEATURES)), "sample",
              "ground truth x, y, yaw, vx, vy, valid of steps 11..90, agent frame"),
    ArraySpec("ppm", "float32", ("S",), "part", "pixels per metre of each top view"),
    ArraySpec("target_px", "float32", ("T", 2), "part",
              "continuous (row, col) of the ground truth per horizon; 0 when unobserved"),
    ArraySpec("target_valid", "bool", ("T",), "part", "ground truth observed at the horizon"),
    ArraySpec("target_in_grid", "bool", ("T",), "part", "ground truth observed and inside the grid"),
    ArraySpec("kernel_px", "int16", ("T", 2), "part",
              "sampling kernel size (rows = lateral, cols = longitudinal) floor(4 gamma lambda ppm)"),
    ArraySpec("origin_world", "float64", (2,), "part", "world x, y of the agent frame origin (m)"),
    ArraySpec("heading_world", "float64", (), "part", "world heading of the agent frame's +x (rad)"),
    ArraySpec("speed", "float32", (), "part", "target speed at the current step (m/s)"),
    ArraySpec("gamma", "float32", (), "part", "Waymo's speed scale of that speed"),
    ArraySpec("scenario_id", "uint8", (16,), "part", "WOMD scenario id, ASCII, NUL-padded"),
    ArraySpec("track_id", "int32", (), "part", "the target's WOMD track id"),
    ArraySpec("track_index", "int32", (), "part", "the target's index among the scenario's tracks"),
    ArraySpec("object_type", "int8", (), "part", "Waymo ObjectType of the target"),
    ArraySpec("difficulty", "int8", (), "part", "Waymo difficulty (0 for agents not to predict)"),
    ArraySpec("is_predict", "bool", (), "part", "the target is one of the scenario's tracks to predict"),
    ArraySpec("source_record", "int32", (), "part", "record index of the scenario in the part's input file"),
)
BY_NAME = {a.name: a for a in ARRAYS}
NAMES = tuple(a.name for a in ARRAYS)

# Root metadata keys (zarr.json attributes of the root group).
ROOT_KEYS = ("wayhome_prep", "schema_version", "tool_version", "spec", "channel_names",
             "horizons_s", "horizon_steps", "horizon_topview", "num_topviews", "grid",
             "agent_features", "future_features", "shard_size", "inputs", "plan", "summary")
# Part metadata keys (zarr.json attributes of each part group, written last).
PART_KEYS = ("complete", "unit", "num_samples", "stats")


def dims_of(spec: BuildSpec) -> dict[str, int]:
    return {"S": spec.num_topviews, "T": len(spec.horizons), "H": spec.grid.height, "W": spec.grid.width}


def sample_shapes(spec: BuildSpec) -> dict[str, tuple[int, ...]]:
    d = dims_of(spec)
    return {a.name: a.sample_shape(d) for a in ARRAYS}


def check_sample(sample: dict, spec: BuildSpec) -> list[str]:
    """Problems with one sample dict against the schema (empty when it conforms)."""
    out = []
    shapes = sample_shapes(spec)
    for a in ARRAYS:
        if a.name not in sample:
            out.append(f"{a.name}: missing")
            continue
        v = np.asarray(sample[a.name])
        if v.dtype != np.dtype(a.dtype) or v.shape != shapes[a.name]:
            out.append(f"{a.name}: {v.dtype}{list(v.shape)}, expected {a.dtype}{list(shapes[a.name])}")
    extra = set(sample) - set(NAMES)
    out += [f"{k}: not in the schema" for k in sorted(extra)]
    return out


def schema_document() -> dict:
    """The published, versioned form of the schema."""
    return {
        "schema_version": SCHEMA_VERSION,
        "format": "Zarr v3 hierarchy: root group / parts/<part id> groups / arrays",
        "codecs": {"inner": ["bytes (little endian)", f"zstd level {ZSTD_LEVEL}"],
                   "sharding_index": ["bytes (little endian)", "crc32c"],
                   "default_shard_size": DEFAULT_SHARD_SIZE},
        "dims": {"S": "top views (1 for static and velocity scaling, distinct table entries for time)",
                 "T": "horizons", "H": "grid rows", "W": "grid columns", "N": "samples of the part"},
        "arrays": [dict(asdict(a), shape=["N"] + list(a.shape)) for a in ARRAYS],
        "channel_names": list(CHANNEL_NAMES),
        "agent_features": list(AGENT_FEATURES),
        "future_features": list(FUTURE_FEATURES),
        "root_attributes": list(ROOT_KEYS),
        "part_attributes": list(PART_KEYS),
    }
