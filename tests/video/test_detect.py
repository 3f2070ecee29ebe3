"""Detector: numba kernels vs their numpy twins, sub-pixel accuracy and pixel locking on
rendered frames with known truth (trackpy.locate on the same frames as a second method),
and the must-show agreement with trackpy.locate on the real colloid frames."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from harness.video import detect
from harness.video.artificial import render_frame
from harness.video.score import match_frame, lock_ratio

warnings.filterwarnings("ignore", module="trackpy")


def grid_frame(seed, noise=True, n_side=17, shape=(512, 512)):
    rng = np.random.default_rng(seed)
    ys, xs = np.mgrid[20:shape[0] - 20:n_side * 1j, 20:shape[1] - 20:n_side * 1j]
    xs = xs.ravel() + rng.uniform(-3, 3, xs.size)
    ys = ys.ravel() + rng.uniform(-3, 3, ys.size)
    amps = 150 * rng.uniform(0.7, 1.3, xs.size)
    img = render_frame(shape, xs, ys, amps=amps, rng=rng if noise else None)
    return img, np.c_[xs, ys]


def errors(det_yx, truth_xy):
    a, b = match_frame(det_yx[:, ::-1], truth_xy, 2.0)
    return det_yx[a][:, ::-1] - truth_xy[b], len(a)


@pytest.fixture(scope="module")
def frames():
    return [grid_frame(s) for s in range(4)]


def test_kernels_match_numpy_twin(frames):
    import cv2
    img = frames[0][0]
    L = detect.Locator(11, minmass=300)
    k = detect._kernels()
    for raw in (img, img.astype(np.float64) / 255):
        thr = 1.0 if raw.dtype == np.uint8 else 1 / 255
        # OpenCV float32 vs scipy float64 (incl. the integer boxcar's truncation), unclipped
        bp32 = detect.bandpass(raw, 1.0, 11, -1e9)
        bp64 = detect.bandpass_numpy(raw, 1.0, 11, -1e9)
        assert np.abs(bp32 - bp64).max() < 1e-5 * np.abs(bp64).max()
        # clipped: the same pixels are zeroed, except within float32 rounding of the threshold
        z32 = detect.bandpass(raw, 1.0, 11, thr) == 0
        z64 = detect.bandpass_numpy(raw, 1.0, 11, thr) == 0
        assert np.all((z32 == z64) | (np.abs(bp64 - thr) < 1e-4 * max(thr, 1)))
    bp = detect.bandpass(img, 1.0, 11, 1.0).astype(np.float64)
    pn = detect.percentile_threshold(bp, 64, "numpy")
    pk = detect.percentile_threshold(bp, 64, "numba")
    assert abs(pn - pk) <= 2 * bp.max() / 4096
    from scipy import ndimage
    dil = ndimage.grey_dilation(bp, (16, 16), mode="constant")
    coords = detect.maxima_numpy(bp, dil, pn, L.margin)
    assert 289 <= len(coords) < 3000              # every spot, plus noise peaks
    dy, dx, r2, cm, sm = L.masks
    for off in (0.0, 0.5):
        a = k["refine"](img, bp, 5, coords, 10, 0.6, dy, dx, r2, cm, sm, -1.0, off)
        b = detect.refine_numpy(img, bp, 5, coords, 10, offset=off)
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-9)
    keep_k = k["drop_close"](a[:, :2].copy(), a[:, 2].copy(), 12.0)
    keep_n = detect.drop_close_numpy(a[:, :2], a[:, 2], 12.0)
    np.testing.assert_array_equal(np.sort(keep_k), keep_n)
    assert len(keep_n) < len(a)                        # some duplicates were there to drop
    g1 = k["gauss_refine"](bp, np.ascontiguousarray(a[:, :2]), 5, 2.5, 4, dy, dx)
    g2 = detect.gauss_refine_numpy(bp, a[:, :2], 5, 2.5, 4)
    np.testing.assert_allclose(g1, g2, atol=1e-9)
    sup = (ndimage.binary_dilation(bp > 0, structure=L._disk.astype(bool))).astype(np.uint8)
    ref_noise = detect.noise_numpy(img, sup.astype(bool))
    np.testing.assert_allclose(L._noise(img, bp.astype(np.float32)), ref_noise, rtol=1e-9)
    assert 0 < (~sup.astype(bool)).sum() < 0.05 * sup.size     # some background to measure
    # whole pipeline: numba engine vs numpy engine
    fa = detect.Locator(11, minmass=300).locate(img)
    fb = detect.Locator(11, minmass=300, backend="numpy").locate(img)
    assert abs(len(fa) - len(fb)) <= 2
    i, j = match_frame(fa[:, [1, 0]], fb[:, [1, 0]], 0.5)
    assert len(i) >= len(fb) - 2
    assert np.abs(fa[i, :2] - fb[j, :2]).max() < 2e-3


def test_columns_are_trackpys(frames):
    import trackpy as tp
    img = frames[1][0]
    ours = detect.locate(img, 11, minmass=300)
    theirs = tp.locate(img, 11, minmass=300)
    assert list(ours.columns) == list(theirs.columns)
    i, j = match_frame(ours[["x", "y"]].to_numpy(), theirs[["x", "y"]].to_numpy(), 1.0)
    assert len(i) > 0.97 * len(theirs)
    for c, tol in (("mass", 0.02), ("size", 0.01), ("raw_mass", 1e-9), ("signal", 0.02),
                   ("ep", 0.05)):
        rel = np.abs(ours[c].to_numpy()[i] / theirs[c].to_numpy()[j] - 1)
        assert np.median(rel) < tol, c
    assert np.median(np.abs(ours.ecc.to_numpy()[i] - theirs.ecc.to_numpy()[j])) < 0.01


def test_subpixel_accuracy_rendered(frames):
    import trackpy as tp
    L = detect.Locator(11, minmass=300)
    E, Et, n_true, n_m = [], [], 0, 0
    for img, truth in frames:
        e, m = errors(L.locate(img)[:, :2], truth)
        t = tp.locate(img, 11, minmass=300)
        et, _ = errors(t[["y", "x"]].to_numpy(), truth)
        E.append(e)
        Et.append(et)
        n_true += len(truth) - 2 * 17 * 0      # every grid spot is inside the margin
        n_m += m
    E, Et = np.concatenate(E), np.concatenate(Et)
    rms, rms_tp = np.sqrt(np.mean(E ** 2)), np.sqrt(np.mean(Et ** 2))
    assert n_m / n_true > 0.99
    assert rms < 0.05 and np.abs(E.mean(0)).max() < 0.005
    assert rms <= rms_tp * 1.01                       # no worse than trackpy on the same frames
    # noise-free: the centroid's own bias on this spot is small
    img, truth = grid_frame(9, noise=False)
    e, _ = errors(L.locate(img)[:, :2], truth)
    assert np.sqrt(np.mean(e ** 2)) < 0.01


def test_pixel_locking_bound(frames):
    L = detect.Locator(11, minmass=300)
    ours, naive = [], []
    for img, truth in frames + [grid_frame(s) for s in range(4, 10)]:
        f = L.locate(img)
        ours.append(f[:, :2].ravel())
        # a locking estimator for contrast: 3x3 centre of mass around the integer maximum
        bp = detect.bandpass(img, 1.0, 11, 1.0)
        yi, xi = np.rint(f[:, 0]).astype(int), np.rint(f[:, 1]).astype(int)
        win = np.stack([bp[yi + dy, xi + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)], 1)
        off = np.array([(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)], float)
        naive.append(((win @ off) / win.sum(1)[:, None] + np.c_[yi, xi]).ravel())
    lo, ln = lock_ratio(np.concatenate(ours)), lock_ratio(np.concatenate(naive))
    n = np.concatenate(ours).size
    assert n > 5000
    assert lo < 1 + 5 * np.sqrt(10 / n)               # ~1.2 for 6e3 samples: no locking
    assert ln > 2.0                                   # the bound can fail


def test_bad_parameters():
    from continuum.tools.errors import InputError
    with pytest.raises(InputError, match="diameter"):
        detect.Locator(10)
    with pytest.raises(InputError, match="percentile"):
        detect.Locator(11, percentile=120)
    with pytest.raises(InputError, match="image.ndim"):
        detect.Locator(11).locate(np.zeros((4, 4, 3), np.uint8))


def test_colloids_agree_with_trackpy(data_dir, tmp_path):
    """Must show: drumrheo track on the real colloid frames finds within 5 % as many features
    as trackpy.locate at the same diameter, and matched positions agree within 0.1 px."""
    import trackpy as tp
    from harness.cli import main
    from harness.tracks.format import read_tracks
    from harness.video.readers import open_video
    d = data_dir / "colloids-bulk-water"
    out = tmp_path / "c.h5"
    rc = main(["track", str(d), "--out", str(out), "--diameter", "11", "--invert",
               "--minmass", "100", "--frames", "0:24", "--fps", "24", "--no-link"])
    assert rc == 0
    ours = read_tracks(out).features
    r = open_video(d)
    n_ours = n_tp = 0
    D = []
    for k in range(24):
        t = tp.locate(r[k], 11, invert=True, minmass=100)
        o = ours[ours.frame == k]
        n_ours += len(o)
        n_tp += len(t)
        i, j = match_frame(o[["x", "y"]].to_numpy(), t[["x", "y"]].to_numpy(), 1.0)
        D.append(o[["x", "y"]].to_numpy()[i] - t[["x", "y"]].to_numpy()[j])
    D = np.concatenate(D)
    print(f"colloids: drumrheo {n_ours}, trackpy {n_tp}, matched {len(D)}, "
          f"rms {np.sqrt(np.mean(D ** 2)):.4f} px, p95 {np.percentile(np.abs(D), 95):.4f} px")
    assert abs(n_ours / n_tp - 1) < 0.05
    assert len(D) > 0.9 * n_tp
    assert np.sqrt(np.mean(D ** 2)) < 0.1
    assert np.percentile(np.abs(D), 95) < 0.1


def bright_core_frames(n, seed, d_amp=90.0, **optics):
    """Glass-bead optics: bright core in a dark rim on a grey, lamp-graded background."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        ys, xs = np.mgrid[24:488:17j, 24:488:17j]
        xs = xs.ravel() + rng.uniform(-3, 3, xs.size)
        ys = ys.ravel() + rng.uniform(-3, 3, ys.size)
        amps = d_amp * rng.uniform(0.8, 1.2, xs.size)
        img = render_frame((512, 512), xs, ys, amps=amps, background=110, gradient=20,
                           x_drum=None, rng=rng, optics="bright_core", **optics)
        out.append((img, np.c_[xs, ys]))
    return out


