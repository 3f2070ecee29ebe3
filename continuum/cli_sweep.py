"""``drumrheo continuum sweep | collapse | fit | periodic`` and ``drumrheo bench continuum``.

Registered by continuum/cli.py: ``register(continuum_subparsers, bench_subparsers)``.
Only parsing and printing here; numerics in periodic / sweep / fit / collapse / bench.
"""
from __future__ import annotations

import os

import numpy as np

from .tools.errors import InputError

from .cli_args import emit as _emit
from .params import G

DEFAULT_OUT = os.path.join("runs", "continuum", "sweep")
CASES = {"linear": "small amplitude (a -> 0)", "0.1": "A = 0.1 u_top",
         "disp:1e-4": "fixed displacement A = 0.1 mm"}




def _cells(text):
    """--cells: an integer or 'auto' (the grid chosen per point from tau)."""
    if text == "auto":
        return "auto"
    try:
        return int(text)
    except ValueError:
        import argparse
        raise argparse.ArgumentTypeError(f"cells must be an integer or 'auto', got {text!r}") from None


def _tag(amplitude: str) -> str:
    return "amp_" + str(amplitude).replace(":", "_").replace(".", "p")


def _grid_from_args(args) -> dict | None:
    if getattr(args, "quick", False):
        return {"d": [2e-3], "theta_deg": [20.0, 23.0, 26.0], "h": [10e-3],
                "mu_s": [0.33, 0.38], "mu_2": [0.6]}
    return None


def _dask_handle(args):
    """--executor dask: --scheduler ADDRESS or a LocalCluster of --workers; --executor slurm:
    Dask workers as Slurm jobs (dask-jobqueue SLURMCluster). None for the local pool."""
    kind = getattr(args, "executor", "local") or "local"
    if kind == "local":
        return None
    from . import param_sweep as S
    from .tools.cluster import dask_client
    return dask_client(args.scheduler, n_workers=args.workers,
                       cluster="slurm" if kind == "slurm" else "local",
                       partition=args.partition, account=args.account,
                       walltime=args.time_limit, worker_setup=S._limit_blas_threads,
                       log_directory=os.path.join(args.out, "dask-slurm"))


def run_case(amplitude, args, out_dir):
    """Plan + run (resumable) + write CSV for one amplitude case; returns (plan, result, csv)."""
    from . import param_sweep as S
    plan = S.plan_sweep(grid=_grid_from_args(args), freq_mode=args.freq_mode, n_freq=args.n_freq,
                        amplitude=amplitude, phi=args.phi)
    handle = _dask_handle(args)
    try:
        res = S.run_sweep(plan, n_cells=args.cells, nt=args.nt, workers=args.workers,
                          dedup=args.dedup, out_dir=out_dir, progress=True,
                          executor=handle.client.get_executor() if handle else None)
    finally:
        if handle is not None:
            handle.close()
    csv = os.path.join(out_dir, _tag(amplitude) + ".csv")
    meta = {**plan.settings, "n_cells": args.cells, "nt": args.nt, "dedup": args.dedup,
            "drops": S.drop_summary(plan), "wall_s": res["wall_s"]}
    S.write_table(csv, res["table"], meta)
    return plan, res, csv


def _cmd_sweep(args) -> int:
    from . import param_sweep as S
    from .collapse import collapse_stats
    os.makedirs(args.out, exist_ok=True)
    plan, res, csv = run_case(args.amplitude, args, args.out)
    drops = S.drop_summary(plan)
    st = collapse_stats(res["table"], res["columns"])
    summary = {"amplitude": args.amplitude, "freq_mode": args.freq_mode, "curves": plan.n_curves,
               "solved_curves": res["n_solved_curves"], "dropped": drops["dropped"],
               "dropped_below_atan_mu_s": drops["below_atan_mu_s"],
               "dropped_above_atan_mu_2": drops["above_atan_mu_2"], "combinations": drops["total"],
               "points": int(res["table"].shape[0]), "failed_points": res["n_failed_points"],
               "wall_s": res["wall_s"], "workers": args.workers, "executor": args.executor,
               "resumed_chunks": res["resumed_chunks"],
               "max_abs_dev_from_linear_rad": st["max_abs_dev_rad"], "csv": csv, "phi": args.phi}
    if args.json:
        _emit(summary)
    else:
        print(f"sweep ({args.amplitude}, {args.freq_mode} frequencies, phi = {args.phi:g}): "
              f"{plan.n_curves} curves kept of {drops['total']} combinations; dropped "
              f"{drops['dropped']} ({drops['below_atan_mu_s']} with theta <= atan mu_s, "
              f"{drops['above_atan_mu_2']} with theta >= atan mu_2)")
        print(f"  {summary['points']} points, {summary['failed_points']} failed, "
              f"{res['wall_s']:.1f} s on {args.workers} workers (shared machine), "
              f"max |dphi - linear| over tau 0.01-3: {st['max_abs_dev_rad']:.3g} rad")
        print(f"  table: {csv}")
    return 0 if res["n_failed_points"] == 0 else 3     # 3: a failed computation


