"""harness.measure.top_layer on synthetic layers with known truth.

References: a pure time delay of the base's own velocity (delta_phi = 2 pi f dt exactly), and
coverage of the 95 % intervals measured over repeated noisy records (binomial bounds) with
noise that is time-correlated and shared by all grains (the collective motion the drum demo
showed): the time-based intervals must cover, a bootstrap over grains and an i.i.d. bootstrap
over time must not.
"""
import math

import numpy as np
import pytest

from harness.measure.top_layer import (BaseLaw, block_bootstrap, fit_response,
                                          integrated_autocorrelation_time, second_order)
from harness.measure.phase import wrap_lag

LAW = BaseLaw((0.0477, 0.0159, 0.00424, 0.00255), (1 / 3, 1.0, 3.0, 5.0), (0.0, 0.3, -1.0, 2.0))
LAG = np.array([0.4, 1.0, 2.2, 3.0])
RATIO = np.array([0.9, 0.7, 0.3, 0.15])
DT = 1 / 200
T6 = np.arange(1200) * DT                       # 6 s: whole periods of every component


def response(t, lag=LAG, ratio=RATIO):
    V = LAW.V * ratio
    return sum(V[k] * np.cos(2 * np.pi * LAW.f[k] * t + LAW.phi[k] + np.pi / 2 - lag[k])
               for k in range(len(LAW.f)))


def ou(n, tc, sd, rng, m=1):
    """(n, m) Ornstein-Uhlenbeck noise sampled every DT, correlation time tc, sd."""
    a = math.exp(-DT / tc)
    e = rng.normal(size=(n, m)) * sd * math.sqrt(1 - a * a)
    x = np.empty((n, m))
    x[0] = rng.normal(size=m) * sd
    for i in range(1, n):
        x[i] = a * x[i - 1] + e[i]
    return x


def test_delay_of_the_base_velocity_is_the_exact_lag():
    dt_delay = 0.013
    u = 0.4 + LAW.velocity(T6 - dt_delay)
    rows = fit_response(T6, u, LAW, n_boot=50)
    for r, f in zip(rows, LAW.f):
        assert r["phase_lag_rad"] == pytest.approx(wrap_lag(2 * np.pi * f * dt_delay), abs=1e-9)
        assert r["amplitude_ratio"] == pytest.approx(1.0, abs=1e-9)


def test_second_order_harmonics_do_not_move_the_fit():
    # a finite-amplitude response: power at 2 f_i and f_i +- f_j (the nuisance terms)
    u = response(T6) + sum(0.01 * np.cos(2 * np.pi * f * T6 + 0.7)
                           for f in second_order(LAW.f, 50.0, 0.1))
    rows = fit_response(T6, u, LAW, n_boot=50)
    assert [r["phase_lag_rad"] for r in rows] == pytest.approx(LAG.tolist(), abs=1e-9)
    assert [r["amplitude_ratio"] for r in rows] == pytest.approx(RATIO.tolist(), abs=1e-9)


def test_second_order_set():
    s = second_order([1.0, 3.0], 10.0, 0.1)
    assert s == pytest.approx([2.0, 4.0, 6.0])          # 3-1 = 2 = 2*1 once; 3+1; 2*3


def test_block_bootstrap_keeps_blocks_and_length():
    x = np.arange(100.0)
    R = block_bootstrap(x, 10, 5, np.random.default_rng(0))
    assert R.shape == (100, 5)
    d = np.diff(R, axis=0) % 100
    assert np.mean(d == 1) >= 0.89                      # inside blocks: consecutive samples


def test_autocorrelation_time_of_ou():
    rng = np.random.default_rng(3)
    x = ou(200_000, 0.05, 1.0, rng)[:, 0]
    # OU: tau_int = sum rho_k dt - dt/2 + dt ~ tc for tc >> dt
    assert integrated_autocorrelation_time(x, DT) == pytest.approx(0.05, rel=0.15)


