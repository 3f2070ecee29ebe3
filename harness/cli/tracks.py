"""CLI: ``drumrheo tracks`` (DEM -> tracks), ``drumrheo phase`` (phase lags of a tracks file),
``drumrheo compare`` (DEM against the continuum) and ``drumrheo demo`` (the whole chain)."""
from __future__ import annotations

import math
from pathlib import Path

from continuum.io import save_png

PHASE_KEYS = ("f", "phi_drum", "phi_grains", "phase_lag_rad", "ci_low", "ci_high", "u_top",
              "n_tracks")


def register(subparsers, bench_subparsers) -> None:
    p = subparsers.add_parser(
        "tracks", help="DEM run -> surface tracks seen by a virtual camera (tracks HDF5)")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--out", required=True, help="tracks file to write (.h5)")
    add_camera_options(p)
    p.add_argument("--csv", metavar="DIR", help="also export features.csv/drum.csv/meta.json")
    p.add_argument("--json", action="store_true", help="one JSON summary line on stdout")
    p.set_defaults(func=cmd_tracks)

    p = subparsers.add_parser("phase", help="phase lag of the surface grains behind the drum")
    p.add_argument("tracks", metavar="TRACKS.h5")
    p.add_argument("--json", action="store_true", help="one JSON object per frequency")
    p.add_argument("--n-boot", type=int, default=300, help="bootstrap resamples (default 300)")
    p.add_argument("--ci", type=float, default=0.95, help="interval level (default 0.95)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-freq", type=int, default=None,
                   help="number of drum frequencies (default: from the source, else auto)")
    p.add_argument("--freq", type=float, nargs="+", default=None,
                   help="start frequencies [Hz] for the drum fit (instead of FFT peaks)")
    p.add_argument("--theta", type=float, default=None,
                   help="surface inclination [deg] (video; DEM tracks carry their own)")
    p.add_argument("--mu", type=float, default=None,
                   help="effective friction for t_eta and tau (default: tan theta)")
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="write a figure: drum and grain u_x with their fits")
    p.set_defaults(func=cmd_phase)

    import importlib.util
    if importlib.util.find_spec("harness.analysis.compare") is not None:
        from harness.analysis import compare
        compare.register(subparsers, bench_subparsers)


def add_camera_options(p) -> None:
    from harness.tracks.camera import Camera
    c = Camera()
    g = p.add_argument_group("camera")
    g.add_argument("--view", choices=("vertical", "normal"), default=c.view,
                   help="look vertically down (the paper) or along the surface normal")
    g.add_argument("--fps", type=float, default=c.fps)
    g.add_argument("--duration", type=float, default=c.duration, help="record length [s]")
    g.add_argument("--mm-per-px", type=float, default=c.mm_per_px)
    g.add_argument("--width", type=int, default=None,
                   help="image width [px] along the drum axis (default: 512, or 90%% of a "
                        "periodic slab)")
    g.add_argument("--height", type=int, default=None,
                   help="image height [px] downhill (default: 512, or 90%% of a periodic layer)")
    g.add_argument("--min-visible", type=float, default=c.min_visible,
                   help="visible-fraction threshold (z-buffer)")
    g.add_argument("--oversample", type=int, default=c.oversample)
    g.add_argument("--start", type=float, default=None,
                   help="sim time of frame 0 [s] (default: the last DURATION of the run)")


def camera_from_args(args, period_x=None, period_y=None):
    from harness.tracks.camera import Camera

    def size(given, period):
        if given is not None:
            return given
        if period:
            return min(512, int(0.9 * period / (args.mm_per_px * 1e-3)))
        return 512
    return Camera(view=args.view, fps=args.fps, duration=args.duration,
                  mm_per_px=args.mm_per_px, image_width=size(args.width, period_x),
                  image_height=size(args.height, period_y),
                  min_visible=args.min_visible, oversample=args.oversample,
                  start=args.start).validate()


def cmd_tracks(args) -> int:
    from continuum.errors import InputError
    from harness.tracks import from_dem as dem_tracks
    from harness.tracks import format as T
    from harness.dem.store import load_results
    try:
        res = load_results(args.run_dir)
    except FileNotFoundError as exc:
        raise InputError("RUN_DIR", args.run_dir, "a finished run folder with results.h5",
                         str(exc)) from None
    cam = camera_from_args(args, *dem_tracks.periods(res))
    tr = dem_tracks.dem_to_tracks(res, cam, run_path=str(args.run_dir), progress=True)
    T.write_tracks(args.out, tr)
    if args.csv:
        T.export_csv(tr, args.csv)
    flow = tr.meta.get("flow", {})
    summary = {"out": str(args.out), "n_frames": int(len(tr.drum)),
               "n_features": int(len(tr.features)), "n_tracks": tr.n_tracks, "fps": tr.fps,
               "t0": tr.t0, "image_width": tr.meta["image_width"],
               "image_height": tr.meta["image_height"], "theta_deg": flow.get("theta_deg"),
               "h": flow.get("h"), "u_top_dem": flow.get("u_top_dem"), "d": flow.get("d"),
               "note": tr.meta["source"].get("record_note", "")}
    if args.json:
        from harness.cli import emit_json
        emit_json(summary)
    else:
        print(f"wrote {args.out}: {summary['n_frames']} frames, {summary['n_features']} "
              f"features, {summary['n_tracks']} grains seen")
        if flow:
            print(f"  surface theta = {flow['theta_deg']:.2f} deg, flowing layer h = "
                  f"{flow['h'] * 1e3:.2f} mm ({flow['h_method']}), u_top(DEM) = "
                  f"{flow['u_top_dem']:.4f} m/s, d = {flow['d'] * 1e3:.2f} mm")
        if summary["note"]:
            print("  note:", summary["note"])
    return 0


