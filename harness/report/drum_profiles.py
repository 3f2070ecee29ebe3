"""Depth profiles of the drum's flowing layer against the inclined-layer model (the question
"is the drum an incline?"); the rules are in ``harness.report.drum_flow``'s docstring.

:func:`profiles` -> dict with one entry per chord position (``stations``): the coarse-grained
u_dh(zeta), phi(zeta), the per-depth u_x amplitude ratio and phase lag per forced component,
the Bagnold and linear fits of u_dh, the material's Bagnold u_top, the linear continuum's
oscillation profiles at the fitted (H, U) and the (H, U) fitted to the phase profile.
:func:`plot_profiles` draws them (phase lags with the interval that sees the collective noise:
``top_layer.fit_response``'s wider of noise floor and moving-block bootstrap).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError
from continuum.tools.interval import Interval
from continuum.tools.io import save_png
from harness.report.drum_flow import sampled_dumps, drum_geometry, record_index, record_surface

N_GRID_FIT = 41            # grid points per axis of the (H, U) phase-profile search


def _surface_depth(zeta, phi, d) -> tuple[float, float]:
    """zeta_0: the shallowest depth where phi reaches half its bulk value (bulk: the median of
    phi between 3 d and 8 d), linear crossing; and that bulk phi."""
    ref = float(np.median(phi[(zeta >= 3 * d) & (zeta <= 8 * d)]))
    k = int(np.argmax(phi >= 0.5 * ref))
    if k == 0:
        return float(zeta[0]), ref
    f0, f1 = phi[k - 1] - 0.5 * ref, phi[k] - 0.5 * ref
    return float(zeta[k - 1] + (zeta[k] - zeta[k - 1]) * f0 / (f0 - f1)), ref


def _zero(z, u) -> float:
    for k in range(1, z.size):
        if u[k - 1] > 0 >= u[k]:
            return float(z[k - 1] + (z[k] - z[k - 1]) * u[k - 1] / (u[k - 1] - u[k]))
    return float("nan")


def fit_shape(z, u, z0, kind: str = "bagnold") -> dict:
    """Least squares of U [1 - ((z - z0)/H)^p] (p = 3/2 Bagnold, 1 linear; 0 below H) to the
    points z0 <= z with u > 0 down to the zero of u. Returns U, H, rms/U."""
    from scipy.optimize import least_squares
    p = 1.5 if kind == "bagnold" else 1.0
    zc = _zero(z, u)
    m = (z >= z0) & np.isfinite(u) & ((z <= zc) if np.isfinite(zc) else (u > 0))
    if m.sum() < 4:
        return {"U": float("nan"), "H": float("nan"), "rms_rel": float("nan"), "kind": kind}
    zz, uu = z[m] - z0, u[m]

    def res(x):
        U, H = x
        return U * (1 - np.clip(zz / H, 0, 1) ** p) - uu
    x0 = (float(uu.max()), float(max(zz.max(), 1e-4)))
    r = least_squares(res, x0, bounds=([0, 1e-4], [10 * x0[0] + 1, 10 * x0[1]]))
    U, H = (float(v) for v in r.x)
    return {"U": U, "H": H, "rms_rel": float(np.sqrt(np.mean(r.fun ** 2)) / U), "kind": kind,
            "n_points": int(m.sum()), "zeta_range": [float(z[m][0]), float(z[m][-1])]}


def layer_oscillation(zeta, z0, H, U, theta, freqs) -> dict:
    """The linear continuum's u_x profiles at tau_k = t_eta f_k, t_eta = 3 U/(2 tan th g cos th):
    amplitude ratio and lag behind the base at s = (zeta - z0)/H (ratio 1, lag 0 below H)."""
    from continuum import linear
    from continuum.params import t_eta_from_u_top
    t_eta = t_eta_from_u_top(U, math.tan(theta), theta)
    s = np.clip((np.asarray(zeta) - z0) / H, 0.0, 1.0)
    out = []
    for f in freqs:
        tau = t_eta * f
        F = np.asarray(linear.profile(s, tau))
        out.append({"f": float(f), "tau": float(tau), "amplitude_ratio": np.abs(F),
                    "phase_lag_rad": np.asarray(linear.phase_lag_profile(s, tau))})
    return {"t_eta": float(t_eta), "components": out}


def fit_phase_profile(zeta, lag, se, z0, theta, freqs, H0, U0) -> dict:
    """(H, U) of the linear layer whose lag profiles fit the measured ones best: weighted least
    squares over all depths and components, a grid of N_GRID_FIT^2 points, H in [0.3, 2.5] H0,
    U in [0.3, 3] U0 (log-spaced); chi2 per point of the best and of (H0, U0)."""
    Hs = H0 * np.geomspace(0.3, 2.5, N_GRID_FIT)
    Us = U0 * np.geomspace(0.3, 3.0, N_GRID_FIT)
    w = 1.0 / np.maximum(np.asarray(se), 1e-6) ** 2

    def chi2(H, U):
        m = layer_oscillation(zeta, z0, H, U, theta, freqs)
        pred = np.array([c["phase_lag_rad"] for c in m["components"]])
        return float(np.nansum(w * (lag - pred) ** 2))
    grid = np.array([[chi2(H, U) for U in Us] for H in Hs])
    i, j = np.unravel_index(np.nanargmin(grid), grid.shape)
    n = int(np.isfinite(lag).sum())
    return {"H": float(Hs[i]), "U": float(Us[j]), "chi2_per_point": float(grid[i, j] / n),
            "chi2_per_point_at_velocity_fit": chi2(H0, U0) / n, "n_points": n,
            "at_grid_edge": bool(i in (0, len(Hs) - 1) or j in (0, len(Us) - 1))}


def profiles(results, *, material=None, skip: float = 0.0, stations=None, half_width=None,
             width=None, dz=None, zeta_max=None, n_boot: int = 100, u_top=None,
             progress: bool = False) -> dict:
    """Depth profiles at chord positions ``stations`` (default 0, -R/4, +R/4; boxes of
    ``half_width``, default R/8) against the layer model (module docstring). ``u_top``: the
    flow state's (camera) u_top, reported beside the fitted U. ``material``: a
    ``continuum.material.Material`` (the Bagnold u_top of its law at (theta, H))."""
    from harness.measure.coarse import Gaussian
    from harness.measure.top_layer import BaseLaw, fit_response
    from harness.tracks.flowstate import chord_coords
    from harness.run import phase_reference_time
    sc, R, L, rho_p = drum_geometry(results)
    law = BaseLaw.from_table(sc.get("forcing", []))
    idx = record_index(results, skip, 1)
    surf, theta_sd, d = record_surface(results, idx)
    st = [0.0, -0.25 * R, 0.25 * R] if stations is None else [float(x) for x in stations]
    hw = 0.125 * R if half_width is None else float(half_width)
    kern = Gaussian(width or 0.5 * d)
    zg = np.arange(-2 * d, (zeta_max or 0.6 * R) + 1e-12, dz or 0.25 * d)
    K, G, S = idx.size, zg.size, len(st)
    ux = np.full((S, K, G), np.nan)
    rho_m, p_dh, vol_m = np.zeros((S, G)), np.zeros((S, G)), np.zeros((S, G))
    e = np.asarray(surf.downhill)
    t = np.asarray(results.time, float)[idx] - phase_reference_time(results.attrs)
    it = sampled_dumps(results, idx)
    if progress:
        from tqdm import tqdm
        it = tqdm(it, total=K, desc="drum profiles", unit="dump", file=sys.stderr)
    for k, dmp in enumerate(it):
        pos, vel, r = np.asarray(dmp["pos"]), np.asarray(dmp["vel"]), np.asarray(dmp["radius"])
        s_, zeta = chord_coords(pos, surf)
        v = 4.0 / 3.0 * math.pi * r ** 3
        for j, s0 in enumerate(st):
            b = np.abs(s_ - s0) <= hw
            W = kern.w(zg[:, None] - zeta[None, b])
            m = rho_p * v[b]
            rho = W @ m
            px = W @ (m * vel[b, 0])
            with np.errstate(invalid="ignore", divide="ignore"):
                ux[j, k] = np.where(rho > 0, px / rho, np.nan)
            rho_m[j] += rho
            p_dh[j] += W @ (m * (vel[b] @ e))
            vol_m[j] += W @ v[b]
    out = {"stations": [], "theta": surf.theta, "theta_sd": theta_sd, "d": d, "R": R,
           "half_width": hw, "surface": surf.to_dict(), "zeta": zg, "law": {
               "A": list(law.A), "f": list(law.f), "phi": list(law.phi)},
           "u_top_flow_state": u_top, "n_dumps": int(K), "kernel": kern.describe(),
           "material": material.summary() if material is not None else None}
    area = 2 * hw * (L or 1.0)
    for j, s0 in enumerate(st):
        with np.errstate(invalid="ignore", divide="ignore"):
            u_dh = np.where(rho_m[j] > 0, p_dh[j] / rho_m[j], np.nan)
        phi = vol_m[j] / (K * area)
        out["stations"].append(_station(s0, zg, u_dh, phi, ux[j], t, law, surf.theta, d,
                                        material, n_boot, fit_response))
    return out


def _station(s0, zg, u_dh, phi, ux, t, law, theta, d, material, n_boot, fit_response) -> dict:
    z0, phi_bulk = _surface_depth(zg, phi, d)
    bag = fit_shape(zg, u_dh, z0, "bagnold")
    lin = fit_shape(zg, u_dh, z0, "linear")
    h_zero = _zero(zg, u_dh)
    rows = []
    for g in range(0, zg.size, 2):
        if not (phi[g] >= 0.5 * phi_bulk) or np.mean(np.isfinite(ux[:, g])) < 0.99:
            continue
        if zg[g] > z0 + 2.5 * (h_zero if np.isfinite(h_zero) else 10 * d):
            break
        for r in fit_response(t, ux[:, g], law, n_boot=n_boot, seed=g):
            rows.append({"zeta": float(zg[g]), "f": r["f"], "phase_lag_rad": r["phase_lag_rad"],
                         "ci_low": r["ci_low"], "ci_high": r["ci_high"],
                         "amplitude_ratio": r["amplitude_ratio"],
                         "se_ratio_noise": r["se_ratio_noise"], "se_phi_noise": r["se_phi_noise"]})
    st = {"s": float(s0), "zeta_0": z0, "phi_bulk": phi_bulk, "h_zero": h_zero,
          "u_dh": u_dh, "phi": phi, "bagnold_fit": bag, "linear_fit": lin, "rows": rows}
    if material is not None and np.isfinite(bag["H"]):
        try:
            lay = material.layer(math.degrees(theta), bag["H"], d=d)
            st["bagnold_law"] = {"u_top": lay.u_top, "H": bag["H"], "ratio_to_fit": lay.u_top / bag["U"],
                                 "i_star": lay.i_star, "law": material.summary()}
        except InputError as exc:
            st["bagnold_law"] = {"error": str(exc)}
    if rows and np.isfinite(bag["H"]):
        zs = sorted({r["zeta"] for r in rows})
        lag = np.array([[next((r["phase_lag_rad"] for r in rows if r["zeta"] == z and r["f"] == f), np.nan)
                         for z in zs] for f in law.f])
        se = np.array([[next((Interval.of(r).se for r in rows
                              if r["zeta"] == z and r["f"] == f), np.nan) for z in zs] for f in law.f])
        zs = np.array(zs)
        st["model"] = layer_oscillation(zs, z0, bag["H"], bag["U"], theta, law.f)
        st["model"]["zeta"] = zs
        st["phase_fit"] = fit_phase_profile(zs, lag, se, z0, theta, law.f, bag["H"], bag["U"])
        pf = st["phase_fit"]
        st["model_phase_fit"] = layer_oscillation(zs, z0, pf["H"], pf["U"], theta, law.f)
    return st


def summary(pr: dict) -> dict:
    """The numbers of :func:`profiles` for JSON (no per-depth arrays but the fit rows)."""
    out = {k: pr[k] for k in ("theta", "theta_sd", "d", "R", "half_width", "n_dumps",
                              "u_top_flow_state", "law", "material")}
    out["theta_deg"] = math.degrees(pr["theta"])
    out["stations"] = []
    for s in pr["stations"]:
        x = {k: s[k] for k in ("s", "zeta_0", "phi_bulk", "h_zero", "bagnold_fit", "linear_fit")}
        for k in ("bagnold_law", "phase_fit"):
            if k in s:
                x[k] = s[k]
        if "model" in s:
            x["tau_at_velocity_fit"] = [c["tau"] for c in s["model"]["components"]]
        x["rows"] = s["rows"]
        out["stations"].append(x)
    return out


def plot_profiles(pr: dict, png, title: str = "") -> Path:
    from continuum.tools.figures import pyplot
    plt = pyplot()
    d = pr["d"]
    nf = len(pr["law"]["f"])
    n = 1 + 2 * nf                          # the velocity, then amplitude and lag per f
    ncol = min(4, n)                        # a few panels per row
    nrow = -(-n // ncol)
    fig, grid = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 4.6 * nrow + 0.6), sharey=True,
                             squeeze=False)
    ax = grid.ravel()
    for a in ax[n:]:
        a.set_visible(False)
    for j, s in enumerate(pr["stations"]):
        c = f"C{j}"
        zeta = pr["zeta"]
        show = s["phi"] > 0.05
        zd = (zeta - s["zeta_0"]) / d
        lab = f"s = {s['s'] * 1e3:+.1f} mm"
        ax[0].plot(s["u_dh"][show], zd[show], "-", color=c, lw=1.5, label=f"DEM {lab}")
        b = s["bagnold_fit"]
        if np.isfinite(b["H"]):
            zz = np.linspace(0, b["H"], 60)
            ax[0].plot(b["U"] * (1 - (zz / b["H"]) ** 1.5), zz / d, "--", color=c, lw=1,
                       label=f"Bagnold fit U = {b['U']:.3f} m/s, H = {b['H'] * 1e3:.1f} mm "
                             f"(rms {b['rms_rel']:.1%})")
            lf = s["linear_fit"]
            zl = np.linspace(0, lf["H"], 20)
            ax[0].plot(lf["U"] * (1 - zl / lf["H"]), zl / d, ":", color=c, lw=0.8,
                       label=f"linear fit (rms {lf['rms_rel']:.1%})")
        for k, f in enumerate(pr["law"]["f"]):
            rows = [r for r in s["rows"] if r["f"] == f]
            if not rows:
                continue
            z = (np.array([r["zeta"] for r in rows]) - s["zeta_0"]) / d
            a1, a2 = ax[1 + 2 * k], ax[2 + 2 * k]
            a1.errorbar([r["amplitude_ratio"] for r in rows], z,
                        xerr=[1.96 * r["se_ratio_noise"] for r in rows], fmt="o", ms=3, color=c,
                        capsize=1, lw=0.6)
            lag = np.array([r["phase_lag_rad"] for r in rows])
            e = np.array([[r["phase_lag_rad"] - r["ci_low"], r["ci_high"] - r["phase_lag_rad"]]
                          for r in rows]).T
            a2.errorbar(lag, z, xerr=np.maximum(e, 0), fmt="o", ms=3, color=c, capsize=1, lw=0.6)
            if "model" in s:
                mz = (s["model"]["zeta"] - s["zeta_0"]) / d
                m = s["model"]["components"][k]
                a1.plot(m["amplitude_ratio"], mz, "-", color=c, lw=1)
                a2.plot(m["phase_lag_rad"], mz, "-", color=c, lw=1)
                mp = s["model_phase_fit"]["components"][k]
                a2.plot(mp["phase_lag_rad"], mz, "--", color=c, lw=1)
            a1.set_title(f"{f:.3f} Hz: u_x amplitude / drum", fontsize=8)
            a2.set_title(f"{f:.3f} Hz: δφ = φ_D − φ_P (lag +), 95 %", fontsize=8)
    ax[0].set_ylim(None, None)
    ax[0].invert_yaxis()
    ax[0].set_ylabel("(ζ − ζ₀)/d: depth below the half-φ surface")
    ax[0].set_xlabel("u_downhill [m/s]")
    ax[0].axvline(0, color="0.6", lw=0.5)
    ax[0].legend(fontsize=6)
    ax[1].plot([], [], "k-", label="linear μ(I) layer at the velocity fit's (H, U)")
    ax[2].plot([], [], "k--", label="linear layer at (H, U) fitted to δφ(ζ)")
    ax[1].legend(fontsize=6)
    ax[2].legend(fontsize=6)
    fig.suptitle((title + ": " if title else "") + f"drum depth profiles, θ = "
                 f"{math.degrees(pr['theta']):.2f}°, boxes |s − s_k| ≤ {pr['half_width'] * 1e3:.1f} mm, "
                 f"{pr['n_dumps']} dumps; intervals: the wider of the noise floor at unforced "
                 f"frequencies and a moving-block bootstrap (see the collective noise)",
                 fontsize=8, wrap=True)
    for r in range(1, nrow):                # every row's first panel says what the axis is
        grid[r][0].set_ylabel("(ζ − ζ₀)/d")
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.5 / (4.6 * nrow + 0.6)))
    return save_png(fig, png)


# --- the drum report of ``drumrheo compare`` ------------------------------------------------
def drum_report(run_dir, out_dir, *, u_top=None, material=None, progress: bool = False,
                stride: int = 4) -> dict:
    """Cross-section and depth profiles of one drum run: ``cross_section_<run>.png``,
    ``drum_profiles_<run>.png`` in ``out_dir`` and their numbers (figure keys
    ``cross_section``, ``drum_profiles``)."""
    from harness.report import drum_flow as DF
    from harness.run import Run
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    res = Run(run_dir).results
    cs = DF.cross_section(res, stride=stride, progress=progress)
    pr = profiles(res, material=material, u_top=u_top, progress=progress)
    figs = {"cross_section": str(DF.plot_cross_section(cs, out_dir / f"cross_section_{run_dir.name}.png",
                                                       title=run_dir.name)),
            "drum_profiles": str(plot_profiles(pr, out_dir / f"drum_profiles_{run_dir.name}.png",
                                               title=run_dir.name))}
    return {"cross_section": DF.cross_section_summary(cs), "profiles": summary(pr),
            "figures": figs}


def markdown_lines(dr: dict | None) -> list[str]:
    """The drum report's lines for ``summary.md``."""
    if not dr:
        return []
    if "error" in dr:
        return [f"- drum cross-section and profiles: not computed ({dr['error']})"]
    cs, pr = dr["cross_section"], dr["profiles"]
    L = [f"- cross-section: solid-body rotation of the deep bulk Ω = {cs['omega_fit']:.3f} rad/s "
         f"(drum {cs['omega_scene']:.3f}; rms departure {cs['solid_body_rms_rel']:.1%} of ΩR); "
         f"flowing-layer boundary (u·e_downhill = 0) {cs['h_centre'] * 1e3:.1f} mm below the "
         f"surface line at the chord middle"]
    for s in pr["stations"]:
        b, lf = s["bagnold_fit"], s["linear_fit"]
        law = s.get("bagnold_law", {})
        pf = s.get("phase_fit", {})
        L.append(f"- layer model at s = {s['s'] * 1e3:+.1f} mm: u_downhill zero at "
                 f"{s['h_zero'] * 1e3:.1f} mm; Bagnold shape fit U = {b['U']:.3f} m/s, H = "
                 f"{b['H'] * 1e3:.1f} mm below ζ₀ = {s['zeta_0'] * 1e3:.1f} mm (rms {b['rms_rel']:.1%} "
                 f"of U; a linear profile: {lf['rms_rel']:.1%})"
                 + (f"; the material's Bagnold u_top at H: {law['u_top']:.3f} m/s "
                    f"({law['ratio_to_fit']:.2f} × U)" if "u_top" in law else "")
                 + (f"; δφ(ζ) fitted best by H = {pf['H'] * 1e3:.1f} mm, U = {pf['U']:.3f} m/s "
                    f"(χ²/point {pf['chi2_per_point']:.2f}; at the velocity fit "
                    f"{pf['chi2_per_point_at_velocity_fit']:.2f}"
                    + (", at the search grid's edge" if pf.get("at_grid_edge") else "") + ")"
                    if pf else ""))
    L += ["", *(f"![{k}]({Path(v).name})" for k, v in dr.get("figures", {}).items()), ""]
    return L