def test_local_maxima_are_trackpys_for_even_windows():
    """The default separations give an even dilation square (d = 9: 14 px, d = 11: 16 px).
    trackpy's scipy grey_dilation puts it at [p - k/2 + 1, p + k/2]; OpenCV's default anchor
    one pixel up-left, which on bright-core beads (a halo outside the dark rim) changed the
    candidate set: with trackpy's quantised bandpass 53 of 1277 features differed before."""
    import trackpy as tp
    from scipy import ndimage
    rng = np.random.default_rng(3)
    x = rng.random((40, 50)).astype(np.float32)
    for k in (13, 14, 16):
        np.testing.assert_array_equal(detect.grey_dilation(x, k),
                                      ndimage.grey_dilation(x, (k, k), mode="constant"))
    for d, frames_ in ((9, bright_core_frames(2, 1)), (11, bright_core_frames(2, 2))):
        L = detect.Locator(d, minmass=100, quantize=True)
        for img, _ in frames_:
            ours = L.locate(img)
            t = tp.locate(img, d, minmass=100)
            assert len(ours) == len(t)
            i, j = match_frame(ours[:, [1, 0]], t[["x", "y"]].to_numpy(), 0.5)
            assert len(i) == len(t)
            assert np.abs(ours[i][:, [1, 0]] - t[["x", "y"]].to_numpy()[j]).max() < 2e-3


