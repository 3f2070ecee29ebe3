"""Harmonic-balance periodic solver (continuum.periodic) against independent references.

References: the closed form (continuum.linear) at small amplitude; the residual of
continuum.discretize (the same spatial scheme, evaluated by another implementation) at every
collocation time; the numpy twin against the numba kernel; observed orders under refinement.
Time stepping to convergence is compared in test_continuum_periodic_timestep.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from continuum import linear
from continuum import periodic as P
from continuum.tools.errors import InputError

REF = dict(theta_deg=23.0, mu_s=0.38, mu_2=0.60)


def test_small_amplitude_matches_closed_form():
    taus = [0.01, 0.05, 0.1, 0.3, 0.54, 1.0, 1.93, 3.0]
    for tau in taus:
        r = P.solve_periodic(tau=tau, a=1e-4, n_cells=120, **REF)
        assert abs(r.phase_lag_rad - linear.phase_lag(tau)) < 5e-4, tau
        assert abs(r.amplitude_ratio - linear.amplitude_ratio(tau)) < 5e-4, tau
        assert r.newton_iters <= 6


def test_default_grid_follows_tau_and_amplitude():
    """n_cells='auto' (default) = the time-domain rule response.auto_cells(tau, a): 120 cells where
    the 120-cell error envelope is below 5e-5 rad, more above (stable under round-off of tau);
    within 1e-4 rad of the closed form at tau = 5 and 10 where 120 cells err by ~2.6e-3."""
    assert P.cells_for_tau(3.0) == P.cells_for_tau(3.0 + 1e-14) == P.cells_for_tau(3.0 - 1e-14)
    assert P.cells_for_tau(1.0) == P.cells_for_tau(1.0, 0.1) == 120
    assert P.cells_for_tau(3.0, 1.0) > P.cells_for_tau(3.0, 0.1) > P.cells_for_tau(1.0)
    for tau in (5.0, 10.0):
        r = P.solve_periodic(tau=tau, a=1e-4, **REF)
        assert r.n_cells == P.cells_for_tau(tau, 1e-4) > 120
        assert abs(r.phase_lag_rad - linear.phase_lag(tau)) < 1e-4, tau
    r120 = P.solve_periodic(tau=10.0, a=0.0, n_cells=120, **REF)
    assert abs(r120.phase_lag_rad - linear.phase_lag(10.0)) > 1.5e-3
    with pytest.raises(InputError, match="n_cells"):
        P.solve_periodic(tau=1.0, a=0.1, n_cells="fine", **REF)


def test_zero_amplitude_is_the_linear_limit():
    r0 = P.solve_periodic(tau=1.0, a=0.0, **REF)
    r1 = P.solve_periodic(tau=1.0, a=1e-4, **REF)
    assert r0.linear and r0.a == 0.0 and np.isfinite(r0.phase_lag_rad)
    assert abs(r0.phase_lag_rad - r1.phase_lag_rad) < 1e-6       # O(a^2) apart
    assert abs(r1.du_top_rel) < 1e-6


def test_numba_kernel_equals_numpy_twin():
    for tau, a in [(0.3, 0.1), (2.0, 0.5)]:
        rn = P.solve_periodic(tau=tau, a=a, nt=8, backend="numba", **REF)
        rp = P.solve_periodic(tau=tau, a=a, nt=8, backend="numpy", **REF)
        assert np.max(np.abs(rn.v - rp.v)) < 1e-11
        assert abs(rn.phase_lag_rad - rp.phase_lag_rad) < 1e-11
    # one Newton step, directly
    g = P.make_grid(20)
    tan_t = math.tan(math.radians(23.0))
    q = (0.6 - tan_t) / (tan_t - 0.38)
    v = P._initial_state(g, 0.7, 0.3, 6)
    v[:, 1] *= 1.05
    D = P.fourier_diff_matrix(6, 1 / 0.7)
    vb = P._base(0.3, 6)
    d1, r1 = P._newton_step_np(v, vb, D, g, 0.38, 0.6, tan_t, q, 0.0)
    d2, r2 = P._newton_step_nb(v, vb, D, g, 0.38, 0.6, tan_t, q, 0.0)
    assert np.max(np.abs(d1 - d2)) < 1e-12 * max(1, np.max(np.abs(d1)))
    assert abs(r1 - r2) < 1e-13


def test_collocation_residual_is_discretize_residual():
    """At each collocation time, the HB residual = vol * (D v - residual of continuum.discretize)."""
    from continuum import discretize as DZ
    from continuum.params import LayerParams
    layer = LayerParams(theta_deg=23.0, mu_s=0.38, mu_2=0.6)
    g = P.make_grid(30)
    dg = DZ.Grid(30, base=DZ.DEFAULT_BASE_REFINE)   # the grid make_grid builds
    co = DZ.Coeffs.from_layer(layer)
    tan_t, q = layer.mu, layer.q
    nt, tau, a = 8, 0.8, 0.4
    rng = np.random.default_rng(1)
    v = P._initial_state(g, tau, a, nt) * (1 + 0.02 * rng.standard_normal((30, 2, nt)))
    D = P.fourier_diff_matrix(nt, 1 / tau)
    vb = P._base(a, nt)
    R, _ = P._residual_np(v, vb, D, g, 0.38, 0.6, tan_t, q, 0.0)
    for k in range(nt):
        vk = np.stack([v[:, 1, k], v[:, 0, k]], axis=1)           # discretize orders (y, x)
        Rd = DZ.residual(vk, vb[0, k], dg, co)
        dv = np.einsum("l,icl->ic", D[k], v)
        expect_x = g.vol * (dv[:, 0] - Rd[:, 1])
        expect_y = g.vol * (dv[:, 1] - Rd[:, 0])
        assert np.allclose(R[:, 0, k], expect_x, atol=1e-12)
        assert np.allclose(R[:, 1, k], expect_y, atol=1e-12)


def test_fourier_matrix_exact_on_trig_polynomials():
    nt, T = 12, 2.5
    t = np.arange(nt) * T / nt
    w = 2 * np.pi / T
    D = P.fourier_diff_matrix(nt, T)
    f = np.sin(3 * w * t) + np.cos(5 * w * t)
    assert np.allclose(D @ f, 3 * w * np.cos(3 * w * t) - 5 * w * np.sin(5 * w * t), atol=1e-11)


def test_spatial_order_at_finite_amplitude():
    ph = [P.solve_periodic(tau=1.0, a=0.5, nt=16, n_cells=n, **REF).phase_lag_rad
          for n in (40, 80, 160, 320)]
    e = np.abs(np.diff(ph))
    orders = np.log2(e[:-1] / e[1:])
    assert np.all(orders >= 1.8), orders


def test_time_resolution_is_spectral():
    ref = P.solve_periodic(tau=1.0, a=0.5, nt=64, **REF).phase_lag_rad
    errs = [abs(P.solve_periodic(tau=1.0, a=0.5, nt=nt, **REF).phase_lag_rad - ref)
            for nt in (6, 10, 16)]
    assert errs[1] < errs[0] / 20 and errs[2] < errs[1] / 20, errs
    # the auto rule stops when delta_phi no longer moves
    r = P.solve_periodic(tau=1.0, a=0.5, nt="auto", **REF)
    assert abs(r.phase_lag_rad - ref) < 1e-5


def test_mean_flow_speed_up_and_harmonics():
    """Measured fact: Delta u_top/u_top ~ 4.3 (A/u_top)^2 at tau = 1; only odd harmonics in u_x."""
    r = P.solve_periodic(tau=1.0, a=0.1, nt=8, **REF)
    assert 4.1 < r.du_top_rel / 0.1 ** 2 < 4.5
    c1, c2 = (P.solve_periodic(tau=1.0, a=a, nt=8, **REF).du_top_rel / a ** 2 for a in (0.01, 0.02))
    assert abs(c1 / c2 - 1) < 0.02                               # quadratic at small amplitude
    r = P.solve_periodic(tau=1.0, a=0.3, nt=16, **REF)
    assert r.harmonics[1] < 1e-10 and r.harmonics[3] < 1e-10     # even harmonics vanish
    assert 1e-4 < r.harmonics[2] < 0.1                           # a genuine third harmonic
    assert r.phase_lag_rad > linear.phase_lag(1.0)               # faster mean flow -> more lag


# ---- hard cases ---------------------------------------------------------------------------
def test_near_static_friction_angle():
    th = math.degrees(math.atan(0.38)) + 0.1
    for a in (0.1, 1.0):
        r = P.solve_periodic(th, 0.38, 0.6, 1.0, a, nt=16)
        assert np.isfinite(r.phase_lag_rad) and r.du_top_rel > 0


def test_large_amplitude_and_large_tau_and_fine_grid():
    r = P.solve_periodic(tau=0.5, a=2.0, nt=32, **REF)
    assert np.isfinite(r.phase_lag_rad) and r.du_top_rel > 1.0
    r = P.solve_periodic(tau=10.0, a=1e-3, n_cells=160, **REF)
    assert abs(r.phase_lag_rad - linear.phase_lag(10.0)) < 2e-3
    r = P.solve_periodic(tau=10.0, a=0.5, nt=16, **REF)
    assert np.isfinite(r.phase_lag_rad)
    r = P.solve_periodic(tau=1.0, a=1e-3, n_cells=640, **REF)
    assert abs(r.phase_lag_rad - linear.phase_lag(1.0)) < 2e-5


def test_bad_input_and_non_convergence_raise():
    with pytest.raises(InputError, match="theta"):
        P.solve_periodic(18.0, 0.38, 0.6, 1.0, 0.1)
    with pytest.raises(InputError, match="tau"):
        P.solve_periodic(23.0, 0.38, 0.6, -1.0, 0.1)
    with pytest.raises(InputError, match="a ="):
        P.solve_periodic(23.0, 0.38, 0.6, 1.0, float("nan"))
    with pytest.raises(InputError, match="nt"):
        P.solve_periodic(23.0, 0.38, 0.6, 1.0, 0.1, nt=7)
    with pytest.raises(P.ConvergenceError, match="did not converge"):
        P.solve_periodic(23.0, 0.38, 0.6, 1.0, 1.0, nt=16, max_iter=1)


def test_numba_merit_equals_numpy_residual():
    g = P.make_grid(25)
    tan_t = math.tan(math.radians(24.0))
    q = (0.6 - tan_t) / (tan_t - 0.38)
    rng = np.random.default_rng(5)
    v = P._initial_state(g, 0.4, 0.2, 8) * (1 + 0.01 * rng.standard_normal((25, 2, 8)))
    D = P.fourier_diff_matrix(8, 1 / 0.4)
    vb = P._base(0.2, 8)
    R, _ = P._residual_np(v, vb, D, g, 0.38, 0.6, tan_t, q, 0.0)
    m = P._merit_k(v, vb, D, g.hf, g.sf, g.vol, 0.38, 0.6, tan_t, q, 0.0, 0.2)
    assert abs(m - (np.max(np.abs(R[:, 0])) / 0.2 + np.max(np.abs(R[:, 1])))) < 1e-12 * max(1.0, m)


def test_near_static_friction_angle_at_two_u_top():
    th = math.degrees(math.atan(0.38)) + 0.1
    r = P.solve_periodic(th, 0.38, 0.6, 0.3, 2.0, nt=32)
    assert np.isfinite(r.phase_lag_rad) and r.du_top_rel > 1.0 and r.spectral_tail < 1e-2


def test_cli_periodic_json(capsys):
    import json
    from harness.cli import main
    assert main(["continuum", "periodic", "--freq", "2", "--amplitude-ratio", "0.1", "--nt", "8",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    from continuum.params import LayerParams
    L = LayerParams()
    assert abs(d["tau"] - L.tau(2.0)) < 1e-12 and d["phase_lag_rad"] > linear.phase_lag(d["tau"])
    assert main(["continuum", "periodic", "--freq", "2", "--theta", "18"]) == 2
