"""The drum's black tape stripes -> drum displacement along x per frame (sub-pixel).

In a region of interest (rows r0:r1, columns c0:c1) that sees only the drum's striped band,
the rows are averaged into one profile p(x) per frame. Every crossing of the mid level
(halfway between the dark tape and the bright drum levels) marks an edge, whose sub-pixel
position is the area under the normalised profile in a window around it (see ``edges``:
exact for pixels integrating light over their area, insensitive to a symmetric blur); noise
averages over the rows and over all the edges in the ROI. Each edge of frame k is matched (same polarity, within a quarter
stripe period) to a reference edge of frame 0 shifted by the previous frame's displacement,
so displacements larger than a period are followed frame to frame. The drum displacement is
the mean of the matched edge shifts after a 3-MAD outlier cut; x_drum[0] = 0.
"""
from __future__ import annotations

import numpy as np

from continuum.tools.errors import InputError


def parse_roi(text):
    """'r0:r1,c0:c1' (rows, columns; empty bounds allowed) -> (r0, r1, c0, c1)."""
    try:
        rows, cols = text.split(",")
        r0, r1 = (int(v) if v.strip() else None for v in rows.split(":"))
        c0, c1 = (int(v) if v.strip() else None for v in cols.split(":"))
    except Exception:
        raise InputError("stripe_roi", text, "'r0:r1,c0:c1' (pixel rows, columns)") from None
    return r0, r1, c0, c1


def profile(image, roi) -> np.ndarray:
    r0, r1, c0, c1 = roi
    sub = np.asarray(image)[r0:r1, c0:c1]
    if sub.size == 0 or sub.shape[0] < 1 or sub.shape[1] < 4:
        raise InputError("stripe_roi", roi, "a non-empty region inside the frame")
    return sub.astype(np.float64).mean(axis=0)


def edges(p: np.ndarray, half: int = 3):
    """Sub-pixel stripe edges of a profile: (positions, polarity +1 rising / -1 falling).

    Crossings of the mid level pick the edges; each edge position is then measured by the
    area under the normalised profile n = (p - dark)/(bright - dark) over the window of
    pixels a..b (``half`` pixels either side of the crossing): a pixel integrating light over
    [i - 1/2, i + 1/2] gives sum n = b + 1/2 - e for a rising edge at e and e - (a - 1/2) for
    a falling one, exactly, whatever the edge's symmetric blur within the window."""
    mid0 = 0.5 * (np.min(p) + np.max(p))
    lo = np.median(p[p < mid0]) if np.any(p < mid0) else np.min(p)
    hi = np.median(p[p >= mid0]) if np.any(p >= mid0) else np.max(p)
    if not hi - lo > 0:
        return np.empty(0), np.empty(0, int)
    n = (p - lo) / (hi - lo)
    q = n - 0.5
    i = np.nonzero(q[:-1] * q[1:] < 0)[0]
    pol = np.where(q[i + 1] > q[i], 1, -1)
    # keep crossings whose window lies inside the profile and is clear of the next edge
    gap_prev = np.diff(np.r_[-10 ** 9, i])
    gap_next = np.diff(np.r_[i, 10 ** 9])
    ok = (i - half >= 0) & (i + 1 + half < p.size) & (gap_prev > 2 * half + 1) & \
        (gap_next > 2 * half + 1)
    i, pol = i[ok], pol[ok]
    if i.size == 0:
        return np.empty(0), np.empty(0, int)
    idx = i[:, None] + np.arange(-half, half + 2)[None, :]
    area = n[idx].sum(axis=1)
    a, b = i - half, i + 1 + half
    pos = np.where(pol > 0, b + 0.5 - area, a - 0.5 + area)
    return pos, pol


class StripeTracker:
    """Follows the stripe edges frame to frame; ``update(frame) -> displacement px``."""

    def __init__(self, roi, period_hint: float | None = None):
        self.roi = roi
        self.ref = None
        self.last = 0.0
        self.period_hint = period_hint

    def update(self, image) -> float:
        pos, pol = edges(profile(image, self.roi))
        if self.ref is None:
            if pos.size < 1:
                raise InputError("stripe_roi", self.roi, "a region with tape stripe edges",
                                 "no edge found in frame 0")
            self.ref = (pos, pol)
            same = pos[pol == pol[0]]
            self.tol = 0.25 * (self.period_hint or (np.median(np.diff(same))
                                                    if same.size > 1 else pos.ptp() or 8.0))
            self.last = 0.0
            return 0.0
        rpos, rpol = self.ref
        shifts = []
        for s in (+1, -1):
            a = pos[pol == s]
            b = rpos[rpol == s] + self.last
            if a.size == 0 or b.size == 0:
                continue
            j = np.searchsorted(b, a).clip(1, b.size - 1) if b.size > 1 else np.zeros(a.size, int)
            cand = np.stack([b[np.clip(j - 1, 0, b.size - 1)], b[j]], axis=1)
            near = cand[np.arange(a.size), np.argmin(np.abs(cand - a[:, None]), axis=1)]
            d = a - near
            shifts.append(d[np.abs(d) < self.tol])
        d = np.concatenate(shifts) if shifts else np.empty(0)
        if d.size == 0:
            return float("nan")      # lost this frame; keep the last displacement for matching
        med = np.median(d)
        mad = np.median(np.abs(d - med)) + 1e-9
        d = d[np.abs(d - med) <= 3 * 1.4826 * mad + 1e-6]
        self.last = self.last + float(d.mean())
        return self.last


def drum_displacement(frames, roi, period_hint=None, progress=False) -> np.ndarray:
    """x_drum (px) of every frame relative to frame 0 (NaN where no edge matched)."""
    tr = StripeTracker(roi, period_hint)
    it = frames
    if progress:
        from tqdm import tqdm
        it = tqdm(frames, desc="stripes", unit="frame", file=__import__("sys").stderr)
    return np.array([tr.update(im) for im in it], dtype=np.float64)
