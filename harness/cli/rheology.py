"""CLI: ``drumrheo profiles`` (coarse-grained depth profiles of a layer run, with their
self-checks) and ``drumrheo rheology`` (the DEM material's mu(I) from steady runs -> a
material TOML). Parsing and printing only: the work is in harness.measure.coarse and
harness.rheology.fit.

    drumrheo profiles RUN_DIR [--json] [--plot PNG] [--kernel gaussian|lucy] [--width W_d]
    drumrheo rheology RUN_DIR... --out MATERIAL.toml [--json] [--plot PNG] [--summary JSON]
                      [--variants RUN_DIR...] [--include-unsteady]
"""
from __future__ import annotations

import math
import shlex
import sys
from pathlib import Path


def _cg_options(p) -> None:
    p.add_argument("--kernel", default="gaussian", choices=("gaussian", "lucy"),
                   help="coarse-graining kernel (default gaussian)")
    p.add_argument("--width", type=float, default=0.5,
                   help="kernel width in grain diameters (Gaussian: standard deviation, cut "
                        "at 3 widths; Lucy: support radius); default 0.5")
    p.add_argument("--blocks", type=int, default=None,
                   help="time blocks for the errors (default: blocks of at least 2 tau_int "
                        "of the layer's mean velocity, 4 to 10 of them)")
    p.add_argument("--skip", type=float, default=0.0,
                   help="seconds of the record left out at its start (default 0)")
    p.add_argument("--bulk-base", type=float, default=3.0, metavar="D",
                   help="the bulk starts D grain diameters above the base (default 3)")
    p.add_argument("--bulk-surface", type=float, default=2.0, metavar="D",
                   help="the bulk ends D grain diameters below the surface (default 2)")


def register(subparsers, bench_subparsers) -> None:
    p = subparsers.add_parser("profiles", help="coarse-grained depth profiles of a layer run "
                                               "(phi, u, stresses, mu, I) and their self-checks")
    p.add_argument("run", type=Path, metavar="RUN_DIR")
    p.add_argument("--json", action="store_true",
                   help="one JSON object per height, the last line the summary")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG")
    _cg_options(p)
    p.set_defaults(func=cmd_profiles)

    p = subparsers.add_parser("rheology", help="fit the DEM material's mu(I) from steady "
                                               "layer runs; write a material TOML")
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR")
    p.add_argument("--out", type=Path, required=True, metavar="MATERIAL.toml")
    p.add_argument("--json", action="store_true", help="one JSON object: the fitted law")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG")
    p.add_argument("--name", default=None, help="material name (default: the file's stem)")
    p.add_argument("--n-boot", type=int, default=400, help="bootstrap replicates (400)")
    p.add_argument("--include-unsteady", action="store_true",
                   help="also fit runs whose steady test failed (default: left out)")
    p.add_argument("--variants", nargs="*", type=Path, default=[], metavar="RUN_DIR",
                   help="numerics variants: compared with the fitted run at the same angle")
    p.add_argument("--summary", type=Path, default=None, metavar="JSON",
                   help="write the whole summary (per run, Bagnold check, variants) here")
    p.add_argument("--profiles-plot", type=Path, default=None, metavar="PNG",
                   help="all fitted runs' depth profiles and self-checks in one figure")
    _cg_options(p)
    p.set_defaults(func=cmd_rheology)


def _profiles(run: Path, args):
    from continuum.tools.errors import InputError
    from harness.measure import coarse
    if not (run / "results.h5").is_file() and not str(run).endswith(".h5"):
        raise InputError("RUN_DIR", str(run), "a finished run folder (with results.h5)")
    if args.width <= 0:
        raise InputError("--width", args.width, "width > 0 [grain diameters]")
    if args.blocks is not None and args.blocks < 3:
        raise InputError("--blocks", args.blocks, "an integer >= 3")
    for opt, v in (("--bulk-base", args.bulk_base), ("--bulk-surface", args.bulk_surface)):
        if not (math.isfinite(v) and v >= 0):
            raise InputError(opt, v, "a distance >= 0 [grain diameters]")
    from harness.run import Run
    d = float(max(Run(run).scene.get("grains", {}).get("diameters", [0.002])))
    kern = coarse.make_kernel(args.kernel, args.width * d)
    p = coarse.compute_layer_profiles(run, kern, n_blocks=args.blocks, skip=args.skip,
                                      progress=not getattr(args, "json", False),
                                      bulk_base=args.bulk_base, bulk_surface=args.bulk_surface)
    if not coarse.bulk_mask(p).any():     # its surface is known only now
        raise InputError("--bulk-base/--bulk-surface",
                         f"{args.bulk_base:g} d / {args.bulk_surface:g} d",
                         f"a bulk inside {run} (its surface is "
                         f"{p.info['z_surface'] / p.d:.1f} d above the base)")
    return p


