"""The drum campaign: finished drum runs -> ``summary.json``, ``summary.md`` and the figures.

``drumrheo drum-campaign RUN_DIR... --out DIR`` (dem_inputs/campaigns/drum-dphi/). Per run:

* ``top_layer`` (the contract rows): every grain within ``top_depth`` d of the free surface,
  read from every dump of results.h5 (:func:`drum_series`; the per-dump means are cached beside
  the camera tracks as ``RUN.top_layer.npz`` under the run's results.h5 size, mtime and
  ``top_depth``). The surface of each dump is the
  fitted line of ``harness.tracks.flowstate.fit_surface`` (central 60 % of the chord, where the
  line holds); a grain is in the top layer if its top is at most ``top_depth`` d below the line
  and its centre lies over that central chord. Its mean u_x (the drum axis, the oscillation)
  is fitted by ``harness.measure.top_layer.fit_response`` at the drum's law: the interval is
  the wider of the noise floor at unforced k/T and a moving-block bootstrap over time, both of
  which see the noise the grains share (the layer's design, tested there).
* ``camera``: the camera-visible grains (``harness.tracks.from_dem`` over the whole record) and
  the video analysis (``harness.measure.phase.analyse``); the interval is the widest of its
  bootstrap over tracks, its noise floor and ``fit_response``'s two intervals on the camera's
  own ensemble-mean velocity series (the bootstrap over tracks alone misses the shared noise).
* the flow state (theta, h, d) from the camera tracks' ``meta['flow']`` and u_top from the
  camera tracks, as ``drumrheo compare`` takes them (one call: a change of
  ``harness.tracks.flowstate`` flows through); tau = t_eta f with mu = tan theta;
* the continuum at the run's forcing (``layer_compare.continuum_at_forcing``: the linear closed
  form, and with a material file the finite-amplitude layer under the run's superposed law);
* fitted mu per run (``compare.fit_mu`` on the top-layer delta_phi(f), errors = the
  noise-seeing half-widths / 1.96);
* cost against CI (:func:`cost_vs_ci`): CPU minutes (status.json segments) against the 95 %
  half-width per source and record window (the whole record, the first ``windows`` seconds,
  e.g. 2.096 s = one camera record, and the two halves), the exponent p of hw ~ L^-p fitted to
  those windows, and the record and CPU that +-0.03 rad needs at that measured p.
Figures and the Markdown: ``harness.campaign.drum_figures``.
"""
from __future__ import annotations

import math
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError
from continuum.tools.interval import Interval
from continuum.tools.io import atomic_write_text, write_json

ROW_KEYS = ("run", "source", "f", "tau", "d", "omega", "phase_lag_rad", "ci_low", "ci_high",
            "phase_lag_continuum_rad", "cpu_min")
CONTRACT_SOURCE = "top_layer"
TARGET_HALF_RAD = 0.03
PAPER_MU = (0.45, 0.54)          # the paper's fitted mu range


# --- the top layer of a drum run ---------------------------------------------------------------
@dataclass
class DrumSeries:
    """Per-dump means of the drum's top layer on the oscillation law's clock."""
    t: np.ndarray                # (K,) s
    ux_top: np.ndarray           # (K,) mean u_x (drum axis) [m/s]
    us_top: np.ndarray           # (K,) mean downhill speed along the fitted line [m/s]
    n_top: np.ndarray            # (K,) grains in the top layer
    theta: np.ndarray            # (K,) rad, inclination of each dump's line
    law: object                  # harness.measure.top_layer.BaseLaw
    d: float                     # mean grain diameter [m]
    base_check: float            # max |stored drum displacement - law - const| [m]
    meta: dict = field(default_factory=dict)
    ux_bed: np.ndarray | None = None     # (K,) mean u_x of the bed (BED_DEPTH_D below the line,
    n_bed: np.ndarray | None = None      # WALL_GAP_D clear of the wall): the solid-body part
    ux_wall: np.ndarray | None = None    # (K,) mean u_x of the wall layer (within WALL_GAP_D of
    n_wall: np.ndarray | None = None     # the wall, BED_DEPTH_D below the line)


