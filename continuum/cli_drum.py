"""``drumrheo continuum drum``: the drum's axial response on its cross-section (parse and print).

The numerics are in ``drum_axial`` (the solver, the base state) and ``drum_closures`` (dem,
local, nonlocal). The base state is one file the harness writes (``drum_base.npz``):
``--base FILE`` names it, ``--run RUN_DIR`` takes ``RUN_DIR/post/drum_base.npz``
(``drumrheo drum-continuum RUN_DIR ...`` writes it there).
"""
from __future__ import annotations

import sys
from pathlib import Path

from .cli_args import emit

RUN_BASE = Path("post") / "drum_base.npz"


def register(continuum_subparsers) -> None:
    from .drum_closures import LAWS
    p = continuum_subparsers.add_parser(
        "drum", help="the drum's axial response on its cross-section (dem | local | nonlocal)",
        description="Linear axial response of the drum's cross-section (P1 finite elements on "
                    "the filled half-disc, continuum/DRUM_AXIAL.md) on a DEM run's base state, "
                    "with one closure for the viscosity. One result per frequency: the top "
                    "layer's lag behind the drum (central 60 %% of the chord, top d).")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", metavar="RUN_DIR", help=f"a drum run with {RUN_BASE}")
    src.add_argument("--base", metavar="FILE.npz", help="a base state file (drum_base.npz)")
    p.add_argument("--law", choices=LAWS, required=True, help="the viscosity closure")
    p.add_argument("--material", metavar="FILE", help="material file (local; nonlocal's local law)")
    p.add_argument("--freq", type=float, nargs="+", help="frequencies [Hz] (default: the base "
                   "state's forced frequencies)")
    p.add_argument("--fluidity", choices=["material", "hk-glass"], default="material",
                   help="nonlocal: the material file's mu(I) inverted, or Henann & Kamrin's glass "
                        "beads (mu_s 0.3819, b 0.9377) (material)")
    p.add_argument("--A", type=float, default=None, help="nonlocal amplitude A (0.48, Henann & Kamrin)")
    p.add_argument("--wall", choices=["zero", "flux"], default="zero",
                   help="nonlocal: g = 0 on the drum's wall, or zero flux (zero)")
    p.add_argument("--rigid-gd", type=float, default=0.0, metavar="RATE",
                   help="the bed explicit: rigid (eta the cap; nonlocal: g = 0) where the measured "
                        "|gamma_dot| < RATE [1/s] (0: the cap only)")
    p.add_argument("--pressure", choices=["measured", "lithostatic"], default="measured",
                   help="local: the DEM's measured P when the base state has it (measured)")
    p.add_argument("--out", metavar="DIR", help="write the maps (npz and PNG) here")
    p.add_argument("--json", action="store_true", help="one JSON object per frequency")
    p.set_defaults(func=_cmd_drum)


def _load_base(args):
    from .drum_axial import BaseState
    from .tools.errors import InputError
    path = Path(args.base) if args.base else Path(args.run) / RUN_BASE
    if not path.is_file():
        if args.run:
            raise InputError("--run", args.run, f"a drum run with {RUN_BASE} (written by "
                             "drumrheo drum-continuum RUN_DIR)", "missing")
        raise InputError("--base", args.base, "an existing drum_base.npz", "missing")
    return BaseState.load(path), path


def _cmd_drum(args) -> int:
    import numpy as np
    from .drum_closures import closure_response, fluidity_from
    from .tools.errors import InputError
    from .cli_args import material_from_args
    base, path = _load_base(args)
    mat = material_from_args(args)
    freqs = args.freq
    if freqs is None:
        freqs = [float(f) for f in np.atleast_1d(base.extra.get("forcing_f", []))]
        if not freqs:
            raise InputError("--freq", "missing", "frequencies [Hz] (the base state names none)")
    for f in freqs:                # from the base state (the option's own range: ranges.py)
        if not (np.isfinite(f) and 0 < f <= 1000):
            raise InputError("--freq", f, "0 < f <= 1000 [Hz]")
    fl = fluidity_from(mat, A=args.A, form=args.fluidity) if args.law == "nonlocal" else None
    t_eta = base.extra.get("t_eta")
    out = closure_response(base, args.law, freqs, material=mat, fluidity=fl, wall=args.wall,
                           pressure=args.pressure, t_eta=None if t_eta is None else float(t_eta),
                           maps=bool(args.out), rigid_gd=args.rigid_gd)
    if args.out:
        from .drum_maps import write_maps
        files = write_maps(Path(args.out), out, base, title=f"{path.name}: {args.law}")
        print(f"maps: {', '.join(str(f) for f in files)}", file=sys.stderr)
    for r in out["rows"]:
        r.pop("w", None)
    if args.json:
        for r in out["rows"]:
            emit(r)
    else:
        print(f"drum cross-section, closure {args.law} ({out['closure']['eta']}), "
              f"{out['rows'][0]['n_cells']} cells, base {path}")
        print(f"{'f [Hz]':>8} {'tau':>8} {'dphi [rad]':>11} {'|w|/W':>8}")
        for r in out["rows"]:
            tau = "" if r["tau"] is None else f"{r['tau']:.4f}"
            print(f"{r['f']:8.4g} {tau:>8} {r['phase_lag_rad']:11.4f} {r['amplitude_ratio']:8.4f}")
    return 0