def _cmd_collapse(args) -> int:
    from . import param_sweep as S
    from .collapse import collapse_stats, plot_collapse
    os.makedirs(args.out, exist_ok=True)
    cases = []
    rows = []
    for amp in args.amplitudes:
        csv = os.path.join(args.out, _tag(amp) + ".csv")
        if os.path.exists(csv) and not args.recompute:
            tab, cols, meta = S.read_table(csv)
        else:
            plan, res, csv = run_case(amp, args, args.out)
            tab, cols = res["table"], res["columns"]
        label = CASES.get(amp, f"amplitude {amp}")
        cases.append((label, tab, cols))
        st = collapse_stats(tab, cols)
        rows.append({"amplitude": amp, "label": label, "curves": int(len(set(tab[:, 0]))), **st,
                     "csv": csv})
    png = args.png or os.path.join(args.out, "collapse.png")
    plot_collapse(cases, png, phi=args.phi)
    for r in rows:
        r["png"] = png
        if args.json:
            _emit(r)
        else:
            print(f"{r['label']:>34}: {r['curves']} curves, max |dphi - closed form| over tau "
                  f"0.01-3 = {r['max_abs_dev_rad']:.3g} rad (rel {r['max_rel_dev']:.3g}) at tau = "
                  f"{r['tau_of_max_dev']:.3g}, {r['failed_points']} failed points")
    if not args.json:
        print(f"plot: {png}")
    return 0


def _cmd_fit(args) -> int:
    import numpy as np
    from .tools.errors import InputError
    from .fit import fit_mu
    if args.csv:
        f, dphi, err = read_fit_csv(args.csv)
    else:
        if not (args.freq and args.dphi and args.dphi_err):
            missing = [o for o, v in (("--freq", args.freq), ("--dphi", args.dphi),
                                      ("--dphi-err", args.dphi_err)) if not v]
            raise InputError(" ".join(missing), "missing",
                             "--freq, --dphi and --dphi-err (or --csv FILE with rows f,dphi,err)")
        f, dphi = np.asarray(args.freq), np.asarray(args.dphi)
        err = np.asarray(args.dphi_err if len(args.dphi_err) > 1 else args.dphi_err * len(f))
    r = fit_mu(f, dphi, err, args.u_top, args.theta, g=args.g, model=args.model, rel_cut=args.rel_cut,
               n_boot=args.n_boot)
    out = r.as_dict()
    if args.plot:
        from .collapse import plot_fit
        plot_fit(f, dphi, err, r, args.u_top, args.theta, args.plot)
        out["png"] = args.plot
    if args.json:
        _emit(out)
    else:
        print(f"mu = {r.mu:.5f} +- {r.mu_err:.5f} ({r.model}; {r.n_used} points, tau <= {r.tau_max:.3g}, "
              f"chi2_red = {r.chi2_red:.2f}, bootstrap +- {r.mu_err_boot if r.mu_err_boot else float('nan'):.5f})")
    return 0


