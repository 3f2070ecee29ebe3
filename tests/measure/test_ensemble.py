"""The ensemble term: Birge factors of realization pairs and the coverage they restore.

Reference: synthetic realizations whose true spread is known (a run's reported sigma times a
factor k_true: the part of the noise the record does not see, shared by nothing but the
realization), so the coverage of the widened intervals can be counted against 95 %."""
import math

import numpy as np
import pytest

from harness.measure.ensemble import (Z95, birge, ensemble_factors, leave_one_out, pair_z,
                                       widen)


def _pairs(rng, n_f, n_per_f, k_true, sigma=0.02):
    """n_per_f pairs at each of n_f frequencies; each run reports half = 1.96 sigma but its
    value scatters with k_true * sigma."""
    out = []
    for j in range(n_f):
        for _ in range(n_per_f):
            x1, x2 = rng.normal(0.5, k_true * sigma, 2)
            out.append({"f": float(j), "z": pair_z(x1, Z95 * sigma, x2, Z95 * sigma)})
    return out


def test_pair_z_and_widen_closed_form():
    assert pair_z(0.3, 0.02 * Z95, 0.1, 0.04 * Z95) == pytest.approx(0.2 / math.hypot(0.02, 0.04))
    lo, hi = widen(1.0, 0.9, 1.3, 2.0)
    assert (lo, hi) == pytest.approx((0.8, 1.6))          # each side doubled, asymmetry kept


@pytest.mark.parametrize("k_true", [1.0, 2.0])
def test_birge_recovers_the_missing_factor(k_true):
    b = birge([p["z"] for p in _pairs(np.random.default_rng(1), 1, 4000, k_true)])
    assert b["k"] == pytest.approx(k_true, rel=0.04)
    # the chi2 test: right intervals are not rejected, short ones are
    assert (b["p_value"] > 0.01) if k_true == 1.0 else (b["p_value"] < 1e-6)


def test_factor_scope_own_or_pooled():
    pairs = [{"f": 1.0, "z": 3.0}, {"f": 1.0, "z": -3.0}, {"f": 1.0, "z": 3.0},
             {"f": 2.0, "z": 0.5}]
    fac = ensemble_factors(pairs, min_pairs=3)
    assert fac[1.0]["scope"] == "own" and fac[1.0]["factor"] == pytest.approx(3.0)
    pooled = math.sqrt((27.0 + 0.25) / 4)
    assert fac[2.0]["scope"] == "pooled" and fac[2.0]["factor"] == pytest.approx(pooled)
    # a factor below 1 never narrows an interval
    assert ensemble_factors([{"f": 0.0, "z": 0.1}] * 3)[0.0]["factor"] == 1.0


def test_widened_intervals_cover_at_95_left_out():
    """Three pairs per frequency (the drum campaign's count), intervals short by 2: about a
    third of the pairs fall outside the run intervals, and the factor of the other pairs
    brings that back near 5 % (the factor is estimated from few pairs: some excess remains)."""
    lo = leave_one_out(_pairs(np.random.default_rng(7), 400, 3, 2.0))
    n = lo["n_pairs"]
    p_before = 2 * (1 - 0.5 * (1 + math.erf(Z95 / 2 / math.sqrt(2))))   # P(|N(0,4)| > 1.96)
    assert lo["outside_95_before"] / n == pytest.approx(p_before, abs=0.03)
    assert 0.03 < lo["outside_95_after"] / n < 0.09
    assert lo["rms_z_after"] == pytest.approx(1.0, abs=0.12)


def test_right_intervals_are_left_alone():
    """Intervals that see all the noise: the factor stays near 1 and coverage stays 95 %."""
    lo = leave_one_out(_pairs(np.random.default_rng(3), 400, 3, 1.0))
    assert lo["outside_95_before"] / lo["n_pairs"] == pytest.approx(0.05, abs=0.015)
    assert lo["rms_z_after"] == pytest.approx(lo["rms_z_before"], rel=0.08)   # factors ~ 1
    assert lo["outside_95_after"] / lo["n_pairs"] > 0.01      # not widened into uselessness
