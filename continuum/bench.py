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

from .tools.io import atomic_write_text, save_png, write_json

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
    # the time-domain defaults over this curve: solve_response(cells="auto", steps_per_period="auto")
    from . import linear
    from .params import BaseOscillation, LayerParams
    from .response import solve_response
    layer = LayerParams(**REF)
    times, lag, cells, steps = [], [], set(), set()
    for _ in range(1 if quick else 3):
        t0 = time.perf_counter()
        lag = []
        for tau in TAUS:
            r = solve_response(layer, BaseOscillation(layer.freq(float(tau)), ratio=1e-3))
            lag.append(r.phase_lag_rad)
            cells.add(r.cells)
            steps.add(r.steps_per_period)
        times.append(time.perf_counter() - t0)
    rows.append({"solver": "time stepping bdf4", "cells": "/".join(map(str, sorted(cells))),
                 "nt": "/".join(map(str, sorted(steps))), "backend": "numba", "defaults": True,
                 "curve_ms": 1e3 * statistics.median(times), "repeats": len(times), "a": 1e-3,
                 "max_err_rad": float(np.max(np.abs(np.asarray(lag) - linear.phase_lag(TAUS))))})
    log(f"  TS bdf4 defaults (cells {rows[-1]['cells']}, steps {rows[-1]['nt']}): "
        f"{rows[-1]['curve_ms']:.1f} ms, err {rows[-1]['max_err_rad']:.2e}")
    for r in td:
        rows.append({"solver": f"time stepping {r['method']}", "cells": r["cells"],
                     "nt": r["steps_per_period"], "backend": r["backend"], "curve_ms": r["curve_ms"],
                     "max_err_rad": r["max_err_rad"], "repeats": r["repeats"], "a": r["a"]})
        log(f"  TS {r['method']} {r['backend']} N={r['cells']} M={r['steps_per_period']}: "
            f"{r['curve_ms']:.1f} ms, err {r['max_err_rad']:.2e}")
    return rows


_COLD_SCRIPT = r"""
import json, sys, time
w0, c0 = time.perf_counter(), time.process_time()
import numpy as np
from continuum import periodic as P
from continuum import linear
w1, c1 = time.perf_counter(), time.process_time()
taus = np.geomspace(0.02, 2.0, 10)
def curve():
    g = P.make_grid(120); guess = None; lag = []
    for tau in taus:
        r = P.solve_periodic(23.0, 0.38, 0.60, float(tau), 1e-3, nt=8, grid=g, guess=guess)
        guess = r.v; lag.append(r.phase_lag_rad)
    return lag
w2, c2 = time.perf_counter(), time.process_time()
lag = curve()
w3, c3 = time.perf_counter(), time.process_time()
warm, warm_cpu = [], []
for _ in range(3):
    a, b = time.perf_counter(), time.process_time(); curve()
    warm.append(time.perf_counter() - a); warm_cpu.append(time.process_time() - b)
from continuum import aot
print(json.dumps({"import_ms": 1e3 * (w1 - w0), "import_cpu_ms": 1e3 * (c1 - c0),
                  "first_curve_ms": 1e3 * (w3 - w2), "first_curve_cpu_ms": 1e3 * (c3 - c2),
                  "warm_curve_ms": 1e3 * float(np.median(warm)),
                  "warm_curve_cpu_ms": 1e3 * float(np.median(warm_cpu)),
                  "max_err_rad": float(np.max(np.abs(np.asarray(lag) - linear.phase_lag(taus)))),
                  "aot_used": P.periodic_kernels()[0] is not P._step_k, "numba_in_process": "numba" in sys.modules}))
"""


_COLD_SCRIPT_TD = _COLD_SCRIPT.replace("from continuum import periodic as P", "from continuum import periodic as P\nfrom continuum.params import BaseOscillation, LayerParams\nfrom continuum.response import solve_response\nL = LayerParams()").replace(
    """    g = P.make_grid(120); guess = None; lag = []
    for tau in taus:
        r = P.solve_periodic(23.0, 0.38, 0.60, float(tau), 1e-3, nt=8, grid=g, guess=guess)
        guess = r.v; lag.append(r.phase_lag_rad)
    return lag""", """    return [solve_response(L, BaseOscillation(L.freq(float(t)), ratio=1e-3)).phase_lag_rad for t in taus]""").replace(
    '"aot_used": P.periodic_kernels()[0] is not P._step_k', '"aot_used": __import__("continuum.bdf").bdf._kernels()[0] is not __import__("continuum.bdf").bdf._period_k')