def phase_rows(tr, args_like) -> list[dict]:
    """Phase results of a Tracks as JSON-ready dicts (contract keys first), with the flow state."""
    from continuum.errors import check_range
    from harness.tracks import flowstate
    from harness.analysis import phase
    res = phase.analyse(tr, n_boot=args_like.n_boot, ci=args_like.ci, seed=args_like.seed,
                        n_freq=args_like.n_freq, f_hint=args_like.freq, progress=False)
    flow = tr.meta.get("flow", {}) or {}
    theta = None
    if getattr(args_like, "theta", None) is not None:
        theta = math.radians(check_range("theta", args_like.theta, 0, 90, unit="deg"))
    elif "theta" in flow:
        theta = float(flow["theta"])
    mu = getattr(args_like, "mu", None)
    rows = []
    for r in res:
        d = r.to_json()
        row = {k: d.pop(k) for k in PHASE_KEYS}
        row.update(d)
        row["theta_deg"] = math.degrees(theta) if theta is not None else None
        row["h"] = flow.get("h")
        row["d"] = flow.get("d")
        if theta is not None:
            m = mu if mu is not None else math.tan(theta)
            row["mu"] = m
            row["mu_source"] = "input" if mu is not None else "tan(theta)"
            row["t_eta"] = flowstate.t_eta(r.u_top, m, theta)
            row["tau"] = float(flowstate.tau(r.u_top, r.f, m, theta))
        rows.append(row)
    return rows


def cmd_phase(args) -> int:
    from harness.tracks import format as T
    tr = T.read_tracks(args.tracks)
    rows = phase_rows(tr, args)
    if args.plot:
        plot_phase(tr, rows, args.plot)
    if args.json:
        from harness.cli import emit_json
        for row in rows:
            emit_json(row)
        return 0
    print(f"{args.tracks}: {len(tr.drum)} frames at {tr.fps:g} fps, "
          f"{rows[0]['n_tracks'] if rows else 0} tracks, u_top = "
          f"{rows[0]['u_top'] if rows else float('nan'):.4f} m/s")
    hdr = (f"{'f [Hz]':>9} {'phi_D':>8} {'phi_P':>8} {'dphi [rad]':>11} "
           f"{'CI':>20} {'A_D [px]':>9} {'A_P/A_D':>8} {'tau':>7}")
    print(hdr)
    for r in rows:
        tau = r.get("tau")
        print(f"{r['f']:9.4f} {r['phi_drum']:8.4f} {r['phi_grains']:8.4f} "
              f"{r['phase_lag_rad']:11.4f} [{r['ci_low']:8.4f}, {r['ci_high']:8.4f}] "
              f"{r['A_drum_px']:9.3f} {r['amplitude_ratio']:8.4f} "
              f"{tau if tau is not None else float('nan'):7.4f}")
    if args.plot:
        print(f"figure: {args.plot}")
    return 0


def plot_phase(tr, rows, png) -> Path:
    """Drum displacement and ensemble-mean grain u_x, each with its fitted sinusoids."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from harness.analysis import phase
    t = tr.frame_time(tr.drum["frame"].to_numpy())
    xd = tr.drum["x_drum"].to_numpy()
    vs = phase.velocities(tr.features, tr.fps, tr.t0)
    ux, _, n = vs.mean()
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax[0].plot(t, xd - xd.mean(), ".", ms=2, color="C0", label="drum (px)")
    ax[1].plot(vs.t, ux, ".", ms=2, color="C3", label="grains: mean u_x (px/s)")
    fitd = np.zeros_like(t)
    fitg = np.zeros_like(vs.t)
    for r in rows:
        w = 2 * np.pi * r["f"]
        fitd += r["A_drum_px"] * np.cos(w * t + r["phi_drum"])
        fitg += -r["A_grains_px"] * w * np.sinc(r["f"] / tr.fps) * np.sin(w * vs.t + r["phi_grains"])
    ax[0].plot(t, fitd, "-", color="k", lw=1, label="fit")
    u0 = rows[0].get("u0_grains_px_s", float(np.nanmean(ux))) if rows else 0.0
    ax[1].plot(vs.t, fitg + u0, "-", color="k", lw=1, label="fit")
    ax[0].set_ylabel("x_D - mean [px]")
    ax[1].set_ylabel("u_x [px/s]")
    ax[1].set_xlabel("t [s]")
    lag = ", ".join(f"{r['f']:.2f} Hz: {r['phase_lag_rad']:.3f} rad" for r in rows)
    ax[0].set_title(f"phase lag {lag}")
    for a in ax:
        a.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return save_png(fig, png)