def cmd_profiles(args) -> int:
    from harness.measure import coarse
    from harness.cli import emit_json
    prof = _profiles(args.run, args)
    s = coarse.summary(prof)
    if args.plot:
        s["plot"] = str(coarse.plot_profiles(prof, args.plot))
    if args.json:
        for row in coarse.profile_rows(prof):
            emit_json(row)
        emit_json(s)
    else:
        _print_summary(s)
    return 0


def _print_summary(s: dict) -> None:
    st = s["steady_test"]
    print(f"{s['run_dir']}: theta {s['theta_deg']:.2f} deg, h {s['h'] * 1e3:.2f} mm, "
          f"u_top {s['u_top']:.4f} m/s (slip {s['u_slip']:.4f})")
    print(f"  mass balance err {s['mass_balance_err']:.2e}, weight balance (bulk, max) "
          f"{s['weight_balance_err']:.2%}")
    print(f"  sigma_yz/sigma_zz (bulk) {s['stress_ratio_bulk']:.4f} +- "
          f"{s['stress_ratio_bulk_err']:.4f}, tan theta {s['tan_theta']:.4f} "
          f"({s['stress_ratio_rel_dev']:+.2%})")
    print(f"  I_bulk {s['I_bulk']:.4f} +- {s['I_bulk_err']:.4f}, phi_bulk {s['phi_bulk']:.4f}"
          f" +- {s['phi_bulk_err']:.4f}; bulk {s['bulk'][0] * 1e3:.1f}-{s['bulk'][1] * 1e3:.1f}"
          f" mm above the base")
    print(f"  steady test: {st['decision']}")
    if s.get("plot"):
        print(f"  figure: {s['plot']}")