def drum_series(run_dir, top_depth: float = 1.0, progress: bool = True,
                cache=None) -> DrumSeries:
    """Top-layer means of every dump of a finished drum run (module docstring). ``cache``: an
    .npz path (``drum_run``: beside the camera tracks) holding the per-dump means under their
    key (:func:`series_key`: the run, its results.h5 size and mtime, ``top_depth``): read when
    the key matches, else extracted (every dump of results.h5) and written atomically."""
    from harness.measure.top_layer import record_clock
    res = _load(run_dir)
    scene = dict(res.scene or {})
    from harness.dem.store import scene_kind
    if scene_kind(res) == "layer":
        raise InputError("RUN_DIR", str(run_dir), "a drum run (scene kind 'drum')")
    law, t, _ = record_clock(res)
    K = t.size
    disp = np.asarray(res.drum_displacement, float)
    # a closed drum: the top layer of its central half only (the caps' boundary layers left
    # out), in the drum's frame (the caps move with it)
    xw = None
    if scene.get("end_caps"):
        L = float(scene["slab_length"])
        xw = (CAPPED_WINDOW[0] * L, CAPPED_WINDOW[1] * L)
    key = series_key(run_dir, top_depth, xw) if cache is not None else None
    got = read_series_cache(cache, key, K) if cache is not None else None
    how = "read" if got is not None else ("written" if cache is not None else "none")
    if got is None:
        got = top_layer_means(res, K, top_depth, progress, x_window=xw, drum_x=disp,
                              radius=scene.get("radius"))
        if cache is not None:
            write_series_cache(cache, key, got)
    dev = disp - law.displacement(t)
    base_check = float(np.max(np.abs(dev - np.median(dev)))) if K else float("nan")
    return DrumSeries(t, got["ux"], got["us"], got["nt"], got["th"], law, float(got["d"]),
                      base_check, {"run_dir": str(run_dir), "top_depth_d": top_depth,
                                   "n_dumps": int(K), "cache": how,
                                   "x_window_m": None if xw is None else list(xw)},
                      got["ux_bed"], got["n_bed"], got["ux_wall"], got["n_wall"])


def drum_regions(pos, r, d_mean: float, top_depth: float, x_window=None, drum_x: float = 0.0,
                 radius=None):
    """The one rule for where a grain of a drum dump is: (surface, top, bed, wall). ``top``: its
    top within ``top_depth`` d of the fitted surface line, over the line's central chord, inside
    ``x_window`` (drum frame) if given; with the drum's ``radius``: ``bed`` (more than
    BED_DEPTH_D d below the line, more than WALL_GAP_D d clear of the wall) and ``wall`` (the
    rest of that depth); None without it."""
    from harness.tracks.flowstate import fit_surface
    s = fit_surface(pos, r)
    central = (pos[:, 1] >= s.y_lo) & (pos[:, 1] <= s.y_hi)
    top = central & (s.depth(pos) - r <= top_depth * d_mean)
    inx = np.ones(len(pos), bool)
    if x_window is not None:
        xr = pos[:, 0] - drum_x
        inx = (xr >= x_window[0]) & (xr <= x_window[1])
        top &= inx
    bed = wall = None
    if radius:
        deep = inx & (s.depth(pos) > BED_DEPTH_D * d_mean)
        gap = float(radius) - np.hypot(pos[:, 1], pos[:, 2]) - r
        bed, wall = deep & (gap > WALL_GAP_D * d_mean), deep & (gap <= WALL_GAP_D * d_mean)
    return s, top, bed, wall


def top_layer_means(res, K: int, top_depth: float, progress: bool, x_window=None,
                    drum_x=None, radius=None) -> dict:
    """Per dump: mean u_x and downhill speed of the top layer, its grain count and the
    surface's inclination (NaN where no grain is in it); ``d`` the first dump's mean
    diameter. The slow part of :func:`drum_series` (every dump of results.h5).
    ``x_window`` (lo, hi) [m]: only grains with lo <= x - drum_x[k] <= hi (the drum's frame).
    With the drum's ``radius``: also the bed's and the wall layer's mean u_x and counts."""
    from harness.measure.top_layer import dump_range
    ux, us, nt, th, uxb, nb, uxw, nw = (np.full(K, np.nan) for _ in range(8))
    d_mean = float("nan")
    from harness.dem.store import iter_dumps
    # positions, velocities and radii only, the file opened once (Results.dumps)
    it = iter_dumps(res, dump_range(K, progress, "top layer"), ("pos", "vel", "radius"))
    for k, dmp in zip(range(K), it):
        pos, vel, r = dmp["pos"], dmp["vel"], dmp["radius"]
        if k == 0:
            d_mean = 2.0 * float(np.mean(r))
        s, top, bed, wall = drum_regions(pos, r, d_mean, top_depth, x_window,
                                         float(drum_x[k]) if drum_x is not None else 0.0, radius)
        if radius:
            if bed.any():
                uxb[k], nb[k] = vel[bed, 0].mean(), bed.sum()
            if wall.any():
                uxw[k], nw[k] = vel[wall, 0].mean(), wall.sum()
        if not top.any():
            continue
        ux[k] = vel[top, 0].mean()
        us[k] = (vel[top] @ np.asarray(s.downhill)).mean()
        nt[k], th[k] = top.sum(), s.theta
    return {"ux": ux, "us": us, "nt": nt, "th": th, "ux_bed": uxb, "n_bed": nb, "ux_wall": uxw,
            "n_wall": nw, "d": d_mean}


