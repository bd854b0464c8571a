"""The store as a whole: the root group's metadata, and the parts that are complete.

Layout::

    STORE/zarr.json                 root group; attributes: schema version, build spec,
                                    channel names, horizons, horizon -> top view, inputs,
                                    plan, summary (see schema.ROOT_KEYS)
    STORE/parts/zarr.json           group
    STORE/parts/<part id>/zarr.json group; attributes complete, unit, num_samples, stats
    STORE/parts/<part id>/<array>/  Zarr v3 arrays (schema.ARRAYS)
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import __version__
from ..errors import SettingsMismatchError, StoreError
from ..layout import AGENT_FEATURES, CHANNEL_NAMES, FUTURE_FEATURES
from ..specs import BuildSpec, spec_diff
from .fs import StoreFS
from .schema import SCHEMA_VERSION
from .writer import PARTS, TMP_PREFIX
from .zarr_format import group_metadata

ROOT_MARKER = "wayhome_prep"


def root_attributes(spec: BuildSpec, shard_size: int, inputs: list[str], plan: list[dict]) -> dict:
    return {
        ROOT_MARKER: True,
        "schema_version": SCHEMA_VERSION,
        "tool_version": __version__,
        "spec": spec.to_dict(),
        "channel_names": list(CHANNEL_NAMES),
        "horizons_s": list(spec.horizons),
        "horizon_steps": list(spec.horizon_steps),
        "horizon_topview": list(spec.horizon_topview),
        "num_topviews": spec.num_topviews,
        "grid": {"height": spec.grid.height, "width": spec.grid.width,
                 "anchor_rc": [spec.grid.anchor_row, spec.grid.anchor_col]},
        "agent_features": list(AGENT_FEATURES),
        "future_features": list(FUTURE_FEATURES),
        "shard_size": shard_size,
        "inputs": inputs,
        "plan": plan,
        "summary": None,
    }


@dataclass(frozen=True)
class PartInfo:
    part_id: str
    attrs: dict

    @property
    def num_samples(self) -> int:
        return int(self.attrs["num_samples"])


def read_root(fs: StoreFS) -> dict:
    if not fs.exists("zarr.json"):
        raise StoreError(f"{fs.url}: not a store (no zarr.json)")
    meta = fs.read_json("zarr.json")
    attrs = meta.get("attributes", {})
    if meta.get("node_type") != "group" or not attrs.get(ROOT_MARKER):
        raise StoreError(f"{fs.url}: a Zarr hierarchy, but not a wayhome-prep store")
    if attrs.get("schema_version") != SCHEMA_VERSION:
        raise StoreError(
            f"{fs.url}: schema version {attrs.get('schema_version')}, this tool reads {SCHEMA_VERSION}"
        )
    return attrs


def write_root(fs: StoreFS, attrs: dict) -> None:
    fs.write_json("zarr.json", group_metadata(attrs))
    if not fs.exists(f"{PARTS}/zarr.json"):
        fs.write_json(f"{PARTS}/zarr.json", group_metadata({}))


def scan_parts(fs: StoreFS) -> tuple[list[PartInfo], list[str]]:
    """(complete parts sorted by id, names of incomplete leftovers)."""
    complete, leftovers = [], []
    for name in fs.listdir(PARTS):
        if name == "zarr.json":
            continue
        if name.startswith(TMP_PREFIX):
            leftovers.append(name)
            continue
        key = f"{PARTS}/{name}/zarr.json"
        attrs = fs.read_json(key).get("attributes", {}) if fs.exists(key) else {}
        if attrs.get("complete"):
            complete.append(PartInfo(name, attrs))
        else:
            leftovers.append(name)
    return complete, leftovers


def check_resumable(fs: StoreFS, attrs: dict, spec: BuildSpec, shard_size: int, inputs: list[str]) -> None:
    """Raise SettingsMismatchError naming what differs from the store's settings."""
    problems = spec_diff(attrs.get("spec", {}), spec.to_dict())
    if attrs.get("shard_size") != shard_size:
        problems.append(f"shard_size: {attrs.get('shard_size')!r} (store) vs {shard_size!r} (now)")
    if attrs.get("inputs") != inputs:
        problems.append(f"inputs: {len(attrs.get('inputs') or [])} files (store) vs {len(inputs)} (now), or in another order")
    if problems:
        raise SettingsMismatchError(
            f"{fs.url} was built with other settings; use --overwrite to rebuild it. Differences: "
            + "; ".join(problems)
        )
