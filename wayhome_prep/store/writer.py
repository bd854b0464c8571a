"""Writing one part: a Zarr v3 group ``parts/<part id>`` holding every schema array.

Samples stream in; each sample array's chunk is compressed at once and buffered until its
shard is full (memory stays at about one shard of compressed chunks, whatever the input
size); the tiny per-sample arrays are kept and written as one chunk at the end. The part
becomes visible only when complete: locally it is written under a temporary name and
renamed; on object stores its group ``zarr.json`` (with ``complete: true``) is written last,
and readers ignore parts without it.
"""

from __future__ import annotations

import uuid
from collections import Counter

import numpy as np

from ..errors import StoreError
from ..specs import BuildSpec
from .fs import StoreFS
from .schema import ARRAYS, ZSTD_LEVEL, check_sample, sample_shapes
from .zarr_format import ChunkCodec, array_metadata, chunk_key, encode_shard, group_metadata

PARTS = "parts"
TMP_PREFIX = ".tmp-"


class PartWriter:
    """Streams the samples of one unit of work into its part."""

    def __init__(self, fs: StoreFS, part_id: str, spec: BuildSpec, shard_size: int):
        if shard_size < 1:
            raise StoreError(f"shard size {shard_size}: must be >= 1")
        self.fs = fs
        self.part_id = part_id
        self.final_key = f"{PARTS}/{part_id}"
        self.key = self.final_key if fs.remote else f"{PARTS}/{TMP_PREFIX}{part_id}-{uuid.uuid4().hex[:8]}"
        self.spec = spec
        self.shard_size = shard_size
        self.shapes = sample_shapes(spec)
        self.codec = ChunkCodec(ZSTD_LEVEL)
        self.sharded = [a for a in ARRAYS if a.chunk == "sample"]
        self.tiny = [a for a in ARRAYS if a.chunk == "part"]
        self.pending: dict[str, list[bytes]] = {a.name: [] for a in self.sharded}
        self.rows: dict[str, list[np.ndarray]] = {a.name: [] for a in self.tiny}
        self.nbytes: Counter = Counter()
        self.num_samples = 0
        self.shards_written = 0
        if fs.remote:
            fs.remove_tree(self.key)  # leftovers of a killed run of this part

    def add(self, sample: dict[str, np.ndarray]) -> None:
        problems = check_sample(sample, self.spec)
        if problems:
            raise StoreError(f"part {self.part_id}: sample does not match the schema: {'; '.join(problems)}")
        for a in self.sharded:
            self.pending[a.name].append(self.codec.encode(sample[a.name]))
        for a in self.tiny:
            self.rows[a.name].append(np.asarray(sample[a.name], a.dtype))
        self.num_samples += 1
        if len(self.pending[self.sharded[0].name]) == self.shard_size:
            self._flush_shard()

    def _flush_shard(self) -> None:
        for a in self.sharded:
            chunks = self.pending[a.name]
            if not chunks:
                continue
            data = encode_shard(chunks, self.shard_size)
            self.fs.write(f"{self.key}/{a.name}/{chunk_key(self.shards_written, 1 + len(self.shapes[a.name]))}", data)
            self.nbytes[a.name] += len(data)
            self.pending[a.name] = []
        self.shards_written += 1

    def close(self, attributes: dict) -> dict:
        """Write what is left, the array metadata, then the completion marker."""
        self._flush_shard()
        n = self.num_samples
        for a in self.sharded:
            shape = self.shapes[a.name]
            meta = array_metadata((n, *shape), a.dtype, (self.shard_size, *shape), (1, *shape),
                                  ZSTD_LEVEL, {"meaning": a.meaning})
            self.fs.write_json(f"{self.key}/{a.name}/zarr.json", meta)
        for a in self.tiny:
            shape = self.shapes[a.name]
            rows = max(n, 1)
            block = np.zeros((rows, *shape), a.dtype)
            if n:
                block[:] = np.stack(self.rows[a.name])
                data = self.codec.encode(block)
                self.fs.write(f"{self.key}/{a.name}/{chunk_key(0, 1 + len(shape))}", data)
                self.nbytes[a.name] += len(data)
            meta = array_metadata((n, *shape), a.dtype, (rows, *shape), None, ZSTD_LEVEL,
                                  {"meaning": a.meaning})
            self.fs.write_json(f"{self.key}/{a.name}/zarr.json", meta)
        attrs = dict(attributes, complete=True, num_samples=n,
                     bytes_per_array=dict(sorted(self.nbytes.items())))
        self.fs.write_json(f"{self.key}/zarr.json", group_metadata(attrs))
        if self.key != self.final_key:
            self.fs.remove_tree(self.final_key)  # an incomplete leftover of the same part
            self.fs.rename(self.key, self.final_key)
        return attrs

    def abort(self) -> None:
        """Drop what was written (a failed unit leaves nothing behind)."""
        self.fs.remove_tree(self.key)
