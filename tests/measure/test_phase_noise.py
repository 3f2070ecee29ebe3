"""Noise floor of the grain fit at unforced probe frequencies (harness.measure.phase.noise_floor).

References
* white noise of variance s^2 on each of K ensemble-mean samples (equal weights): the least-
  squares cos/sin coefficients at a frequency orthogonal to the others have variance 2 s^2/K
  each, so the fitted amplitude has E|A|^2 = 4 s^2/K: rms floor = 2 s/sqrt(K) (closed form);
* the phase error of a response of velocity amplitude V in that noise: sd = floor/(sqrt 2 V),
  checked against the scatter of the fitted lag over independent realisations;
* strong forced components must not leak into the probes (orthogonality over the record).
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from harness.measure import phase as P
from test_phase import synthetic


def _vs_from_mean(t, u, n=None):
    """A one-particle VelocitySet whose ensemble mean is u (weights all 1)."""
    K = t.size
    S = sp.csr_matrix(u[None, :])
    N = sp.csr_matrix(np.ones((1, K)) if n is None else n[None, :])
    return P.VelocitySet(np.arange(K), t, S, N, S * 0, np.array([0]))


def test_probe_frequencies_avoid_forcing_and_second_order_combinations():
    T = 2.096
    forced = [2 / T, 4 / T, 6 / T]
    pr = P.probe_frequencies(forced, T, f_max=30.0, n_probe=12)
    k = np.round(np.array(pr) * T).astype(int)
    assert np.allclose(np.array(pr) * T, k, atol=1e-9)          # on the k/T grid
    # even k <= 12 are forced (2, 4, 6) or 2 f_i, f_i + f_j, |f_i - f_j|; above 12 all k
    assert list(k) == [1, 3, 5, 7, 9, 11, 13, 14, 15, 16, 17, 18]
    assert min(pr) < forced[0] < forced[-1] < max(pr)


def test_noise_floor_of_white_noise_matches_closed_form_and_ignores_forcing():
    fps, K, s = 500.0, 1047, 3.0
    t = (np.arange(K) + 0.5) / fps
    rng = np.random.default_rng(1)
    T = K / fps
    forced = [2 / T, 4 / T, 6 / T]
    u = rng.normal(0, s, K)
    for j, f in enumerate(forced):          # forced signal 100x the floor
        u += 300.0 * np.sin(2 * np.pi * f * t + j)
    nf = P.noise_floor(_vs_from_mean(t, u), forced, fps, n_probe=60)
    ref = 2 * s / math.sqrt(K)
    assert abs(nf["rms"] / ref - 1) < 0.25, (nf["rms"], ref)
    assert max(nf["probe_amp"]) < 4 * ref            # no leakage of the 300 px/s forcing
    # without the forcing the floor is the same (to the estimator's scatter)
    nf0 = P.noise_floor(_vs_from_mean(t, u - (u - rng.normal(0, s, K))), forced, fps, n_probe=60)
    assert abs(nf0["rms"] / ref - 1) < 0.25


def test_noise_phase_error_predicts_the_scatter_of_the_lag():
    # weak response (snr ~ 5) in grain velocity noise: (lag - truth) / se_phi_noise has sd ~ 1
    fps, n = 500.0, 1048
    T = n / fps
    f = 4 / T
    z, se = [], []
    for seed in range(24):
        tr = synthetic(fps=fps, n_frames=n, comps=((f, 3.0, 0.7, 0.1, 0.2),), n_part=120,
                       sigma_u=20.0, seed=seed)
        r = P.analyse(tr, n_boot=0, f_hint=[f])[0]
        z.append(P.wrap_pi(r.phase_lag_rad - 0.5) / r.extra["se_phi_noise"])
        se.append(r.extra["snr"])
    sd = float(np.std(z))
    assert 0.65 < sd < 1.45, (sd, np.median(se))
    assert 2 < np.median(se) < 20
