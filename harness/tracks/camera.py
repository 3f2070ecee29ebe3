"""A virtual camera above the flowing surface: projection and occlusion of DEM grains.

Model
-----
Orthographic (telecentric) projection, the camera far above the surface compared with the
depth of the flowing layer. Two viewing directions (``view``):

* ``"vertical"`` (the paper: a camera above the drum, looking straight down, -z): image x =
  lab x (the drum axis), image y = the horizontal projection of the downhill direction, depth =
  -z. A downhill speed u appears as u cos(theta) in the image: ``downhill_scale`` = 1/cos(theta).
* ``"normal"``: looking along the inward surface normal: image y = the downhill direction in
  the surface plane, depth = distance below the surface; ``downhill_scale`` = 1.

Pixel scale ``mm_per_px``, image size ``image_width`` x ``image_height`` px (the field of view),
centred on ``center`` (lab metres; default: the middle of the slab and of the free-surface chord).
Pixel coordinates follow trackpy: pixel i is centred at i, the image spans [-1/2, W - 1/2).

For the inclined layer (gravity tilted, base at z = 0) "vertical" means along g.

Visibility (occlusion seen from the camera, not a height cut)
--------------------------------------------------------------
Every grain is drawn as the disk of its radius into a z-buffer of pixel cells (cell size
``mm_per_px / oversample``); a cell belongs to the grain whose sphere surface is nearest the
camera there (front depth = centre depth - sqrt(r^2 - rho^2)). A grain's visible fraction is
the share of its disk's in-image cells it owns; it is *visible* when that share is at least
``min_visible`` (default 0.5) and its centre lies in the image. Periodic images along x
(slab length ``period_x``; layer: also y) are drawn too, so grains across the periodic
boundary occlude.
The z-buffer kernel is numba (``cache=True``) with a plain-numpy twin used by the tests.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, asdict, replace

import numpy as np

from continuum.tools.errors import InputError, check_range

VIEWS = ("vertical", "normal")


@dataclass(frozen=True)
class Camera:
    view: str = "vertical"
    fps: float = 500.0
    duration: float = 2.096                  # s, record length (Photron: 1048 frames)
    mm_per_px: float = 0.1
    image_width: int | None = 512            # px, along x (drum axis); None: see resolve()
    image_height: int | None = 512           # px, downhill; None: see resolve()
    center: tuple | None = None              # (x, y, z) lab m; None = slab and chord middle
    min_visible: float = 0.5                 # visible-fraction threshold
    oversample: int = 1                      # z-buffer cells per pixel (per axis)
    start: float | None = None               # s sim time of frame 0; None = last `duration`

    def resolve(self, period_x: float | None = None, period_y: float | None = None) -> "Camera":
        """Fill an image size left as None: 90 % of a periodic slab/layer along that axis
        (at most 512 px), else 512 px; then validate."""
        check_range("camera.mm_per_px", self.mm_per_px, 0, 100, unit="mm/px")

        def size(given, period):
            if given is not None:
                return given
            if period:
                return min(512, int(0.9 * period / (self.mm_per_px * 1e-3)))
            return 512
        return replace(self, image_width=size(self.image_width, period_x),
                       image_height=size(self.image_height, period_y)).validate()

    def validate(self) -> "Camera":
        if self.view not in VIEWS:
            raise InputError("camera.view", self.view, f"one of {list(VIEWS)}")
        check_range("camera.fps", self.fps, 0, 1e6, unit="frames/s")
        check_range("camera.duration", self.duration, 0, 1e4, unit="s")
        check_range("camera.mm_per_px", self.mm_per_px, 0, 100, unit="mm/px")
        for k in ("image_width", "image_height"):
            v = check_range(f"camera.{k}", getattr(self, k), 0, 1e5, unit="px")
            if v != int(v):
                raise InputError(f"camera.{k}", getattr(self, k), "a positive integer [px]")
        check_range("camera.min_visible", self.min_visible, 0, 1, lo_open=True)
        o = check_range("camera.oversample", self.oversample, 0, 16)
        if o != int(o):
            raise InputError("camera.oversample", self.oversample, "an integer 1..16")
        return self

    @property
    def n_frames(self) -> int:
        return int(round(self.duration * self.fps))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["model"] = "orthographic"
        return d

    def with_(self, **kw) -> "Camera":
        return replace(self, **kw)


@dataclass
class Frame:
    """The camera's axes in the lab: image x along ex, image y along ey, depth along ed."""
    ex: np.ndarray
    ey: np.ndarray
    ed: np.ndarray
    center: np.ndarray
    downhill_scale: float
    theta: float

    def to_dict(self) -> dict:
        return {"ex": self.ex.tolist(), "ey": self.ey.tolist(), "ed": self.ed.tolist(),
                "center_m": self.center.tolist(), "downhill_scale": self.downhill_scale,
                "theta_deg": math.degrees(self.theta)}


