"""``--spec SPEC.toml`` / ``--run RUN_DIR`` / ``--material FILE`` for ``continuum response`` and
``continuum periodic``: the DEM's own superposed forcing on the DEM's layer.

Parses and prints only (numerics: continuum.superposed, inputs: continuum.dem_input,
continuum.material). ``--json`` prints one object per forcing component with the contract keys
``f, tau, a, phase_lag_rad, amplitude_ratio, u_top, t_eta`` (+ ``phase_lag_band`` with a material
file) and more (f_solved, phase, harmonic3_rel, closed form, the law's mean-flow change ...).
Exit codes: 0 ok, 2 bad input (before any work), 3 solver failure / no periodic state.
"""
from __future__ import annotations

import sys


def add_law_args(p) -> None:
    g = p.add_argument_group("the DEM's forcing (instead of --freq)")
    src = g.add_mutually_exclusive_group()
    src.add_argument("--spec", metavar="SPEC.toml", default=None,
                     help="a DEM spec: its [[forcing.components]] (superposed sinusoids) and, for an "
                          "inclined layer, its theta and depth h")
    src.add_argument("--run", metavar="RUN_DIR", default=None,
                     help="a DEM run folder: its spec's forcing and its MEASURED theta, h, u_top, d "
                          "(flow_state.json, results.h5 attribute flow_state, or tracks.h5 "
                          "attribute flow); the continuum is then scaled with the measured u_top")
    g.add_argument("--record", type=float, default=None,
                   help="record length [s] for incommensurate frequencies (each snapped to a multiple "
                        "of 1/record; default: the spec's schedule.record when needed)")
    g.add_argument("--band-samples", type=int, default=None,
                   help="with --material: laws sampled for phase_lag_band (default 40)")


def uses_law(args) -> bool:
    return bool(getattr(args, "spec", None) or getattr(args, "run", None))


def _emit(obj) -> None:
    from .tools.io import to_json
    print(to_json(obj), flush=True)


def run_law_command(args, solver: str) -> int:
    """The --spec / --run path of ``continuum response`` (solver "response") and ``periodic``."""
    from .bdf import SolverError
    from .cli_args import layer_from_args, material_from_args
    from .dem_input import law_from_doc, law_from_run
    from .tools.errors import InputError, check_range
    from .params import BaseLaw
    from .periodic import ConvergenceError
    from .superposed import scaled_law, solve_law, with_band

    if getattr(args, "freq", None):
        raise InputError("freq", args.freq, "either --freq or --spec/--run, not both")
    # the spec is read by the harness's one spec parser; drumrheo hands its continuum input
    # over (harness.dem.spec.Spec.continuum_input) as args.continuum_input
    doc = getattr(args, "continuum_input", None)
    if args.run:
        di = law_from_run(args.run, spec_doc=doc)
    elif doc is None:
        raise InputError("--spec", str(args.spec), "a spec read through the drumrheo command "
                         "(the continuum does not parse specs)")
    else:
        di = law_from_doc(doc, str(args.spec), {"spec": str(args.spec)})
    law = di.law
    if args.record is not None:
        check_range("record", args.record, 0.0, 1e6, unit="s")
        law = BaseLaw(law.components, record=args.record)
    base = {"theta": di.theta_deg, "h": di.h, "d": di.d}
    u_top, estimator = None, "the law (Bagnold)"
    if di.measured:
        base.update(theta=di.measured["theta_deg"], h=di.measured["h"], d=di.measured["d"])
        u_top = di.measured["u_top"]
        estimator = di.measured.get("u_top_estimator", "unnamed")
    if di.scene != "layer" and not di.measured and (args.theta is None or args.h is None):
        raise InputError("theta" if args.theta is None else "h", None,
                         "--theta DEG and --h H with a drum spec (or --run RUN_DIR with its measured "
                         "flow state)", "a drum spec states no layer inclination or thickness")
    layer = layer_from_args(args, base)
    mat = material_from_args(args)
    nb = args.band_samples
    if nb is not None and mat is None:
        raise InputError("band_samples", nb, "used with --material FILE only")
    kw = {"solver": solver, "u_top": u_top, "cells": args.cells}
    if solver == "response":
        kw.update(steps_per_period=args.steps_per_period, method=args.method, backend=args.backend,
                  max_periods=args.max_periods)
    else:
        kw.update(nt=args.nt)                      # "auto" or an even integer (checked by the caller)
    scaled_law(layer, law, u_top)                        # every range check before any work
    try:
        want_prof = bool(getattr(args, "profiles", False) or getattr(args, "plot", None))
        res = solve_law(layer, law, on_fail="warn", profiles=want_prof, **kw)
        if mat is not None:
            def layer_for(s_):
                return mat.layer(layer.theta_deg, layer.h, d=layer.d, g=layer.g, law=s_)
            res = with_band(res, layer_for, mat, law, n_samples=nb, progress=True,
                            **{k: v for k, v in kw.items()})
    except (SolverError, ConvergenceError) as exc:
        print(f"drumrheo: solver error: {exc}", file=sys.stderr)
        return 3
    glob = res["law"]
    src = {"spec": di.source.get("spec"), "run": di.source.get("run"),
           "flow_state": di.source.get("flow_state"), "name": di.name}
    extra = {"material": mat.name, "material_file": mat.path} if mat is not None else {}
    if args.json:
        for c in res["components"]:
            _emit({**c, "phi": layer.phi, "theta_deg": layer.theta_deg, "h": layer.h, "d": layer.d,
                   "delta_u_top_rel": glob["delta_u_top_rel"], "common_period": glob["common_period"],
                   "cells": glob["cells"], "solver": glob["solver"], "converged": glob["converged"],
                   **({"periods": glob["periods"], "steps_per_period": glob["steps_per_period"]}
                      if solver == "response" else {"nt": glob["nt"]}),
                   **{k: glob[k] for k in ("band_used", "band_source") if k in glob},
                   **extra, "u_top_estimator": estimator, "source": src})
    else:
        print(f"{solver} of the mu(I) layer under the DEM's forcing ({di.name}): phi = {layer.phi:g}, "
              f"theta = {layer.theta_deg:.4g} deg, h = {layer.h:.4g} m, d = {layer.d:.4g} m, "
              f"u_top = {glob['u_top']:.4g} m/s ({estimator}), "
              f"t_eta = {glob['t_eta']:.4g} s; common period {glob['common_period']:.4g} s, "
              f"{glob['cells']} cells" + (f", {mat.name} ({glob['band_source']} band, "
                                         f"{glob['band_used']} laws)" if mat is not None else ""))
        print(f"{'f [Hz]':>9} {'tau':>8} {'a':>8} {'dphi [rad]':>11} {'95% band':>19} {'closed form':>11} "
              f"{'|R|':>8} {'3rd/1st':>9}")
        for c in res["components"]:
            b = c.get("phase_lag_band")
            bs = f"[{b[0]:.4f}, {b[1]:.4f}]" if b else "-"
            print(f"{c['f']:9.4g} {c['tau']:8.4g} {c['a']:8.3g} {c['phase_lag_rad']:11.6f} {bs:>19} "
                  f"{c['closed_form_phase_lag_rad']:11.6f} {c['amplitude_ratio']:8.5f} "
                  f"{c['harmonic3_rel']:9.2e}")
        print(f"mean flow: du_top/u_top = {glob['delta_u_top_rel']:.4g}")
    if getattr(args, "plot", None):
        plot_law(args.plot, res, layer, di.name)
        print(f"plot: {args.plot}", file=sys.stderr)
    if not glob["converged"]:
        print("drumrheo: no converged periodic state (converged=false; raise --max-periods)",
              file=sys.stderr)
        return 3
    return 0


