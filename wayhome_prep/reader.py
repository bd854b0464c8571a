"""The trainer's view of a store: ``from wayhome_prep.reader import open_store``.

Light by design: numpy, numcodecs and the standard library only (no tensorflow, cv2, dask,
click, torch — a test enforces it), picklable (reopens lazily in worker processes, so it
works as a PyTorch map-style Dataset with ``num_workers > 0``), and fast: a direct shard
reader decodes straight into preallocated batch buffers on background threads.

    ds = open_store("train.zarr", fields=["topview", "agents", "heatmap", "future"])
    len(ds); ds[0]["topview"]                       # one sample, dict of arrays
    for batch in ds.iter_batches(64, shuffle=True, seed=0, epoch=e, rank=r, world_size=w):
        ...                                         # dict of [B, ...] arrays

Only complete parts are served. ``scenario_id`` comes back as fixed-width bytes (``S16``).
"""

from __future__ import annotations

import queue
import warnings
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .errors import StoreError
from .specs import BuildSpec
from .store.fs import StoreFS
from .store.read import PartReader
from .store.schema import BY_NAME, NAMES, sample_shapes
from .store.store import read_root, scan_parts

ORDERS = ("random", "shard")


def open_store(path_or_url: str, fields: Sequence[str] | None = None, allow_incomplete: bool = False) -> "StoreDataset":
    """Open a store for reading. ``fields``: the arrays to read (default all). A store with
    parts missing from its plan is an error, or, with ``allow_incomplete``, a warning naming
    them (the complete parts are served)."""
    return StoreDataset(path_or_url, fields, allow_incomplete)


