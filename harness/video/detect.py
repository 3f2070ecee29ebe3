"""Crocker-Grier feature detection, trackpy's algorithm and definitions, made fast.

Steps (trackpy 0.7 ``locate``, ``refine_com``, ``grey_dilation``, ``measure_noise``):

1. bandpass: Gaussian (sigma = ``noise_size``, truncate 4, zero border) minus boxcar
   (square side ``smoothing_size`` = diameter, edge-replicated border), clipped below
   ``threshold`` (1 for integer images, 1/255 for float) to 0;
2. local maxima: pixels equal to the grey dilation of the bandpassed image with a square of
   side int(2 separation / sqrt 2), brighter than the ``percentile`` of the non-zero pixels,
   outside the margin max(radius, separation//2 - 1, smoothing_size//2);
3. centroid: centre of brightness of the bandpassed image in the disk of radius
   diameter//2, iterated (the disk moves by one pixel when the centroid is > 0.6 px off,
   at most ``max_iterations``);
4. characterisation on the final disk: mass = sum of bandpassed pixels, size = radius of
   gyration sqrt(sum r^2 I / mass), ecc = |sum I e^{2i theta}| / (mass - I_centre + 1e-6),
   signal = max bandpassed pixel, raw_mass = sum of raw pixels;
5. duplicates closer than ``separation`` are dropped (the lower mass goes);
   mass > minmass and size < maxsize filter;
6. ep = noise / (raw_mass - N_disk * black_level) * noise_size * sqrt(sum x^2 in the disk),
   black_level and noise the mean and std of the raw pixels outside the dilated
   (disk) support of the bandpassed image.

Differences from trackpy, on purpose: the bandpassed image stays float32 (trackpy rescales
it to the raw dtype, 8 bit for float input, and truncates before centroiding;
``quantize=True`` reproduces that exactly); instead the centroid weights are bp minus half
a quantum of that rescaling (``centroid_offset``), the truncation's mean effect; the
integer boxcar's truncation *is* reproduced (it shifts the background by ~1 grey level and
decides which faint features pass the threshold; for uint8 frames exactly, in two numba
kernels, see ``bandpass``); the percentile gate is taken from a 4096-bin histogram of every
other row and column; the Gaussian and the dilation are OpenCV's, the dilation placed as
scipy's (``grey_dilation``); size, ecc, signal and raw_mass are only computed above
``minmass``; the noise's background is found from the disk's inscribed rectangle's
dilation plus an exact check of the few pixels it leaves; the hot parts (boxcar,
percentile, refinement and characterisation, duplicate removal, noise) are numba kernels
(``backend="numba"``) with a plain-numpy twin (``backend="numpy"``) that the tests use as
the reference. ``refine="gauss"`` adds a Gaussian-weighted centroid after the COM (an
option: 2.5 % below COM's RMS on the bright-core frames, 7 % above it on the Gaussian
spots, so COM is the default). Output columns and definitions are trackpy's: y, x, mass,
size, ecc, signal, raw_mass, ep (+ frame from ``batch``).
"""
from __future__ import annotations

import math

import numpy as np

from continuum.tools.errors import InputError
from harness.video.kernels import NB as _NB, kernels as _kernels

COLUMNS = ["y", "x", "mass", "size", "ecc", "signal", "raw_mass", "ep"]


# ---------------------------------------------------------------- masks (trackpy.masks)
def disk_masks(radius: int):
    """Pixel offsets (dy, dx) of trackpy's binary_mask, r^2, cos 2theta, sin 2theta on it."""
    pts = np.arange(-radius, radius + 1)
    yy, xx = np.meshgrid(pts, pts, indexing="ij")
    inside = (yy / radius) ** 2 + (xx / radius) ** 2 <= 1
    theta = np.arctan2(yy, xx)
    dy, dx = np.nonzero(inside)
    r2 = (yy ** 2 + xx ** 2)[inside].astype(np.float64)
    return (dy.astype(np.int64), dx.astype(np.int64), r2,
            np.cos(2 * theta)[inside], np.sin(2 * theta)[inside])


