"""numba kernels of the detector (harness.video.detect): the uint8 boxcar, the percentile
histogram, the refinement and characterisation, the Gaussian-weighted centroid, the
duplicate removal and the noise's background. Their plain-numpy twins, the tests'
reference, are in ``detect`` (``bandpass_numpy``, ``refine_numpy``, ``gauss_refine_numpy``,
``drop_close_numpy``, ``noise_numpy``, ``np.percentile``).
"""
from __future__ import annotations

import numpy as np

NB = {}


def kernels():
    """The numba kernels, compiled (or loaded from numba's cache) on first use."""
    if NB:
        return NB
    import numba as nb

    @nb.njit(cache=True, nogil=True)
    def box_rows_u8(raw, m):
        # trackpy's boxcar pass along axis 0 in uint8: floor of the mean of m rows ('nearest'
        # border), as float32 padded by m//2 replicated columns for the second pass. The
        # floor is exact: for an integer sum S, (S + 1/2)/m is >= 1/(2m) from any integer,
        # far above float32's rounding of it (S <= 255 m < 2^24 is exact in float32)
        h, w = raw.shape
        r = m // 2
        inv = np.float32(1.0 / m)
        half = np.float32(0.5)
        cs = np.zeros(w, np.float32)
        q1 = np.empty((h, w + 2 * r), np.float32)
        for i in range(-r, r + 1):
            yy = min(max(i, 0), h - 1)
            for x in range(w):
                cs[x] += raw[yy, x]
        for y in range(h):
            for x in range(w):
                q1[y, x + r] = np.float32(np.int32((cs[x] + half) * inv))
            for i in range(r):
                q1[y, i] = q1[y, r]
                q1[y, w + r + i] = q1[y, w + r - 1]
            ya = min(y + r + 1, h - 1)
            yb = max(y - r, 0)
            for x in range(w):
                cs[x] += np.float32(raw[ya, x]) - np.float32(raw[yb, x])
        return q1

    @nb.njit(cache=True, nogil=True)
    def box_sub_u8(q1, low, m, thr):
        # second pass (axis 1, floor of the mean of m columns of q1), subtracted from the
        # Gaussian in place, kept where >= thr else 0 (direct sums: loops LLVM vectorises;
        # a max reduction here stops that, 1.7x slower than OpenCV's minMaxLoc after it)
        h, w = low.shape
        inv = np.float32(1.0 / m)
        half = np.float32(0.5)
        z = np.float32(0.0)
        s = np.empty(w, np.float32)
        for y in range(h):
            for x in range(w):
                s[x] = q1[y, x]
            for i in range(1, m):
                for x in range(w):
                    s[x] += q1[y, x + i]
            for x in range(w):
                v = low[y, x] - np.float32(np.int32((s[x] + half) * inv))
                low[y, x] = v if v >= thr else z
        return 0

    @nb.njit(cache=True, nogil=True, fastmath=True)
    def refine(raw, bp, radius, coords, max_iterations, shift_thresh, dy, dx, r2, cm, sm,
               min_char, offset):
        # the disk walked row by row over contiguous spans [x0, x1] (the masks are in
        # row-major order), so the sums are contiguous loops LLVM vectorises (fastmath lets
        # it reorder the additions: differences from the twin ~1e-13 relative)
        h, w = bp.shape
        nm = dy.shape[0]
        nr = 2 * radius + 1
        x0 = np.full(nr, nr, np.int64)
        x1 = np.full(nr, -1, np.int64)
        for i in range(nm):
            x0[dy[i]] = min(x0[dy[i]], dx[i])
            x1[dy[i]] = max(x1[dy[i]], dx[i])
        out = np.empty((coords.shape[0], 7))
        for f in range(coords.shape[0]):
            cy = coords[f, 0]
            cx = coords[f, 1]
            sy = cy
            sx = cx
            y = 0.0
            x = 0.0
            m = 0.0
            for _ in range(max_iterations):
                m = 0.0
                mw = 0.0
                my = 0.0
                mx = 0.0
                by = cy - radius
                bx = cx - radius
                for j in range(nr):
                    rs = 0.0
                    rw = 0.0
                    rx = 0.0
                    for c in range(x0[j], x1[j] + 1):
                        p = np.float64(bp[by + j, bx + c])
                        q = max(p - offset, 0.0)
                        rs += p
                        rw += q
                        rx += q * c
                    m += rs
                    mw += rw
                    my += rw * j
                    mx += rx
                oy = my / mw - radius
                ox = mx / mw - radius
                y = cy + oy
                x = cx + ox
                sy = cy
                sx = cx
                if abs(oy) < shift_thresh and abs(ox) < shift_thresh:
                    break
                if oy > shift_thresh:
                    cy += 1
                elif oy < -shift_thresh:
                    cy -= 1
                if ox > shift_thresh:
                    cx += 1
                elif ox < -shift_thresh:
                    cx -= 1
                cy = min(max(cy, radius), h - radius - 1)
                cx = min(max(cx, radius), w - radius - 1)
            out[f, 0] = y
            out[f, 1] = x
            out[f, 2] = m
            if not m > min_char:
                # below minmass: only position and mass matter (for the duplicate rule); the
                # other columns of a feature that is filtered out anyway are not computed
                out[f, 3:] = np.nan
                continue
            by = sy - radius
            bx = sx - radius
            rg = 0.0
            e1 = 0.0
            e2 = 0.0
            sig = 0.0
            rm = 0.0
            i = 0
            for j in range(nr):
                for c in range(x0[j], x1[j] + 1):
                    p = np.float64(bp[by + j, bx + c])
                    rg += r2[i + c - x0[j]] * p
                    e1 += cm[i + c - x0[j]] * p
                    e2 += sm[i + c - x0[j]] * p
                    rm += np.float64(raw[by + j, bx + c])
                    sig = max(sig, p)
                i += x1[j] - x0[j] + 1
            out[f, 3] = np.sqrt(rg / m)
            out[f, 4] = np.sqrt(e1 * e1 + e2 * e2) / (m - np.float64(bp[sy, sx]) + 1e-6)
            out[f, 5] = sig
            out[f, 6] = rm
        return out

    @nb.njit(cache=True, nogil=True)
    def gauss_refine(bp, yx, radius, s, n_iter, dy, dx):
        h, w = bp.shape
        out = yx.copy()
        inv = 1.0 / (2.0 * s * s)
        for f in range(out.shape[0]):
            y = out[f, 0]
            x = out[f, 1]
            for _ in range(n_iter):
                cy = min(max(int(np.floor(y + 0.5)), radius), h - radius - 1)
                cx = min(max(int(np.floor(x + 0.5)), radius), w - radius - 1)
                m = 0.0
                my = 0.0
                mx = 0.0
                for i in range(dy.shape[0]):
                    py = cy - radius + dy[i]
                    px = cx - radius + dx[i]
                    wg = np.float64(bp[py, px]) * np.exp(-((py - y) ** 2 + (px - x) ** 2) * inv)
                    m += wg
                    my += wg * py
                    mx += wg * px
                if not m > 0:
                    break
                y = my / m
                x = mx / m
            out[f, 0] = y
            out[f, 1] = x
        return out

    @nb.njit(cache=True, nogil=True)
    def drop_close(yx, mass, sep):
        n = yx.shape[0]
        keep = np.ones(n, np.bool_)
        order = np.argsort(yx[:, 0])
        s2 = sep * sep * (1 - 1e-7) ** 2
        for a in range(n):
            i = order[a]
            for b in range(a + 1, n):
                j = order[b]
                ddy = yx[j, 0] - yx[i, 0]
                if ddy >= sep:
                    break
                ddx = yx[j, 1] - yx[i, 1]
                if ddy * ddy + ddx * ddx < s2:
                    if mass[i] > mass[j]:
                        keep[j] = False
                    elif mass[j] > mass[i]:
                        keep[i] = False
                    elif yx[i, 0] + yx[i, 1] > yx[j, 0] + yx[j, 1]:
                        keep[j] = False
                    else:
                        keep[i] = False
        return np.nonzero(keep)[0]

    @nb.njit(cache=True, nogil=True)
    def pct(bp, q, stride, vmax):
        # one pass: the bins span [0, vmax] with vmax the whole image's maximum (OpenCV's
        # minMaxLoc, SIMD), so the sample's own maximum need not be found first
        h, w = bp.shape
        if not vmax > 0:
            return np.nan
        nb_ = 4096
        hist = np.zeros(nb_ + 1, np.int64)
        sc = nb_ / vmax
        # branch-free (2.7x faster: v > 0 is a coin toss on noisy frames): every sampled
        # pixel is binned, the non-positive ones (clamped to bin 0) are taken out afterwards
        n = 0
        ns = 0
        for y in range(0, h, stride):
            for x in range(0, w, stride):
                v = bp[y, x]
                hist[min(int(max(v, 0.0) * sc), nb_)] += 1
                n += v > 0
                ns += 1
        hist[0] -= ns - n
        if n == 0:
            return np.nan
        r = q / 100.0 * (n - 1)          # rank (0-based), np.percentile's linear rule
        c = 0
        for i in range(nb_ + 1):
            if c + hist[i] > r:
                return (i + (r - c + 0.5) / hist[i]) / sc
            c += hist[i]
        return vmax

    @nb.njit(cache=True, nogil=True)
    def noise_cand(raw, mask, cand, dy, dx, radius):
        # the background is the complement of mask dilated by the disk; cand (x, y) are the
        # pixels outside mask dilated by a rectangle inside the disk (a superset, ~1 % of the
        # frame): each is checked at the disk's offsets (dy, dx) outside that rectangle, and
        # the raw pixels left are summed
        h, w = mask.shape
        n = 0
        s = 0.0
        s2 = 0.0
        for c in range(cand.shape[0]):
            x = cand[c, 0]
            y = cand[c, 1]
            bg = True
            for i in range(dy.shape[0]):
                yy = y + dy[i] - radius
                xx = x + dx[i] - radius
                if 0 <= yy < h and 0 <= xx < w and mask[yy, xx] != 0:
                    bg = False
                    break
            if bg:
                v = np.float64(raw[y, x])
                n += 1
                s += v
                s2 += v * v
        if n == 0:
            return np.nan, np.nan
        mean = s / n
        if n == 1:
            return mean, np.nan
        return mean, np.sqrt(max(s2 / n - mean * mean, 0.0))

    NB.update(noise_cand=noise_cand, box_rows_u8=box_rows_u8, box_sub_u8=box_sub_u8, pct=pct,
              refine=refine, gauss_refine=gauss_refine, drop_close=drop_close)
    return NB
