"""Heatmaps -> sampled points -> agent / world metres: the WayHome (HOME) decoder. numpy only.

The sampling algorithm of HOME (Gilles et al. 2021) as used by WayHome, batched:

1. kernel sums: for every pixel, the heatmap mass in the kr x kc window centred on it (rows =
   lateral size kr, cols = longitudinal size kc, the store's ``kernel_px``): rows
   r - kr//2 ... r + kr//2, cols c - kc//2 ... c + kc//2, clipped at the grid border (an even
   size is widened by one pixel so that the window is centred);
2. greedy picks: the admissible pixel with the largest kernel sum is the next point, its
   kernel sum its confidence; ties go to the larger heatmap value at the pixel, then to the
   lowest flat index (a blob narrower than the kernel gives a plateau of equal sums, and
   "lowest index" alone would pick its top-left corner instead of its peak);
3. suppression: the heatmap is set to 0 in that pixel's window and every pixel of the window
   becomes inadmissible, so no two picks lie within one kernel window of each other and later
   confidences do not count mass twice; back to 2 until n points are picked.

Pixels follow ``geometry``: integer (row, col) are pixel centres; agent frame +x ahead, +y
left; ``col = c0 + x * ppm``, ``row = r0 - y * ppm``.

Window sums are separable: a cumulative sum along the columns, a difference of two columns,
then the same down the rows. Unlike a 2-D summed-area table this gives exact zeros for windows that
hold only zeros and never negative sums for non-negative heatmaps. The sampler works in fixed
point (each heatmap rounded to integer multiples of 2**-53 of its total mass), so its sums are
exact and ties are decided as specified, not by rounding noise. After a pick only the kernel
sums whose window touches the suppressed window change; they are recomputed from a small
patch, so a pick costs O(kernel area) besides the argmax, not O(H * W) of sums.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from .geometry import agent_from_pixel, world_from_agent
from .metrics import MAX_PREDICTIONS


# ----------------------------------------------------------------------------- inputs

def _batch(heatmap, kernel_px) -> tuple[np.ndarray, np.ndarray, tuple]:
    """Heatmaps [..., H, W] and kernels [..., 2] -> float64 [B, H, W], int64 [B, 2], batch shape.

    The two batch shapes broadcast; kernel sizes of 0 count as 1.
    """
    hm = np.asarray(heatmap)
    k = np.asarray(kernel_px)
    if hm.ndim < 2 or hm.shape[-1] < 1 or hm.shape[-2] < 1 or not np.issubdtype(hm.dtype, np.number) \
            or np.iscomplexobj(hm):
        raise ValueError(f"heatmap must be real [..., H, W] with H, W >= 1, got {hm.dtype} {list(hm.shape)}")
    if k.ndim < 1 or k.shape[-1] != 2 or not np.issubdtype(k.dtype, np.integer):
        raise ValueError(f"kernel_px must be integer [..., 2] (rows, cols), got {k.dtype} {list(k.shape)}")
    if (k < 0).any():
        raise ValueError(f"kernel_px must be >= 0, got min {int(k.min())}")
    try:
        batch = np.broadcast_shapes(hm.shape[:-2], k.shape[:-1])
    except ValueError:
        raise ValueError(f"heatmap batch {list(hm.shape[:-2])} and kernel_px batch {list(k.shape[:-1])} "
                         f"do not broadcast") from None
    h, w = hm.shape[-2:]
    hm = np.broadcast_to(hm, batch + (h, w)).reshape(-1, h, w).astype(np.float64)
    if not np.isfinite(hm).all():
        raise ValueError("heatmap contains nan or inf")
    k = np.maximum(np.broadcast_to(k, batch + (2,)).reshape(-1, 2).astype(np.int64), 1)
    # centred windows: an even size k covers k // 2 pixels on both sides (k + 1 wide), so a
    # symmetric blob's window sum peaks on its own pixel, not half a pixel off
    return hm, k | 1, batch


def _extents(k: np.ndarray) -> tuple[np.ndarray, ...]:
    """Kernels int64 [B, 2] -> (up, down, left, right) pixel extents of the window, each [B]."""
    return (k[:, 0] - 1) // 2, k[:, 0] // 2, (k[:, 1] - 1) // 2, k[:, 1] // 2


# ----------------------------------------------------------------------------- window sums

def _window_sums_axis1(x: np.ndarray, start: np.ndarray, before: np.ndarray, after: np.ndarray,
                       n_out: int) -> np.ndarray:
    """Sums along axis 1 over per-item windows, float64 [B, n_out, ...].

    out[b, i] = sum of x[b, j] for j in [start_b + i - before_b, start_b + i + after_b],
    clipped to [0, N). x: [B, N, ...]; start, before, after: int [B].
    """
    b, n = x.shape[:2]
    cum = np.empty((b, n + 1) + x.shape[2:])
    cum[:, 0] = 0.0
    np.cumsum(x, axis=1, out=cum[:, 1:])
    i = start[:, None] + np.arange(n_out)
    top = np.clip(i - before[:, None], 0, n)
    bottom = np.clip(i + after[:, None] + 1, 0, n)
    items = np.arange(b)[:, None]
    out = cum[items, bottom]
    return np.subtract(out, cum[items, top], out=out)


def _box_sums(x: np.ndarray, row0: np.ndarray, col0: np.ndarray, ext: tuple, shape: tuple) -> np.ndarray:
    """Window sums of x [B, N, M] for output pixels (row0 + i, col0 + j), float64 [B, *shape].

    Windows extend ``ext`` = (up, down, left, right) pixels and are clipped to x.
    """
    up, down, left, right = ext
    # Columns first, on a transposed view, so that the row pass writes a C-ordered result.
    cols = _window_sums_axis1(x.transpose(0, 2, 1), col0, left, right, shape[1])   # [B, n_c, N]
    return _window_sums_axis1(cols.transpose(0, 2, 1), row0, up, down, shape[0])    # [B, n_r, n_c]


def kernel_sum(heatmap, kernel_px) -> np.ndarray:
    """Heatmap mass in the kernel window around every pixel, float64 [..., H, W].

    heatmap: [..., H, W] real. kernel_px: int [..., 2] = (rows kr, cols kc) per heatmap,
    broadcasting against the heatmap batch; 0 counts as 1. The window of pixel (r, c) is rows
    r - kr//2 ... r + kr//2 and cols c - kc//2 ... c + kc//2 (centred: an even size is widened
    by one), clipped at the border.
    O(H * W) per heatmap whatever the kernel, vectorised over the batch.
    """
    hm, k, batch = _batch(heatmap, kernel_px)
    zero = np.zeros(len(hm), np.int64)
    return _box_sums(hm, zero, zero, _extents(k), hm.shape[1:]).reshape(batch + hm.shape[1:])


# ----------------------------------------------------------------------------- greedy sampling

def _span(first: np.ndarray, last: np.ndarray, size: int, n: int):
    """Per-item index ranges first ... last (inclusive) ∩ [0, n), padded to ``size`` entries.

    first, last: int [B]. Returns (idx int64 [B, size], used bool [B, size]); unused
    entries hold 0 so they can index safely.
    """
    idx = first[:, None] + np.arange(size)
    used = (idx <= last[:, None]) & (idx >= 0) & (idx < n)
    return np.where(used, idx, 0), used


def _rect(rows, used_r, cols, used_c):
    """(item, i, j) positions of the used entries of per-item row x col rectangles."""
    return np.nonzero(used_r[:, :, None] & used_c[:, None, :])


def _fixed_point(hm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Heatmaps [B, H, W] as integer multiples of a power-of-two quantum 2**-shift, and shift [B].

    The quantum is 2**(e - 52) for a total absolute mass below 2**e, so every partial and
    window sum is an integer below 2**53: exact in float64 whatever the order of summation.
    The rounding moves each pixel by at most 2**-53 of the heatmap's total mass.
    """
    mass = np.abs(hm).sum(axis=(1, 2))
    if not np.isfinite(mass).all():
        raise ValueError("heatmap mass overflows float64")
    shift = 52 - np.frexp(mass)[1]
    out = np.ldexp(hm, shift[:, None, None])
    return np.round(out, out=out), shift


