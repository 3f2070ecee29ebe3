"""Figures and Markdown of the drum campaign (``harness.campaign.drum``).

Every phase-lag figure draws the interval that sees the collective noise (top layer: the wider
of the noise floor and the moving-block bootstrap over time; camera: the widest of those and the
bootstrap over tracks), and states that tau does not involve the solid fraction phi (u_top is
measured).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from continuum.tools.figures import legend_below, note, pyplot, short_label
from continuum.tools.io import save_png

PHI_NOTE = ("τ = t_η f, t_η = 3 u_top/(2 μ g cosθ), u_top measured (camera tracks): τ does not "
            "involve the solid fraction φ. Error bars: 95 % interval that sees the collective "
            "noise (top layer: wider of noise floor at unforced k/T and moving-block bootstrap "
            "over time; camera: also the bootstrap over tracks).")


def _err(xs):
    e = np.array([[x["phase_lag_rad"] - x["ci_low"], x["ci_high"] - x["phase_lag_rad"]] for x in xs]).T
    return np.maximum(np.nan_to_num(e), 0.0)


def phi_note(fig, text=PHI_NOTE):
    """The note every drum figure carries: what tau is (no phi) and what the error bars see."""
    note(fig, text)


def fig2(results, out: Path) -> str:
    """delta_phi against f, one panel per grain size d, one colour per rotation rate."""
    from continuum import linear
    from continuum.params import tau_from_u_top
    plt = pyplot()
    ds = sorted({round(r["d"] * 1e3, 3) for r in results})
    oms = sorted({round(r["omega_hz"], 3) for r in results})
    fig, axs = plt.subplots(1, len(ds), figsize=(6.5 * len(ds), 7.2), squeeze=False)
    for i, r in enumerate(results):
        ax = axs[0][ds.index(round(r["d"] * 1e3, 3))]
        # one colour per rotation rate; per run when the runs share one
        c = f"C{(oms.index(round(r['omega_hz'], 3)) if len(oms) > 1 else i) % 10}"
        th = math.radians(r["theta_deg"])
        for src, mk, dx in (("top_layer", "o", 0.0), ("camera", "s", 0.02)):
            xs = [x for x in r["rows"] if x["source"] == src]
            if not xs:
                continue
            f = np.array([x["f"] for x in xs]) * (1 + dx)
            ax.errorbar(f, [x["phase_lag_rad"] for x in xs], yerr=_err(xs), fmt=mk, color=c,
                        mfc="none" if src == "camera" else None, capsize=3,
                        label=f"{short_label(r['run'])} Ω = {r['omega_hz']:.2f} Hz, "
                              f"θ = {r['theta_deg']:.1f}°: {src}")
        fmax = max(x["f"] for x in r["rows"])
        fg = np.linspace(0.0, 1.2 * fmax, 200)
        ax.plot(fg, linear.phase_lag(np.atleast_1d(tau_from_u_top(r["u_top"], fg, math.tan(th), th))),
                "-", color=c, lw=1, label=f"{short_label(r['run'])} linear μ(I), μ = tanθ = "
                                          f"{math.tan(th):.3f}")
        fa = [x for x in r["rows"] if x["source"] == "top_layer" and x["phase_lag_continuum_rad"] is not None]
        if fa:
            ax.plot([x["f"] for x in fa], [x["phase_lag_continuum_rad"] for x in fa], "x", ms=9,
                    color=c, label=f"{short_label(r['run'])} μ(I) at its superposed forcing "
                                   "(material file)")
    for d, ax in zip(ds, axs[0]):
        ax.set_title(f"d = {d:g} mm", fontsize=10)
        ax.set_xlabel("f [Hz]")
        ax.set_ylabel("δφ = φ_D − φ_P [rad] (95 %)")
        ax.axhline(0, color="0.6", lw=0.5)
        legend_below(ax)
    fig.suptitle("Fig. 2 in DEM: phase lag of the surface grains against the drum", fontsize=10)
    phi_note(fig)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return str(save_png(fig, out / "fig2_dphi_vs_f.png"))


def fig3(results, out: Path) -> str:
    """Collapse: delta_phi against tau with the run's fitted mu (filled) and tan theta (open)."""
    from continuum import linear
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    taus = [x["tau"] for r in results for x in r["rows"]]
    taus += [x["tau_fit"] for r in results for x in r["rows"] if x.get("tau_fit") is not None]
    tg = np.linspace(0, 1.15 * max(taus + [0.3]), 300)
    ax.plot(tg, linear.phase_lag(tg), "k-", label="continuum: linear μ(I) layer, δφ(τ)")
    tl = tg[tg <= 0.1]                      # the small-tau guide only over its range
    ax.plot(tl, 4 * np.pi / 3 * tl, "k:", lw=0.8, label="4πτ/3 (τ ≤ 0.1)")
    for i, r in enumerate(results):
        c = f"C{i % 10}"
        xs = [x for x in r["rows"] if x["source"] == "top_layer"]
        y = [x["phase_lag_rad"] for x in xs]
        mu = r["mu_fit"].get("mu")
        if mu is not None and math.isfinite(mu):
            ax.errorbar([x["tau_fit"] for x in xs], y, yerr=_err(xs), fmt="o", color=c, capsize=3,
                        label=f"{short_label(r['run'])}: fitted μ = {mu:.3f} ± "
                              f"{r['mu_fit'].get('se_mu', float('nan')):.3f}")
        ax.errorbar([x["tau"] for x in xs], y, yerr=_err(xs), fmt="o", color=c, mfc="none",
                    capsize=2, alpha=0.6,
                    label=f"{short_label(r['run'])}: μ = tanθ = {r['tan_theta']:.3f}")
    ax.set_xlabel("τ = t_η / t_f")
    ax.set_ylabel("δφ [rad] (95 %, top layer)")
    ax.set_title("Fig. 3 in DEM: collapse against t_η/t_f", fontsize=10)
    legend_below(ax)
    phi_note(fig)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return str(save_png(fig, out / "fig3_collapse.png"))


