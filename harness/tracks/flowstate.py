"""Flow state of the surface layer: u_top, theta and h (t_eta and tau: ``continuum.params``).

* ``u_top`` [m/s]: mean downhill speed of the camera-visible grains, from the same linked
  positions the phase fit uses (mean over all consecutive-frame pairs of dy/dt), converted
  px -> m with ``mm_per_px`` and from image-y to along-surface speed with the camera's
  ``downhill_scale`` (1/cos(theta) for a camera looking vertically down on a surface inclined
  at theta; 1 for a camera along the surface normal or for video unless given).
* ``theta`` [rad]: DEM: slope of a straight line fitted to the free surface (the top of the
  highest grain in bins along the chord, central part of the chord); video: an input.
* ``h`` [m]: DEM flowing-layer thickness: depth (normal to the surface, at the centre of the
  chord) where the mean downhill velocity profile crosses zero (drum: the flowing layer /
  solid-body-rotation interface); where it never reverses (inclined layer on a base), the
  depth where it falls to 5 % of its surface value.
* ``t_eta = 3 u_top / (2 mu g cos theta)``, ``tau = t_eta f``: ``continuum.params.t_eta_from_u_top``
  and ``tau_from_u_top``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, asdict

import numpy as np

from continuum.errors import InputError


def downhill_scale(meta: dict) -> float:
    cam = meta.get("camera", {}) or {}
    return float(cam.get("downhill_scale", 1.0))


def u_top_from_velocities(vs, meta: dict) -> float:
    """Mean downhill speed [m/s] of the tracked grains (all consecutive-frame pairs)."""
    uy = vs.Sy.sum() / vs.N.sum()
    return float(uy) * float(meta["mm_per_px"]) * 1e-3 * downhill_scale(meta)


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

    @property
    def y_mid(self) -> float:
        return 0.5 * (self.y_lo + self.y_hi)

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


def velocity_profile(pos, vel, surface: Surface, half_width=None, bin_width=None, d=None):
    """Mean downhill velocity against depth below the surface, grains near the chord centre.

    Returns (depth_centres, mean_u_downhill, counts)."""
    pos = np.asarray(pos, float)
    vel = np.asarray(vel, float)
    span = surface.y_hi - surface.y_lo
    hw = 0.25 * span if half_width is None else half_width
    e = np.asarray(surface.downhill)
    # position along the surface from the chord centre
    s_along = (pos[:, 1] - surface.y_mid) * e[1] + (pos[:, 2] - surface.height(surface.y_mid)) * e[2]
    sel = np.abs(s_along) <= hw
    depth = surface.depth(pos[sel])
    u = vel[sel] @ e
    dd = (d if d is not None else 2e-3)
    bw = 0.5 * dd if bin_width is None else bin_width
    nb = max(int(np.ceil(max(depth.max(), bw) / bw)), 1)
    edges = np.arange(nb + 1) * bw
    ok = depth >= 0
    idx = np.clip((depth[ok] / bw).astype(int), 0, nb - 1)
    cnt = np.bincount(idx, minlength=nb)
    su = np.bincount(idx, weights=u[ok], minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        mu_ = su / cnt
    return 0.5 * (edges[:-1] + edges[1:]), mu_, cnt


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
    u_top_dem: float             # m/s, mean downhill speed of grains within d of the surface
    d: float                     # m, mean grain diameter
    h_method: str
    surface: dict
    theta_sd: float = 0.0        # rad, spread of the per-frame surface inclination
    n_frames: int = 1            # frames pooled for the flow state

    def to_dict(self) -> dict:
        out = asdict(self)
        out["theta_deg"] = math.degrees(self.theta)
        return out


def dem_flow_state(frames, surface: Surface | None = None, h_scene=None) -> FlowState:
    """Flow state from a list of DEM dumps (dicts with pos, vel, radius), pooled in time.
    Inclined layer: pass its ``surface`` (:func:`layer_surface`); the whole layer then spans
    the profile (``half_width`` = the box)."""
    pos = np.concatenate([f["pos"] for f in frames])
    vel = np.concatenate([f["vel"] for f in frames])
    rad = np.concatenate([f["radius"] for f in frames])
    layer = surface is not None
    theta_sd = 0.0
    if layer:
        surf = surface
    else:
        # the free surface of one frame of a thin slab fluctuates by several degrees (sd 3 deg
        # over a 2.1 s demo record): the flow state's surface is the mean line of all frames
        fits = [fit_surface(f["pos"], f["radius"]) for f in frames]
        surf = _mean_surface(fits)
        theta_sd = float(np.std([s_.theta for s_ in fits]))
    d = 2 * float(np.mean(rad))
    z, u, c = velocity_profile(pos, vel, surf, d=d,
                               half_width=np.inf if layer else None)
    h, how = layer_thickness(z, u, c, min_count=max(3, len(frames) // 2))
    if layer and h_scene:
        h, how = float(h_scene), "inclined layer: the spec's depth (flows down to the base)"
    top = (z < d) & (c > 0)
    u_top = float(np.nansum(u[top] * c[top]) / max(c[top].sum(), 1))
    return FlowState(surf.theta, h, u_top, d, how, surf.to_dict(), theta_sd, len(frames))


def _mean_surface(fits: list) -> Surface:
    """The mean line z = <a> + <b> y of several surface fits (same chord part as the last)."""
    a = float(np.mean([s_.a for s_ in fits]))
    b = float(np.mean([s_.b for s_ in fits]))
    nrm = math.hypot(1.0, b)
    ey, ez = (1.0 / nrm, b / nrm) if b < 0 else (-1.0 / nrm, -b / nrm)
    last = fits[-1]
    return Surface(a, b, math.atan(abs(b)), last.y_lo, last.y_hi, (0.0, ey, ez),
                   (0.0, -b / nrm, 1.0 / nrm))


def dynamic_angle(results, stride: int = 5, blocks: int = 5, skip_s: float = 0.0):
    """The drum's dynamic angle: the free-surface line (:func:`fit_surface`) of every
    ``stride``-th record dump, averaged (mean slope) over the record; its standard error from
    ``blocks`` consecutive time blocks (the surface of a thin slab wanders slowly, so frames
    are not independent). Returns (theta, se, n_frames) in rad."""
    t = np.asarray(results.time, float)
    idx = np.arange(len(t))[t - t[0] >= skip_s][::max(int(stride), 1)]
    if idx.size < 2 * blocks:
        raise InputError("results.h5", str(getattr(results, "path", "")),
                         f">= {2 * blocks} record dumps to measure the dynamic angle",
                         f"{idx.size} dumps")
    slopes = []
    for k in idx:
        d = results.dump(int(k))
        slopes.append(fit_surface(d["pos"], d["radius"]).b)
    slopes = np.asarray(slopes)
    theta = math.atan(abs(float(np.mean(slopes))))
    blk = np.array([math.atan(abs(float(np.mean(s)))) for s in np.array_split(slopes, blocks)])
    se = float(np.std(blk, ddof=1) / math.sqrt(blocks))
    return theta, se, int(idx.size)