def cold_start(quick=False, log=print):
    """First curve of a FRESH process (one 10-frequency HB curve, 120 cells, Nt 8, a = 1e-3) against
    the warm curve in the same process, side by side: with the ahead-of-time kernels (the default
    after ``make``), with the JIT kernels loaded from numba's cache (DRUMRHEO_NO_AOT=1), and (once)
    with the JIT compiling into an empty cache. Medians over repeated fresh processes."""
    import json
    import subprocess
    import sys
    import tempfile
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env0 = dict(os.environ)
    env0["PYTHONPATH"] = root + (os.pathsep + env0["PYTHONPATH"] if env0.get("PYTHONPATH") else "")
    rows = []
    reps = 2 if quick else 5
    modes = [("AOT kernels (default)", {}, reps), ("JIT from numba cache", {"DRUMRHEO_NO_AOT": "1"}, reps),
             ("time stepping (response defaults), AOT kernels", {}, reps),
             ("time stepping (response defaults), JIT from numba cache", {"DRUMRHEO_NO_AOT": "1"}, reps)]
    tmp = tempfile.mkdtemp(prefix="drumrheo-numba-")
    if not quick:
        modes.append(("JIT compiling (empty numba cache)", {"DRUMRHEO_NO_AOT": "1", "NUMBA_CACHE_DIR": tmp}, 1))
    # warm the numba cache of this source first, so that "from cache" is what it says
    for script in (_COLD_SCRIPT, _COLD_SCRIPT_TD):
        subprocess.run([sys.executable, "-c", script], env={**env0, "DRUMRHEO_NO_AOT": "1"},
                       capture_output=True, text=True, cwd=root, timeout=1800)
    runs = {m: [] for m, _e, _r in modes}
    for rep in range(max(r for _m, _e, r in modes)):          # interleaved over the modes
        for mode, extra, r in modes:
            if rep >= r:
                continue
            script = _COLD_SCRIPT_TD if mode.startswith("time stepping") else _COLD_SCRIPT
            out = subprocess.run([sys.executable, "-c", script], env={**env0, **extra},
                                 capture_output=True, text=True, cwd=root, timeout=1800)
            if out.returncode != 0:
                log(f"  cold start ({mode}) failed: {out.stderr.strip().splitlines()[-1:]}")
                continue
            runs[mode].append(json.loads(out.stdout.strip().splitlines()[-1]))
    for mode, _e, _r in modes:
        rr = runs[mode]
        if not rr:
            continue
        row = {"mode": mode, "repeats": len(rr)}
        for k in ("import_ms", "import_cpu_ms", "first_curve_ms", "first_curve_cpu_ms", "warm_curve_ms",
                  "warm_curve_cpu_ms", "max_err_rad"):
            row[k] = float(np.median([x[k] for x in rr]))
        row["aot_used"] = all(x["aot_used"] for x in rr)
        rows.append(row)
        log(f"  {mode}: first curve {row['first_curve_ms']:.0f} ms wall / {row['first_curve_cpu_ms']:.0f} ms "
            f"CPU, warm {row['warm_curve_ms']:.0f} / {row['warm_curve_cpu_ms']:.0f} ms, import "
            f"{row['import_ms']:.0f} / {row['import_cpu_ms']:.0f} ms (median of {len(rr)})")
    import shutil
    shutil.rmtree(tmp, ignore_errors=True)
    return rows


FINITE_TAUS = (0.2, 1.0, 3.0)
FINITE_AMPS = (0.1, 0.5, 1.0)


def grid_error_table(taus=None, amps=None, n_cells=120, n_ref=1600, log=print) -> list[dict]:
    """The measurement behind response._ERR120: |delta_phi(n_cells) - delta_phi(n_ref)| of the
    harmonic balance (no time error) on the default base-refined grid, reference layer.
    ``drumrheo bench continuum --sections grid_error`` (~2 min)."""
    from . import periodic as P
    from .resolution import ERR_A, ERR_TAU
    taus = ERR_TAU if taus is None else taus
    amps = [1e-3 if a == 0 else a for a in ERR_A] if amps is None else amps
    rows = []
    for a in amps:
        nt = 8 if a < 0.05 else (16 if a <= 0.3 else 32)
        for tau in taus:
            ref = P.solve_periodic(tau=tau, a=a, nt=nt, grid=P.make_grid(n_ref), **REF).phase_lag_rad
            r = P.solve_periodic(tau=tau, a=a, nt=nt, grid=P.make_grid(n_cells), **REF).phase_lag_rad
            rows.append({"tau": tau, "a": a, "cells": n_cells, "err_rad": r - ref})
            log(f"  tau = {tau:g}, a = {a:g}: {r - ref:+.2e} rad on {n_cells} cells")
    return rows


