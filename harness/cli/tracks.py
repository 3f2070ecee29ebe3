"""CLI: ``drumrheo tracks`` (DEM -> tracks) and ``drumrheo phase`` (phase lags of a tracks file).
Parsing and printing only: the work is in harness.tracks.from_dem and harness.measure.phase."""
from __future__ import annotations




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
    p.add_argument("--size-class", choices=("all", "small", "large"), default="all",
                   help="a mixture's tracks: one size class only (split at the widest gap "
                        "of the tracks' sizes; harness/tracks/sizes.py)")
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="write a figure: drum and grain u_x with their fits")
    p.set_defaults(func=cmd_phase)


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


def camera_from_args(args):
    """The camera the options describe; image sizes left unset are filled by Camera.resolve."""
    from harness.tracks.camera import Camera
    return Camera(view=args.view, fps=args.fps, duration=args.duration,
                  mm_per_px=args.mm_per_px, image_width=args.width, image_height=args.height,
                  min_visible=args.min_visible, oversample=args.oversample, start=args.start)


def cmd_tracks(args) -> int:
    from harness.tracks import format as T
    from harness.tracks.from_dem import run_to_tracks
    tr = run_to_tracks(args.run_dir, camera_from_args(args), out=args.out, progress=True)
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


def cmd_phase(args) -> int:
    from harness.tracks import format as T
    from harness.measure.phase import phase_table, plot_phase
    from harness.tracks.sizes import select_size_class
    tr = select_size_class(T.read_tracks(args.tracks), args.size_class)
    rows = phase_table(tr, n_boot=args.n_boot, ci=args.ci, seed=args.seed, n_freq=args.n_freq,
                       f_hint=args.freq, theta_deg=args.theta, mu=args.mu)
    for r in rows:
        r["size_class"] = args.size_class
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
