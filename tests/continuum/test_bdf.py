"""continuum.bdf / continuum.response: the nonlinear time-domain solver against independent
references: the closed-form linear response (continuum.linear), observed orders in space and time,
the Bagnold closed form, the numpy twin, and its own periodicity bookkeeping."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from continuum import discretize as D
from continuum import linear
from continuum import bdf as T
from continuum.params import BaseOscillation, LayerParams
from continuum.response import curve_work_precision, response_curve, solve_response

LAYER = LayerParams(d=2e-3, theta_deg=23.0, h=10e-3, mu_s=0.38, mu_2=0.60, i0=0.279)


def test_time_domain_equals_closed_form_over_tau_at_default_resolution():
    taus = np.geomspace(0.01, 3.0, 14)
    rs = response_curve(LAYER, LAYER.freq(taus), ratio=1e-3)
    err = np.array([r.phase_lag_rad - linear.phase_lag(t) for r, t in zip(rs, taus)])
    assert all(r.converged for r in rs)
    assert np.max(np.abs(err)) <= 5e-4, err
    amp = np.array([r.amplitude_ratio / linear.amplitude_ratio(t) - 1 for r, t in zip(rs, taus)])
    assert np.max(np.abs(amp)) <= 2e-3, amp
    # tau, t_eta, u_top consistent with LayerParams (physical units in/out)
    assert math.isclose(rs[3].tau, LAYER.t_eta * rs[3].f, rel_tol=1e-12)


def _phase(n, tau, M=200, a=1e-3, order=4, grading=4 / 3):
    g = D.Grid(n, grading=grading)
    co = D.Coeffs.from_layer(LAYER)
    s = T.integrate_periodic(g, co, a, 2 * math.pi * tau, steps_per_period=M, order=order,
                             tol_phase=1e-8, tol_amp=1e-8)
    assert s.converged
    return s.phase_lag_rad


@pytest.mark.parametrize("tau", [0.05, 2.0])
def test_observed_spatial_order_at_least_1p8(tau):
    ns = (40, 80, 160, 320)
    err = [abs(_phase(n, tau) - linear.phase_lag(tau)) for n in ns]
    orders = [math.log2(err[i] / err[i + 1]) for i in range(len(ns) - 1)]
    assert min(orders) >= 1.8, (err, orders)


def test_observed_time_order_bdf2_and_bdf4():
    ref = _phase(40, 1.0, M=800, order=4)
    e2 = [abs(_phase(40, 1.0, M=M, order=2) - ref) for M in (50, 100)]
    e4 = [abs(_phase(40, 1.0, M=M, order=4) - ref) for M in (50, 100)]
    assert 3.4 < e2[0] / e2[1] < 4.6                 # order 2
    assert e4[0] / e4[1] > 12.0                      # order 4 (16 asymptotically)
    # BDF2's lag is too large by ~ (2 pi/M)^2/3 relative (the measured-facts figure), measured ~half of it
    rel = (_phase(40, 1.0, M=50, order=2) - ref) / ref
    assert 0.3 < rel / ((2 * math.pi / 50) ** 2 / 3) < 1.5     # measured: 0.48


def test_numba_kernel_and_numpy_twin_agree_over_periods():
    g = D.Grid(30)
    co = D.Coeffs.from_layer(LAYER)
    kw = dict(steps_per_period=20, min_periods=3, max_periods=3, on_fail="warn", start="rest")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        a = T.integrate_periodic(g, co, 0.5, 2 * math.pi * 0.7, backend="numba", **kw)
        b = T.integrate_periodic(g, co, 0.5, 2 * math.pi * 0.7, backend="numpy", **kw)
    assert a.newton_iters == b.newton_iters and a.jacobian_updates == b.jacobian_updates
    assert np.max(np.abs(a.final_state - b.final_state)) < 1e-11
    assert abs(a.phase_lag_rad - b.phase_lag_rad) < 1e-10


def test_time_stepping_relaxes_to_bagnold():
    """From a wrong profile (0.8 (1 - s^2)) the u_y equation relaxes to the Bagnold state 1 - s^{3/2}."""
    errs = []
    for n in (40, 80):
        g = D.Grid(n)
        co = D.Coeffs.from_layer(LAYER)
        vy0 = 0.8 * (1 - g.s ** 2)
        s = T.integrate_periodic(g, co, 1e-6, 2 * math.pi * 0.005, steps_per_period=400,
                                 start="rest", vy_start=vy0, min_periods=3, tol_mean=1e-10)
        assert s.converged
        vy = np.append(s.final_state[:, 0], 0.0)
        assert np.max(np.abs(vy - D.bagnold_discrete(g))) < 1e-8        # the discrete steady state
        errs.append(np.max(np.abs(vy - (1 - g.s ** 1.5))))            # = Bagnold to discretisation error
    assert errs[0] < 2e-4 and math.log2(errs[0] / errs[1]) > 1.7


def test_periodic_state_detection_and_loud_non_convergence():
    g = D.Grid(40)
    co = D.Coeffs.from_layer(LAYER)
    # finite amplitude at tau = 2: the mean flow relaxes slowly, many periods are needed
    s = T.integrate_periodic(g, co, 0.3, 2 * math.pi * 2.0)
    tight = T.integrate_periodic(g, co, 0.3, 2 * math.pi * 2.0, tol_phase=1e-8, tol_amp=1e-8,
                                 tol_mean=1e-9)
    assert s.converged and s.periods > 10
    assert abs(s.phase_lag_rad - tight.phase_lag_rad) < 2e-5
    assert abs(s.delta_u_top_rel - tight.delta_u_top_rel) < 2e-5
    with pytest.raises(T.SolverError, match="max_periods"):
        T.integrate_periodic(g, co, 0.3, 2 * math.pi * 2.0, max_periods=4)
    with pytest.warns(RuntimeWarning, match="no periodic steady state"):
        w = T.integrate_periodic(g, co, 0.3, 2 * math.pi * 2.0, max_periods=4, on_fail="warn")
    assert not w.converged and w.periods == 4


def test_mean_flow_speeds_up_like_amplitude_squared():
    """du_top/u_top ~ c a^2 at small a (the facts: c ~ 4.3 at tau = 1); harmonics scale as they should."""
    r1 = solve_response(LAYER, BaseOscillation(LAYER.freq(1.0), ratio=0.02), cells=80)
    r2 = solve_response(LAYER, BaseOscillation(LAYER.freq(1.0), ratio=0.04), cells=80)
    c1, c2 = r1.delta_u_top_rel / 0.02 ** 2, r2.delta_u_top_rel / 0.04 ** 2
    assert abs(c2 / c1 - 1) < 0.02 and 3.5 < c1 < 5.0
    # odd harmonics of u_x ~ a^2 relative, u_y's second harmonic ~ a^2
    assert 3.6 < r2.harmonics["x3_over_x1"] / r1.harmonics["x3_over_x1"] < 4.4
    assert 3.6 < r2.harmonics["y2_over_utop"] / r1.harmonics["y2_over_utop"] < 4.4
    assert r2.phase_lag_rad > r1.phase_lag_rad > linear.phase_lag(1.0) - 1e-4


def test_regularisation_shift_scales_like_eps_squared():
    f = LAYER.freq(1.0)
    base = solve_response(LAYER, BaseOscillation(f, ratio=1e-3), cells=60).phase_lag_rad
    d = [solve_response(LAYER, BaseOscillation(f, ratio=1e-3), cells=60, eps_phys=e).phase_lag_rad - base
         for e in (0.1, 0.2)]
    assert 3.5 < d[1] / d[0] < 4.5
    assert abs(d[0]) < 1e-2


def test_work_precision_rows_for_the_bench():
    rows = curve_work_precision(cells=(40,), steps=(25,), methods=("bdf4",), backends=("numba", "numpy"),
                                taus=np.geomspace(0.05, 1.0, 3), repeats=1)
    assert [r["backend"] for r in rows] == ["numba", "numpy"]
    assert abs(rows[0]["max_err_rad"] - rows[1]["max_err_rad"]) < 1e-9     # same algorithm
    for r in rows:
        assert r["curve_ms"] > 0 and r["max_err_rad"] < 5e-3


def test_phase_lag_does_not_depend_on_the_forcing_phase():
    f = LAYER.freq(0.7)
    lags = [solve_response(LAYER, BaseOscillation(f, ratio=1e-3, phase=ph), cells=60).phase_lag_rad
            for ph in (0.0, 1.0, -2.5)]
    assert max(lags) - min(lags) < 1e-6
    r = solve_response(LAYER, BaseOscillation(f, ratio=1e-3), cells=60)
    # depth profile: 0 at the base, continuous (unwrapped) up to the surface value
    assert abs(r.lag_profile[-1]) < 1e-15 and r.lag_profile[0] == r.phase_lag_rad
    assert np.max(np.abs(np.diff(r.lag_profile))) < 0.2


def test_start_history_numba_twin_equals_numpy():
    g = D.Grid(45)
    co = D.Coeffs.from_layer(LAYER)
    vy = D.bagnold_discrete(g)
    for a in (1e-3, 0.4):
        h_np = T.linear_periodic_history(g, co, vy, a, 2 * math.pi * 0.8, 0.3, 1.25 / 50, 4, backend="numpy")
        h_nb = T.linear_periodic_history(g, co, vy, a, 2 * math.pi * 0.8, 0.3, 1.25 / 50, 4, backend="numba")
        assert np.max(np.abs(h_np - h_nb)) < 1e-12
    # the linear start is the BDF-discrete periodic solution: at small amplitude the first two
    # periods already agree to O(a^2); the tail test's slow mean-flow floor may ask for one more
    s = T.integrate_periodic(g, co, 1e-4, 2 * math.pi * 0.8, min_periods=2, max_periods=4,
                             tol_phase=1e-5, tol_amp=1e-5)
    assert s.converged and s.periods <= 3


def test_accelerated_mean_flow_agrees_with_plain_time_stepping():
    g = D.Grid(60)
    co = D.Coeffs.from_layer(LAYER)
    plain = T.integrate_periodic(g, co, 0.3, 2 * math.pi * 2.0)
    acc = T.integrate_periodic(g, co, 0.3, 2 * math.pi * 2.0, accelerate=True)
    assert acc.converged and acc.accelerations >= 1
    assert acc.periods < plain.periods / 2
    assert abs(acc.phase_lag_rad - plain.phase_lag_rad) < 5e-5
    assert abs(acc.delta_u_top_rel - plain.delta_u_top_rel) < 5e-5


@pytest.mark.parametrize("M", [50, 200, 400])
def test_periodic_state_test_does_not_stop_early_with_more_steps(M):
    """tau = 1, a = 0.1: the phase overshoots and creeps back with the slow mean flow, so the
    per-period change dips through zero; without the slow-mode floor the test stopped after 6
    periods at >= 200 steps per period, 4e-5 rad off (4x its own tolerance). With it every M stays
    within the 1e-5 tolerance of the tightly converged state."""
    g = D.Grid(80)
    co = D.Coeffs.from_layer(LAYER)
    tight = T.integrate_periodic(g, co, 0.1, 2 * math.pi, steps_per_period=M, tol_phase=1e-9,
                                 tol_amp=1e-9, tol_mean=1e-10, max_periods=3000)
    s = T.integrate_periodic(g, co, 0.1, 2 * math.pi, steps_per_period=M)
    assert s.converged and s.periods >= 15
    assert abs(s.phase_lag_rad - tight.phase_lag_rad) < 1e-5
    assert s.slow_rate == pytest.approx(0.164, abs=0.005)      # the linearised mean-flow rate
    if M >= 200:
        early = T.integrate_periodic(g, co, 0.1, 2 * math.pi, steps_per_period=M, slow_floor=False)
        assert early.periods < 10 and abs(early.phase_lag_rad - tight.phase_lag_rad) > 2e-5
