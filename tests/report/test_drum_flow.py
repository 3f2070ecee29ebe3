"""Drum cross-section and depth profiles (harness.report.drum_flow, drum_profiles) on
hand-built fields.

* Solid-body rotation: grains filling the drum below a tilted surface line, v = Omega x r. The
  coarse-grained field must equal Omega x r (it is linear, and the kernel's mass-weighted mean of
  a linear field is the field at the weights' centroid), the fitted Omega the prescribed one,
  and the zero of the downhill velocity lie on the line through the axis parallel to the
  surface, a distance D = a cos(theta) below the surface line (no flowing layer).
* Depth profiles: random grain centres below the line (uniform, so the half-phi surface is the
  line itself), a prescribed Bagnold u_downhill(zeta) and an axial u_x(zeta, t) with a known
  amplitude ratio a(zeta) and lag delta(zeta) behind the drum's law: the fit per depth must
  return them, the Bagnold fit U and H.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.report import drum_flow as DF
from harness.report import drum_profiles as DP

R, D, THETA, A_LINE, L = 0.03, 0.002, math.radians(27.0), 0.006, 0.004
OMEGA = 1.5


class _Drum:
    """Results-like: dumps of fixed grain positions with prescribed velocities ``vel_fn(pos, t)``."""

    def __init__(self, pos, vel_fn, n_dumps, rate, forcing):
        self.pos = pos
        self.vel_fn = vel_fn
        self.time = np.arange(n_dumps) / rate
        self.scene = {"kind": "drum", "radius": R, "slab_length": L, "omega": OMEGA,
                      "forcing": forcing, "grains": {"density": 2500.0}}
        self.attrs = {"scene": "drum", "phase_reference": {"t0": 0.0}}
        self.drum_displacement = np.zeros(n_dumps)

    def dump(self, k):
        t = float(self.time[k])
        n = self.pos.shape[0]
        return {"id": np.arange(n) + 1, "type": np.ones(n, int), "radius": np.full(n, D / 2),
                "pos": self.pos, "vel": self.vel_fn(self.pos, t), "time": t, "step": k}


def _below_line(y, z):
    return (z + D / 2 <= A_LINE + math.tan(THETA) * y) & (np.hypot(y, z) <= R - D / 2)


def _lattice():
    g = np.arange(-R, R, D) + D / 2
    X, Y, Z = np.meshgrid(np.arange(2) * D + D / 2, g, g, indexing="ij")
    x, y, z = X.ravel(), Y.ravel(), Z.ravel()
    k = _below_line(y, z)
    return np.column_stack([x[k], y[k], z[k]])


def _sbr(pos, t):
    return np.column_stack([np.zeros(len(pos)), -OMEGA * pos[:, 2], OMEGA * pos[:, 1]])


def test_cross_section_of_solid_body_rotation():
    drum = _Drum(_lattice(), _sbr, 6, 100.0, [[1e-4, 5.0, 0.0]])
    cs = DF.cross_section(drum, stride=1)
    Y, Z = np.meshgrid(cs["y"], cs["z"], indexing="ij")
    inner = (cs["phi"] > 0.4) & (cs["zeta"] > 2 * D) & (np.hypot(Y, Z) < R - 2 * D)
    assert inner.sum() > 200
    err = np.hypot(cs["u"][1] - (-OMEGA * Z), cs["u"][2] - OMEGA * Y)[inner]
    assert np.max(err) / (OMEGA * R) < 0.01
    assert cs["omega_fit"] == pytest.approx(OMEGA, rel=0.005)
    assert cs["solid_body_rms_rel"] < 0.005
    # no flowing layer: u . e_downhill = Omega (D - zeta) vanishes on the axis' parallel line
    sf = cs["surface"]
    dist = sf["a"] / math.hypot(1, sf["b"])                # the fitted line's distance to the axis
    assert cs["h_centre"] == pytest.approx(dist, abs=D / 4)
    assert abs(dist - A_LINE * math.cos(THETA)) < D        # the staircase of a square lattice
    ok = np.isfinite(cs["boundary_h"])
    assert ok.sum() > 10 and np.allclose(cs["boundary_h"][ok], dist, atol=D / 4)
    # the departure from solid-body rotation is nowhere near the 10 % line of a flowing layer
    assert np.nanmax(cs["u_rel"][inner]) < 0.01 * OMEGA * R


U0, H0, F, A_DRUM, PHI_D = 0.2, 0.010, 5.0, 2e-4, 0.4


def _ratio(z):
    return 1.0 - 0.02 * z / D


def _lag(z):
    return 0.6 * (1.0 - z / (8 * D))


def _random_bed(n=40000, seed=1):
    rng = np.random.default_rng(seed)
    p = np.column_stack([rng.uniform(0, L, 3 * n), rng.uniform(-R, R, 3 * n), rng.uniform(-R, R, 3 * n)])
    # centres uniform up to the line itself (zeta_true >= 0), inside the drum
    k = (p[:, 2] <= A_LINE + math.tan(THETA) * p[:, 1]) & (np.hypot(p[:, 1], p[:, 2]) <= R - D / 2)
    return p[k][:n]


def _zeta_true(pos):
    b = math.tan(THETA)
    return (A_LINE + b * pos[:, 1] - pos[:, 2]) / math.hypot(1, b)


def _layer_flow(pos, t):
    z = _zeta_true(pos)
    u = U0 * (1 - np.clip(z / H0, 0, 1) ** 1.5)
    e = np.array([-math.cos(THETA), -math.sin(THETA)])          # downhill: -y (line rises with y)
    V = 2 * math.pi * F * A_DRUM
    ux = _ratio(z) * V * np.cos(2 * math.pi * F * t + PHI_D + 0.5 * math.pi - _lag(z))
    return np.column_stack([ux, u * e[0], u * e[1]])


def test_profiles_recover_prescribed_depth_profiles():
    drum = _Drum(_random_bed(), _layer_flow, 200, 100.0, [[A_DRUM, F, PHI_D]])
    pr = DP.profiles(drum, stations=[0.0], half_width=R / 8, n_boot=20, zeta_max=0.02)
    (st,) = pr["stations"]
    b, lin = st["bagnold_fit"], st["linear_fit"]
    assert b["U"] == pytest.approx(U0, rel=0.03)
    assert b["H"] == pytest.approx(H0, rel=0.05)
    assert b["rms_rel"] < lin["rms_rel"]
    rows = [r for r in st["rows"] if 2 * D <= r["zeta"] - st["zeta_0"] <= 7 * D]
    assert len(rows) >= 10
    for r in rows:
        z = r["zeta"] - st["zeta_0"]
        assert r["phase_lag_rad"] == pytest.approx(_lag(z), abs=0.01)
        assert r["amplitude_ratio"] == pytest.approx(_ratio(z), abs=0.01)
    assert "model" in st and "phase_fit" in st
