"""CLI: ``drumrheo calibrate SPEC`` (one grain/wall parameter of a drum spec fitted to a target
dynamic angle; each evaluation a run in the run store). Parsing and printing only: the work
is in harness.rheology.calibrate.

    drumrheo calibrate SPEC --param grains.friction --target-deg 23 --tol-deg 0.5
                      --bracket LO HI --out CAL.toml [--spec-out SPEC.toml] [--np N] [--json]
"""
from __future__ import annotations

import shlex
import sys
from pathlib import Path


def register(subparsers, bench_subparsers) -> None:
    p = subparsers.add_parser("calibrate", help="fit one spec parameter so that the drum's "
                                                "dynamic angle hits a target (scipy brentq)")
    p.add_argument("spec", type=Path, metavar="SPEC")
    p.add_argument("--param", default="grains.friction",
                   help="dotted spec field to fit (default grains.friction)")
    p.add_argument("--target-deg", type=float, default=23.0, help="dynamic angle (default 23)")
    p.add_argument("--tol-deg", type=float, default=0.5, help="tolerance (default 0.5)")
    p.add_argument("--stop-deg", type=float, default=None,
                   help="stop when |theta - target| <= this (default tol/2)")
    p.add_argument("--bracket", type=float, nargs=2, default=(0.15, 0.45), metavar=("LO", "HI"))
    p.add_argument("--step", type=float, default=1e-3, help="parameter resolution (1e-3)")
    p.add_argument("--max-evals", type=int, default=10)
    p.add_argument("--runs-dir", type=Path, default=Path("runs"))
    p.add_argument("--np", type=int, default=1, help="MPI ranks per run")
    p.add_argument("--out", type=Path, required=True, metavar="CAL.toml")
    p.add_argument("--spec-out", type=Path, default=None, metavar="SPEC.toml",
                   help="write the calibrated spec here")
    p.add_argument("--json", action="store_true", help="one JSON object at the end")
    p.set_defaults(func=cmd_calibrate)


def cmd_calibrate(args) -> int:
    from continuum.tools.errors import InputError
    from continuum.tools.io import atomic_write_text
    from harness.rheology.calibrate import calibrate, calibrated_spec
    from harness.dem.spec import load_spec
    if not args.spec.is_file():
        raise InputError("SPEC", str(args.spec), "an existing spec TOML file")
    base = load_spec(args.spec)
    cmd = "drumrheo calibrate " + " ".join(shlex.quote(a) for a in sys.argv[2:]) \
        if len(sys.argv) > 2 and sys.argv[1] == "calibrate" else ""
    cal = calibrate(base, args.param, args.target_deg, bracket=args.bracket, tol_deg=args.tol_deg,
                    stop_deg=args.stop_deg, step=args.step, runs_dir=args.runs_dir,
                    nprocs=args.np, out=args.out, progress=not args.json,
                    max_evals=args.max_evals, command=cmd)
    if args.spec_out is not None:
        atomic_write_text(args.spec_out, calibrated_spec(base, cal).to_toml())
    if args.json:
        from harness.cli import emit_json
        emit_json(cal.to_dict())
    else:
        print(f"{cal.param} = {cal.value:g}: theta = {cal.theta_deg:.2f} deg (target "
              f"{cal.target_deg} +- {cal.tol_deg}; converged {cal.converged}; "
              f"{len(cal.evaluations)} runs); {args.out}")
    return 0 if cal.converged else 3
