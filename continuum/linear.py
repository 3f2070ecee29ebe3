"""Exact small-amplitude (linear) response of the oscillated mu(I) layer.

Derivation
----------
For |u_x,z| << |u_y,z| the shear-rate norm |gamma_dot| = sqrt(u_x,z^2 + u_y,z^2) and hence I and
mu(I) change only at second order in u_x, so the x stress is  sigma_xz = eta0(z) u_x,z  with the
*secant* viscosity of the steady flow eta0 = mu* P / gamma_dot0 (mu'(I) does not enter). With
s = z/h and t' = t/t_eta the u_x equation becomes

    du/dt' = d/ds ( sqrt(s) du/ds ),   sqrt(s) u_s -> 0 at s = 0,   u(1, t') = U_b e^{i w t'},

w = 2 pi tau, tau = t_eta f. Writing u = U_b F(s) e^{i w t'} gives (sqrt(s) F')' = k^2 F with
k^2 = i w, whose solutions are s^{1/4} Z_{1/3}((4k/3) s^{3/4}) (modified Bessel functions of
order +-1/3). Zero stress at the free surface selects I_{-1/3}:

    F(s) = 0F1(; 2/3; (4/9) i w s^{3/2}) / 0F1(; 2/3; (4/9) i w),
    0F1(; 2/3; xi^2/4) = Gamma(2/3) (xi/2)^{1/3} I_{-1/3}(xi),   xi = (4k/3) s^{3/4}.

The surface-over-base response is R(tau) = F(0) = 1 / 0F1(; 2/3; 8 pi i tau / 9), and the phase
lag of the surface behind the base is delta_phi = -arg R (positive for a lag):

    small tau:  delta_phi = (4 pi / 3) tau + O(tau^3),   |R| = 1 - O(tau^2)
    large tau:  delta_phi = (4/3) sqrt(pi tau) - pi/24 + o(1),  |R| ~ exp(-(4/3) sqrt(pi tau))

The phase is computed without wrapping: log I_{-1/3}(xi) = xi + Log[I_{-1/3}(xi) e^{-xi}], and
I(xi) e^{-xi} ~ 1/sqrt(2 pi xi) has a bounded argument, so delta_phi is continuous in tau from
tau = 0 (checked against np.unwrap on a fine grid and against mpmath in the tests).

Newtonian contrast (the paper's remark)
---------------------------------------
A Newtonian layer of uniform kinematic viscosity nu and depth h: R = 1/cosh(sqrt(i w t_nu)) with
t_nu = h^2/nu, w = 2 pi f. At small f it is linear too (delta_phi = w t_nu / 2); the
delta_phi ~ sqrt(f) law is the Stokes-layer limit (penetration depth << h), where
delta_phi(z) = z sqrt(pi f / nu) at a distance z from the oscillated boundary. The mu(I) layer has the
same sqrt(f) limit at large tau (see above): what distinguishes them at small f is the slope,
not the power.
"""
from __future__ import annotations

import math

import numpy as np

_B = 2.0 / 3.0
_LGAMMA_B = math.lgamma(_B)


def _log_0f1_b(xi: np.ndarray) -> np.ndarray:
    """Continuous log 0F1(; 2/3; xi^2/4) for xi = (4k/3) s^{3/4}, k = sqrt(i w), |arg xi| <= pi/4.

    log 0F1 = lgamma(2/3) + (1/3) Log(xi/2) + xi + Log( I_{-1/3}(xi) e^{-xi} ).
    """
    xi = np.asarray(xi, dtype=complex)
    out = np.zeros(xi.shape, dtype=complex)
    small = np.abs(xi) < 1e-3
    if np.any(small):
        x = xi[small] ** 2 / 4.0                         # series: 1 + x/b + x^2/(2 b (b+1))
        out[small] = np.log1p(x / _B + x * x / (2 * _B * (_B + 1)) + x ** 3 / (6 * _B * (_B + 1) * (_B + 2)))
    big = ~small
    if np.any(big):
        z = xi[big]
        from scipy import special       # imported here: a first curve of the solvers needs no scipy
        w = special.ive(-1.0 / 3.0, z) * np.exp(-1j * z.imag)   # = I(z) e^{-z}
        out[big] = _LGAMMA_B + np.log(z / 2.0) / 3.0 + z + np.log(w)
    return out