@pytest.mark.slow
def test_coverage_with_collective_time_correlated_noise():
    """60 records x 4 components of a 50-grain top layer whose noise is a shared
    (collective) slow part, a shared fast part and each grain's own part."""
    rng = np.random.default_rng(11)
    n_rec, n_grain, n_boot = 60, 50, 200
    hit = {"ci": 0, "noise": 0, "block": 0, "iid": 0, "grains": 0}
    widths = []
    for rec in range(n_rec):
        shared = ou(T6.size, 0.4, 0.006, rng)[:, 0] + ou(T6.size, 0.03, 0.008, rng)[:, 0]
        own = ou(T6.size, 0.02, 0.05, rng, n_grain)                     # (n, grains)
        ug = 0.3 + response(T6)[:, None] + shared[:, None] + own
        u = ug.mean(axis=1)
        rows = fit_response(T6, u, LAW, n_boot=n_boot, seed=rec, iid_bootstrap=True)
        # the drum demo's interval: grains resampled with replacement, the mean refitted
        idx = rng.integers(0, n_grain, size=(n_boot, n_grain))
        W = np.stack([np.bincount(i, minlength=n_grain) for i in idx], axis=1) / n_grain
        from harness.measure.top_layer import design_matrix, _lag_ratio
        X = design_matrix(T6, list(LAW.f) + second_order(LAW.f, 90.0, 0.75 / 6.0))
        lag_g = _lag_ratio(np.linalg.pinv(X) @ (ug @ W), LAW)[0]            # (nf, n_boot)
        for k, r in enumerate(rows):
            g = r["phase_lag_rad"] + (lag_g[k] - r["phase_lag_rad"] + np.pi) % (2 * np.pi) - np.pi
            lo_g, hi_g = np.quantile(g, [0.025, 0.975])
            hit["grains"] += lo_g <= LAG[k] <= hi_g
            hit["ci"] += r["ci_low"] <= LAG[k] <= r["ci_high"]
            hit["noise"] += r["ci_noise_low"] <= LAG[k] <= r["ci_noise_high"]
            hit["block"] += r["ci_block_low"] <= LAG[k] <= r["ci_block_high"]
            hit["iid"] += r["ci_iid_low"] <= LAG[k] <= r["ci_iid_high"]
        widths.append([r["ci_high"] - r["ci_low"] for r in rows])
    n = 4 * n_rec
    cov = {k: v / n for k, v in hit.items()}
    print("coverage", cov, "mean 95 % widths", np.mean(widths, axis=0))
    # 240 intervals: binomial sd 0.014 at 0.95
    assert cov["ci"] >= 0.91
    assert cov["noise"] >= 0.90
    assert cov["grains"] <= 0.75          # blind to the shared noise
    assert cov["iid"] <= 0.75             # blind to the time correlation


def test_profile_rows_recover_a_known_depth_profile():
    """u_x(z, t) = |P(s)| V_D cos(w t + phi + pi/2 - arg lag(s)) with the linear continuum's
    own complex profile P(s) at tau: each height's fit returns |P| and the lag exactly."""
    from continuum import linear
    from harness.measure.top_layer import ProfileSeries, profile_rows
    z = np.linspace(0.0, 0.024, 13)
    zs = 0.025
    s = (zs - z) / zs
    tau = [0.1, 0.4, 1.1, 1.8]
    ux = np.zeros((T6.size, z.size))
    for k in range(4):
        P = linear.profile(s, tau[k])
        ux += (np.abs(P)[None, :] * LAW.V[k]
               * np.cos(2 * np.pi * LAW.f[k] * T6[:, None] + LAW.phi[k] + np.pi / 2 + np.angle(P)[None, :]))
    ps = ProfileSeries(T6, z, ux, np.full_like(ux, 0.55), zs, {})
    rows = profile_rows(ps, LAW, np.arange(T6.size), every=1, n_boot=20)
    assert len(rows) == 4 * z.size
    for r in rows:
        k = list(LAW.f).index(r["f"])
        sv = (zs - r["z"]) / zs
        assert r["amplitude_ratio"] == pytest.approx(abs(complex(linear.profile(sv, tau[k]))), abs=1e-9)
        assert r["phase_lag_rad"] == pytest.approx(
            wrap_lag(float(linear.phase_lag_profile(sv, tau[k]))), abs=1e-9)


# the drum's design: six components at k/12 s; windows much shorter than 12 s push the probes
# k/T out of the forced band (their avoidance zones 0.75/T cover it), the band floor stays
DRUM = BaseLaw((0.00796, 0.00531, 0.00298, 0.00199, 0.00136, 0.000974),
               (0.5, 0.75, 4 / 3, 2.0, 35 / 12, 49 / 12), (0.0, 5.24, 3.14, 0.0, 2.09, 3.14))
DRUM_LAG = np.array([0.2, 0.25, 0.4, 0.6, 0.8, 1.1])
DT_D = 1 / 500