def finite_defaults(quick=False, log=print, taus=None, amps=None):
    """Finite-amplitude rows: a = 0.1, 0.5, 1 at tau = 0.2, 1, 3 (reference layer) against a refined
    reference (harmonic balance, 1600 cells, base-refined grid, Nt = 32: no time error), for the
    defaults of ``continuum response`` (BDF4, cells and steps from tau and a) and ``continuum
    periodic`` (harmonic balance, cells from tau and a, Nt auto), and the former defaults (120 cells,
    grid graded toward the surface only; 50 steps per period) beside them."""
    from . import periodic as P
    from .params import BaseOscillation, LayerParams
    from .response import solve_response
    layer = LayerParams(**{"theta_deg": 23.0, "mu_s": 0.38, "mu_2": 0.60})
    rows = []
    pts = [(t, a) for a in (amps or FINITE_AMPS) for t in (taus or FINITE_TAUS)]
    if quick:
        pts = [(1.0, 0.5), (3.0, 1.0)]
    for tau, a in pts:
        ref = P.solve_periodic(tau=tau, a=a, nt=32, grid=P.make_grid(1600), **REF).phase_lag_rad
        fo = BaseOscillation(layer.freq(tau), ratio=a)
        for label, kw, dflt in (("response (BDF4)", {}, True),
                                ("response, former defaults", {"cells": 120, "steps_per_period": 50,
                                                               "grid_base": 0.0}, False)):
            t0, c0 = time.perf_counter(), time.process_time()
            r = solve_response(layer, fo, **kw)
            rows.append({"solver": label, "default": dflt, "tau": tau, "a": a, "cells": r.cells,
                         "steps_or_nt": r.steps_per_period, "periods": r.periods,
                         "err_rad": r.phase_lag_rad - ref, "wall_ms": 1e3 * (time.perf_counter() - t0),
                         "cpu_ms": 1e3 * (time.process_time() - c0),
                         "x3_over_x1": r.harmonics.get("x3_over_x1")})
        for label, kw, dflt in (("periodic (harmonic balance)", {}, True),
                                ("periodic, former defaults", {"grid": P.make_grid(120, base=0.0)}, False)):
            t0, c0 = time.perf_counter(), time.process_time()
            h = P.solve_periodic(tau=tau, a=a, nt="auto", **kw, **REF)
            rows.append({"solver": label, "default": dflt, "tau": tau, "a": a, "cells": h.n_cells,
                         "steps_or_nt": h.nt, "periods": 0, "err_rad": h.phase_lag_rad - ref,
                         "wall_ms": 1e3 * (time.perf_counter() - t0),
                         "cpu_ms": 1e3 * (time.process_time() - c0),
                         "x3_over_x1": float(h.harmonics[2]) if h.harmonics.size > 2 else None})
        log("  tau = %g, a = %g: " % (tau, a) + ", ".join(
            f"{r['solver']} {r['err_rad']:+.1e}" for r in rows[-4:]))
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
    grid, co = DZ.Grid(120, base=DZ.DEFAULT_BASE_REFINE), DZ.Coeffs.from_layer(layer)   # = make_grid(120)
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
        grid = DZ.Grid(n_cells, base=DZ.DEFAULT_BASE_REFINE)       # the sweep's grid (make_grid)
        s = TS.integrate_periodic(grid, DZ.Coeffs.from_layer(layer), a, 2 * math.pi * tau,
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
    from .tools.figures import pyplot
    plt = pyplot()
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
              mfc="none", mec="k", mew=0.8, ls="none", label="default settings")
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


SECTIONS = ("work_precision", "cold_start", "finite_defaults", "finite_curve", "sweeps", "drum",
            "grid_error", "cross_talk")
DEFAULT_SECTIONS = SECTIONS[:6]   # grid_error (~2 min) and cross_talk: the docs' tables, on demand


