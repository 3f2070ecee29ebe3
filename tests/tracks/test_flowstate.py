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


# --- a hand-built drum flow: u_top, h and theta by the DEM and the camera routes --------------
R_DRUM, THETA, U0, H, L_SLAB = 0.03, 27.0, 0.2, 0.008, 4 * D


def _shape(s):
    """Along-chord factor of the prescribed flow: fastest at the chord middle."""
    return 1.0 - 0.2 * (s / (0.5 * R_DRUM)) ** 2


class _DrumFlow:
    """A results-like drum cross-section: square rows of d = 2 mm grains parallel to the surface
    line z = A0 + tan(THETA) y (downhill = -y), row k's centres at depth zeta_k = d/2 + k d below
    it, s from the chord middle (the drum axis' foot on the line), inside the drum circle; 4 grains across the 8 mm periodic slab. Prescribed velocity
    u(zeta, s) = U0 (1 - zeta/H) _shape(s) downhill (zero at zeta = H, reversed below like the
    drum's solid-body return flow), constant per grain: positions advance exactly."""

    A0 = 0.002

    def __init__(self, n_dumps=25):
        th = math.radians(THETA)
        self.e = np.array([-math.cos(th), -math.sin(th)])        # (y, z) downhill
        self.n = np.array([-math.sin(th), math.cos(th)])         # (y, z) up-normal
        b = math.tan(th)
        yc = -self.A0 * b / (1 + b * b)              # the chord middle: the axis' foot on the line
        mid = np.array([yc, self.A0 + b * yc])
        rows = []
        for k in range(12):
            for j in range(-20, 21):
                for i in range(4):
                    zeta, s = D / 2 + k * D, j * D
                    yz = mid + s * self.e - zeta * self.n
                    if np.hypot(*yz) <= R_DRUM - D / 2:
                        rows.append((i * D + D / 2, yz[0], yz[1], zeta, s))
        a = np.array(rows)
        self.x0, self.yz0, self.zeta, self.s0 = a[:, 0], a[:, 1:3], a[:, 3], a[:, 4]
        self.u = U0 * (1 - self.zeta / H) * _shape(self.s0)
        self.id = np.arange(self.zeta.size) + 1
        self.time = np.arange(n_dumps) / 500.0
        self.drum_displacement = 1e-4 * np.cos(2 * np.pi * 5.0 * self.time)
        self.scene = {"kind": "drum", "radius": R_DRUM, "slab_length": L_SLAB, "x_lo": 0.0,
                      "forcing": [[1e-4, 5.0, 0.0]]}
        self.attrs = {"scene": "drum", "phase_reference": {"t0": 0.0}}

    def dump(self, k):
        t = self.time[k]
        yz = self.yz0 + (self.u * t)[:, None] * self.e[None, :]
        vel = np.column_stack([np.zeros_like(self.u), self.u[:, None] * self.e[None, :]])
        pos = np.column_stack([self.x0, yz])
        return {"id": self.id, "type": np.ones_like(self.id), "radius": np.full(self.id.size, D / 2),
                "pos": pos, "vel": vel, "time": float(t), "step": k}

    def truth_u_top(self, ks):
        """The prescribed field on the top row (the grains a camera sees) in |s| <= R/4."""
        top = self.zeta < D
        us = []
        for k in ks:
            s = self.s0 + self.u * self.time[k]
            m = top & (np.abs(s) <= 0.25 * R_DRUM)
            us.append(self.u[m])
        return float(np.mean(np.concatenate(us)))


