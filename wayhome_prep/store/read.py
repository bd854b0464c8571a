"""Reading parts: a direct shard reader (cached shard indexes, ``os.pread``, zstd decoded
straight into the caller's buffer). numpy + numcodecs only.

Measured against zarr-python 3.1.6 on this layout: ~150-290 random samples/s there (per-
chunk event-loop overhead), thousands here; the bytes are the same standard Zarr v3 store.
"""

from __future__ import annotations

import os
import threading

import numpy as np

from ..errors import StoreError
from .fs import StoreFS
from .schema import BY_NAME
from .store import PartInfo
from .writer import PARTS
from .zarr_format import MISSING, ChunkCodec, chunk_key, decode_shard_index, shard_index_size


class PartReader:
    """Random access to the samples of one complete part."""

    def __init__(self, fs: StoreFS, part: PartInfo, shapes: dict[str, tuple[int, ...]], fields):
        self.fs = fs
        self.part_id = part.part_id
        self.key = f"{PARTS}/{part.part_id}"
        self.num_samples = part.num_samples
        self.shapes = shapes
        self.fields = tuple(fields)
        self.meta = {name: self._check_meta(name) for name in self.fields}
        self._lock = threading.Lock()
        self._reset()

    def _reset(self) -> None:
        self._codec = ChunkCodec()
        self._index: dict[tuple[str, int], np.ndarray] = {}
        self._fds: dict[str, int] = {}
        self._tiny: dict[str, np.ndarray] = {}

    def __getstate__(self):
        state = self.__dict__.copy()
        for k in ("_codec", "_index", "_fds", "_tiny", "_lock"):
            state.pop(k)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._lock = threading.Lock()
        self._reset()

    def close(self) -> None:
        for fd in self._fds.values():
            os.close(fd)
        self._fds.clear()

    # ----------------------------------------------------------- metadata
    def _check_meta(self, name: str) -> dict:
        spec = BY_NAME[name]
        key = f"{self.key}/{name}/zarr.json"
        if not self.fs.exists(key):
            raise StoreError(f"{self.fs.url}: part {self.part_id} has no array {name!r}")
        meta = self.fs.read_json(key)
        want = (self.num_samples, *self.shapes[name])
        if meta.get("data_type") != spec.dtype or tuple(meta.get("shape", ())) != want:
            raise StoreError(
                f"{self.fs.url}: part {self.part_id} array {name!r} is {meta.get('data_type')}"
                f"{meta.get('shape')}, the schema says {spec.dtype}{list(want)}"
            )
        chunk = meta["chunk_grid"]["configuration"]["chunk_shape"]
        codec = meta["codecs"][0]
        sharded = codec["name"] == "sharding_indexed"
        return {"rows": int(chunk[0]), "sharded": sharded, "ndim": len(want)}

    # ---------------------------------------------------------------- io
    def _pread(self, path_key: str, size: int, offset: int) -> bytes:
        if self.fs.remote:
            return self.fs.fs.cat_file(self.fs.path(path_key), start=offset, end=offset + size)
        fd = self._fds.get(path_key)
        if fd is None:
            fd = self._fds[path_key] = os.open(self.fs.path(path_key), os.O_RDONLY)
        data = os.pread(fd, size, offset)
        if len(data) != size:
            raise StoreError(f"{self.fs.url}: {path_key} is shorter than its index says")
        return data

    def _shard_index(self, name: str, shard: int) -> tuple[str, np.ndarray]:
        m = self.meta[name]
        key = f"{self.key}/{name}/{chunk_key(shard, m['ndim'])}"
        idx = self._index.get((name, shard))
        if idx is None:
            n = shard_index_size(m["rows"])
            size = self.fs.size(key)
            tail = self._pread(key, n, size - n)
            idx = decode_shard_index(tail, m["rows"], f"{self.fs.url}/{key}")
            self._index[(name, shard)] = idx
        return key, idx

    def is_tiny(self, name: str) -> bool:
        return not self.meta[name]["sharded"]

    def tiny(self, name: str) -> np.ndarray:
        """The whole (cached) array of a part-chunked field: [rows >= num_samples, ...]."""
        return self._tiny_array(name)

    def _tiny_array(self, name: str) -> np.ndarray:
        arr = self._tiny.get(name)
        if arr is None:
            m = self.meta[name]
            arr = np.zeros((m["rows"], *self.shapes[name]), BY_NAME[name].dtype)
            if self.num_samples:
                key = f"{self.key}/{name}/{chunk_key(0, m['ndim'])}"
                self._codec.decode_into(self.fs.read(key), arr)
            self._tiny[name] = arr
        return arr

    def read_into(self, name: str, j: int, out: np.ndarray) -> np.ndarray:
        """Sample ``j`` of array ``name`` into ``out`` (contiguous, of the sample's shape)."""
        m = self.meta[name]
        if not m["sharded"]:
            out[...] = self._tiny_array(name)[j]
            return out
        key, idx = self._shard_index(name, j // m["rows"])
        off, nbytes = idx[j % m["rows"]]
        if off == MISSING:
            out[...] = 0
            return out
        return self._codec.decode_into(self._pread(key, int(nbytes), int(off)), out)

    def read(self, name: str, j: int) -> np.ndarray:
        out = np.empty(self.shapes[name], BY_NAME[name].dtype)
        return self.read_into(name, j, out)
