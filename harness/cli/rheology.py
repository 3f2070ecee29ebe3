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


def _options(args):
    from harness.rheology.material_fit import CoarseOptions
    return CoarseOptions(args.kernel, args.width, args.blocks, args.skip, args.bulk_base,
                         args.bulk_surface).check()


def _profiles(run: Path, args):
    from harness.rheology.material_fit import layer_profiles
    return layer_profiles(run, _options(args), progress=not getattr(args, "json", False))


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
    from harness.cli import emit_json
    from harness.rheology.material_fit import fit_material
    r = fit_material(args.runs, args.out, opts=_options(args), variants=args.variants,
                     include_unsteady=args.include_unsteady, n_boot=args.n_boot, name=args.name,
                     plot=args.plot, profiles_plot=args.profiles_plot, summary=args.summary,
                     command="drumrheo " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
                     progress=not args.json,
                     log=None if args.json else (lambda t: print(t, file=sys.stderr)))
    out, law, bag, var, stiff = r["out"], r["law"], r["bagnold"], r["independence"], r["stiffness"]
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


def _ci(c) -> str:
    return f"[{c[0]:.4f}, {c[1]:.4f}]" if all(map(math.isfinite, c)) else "[n/a]"
