"""Flow state of the surface layer: one definition each of theta, h and u_top, used by the DEM
route (``dem_flow_state``, ``from_dem``), the camera/video route (``u_top_from_tracks``) and what
``harness.report.compare`` passes to the continuum (t_eta and tau: ``continuum.params``).

Frame of the drum cross-section (y, z), gravity -z: the **surface line** is the mean over frames
of the line z = a + b y fitted to the top of the highest grain in bins of 2 d along y over the
central 60 % of the occupied chord (:func:`fit_surface`, :func:`surface_of_fits`); the flow
state's frames are those of the dynamic angle, every 5th dump of the camera's record
(:func:`angle_index`). Coordinates
along it: ``s`` = distance along the downhill direction from the chord middle, ``zeta`` = depth
of a grain centre below the line along its normal (:func:`chord_coords`). The **chord window**
is |s| <= W, W = R/4 (R the drum radius; ``chord_window``; without R a quarter of the fitted
chord part).

* ``theta`` [rad]: atan|b| of the mean surface line, the drum's dynamic angle (one estimator,
  :func:`surface_of_fits`: ``dynamic_angle`` over the camera's record is the same number), with
  its standard error from 5 time blocks ``theta_se`` and the per-frame spread ``theta_sd``.
  Video: an input.
* ``h`` [m]: depth (zeta) where the time-pooled mean downhill velocity of the grains in the chord
  window crosses zero (drum: the flowing layer / solid-body-rotation interface; the zero of the
  downhill velocity itself, not of the velocity relative to solid-body rotation, which differs by
  Omega x the distance of the surface line from the axis, 3 mm/s on the demo); where it never
  reverses (inclined layer) the depth where it falls to 5 % of its surface value (a layer run:
  the spec's depth).
* ``u_top`` [m/s]: mean downhill speed of the **surface grains** -- the grains a camera looking
  down along g sees (z-buffer occlusion, ``harness.tracks.camera``, >= half the disk visible) --
  whose centres lie in the chord window, pooled over all (frame, grain) samples (each frame pair
  of each visible grain counts once; the per-frame (Eulerian) mean differs by < 0.1 % on the
  demo). The visible grains' centres lie at zeta ~ 1.2 d below the top-envelope line on the
  demo (``zeta_visible``): u_top is the velocity at that depth, not at the envelope.
  - DEM route: the dumped velocities of those grains (downhill component); ``from_dem`` over
    every camera frame, :func:`dem_flow_state` over the frames it is given.
  - camera/video route (:func:`u_top_from_tracks`): image-y displacement of linked grains in
    consecutive frames whose midpoint lies in the window's image rows (``camera.window_px``;
    none given, e.g. video: the whole image) x ``mm_per_px`` x ``downhill_scale`` (1/cos theta
    for a vertical camera, with the flow state's theta; 1 along the normal or for video unless
    given).
  On the demo drum the two agree to 0.2 % (finite difference and projection); the earlier DEM
  "surface layer" (centres within 1 d of the line, |s| <= 12 mm) gave 0.219 m/s against the
  camera's 0.186 m/s over its whole 57 mm view: 10 % from depth, 6 % from the window
  (``u_top_band`` keeps that value for reference). See FLOWSTATE.md.
* ``t_eta = 3 u_top / (2 mu g cos theta)``, ``tau = t_eta f``: ``continuum.params``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, asdict

import numpy as np

from continuum.tools.errors import InputError


def downhill_scale(meta: dict) -> float:
    cam = meta.get("camera", {}) or {}
    return float(cam.get("downhill_scale", 1.0))


def u_top_from_velocities(vs, meta: dict) -> float:
    """Mean downhill speed [m/s] of ALL tracked grain pairs (no chord window): the video route
    when nothing says where the chord middle is; :func:`u_top_from_tracks` is the definition."""
    uy = vs.Sy.sum() / vs.N.sum()
    return float(uy) * float(meta["mm_per_px"]) * 1e-3 * downhill_scale(meta)


def window_px(meta: dict):
    """Image rows [lo, hi] (px, image y) of the chord window, or None (the whole image)."""
    w = (meta.get("camera", {}) or {}).get("window_px")
    return None if w is None else (float(min(w)), float(max(w)))


def u_top_from_tracks(features, fps: float, meta: dict) -> float:
    """u_top [m/s] by the camera route (module docstring): linked grains in consecutive frames,
    the pair's midpoint inside the chord window's image rows, mean image-y speed x mm_per_px x
    downhill_scale. Every (pair, grain) counts once."""
    df = features
    p = df["particle"].to_numpy()
    keep = p >= 0
    fr, p = df["frame"].to_numpy()[keep], p[keep]
    y = df["y"].to_numpy()[keep]
    o = np.lexsort((fr, p))
    fr, p, y = fr[o], p[o], y[o]
    ok = (p[1:] == p[:-1]) & (fr[1:] - fr[:-1] == 1)
    dy, ym = (y[1:] - y[:-1])[ok], 0.5 * (y[1:] + y[:-1])[ok]
    w = window_px(meta)
    if w is not None:
        sel = (ym >= w[0]) & (ym <= w[1])
        dy = dy[sel]
    if dy.size == 0:
        raise InputError("tracks", "no linked grain pair in the chord window",
                         f"linked grains in consecutive frames inside image rows {w}")
    return float(np.mean(dy)) * float(fps) * float(meta["mm_per_px"]) * 1e-3 * downhill_scale(meta)


# --- DEM: surface and flowing layer --------------------------------------------------------
@dataclass
class Surface:
    """Free surface line z = a + b y in the drum cross-section (y, z), SI units."""
    a: float
    b: float
    theta: float                 # rad, atan|b|
    y_lo: float                  # chord part used for the fit
    y_hi: float
    downhill: tuple              # unit vector (0, ey, ez) along the surface, pointing down
    normal: tuple                # unit vector (0, ny, nz), pointing up out of the grains
    y_chord: float | None = None  # y of the chord middle when known (drum: the axis foot)

    @property
    def y_mid(self) -> float:
        """The chord middle: the foot of the perpendicular from the drum axis (y = z = 0) on
        the line when set (:func:`with_axis_foot`), else the middle of the fitted part."""
        return self.y_chord if self.y_chord is not None else 0.5 * (self.y_lo + self.y_hi)

    def height(self, y):
        return self.a + self.b * np.asarray(y, float)

    def depth(self, pos):
        """Distance below the surface line, along the normal (positive inside the grains)."""
        pos = np.asarray(pos, float)
        return ((self.a + self.b * pos[:, 1]) - pos[:, 2]) / math.hypot(1.0, self.b)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["theta_deg"] = math.degrees(self.theta)
        return d


def fit_surface(pos, radius, bin_width=None, central=0.6) -> Surface:
    """Fit the free surface from grain positions (drum: y-z cross-section, gravity -z).

    Top of the highest grain (z + r) in bins of ``bin_width`` (default 2 mean diameters)
    along y; the line is fitted over the central ``central`` fraction of the occupied chord,
    away from the drum wall where the surface curves.
    """
    pos = np.asarray(pos, float)
    r = np.asarray(radius, float)
    if pos.shape[0] < 10:
        raise InputError("dem.particles", pos.shape[0], ">= 10 grains to find a surface")
    d = 2 * float(np.mean(r))
    bw = 2 * d if bin_width is None else bin_width
    y = pos[:, 1]
    top = pos[:, 2] + r
    lo, hi = np.min(y), np.max(y)
    edges = np.arange(lo, hi + bw, bw)
    idx = np.clip(np.digitize(y, edges) - 1, 0, edges.size - 2)
    zs = np.full(edges.size - 1, -np.inf)
    np.maximum.at(zs, idx, top)
    yc = 0.5 * (edges[:-1] + edges[1:])
    occ = np.isfinite(zs)
    yc, zs = yc[occ], zs[occ]
    span = yc[-1] - yc[0]
    mid = 0.5 * (yc[-1] + yc[0])
    m = np.abs(yc - mid) <= 0.5 * central * span
    if m.sum() < 3:
        m = np.ones_like(yc, bool)
    b, a = np.polyfit(yc[m], zs[m], 1)
    nrm = math.hypot(1.0, b)
    # downhill: along the line, z decreasing
    ey, ez = (1.0 / nrm, b / nrm) if b < 0 else (-1.0 / nrm, -b / nrm)
    normal = (0.0, -b / nrm, 1.0 / nrm)
    return Surface(float(a), float(b), math.atan(abs(b)), float(yc[m][0]), float(yc[m][-1]),
                   (0.0, ey, ez), normal)


def with_axis_foot(surf: Surface) -> Surface:
    """The same line with its chord middle at the foot of the perpendicular from the drum axis
    (the decks' cylinder is about x through y = z = 0): the true middle of the chord the line
    cuts from the drum circle, whatever part of it the fit used (4 mm off on the demo)."""
    from dataclasses import replace
    return replace(surf, y_chord=float(-surf.a * surf.b / (1.0 + surf.b ** 2)))


def layer_surface(pos, radius, theta: float) -> Surface:
    """Inclined layer (base at z = 0, gravity (0, g sin th, -g cos th)): the surface is the
    plane z = a, a = mean over y bins of the top of the highest grain; downhill +y."""
    pos = np.asarray(pos, float)
    r = np.asarray(radius, float)
    d = 2 * float(np.mean(r))
    y = pos[:, 1]
    edges = np.arange(y.min(), y.max() + 2 * d, 2 * d)
    idx = np.clip(np.digitize(y, edges) - 1, 0, max(edges.size - 2, 0))
    zs = np.full(max(edges.size - 1, 1), -np.inf)
    np.maximum.at(zs, idx, pos[:, 2] + r)
    a = float(np.mean(zs[np.isfinite(zs)]))
    return Surface(a, 0.0, float(theta), float(y.min()), float(y.max()), (0.0, 1.0, 0.0),
                   (0.0, 0.0, 1.0))


WINDOW_R = 0.25      # chord window half-width [drum radii]


def chord_window(surface: Surface, radius=None) -> float:
    """Half-width W [m] of the chord window along the surface: R/4, or without a drum radius a
    quarter of the fitted chord part (the rule before the window had a name)."""
    if radius:
        return WINDOW_R * float(radius)
    return 0.25 * (surface.y_hi - surface.y_lo)


def chord_coords(pos, surface: Surface):
    """(s, zeta) of lab positions: s along the downhill direction from the chord middle,
    zeta the depth below the surface line along its normal (m)."""
    pos = np.asarray(pos, float)
    e = np.asarray(surface.downhill)
    s = (pos[:, 1] - surface.y_mid) * e[1] + (pos[:, 2] - surface.height(surface.y_mid)) * e[2]
    return s, surface.depth(pos)


def vertical_view(surface: Surface, half_width: float, period_x=None, x_mid=0.0,
                  mm_per_px: float = 0.1):
    """The standard vertical camera over the chord window (the DEM route's visibility): looking
    down along g, centred on the chord middle, the window plus 4 mm each side downhill, the
    slab's periodic length (or 20 mm) across."""
    from harness.tracks.camera import Camera, camera_axes
    px = mm_per_px * 1e-3
    h_m = 2 * half_width * math.cos(surface.theta) + 8e-3
    w_m = 0.999 * period_x if period_x else 20e-3
    cam = Camera(view="vertical", mm_per_px=mm_per_px, image_width=max(int(w_m / px), 8),
                 image_height=max(int(h_m / px), 8)).validate()
    centre = (x_mid, surface.y_mid, surface.height(surface.y_mid))
    frame = camera_axes(cam, surface.downhill, surface.normal, surface.theta, centre)
    return cam, frame


def surface_sample(pos, vel, radius, surface: Surface, half_width: float, visible=None,
                   period_x=None, x_mid=None, backend: str = "numba") -> tuple:
    """The surface grains of one dump in the chord window (module docstring): their downhill
    velocities and depths. ``visible``: indices a vertical camera sees (from_dem passes its
    own view); None: :func:`vertical_view`'s."""
    pos = np.asarray(pos, float)
    if visible is None:
        from harness.tracks.camera import observe
        xm = float(np.mean(pos[:, 0])) if x_mid is None else x_mid
        cam, frame = vertical_view(surface, half_width, period_x, xm)
        visible = observe(pos, radius, frame, cam, period_x=period_x, backend=backend).index
    visible = np.asarray(visible, int)
    s, zeta = chord_coords(pos[visible], surface)
    m = np.abs(s) <= half_width
    u = np.asarray(vel, float)[visible[m]] @ np.asarray(surface.downhill)
    return u, zeta[m]


def velocity_profile(pos, vel, surface: Surface, half_width=None, bin_width=None, d=None):
    """Mean downhill velocity against depth below the surface, grains with |s| <= half_width
    (default :func:`chord_window` without a radius), in depth bins of d/2. Returns (mean depth of
    the grains in each bin, mean_u, counts)."""
    pos = np.asarray(pos, float)
    vel = np.asarray(vel, float)
    hw = chord_window(surface) if half_width is None else half_width
    e = np.asarray(surface.downhill)
    s_along, depth = chord_coords(pos, surface)
    sel = np.abs(s_along) <= hw
    depth = depth[sel]
    u = vel[sel] @ e
    dd = (d if d is not None else 2e-3)
    bw = 0.5 * dd if bin_width is None else bin_width
    nb = max(int(np.ceil(max(depth.max(), bw) / bw)), 1)
    edges = np.arange(nb + 1) * bw
    ok = depth >= 0
    idx = np.clip((depth[ok] / bw).astype(int), 0, nb - 1)
    cnt = np.bincount(idx, minlength=nb)
    su = np.bincount(idx, weights=u[ok], minlength=nb)
    sz = np.bincount(idx, weights=depth[ok], minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        mu_ = su / cnt
        # the grains' mean depth in each bin (not the bin centre: no d/4 quantisation of h)
        zc = np.where(cnt > 0, sz / np.maximum(cnt, 1), 0.5 * (edges[:-1] + edges[1:]))
    return zc, mu_, cnt


def layer_thickness(depth, u, counts, min_count=3) -> tuple[float, str]:
    """h from a velocity profile: first zero crossing below the surface; else the 5 % depth."""
    m = (counts >= min_count) & np.isfinite(u)
    z, v = depth[m], u[m]
    if z.size < 2:
        return float("nan"), "too few grains in the profile"
    v0 = v[0]
    for i in range(1, z.size):
        if np.sign(v[i]) != np.sign(v0) and v[i] != 0:
            zc = z[i - 1] + (z[i] - z[i - 1]) * v[i - 1] / (v[i - 1] - v[i])
            return float(zc), "zero crossing of the downhill velocity"
    below = np.where(np.abs(v) < 0.05 * abs(v0))[0]
    if below.size:
        return float(z[below[0]]), "downhill velocity falls to 5% of its surface value"
    return float(z[-1] + 0.5 * (z[1] - z[0])), "flows over the whole depth: total depth"


@dataclass
class FlowState:
    theta: float                 # rad
    h: float                     # m
    u_top_dem: float             # m/s, the module's u_top (drum: surface grains in the window)
    d: float                     # m, mean grain diameter
    h_method: str
    surface: dict
    theta_sd: float = 0.0        # rad, spread of the per-frame surface inclination
    n_frames: int = 1            # frames pooled for h and u_top (the velocity profile)
    window_half_m: float = float("nan")   # chord window half-width W along the surface
    zeta_visible: float = float("nan")    # mean centre depth of the surface grains [m]
    n_surface: int = 0                    # (frame, grain) samples in u_top_dem
    u_top_band: float = float("nan")      # old rule: centres 0 <= zeta < d, |s| <= W
    u_top_rule: str = ""
    theta_se: float = float("nan")        # rad, block standard error of theta (drum)
    n_angle_frames: int = 0               # per-frame surface fits behind theta (drum)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["theta_deg"] = math.degrees(self.theta)
        out["theta_se_deg"] = math.degrees(self.theta_se)
        return out


ANGLE_STRIDE = 5     # the dynamic angle fits every 5th record dump ...
ANGLE_BLOCKS = 5     # ... and takes its error from 5 consecutive time blocks


def angle_index(time, stride: int = ANGLE_STRIDE, skip_s: float = 0.0, last=None):
    """Record dumps of the dynamic angle: every ``stride``-th dump from the first at least
    ``skip_s`` after the first dump, up to dump ``last`` (inclusive; None: the end)."""
    t = np.asarray(time, float)
    idx = np.arange(t.size)[t - t[0] >= skip_s][::max(int(stride), 1)]
    return idx if last is None else idx[idx <= int(last)]


def record_fits(results, idx) -> list:
    """The free-surface line (:func:`fit_surface`) of each record dump ``idx`` (positions and
    radii only, through ``results.dumps`` when it has it: 1200 dumps of 4500 grains in 0.6 s
    instead of 2.4 s)."""
    from harness.dem.store import iter_dumps
    return [fit_surface(d["pos"], d["radius"]) for d in iter_dumps(results, idx, ("pos", "radius"))]


def surface_of_fits(fits: list, axis: bool = False, blocks: int = ANGLE_BLOCKS):
    """The one estimator of the drum's surface line and dynamic angle from per-frame fits:
    the mean line (mean a, mean b; theta = atan|<b>|), the per-frame sd of theta and the
    standard error of theta from ``blocks`` consecutive time blocks of the fits (the surface
    of a thin slab wanders slowly, so frames are not independent; NaN with fewer than
    2 ``blocks`` fits). ``axis``: the chord middle is the drum axis' foot
    (:func:`with_axis_foot`). Returns (Surface, theta_sd, theta_se)."""
    surf = _mean_surface(fits)
    sd = float(np.std([s_.theta for s_ in fits]))
    se = float("nan")
    if len(fits) >= 2 * blocks:
        slopes = np.array([s_.b for s_ in fits])
        blk = np.array([math.atan(abs(float(np.mean(b_))))
                        for b_ in np.array_split(slopes, blocks)])
        se = float(np.std(blk, ddof=1) / math.sqrt(blocks))
    return (with_axis_foot(surf) if axis else surf), sd, se


def mean_surface(frames, axis: bool = False) -> tuple[Surface, float]:
    """The mean surface line of ``frames`` (dicts with pos, radius) and the per-frame sd of
    theta (:func:`surface_of_fits`): the free surface of one frame of a thin slab fluctuates
    by ~1 deg."""
    surf, sd, _ = surface_of_fits([fit_surface(f["pos"], f["radius"]) for f in frames], axis)
    return surf, sd


U_TOP_RULE = ("mean downhill velocity of the grains a vertical camera sees (>= half visible) "
              "with centres in the chord window |s| <= W, all (frame, grain) samples")


def dem_flow_state(frames, surface: Surface | None = None, h_scene=None, radius=None,
                   period_x=None, surface_sum=None, fits=None) -> FlowState:
    """Flow state from a list of DEM dumps (dicts with pos, vel, radius), pooled in time
    (module docstring). Drum: ``radius`` (the drum's R) sets the chord window, ``period_x`` the
    slab's periodic length for the visibility; ``surface_sum`` = (sum u, sum zeta, n) of the
    surface grains accumulated by the caller over more frames (``from_dem``: every camera frame)
    replaces this function's own sample of ``frames``; ``fits`` = the per-frame surface lines
    of the record (``from_dem``: :func:`angle_index` and :func:`record_fits`, the frames of
    :func:`dynamic_angle`) give theta, its SE and the line h and u_top are measured from
    (:func:`surface_of_fits`; None: the fits of ``frames``). Inclined layer: pass its ``surface``
    (:func:`layer_surface`); the whole layer then spans the profile, h is ``h_scene`` and u_top
    the grains with centres within d of the surface."""
    pos = np.concatenate([f["pos"] for f in frames])
    vel = np.concatenate([f["vel"] for f in frames])
    rad = np.concatenate([f["radius"] for f in frames])
    layer = surface is not None
    theta_sd, theta_se = 0.0, float("nan")
    if layer:
        surf = surface
    else:
        if fits is None:
            fits = [fit_surface(f["pos"], f["radius"]) for f in frames]
        surf, theta_sd, theta_se = surface_of_fits(fits, axis=bool(radius))
    d = 2 * float(np.mean(rad))
    hw = np.inf if layer else chord_window(surf, radius)
    z, u, c = velocity_profile(pos, vel, surf, d=d, half_width=hw)
    h, how = layer_thickness(z, u, c, min_count=max(3, len(frames) // 2))
    if layer and h_scene:
        h, how = float(h_scene), "inclined layer: the spec's depth (flows down to the base)"
    top = (z < d) & (c > 0)
    band = float(np.nansum(u[top] * c[top]) / max(c[top].sum(), 1))
    if layer:
        return FlowState(surf.theta, h, band, d, how, surf.to_dict(), theta_sd, len(frames),
                         u_top_band=band, u_top_rule="inclined layer: centres within d of the surface")
    if surface_sum is None:
        su = sz = 0.0
        n = 0
        for f in frames:
            uu, zz = surface_sample(f["pos"], f["vel"], f["radius"], surf, hw, period_x=period_x)
            su, sz, n = su + float(uu.sum()), sz + float(zz.sum()), n + uu.size
    else:
        su, sz, n = surface_sum
    if n == 0:
        raise InputError("dem.particles", "no surface grain in the chord window",
                         f"visible grains with |s| <= {hw * 1e3:.3g} mm")
    return FlowState(surf.theta, h, su / n, d, how, surf.to_dict(), theta_sd, len(frames),
                     window_half_m=float(hw), zeta_visible=sz / n, n_surface=int(n),
                     u_top_band=band, u_top_rule=U_TOP_RULE, theta_se=theta_se,
                     n_angle_frames=len(fits))


def _mean_surface(fits: list) -> Surface:
    """The mean line z = <a> + <b> y of several surface fits (same chord part as the last)."""
    a = float(np.mean([s_.a for s_ in fits]))
    b = float(np.mean([s_.b for s_ in fits]))
    nrm = math.hypot(1.0, b)
    ey, ez = (1.0 / nrm, b / nrm) if b < 0 else (-1.0 / nrm, -b / nrm)
    last = fits[-1]
    return Surface(a, b, math.atan(abs(b)), last.y_lo, last.y_hi, (0.0, ey, ez),
                   (0.0, -b / nrm, 1.0 / nrm))


def dynamic_angle(results, stride: int = ANGLE_STRIDE, blocks: int = ANGLE_BLOCKS,
                  skip_s: float = 0.0):
    """The drum's dynamic angle: the free-surface line (:func:`fit_surface`) of every
    ``stride``-th record dump from ``skip_s`` on (:func:`angle_index`), the mean line's
    inclination and its block standard error (:func:`surface_of_fits`, the flow state's own
    estimator). Returns (theta, se, n_frames) in rad."""
    idx = angle_index(results.time, stride, skip_s)
    if idx.size < 2 * blocks:
        raise InputError("results.h5", str(getattr(results, "path", "")),
                         f">= {2 * blocks} record dumps to measure the dynamic angle",
                         f"{idx.size} dumps")
    surf, _, se = surface_of_fits(record_fits(results, idx), blocks=blocks)
    return surf.theta, se, int(idx.size)