def _cmd_periodic(args) -> int:
    from .cli_args import layer_from_args
    from .cli_law import run_law_command, uses_law
    from .tools.errors import InputError
    from .params import BaseOscillation
    from .periodic import periodic_response
    if args.nt != "auto":                       # one clear line, before any work
        try:
            nt = int(args.nt)
        except (TypeError, ValueError):
            nt = None
        if nt is None or nt < 4 or nt % 2:
            raise InputError("nt", args.nt, "an even integer >= 4, or 'auto'")
        args.nt = nt
    if uses_law(args):
        if args.amplitude_ratio is not None:
            raise InputError("amplitude_ratio", args.amplitude_ratio, "not with --spec/--run (the "
                             "spec's [[forcing.components]] give the amplitudes)")
        return run_law_command(args, "periodic")
    if not args.freq:
        raise InputError("freq", None, "--freq F [F ...], or --spec SPEC.toml, or --run RUN_DIR")
    if args.amplitude_ratio is None:
        args.amplitude_ratio = 0.1
    layer = layer_from_args(args)
    for f in args.freq:
        fo = BaseOscillation(f=f, ratio=args.amplitude_ratio)
        d = periodic_response(layer, fo, n_cells=args.cells, nt=args.nt)
        if args.json:
            _emit(d)
        else:
            print(f"f = {f:g} Hz  tau = {d['tau']:.4g}  dphi = {d['phase_lag_rad']:.6f} rad  "
                  f"|R| = {d['amplitude_ratio']:.5f}  du_top/u_top = {d['du_top_rel']:.4g}  "
                  f"3rd harmonic = {d['harmonic3_rel']:.3g}  (Nt = {d['nt']})")
    return 0


def _cmd_bench(args) -> int:
    from .bench import SECTIONS, run_bench
    from .tools.errors import InputError
    if not (isinstance(args.workers, int) and 1 <= args.workers <= 64):       # before any work
        raise InputError("workers", args.workers, "an integer 1 <= workers <= 64")
    secs = [x.strip() for x in args.sections.split(",")] if args.sections else None
    if secs is not None and (not secs or any(x not in SECTIONS for x in secs)):
        raise InputError("sections", args.sections, "a comma list of " + ", ".join(SECTIONS))
    summary = run_bench(quick=args.quick, out_dir=args.out, workers=args.workers,
                        verbose=not args.json, sections=secs)
    if args.json:
        _emit(summary)
    return 0