def camera_axes(cam: Camera, downhill, normal, theta: float, center,
                gravity=(0.0, 0.0, -1.0)) -> Frame:
    """Axes for a surface with unit ``downhill`` vector and upward ``normal`` (lab);
    ``gravity``: direction of g in the lab (drum: -z; inclined layer: (0, sin th, -cos th))."""
    ex = np.array([1.0, 0.0, 0.0])
    dh = np.asarray(downhill, float)
    nrm = np.asarray(normal, float)
    if cam.view == "vertical":
        ed = np.asarray(gravity, float) / np.linalg.norm(gravity)
        ey = dh - (dh @ ed) * ed                      # horizontal part of downhill
        ey = ey / np.linalg.norm(ey)
        scale = 1.0 / math.cos(theta)
    else:
        ey = dh / np.linalg.norm(dh)
        ed = -nrm / np.linalg.norm(nrm)
        scale = 1.0
    return Frame(ex, ey, ed, np.asarray(center, float), scale, float(theta))


def project(pos, frame: Frame, cam: Camera):
    """Lab positions (n,3) m -> image (u, v) px and depth (m along the view)."""
    rel = np.asarray(pos, float) - frame.center
    s = cam.mm_per_px * 1e-3
    u = rel @ frame.ex / s + 0.5 * (cam.image_width - 1)
    v = rel @ frame.ey / s + 0.5 * (cam.image_height - 1)
    return u, v, rel @ frame.ed


# --- the z-buffer ----------------------------------------------------------------------
def zbuffer_numpy(u, v, depth, r, width, height):
    """Reference: per-cell nearest sphere surface. Inputs in cell units (u, v, depth, r).
    Returns (owner (H, W) int64, -1 empty; total (n,) disk cells in image; owned (n,))."""
    n = u.size
    zb = np.full((height, width), np.inf)
    owner = np.full((height, width), -1, np.int64)
    total = np.zeros(n, np.int64)
    for i in range(n):
        x0 = max(int(math.floor(u[i] - r[i])), 0)
        x1 = min(int(math.ceil(u[i] + r[i])), width)
        y0 = max(int(math.floor(v[i] - r[i])), 0)
        y1 = min(int(math.ceil(v[i] + r[i])), height)
        if x1 <= x0 or y1 <= y0:
            continue
        cx = np.arange(x0, x1) + 0.5
        cy = np.arange(y0, y1) + 0.5
        rho2 = (cx[None, :] - u[i]) ** 2 + (cy[:, None] - v[i]) ** 2
        inside = rho2 <= r[i] ** 2
        total[i] = int(inside.sum())
        front = np.where(inside, depth[i] - np.sqrt(np.maximum(r[i] ** 2 - rho2, 0.0)), np.inf)
        sub = zb[y0:y1, x0:x1]
        better = front < sub
        sub[better] = front[better]
        owner[y0:y1, x0:x1][better] = i
    owned = np.bincount(owner[owner >= 0], minlength=n).astype(np.int64)
    return owner, total, owned


_NUMBA = None


