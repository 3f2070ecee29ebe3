"""Linking features into tracks: trackpy.link with a drift predictor for the downhill flow.

``link(features, search_range, memory=0, drift=(0, v))`` returns the features with a
``particle`` column (ids >= 0), frames in order. The predictor is trackpy's
``predict.DriftPredict``: the next position is the last one plus the mean frame-to-frame
displacement of all particles linked in the previous pair of frames (the downhill drift
plus the common oscillation), started from ``drift`` = (dx, dy) px/frame for the first
pair. ``predictor="none"`` links without prediction (trackpy.link as is).

A grain hidden for longer than ``memory`` frames (occluded, too faint, lost to a neighbour)
comes back as a new track. ``stitch(tracks, max_gap, search_range)`` closes such gaps
afterwards: each track end is extrapolated with its own velocity (a line through its last
points) to the first frame of every track that starts 1..max_gap frames later; pairs closer
than ``search_range`` are joined, cheapest first, one to one, and a pair is left apart when a
second candidate is nearly as close (ambiguous). ``diagnose(tracks, region, edge)`` says
whether the result is one track per grain without knowing the truth: tracks may begin or
end only at the first/last frame or within ``edge`` px of the border of ``region`` (where
grains enter and leave); every other beginning or end is a break, listed with its frame and
position, and counted with the stitches that were ambiguous.
"""
from __future__ import annotations

import numpy as np

from continuum.tools.errors import InputError, check_range


def link(features, search_range: float, memory: int = 0, drift=(0.0, 0.0),
         predictor: str = "drift", adaptive_stop=None, adaptive_step: float = 0.95,
         progress: bool = False):
    import logging
    import pandas as pd
    import trackpy as tp
    check_range("search_range", search_range, 0, None, unit="px")
    if int(memory) != memory or memory < 0:
        raise InputError("memory", memory, "an integer >= 0 [frames]")
    if predictor not in ("drift", "none"):
        raise InputError("predictor", predictor, "'drift' or 'none'")
    for c in ("frame", "x", "y"):
        if c not in features.columns:
            raise InputError(f"features.{c}", "missing", "columns frame, x, y")
    if not progress:
        tp.quiet()
    else:
        logging.getLogger("trackpy").setLevel(logging.INFO)
    f = features.drop(columns=["particle"], errors="ignore")
    f = f.sort_values("frame", kind="stable").reset_index(drop=True)
    if len(f) == 0:
        out = f.copy()
        out["particle"] = np.zeros(0, np.int64)
        return out
    kw = dict(memory=int(memory))
    if adaptive_stop is not None:
        kw.update(adaptive_stop=float(adaptive_stop), adaptive_step=float(adaptive_step))
    if predictor == "drift":
        dx, dy = (float(v) for v in drift)
        pred = tp.predict.DriftPredict(initial_guess=[dy, dx], pos_columns=["y", "x"])
        out = pred.link_df(f, float(search_range), pos_columns=["y", "x"], **kw)
        out = pd.DataFrame(out)
    else:
        out = tp.link(f, float(search_range), pos_columns=["y", "x"], **kw)
    out["particle"] = out["particle"].astype(np.int64)
    return out.sort_values(["frame", "particle"], kind="stable").reset_index(drop=True)


def _end_states(tr, n_fit):
    """Per track: first/last frame, position and velocity (line through n_fit points)."""
    rows = []
    for pid, g in tr.groupby("particle", sort=False):
        g = g.sort_values("frame")
        f = g["frame"].to_numpy(float)
        xy = g[["x", "y"]].to_numpy(float)
        def vel(sel):
            if len(sel) < 2:
                return np.zeros(2)
            ff = f[sel]
            A = np.c_[ff - ff.mean(), np.ones(len(ff))]
            return np.linalg.lstsq(A, xy[sel], rcond=None)[0][0]
        head = np.arange(min(n_fit, len(f)))
        tail = np.arange(max(len(f) - n_fit, 0), len(f))
        rows.append((pid, f[0], f[-1], xy[0], xy[-1], vel(head), vel(tail)))
    return rows


