"""The DEM material's own mu(I): local points from coarse-grained steady layers, the GDR-MiDi
fit with bootstrap confidence intervals over time blocks, phi(I), the Bagnold check, and the
material file (TOML) the continuum reads.

Local points: in the bulk of each steady run (``coarse.bulk_mask``: 3 d above the base to
2 d below the surface), every ``spacing`` (default the kernel width, so neighbouring points
are not the same average twice), mu = sigma_{y zeta} / sigma_zz, I = |gamma_dot| d /
sqrt(sigma_zz / rho_p), phi. Pooled over the runs, they are fitted with
    mu(I) = mu_s + (mu_2 - mu_s) / (I0 / I + 1)
by least squares weighted with the block errors of mu. Confidence intervals: a bootstrap
that resamples each run's time blocks with replacement (so the collective motion of the
whole layer and the time correlation inside a block are in the error), recomputes every
local point from the resampled block means and refits; 95 % percentile intervals.
"""
from __future__ import annotations

import datetime as _dt
import math
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError
from harness.measure import coarse

GLASS_GDR_MIDI = {"mu_s": 0.38, "mu_2": 0.60, "I0": 0.279}   # the paper's glass-bead law


def mu_of_I(I, mu_s, mu_2, I0):
    I = np.asarray(I, dtype=float)
    return mu_s + (mu_2 - mu_s) / (I0 / I + 1.0)


def _point_index(prof: coarse.LayerProfiles, spacing: float | None) -> np.ndarray:
    bulk = np.nonzero(coarse.bulk_mask(prof))[0]
    if not len(bulk):
        return bulk
    dz = prof.z[1] - prof.z[0]
    step = max(1, int(round((spacing or prof.kernel["width"]) / dz)))
    return bulk[::step]


def local_points(prof: coarse.LayerProfiles, fields: dict | None = None,
                 spacing: float | None = None) -> dict:
    """Bulk points (I, mu, phi, and mu's block error) of one run."""
    f = fields if fields is not None else prof.mean_fields()
    k = _point_index(prof, spacing)
    out = {"I": f["I"][k], "mu": f["mu"][k], "phi": f["phi"][k], "z": prof.z[k]}
    if fields is None:
        out["mu_err"] = prof.errors()["mu"][k]
    return out


def fit_mu_I(I, mu, sigma=None, p0=(0.4, 0.7, 0.3)) -> tuple[float, float, float]:
    """Weighted least squares of the GDR-MiDi law; returns (mu_s, mu_2, I0)."""
    from scipy.optimize import least_squares
    I, mu = np.asarray(I, float), np.asarray(mu, float)
    ok = np.isfinite(I) & np.isfinite(mu) & (I > 0)
    I, mu = I[ok], mu[ok]
    s = np.ones_like(mu) if sigma is None else np.asarray(sigma, float)[ok]
    s = np.maximum(s, 1e-3)          # no point weighs more than a 0.001 error in mu
    if len(I) < 3:
        raise InputError("RUN_DIR", f"{len(I)} local points", ">= 3 points to fit mu(I)")

    def res(p):
        ms, dm, lg = p
        return (mu_of_I(I, ms, ms + dm, math.exp(lg)) - mu) / s
    best = None
    for i0 in (p0[2], 0.05, 1.0):     # a few starts: mu_2 and I0 trade off on a short I range
        x0 = [p0[0], max(p0[1] - p0[0], 0.05), math.log(i0)]
        r = least_squares(res, x0, bounds=([0.0, 1e-4, math.log(1e-4)],
                                           [2.0, 5.0, math.log(1e2)]))
        if best is None or r.cost < best.cost:
            best = r
    ms, dm, lg = best.x
    return float(ms), float(ms + dm), float(math.exp(lg))


def fit_phi_I(I, phi) -> tuple[float, float]:
    """phi(I) = phi_max - b I (da Cruz et al. 2005): (phi_max, b)."""
    I, phi = np.asarray(I, float), np.asarray(phi, float)
    ok = np.isfinite(I) & np.isfinite(phi)
    A = np.column_stack([np.ones(ok.sum()), -I[ok]])
    (pm, b), *_ = np.linalg.lstsq(A, phi[ok], rcond=None)
    return float(pm), float(b)