def gaussian_kernel(sigma: float, truncate: float = 4.0) -> np.ndarray:
    lw = int(truncate * sigma + 0.5)
    x = np.arange(-lw, lw + 1)
    k = np.exp(x ** 2 / (-2 * sigma ** 2))
    return k / k.sum()


# ---------------------------------------------------------------- bandpass
def bandpass(image: np.ndarray, noise_size: float, smoothing_size: int,
             threshold: float) -> np.ndarray:
    return bandpass_max(image, noise_size, smoothing_size, threshold)[0]


def bandpass_max(image: np.ndarray, noise_size: float, smoothing_size: int,
                 threshold: float):
    """Gaussian(noise_size) - boxcar(smoothing_size), zero below threshold; float32 (OpenCV).

    As in trackpy, the boxcar of an integer image is computed in the image's dtype: scipy's
    uniform_filter1d truncates after each axis pass (rows first), so the background is
    floor(floor(mean_y) mean_x); replicated here exactly (integer box sums are exact in
    float32 and their correctly rounded quotient cannot cross an integer)."""
    import cv2
    raw = np.asarray(image)
    m = smoothing_size
    if raw.dtype == np.uint8 and m * 255 < 2 ** 24:
        raw = np.ascontiguousarray(raw)
        # fast exact path: the Gaussian straight from uint8 (OpenCV), then one numba kernel
        # for the truncated boxcar, the subtraction and the threshold (box_floor_u8)
        if noise_size > 0:
            k = gaussian_kernel(noise_size).astype(np.float32)
            low = cv2.sepFilter2D(raw, cv2.CV_32F, k, k, borderType=cv2.BORDER_CONSTANT)
        else:
            low = raw.astype(np.float32)
        kb = _kernels()
        q1 = kb["box_rows_u8"](raw, m)
        kb["box_sub_u8"](q1, low, m, np.float32(threshold))
        return low, (float(cv2.minMaxLoc(low)[1]) if low.size else 0.0)
    img = raw.astype(np.float32)
    if noise_size > 0:
        k = gaussian_kernel(noise_size).astype(np.float32)
        low = cv2.sepFilter2D(img, cv2.CV_32F, k, k, borderType=cv2.BORDER_CONSTANT)
    else:
        low = img.copy()
    if np.issubdtype(raw.dtype, np.integer):
        b = cv2.boxFilter(img, cv2.CV_32F, (1, m), normalize=False,
                          borderType=cv2.BORDER_REPLICATE)
        b = np.floor(b / np.float32(m))
        b = cv2.boxFilter(b, cv2.CV_32F, (m, 1), normalize=False,
                          borderType=cv2.BORDER_REPLICATE)
        back = np.floor(b / np.float32(m))
    else:
        back = cv2.blur(img, (m, m), borderType=cv2.BORDER_REPLICATE)
    low -= back
    # keep low >= threshold: THRESH_TOZERO keeps src > t, with t the float32 below threshold
    t = float(np.nextafter(np.float32(threshold), np.float32(-np.inf)))
    cv2.threshold(low, t, 0.0, cv2.THRESH_TOZERO, dst=low)
    return low, (float(cv2.minMaxLoc(low)[1]) if low.size else 0.0)


def bandpass_numpy(image, noise_size, smoothing_size, threshold):
    """Reference bandpass with scipy.ndimage (float64), as trackpy.preprocessing.bandpass
    (boxcar in the image's own dtype)."""
    from scipy.ndimage import correlate1d, uniform_filter1d
    raw = np.asarray(image)
    low = raw.astype(np.float64)
    if noise_size > 0:
        k = gaussian_kernel(noise_size)
        for ax in (0, 1):
            correlate1d(low, k, ax, output=low, mode="constant", cval=0.0)
    back = raw.copy()
    for ax in (0, 1):
        uniform_filter1d(back, smoothing_size, ax, output=back, mode="nearest")
    low -= back
    return np.where(low >= threshold, low, 0.0)


