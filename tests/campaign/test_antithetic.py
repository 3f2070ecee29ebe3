"""The antithetic pair's analysis (harness.campaign.antithetic.pair_analysis) on synthetic
pairs whose noises are shared up to a known time: closed-form limits (identical noise: the
pair is exact; independent noise: the half-difference has half the variance, no gain at equal
CPU) and the coverage of the pair's interval when the shared part ends mid-record."""
import math

import numpy as np
import pytest

from harness.campaign.antithetic import pair_analysis, window_correlation
from harness.measure.top_layer import BaseLaw

LAW = BaseLaw((4e-3, 1.5e-3, 0.6e-3), (0.5, 1.25, 3.0), (0.0, 2.0, 4.0))
LAW_M = BaseLaw(LAW.A, LAW.f, tuple(p + math.pi for p in LAW.phi))
LAG = (0.3, 0.6, 1.0)
DT, T = 0.004, 8.0


def _u(t, law):
    return sum(-0.9 * 2 * math.pi * f * A * np.sin(2 * math.pi * f * t + p - lag)
               for A, f, p, lag in zip(law.A, law.f, law.phi, LAG))


def _ar1(rng, n, tau=0.05, sigma=2e-3):
    a = math.exp(-DT / tau)
    e = rng.normal(0.0, sigma * math.sqrt(1 - a * a), n)
    x = np.empty(n)
    x[0] = rng.normal(0.0, sigma)
    for i in range(1, n):
        x[i] = a * x[i - 1] + e[i]
    return x


def _pair(rng, t_shared):
    t = np.arange(0.0, T, DT)
    n_p = _ar1(rng, t.size)
    n_m = np.where(t < t_shared, n_p, _ar1(rng, t.size))
    return t, _u(t, LAW) + n_p, _u(t, LAW_M) + n_m


def test_window_correlation_closed_form():
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 4.0, 0.001)
    a = rng.normal(size=t.size)
    b = 0.6 * a + 0.8 * rng.normal(size=t.size)          # corr 0.6
    rho = [w["rho"] for w in window_correlation(t, a, b, 1.0)]
    assert len(rho) == 4 and np.mean(rho) == pytest.approx(0.6, abs=0.05)


def test_identical_noise_cancels_and_independent_noise_does_not_gain():
    t, up, um = _pair(np.random.default_rng(1), t_shared=1e9)
    s = pair_analysis(t, up, um, LAW, LAW_M, n_boot=100)
    assert [r["phase_lag_rad"] for r in s["rows"]] == pytest.approx(LAG, abs=1e-9)
    assert s["rho_record"] == pytest.approx(1.0, abs=1e-12)
    t, up, um = _pair(np.random.default_rng(2), t_shared=-1.0)
    s = pair_analysis(t, up, um, LAW, LAW_M, n_boot=200)
    assert s["variance_ratio_pair_to_single"] == pytest.approx(0.5, abs=0.05)
    assert abs(s["rho_record"]) < 0.1
    for r in s["rows"]:
        assert r["gain_equal_cpu"] == pytest.approx(1.0, abs=0.3)


def test_pair_interval_covers_when_the_shared_part_ends_mid_record():
    """Noise shared for the first 2 s of 8 (non-stationary half-difference): the pair's 95 %
    interval still covers the true lag in ~95 % of 120 realizations per component."""
    rng = np.random.default_rng(11)
    hits = np.zeros(len(LAG))
    n = 120
    for _ in range(n):
        t, up, um = _pair(rng, t_shared=2.0)
        for j, r in enumerate(pair_analysis(t, up, um, LAW, LAW_M, n_boot=100)["rows"]):
            hits[j] += r["ci_low"] <= LAG[j] <= r["ci_high"]
    cover = hits / n
    assert np.all(cover >= 0.89), cover          # 95 % nominal; 120 draws: sd 0.02
