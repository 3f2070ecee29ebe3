"""CLI: ``drumrheo track VIDEO --out tracks.h5`` and ``drumrheo bench tracker``."""
from __future__ import annotations

import sys


def register(subparsers, bench_subparsers):
    p = subparsers.add_parser(
        "track", help="detect, link and write surface-grain tracks from a video",
        description="Crocker-Grier detection (harness.video.detect), the drum's tape stripes "
                    "(harness.video.stripe) and trackpy linking with a drift predictor "
                    "(harness.video.link) on a Photron MRAW/CIHX, AVI/MP4, multipage TIFF or a "
                    "folder of images; writes a Contract-B tracks file.")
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
    b.add_argument("--repeats", type=int, default=3, help="timing repeats (3)")
    b.add_argument("--timing-frames", type=int, default=60,
                   help="frames per timing repeat (60)")
    b.add_argument("--out-dir", default="runs/bench/tracker")
    b.add_argument("--seed", type=int, default=1)
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bench)


def _range(text, n):
    from continuum.errors import InputError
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


def cmd_track(args):
    import numpy as np
    import pandas as pd
    from tqdm import tqdm
    from continuum.errors import InputError, check_range
    from harness.video.readers import open_video
    from harness.video.detect import Locator, COLUMNS
    from harness.video.stripe import parse_roi, StripeTracker
    from harness.tracks.format import Tracks, make_meta, write_tracks
    if args.fps is not None:
        check_range("fps", args.fps, 0, None, unit="frames/s")
    if args.mm_per_px is not None:
        check_range("mm_per_px", args.mm_per_px, 0, None, unit="mm/px")
    try:
        drift = tuple(float(v) for v in args.drift.split(","))
        assert len(drift) == 2
    except Exception:
        raise InputError("drift", args.drift, "dx,dy in px/frame") from None
    roi = parse_roi(args.stripe_roi) if args.stripe_roi else None
    loc = Locator(args.diameter, minmass=args.minmass, separation=args.separation,
                  percentile=args.percentile, invert=args.invert)
    sr = args.search_range if args.search_range is not None else max(args.diameter / 2, 1.0)
    check_range("search_range", sr, 0, None, unit="px")
    reader = open_video(args.video, fps=args.fps)
    meta_v = dict(reader.meta)
    warn = []
    fps = meta_v.get("fps")
    if not fps:
        fps = 1.0
        warn.append("fps unknown (file does not say, no --fps): frame index used as time")
    mm = args.mm_per_px
    if mm is None:
        mm = 1.0
        warn.append("mm_per_px unknown (no --mm-per-px): 1.0 written")
    for w in warn:
        print(f"drumrheo track: warning: {w}", file=sys.stderr)
    a, b = _range(args.frames, len(reader))
    parts, drum = [], []
    st = StripeTracker(roi) if roi else None
    for k in tqdm(range(a, b), desc="track", unit="frame", file=sys.stderr):
        im = reader[k]
        f = loc.locate(im)
        if st is not None:
            drum.append((k - a, st.update(im)))
            r0, r1 = roi[0] or 0, roi[1] if roi[1] is not None else im.shape[0]
            f = f[(f[:, 0] < r0 - loc.radius) | (f[:, 0] >= r1 + loc.radius)]
        parts.append(np.column_stack([f, np.full(len(f), k - a)]))
    reader.close()
    feats = pd.DataFrame(np.concatenate(parts) if parts else np.empty((0, 9)),
                         columns=COLUMNS + ["frame"])
    feats["frame"] = feats["frame"].astype(np.int64)
    n_link = 0
    if not args.no_link and len(feats):
        from harness.video.link import link
        feats = link(feats, sr, memory=args.memory, drift=drift)
        n_link = int(feats["particle"].nunique())
    dr = pd.DataFrame(drum, columns=["frame", "x_drum"]) if drum else None
    if dr is not None:
        dr = dr[np.isfinite(dr["x_drum"])]
    meta = make_meta(
        fps=fps, mm_per_px=mm, image_width=meta_v["width"], image_height=meta_v["height"],
        camera={k: meta_v.get(k) for k in ("kind", "bit_depth", "container_bits", "camera",
                                            "shutter", "dtype") if meta_v.get(k) is not None},
        source={"kind": "video", "path": str(args.video), "frames": [a, b],
                "fps_from_file": reader.meta.get("fps") if args.fps is None else None,
                "warnings": warn,
                "detector": {"diameter": loc.diameter, "minmass": loc.minmass,
                             "separation": loc.separation, "percentile": loc.percentile,
                             "invert": loc.invert, "refine": loc.refine},
                "link": None if args.no_link else {"search_range": sr, "memory": args.memory,
                                                   "drift": list(drift)},
                "stripe_roi": args.stripe_roi})
    tr = Tracks(feats, dr, meta)
    write_tracks(args.out, tr)
    summary = dict(out=str(args.out), n_frames=b - a, n_features=int(len(feats)),
                   features_per_frame=len(feats) / max(b - a, 1), n_tracks=n_link,
                   drum_frames=0 if dr is None else int(len(dr)), fps=fps, mm_per_px=mm)
    if args.json:
        from harness.cli import emit_json
        emit_json(summary)
    else:
        print(f"{summary['n_features']} features in {summary['n_frames']} frames "
              f"({summary['features_per_frame']:.1f}/frame), {n_link} tracks, "
              f"{summary['drum_frames']} drum positions -> {args.out}")
    return 0


def cmd_bench(args):
    from continuum.errors import InputError
    from harness.bench.tracker import run, table, JSON_KEYS
    if args.frames < 20:
        raise InputError("frames", args.frames, ">= 20")
    if args.repeats < 1:
        raise InputError("repeats", args.repeats, ">= 1")
    out, extra, _ = run(n_frames=args.frames, repeats=args.repeats,
                        timing_frames=args.timing_frames, out_dir=args.out_dir,
                        seed=args.seed, progress=True)
    if args.json:
        from harness.cli import emit_json
        emit_json({k: out[k] for k in JSON_KEYS})
    else:
        print(table(out, extra))
        print(f"report: {args.out_dir}/report.md, report.json, tracker.png")
    return 0
