"""Fit the effective friction mu from a measured response curve delta_phi(f) (the paper's method).

Model: tau = t_eta f = 3 u_top f / (2 mu g cos(theta)). In the linear regime delta_phi = (4 pi/3) tau,
i.e. delta_phi = k f with k = 2 pi u_top / (mu g cos(theta)), so mu = 2 pi u_top / (k g cos(theta)).

``model="linear"`` (the paper's): weighted least squares of delta_phi = k f through the origin on
the points inside the linear regime. The cut is a documented rule: keep tau_i <= tau_lin, where
tau_lin is where the closed form departs ``rel_cut`` (3 %) from the linear law (tau_lin ~ 0.1);
since tau depends on mu, the cut is iterated (start: all points with f <= the median f, refit,
recompute tau, until the set of points no longer changes). The linear law itself is biased
low by up to ~rel_cut/2 in delta_phi at the cut (the closed form curves down), so mu comes out
high by ~1 % when the points fill the regime: the price of the paper's method.
``model="closed_form"``: weighted nonlinear least squares of delta_phi = phase_lag(tau(f; mu))
(continuum.linear) on every point with tau <= tau_max_cf (default 3): no linearisation bias.

Uncertainty: the formal WLS error from dphi_err, multiplied by sqrt(chi2_red) when chi2_red > 1
(Birge ratio: the scatter is larger than the stated errors), and a pairs bootstrap (``n_boot``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .tools.errors import InputError, check_range
from .params import G


class FitError(ValueError):
    """Too few points for the requested fit."""


@dataclass
class FitResult:
    mu: float
    mu_err: float                 # formal WLS error x sqrt(max(1, chi2_red))
    n_used: int
    tau_max: float                # largest tau among the used points (at the fitted mu)
    model: str
    k: float                      # slope d(delta_phi)/df [rad/Hz] (linear model; implied for closed form)
    chi2_red: float
    mu_err_formal: float
    mu_err_boot: float | None
    used: np.ndarray = field(repr=False)
    iterations: int = 0
    tau_cut: float = 0.0

    def as_dict(self) -> dict:
        return {"mu": self.mu, "mu_err": self.mu_err, "n_used": self.n_used,
                "tau_max": self.tau_max, "model": self.model, "k_rad_per_hz": self.k,
                "chi2_red": self.chi2_red, "mu_err_formal": self.mu_err_formal,
                "mu_err_boot": self.mu_err_boot, "iterations": self.iterations,
                "tau_cut": self.tau_cut, "theta_equivalent_deg": math.degrees(math.atan(self.mu))}


def _wls_slope(f, y, w):
    sxx = float(np.sum(w * f * f))
    k = float(np.sum(w * f * y)) / sxx
    chi2 = float(np.sum(w * (y - k * f) ** 2))
    return k, 1.0 / math.sqrt(sxx), chi2


def _linear_fit(f, y, w, pref, rel_cut):
    from .linear import linear_regime_limit
    tau_lin = linear_regime_limit(rel_cut)
    used = f <= np.median(f)
    if used.sum() < 2:
        used = np.argsort(f) < 2
    it = 0
    for it in range(1, 51):
        k, _, _ = _wls_slope(f[used], y[used], w[used])
        if not k > 0:
            raise FitError(f"non-positive slope k = {k:g} rad/Hz: no lag, mu cannot be fitted")
        mu = pref / k
        tau = 3.0 * k * f / (4.0 * math.pi)          # tau = t_eta f with t_eta = 3 k / (4 pi)
        new = tau <= tau_lin
        if new.sum() < 2:
            raise FitError(f"fewer than 2 points inside the linear regime tau <= {tau_lin:.3f} "
                           f"(lowest tau = {tau.min():.3g} at mu = {mu:.3g}); use model='closed_form'")
        if np.array_equal(new, used):
            break
        used = new
    k, k_err, chi2 = _wls_slope(f[used], y[used], w[used])
    return k, k_err, chi2, used, it, tau_lin


def fit_mu(f, dphi, dphi_err, u_top, theta_deg, g=G, model="linear", rel_cut=0.03,
           tau_max_cf=3.0, n_boot=200, seed=0) -> FitResult:
    """Fit mu from measured delta_phi(f) [rad], its errors [rad], u_top [m/s], theta [deg]."""
    f = np.atleast_1d(np.asarray(f, dtype=float))
    y = np.atleast_1d(np.asarray(dphi, dtype=float))
    e = np.broadcast_to(np.asarray(dphi_err, dtype=float), f.shape).astype(float)
    if not (f.shape == y.shape and f.ndim == 1):
        raise InputError("dphi", y.shape, f"same length as f ({f.size})")
    if f.size < (2 if model == "linear" else 1):
        raise InputError("f", f.tolist(), f"at least {2 if model == 'linear' else 1} "
                                          f"frequencies for model={model!r}")
    if not (np.all(np.isfinite(f)) and np.all(f > 0)):
        raise InputError("f", f.tolist(), "finite frequencies > 0 [Hz]")
    if not np.all(np.isfinite(y)):
        raise InputError("dphi", y.tolist(), "finite phase lags [rad]")
    if not (np.all(np.isfinite(e)) and np.all(e > 0)):
        raise InputError("dphi_err", e.tolist(), "finite errors > 0 [rad]")
    check_range("u_top", u_top, 0.0, 100.0, unit="m/s")
    check_range("theta", theta_deg, 0.0, 90.0, hi_open=True, unit="deg")
    check_range("g", g, 0.0, 1e3, unit="m/s^2")
    check_range("rel_cut", rel_cut, 0.0, 0.5)
    if model not in ("linear", "closed_form"):
        raise InputError("model", model, "'linear' or 'closed_form'")
    w = 1.0 / e ** 2
    pref = 2 * math.pi * u_top / (g * math.cos(math.radians(theta_deg)))   # mu = pref / k

    def one(idx):
        if model == "linear":
            k, k_err, chi2, used, it, cut = _linear_fit(f[idx], y[idx], w[idx], pref, rel_cut)
            return pref / k, pref / k * k_err / k, chi2, int(used.sum()), used, it, k, cut
        return _closed_fit(f[idx], y[idx], w[idx], pref, tau_max_cf)

    mu, mu_err, chi2, n_used, used, it, k, cut = one(np.arange(f.size))
    dof = max(n_used - 1, 1)
    chi2_red = chi2 / dof
    boot = None
    if n_boot and n_boot > 0 and f.size >= 3:
        rng = np.random.default_rng(seed)
        vals = []
        for _ in range(int(n_boot)):
            idx = rng.integers(0, f.size, f.size)
            try:
                vals.append(one(idx)[0])
            except (FitError, ValueError):
                continue
        if len(vals) >= 10:
            boot = float(np.std(vals, ddof=1))
    t_eta = 3.0 * k / (4.0 * math.pi)
    return FitResult(mu=float(mu), mu_err=float(mu_err * math.sqrt(max(1.0, chi2_red))),
                     n_used=n_used, tau_max=float(np.max(t_eta * f[used])), model=model, k=float(k),
                     chi2_red=float(chi2_red), mu_err_formal=float(mu_err), mu_err_boot=boot,
                     used=used, iterations=it, tau_cut=float(cut))


def _closed_fit(f, y, w, pref, tau_max_cf):
    """Gauss-Newton in log(mu) for delta_phi = phase_lag(t_eta f), t_eta = 3 pref/(4 pi mu)."""
    from .linear import phase_lag
    # start from the slope of the lowest half of the points
    lo = f <= np.median(f)
    k0, _, _ = _wls_slope(f[lo], y[lo], w[lo])
    if not k0 > 0:
        raise FitError(f"non-positive initial slope {k0:g} rad/Hz: no lag, mu cannot be fitted")
    mu = pref / k0
    used = np.ones(f.size, bool)
    it = 0
    for it in range(1, 100):
        t_eta = 3.0 * pref / (4.0 * math.pi * mu)
        tau = t_eta * f
        used = tau <= tau_max_cf
        if used.sum() < 1:
            raise FitError(f"no point with tau <= {tau_max_cf:g} at mu = {mu:.3g}")
        h = 1e-6
        p0 = phase_lag(tau[used])
        dp = (phase_lag(tau[used] * (1 + h)) - phase_lag(tau[used] * (1 - h))) / (2 * h)
        jac = -dp                                   # d delta_phi / d log(mu) = -tau phase_lag'(tau)
        r = y[used] - p0
        step = float(np.sum(w[used] * jac * r) / np.sum(w[used] * jac * jac))
        step = max(min(step, 0.5), -0.5)
        mu *= math.exp(step)
        if abs(step) < 1e-12:
            break
    t_eta = 3.0 * pref / (4.0 * math.pi * mu)
    tau = t_eta * f
    used = tau <= tau_max_cf
    p0 = phase_lag(tau[used])
    h = 1e-6
    jac = -(phase_lag(tau[used] * (1 + h)) - phase_lag(tau[used] * (1 - h))) / (2 * h)
    chi2 = float(np.sum(w[used] * (y[used] - p0) ** 2))
    err_log = 1.0 / math.sqrt(float(np.sum(w[used] * jac * jac)))
    k = pref / mu
    return mu, mu * err_log, chi2, int(used.sum()), used, it, k, tau_max_cf
