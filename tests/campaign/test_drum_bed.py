"""The drum's response under its flowing layer (drum_campaign.bed_and_wall_rows) on synthetic
series of known lags: the bed's lag against the drum, and the top layer's against the bed."""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.campaign import drum as dc
from harness.measure.top_layer import BaseLaw


def _series(bed_lag, top_lag, noise=2e-4, seed=3):
    law = BaseLaw((4e-3, 1.3e-3), (0.5, 3.0), (0.0, 2.0))
    t = np.arange(0.0, 8.0, 0.002)
    rng = np.random.default_rng(seed)

    def u(lags, ratio):
        # a grain lagging the drum by dphi has phase phi_P = phi_D - dphi (velocity +pi/2)
        return sum(-ratio * 2 * math.pi * f * A * np.sin(2 * math.pi * f * t + p - lag)
                   for A, f, p, lag in zip(law.A, law.f, law.phi, lags))
    ux_bed = u(bed_lag, 1.0) + rng.normal(0, noise, t.size)
    ux_top = u(top_lag, 0.9) + rng.normal(0, 5 * noise, t.size)
    ux_wall = u((0.0, 0.0), 1.0) + rng.normal(0, noise, t.size)
    n = np.full(t.size, 100.0)
    return dc.DrumSeries(t, ux_top, ux_top, n, np.full(t.size, 0.4), law, 0.002, 0.0, {},
                         ux_bed, n, ux_wall, n)


def test_bed_wall_and_top_against_bed_recover_the_lags():
    s = _series(bed_lag=(0.01, 0.05), top_lag=(0.2, 0.9))
    out = dc.bed_and_wall_rows(s, 0, s.t.size, n_boot=100)
    bed = [r["phase_lag_rad"] for r in out["bed"]]
    assert bed == pytest.approx([0.01, 0.05], abs=0.003)
    assert [r["phase_lag_rad"] for r in out["wall"]] == pytest.approx([0.0, 0.0], abs=0.003)
    # the top layer against the bed's own motion: the difference of the two lags
    rel = [r["phase_lag_rad"] for r in out["top_vs_bed"]]
    assert rel == pytest.approx([0.19, 0.85], abs=0.01)
    for r, want in zip(out["top_vs_bed"], (0.19, 0.85)):
        assert r["ci_low"] <= want <= r["ci_high"]
    assert [r["amplitude_ratio"] for r in out["top_vs_bed"]] == pytest.approx([0.9, 0.9], abs=0.01)


def test_a_series_without_a_bed_gives_nothing():
    s = _series((0.0, 0.0), (0.1, 0.2))
    s.ux_bed = s.ux_wall = None
    assert dc.bed_and_wall_rows(s, 0, s.t.size, n_boot=50) == {}
