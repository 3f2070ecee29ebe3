"""``drumrheo continuum ...`` commands (and ``drumrheo bench continuum``).

This module only parses and prints; the numerics live in params / linear / response / periodic.
Never imports ``harness``. Solver and sweep commands are registered by ``cli_solve`` and
``cli_sweep``; the options they share are in ``cli_args``.
"""
from __future__ import annotations

import sys

from .cli_args import add_layer_args, emit as _emit, layer_from_args, material_from_args
from .tools.io import save_png


# ---- continuum linear -----------------------------------------------------------------------
def _cmd_linear(args) -> int:
    import numpy as np
    from . import linear
    taus = args.tau
    rows = []
    for t in taus:
        rows.append({"tau": t, "phase_lag_rad": float(linear.phase_lag(t)),
                     "amplitude_ratio": float(linear.amplitude_ratio(t)),
                     "linear_regime_rad": linear.linear_regime_slope() * t})
    if args.json:
        for r in rows:
            _emit(r)
    else:
        print("exact linear response of the mu(I) layer (closed form, 1/0F1(;2/3;8 pi i tau/9))")
        print(f"{'tau':>10} {'dphi [rad]':>12} {'|R|':>10} {'4 pi tau/3':>12}")
        for r in rows:
            print(f"{r['tau']:10.4g} {r['phase_lag_rad']:12.6f} {r['amplitude_ratio']:10.6f} "
                  f"{r['linear_regime_rad']:12.6f}")
    if args.plot:
        _plot_linear(args.plot, np.asarray(taus, dtype=float))
        print(f"plot: {args.plot}", file=sys.stderr)
    return 0


def _plot_linear(path: str, taus) -> None:
    import numpy as np
    from .tools.figures import pyplot
    plt = pyplot()
    from . import linear
    t = np.logspace(-3, 1.5, 400)
    fig, ax = plt.subplots(1, 3, figsize=(13, 4))
    ax[0].loglog(t, linear.phase_lag(t), "k-", label="mu(I) layer (exact)")
    ax[0].loglog(t, linear.linear_regime_slope() * t, "k--", label="linear regime 4 pi tau/3")
    tl = t[t >= 0.3]
    ax[0].loglog(tl, linear.large_tau_phase_lag(tl), "C1:", label="(4/3)sqrt(pi tau) - pi/24")
    ax[0].set_xlabel("tau = t_eta / t_f"); ax[0].set_ylabel("phase lag [rad]"); ax[0].legend(fontsize=8)
    ax[1].semilogx(t, linear.amplitude_ratio(t), "k-"); ax[1].set_xlabel("tau"); ax[1].set_ylabel("|R| surface/base")
    s = np.linspace(0, 1, 201)
    for tt in (taus if len(taus) else [0.1, 1.0]):
        ax[2].plot(np.abs(linear.profile(s, tt)), s, label=f"|u_x|/U_b, tau={tt:g}")
        ax[2].plot(linear.phase_lag_profile(s, tt) / np.pi, s, "--", label=f"lag/pi, tau={tt:g}")
    ax[2].invert_yaxis(); ax[2].set_ylabel("s = z/h (0 = surface)"); ax[2].legend(fontsize=7)
    fig.suptitle("linear response (independent of phi, d, h: depends on tau only)")
    fig.tight_layout()
    save_png(fig, path)


# ---- continuum steady -----------------------------------------------------------------------
def _cmd_steady(args) -> int:
    layer = layer_from_args(args)
    out = layer.summary()
    lo, hi = layer.admissible_theta_deg
    out.update({"theta_min_deg": lo, "theta_max_deg": hi})
    mat = material_from_args(args)
    if mat is not None:
        out.update(steady_bands(layer, mat, n_samples=args.band_samples))
    if args.json:
        _emit(out)
    else:
        print(f"steady (Bagnold) state, phi = {layer.phi:g}")
        for k, v in out.items():
            print(f"  {k:>14} = {v:.6g}")
    return 0


def steady_bands(layer, mat, n_samples: int = 200) -> dict:
    """95 % bands of the steady state's I*, u_top, t_eta, C over laws sampled from the material's
    uncertainty (samples without steady flow at this theta are dropped and counted)."""
    from .tools.errors import InputError
    from .material import band
    vals = {"i_star": [], "u_top": [], "t_eta": [], "C": []}
    dropped = 0
    samples = mat.samples(n_samples)
    for s_ in samples:
        try:
            lay = mat.layer(layer.theta_deg, layer.h, d=layer.d, g=layer.g, law=s_)
        except InputError:
            dropped += 1
            continue
        for k in vals:
            vals[k].append(getattr(lay, k))
    out = {f"{k}_band": band(v) for k, v in vals.items()}
    out.update({"material": mat.name, "material_file": mat.path, "band_source": mat.band_source,
                "band_samples": len(samples), "band_dropped_no_flow": dropped, "band_level": 0.95})
    return out


def register(subparsers, bench_subparsers) -> None:
    p = subparsers.add_parser("continuum", help="the mu(I) layer: steady state, linear response, solvers, sweep")
    csub = p.add_subparsers(dest="continuum_command", metavar="SUBCOMMAND")
    csub.required = True

    pl = csub.add_parser("linear", help="exact small-amplitude response from the closed form")
    pl.add_argument("--tau", type=float, nargs="+", required=True, help="tau = t_eta / t_f values")
    pl.add_argument("--json", action="store_true", help="one JSON object per tau")
    pl.add_argument("--plot", metavar="PNG", help="also write delta_phi(tau), |R|(tau) and the depth profiles")
    pl.set_defaults(func=_cmd_linear)

    ps = csub.add_parser("steady", help="steady Bagnold state: I*, C, u_top, t_eta, admissible theta")
    add_layer_args(ps)
    ps.add_argument("--band-samples", type=int, default=200,
                    help="with --material: laws sampled for the 95%% bands of I*, u_top, t_eta (200)")
    ps.add_argument("--json", action="store_true")
    ps.set_defaults(func=_cmd_steady)

    from . import cli_drum, cli_solve, cli_sweep
    cli_drum.register(csub)
    cli_solve.register(csub, bench_subparsers)
    cli_sweep.register(csub, bench_subparsers)
