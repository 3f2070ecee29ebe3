"""An antithetic forcing pair: two drum runs from one state, the second with x_D -> -x_D.

``drumrheo antithetic RUN_PLUS RUN_MINUS --out DIR``. The two runs render the same deck up to
the record start and run on one rank (deterministic), so they enter the record in the same
state (checked here: the record's first dump, position by position). Their top-layer means
(``drum_campaign.drum_series``: the analysis's own top layer and cache) are

    u_+ = R[x_D] + n_+,   u_- = R[-x_D] + n_-,

and the half-difference d = (u_+ - u_-)/2 keeps the odd part of the response (the linear one
and the odd orders) with the noise (n_+ - n_-)/2, whose variance is s^2 (1 - rho)/2 where the
two noises are correlated by rho. Two independent runs averaged give s^2/2 for the same CPU:
the pair gains only while rho > 0, i.e. while the two trajectories have not yet separated.
Even orders (2f, f_i +- f_j) cancel exactly in d.

Reported per forced frequency: delta_phi of u_+ (against its law), of u_- (against its own,
the reversed law), and of d (against the + law), each with the shared analysis's interval
(``top_layer.fit_response``: noise floor, band noise, moving-block bootstrap; these see the
noise that d has, whatever its correlation structure), and the gain at equal CPU
g = (mean half-width of u_+ and u_-) / sqrt 2 / (half-width of d) (g > 1: the pair beats two
independent runs). rho(t): the correlation of the two residuals (forced and second-order parts
fitted out) in windows of ``window`` s from the record start.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError
from continuum.tools.io import save_png, write_json


def first_dump_difference(run_plus, run_minus) -> dict:
    """Max |position difference| of the grains (matched by id) at the record's first dump."""
    from harness.dem.store import iter_dumps
    from harness.run import Run
    out = {}
    dumps = []
    for run in (run_plus, run_minus):
        # results.h5 holds the record's dumps only: dump 0 is the record's start
        d = next(iter(iter_dumps(Run(run).results, [0], ("id", "pos", "vel"))))
        o = np.argsort(d["id"])
        dumps.append((d["id"][o], d["pos"][o], d["vel"][o], float(d["time"])))
    (i1, p1, v1, t1), (i2, p2, v2, t2) = dumps
    if i1.shape != i2.shape or np.any(i1 != i2):
        return {"same_grains": False, "max_dpos_m": None, "max_dvel_m_s": None}
    out.update(same_grains=True, time_s=[t1, t2], max_dpos_m=float(np.max(np.abs(p1 - p2))),
               max_dvel_m_s=float(np.max(np.abs(v1 - v2))))
    return out


def separation(run_plus, run_minus, t_max: float = 1.0, every: int = 5) -> list[dict]:
    """rms in-plane (y, z) distance between the same grain in the two runs against time over
    the record's first ``t_max`` s: the forcing is axial, so the in-plane coordinates part
    only because the trajectories do (their chaos), not because the forcing differs."""
    from harness.dem.store import iter_dumps
    from harness.run import Run
    rp, rm = Run(run_plus).results, Run(run_minus).results
    t = np.asarray(rp.time, float) - float(rp.time[0])
    idx = [k for k in range(0, t.size, every) if t[k] <= t_max]
    out = []
    for k, a, b in zip(idx, iter_dumps(rp, idx, ("id", "pos")), iter_dumps(rm, idx, ("id", "pos"))):
        oa, ob = np.argsort(a["id"]), np.argsort(b["id"])
        dyz = a["pos"][oa][:, 1:] - b["pos"][ob][:, 1:]
        out.append({"t_s": float(t[k]), "rms_m": float(np.sqrt(np.mean(np.sum(dyz ** 2, axis=1))))})
    return out


def window_correlation(t, a, b, window: float) -> list[dict]:
    """Pearson correlation of a and b in consecutive windows of ``window`` s."""
    out = []
    t0 = float(t[0])
    dt = float(np.median(np.diff(t)))
    n = int(math.floor((t[-1] - t0 + dt) / window + 1e-9))
    for j in range(n):
        m = (t >= t0 + j * window) & (t < t0 + (j + 1) * window)
        if m.sum() < 8:
            continue
        x, y = a[m] - a[m].mean(), b[m] - b[m].mean()
        den = math.sqrt(float(x @ x) * float(y @ y))
        out.append({"t_s": float(t0 + (j + 0.5) * window),
                    "rho": float(x @ y) / den if den > 0 else None})
    return out


