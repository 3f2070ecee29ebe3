"""``drumrheo bench continuum``: work-precision of the continuum solvers and the sweep times.

Writes ``runs/bench/continuum/`` (report.md, report.json, work_precision.png):
  * one 10-frequency curve (tau = 0.02..2 log spaced, reference layer, a = 1e-3 u_top): wall time
    (median of repeats, numba compiled beforehand) vs max |delta_phi - closed form|, for
    - cont-td's BDF time stepping (continuum.response.curve_work_precision; numba and numpy twin),
    - the harmonic-balance periodic solver (continuum.periodic; numba and numpy twin),
    - the discrete linear limit a -> 0 (one complex tridiagonal solve per frequency);
    every solver includes its default row: 120 cells (the default grid, cells="auto", is 120 cells
    over this curve's tau <= 2), BDF4 with 50 steps per period, HB with Nt = 8;
  * the full sweep (continuum.param_sweep default grid, physical f = 0.5..4 Hz, 10 per curve, the grid
    chosen per point from tau), linear and at a = 0.1 u_top, on ``workers`` processes:
    un-deduplicated, and deduplicated over the scaled key in tau mode (the same tau list for every
    curve) for comparison; wall and the workers' CPU time (CPU/wall ~ 1 per worker on an idle
    machine: no BLAS threads spinning; below 1 = other jobs' load); the linear sweep's worst point
    against the closed form;
  * the finite-amplitude error of the sweep settings against BDF4 time stepping run to its periodic
    state on a random sample of sweep points (same grid), and against a fine-grid harmonic balance.
The machine is shared with other jobs while this runs: absolute times are indicative; ratios
measured in the same run are the comparison.
"""
from __future__ import annotations

import math
import os
import platform
import statistics
import time

import numpy as np

from .io import atomic_write_text, save_png, write_json

TAUS = np.geomspace(0.02, 2.0, 10)
REF = dict(theta_deg=23.0, mu_s=0.38, mu_2=0.60)


def _hb_curve(n_cells, nt, backend, a=1e-3, repeats=3):
    from . import linear, periodic as P
    grid = P.make_grid(n_cells)
    times, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        lag = []
        guess = None
        for tau in TAUS:
            r = P.solve_periodic(tau=float(tau), a=a, nt=nt, backend=backend, grid=grid, guess=guess, **REF)
            guess = r.v
            lag.append(r.phase_lag_rad)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    err = float(np.max(np.abs(np.asarray(lag) - linear.phase_lag(TAUS))))
    return {"solver": "harmonic balance", "cells": n_cells, "nt": nt, "backend": backend,
            "curve_ms": 1e3 * statistics.median(times), "cpu_ms": 1e3 * statistics.median(cpu),
            "max_err_rad": err, "repeats": repeats, "a": a}


def _lin_curve(n_cells, repeats=5):
    from . import linear, periodic as P
    times, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        lag = [P.solve_periodic(tau=float(t), a=0.0, n_cells=n_cells, **REF).phase_lag_rad for t in TAUS]
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    err = float(np.max(np.abs(np.asarray(lag) - linear.phase_lag(TAUS))))
    return {"solver": "discrete linear (a -> 0)", "cells": n_cells, "nt": 0, "backend": "numpy",
            "curve_ms": 1e3 * statistics.median(times), "cpu_ms": 1e3 * statistics.median(cpu),
            "max_err_rad": err, "repeats": repeats, "a": 0.0}


