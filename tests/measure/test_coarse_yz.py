"""Cross-section coarse-graining (harness/measure/coarse_yz.py): integrals and the branch quadrature."""
from __future__ import annotations

import numpy as np

from harness.measure.coarse import Gaussian
from harness.measure.coarse_yz import COMPONENTS, contact_stress_yz, snapshot_fields_yz

D = 0.002
L = 0.008


def _contacts(n=300, seed=1):
    rng = np.random.default_rng(seed)
    pi = np.column_stack([rng.uniform(0, L, n), rng.uniform(-0.02, 0.02, n),
                          rng.uniform(-0.02, 0.0, n)])
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    pj = pi - D * rng.uniform(0.9, 1.0, n)[:, None] * u
    f = rng.uniform(0.1, 1.0, n)[:, None] * u + 0.05 * rng.normal(size=(n, 3))
    return pi, pj, f


def test_contact_stress_integrates_to_the_virial_over_the_slab_length():
    pi, pj, f = _contacts()
    h = 0.5 * D
    g = np.arange(-0.03, 0.03 + 0.5 * h, h)
    s = contact_stress_yz(Gaussian(0.5 * D), g, pi, pj, f, L)
    r = pi - pj
    for c, (a, b) in COMPONENTS.items():
        virial = float(np.sum(f[:, a] * r[:, b])) / L
        assert abs(s[c].sum() * h * h - virial) < 2e-4 * np.sum(np.abs(f[:, a] * r[:, b])) / L


def test_four_point_branch_quadrature_agrees_with_sixteen():
    pi, pj, f = _contacts(50, seed=2)
    g = np.arange(-0.03, 0.03 + 0.5e-3, 0.5e-3)
    k = Gaussian(0.5 * D)
    a = contact_stress_yz(k, g, pi, pj, f, L, n_quad=4)
    b = contact_stress_yz(k, g, pi, pj, f, L, n_quad=16)
    for c in COMPONENTS:
        assert np.max(np.abs(a[c] - b[c])) < 5e-4 * np.max(np.abs(b[c]))


def _grains(n, seed, y=(-0.02, 0.02), z=(-0.02, 0.0)):
    """n grains uniform in the slab x [0, L], y, z; normal velocities."""
    rng = np.random.default_rng(seed)
    pos = np.column_stack([rng.uniform(0, L, n), rng.uniform(*y, n), rng.uniform(*z, n)])
    return rng, pos, rng.normal(size=(n, 3))


def test_grain_fields_integrate_to_mass_volume_and_momentum_per_length():
    n = 400
    _, pos, vel = _grains(n, 3)
    rad = np.full(n, 0.5 * D)
    h = 0.5 * D
    g = np.arange(-0.03, 0.03 + 0.5 * h, h)
    out = snapshot_fields_yz(Gaussian(0.5 * D), g, pos, vel, rad, 2500.0, L)
    m = 2500.0 * 4 / 3 * np.pi * rad ** 3
    assert abs(out["rho"].sum() * h * h - m.sum() / L) < 2e-4 * m.sum() / L
    assert abs(out["p"][1].sum() * h * h - (m * vel[:, 1]).sum() / L) < 2e-4 * np.abs(m * vel[:, 1]).sum() / L
    kyz = (m * vel[:, 1] * vel[:, 2]).sum() / L
    assert abs(out["K"]["yz"].sum() * h * h - kyz) < 2e-4 * np.abs(m * vel[:, 1] * vel[:, 2]).sum() / L


def test_banded_fields_equal_the_dense_reference_also_at_the_grid_edges():
    from harness.measure.coarse import Lucy
    from harness.measure.coarse_yz import snapshot_fields_yz_dense
    n = 600
    # grains also near and beyond the grid's edges (their kernels cut by it)
    rng, pos, vel = _grains(n, 4, y=(-0.034, 0.034), z=(-0.034, 0.034))
    rad = rng.choice([0.5 * D, 0.25 * D], n)
    for kern, h in ((Gaussian(0.5 * D), 0.5 * D), (Gaussian(0.3 * D), 0.37 * D), (Lucy(D), 0.5 * D)):
        g = np.arange(-0.03, 0.03 + 0.5 * h, h)
        a = snapshot_fields_yz(kern, g, pos, vel, rad, 2500.0, L)
        b = snapshot_fields_yz_dense(kern, g, pos, vel, rad, 2500.0, L)
        for k in ("rho", "phi", "p"):
            assert np.allclose(a[k], b[k], rtol=1e-11, atol=1e-12 * np.abs(b[k]).max()), k
        for c in COMPONENTS:
            assert np.allclose(a["K"][c], b["K"][c], rtol=1e-11,
                               atol=1e-12 * np.abs(b["K"][c]).max()), c
    # a non-uniform grid takes the dense path
    g = np.sort(rng.uniform(-0.03, 0.03, 40))
    a = snapshot_fields_yz(Gaussian(0.5 * D), g, pos, vel, rad, 2500.0, L)
    b = snapshot_fields_yz_dense(Gaussian(0.5 * D), g, pos, vel, rad, 2500.0, L)
    assert np.array_equal(a["rho"], b["rho"])


def test_banded_contact_stress_equals_the_dense_reference():
    pi, pj, f = _contacts(400, seed=5)
    g = np.arange(-0.03, 0.03 + 0.5e-3, 1e-3)
    k = Gaussian(0.5 * D)
    a = contact_stress_yz(k, g, pi, pj, f, L)
    b = contact_stress_yz(k, g, pi, pj, f, L, dense=True)
    for c in COMPONENTS:
        assert np.allclose(a[c], b[c], rtol=1e-11, atol=1e-12 * np.abs(b[c]).max()), c
