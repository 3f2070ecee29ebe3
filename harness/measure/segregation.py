"""Segregation of a binary mixture in the drum's cross-section (issue 28's measure).

Two standard indices per snapshot, on the grains' cross-section coordinates (y, z):

* :func:`lacey` — Lacey's mixing index over square bins of the occupied cross-section,
  M = (s0^2 - s^2) / (s0^2 - sr^2), with s^2 the particle-weighted variance of the small grains'
  number fraction over bins, s0^2 = p (1 - p) (fully segregated) and sr^2 = p (1 - p) / n (a
  random mixture with n grains per bin): M = 0 segregated, 1 randomly mixed. Bins with fewer
  than ``min_count`` grains are left out (the free surface's sparse bins would read as
  segregated). Number fractions, not volume fractions: what the camera and a count of tracks see.
* :func:`radial_separation` — the radial core: S = (<r>_large - <r>_small) / R, r the distance
  from the centre of mass of the whole bed in the cross-section (the centre of its solid-body
  circulation, not the drum's axis): 0 mixed, > 0 small grains in the core.

:func:`per_turn` averages an index over each turn of the drum (2 pi / Omega) and
:func:`plateau` says whether the last turns have stopped changing: the slope of a straight line
through the last ``n_last`` turn means, with its 95 % interval from the turn means' own scatter
about the line (turn means are ~independent: a turn is many times the correlation time of the
index), must contain 0 and be below ``tol`` per turn in magnitude.

Plain numpy; the engine-free tests build mixed and segregated states with known indices
(tests/measure/test_segregation.py).
"""
from __future__ import annotations

import math

import numpy as np

from continuum.tools.errors import InputError


def _yz(pos) -> np.ndarray:
    p = np.asarray(pos, float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise InputError("positions", p.shape, "an (N, 2) array of (y, z) or (N, 3) of (x, y, z)")
    return p[:, -2:]


def lacey(pos, small, bin_size: float, min_count: int = 4) -> float:
    """Lacey's index of one snapshot (module docstring); ``small``: bool per grain."""
    yz = _yz(pos)
    s = np.asarray(small, bool)
    if len(s) != len(yz):
        raise InputError("small", len(s), f"one flag per grain ({len(yz)})")
    if not bin_size > 0:
        raise InputError("bin_size", bin_size, "> 0 [m]")
    p = float(s.mean()) if len(s) else math.nan
    if not 0 < p < 1:
        return math.nan                         # one species: mixing undefined
    ij = np.floor((yz - yz.min(axis=0)) / bin_size).astype(np.int64)
    key = ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1]
    _, inv = np.unique(key, return_inverse=True)
    n = np.bincount(inv).astype(float)
    k = np.bincount(inv, weights=s.astype(float))
    keep = n >= min_count
    if keep.sum() < 2:
        return math.nan
    n, k = n[keep], k[keep]
    c = k / n
    p_in = float(k.sum() / n.sum())             # the fraction over the kept bins
    s2 = float(np.sum(n * (c - p_in) ** 2) / n.sum())
    s0 = p_in * (1 - p_in)
    sr = s0 / float(n.mean())
    return (s0 - s2) / (s0 - sr) if s0 > sr else math.nan


def radial_separation(pos, small, R: float) -> float:
    """(<r>_large - <r>_small) / R about the bed's centre of mass in the cross-section."""
    yz = _yz(pos)
    s = np.asarray(small, bool)
    if len(s) != len(yz):
        raise InputError("small", len(s), f"one flag per grain ({len(yz)})")
    if s.all() or not s.any():
        return math.nan
    r = np.hypot(*(yz - yz.mean(axis=0)).T)
    return float((r[~s].mean() - r[s].mean()) / R)


def per_turn(t, index, omega: float) -> tuple[np.ndarray, np.ndarray]:
    """(turn number, mean index) over each whole turn of the drum (2 pi / omega) of ``t``."""
    t = np.asarray(t, float)
    v = np.asarray(index, float)
    if not omega > 0:
        raise InputError("omega", omega, "> 0 [rad/s]")
    if len(t) != len(v) or len(t) < 2:
        raise InputError("index", len(v), f"one value per time ({len(t)}), at least 2")
    phase = (t - t[0]) * omega / (2 * math.pi)
    turn = np.floor(phase).astype(int)
    whole = turn < int(math.floor(phase[-1] + 1e-9))      # the last, partial turn left out
    ks = np.unique(turn[whole])
    means = np.array([np.nanmean(v[whole & (turn == k)]) for k in ks])
    return ks, means


def plateau(turn_means, n_last: int = 5, tol: float = 0.01) -> dict:
    """Has the index stopped changing? {"plateau", "slope_per_turn", "slope_ci", "n_turns",
    "level"} from a line through the last ``n_last`` turn means (module docstring)."""
    from scipy.stats import t as student
    y = np.asarray(turn_means, float)
    y = y[np.isfinite(y)][-n_last:]
    n = len(y)
    if n < 3:
        return {"plateau": False, "slope_per_turn": None, "slope_ci": None, "n_turns": n,
                "level": float(y.mean()) if n else None, "why": "fewer than 3 whole turns"}
    x = np.arange(n, dtype=float)
    b, a = np.polyfit(x, y, 1)
    resid = y - (a + b * x)
    se = math.sqrt(float(np.sum(resid ** 2)) / (n - 2) / float(np.sum((x - x.mean()) ** 2)))
    h = float(student.ppf(0.975, n - 2)) * se
    ok = bool(b - h <= 0 <= b + h and abs(b) < tol)
    return {"plateau": ok, "slope_per_turn": float(b), "slope_ci": [float(b - h), float(b + h)],
            "n_turns": n, "level": float(y.mean()), "tol_per_turn": tol}
