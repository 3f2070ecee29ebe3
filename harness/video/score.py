"""Scoring a video tracker against rendered truth.

Definitions (used in ``drumrheo bench tracker`` and the tests):

* matching: in every frame, detected and true positions are paired one-to-one as mutual
  nearest neighbours closer than ``max_dist`` px (default 2 px, < half the grain spacing);
* ``rms_px``: root mean square of the position error per coordinate,
  sqrt(mean(dx^2 + dy^2) / 2) over the matched pairs;
* ``recall``: matched true grains / true grains in the scoring region (the frame minus a
  border of ``border`` px, the stripe band and its border, where no detector may look);
* ``precision``: matched detections / detections in the scoring region;
* ``lock``: pixel-locking ratio, max/min bin count of the 10-bin histogram of the fractional
  parts of the detected x and y (x mod 1 and y mod 1 pooled) of matched features; 1 = no
  locking; for N samples a locking-free estimator gives about 1 + 2 sqrt(10/N)
  (~1.02 for 3e5 samples); a centroid that snaps to pixel centres gives >> 1;
* δφ: the drum phase from ``tracks.drum`` and the grain phase from the linked tracks through
  ``harness.measure.phase`` (the same code path as for DEM tracks: ``drum_fit``, ``velocities``,
  ``fit_grains``, ``wrap_lag``) in ``n_bins`` bands of y (downhill position, i.e. local layer
  depth, since the rendered lag depends on it); the true lag of a band is the phase of the
  amplitude-weighted mean phasor of the rendered local lag over the true observations in it.
  ``dphi_err`` = RMS over bands of (δφ_est − δφ_true); the truth-fed floor is the same with
  the true tracks and the true drum; the tracker's excess is reported both as the difference
  of the RMS errors and as the RMS of (δφ_tracker − δφ_truth-fed) band by band.
"""
from __future__ import annotations

import math

import numpy as np


def match_frame(det_xy, true_xy, max_dist=2.0):
    """Mutual nearest pairs closer than max_dist: (index into det, index into true)."""
    from scipy.spatial import cKDTree
    if len(det_xy) == 0 or len(true_xy) == 0:
        return np.empty(0, int), np.empty(0, int)
    d1, j = cKDTree(true_xy).query(det_xy, distance_upper_bound=max_dist)
    d2, i = cKDTree(det_xy).query(true_xy, distance_upper_bound=max_dist)
    ok = np.isfinite(d1)
    di = np.nonzero(ok)[0]
    tj = j[ok]
    mutual = i[tj] == di
    return di[mutual], tj[mutual]


def scoring_region(df, shape, border, exclude_rows=None):
    h, w = shape
    x, y = df["x"].to_numpy(), df["y"].to_numpy()
    ok = (x >= border) & (x <= w - 1 - border) & (y >= border) & (y <= h - 1 - border)
    if exclude_rows is not None:
        r0, r1 = exclude_rows
        ok &= ~((y >= r0 - border) & (y < r1 + border))
    return ok


def lock_ratio(x, bins=10) -> float:
    frac = np.mod(np.asarray(x, float), 1.0)
    if frac.size == 0:
        return float("nan")
    hcount = np.histogram(frac, bins=bins, range=(0, 1))[0]
    return float(hcount.max() / max(hcount.min(), 1))


