"""Resolution of the defaults: cells and BDF4 steps per period chosen from (tau, a) so that the
default settings of every solver stay within 1e-4 rad of the refined answer (SOLVER.md).

Used by the time stepping (response), the harmonic balance (periodic), superposed forcing and the
sweep alike: one rule.
"""
from __future__ import annotations

import math

import numpy as np

DEFAULT_CELLS = 120
DEFAULT_STEPS = 50

# |delta_phi error| of the default 120-cell grid (grading 4/3, base refinement 0.8) against the
# same scheme on 1600 cells (harmonic balance, Nt 8-32: no time error), reference layer; rows a,
# columns tau. Made monotone in tau and a (running max) so that it is an envelope; reproduced by
# ``continuum.bench.grid_error_table`` (SOLVER.md "Default grid").
ERR_TAU = (0.2, 0.5, 1.0, 2.0, 3.0, 5.0, 11.2)
ERR_A = (0.0, 0.1, 0.5, 1.0)
_ERR120 = ((2.26e-5, 3.32e-5, 3.08e-5, 4.14e-5, 1.92e-4, 6.60e-4, 3.15e-3),
           (2.26e-5, 3.21e-5, 2.61e-5, 5.67e-5, 2.14e-4, 6.90e-4, 3.20e-3),
           (2.27e-5, 1.78e-5, 3.08e-5, 1.88e-4, 3.81e-4, 8.99e-4, 3.64e-3),
           (2.04e-5, 7.13e-6, 9.72e-5, 2.95e-4, 5.17e-4, 1.12e-3, 4.46e-3))
SPACE_TARGET_RAD = 5e-5      # spatial share of the 1e-4 rad budget of the defaults
TIME_TARGET_RAD = 3e-5       # time-step share (the periodic-state tolerance takes the rest)


def _err120(tau: float, a: float) -> float:
    """Envelope of the 120-cell phase error at (tau, a): log-linear in tau, linear in a, running
    max over both; extrapolated as tau^2 above tau = 11.2 and held above a = 1 (measured rows end
    there: the error beyond a = 1 is not covered)."""
    tab = np.maximum.accumulate(np.maximum.accumulate(np.asarray(_ERR120), axis=1), axis=0)
    lt = np.log(np.asarray(ERR_TAU))
    x = math.log(min(max(tau, ERR_TAU[0]), ERR_TAU[-1]))
    rows = [math.exp(np.interp(x, lt, np.log(r))) for r in tab]
    e = float(np.interp(min(max(a, 0.0), ERR_A[-1]), ERR_A, rows))
    if tau > ERR_TAU[-1]:
        e *= (tau / ERR_TAU[-1]) ** 2
    return e


def auto_cells(tau: float, a: float = 0.0, base: int = DEFAULT_CELLS) -> int:
    """Default number of cells for a phase error <= SPACE_TARGET_RAD (5e-5 rad) at (tau, a):
    ``base`` (120) where the measured 120-cell error envelope is below the target, else
    120 sqrt(err120/target) (order 2, conservative: measured 2.1-2.2), capped at 4000.
    120 cells up to tau ~ 2 at small amplitude; 210 at tau = 3 (a -> 0), 390 at tau = 3, a = 1."""
    tau = round(float(tau), 9)      # the same scaled point always gets the same grid (dedup)
    e = _err120(tau, float(a))
    n = base * math.sqrt(max(e, 0.0) / SPACE_TARGET_RAD)
    return int(min(4000, max(base, math.ceil(n))))


def auto_steps(tau: float, a: float = 0.0) -> int:
    """Default BDF4 steps per period for a time error <= TIME_TARGET_RAD (3e-5 rad):
    error ~ C(a) dphi (2 pi/M)^4 with C = 0.08 + 0.35 a (measured against harmonic balance:
    tau = 0.2-3, a = 0.1-1, M = 50-200), rounded up to a multiple of 10, at least 50.
    50 in the linear regime up to tau ~ 1, 60 up to tau = 3; 100 at tau = 3, a = 1."""
    from .linear import phase_lag
    dphi = float(phase_lag(max(float(tau), 1e-6))) + 0.5 * float(a)
    c = 0.08 + 0.35 * float(a)
    m = 2.0 * math.pi * (c * dphi / TIME_TARGET_RAD) ** 0.25
    return int(max(DEFAULT_STEPS, 10 * math.ceil(m / 10.0)))
