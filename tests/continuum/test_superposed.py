"""Superposed sinusoids (the DEM's own forcing): linear-limit contract, the two solvers against
each other at finite amplitude, commensurability, the common period."""
from __future__ import annotations

import math

import numpy as np
import pytest

from continuum import discretize as D
from continuum import linear
from continuum.bdf import integrate_periodic, integrate_superposed
from continuum.tools.errors import InputError
from continuum.params import BaseLaw, BaseOscillation, LayerParams
from continuum.periodic import make_grid, solve_periodic, solve_periodic_superposed
from continuum.response import solve_response
from continuum.superposed import solve_law

LAYER = LayerParams()


def test_linear_limit_each_component_equals_its_single_frequency_solve():
    """Contract: in the linear limit each component's delta_phi equals the single-frequency solve
    at the same amplitude to 1e-5 rad (same grid and time step; BDF4 time stepping)."""
    ns, tau0, a, M = (1, 2, 5), 0.3, 1e-3, 60
    grid, co = D.Grid(80, base=0.8), D.Coeffs.from_layer(LAYER)
    sup = integrate_superposed(grid, co, [a] * 3, ns, 2 * math.pi * tau0, [0.0, 0.7, -1.2],
                               steps_per_period=M)
    assert sup.converged and len(sup.components) == 3
    for k, n in enumerate(ns):
        one = integrate_periodic(grid, co, a, 2 * math.pi * n * tau0, [0.0, 0.7, -1.2][k],
                                 steps_per_period=M * max(ns) // n)
        assert abs(sup.components[k]["phase_lag_rad"] - one.phase_lag_rad) < 1e-5
        assert abs(sup.components[k]["amplitude_ratio"] / one.amplitude_ratio - 1) < 1e-5
        # and both are the closed form to the discretisation error
        assert abs(one.phase_lag_rad - linear.phase_lag(n * tau0)) < 2e-4


def test_linear_limit_harmonic_balance_superposes():
    ns, tau0 = (1, 3), 0.5
    sup = solve_periodic_superposed(23, 0.38, 0.6, tau0, ns, (1e-4, 1e-4), (0.0, 1.0), nt=48)
    for k, n in enumerate(ns):
        one = solve_periodic(23, 0.38, 0.6, n * tau0, 1e-4, nt=16, grid=make_grid(sup.n_cells))
        assert abs(sup.phase_lag_rad[k] - one.phase_lag_rad) < 1e-6


def test_time_stepping_and_harmonic_balance_agree_at_finite_amplitude():
    """Two independent methods over the common period: BDF4 (200 steps per fastest period) vs
    harmonic balance (spectral in time), same grid, two components at a = 0.3 each."""
    ns, tau0, amps, ph = (1, 3), 0.4, (0.3, 0.3), (0.0, 0.5)
    grid = D.Grid(60, base=0.8)
    hb = solve_periodic_superposed(23, 0.38, 0.6, tau0, ns, amps, ph, grid=make_grid(60))
    td = integrate_superposed(grid, D.Coeffs.from_layer(LAYER), amps, ns, 2 * math.pi * tau0, ph,
                              steps_per_period=200, tol_phase=1e-6, tol_amp=1e-6)
    for k in range(2):
        assert abs(td.components[k]["phase_lag_rad"] - hb.phase_lag_rad[k]) < 1e-5
        assert abs(td.components[k]["amplitude_ratio"] - hb.amplitude_ratio[k]) < 1e-5
    assert abs(td.delta_u_top_rel - hb.du_top_rel) < 1e-5
    # at this amplitude the components really interact: each one's lag moves off its solo value
    solo = solve_periodic(23, 0.38, 0.6, tau0, 0.3, nt=32, grid=make_grid(60))
    assert abs(hb.phase_lag_rad[0] - solo.phase_lag_rad) > 1e-3


def test_cross_talk_grows_like_the_other_amplitude_squared():
    """The slow component's delta_phi moves by ~ c a_other^2 when a second one is switched on
    (the other one's shear speeds up the mean flow: 0.013, 0.047, 0.144 rad at a_2 = 0.05, 0.1,
    0.2, saturating above ~0.1)."""
    tau0, ns = 0.5, (1, 3)
    solo = solve_periodic(23, 0.38, 0.6, tau0, 0.01, nt=16, grid=make_grid(80))
    shifts = []
    for a2 in (0.05, 0.1, 0.2):
        r = solve_periodic_superposed(23, 0.38, 0.6, tau0, ns, (0.01, a2), nt=64, grid=make_grid(80))
        shifts.append(r.phase_lag_rad[0] - solo.phase_lag_rad)
    assert all(s_ > 0 for s_ in shifts)
    assert 3.2 < shifts[1] / shifts[0] < 4.2, shifts            # ~ a2^2 at small a2
    assert shifts[2] / shifts[1] < shifts[1] / shifts[0]        # then saturating


def test_common_period_and_snapping():
    law = BaseLaw((BaseOscillation(1.431298, displacement=1e-4), BaseOscillation(3.339695, displacement=1e-4)))
    f0, ns = law.harmonics()
    assert ns == (3, 7) and abs(1 / f0 - 2.096) < 1e-5
    with pytest.raises(InputError) as e:
        BaseLaw((BaseOscillation(1.0, ratio=0.1), BaseOscillation(math.sqrt(2), ratio=0.1)))
    assert e.value.field == "forcing.components"
    law = BaseLaw((BaseOscillation(1.0, ratio=0.1), BaseOscillation(math.sqrt(2), ratio=0.1)), record=10.0)
    assert law.harmonics()[1] == (10, 14) and law.solved_frequencies()[1] == pytest.approx(1.4)
    with pytest.raises(InputError):
        BaseLaw((BaseOscillation(1.0, ratio=0.1), BaseOscillation(1.0, ratio=0.2)))
    with pytest.raises(InputError):
        BaseLaw(tuple(BaseOscillation(float(k + 1), ratio=0.1) for k in range(9)))


def test_solve_law_both_solvers_and_scaling_with_a_measured_u_top():
    law = BaseLaw((BaseOscillation(2.0, ratio=0.05), BaseOscillation(6.0, ratio=0.05, phase=1.0)))
    r1 = solve_law(LAYER, law, solver="response")
    r2 = solve_law(LAYER, law, solver="periodic")
    for c1, c2 in zip(r1["components"], r2["components"]):
        assert abs(c1["phase_lag_rad"] - c2["phase_lag_rad"]) < 5e-5
        assert c1["a"] == pytest.approx(0.05) and c1["tau"] == pytest.approx(LAYER.t_eta * c1["f"])
    # a measured u_top sets t_eta = 3 u_top / (2 tan(theta) g cos(theta)) and a = V/u_top
    u = 0.5 * LAYER.u_top
    r3 = solve_law(LAYER, law, solver="periodic", u_top=u)
    c = r3["components"][0]
    th = math.radians(LAYER.theta_deg)
    assert c["t_eta"] == pytest.approx(3 * u / (2 * math.tan(th) * 9.81 * math.cos(th)))
    assert c["t_eta"] == pytest.approx(0.5 * LAYER.t_eta) and c["u_top"] == u
    assert c["a"] == pytest.approx(0.05)        # ratio forcing: a fraction of the u_top in use


def test_single_sinusoid_law_equals_solve_response():
    law = BaseLaw((BaseOscillation(LAYER.freq(1.0), ratio=0.1),))
    r = solve_law(LAYER, law, solver="response")["components"][0]
    s = solve_response(LAYER, BaseOscillation(LAYER.freq(1.0), ratio=0.1))
    assert abs(r["phase_lag_rad"] - s.phase_lag_rad) < 2e-6


def test_superposed_numba_kernel_equals_numpy_twin():
    grid, co = D.Grid(24, base=0.8), D.Coeffs.from_layer(LAYER)
    kw = dict(steps_per_period=24, min_periods=3, max_periods=3, on_fail="warn")
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        a = integrate_superposed(grid, co, (0.2, 0.3), (1, 2), 2 * math.pi * 0.4, (0.0, 1.0),
                                 backend="numba", **kw)
        b = integrate_superposed(grid, co, (0.2, 0.3), (1, 2), 2 * math.pi * 0.4, (0.0, 1.0),
                                 backend="numpy", **kw)
    assert np.max(np.abs(a.final_state - b.final_state)) < 1e-11
    for ca, cb in zip(a.components, b.components):
        assert abs(ca["phase_lag_rad"] - cb["phase_lag_rad"]) < 1e-11
        assert abs(ca["harmonics"]["x3_over_x1"] - cb["harmonics"]["x3_over_x1"]) < 1e-9
