"""CLI: ``drumrheo compare`` (DEM runs against the continuum), ``drumrheo segregation`` (a
two-size drum's mixing per dump and turn) and ``drumrheo demo`` (the whole chain on the
embedded default case). Parsing and printing only: the work is in harness.report.compare,
.segregation and .demo."""
from __future__ import annotations

import math
import sys
from pathlib import Path


def register(subparsers, bench_subparsers) -> None:
    from harness.cli.tracks import add_camera_options
    p = subparsers.add_parser("compare", help="DEM phase lags against the mu(I) continuum "
                                              "(figures + JSON/Markdown report)")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--out", default=None, help="report folder (default runs/report-<first>)")
    p.add_argument("--json", action="store_true",
                   help="one JSON object per run and frequency, then a summary object")
    p.add_argument("--n-boot", type=int, default=300)
    p.add_argument("--material", type=Path, default=None, metavar="FILE",
                   help="material TOML (e.g. dem_inputs/materials/glass-2mm.toml): drum runs: the "
                        "Bagnold reference uses its mu(I) and phi instead of the glass default; "
                        "layer runs: the finite-amplitude continuum at each run's forcing")
    p.add_argument("--baseline", default=None, metavar="RUN",
                   help="layer runs: the run the others are numerics-independence changes of")
    p.add_argument("--skip", type=float, default=1.0,
                   help="layer runs: seconds of the record not analysed (switch-on), default 1")
    p.add_argument("--tracks-dir", default=None,
                   help="layer runs: where the camera tracks go (default OUT/tracks)")
    p.add_argument("--no-profiles", action="store_true",
                   help="layer runs: no coarse-grained depth profiles")
    p.add_argument("--no-camera", action="store_true",
                   help="layer runs: all top-layer grains only (no camera route)")
    add_camera_options(p)
    p.set_defaults(func=cmd_compare)

    p = subparsers.add_parser("segregation", help="two-size drum runs: Lacey's index, the "
                              "radial core and the surface composition per dump and per turn")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--out", required=True, help="folder for segregation.json and .png")
    p.add_argument("--summary", default=None, metavar="SUMMARY.json",
                   help="also merge the runs into the mixtures campaign's summary.json "
                        "(its segregation part; its rows kept)")
    p.add_argument("--json", action="store_true", help="one JSON object per run")
    p.set_defaults(func=cmd_segregation)

    b = bench_subparsers.add_parser("coarse", help="the cross-section coarse-graining of one "
                                    "drum dump: banded against the dense reference")
    b.add_argument("--grains", type=int, nargs="+", default=[2000, 4500, 9000])
    b.add_argument("--repeats", type=int, default=5, help="timing repeats (5)")
    b.add_argument("--out", default="runs/bench/coarse")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bench_coarse)

    p = subparsers.add_parser("demo", help="make demo: demo spec -> LIGGGHTS -> tracks -> "
                                           "phase -> continuum -> report")
    p.add_argument("--spec", default=None, help="demo spec (default dem_inputs/examples/demo-*.toml)")
    p.add_argument("--runs-dir", default="runs")
    p.add_argument("--np", type=int, default=2, help="MPI ranks (default 2)")
    p.add_argument("--json", action="store_true", help="one JSON summary line at the end")
    p.set_defaults(func=cmd_demo)


def cmd_compare(args) -> int:
    from harness.report.compare import run_compare
    from harness.cli.tracks import camera_from_args
    out = args.out or str(Path("runs") / f"report-{Path(args.runs[0]).name}")
    from harness.report.layer_compare import is_layer_run
    if all(is_layer_run(r) for r in args.runs):
        from continuum.tools.errors import check_range
        check_range("--skip", args.skip, 0, 1e4, lo_open=False, unit="s")
        if args.material is not None and not Path(args.material).is_file():
            from continuum.tools.errors import InputError
            raise InputError("--material", args.material, "an existing material TOML file")
        s = run_compare(args.runs, out, n_boot=args.n_boot, progress=not args.json,
                        baseline=args.baseline, skip=args.skip, with_camera=not args.no_camera,
                        tracks_dir=args.tracks_dir,
                        material=None if args.material is None else str(args.material),
                        profiles=not args.no_profiles)
        if args.json:
            from harness.cli import emit_json
            for x in s["rows"]:
                emit_json(x)
            emit_json({"report": s["report"], "figures": s["figures"],
                       "independence": s["independence"]})
        else:
            print(f"layer report: {s['report']}/summary.md")
            for x in s["rows"]:
                print(f"{x['run']:>24} {x['source']:>9} f={x['f']:.4g} Hz tau={x['tau']:.3f} "
                      f"dphi={x['phase_lag_rad']:.3f} [{x['ci_low']:.3f}, {x['ci_high']:.3f}]")
        return 0
    material = None
    if args.material is not None:
        from continuum.material import load_material      # validates (InputError) first
        material = load_material(args.material)
    s = run_compare(args.runs, out, camera_from_args(args), n_boot=args.n_boot,
                    progress=not args.json, material=material, baseline=args.baseline)
    if args.json:
        from harness.cli import emit_json
        for r in s["runs"]:
            for x in r["rows"]:
                emit_json(x)
        emit_json({"report": s["report"], "figures": s["figures"],
                   "mu_fit": {r["run"]: r["mu_fit"]["mu"] for r in s["runs"]},
                   "tan_theta": {r["run"]: r["tan_theta"] for r in s["runs"]}})
    else:
        print_table(s)
    return 0