def cmd_rheology(args) -> int:
    from harness.measure import coarse
    from harness.rheology import fit as rheology
    from harness.cli import emit_json
    from continuum.tools.errors import InputError
    from continuum.tools.io import write_json
    profs, sums, left = [], [], []
    for run in args.runs:
        p = _profiles(run, args)
        s = coarse.summary(p)
        sums.append(s)
        if s["steady"] or args.include_unsteady:
            profs.append(p)
        else:
            left.append({"run_dir": str(run), "why": s["steady_test"]["decision"]})
        if not args.json:
            print(f"{run}: theta {s['theta_deg']:.2f} deg, I_bulk {s['I_bulk']:.4f}, mu "
                  f"{s['stress_ratio_bulk']:.4f}: {s['steady_test']['decision']}",
                  file=sys.stderr)
    if not profs:
        raise InputError("RUN_DIR", " ".join(map(str, args.runs)),
                         "at least one run that passes the steady test (or --include-unsteady)")
    law = rheology.fit_law(profs, n_boot=args.n_boot, progress=not args.json)
    half = None
    if all(p.n_blocks >= 4 for p in profs):     # what half the record would have given
        half = rheology.fit_law(profs, n_boot=min(args.n_boot, 200),
                                blocks=slice(0, profs[0].n_blocks // 2))
    bag = [rheology.bagnold_check(p, law) for p in profs]
    var = []
    if args.variants:
        by_theta = {round(s["theta_deg"], 3): s for s in sums}
        vs = {}
        for v in args.variants:
            vs[str(v)] = coarse.summary(_profiles(v, args))
        for name, s in vs.items():
            ref = by_theta.get(round(s["theta_deg"], 3))
            if ref is None:
                raise InputError("--variants", name, "a run at the angle of a fitted run")
            var += rheology.independence(ref, {name: s})
    for r in var:
        r["law_check"] = rheology.law_band_check(law, vs[r["variant"]])
    stiff = _stiffness_series(sums, args.variants, vs if args.variants else {})
    d, rho_p = profs[0].d, profs[0].rho_p
    cmd = "drumrheo " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    extra = {"left_out_unsteady": left, "n_boot": law["n_boot"]}
    doc = rheology.material_document(law, d, rho_p, args.name or args.out.stem,
                                     rheology.provenance(profs, cmd, extra))
    rheology.write_material(args.out, doc)
    out = {"mu_s": law["mu_s"], "mu_2": law["mu_2"], "I0": law["I0"],
           "mu_s_ci": law["mu_s_ci"], "mu_2_ci": law["mu_2_ci"], "I0_ci": law["I0_ci"],
           "n_runs": law["n_runs"], "n_points": law["n_points"],
           "phi": law["phi"], "phi_ci": law["phi_ci"], "phi_max": law["phi_max"],
           "b": law["b"], "I_range": law["I_range"], "material": str(args.out),
           "left_out_unsteady": [x["run_dir"] for x in left]}
    if args.plot:
        out["plot"] = str(rheology.plot_law(law, profs, args.plot,
                                            title=f"{args.out.name}: {law['n_runs']} runs"))
    if args.profiles_plot:
        out["profiles_plot"] = str(coarse.plot_overview(profs, args.profiles_plot,
                                                        title=f"{law['n_runs']} steady runs"))
    if args.summary:
        write_json(args.summary, {
            "law": {k: v for k, v in law.items() if k not in ("points", "bootstrap")},
            "law_half_record": ({k: v for k, v in half.items()
                                 if k not in ("points", "bootstrap")} if half else None),
            "runs": [{k: v for k, v in s.items() if k not in ("frame", "bulk_rule")}
                     for s in sums],
            "bagnold": bag, "independence": var, "stiffness_series": stiff,
            "left_out_unsteady": left,
            "record_length": rheology.record_length(profs),
            "cost": [rheology.run_cost(r) for r in list(args.runs) + list(args.variants)],
            "command": cmd})
        out["summary"] = str(args.summary)
    if args.json:
        emit_json(out)
    else:
        print(f"mu_s {law['mu_s']:.4f} {_ci(law['mu_s_ci'])}, mu_2 {law['mu_2']:.4f} "
              f"{_ci(law['mu_2_ci'])}, I0 {law['I0']:.4f} {_ci(law['I0_ci'])}, phi "
              f"{law['phi']:.4f} {_ci(law['phi_ci'])} ({law['n_points']} points, "
              f"{law['n_runs']} runs, I {law['I_range'][0]:.3f}-{law['I_range'][1]:.3f})")
        for b in bag:
            if "error" in b:
                print(f"  Bagnold {b['theta_deg']:.2f} deg: {b['error']}")
            else:
                print(f"  Bagnold {b['theta_deg']:.2f} deg: u_top DEM {b['u_top_dem']:.3f} vs "
                      f"{b['u_top_bagnold']:.3f} m/s ({b['u_top_rel_dev']:+.1%}), profile rms "
                      f"{b['profile_rms_rel']:.1%} of u_top ({b['profile_rms_rel_with_slip']:.1%}"
                      f" with the slip)")
        for v in var:
            print(f"  {v['variant']}: I_bulk {v['I_bulk']:.4f} vs {v['I_bulk_ref']:.4f} "
                  f"(diff {v['I_bulk_diff']:+.4f}, 95 % {v['I_bulk_diff_ci95']:.4f}: "
                  f"{'within' if v['I_bulk_within_ci'] else 'OUTSIDE'}); against the law: mu "
                  f"{v['law_check']['mu']:.4f} vs {v['law_check']['mu_law']:.4f} at its I "
                  f"({'within' if v['law_check']['within_law_band'] else 'OUTSIDE'} the band)")
        for st in stiff:
            lim = st["I_stiff_limit"]
            print(f"  stiffness series {st['theta_deg']:.2f} deg: E "
                  + ", ".join(f"{e:.3g}" for e in st["E"]) + ": I_bulk "
                  + ", ".join(f"{i:.4f}" for i in st["I_bulk"])
                  + (f"; order {st['order_p']:.2f}, stiff limit {lim:.4f}" if lim else ""))
        print(f"material: {args.out}")
    return 0


def _stiffness_series(sums: list, variants: list, vs: dict) -> list:
    """Each angle where variants differ from the fitted run in Young's modulus alone: the
    series I_bulk(E) (harness.rheology.fit.stiffness_series)."""
    from harness.rheology import fit as rheology
    from harness.run import Run

    def grains(run):
        return Run(run).scene.get("grains", {})

    def angle(s):
        return round(s["theta_deg"], 3)

    g_var = {str(v): grains(v) for v in variants}         # each run's file read once
    out = []
    for ref in sums:
        at = [v for v in variants if angle(vs[str(v)]) == angle(ref)]
        if not at:
            continue
        g0 = grains(ref["run_dir"])
        pts = [{"E": g0["youngs_modulus"], "I_bulk": ref["I_bulk"],
                "I_bulk_err": ref["I_bulk_err"], "run_dir": ref["run_dir"]}]
        for v in at:
            s, g = vs[str(v)], g_var[str(v)]
            same = all(g.get(k) == g0.get(k) for k in set(g) | set(g0)
                       if k not in ("youngs_modulus", "softening"))
            if same and g.get("youngs_modulus") != g0.get("youngs_modulus"):
                pts.append({"E": g["youngs_modulus"], "I_bulk": s["I_bulk"],
                            "I_bulk_err": s["I_bulk_err"], "run_dir": str(v)})
        if len(pts) > 1:
            out.append(dict(rheology.stiffness_series(pts), theta_deg=ref["theta_deg"],
                            runs=[q["run_dir"] for q in sorted(pts, key=lambda q: q["E"])]))
    return out


def _ci(c) -> str:
    return f"[{c[0]:.4f}, {c[1]:.4f}]" if all(map(math.isfinite, c)) else "[n/a]"