def work_precision(quick=False, log=print):
    from . import periodic as P
    rows = []
    P.solve_periodic(tau=0.5, a=0.1, nt=8, **REF)            # numba load/compile outside the timing
    cells_hb = (40, 120, 160) if quick else (40, 60, 80, 120, 160, 320)     # 120 = the default
    for n in cells_hb:
        for nt in ((8,) if quick else (4, 8)):
            rows.append(_hb_curve(n, nt, "numba", repeats=3 if quick else 5))
            log(f"  HB numba N={n} Nt={nt}: {rows[-1]['curve_ms']:.1f} ms, err {rows[-1]['max_err_rad']:.2e}")
    for n in ((120,) if quick else (80, 120)):
        rows.append(_hb_curve(n, 8, "numpy", repeats=1 if quick else 3))
        log(f"  HB numpy twin N={n} Nt=8: {rows[-1]['curve_ms']:.1f} ms, err {rows[-1]['max_err_rad']:.2e}")
    for n in ((120,) if quick else (80, 120, 160)):
        rows.append(_lin_curve(n))
    try:
        from .response import curve_work_precision
    except ImportError:                       # pragma: no cover - cont-td's module missing
        log("  continuum.response not available: time stepping rows missing")
        return rows
    # 120 cells / 50 steps BDF4 = the time-domain default (cells="auto" is 120 over tau <= 2)
    td = curve_work_precision(cells=(40, 120) if quick else (40, 80, 120, 160),
                              steps=(25, 50) if quick else (25, 50, 100),
                              methods=("bdf4",) if quick else ("bdf2", "bdf4"),
                              backends=("numba",), repeats=1 if quick else 3)
    td += curve_work_precision(cells=(120,) if quick else (80, 120), steps=(50,), methods=("bdf4",),
                               backends=("numpy",), repeats=1)
    for r in td:
        rows.append({"solver": f"time stepping {r['method']}", "cells": r["cells"],
                     "nt": r["steps_per_period"], "backend": r["backend"], "curve_ms": r["curve_ms"],
                     "max_err_rad": r["max_err_rad"], "repeats": r["repeats"], "a": r["a"]})
        log(f"  TS {r['method']} {r['backend']} N={r['cells']} M={r['steps_per_period']}: "
            f"{r['curve_ms']:.1f} ms, err {r['max_err_rad']:.2e}")
    return rows


def finite_curve(quick=False, log=print):
    """Side by side: one 10-frequency curve at a = 0.1 u_top (tau = 0.02..2, reference layer, 120
    cells): harmonic balance vs BDF4 time stepping to its periodic state (the mean flow relaxes
    slowly, so time stepping needs many periods at large tau)."""
    from . import discretize as DZ, periodic as P, param_sweep as S, bdf as TS
    from .params import LayerParams
    layer = LayerParams(**{"theta_deg": 23.0, "mu_s": 0.38, "mu_2": 0.60})
    f = layer.freq(TAUS)
    rows = []
    times = []
    S.response_curve(layer, f[:2], 0.1, nt=8)            # warm-up (numba load); grid auto = 120 here
    TS.integrate_periodic(DZ.Grid(16), DZ.Coeffs.from_layer(layer), 0.1, 1.0, steps_per_period=16)
    for _ in range(1 if quick else 3):
        t0 = time.perf_counter()
        c = S.response_curve(layer, f, 0.1, nt=8)
        times.append(time.perf_counter() - t0)
    hb = c["phase_lag_rad"]
    fine = np.array([P.solve_periodic(tau=float(t), a=0.1, n_cells=480, nt="auto", **REF).phase_lag_rad
                     for t in TAUS])
    rows.append({"solver": "harmonic balance (numba, Nt 8)", "cells": 120, "curve_ms": 1e3 * statistics.median(times),
                 "max_diff_vs_hb_rad": 0.0, "max_err_vs_480_rad": float(np.max(np.abs(hb - fine))),
                 "periods": 0, "repeats": len(times)})
    grid, co = DZ.Grid(120), DZ.Coeffs.from_layer(layer)
    for M in ((100,) if quick else (50, 100, 200)):
        t0 = time.perf_counter()
        lag, per = [], 0
        for tau in TAUS:
            sol = TS.integrate_periodic(grid, co, 0.1, 2 * math.pi * float(tau), steps_per_period=M,
                                        tol_phase=1e-7, tol_mean=1e-7, max_periods=5000)
            lag.append(sol.phase_lag_rad)
            per += sol.periods
        lag = np.asarray(lag)
        rows.append({"solver": f"time stepping BDF4 (numba, M {M})", "cells": 120,
                     "curve_ms": 1e3 * (time.perf_counter() - t0),
                     "max_diff_vs_hb_rad": float(np.max(np.abs(lag - hb))),
                     "max_err_vs_480_rad": float(np.max(np.abs(lag - fine))), "periods": per, "repeats": 1})
    for r in rows:
        log(f"  {r['solver']}: {r['curve_ms']:.0f} ms, |vs HB| {r['max_diff_vs_hb_rad']:.1e}, "
            f"|vs 480-cell HB| {r['max_err_vs_480_rad']:.1e}, periods {r['periods']}")
    return rows