def grey_dilation(bp, k):
    """Grey dilation with a k x k square, placed as scipy.ndimage.grey_dilation (trackpy's
    local-maximum test): for even k the window is [p - k/2 + 1, p + k/2] on each axis.
    OpenCV's default anchor (k/2) puts it at [p - k/2, p + k/2 - 1], one pixel up and left,
    and the default separations give even k (d = 9: 14, d = 11: 16)."""
    import cv2
    a = (k - 1) // 2
    return cv2.dilate(bp, np.ones((k, k), np.uint8), anchor=(a, a),
                      borderType=cv2.BORDER_CONSTANT, borderValue=0)


# ---------------------------------------------------------------- numpy twin (reference)
def maxima_numpy(bp, dil, thr, margin):
    ok = (bp == dil) & (bp > thr)
    ys, xs = np.nonzero(ok)
    h, w = bp.shape
    keep = (ys >= margin) & (xs >= margin) & (ys <= h - margin - 1) & (xs <= w - margin - 1)
    return np.stack([ys[keep], xs[keep]], axis=1).astype(np.int64)


def refine_numpy(raw, bp, radius, coords, max_iterations, shift_thresh=0.6, offset=0.0):
    """Reference of the numba refinement: one python loop per feature, numpy per window.
    The centroid weights are bp - offset (clipped at 0); mass etc. are of bp itself."""
    dy, dx, r2, cm, sm = disk_masks(radius)
    h, w = bp.shape
    out = np.empty((len(coords), 7))
    for f, (cy, cx) in enumerate(coords):
        cy, cx = int(cy), int(cx)
        for _ in range(max_iterations):
            px = bp[cy - radius + dy, cx - radius + dx].astype(np.float64)
            m = px.sum()
            wt = np.maximum(px - offset, 0.0)
            oy = (wt * dy).sum() / wt.sum() - radius
            ox = (wt * dx).sum() / wt.sum() - radius
            y, x = cy + oy, cx + ox
            sy, sx = cy, cx
            if abs(oy) < shift_thresh and abs(ox) < shift_thresh:
                break
            cy += 1 if oy > shift_thresh else (-1 if oy < -shift_thresh else 0)
            cx += 1 if ox > shift_thresh else (-1 if ox < -shift_thresh else 0)
            cy = min(max(cy, radius), h - radius - 1)
            cx = min(max(cx, radius), w - radius - 1)
        rawpx = raw[sy - radius + dy, sx - radius + dx].astype(np.float64)
        ecc = math.hypot((cm * px).sum(), (sm * px).sum()) / (m - float(bp[sy, sx]) + 1e-6)
        out[f] = (y, x, m, math.sqrt((r2 * px).sum() / m), ecc, px.max(), rawpx.sum())
    return out


def gauss_refine_numpy(bp, yx, radius, s, n_iter):
    """Reference of the Gaussian-weighted centroid: weights exp(-|p - c|^2 / 2 s^2) centred on
    the current sub-pixel estimate c, on the disk around round(c); fixed point = the centre
    of a symmetric spot, without COM's flat-window noise and pixel bias."""
    dy, dx = disk_masks(radius)[:2]
    h, w = bp.shape
    out = np.array(yx, dtype=np.float64, copy=True)
    for f in range(len(out)):
        y, x = out[f]
        for _ in range(n_iter):
            cy = min(max(int(np.floor(y + 0.5)), radius), h - radius - 1)
            cx = min(max(int(np.floor(x + 0.5)), radius), w - radius - 1)
            py = cy - radius + dy
            px = cx - radius + dx
            wgt = bp[py, px] * np.exp(-((py - y) ** 2 + (px - x) ** 2) / (2 * s * s))
            m = wgt.sum()
            if not m > 0:
                break
            y, x = (wgt * py).sum() / m, (wgt * px).sum() / m
        out[f] = y, x
    return out


