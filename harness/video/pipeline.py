"""Video -> tracks: detection (harness.video.detect), the drum's tape stripes
(harness.video.stripe) and linking (harness.video.link) written as one tracks file.

What ``drumrheo track`` runs; a script calls :func:`track_video` directly.
"""
from __future__ import annotations

import sys

import numpy as np
import pandas as pd

from continuum.tools.errors import InputError, check_range


def frame_range(text: str | None, n: int) -> tuple[int, int]:
    """'a:b' (either side may be empty) -> (a, b) within 0 <= a < b <= n."""
    if not text:
        return 0, n
    try:
        a, b = text.split(":")
        a = int(a) if a.strip() else 0
        b = int(b) if b.strip() else n
    except ValueError:
        raise InputError("frames", text, "a:b (frame indices)") from None
    if not 0 <= a < b <= n:
        raise InputError("frames", text, f"0 <= a < b <= {n}")
    return a, b


def track_video(video, out=None, *, diameter: int = 11, minmass=None, separation=None,
                percentile: float = 64.0, invert: bool = False, search_range=None,
                memory: int = 3, drift=(0.0, 0.0), link: bool = True, fps=None,
                mm_per_px=None, stripe_roi: str | None = None, frames: str | None = None,
                progress: bool = True, reader: str = "opencv", stitch_gap: int = 0):
    """Detect, link and (if ``out``) write the tracks of a video. Returns (Tracks, summary);
    warnings (unknown fps or scale) are printed to stderr and kept in the tracks' source."""
    from tqdm import tqdm
    from harness.tracks.format import Tracks, make_meta, write_tracks
    from harness.video.detect import COLUMNS, Locator
    from harness.video.readers import open_video
    from harness.video.stripe import parse_roi
    if fps is not None:
        check_range("fps", fps, 0, None, unit="frames/s")
    if mm_per_px is not None:
        check_range("mm_per_px", mm_per_px, 0, None, unit="mm/px")
    drift = tuple(float(v) for v in drift)
    roi = parse_roi(stripe_roi) if stripe_roi else None
    loc = Locator(diameter, minmass=minmass, separation=separation, percentile=percentile,
                  invert=invert)
    sr = search_range if search_range is not None else max(diameter / 2, 1.0)
    check_range("search_range", sr, 0, None, unit="px")
    if int(stitch_gap) != stitch_gap or stitch_gap < 0:
        raise InputError("stitch_gap", stitch_gap, "an integer >= 0 [frames] (0: off)")
    reader_name = reader
    reader = open_video(video, fps=fps, reader=reader_name)
    meta_v = dict(reader.meta)
    warn = []
    fps_used = meta_v.get("fps")
    if not fps_used:
        fps_used = 1.0
        warn.append("fps unknown (file does not say, no --fps): frame index used as time")
    mm = mm_per_px
    if mm is None:
        mm = 1.0
        warn.append("mm_per_px unknown (no --mm-per-px): 1.0 written")
    for w in warn:
        print(f"drumrheo track: warning: {w}", file=sys.stderr)
    a, b = frame_range(frames, len(reader))
    if b - a < 2:
        raise InputError("video", str(video), "at least 2 frames (linking and the phase "
                         "fit need a time series)", f"{b - a} frame(s) in range")
    try:
        feats, drum, gains = _detect_frames(reader, loc, roi, a, b, COLUMNS, progress, tqdm)
    except InputError:
        raise
    except (OSError, ValueError, IndexError, KeyError) as exc:
        raise InputError("video", str(video), "frames that can all be read",
                         f"{type(exc).__name__}: {exc}") from None
    gain = _gain_warning(gains, loc.diameter)
    if gain["warning"]:
        warn.append(gain["warning"])
        print(f"drumrheo track: warning: {gain['warning']}", file=sys.stderr)
    fps_from_file = reader.meta.get("fps") if fps is None else None
    reader.close()
    n_link = 0
    diag = None
    if link and len(feats):
        from harness.video.link import diagnose, link as link_features, stitch
        feats = link_features(feats, sr, memory=memory, drift=drift)
        st_info = None
        if stitch_gap:
            feats, st_info = stitch(feats, int(stitch_gap), sr)
        n_link = int(feats["particle"].nunique())
        # grains enter and leave at the image border (or at the stripe band's edge)
        edge = loc.diameter + sr
        diag = diagnose(feats, (0, meta_v["width"], 0, meta_v["height"]), edge,
                        frames=(0, b - a - 1))
        if roi is not None:
            r1 = roi[1] if roi[1] is not None else meta_v["height"]
            diag = diagnose(feats, (0, meta_v["width"], r1, meta_v["height"]), edge,
                            frames=(0, b - a - 1))
        diag["stitch"] = st_info
        if not diag["one_track_per_grain"]:
            print(f"drumrheo track: warning: {diag['message']}", file=sys.stderr)
    dr = pd.DataFrame(drum, columns=["frame", "x_drum"]) if drum else None
    if dr is not None:
        dr = dr[np.isfinite(dr["x_drum"])]
    meta = make_meta(
        fps=fps_used, mm_per_px=mm, image_width=meta_v["width"], image_height=meta_v["height"],
        camera={k: meta_v.get(k) for k in ("kind", "bit_depth", "container_bits", "camera",
                                            "shutter", "dtype") if meta_v.get(k) is not None},
        source={"kind": "video", "path": str(video), "frames": [a, b],
                "fps_from_file": fps_from_file, "warnings": warn,
                "detector": {"diameter": loc.diameter, "minmass": loc.minmass,
                             "separation": loc.separation, "percentile": loc.percentile,
                             "invert": loc.invert, "refine": loc.refine,
                             "centroid_offset": loc.centroid_offset,
                             "centroid_gain": gain["yx"]},
                "link": {"search_range": sr, "memory": memory, "drift": list(drift),
                         "stitch_gap": int(stitch_gap),
                         "breaks": None if diag is None else diag["n_breaks"]}
                if link else None,
                "reader": reader_name,
                "stripe_roi": stripe_roi})
    tr = Tracks(feats, dr, meta)
    if out is not None:
        write_tracks(out, tr)
    summary = dict(out=None if out is None else str(out), n_frames=b - a,
                   n_features=int(len(feats)), features_per_frame=len(feats) / max(b - a, 1),
                   n_tracks=n_link, centroid_gain=gain["yx"],
                   drum_frames=0 if dr is None else int(len(dr)),
                   fps=fps_used, mm_per_px=mm,
                   n_breaks=None if diag is None else diag["n_breaks"],
                   one_track_per_grain=None if diag is None else diag["one_track_per_grain"])
    return tr, summary


