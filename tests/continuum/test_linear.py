"""The closed-form linear response against independent references.

References: mpmath's hyp0f1 (a different algorithm, 30 digits), a finite-difference solution of
the boundary-value problem (sqrt(s) F')' = i w F on a fine graded grid, np.unwrap on a fine grid,
and the small- and large-tau asymptotes derived in continuum/linear.py.
"""
import math

import mpmath as mp
import numpy as np
import pytest

from continuum import linear
from continuum.tools.errors import InputError

TAUS = [1e-4, 1e-2, 0.1, 0.2, 0.5, 1.0, 1.93, 2.0, 3.0, 10.0, 30.0]


@pytest.mark.parametrize("tau", TAUS)
def test_response_matches_mpmath_hyp0f1(tau):
    mp.mp.dps = 30
    ref = 1 / mp.hyp0f1(mp.mpf(2) / 3, 8j * mp.pi * tau / 9)
    got = linear.response(tau)
    assert abs(got - complex(ref)) <= 1e-11 * abs(complex(ref))
    # phase agrees modulo 2 pi with mpmath's principal argument
    d = (linear.phase_lag(tau) + float(mp.arg(ref))) / (2 * math.pi)
    assert abs(d - round(d)) < 1e-11


def test_phase_is_continuous_from_zero():
    t = np.linspace(0.0, 40.0, 100001)
    p = linear.phase_lag(t)
    unwrapped = np.unwrap(np.angle(1.0 / linear.response(t)))
    assert p[0] == 0.0
    assert np.max(np.abs(p - unwrapped)) < 1e-9
    assert np.all(np.diff(p) > 0)          # a lag that grows with frequency


def test_known_landmarks():
    # measured-facts: pi/2 near tau ~ 0.54, pi near tau ~ 1.93
    from scipy.optimize import brentq
    t_half = brentq(lambda t: linear.phase_lag(t) - math.pi / 2, 0.1, 1.0)
    t_pi = brentq(lambda t: linear.phase_lag(t) - math.pi, 1.0, 3.0)
    assert abs(t_half - 0.54) < 0.01 and abs(t_pi - 1.93) < 0.01


def test_small_tau_slope_is_4pi_over_3():
    for tau in (1e-6, 1e-5, 1e-4):
        assert abs(linear.phase_lag(tau) / tau - 4 * math.pi / 3) < 4 * math.pi / 3 * 10 * tau ** 2 + 1e-9
    # 3 % departure from linear at tau ~ 0.11 (the paper's linear regime ends near 0.1)
    assert 0.09 < linear.linear_regime_limit(0.03) < 0.13


def test_large_tau_asymptote():
    errs = [abs(linear.phase_lag(t) - linear.large_tau_phase_lag(t)) for t in (10.0, 100.0, 1000.0)]
    assert errs[-1] < 6e-4
    # the remainder decays like tau^-1/2 (next term of the Bessel asymptotic series)
    assert errs[1] < errs[0] / 2.5 and errs[2] < errs[1] / 2.5


def _fd_bvp(tau, n=3000):
    """Second method: finite volumes for (sqrt(s) F')' = i w F, F'(0) flux = 0, F(1) = 1."""
    w = 2 * np.pi * tau
    s = np.linspace(0, 1, n + 1) ** (4.0 / 3.0)      # graded toward the surface
    sf = 0.5 * (s[1:] + s[:-1])
    kf = np.sqrt(sf) / np.diff(s)                      # face conductances
    vol = np.empty(n + 1)
    vol[0] = (s[1] - s[0]) / 2
    vol[1:-1] = (s[2:] - s[:-2]) / 2
    A = np.zeros((n, n), dtype=complex)
    b = np.zeros(n, dtype=complex)
    for i in range(n):
        A[i, i] = 1j * w * vol[i]
        if i > 0:
            A[i, i] += kf[i - 1]; A[i, i - 1] -= kf[i - 1]
        A[i, i] += kf[i]
        if i + 1 < n:
            A[i, i + 1] -= kf[i]
        else:
            b[i] += kf[i] * 1.0
    from scipy.linalg import solve_banded
    ab = np.zeros((3, n), dtype=complex)
    ab[0, 1:] = np.diag(A, 1); ab[1] = np.diag(A); ab[2, :-1] = np.diag(A, -1)
    F = solve_banded((1, 1), ab, b)
    return s[:-1], F


@pytest.mark.parametrize("tau", [0.05, 0.5, 2.0])
def test_profile_matches_finite_difference_bvp(tau):
    s, F = _fd_bvp(tau)
    exact = linear.profile(s, tau)
    assert np.max(np.abs(F - exact)) < 2e-5
    assert abs(linear.profile(0.0, tau) - linear.response(tau)) < 1e-13
    assert abs(linear.profile(1.0, tau) - 1.0) < 1e-13
    lag = linear.phase_lag_profile(np.array([0.0, 1.0]), tau)
    assert abs(lag[0] - linear.phase_lag(tau)) < 1e-12 and abs(lag[1]) < 1e-14


def test_newtonian_layer():
    h, nu = 0.01, 1e-4                     # t_nu = h^2/nu = 1 s
    f = np.array([1e-4, 1e-3, 0.01, 0.1, 1.0])
    direct = 1.0 / np.cosh(np.sqrt(2j * np.pi * f * h * h / nu))
    assert np.allclose(linear.newtonian_response(f, h, nu), direct, rtol=1e-12)
    lag = linear.newtonian_phase_lag(f, h, nu)
    assert np.allclose(np.angle(1 / direct), np.angle(np.exp(1j * lag)), atol=1e-12)
    # small f: linear, delta_phi = w t_nu / 2 = pi f t_nu
    assert abs(lag[0] / (np.pi * f[0]) - 1) < 1e-6
    # large f: the Stokes layer, delta_phi -> h sqrt(pi f / nu) (the paper's sqrt(f) law)
    fb = np.array([100.0, 1e4])
    rel = np.abs(linear.newtonian_phase_lag(fb, h, nu) / linear.stokes_phase_lag(h, fb, nu) - 1)
    assert rel[1] < 1e-6 and rel[0] < 1e-2


def test_negative_tau_rejected():
    with pytest.raises(InputError, match="tau"):
        linear.phase_lag(-0.1)