def run_bench(quick=False, out_dir=os.path.join("runs", "bench", "continuum"), workers=2, verbose=True,
              sections=None):
    import sys
    log = (lambda s: print(s, file=sys.stderr, flush=True)) if verbose or True else (lambda s: None)
    secs = set(DEFAULT_SECTIONS if sections is None else sections)
    bad = secs - set(SECTIONS)
    if bad:
        from .tools.errors import InputError
        raise InputError("sections", sorted(bad), ", ".join(SECTIONS))
    os.makedirs(out_dir, exist_ok=True)
    t_start = time.perf_counter()
    wp = cs = fd = fc = fe = []
    sw = {}
    if "work_precision" in secs:
        log("work-precision (one 10-frequency curve):")
        wp = work_precision(quick=quick, log=log)
    if "cold_start" in secs:
        log("cold start (fresh processes):")
        cs = cold_start(quick=quick, log=log)
    if "finite_defaults" in secs:
        log("finite amplitude: defaults vs a refined reference:")
        fd = finite_defaults(quick=quick, log=log)
    if "finite_curve" in secs:
        log("finite-amplitude curve (a = 0.1 u_top), side by side:")
        fc = finite_curve(quick=quick, log=log)
    if "sweeps" in secs:
        log("sweeps:")
        sw = sweep_times(quick=quick, workers=workers, log=log)
        log("finite amplitude vs time stepping on a sample:")
        fe = finite_errors(sw.pop("_finite_table"), quick=quick, log=log)
    dr = []
    if "drum" in secs:
        from .bench_drum import drum_curve
        log("drum cross-section (six-frequency linear curve):")
        dr = drum_curve(quick=quick, log=log)
    ge = ct = []
    if "grid_error" in secs:
        log("120-cell error of the default grid against 1600 cells (harmonic balance):")
        ge = grid_error_table(log=log)
    if "cross_talk" in secs:
        from .superposed import cross_talk
        log("cross-talk of two superposed components (harmonic balance):")
        ct = cross_talk()
    summary = {}
    d40 = [r for r in dr if r["mesh"] == "40x240"]
    if d40:
        summary.update(drum_curve_s=max(r["curve_s"] for r in d40),
                       drum_curve_max_diff_rad=max(r["max_diff_from_finer_rad"] for r in d40))
    chosen = [r for r in wp if r["solver"] == "harmonic balance" and r["backend"] == "numba"
              and r["cells"] == 120 and r["nt"] == 8]
    chosen = chosen[0] if chosen else None
    if chosen:
        summary.update(curve_ms=chosen["curve_ms"], curve_max_err_rad=chosen["max_err_rad"])
    if sw:
        summary.update(sweep_curves=sw["finite"]["curves"], sweep_linear_s=sw["linear"]["wall_s"],
                       sweep_finite_s=sw["finite"]["wall_s"],
                       sweep_linear_max_err_rad=sw["linear"]["max_dev_from_closed_form_rad"],
                       sweep_finite_max_err_rad=max(r["err_vs_ts_rad"] for r in fe))
    aot_row = next((r for r in cs if r["mode"].startswith("AOT")), None)
    jit_row = next((r for r in cs if r["mode"].startswith("JIT from")), None)
    if aot_row:
        summary.update(cold_first_curve_ms=aot_row["first_curve_ms"],
                       cold_first_curve_cpu_ms=aot_row["first_curve_cpu_ms"],
                       warm_curve_ms=aot_row["warm_curve_ms"],
                       warm_curve_cpu_ms=aot_row["warm_curve_cpu_ms"], cold_aot_used=aot_row["aot_used"])
    if jit_row:
        summary.update(cold_first_curve_jit_cache_ms=jit_row["first_curve_ms"],
                       cold_first_curve_jit_cache_cpu_ms=jit_row["first_curve_cpu_ms"])
    for lab, key in (("response (BDF4)", "finite_default_response_max_err_rad"),
                     ("periodic (harmonic balance)", "finite_default_periodic_max_err_rad")):
        errs = [abs(r["err_rad"]) for r in fd if r["solver"] == lab]
        if errs:
            summary[key] = max(errs)
    report = {"summary": summary, "quick": quick, "sections": sorted(secs), "work_precision": wp,
              "cold_start": cs, "finite_defaults": fd, "finite_curve": fc, "sweeps": sw,
              "finite_vs_time_stepping": fe, "drum": dr, "grid_error": ge, "cross_talk": ct,
              "chosen_curve_config": chosen,
              "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                          "load_average": list(os.getloadavg()),
                          "note": "shared with other helpers' jobs while measured"},
              "bench_wall_s": time.perf_counter() - t_start}
    write_json(os.path.join(out_dir, "report.json"), report, indent=1)
    if wp:
        _plot(wp, os.path.join(out_dir, "work_precision.png"))
    atomic_write_text(os.path.join(out_dir, "report.md"), _markdown(report))
    return summary