# a closed drum's top layer: its central half along the axis (fractions of L, drum frame)
CAPPED_WINDOW = (0.25, 0.75)
# the bed (solid-body rotation under the flowing layer, ~8 d thick here) and the wall layer
BED_DEPTH_D = 10.0               # grains this many d below the surface line
WALL_GAP_D = 1.0                 # wall layer: within this many d of the wall (centre - R + r)
# the cache of top_layer_means: bump when the extraction changes what it computes
SERIES_CACHE_VERSION = 2
_SERIES = ("ux", "us", "nt", "th", "ux_bed", "n_bed", "ux_wall", "n_wall", "d")


def series_key(run_dir, top_depth: float, x_window=None) -> dict:
    """What a cached series depends on: the run folder, its results.h5 (size and mtime in
    ns: a rerun or a resumed run rewrites it), the extraction's parameter and version."""
    from harness.dem.store import RESULTS
    rd = Path(run_dir).resolve()
    st = (rd / RESULTS).stat()
    key = {"version": SERIES_CACHE_VERSION, "run_dir": str(rd), "results_size": st.st_size,
           "results_mtime_ns": st.st_mtime_ns, "top_depth_d": float(top_depth)}
    if x_window is not None:                          # (periodic runs keep their old keys)
        key["x_window_m"] = [float(x) for x in x_window]
    return key


def read_series_cache(path, key: dict, K: int):
    """The cached means if ``path`` holds them under ``key`` for ``K`` dumps, else None (a
    missing, foreign, stale or unreadable file is a miss, never an error)."""
    import json
    import zipfile
    try:
        with np.load(Path(path), allow_pickle=False) as z:
            if json.loads(str(z["key"])) != key:
                return None
            got = {n: np.asarray(z[n], float) for n in _SERIES}
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    if any(got[n].shape != (K,) for n in _SERIES[:-1]):
        return None
    got["d"] = float(got["d"])
    return got


def write_series_cache(path, key: dict, got: dict) -> Path:
    """The means and their key as one .npz, written atomically (continuum.tools.io): a killed
    write leaves the old file or none, never a partial one that looks complete."""
    import io
    import json
    from continuum.tools.io import atomic_write_bytes
    buf = io.BytesIO()
    np.savez(buf, key=np.array(json.dumps(key, sort_keys=True)),
             **{n: np.asarray(got[n], float) for n in _SERIES})
    return atomic_write_bytes(path, buf.getvalue())


def _load(run_dir):
    from harness.run import Run
    return Run(run_dir).results


# --- record windows ------------------------------------------------------------------------------
def record_windows(n: int, dt: float, windows=(2.096,), f_min: float = 1.0,
                   skip: float = 0.0) -> list[tuple]:
    """(name, i0, i1) sample ranges after the first ``skip`` s (the switch-on, not analysed):
    the whole rest, its first ``w`` s for each ``w`` that is shorter, its two halves, and its
    quarters when a quarter holds two periods of the lowest frequency ``f_min`` (the
    exponent of hw ~ L^-p is read from them)."""
    s0 = int(round(skip / dt)) if skip > 0 else 0
    n -= s0
    out = [("full", s0, s0 + n)]
    for w in windows:
        m = int(round(w / dt))
        if 16 <= m < n:
            out.append((f"first_{w:g}s", s0, s0 + m))
    for k, name in ((2, "half"), (4, "quarter")):
        m = n // k
        if m >= 32 and (k == 2 or m * dt >= 2.0 / f_min):
            out += [(f"{name}_{j + 1}", s0 + j * m, s0 + (j + 1) * m) for j in range(k)]
    return out


def top_layer_window_rows(series: DrumSeries, i0: int, i1: int, n_boot: int, seed: int = 0):
    from harness.measure.top_layer import fit_response
    rows = fit_response(series.t[i0:i1], series.ux_top[i0:i1], series.law, n_boot=n_boot, seed=seed)
    for r in rows:
        r.update(source="top_layer", u_top_top_layer=float(np.nanmean(series.us_top[i0:i1])),
                 n_top_mean=float(np.nanmean(series.n_top[i0:i1])),
                 window_start_s=float(series.t[i0]))
    return rows


