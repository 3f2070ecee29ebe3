"""Collapse plot of the sweep: delta_phi vs tau = t_eta/t_f, log-log as in the paper's figure.

One column per amplitude case (small amplitude, a fixed fraction of u_top, a fixed physical
displacement). Top row: every curve (thin lines), the exact linear response (closed form) and the
linear regime delta_phi = 4 pi tau / 3 (dashed, "an extension of the linear regime" as in the
paper). Bottom row: delta_phi minus the closed form, to show how well (or not) the curves collapse.
Every figure states phi (the solid fraction in P) and the sweep's ranges.
"""
from __future__ import annotations

import math

import numpy as np

from .tools.io import save_png
from .params import G


def collapse_stats(table, columns, tau_lo=0.01, tau_hi=3.0) -> dict:
    """Spread of the collapse: max |delta_phi - closed form| and max over-curve spread in tau bins."""
    from .linear import phase_lag
    c = {k: i for i, k in enumerate(columns)}
    ok = table[:, c["ok"]] == 1
    tau = table[ok, c["tau"]]
    dp = table[ok, c["phase_lag_rad"]]
    sel = (tau >= tau_lo) & (tau <= tau_hi)
    dev = dp[sel] - phase_lag(tau[sel])
    rel = dev / phase_lag(tau[sel])
    return {"points": int(sel.sum()), "max_abs_dev_rad": float(np.max(np.abs(dev))) if dev.size else 0.0,
            "max_rel_dev": float(np.max(np.abs(rel))) if rel.size else 0.0,
            "tau_of_max_dev": float(tau[sel][np.argmax(np.abs(dev))]) if dev.size else float("nan"),
            "failed_points": int(np.sum(~ok)), "tau_window": [tau_lo, tau_hi]}


def plot_collapse(cases, path: str, phi: float, title_extra: str = "") -> str:
    """cases: list of (label, table, columns). Writes a PNG atomically; returns the path."""
    from .tools.figures import pyplot
    plt = pyplot()
    from .linear import phase_lag, linear_regime_slope
    n = len(cases)
    fig, axs = plt.subplots(2, n, figsize=(5.2 * n, 8.2), squeeze=False,
                            gridspec_kw={"height_ratios": [3, 1.4]})
    tt = np.geomspace(1e-4, 20, 400)
    for j, (label, tab, cols) in enumerate(cases):
        c = {k: i for i, k in enumerate(cols)}
        ax, bx = axs[0, j], axs[1, j]
        curves = np.unique(tab[:, c["curve"]])
        for cid in curves:
            rows = tab[(tab[:, c["curve"]] == cid) & (tab[:, c["ok"]] == 1)]
            if rows.shape[0] == 0:
                continue
            o = np.argsort(rows[:, c["tau"]])
            t, p = rows[o, c["tau"]], rows[o, c["phase_lag_rad"]]
            pos = p > 0
            ax.loglog(t[pos], p[pos], "-", color="k", lw=0.6, alpha=0.4)
            bx.semilogx(t, p - phase_lag(t), "-", color="k", lw=0.5, alpha=0.4)
        ax.loglog(tt, phase_lag(tt), "r:", lw=1.3, zorder=5,
                  label="exact linear response (closed form)")
        ax.loglog(tt, linear_regime_slope() * tt, "k--", lw=1.2,
                  label=r"linear regime $\delta\phi = 4\pi\tau/3$")
        ax.plot([], [], "-", color="k", label=f"{len(curves)} sweep curves (model)")
        ax.set_xlim(1e-4, 20)
        ax.set_ylim(1e-4, 20)
        ax.set_xlabel(r"$\tau = t_\eta / t_f$")
        ax.set_ylabel(r"phase lag $\delta\phi$ [rad]")
        st = collapse_stats(tab, cols)
        ax.set_title(f"{label}\nmax |dev| over tau 0.01-3: {st['max_abs_dev_rad']:.2g} rad", fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
        ax.grid(True, which="both", lw=0.2)
        bx.axhline(0, color="r", ls=":", lw=1)
        bx.set_xlim(1e-4, 20)
        bx.set_xlabel(r"$\tau$")
        bx.set_ylabel(r"$\delta\phi - \delta\phi_{\rm linear}$ [rad]")
        bx.grid(True, which="both", lw=0.2)
    fig.suptitle(f"mu(I) layer sweep: delta_phi vs t_eta/t_f   (solid fraction phi = {phi:g} in "
                 f"P = phi rho_p g z cos theta){title_extra}", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    save_png(fig, path)
    return path


def plot_fit(f, dphi, dphi_err, result, u_top, theta_deg, path, phi=None, g=G) -> str:
    """Data, fitted linear law / closed form, and the used points (PNG, atomic)."""
    from .tools.figures import pyplot
    plt = pyplot()
    from .linear import phase_lag
    f = np.asarray(f, float)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    u = result.used
    ax.errorbar(f[u], np.asarray(dphi)[u], np.broadcast_to(dphi_err, f.shape)[u], fmt="ko", ms=4,
                label="used")
    if (~u).any():
        ax.errorbar(f[~u], np.asarray(dphi)[~u], np.broadcast_to(dphi_err, f.shape)[~u], fmt="o",
                    mfc="none", color="0.5", ms=4, label="outside the fit window")
    ff = np.geomspace(f.min() / 1.5, f.max() * 1.5, 200)
    t_eta = 3 * result.k / (4 * math.pi)
    ax.plot(ff, result.k * ff, "k--", label=f"linear: mu = {result.mu:.4f} +- {result.mu_err:.4f}")
    ax.plot(ff, phase_lag(t_eta * ff), "r-", lw=1, label="closed form at that mu")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("f [Hz]")
    ax.set_ylabel(r"$\delta\phi$ [rad]")
    ph = "" if phi is None else f", phi = {phi:g}"
    ax.set_title(f"fit of mu ({result.model}), u_top = {u_top:.3g} m/s, theta = {theta_deg:g} deg{ph}",
                 fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(True, which="both", lw=0.2)
    fig.tight_layout()
    save_png(fig, path)
    return path
