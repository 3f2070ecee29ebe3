"""Coarse-graining (harness.measure.coarse) against independent references: quadrature of the
kernels and of the branch-line integral, the virial sum, and exact static equilibria whose
stress is the weight above (for any kernel)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.measure import coarse
from harness.dem.dump import read_contacts

KERNELS = [coarse.Gaussian(0.001), coarse.Lucy(0.002)]


@pytest.mark.parametrize("k", KERNELS, ids=["gaussian", "lucy"])
def test_kernel_unit_integral_and_cdf_is_its_integral(k):
    q = np.linspace(-2 * k.support, 2 * k.support, 200001)
    dq = q[1] - q[0]
    w = k.w(q)
    assert abs(np.trapezoid(w, q) - 1.0) < 1e-6
    assert k.cdf(-10 * k.support) == pytest.approx(0.0, abs=1e-15)
    assert k.cdf(10 * k.support) == pytest.approx(1.0, abs=1e-12)
    # dF/dq = W (central differences, away from the Gaussian's cut)
    qq = np.linspace(-0.9 * k.support, 0.9 * k.support, 37)
    h = 1e-4 * k.width
    dF = (k.cdf(qq + h) - k.cdf(qq - h)) / (2 * h)
    np.testing.assert_allclose(dF, k.w(qq), rtol=1e-6, atol=1e-6 * k.w(0.0))
    assert np.all(w >= 0) and dq > 0


@pytest.mark.parametrize("k", KERNELS, ids=["gaussian", "lucy"])
def test_line_weights_equal_quadrature_along_the_branch(k):
    rng = np.random.default_rng(3)
    grid = np.linspace(-0.006, 0.006, 61)
    qi = rng.uniform(-0.002, 0.002, 25)
    qj = qi + rng.uniform(-0.002, 0.002, 25)
    qj[0] = qi[0]                                      # a horizontal branch
    L = coarse.line_weights(k, grid, qi, qj)
    s = (np.arange(4000) + 0.5) / 4000                 # midpoint rule over the branch
    ref = np.mean(k.w(grid[:, None, None] - (qi[None, :, None]
                                             + s[None, None, :] * (qj - qi)[None, :, None])), -1)
    np.testing.assert_allclose(L, ref, rtol=0, atol=2e-4 * k.w(0.0))


def test_contact_stress_integrates_to_the_virial_sum():
    rng = np.random.default_rng(5)
    k = coarse.Gaussian(0.001)
    n = 300
    pi = rng.uniform([0, 0, 0.004], [0.02, 0.02, 0.016], (n, 3))
    pj = pi + rng.normal(0, 0.0012, (n, 3))
    f = rng.normal(0, 1.0, (n, 3))
    grid = np.arange(-0.006, 0.028, 0.0001)      # covers every branch +- the support
    coord = coarse.HeightZ(grid, 0.02 * 0.02)
    s = coarse.contact_stress(k, coord, pi, pj, f)
    integ = np.trapezoid(s, grid, axis=0)
    virial = np.einsum("ca,cb->ab", f, pi - pj) / coord.area
    # trapezoid error O(dz^2) at the kinks of L (branch ends): 1.4e-6 at dz = w / 10
    np.testing.assert_allclose(integ, virial, rtol=1e-5, atol=1e-5 * np.abs(virial).max())


def test_grain_fields_conserve_volume_and_momentum():
    rng = np.random.default_rng(7)
    n = 500
    pos = rng.uniform([0, 0, 0.003], [0.02, 0.02, 0.02], (n, 3))
    vel = rng.normal(0, 0.1, (n, 3))
    rad = np.full(n, 0.001)
    grid = np.arange(-0.005, 0.03, 0.0002)
    coord = coarse.HeightZ(grid, 4e-4)
    for k in KERNELS:
        f = coarse.snapshot_fields(k, coord, pos, vel, rad, 2500.0)
        vol = (4 / 3 * np.pi * rad ** 3).sum() / coord.area
        assert np.trapezoid(f["phi"], grid) == pytest.approx(vol, rel=1e-5)
        mom = 2500.0 * (4 / 3 * np.pi * rad[:, None] ** 3 * vel).sum(0) / coord.area
        scale = 2500.0 * (4 / 3 * np.pi * rad ** 3 * np.abs(vel).max(1)).sum() / coord.area
        np.testing.assert_allclose(np.trapezoid(f["p"], grid, axis=0), mom, rtol=0,
                                   atol=1e-5 * scale)     # signed sums: an absolute bound


def _tilted_chains(theta, nchain=6, ncol=4, d=0.002, rho_p=2500.0, g=9.81):
    """ncol vertical columns of nchain grains in static equilibrium on a base grain under
    g = g (0, sin theta, -cos theta): every contact carries the weight of the grains above
    (the force on the lower grain from the upper one is (n above) m g_vec)."""
    m = rho_p * math.pi * d ** 3 / 6
    gv = g * np.array([0.0, math.sin(theta), -math.cos(theta)])
    pos, pi, pj, f = [], [], [], []
    for c in range(ncol):
        x0 = np.array([0.004 * c + 0.001, 0.003 * c, 0.0])
        col = [x0 + np.array([0, 0, d * (k + 1)]) + np.array([0.0002 * k, 0, 0])
               for k in range(nchain)]
        pos += col
        below = [x0] + col[:-1]                       # base grain, then the chain
        for k in range(nchain):
            pi.append(below[k])
            pj.append(col[k])
            f.append((nchain - k) * m * gv)           # on the lower grain from the upper
    return (np.array(pos), np.array(pi), np.array(pj), np.array(f), m)


@pytest.mark.parametrize("k", KERNELS, ids=["gaussian", "lucy"])
def test_static_columns_stress_is_the_weight_above_and_ratio_is_tan_theta(k):
    theta = math.radians(26.0)
    d, rho_p = 0.002, 2500.0
    pos, pi, pj, f, m = _tilted_chains(theta)
    grid = np.arange(-0.006, 0.022, 0.00005)
    area = 0.02 * 0.02
    coord = coarse.HeightZ(grid, area)
    fl = coarse.snapshot_fields(k, coord, pos, np.zeros_like(pos), np.full(len(pos), d / 2),
                                rho_p)
    sc = coarse.contact_stress(k, coord, pi, pj, f)
    blocks = {"rho": fl["rho"][None], "phi": fl["phi"][None], "p": fl["p"][None],
              "K": fl["K"][None], "sc": sc[None]}
    out = coarse.LayerProfiles.derive({n: v[0] for n, v in blocks.items()}, grid, rho_p, d,
                                      theta)
    sel = (grid > 0.003) & (grid < 0.011)              # between the base and the top grains
    np.testing.assert_allclose(out["sigma_zz"][sel], out["weight_zz"][sel], rtol=2e-3)
    np.testing.assert_allclose(out["sigma_yzeta"][sel], out["weight_yz"][sel], rtol=2e-3)
    np.testing.assert_allclose(out["sigma_yzeta"][sel] / out["sigma_zz"][sel],
                               math.tan(theta), rtol=1e-9)


def test_steady_test_tells_steady_from_slowly_accelerating():
    rng = np.random.default_rng(11)
    t = np.arange(0, 10, 0.02)
    g_along = 9.81 * math.sin(math.radians(26))
    flat = 0.2 + 0.004 * rng.standard_normal(len(t))
    st = coarse.steady_test(t, flat, 10, g_along)
    assert st["steady"] and abs(st["accel"]) < 3 * st["accel_err"] + 1e-4
    ramp = 0.2 * (1 + 0.015 * t) + 0.004 * rng.standard_normal(len(t))   # +15 % in 10 s
    st = coarse.steady_test(t, ramp, 10, g_along)
    assert not st["steady"]
    assert st["accel"] == pytest.approx(0.003, rel=0.15)
    assert "NOT steady" in st["decision"]


def test_integrated_autocorrelation_time_of_an_ar1_series():
    rng = np.random.default_rng(2)
    a, n = 0.9, 200000
    e = rng.standard_normal(n)
    x = np.empty(n)
    x[0] = 0
    for i in range(1, n):
        x[i] = a * x[i - 1] + e[i]
    tau = coarse.integrated_autocorrelation_time(x, 0.01)
    assert tau == pytest.approx(0.01 * (1 + a) / (2 * (1 - a)), rel=0.15)


def test_read_contacts_minimum_image_swap_and_duplicates(tmp_path):
    p = tmp_path / "contacts.100.txt"
    rows = [
        # across the periodic x boundary: j written wrapped at x = 0.0195
        "0.0005 0.01 0.005 0.0195 0.01 0.005 3 7 1 1.5 0.0 -2.0",
        # the same pair as listed by a second rank (swapped, force on the other grain)
        "0.0195 0.01 0.005 0.0005 0.01 0.005 7 3 1 -1.5 -0.0 2.0",
        "0.010 0.010 0.010 0.010 0.010 0.012 9 4 0 0.0 0.5 -1.0",
    ]
    p.write_text("ITEM: TIMESTEP\n100\nITEM: NUMBER OF ENTRIES\n3\nITEM: BOX BOUNDS pp pp ff\n"
                 "0 0.02\n0 0.02\n-0.002 0.05\nITEM: ENTRIES c_cpgl[1] ...\n"
                 + "\n".join(r + " " for r in rows) + "\n")
    c = read_contacts(p)
    assert c["step"] == 100 and len(c["id"]) == 2
    k = {tuple(i): n for n, i in enumerate(c["id"].tolist())}
    a = k[(3, 7)]
    np.testing.assert_allclose(c["pos_i"][a] - c["pos_j"][a], [0.001, 0, 0], atol=1e-12)
    np.testing.assert_allclose(c["force"][a], [1.5, 0, -2.0])
    b = k[(4, 9)]                     # swapped to id_i < id_j: the force flips with it
    np.testing.assert_allclose(c["pos_i"][b], [0.010, 0.010, 0.012])
    np.testing.assert_allclose(c["force"][b], [0.0, -0.5, 1.0])


def test_auto_blocks_are_two_correlation_times_long():
    rng = np.random.default_rng(8)
    a, n, dt = 0.95, 4000, 0.01            # tau_int = dt (1 + a) / (2 (1 - a)) = 0.195 s
    e = rng.standard_normal(n)
    x = np.zeros(n)
    for i in range(1, n):
        x[i] = a * x[i - 1] + e[i]
    t = np.arange(n) * dt
    nb, tau = coarse.auto_blocks(t, x, lo=4, hi=500)
    assert tau == pytest.approx(0.195, rel=0.35)
    assert nb == int(t[-1] // (2 * tau))
    assert coarse.auto_blocks(t, np.sin(t / 10))[0] == 4     # slow drifts: at least 4 blocks