# --- the camera route --------------------------------------------------------------------------
def bed_and_wall_rows(series: DrumSeries, i0: int, i1: int, n_boot: int, seed: int = 0) -> dict:
    """The drum's response under its flowing layer, on samples i0:i1: ``bed`` and ``wall``
    (their mean u_x against the drum's law: does the solid-body part follow the drum, or slip?)
    and ``top_vs_bed`` (the top layer against the bed's own fitted motion: the lag the flowing
    layer adds to the bed it rides on). Empty where the series has no bed (an old cache)."""
    from harness.measure.top_layer import BaseLaw, fit_response
    out: dict = {}
    t = series.t[i0:i1]
    for name, u in (("bed", series.ux_bed), ("wall", series.ux_wall)):
        if u is None or not np.isfinite(u[i0:i1]).sum() >= 16:
            continue
        out[name] = [dict(r, source=name) for r in
                     fit_response(t, u[i0:i1], series.law, n_boot=n_boot, seed=seed)]
    if "bed" in out:
        f = np.asarray(series.law.f)
        V = np.array([r["V_grains"] for r in out["bed"]])
        bed_law = BaseLaw(tuple(V / (2 * math.pi * f)), tuple(series.law.f),
                          tuple(r["phi_grains"] for r in out["bed"]))
        out["top_vs_bed"] = [dict(r, source="top_vs_bed") for r in
                             fit_response(t, series.ux_top[i0:i1], bed_law, n_boot=n_boot,
                                          seed=seed)]
    return out


def camera_tracks(run_dir, tracks_path: Path, progress: bool = True):
    """Camera tracks of the whole record (cached in ``tracks_path``; remade if results.h5 is
    newer): a camera at the dump rate, or at 500 fps if the dumps are finer."""
    from harness.dem.store import RESULTS
    from harness.tracks import format as T
    from harness.tracks.camera import Camera
    from harness.tracks.from_dem import periods, dem_to_tracks
    res_file = Path(run_dir) / RESULTS
    if tracks_path.is_file() and tracks_path.stat().st_mtime >= res_file.stat().st_mtime:
        return T.read_tracks(tracks_path)
    res = _load(run_dir)
    dtd = float(np.median(np.diff(res.time)))
    stride = max(int(round(1.0 / (500.0 * dtd))), 1)
    fps = 1.0 / (stride * dtd)
    n = (len(res.time) - 1) // stride + 1
    cam = Camera(fps=fps, duration=n / fps, start=float(res.time[0]), image_width=None,
                 image_height=None).resolve(*periods(res))
    tr = dem_to_tracks(res, cam, run_path=str(run_dir), progress=progress)
    tracks_path.parent.mkdir(parents=True, exist_ok=True)
    T.write_tracks(tracks_path, tr)
    return tr


def slice_tracks(tr, k0: int, k1: int):
    """The frames [k0, k1) of a Tracks as a Tracks of their own (frame 0 = k0, t0 moved)."""
    from harness.tracks import format as T
    f = tr.features[(tr.features["frame"] >= k0) & (tr.features["frame"] < k1)].copy()
    f["frame"] -= k0
    dr = tr.drum[(tr.drum["frame"] >= k0) & (tr.drum["frame"] < k1)].copy()
    dr["frame"] -= k0
    meta = dict(tr.meta)
    meta["t0"] = tr.t0 + k0 / tr.fps
    return T.Tracks(f.reset_index(drop=True), dr.reset_index(drop=True), meta)


def camera_interval_rows(tr, law, n_boot: int, seed: int = 0) -> list[dict]:
    """The camera route's delta_phi per component (``phase.analyse``) with the widest of four
    95 % intervals: bootstrap over tracks, the phase module's noise floor, and the noise floor
    (Student t) and moving-block bootstrap of ``fit_response`` on the camera's own per-frame
    mean u_x (the last three see the noise the grains share; their half-widths are put around
    the camera's estimate)."""
    from harness.measure.top_layer import fit_response
    from harness.measure.phase import analyse, velocities
    res = analyse(tr, n_boot=n_boot, seed=seed, f_hint=list(law.f))
    vs = velocities(tr.features, tr.fps, tr.t0)
    ux, _, n = vs.mean()
    ok = n > 0
    ts = fit_response(vs.t[ok], ux[ok] * tr.mm_per_px * 1e-3, law, n_boot=n_boot, seed=seed)
    rows = []
    for p, s in zip(res, ts):
        d = p.to_json()
        lag = d["phase_lag_rad"]
        # the series fit and analyse may differ a little in the estimate (law phases vs the
        # fitted drum): each interval is carried as its half-widths below and above
        lows = [d["ci_low"], d["ci_noise_low"], lag - (s["phase_lag_rad"] - s["ci_noise_low"]),
                lag - (s["phase_lag_rad"] - s["ci_block_low"])]
        highs = [d["ci_high"], d["ci_noise_high"], lag + (s["ci_noise_high"] - s["phase_lag_rad"]),
                 lag + (s["ci_block_high"] - s["phase_lag_rad"])]
        d.update(source="camera", ci_boot_low=d["ci_low"], ci_boot_high=d["ci_high"],
                 ci_low=float(np.nanmin(lows)), ci_high=float(np.nanmax(highs)),
                 ci_series_noise_half=float(s["ci_noise_high"] - s["phase_lag_rad"]),
                 ci_block_half=float(0.5 * (s["ci_block_high"] - s["ci_block_low"])),
                 u_top_camera=d.pop("u_top"), series_phase_lag_rad=s["phase_lag_rad"])
        d.pop("noise_probe_f", None)
        d.pop("noise_probe_m_s", None)
        rows.append(d)
    return rows


