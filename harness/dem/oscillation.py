"""The oscillation law of the drum (or of the layer's base): one definition for the decks, the
runner, the results and the tests.

    x_D(t) = sum_k A_k cos(2 pi f_k (t - t0) + phi_k),    u_D(t) = dx_D/dt,

with t0 = n0 dt, n0 the first step of the record phase. The engine object sits at its written
position at n0, so the deck moves it by x_D(t) - x_D(t0) on the absolute step (the exact
per-step increment: not LIGGGHTS' ``wiggle``, which is sine-based and restarts its phase when a
fix is re-issued; harness/dem/DEM.md). ``components`` is a sequence of (A [m], f [Hz], phi [rad]).
"""
from __future__ import annotations

import math

import numpy as np

LAW = "x_D(t) = sum_k A_k cos(2 pi f_k (t - t0) + phi_k)"


def displacement(components, t, t0: float = 0.0) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    x = np.zeros_like(t)
    for A, f, p in components:
        x = x + A * np.cos(2.0 * math.pi * f * (t - t0) + p)
    return x


def velocity(components, t, t0: float = 0.0) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    u = np.zeros_like(t)
    for A, f, p in components:
        u = u - 2.0 * math.pi * f * A * np.sin(2.0 * math.pi * f * (t - t0) + p)
    return u


def engine_offset(components, dt: float, steps, n0: int) -> np.ndarray:
    """The engine object's x offset from its written position at step n, as the deck computes
    it: sum_k A_k (cos(w_k (n - n0) + phi_k) - cos(phi_k)), w_k = 2 pi f_k dt."""
    n = np.asarray(steps, dtype=float) - n0
    x = np.zeros_like(n)
    for A, f, p in components:
        x = x + A * (np.cos(2.0 * math.pi * f * dt * n + p) - math.cos(p))
    return x


def written_offset(components) -> float:
    """x_mesh - x_D for a mesh at its written position at t0: -x_D(t0) = -sum_k A_k cos(phi_k)."""
    return -sum(float(A) * math.cos(float(p)) for A, _, p in components)