def plot_law(path, res, layer, name) -> None:
    """delta_phi per component (with the band and the closed form) and the depth profiles."""
    from .tools.figures import pyplot
    plt = pyplot()
    import numpy as np
    from . import linear
    from .tools.io import save_png
    comps = res["components"]
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.5))
    f = np.array([c["f"] for c in comps])
    tau_f = comps[0]["t_eta"]
    ff = np.geomspace(0.7 * f.min(), 1.4 * f.max(), 200)
    ax[0].plot(ff, linear.phase_lag(tau_f * ff), "k:", lw=1, label="closed form (linear)")
    ax[0].plot(f, [c["phase_lag_rad"] for c in comps], "o", color="C0", label=f"{res['law']['solver']}")
    for c in comps:
        b = c.get("phase_lag_band")
        if b:
            ax[0].plot([c["f"]] * 2, b, "-", color="C0", lw=3, alpha=0.4)
    ax[0].set_xscale("log")
    from matplotlib.ticker import NullFormatter, ScalarFormatter
    ax[0].xaxis.set_major_formatter(ScalarFormatter())
    ax[0].xaxis.set_minor_formatter(NullFormatter())
    ax[0].set_xlabel("f [Hz]")
    ax[0].set_ylabel("phase lag of the surface [rad]")
    ax[0].legend(fontsize=7)
    s = np.asarray(res.get("s_nodes", []))
    for i, c in enumerate(comps):
        if "lag_profile" in c and s.size:
            ax[1].plot(c["lag_profile"], s, color=f"C{i % 10}", label=f"f = {c['f']:.4g} Hz, a = {c['a']:.3g}")
            ax[2].plot(c["amp_profile"], s, color=f"C{i % 10}")
    for a_ in ax[1:]:
        a_.invert_yaxis()
        a_.set_ylabel("s = z/h (0 = free surface)")
    ax[1].set_xlabel("phase lag behind the base [rad]")
    ax[2].set_xlabel("|u_x| / |u_base| (component)")
    ax[1].legend(fontsize=7)
    fig.suptitle(f"{name}: the mu(I) layer under the DEM's superposed forcing; phi = {layer.phi:g}, "
                 f"theta = {layer.theta_deg:.3g} deg, u_top = {res['law']['u_top']:.3g} m/s, "
                 f"du_top/u_top = {res['law']['delta_u_top_rel']:.2g}", fontsize=9)
    fig.tight_layout()
    save_png(fig, path)