def _pool(profs, fields_list=None, spacing=None):
    pts = [local_points(p, None if fields_list is None else fields_list[i], spacing)
           for i, p in enumerate(profs)]
    cat = {k: np.concatenate([q[k] for q in pts]) for k in ("I", "mu", "phi")}
    if fields_list is None:
        cat["mu_err"] = np.concatenate([q["mu_err"] for q in pts])
        cat["run"] = np.concatenate([np.full(len(q["I"]), i) for i, q in enumerate(pts)])
    return cat


def fit_law(profs: list, n_boot: int = 400, seed: int = 1, spacing: float | None = None,
            blocks: slice | None = None, progress: bool = False) -> dict:
    """The law from the runs' local points, with bootstrap CIs over time blocks. ``blocks``
    restricts every run to a subset of its blocks (e.g. the first half of the record)."""
    from tqdm import tqdm
    if blocks is not None:
        profs = [_sub_blocks(p, blocks) for p in profs]
    pts = _pool(profs, spacing=spacing)
    ms, m2, i0 = fit_mu_I(pts["I"], pts["mu"], pts["mu_err"])
    phi = float(np.nanmean(pts["phi"]))
    pm, b = fit_phi_I(pts["I"], pts["phi"])
    rng = np.random.default_rng(seed)
    boot = {k: [] for k in ("mu_s", "mu_2", "I0", "phi", "phi_max", "b")}
    for _ in tqdm(range(n_boot), desc="bootstrap", disable=not progress):
        fl = []
        for p in profs:
            idx = rng.integers(0, p.n_blocks, p.n_blocks)
            mean = {k: v[idx].mean(0) for k, v in p.blocks.items()}
            fl.append(coarse.LayerProfiles.derive(mean, p.z, p.rho_p, p.d, p.theta))
        q = _pool(profs, fl, spacing)
        try:
            bs = fit_mu_I(q["I"], q["mu"], pts["mu_err"], p0=(ms, m2, i0))
        except (InputError, ValueError):
            continue
        for k, v in zip(("mu_s", "mu_2", "I0"), bs):
            boot[k].append(v)
        boot["phi"].append(float(np.nanmean(q["phi"])))
        bp = fit_phi_I(q["I"], q["phi"])
        boot["phi_max"].append(bp[0])
        boot["b"].append(bp[1])

    def ci(k):
        a = np.asarray(boot[k])
        return [float(np.percentile(a, 2.5)), float(np.percentile(a, 97.5))] if len(a) \
            else [float("nan"), float("nan")]
    return {"mu_s": ms, "mu_2": m2, "I0": i0, "phi": phi, "phi_max": pm, "b": b,
            "mu_s_ci": ci("mu_s"), "mu_2_ci": ci("mu_2"), "I0_ci": ci("I0"),
            "phi_ci": ci("phi"), "phi_max_ci": ci("phi_max"), "b_ci": ci("b"),
            "n_runs": len(profs), "n_points": int(np.isfinite(pts["I"]).sum()),
            "I_range": [float(np.nanmin(pts["I"])), float(np.nanmax(pts["I"]))],
            "n_boot": len(boot["mu_s"]), "bootstrap": {k: list(map(float, boot[k]))
                                                        for k in ("mu_s", "mu_2", "I0", "phi")},
            "points": {k: pts[k].tolist() for k in ("I", "mu", "mu_err", "phi", "run")}}


def _sub_blocks(p: coarse.LayerProfiles, sl: slice) -> coarse.LayerProfiles:
    blocks = {k: v[sl] for k, v in p.blocks.items()}
    n = len(next(iter(blocks.values())))
    q = coarse.LayerProfiles(z=p.z, blocks=blocks, n_blocks=n, d=p.d, rho_p=p.rho_p,
                             theta=p.theta, area=p.area, kernel=p.kernel,
                             grain_volume_per_area=p.grain_volume_per_area, info=dict(p.info))
    return q


