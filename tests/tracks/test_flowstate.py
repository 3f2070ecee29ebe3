"""Flow state of a drum run pooled over frames (harness.tracks.flowstate.dem_flow_state).

Hand-built frames: a square packing (d = 2 mm) filling the cross-section below a free-surface
line z = -tan(theta_k) y, with theta_k = 25 deg + (-3, +1, +2, 0, -1, +1) deg from frame to frame
(a thin slab's surface fluctuates like that) and u = 0.1 m/s downhill in the top layer. The
reference: the surface of the flow state is the MEAN line, theta = atan(mean tan theta_k)
(to the lattice quantisation of the top-grain fit, < 1 deg), and its sd
is the spread of the per-frame fits; a single frame would have given the last theta_k.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.tracks import flowstate as F

D = 0.002


def _frame(theta_deg):
    b = -math.tan(math.radians(theta_deg))
    ys, zs = np.meshgrid(np.arange(-0.04, 0.04, D) + D / 2, np.arange(-0.045, 0.03, D) + D / 2)
    y, z = ys.ravel(), zs.ravel()
    keep = z + D / 2 <= b * y
    y, z = y[keep], z[keep]
    pos = np.column_stack([np.zeros_like(y), y, z])
    depth = (b * y - z) / math.hypot(1, b)
    e = np.array([1.0, b]) / math.hypot(1, b) * (1 if b < 0 else -1)
    u = np.where(depth < 3 * D, 0.1 * (1 - depth / (3 * D)), 0.0)
    vel = np.column_stack([np.zeros_like(u), u * e[0], u * e[1]])
    return {"pos": pos, "vel": vel, "radius": np.full(y.size, D / 2)}


def test_flow_state_theta_is_the_mean_surface_of_all_frames():
    dth = np.array([-3.0, 1.0, 2.0, 0.0, -1.0, 1.0])
    thetas = 25.0 + dth
    frames = [_frame(t) for t in thetas]
    single = [math.degrees(F.fit_surface(f["pos"], f["radius"]).theta) for f in frames]
    # the top-grain fit itself follows each frame (lattice quantisation < 1 deg)
    assert np.allclose(single, thetas, atol=1.0)
    fs = F.dem_flow_state(frames)
    ref = math.degrees(math.atan(np.mean(np.tan(np.radians(single)))))
    assert math.degrees(fs.theta) == pytest.approx(ref, abs=1e-9)
    assert math.degrees(fs.theta) == pytest.approx(25.0 + dth.mean(), abs=1.0)
    assert math.degrees(fs.theta_sd) == pytest.approx(np.std(single), rel=1e-9)
    assert fs.n_frames == len(frames) and fs.to_dict()["theta_sd"] == fs.theta_sd
    assert fs.u_top_dem > 0