def test_uint8_bandpass_fast_path_is_exact():
    """The uint8 bandpass (uint16 box sums, floor by a shifted rounding) has the float path's
    truncated background bit for bit (noise_size 0 isolates it), including saturated and
    black plateaus; the Gaussian from uint8 input differs only in float32 rounding."""
    rng = np.random.default_rng(0)
    raw = rng.integers(0, 256, (300, 310)).astype(np.uint8)
    raw[50:120, 60:140] = 255
    raw[200:260, 100:190] = 0
    for m in (9, 11, 31):
        fast = detect.bandpass(raw, 0.0, m, -1e9)
        slow = detect.bandpass(raw.astype(np.uint16), 0.0, m, -1e9)    # the float32 path
        np.testing.assert_array_equal(fast, slow)
        assert np.array_equal(fast, detect.bandpass_numpy(raw, 0.0, m, -1e9))
        fast = detect.bandpass(raw, 1.0, m, 1.0)
        ref = detect.bandpass_numpy(raw, 1.0, m, 1.0)
        assert np.abs(fast - ref).max() < 1e-4


def test_x_and_y_are_treated_alike():
    """Transposing the frame transposes the features: no axis-specific step (filter order,
    index, anchor, shift rule). The only asymmetric step is trackpy's truncation of the integer
    boxcar after its first (row) pass, worth < 0.01 px RMS; on bright-core beads the RMS of
    the x and y errors against truth agree."""
    L = detect.Locator(9, minmass=150)
    D, ex, ey = [], [], []
    for seed in (7, 8):
        for img, truth in bright_core_frames(2, seed):
            a = L.locate(img)
            b = L.locate(np.ascontiguousarray(img.T))[:, [1, 0]]
            i, j = match_frame(a[:, [1, 0]], b[:, [1, 0]], 1.0)
            assert len(i) == len(a) == len(b)
            D.append(a[i, :2] - b[j])
            e, _ = errors(a[:, :2], truth)
            ex.append(e[:, 0])
            ey.append(e[:, 1])
    D = np.concatenate(D)
    assert np.sqrt(np.mean(D ** 2)) < 0.01 and np.abs(D).max() < 0.05
    rx, ry = np.sqrt(np.mean(np.concatenate(ex) ** 2)), np.sqrt(np.mean(np.concatenate(ey) ** 2))
    assert abs(rx / ry - 1) < 0.1