class _Greedy:
    """Working state of one batched greedy run: heatmap, kernel sums, inadmissible pixels.

    ``work`` is the heatmap [B, H, W] in fixed point (``_fixed_point``: sums are exact, so
    ties are true ties and a sum does not depend on which patch computed it) with Pr zero
    rows below and Pc zero columns right, so a fixed-size patch can be cut anywhere; zeros
    there equal clipping at the border. ``sums`` are in quanta, -inf where banned.
    """

    def __init__(self, hm: np.ndarray, k: np.ndarray):
        b, self.h, self.w = hm.shape
        hm, self.shift = _fixed_point(hm)
        self.ext = _extents(k)
        self.k_max = k.max(axis=0)
        # Patch a refresh reads: up to 2k - 1 affected outputs plus their windows, per axis.
        self.patch = (min(3 * int(self.k_max[0]) - 2, self.h), min(3 * int(self.k_max[1]) - 2, self.w))
        self.work = np.zeros((b, self.h + self.patch[0], self.w + self.patch[1]))
        self.work[:, : self.h, : self.w] = hm
        self.value = hm.reshape(b, -1)          # tie-break key, see ``best``
        self.nonneg = self.value.min(axis=1) >= 0
        zero = np.zeros(b, np.int64)
        grid = self.work[:, : self.h, : self.w]
        self.sums = _box_sums(grid, zero, zero, self.ext, (self.h, self.w))
        self.banned = np.zeros(hm.shape, bool)

    def best(self) -> tuple[np.ndarray, np.ndarray]:
        """Flat index [B] of the largest admissible kernel sum, and that sum.

        Ties go to the larger heatmap value, then to the lowest flat index: a blob narrower
        than the kernel gives equal sums over a plateau of pixels, and its peak is the pick.
        Admissible pixels were never suppressed, so the original values serve.
        """
        flat = self.sums.reshape(len(self.sums), -1)
        idx = flat.argmax(axis=1)
        top = flat[np.arange(len(flat)), idx]
        tied = flat == top[:, None]
        # No key to break: every pixel banned, or a zero sum of a non-negative map (zero values).
        open_ = (top > -np.inf) & ~((top == 0) & self.nonneg)
        many = np.flatnonzero(open_ & (np.count_nonzero(tied, axis=1) > 1))
        if many.size:
            idx[many] = np.where(tied[many], self.value[many], -np.inf).argmax(axis=1)
        return idx, top

    def suppress(self, r: np.ndarray, c: np.ndarray) -> None:
        """Zero the heatmap in the window of pick (r, c) [B] and ban the window's pixels."""
        up, down, left, right = self.ext
        rows, used_r = _span(r - up, r + down, int(self.k_max[0]), self.h)
        cols, used_c = _span(c - left, c + right, int(self.k_max[1]), self.w)
        b, i, j = _rect(rows, used_r, cols, used_c)
        rr, cc = rows[b, i], cols[b, j]
        self.work[b, rr, cc] = 0.0
        self.banned[b, rr, cc] = True
        self._refresh(r, c)

    def _refresh(self, r: np.ndarray, c: np.ndarray) -> None:
        """Recompute the kernel sums whose window overlaps the window of pick (r, c).

        Those are rows r - up - down ... r + down + up (and likewise for columns). Each item's
        patch starts where its own outputs need it (never earlier than the grid), so the
        result does not depend on the other items of the batch.
        """
        up, down, left, right = self.ext
        n_r, n_c = min(2 * int(self.k_max[0]) - 1, self.h), min(2 * int(self.k_max[1]) - 1, self.w)
        first_r, first_c = np.maximum(r - up - down, 0), np.maximum(c - left - right, 0)
        out_r, used_r = _span(first_r, r + up + down, n_r, self.h)
        out_c, used_c = _span(first_c, c + left + right, n_c, self.w)
        src_r, src_c = np.maximum(first_r - up, 0), np.maximum(first_c - left, 0)
        patches = sliding_window_view(self.work, self.patch, axis=(1, 2))[np.arange(len(r)), src_r, src_c]
        vals = _box_sums(patches, first_r - src_r, first_c - src_c, self.ext, (n_r, n_c))
        b, i, j = _rect(out_r, used_r, out_c, used_c)
        rr, cc = out_r[b, i], out_c[b, j]
        self.sums[b, rr, cc] = np.where(self.banned[b, rr, cc], -np.inf, vals[b, i, j])