def residual(t, u, law) -> np.ndarray:
    """u less its least-squares fit at the law's frequencies and their second-order combinations."""
    from harness.measure.top_layer import design_matrix, second_order
    T = float(t[-1] - t[0]) + float(np.median(np.diff(t)))
    fs = list(law.f) + second_order(list(law.f), 0.45 / float(np.median(np.diff(t))), 0.75 / T)
    X = design_matrix(t, fs)
    return u - X @ np.linalg.lstsq(X, u, rcond=None)[0]


def antithetic(run_plus, run_minus, out_dir, *, skip: float = 0.2, n_boot: int = 400,
               window: float = 0.25, tracks_dir=None, progress: bool = True) -> dict:
    from harness.campaign.drum import drum_series
    out_dir = Path(out_dir)
    td = Path(tracks_dir) if tracks_dir is not None else out_dir / "tracks"
    td.mkdir(parents=True, exist_ok=True)
    sp = drum_series(run_plus, progress=progress, cache=td / f"{Path(run_plus).name}.top_layer.npz")
    sm = drum_series(run_minus, progress=progress, cache=td / f"{Path(run_minus).name}.top_layer.npz")
    if sp.t.size != sm.t.size or np.max(np.abs(sp.t - sm.t)) > 1e-9:
        raise InputError("RUN_MINUS", str(run_minus), "a run with the same record clock as RUN_PLUS")
    lp, lm = sp.law, sm.law
    if (lp.f != lm.f or np.max(np.abs(np.asarray(lp.A) - np.asarray(lm.A))) > 1e-9 * max(lp.A)
            or np.max(np.abs(np.cos(np.asarray(lp.phi) - np.asarray(lm.phi)) + 1.0)) > 1e-6):
        raise InputError("RUN_MINUS", str(run_minus),
                         "the reversed forcing of RUN_PLUS (same f and A, phases + pi)")
    # how fast the two trajectories separate: the residuals' correlation in 0.05 s windows over
    # the record's first second, the switch-on included (the fits below skip it)
    okf = np.isfinite(sp.ux_top) & np.isfinite(sm.ux_top)
    tf, upf, umf = sp.t[okf], sp.ux_top[okf], sm.ux_top[okf]
    rf_p, rf_m = residual(tf, upf, lp), residual(tf, umf, lm)
    first = tf <= tf[0] + 1.0
    rho_start = window_correlation(tf[first], rf_p[first], rf_m[first], 0.05)
    i0 = int(np.searchsorted(sp.t, sp.t[0] + skip))
    t = sp.t[i0:]
    up, um = sp.ux_top[i0:], sm.ux_top[i0:]
    ok = np.isfinite(up) & np.isfinite(um)
    t, up, um = t[ok], up[ok], um[ok]
    from harness.run import Run
    scene = Run(run_plus).scene
    s = {"run_plus": str(run_plus), "run_minus": str(run_minus), "skip_s": skip,
         "record_s": float(t[-1] - t[0]), "start": first_dump_difference(run_plus, run_minus),
         "slab_length": float(scene.get("slab_length", float("nan"))), "d": float(sp.d),
         "V_max": float(max(np.asarray(lp.V))),
         "cpu_min": [Run(r).cpu_min for r in (run_plus, run_minus)],
         "rho_start": rho_start, "separation": separation(run_plus, run_minus),
         **pair_analysis(t, up, um, lp, lm, n_boot=n_boot, window=window)}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "antithetic.json", s)
    s["figure"] = str(plot(out_dir / "antithetic.png", s))
    return s