def _xi(tau, s=1.0):
    tau = np.asarray(tau, dtype=float)
    if np.any(tau < 0) or not np.all(np.isfinite(tau)):
        from .tools.errors import InputError
        raise InputError("tau", tau.tolist() if tau.ndim else float(tau), "finite tau >= 0")
    k = np.sqrt(2j * np.pi * tau)
    return 4.0 / 3.0 * k * np.asarray(s, dtype=float) ** 0.75


def log_response(tau):
    """log R(tau) = -log 0F1(; 2/3; 8 pi i tau/9), continuous in tau (Im = -delta_phi)."""
    return -_log_0f1_b(_xi(tau))


def response(tau):
    """Complex surface-over-base velocity ratio R(tau) of the linear mu(I) layer."""
    return np.exp(log_response(tau))


def phase_lag(tau):
    """Phase lag delta_phi(tau) [rad] of the surface behind the base, unwrapped from tau = 0."""
    return -np.imag(log_response(tau))


def amplitude_ratio(tau):
    """|R(tau)|: surface over base velocity amplitude."""
    return np.exp(np.real(log_response(tau)))


def profile(s, tau):
    """Complex u_x(s)/u_base at depth s = z/h (s = 0 surface, s = 1 base)."""
    s = np.asarray(s, dtype=float)
    return np.exp(_log_0f1_b(_xi(tau, s)) - _log_0f1_b(_xi(tau)))


def phase_lag_profile(s, tau):
    """Phase lag [rad] at depth s behind the base, continuous (0 at s = 1)."""
    s = np.asarray(s, dtype=float)
    return np.imag(_log_0f1_b(_xi(tau)) - _log_0f1_b(_xi(tau, s)))


def linear_regime_slope() -> float:
    """d(delta_phi)/d(tau) at tau -> 0: 4 pi / 3."""
    return 4.0 * math.pi / 3.0


def linear_regime_limit(rel: float = 0.03) -> float:
    """Largest tau with |delta_phi / (4 pi tau / 3) - 1| <= rel (bisection on the closed form)."""
    from scipy.optimize import brentq
    g = lambda t: abs(phase_lag(t) / (linear_regime_slope() * t) - 1.0) - rel
    return float(brentq(g, 1e-4, 1.0, xtol=1e-10))


def branch_guess(tau):
    """A scipy-free guess of the phase lag, good to well within pi (linear regime 4 pi tau/3 below
    tau = 0.5, the large-tau asymptote above): picks the 2 pi branch of a computed lag."""
    t = np.asarray(tau, dtype=float)
    return np.where(t < 0.5, linear_regime_slope() * t, large_tau_phase_lag(np.maximum(t, 0.5)))


def large_tau_phase_lag(tau):
    """Asymptote delta_phi ~ (4/3) sqrt(pi tau) - pi/24 (tau >> 1)."""
    return 4.0 / 3.0 * np.sqrt(np.pi * np.asarray(tau, dtype=float)) - np.pi / 24.0


# ---- Newtonian contrast -------------------------------------------------------------------
def newtonian_response(f, h, nu):
    """Surface/base ratio of a Newtonian layer (depth h, kinematic viscosity nu) at frequency f."""
    k = np.sqrt(2j * np.pi * np.asarray(f, dtype=float) * h * h / nu)
    # 1/cosh(k) = 2 e^{-k} / (1 + e^{-2k}), stable for large |k|
    return 2.0 * np.exp(-k) / (1.0 + np.exp(-2.0 * k))


def newtonian_phase_lag(f, h, nu):
    """Unwrapped phase lag of the Newtonian layer: Im k - arg(1 + e^{-2k}) + ..., continuous."""
    k = np.sqrt(2j * np.pi * np.asarray(f, dtype=float) * h * h / nu)
    return np.imag(k) + np.imag(np.log1p(np.exp(-2.0 * k)))   # -arg(2 e^{-k}/(1+e^{-2k}))


def stokes_phase_lag(z, f, nu):
    """Stokes second problem (semi-infinite): phase lag at distance z from the plate, z sqrt(pi f/nu)."""
    return np.asarray(z, dtype=float) * np.sqrt(np.pi * np.asarray(f, dtype=float) / nu)