def bagnold_check(prof: coarse.LayerProfiles, law: dict) -> dict:
    """u_y(zeta) of the run against the Bagnold profile of the fitted law at the run's theta,
    phi_bulk and h = z_s (no slip at z = 0), and with the run's slip velocity added."""
    from continuum.params import LayerParams
    m = prof.mean_fields()
    s = coarse.summary(prof)
    th = math.degrees(prof.theta)
    try:
        lp = LayerParams(d=prof.d, theta_deg=th, h=s["h"], mu_s=law["mu_s"], mu_2=law["mu_2"],
                         i0=law["I0"], rho_p=prof.rho_p, phi=s["phi_bulk"])
    except InputError as exc:
        return {"theta_deg": th, "error": str(exc)}
    zeta = s["h"] - prof.z
    sel = (zeta >= 0) & (prof.z >= 0)
    ub = lp.u_steady(zeta[sel])
    ud = m["u"][sel, 1]
    top = lp.u_top
    # the bulk shear rate: gamma_dot = C sqrt(zeta) with the law's C, against the measured
    b = coarse.bulk_mask(prof)
    c_meas = float(np.nanmedian(m["gamma_dot"][b] / np.sqrt(s["h"] - prof.z[b])))
    return {"theta_deg": th, "h": s["h"], "phi": s["phi_bulk"], "I_star": lp.i_star,
            "u_top_bagnold": top, "u_top_dem": s["u_top"], "u_slip_dem": s["u_slip"],
            "u_top_rel_dev": s["u_top"] / top - 1.0,
            "profile_rms_rel": float(np.sqrt(np.mean((ud - ub) ** 2)) / top),
            "profile_rms_rel_with_slip": float(np.sqrt(np.mean((ud - ub - s["u_slip"]) ** 2))
                                               / top),
            "C_bagnold": lp.C, "C_dem_bulk": c_meas, "C_rel_dev": c_meas / lp.C - 1.0}


def independence(ref: dict, variants: dict) -> list[dict]:
    """I_bulk and mu (stress ratio) of each variant run against the reference run at the same
    angle: |difference| against the 95 % half-width of the difference (block errors)."""
    rows = []
    for name, v in variants.items():
        row = {"variant": name, "theta_deg": v["theta_deg"]}
        for k, ek in (("I_bulk", "I_bulk_err"), ("stress_ratio_bulk", "stress_ratio_bulk_err"),
                      ("phi_bulk", "phi_bulk_err")):
            diff = v[k] - ref[k]
            half = 1.96 * math.hypot(v[ek], ref[ek])
            row[k] = v[k]
            row[f"{k}_ref"] = ref[k]
            row[f"{k}_diff"] = diff
            row[f"{k}_ci95_ref"] = 1.96 * ref[ek]
            row[f"{k}_diff_ci95"] = half
            row[f"{k}_within_ci"] = bool(abs(diff) <= half)
        rows.append(row)
    return rows


def law_band_check(law: dict, variant: dict) -> dict:
    """A variant run against the fitted *law* rather than against the run at its angle: its
    bulk (I, mu) point against mu(I) of the fit at that I, with the 95 % band of the bootstrap
    laws there (percentiles) widened by the point's own 95 % error in mu. ``within_law_band``:
    the numerics change moves the law by less than the law's own interval."""
    I = float(variant["I_bulk"])
    mu = float(variant["stress_ratio_bulk"])
    b = law["bootstrap"]
    boot = np.array([mu_of_I(I, s, m2, i0) for s, m2, i0 in zip(b["mu_s"], b["mu_2"], b["I0"])])
    lo, hi = (float(np.percentile(boot, q)) for q in (2.5, 97.5))
    fit = float(mu_of_I(I, law["mu_s"], law["mu_2"], law["I0"]))
    err = 1.96 * float(variant.get("stress_ratio_bulk_err", 0.0))
    return {"I_bulk": I, "mu": mu, "mu_law": fit, "mu_law_band95": [lo, hi],
            "mu_point_ci95": err, "mu_minus_law": mu - fit,
            "within_law_band": bool(lo - err <= mu <= hi + err)}


