"""fit_mu: recover mu from synthetic delta_phi(f) drawn from the closed form with noise.

Reference: the closed form (continuum.linear) generates the data; the pulls (mu_fit - mu)/mu_err
over many noisy sets must have unit spread (error bars consistent with the scatter).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from continuum import linear
from continuum.tools.errors import InputError
from continuum.fit import FitError, fit_mu

MU = math.tan(math.radians(23.0))
U, TH, G = 0.05, 23.0, 9.81
T_ETA = 3 * U / (2 * MU * G * math.cos(math.radians(TH)))
F = np.geomspace(0.5, 16.0, 12)      # tau = 0.01 .. 0.31: part inside, part outside the linear regime


def _pulls(model, sig=0.01, n=150, seed=3):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        y = linear.phase_lag(T_ETA * F) + sig * rng.standard_normal(F.size)
        r = fit_mu(F, y, sig, U, TH, g=G, model=model, n_boot=0)
        out.append(((r.mu - MU) / r.mu_err_formal, r))
    return np.array([p for p, _ in out]), [r for _, r in out]


def test_exact_linear_data_give_mu_exactly():
    k = 2 * math.pi * U / (MU * G * math.cos(math.radians(TH)))
    r = fit_mu(F[:6], k * F[:6], 1e-3, U, TH, g=G, n_boot=0)
    assert abs(r.mu / MU - 1) < 1e-12


def test_closed_form_fit_unbiased_with_consistent_errors():
    pulls, rs = _pulls("closed_form")
    assert abs(np.mean(pulls)) < 0.25
    assert 0.8 < np.std(pulls) < 1.25
    assert all(r.n_used == F.size for r in rs)


def test_linear_fit_errors_consistent_and_bias_documented():
    pulls, rs = _pulls("linear")
    assert 0.8 < np.std(pulls) < 1.25                 # error bars match the scatter
    rel_bias = np.mean([r.mu for r in rs]) / MU - 1
    assert 0.0 < rel_bias < 0.02                      # the linear law's known bias (docstring)
    tau_lin = linear.linear_regime_limit(0.03)
    for r in rs:
        assert r.tau_max <= tau_lin * 1.05            # the cut, at the fitted mu
        assert 2 <= r.n_used < F.size


def test_bootstrap_agrees_with_formal_error():
    rng = np.random.default_rng(7)
    y = linear.phase_lag(T_ETA * F) + 0.01 * rng.standard_normal(F.size)
    r = fit_mu(F, y, 0.01, U, TH, g=G, model="closed_form", n_boot=300)
    assert 0.5 < r.mu_err_boot / r.mu_err_formal < 1.6


def test_understated_errors_are_inflated_by_birge_ratio():
    rng = np.random.default_rng(11)
    y = linear.phase_lag(T_ETA * F) + 0.03 * rng.standard_normal(F.size)
    r = fit_mu(F, y, 0.01, U, TH, g=G, model="closed_form", n_boot=0)
    assert r.chi2_red > 3 and r.mu_err > 1.5 * r.mu_err_formal


def test_bad_input():
    with pytest.raises(InputError, match="dphi_err"):
        fit_mu(F, F, -1.0, U, TH)
    with pytest.raises(InputError, match="u_top"):
        fit_mu(F, F, 0.1, -U, TH)
    with pytest.raises(InputError, match="model"):
        fit_mu(F, F, 0.1, U, TH, model="cubic")
    with pytest.raises(FitError, match="linear regime"):     # everything beyond tau ~ 0.1
        fit_mu(F * 100, linear.phase_lag(T_ETA * F * 100), 0.01, U, TH, n_boot=0)


def test_fit_cli_json(tmp_path):
    import json
    import subprocess
    import sys
    y = linear.phase_lag(T_ETA * F)
    cmd = [sys.executable, "-m", "harness.cli", "continuum", "fit", "--freq", *map(str, F),
           "--dphi", *map(str, y), "--dphi-err", "0.01", "--u-top", str(U), "--theta", str(TH),
           "--model", "closed_form", "--json", "--n-boot", "20", "--plot", str(tmp_path / "fit.png")]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip().splitlines()
    d = json.loads(out[-1])
    assert abs(d["mu"] / MU - 1) < 1e-6 and (tmp_path / "fit.png").exists()
