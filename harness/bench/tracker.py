"""``drumrheo bench tracker``: drumrheo's detector and trackpy.locate side by side on one
rendered movie with known truth (speed against error, one run, same frames, same machine).

Movie: ``harness.video.artificial.synthetic_movie`` (default 1048 frames, 512 x 512, ~300 grains,
500 fps, drum 2.5 px at 4 Hz, grains 1.6-2.5 px with a depth-dependent lag, ~2 px/frame
downhill, grains entering and leaving, motion blur of a quarter frame, shot + read noise).

Both detectors get the same uint8 frames and the same parameters (diameter 11, minmass,
separation = diameter + 1, percentile 64), run single-threaded (cv2.setNumThreads(1);
trackpy.locate frame by frame, no multiprocessing). Speed: frames/s as the median of
``repeats`` interleaved repeats over ``timing_frames`` frames. Accuracy: the full movie
through detection -> stripe drum tracking -> linking (trackpy.link + drift predictor) ->
harness.analysis.phase, scored by harness.video.score against the truth.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from continuum.io import save_png

DEFAULTS = dict(diameter=11, minmass=500.0, search_range=8.0, memory=3, n_bins=4)
JSON_KEYS = ("fps_drumrheo", "fps_trackpy", "rms_px_drumrheo", "rms_px_trackpy",
             "recall_drumrheo", "recall_trackpy", "lock_drumrheo", "lock_trackpy",
             "dphi_err_drumrheo", "dphi_err_trackpy", "dphi_err_truth")


def _trackpy_batch(frames, diameter, minmass, progress=False):
    import pandas as pd
    import trackpy as tp
    tp.quiet()
    parts = []
    it = range(len(frames))
    if progress:
        from tqdm import tqdm
        it = tqdm(it, desc="trackpy.locate", unit="frame", file=sys.stderr)
    for k in it:
        f = tp.locate(frames[k], diameter, minmass=minmass, engine="numba")
        f["frame"] = k
        parts.append(f)
    return pd.concat(parts, ignore_index=True)


def _timing(frames, loc, diameter, minmass, repeats):
    import trackpy as tp
    tp.quiet()
    loc.locate(frames[0])
    tp.locate(frames[0], diameter, minmass=minmass, engine="numba")
    td, tt = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        for im in frames:
            loc.locate(im)
        td.append(time.perf_counter() - t)
        t = time.perf_counter()
        for im in frames:
            tp.locate(im, diameter, minmass=minmass, engine="numba")
        tt.append(time.perf_counter() - t)
    n = len(frames)
    return n / float(np.median(td)), n / float(np.median(tt)), td, tt


def _as_tracks(features, drum_x, truth_meta, name):
    import pandas as pd
    from harness.tracks.format import Tracks
    meta = dict(truth_meta)
    meta["source"] = {"kind": "video", "path": "synthetic", "detector": name,
                      "forcing": truth_meta["source"].get("forcing")}
    drum = pd.DataFrame({"frame": np.arange(len(drum_x)), "x_drum": drum_x})
    return Tracks(features, drum[np.isfinite(drum_x)], meta).validate()


def run(n_frames=1048, repeats=3, timing_frames=60, out_dir="runs/bench/tracker", seed=1,
        progress=True, write=True, **over):
    import cv2
    from harness.video.artificial import synthetic_movie, render_tracks
    from harness.video.detect import Locator, COLUMNS
    from harness.video.link import link
    from harness.video.stripe import drum_displacement
    from harness.video import score as vs
    p = dict(DEFAULTS, **over)
    cv2.setNumThreads(1)
    t0 = time.perf_counter()
    truth, params = synthetic_movie(n_frames=n_frames, seed=seed, exposure=0.25)
    movie = render_tracks(truth, seed=seed, n_sub=5, stripe_rows=tuple(params["stripe_rows"]),
                          progress=progress)
    t_render = time.perf_counter() - t0
    shape = movie.shape[1:]
    sr = params["stripe_rows"]
    d, mm = p["diameter"], p["minmass"]
    loc = Locator(d, minmass=mm)
    nt = min(timing_frames, n_frames)
    fps_d, fps_t, td, tt = _timing(movie[:nt], loc, d, mm, repeats)
    import pandas as pd
    t = time.perf_counter()
    parts = []
    for k in range(n_frames):
        a = loc.locate(movie[k])
        parts.append(np.column_stack([a, np.full(len(a), k)]))
    det_d = pd.DataFrame(np.concatenate(parts), columns=COLUMNS + ["frame"])
    det_d["frame"] = det_d["frame"].astype(np.int64)
    t_full_d = time.perf_counter() - t
    t = time.perf_counter()
    det_t = _trackpy_batch(movie, d, mm, progress)
    t_full_t = time.perf_counter() - t
    # the stripe band is the drum, not grains: features there are dropped (both detectors)
    cut = sr[1] + d // 2
    det_d = det_d[det_d["y"] >= cut].reset_index(drop=True)
    det_t = det_t[det_t["y"] >= cut].reset_index(drop=True)
    x_drum = drum_displacement(movie, (sr[0] + 2, sr[1] - 2, None, None), progress=progress)
    true_drum = truth.drum["x_drum"].to_numpy()
    stripe_err = x_drum - (true_drum - true_drum[0])
    drift = (0.0, params["drift"])
    res = {}
    tracked = {}
    for name, det in (("drumrheo", det_d), ("trackpy", det_t)):
        ps = vs.position_scores(det, truth.features, shape, border=d,
                                exclude_rows=tuple(sr))
        linked = link(det, p["search_range"], memory=p["memory"], drift=drift)
        tracked[name] = _as_tracks(linked, x_drum, truth.meta, name)
        res[name] = ps
    edges = vs.band_edges(params["y_range"], p["n_bins"])
    ph = vs.phase_scores(truth, tracked, edges)
    out = dict(fps_drumrheo=fps_d, fps_trackpy=fps_t,
               rms_px_drumrheo=res["drumrheo"]["rms_px"], rms_px_trackpy=res["trackpy"]["rms_px"],
               recall_drumrheo=res["drumrheo"]["recall"], recall_trackpy=res["trackpy"]["recall"],
               lock_drumrheo=res["drumrheo"]["lock"], lock_trackpy=res["trackpy"]["lock"],
               dphi_err_drumrheo=ph["dphi_err_drumrheo"], dphi_err_trackpy=ph["dphi_err_trackpy"],
               dphi_err_truth=ph["dphi_err_truth"])
    extra = dict(
        speed_ratio=fps_d / fps_t, timing_frames=nt, repeats=repeats,
        timing_s_drumrheo=td, timing_s_trackpy=tt,
        full_run_fps_drumrheo=n_frames / t_full_d, full_run_fps_trackpy=n_frames / t_full_t,
        render_s=t_render, n_frames=n_frames, shape=list(shape),
        grains_per_frame=len(truth.features) / n_frames,
        precision_drumrheo=res["drumrheo"]["precision"],
        precision_trackpy=res["trackpy"]["precision"],
        bias_x_px_drumrheo=res["drumrheo"]["bias_x_px"], bias_x_px_trackpy=res["trackpy"]["bias_x_px"],
        n_matched_drumrheo=res["drumrheo"]["n_matched"], n_matched_trackpy=res["trackpy"]["n_matched"],
        n_true=res["drumrheo"]["n_true"],
        stripe_rms_px=float(np.sqrt(np.nanmean(stripe_err ** 2))),
        stripe_max_px=float(np.nanmax(np.abs(stripe_err))),
        dphi_excess_drumrheo=ph["dphi_err_drumrheo"] - ph["dphi_err_truth"],
        dphi_excess_trackpy=ph["dphi_err_trackpy"] - ph["dphi_err_truth"],
        dphi_vs_truthfed_drumrheo=ph["dphi_excess_vs_truthfed_drumrheo"],
        dphi_vs_truthfed_trackpy=ph["dphi_excess_vs_truthfed_trackpy"],
        dphi_bands=dict(edges=edges.tolist(), true=ph["dphi_true"], truthfed=ph["dphi_truthfed"],
                        drumrheo=ph["dphi_drumrheo"], trackpy=ph["dphi_trackpy"]),
        n_tracks_drumrheo=tracked["drumrheo"].n_tracks, n_tracks_trackpy=tracked["trackpy"].n_tracks,
        params=dict(p, movie=params), cv2_threads=1,
        note="absolute frames/s measured on a 2-core machine shared with other jobs; "
             "the ratio is measured side by side, interleaved, in one run")
    if write:
        write_report(out, extra, res, out_dir)
    return out, extra, res


def table(out, extra) -> str:
    rows = [("frames/s", out["fps_drumrheo"], out["fps_trackpy"], "{:.1f}"),
            ("position RMS [px]", out["rms_px_drumrheo"], out["rms_px_trackpy"], "{:.4f}"),
            ("recall", out["recall_drumrheo"], out["recall_trackpy"], "{:.4f}"),
            ("precision", extra["precision_drumrheo"], extra["precision_trackpy"], "{:.4f}"),
            ("lock ratio (x,y mod 1, max/min of 10 bins)", out["lock_drumrheo"],
             out["lock_trackpy"], "{:.3f}"),
            ("dphi error [rad]", out["dphi_err_drumrheo"], out["dphi_err_trackpy"], "{:.4f}"),
            ("dphi error - truth-fed floor [rad]", extra["dphi_excess_drumrheo"],
             extra["dphi_excess_trackpy"], "{:+.4f}"),
            ("RMS(dphi - dphi truth-fed) [rad]", extra["dphi_vs_truthfed_drumrheo"],
             extra["dphi_vs_truthfed_trackpy"], "{:.4f}")]
    w = max(len(r[0]) for r in rows)
    lines = [f"| {'':{w}} | drumrheo | trackpy |", f"|{'-' * (w + 2)}|----------|---------|"]
    for name, a, b, fmt in rows:
        lines.append(f"| {name:{w}} | {fmt.format(a):>8} | {fmt.format(b):>7} |")
    lines.append(f"\nspeed ratio drumrheo/trackpy = {extra['speed_ratio']:.2f} "
                 f"(median of {extra['repeats']} interleaved repeats over "
                 f"{extra['timing_frames']} frames; full run "
                 f"{extra['full_run_fps_drumrheo']:.1f} vs {extra['full_run_fps_trackpy']:.1f} "
                 f"frames/s)")
    lines.append(f"truth-fed dphi floor = {out['dphi_err_truth']:.4f} rad; stripe drum error "
                 f"RMS {extra['stripe_rms_px']:.4f} px, max {extra['stripe_max_px']:.4f} px")
    lines.append(f"{extra['n_frames']} frames {extra['shape'][1]}x{extra['shape'][0]}, "
                 f"{extra['grains_per_frame']:.0f} grains/frame; {extra['note']}")
    return "\n".join(lines)


def write_report(out, extra, res, out_dir):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)

    def atomic(path, text):
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        tmp.write_text(text)
        os.replace(tmp, path)

    atomic(d / "report.json", json.dumps(dict(out, extra=extra), indent=1, default=float))
    md = ["# drumrheo bench tracker", "", table(out, extra), "",
          "Definitions: harness/video/score.py; movie and protocol: harness/bench/tracker.py.",
          "", "![tracker](tracker.png)", ""]
    atomic(d / "report.md", "\n".join(md))
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    for name, c in (("drumrheo", "C0"), ("trackpy", "C1")):
        e = res[name]["errors"]
        ax[0].hist(e.ravel(), bins=120, range=(-0.2, 0.2), histtype="step", color=c,
                   label=f"{name} rms {res[name]['rms_px']:.4f}")
        ax[1].hist(res[name]["frac"].ravel(), bins=10, range=(0, 1), histtype="step", color=c,
                   label=f"{name} lock {res[name]['lock']:.3f}")
    ax[0].set(xlabel="position error [px]", ylabel="count")
    ax[1].set(xlabel="fractional part of x, y", ylabel="count")
    b = extra["dphi_bands"]
    mid = 0.5 * (np.array(b["edges"][:-1]) + np.array(b["edges"][1:]))
    for key, mk in (("true", "k-"), ("truthfed", "ks"), ("drumrheo", "C0o"), ("trackpy", "C1x")):
        ax[2].plot(mid, b[key], mk, label=key)
    ax[2].set(xlabel="y band centre [px]", ylabel="phase lag [rad]")
    for a in ax:
        a.legend(fontsize=8)
    fig.suptitle(f"drumrheo {out['fps_drumrheo']:.0f} vs trackpy {out['fps_trackpy']:.0f} "
                 f"frames/s (x{extra['speed_ratio']:.1f}, shared machine)")
    fig.tight_layout()
    save_png(fig, d / "tracker.png")
