"""CLI: ``drumrheo track VIDEO --out tracks.h5`` and ``drumrheo bench tracker``."""
from __future__ import annotations



def register(subparsers, bench_subparsers):
    p = subparsers.add_parser(
        "track", help="detect, link and write surface-grain tracks from a video",
        description="Crocker-Grier detection (harness.video.detect), the drum's tape stripes "
                    "(harness.video.stripe) and trackpy linking with a drift predictor "
                    "(harness.video.link) on a Photron MRAW/CIHX, AVI/MP4, multipage TIFF or a "
                    "folder of images; writes a tracks file (harness/tracks/TRACKS.md).")
    p.add_argument("video", help=".cihx/.cih/.mraw, .avi/.mp4, .tif/.tiff or a folder of images")
    p.add_argument("--out", required=True, help="output tracks .h5")
    p.add_argument("--diameter", type=int, default=11, help="odd feature diameter [px] (11)")
    p.add_argument("--minmass", type=float, default=None, help="minimum integrated brightness")
    p.add_argument("--separation", type=float, default=None, help="min separation [px] (d+1)")
    p.add_argument("--percentile", type=float, default=64.0)
    p.add_argument("--invert", action="store_true", help="dark features on a bright background")
    p.add_argument("--search-range", type=float, default=None,
                   help="linking search range [px] (default diameter/2)")
    p.add_argument("--memory", type=int, default=3, help="frames a grain may vanish (3)")
    p.add_argument("--drift", default="0,0", help="initial drift dx,dy [px/frame] (0,0)")
    p.add_argument("--no-link", action="store_true", help="write unlinked features (particle -1)")
    p.add_argument("--stitch-gap", type=int, default=0,
                   help="join track fragments across gaps of up to N frames after linking "
                        "(0: off)")
    p.add_argument("--reader", default="opencv", choices=("opencv", "pyav"),
                   help="movie decoder for AVI/MP4/... (opencv)")
    p.add_argument("--fps", type=float, default=None, help="frame rate (overrides the file's)")
    p.add_argument("--mm-per-px", type=float, default=None, help="image scale [mm/px]")
    p.add_argument("--stripe-roi", default=None,
                   help="rows r0:r1,cols c0:c1 of the drum's striped band, e.g. 0:32,:")
    p.add_argument("--frames", default=None, help="frame range a:b (default all)")
    p.add_argument("--json", action="store_true", help="one JSON summary line on stdout")
    p.set_defaults(func=cmd_track)

    b = bench_subparsers.add_parser(
        "tracker", help="drumrheo's detector vs trackpy.locate on a rendered movie with truth")
    b.add_argument("--frames", type=int, default=1048, help="movie length (1048)")
    b.add_argument("--repeats", type=int, default=5, help="timing repeats (5)")
    b.add_argument("--timing-frames", type=int, default=60,
                   help="frames per timing repeat (60)")
    b.add_argument("--optics", default="gaussian,bright_core",
                   help="rendered optics, comma-separated; the first is the top-level JSON, "
                        "the others go under 'optics' (gaussian,bright_core)")
    b.add_argument("--bright-frames", type=int, default=400,
                   help="frames of the movies after the first (400)")
    b.add_argument("--out-dir", default="runs/bench/tracker")
    b.add_argument("--seed", type=int, default=1)
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bench)


def cmd_track(args):
    from continuum.tools.errors import InputError
    from harness.video.pipeline import track_video
    try:
        drift = tuple(float(v) for v in args.drift.split(","))
        if len(drift) != 2:
            raise ValueError
    except ValueError:
        raise InputError("drift", args.drift, "dx,dy in px/frame") from None
    _, summary = track_video(
        args.video, args.out, diameter=args.diameter, minmass=args.minmass,
        separation=args.separation, percentile=args.percentile, invert=args.invert,
        search_range=args.search_range, memory=args.memory, drift=drift,
        link=not args.no_link, fps=args.fps, mm_per_px=args.mm_per_px,
        stripe_roi=args.stripe_roi, frames=args.frames, reader=args.reader,
        stitch_gap=args.stitch_gap)
    if args.json:
        from harness.cli import emit_json
        emit_json(summary)
    else:
        print(f"{summary['n_features']} features in {summary['n_frames']} frames "
              f"({summary['features_per_frame']:.1f}/frame), {summary['n_tracks']} tracks, "
              f"{summary['drum_frames']} drum positions -> {args.out}")
    return 0


def cmd_bench(args):
    from continuum.tools.errors import InputError
    from harness.bench.tracker import run, tables, OPTICS_KEYS, OPTICS
    optics = tuple(o.strip() for o in args.optics.split(",") if o.strip())
    for o in optics or ("",):
        if o not in OPTICS:
            raise InputError("optics", o, "comma-separated names from " + ", ".join(OPTICS))
    out, extra, _ = run(n_frames=args.frames, repeats=args.repeats,
                        timing_frames=args.timing_frames, out_dir=args.out_dir,
                        seed=args.seed, progress=True, optics=optics,
                        bright_frames=args.bright_frames)
    if args.json:
        from harness.cli import emit_json
        emit_json(dict({k: out[k] for k in OPTICS_KEYS},
                       optics={n: {k: o[k] for k in OPTICS_KEYS}
                               for n, o in out["optics"].items()}))
    else:
        print(tables(out, extra))
        print(f"report: {args.out_dir}/report.md, report.json, tracker.png")
    return 0
