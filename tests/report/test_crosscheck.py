"""harness.report.crosscheck: its statistics and the layer's I against closed forms
(synthetic grains, no engine)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.report import crosscheck as xc


def test_mean_ci_covers_the_mean_95_percent_of_the_time():
    rng = np.random.default_rng(1)
    n_rep, hits = 4000, 0
    for _ in range(n_rep):
        s = rng.normal(2.0, 0.3, size=8)
        c = xc.mean_ci(s)
        hits += abs(c["mean"] - 2.0) <= c["half_width"]
    # binomial sd of the coverage: sqrt(0.95 0.05 / 4000) = 0.0034
    assert abs(hits / n_rep - 0.95) < 0.012


def test_agree_uses_both_intervals_in_quadrature():
    a = {"mean": 1.0, "half_width": 0.3, "n": 5}
    b = {"mean": 1.45, "half_width": 0.4, "n": 5}
    r = xc.agree(a, b)
    assert r["half_width"] == pytest.approx(0.5) and r["agree"] is True
    assert xc.agree(a, dict(b, mean=1.51))["agree"] is False
    assert xc.agree(a, dict(b, half_width=float("nan")))["agree"] is None


class FakeResults:
    """A layer of grains, centres uniform in d/2 < z < h - d/2 above the base (z = 0),
    moving downhill with u(z) = u0 - g0 (h - z)."""

    def __init__(self, n=3000, frames=16, h=0.01, d=0.002, theta=0.45, u0=0.3, g0=20.0,
                 seed=3):
        rng = np.random.default_rng(seed)
        self.lx = self.ly = 0.02
        self.scene = {"kind": "layer", "theta": theta, "h": h, "lx": self.lx, "ly": self.ly}
        self.attrs = {"scene": "layer"}
        self._frames = []
        for k in range(frames):
            z = rng.uniform(0.5 * d, h - 0.5 * d, n)
            pos = np.c_[rng.uniform(0, self.lx, n), rng.uniform(0, self.ly, n), z]
            vel = np.c_[np.zeros(n), u0 - g0 * (h - z), np.zeros(n)]
            self._frames.append({"pos": pos, "vel": vel, "radius": np.full(n, d / 2),
                                 "type": np.ones(n, int), "step": k})
        self.n, self.h, self.d, self.theta, self.g0, self.u0 = n, h, d, theta, g0, u0

    def __len__(self):
        return len(self._frames)

    def dump(self, k):
        return self._frames[k]


def test_layer_inertia_number_is_the_closed_form():
    r = FakeResults()
    out = xc.layer_blocks(r, blocks=4)
    h, d = r.h, r.d
    phi0 = r.n * math.pi * d ** 3 / 6 / (r.lx * r.ly * (h - d))     # uniform over h - d
    # dense-equivalent thickness: solid / phi = h - d; the weight above H/2 is
    # phi0 (h - d/2 - (h - d)/2) = phi0 h / 2
    I_ref = r.g0 * d / math.sqrt(9.81 * math.cos(r.theta) * phi0 * h / 2)
    assert np.mean(out["phi"]) == pytest.approx(phi0, rel=0.02)      # sampling noise ~1 %
    assert np.mean(out["H"]) == pytest.approx(h - d, rel=0.02)
    # u is linear in z: the binned means scatter only by the grains' heights within a bin
    assert np.mean(out["gammadot"]) == pytest.approx(r.g0, rel=5e-3)
    assert np.mean(out["I"]) == pytest.approx(I_ref, rel=0.02)
    # u_top: the bins of H - d .. H = h - 2d .. h - d, mean height h - 1.5 d
    assert np.mean(out["u_top"]) == pytest.approx(r.u0 - r.g0 * 1.5 * d, rel=0.01)


class FakeOscillated(FakeResults):
    """FakeResults whose grains all move along x with -U sin(w t + phi_P) + AR(1) noise
    (correlation time tau_c, the layer's collective fluctuation), the base law known."""

    def __init__(self, lag=0.6, U_over=0.8, tau_c=0.05, noise=0.004, seed=0, frames=400,
                 fps=100.0, A=0.5e-3, f=2.0):
        super().__init__(n=200, frames=frames, seed=seed + 100)
        rng = np.random.default_rng(seed)
        self.scene["forcing"] = [[A, f, 0.0]]
        self.attrs["phase_reference"] = {"t0": 0.0}
        self.time = np.arange(frames) / fps
        a = math.exp(-1.0 / (fps * tau_c))
        eps = np.zeros(frames)
        for k in range(1, frames):
            eps[k] = a * eps[k - 1] + math.sqrt(1 - a * a) * noise * rng.standard_normal()
        w = 2 * math.pi * f
        ux = -U_over * w * A * np.sin(w * self.time - lag) + eps   # phi_P = phi_D - lag
        for fr, u in zip(self._frames, ux):
            fr["vel"][:, 0] = u
        self.lag = lag


def test_surface_lag_recovers_the_lag_with_honest_intervals():
    hits, n = 0, 40
    for s in range(n):
        r = FakeOscillated(seed=s)
        out = xc.surface_lag_dem(r)["lags"][2.0]
        hits += out["ci_low"] <= r.lag <= out["ci_high"]
    # correlated noise (tau_c = 5 frames): the interval from the noise at nearby unforced
    # frequencies keeps the coverage near 95 % (a block bootstrap of the residual: 33/40)
    print(f"surface_lag_dem: 95 % interval covered the true lag {hits}/{n} times")
    assert hits >= 0.85 * n
