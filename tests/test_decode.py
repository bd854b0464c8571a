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
from wayhome_prep.geometry import agent_from_pixel, agent_from_world, world_from_agent

ANCHOR = (128.0, 64.0)


# ----------------------------------------------------------------------------- oracles

def window(r: int, c: int, kr: int, kc: int) -> tuple[slice, slice]:
    """The kernel window of pixel (r, c) as slices (numpy clips the far end): centred,
    k // 2 pixels on each side (an even size is widened by one)."""
    kr, kc = max(kr, 1), max(kc, 1)
    return (slice(max(r - kr // 2, 0), r + kr // 2 + 1),
            slice(max(c - kc // 2, 0), c + kc // 2 + 1))


def brute_kernel_sum(hm: np.ndarray, kr: int, kc: int) -> np.ndarray:
    out = np.zeros(hm.shape)
    for r in range(hm.shape[0]):
        for c in range(hm.shape[1]):
            out[r, c] = hm[window(r, c, kr, kc)].sum()
    return out


def brute_sample(hm: np.ndarray, kr: int, kc: int, n: int):
    """The greedy sampler, one heatmap, recomputing everything per pick.

    The pick maximises (kernel sum, heatmap value, -flat index) over admissible pixels.
    """
    original = hm.astype(np.float64)
    hm = original.copy()
    banned = np.zeros(hm.shape, bool)
    rc, conf = [], []
    for _ in range(n):
        sums = brute_kernel_sum(hm, kr, kc)
        sums[banned] = -np.inf
        keys = [(sums.flat[i], original.flat[i], -i) for i in range(sums.size)]
        i = -max(keys)[2]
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
def heatmaps_and_kernels(draw, max_side=12, integer=False, max_batch=3, low=0):
    b = draw(st.integers(1, max_batch))
    h, w = draw(st.integers(1, max_side)), draw(st.integers(1, max_side))
    if integer:
        elements = st.integers(low, 3).map(float)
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
    # 2x2 is centred, widened to 3x3: window of (1, 1) is rows 0..2, cols 0..2.
    assert kernel_sum(hm, np.array([2, 2]))[1, 1] == hm[0:3, 0:3].sum() == kernel_sum(hm, np.array([3, 3]))[1, 1]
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


@settings(max_examples=30, deadline=None)
@given(heatmaps_and_kernels(integer=True, low=-3), st.integers(1, 8))
def test_sampler_equals_brute_force_oracle_signed(data, n):
    """Negative values too (zero sums no longer mean zero values)."""
    hm, k = data
    rc, conf = sample_heatmap(hm, k, n)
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
    rc, conf = sample_heatmap(hm, np.array([3, 3]), n=6)   # only the centre's window holds it all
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
    # col 7 (window 5..9) holds 6; then cols 10, 11 and 12 each hold the 1.5 left: lowest wins.
    np.testing.assert_array_equal(rc[:, 1], [7, 10])
    np.testing.assert_allclose(conf, [6.0, 1.5])


def test_equal_sums_go_to_the_larger_value_then_the_lowest_index():
    hm = np.zeros((20, 20))
    hm[5, 5], hm[5, 6], hm[15, 15] = 1.0, 2.0, 3.0
    # 5x5 windows: every window holding (5, 5) and (5, 6) sums to 3, and so does every one
    # holding (15, 15); the largest value is (15, 15).
    rc, conf = sample_heatmap(hm, np.array([5, 5]), n=2)
    np.testing.assert_array_equal(rc, [[15, 15], [5, 6]])
    np.testing.assert_array_equal(conf, [3.0, 3.0])


def test_onehot_target_decodes_to_its_pixel_whatever_the_kernel():
    for k in ([1, 1], [2, 2], [7, 9], [12, 24], [40, 40]):
        hm = np.zeros((64, 64), np.float16)
        hm[30, 17] = 1.0
        rc, conf = sample_heatmap(hm, np.array(k), n=1)
        np.testing.assert_array_equal(rc, [[30, 17]])


def test_ties_go_to_lowest_flat_index():
    rc, conf = sample_heatmap(np.ones((3, 4)), np.array([1, 1]), n=6)
    np.testing.assert_array_equal(rc, [[0, 0], [0, 1], [0, 2], [0, 3], [1, 0], [1, 1]])
    np.testing.assert_array_equal(conf, 1.0)


def test_float_ties_are_true_ties():
    """Equal masses tie exactly even when their float sums would round differently."""
    rc, conf = sample_heatmap(np.full((30, 40), 0.1), np.array([3, 3]), n=2)
    np.testing.assert_array_equal(rc, [[1, 1], [1, 4]])   # first interior pixel, then next free
    np.testing.assert_allclose(conf, [0.9, 0.9], rtol=1e-12)   # fixed point: 2**-53 of the mass
    hm = np.zeros((40, 50))
    hm[10:13, 20:23] = [[0.1, 0.7, 1 / 3], [0.3, 1 / 7, 0.2], [np.pi / 10, 0.05, 0.9]]
    rc, conf = sample_heatmap(hm, np.array([7, 9]), n=1)
    # The windows of rows 9..13 x cols 18..24 hold the whole blob: its largest value wins.
    np.testing.assert_array_equal(rc, [[12, 22]])
    assert conf[0] == pytest.approx(hm.sum(), rel=1e-12)
    hm[10:13, 20:23] = 0.1
    rc, conf = sample_heatmap(hm, np.array([7, 9]), n=1)
    np.testing.assert_array_equal(rc, [[10, 20]])          # equal values too: lowest index


@pytest.mark.parametrize("exponent", [-1040, -600, 600, 1000])
def test_tiny_and_huge_magnitudes(exponent):
    """Scaling by a power of two (down to subnormals) changes nothing but the confidences."""
    rng = np.random.default_rng(11)
    hm = np.round(rng.random((2, 20, 30)) ** 4 * 2**10) / 2**10
    rc, conf = sample_heatmap(hm, np.array([3, 5]))
    rc2, conf2 = sample_heatmap(np.ldexp(hm, exponent), np.array([3, 5]))
    np.testing.assert_array_equal(rc2, rc)
    np.testing.assert_array_equal(conf2, np.ldexp(conf, exponent))


def test_exhausted_grid_repeats_last_pick_with_zero_confidence():
    rc, conf = sample_heatmap(np.ones((4, 4)), np.array([4, 4]), n=6)
    np.testing.assert_array_equal(rc, np.tile([1.0, 1.0], (6, 1)))
    np.testing.assert_array_equal(conf, [16, 0, 0, 0, 0, 0])


def test_batch_with_different_kernels_equals_per_item_calls():
    rng = np.random.default_rng(7)
    # Dyadic values keep the float oracle exact too: big kernels on a small grid make ties.
    hm = np.round(rng.random((6, 36, 48)) ** 8 * 2**20) / 2**20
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
       st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.integers(1, 30), st.integers(1, 30),
       st.floats(0.5, 4.0))
def test_gaussian_at_a_pixel_decodes_to_it_and_back_to_the_world(ppm, heading, ox, oy, u, v, kr, kc, sigma):
    """A world point, a gaussian at its pixel: first pick = that pixel (any kernel, even or
    odd, wider or narrower than the blob), within 0.5/ppm m of the point per agent axis."""
    h = w = 96
    anchor = (h / 2, w / 4)
    origin = np.array([ox, oy])
    margin = max(kr, kc) // 2 + 1
    point_rc = np.array([margin + u * (h - 1 - 2 * margin), margin + v * (w - 1 - 2 * margin)])
    truth = world_from_agent(agent_from_pixel(point_rc, ppm, anchor), origin, heading)
    pixel = np.floor(point_rc + 0.5)

    hm = gaussian((h, w), pixel, sigma).astype(np.float32)
    rc, _ = sample_heatmap(hm, np.array([kr, kc]), n=6)
    np.testing.assert_array_equal(rc[0], pixel)

    world = pixels_to_world(rc[:1], ppm, anchor, origin, heading)[0]
    err_agent = agent_from_world(world, origin, heading) - agent_from_world(truth, origin, heading)
    assert np.all(np.abs(err_agent) <= 0.5 / ppm + 1e-6)
    assert np.hypot(*(world - truth)) <= 0.5 * math.sqrt(2) / ppm + 1e-6


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.integers(0, 8), st.integers(0, 8), st.floats(0.5, 4.0),
       st.sampled_from([np.float16, np.float32]))
def test_gaussian_off_pixel_odd_kernel_decodes_to_nearest_pixel(u, v, hr, hc, sigma, dtype):
    """An odd kernel is centred on its pixel: the pick is the pixel nearest the blob centre."""
    h = w = 64
    kr, kc = 2 * hr + 1, 2 * hc + 1
    margin = max(hr, hc) + 2
    center_rc = np.array([margin + u * (h - 1 - 2 * margin), margin + v * (w - 1 - 2 * margin)])
    assume(np.all(np.abs(center_rc % 1.0 - 0.5) > 0.02))   # clear of half-pixel (rounding) ties
    hm = gaussian((h, w), center_rc, sigma).astype(dtype)
    rc, _ = sample_heatmap(hm[None], np.array([[kr, kc]]), n=1)
    np.testing.assert_array_equal(rc[0, 0], np.floor(center_rc + 0.5))


def test_even_kernels_are_centred_too():
    """An even kernel's window is widened to be centred on its pixel, so a blob decodes to its
    nearest pixel whatever the parity of the kernel."""
    hm = gaussian((40, 40), (20.3, 20.7), 3.0)
    for k in ([4, 4], [5, 5], [8, 16], [4, 5]):
        rc, _ = sample_heatmap(hm, np.array(k), n=1)
        np.testing.assert_array_equal(rc, [[20, 21]])


# ----------------------------------------------------------------------------- import hygiene

def test_modules_import_numpy_only():
    code = ("import sys, wayhome_prep.decode, wayhome_prep.metrics; "
            "bad = [m for m in ('tensorflow', 'cv2', 'dask', 'torch', 'zarr', 'click') if m in sys.modules]; "
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
