"""The virtual camera: occlusion by a z-buffer of projected disks, not a height cut.

References: hand-built configurations with an obvious answer (a grain under another is
hidden, one beside it is seen), the closed-form area of the lens where two disks overlap,
and the plain-numpy twin of the numba z-buffer. The DEM -> tracks path is exercised on a
hand-built (not simulated) tilted packing whose surface angle, flow and oscillation are known.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from continuum.tools.errors import InputError
from harness.tracks import camera as C

R = 1e-3          # grain radius [m]; 0.05 mm/px -> 20 px radius


def _flat_frame(cam, view="vertical"):
    # a horizontal surface: downhill +y, normal +z
    return C.camera_axes(cam, (0, 1, 0), (0, 0, 1), 0.0, (0.0, 0.0, 0.0))


def _cam(**kw):
    base = dict(mm_per_px=0.05, image_width=200, image_height=200)
    base.update(kw)
    return C.Camera(**base).validate()


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_grain_under_another_is_hidden_and_beside_is_seen(backend):
    cam = _cam()
    fr = _flat_frame(cam)
    pos = np.array([[0.0, 0.0, 0.0],          # 0: bottom grain
                    [0.0, 0.0, 2 * R],        # 1: directly on top of 0
                    [2.5 * R, 0.0, 0.0],      # 2: beside 0, same height, free
                    [-2.2 * R, 0.0, -2 * R]]) # 3: lower, beside: partly under nothing
    rad = np.full(4, R)
    v = C.observe(pos, rad, fr, cam, backend=backend)
    seen = dict(zip(v.index.tolist(), v.visible_fraction.tolist()))
    assert 0 not in seen                      # hidden by grain 1
    assert seen[1] == 1.0 and seen[2] == 1.0  # top and beside: fully visible
    assert 3 in seen and seen[3] > 0.9        # lower, but nothing above it: a height cut fails
    # grain 1's image is where it should be (trackpy convention: centre pixel at (W-1)/2)
    i1 = list(v.index).index(1)
    assert v.u[i1] == pytest.approx(99.5) and v.v[i1] == pytest.approx(99.5)
    assert v.r_px[i1] == pytest.approx(20.0)
    # the same scene along the surface normal sees the same grains
    cam_n = cam.with_(view="normal")
    frn = C.camera_axes(cam_n, (0, 1, 0), (0, 0, 1), 0.0, (0, 0, 0))
    vn = C.observe(pos, rad, frn, cam_n, backend=backend)
    assert sorted(vn.index.tolist()) == [1, 2, 3]


def test_half_covered_grain_matches_lens_area():
    """Grain 0 under grain 1, centres 1 R apart sideways: the visible share of grain 0 is
    1 - lens/(pi R^2), lens = 2 R^2 acos(1/2) - (R/2) sqrt(3) R."""
    cam = _cam(oversample=2)
    fr = _flat_frame(cam)
    pos = np.array([[0.0, 0.0, 0.0], [R, 0.0, 1.8 * R]])
    v = C.observe(pos, np.full(2, R), fr, cam)
    lens = 2 * R**2 * math.acos(0.5) - 0.5 * R * math.sqrt(3) * R
    expect = 1 - lens / (math.pi * R**2)             # 0.609
    frac = dict(zip(v.index.tolist(), v.visible_fraction.tolist()))
    assert frac[0] == pytest.approx(expect, abs=0.01)
    # above the threshold it is visible; raising the threshold hides it
    assert 0 not in C.observe(pos, np.full(2, R), fr, cam.with_(min_visible=0.7)).index


def test_numba_zbuffer_equals_numpy_twin():
    rng = np.random.default_rng(4)
    n = 300
    u, v = rng.uniform(-10, 130, n), rng.uniform(-10, 90, n)
    dep, r = rng.uniform(0, 50, n), rng.uniform(1, 9, n)
    a = C.zbuffer(u, v, dep, r, 120, 80, backend="numba")
    b = C.zbuffer(u, v, dep, r, 120, 80, backend="numpy")
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    # every covered cell belongs to a grain whose disk contains it; empty cells to none
    owner = a[0]
    assert (owner >= 0).sum() == a[2].sum()


def test_periodic_image_occludes_across_the_boundary():
    L = 6 * R
    cam = _cam(image_width=100, image_height=100)      # 5 mm < L
    fr = C.camera_axes(cam, (0, 1, 0), (0, 0, 1), 0.0, (0.5 * L, 0.0, 0.0))
    # grain 0 at x = 0.6 R (just inside the low x edge), grain 1 on top of it stored at x + L
    pos = np.array([[0.6 * R, 0.0, 0.0], [0.6 * R + L, 0.0, 2 * R], [0.5 * L, 0, 0]])
    v = C.observe(pos, np.full(3, R), fr, cam, period_x=L)
    assert 0 not in v.index.tolist() and 2 in v.index.tolist()
    v2 = C.observe(pos, np.full(3, R), fr, cam, period_x=None)
    assert 0 in v2.index.tolist()                        # without the image it would show


def test_bad_camera_input_names_the_field():
    with pytest.raises(InputError, match="camera.view"):
        C.Camera(view="oblique").validate()
    with pytest.raises(InputError, match="camera.mm_per_px"):
        C.Camera(mm_per_px=0).validate()


# --- DEM -> tracks on a hand-built packing ---------------------------------------------------
class _Packing:
    """A results-like object: a tilted square packing (theta) of radius-R grains in a periodic
    slab (x), the top 3 layers flowing downhill at u(depth), all grains oscillating along x
    with A_g cos(w t + phi_P); the drum with A cos(w t + phi_D). Dumps at 250 Hz."""

    def __init__(self, theta_deg=25.0, f=4.0, A=0.3e-3, phi_D=0.6, A_g=0.2e-3, phi_P=0.1,
                 n_dumps=130, t_ref=0.01):
        self.theta = math.radians(theta_deg)
        self.L = 8 * R
        self.f, self.A, self.phi_D, self.A_g, self.phi_P = f, A, phi_D, A_g, phi_P
        self.time = t_ref + np.arange(n_dumps) / 250.0
        self.t_ref = t_ref
        tl = self.time - t_ref
        self.drum_displacement = A * np.cos(2 * np.pi * f * tl + phi_D)
        self.scene = {"slab_length": self.L, "x_lo": 0.0,
                      "forcing": [[A, f, phi_D]]}
        self.attrs = {"scene": "drum", "spec_digest": "hand-built",
                      "phase_reference": {"t_ref": t_ref}}
        sp = 2.02 * R
        xs = np.arange(4) * sp + R
        ss = np.arange(-30, 30) * sp
        ns = np.arange(6) * sp + R                      # depth of centres below the surface
        X, S, N = np.meshgrid(xs, ss, ns, indexing="ij")
        self.x0, self.s0, self.n0 = X.ravel(), S.ravel(), N.ravel()
        self.id = np.arange(self.x0.size) + 1
        self.u = np.where(self.n0 < 3 * sp, 0.02 * (1 - self.n0 / (3 * sp)), 0.0)

    def dump(self, k):
        t = self.time[k] - self.t_ref
        c, s = math.cos(self.theta), math.sin(self.theta)
        e_down = np.array([c, -s])                      # (y, z) downhill: +y, z falling
        e_norm = np.array([s, c])                       # upward normal
        sdist = self.s0 + self.u * t
        yz = sdist[:, None] * e_down[None, :] - self.n0[:, None] * e_norm[None, :]
        x = self.x0 + self.A_g * np.cos(2 * np.pi * self.f * t + self.phi_P)
        x = np.mod(x, self.L)
        pos = np.column_stack([x, yz])
        ux = -self.A_g * 2 * np.pi * self.f * np.sin(2 * np.pi * self.f * t + self.phi_P)
        vel = np.column_stack([np.full(x.size, ux), self.u[:, None] * e_down[None, :]])
        return {"id": self.id, "type": np.ones_like(self.id), "radius": np.full(x.size, R),
                "pos": pos, "vel": vel, "time": self.time[k], "step": k}


def test_dem_tracks_from_hand_built_packing(tmp_path):
    from harness.tracks import from_dem as dem_tracks
    from harness.measure import phase
    from harness.tracks import format as T
    pk = _Packing()
    cam = C.Camera(view="normal", fps=250.0, duration=0.5, mm_per_px=0.05, image_width=150,
                   image_height=300)
    tr = dem_tracks.dem_to_tracks(pk, cam, progress=False)
    tr = T.read_tracks(T.write_tracks(tmp_path / "t.h5", tr))
    f = tr.features
    assert list(f.columns[:10]) == list(T.COLUMNS)
    assert len(tr.drum) == 125 and f["frame"].max() == 124
    assert tr.meta["source"]["kind"] == "dem" and tr.fps == pytest.approx(250.0)
    assert tr.t0 == pytest.approx(pk.time[5] - pk.t_ref)     # the last 125 of 130 dumps
    assert tr.meta["flow"]["theta_deg"] == pytest.approx(25.0, abs=0.5)
    # only the top layer is seen along the normal (square packing: lower layers covered)
    assert f["depth_m"].max() < 1.5 * R
    assert f["signal"].min() >= 0.5 and np.allclose(f["size"], 20 / math.sqrt(2))
    # the drum track is the displacement in px
    np.testing.assert_allclose(tr.drum["x_drum"], pk.drum_displacement[5:] / 0.05e-3)
    # one analysis: the phases of the law are recovered on the law's clock
    (r,) = phase.analyse(tr, n_boot=50)
    assert r.f == pytest.approx(4.0, abs=1e-6)
    assert r.phi_drum == pytest.approx(0.6, abs=1e-6)
    assert r.phi_grains == pytest.approx(0.1, abs=1e-3)
    assert r.phase_lag_rad == pytest.approx(0.5, abs=1e-3)
    assert r.A_grains_px == pytest.approx(4.0, rel=1e-3)         # 0.2 mm / 0.05 mm
    assert r.u_top == pytest.approx(0.02 * (1 - R / (3 * 2.02 * R)), rel=1e-3)
    # a vertical camera sees the same surface grains, with the cos(theta) foreshortening
    camv = cam.with_(view="vertical")
    trv = dem_tracks.dem_to_tracks(pk, camv, progress=False)
    assert trv.meta["camera"]["downhill_scale"] == pytest.approx(1 / math.cos(math.radians(25)),
                                                                 rel=1e-2)
    (rv,) = phase.analyse(trv, n_boot=0)
    assert rv.u_top == pytest.approx(r.u_top, rel=0.05)
    assert rv.phase_lag_rad == pytest.approx(0.5, abs=1e-3)


def test_camera_rate_must_divide_dump_rate():
    from harness.tracks import from_dem as dem_tracks
    pk = _Packing()
    with pytest.raises(InputError, match="camera.fps"):
        dem_tracks.dem_to_tracks(pk, C.Camera(fps=300.0, mm_per_px=0.05, image_width=150),
                                 progress=False)
    with pytest.raises(InputError, match="camera.image_width"):
        dem_tracks.dem_to_tracks(pk, C.Camera(fps=250.0, mm_per_px=0.05, image_width=400),
                                 progress=False)


class _Layer:
    """A hand-built inclined layer (layer frame: base z = 0, downhill +y, gravity tilted by
    theta): a square packing in a periodic lx x ly box, the top 2 layers sliding downhill at
    u(depth), all grains oscillating along x. Dumps at 250 Hz."""

    def __init__(self, theta=0.45, n_dumps=60):
        self.theta = theta
        sp = 2.02 * R
        self.lx, self.ly = 8 * sp, 12 * sp
        self.time = np.arange(n_dumps) / 250.0
        self.drum_displacement = 0.3e-3 * np.cos(2 * np.pi * 5.0 * self.time + 0.2)
        self.scene = {"kind": "layer", "theta": theta, "h": 5 * sp, "lx": self.lx,
                      "ly": self.ly, "forcing": [[0.3e-3, 5.0, 0.2]]}
        self.attrs = {"scene": "layer", "phase_reference": {"t0": 0.0}}
        X, Y, Z = np.meshgrid(np.arange(8) * sp + R, np.arange(12) * sp + R,
                              np.arange(5) * sp + R, indexing="ij")
        self.x0, self.y0, self.z0 = X.ravel(), Y.ravel(), Z.ravel()
        self.id = np.arange(self.x0.size) + 1
        top = self.z0.max()
        self.u = np.where(self.z0 > top - 1.5 * sp, 0.03 * (1 - (top - self.z0) / (2 * sp)), 0)

    def dump(self, k):
        t = self.time[k]
        x = np.mod(self.x0 + 0.15e-3 * np.cos(2 * np.pi * 5.0 * t - 0.3), self.lx)
        y = np.mod(self.y0 + self.u * t, self.ly)
        vel = np.column_stack([np.zeros_like(x), self.u, np.zeros_like(x)])
        return {"id": self.id, "radius": np.full(x.size, R), "pos": np.column_stack([x, y, self.z0]),
                "vel": vel, "time": t, "step": k}


def test_layer_tracks_vertical_and_normal_views_agree():
    from harness.tracks import from_dem as dem_tracks
    from harness.measure import phase
    lay = _Layer()
    cam = C.Camera(view="normal", fps=250.0, duration=0.24, mm_per_px=0.05, image_width=140,
                   image_height=200)
    Lx, Ly_seen = dem_tracks.periods(lay)
    assert Ly_seen == pytest.approx(lay.ly * math.cos(lay.theta))
    res = {}
    for view in ("normal", "vertical"):
        tr = dem_tracks.dem_to_tracks(lay, cam.with_(view=view), progress=False)
        assert tr.meta["flow"]["theta"] == pytest.approx(lay.theta)
        assert tr.meta["flow"]["h"] == pytest.approx(lay.scene["h"])
        assert tr.features["depth_m"].max() < R * 1.01        # only the top layer is seen
        (r,) = phase.analyse(tr, n_boot=0)
        assert r.phase_lag_rad == pytest.approx(0.5, abs=1e-3)
        res[view] = r.u_top
    assert res["normal"] == pytest.approx(0.03, rel=1e-3)       # top layer speed
    assert res["vertical"] == pytest.approx(0.03, rel=1e-3)     # after 1/cos(theta)
    # a field of view longer than the periodic layer as seen along g is refused
    too_tall = int(lay.ly * math.cos(lay.theta) / 0.05e-3) + 5
    with pytest.raises(InputError, match="camera.image_height"):
        dem_tracks.dem_to_tracks(lay, cam.with_(view="vertical", image_height=too_tall),
                                 progress=False)
