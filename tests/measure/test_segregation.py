"""Segregation indices (harness.measure.segregation) on states with known answers."""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.measure.segregation import lacey, per_turn, plateau, radial_separation

R = 0.05


def _bed(n=6000, seed=0):
    """Grains uniform over the lower half-disc (a half-filled drum's bed)."""
    rng = np.random.default_rng(seed)
    r = R * np.sqrt(rng.uniform(0, 1, 3 * n))
    a = rng.uniform(0, 2 * math.pi, 3 * n)
    yz = np.column_stack([r * np.cos(a), r * np.sin(a)])
    return yz[yz[:, 1] < 0][:n], rng


def test_random_mixture_reads_one_and_a_sorted_bed_zero():
    yz, rng = _bed()
    mixed = rng.uniform(size=len(yz)) < 0.5
    assert lacey(yz, mixed, bin_size=0.01) == pytest.approx(1.0, abs=0.12)
    # fully sorted: small grains exactly the half y < 0 with bin edges on y = 0
    sorted_ = yz[:, 0] < 0
    assert lacey(yz, sorted_, bin_size=0.01) < 0.1
    # a random mixture's index has no trend with the fraction of small grains
    for p in (0.25, 0.75):
        assert lacey(yz, rng.uniform(size=len(yz)) < p, bin_size=0.01) == \
            pytest.approx(1.0, abs=0.15)


def test_lacey_against_a_direct_count_on_four_bins():
    # 4 bins of 10 grains: fractions 0.1, 0.3, 0.7, 0.9 -> s^2 = 0.1, p = 0.5, n = 10
    yz, small = [], []
    for b, k in enumerate((1, 3, 7, 9)):
        for i in range(10):
            yz.append((b + 0.5, 0.5))
            small.append(i < k)
    M = lacey(np.array(yz), np.array(small), bin_size=1.0)
    s0, s2, sr = 0.25, np.mean((np.array([0.1, 0.3, 0.7, 0.9]) - 0.5) ** 2), 0.25 / 10
    assert M == pytest.approx((s0 - s2) / (s0 - sr), rel=1e-12)


def test_radial_core_of_small_grains():
    yz, rng = _bed()
    r = np.hypot(*(yz - yz.mean(axis=0)).T)
    core = r < np.median(r)
    S = radial_separation(yz, core, R)
    # uniform disc of radius a about the centre: <r> = 2a/3; core r < a/sqrt2 -> 2a/(3 sqrt2);
    # shell -> (2a/3)(1 - 2^-1.5)/(1 - 1/2); a bed is a half-disc, so compare against the
    # grains' own radii instead of a closed form
    expect = (r[~core].mean() - r[core].mean()) / R
    assert S == pytest.approx(expect, rel=1e-12) and S > 0.2
    assert abs(radial_separation(yz, rng.uniform(size=len(yz)) < 0.5, R)) < 0.02


def test_per_turn_means_and_the_plateau_test():
    omega = 2 * math.pi * 0.18
    t = np.arange(0, 16 / 0.18 + 1.0, 0.05)       # 16 whole turns and a part of one
    turns = t * 0.18
    rng = np.random.default_rng(1)
    rising = 0.3 + 0.5 * (1 - np.exp(-turns / 1.5)) + 0.03 * rng.standard_normal(len(t))
    k, m = per_turn(t, rising, omega)
    assert list(k) == list(range(16))                            # the partial turn left out
    on_turn0 = np.floor((t - t[0]) * omega / (2 * math.pi)) == 0     # the definition's turn
    assert m[0] == pytest.approx(rising[on_turn0].mean(), rel=1e-12)
    assert on_turn0.sum() == pytest.approx(1 / 0.18 / 0.05, abs=1)    # one turn of samples
    assert plateau(m[:4], n_last=4)["plateau"] is False          # still rising
    assert plateau(m, n_last=5)["plateau"] is True               # flat after ~10 turns
    # an index still creeping up by 0.004 per turn with little noise is not a plateau
    assert plateau(0.7 + 0.004 * np.arange(6) + 1e-4 * rng.standard_normal(6))["plateau"] is False
    y = 0.4 + 0.002 * np.random.default_rng(0).standard_normal(5)   # (a 95 % test: 1 in 20
    # pure-noise draws reads as a drift)
    flat = plateau(y)
    assert flat["plateau"] and flat["slope_per_turn"] == pytest.approx(np.polyfit(
        np.arange(5.0), y, 1)[0], rel=1e-12) and flat["level"] == pytest.approx(y.mean())
    assert plateau([0.1, 0.2])["plateau"] is False
