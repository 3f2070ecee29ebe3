"""CLI: ``drumrheo drum-campaign RUN_DIR... --out DIR`` (finished drum runs -> the campaign's
summary.json, summary.md and figures). Parsing and printing only: the work is in
harness.campaign.drum.

    drumrheo drum-campaign RUN_DIR... --out DIR [--material FILE] [--calibration FILE]
                          [--window S ...] [--n-boot N] [--tracks-dir DIR] [--json]
    drumrheo drum-figures SUMMARY.json [--out DIR]      (its figures again, from the summary)
    drumrheo drum-length SUMMARY.json... --out DIR [--json]   (harness.campaign.length)
    drumrheo axial-modes RUN_DIR... --out DIR [--length-summary FILE] [--stride N] [--json]
                                                              (harness.campaign.axial_modes)
    drumrheo antithetic RUN_PLUS RUN_MINUS --out DIR [--json]  (harness.campaign.antithetic)
    drumrheo drum-continuum RUN_DIR --material FILE --summary SUMMARY.json --out DIR
                                                 (harness.campaign.drum_continuum)
    drumrheo drum-levers LABEL=SUMMARY.json... --out DIR [--pair ANTITHETIC.json ...]
                         [--omega W] [--d D] [--stem NAME]      (harness.campaign.levers)
    drumrheo mixtures RUN_DIR... --out DIR --material FILE [--summary FILE] [--reference FILE]
                      [--skip S] [--n-boot N] [--top-depth D] [--json]
                                                 (harness.campaign.mixtures)
    drumrheo mixtures-figures SUMMARY.json [--out DIR]   (its seed pool, figure and README
                                                          block again, from the summary)
    drumrheo layer-campaign add SUMMARY --part PART --name NAME        (the layer campaigns'
    drumrheo layer-campaign verdict SUMMARY --campaigns NAME... --law LAW --out DIR
                            [--law-update NAME=FILE ...]          roll-ups: harness.report.
    drumrheo layer-campaign law-update SUMMARY --material FILE --out FILE   layer_compare,
    drumrheo layer-campaign matched-tau SUMMARY --baseline RUN [--campaign NAME]  .campaign.
    drumrheo layer-campaign figures SUMMARY [--out DIR]
                                                                   layer_verdict)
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

    lc = subparsers.add_parser("layer-campaign", help="the layer campaigns' roll-ups from "
                               "committed summaries: merge a part, the merged verdict, the "
                               "continuum under another law, the matched-tau shifts")
    lsub = lc.add_subparsers(dest="layer_action", metavar="ACTION")
    lsub.required = True

    def action(name, help_):
        """One layer-campaign action with the SUMMARY.json positional and --json that all
        of them take; the caller adds its own options. Dispatched by cmd_layer_campaign."""
        x = lsub.add_parser(name, help=help_)
        x.add_argument("summary", type=Path, metavar="SUMMARY.json")
        x.add_argument("--json", action="store_true")
        x.set_defaults(func=cmd_layer_campaign)
        return x

    x = action("add", "merge a compare summary into the campaign's summary.json")
    x.add_argument("--part", type=Path, required=True, metavar="PART.json",
                   help="the part's compare summary.json")
    x.add_argument("--name", required=True, help="the campaign name its rows are tagged with")
    x = action("verdict", "verdict_all.{png,md,json} across campaigns, one law")
    x.add_argument("--campaigns", nargs="+", required=True, metavar="NAME")
    x.add_argument("--law", required=True, help="the law's name, as the figures state it")
    x.add_argument("--law-update", nargs="*", default=[], metavar="NAME=FILE",
                   help="a campaign's continuum from a law-update JSON")
    x.add_argument("--out", type=Path, required=True, metavar="DIR")
    x.add_argument("--readme", type=Path, default=None, metavar="README.md",
                   help="rewrite the verdict's generated block in this README")
    x = action("law-update", "a summary's continuum under another material file")
    x.add_argument("--material", type=Path, required=True, metavar="FILE")
    x.add_argument("--out", type=Path, required=True, metavar="FILE.json")
    x = action("figures", "a compare summary's campaign figures again (dphi_vs_tau, verdict, "
                          "speed_vs_error, independence), from it alone")
    x.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="where the PNGs go (default: beside the summary)")
    x = action("matched-tau", "the independence entries' shifts at one tau")
    x.add_argument("--baseline", required=True, metavar="RUN")
    x.add_argument("--campaign", default=None, metavar="NAME",
                   help="in a merged summary: the campaign whose rows hold the baseline")

    q = subparsers.add_parser("drum-figures", help="a drum campaign's figures again from its "
                              "committed summary.json (no runs needed)")
    q.add_argument("summary", type=Path, metavar="SUMMARY.json", help="a drum-campaign summary")
    q.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="where the PNGs go (default: beside the summary)")
    q.add_argument("--json", action="store_true", help="the figures' paths as one JSON object")
    q.set_defaults(func=cmd_drum_figures)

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

    a = subparsers.add_parser("axial-modes", help="drum runs -> the top layer's axial velocity "
                                                  "modes, collective noise and passage times")
    a.add_argument("runs", nargs="+", metavar="RUN_DIR", help="finished drum runs")
    a.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    a.add_argument("--length-summary", type=Path, default=None, metavar="FILE",
                   help="a drum-length summary.json: the bed's and the wall's lag against L")
    a.add_argument("--stride", type=int, default=10, help="every N-th dump (default 10)")
    a.add_argument("--json", action="store_true", help="one JSON object per run")
    a.set_defaults(func=cmd_axial_modes)

    b = subparsers.add_parser("antithetic", help="an antithetic forcing pair of drum runs -> "
                                                 "delta_phi of the half-difference, its gain")
    b.add_argument("run_plus", metavar="RUN_PLUS", help="finished drum run")
    b.add_argument("run_minus", metavar="RUN_MINUS",
                   help="the same spec with the forcing reversed (phases + pi), same state")
    b.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    b.add_argument("--n-boot", type=int, default=400)
    b.add_argument("--skip", type=float, default=0.2,
                   help="seconds of each record not analysed (the switch-on), default 0.2")
    b.add_argument("--tracks-dir", type=Path, default=None,
                   help="where the cached top-layer series go (default OUT/tracks)")
    b.add_argument("--json", action="store_true", help="one JSON object per frequency")
    b.set_defaults(func=cmd_antithetic)

    c = subparsers.add_parser("drum-continuum", help="a drum run -> its own continuum (the axial "
                                                     "response on the cross-section) beside the DEM")
    c.add_argument("run", metavar="RUN_DIR", help="a finished drum run")
    c.add_argument("--material", required=True, type=Path, metavar="FILE",
                   help="the material TOML whose mu(I) is the local closure")
    c.add_argument("--summary", required=True, type=Path, metavar="SUMMARY.json",
                   help="the run's drum-campaign summary (its top-layer rows and 1D continuum)")
    c.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    c.add_argument("--stride", type=int, default=20, help="every N-th dump for the base state")
    c.add_argument("--maps", action="store_true",
                   help="also the DEM's phase maps per (s, zeta) bin beside the closures' "
                        "(reads every dump: ~1 min for an 8 mm slab's 8 s)")
    c.add_argument("--json", action="store_true", help="one JSON object per frequency")
    c.set_defaults(func=cmd_drum_continuum)

    m = subparsers.add_parser("mixtures", help="two-size (and one-size) drum runs -> delta_phi "
                                               "per size class against the continuum")
    m.add_argument("runs", nargs="+", metavar="RUN_DIR", help="finished drum runs")
    m.add_argument("--out", required=True, type=Path, metavar="DIR",
                   help="campaign folder (summary.json, mixtures_dphi.png, README block)")
    m.add_argument("--material", required=True, type=Path, metavar="FILE",
                   help="the DEM material's law (e.g. dem_inputs/materials/glass-2mm-cal.toml), "
                        "taken at the top layer's volume-mean diameter")
    m.add_argument("--summary", type=Path, default=None, metavar="SUMMARY.json",
                   help="the summary to merge the rows into (default OUT/summary.json; its "
                        "segregation part is kept)")
    m.add_argument("--reference", type=Path, default=None, metavar="SUMMARY.json",
                   help="a drum-campaign summary whose top-layer rows are drawn beside")
    m.add_argument("--skip", type=float, default=0.2,
                   help="seconds of each record not analysed (the switch-on), default 0.2")
    m.add_argument("--n-boot", type=int, default=400)
    m.add_argument("--top-depth", type=float, default=1.0,
                   help="top layer: grains whose top is within this many number-mean d of the "
                        "surface (1)")
    m.add_argument("--json", action="store_true", help="one JSON object per row")
    m.set_defaults(func=cmd_mixtures)

    m = subparsers.add_parser("mixtures-figures", help="a mixtures campaign's seed pool, figure "
                              "and README block again from its summary.json (no runs needed)")
    m.add_argument("summary", type=Path, metavar="SUMMARY.json", help="a mixtures summary")
    m.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="where the PNG and README.md go (default: beside the summary)")
    m.set_defaults(func=cmd_mixtures_figures)

    v = subparsers.add_parser("drum-levers", help="drum-campaign summaries -> every precision "
                                                  "lever: CPU-minutes against half-width")
    v.add_argument("summaries", nargs="+", metavar="LABEL=SUMMARY.json",
                   help="drum-campaign summaries, each named by a label")
    v.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    v.add_argument("--pair", type=Path, nargs="*", default=[], metavar="ANTITHETIC.json",
                   help="antithetic pairs (drumrheo antithetic) as points")
    v.add_argument("--omega", type=float, default=None, help="keep runs of this Omega [rad/s]")
    v.add_argument("--d", type=float, default=None, help="keep runs of this grain size [m]")
    v.add_argument("--stem", default="levers_all", help="file stem (default levers_all)")
    v.add_argument("--ensemble", type=Path, default=None, metavar="SUMMARY.json",
                   help="a drum-length summary: half-widths times its ensemble factors")
    v.set_defaults(func=cmd_drum_levers)


def cmd_mixtures(args) -> int:
    from continuum.tools.errors import InputError, check_range
    from harness.campaign.mixtures import mixtures
    for opt, f in (("--material", args.material), ("--reference", args.reference)):
        if f is not None and not Path(f).is_file():
            raise InputError(opt, str(f), "an existing file")
    check_range("--skip", args.skip, 0, 1e4, lo_open=False, unit="s")
    check_range("--top-depth", args.top_depth, 0, 20, unit="d")
    check_range("--n-boot", args.n_boot, 10, 100000, lo_open=False)
    from continuum.material import load_material      # validates (InputError) first
    load_material(args.material)
    doc = mixtures([Path(r) for r in args.runs], args.out, str(args.material),
                   summary=args.summary, reference=args.reference, skip=args.skip,
                   n_boot=args.n_boot, top_depth=args.top_depth, progress=not args.json)
    if args.json:
        from harness.cli import emit_json
        for x in doc["rows"]:
            emit_json(x)
        return 0
    for x in doc["rows"]:
        c = x["phase_lag_continuum_rad"]
        print(f"{x['run']:>24} mix {x['mix']:.2f} {x['size_class']:>5} f={x['f']:.4g} Hz "
              f"tau={x['tau']:.3f} dphi={x['phase_lag_rad']:.3f} [{x['ci_low']:.3f}, "
              f"{x['ci_high']:.3f}] continuum {'-' if c is None else f'{c:.3f}'}")
    print(f"mixtures: {args.summary or Path(args.out) / 'summary.json'}, {doc['figure']}")
    return 0


def cmd_drum_campaign(args) -> int:
    from continuum.tools.errors import InputError
    from harness.campaign.drum import drum_campaign
    for opt, f in (("--material", args.material), ("--calibration", args.calibration)):
        if f is not None and not Path(f).is_file():
            raise InputError(opt, str(f), "an existing TOML file")
    from continuum.tools.errors import check_range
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
    from continuum.tools.errors import InputError
    from harness.campaign.length import drum_length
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


def cmd_axial_modes(args) -> int:
    from continuum.tools.errors import InputError, check_range
    from harness.campaign.axial_modes import axial_modes
    check_range("--stride", args.stride, 1, 10 ** 6, lo_open=False)
    for r in args.runs:
        if not (Path(r) / "status.json").is_file():
            raise InputError("RUN_DIR", str(r), "a run folder (with status.json)")
    if args.length_summary is not None and not Path(args.length_summary).is_file():
        raise InputError("--length-summary", str(args.length_summary),
                         "an existing drum-length summary.json")
    s = axial_modes(args.runs, args.out, length_summary=args.length_summary,
                    stride=args.stride, progress=not args.json)
    if args.json:
        from harness.cli import emit_json
        for r in s["runs"]:
            emit_json({k: v for k, v in r.items() if k != "passage_hist"})
        return 0
    print(f"axial modes: {Path(args.out) / 'axial_modes.json'}")
    for r in s["runs"]:
        lo = "" if "S_k" not in r else (f" S(k) at lambda = L: {r['S_k'][0]:.2f}, at "
                                        f"{r['wavelength_mm'][-1]:.1f} mm: {r['S_k'][-1]:.2f}")
        s0 = "-" if r["S0"] is None else f"{r['S0']:.2f}"
        pm = "-" if r["passage_median_s"] is None else f"{r['passage_median_s']:.2f} s"
        print(f"{r['run']:>40} L={r['L_mm']:g} mm collective rms {1e3 * r['collective_rms_m_s']:.2f}"
              f" mm/s S0={s0} passage median {pm}{lo}")
    print(f"  figure: {s['figure']}")
    return 0


def cmd_antithetic(args) -> int:
    from continuum.tools.errors import InputError, check_range
    from harness.campaign.antithetic import antithetic
    check_range("--skip", args.skip, 0, 1e4, lo_open=False, unit="s")
    check_range("--n-boot", args.n_boot, 10, 10 ** 6, lo_open=False)
    for name, r in (("RUN_PLUS", args.run_plus), ("RUN_MINUS", args.run_minus)):
        if not (Path(r) / "status.json").is_file():
            raise InputError(name, str(r), "a run folder (with status.json)")
    s = antithetic(args.run_plus, args.run_minus, args.out, skip=args.skip, n_boot=args.n_boot,
                   tracks_dir=args.tracks_dir, progress=not args.json)
    if args.json:
        from harness.cli import emit_json
        for r in s["rows"]:
            emit_json(r)
        return 0
    st = s["start"]
    print(f"antithetic pair: {Path(args.out) / 'antithetic.json'}; record start identical: "
          f"{st.get('same_grains') and st.get('max_dpos_m') == 0.0} (max |dx| {st.get('max_dpos_m')})")
    print(f"  residual correlation over the record {s['rho_record']:+.3f}; variance of the "
          f"half-difference / single {s['variance_ratio_pair_to_single']:.3f} (0.5 if independent)")
    for r in s["rows"]:
        print(f"  f={r['f']:g} Hz dphi+={r['phase_lag_plus_rad']:.3f}+-{r['half_plus_rad']:.3f} "
              f"dphi-={r['phase_lag_minus_rad']:.3f}+-{r['half_minus_rad']:.3f} "
              f"pair={r['phase_lag_rad']:.3f}+-{r['half_pair_rad']:.3f} "
              f"gain at equal CPU {r['gain_equal_cpu']:.2f}")
    print(f"  figure: {s['figure']}")
    return 0


def cmd_drum_levers(args) -> int:
    from continuum.tools.errors import InputError
    from harness.campaign.levers import write_levers
    summaries = {}
    for item in args.summaries:
        label, sep, path = item.partition("=")
        if not sep or not label or not Path(path).is_file():
            raise InputError("LABEL=SUMMARY.json", item, "a label, '=', an existing summary.json")
        summaries[label] = path
    for p in args.pair:
        if not Path(p).is_file():
            raise InputError("--pair", str(p), "an existing antithetic.json")
    if args.ensemble is not None and not Path(args.ensemble).is_file():
        raise InputError("--ensemble", str(args.ensemble), "an existing drum-length summary.json")
    out = write_levers(summaries, args.out, omega=args.omega, d=args.d, stem=args.stem,
                       pairs=args.pair, ensemble=args.ensemble)
    doc = out["doc"]
    print(f"levers: {out['md']}; {doc['n_points']} points, {doc['n_full']} whole records")
    for p in doc["frontier"]:
        print(f"  frontier: {p['summary']}/{p['run']} {p['window']} {1e3 * p['slab_length']:.0f} mm "
              f"{p['cpu_min']:.1f} CPU-min largest half-width {p['max_half_width_rad']:.3f}")
    print(f"  figure: {out['png']}")
    return 0


def cmd_drum_continuum(args) -> int:
    from continuum.tools.errors import InputError, check_range
    from harness.campaign.drum_continuum import drum_continuum
    check_range("--stride", args.stride, 1, 10 ** 6, lo_open=False)
    if not (Path(args.run) / "status.json").is_file():
        raise InputError("RUN_DIR", str(args.run), "a run folder (with status.json)")
    for opt, f in (("--material", args.material), ("--summary", args.summary)):
        if not Path(f).is_file():
            raise InputError(opt, str(f), "an existing file")
    from continuum.material import load_material
    load_material(args.material)                          # validated before any work
    doc = drum_continuum(args.run, args.material, args.summary, args.out, stride=args.stride,
                         maps=args.maps, progress=True)
    if args.json:
        from harness.cli import emit_json
        for r in doc["rows"]:
            emit_json(r)
        return 0
    print(f"drum continuum ({doc['closure']}): {doc['figure']}")
    for r in doc["rows"]:
        print(f"  f={r['f']:g} Hz tau={r['tau']:.3f} DEM {r['phase_lag_dem_rad']:.3f} "
              f"[{r['ci_low']:.3f}, {r['ci_high']:.3f}] 1D layer {r['phase_lag_layer_rad']:.3f} "
              f"drum local {r['phase_lag_drum_local_rad']:.3f} (no advection "
              f"{r['phase_lag_drum_local_no_advection_rad']:.3f}, cap/10 "
              f"{r['phase_lag_drum_local_cap_low_rad']:.3f})")
    return 0


def cmd_layer_campaign(args) -> int:
    from continuum.tools.errors import InputError
    from harness.cli import emit_json
    from harness.report import layer_compare as lc
    if not args.summary.is_file():
        raise InputError("SUMMARY.json", str(args.summary), "a layer campaign's summary.json")
    act = args.layer_action
    if act == "add":
        doc = lc.add_campaign(args.summary, args.part, args.name)
        out = {"summary": str(args.summary), "campaign": args.name,
               "rows": sum(1 for r in doc["rows"] if r.get("campaign") == args.name)}
    elif act == "verdict":
        from harness.campaign.layer_verdict import write_merged_verdict
        ups = {}
        for item in args.law_update:
            name, sep, f = item.partition("=")
            if not sep or not name or not f:
                raise InputError("--law-update", item, "NAME=FILE")
            ups[name] = f
        v = write_merged_verdict(args.summary, args.campaigns, args.out, law=args.law,
                                 law_updates=ups)
        if args.readme:
            from harness.campaign.layer_verdict import BLOCK_END, BLOCK_START, readme_block
            from continuum.tools.io import replace_block
            replace_block(args.readme, readme_block(v), BLOCK_START, BLOCK_END,
                          heading="The verdict")
        out = {"out": str(args.out), "points": len(v.get("points", [])),
               "tau_reaching_target": v.get("tau_reaching_target")}
    elif act == "figures":
        out = lc.redraw(args.summary, args.out)
    elif act == "law-update":
        doc = lc.write_law_update(args.summary, args.material, args.out)
        out = {"out": str(args.out), "rows": len(doc["rows"])}
    else:
        ind = lc.write_matched_tau(args.summary, args.baseline, campaign=args.campaign)
        out = {"summary": str(args.summary), "independence": len(ind)}
    if args.json:
        emit_json(out)
    else:
        print(", ".join(f"{k} {v}" for k, v in out.items()))
    return 0


def cmd_mixtures_figures(args) -> int:
    from continuum.tools.errors import InputError
    from harness.campaign.mixtures import redraw
    if not args.summary.is_file():
        raise InputError("SUMMARY.json", str(args.summary), "an existing mixtures summary.json")
    try:
        doc = redraw(args.summary, args.out)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError("SUMMARY.json", str(args.summary), "a mixtures summary.json (runs, "
                         "rows, law, reference)", f"{type(exc).__name__}: {exc}") from None
    print(f"mixtures-figures: {args.summary}, {doc['figure']}")
    return 0


def cmd_drum_figures(args) -> int:
    from continuum.tools.errors import InputError
    from harness.campaign.drum_figures import redraw
    from harness.cli import emit_json
    if not args.summary.is_file():
        raise InputError("SUMMARY.json", str(args.summary), "an existing drum-campaign summary.json")
    try:
        paths = redraw(args.summary, args.out)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError("SUMMARY.json", str(args.summary), "a drum-campaign summary.json "
                         "(runs, rows, cost_vs_ci)", f"{type(exc).__name__}: {exc}") from None
    if args.json:
        emit_json(paths)
    else:
        for k, v in paths.items():
            print(f"{k}: {v}")
    return 0