# --- one run ---------------------------------------------------------------------------------------
def drum_run(run_dir, out_dir: Path, *, material=None, windows=(2.096,), n_boot: int = 400,
             top_depth: float = 1.0, tracks_dir=None, progress: bool = True,
             skip: float = 0.2) -> dict:
    """Everything of one run: rows per (source, component) on the whole record, the window
    study, the flow state, the continuum at its forcing, fitted mu, the cost."""
    from continuum.params import t_eta_from_u_top
    from harness.report.compare import fit_mu
    from harness.report.layer_compare import continuum_at_forcing
    from harness.tracks.flowstate import u_top_from_tracks
    run_dir = Path(run_dir)
    name = run_dir.name
    td = Path(tracks_dir) if tracks_dir is not None else Path(out_dir) / "tracks"
    series = drum_series(run_dir, top_depth=top_depth, progress=progress,
                         cache=td / f"{name}.top_layer.npz")
    tr = camera_tracks(run_dir, td / f"{name}.h5", progress=progress)
    flow = tr.meta.get("flow", {}) or {}
    theta, h, d = float(flow["theta"]), flow.get("h"), flow.get("d") or series.d
    # the one u_top of harness/tracks/FLOWSTATE.md (the camera route in the chord window), as
    # phase.analyse and compare take it
    u_top = u_top_from_tracks(tr.features, tr.fps, tr.meta)
    law = series.law
    from harness.run import Run
    run = Run(run_dir)
    cost = run.cost
    scene = run.spec.get("scene", {})
    omega = float(scene.get("omega", float("nan")))
    try:
        # BDF4 time stepping: 3 s for the six-component 12 s law; harmonic balance over that
        # common period (the layer's default) took > 15 min (the two agree to 1e-5 rad)
        cont = continuum_at_forcing(run_dir, law, u_top, theta, h, d, material=material,
                                    solver="response")
    except InputError as exc:      # theta outside the material's steady range, say
        cont = continuum_at_forcing(run_dir, law, u_top, theta, h, d, material=None)
        cont["finite_amplitude"] = f"not computed: {exc}"
    t_eta = float(t_eta_from_u_top(u_top, math.tan(theta), theta))
    # the window study: both sources on every window
    dt_s = float(np.median(np.diff(series.t)))
    study = []
    for wname, i0, i1 in record_windows(series.t.size, dt_s, windows, f_min=min(law.f),
                                        skip=skip):
        L = (i1 - i0) * dt_s
        top = top_layer_window_rows(series, i0, i1, n_boot)
        k0, k1 = int(round(i0 * dt_s * tr.fps)), int(round(i1 * dt_s * tr.fps))
        cam = camera_interval_rows(slice_tracks(tr, k0, k1), law, n_boot)
        for src in (top, cam):
            for k, r in enumerate(src):
                study.append({"run": name, "source": r["source"], "window": wname, "record_s": L,
                              "k": k, "f": float(law.f[k]), "phase_lag_rad": r["phase_lag_rad"],
                              "ci_low": r["ci_low"], "ci_high": r["ci_high"],
                              "ci_half_rad": Interval.of(r).half,
                              "cpu_min": _cpu_min(cost, L), "rows": r if wname == "full" else None})
    rows = []
    for s in study:
        r = s.pop("rows")
        if r is None:
            continue
        k = s["k"]                   # the component's index in the run's forcing table
        x = {"run": name, "source": s["source"], "k": k, "f": s["f"], "tau": t_eta * s["f"], "d": d,
             "omega": omega, "phase_lag_rad": s["phase_lag_rad"], "ci_low": s["ci_low"],
             "ci_high": s["ci_high"], "phase_lag_continuum_rad": cont["phase_lag_rad"][k],
             "cpu_min": cost["cpu_s"] / 60.0, "contract": s["source"] == CONTRACT_SOURCE,
             "omega_hz": omega / (2 * math.pi), "a": float(law.V[k] / u_top),
             "phase_lag_linear_rad": cont["linear_phase_lag_rad"][k],
             "amplitude_ratio_continuum": cont["amplitude_ratio"][k],
             "amplitude_ratio_linear": cont["linear_amplitude_ratio"][k]}
        x.update({kk: v for kk, v in r.items() if kk not in x and not isinstance(v, (list, dict))})
        rows.append(x)
    main = [x for x in rows if x["source"] == CONTRACT_SOURCE]
    _, f0, f1 = record_windows(series.t.size, dt_s, (), f_min=min(law.f), skip=skip)[0]
    under = bed_and_wall_rows(series, f0, f1, n_boot)
    for x in main:
        k = x["k"]
        for src, key in (("bed", "bed"), ("wall", "wall"), ("top_vs_bed", "top_vs_bed")):
            if under.get(src):
                r = under[src][k]
                x[f"phase_lag_{key}_rad"] = r["phase_lag_rad"]
                x[f"ci_low_{key}"], x[f"ci_high_{key}"] = r["ci_low"], r["ci_high"]
                x[f"amplitude_ratio_{key}"] = r["amplitude_ratio"]
    err = np.array([max((x["ci_high"] - x["ci_low"]) / (2 * 1.96), 1e-6) for x in main])
    fit = fit_mu([x["f"] for x in main], [x["phase_lag_rad"] for x in main], err, u_top, theta)
    for x in rows:
        x["tau_fit"] = (t_eta * math.tan(theta) / fit["mu"] * x["f"]
                        if math.isfinite(fit.get("mu", float("nan"))) else None)
        x["mu_fit"] = fit.get("mu")
    return {"run": name, "run_dir": str(run_dir), "theta_deg": math.degrees(theta),
            "tan_theta": math.tan(theta), "theta_sd_deg": math.degrees(float(flow.get("theta_sd", 0) or 0)),
            "h": h, "h_method": flow.get("h_method"), "d": d, "u_top": u_top,
            "u_top_dem": flow.get("u_top_dem"), "u_top_top_layer": main[0]["u_top_top_layer"] if main else None,
            "t_eta": t_eta, "omega": omega, "omega_hz": omega / (2 * math.pi),
            "slab_length": float(scene.get("length", float("nan"))),
            "seed": run.seed,
            "end_caps": bool(scene.get("end_caps", False)),
            "n_components": len(law.f), "forcing": [list(x) for x in zip(law.A, law.f, law.phi)],
            "V_drum": law.V.tolist(), "record_s": series.t.size * dt_s,
            "n_top_mean": float(np.nanmean(series.n_top)), "n_tracks": int(tr.n_tracks),
            "base_check_m": series.base_check, "top_depth_d": top_depth,
            "mu_fit": fit, "cost": cost, "continuum": cont, "rows": rows, "windows": study,
            "under_the_layer": under}


