"""``drumrheo bench tracker``: drumrheo's detector and trackpy.locate side by side on
rendered movies with known truth (speed against error, one run, same frames, same machine).

Movies: ``harness.video.artificial.synthetic_movie`` (default 1048 frames, 512 x 512, ~300
grains, 500 fps, drum 2.5 px at 4 Hz, grains 1.6-2.5 px with a depth-dependent lag, ~2
px/frame downhill, grains entering and leaving, motion blur of a quarter frame, shot + read
noise), rendered in two optics (``OPTICS``): Gaussian specular spots on a dark drum
(diameter 11) and glass beads in brightfield, a bright core in a dark rim on grey
(``bright_core``, diameter 9, 400 frames by default).

Both detectors get the same uint8 frames and the same parameters (diameter, minmass,
separation = diameter + 1, percentile 64), run single-threaded (cv2.setNumThreads(1);
trackpy.locate frame by frame, no multiprocessing). Speed: frames/s as the median of
``repeats`` repeats over ``timing_frames`` frames, each repeat timing both back to back; the
ratio is the median of the repeats' ratios (wall clock, and thread CPU time beside it).
Accuracy: the full movie through detection -> stripe drum tracking -> linking (trackpy.link +
drift predictor) -> harness.measure.phase, scored by harness.video.score against the truth,
with the Cramer-Rao bound of the optics (harness.video.crlb) beside the RMS.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from continuum.tools.io import save_png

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
    td, tt, cd, ct = [], [], [], []
    for _ in range(repeats):
        # wall time is the contract's frames/s; thread CPU time beside it is less disturbed
        # by the other jobs of a shared machine
        t, c = time.perf_counter(), time.thread_time()
        for im in frames:
            loc.locate(im)
        td.append(time.perf_counter() - t)
        cd.append(time.thread_time() - c)
        t, c = time.perf_counter(), time.thread_time()
        for im in frames:
            tp.locate(im, diameter, minmass=minmass, engine="numba")
        tt.append(time.perf_counter() - t)
        ct.append(time.thread_time() - c)
    n = len(frames)
    return n / float(np.median(td)), n / float(np.median(tt)), td, tt, cd, ct


def _as_tracks(features, drum_x, truth_meta, name):
    import pandas as pd
    from harness.tracks.format import Tracks
    meta = dict(truth_meta)
    meta["source"] = {"kind": "video", "path": "synthetic", "detector": name,
                      "forcing": truth_meta["source"].get("forcing")}
    drum = pd.DataFrame({"frame": np.arange(len(drum_x)), "x_drum": drum_x})
    return Tracks(features, drum[np.isfinite(drum_x)], meta).validate()


#: the two rendered optics: the default movie (Gaussian specular spots on a dark drum) and
#: glass beads in brightfield (a bright core inside a dark rim on a grey background), the
#: optics of issue 16; detector parameters are the same for both detectors.
OPTICS = {
    "gaussian": dict(render=dict(), amp_scale=1.0, background=40.0, diameter=11,
                     minmass=500.0),
    "bright_core": dict(render=dict(optics="bright_core", background=110.0), amp_scale=0.6,
                        background=110.0, diameter=9, minmass=150.0),
}
OPTICS_KEYS = JSON_KEYS + ("crlb_px",)


def run_movie(optics="gaussian", n_frames=1048, repeats=5, timing_frames=60, seed=1,
              progress=True, crlb_sample=200, **over):
    """One rendered movie through both detectors: (out, extra, res) as in ``run``."""
    import cv2
    import pandas as pd
    from harness.video.artificial import synthetic_movie, render_tracks
    from harness.video.crlb import movie_crlb
    from harness.video.detect import Locator, COLUMNS
    from harness.video.link import diagnose, link, stitch
    from harness.video.stripe import drum_displacement
    from harness.video import score as vs
    o = OPTICS[optics]
    p = dict(DEFAULTS, diameter=o["diameter"], minmass=o["minmass"])
    p.update(over)
    cv2.setNumThreads(1)
    t0 = time.perf_counter()
    truth, params = synthetic_movie(n_frames=n_frames, seed=seed, exposure=0.25)
    amps = truth.features["signal"].to_numpy() * o["amp_scale"]
    movie = render_tracks(truth, seed=seed, n_sub=5, stripe_rows=tuple(params["stripe_rows"]),
                          progress=progress, amps=amps, **o["render"])
    t_render = time.perf_counter() - t0
    shape = movie.shape[1:]
    sr = params["stripe_rows"]
    d, mm = p["diameter"], p["minmass"]
    loc = Locator(d, minmass=mm)
    nt = min(timing_frames, n_frames)
    fps_d, fps_t, td, tt, cd, ct = _timing(movie[:nt], loc, d, mm, repeats)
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
        # breaks (tracks beginning or ending inside the field), before and after stitching
        y0 = params["y_range"][0]
        region = (0, shape[1], y0, y0 + int((params["y_range"][1] - y0) // 26.0) * 26.0)
        edge = d + p["search_range"]
        ps["link"] = diagnose(linked, region, edge, frames=(0, n_frames - 1))
        st, info = stitch(linked, 10, p["search_range"])
        ps["stitched"] = dict(diagnose(st, region, edge, frames=(0, n_frames - 1)), **info)
        res[name] = ps
    # the RMS over the true grains both detectors found (their own RMS also depends on
    # which faint grains each found)
    common = vs.common_rms({name: res[name] for name in ("drumrheo", "trackpy")})
    edges = vs.band_edges(params["y_range"], p["n_bins"])
    ph = vs.phase_scores(truth, tracked, edges)
    tf = truth.features[vs.scoring_region(truth.features, shape, d, tuple(sr))]
    cr = movie_crlb(tf, shape, background=o["background"], gradient=10.0, n_sub=5,
                    n_sample=crlb_sample, seed=seed, amp_scale=o["amp_scale"],
                    optics=o["render"].get("optics", "gaussian"))
    out = dict(fps_drumrheo=fps_d, fps_trackpy=fps_t,
               rms_px_drumrheo=res["drumrheo"]["rms_px"], rms_px_trackpy=res["trackpy"]["rms_px"],
               recall_drumrheo=res["drumrheo"]["recall"], recall_trackpy=res["trackpy"]["recall"],
               lock_drumrheo=res["drumrheo"]["lock"], lock_trackpy=res["trackpy"]["lock"],
               dphi_err_drumrheo=ph["dphi_err_drumrheo"], dphi_err_trackpy=ph["dphi_err_trackpy"],
               dphi_err_truth=ph["dphi_err_truth"], crlb_px=cr["crlb_px"])
    extra = dict(
        # paired: each repeat times both detectors back to back, so the ratio of a repeat
        # sees one load; the median over repeats is the figure
        optics=optics, speed_ratio=float(np.median(np.array(tt) / np.array(td))),
        speed_ratio_cpu=float(np.median(np.array(ct) / np.array(cd))),
        timing_frames=nt, repeats=repeats,
        timing_s_drumrheo=td, timing_s_trackpy=tt, cpu_s_drumrheo=cd, cpu_s_trackpy=ct,
        full_run_fps_drumrheo=n_frames / t_full_d, full_run_fps_trackpy=n_frames / t_full_t,
        render_s=t_render, n_frames=n_frames, shape=list(shape),
        grains_per_frame=len(truth.features) / n_frames,
        crlb=cr,
        rms_px_common_drumrheo=common["drumrheo"], rms_px_common_trackpy=common["trackpy"],
        n_common=common["n_common"],
        precision_drumrheo=res["drumrheo"]["precision"],
        precision_trackpy=res["trackpy"]["precision"],
        bias_x_px_drumrheo=res["drumrheo"]["bias_x_px"], bias_x_px_trackpy=res["trackpy"]["bias_x_px"],
        rms_x_px_drumrheo=res["drumrheo"]["rms_x_px"], rms_y_px_drumrheo=res["drumrheo"]["rms_y_px"],
        rms_x_px_trackpy=res["trackpy"]["rms_x_px"], rms_y_px_trackpy=res["trackpy"]["rms_y_px"],
        n_matched_drumrheo=res["drumrheo"]["n_matched"], n_matched_trackpy=res["trackpy"]["n_matched"],
        n_detected_drumrheo=res["drumrheo"]["n_detected"],
        n_detected_trackpy=res["trackpy"]["n_detected"],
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
        n_tracks_true=int(truth.features["particle"].nunique()),
        **{f"{k}_{name}": v for name in ("drumrheo", "trackpy") for k, v in (
            ("n_breaks", res[name]["link"]["n_breaks"]),
            ("n_breaks_stitched", res[name]["stitched"]["n_breaks"]),
            ("n_tracks_stitched", res[name]["stitched"]["n_tracks"]),
            ("n_stitched", res[name]["stitched"]["n_stitched"]))},
        params=dict(p, movie=params, optics=optics), cv2_threads=1,
        note="absolute frames/s measured on a 2-core machine shared with other jobs; "
             "the ratio is measured side by side, interleaved, in one run")
    return out, extra, res


def run(n_frames=1048, repeats=5, timing_frames=60, out_dir="runs/bench/tracker", seed=1,
        progress=True, write=True, optics=("gaussian", "bright_core"), bright_frames=None,
        **over):
    """Both optics, side by side: the default (Gaussian) movie's figures at the top level
    (the original keys) plus ``crlb_px``, and the same figures for each other optics under
    ``out["optics"][name]``."""
    from continuum.tools.errors import InputError
    for name in optics:
        if name not in OPTICS:
            raise InputError("optics", name, " or ".join(OPTICS))
    if not optics:
        raise InputError("optics", "", "one or more of " + ", ".join(OPTICS))
    runs = {}
    for name in optics:
        nf = n_frames if (name == optics[0] or bright_frames is None) else bright_frames
        runs[name] = run_movie(name, n_frames=nf, repeats=repeats, timing_frames=timing_frames,
                               seed=seed, progress=progress, **over)
    out, extra, res = runs[optics[0]]
    out = dict(out)
    extra = dict(extra)
    out["optics"] = {name: runs[name][0] for name in optics[1:]}
    extra["by_optics"] = {name: runs[name][1] for name in optics[1:]}
    extra["optics_default"] = optics[0]
    if write:
        write_report(out, extra, res, out_dir, {n: runs[n] for n in optics[1:]})
    return out, extra, res


def table(out, extra) -> str:
    """The side-by-side table of one optics (``out``/``extra`` of ``run_movie``)."""
    rows = [("frames/s", out["fps_drumrheo"], out["fps_trackpy"], "{:.1f}"),
            ("position RMS [px]", out["rms_px_drumrheo"], out["rms_px_trackpy"], "{:.4f}"),
            ("  RMS over the grains both found [px]", extra["rms_px_common_drumrheo"],
             extra["rms_px_common_trackpy"], "{:.5f}"),
            ("  RMS x / y [px]", f"{extra['rms_x_px_drumrheo']:.3f}/{extra['rms_y_px_drumrheo']:.3f}",
             f"{extra['rms_x_px_trackpy']:.3f}/{extra['rms_y_px_trackpy']:.3f}", "{}"),
            ("recall", out["recall_drumrheo"], out["recall_trackpy"], "{:.4f}"),
            ("precision", extra["precision_drumrheo"], extra["precision_trackpy"], "{:.4f}"),
            ("lock ratio (x,y mod 1, max/min of 10 bins)", out["lock_drumrheo"],
             out["lock_trackpy"], "{:.3f}"),
            ("tracks (true: %d)" % extra["n_tracks_true"], extra["n_tracks_drumrheo"],
             extra["n_tracks_trackpy"], "{:d}"),
            ("breaks inside the field", extra["n_breaks_drumrheo"],
             extra["n_breaks_trackpy"], "{:d}"),
            ("tracks / breaks after stitching (gap 10)",
             f"{extra['n_tracks_stitched_drumrheo']}/{extra['n_breaks_stitched_drumrheo']}",
             f"{extra['n_tracks_stitched_trackpy']}/{extra['n_breaks_stitched_trackpy']}", "{}"),
            ("dphi error [rad]", out["dphi_err_drumrheo"], out["dphi_err_trackpy"], "{:.4f}"),
            ("dphi error - truth-fed floor [rad]", extra["dphi_excess_drumrheo"],
             extra["dphi_excess_trackpy"], "{:+.4f}"),
            ("RMS(dphi - dphi truth-fed) [rad]", extra["dphi_vs_truthfed_drumrheo"],
             extra["dphi_vs_truthfed_trackpy"], "{:.4f}")]
    w = max(len(r[0]) for r in rows)
    lines = [f"| {'':{w}} |    drumrheo |     trackpy |", f"|{'-' * (w + 2)}|-------------|-------------|"]
    for name, a, b, fmt in rows:
        lines.append(f"| {name:{w}} | {fmt.format(a):>11} | {fmt.format(b):>11} |")
    lines.append(f"\nspeed ratio drumrheo/trackpy = {extra['speed_ratio']:.2f} wall clock, "
                 f"{extra['speed_ratio_cpu']:.2f} thread CPU time (medians of {extra['repeats']} "
                 f"paired repeats over {extra['timing_frames']} frames; full run "
                 f"{extra['full_run_fps_drumrheo']:.1f} vs {extra['full_run_fps_trackpy']:.1f} "
                 f"frames/s)")
    cr = extra["crlb"]
    lines.append(f"Cramer-Rao bound of the rendered optics: crlb_px = {out['crlb_px']:.4f} px "
                 f"(x {cr['crlb_x_px']:.4f}, y {cr['crlb_y_px']:.4f}; {cr['n_sample']} grains)")
    lines.append(f"truth-fed dphi floor = {out['dphi_err_truth']:.4f} rad; stripe drum error "
                 f"RMS {extra['stripe_rms_px']:.4f} px, max {extra['stripe_max_px']:.4f} px")
    pm = extra["params"]
    lines.append(f"{extra['n_frames']} frames {extra['shape'][1]}x{extra['shape'][0]}, "
                 f"{extra['grains_per_frame']:.0f} grains/frame, optics {extra['optics']}, "
                 f"diameter {pm['diameter']}, minmass {pm['minmass']:g}; {extra['note']}")
    return "\n".join(lines)


def tables(out, extra) -> str:
    """Every optics of a ``run``, one table each."""
    parts = [f"## optics = {extra['optics']}", "", table(out, extra)]
    for name, o in out.get("optics", {}).items():
        parts += ["", f"## optics = {name}", "", table(o, extra["by_optics"][name])]
    return "\n".join(parts)


def write_report(out, extra, res, out_dir, others=None):
    from continuum.tools.figures import pyplot
    plt = pyplot()
    from continuum.tools.io import atomic_write_text, to_json
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    atomic_write_text(d / "report.json", to_json(dict(out, extra=extra), indent=1))
    md = ["# drumrheo bench tracker", "", tables(out, extra), "",
          "Definitions: harness/video/score.py, harness/video/crlb.py; movies and protocol: "
          "harness/bench/tracker.py, harness/video/artificial.py.",
          "", "![tracker](tracker.png)", ""]
    atomic_write_text(d / "report.md", "\n".join(md))
    panels = [(extra["optics"], out, extra, res)]
    for name, (o2, e2, r2) in (others or {}).items():
        panels.append((name, o2, e2, r2))
    fig, axes = plt.subplots(len(panels), 3, figsize=(14, 4 * len(panels)), squeeze=False)
    for ax, (name_o, o, e, r) in zip(axes, panels):
        for name, c in (("drumrheo", "C0"), ("trackpy", "C1")):
            err = r[name]["errors"]
            ax[0].hist(err.ravel(), bins=120, range=(-0.25, 0.25), histtype="step", color=c,
                       label=f"{name} rms {r[name]['rms_px']:.4f}")
            ax[1].hist(r[name]["frac"].ravel(), bins=10, range=(0, 1), histtype="step", color=c,
                       label=f"{name} lock {r[name]['lock']:.3f}")
        ax[0].axvline(o["crlb_px"], color="k", ls=":", label=f"CRLB {o['crlb_px']:.4f}")
        ax[0].axvline(-o["crlb_px"], color="k", ls=":")
        ax[0].set(xlabel="position error [px]", ylabel="count", title=f"optics {name_o}")
        ax[1].set(xlabel="fractional part of x, y", ylabel="count")
        b = e["dphi_bands"]
        mid = 0.5 * (np.array(b["edges"][:-1]) + np.array(b["edges"][1:]))
        for key, mk in (("true", "k-"), ("truthfed", "ks"), ("drumrheo", "C0o"),
                        ("trackpy", "C1x")):
            ax[2].plot(mid, b[key], mk, label=key)
        ax[2].set(xlabel="y band centre [px]", ylabel="phase lag [rad]",
                  title=f"x{e['speed_ratio']:.1f} wall, x{e['speed_ratio_cpu']:.1f} CPU")
        for a_ in ax:
            a_.legend(fontsize=8)
    fig.suptitle("drumrheo vs trackpy.locate on rendered movies (shared machine)")
    fig.tight_layout()
    save_png(fig, d / "tracker.png")
