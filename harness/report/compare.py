"""DEM phase lags against the mu(I) continuum: ``drumrheo compare RUN_DIR... [--out DIR]``.

For each run: DEM -> tracks (virtual camera; cached in ``OUT/tracks/<run>.h5``) -> phase
lag per drum frequency (``harness.measure.phase``) -> the continuum's linear response for the DEM's
own flow state:

* ``tau = 3 u_top f / (2 mu g cos theta)`` with u_top from the camera tracks and theta from the
  DEM surface; two values of mu: ``tan theta`` (steady GDR-MiDi, the prediction) and mu fitted
  to the DEM delta_phi(f) (the paper's procedure, :func:`fit_mu`);
* ``delta_phi_pred = continuum.linear.phase_lag(tau)``, ``amplitude_ratio(tau)``;
* the steady Bagnold state of ``continuum.params.LayerParams(d, theta, h)`` beside it
  (its u_top against the DEM's), when theta is admissible for its friction law.

Report folder: ``summary.json``, ``summary.md``, ``dphi_vs_f.png`` (DEM points with the
continuum curves), ``collapse.png`` (delta_phi against tau, DEM points on the continuum
curve), ``mu_vs_tan_theta.png`` and ``phase_<run>.png`` per run.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError
from continuum.tools.io import atomic_write_text, save_png, write_json

# --- the comparison of one run -------------------------------------------------------------
PHI_CONTINUUM = 0.6   # solid fraction of the Bagnold reference (continuum.params.LayerParams.phi)


def continuum_prediction(u_top, theta, f, mu=None, d=None, h=None, phi=PHI_CONTINUUM,
                         material=None) -> dict:
    """Linear continuum response at the DEM's flow state (mu default tan theta).

    tau = 3 u_top f / (2 mu g cos theta) uses the DEM's measured u_top, so the delta_phi and
    amplitude-ratio curves do not involve the solid fraction phi; phi enters only the steady
    Bagnold reference (its u_top and t_eta from (d, theta, h): C = I* sqrt(phi g cos theta)/d).
    ``material`` (``continuum.material.Material``, ``--material FILE``): the Bagnold reference
    uses that law and phi (e.g. the DEM material's own, dem_inputs/materials/glass-2mm.toml)
    instead of the default glass law."""
    from continuum import linear
    from continuum.params import tau_from_u_top
    mu = math.tan(theta) if mu is None else mu
    tau = tau_from_u_top(u_top, f, mu, theta)
    out = {"mu": mu, "phi": phi, "tau": tau.tolist(), "dphi": linear.phase_lag(tau).tolist(),
           "amplitude_ratio": linear.amplitude_ratio(tau).tolist()}
    if d is not None and h is not None and h > 0:
        try:
            from continuum.params import LayerParams
            lp = (material.layer(math.degrees(theta), h, d=d) if material is not None
                  else LayerParams(d=d, theta_deg=math.degrees(theta), h=h, phi=phi))
            phi = lp.phi
            out["phi"] = phi
            out["bagnold"] = {"u_top": lp.u_top, "t_eta": lp.t_eta,
                              "tau": np.atleast_1d(lp.tau(np.asarray(f, float))).tolist(),
                              "params": {"d": d, "theta_deg": math.degrees(theta), "h": h, "phi": phi,
                                         "mu_s": lp.mu_s, "mu_2": lp.mu_2, "i0": lp.i0},
                              "law": (material.summary() if material is not None
                                      else "continuum.params.LayerParams defaults")}
        except InputError as exc:
            out["bagnold"] = {"error": str(exc)}
    return out


def fit_mu(f, dphi, dphi_err, u_top, theta) -> dict:
    """Effective friction mu from the DEM's delta_phi(f) [rad], theta [rad]: the paper's
    linear-regime fit (``continuum.fit.fit_mu``), its closed-form model where fewer than 2
    points lie in the linear regime (also the exact root for a single frequency)."""
    from continuum import fit as cfit
    f = np.atleast_1d(np.asarray(f, float))
    last = ""
    for model in ("linear", "closed_form"):
        try:
            r = cfit.fit_mu(f, dphi, dphi_err, u_top, math.degrees(theta), model=model, n_boot=0)
        except (cfit.FitError, InputError) as exc:
            last = str(exc)
            continue
        d = r.as_dict()
        d.update(se_mu=d["mu_err"], method=f"continuum.fit.fit_mu (model={model})",
                 tau=tau_of(u_top, f, r.mu, theta).tolist(), used=np.asarray(r.used).tolist())
        return d
    return {"mu": float("nan"), "se_mu": float("nan"), "method": f"not fitted: {last}"}


def tau_of(u_top, f, mu, theta):
    from continuum.params import tau_from_u_top
    return np.atleast_1d(tau_from_u_top(u_top, f, mu, theta))


def compare_run(run_dir, out_dir: Path, camera=None, n_boot=300, progress=True,
                material=None) -> dict:
    """One run: tracks through ``camera`` (a harness.tracks.camera.Camera; default Camera(),
    image size fitted to the periodic box), phase lags, the continuum at its flow state."""
    from harness.measure.phase import phase_table, plot_phase
    from harness.dem.store import RESULTS
    from harness.tracks import format as T
    from harness.tracks.from_dem import run_to_tracks
    run_dir = Path(run_dir)
    name = run_dir.name
    tpath = out_dir / "tracks" / f"{name}.h5"
    res = run_dir / RESULTS
    if tpath.is_file() and res.is_file() and tpath.stat().st_mtime >= res.stat().st_mtime:
        tr = T.read_tracks(tpath)                      # resume: tracks already made
    else:
        tr = run_to_tracks(run_dir, camera, out=tpath, progress=progress)
    rows = phase_table(tr, n_boot=n_boot)
    plot_phase(tr, rows, out_dir / f"phase_{name}.png")
    flow = tr.meta.get("flow", {})
    theta, h, d = float(flow["theta"]), flow.get("h"), flow.get("d")
    f = np.array([r["f"] for r in rows])
    dphi = np.array([r["phase_lag_rad"] for r in rows])
    u_top = rows[0]["u_top"]
    pred = continuum_prediction(u_top, theta, f, d=d, h=h, material=material)
    # the error of each delta_phi: the larger of the bootstrap over tracks and the noise floor
    # at unforced frequencies (the bootstrap misses noise the surface grains share)
    err = np.array([max((r["ci_high"] - r["ci_low"]) / (2 * 1.96) if np.isfinite(r["ci_high"] - r["ci_low"])
                        else 0.0, r.get("se_phi_noise", 0.0), 1e-6) for r in rows])
    fit = fit_mu(f, dphi, err, u_top, theta)
    pred_fit = continuum_prediction(u_top, theta, f, mu=fit["mu"] if math.isfinite(fit["mu"]) else math.tan(theta))
    for j, r in enumerate(rows):
        r.update(run=name, tau_tan=pred["tau"][j], dphi_continuum=pred["dphi"][j],
                 amplitude_ratio_continuum=pred["amplitude_ratio"][j],
                 tau_fit=pred_fit["tau"][j], mu_fit=fit["mu"], se_phi_used=float(err[j]))
    forcing = tr.meta["source"].get("forcing", [])
    from harness.report.drum_profiles import drum_report
    try:                      # the cross-section and "is the drum an incline?" (drum_flow)
        drum = drum_report(run_dir, out_dir, u_top=u_top, material=material, progress=progress)
    except InputError as exc:
        drum = {"error": str(exc)}
    return {"drum_flow": drum, "run": name, "run_dir": str(run_dir), "tracks": str(tpath), "rows": rows,
            "theta_deg": math.degrees(theta), "tan_theta": math.tan(theta), "h": h, "d": d,
            "u_top": u_top, "u_top_dem": flow.get("u_top_dem"), "h_method": flow.get("h_method"),
            "mu_fit": fit, "continuum": pred, "forcing": forcing,
            "n_tracks": rows[0]["n_tracks"] if rows else 0,
            "n_frames": int(len(tr.drum)), "record_s": len(tr.drum) / tr.fps, "fps": tr.fps,
            "grains_per_frame": float(tr.features.groupby("frame").size().mean()),
            "noise_probe_f": rows[0].get("noise_probe_f", []) if rows else [],
            "noise_probe_m_s": rows[0].get("noise_probe_m_s", []) if rows else [],
            "phi_continuum": pred["phi"],
            "theta_sd_deg": math.degrees(float(flow.get("theta_sd", 0.0) or 0.0)),
            # the fits behind theta (tracks made before it was the dynamic angle: n_frames)
            "theta_frames": int(flow.get("n_angle_frames") or flow.get("n_frames", 1) or 1),
            "theta_se_deg": flow.get("theta_se_deg"),
            "record_note": tr.meta["source"].get("record_note", ""),
            "spinup": spinup_state(run_dir)}


def _deg(x) -> str:
    return "n/a" if x is None or not math.isfinite(float(x)) else f"{float(x):.2f}°"


def spinup_state(run_dir) -> dict:
    """What the run's own steady-flow detection decided (markers the deck prints, kept in
    status.json): steady or not, chunks used, the last relative change of the mean KE."""
    from harness.run import Run
    return Run(run_dir).spinup


# --- figures ---------------------------------------------------------------------------------
def _save(fig, path: Path):
    return save_png(fig, path)


def _phi_note(results) -> str:
    phi = results[0].get("phi_continuum", PHI_CONTINUUM) if results else PHI_CONTINUUM
    r = results[0] if results else {}
    rec = (f"\nrecord {r['record_s']:.3f} s ({r['n_frames']} frames), {r['n_tracks']} tracks"
           if "record_s" in r else "")
    return (f"continuum: linear μ(I) layer at the DEM's u_top (τ does not involve φ);\n"
            f"solid fraction φ = {phi:g} in the Bagnold reference (P = φ ρ_p g z cosθ){rec}")


def figures(results: list[dict], out: Path) -> dict:
    from continuum.tools.figures import pyplot
    plt = pyplot()
    from continuum import linear
    paths = {}
    # delta_phi(f)
    fig, ax = plt.subplots(figsize=(7, 5))
    for i, r in enumerate(results):
        c = f"C{i % 10}"
        f = np.array([x["f"] for x in r["rows"]])
        y = np.array([x["phase_lag_rad"] for x in r["rows"]])
        lo = y - np.array([x["ci_low"] for x in r["rows"]])
        hi = np.array([x["ci_high"] for x in r["rows"]]) - y
        lo, hi = np.nan_to_num(lo), np.nan_to_num(hi)
        en = 1.96 * np.array([x.get("se_phi_noise", np.nan) for x in r["rows"]])
        ax.errorbar(f, y, yerr=np.nan_to_num(np.minimum(en, 3.0)), fmt="none", color=c, alpha=0.35,
                    lw=6, label="95 % from the noise floor (unforced frequencies)")
        ax.errorbar(f, y, yerr=[np.maximum(lo, 0), np.maximum(hi, 0)], fmt="o", color=c, capsize=3,
                    label=f"DEM {r['run']} (θ={r['theta_deg']:.1f}°), 95 % bootstrap over tracks")
        fg = np.linspace(0, max(4.5, f.max() * 1.15), 200)
        th = math.radians(r["theta_deg"])
        ax.plot(fg, linear.phase_lag(tau_of(r["u_top"], fg, math.tan(th), th)), "-", color=c,
                lw=1.2, label=f"continuum, μ = tanθ = {math.tan(th):.3f}")
        if math.isfinite(r["mu_fit"]["mu"]):
            ax.plot(fg, linear.phase_lag(tau_of(r["u_top"], fg, r["mu_fit"]["mu"], th)), "--",
                    color=c, lw=1, label=f"continuum, fitted μ = {r['mu_fit']['mu']:.3f}")
    ax.axhline(0, color="0.6", lw=0.5)
    ax.set_xlabel("f [Hz]")
    ax.set_ylabel("δφ = φ_D − φ_P [rad]")
    ax.set_title("phase lag of the surface grains: DEM against the μ(I) continuum")
    ax.legend(fontsize=7, loc="upper left")
    fig.text(0.01, 0.01, _phi_note(results), fontsize=7, va="bottom")
    fig.tight_layout(rect=(0, 0.09, 1, 1))
    paths["dphi_vs_f"] = str(_save(fig, out / "dphi_vs_f.png"))
    # collapse
    fig, ax = plt.subplots(figsize=(6.5, 5))
    allt = [t for r in results for t in (x["tau_tan"] for x in r["rows"])]
    tmax = max(0.3, 1.2 * max(allt + [x["tau_fit"] for r in results for x in r["rows"]]))
    tg = np.linspace(0, tmax, 300)
    ax.plot(tg, linear.phase_lag(tg), "k-", label="continuum (linear μ(I) layer)")
    ax.plot(tg, 4 * np.pi / 3 * tg, "k:", lw=0.8, label="4πτ/3 (linear regime)")
    for i, r in enumerate(results):
        c = f"C{i % 10}"
        y = np.array([x["phase_lag_rad"] for x in r["rows"]])
        e = honest_error(r["rows"])
        ax.errorbar([x["tau_tan"] for x in r["rows"]], y, yerr=e, fmt="o", color=c,
                    mfc="none", capsize=2, label=f"{r['run']}: τ with μ = tanθ")
        ax.errorbar([x["tau_fit"] for x in r["rows"]], y, yerr=e, fmt="s", color=c, ms=4,
                    capsize=2, label=f"{r['run']}: τ with fitted μ")
    ax.set_xlabel("τ = t_η / t_f = 3 u_top f / (2 μ g cosθ)")
    ax.set_ylabel("δφ [rad] (95 %: wider of noise floor and bootstrap over tracks)")
    ax.set_title("collapse")
    ax.legend(fontsize=7, loc="upper left")
    fig.text(0.01, 0.01, _phi_note(results), fontsize=7, va="bottom")
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    paths["collapse"] = str(_save(fig, out / "collapse.png"))
    # mu against tan theta
    fig, ax = plt.subplots(figsize=(5, 4.5))
    tt = np.array([r["tan_theta"] for r in results])
    mu = np.array([r["mu_fit"]["mu"] for r in results])
    se = np.array([r["mu_fit"].get("se_mu", np.nan) for r in results])
    ax.errorbar(tt, mu, yerr=np.where(np.isfinite(se), se, 0), fmt="o", capsize=3,
                label="DEM, fitted μ")
    g = np.linspace(0.8 * min(tt.min(), np.nanmin(mu)), 1.2 * max(tt.max(), np.nanmax(mu)), 10)
    ax.plot(g, g, "k--", lw=1, label="μ = tanθ (steady GDR-MiDi)")
    ax.set_xlabel("tan θ (DEM surface)")
    ax.set_ylabel("μ fitted to δφ(f)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths["mu_vs_tan_theta"] = str(_save(fig, out / "mu_vs_tan_theta.png"))
    return paths


def honest_error(rows) -> np.ndarray:
    """(2, n) error bars of delta_phi: the wider of the bootstrap over tracks and the
    noise-floor interval below and above (the bootstrap alone misses the noise the surface
    grains share: about +-0.1 rad against +-0.38 rad on the demo drum)."""
    lo = [np.nanmax([x["phase_lag_rad"] - x["ci_low"], x["phase_lag_rad"] - x.get("ci_noise_low", np.nan)])
          for x in rows]
    hi = [np.nanmax([x["ci_high"] - x["phase_lag_rad"], x.get("ci_noise_high", np.nan) - x["phase_lag_rad"]])
          for x in rows]
    return np.maximum(np.nan_to_num(np.array([lo, hi], float)), 0)


def markdown(results: list[dict], paths: dict) -> str:
    L = ["# DEM phase lag against the μ(I) continuum", "",
         "δφ = φ_D − φ_P (grains lagging the drum positive), wrapped to [−π/2, 3π/2); "
         "95 % bootstrap interval over tracks. τ = 3 u_top f / (2 μ g cosθ); continuum = "
         "`continuum.linear.phase_lag(τ)`.", ""]
    for r in results:
        L += [f"## {r['run']}", "",
              f"- θ = {r['theta_deg']:.2f}° (tanθ = {r['tan_theta']:.3f}; mean surface line of "
              f"{r.get('theta_frames', 1)} frames, SE {_deg(r.get('theta_se_deg'))} from 5 time "
              f"blocks, per-frame sd {r.get('theta_sd_deg', 0.0):.1f}°), h = "
              f"{(r['h'] or float('nan')) * 1e3:.2f} mm ({r['h_method']}), d = "
              f"{(r['d'] or float('nan')) * 1e3:.2f} mm",
              f"- u_top = {r['u_top']:.4f} m/s (camera tracks, chord window); DEM surface grains "
              f"{(r['u_top_dem'] or float('nan')):.4f} m/s; {r['n_tracks']} tracks",
              f"- record: {r.get('record_s', float('nan')):.3f} s, {r.get('n_frames', 0)} frames at "
              f"{r.get('fps', float('nan')):g} fps, {r.get('grains_per_frame', float('nan')):.1f} "
              f"visible grains per frame",
              f"- noise floor (rms fitted u_x amplitude at unforced frequencies k/T, "
              f"{_fmt_band(r.get('noise_probe_f', []))}): " + ", ".join(
                  f"{x.get('noise_floor_m_s', float('nan')) * 1e3:.2f} mm/s at {x['f']:.3f} Hz"
                  for x in r["rows"]) + "; forced grain velocity amplitudes " + ", ".join(
                  f"{x.get('A_grains_m', float('nan')) * 2 * math.pi * x['f'] * 1e3:.2f}"
                  for x in r["rows"]) + " mm/s",
              f"- continuum curves: τ from the DEM's u_top (no φ); Bagnold reference with "
              f"solid fraction φ = {r.get('phi_continuum', PHI_CONTINUUM):g}",
              f"- fitted μ = {r['mu_fit']['mu']:.3f} ± {r['mu_fit'].get('se_mu', float('nan')):.3f}"
              f" ({r['mu_fit'].get('method', '')})"]
        bag = r["continuum"].get("bagnold", {})
        if "u_top" in bag:
            L.append(f"- Bagnold steady state for (d, θ, h): u_top = {bag['u_top']:.4f} m/s, "
                     f"t_η = {bag['t_eta']:.4f} s")
        elif "error" in bag:
            L.append(f"- Bagnold steady state: {bag['error']}")
        if r.get("record_note"):
            L.append(f"- note: {r['record_note']}")
        sp = r.get("spinup") or {}
        if sp and sp["steady"]:
            L.append(f"- spin-up: steady flow detected in the run after {sp['chunks']} chunks")
        elif sp:
            L.append(f"- **warning: spin-up not steady** after its maximum of {sp['chunks']} chunks "
                     f"(last relative change of the mean kinetic energy {sp['last_rel_change']:.2f}): "
                     f"the record starts while the flow still changes; read the lags with that in mind")
        from harness.report.drum_profiles import markdown_lines
        L += markdown_lines(r.get("drum_flow"))
        L += ["", "| f [Hz] | δφ DEM [rad] | 95 % CI (bootstrap) | 95 % CI (noise floor) | SNR | "
                  "τ (μ=tanθ) | δφ continuum | A_P/A_D DEM | A_P/A_D continuum |",
              "|---|---|---|---|---|---|---|---|---|"]
        nan = float("nan")
        for x in r["rows"]:
            L.append(f"| {x['f']:.3f} | {x['phase_lag_rad']:.4f} | [{x['ci_low']:.4f}, "
                     f"{x['ci_high']:.4f}] | [{x.get('ci_noise_low', nan):.3f}, "
                     f"{x.get('ci_noise_high', nan):.3f}] | {x.get('snr', nan):.1f} | "
                     f"{x['tau_tan']:.4f} | {x['dphi_continuum']:.4f} | "
                     f"{x['amplitude_ratio']:.3f} ± {1.96 * x.get('se_ratio_noise', nan):.3f} | "
                     f"{x['amplitude_ratio_continuum']:.3f} |")
        L += ["", "SNR = grain velocity amplitude / noise floor; the noise-floor interval is "
                  "δφ ± 1.96 σ_V/(√2 V) and the A_P/A_D error ± 1.96 σ_V/(√2 V_D) (harness/measure/phase.py); "
                  "the μ fit weights each δφ by the larger of the two errors."]
        L.append("")
    L += ["## Figures", ""] + [f"- `{Path(p).name}`" for p in paths.values()] + [""]
    L += [f"![δφ(f)]({Path(paths['dphi_vs_f']).name})", "",
          f"![collapse]({Path(paths['collapse']).name})", ""]
    return "\n".join(L)


def _fmt_band(fs) -> str:
    if not len(fs):
        return "none"
    return f"{len(fs)} probes {min(fs):.2f}-{max(fs):.2f} Hz"


def run_compare(runs, out, camera=None, n_boot=300, progress=True, material=None,
                **layer_kw) -> dict:
    """Drum runs: the report above (``material``: a loaded continuum material for the Bagnold
    reference). Inclined-layer runs (all of ``runs``): the layer report of
    ``harness.report.layer_compare.compare_layer_runs`` (``layer_kw``: baseline, skip,
    with_camera, tracks_dir, profiles; ``material``: the material file's path)."""
    from harness.report.layer_compare import compare_layer_runs, is_layer_run
    kinds = [is_layer_run(r) for r in runs]
    if any(kinds):
        if not all(kinds):
            raise InputError("RUN_DIR", ", ".join(str(r) for r, k in zip(runs, kinds) if not k),
                             "runs of one kind: all inclined layers or all drums")
        return compare_layer_runs(runs, out, n_boot=n_boot, progress=progress,
                                  material=material, **layer_kw)
    if layer_kw.get("baseline"):
        raise InputError("--baseline", layer_kw["baseline"], "only for inclined-layer runs")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for i, rd in enumerate(runs):
        if progress:
            print(f"[compare] run {i + 1}/{len(runs)}: {rd}", file=sys.stderr, flush=True)
        results.append(compare_run(rd, out, camera, n_boot=n_boot, progress=progress,
                                   material=material))
    paths = figures(results, out)
    for i, r in enumerate(results):           # figure keys cross_section, drum_profiles
        for k, p in (r.get("drum_flow", {}).get("figures") or {}).items():
            paths[k if i == 0 else f"{k}_{r['run']}"] = p
    summary = {"report": str(out), "figures": paths, "runs": results}
    write_json(out / "summary.json", summary)
    atomic_write_text(out / "summary.md", markdown(results, paths))
    return summary
