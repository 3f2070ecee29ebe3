"""continuum.discretize: numba twins vs numpy references, Jacobian vs finite differences,
block solvers vs dense LAPACK, and the discrete Bagnold state vs the closed form (order 2)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from continuum import discretize as D
from continuum.params import LayerParams


def _state(grid, seed=0, ax=0.3, ay=0.05):
    rng = np.random.default_rng(seed)
    v = np.zeros((grid.n, 2))
    v[:, 0] = D.bagnold_discrete(grid)[:-1] + ay * rng.standard_normal(grid.n)
    v[:, 1] = ax * rng.standard_normal(grid.n)
    return v


def _dense(lo, di, up):
    n = di.shape[0]
    A = np.zeros((2 * n, 2 * n))
    for i in range(n):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = di[i]
        if i > 0:
            A[2 * i:2 * i + 2, 2 * i - 2:2 * i] = lo[i]
        if i < n - 1:
            A[2 * i:2 * i + 2, 2 * i + 2:2 * i + 4] = up[i]
    return A


@pytest.mark.parametrize("eps", [0.0, 0.3])
def test_numba_twin_equals_numpy_reference(eps):
    layer = LayerParams(theta_deg=24.0, mu_s=0.36, mu_2=0.62)
    g = D.Grid(37)
    co = D.Coeffs.from_layer(layer, eps=eps)
    v = _state(g, seed=1)
    b = 0.37
    R, Rn = D.residual(v, b, g, co), D.residual_nb(v, b, g, co)
    scale = np.max(np.abs(R))
    assert np.max(np.abs(R - Rn)) <= 1e-13 * max(scale, 1.0) * 10
    for a, c in zip(D.jacobian(v, b, g, co), D.jacobian_nb(v, b, g, co)):
        assert np.max(np.abs(a - c)) <= 1e-13 * max(np.max(np.abs(a)), 1.0)


@pytest.mark.parametrize("eps", [0.0, 0.2])
def test_jacobian_matches_finite_differences(eps):
    layer = LayerParams()
    g = D.Grid(24)
    co = D.Coeffs.from_layer(layer, eps=eps)
    v = _state(g, seed=2)
    b = -0.21
    lo, di, up, db = D.jacobian(v, b, g, co)
    J = _dense(lo, di, up)
    n = g.n
    Jf = np.zeros_like(J)
    h = 1e-6
    for k in range(2 * n):
        e = np.zeros(2 * n)
        e[k] = h
        e = e.reshape(n, 2)
        Jf[:, k] = ((D.residual(v + e, b, g, co) - D.residual(v - e, b, g, co)) / (2 * h)).ravel()
    assert np.max(np.abs(Jf - J)) <= 1e-7 * np.max(np.abs(J))
    dbf = (D.residual(v, b + h, g, co) - D.residual(v, b - h, g, co)) / (2 * h)
    assert np.max(np.abs(dbf - db)) <= 1e-7 * np.max(np.abs(db))
    assert np.all(db[:-1] == 0.0)


def test_block_solvers_match_dense_solve():
    layer = LayerParams()
    g = D.Grid(50)
    co = D.Coeffs.from_layer(layer)
    v = _state(g, seed=3)
    lo, di, up, _ = D.jacobian(v, 0.1, g, co)
    bdt = 0.05
    Lm, Dm, Um = -bdt * lo, np.eye(2)[None] - bdt * di, -bdt * up
    rhs = np.random.default_rng(4).standard_normal((g.n, 2))
    x0 = np.linalg.solve(_dense(Lm, Dm, Um), rhs.ravel()).reshape(g.n, 2)
    assert np.max(np.abs(D.block_solve(Lm, Dm, Um, rhs) - x0)) < 1e-12
    assert np.max(np.abs(D.block_solve_nb(Lm, Dm, Um, rhs) - x0)) < 1e-12
    assert np.max(np.abs(D.block_factor_solve(D.block_factor(Lm, Dm, Um), rhs) - x0)) < 1e-12
    Df, Uf, x = Dm.copy(), Um.copy(), rhs.copy()
    D._block_factor_k(Lm, Df, Uf)
    D._block_subst_k(Lm, Df, Uf, x)
    assert np.max(np.abs(x - x0)) < 1e-12


def test_discrete_bagnold_is_steady_and_converges_at_order_two():
    layer = LayerParams()
    co = D.Coeffs.from_layer(layer)
    errs = []
    ns = (80, 160, 320, 640)
    for n in ns:
        g = D.Grid(n)
        vy = D.bagnold_discrete(g)
        v = np.column_stack([vy[:-1], np.zeros(n)])
        R = D.residual(v, 0.0, g, co)
        assert np.max(np.abs(R)) < 1e-9                      # exact discrete steady state
        # every face is at the steady inertia number: r = 1 (no regularisation needed)
        F = D.face_flux(v, 0.0, g, co)
        assert np.allclose(F[:, 0], -1.5 * g.sf, rtol=1e-10, atol=0)   # round-off of cumsum differences
        errs.append(np.max(np.abs(vy - (1.0 - g.s ** 1.5))))  # vs Bagnold u_y = 1 - s^{3/2}
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(len(errs) - 1)]
    assert errs[0] < 5e-5
    assert min(orders) >= 1.8, (errs, orders)
    # the uniform grid converges at ~1.5 only (the reason for the grading)
    eu = [np.max(np.abs(D.bagnold_discrete(D.Grid(n, 1.0)) - (1 - D.Grid(n, 1.0).s ** 1.5))) for n in (160, 320)]
    assert math.log2(eu[0] / eu[1]) < 1.6


def test_steady_state_newton_with_regularisation():
    layer = LayerParams()
    g = D.Grid(60)
    assert np.array_equal(D.steady_state(g, D.Coeffs.from_layer(layer)), D.bagnold_discrete(g))
    co = D.Coeffs.from_layer(layer, eps=0.05)
    vy = D.steady_state(g, co)
    v = np.column_stack([vy[:-1], np.zeros(g.n)])
    assert np.max(np.abs(D.residual(v, 0.0, g, co))) < 1e-8
    assert vy[0] > D.bagnold_discrete(g)[0]          # eps lowers the stress at given shear: faster


def test_grid_is_graded_and_volumes_sum_to_one():
    g = D.Grid(100)
    assert g.s[0] == 0.0 and g.s[-1] == 1.0
    assert np.all(np.diff(g.ds) > 0)                  # finer toward the free surface
    assert math.isclose(g.vol.sum() + 0.5 * g.ds[-1], 1.0, rel_tol=1e-14)
    assert np.all(g.sf > 0)                           # pressure only used where P > 0
    with pytest.raises(Exception, match="cells"):
        D.Grid(2)