class StoreDataset:
    """Random access, batches and epoch iteration over a store's complete parts."""

    def __init__(self, url: str, fields: Sequence[str] | None = None, allow_incomplete: bool = False):
        self.url = str(url)
        self.fields = tuple(fields) if fields is not None else NAMES
        unknown = [f for f in self.fields if f not in BY_NAME]
        if unknown:
            raise StoreError(f"unknown field(s) {unknown}; the store has {', '.join(NAMES)}")
        self.allow_incomplete = allow_incomplete
        self._open()

    def _open(self) -> None:
        fs = StoreFS(self.url)
        self.attrs = read_root(fs)
        self.spec = BuildSpec.from_dict(self.attrs["spec"])
        self.shapes = sample_shapes(self.spec)
        complete, _ = scan_parts(fs)
        by_id = {p.part_id: p for p in complete}
        planned = [u["part_id"] for u in self.attrs.get("plan") or []]
        missing = [p for p in planned if p not in by_id]
        if missing:
            msg = (f"{self.url}: {len(missing)} of {len(planned)} parts are not complete "
                   f"({', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}); rerun the conversion to finish it")
            if not self.allow_incomplete:
                raise StoreError(msg)
            warnings.warn(msg + "; serving the complete parts only", stacklevel=4)
        order = [p for p in planned if p in by_id] or sorted(by_id)
        self.parts = [PartReader(fs, by_id[p], self.shapes, self.fields) for p in order]
        sizes = np.array([p.num_samples for p in self.parts], np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(sizes)])

    def __getstate__(self):
        return {"url": self.url, "fields": self.fields, "allow_incomplete": self.allow_incomplete}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._open()

    # ------------------------------------------------------------- access
    def __len__(self) -> int:
        return int(self.offsets[-1])

    @property
    def config(self) -> dict:
        """The build spec and what a trainer / decoder needs to rebuild the grid."""
        a = self.attrs
        return {"spec": a["spec"], "channel_names": a["channel_names"], "horizons_s": a["horizons_s"],
                "horizon_steps": a["horizon_steps"], "horizon_topview": a["horizon_topview"],
                "grid": a["grid"], "agent_features": a["agent_features"],
                "future_features": a["future_features"], "num_topviews": a["num_topviews"]}

    def locate(self, i: int) -> tuple[int, int]:
        """Global sample index -> (part number, index within the part)."""
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"sample {i} out of range (the store has {n})")
        i %= n
        p = int(np.searchsorted(self.offsets, i, side="right") - 1)
        return p, i - int(self.offsets[p])

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        p, j = self.locate(int(i))
        out = {f: self.parts[p].read(f, j) for f in self.fields}
        return self._finish(out, batched=False)

    def batch(self, indices: Sequence[int]) -> dict[str, np.ndarray]:
        """Samples ``indices`` stacked: dict of [B, ...] arrays."""
        idx = np.asarray(indices, np.int64).reshape(-1)
        n = len(self)
        if idx.size and (idx.min() < -n or idx.max() >= n):
            raise IndexError(f"sample index out of range (the store has {n})")
        idx %= max(n, 1)
        part_of = np.searchsorted(self.offsets, idx, side="right") - 1
        within = idx - self.offsets[part_of]
        out = {f: np.empty((idx.size, *self.shapes[f]), BY_NAME[f].dtype) for f in self.fields}
        for p in np.unique(part_of).tolist():
            rows = np.flatnonzero(part_of == p)
            part = self.parts[p]
            for f in self.fields:
                if part.is_tiny(f):  # cached per part: one gather
                    out[f][rows] = part.tiny(f)[within[rows]]
                    continue
                dst = out[f]
                for b in rows.tolist():
                    part.read_into(f, int(within[b]), dst[b])
        return self._finish(out, batched=True)

    @staticmethod
    def _finish(out: dict, batched: bool) -> dict:
        if "scenario_id" in out:
            sid = np.ascontiguousarray(out["scenario_id"])
            out["scenario_id"] = sid.view("S16").reshape(sid.shape[:-1]) if batched else sid.view("S16")[0]
        return out

    # ---------------------------------------------------------- iteration
    def epoch_indices(self, shuffle: bool = True, seed: int = 0, epoch: int = 0, rank: int = 0,
                      world_size: int = 1, drop_last: bool = False, order: str = "random",
                      batch_size: int = 1) -> np.ndarray:
        """This rank's sample order for one epoch. The permutation depends on (seed, epoch)
        only, so it is the same on every rank; rank r takes every world_size-th sample of it,
        so ranks are disjoint and their union is the epoch (``drop_last`` trims the epoch to
        a multiple of world_size * batch_size so every rank gets the same number of full
        batches). ``order="shard"`` shuffles whole shards, then samples within each: fewer,
        sequential reads, a little less randomness."""
        if order not in ORDERS:
            raise ValueError(f"order {order!r}: expected one of {ORDERS}")
        if not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} outside 0..{world_size - 1}")
        n = len(self)
        rng = np.random.default_rng([seed, epoch])
        if not shuffle:
            perm = np.arange(n)
        elif order == "random":
            perm = rng.permutation(n)
        else:
            perm = self._shard_order(rng)
        if drop_last:
            keep = n // (world_size * batch_size) * world_size * batch_size
            perm = perm[:keep]
        return perm[rank::world_size]

    def _shard_order(self, rng) -> np.ndarray:
        blocks = []
        size = int(self.attrs.get("shard_size") or 64)
        for p in range(len(self.parts)):
            start, stop = int(self.offsets[p]), int(self.offsets[p + 1])
            blocks += [np.arange(s, min(s + size, stop)) for s in range(start, stop, size)]
        out = [rng.permutation(blocks[k]) for k in rng.permutation(len(blocks))]
        return np.concatenate(out) if out else np.zeros(0, np.int64)

    def iter_batches(self, batch_size: int, shuffle: bool = True, seed: int = 0, epoch: int = 0,
                     rank: int = 0, world_size: int = 1, drop_last: bool = False,
                     num_threads: int = 4, prefetch: int = 4, order: str = "random") -> Iterator[dict]:
        """Batches of this rank's epoch, read ahead by ``num_threads`` background threads
        (``prefetch`` batches in flight)."""
        idx = self.epoch_indices(shuffle, seed, epoch, rank, world_size, drop_last, order, batch_size)
        chunks = [idx[k : k + batch_size] for k in range(0, len(idx), batch_size)]
        if drop_last:
            chunks = [c for c in chunks if len(c) == batch_size]
        if num_threads <= 0:
            for c in chunks:
                yield self.batch(c)
            return
        yield from _prefetched(self.batch, chunks, num_threads, max(prefetch, 1))


def _prefetched(fn, chunks, num_threads: int, prefetch: int):
    """Apply ``fn`` to chunks on a thread pool, yielding results in order."""
    with ThreadPoolExecutor(num_threads, thread_name_prefix="wayhome-read") as pool:
        pending: queue.Queue = queue.Queue()
        it = iter(chunks)
        for c in _take(it, prefetch):
            pending.put(pool.submit(fn, c))
        while not pending.empty():
            fut = pending.get()
            nxt = next(it, None)
            if nxt is not None:
                pending.put(pool.submit(fn, nxt))
            yield fut.result()


def _take(it, n):
    for _ in range(n):
        x = next(it, None)
        if x is None:
            return
        yield x