# features of the first GAIN_FRAMES frames are checked for a disk smaller than the beads
GAIN_FRAMES = 5
# median centroid gain above which the positions are called undetermined: well-sized disks
# give < 0.06 (rendered bright-core beads at d = 9, Gaussian spots at d = 11), the real
# brightfield beads of issue 16 at d = 9 give 0.5-0.7 (VIDEO.md)
GAIN_WARN = 0.3


def _gain_warning(gains, diameter):
    """Median centroid gain (y, x) of the checked features and the warning, if any."""
    g = np.concatenate(gains) if gains else np.empty((0, 2))
    g = g[np.all(np.isfinite(g), axis=1)]
    if not len(g):
        return {"yx": None, "warning": None}
    med = [float(v) for v in np.median(g, axis=0)]
    msg = None
    if max(med) > GAIN_WARN:
        msg = (f"centroids follow the disk (median gain y {med[0]:.2f}, x {med[1]:.2f}; "
               f"0 = determined, 1 = undetermined): the features are wider than --diameter "
               f"{diameter}, their positions jump between maxima of a hollow bandpass; "
               f"use a diameter that holds the whole bead")
    return {"yx": med, "warning": msg}


def _detect_frames(reader, loc, roi, a, b, columns, progress, tqdm):
    """Features of frames a..b-1 (grains in the stripe band dropped), the drum positions and
    the centroid gains (detect.centroid_gain) of the first GAIN_FRAMES frames' features."""
    from harness.video.detect import centroid_gain
    from harness.video.stripe import StripeTracker
    parts, drum, gains = [], [], []
    st = StripeTracker(roi) if roi else None
    for k in tqdm(range(a, b), desc="track", unit="frame", file=sys.stderr, disable=not progress):
        im = reader[k]
        f = loc.locate(im)
        if st is not None:
            drum.append((k - a, st.update(im)))
            r0, r1 = roi[0] or 0, roi[1] if roi[1] is not None else im.shape[0]
            f = f[(f[:, 0] < r0 - loc.radius) | (f[:, 0] >= r1 + loc.radius)]
        if k - a < GAIN_FRAMES and len(f):
            gains.append(centroid_gain(im, f[:, :2], loc))
        parts.append(np.column_stack([f, np.full(len(f), k - a)]))
    feats = pd.DataFrame(np.concatenate(parts) if parts else np.empty((0, len(columns) + 1)),
                         columns=list(columns) + ["frame"])
    feats["frame"] = feats["frame"].astype(np.int64)
    return feats, drum, gains