def _cpu_min(cost: dict, L: float) -> float:
    """CPU minutes of a run whose record is L s: its preparation + L at its record rate."""
    rate = cost["cpu_s_per_step"] / cost["dt"] if cost.get("dt") else float("nan")
    return (cost["prep_cpu_s"] + L * rate) / 60.0


# --- cost against CI ----------------------------------------------------------------------------------
def _log_groups(study: list[dict]):
    """(log L, log hw) per distinct window length of one group (equal lengths averaged)."""
    by_L: dict = {}
    for s in study:
        if s["ci_half_rad"] > 0:
            by_L.setdefault(round(s["record_s"], 6), []).append(s["ci_half_rad"])
    L = np.array(sorted(by_L))
    return np.log(L), np.log([np.mean(by_L[x]) for x in L])


def scaling_exponent(groups) -> float:
    """p of hw ~ L^-p, one slope by least squares in log-log over the windows of every group
    (each group, e.g. one (run, source, f), keeps its own intercept); NaN with fewer than two
    window lengths in all."""
    xs, ys = [], []
    for g in groups:
        x, y = _log_groups(g)
        if x.size >= 2:
            xs.append(x - x.mean())
            ys.append(y - y.mean())
    if not xs:
        return float("nan")
    x, y = np.concatenate(xs), np.concatenate(ys)
    return float(-(x @ y) / (x @ x)) if x @ x > 0 else float("nan")


def _record_for(full: dict, target: float, p: float):
    """Record length [s] at which the full window's half-width falls to ``target`` if
    hw ~ L^-p (None if p is not positive or the length beyond 10^7 s)."""
    if not (math.isfinite(p) and p > 0):
        return None
    lg = math.log(full["record_s"]) + math.log(full["ci_half_rad"] / target) / p
    return math.exp(lg) if lg < math.log(1e7) else None