def mu_figure(results, out: Path, paper=(0.45, 0.54)) -> str:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    tt = np.array([r["tan_theta"] for r in results])
    mu = np.array([r["mu_fit"].get("mu", np.nan) for r in results], float)
    se = np.array([r["mu_fit"].get("se_mu", np.nan) for r in results], float)
    lo = min(np.nanmin(np.r_[tt, mu, paper[0]]), 0.3) * 0.9
    hi = max(np.nanmax(np.r_[tt, mu, paper[1]]), 0.6) * 1.1
    ax.axhspan(*paper, color="0.85", label=f"paper: μ = {paper[0]}–{paper[1]}")
    ax.plot([lo, hi], [lo, hi], "k--", lw=1, label="μ = tanθ (steady GDR-MiDi)")
    ax.errorbar(tt, mu, yerr=1.96 * np.nan_to_num(se), fmt="o", capsize=3,
                label="DEM: μ fitted to δφ(f), 95 %")
    for r, x, y in zip(results, tt, mu):
        if math.isfinite(y):
            ax.annotate(short_label(r["run"]), (x, y), fontsize=6, xytext=(3, 3),
                        textcoords="offset points")
    ax.set_xlim(lo, hi)
    ax.set_xlabel("tan θ (DEM surface)")
    ax.set_ylabel("fitted μ")
    legend_below(ax, ncol=1, fontsize=7)
    fig.tight_layout()
    return str(save_png(fig, out / "mu_vs_tan_theta.png"))


