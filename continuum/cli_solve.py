"""``drumrheo continuum response``: the nonlinear time-domain solver, one result per frequency.

Registered by continuum/cli.py (``register(continuum_subparsers, bench_subparsers)``). Parses and
prints only; the numerics are in continuum.response / timestep / discretize. LayerParams and the
forcings are built (and validated: InputError -> exit 2) before any solver work.
Exit codes: 0 ok, 2 bad input, 3 solver failure or no periodic state within --max-periods.
"""
from __future__ import annotations

import argparse
import sys

from .tools.io import save_png, to_json


def _cells(text: str):
    if text == "auto":
        return "auto"
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be 'auto' or an integer, got {text!r}") from None


def register(continuum_subparsers, bench_subparsers=None) -> None:
    from .cli_args import add_layer_args
    p = continuum_subparsers.add_parser(
        "response", help="time-domain response (phase lag, amplitude ratio, harmonics) per frequency",
        description="Nonlinear time-domain solver of the coupled u_y/u_x mu(I) layer (BDF4 + Newton "
                    "on a graded finite-volume grid), run to its periodic steady state. One result "
                    "per frequency; compared with the closed-form linear response.")
    add_layer_args(p)
    p.add_argument("--freq", type=float, nargs="+", default=None,
                   help="forcing frequencies f [Hz], one solve each (or --spec / --run)")
    from .cli_law import add_law_args
    add_law_args(p)
    amp = p.add_mutually_exclusive_group()
    amp.add_argument("--amplitude-ratio", type=float,
                     help="base velocity amplitude as a fraction of u_top (default 1e-3)")
    amp.add_argument("--amplitude-velocity", type=float, help="base velocity amplitude V = 2 pi A f [m/s]")
    amp.add_argument("--amplitude-displacement", type=float, help="base displacement amplitude A [m]")
    p.add_argument("--phase", type=float, default=0.0,
                   help="phase phi_D of the base law x = A cos(2 pi f t + phi_D) [rad] (0)")
    s = p.add_argument_group("solver")
    s.add_argument("--cells", type=_cells, default="auto",
                   help="grid cells, or 'auto' (default: from tau and the amplitude; 120 up to tau ~ 2 "
                        "at small amplitude)")
    s.add_argument("--steps-per-period", type=_cells, default="auto",
                   help="time steps per period of the fastest sinusoid, or 'auto' (default: from tau "
                        "and the amplitude, 50-110 for tau <= 3, a <= 1)")
    s.add_argument("--method", choices=["bdf4", "bdf3", "bdf2"], default="bdf4",
                   help="BDF order (bdf4)")
    s.add_argument("--backend", choices=["numba", "numpy"], default="numba",
                   help="numba kernel or its plain-numpy twin (numba)")
    s.add_argument("--epsilon", type=float, default=0.0,
                   help="regularisation |gamma_dot| -> sqrt(|gamma_dot|^2 + eps^2) [1/s] (0: none)")
    s.add_argument("--accelerate", action="store_true",
                   help="extrapolate the slow mean-flow mode (3-10x fewer periods at finite amplitude; "
                        "agrees with the plain run to ~5e-5 rad, see SOLVER.md)")
    s.add_argument("--max-periods", type=int, default=5000,
                   help="give up (exit 3, converged=false) after this many periods (5000)")
    p.add_argument("--json", action="store_true", help="one JSON object per frequency")
    p.add_argument("--profiles", action="store_true", help="with --json: add depth profiles of lag and amplitude")
    p.add_argument("--plot", metavar="PNG", help="also plot the lag/amplitude depth profiles")
    p.set_defaults(func=_cmd_response)