def pair_analysis(t, up, um, lp, lm, *, n_boot: int = 400, window: float = 0.25,
                  seed: int = 0) -> dict:
    """rows (per frequency), rho_windows, rho_record, variance_ratio_pair_to_single of the
    series u_+ (law lp) and u_- (law lm, the reversed one) sampled at t."""
    from harness.measure.top_layer import fit_response
    d = 0.5 * (up - um)
    rp = fit_response(t, up, lp, n_boot=n_boot, seed=seed)
    rm = fit_response(t, um, lm, n_boot=n_boot, seed=seed)
    rd = fit_response(t, d, lp, n_boot=n_boot, seed=seed)
    rows = []
    for a, b, c in zip(rp, rm, rd):
        hp, hm, hd = (0.5 * (x["ci_high"] - x["ci_low"]) for x in (a, b, c))
        rows.append({"f": a["f"], "phase_lag_plus_rad": a["phase_lag_rad"], "half_plus_rad": hp,
                     "phase_lag_minus_rad": b["phase_lag_rad"], "half_minus_rad": hm,
                     "phase_lag_rad": c["phase_lag_rad"], "ci_low": c["ci_low"],
                     "ci_high": c["ci_high"], "half_pair_rad": hd,
                     "half_two_independent_rad": 0.5 * (hp + hm) / math.sqrt(2.0),
                     "gain_equal_cpu": 0.5 * (hp + hm) / math.sqrt(2.0) / hd if hd > 0 else None,
                     "noise_floor_plus_m_s": a["noise_floor_m_s"],
                     "noise_floor_pair_m_s": c["noise_floor_m_s"]})
    res_p, res_m = residual(t, up, lp), residual(t, um, lm)
    # the reversed run's noise enters d with a minus sign: its correlation with n_+ is what cancels
    rho = window_correlation(t, res_p, res_m, window)
    rho_all = float(np.corrcoef(res_p, res_m)[0, 1])
    return {"rows": rows, "rho_windows": rho, "rho_record": rho_all, "window_s": window,
            "variance_ratio_pair_to_single": float(np.var(0.5 * (res_p - res_m)) / np.var(res_p))}


def plot(path: Path, s: dict) -> Path:
    from continuum.tools.figures import pyplot
    plt = pyplot()
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.4))
    from continuum.tools.figures import plain_log
    a = ax[0]
    r0 = [x for x in s.get("rho_start", []) if x["rho"] is not None]
    a.plot([x["t_s"] for x in r0], [x["rho"] for x in r0], "s-", ms=3, color="tab:orange",
           label="0.05 s windows, from the record start")
    r = [x for x in s["rho_windows"] if x["rho"] is not None]
    a.plot([x["t_s"] for x in r], [x["rho"] for x in r], "o-", ms=3, color="tab:blue",
           label=f"{s['window_s']:g} s windows, after the {s['skip_s']:g} s skipped")
    a.axhline(0.0, color="0.5", lw=0.6)
    a.set_xscale("log")
    plain_log(a, "x", (0.03, 0.1, 0.3, 1, 3, 8))
    a.set_ylim(-1.05, 1.05)
    a.legend(fontsize=7, loc="lower left")
    a.set_xlabel("time since the record start [s]")
    sep = [x for x in s.get("separation", []) if x["t_s"] > 0 and x["rms_m"] > 0]
    if sep:
        b = a.twinx()
        b.plot([x["t_s"] for x in sep], [x["rms_m"] / s["d"] for x in sep], "-", color="k",
               lw=1.0)
        b.set_yscale("log")
        b.set_ylabel("grain separation in-plane, rms [d] (black)", fontsize=8)
    a.set_ylabel("corr(n₊, n₋) of the top-layer residuals")
    a.set_title("(a) how long the pair's noises stay together", fontsize=9)
    a = ax[1]
    rows = s["rows"]
    f = np.array([x["f"] for x in rows])
    for key, half, lab, dx, mk in (("phase_lag_plus_rad", "half_plus_rad", "+ run", 0.97, "o"),
                                   ("phase_lag_minus_rad", "half_minus_rad", "− run", 1.0, "s"),
                                   ("phase_lag_rad", "half_pair_rad", "pair (u₊ − u₋)/2", 1.03, "D")):
        a.errorbar(f * dx, [x[key] for x in rows], yerr=[x[half] for x in rows], fmt=mk, ms=4,
                   capsize=2, label=lab)
    a.set_xscale("log")
    plain_log(a, "x", (0.5, 1, 2, 4))
    a.set_xlabel("f [Hz]")
    a.set_ylabel("δφ [rad] (95 %)")
    a.set_title("(b) δφ of each run and of the pair (top layer)", fontsize=9)
    a.legend(fontsize=7, loc="upper left")
    a = ax[2]
    a.plot(f, [x["gain_equal_cpu"] for x in rows], "D-", ms=4)
    a.axhline(1.0, color="0.5", lw=0.7, ls="--")
    a.set_xscale("log")
    plain_log(a, "x", (0.5, 1, 2, 4))
    a.set_ylim(0.5, 1.5)
    a.set_xlabel("f [Hz]")
    a.set_ylabel("half-width: two independent runs / the pair")
    a.set_title("(c) gain at equal CPU (> 1: the pair wins)", fontsize=9)
    fig.suptitle("antithetic pair: calibrated drum, 16 mm, 8.2 s, one rank each; noise "
                 "cancels only while the trajectories stay together", fontsize=10)
    fig.tight_layout()
    save_png(fig, path)
    return path