def cost_figure(cvc, out: Path) -> str:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    fs = sorted({x["f"] for x in cvc["table"]})
    for src, mk in (("top_layer", "o"), ("camera", "s")):
        xs = [x for x in cvc["table"] if x["source"] == src]
        for j, f in enumerate(fs):
            pts = sorted((x["cpu_min"], x["ci_half_rad"]) for x in xs if x["f"] == f)
            if pts:
                ax.plot(*zip(*pts), mk, color=f"C{j % 10}", mfc="none" if src == "camera" else None,
                        label=f"{src}, {f:.3g} Hz (windows of the record)")
        for x in cvc["projection"]:
            if x["source"] == src and x["cpu_min_for_target"] is not None:
                ax.plot([x["cpu_min"], x["cpu_min_for_target"]], [x["ci_half_rad"], cvc["target_rad"]],
                        ":", color=f"C{fs.index(x['f']) % 10}", lw=0.8)
                ax.plot(x["cpu_min_for_target"], cvc["target_rad"], "*", ms=8,
                        color=f"C{fs.index(x['f']) % 10}", mfc="none" if src == "camera" else None)
    ref = [x for x in cvc["projection"] if x["cpu_min_for_target_if_p_half"] is not None]
    if ref:
        ax.plot([x["cpu_min_for_target_if_p_half"] for x in ref], [cvc["target_rad"]] * len(ref),
                "+", color="0.4", ms=9, label="±0.03 if p = 1/2 (white-noise reference, not measured)")
    ax.axhline(cvc["target_rad"], color="k", ls="--", lw=0.8, label="±0.03 rad")
    ax.axvline(30, color="0.5", ls=":", lw=0.8, label="30 CPU-min per curve")
    ax.set_xscale("log")
    ax.set_yscale("log")
    p = ", ".join(f"{k}: p = {v:.2f}" for k, v in cvc["exponent_by_source"].items() if math.isfinite(v))
    ax.set_title(f"CPU-minutes against the 95 % half-width of δφ (stars: ±0.03 at hw ∝ L^−p, {p})",
                 fontsize=8)
    ax.set_xlabel("CPU minutes of a run with that record (preparation + record)")
    ax.set_ylabel("95 % CI half-width of δφ [rad]")
    ax.legend(fontsize=6)
    fig.tight_layout()
    return str(save_png(fig, out / "cost_vs_ci.png"))


def redraw(summary_path, out: Path | None = None) -> dict:
    """The campaign's figures again from its committed summary.json alone (the runs' rows and
    entries are all the figures read): {name: path}."""
    import json
    p = Path(summary_path)
    s = json.loads(p.read_text())
    results = [dict(r, rows=[x for x in s["rows"] if x["run"] == r["run"]]) for r in s["runs"]]
    return figures(results, s["cost_vs_ci"], Path(out) if out else p.parent)


def figures(results, cvc, out: Path) -> dict:
    return {"fig2_dphi_vs_f": fig2(results, out), "fig3_collapse": fig3(results, out),
            "mu_vs_tan_theta": mu_figure(results, out), "cost_vs_ci": cost_figure(cvc, out)}


def _f(v, fmt=".3f") -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def _fa(fa) -> str:
    if isinstance(fa, dict):
        return (f"finite-amplitude layer under the run's superposed law ({fa.get('solver')}), "
                f"material {fa.get('material')}: μs = {fa.get('mu_s', float('nan')):.3g}, "
                f"μ2 = {fa.get('mu_2', float('nan')):.3g}, I0 = {fa.get('i0', float('nan')):.3g}")
    return str(fa or "linear closed form only")