def drop_close_numpy(yx, mass, separation):
    """Indices to keep: of two features closer than separation the lower mass goes (trackpy)."""
    from scipy.spatial import cKDTree
    if len(yx) < 2:
        return np.arange(len(yx))
    pairs = cKDTree(yx / separation, 30).query_pairs(1 - 1e-7, output_type="ndarray")
    if len(pairs) == 0:
        return np.arange(len(yx))
    i, j = pairs[:, 0], pairs[:, 1]
    tie = mass[i] == mass[j]
    s = yx / separation
    drop = np.where(mass[i] > mass[j], j, i)
    drop[tie] = np.where(s[i[tie]].sum(1) > s[j[tie]].sum(1), j[tie], i[tie])
    return np.setdiff1d(np.arange(len(yx)), np.unique(drop))


def noise_numpy(raw, support):
    bg = ~support
    n = int(bg.sum())
    if n == 0:
        return np.nan, np.nan
    v = raw[bg].astype(np.float64)
    return v.mean(), (v.std() if n > 1 else np.nan)


# ---------------------------------------------------------------- locate
class Locator:
    """Parameters validated once; ``locate(image)`` -> (N, 8) array in COLUMNS order."""

    def __init__(self, diameter, minmass=None, maxsize=None, separation=None, noise_size=1.0,
                 smoothing_size=None, threshold=None, invert=False, percentile=64.0,
                 topn=None, max_iterations=10, backend="numba", refine="com",
                 gauss_sigma=None, gauss_iterations=4, quantize=False, centroid_offset=None):
        d = int(diameter)
        if d != diameter or d < 3 or d % 2 == 0:
            raise InputError("diameter", diameter, "an odd integer >= 3 [px]")
        self.diameter, self.radius = d, d // 2
        self.separation = float(d + 1 if separation is None else separation)
        if self.separation < 0:
            raise InputError("separation", separation, ">= 0 [px]")
        self.smoothing_size = int(d if smoothing_size is None else smoothing_size)
        if self.smoothing_size % 2 == 0:
            raise InputError("smoothing_size", smoothing_size, "an odd integer [px]")
        self.noise_size = float(noise_size)
        if not 0 <= self.noise_size < self.smoothing_size:
            raise InputError("noise_size", noise_size, f"0 <= noise_size < {self.smoothing_size}")
        self.minmass = 0.0 if minmass is None else float(minmass)
        self.maxsize = maxsize
        self.threshold, self.invert, self.percentile = threshold, invert, float(percentile)
        if not 0 <= self.percentile <= 100:
            raise InputError("percentile", percentile, "0 <= percentile <= 100")
        self.topn, self.max_iterations = topn, max(int(max_iterations), 1)
        if backend not in ("numba", "numpy"):
            raise InputError("backend", backend, "'numba' or 'numpy'")
        self.backend = backend
        if refine not in ("gauss", "com"):
            raise InputError("refine", refine, "'gauss' or 'com'")
        self.refine = refine
        self.quantize = bool(quantize)
        # centroid weights bp - centroid_offset * vmax / q (clipped at 0), q the raw dtype's
        # max: trackpy rescales the bandpass to [0, q] and truncates it to integers, which
        # takes half a quantum off every weight on average; that, without the dither and the
        # extra pass, is the default (0.5). It lowers the weight of a compact core's faint
        # wings (bright-core beads: RMS 0.03961 -> 0.03953 px, trackpy 0.03954); 0 is the
        # plain centroid of the float bandpass; with quantize=True the truncation is done
        co = (0.0 if self.quantize else 0.5) if centroid_offset is None else centroid_offset
        if not 0 <= co <= 2:
            raise InputError("centroid_offset", centroid_offset,
                             "0 <= offset <= 2 [quanta of bandpass max / dtype max]")
        self.centroid_offset = float(co)
        self.gauss_sigma = float(self.radius / 2 if gauss_sigma is None else gauss_sigma)
        if not self.gauss_sigma > 0:
            raise InputError("gauss_sigma", gauss_sigma, "> 0 [px]")
        self.gauss_iterations = max(int(gauss_iterations), 1)
        self.margin = int(max(self.radius, self.separation // 2 - 1, self.smoothing_size // 2))
        self.dil_size = int(2 * self.separation / math.sqrt(2))
        self.masks = disk_masks(self.radius)
        self.n_disk = len(self.masks[0])
        self.ep_factor = self.noise_size * math.sqrt(float((self.masks[1] - self.radius) @
                                                           (self.masks[1] - self.radius)))
        import cv2
        self._cv2 = cv2
        self._disk = (np.hypot(*np.mgrid[-self.radius:self.radius + 1,
                                         -self.radius:self.radius + 1]) / self.radius <= 1
                      ).astype(np.uint8)
        # the disk as a union of centred rectangles (one per distinct half-width): a binary
        # dilation by each is separable (OpenCV's fast rectangular path), their OR is the
        # dilation by the disk
        half = {}
        r = self.radius
        for ddy in range(r + 1):
            wdt = int(self._disk[r + ddy].sum()) // 2
            half[wdt] = ddy
        self._rects = [np.ones((2 * ddy + 1, 2 * wdt + 1), np.uint8) for wdt, ddy in half.items()]
        self._rect_in = max(self._rects, key=lambda k: k.size)
        # the disk's offsets outside that rectangle: the only ones left to check for a pixel
        # the rectangle's dilation left out
        rh, rw = self._rect_in.shape[0] // 2, self._rect_in.shape[1] // 2
        dy, dx = self.masks[:2]
        out = (np.abs(dy - r) > rh) | (np.abs(dx - r) > rw)
        self._ring = (np.ascontiguousarray(dy[out]), np.ascontiguousarray(dx[out]))
        if backend == "numba":
            _kernels()

    def _offset(self, raw, bp, vmax):
        """The centroid weights' offset: centroid_offset quanta of trackpy's rescaling of the
        bandpass (max -> the raw dtype's max, 255 for float input)."""
        if self.centroid_offset == 0:
            return 0.0
        if vmax is None:
            vmax = float(bp.max()) if bp.size else 0.0
        q = np.iinfo(raw.dtype if np.issubdtype(raw.dtype, np.integer) else np.uint8).max
        return self.centroid_offset * vmax / q

    def _noise(self, raw, bp):
        """Mean and std of the raw pixels outside the bandpass's positive pixels dilated by
        the disk (trackpy's measure_noise). The disk's largest inscribed rectangle is dilated
        first (OpenCV, separable); only the pixels it leaves (a superset of the background,
        which is < 1 % of a bench frame) are checked against the whole disk (numba)."""
        cv2 = self._cv2
        mask = cv2.compare(bp, 0.0, cv2.CMP_GT)
        cand = cv2.findNonZero(cv2.bitwise_not(cv2.dilate(mask, self._rect_in)))
        if cand is None:
            return np.nan, np.nan
        dy, dx = self._ring
        return _NB["noise_cand"](raw, mask, cand.reshape(-1, 2), dy, dx, self.radius)

    def _prepare(self, image):
        raw = np.asarray(image)
        if raw.ndim != 2:
            raise InputError("image.ndim", raw.ndim, "2 (grey frames; convert colour first)")
        is_int = np.issubdtype(raw.dtype, np.integer)
        if self.invert:
            raw = (np.iinfo(raw.dtype).max - raw).astype(raw.dtype) if is_int else 1 - raw
        thr = self.threshold if self.threshold is not None else (1.0 if is_int else 1 / 255.)
        return raw, thr

    def locate(self, image) -> np.ndarray:
        cv2 = self._cv2
        raw, thr = self._prepare(image)
        numba = self.backend == "numba"
        vmax = None
        if numba:
            bp, vmax = bandpass_max(raw, self.noise_size, self.smoothing_size, thr)
        else:
            bp = bandpass_numpy(raw, self.noise_size, self.smoothing_size, thr)
        scale = 1.0
        if self.quantize:
            # trackpy's convert_to_int: rescale to the raw dtype's range (uint8 for float
            # input), truncate; masses and signals are divided by the scale at the end
            imax = float(bp.max())
            if imax > 0:
                q = np.iinfo(raw.dtype if np.issubdtype(raw.dtype, np.integer)
                             else np.uint8).max
                scale = q / imax
                bp = np.floor(bp * np.float32(scale))
                vmax = None
        pthr = percentile_threshold(bp, self.percentile, self.backend, vmax)
        if not np.isfinite(pthr):
            return np.empty((0, 8))
        k = max(self.dil_size, 1)
        m = self.margin
        if numba:
            kb = _NB
            dil = grey_dilation(bp, k)
            # bp == dil and bp > pthr in two passes: dil raised to t32 (the least float32
            # above pthr) where below, so a pixel <= pthr can no longer equal it
            t32 = np.float32(pthr)
            if t32 <= pthr:
                t32 = np.nextafter(t32, np.float32(np.inf))
            cv2.max(dil, float(t32), dst=dil)
            ok = cv2.compare(bp, dil, cv2.CMP_EQ)
            ok[:m] = 0
            ok[-m:] = 0
            ok[:, :m] = 0
            ok[:, -m:] = 0
            nz = cv2.findNonZero(ok)
            coords = (np.empty((0, 2), np.int64) if nz is None
                      else np.ascontiguousarray(nz.reshape(-1, 2)[:, ::-1], dtype=np.int64))
            dy, dx, r2, cm, sm = self.masks
            ref = kb["refine"](raw, bp, self.radius, coords, self.max_iterations, 0.6,
                               dy, dx, r2, cm, sm, self.minmass * scale,
                               self._offset(raw, bp, vmax))
        else:
            from scipy import ndimage
            dil = ndimage.grey_dilation(bp, (k, k), mode="constant")
            coords = maxima_numpy(bp, dil, pthr, m)
            ref = refine_numpy(raw, bp, self.radius, coords, self.max_iterations,
                               offset=self._offset(raw, bp, vmax))
        if len(ref) == 0:
            return np.empty((0, 8))
        if scale != 1.0:
            ref[:, 2] /= scale
            ref[:, 5] /= scale
        if self.separation > 0:
            keep = (kb["drop_close"](ref[:, :2].copy(), ref[:, 2].copy(), self.separation)
                    if numba else drop_close_numpy(ref[:, :2], ref[:, 2], self.separation))
            ref = ref[keep]
        ok = ref[:, 2] > self.minmass
        if self.maxsize is not None:
            ok &= ref[:, 3] < self.maxsize
        ref = ref[ok]
        if self.topn is not None and len(ref) > self.topn:
            ref = ref[np.argsort(ref[:, 2])[-self.topn:]]
        if self.refine == "gauss" and len(ref):
            yx = np.ascontiguousarray(ref[:, :2])
            dy, dx = self.masks[:2]
            ref[:, :2] = (kb["gauss_refine"](bp, yx, self.radius, self.gauss_sigma,
                                             self.gauss_iterations, dy, dx) if numba else
                          gauss_refine_numpy(bp, yx, self.radius, self.gauss_sigma,
                                             self.gauss_iterations))
        if numba:
            black, noise = self._noise(raw, bp)
        else:
            from scipy import ndimage
            support = ndimage.binary_dilation(bp > 0, structure=self._disk.astype(bool))
            black, noise = noise_numpy(raw, support)
        ep = noise / (ref[:, 6] - self.n_disk * black) * self.ep_factor
        return np.column_stack([ref, ep])


def centroid_gain(image, yx, locator) -> np.ndarray:
    """How much each feature's centroid follows the disk: (N, 2) gains (y, x) =
    d(centroid)/d(disk centre), from the centroids of the bandpassed image in the locator's
    disk centred one pixel either side of the rounded position along each axis.

    0: the centroid does not depend on where the disk sits (the feature fits in the disk);
    ~1 or more: the disk sits on a plateau or a ring (a feature wider than the diameter:
    the bandpass minus a boxcar smaller than the bead is hollow at the centre), so the
    position along that axis is undetermined and jumps between near-equal maxima. A
    truth-free check of ``diameter`` (issue 16: trackpy's brightfield beads at d = 9 give
    ~1.0 in both axes; at d = 15, 0.03)."""
    raw, thr = locator._prepare(image)
    bp = bandpass(raw, locator.noise_size, locator.smoothing_size, thr)
    r = locator.radius
    dy, dx = (o - r for o in locator.masks[:2])
    c = np.rint(np.asarray(yx, float).reshape(-1, 2)).astype(np.int64)
    h, w = bp.shape
    out = np.full((len(c), 2), np.nan)
    for axis in (0, 1):
        cen = []
        for s in (-1, 1):
            p = c.copy()
            p[:, axis] += s
            yy = np.clip(p[:, :1] + dy, 0, h - 1)
            xx = np.clip(p[:, 1:] + dx, 0, w - 1)
            wgt = bp[yy, xx].astype(np.float64)
            off = dy if axis == 0 else dx
            with np.errstate(invalid="ignore", divide="ignore"):
                cen.append(p[:, axis] + (wgt * off).sum(1) / wgt.sum(1))
        out[:, axis] = (cen[1] - cen[0]) / 2
    return out


def percentile_threshold(bp, percentile, backend="numba", vmax=None):
    """The percentile of the non-zero bandpassed pixels (trackpy's peak gate), on every other
    row and column (a 1/4 sample: the gate only removes faint noise peaks). numba: from a
    4096-bin histogram over [0, image max] (``vmax``, if the caller knows it), linear inside
    the bin (resolution max/4096); numpy: np.percentile."""
    if backend == "numba":
        import cv2
        if vmax is None:
            vmax = float(cv2.minMaxLoc(bp)[1]) if bp.size else 0.0
        return float(_NB["pct"](bp, float(percentile), 2, vmax))
    sub = bp[::2, ::2]
    nz = sub[sub > 0]
    if nz.size == 0:
        return float("nan")
    return float(np.percentile(nz, percentile))


def locate(image, diameter, **kw):
    """trackpy.locate's signature (2-D); returns a DataFrame with trackpy's columns."""
    import pandas as pd
    return pd.DataFrame(Locator(diameter, **kw).locate(image), columns=COLUMNS)


def batch(frames, diameter, progress: bool = False, frame_numbers=None, **kw):
    """Locate in every frame; a DataFrame with COLUMNS + frame (trackpy.batch's output)."""
    import pandas as pd
    loc = Locator(diameter, **kw)
    it = frames
    if progress:
        from tqdm import tqdm
        it = tqdm(frames, total=len(frames) if hasattr(frames, "__len__") else None,
                  desc="locate", unit="frame", file=__import__("sys").stderr)
    parts, fr = [], []
    for k, img in enumerate(it):
        a = loc.locate(img)
        parts.append(a)
        fr.append(np.full(len(a), k if frame_numbers is None else frame_numbers[k], np.int64))
    arr = np.concatenate(parts) if parts else np.empty((0, 8))
    df = pd.DataFrame(arr, columns=COLUMNS)
    df["frame"] = np.concatenate(fr) if fr else np.empty(0, np.int64)
    return df