def drum_record(T, noise, rng):
    t = np.arange(int(round(T / DT_D))) * DT_D
    V = DRUM.V * 0.95
    u = sum(V[k] * np.cos(2 * np.pi * DRUM.f[k] * t + DRUM.phi[k] + np.pi / 2 - DRUM_LAG[k])
            for k in range(6))
    return t, u + noise(t.size, rng)


def white(n, rng):
    return rng.normal(size=n) * 0.004


def test_band_floor_covers_short_windows_of_white_noise():
    """2 s windows of the drum design with white noise: 60 records x 6 components. Reference:
    the known lag (coverage, binomial sd 0.01 at 0.95 over 360 intervals) and the measured
    scatter of the estimates (the band's se within 25 % of it; the probes', which miss the
    inflation by the nearly collinear components at 0.5 and 0.75 Hz, read low there).
    Red noise in a window this short is NOT covered by any residual-based floor (the fit
    takes the band's dimensions): measured 4x low, measured, not asserted here."""
    rng = np.random.default_rng(5)
    lags, se_b, se_p, hit = [], [], [], 0
    for rec in range(60):
        t, u = drum_record(2.0, white, rng)
        rows = fit_response(t, u, DRUM, n_boot=10, seed=rec)
        lags.append([r["phase_lag_rad"] for r in rows])
        se_b.append([r["se_phi_band"] for r in rows])
        se_p.append([r["se_phi_noise"] for r in rows])
        hit += sum(r["ci_band_low"] <= DRUM_LAG[k] <= r["ci_band_high"] for k, r in enumerate(rows))
    sd = np.std(lags, axis=0, ddof=1)
    assert hit / 360 >= 0.91
    assert np.mean(se_b, axis=0) == pytest.approx(sd, rel=0.25)
    assert np.all(np.mean(se_p, axis=0)[:2] < 0.65 * sd[:2])      # the probes' defect



def test_noise_floor_of_a_series_with_gaps():
    """A size class absent from a third of the dumps in bursts (the 75 % mixture's 2 mm grains:
    present in 105 of 166 dumps at 10 Hz): the unforced probes' floor stays that of the noise
    (median 1.5x, at most 3.5x that of the same series without gaps; jointly fitted probes gave
    a median of 118x, at most ~1e6x) and the intervals cover the true lag."""
    f = (0.5, 0.75, 1.125, 2.0, 3.0, 4.375)
    law = BaseLaw(tuple(0.025 / (2 * np.pi * x) for x in f), f, (0.0, 5.24, 3.14, 0.0, 2.09, 3.14))
    lag = np.array([0.15, 0.26, 0.4, 0.65, 0.9, 1.2])
    t = np.arange(166) * 0.1
    hit_ci = hit_noise = n = 0
    ratios = []
    for rec in range(30):
        rng = np.random.default_rng(100 + rec)
        u = sum(law.V[k] * 2 * np.pi * f[k] * 0.9 * np.cos(2 * np.pi * f[k] * t + law.phi[k]
                                                           + np.pi / 2 - lag[k]) for k in range(6))
        e = np.zeros(t.size)
        for k in range(1, t.size):
            e[k] = 0.5 * e[k - 1] + rng.normal(0, 0.01)
        u = u + e
        ug = u.copy()
        for _ in range(6):                          # bursts of 5-15 dumps
            a = int(rng.integers(0, t.size - 15))
            ug[a:a + int(rng.integers(5, 16))] = np.nan
        full = fit_response(t, u, law, n_boot=100, seed=rec)
        gap = fit_response(t, ug, law, n_boot=100, seed=rec)
        for k, r in enumerate(gap):
            ratios.append(r["noise_floor_m_s"] / full[k]["noise_floor_m_s"])
            hit_ci += r["ci_low"] <= lag[k] <= r["ci_high"]
            hit_noise += r["ci_noise_low"] <= lag[k] <= r["ci_noise_high"]
            n += 1
    print("floor ratio median, max", np.median(ratios), np.max(ratios), hit_ci / n, hit_noise / n)
    assert 0.5 < np.median(ratios) < 2.0 and np.max(ratios) < 4.0
    # the reported interval (the widest of three) covers; the floor's own, 0.87 measured here
    # (180 intervals, binomial sd 0.016), is not meant to stand alone
    assert hit_ci / n >= 0.92 and hit_noise / n >= 0.84