def sweep_times(quick=False, workers=2, log=print):
    from . import linear, param_sweep as S
    out = {}
    plan_lin = S.plan_sweep(amplitude="linear")
    plan_fin = S.plan_sweep(amplitude=0.1)
    plan_fin_tau = S.plan_sweep(amplitude=0.1, freq_mode="tau")
    if quick:
        def sub(p):
            return S.SweepPlan(p.layers[::8], p.dropped, p.freqs[::8], p.amplitude, p.settings)
        plan_lin, plan_fin, plan_fin_tau = sub(plan_lin), sub(plan_fin), sub(plan_fin_tau)
    reps = 1 if quick else 3
    S.run_sweep(S.SweepPlan(plan_fin.layers[:2], [], plan_fin.freqs[:2], plan_fin.amplitude),
                workers=1, progress=False)       # compile/load numba in this process
    for key, plan, dedup in (("linear", plan_lin, False), ("finite", plan_fin, False),
                             ("finite_tau_dedup", plan_fin_tau, True),
                             ("finite_tau_full", plan_fin_tau, False)):
        if quick and key == "finite_tau_full":
            continue
        walls, cpus, res = [], [], None
        for _ in range(1 if key == "finite_tau_full" else reps):
            res = S.run_sweep(plan, workers=workers, dedup=dedup, progress=True)
            walls.append(res["wall_s"])
            cpus.append(res["chunk_cpu_s"])
        tab = res["table"]
        tau = tab[:, S.COLUMNS.index("tau")]
        dev = np.abs(tab[:, S.COLUMNS.index("phase_lag_rad")] - linear.phase_lag(tau))
        out[key] = {"curves": plan.n_curves, "solved_curves": res["n_solved_curves"],
                    "points": int(tab.shape[0]), "failed_points": res["n_failed_points"],
                    "wall_s": statistics.median(walls), "walls": walls, "workers": workers,
                    "worker_cpu_s": statistics.median(cpus),
                    "cpu_per_worker_wall": res["chunk_cpu_s"] / max(res["chunk_wall_s"], 1e-12),
                    "max_cells": int(np.max(tab[:, S.COLUMNS.index("n_cells")])),
                    "tau_max": float(np.max(tau)),
                    "max_dev_from_closed_form_rad": float(np.max(dev)),
                    "tau_of_max_dev": float(tau[np.argmax(dev)]),
                    "dropped": len(plan.dropped)}
        if key == "finite":
            out["_finite_table"] = res["table"]
        log(f"  sweep {key}: {plan.n_curves} curves ({res['n_solved_curves']} solved), "
            f"{statistics.median(walls):.1f} s median of {len(walls)} on {workers} workers "
            f"(worker CPU {out[key]['worker_cpu_s']:.1f} s), max |dphi - closed form| "
            f"{out[key]['max_dev_from_closed_form_rad']:.2e} rad at tau {out[key]['tau_of_max_dev']:.3g}")
    return out