def stiffness_series(points: list[dict]) -> dict:
    """I_bulk at one angle for Young's moduli in a geometric series E0, rE0, r^2E0 (the same
    grains otherwise): the consecutive differences, whether each step moves I by less than its
    95 % interval, and a Richardson estimate of the stiff limit. With I(E) = I_inf + c E^-p,
    p = ln(D1/D2)/ln r from the two differences D1 = I(E0) - I(rE0), D2 = I(rE0) - I(r^2E0),
    and I_inf = I(r^2E0) - D2/(r^p - 1). ``points``: dicts with E, I_bulk, I_bulk_err."""
    pts = sorted(points, key=lambda q: q["E"])
    steps = []
    for a, b in zip(pts, pts[1:]):
        diff = b["I_bulk"] - a["I_bulk"]
        half = 1.96 * math.hypot(a["I_bulk_err"], b["I_bulk_err"])
        steps.append({"E_from": a["E"], "E_to": b["E"], "I_diff": diff,
                      "I_diff_rel": diff / a["I_bulk"], "I_diff_ci95": half,
                      "within_ci": bool(abs(diff) <= half)})
    out = {"E": [q["E"] for q in pts], "I_bulk": [q["I_bulk"] for q in pts],
           "I_bulk_err": [q["I_bulk_err"] for q in pts], "steps": steps,
           "order_p": None, "I_stiff_limit": None}
    if len(pts) == 3:
        r1, r2 = pts[1]["E"] / pts[0]["E"], pts[2]["E"] / pts[1]["E"]
        d1, d2 = -steps[0]["I_diff"], -steps[1]["I_diff"]
        # Richardson needs a geometric series and monotone convergence (same-sign, shrinking)
        if abs(r1 / r2 - 1.0) < 1e-6 and d1 * d2 > 0 and abs(d2) < abs(d1):
            p = math.log(d1 / d2) / math.log(r1)
            out["order_p"] = p
            out["I_stiff_limit"] = pts[2]["I_bulk"] - d2 / (r1 ** p - 1.0)
    return out


# ---------------------------------------------------------------------------------- material
def material_document(law: dict, d: float, rho_p: float, name: str, provenance: dict) -> dict:
    """The shared material file layout (dem_inputs/materials/*.toml)."""
    return {
        "material": {"name": name, "d": float(d), "rho_p": float(rho_p)},
        "law": {"mu_s": law["mu_s"], "mu_2": law["mu_2"], "I0": law["I0"], "phi": law["phi"],
                "ci95": {"mu_s": law["mu_s_ci"], "mu_2": law["mu_2_ci"], "I0": law["I0_ci"],
                         "phi": law["phi_ci"]},
                "bootstrap": dict(law["bootstrap"])},
        "phi_of_I": {"phi_max": law["phi_max"], "b": law["b"]},
        "provenance": provenance,
    }


def write_material(path, doc: dict) -> Path:
    import tomli_w
    from continuum.tools.io import atomic_write_text
    return atomic_write_text(path, tomli_w.dumps(_finite(doc)))


def _finite(o):
    """TOML has no null: NaN stays a float (tomli_w writes nan), dicts/lists recursed."""
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items() if v is not None}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return o


def provenance(profs: list, command: str, extra: dict | None = None) -> dict:
    from harness.dem.store import drumrheo_commit
    runs = []
    for p in profs:
        runs.append({"run_dir": p.info["run_dir"], "spec_digest": p.info["spec_digest"],
                     "theta_deg": math.degrees(p.theta),
                     "run_commit": p.info.get("drumrheo_commit", "")})
    out = {"created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
           "commit": drumrheo_commit(), "command": command,
           "kernel": dict(profs[0].kernel) if profs else {},
           "bulk_rule": profs[0].info["bulk_rule"] if profs else "",
           "law": "mu(I) = mu_s + (mu_2 - mu_s) / (I0 / I + 1), I = |gamma_dot| d / "
                  "sqrt(P / rho_p), P = sigma_zz; CIs: bootstrap over time blocks",
           "runs": runs,
           "specs": [p.info.get("spec_toml", "") for p in profs]}
    out.update(extra or {})
    return out