def stitch(tracks, max_gap: int, search_range: float, n_fit: int = 5, ambiguity: float = 1.5):
    """Join track fragments across gaps of up to ``max_gap`` frames (see the module doc).

    Returns (tracks with merged ``particle`` ids, info dict: n_stitched, n_ambiguous)."""
    if int(max_gap) != max_gap or max_gap < 1:
        raise InputError("max_gap", max_gap, "an integer >= 1 [frames]")
    check_range("search_range", search_range, 0, None, unit="px")
    tr = tracks.copy()
    if len(tr) == 0:
        return tr, dict(n_stitched=0, n_ambiguous=0)
    st = _end_states(tr, n_fit)
    pid = np.array([r[0] for r in st])
    f0 = np.array([r[1] for r in st])
    f1 = np.array([r[2] for r in st])
    p0 = np.array([r[3] for r in st])
    p1 = np.array([r[4] for r in st])
    v0 = np.array([r[5] for r in st])
    v1 = np.array([r[6] for r in st])
    cand = []
    for i in range(len(st)):               # i ends, j starts after it
        gap = f0 - f1[i]
        js = np.nonzero((gap >= 1) & (gap <= max_gap + 1))[0]
        if len(js) == 0:
            continue
        # both ends predict the meeting point: the end forward, the start backward
        fwd = p1[i] + v1[i] * gap[js, None]
        bwd = p0[js] - v0[js] * gap[js, None]
        cost = 0.5 * (np.hypot(*(fwd - p0[js]).T) + np.hypot(*(bwd - p1[i]).T))
        for j, c in zip(js, cost):
            if c < search_range:
                cand.append((c, i, j))
    cand.sort()
    # ambiguous: the runner-up of either side within a factor of the best
    best_i, best_j = {}, {}
    for c, i, j in cand:
        best_i.setdefault(i, []).append(c)
        best_j.setdefault(j, []).append(c)
    used_i, used_j = set(), set()
    parent = {}
    n_amb = 0
    for c, i, j in cand:
        if i in used_i or j in used_j:
            continue
        ci, cj = sorted(best_i[i]), sorted(best_j[j])
        if (len(ci) > 1 and ci[1] < ambiguity * c) or (len(cj) > 1 and cj[1] < ambiguity * c):
            n_amb += 1
            used_i.add(i)
            used_j.add(j)
            continue
        used_i.add(i)
        used_j.add(j)
        parent[j] = i
    def root(k):
        while k in parent:
            k = parent[k]
        return k
    new = {pid[k]: pid[root(k)] for k in range(len(pid))}
    tr["particle"] = tr["particle"].map(new).astype(np.int64)
    tr = tr.sort_values(["frame", "particle"], kind="stable").reset_index(drop=True)
    return tr, dict(n_stitched=len(parent), n_ambiguous=n_amb)


def diagnose(tracks, region, edge: float, frames=None, max_list: int = 20) -> dict:
    """Breaks of a linked movie, without the truth (see the module doc).

    ``region`` = (x0, x1, y0, y1) where grains can be, ``edge`` [px]: a track may begin or end
    within ``edge`` of that border or at the movie's first/last frame (``frames`` = (a, b),
    default the tracks' own range). Returns counts, the first ``max_list`` breaks, and
    ``one_track_per_grain`` (no break at all) with a one-line ``message``."""
    x0, x1, y0, y1 = (float(v) for v in region)
    tr = tracks
    if len(tr) == 0:
        return dict(n_tracks=0, n_breaks=0, one_track_per_grain=True, breaks=[],
                    message="no tracks")
    fa, fb = (int(tr["frame"].min()), int(tr["frame"].max())) if frames is None else frames
    g = tr.sort_values("frame").groupby("particle", sort=False)
    first, last = g.head(1), g.tail(1)
    def inside(df):
        x, y = df["x"].to_numpy(), df["y"].to_numpy()
        return (x > x0 + edge) & (x < x1 - edge) & (y > y0 + edge) & (y < y1 - edge)
    b_start = first[inside(first) & (first["frame"].to_numpy() > fa)]
    b_end = last[inside(last) & (last["frame"].to_numpy() < fb)]
    fr = tr.sort_values(["particle", "frame"])
    d = np.diff(fr["frame"].to_numpy())
    same = np.diff(fr["particle"].to_numpy()) == 0
    gaps = d[same] - 1
    lengths = g.size().to_numpy()
    breaks = ([dict(kind="start", frame=int(r.frame), x=float(r.x), y=float(r.y),
                    particle=int(r.particle)) for r in b_start.itertuples()] +
              [dict(kind="end", frame=int(r.frame), x=float(r.x), y=float(r.y),
                    particle=int(r.particle)) for r in b_end.itertuples()])
    breaks.sort(key=lambda b: b["frame"])
    n_br = len(b_start) + len(b_end)
    msg = ("one track per grain: every track begins and ends at the field's border or the "
           "movie's ends" if n_br == 0 else
           f"{len(b_start)} tracks begin and {len(b_end)} end inside the field: grains lost "
           f"for longer than memory (+ stitch gap) or mislinked; first at frame "
           f"{breaks[0]['frame']} (x {breaks[0]['x']:.0f}, y {breaks[0]['y']:.0f})")
    return dict(n_tracks=int(len(lengths)), n_breaks=int(n_br),
                n_interior_starts=int(len(b_start)), n_interior_ends=int(len(b_end)),
                n_gaps=int((gaps > 0).sum()), max_gap=int(gaps.max()) if gaps.size else 0,
                length_median=float(np.median(lengths)), one_track_per_grain=n_br == 0,
                breaks=breaks[:max_list], message=msg)