def finite_errors(table, quick=False, log=print):
    """Sweep settings (the point's grid: 120 cells to tau = 3, more above; Nt = 8) vs BDF4 time
    stepping at convergence on the same grid, on a random sample plus the largest-tau point <= 5
    (so that one point on a grid finer than 120 cells is always checked)."""
    from . import discretize as DZ, periodic as P, bdf as TS
    from .params import LayerParams
    from .param_sweep import COLUMNS
    c = {k: i for i, k in enumerate(COLUMNS)}
    rng = np.random.default_rng(0)
    n = 4 if quick else 12
    # sample within tau <= 5 (time stepping needs ~ hundreds of periods there already)
    cand = np.flatnonzero((table[:, c["ok"]] == 1) & (table[:, c["tau"]] <= 5.0)
                          & (table[:, c["tau"]] >= 0.01))
    pick = list(rng.choice(cand, size=min(n, cand.size), replace=False))
    if cand.size:
        top = int(cand[np.argmax(table[cand, c["tau"]])])
        if top not in pick:
            pick.append(top)
    rows = []
    for i in pick:
        th, ms, m2, tau, a = (float(table[i, c[k]]) for k in ("theta_deg", "mu_s", "mu_2", "tau", "a"))
        layer = LayerParams(theta_deg=th, mu_s=ms, mu_2=m2)
        n_cells = int(table[i, c["n_cells"]])
        t0 = time.perf_counter()
        s = TS.integrate_periodic(DZ.Grid(n_cells), DZ.Coeffs.from_layer(layer), a, 2 * math.pi * tau,
                                  steps_per_period=200, tol_phase=1e-7, tol_mean=1e-7, max_periods=5000,
                                  on_fail="warn")
        t_ts = time.perf_counter() - t0
        fine = P.solve_periodic(th, ms, m2, tau, a, n_cells=4 * n_cells, nt="auto")
        hb = float(table[i, c["phase_lag_rad"]])
        rows.append({"theta_deg": th, "mu_s": ms, "mu_2": m2, "tau": tau, "a": a, "n_cells": n_cells,
                     "hb_rad": hb, "ts_rad": s.phase_lag_rad, "ts_periods": s.periods,
                     "ts_converged": bool(s.converged), "ts_wall_s": t_ts,
                     "err_vs_ts_rad": abs(hb - s.phase_lag_rad),
                     "err_vs_fine_hb_rad": abs(hb - fine.phase_lag_rad),
                     "du_top_rel_hb": float(table[i, c["du_top_rel"]]),
                     "du_top_rel_ts": s.delta_u_top_rel})
        log(f"  sample tau={tau:.3g} theta={th:g} mu_s={ms:g}: |HB - TS| = {rows[-1]['err_vs_ts_rad']:.2e}"
            f" rad ({s.periods} periods, {t_ts:.1f} s), |HB - fine HB| = {rows[-1]['err_vs_fine_hb_rad']:.2e}")
    return rows


def _plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    groups = {}
    for r in rows:
        groups.setdefault((r["solver"], r["backend"]), []).append(r)
    marks = "os^vD<>ph*"
    for j, ((sv, be), rr) in enumerate(sorted(groups.items())):
        ax.loglog([max(r["max_err_rad"], 1e-9) for r in rr], [r["curve_ms"] for r in rr],
                  marks[j % len(marks)], ls="none", label=f"{sv} ({be})")
        for r in rr:
            ax.annotate(f"N{r['cells']}" + (f"/{r['nt']}" if r["nt"] else ""),
                        (max(r["max_err_rad"], 1e-9), r["curve_ms"]), fontsize=6)
    dd = [r for r in rows if is_default(r)]
    ax.loglog([max(r["max_err_rad"], 1e-9) for r in dd], [r["curve_ms"] for r in dd], "o", ms=13,
              mfc="none", mec="k", mew=0.8, ls="none", label="default settings (120 cells)")
    ax.axvline(5e-4, color="r", ls=":", lw=1)
    ax.axhline(30, color="r", ls=":", lw=1)
    ax.set_xlabel("max |delta_phi - closed form| over tau = 0.02..2 [rad]")
    ax.set_ylabel("wall time per 10-frequency curve [ms] (shared machine)")
    ax.set_title("continuum work-precision (a = 1e-3 u_top; N = cells, /Nt or /M steps per period;\n"
                 "targets: 30 ms, 5e-4 rad; scaled problem, independent of phi)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", lw=0.2)
    fig.tight_layout()
    save_png(fig, path)