def read_fit_csv(path):
    """Rows ``f,dphi,dphi_err`` (``#`` comments; one header row of those names allowed).
    Anything else is an InputError naming the file, the row and what was found."""
    try:
        text = open(path, encoding="utf-8").read()
    except UnicodeDecodeError as exc:
        raise InputError("--csv", str(path), "a UTF-8 CSV of rows f,dphi,dphi_err",
                         f"byte {exc.start} is not UTF-8") from None
    except OSError as exc:
        raise InputError("--csv", str(path), "a readable CSV of rows f,dphi,dphi_err",
                         exc.strerror or str(exc)) from None
    rows = []
    for i, line in enumerate(text.splitlines(), 1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        cells = [c.strip() for c in s.split(",")]
        if not rows and [c.lower() for c in cells] == ["f", "dphi", "dphi_err"]:
            continue                                      # the header row
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            raise InputError("--csv", str(path), "rows of three numbers f,dphi,dphi_err "
                             "(one header row 'f,dphi,dphi_err' allowed)",
                             f"row {i}: {s[:60]!r}") from None
        if len(vals) != 3 or not all(np.isfinite(vals)):
            raise InputError("--csv", str(path), "rows of three finite numbers f,dphi,dphi_err",
                             f"row {i}: {s[:60]!r}")
        rows.append(vals)
    if len(rows) < 2:
        raise InputError("--csv", str(path), "at least 2 rows f,dphi,dphi_err",
                         f"{len(rows)} row(s)")
    d = np.asarray(rows)
    return d[:, 0], d[:, 1], d[:, 2]


def _sweep_args(p, amplitude_default=True):
    p.add_argument("--freq-mode", choices=("physical", "tau"), default="physical",
                   help="physical: 10 log-spaced f in 0.5-4 Hz per curve (default); tau: 10 log-spaced "
                        "tau in 0.01-3")
    p.add_argument("--n-freq", type=int, default=10, help="frequencies per curve (10)")
    p.add_argument("--cells", type=_cells, default="auto",
                   help="grid cells, or 'auto' (default): per point from tau and a (the time-domain "
                        "solver's rule, response.auto_cells; 120 up to tau ~ 2 at small amplitude)")
    p.add_argument("--nt", type=int, default=8, help="collocation times per period (8)")
    p.add_argument("--workers", type=int, default=2, help="processes / Dask workers (2)")
    p.add_argument("--executor", choices=("local", "dask", "slurm"), default="local",
                   help="local process pool (default); dask (--scheduler or a LocalCluster); "
                        "slurm (Dask workers as Slurm jobs)")
    p.add_argument("--scheduler", default=None, help="dask: address of a running scheduler")
    p.add_argument("--partition", default=None, help="slurm: partition")
    p.add_argument("--time-limit", default=None, help="slurm: worker job time limit")
    p.add_argument("--account", default=None, help="slurm: account")
    p.add_argument("--dedup", action="store_true",
                   help="solve each distinct scaled (theta, mu_s, mu_2, tau, a) point once")
    p.add_argument("--phi", type=float, default=0.6, help="solid fraction in P (0.6)")
    p.add_argument("--quick", action="store_true", help="a 6-curve grid (smoke test)")
    p.add_argument("--out", default=DEFAULT_OUT, help=f"output folder ({DEFAULT_OUT})")
    p.add_argument("--json", action="store_true", help="one JSON object per line")


def register(subparsers, bench_subparsers=None) -> None:
    p = subparsers.add_parser("sweep", help="the paper's parameter sweep of response curves (resumable)")
    _sweep_args(p)
    p.add_argument("--amplitude", default="linear",
                   help="'linear' (a -> 0), a fraction of u_top (e.g. 0.1), or 'disp:<A in m>' (linear)")
    p.set_defaults(func=_cmd_sweep)

    p = subparsers.add_parser("collapse", help="collapse plot delta_phi vs t_eta/t_f (PNG)")
    _sweep_args(p)
    p.add_argument("--amplitudes", nargs="+", default=list(CASES),
                   help="cases (default: linear 0.1 disp:1e-4)")
    p.add_argument("--png", default=None, help="output PNG (<out>/collapse.png)")
    p.add_argument("--recompute", action="store_true", help="ignore existing tables")
    p.set_defaults(func=_cmd_collapse)

    p = subparsers.add_parser("fit", help="fit mu from a measured delta_phi(f) (linear regime)")
    p.add_argument("--freq", type=float, nargs="+", help="frequencies [Hz]")
    p.add_argument("--dphi", type=float, nargs="+", help="phase lags [rad]")
    p.add_argument("--dphi-err", type=float, nargs="+", help="errors [rad] (one value = all)")
    p.add_argument("--csv", default=None, help="CSV with columns f, dphi, dphi_err (instead)")
    p.add_argument("--u-top", type=float, required=True, help="surface speed u_top [m/s]")
    p.add_argument("--theta", type=float, required=True, help="inclination [deg]")
    p.add_argument("--g", type=float, default=G)
    p.add_argument("--model", choices=("linear", "closed_form"), default="linear")
    p.add_argument("--rel-cut", type=float, default=0.03,
                   help="linear regime: tau where the closed form departs rel-cut from linear (0.03)")
    p.add_argument("--n-boot", type=int, default=200, help="bootstrap resamples (200)")
    p.add_argument("--plot", default=None, help="PNG of the fit")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_fit)

    p = subparsers.add_parser("periodic", help="finite-amplitude periodic state (harmonic balance)")
    from .cli_args import add_layer_args
    add_layer_args(p)
    p.add_argument("--freq", type=float, nargs="+", default=None,
                   help="frequencies [Hz], one solve each (or --spec / --run)")
    from .cli_law import add_law_args
    add_law_args(p)
    p.add_argument("--amplitude-ratio", type=float, default=None, help="base velocity / u_top (0.1)")
    p.add_argument("--cells", type=_cells, default="auto",
                   help="grid cells, or 'auto' (default: from tau and the amplitude, see SOLVER.md)")
    p.add_argument("--nt", default="auto", help="collocation times (even) or 'auto' (default)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--profiles", action="store_true", help="with --spec/--run and --json: depth profiles")
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="with --spec/--run: delta_phi per component (band, closed form) and depth profiles")
    p.set_defaults(func=_cmd_periodic)

    if bench_subparsers is not None:
        b = bench_subparsers.add_parser("continuum", help="continuum solvers: work-precision and sweep times")
        b.add_argument("--json", action="store_true", help="also print one summary JSON object")
        b.add_argument("--quick", action="store_true", help="fewer repeats / configurations / sweep subset")
        b.add_argument("--workers", type=int, default=2)
        b.add_argument("--sections", default=None,
                       help="comma list of work_precision, cold_start, finite_defaults, finite_curve, "
                            "sweeps, drum (default: these), grid_error, cross_talk (the solver "
                            "docs' tables)")
        b.add_argument("--out", default=os.path.join("runs", "bench", "continuum"))
        b.set_defaults(func=_cmd_bench)