def is_default(r) -> bool:
    """The solvers' default settings over the bench curve (tau <= 2, a = 1e-3): the time-domain row
    run with solve_response's defaults (cells and steps from tau and a: 120 cells, 50-70 steps per
    period here); harmonic balance with 120 cells (cells "auto" is 120 over this curve), Nt = 8;
    the discrete linear limit on 120 cells."""
    if r["solver"].startswith("time stepping"):
        return bool(r.get("defaults"))
    if r["cells"] != 120:
        return False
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
          "Defaults in the table: time stepping run with `solve_response`'s defaults (cells and steps "
          "per period from tau and a: 120 cells and 50-70 steps over this curve); harmonic balance "
          "120 cells (the default grid over this curve), Nt = 8; the other rows are alternatives.", "",
          "## Work-precision: one 10-frequency curve, tau = 0.02..2, a = 1e-3 u_top, reference layer", "",
          "| solver | backend | cells | Nt or M | curve ms (wall, median) | CPU ms (median) | max err vs closed form [rad] | repeats |",
          "|---|---|---|---|---|---|---|---|"]
    for r in rep["work_precision"]:
        cpu = f"{r['cpu_ms']:.1f}" if "cpu_ms" in r else "-"
        dflt = " **(default)**" if is_default(r) else ""
        L.append(f"| {r['solver']}{dflt} | {r['backend']} | {r['cells']} | {r['nt']} | {r['curve_ms']:.1f} | {cpu} | "
                 f"{r['max_err_rad']:.2e} | {r['repeats']} |")
    L += ["", "## Cold start: the first curve of a fresh process (HB, 120 cells, Nt 8, a = 1e-3, 10 tau)", "",
          "Each row: median over fresh processes, modes interleaved; wall and CPU time (CPU is what the "
          "shared machine's load inflates least).", "",
          "| mode | first curve ms (wall / CPU) | warm curve ms (wall / CPU) | import ms (wall / CPU) | "
          "max err [rad] | AOT used | processes |", "|---|---|---|---|---|---|---|"]
    for r in rep.get("cold_start", []):
        L.append(f"| {r['mode']} | {r['first_curve_ms']:.0f} / {r['first_curve_cpu_ms']:.0f} | "
                 f"{r['warm_curve_ms']:.0f} / {r['warm_curve_cpu_ms']:.0f} | {r['import_ms']:.0f} / "
                 f"{r['import_cpu_ms']:.0f} | {r['max_err_rad']:.2e} | {r['aot_used']} | {r['repeats']} |")
    L += ["", "## Finite amplitude: defaults vs a refined reference (HB, 1600 cells, Nt 32)", "",
          "| solver | tau | a | cells | steps/period or Nt | periods | error [rad] | wall ms | CPU ms | 3rd/1st |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rep.get("finite_defaults", []):
        dflt = " **(default)**" if r["default"] else ""
        h3 = f"{r['x3_over_x1']:.3e}" if r.get("x3_over_x1") is not None else "-"
        L.append(f"| {r['solver']}{dflt} | {r['tau']:g} | {r['a']:g} | {r['cells']} | {r['steps_or_nt']} | "
                 f"{r['periods']} | {r['err_rad']:+.2e} | {r['wall_ms']:.0f} | {r['cpu_ms']:.0f} | {h3} |")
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
    for k, v in (rep["sweeps"] or {}).items():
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
    if rep.get("drum"):
        L += ["", "## The drum's cross-section: a six-frequency linear curve (one core)", "",
              "| mesh | cells | closure | curve [ms] (median) | max abs diff from the finer mesh [rad] |",
              "|---|---|---|---|---|"]
        for r in rep["drum"]:
            L.append(f"| {r['mesh']} | {r['n_cells']} | {r['closure']} | {1e3 * r['curve_s']:.1f} | "
                     f"{r['max_diff_from_finer_rad']:.1e} (vs {r['reference_mesh']}) |")
    if rep.get("grid_error"):
        L += ["", "## 120-cell error of the default grid (harmonic balance, against 1600 cells)", "",
              "| a | tau | error [rad] |", "|---|---|---|"]
        L += [f"| {r['a']:g} | {r['tau']:g} | {r['err_rad']:+.2e} |" for r in rep["grid_error"]]
    if rep.get("cross_talk"):
        keys = [k for k in rep["cross_talk"][0] if not isinstance(rep["cross_talk"][0][k], (list, dict))]
        L += ["", "## Cross-talk of superposed components (harmonic balance)", "",
              "| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
        L += ["| " + " | ".join(f"{r[k]:.3g}" if isinstance(r[k], float) else str(r[k])
                                for k in keys) + " |" for r in rep["cross_talk"]]
    L += ["", f"Bench wall time: {rep['bench_wall_s']:.0f} s.", ""]
    return "\n".join(L)
