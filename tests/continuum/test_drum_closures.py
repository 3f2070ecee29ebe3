"""The drum continuum's closures (continuum/drum_closures.py) against closed forms and limits."""
from __future__ import annotations

import math

import numpy as np
import pytest

from continuum.drum_axial import BaseState, half_disc_mesh, stress_invariants
from continuum.drum_closures import (Fluidity, a_from_h_stop, dem_viscosity, nonlocal_viscosity,
                                     solve_fluidity)
from continuum.tools.errors import InputError

R, D, RHO = 0.05, 0.002, 2500.0


def _base(mu0=0.42, eta0=None, gd0=20.0, with_stress=True) -> BaseState:
    """A synthetic base state: surface through the axis, lithostatic P, |tau| = mu0 P; the
    in-plane flow a uniform simple shear u_y = gd0 z (so |gamma_dot| = gd0 everywhere)."""
    g = np.linspace(-R, R, 201)
    Y, Z = np.meshgrid(g, g, indexing="ij")
    zeta = -Z
    phi = np.where(zeta > 0, 0.6, 0.0)
    P = np.where(zeta > 0, 0.6 * RHO * 9.81 * zeta, 0.0)
    tau = mu0 * P if eta0 is None else np.full_like(P, eta0 * gd0)
    # sigma with P = tr/3 and deviatoric norm |tau| from the shear component alone
    sig = {"xx": P, "yy": P, "zz": P, "yz": tau} if with_stress else None
    return BaseState(y=g, z=g, u_y=gd0 * Z, u_z=np.zeros_like(Z), phi=phi, zeta=zeta,
                     e_downhill=np.array([1.0, 0.0]), e_normal=np.array([0.0, 1.0]), offset=0.0,
                     R=R, d=D, rho_p=RHO, theta=0.4, sigma=sig)


def test_stress_invariants_of_a_simple_shear_and_an_isotropic_state():
    P, tau = stress_invariants({"xx": 3.0, "yy": 3.0, "zz": 3.0, "yz": 1.5})
    assert P == 3.0 and tau == pytest.approx(1.5, rel=1e-15)
    P, tau = stress_invariants({"xx": 1.0, "yy": 2.0, "zz": 3.0, "yz": 0.0})
    # deviator (-1, 0, 1): |tau| = sqrt(2/2) = 1
    assert P == 2.0 and tau == pytest.approx(1.0, rel=1e-15)


def _bessel_fluidity(r, xi, g_loc):
    from scipy.special import iv
    return g_loc * (1.0 - iv(0, r / xi) / iv(0, R / xi))


def test_fluidity_with_a_rough_wall_converges_to_the_modified_bessel_form_at_second_order():
    xi, g_loc = 0.012, 3.0
    errs, hs = [], []
    for n_r in (10, 20, 40):
        m = half_disc_mesh(R, n_r, 6 * n_r)
        nT = len(m.triangles)
        g = solve_fluidity(m, np.full(nT, 1 / xi ** 2), np.full(nT, g_loc), wall="zero")
        r = np.hypot(m.points[:, 0], m.points[:, 1])
        errs.append(np.max(np.abs(g - _bessel_fluidity(r, xi, g_loc))) / g_loc)
        hs.append(m.h_max)
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert errs[-1] < 2e-3
    assert 1.6 < order < 2.6


def test_fluidity_with_zero_flux_everywhere_is_the_uniform_local_value():
    m = half_disc_mesh(R, 12, 60)
    nT = len(m.triangles)
    g = solve_fluidity(m, np.full(nT, 1e4), np.full(nT, 2.5), wall="flux")
    assert np.max(np.abs(g - 2.5)) < 1e-10