def test_highlight_off_centre_biases_both_detectors_alike():
    """A lamp above the field puts each bead's highlight 1 px toward it: a centre-of-brightness
    detector (drumrheo and trackpy alike) follows the highlight, not the bead, by more than the
    offset in y (the dark rim's bandpassed halo is lopsided too); x errors stay small because
    the lamp is far above the field's middle. Measured, not mended: the bias is a property of
    the optics, the same for both detectors to 0.01 px."""
    import trackpy as tp
    L = detect.Locator(9, minmass=150)
    eo, et = [], []
    for img, truth in bright_core_frames(2, 9, highlight_px=1.0):
        eo.append(errors(L.locate(img)[:, :2], truth)[0])
        eo_t = tp.locate(img, 9, minmass=150)[["y", "x"]].to_numpy()
        et.append(errors(eo_t, truth)[0])
    eo, et = np.concatenate(eo), np.concatenate(et)
    assert -1.5 < eo[:, 1].mean() < -1.0 and abs(eo[:, 0].mean()) < 0.05
    assert np.abs(eo.mean(0) - et.mean(0)).max() < 0.01


def test_centroid_offset_closed_form_and_default():
    """The centroid weights are bp - offset, clipped at 0, while mass stays the sum of bp:
    a disk of plateau c with one pixel p at (+2, -1) has its centroid at
    (2, -1) (p - c) / ((N - 1)(c - o) + p - o) from the centre, in both the numba kernel and
    the numpy twin. The default offset is half a quantum of trackpy's rescaling (max -> 255)."""
    r, c, p, o = 4, 3.0, 40.0, 0.7
    bp = np.zeros((21, 21), np.float32)
    dy, dx, r2, cm, sm = detect.disk_masks(r)
    bp[10 - r + dy, 10 - r + dx] = c
    bp[12, 9] = p
    n = len(dy)
    w = (p - c) / ((n - 1) * (c - o) + p - o)
    coords = np.array([[10, 10]], np.int64)
    raw = bp.astype(np.uint8)
    for res in (detect._kernels()["refine"](raw, bp, r, coords, 1, 0.6, dy, dx, r2, cm, sm,
                                            -1.0, o),
                detect.refine_numpy(raw, bp, r, coords, 1, offset=o)):
        np.testing.assert_allclose(res[0, :3], [10 + 2 * w, 10 - w, (n - 1) * c + p],
                                   rtol=1e-12)
    L = detect.Locator(9)
    assert L.centroid_offset == 0.5 and detect.Locator(9, quantize=True).centroid_offset == 0
    assert L._offset(raw, bp, 51.0) == pytest.approx(0.1)              # 0.5 * 51 / 255
    from continuum.tools.errors import InputError
    with pytest.raises(InputError, match="centroid_offset"):
        detect.Locator(9, centroid_offset=-1)


def test_noise_background_exact_near_borders():
    """The noise's background (outside the positive bandpass dilated by the disk), found from
    the inscribed rectangle's dilation plus a check of the pixels it leaves, is scipy's binary
    dilation's exactly, with positives on the border and sparse ones everywhere; no background
    at all gives NaN."""
    from scipy import ndimage
    rng = np.random.default_rng(5)
    for r in (3, 4, 5, 7):
        L = detect.Locator(2 * r + 1)
        bp = np.where(rng.random((90, 130)) < 0.004, 5.0, 0.0).astype(np.float32)
        bp[0, 17] = bp[89, 3] = bp[40, 0] = bp[60, 129] = 2.0
        raw = rng.integers(0, 256, bp.shape).astype(np.uint8)
        sup = ndimage.binary_dilation(bp > 0, structure=L._disk.astype(bool))
        assert 0.05 < sup.mean() < 0.95
        np.testing.assert_allclose(L._noise(raw, bp), detect.noise_numpy(raw, sup), rtol=1e-12)
    assert np.isnan(L._noise(raw, np.ones_like(bp))).all()


def test_percentile_histogram_edge_cases():
    """Negative bandpass values (a threshold below 0) are not counted as positive, and a
    maximum given too low cannot write outside the histogram."""
    rng = np.random.default_rng(2)
    bp = rng.normal(0, 3, (200, 220)).astype(np.float32)
    sub = bp[::2, ::2]
    ref = np.percentile(sub[sub > 0], 64)
    assert abs(detect.percentile_threshold(bp, 64) - ref) <= 2 * bp.max() / 4096
    assert np.isfinite(detect.percentile_threshold(bp, 64, vmax=float(bp.max()) / 2))