def plot_law(law: dict, profs: list, path, title: str = "") -> Path:
    from continuum.tools.figures import pyplot
    plt = pyplot()
    from continuum.tools.io import save_png
    pts = law["points"]
    I, mu, err, phi = (np.asarray(pts[k]) for k in ("I", "mu", "mu_err", "phi"))
    run = np.asarray(pts["run"]).astype(int)
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.8))
    a = ax[0]
    cmap = plt.get_cmap("viridis")
    for i, p in enumerate(profs):
        s = run == i
        a.errorbar(I[s], mu[s], yerr=err[s], fmt="o", ms=3, color=cmap(i / max(1, len(profs) - 1)),
                   label=f"{math.degrees(p.theta):.1f} deg", alpha=0.8)
    lo = max(1e-3, 0.5 * np.nanmin(I))
    Ig = np.geomspace(lo, max(1.0, 2 * np.nanmax(I)), 200)
    a.plot(Ig, mu_of_I(Ig, law["mu_s"], law["mu_2"], law["I0"]), "k-",
           label=f"fit: mu_s {law['mu_s']:.3f}, mu_2 {law['mu_2']:.3f}, I0 {law['I0']:.3f}")
    bs = law["bootstrap"]
    if bs["mu_s"]:
        curves = np.array([mu_of_I(Ig, a_, b_, c_) for a_, b_, c_ in
                           zip(bs["mu_s"], bs["mu_2"], bs["I0"])])
        a.fill_between(Ig, np.percentile(curves, 2.5, 0), np.percentile(curves, 97.5, 0),
                       color="k", alpha=0.15, label="95 % band (bootstrap over time blocks)")
    gl = GLASS_GDR_MIDI
    a.plot(Ig, mu_of_I(Ig, gl["mu_s"], gl["mu_2"], gl["I0"]), "r--",
           label="GDR-MiDi glass (0.38, 0.60, 0.279)")
    a.set_xscale("log")
    a.set_xlabel("I = |gamma_dot| d / sqrt(P / rho_p), P = sigma_zz")
    a.set_ylabel("mu = sigma_y zeta / sigma_zz")
    a.legend(fontsize=7)
    a.set_title(f"{law['n_points']} bulk points of {law['n_runs']} steady runs")
    a = ax[1]
    for i, p in enumerate(profs):
        s = run == i
        a.plot(I[s], phi[s], "o", ms=3, color=cmap(i / max(1, len(profs) - 1)))
    Il = np.linspace(0, max(I[np.isfinite(I)].max() * 1.2, 0.1), 50)
    a.plot(Il, law["phi_max"] - law["b"] * Il, "k-",
           label=f"phi = {law['phi_max']:.3f} - {law['b']:.3f} I")
    a.set_xlabel("I")
    a.set_ylabel("packing fraction phi")
    a.legend(fontsize=8)
    a.set_title(f"phi(I) (da Cruz et al. 2005); bulk phi {law['phi']:.3f}")
    fig.suptitle(title or "the DEM material's mu(I)", fontsize=9)
    fig.tight_layout()
    return save_png(fig, path)


def run_cost(run_dir) -> dict:
    """What a run cost: engine wall and CPU time (status.json segments; CPU is what the
    runner's reaped engine processes used), steps and grains (results.h5)."""
    from harness.run import Run
    run = Run(run_dir)
    st = run.status
    cost = run.cost
    r = run.results
    n = int((r.dump(0)["type"] != coarse.BASE_TYPE).sum()) if len(r) else 0   # mobile
    last = int(r.thermo["step"][-1]) if "step" in r.thermo and len(r.thermo["step"]) else 0
    dt = float(r.attrs.get("dt", 0.0))
    return {"run_dir": str(run.path), "wall_s": float(st.get("wall_time_s") or 0.0),
            "cpu_s": cost["cpu_s"] if math.isfinite(cost["cpu_s"]) else None,
            "cpu_s_estimated_steps": cost["steps_estimated"],
            "steps": last, "simulated_s": last * dt, "grains": n,
            "record_s": float(r.time[-1] - r.time[0]) if len(r) else 0.0,
            "markers": {k: v for k, v in (st.get("markers") or {}).items()
                        if k.startswith("spinup") or k == "record_start"}}


def record_length(profs: list) -> list[dict]:
    """Block errors of I_bulk and of the stress ratio from the first half of each record
    against the whole record (how the CI shrinks with the record length)."""
    rows = []
    for p in profs:
        full = coarse.summary(p)
        half = coarse.summary(_sub_blocks(p, slice(0, p.n_blocks // 2)))
        rows.append({"run_dir": p.info["run_dir"], "theta_deg": full["theta_deg"],
                     "record_s": p.info["record"][1] - p.info["record"][0],
                     "I_bulk_err": full["I_bulk_err"], "I_bulk_err_half": half["I_bulk_err"],
                     "stress_ratio_err": full["stress_ratio_bulk_err"],
                     "stress_ratio_err_half": half["stress_ratio_bulk_err"]})
    return rows
