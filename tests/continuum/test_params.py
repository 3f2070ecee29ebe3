"""Steady state, the corrected C, admissibility, validation."""
import math

import numpy as np
import pytest

from continuum.tools.errors import InputError
from continuum.params import BaseOscillation, LayerParams


def test_reference_set_i_star():
    # measured-facts: d = 2 mm, theta = 23, mu_s = 0.38, mu_2 = 0.6, I0 = 0.279 -> I* = 0.0707
    p = LayerParams()
    assert abs(p.i_star - 0.0707) < 5e-5
    assert abs(p.mu_of_i(p.i_star) - math.tan(math.radians(23))) < 1e-14


@pytest.mark.parametrize("phi", [1.0, 0.6])
def test_bagnold_profile_satisfies_mu_of_i_everywhere(phi):
    """Independent check of C: differentiate u_y numerically and evaluate I from its definition."""
    p = LayerParams(phi=phi)
    z = np.linspace(1e-4, p.h, 2001)
    dz = 1e-9
    gd = -(p.u_steady(z + dz) - p.u_steady(z - dz)) / (2 * dz)
    P = phi * p.rho_p * p.g * math.cos(p.theta) * z
    I = gd * p.d / np.sqrt(P / p.rho_p)
    assert np.max(np.abs(p.mu_of_i(I) - math.tan(p.theta))) < 1e-6
    # stress balance: shear stress mu P = weight of the layer above, rho_b g sin(theta) z
    assert np.allclose(p.mu_of_i(I) * P, phi * p.rho_p * p.g * math.sin(p.theta) * z, rtol=1e-6)


def test_phi_one_is_papers_convention_and_c_has_units_of_inverse_s_sqrt_m():
    p = LayerParams(phi=1.0)
    assert abs(p.C - p.i_star * math.sqrt(p.g * math.cos(p.theta)) / p.d) < 1e-12
    # dimensional check: scaling lengths d, h by k scales C by k^-1 (I* fixed) -> gamma_dot = C sqrt(z)
    # is then invariant in s^-1 only if C ~ m^-1/2 s^-1: C(kd) sqrt(k z) = C(d) sqrt(z) k^-1/2
    q = LayerParams(phi=1.0, d=2 * p.d)
    assert abs(q.C / p.C - 0.5) < 1e-14
    # the paper's formula I/(d sqrt(g cos theta)) would give s/m^{3/2}: not C
    paper = p.i_star / (p.d * math.sqrt(p.g * math.cos(p.theta)))
    assert abs(paper / p.C - 1) > 0.5


def test_t_eta_two_ways():
    p = LayerParams(d=1e-3, theta_deg=25, h=12e-3, mu_s=0.36, mu_2=0.62)
    assert abs(p.t_eta - 3 * p.u_top / (2 * p.mu * p.g * math.cos(p.theta))) < 1e-15
    assert abs(p.u_top - 2 / 3 * p.C * p.h ** 1.5) < 1e-15
    assert p.m_of_r(1.0) == pytest.approx(1.0, abs=1e-14)


@pytest.mark.parametrize("mu_s", [0.33, 0.36, 0.39, 0.42])
def test_theta_18_inadmissible_for_paper_mu_s(mu_s):
    with pytest.raises(InputError) as e:
        LayerParams(theta_deg=18, mu_s=mu_s, mu_2=0.6)
    msg = str(e.value)
    assert "theta = 18" in msg and "atan(mu_s) < theta < atan(mu_2)" in msg
    assert f"{math.degrees(math.atan(mu_s)):.3f}" in msg


@pytest.mark.parametrize("kw,field", [
    (dict(d=-1e-3), "d"), (dict(d=0.0), "d"), (dict(h=0.0), "h"), (dict(mu_2=0.3), "mu_2"),
    (dict(mu_2=0.38), "mu_2"), (dict(phi=1.5), "phi"), (dict(phi=0), "phi"), (dict(theta_deg=35), "theta"),
    (dict(rho_p=-1), "rho_p"), (dict(d=float("nan")), "d"), (dict(i0=0), "i0"),
])
def test_nonphysical_input_is_named(kw, field):
    with pytest.raises(InputError) as e:
        LayerParams(**kw)
    assert e.value.field == field and str(e.value).startswith(f"{field} = ")


def test_forcing_amplitude_forms():
    p = LayerParams()
    assert BaseOscillation(f=2.0, ratio=0.1).velocity_amplitude(p) == pytest.approx(0.1 * p.u_top)
    assert BaseOscillation(f=2.0, displacement=1e-3).velocity_amplitude(p) == pytest.approx(2 * math.pi * 2e-3)
    with pytest.raises(InputError, match="amplitude"):
        BaseOscillation(f=1.0, ratio=0.1, velocity=0.1)
    with pytest.raises(InputError, match="f = "):
        BaseOscillation(f=-1.0, ratio=0.1)