def markdown(s: dict) -> str:
    L = ["# Drum campaign: δφ(f) of the surface grains, DEM against μ(I)", "",
         "δφ = φ_D − φ_P (grains lagging the drum positive), wrapped to [−π/2, 3π/2). "
         f"Contract rows: source `{s['contract_source']}` (every grain within 1 d of the fitted "
         "surface line over the central chord); `camera` rows beside them. " + PHI_NOTE, ""]
    if s.get("calibration"):
        c = s["calibration"]["parameters"]
        L += [f"Calibration ({s['calibration']['file']}): {c.get('param')} = {c.get('value')} for "
              f"θ = {_f(c.get('theta_deg'), '.2f')}° (target {c.get('target_deg')}°), "
              f"{len(s['calibration']['runs'])} runs.", ""]
    for r in s["runs"]:
        mf = r["mu_fit"]
        L += [f"## {r['run']}", "",
              f"- d = {r['d'] * 1e3:.2f} mm, Ω = {r['omega_hz']:.3f} Hz ({r['omega']:.4g} rad/s), slab "
              f"{_f(r['slab_length'] * 1e3, '.1f')} mm; θ = {r['theta_deg']:.2f}° (per-frame sd "
              f"{r['theta_sd_deg']:.1f}°), h = {_f((r['h'] or float('nan')) * 1e3, '.2f')} mm "
              f"({r['h_method']})",
              f"- u_top = {r['u_top']:.4f} m/s (camera tracks; top layer {_f(r['u_top_top_layer'], '.4f')}), "
              f"t_η = {r['t_eta']:.4f} s; {r['n_components']} components, drum velocity amplitudes "
              + ", ".join(f"{v * 1e3:.2f}" for v in r["V_drum"]) + " mm/s",
              f"- record {r['record_s']:.3f} s; top layer {r['n_top_mean']:.0f} grains per dump; "
              f"{r['n_tracks']} camera tracks; drum against its law {r['base_check_m']:.2g} m",
              f"- engine CPU {r['cost']['cpu_s'] / 60:.2f} min (record {r['cost']['record_cpu_s'] / 60:.2f} min)",
              f"- fitted μ = {_f(mf.get('mu'))} ± {_f(mf.get('se_mu'))} ({mf.get('method', '')}); "
              f"tanθ = {r['tan_theta']:.3f}; the paper 0.45–0.54",
              f"- continuum at the forcing: {_fa(r['continuum'].get('finite_amplitude'))}",
              "", "| source | f [Hz] | τ | a | δφ [rad] | 95 % CI | δφ linear | δφ at forcing |",
              "|---|---|---|---|---|---|---|---|"]
        for x in [y for y in s["rows"] if y["run"] == r["run"]]:
            L.append(f"| {x['source']} | {x['f']:.4g} | {x['tau']:.3f} | {x['a']:.3f} | "
                     f"{x['phase_lag_rad']:.3f} | [{x['ci_low']:.3f}, {x['ci_high']:.3f}] | "
                     f"{x['phase_lag_linear_rad']:.3f} | {_f(x['phase_lag_continuum_rad'])} |")
        L.append("")
    cvc = s["cost_vs_ci"]
    L += ["## CPU-minutes against the 95 % half-width", "",
          "| run | source | window | record [s] | f [Hz] | a | ±CI [rad] | CPU-min |",
          "|---|---|---|---|---|---|---|---|"]
    for x in cvc["table"]:
        L.append(f"| {x['run']} | {x['source']} | {x['window']} | {x['record_s']:.3f} | {x['f']:.4g} | "
                 f"{x['a']:.3f} | {x['ci_half_rad']:.3f} | {x['cpu_min']:.2f} |")
    L += ["", "Measured exponent of hw ∝ L^−p (one log–log slope per source over every run and component, each with its own intercept): " + ", ".join(
        f"{k} p = {_f(v, '.2f')}" for k, v in cvc["exponent_by_source"].items()), "",
          "| run | source | f [Hz] | ±CI full [rad] | p (own) | record for ±0.03 [s] | CPU-min for ±0.03 | "
          "reference p = 1/2: record [s] | CPU-min |",
          "|---|---|---|---|---|---|---|---|---|"]
    for x in cvc["projection"]:
        L.append(f"| {x['run']} | {x['source']} | {x['f']:.4g} | {x['ci_half_rad']:.3f} | "
                 f"{_f(x['exponent_own'], '.2f')} | {_f(x['record_s_for_target'], '.1f')} | "
                 f"{_f(x['cpu_min_for_target'], '.1f')} | {_f(x['record_s_for_target_if_p_half'], '.0f')} | "
                 f"{_f(x['cpu_min_for_target_if_p_half'], '.0f')} |")
    L += ["", "The projection uses the exponent measured on the windows of the records (pooled "
          "per source, each (run, f) with its own intercept); where it is not positive no "
          "projection is made. The p = 1/2 columns are a reference (white noise), not a measurement."]
    L += ["", "Per curve (all components at ±0.03): " + "; ".join(
        f"{c['run']} {c['source']}: {_f(c['cpu_min_for_target_curve'], '.1f')} CPU-min "
        f"(reference p = 1/2: {_f(c['cpu_min_for_target_curve_if_p_half'], '.0f')})"
        for c in cvc["curves"]), ""]
    L += ["## Figures", ""] + [f"![{k}]({Path(p).name})" for k, p in s["figures"].items()] + [""]
    return "\n".join(L)