def position_scores(det, truth, shape, border=8, exclude_rows=None, max_dist=2.0):
    """RMS, recall, precision, lock and the matched errors for a features frame vs truth."""
    det = det[scoring_region(det, shape, border, exclude_rows)]
    tru = truth[scoring_region(truth, shape, border, exclude_rows)]
    dfr = det["frame"].to_numpy()
    tfr = tru["frame"].to_numpy()
    dxy = det[["x", "y"]].to_numpy()
    txy = tru[["x", "y"]].to_numpy()
    do = np.argsort(dfr, kind="stable")
    to = np.argsort(tfr, kind="stable")
    frames = np.unique(tfr)
    db = np.searchsorted(dfr[do], np.r_[frames, frames[-1] + 1] if frames.size else [0])
    tb = np.searchsorted(tfr[to], np.r_[frames, frames[-1] + 1] if frames.size else [0])
    errs, fx, pairs = [], [], []
    for n in range(frames.size):
        di = do[db[n]:db[n + 1]]
        ti = to[tb[n]:tb[n + 1]]
        a, b = match_frame(dxy[di], txy[ti], max_dist)
        errs.append(dxy[di[a]] - txy[ti[b]])
        fx.append(dxy[di[a]])
        pairs.append(np.stack([di[a], ti[b]], 1))
    e = np.concatenate(errs) if errs else np.empty((0, 2))
    m = len(e)
    fxy = np.concatenate(fx) if fx else np.empty((0, 2))
    pr = np.concatenate(pairs) if pairs else np.empty((0, 2), np.int64)
    return dict(rms_px=float(np.sqrt(np.mean(e ** 2))) if m else float("nan"),
                rms_x_px=float(np.sqrt(np.mean(e[:, 0] ** 2))) if m else float("nan"),
                rms_y_px=float(np.sqrt(np.mean(e[:, 1] ** 2))) if m else float("nan"),
                bias_x_px=float(e[:, 0].mean()) if m else float("nan"),
                recall=m / max(len(tru), 1), precision=m / max(len(det), 1),
                lock=lock_ratio(fxy.ravel()), n_matched=int(m), n_true=int(len(tru)),
                n_detected=int(len(det)), errors=e, frac=np.mod(fxy, 1.0),
                # the truth's index labels of the matched grains, row by row with errors
                # (to compare detectors on the grains both found)
                true_index=tru.index.to_numpy()[pr[:, 1]])


def common_rms(scores: dict) -> dict:
    """RMS [px] of each detector over the true grains every detector matched (``scores``:
    name -> position_scores): the RMS over each one's own matches also depends on which
    faint grains it found."""
    names = list(scores)
    common = None
    for n in names:
        ti = scores[n]["true_index"]
        common = set(ti) if common is None else common & set(ti)
    idx = np.array(sorted(common)) if common else np.empty(0, np.int64)
    out = {"n_common": int(len(idx))}
    for n in names:
        ti = scores[n]["true_index"]
        sel = np.isin(ti, idx)
        e = scores[n]["errors"][sel]
        out[n] = float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan")
    return out


def _fit_lag(tracks, sel):
    """δφ of the features ``sel`` (boolean mask) with harness.measure.phase (drum: whole track)."""
    from harness.measure import phase
    comps_d, _, _ = phase.drum_fit(tracks, n_freq=1)
    freqs = [comps_d[0].f]
    vs = phase.velocities(tracks.features[sel], tracks.fps, tracks.t0)
    comps_p, _, _ = phase.fit_grains(vs, freqs, tracks.fps)
    return float(phase.wrap_lag(comps_d[0].phi - comps_p[0].phi))


def band_edges(y_range, n_bins):
    return np.linspace(y_range[0], y_range[1], n_bins + 1)


def true_band_lags(truth, edges):
    y = truth.features["y"].to_numpy()
    d = truth.features["dphi_true"].to_numpy()
    a = truth.features["amp_true"].to_numpy()
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        s = (y >= lo) & (y < hi)
        out.append(float(np.angle(np.sum(a[s] * np.exp(1j * d[s])))))
    return np.array(out)


def band_lags(tracks, edges):
    y = tracks.features["y"].to_numpy()
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        try:
            out.append(_fit_lag(tracks, (y >= lo) & (y < hi)))
        except Exception:           # a band without any linked pair
            out.append(float("nan"))
    return np.array(out)


def wrap_diff(a, b):
    return (np.asarray(a) - np.asarray(b) + math.pi) % (2 * math.pi) - math.pi


def phase_scores(truth, tracked: dict, edges):
    """δφ errors per band: {'truth': ..., name: ...} -> dict of RMS errors and excesses."""
    true = true_band_lags(truth, edges)
    fed = band_lags(truth, edges)
    res = dict(dphi_true=true.tolist(), dphi_truthfed=fed.tolist(),
               dphi_err_truth=float(np.sqrt(np.nanmean(wrap_diff(fed, true) ** 2))))
    for name, tr in tracked.items():
        est = band_lags(tr, edges)
        res[f"dphi_{name}"] = est.tolist()
        res[f"dphi_err_{name}"] = float(np.sqrt(np.nanmean(wrap_diff(est, true) ** 2)))
        res[f"dphi_excess_vs_truthfed_{name}"] = float(
            np.sqrt(np.nanmean(wrap_diff(est, fed) ** 2)))
    return res