def test_hand_built_drum_flow_u_top_h_theta_by_both_routes():
    """Reference: the prescribed flow. theta to 0.3 deg (the top-grain fit's bin quantisation),
    h to 0.1 mm below the fitted line's offset delta (< d/4, read from the visible grains'
    depth), u_top = the prescribed velocity of the top row in the window to 1 %; the camera
    route (tracks, finite differences, image rows of the window) and the DEM route (dumped
    velocities, its own vertical view) agree to 1 % (window membership by a dump's positions
    against a frame pair's midpoint, and cos theta of the fit); without the window the camera would
    read a chord-averaged speed lower by > 5 %."""
    from harness.tracks import from_dem
    from harness.tracks.camera import Camera
    flow = _DrumFlow()
    cam = Camera(fps=500.0, duration=0.04, mm_per_px=0.1, image_width=79, image_height=512)
    tr = from_dem.dem_to_tracks(flow, cam, progress=False)
    fm = tr.meta["flow"]
    assert fm["theta_deg"] == pytest.approx(THETA, abs=0.3)
    assert fm["window_half_m"] == pytest.approx(R_DRUM / 4)
    # the top-envelope line lies delta above the prescribed one (top of the highest grain per
    # 2 d bin, and a centre d/2 below along the normal is d/(2 cos theta) below vertically)
    delta = fm["zeta_visible"] - D / 2
    assert 0 <= delta < D / 4
    assert fm["h"] - delta == pytest.approx(H, abs=1e-4)
    frames = range(5, 25)                         # the camera's 20 frames: the last 0.04 s
    truth = flow.truth_u_top(frames)
    u_cam = F.u_top_from_tracks(tr.features, tr.fps, tr.meta)
    assert u_cam == pytest.approx(truth, rel=0.01)
    assert fm["u_top_dem"] == pytest.approx(u_cam, rel=0.01)
    # the DEM route on its own (its own vertical view of the dumps, no camera tracks)
    fs = F.dem_flow_state([flow.dump(k) for k in frames], radius=R_DRUM, period_x=L_SLAB)
    assert fs.u_top_dem == pytest.approx(u_cam, rel=0.01)
    assert fs.h - delta == pytest.approx(H, abs=1e-4)       # its own 20 frames, from_dem 10
    # the whole image (no window) sees slower grains away from the chord middle
    from harness.measure.phase import velocities
    u_all = F.u_top_from_velocities(velocities(tr.features, tr.fps, tr.t0), tr.meta)
    assert u_all < 0.95 * truth


class _TiltedDrumFlow(_DrumFlow):
    """The hand-built drum flow with its whole cross-section turned about the drum axis by a
    different small angle alpha_k in every dump (a wandering free surface: the mean line
    depends on which dumps are averaged; inclination 27 deg + alpha_k). The grains stay where
    they are at t = 0 (over 0.12 s the prescribed shear would deform the surface)."""

    def __init__(self, n_dumps=60):
        super().__init__(n_dumps)
        self.tilt = np.radians(np.random.default_rng(7).uniform(-2.0, 2.0, n_dumps))

    def dump(self, k):
        out = super().dump(0)
        out["time"], out["step"] = float(self.time[k]), k
        c, s = math.cos(self.tilt[k]), math.sin(self.tilt[k])
        rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        out["pos"], out["vel"] = out["pos"] @ rot.T, out["vel"] @ rot.T
        return out


def test_drum_flow_state_theta_is_the_dynamic_angle():
    """Reference: dynamic_angle on the same results (every 5th dump, block SE), computed on
    its own: the flow state's theta and theta_se equal it to 1e-12; h and u_top are measured
    from that same mean line (the surface dict); a 10-frame mean line would differ."""
    from harness.tracks import from_dem
    from harness.tracks.camera import Camera
    flow = _TiltedDrumFlow()
    cam = Camera(fps=500.0, duration=0.12, mm_per_px=0.1, image_width=79, image_height=512)
    tr = from_dem.dem_to_tracks(flow, cam, progress=False)
    fm = tr.meta["flow"]
    th, se, n = F.dynamic_angle(flow)
    assert n == 12 and fm["n_angle_frames"] == n
    assert fm["theta"] == pytest.approx(th, abs=1e-12)
    assert fm["theta_se"] == pytest.approx(se, abs=1e-12) and se > 0
    assert fm["theta_se_deg"] == pytest.approx(math.degrees(se), abs=1e-10)
    assert fm["surface"]["theta"] == fm["theta"]
    b = np.mean([F.fit_surface(flow.dump(k)["pos"], flow.dump(k)["radius"]).b
                 for k in range(0, 60, 5)])
    assert fm["surface"]["b"] == pytest.approx(b, abs=1e-12)
    # the camera was aimed at the same line's chord middle (the axis' foot)
    assert tr.meta["camera"]["window_half_m"] == pytest.approx(R_DRUM / 4)
    assert fm["surface"]["y_chord"] == pytest.approx(-fm["surface"]["a"] * b / (1 + b * b),
                                                     abs=1e-15)
    ten = F.mean_surface([flow.dump(k) for k in np.linspace(0, 59, 10).astype(int)])[0]
    assert abs(ten.theta - th) > 1e-4       # the test tells the two frame sets apart
    # and the line is the prescribed one: 27 deg + the mean tilt of those dumps (0.3 deg: the
    # top-grain fit's bin quantisation)
    assert fm["theta_deg"] == pytest.approx(THETA + np.degrees(flow.tilt[::5].mean()), abs=0.3)


def test_flow_state_without_enough_frames_has_no_angle_error():
    """Fewer than 2 x 5 fits: no block error (NaN, JSON null), theta still the mean line."""
    fs = F.dem_flow_state([_frame(25.0 + k) for k in range(4)])
    assert math.isnan(fs.theta_se) and fs.n_angle_frames == 4