def run_bench(quick=False, out_dir=os.path.join("runs", "bench", "continuum"), workers=2, verbose=True):
    import sys
    log = (lambda s: print(s, file=sys.stderr, flush=True)) if verbose or True else (lambda s: None)
    os.makedirs(out_dir, exist_ok=True)
    t_start = time.perf_counter()
    log("work-precision (one 10-frequency curve):")
    wp = work_precision(quick=quick, log=log)
    log("finite-amplitude curve (a = 0.1 u_top), side by side:")
    fc = finite_curve(quick=quick, log=log)
    log("sweeps:")
    sw = sweep_times(quick=quick, workers=workers, log=log)
    log("finite amplitude vs time stepping on a sample:")
    fe = finite_errors(sw.pop("_finite_table"), quick=quick, log=log)
    chosen = [r for r in wp if r["solver"] == "harmonic balance" and r["backend"] == "numba"
              and r["cells"] == 120 and r["nt"] == 8][0]
    summary = {"curve_ms": chosen["curve_ms"], "curve_max_err_rad": chosen["max_err_rad"],
               "sweep_curves": sw["finite"]["curves"], "sweep_linear_s": sw["linear"]["wall_s"],
               "sweep_finite_s": sw["finite"]["wall_s"],
               "sweep_finite_max_err_rad": max(r["err_vs_ts_rad"] for r in fe)}
    report = {"summary": summary, "quick": quick, "work_precision": wp, "finite_curve": fc, "sweeps": sw,
              "finite_vs_time_stepping": fe, "chosen_curve_config": chosen,
              "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                          "note": "shared with other helpers' jobs while measured"},
              "bench_wall_s": time.perf_counter() - t_start}
    write_json(os.path.join(out_dir, "report.json"), report, indent=1)
    _plot(wp, os.path.join(out_dir, "work_precision.png"))
    atomic_write_text(os.path.join(out_dir, "report.md"), _markdown(report))
    return summary


def is_default(r) -> bool:
    """The solvers' default settings over the bench curve (tau <= 2): 120 cells; BDF4 with 50 steps
    per period (time stepping), Nt = 8 (harmonic balance), the discrete linear limit."""
    if r["cells"] != 120:
        return False
    if r["solver"].startswith("time stepping"):
        return r["solver"].endswith("bdf4") and r["nt"] == 50
    return r["solver"] != "harmonic balance" or r["nt"] == 8


