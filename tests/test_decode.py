"""The HOME/WayHome sampler against brute-force oracles, and pixels back to metres."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from wayhome_prep.decode import kernel_sum, pixels_to_agent, pixels_to_world, sample_heatmap
from wayhome_prep.geometry import agent_from_pixel, agent_from_world, pixel_from_agent, world_from_agent

ANCHOR = (128.0, 64.0)


# ----------------------------------------------------------------------------- oracles

def window(r: int, c: int, kr: int, kc: int) -> tuple[slice, slice]:
    """The kernel window of pixel (r, c) as slices (numpy clips the far end)."""
    kr, kc = max(kr, 1), max(kc, 1)
    return (slice(max(r - (kr - 1) // 2, 0), r + kr // 2 + 1),
            slice(max(c - (kc - 1) // 2, 0), c + kc // 2 + 1))


def brute_kernel_sum(hm: np.ndarray, kr: int, kc: int) -> np.ndarray:
    out = np.zeros(hm.shape)
    for r in range(hm.shape[0]):
        for c in range(hm.shape[1]):
            out[r, c] = hm[window(r, c, kr, kc)].sum()
    return out


def brute_sample(hm: np.ndarray, kr: int, kc: int, n: int):
    """The greedy sampler of the spec, one heatmap, recomputing everything per pick."""
    hm = hm.astype(np.float64).copy()
    banned = np.zeros(hm.shape, bool)
    rc, conf = [], []
    for _ in range(n):
        sums = brute_kernel_sum(hm, kr, kc)
        sums[banned] = -np.inf
        i = int(np.argmax(sums))
        if sums.flat[i] == -np.inf:
            rc.append(rc[-1])
            conf.append(0.0)
            continue
        r, c = divmod(i, hm.shape[1])
        rc.append((r, c))
        conf.append(sums.flat[i])
        hm[window(r, c, kr, kc)] = 0.0
        banned[window(r, c, kr, kc)] = True
    return np.array(rc, np.float64), np.array(conf)


def gaussian(shape, center_rc, sigma_px: float) -> np.ndarray:
    """Peak-normalised gaussian heatmap [H, W] centred at a continuous (row, col)."""
    r = np.arange(shape[0])[:, None] - center_rc[0]
    c = np.arange(shape[1])[None, :] - center_rc[1]
    return np.exp(-(r ** 2 + c ** 2) / (2 * sigma_px ** 2))


@st.composite
def heatmaps_and_kernels(draw, max_side=12, integer=False, max_batch=3):
    b = draw(st.integers(1, max_batch))
    h, w = draw(st.integers(1, max_side)), draw(st.integers(1, max_side))
    if integer:
        elements = st.integers(0, 3).map(float)
    else:
        elements = st.floats(0, 10, allow_nan=False, allow_infinity=False)
    hm = draw(hnp.arrays(np.float64, (b, h, w), elements=elements))
    k = draw(hnp.arrays(np.int64, (b, 2), elements=st.integers(0, max_side + 2)))
    return hm, k


# ----------------------------------------------------------------------------- kernel_sum

@settings(max_examples=80, deadline=None)
@given(heatmaps_and_kernels())
def test_kernel_sum_equals_brute_force(data):
    hm, k = data
    got = kernel_sum(hm, k)
    assert got.shape == hm.shape and got.dtype == np.float64
    for b in range(len(hm)):
        np.testing.assert_allclose(got[b], brute_kernel_sum(hm[b], *k[b]), rtol=1e-12, atol=1e-9)


def test_kernel_sum_windows_hand_worked():
    hm = np.arange(20, dtype=np.float64).reshape(4, 5)
    # 2x2 window of (1, 1): rows 1..2, cols 1..2 -> 6 + 7 + 11 + 12.
    assert kernel_sum(hm, np.array([2, 2]))[1, 1] == 36
    # 3x1 at the top border: rows 0..1 of col 3.
    assert kernel_sum(hm, np.array([3, 1]))[0, 3] == 3 + 8
    # 0 counts as 1; a kernel larger than the grid sums everything.
    np.testing.assert_array_equal(kernel_sum(hm, np.array([0, 0])), hm)
    assert (kernel_sum(hm, np.array([9, 11])) == hm.sum()).all()


def test_kernel_sum_exact_zeros_and_non_negative():
    hm = np.zeros((1, 40, 40))
    hm[0, 5, 5] = 0.1
    hm[0, 6, 7] = 1e-3
    out = kernel_sum(hm, np.array([[3, 3]]))
    assert (out >= 0).all()
    assert (out[0, 20:, :] == 0).all() and (out[0, :, 20:] == 0).all()


def test_kernel_sum_broadcasts_batches():
    rng = np.random.default_rng(0)
    hm = rng.random((2, 3, 9, 8))
    k = np.array([[1, 1], [2, 5], [4, 3]])
    got = kernel_sum(hm, k)
    assert got.shape == (2, 3, 9, 8)
    for i in range(2):
        for j in range(3):
            np.testing.assert_allclose(got[i, j], brute_kernel_sum(hm[i, j], *k[j]), rtol=1e-12)


@pytest.mark.parametrize("hm, k, match", [
    (np.zeros(5), np.array([1, 1]), "heatmap"),
    (np.zeros((3, 0, 4)), np.array([1, 1]), "heatmap"),
    (np.zeros((2, 4, 4)), np.array([1.0, 1.0]), "kernel_px"),
    (np.zeros((2, 4, 4)), np.array([1, 1, 1]), "kernel_px"),
    (np.zeros((2, 4, 4)), np.array([-1, 1]), "kernel_px"),
    (np.zeros((2, 4, 4)), np.ones((3, 2), int), "broadcast"),
    (np.full((1, 4, 4), np.nan), np.array([1, 1]), "nan"),
])
def test_bad_inputs_raise(hm, k, match):
    with pytest.raises(ValueError, match=match):
        kernel_sum(hm, k)
    with pytest.raises(ValueError, match=match):
        sample_heatmap(hm, k)


# ----------------------------------------------------------------------------- sample_heatmap

@settings(max_examples=80, deadline=None)
@given(heatmaps_and_kernels(integer=True), st.integers(1, 8))
def test_sampler_equals_brute_force_oracle(data, n):
    """Integer heatmaps: exact arithmetic, so ties and exhaustion must match exactly."""
    hm, k = data
    rc, conf = sample_heatmap(hm, k, n)
    assert rc.shape == (len(hm), n, 2) and conf.shape == (len(hm), n)
    for b in range(len(hm)):
        want_rc, want_conf = brute_sample(hm[b], *k[b], n)
        np.testing.assert_array_equal(rc[b], want_rc)
        np.testing.assert_array_equal(conf[b], want_conf)


@settings(max_examples=60, deadline=None)
@given(heatmaps_and_kernels(max_side=40, max_batch=4), st.integers(1, 8))
def test_no_two_picks_within_one_kernel(data, n):
    hm, k = data
    rc, conf = sample_heatmap(hm, k, n)
    h, w = hm.shape[1:]
    for b in range(len(hm)):
        kr, kc = max(k[b, 0], 1), max(k[b, 1], 1)
        assert (np.diff(conf[b]) <= 1e-9).all() and (conf[b] >= 0).all()
        for j in range(1, n):
            r, c = rc[b, j].astype(int)
            if (rc[b, j] == rc[b, j - 1]).all():        # exhausted: repeats with confidence 0
                assert conf[b, j] == 0
                continue
            for i in range(j):
                ri, ci = rc[b, i].astype(int)
                rows, cols = window(ri, ci, kr, kc)
                assert not (rows.start <= r < rows.stop and cols.start <= c < cols.stop), (b, i, j)
        assert ((rc[b] >= 0) & (rc[b] < (h, w))).all()


def test_separated_peaks_in_order_of_mass():
    hm = np.zeros((64, 64))
    peaks = {(10, 50): 3.0, (40, 12): 5.0, (55, 55): 1.0, (20, 20): 2.0}
    for (r, c), mass in peaks.items():
        blob = np.array([[1, 2, 1], [2, 4, 2], [1, 2, 1]], np.float64)
        hm[r - 1 : r + 2, c - 1 : c + 2] = blob / blob.sum() * mass
    rc, conf = sample_heatmap(hm, np.array([5, 5]), n=6)
    order = sorted(peaks, key=peaks.get, reverse=True)
    np.testing.assert_array_equal(rc[:4], np.array(order, np.float64))
    np.testing.assert_allclose(conf[:4], [5.0, 3.0, 2.0, 1.0], rtol=1e-12)
    np.testing.assert_array_equal(conf[4:], 0.0)     # no mass left, picks still admissible


def test_suppression_does_not_double_count():
    # Two overlapping 1x5 bars: the second pick only sees the mass the first left.
    hm = np.zeros((1, 20))
    hm[0, 5:10] = 1.0
    hm[0, 8:13] += 0.5
    rc, conf = sample_heatmap(hm, np.array([1, 5]), n=2)
    np.testing.assert_array_equal(rc[:, 1], [7, 12])   # window 5..9, then cols 10..14 (12's window)
    np.testing.assert_allclose(conf, [5.0 + 1.0, 1.5])


def test_ties_go_to_lowest_flat_index():
    rc, conf = sample_heatmap(np.ones((3, 4)), np.array([1, 1]), n=6)
    np.testing.assert_array_equal(rc, [[0, 0], [0, 1], [0, 2], [0, 3], [1, 0], [1, 1]])
    np.testing.assert_array_equal(conf, 1.0)


def test_exhausted_grid_repeats_last_pick_with_zero_confidence():
    rc, conf = sample_heatmap(np.ones((4, 4)), np.array([4, 4]), n=6)
    np.testing.assert_array_equal(rc, np.tile([1.0, 1.0], (6, 1)))
    np.testing.assert_array_equal(conf, [16, 0, 0, 0, 0, 0])


def test_batch_with_different_kernels_equals_per_item_calls():
    rng = np.random.default_rng(7)
    hm = rng.random((6, 50, 70)) ** 8
    k = np.array([[1, 1], [3, 7], [8, 2], [0, 0], [20, 20], [14, 28]], np.int16)
    rc, conf = sample_heatmap(hm, k)
    for b in range(len(hm)):
        rc1, conf1 = sample_heatmap(hm[b], k[b])
        np.testing.assert_array_equal(rc[b], rc1)
        np.testing.assert_array_equal(conf[b], conf1)     # bit-identical, whatever the batch
        want_rc, want_conf = brute_sample(hm[b], *k[b], 6)
        np.testing.assert_array_equal(rc[b], want_rc)
        np.testing.assert_allclose(conf[b], want_conf, rtol=1e-9)


def test_batch_shapes_broadcast():
    rng = np.random.default_rng(3)
    hm = rng.random((2, 3, 16, 16)).astype(np.float16)
    k = np.array([[3, 3], [5, 9], [1, 2]], np.int16)     # one kernel per horizon
    rc, conf = sample_heatmap(hm, k, n=4)
    assert rc.shape == (2, 3, 4, 2) and conf.shape == (2, 3, 4)
    assert rc.dtype == np.float64 and conf.dtype == np.float64
    for i in range(2):
        for j in range(3):
            rc1, conf1 = sample_heatmap(hm[i, j], k[j], n=4)
            np.testing.assert_array_equal(rc[i, j], rc1)
            np.testing.assert_array_equal(conf[i, j], conf1)


@pytest.mark.parametrize("n", [0, -1, 2.5])
def test_bad_n_raises(n):
    with pytest.raises(ValueError, match="n must"):
        sample_heatmap(np.ones((4, 4)), np.array([1, 1]), n=n)


# ----------------------------------------------------------------------------- pixels -> metres

def test_pixels_to_agent_hand_worked():
    rc = np.array([[128.0, 64.0], [120.0, 80.0]])
    np.testing.assert_allclose(pixels_to_agent(rc, 2.0, ANCHOR), [[0.0, 0.0], [8.0, 4.0]])


def test_pixels_to_world_batched_per_sample():
    rng = np.random.default_rng(5)
    b, t, n = 4, 3, 6
    rc = rng.uniform(0, 256, (b, t, n, 2))
    ppm = rng.uniform(0.5, 3, (b, t))
    origin = rng.uniform(-1e3, 1e3, (b, 2))
    heading = rng.uniform(-math.pi, math.pi, b)
    got = pixels_to_world(rc, ppm, ANCHOR, origin, heading)
    assert got.shape == (b, t, n, 2)
    for i in range(b):
        for j in range(t):
            want = world_from_agent(agent_from_pixel(rc[i, j], ppm[i, j], ANCHOR), origin[i], heading[i])
            np.testing.assert_allclose(got[i, j], want, rtol=0, atol=1e-9)
    one = pixels_to_world(rc[0, 0], 2.0, ANCHOR, origin[0], heading[0])
    np.testing.assert_allclose(one, world_from_agent(agent_from_pixel(rc[0, 0], 2.0, ANCHOR), origin[0],
                                                     heading[0]), atol=1e-9)


@pytest.mark.parametrize("ppm, origin, heading, match", [
    (np.ones((2, 3, 6, 1)), np.zeros(2), 0.0, "ppm"),
    (1.0, np.zeros(3), 0.0, "origin_world"),
    (1.0, np.zeros((3, 2)), 0.0, "origin_world"),
    (1.0, np.zeros(2), np.zeros(5), "heading_world"),
])
def test_pixels_to_world_shape_errors(ppm, origin, heading, match):
    with pytest.raises(ValueError, match=match):
        pixels_to_world(np.zeros((2, 3, 6, 2)), ppm, ANCHOR, origin, heading)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.5, 4.0), st.floats(-math.pi, math.pi), st.floats(-1e4, 1e4), st.floats(-1e4, 1e4),
       st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.integers(0, 6), st.integers(0, 6),
       st.floats(0.8, 3.0))
def test_gaussian_decodes_to_its_pixel_and_back_to_the_world(ppm, heading, ox, oy, u, v, hr, hc, sigma):
    """A gaussian around a world point: first pick = nearest pixel, within 0.5/ppm m per axis."""
    h = w = 64
    kr, kc = 2 * hr + 1, 2 * hc + 1                   # odd kernels are centred on their pixel
    margin = max(hr, hc) + 2
    center_rc = np.array([margin + u * (h - 1 - 2 * margin), margin + v * (w - 1 - 2 * margin)])
    assume(np.all(np.abs(center_rc % 1.0 - 0.5) > 1e-3))   # no exact half-pixel ties
    origin = np.array([ox, oy])
    anchor = (h / 2, w / 4)
    truth = world_from_agent(agent_from_pixel(center_rc, ppm, anchor), origin, heading)
    assert np.allclose(pixel_from_agent(agent_from_world(truth, origin, heading), ppm, anchor), center_rc)

    hm = gaussian((h, w), center_rc, sigma)[None].astype(np.float32)
    rc, _ = sample_heatmap(hm, np.array([[kr, kc]]), n=6)
    np.testing.assert_array_equal(rc[0, 0], np.floor(center_rc + 0.5))

    world = pixels_to_world(rc[:, :1], np.array([ppm]), anchor, origin[None], np.array([heading]))[0, 0]
    err_agent = agent_from_world(world, origin, heading) - agent_from_world(truth, origin, heading)
    assert np.all(np.abs(err_agent) <= 0.5 / ppm + 1e-6)
    assert np.hypot(*(world - truth)) <= 0.5 * math.sqrt(2) / ppm + 1e-6


# ----------------------------------------------------------------------------- import hygiene

def test_modules_import_numpy_only():
    code = ("import sys, wayhome_prep.decode, wayhome_prep.metrics; "
            "bad = [m for m in ('tensorflow', 'cv2', 'dask', 'torch', 'zarr', 'click') if m in sys.modules]; "
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
