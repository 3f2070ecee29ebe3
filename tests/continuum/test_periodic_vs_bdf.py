"""Harmonic balance vs cont-td's BDF4 time stepping run to its periodic state (a second method).

The time stepper's error vs harmonic balance must shrink like its own order (BDF4: 16x per
doubling of steps per period), i.e. both converge to the same periodic orbit.
"""
from __future__ import annotations

import math

import pytest

from continuum import periodic as P
from continuum.params import LayerParams

TS = pytest.importorskip("continuum.bdf")
DZ = pytest.importorskip("continuum.discretize")


@pytest.mark.parametrize("a,tau", [(0.1, 0.3), (0.1, 2.0), (0.5, 0.3), (0.5, 2.0)])
def test_periodic_state_equals_time_stepping_limit(a, tau):
    layer = LayerParams(theta_deg=23.0, mu_s=0.38, mu_2=0.60)
    grid, co = DZ.Grid(80, base=DZ.DEFAULT_BASE_REFINE), DZ.Coeffs.from_layer(layer)   # = make_grid(80)
    hb = P.solve_periodic(23.0, 0.38, 0.60, tau, a, n_cells=80, nt="auto")
    errs = []
    for M in (100, 200):
        s = TS.integrate_periodic(grid, co, a, 2 * math.pi * tau, steps_per_period=M,
                                  tol_phase=1e-7, tol_mean=1e-7, max_periods=3000)
        assert s.converged
        errs.append(s.phase_lag_rad - hb.phase_lag_rad)
        dmean = s.delta_u_top_rel - hb.du_top_rel
    assert abs(errs[1]) < 1e-6
    assert abs(errs[0] / errs[1]) > 8.0            # BDF4 time error -> 0 toward the HB orbit
    assert abs(dmean) < 3e-7
    assert abs(s.harmonics["x3_over_x1"] - hb.harmonics[2]) < 3e-7
    assert abs(s.amplitude_ratio - hb.amplitude_ratio) < 1e-6