def cmd_bench_coarse(args) -> int:
    from harness.bench.coarse import bench_coarse
    rep = bench_coarse(args.out, grains=args.grains, repeats=args.repeats)
    if args.json:
        from harness.cli import emit_json
        emit_json(rep)
    else:
        print(Path(rep["report"]).read_text(encoding="utf-8"))
    return 0


def cmd_segregation(args) -> int:
    from harness.report.segregation import merge_into_summary, segregation
    doc = segregation(args.runs, args.out)
    if args.summary:
        merge_into_summary(args.summary, doc)
    for r in doc["runs"]:
        if args.json:
            from harness.cli import emit_json
            emit_json({k: r[k] for k in ("run", "start", "turn", "index", "radial_turn",
                                         "surface_small_turn", "plateau", "cpu_min")})
        else:
            turns = " ".join(f"{m:.3f}" for m in r["index"])
            print(f"{r['run']:>30} {r['start']:>8} start: Lacey per turn {turns}; "
                  f"plateau {r['plateau']['plateau']}")
    if not args.json:
        print(f"segregation: {Path(args.out) / 'segregation.json'}, {doc['figure']}")
    return 0


def cmd_demo(args) -> int:
    from harness.report.demo import run_demo
    d = run_demo(spec=args.spec, runs_dir=args.runs_dir, nprocs=args.np)
    if d["state"] != "done":
        print(f"drumrheo demo: the run failed: {d.get('error')}; see {d['run_dir']}/status.json",
              file=sys.stderr)
        return 3                    # a failed computation (README: exit codes)
    if args.json:
        from harness.cli import emit_json
        emit_json(d["json"])
    else:
        print_table(d["summary"])
        print(f"demo report: {d['report']}/summary.md (figure {d['summary']['figures']['dphi_vs_f']})")
    return 0


def print_table(s: dict) -> None:
    nan = float("nan")
    for r in s["runs"]:
        print(f"{r['run']}: θ = {r['theta_deg']:.2f}°, h = {(r['h'] or nan) * 1e3:.2f} mm,"
              f" u_top = {r['u_top']:.4f} m/s, fitted μ = {r['mu_fit']['mu']:.3f} "
              f"(tanθ = {r['tan_theta']:.3f})")
        print(f"  record {r.get('record_s', nan):.3f} s ({r.get('n_frames', 0)} frames), "
              f"{r['n_tracks']} tracks")
        print(f"  {'f [Hz]':>8} {'dphi DEM':>9} {'95% CI bootstrap':>21} {'95% CI noise':>17} "
              f"{'SNR':>5} {'tau':>7} {'dphi cont':>9} {'A_P/A_D':>8} {'cont':>6}")
        for x in r["rows"]:
            print(f"  {x['f']:8.3f} {x['phase_lag_rad']:9.4f} [{x['ci_low']:8.4f}, "
                  f"{x['ci_high']:8.4f}] [{_f(x.get('ci_noise_low')):7.3f}, "
                  f"{_f(x.get('ci_noise_high')):7.3f}] {_f(x.get('snr')):5.1f} "
                  f"{x['tau_tan']:7.4f} {x['dphi_continuum']:9.4f} {x['amplitude_ratio']:8.3f} "
                  f"{x['amplitude_ratio_continuum']:6.3f}")
    print(f"report: {s['report']}/summary.md")
    for k, p in s["figures"].items():
        print(f"  {k}: {p}")


def _f(x) -> float:
    return float("nan") if x is None or not math.isfinite(x) else float(x)
