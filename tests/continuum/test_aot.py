"""The ahead-of-time harmonic-balance kernels (continuum.aot) equal the JIT kernels and the numpy
twin, and a stale build (source changed since) is ignored."""
from __future__ import annotations

import numpy as np
import pytest

from continuum import aot
from continuum import periodic as P
from continuum.discretize import _tri_c


def _module():
    mod = aot.load()
    if mod is None:
        pytest.skip("AOT kernels not built for this source (make builds them: python -m continuum.aot)")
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
    assert np.max(np.abs(mod.tri_c(lo, di, up, rhs) - _tri_c(lo, di, up, rhs))) < 1e-13
    # and the solver uses them
    assert P._kernels()[0] is mod.step_k


def test_stale_or_disabled_build_is_not_used(monkeypatch):
    monkeypatch.setattr(aot, "_CACHE", {})
    monkeypatch.setattr(aot, "source_digest", lambda: "0000000000000000")
    assert aot.load() is None
    monkeypatch.setattr(aot, "_CACHE", {})
    monkeypatch.setenv("DRUMRHEO_NO_AOT", "1")
    assert aot.load() is None