def _markdown(rep) -> str:
    s = rep["summary"]
    L = ["# drumrheo bench continuum", "",
         "Machine: %d cores, **shared with other helpers' jobs while measured** (absolute times are "
         "indicative; compare within the table).%s" % (rep["machine"]["cpus"],
                                                      " Quick mode (subset)." if rep["quick"] else ""),
         "", "## Summary", "", "| key | value |", "|---|---|"]
    for k, v in s.items():
        L.append(f"| {k} | {v:.4g} |" if isinstance(v, float) else f"| {k} | {v} |")
    L += ["", "Chosen configuration for `curve_ms`: harmonic balance, numba, 120 cells, Nt = 8 "
          "(the sweep's settings).", "",
          "Defaults in the table: 120 cells for every solver (the default grid `cells=\"auto\"` is "
          "120 cells for tau <= 3, so over this curve), time stepping BDF4 with 50 steps per period "
          "(numba and numpy twin), harmonic balance Nt = 8 (numba and numpy twin).", "",
          "## Work-precision: one 10-frequency curve, tau = 0.02..2, a = 1e-3 u_top, reference layer", "",
          "| solver | backend | cells | Nt or M | curve ms (wall, median) | CPU ms (median) | max err vs closed form [rad] | repeats |",
          "|---|---|---|---|---|---|---|---|"]
    for r in rep["work_precision"]:
        cpu = f"{r['cpu_ms']:.1f}" if "cpu_ms" in r else "-"
        dflt = " **(default)**" if is_default(r) else ""
        L.append(f"| {r['solver']}{dflt} | {r['backend']} | {r['cells']} | {r['nt']} | {r['curve_ms']:.1f} | {cpu} | "
                 f"{r['max_err_rad']:.2e} | {r['repeats']} |")
    L += ["", "## Finite amplitude a = 0.1 u_top: one 10-frequency curve (tau = 0.02..2), 120 cells, side by side", "",
          "| solver | curve ms | max abs diff vs HB [rad] | max abs err vs 480-cell HB [rad] | periods stepped | repeats |",
          "|---|---|---|---|---|---|"]
    for r in rep["finite_curve"]:
        L.append(f"| {r['solver']} | {r['curve_ms']:.0f} | {r['max_diff_vs_hb_rad']:.1e} | "
                 f"{r['max_err_vs_480_rad']:.1e} | {r['periods']} | {r['repeats']} |")
    L += ["", "## Sweep (default grid, physical f = 0.5..4 Hz, 10 per curve, grid per point from tau)", "",
          "| case | curves | solved curves | points | failed | wall s (median) | walls | workers | "
          "worker CPU s | CPU / worker wall | max cells | tau max | max abs dphi - closed form [rad] (at tau) |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for k, v in rep["sweeps"].items():
        L.append(f"| {k} | {v['curves']} | {v['solved_curves']} | {v['points']} | {v['failed_points']} | "
                 f"{v['wall_s']:.1f} | {', '.join(f'{w:.1f}' for w in v['walls'])} | {v['workers']} | "
                 f"{v['worker_cpu_s']:.1f} | {v['cpu_per_worker_wall']:.2f} | {v['max_cells']} | "
                 f"{v['tau_max']:.3g} | {v['max_dev_from_closed_form_rad']:.2e} ({v['tau_of_max_dev']:.3g}) |")
    L += ["", "The last column is the discretisation error only for `linear` (a -> 0); at a = 0.1 u_top it "
          "is the physical nonlinear shift. CPU / worker wall ~ 1 on an idle machine (no BLAS threads "
          "spinning); lower = the cores were shared with other jobs."]
    L += ["", "`finite_tau_*`: the same grid with the same 10 tau in 0.01..3 for every curve, where the "
          "scaled problem (theta, mu_s, mu_2, tau, a) repeats and deduplication applies.", "",
          "## Finite amplitude (0.1 u_top): sweep settings vs BDF4 time stepping to convergence", "",
          "| theta | mu_s | mu_2 | tau | cells | HB [rad] | TS [rad] | TS periods | abs diff | vs 4x-cell HB |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rep["finite_vs_time_stepping"]:
        L.append(f"| {r['theta_deg']:g} | {r['mu_s']:g} | {r['mu_2']:g} | {r['tau']:.3g} | {r['n_cells']} | "
                 f"{r['hb_rad']:.6f} | "
                 f"{r['ts_rad']:.6f} | {r['ts_periods']} | {r['err_vs_ts_rad']:.1e} | "
                 f"{r['err_vs_fine_hb_rad']:.1e} |")
    fe = rep["finite_vs_time_stepping"]
    if fe:
        L += ["", f"Max |HB - TS| = {max(r['err_vs_ts_rad'] for r in fe):.2e} rad (same grid: the two "
              f"solvers agree); max |HB(sweep grid) - HB(4x the cells, Nt auto)| = "
              f"{max(r['err_vs_fine_hb_rad'] for r in fe):.2e} rad (the sweep's discretisation error)."]
    L += ["", f"Bench wall time: {rep['bench_wall_s']:.0f} s.", ""]
    return "\n".join(L)
