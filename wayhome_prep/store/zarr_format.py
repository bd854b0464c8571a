"""The Zarr v3 bytes we write and read ourselves: array metadata, sharded and plain chunks.

Why not zarr-python for the hot path: with 21 arrays per sample its per-chunk overhead
(event loop hops, fill-value comparisons, shard rewrites) costs 5-7 ms per sample written
and ~5 ms per sample read (measured). The format is standard: the metadata documents below
and the shard layout (chunks, then an index of (offset, nbytes) uint64 pairs in C order,
then the index's CRC32C; missing chunks as 2**64 - 1) are those of the Zarr v3 spec and its
``sharding_indexed`` codec, and a test reads our stores with zarr-python.
"""

from __future__ import annotations

import struct

import google_crc32c
import numpy as np
from numcodecs import Zstd

from ..errors import StoreError

MISSING = 0xFFFFFFFFFFFFFFFF
_INDEX_ENTRY = np.dtype("<u8")


def _bytes_codec(dtype: np.dtype) -> dict:
    if dtype.itemsize == 1:
        return {"name": "bytes"}
    return {"name": "bytes", "configuration": {"endian": "little"}}


def _fill(dtype: np.dtype):
    if dtype.kind == "b":
        return False
    if dtype.kind == "f":
        return 0.0
    return 0


def array_metadata(shape, dtype, chunk_shape, inner_chunk_shape=None, level: int = 3,
                   attributes: dict | None = None, dimension_names=None) -> dict:
    """Zarr v3 array metadata; sharded when ``inner_chunk_shape`` is given."""
    dtype = np.dtype(dtype)
    inner = [_bytes_codec(dtype), {"name": "zstd", "configuration": {"level": level, "checksum": False}}]
    if inner_chunk_shape is None:
        codecs = inner
    else:
        codecs = [{
            "name": "sharding_indexed",
            "configuration": {
                "chunk_shape": list(inner_chunk_shape),
                "codecs": inner,
                "index_codecs": [{"name": "bytes", "configuration": {"endian": "little"}},
                                 {"name": "crc32c"}],
                "index_location": "end",
            },
        }]
    meta = {
        "zarr_format": 3,
        "node_type": "array",
        "shape": list(shape),
        "data_type": dtype.name,
        "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": list(chunk_shape)}},
        "chunk_key_encoding": {"name": "default", "configuration": {"separator": "/"}},
        "fill_value": _fill(dtype),
        "codecs": codecs,
        "attributes": attributes or {},
        "storage_transformers": [],
    }
    if dimension_names is not None:
        meta["dimension_names"] = list(dimension_names)
    return meta


def group_metadata(attributes: dict | None = None) -> dict:
    return {"zarr_format": 3, "node_type": "group", "attributes": attributes or {}}


def chunk_key(index: int, ndim: int) -> str:
    """Key of the chunk (or shard) ``index`` along axis 0 of an ``ndim``-d array."""
    return "c/" + "/".join([str(index)] + ["0"] * (ndim - 1))


class ChunkCodec:
    """bytes (little endian, C order) -> zstd, as the metadata above declares."""

    def __init__(self, level: int = 3):
        self.zstd = Zstd(level=level)

    def encode(self, arr: np.ndarray) -> bytes:
        a = np.ascontiguousarray(arr)
        if a.dtype.byteorder == ">":
            a = a.astype(a.dtype.newbyteorder("<"))
        return self.zstd.encode(a)

    def decode_into(self, data, out: np.ndarray) -> np.ndarray:
        """Decode a chunk straight into the contiguous buffer ``out`` (no copy)."""
        try:
            self.zstd.decode(data, out=out.reshape(-1).view(np.uint8))
        except (RuntimeError, ValueError) as e:
            raise StoreError(f"chunk does not decode to {out.nbytes} bytes of {out.dtype} ({e})") from None
        return out


def encode_shard(chunks: list[bytes | None], chunks_per_shard: int) -> bytes:
    """Inner chunks (None = missing) -> shard bytes with the index at the end."""
    index = np.full((chunks_per_shard, 2), MISSING, _INDEX_ENTRY)
    parts, offset = [], 0
    for i, c in enumerate(chunks):
        if c is None:
            continue
        index[i] = (offset, len(c))
        parts.append(c)
        offset += len(c)
    idx = index.tobytes()
    parts.append(idx)
    parts.append(struct.pack("<I", google_crc32c.value(idx)))
    return b"".join(parts)


def shard_index_size(chunks_per_shard: int) -> int:
    return chunks_per_shard * 16 + 4


def decode_shard_index(tail: bytes, chunks_per_shard: int, where: str) -> np.ndarray:
    """The (offset, nbytes) uint64 [n, 2] index from a shard's last bytes; checks its CRC."""
    if len(tail) != shard_index_size(chunks_per_shard):
        raise StoreError(f"{where}: shard index is {len(tail)} bytes, expected {shard_index_size(chunks_per_shard)}")
    idx, crc = tail[:-4], struct.unpack("<I", tail[-4:])[0]
    if google_crc32c.value(idx) != crc:
        raise StoreError(f"{where}: shard index CRC32C mismatch (corrupted shard)")
    return np.frombuffer(idx, _INDEX_ENTRY).reshape(chunks_per_shard, 2)