def sample_heatmap(heatmap, kernel_px, n: int = MAX_PREDICTIONS) -> tuple[np.ndarray, np.ndarray]:
    """Greedy HOME/WayHome sampling of n points per heatmap.

    heatmap: [..., H, W] real (non-negative in practice), e.g. the model output per horizon.
    kernel_px: int [..., 2] (rows = lateral kr, cols = longitudinal kc), broadcasting against
    the heatmap batch; 0 counts as 1.
    Returns ``rc`` float64 [..., n, 2], the picked pixel centres (row, col) (integers), and
    ``confidence`` float64 [..., n], each pick's kernel sum at the time it was picked.

    Picks come in decreasing order of confidence, never inside an earlier pick's window (see
    the module docstring). Equal kernel sums go to the larger heatmap value at the pixel,
    then to the lowest flat index. Sums are taken in fixed point
    (each pixel rounded to 2**-53 of the heatmap's total mass), so they are exact: equal
    masses are true ties, and a result does not depend on the rest of the batch.
    When every pixel has become inadmissible before n picks, the remaining picks repeat the
    last pick with confidence 0. Admissible pixels whose window holds no mass are still
    picked, with confidence 0.
    """
    if int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    n = int(n)
    hm, k, batch = _batch(heatmap, kernel_px)
    rc = np.zeros((len(hm), n, 2))
    conf = np.zeros((len(hm), n))
    if len(hm):
        state = _Greedy(hm, k)
        del hm                              # the state holds its own fixed-point copy
        _greedy(state, rc, conf)
    return rc.reshape(batch + (n, 2)), conf.reshape(batch + (n,))


