"""CLI: ``drumrheo drum-campaign RUN_DIR... --out DIR`` (finished drum runs -> the campaign's
summary.json, summary.md and figures). Parsing and printing only: the work is in
harness.analysis.drum_campaign.

    drumrheo drum-campaign RUN_DIR... --out DIR [--material FILE] [--calibration FILE]
                          [--window S ...] [--n-boot N] [--tracks-dir DIR] [--json]
    drumrheo drum-length SUMMARY.json... --out DIR [--json]   (harness.analysis.drum_length)
"""
from __future__ import annotations

from pathlib import Path


def register(subparsers, bench_subparsers) -> None:
    p = subparsers.add_parser("drum-campaign", help="drum runs -> the campaign summary: delta_phi(f) "
                                                    "per (d, Omega), collapse, fitted mu, CPU against CI")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="finished drum runs; the first is the main run")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="summary folder")
    p.add_argument("--material", type=Path, default=None, metavar="FILE",
                   help="material TOML (e.g. dem_inputs/materials/glass-2mm.toml): the "
                        "finite-amplitude continuum at each run's forcing")
    p.add_argument("--calibration", type=Path, default=None, metavar="FILE",
                   help="the calibration TOML that drumrheo calibrate wrote")
    p.add_argument("--window", type=float, nargs="+", default=[2.096], metavar="S",
                   help="record windows [s] from the start of the record analysed beside the "
                        "whole record and its halves (default 2.096: one camera record)")
    p.add_argument("--n-boot", type=int, default=400)
    p.add_argument("--skip", type=float, default=0.2,
                   help="seconds of each record not analysed (the switch-on), default 0.2")
    p.add_argument("--top-depth", type=float, default=1.0,
                   help="top layer: grains whose top is within this many d of the surface (1)")
    p.add_argument("--tracks-dir", type=Path, default=None,
                   help="where the camera tracks and the cached top-layer series go "
                        "(default OUT/tracks)")
    p.add_argument("--json", action="store_true", help="one JSON object per row, then a summary object")
    p.set_defaults(func=cmd_drum_campaign)

    q = subparsers.add_parser("drum-length", help="drum-campaign summaries -> delta_phi against "
                                                  "the slab length, its limit L -> inf, seeds")
    q.add_argument("summaries", nargs="+", type=Path, metavar="SUMMARY.json",
                   help="drum-campaign summary.json files of one drum, grain and design")
    q.add_argument("--out", required=True, type=Path, metavar="DIR", help="summary folder")
    q.add_argument("--layer", type=Path, default=None, metavar="SUMMARY.json",
                   help="a layer compare summary of the same grains: its excess beside the "
                        "drum's limit per tau")
    q.add_argument("--json", action="store_true", help="one JSON object per extrapolated row")
    q.set_defaults(func=cmd_drum_length)


def cmd_drum_campaign(args) -> int:
    from continuum.errors import InputError
    from harness.analysis.drum_campaign import drum_campaign
    for opt, f in (("--material", args.material), ("--calibration", args.calibration)):
        if f is not None and not Path(f).is_file():
            raise InputError(opt, str(f), "an existing TOML file")
    from continuum.errors import check_range
    check_range("--skip", args.skip, 0, 1e4, lo_open=False, unit="s")
    material = None
    if args.material is not None:
        from continuum.material import load_material      # validates (InputError) first
        load_material(args.material)
        material = str(args.material)
    s = drum_campaign([Path(r) for r in args.runs], args.out, material=material,
                      calibration=args.calibration, windows=tuple(args.window), skip=args.skip,
                      n_boot=args.n_boot, top_depth=args.top_depth, tracks_dir=args.tracks_dir,
                      progress=not args.json)
    if args.json:
        from harness.cli import emit_json
        for x in s["rows"]:
            emit_json(x)
        emit_json({"summary": str(Path(args.out) / "summary.json"), "figures": s["figures"],
                   "mu_fit": s["mu_fit"], "exponent_by_source": s["cost_vs_ci"]["exponent_by_source"]})
        return 0
    print(f"drum campaign: {Path(args.out) / 'summary.md'}")
    for x in s["rows"]:
        print(f"{x['run']:>24} {x['source']:>9} f={x['f']:.4g} Hz tau={x['tau']:.3f} "
              f"dphi={x['phase_lag_rad']:.3f} [{x['ci_low']:.3f}, {x['ci_high']:.3f}] "
              f"{x['cpu_min']:.1f} CPU-min")
    for m in s["mu_fit"]:
        mu = m["mu"]
        print(f"{m['run']:>24} fitted mu = {'-' if mu is None else f'{mu:.3f}'} "
              f"(tan theta = {m['tan_theta']:.3f}; the paper {m['paper_mu'][0]}-{m['paper_mu'][1]})")
    for k, p in s["figures"].items():
        print(f"  {k}: {p}")
    return 0


def cmd_drum_length(args) -> int:
    from continuum.errors import InputError
    from harness.analysis.drum_length import drum_length
    for f in args.summaries:
        if not Path(f).is_file():
            raise InputError("SUMMARY.json", str(f), "an existing drum-campaign summary.json")
    if args.layer is not None and not Path(args.layer).is_file():
        raise InputError("--layer", str(args.layer), "an existing layer compare summary.json")
    s = drum_length(args.summaries, args.out, layer=args.layer)
    if args.json:
        from harness.cli import emit_json
        for e in s["extrapolated"]:
            emit_json({k: v for k, v in e.items() if not k.startswith("fit_")})
        return 0
    print(f"drum length: {Path(args.out) / 'summary.md'}")
    for e in s["extrapolated"]:
        print(f"f={e['f']:g} Hz tau={e['tau']:.3f} dphi_inf={e['phase_lag_rad']:.3f} "
              f"[{e['ci_low']:.3f}, {e['ci_high']:.3f}] excess_inf={e['excess_rad']:+.3f} "
              f"[{e['excess_ci_low']:+.3f}, {e['excess_ci_high']:+.3f}] "
              f"converged={'yes' if e['converged'] else 'no'}")
    return 0