def _numba_kernel():
    global _NUMBA
    if _NUMBA is None:
        import numba

        @numba.njit(cache=True)
        def kern(u, v, depth, r, width, height):
            n = u.size
            zb = np.full((height, width), np.inf)
            owner = np.full((height, width), -1, np.int64)
            total = np.zeros(n, np.int64)
            for i in range(n):
                x0 = max(int(math.floor(u[i] - r[i])), 0)
                x1 = min(int(math.ceil(u[i] + r[i])), width)
                y0 = max(int(math.floor(v[i] - r[i])), 0)
                y1 = min(int(math.ceil(v[i] + r[i])), height)
                r2 = r[i] * r[i]
                for iy in range(y0, y1):
                    dy = iy + 0.5 - v[i]
                    for ix in range(x0, x1):
                        dx = ix + 0.5 - u[i]
                        rho2 = dx * dx + dy * dy
                        if rho2 <= r2:
                            total[i] += 1
                            fr = depth[i] - math.sqrt(max(r2 - rho2, 0.0))
                            if fr < zb[iy, ix]:
                                zb[iy, ix] = fr
                                owner[iy, ix] = i
            owned = np.zeros(n, np.int64)
            for iy in range(height):
                for ix in range(width):
                    o = owner[iy, ix]
                    if o >= 0:
                        owned[o] += 1
            return owner, total, owned

        _NUMBA = kern
    return _NUMBA


def zbuffer(u, v, depth, r, width, height, backend="numba"):
    args = (np.ascontiguousarray(u, float), np.ascontiguousarray(v, float),
            np.ascontiguousarray(depth, float), np.ascontiguousarray(r, float),
            int(width), int(height))
    if backend not in ("numba", "numpy"):
        raise InputError("backend", backend, "'numba' or 'numpy'")
    if backend == "numba":
        return _numba_kernel()(*args)
    return zbuffer_numpy(*args)


@dataclass
class View:
    """What the camera sees in one frame (rows = visible grains)."""
    index: np.ndarray          # row in the input arrays
    u: np.ndarray              # px
    v: np.ndarray              # px
    r_px: np.ndarray
    visible_fraction: np.ndarray
    visible_px2: np.ndarray    # visible area, px^2
    depth: np.ndarray          # m along the view


def observe(pos, radius, frame: Frame, cam: Camera, period_x: float | None = None,
            backend: str = "numba", period_y: float | None = None) -> View:
    """Visible grains of one dump (positions (n,3) m, radii (n,) m). ``period_x``/``period_y``:
    lengths of a periodic box along x / y (the periodic images are drawn as occluders)."""
    pos = np.asarray(pos, float)
    radius = np.asarray(radius, float)
    s = cam.mm_per_px * 1e-3
    o = int(cam.oversample)
    idx = np.arange(pos.shape[0])
    reach = 0.5 * math.hypot(cam.image_width, cam.image_height) * s + 2 * radius.max()
    for axis, period in ((0, period_x), (1, period_y)):
        if not period:
            continue
        rel = pos[:, axis] - frame.center[axis]
        extra_p, extra_i = [pos], [idx]
        for k in (-1, 1):
            m = np.abs(rel + k * period) <= reach + 0.5 * period * (axis == 1)
            if m.any():
                q = pos[m].copy()
                q[:, axis] += k * period
                extra_p.append(q)
                extra_i.append(idx[m])
        pos = np.concatenate(extra_p)
        idx = np.concatenate(extra_i)
    radius_all = radius[idx]
    u, v, dep = project(pos, frame, cam)
    rp = radius_all / s
    W, H = cam.image_width, cam.image_height
    near = (u + rp >= 0) & (u - rp < W) & (v + rp >= 0) & (v - rp < H)
    sel = np.where(near)[0]
    # trackpy's pixel convention: pixel i covers [i - 1/2, i + 1/2); z-buffer cell j covers
    # [j, j + 1) in cell units, so a pixel coordinate p maps to (p + 1/2) * oversample
    owner, total, owned = zbuffer((u[sel] + 0.5) * o, (v[sel] + 0.5) * o, dep[sel] / s * o,
                                  rp[sel] * o, W * o, H * o, backend=backend)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(total > 0, owned / np.maximum(total, 1), 0.0)
    inside = (u[sel] >= -0.5) & (u[sel] < W - 0.5) & (v[sel] >= -0.5) & (v[sel] < H - 0.5)
    vis = inside & (frac >= cam.min_visible) & (total > 0)
    k = sel[vis]
    return View(idx[k], u[k], v[k], rp[k], frac[vis], owned[vis] / (o * o), dep[k])