def _greedy(state: _Greedy, rc: np.ndarray, conf: np.ndarray) -> None:
    """Fill rc [B, n, 2] and conf [B, n] with the greedy picks of ``state``."""
    for p in range(rc.shape[1]):
        idx, best = state.best()
        r, c = np.divmod(idx, state.w)
        if p:
            done = best == -np.inf          # every pixel banned: repeat the last pick
            r = np.where(done, rc[:, p - 1, 0], r).astype(np.int64)
            c = np.where(done, rc[:, p - 1, 1], c).astype(np.int64)
            best = np.where(done, 0.0, best)
        rc[:, p, 0], rc[:, p, 1], conf[:, p] = r, c, np.ldexp(best, -state.shift)
        state.suppress(r, c)


# ----------------------------------------------------------------------------- to metres

def _per_sample(a, lead: tuple, name: str, trailing: int = 0) -> np.ndarray:
    """Align a per-sample array with the leading axes ``lead`` (unit axes appended).

    ``trailing`` axes at the end of ``a`` (the 2 of an xy origin) stay last.
    """
    a = np.asarray(a, np.float64)
    core = a.ndim - trailing
    if core < 0 or (trailing and a.shape[-1] != 2):
        raise ValueError(f"{name} must be [..., 2], got {list(a.shape)}")
    if core > len(lead):
        raise ValueError(f"{name} has shape {list(a.shape)}, more per-sample axes than the points {list(lead)}")
    out = a.reshape(a.shape[:core] + (1,) * (len(lead) - core) + a.shape[core:])
    try:
        np.broadcast_shapes(out.shape[: len(lead)], lead)
    except ValueError:
        raise ValueError(f"{name} of shape {list(a.shape)} does not match points {list(lead)}") from None
    return out


def pixels_to_agent(rc, ppm, anchor_rc) -> np.ndarray:
    """Pixel (row, col) [..., 2] -> agent-frame metres [..., 2] (float64).

    ppm: pixels per metre, a scalar or per-sample array aligned with the *leading* axes of
    rc (e.g. [B, T] for rc [B, T, n, 2]). anchor_rc: (r0, c0) of the grid spec.
    """
    q = np.asarray(rc, np.float64)
    return agent_from_pixel(q, _per_sample(ppm, q.shape[:-1], "ppm"), anchor_rc)


def pixels_to_world(rc, ppm, anchor_rc, origin_world, heading_world) -> np.ndarray:
    """Pixel (row, col) [..., 2] -> world metres [..., 2] (float64).

    ppm [...], origin_world [..., 2] (m) and heading_world [...] (rad) are per sample (the
    store's ``ppm`` of the horizon's top view, ``origin_world``, ``heading_world``), aligned
    with the *leading* axes of rc: for rc [B, T, n, 2] pass ppm [B, T] (the store's [B, S]
    ppm indexed by the horizon -> top view map, or [B, 1]), origin_world [B, 2] and
    heading_world [B]. Scalars and a single [2] origin broadcast to all.
    """
    q = np.asarray(rc, np.float64)
    lead = q.shape[:-1]
    xy = pixels_to_agent(q, ppm, anchor_rc)
    heading = _per_sample(heading_world, lead, "heading_world")
    origin = _per_sample(origin_world, lead, "origin_world", trailing=1)
    # world_from_agent indexes origin_world[0] / [1], so a batched origin is added here.
    return world_from_agent(xy, np.zeros(2), heading) + origin