def _cmd_response(args) -> int:
    import warnings

    from .cli_args import layer_from_args
    from .tools.errors import InputError, check_range
    from .params import BaseOscillation

    from .cli_law import run_law_command, uses_law
    if uses_law(args):
        if any(getattr(args, k) is not None for k in ("amplitude_ratio", "amplitude_velocity",
                                                        "amplitude_displacement")):
            raise InputError("amplitude", "--amplitude-*", "not with --spec/--run (the spec's "
                             "[[forcing.components]] give the amplitudes)")
        return run_law_command(args, "response")
    if not args.freq:
        raise InputError("freq", None, "--freq F [F ...], or --spec SPEC.toml, or --run RUN_DIR")
    layer = layer_from_args(args)                       # validates theta etc. first
    kw = {}
    if args.amplitude_velocity is not None:
        kw["velocity"] = args.amplitude_velocity
    elif args.amplitude_displacement is not None:
        kw["displacement"] = args.amplitude_displacement
    else:
        kw["ratio"] = 1e-3 if args.amplitude_ratio is None else args.amplitude_ratio
    check_range("phase", args.phase, None, None, unit="rad")
    forcings = [BaseOscillation(f, phase=args.phase, **kw) for f in args.freq]
    for fo in forcings:
        if not fo.velocity_amplitude(layer) > 0:
            raise InputError("amplitude", kw, "> 0", "zero amplitude: the phase lag is undefined")
    if not (isinstance(args.max_periods, int) and 2 <= args.max_periods <= 10 ** 6):
        raise InputError("max_periods", args.max_periods, "2 <= max_periods <= 1e6")
    from .response import check_solver_args, solve_response
    check_solver_args(args.cells, args.steps_per_period, args.method, args.backend, args.epsilon, 4 / 3)
    for fo in forcings:                                  # frequency range before any work
        t = float(layer.tau(fo.f))
        if not (1e-4 <= t <= 100):
            raise InputError("freq", fo.f, f"{1e-4 / layer.t_eta:.4g} <= f <= {100 / layer.t_eta:.4g} Hz "
                             f"(1e-4 <= tau <= 100, t_eta = {layer.t_eta:.4g} s)")

    from tqdm import tqdm
    from .bdf import SolverError
    from .cli_args import material_from_args
    mat = material_from_args(args)
    band_layers = None
    nb = args.band_samples
    if nb is not None and (mat is None or not 2 <= nb <= 10000):
        raise InputError("band_samples", nb, "2 <= band_samples <= 10000, with --material FILE")
    if mat is not None:
        from .material import sample_layers
        band_layers, dropped = sample_layers(mat, layer, args.band_samples)
    results, failed = [], []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        for fo in tqdm(forcings, desc="continuum response", unit="f", file=sys.stderr,
                       disable=len(forcings) < 3 or None):
            try:
                r = solve_response(layer, fo, cells=args.cells, steps_per_period=args.steps_per_period,
                                   method=args.method, backend=args.backend, eps_phys=args.epsilon,
                                   max_periods=args.max_periods, on_fail="warn",
                                   accelerate=args.accelerate)
            except SolverError as exc:
                print(f"drumrheo: solver error at f = {fo.f:g} Hz: {exc}", file=sys.stderr)
                failed.append(fo.f)
                continue
            results.append(r)
            if not r.converged:
                failed.append(fo.f)
            d = r.to_dict(profiles=args.profiles)
            if band_layers is not None:       # the same solve for laws from the material's uncertainty
                d.update(_band(band_layers, fo, args, mat, dropped))
                r.phase_lag_band = d["phase_lag_band"]
            if args.json:
                print(to_json(d), flush=True)
    for w in caught:
        print(f"drumrheo: warning: {w.message}", file=sys.stderr)
    if not args.json:
        _print_table(layer, results)
    if args.plot and results:
        _plot(args.plot, results)
        print(f"plot: {args.plot}", file=sys.stderr)
    if failed:
        print(f"drumrheo: no converged periodic state for f = {', '.join(f'{f:g}' for f in failed)} Hz "
              f"(see converged=false; raise --max-periods or refine)", file=sys.stderr)
        return 3
    return 0


def _band(layers, fo, args, mat, dropped) -> dict:
    from .bdf import SolverError
    from .tools.errors import InputError
    from .material import band
    from .response import solve_response
    lags, amps, failed = [], [], 0
    for lay in layers:
        try:
            r = solve_response(lay, fo, cells=args.cells, steps_per_period=args.steps_per_period,
                               method=args.method, backend=args.backend, eps_phys=args.epsilon,
                               max_periods=args.max_periods, on_fail="raise", accelerate=args.accelerate)
        except (SolverError, InputError):
            failed += 1
            continue
        lags.append(r.phase_lag_rad)
        amps.append(r.amplitude_ratio)
    return {"phase_lag_band": band(lags), "amplitude_ratio_band": band(amps), "band_used": len(lags),
            "band_dropped_no_flow": dropped, "band_failed": failed, "band_source": mat.band_source,
            "material": mat.name}


def _print_table(layer, results) -> None:
    print(f"time-domain response of the mu(I) layer: phi = {layer.phi:g} (P = phi rho_p g z cos theta), "
          f"theta = {layer.theta_deg:g} deg, I* = {layer.i_star:.4g}, u_top = {layer.u_top:.4g} m/s, "
          f"t_eta = {layer.t_eta:.4g} s")
    if results:
        r0 = results[0]
        print(f"amplitude = {r0.amplitude_over_u_top:.4g} u_top, {r0.method}, "
              f"{r0.steps_per_period} steps/period, backend {r0.backend}")
    print(f"{'f [Hz]':>9} {'tau':>8} {'dphi [rad]':>11} {'closed form':>11} {'|R|':>9} "
          f"{'|3rd|/|1st|':>11} {'du_top/u':>10} {'cells':>5} {'periods':>7} {'conv':>4} {'wall [s]':>8}")
    for r in results:
        print(f"{r.f:9.4g} {r.tau:8.4g} {r.phase_lag_rad:11.6f} {r.closed_form_phase_lag_rad:11.6f} "
              f"{r.amplitude_ratio:9.5f} {r.harmonics.get('x3_over_x1', float('nan')):11.3e} "
              f"{r.delta_u_top_rel:10.3e} {r.cells:5d} {r.periods:7d} {'yes' if r.converged else 'NO':>4} "
              f"{r.wall_s:8.3f}")


def _plot(path, results) -> None:
    from .tools.figures import pyplot
    plt = pyplot()
    import numpy as np
    from . import linear
    fig, ax = plt.subplots(1, 2, figsize=(10, 4.5), sharey=True)
    s = np.linspace(0.0, 1.0, 201)
    for i, r in enumerate(results):
        ax[0].plot(r.lag_profile, r.s_nodes, color=f"C{i % 10}", label=f"f = {r.f:g} Hz, tau = {r.tau:.3g}")
        ax[1].plot(r.amp_profile, r.s_nodes, color=f"C{i % 10}")
        ax[0].plot(linear.phase_lag_profile(s, r.tau), s, "k:", lw=1)
        ax[1].plot(np.abs(linear.profile(s, r.tau)), s, "k:", lw=1)
    ax[0].plot([], [], "k:", lw=1, label="closed form (linear)")
    ax[0].invert_yaxis()
    ax[0].set_xlabel("phase lag behind the base [rad]")
    ax[0].set_ylabel("s = z/h (0 = free surface)")
    ax[1].set_xlabel("|u_x| / |u_base| (first harmonic)")
    ax[0].legend(fontsize=7)
    fig.suptitle("time-domain solver: depth profiles of the x response")
    fig.tight_layout()
    save_png(fig, path)