def cost_vs_ci(results: list[dict], target: float = TARGET_HALF_RAD) -> dict:
    """The table (one row per run, source, window, component) and the projection to
    ``target`` per (run, source, component) with the measured exponent of that source (one
    log-log slope over every run and component; each group's own p is reported beside it)."""
    table = []
    groups: dict = {}
    for r in results:
        for s in r["windows"]:
            k = r["forcing"].index(next(c for c in r["forcing"] if c[1] == s["f"]))
            row = dict(s, tau=r["t_eta"] * s["f"], a=r["V_drum"][k] / r["u_top"],
                       V_drum=r["V_drum"][k], n_components=r["n_components"],
                       slab_length=r["slab_length"], d=r["d"], omega=r["omega"])
            table.append(row)
            groups.setdefault((r["run"], s["source"], s["f"]), []).append(row)
    p_own = {k: scaling_exponent([v]) for k, v in groups.items()}
    p_src = {src: scaling_exponent([v for k, v in groups.items() if k[1] == src])
             for src in sorted({k[1] for k in groups})}
    proj = []
    for (run, src, f), rows in groups.items():
        r = next(x for x in results if x["run"] == run)
        full = next(x for x in rows if x["window"] == "full")
        p = p_src[src]
        L_need = _record_for(full, target, p)
        L_ref = _record_for(full, target, 0.5)
        proj.append({"run": run, "source": src, "f": f, "tau": full["tau"],
                     "record_s": full["record_s"], "ci_half_rad": full["ci_half_rad"],
                     "cpu_min": full["cpu_min"], "exponent_own": p_own[(run, src, f)],
                     "exponent_used": p if L_need is not None else None,
                     "record_s_for_target": L_need,
                     "cpu_min_for_target": None if L_need is None else _cpu_min(r["cost"], L_need),
                     # a reference, not a measurement: white noise (p = 1/2)
                     "record_s_for_target_if_p_half": L_ref,
                     "cpu_min_for_target_if_p_half": None if L_ref is None else _cpu_min(r["cost"], L_ref),
                     "target_rad": target})
    curves = []
    for r in results:
        for src in p_src:
            xs = [x for x in proj if x["run"] == r["run"] and x["source"] == src]
            if not xs:
                continue
            need = [x["cpu_min_for_target"] for x in xs]
            ref = [x["cpu_min_for_target_if_p_half"] for x in xs]
            curves.append({"run": r["run"], "source": src,
                           "ci_half_max_rad": max(x["ci_half_rad"] for x in xs),
                           "cpu_min": xs[0]["cpu_min"],
                           "cpu_min_for_target_curve": max(need) if all(v is not None for v in need) else None,
                           "cpu_min_for_target_curve_if_p_half":
                               max(ref) if all(v is not None for v in ref) else None})
    return {"table": table, "projection": proj, "curves": curves, "exponent_by_source": p_src,
            "target_rad": target}


# --- the campaign --------------------------------------------------------------------------------
def read_calibration(path) -> dict | None:
    """The calibration TOML that ``drumrheo calibrate`` writes: its [calibration] parameters
    and its [[runs]]."""
    if path is None:
        return None
    try:
        cal = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise InputError("--calibration", str(path), "a calibration TOML of drumrheo calibrate",
                         str(exc)) from None
    if "calibration" not in cal:
        raise InputError("--calibration", str(path), "a TOML with a [calibration] table")
    return {"file": str(path), "parameters": cal["calibration"], "runs": cal.get("runs", [])}


def drum_campaign(run_dirs, out_dir, material=None, calibration=None, windows=(2.096,),
                  n_boot: int = 400, top_depth: float = 1.0, tracks_dir=None,
                  progress: bool = True, skip: float = 0.2) -> dict:
    """The campaign's summary of finished drum runs (the first is the main run) in
    ``out_dir``: summary.json, summary.md, fig2_dphi_vs_f.png, fig3_collapse.png,
    mu_vs_tan_theta.png, cost_vs_ci.png. ``material``: a material file (the finite-amplitude
    continuum at each run's forcing); ``calibration``: the calibration TOML; ``skip``: seconds
    of each record not analysed (the switch-on; the drum-dphi specs record 0.2 s + whole
    periods of their design)."""
    from harness.campaign.drum_figures import figures, markdown
    if not run_dirs:
        raise InputError("RUN_DIR", "none", "at least one finished drum run")
    for rd in run_dirs:
        if not (Path(rd) / "results.h5").is_file():
            raise InputError("RUN_DIR", str(rd), "a finished run folder with results.h5")
    cal = read_calibration(calibration)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for i, rd in enumerate(run_dirs):
        if progress:
            print(f"[drum-campaign] run {i + 1}/{len(run_dirs)}: {rd}", file=sys.stderr, flush=True)
        results.append(drum_run(rd, out, material=material, windows=windows, n_boot=n_boot,
                                top_depth=top_depth, tracks_dir=tracks_dir, progress=progress,
                                skip=skip))
    cvc = cost_vs_ci(results)
    paths = figures(results, cvc, out)
    rows = [{k: x[k] for k in ROW_KEYS} | {kk: v for kk, v in x.items() if kk not in ROW_KEYS}
            for r in results for x in sorted(r["rows"], key=lambda x: x["source"] != CONTRACT_SOURCE)]
    m = results[0]
    summary = {"theta_deg": m["theta_deg"], "u_top": m["u_top"], "h": m["h"], "d": m["d"],
               "calibration": cal, "rows": rows, "contract_source": CONTRACT_SOURCE,
               "material": None if material is None else str(material),
               "mu_fit": [{"run": r["run"], "mu": r["mu_fit"].get("mu"),
                           "se_mu": r["mu_fit"].get("se_mu"), "tan_theta": r["tan_theta"],
                           "paper_mu": list(PAPER_MU), "method": r["mu_fit"].get("method")}
                          for r in results],
               "cost_vs_ci": cvc, "figures": paths,
               "runs": [{k: v for k, v in r.items() if k not in ("rows", "windows")}
                        for r in results]}
    write_json(out / "summary.json", summary)
    atomic_write_text(out / "summary.md", markdown(summary))
    from continuum.tools.io import refresh_block
    refresh_block(out / "README.md", BLOCK_START, BLOCK_END, lambda: readme_block(summary))
    return summary