def test_dem_closure_is_the_measured_stress_over_shear_rate():
    eta0, gd0 = 0.37, 20.0
    b = _base(eta0=eta0, gd0=gd0)
    eta = dem_viscosity(b)
    inside = (b.zeta > 2 * D) & (np.abs(b.y[:, None] + 0 * b.z[None, :]) < R - 2 * D)
    inside &= (np.abs(b.zeta) < R - 2 * D)
    assert np.allclose(eta[inside], eta0, rtol=1e-10)
    with pytest.raises(InputError, match="stress"):
        dem_viscosity(_base(with_stress=False))


def test_nonlocal_tends_to_the_local_law_at_the_measured_stress_ratio_as_A_goes_to_zero():
    mu0 = 0.42
    b = _base(mu0=mu0)
    fl = Fluidity(A=1e-4, mu_s=0.30, mu_2=0.69, I0=0.64)
    m = half_disc_mesh(R, 30, 180, surface_grading=2.0)
    out = nonlocal_viscosity(b, m, fl, wall="zero")
    c = m.centroids
    keep = (np.hypot(c[:, 0], c[:, 1]) < R - 3 * D) & (c[:, 1] < -3 * D)
    I = 0.64 * (mu0 - 0.30) / (0.69 - mu0)
    P = out["P"][keep]
    expect = mu0 * P / (np.sqrt(P / RHO) / D * I)
    rel = np.abs(out["eta"][keep] / expect - 1)
    assert np.median(rel) < 1e-3 and np.max(rel) < 0.05


def test_nonlocal_spreads_fluidity_below_mu_s_where_the_local_law_has_none():
    b = _base(mu0=0.25)                      # mu < mu_s everywhere: g_loc = 0
    fl = Fluidity(A=0.5, mu_s=0.30, mu_2=0.69, I0=0.64)
    m = half_disc_mesh(R, 16, 90)
    out = nonlocal_viscosity(b, m, fl)
    assert np.all(out["g_loc"] == 0) and np.max(np.abs(out["g"])) < 1e-12


def test_a_from_h_stop_is_the_arrested_state_neutral_mode():
    """Second method: the smallest eigenvalue of A^2 d^2 (-g'') - (tan theta - mu_s) g on
    [0, H] with g(0) = 0, g'(H) = 0 (finite differences) vanishes at H_stop."""
    theta, mu_s, h_over_d = math.radians(21.0), 0.3035, 10.0
    A = a_from_h_stop(h_over_d, theta, mu_s)
    n = 4000
    H = h_over_d * D
    h = H / n
    # cell centres (i - 1/2) h: g = 0 at z = 0 by the ghost -g_1, zero flux at H by +g_n
    main = np.full(n, 2.0)
    main[0], main[-1] = 3.0, 1.0
    lap = (np.diag(main) - np.diag(np.ones(n - 1), 1) - np.diag(np.ones(n - 1), -1)) / h ** 2
    lam = np.linalg.eigvalsh((A * D) ** 2 * lap - (math.tan(theta) - mu_s) * np.eye(n))[0]
    assert abs(lam) < 1e-5 * (math.tan(theta) - mu_s)
    with pytest.raises(InputError, match="theta_stop"):
        a_from_h_stop(10.0, math.radians(15.0), mu_s)


def test_bad_fluidity_parameters_name_the_field():
    with pytest.raises(InputError, match="A"):
        Fluidity(A=-1.0, mu_s=0.3, mu_2=0.7, I0=0.6)
    with pytest.raises(InputError, match="form"):
        Fluidity(A=0.5, mu_s=0.3, form="cubic")
    with pytest.raises(InputError, match="mu_2"):
        Fluidity(A=0.5, mu_s=0.3, mu_2=0.2, I0=0.6)


