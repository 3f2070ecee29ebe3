"""The ahead-of-time kernels (continuum.aot: harmonic balance, tridiagonal solve, time stepping)
equal the JIT kernels and the numpy twin, and a stale build (source changed since) is ignored."""
from __future__ import annotations

import numpy as np
import pytest

from continuum import aot
from continuum import periodic as P
from continuum.discretize import tri_c


def _module():
    mod = aot.load()
    if mod is None:
        pytest.skip("AOT kernels not built for this source (make builds them: python -m continuum.aot_build)")
    return mod


def test_aot_kernels_equal_jit_and_numpy_twin():
    mod = _module()
    rng = np.random.default_rng(3)
    g = P.make_grid(30)
    nt = 8
    D = P.fourier_diff_matrix(nt, 1.0 / 0.7)
    v = P._initial_state(g, 0.7, 0.3, nt) + 1e-3 * rng.standard_normal((30, 2, nt))
    vb = P._base(0.3, nt)
    law = (0.38, 0.6, np.tan(np.radians(23.0)), 0.5, 1e-12)
    dj, rj = P._step_k(v, vb, D, g.hf, g.sf, g.vol, *law)
    da, ra = mod.step_k(np.ascontiguousarray(v), vb, D, g.hf, g.sf, g.vol, *law)
    dn, rn = P._newton_step_np(v, vb, D, g, *law)
    assert np.max(np.abs(da - dj)) < 1e-12 and abs(ra - rj) < 1e-12
    assert np.max(np.abs(da - dn)) < 1e-10
    mj = P._merit_k(v, vb, D, g.hf, g.sf, g.vol, *law, 0.3)
    assert abs(mod.merit_k(np.ascontiguousarray(v), vb, D, g.hf, g.sf, g.vol, *law, 0.3) - mj) < 1e-12
    n = 20
    lo, di, up, rhs = (rng.standard_normal(n) + 1j * rng.standard_normal(n) for _ in range(4))
    di = di + 6.0
    assert np.max(np.abs(mod.tri_c(lo, di, up, rhs) - tri_c(lo, di, up, rhs))) < 1e-13
    # and the solver uses them
    assert P.periodic_kernels()[0] is mod.step_k


def test_stale_or_disabled_build_is_not_used(monkeypatch):
    monkeypatch.setattr(aot, "CACHE", {})
    monkeypatch.setattr(aot, "source_digest", lambda: "0000000000000000")
    assert aot.load() is None
    monkeypatch.setattr(aot, "CACHE", {})
    monkeypatch.setenv("DRUMRHEO_NO_AOT", "1")
    assert aot.load() is None


def test_aot_time_stepping_kernels_equal_jit():
    import math
    from continuum import bdf as T
    from continuum import discretize as D
    from continuum.params import LayerParams
    mod = _module()
    g, co = D.Grid(30, base=0.8), D.Coeffs.from_layer(LayerParams())
    vy = D.bagnold_discrete(g)
    ms, dm, q, eps2 = co.tuple()
    sf, ds, vol = g.arrays()
    args = (np.ascontiguousarray(vy[:-1]), complex(0.3 + 2j), complex(0.1j), 32, sf, ds, vol,
            ms, dm, q, eps2, 2, True)
    yj, xj = T._start_k(*args)
    ya, xa = mod.start_k(*args)
    assert np.max(np.abs(ya - yj)) < 1e-13 and np.max(np.abs(xa - xj)) < 1e-13
    hist = T.linear_periodic_history(g, co, vy, 0.3, 2 * math.pi, 0.0, 1.0 / 40, 4, backend="numba")
    outs = []
    for fn in (T._period_k, mod.period_k):
        h = hist.copy()
        lo, di, up = (np.zeros((30, 2, 2)) for _ in range(3))
        fstate = np.zeros(2)
        wk = 2 * math.pi * np.arange(4, dtype=float)
        fc = np.zeros((4, 31, 2))
        fs = np.zeros_like(fc)
        st = fn(h, 4, 4, 0.0, 1.0 / 40, 40, np.array([2 * math.pi]), np.array([0.3]), np.array([0.0]),
                sf, ds, vol, ms, dm, q, eps2, 3e-8, 12, T.BDF_ALPHA, T.BDF_BETA, T.EXTRAP, lo, di, up,
                fstate, wk, 2, fc, fs)
        outs.append((st, h, fc))
    assert outs[0][0] == outs[1][0] and outs[0][0][0] == 0
    assert np.max(np.abs(outs[0][1] - outs[1][1])) < 1e-13
    assert np.max(np.abs(outs[0][2] - outs[1][2])) < 1e-11
    assert T._kernels()[0] is mod.period_k


def test_smallest_eigenvalue_matches_scipy():
    from scipy.linalg import eigh_tridiagonal
    from continuum import bdf as T
    from continuum import discretize as D
    from continuum.params import LayerParams
    for th in (20.9, 23.0, 28.0):
        lay = LayerParams(theta_deg=th)
        g = D.Grid(120, base=0.8)
        co = D.Coeffs.from_layer(lay)
        lam = T.slow_rate(g, co, D.bagnold_discrete(g))
        v = np.zeros((g.n, 2))
        v[:, 0] = D.bagnold_discrete(g)[:-1]
        lo, di, up, _ = D.jacobian(v, 0.0, g, co)
        sv = np.sqrt(g.vol)
        ref = eigh_tridiagonal(-di[:, 0, 0], -up[:-1, 0, 0] * sv[:-1] / sv[1:], eigvals_only=True,
                               select="i", select_range=(0, 0))[0]
        assert abs(lam - ref) < 1e-10 * ref