BLOCK_START = "<!-- generated by drumrheo drum-campaign from summary.json: do not edit -->"
BLOCK_END = "<!-- end of generated block -->"


def readme_block(summary: dict) -> str:
    """The campaign README's results from its summary.json: each run's flow state, cost and
    fitted mu, and its top-layer rows (the contract's estimator) against the continuum."""
    from continuum.tools.figures import short_label
    lines = [BLOCK_START, "",
             "| run | d | Ω | θ | h | u_top | t_η | record | CPU-min | 95 % half-widths | "
             "fitted μ (± 1 s.e.) | tan θ |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    src = summary.get("contract_source", CONTRACT_SOURCE)
    for r in summary["runs"]:
        rows = [x for x in summary["rows"] if x["run"] == r["run"] and x["source"] == src]
        hw = [Interval.of(x).half for x in rows]
        mu = r.get("mu_fit") or {}
        mu_s = (f"{mu['mu']:.3f} ± {mu['se_mu']:.3f}" if mu.get("mu") is not None
                and mu.get("se_mu") is not None else "–")
        hw_s = f"{min(hw):.3f}–{max(hw):.3f}" if hw else "–"
        lines.append(f"| {short_label(r['run'])} | {1e3 * r['d']:.0f} mm | {r['omega_hz']:.2f} Hz | "
                     f"{r['theta_deg']:.2f}° | {1e3 * r['h']:.1f} mm | {r['u_top']:.3f} m/s | "
                     f"{r['t_eta']:.3f} s | {r['record_s']:.1f} s | "
                     f"{r['cost']['cpu_s'] / 60.0:.1f} | {hw_s} | {mu_s} | "
                     f"{r['tan_theta']:.3f} |")
    mus = [r["mu_fit"]["mu"] for r in summary["runs"] if (r.get("mu_fit") or {}).get("mu")]
    tans = [r["tan_theta"] for r in summary["runs"]]
    span = lambda v: (f"{min(v):.2f}" if f"{min(v):.2f}" == f"{max(v):.2f}"    # noqa: E731
                      else f"{min(v):.2f}–{max(v):.2f}")
    lines += ["", f"Engine CPU in all: {sum(r['cost']['cpu_s'] for r in summary['runs']) / 60:.1f} "
              f"min for {len(summary['runs'])} run(s); fitted μ {span(mus)} against tan θ "
              f"{span(tans)}." if mus else ""]
    lines += ["", f"Top layer ({src}) against the continuum (`phase_lag_continuum_rad`), per run "
              "and frequency; the excess carries the DEM's interval (the continuum's own band is "
              "not in it):", "",
              "| run | f [Hz] | τ | δφ_DEM [95 %] | δφ_continuum | excess | outside its interval |",
              "|---|---|---|---|---|---|---|"]
    for r in summary["runs"]:
        for x in sorted((x for x in summary["rows"] if x["run"] == r["run"] and x["source"] == src),
                        key=lambda x: x["f"]):
            iv = Interval.of(x)
            c = x.get("phase_lag_continuum_rad")
            if c is None:
                exc, out = "–", "–"
            else:
                e = iv.shifted(c)
                exc = f"{e.value:+.3f} ± {e.half:.3f}"
                out = "yes" if not e.contains(0.0) else "no"
            lines.append(f"| {short_label(r['run'])} | {x['f']:.4g} | {x['tau']:.3f} | "
                         f"{iv.value:.3f} [{iv.low:.3f}, {iv.high:.3f}] | "
                         f"{'–' if c is None else f'{c:.3f}'} | {exc} | {out} |")
    lines += ["", BLOCK_END]
    return "\n".join(lines)