def test_the_explicit_rigid_bed_holds_the_fluidity_at_zero_and_the_viscosity_at_the_cap():
    from continuum.drum_closures import ETA_MAX, rigid_triangles
    b = _base(mu0=0.42)
    # the shear rate of the synthetic base is uniform (20/s): a threshold above it makes
    # everything rigid, one below it nothing
    m = half_disc_mesh(R, 12, 60)
    fl = Fluidity(A=0.5, mu_s=0.30, mu_2=0.69, I0=0.64)
    assert not rigid_triangles(b, m, 10.0).any()
    allr = rigid_triangles(b, m, 30.0)
    assert allr[m.centroids[:, 1] < -2 * D].all()
    out = nonlocal_viscosity(b, m, fl, rigid_gd=30.0)
    nodes = np.unique(m.triangles[out["rigid"]])
    assert np.all(out["g"][nodes] == 0.0)
    assert np.all(out["eta"][out["rigid"]] == ETA_MAX)


def test_the_local_law_is_inverted_only_up_to_mu_max():
    """Above mu_max (the steepest layer the law was measured at) I_loc is held at its value
    there; without it, mu -> mu_2 diverges (held at 1e-3 (mu_2 - mu_s) from it)."""
    fl = Fluidity(A=0.5, mu_s=0.30, mu_2=0.69, I0=0.64, mu_max=0.45)
    mu = np.array([0.2, 0.4, 0.45, 0.6, 0.69, 5.0])
    I_exp = 0.64 * (np.minimum(mu, 0.45) - 0.30).clip(0) / (0.69 - np.minimum(mu, 0.45))
    np.testing.assert_allclose(fl.I_loc(mu), I_exp, rtol=1e-14)
    free = Fluidity(A=0.5, mu_s=0.30, mu_2=0.69, I0=0.64)
    assert free.I_loc(np.array([0.69]))[0] == pytest.approx(0.64 * 0.39 / (1e-3 * 0.39))


def test_mu_max_is_the_steepest_calibration_layer_of_the_material():
    from pathlib import Path
    from continuum.drum_closures import fluidity_from, mu_window_top
    from continuum.material import load_material
    m = load_material(Path(__file__).resolve().parents[2] / "dem_inputs" / "materials"
                      / "glass-2mm-cal.toml")
    th = max(r["theta_deg"] for r in m.provenance["runs"])
    assert mu_window_top(m) == pytest.approx(math.tan(math.radians(th)), rel=1e-12)
    assert 23.9 < th < 24.1                    # the calibration's steepest steady layer
    assert fluidity_from(m).mu_max == mu_window_top(m)
    assert mu_window_top(type("M", (), {"provenance": {}})()) is None


@pytest.mark.slow
def test_every_closure_converges_under_refinement_on_a_real_drum_base_state():
    """The committed 32 mm stress run's base state (DEM stress from its contact snapshots):
    the top layer's lag at 0.5, 2 and 4.375 Hz on 20, 40, 80 and 160 rings. Between the two
    finest meshes every closure moves by <= 1e-3 rad, and local and nonlocal converge at
    about second order (successive differences fall >= 3x)."""
    from pathlib import Path
    from continuum.drum_closures import closure_response, fluidity_from
    from continuum.material import load_material
    repo = Path(__file__).resolve().parents[2]
    base = BaseState.load(repo / "dem_inputs" / "campaigns" / "drum-continuum"
                          / "drum_base_002-omega1.13097-length0.032-contact_rate12.5.npz")
    mat = load_material(repo / "dem_inputs" / "materials" / "glass-2mm-cal.toml")
    fl = fluidity_from(mat, A=1.686)
    kw = {"local": dict(material=mat), "dem": {}, "nonlocal": dict(fluidity=fl)}
    lags = {}
    for law, k in kw.items():
        lags[law] = np.array([[x["phase_lag_rad"] for x in closure_response(
            base, law, [0.5, 2.0, 4.375], mesh=half_disc_mesh(base.R, n, 6 * n,
                                                                surface_grading=2.0),
            **k)["rows"]] for n in (20, 40, 80, 160)])
    for law, L in lags.items():
        d = np.abs(np.diff(L, axis=0))          # (3, n_f): successive changes
        assert d[-1].max() <= 1e-3, (law, L)
        if law != "dem":
            assert np.all(d[0] >= 3 * d[1]), (law, L)
