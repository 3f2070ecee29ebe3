"""Rendered video with known truth (in the spirit of trackpy.artificial).

``render_frame`` draws grains as the specular highlight of a lit glass bead: a
pixel-integrated isotropic Gaussian (sigma px, peak ``amp``), optionally smeared along the
grain's displacement during the exposure (motion blur: ``n_sub`` sub-positions); a uniform
background with a gentle gradient; the drum's black tape stripes in a band of rows at the
top of the image (exact box coverage of every pixel by stripes of width W, period P, placed
at the drum position x_drum); shot noise (Poisson, ``gain`` photo-electrons per grey level)
plus read noise; quantised to uint8.

``render_tracks(tracks, ...)`` renders every frame of a :class:`harness.tracks.format.Tracks` (px).

``synthetic_movie(...)`` builds the bench's truth: ~300 grains in lanes (no overlaps) flowing
downhill (+y) at ~2 px/frame, entering at the top of the grain area and leaving at the
bottom (new particle id when a grain re-enters), oscillating along x with the drum
x_D = A cos(2 pi f t + phi_D) with a depth-dependent lag and amplitude: the local layer
depth h(y) = sin(pi (y - y0)/L) (thickest mid-slope) gives
delta_phi(y) = dphi0 + dphi1 h(y) and A_g = A (1 - 0.35 h(y)); the grain velocity is the
local response (integrated exactly over each frame interval, so the positions sample a
continuous trajectory) plus its own fluctuation (an Ornstein-Uhlenbeck velocity noise).
"""
from __future__ import annotations

import math

import numpy as np

_NB = {}


def _render_kernel():
    if _NB:
        return _NB["spots"]
    import numba as nb

    @nb.njit(cache=True, nogil=True)
    def spots(img, xs, ys, amps, sigma, bx, by, n_sub):
        h, w = img.shape
        half = int(math.ceil(4.0 * sigma)) + 1
        s2 = math.sqrt(2.0) * sigma
        norm = 2.0 * math.pi * sigma * sigma
        px = np.empty(2 * half + 2)
        py = np.empty(2 * half + 2)
        for g in range(xs.shape[0]):
            for s in range(n_sub):
                fr = 0.0 if n_sub == 1 else s / (n_sub - 1.0) - 0.5
                x = xs[g] + fr * bx[g]
                y = ys[g] + fr * by[g]
                a = amps[g] * norm / n_sub
                i0 = int(math.floor(x)) - half
                j0 = int(math.floor(y)) - half
                nn = 2 * half + 2
                for k in range(nn):
                    c = i0 + k
                    px[k] = 0.5 * (math.erf((c + 0.5 - x) / s2) - math.erf((c - 0.5 - x) / s2))
                    c = j0 + k
                    py[k] = 0.5 * (math.erf((c + 0.5 - y) / s2) - math.erf((c - 0.5 - y) / s2))
                for kj in range(nn):
                    j = j0 + kj
                    if j < 0 or j >= h:
                        continue
                    ay = a * py[kj]
                    for ki in range(nn):
                        i = i0 + ki
                        if i < 0 or i >= w:
                            continue
                        img[j, i] += ay * px[ki]
        return img

    _NB["spots"] = spots
    return spots


#: the bright-core optics of a glass bead (defaults of ``render_frame(optics="bright_core")``):
#: a bright core (the specular highlight, Gaussian ``core_sigma``) inside a dark rim (a
#: broader Gaussian ``rim_sigma`` removing ``rim_depth`` of the local background at the
#: centre), i.e. a difference of Gaussians, each integrated exactly over the pixel (erf) and
#: over the exposure; the highlight sits ``highlight_px`` from the centre toward the lamp.
BRIGHT_CORE = dict(core_sigma=1.2, rim_sigma=2.6, rim_depth=0.8, highlight_px=0.0,
                   lamp=(0.5, -1.0))


def highlight_offsets(xs, ys, shape, highlight_px, lamp):
    """Offset (hx, hy) of each bead's specular highlight from its centre: ``highlight_px``
    toward a lamp at (lamp[0] * width, lamp[1] * height) in image coordinates (the drum's
    lamp above the field: lamp = (0.5, -1)), so the offset changes across the field."""
    h, w = shape
    lx, ly = lamp[0] * w, lamp[1] * h
    dx, dy = lx - np.asarray(xs, float), ly - np.asarray(ys, float)
    n = np.hypot(dx, dy)
    n[n == 0] = 1.0
    return highlight_px * dx / n, highlight_px * dy / n


def stripe_profile(width: int, x_drum: float, period: float, stripe_w: float,
                   offset: float = 0.0) -> np.ndarray:
    """Fraction of each pixel column [i-1/2, i+1/2] covered by black stripes at x_drum."""
    i = np.arange(width, dtype=np.float64)
    lo, hi = i - 0.5, i + 0.5
    cov = np.zeros(width)
    x0 = offset + x_drum
    kmin = int(math.floor((-1 - x0 - stripe_w) / period))
    kmax = int(math.ceil((width + 1 - x0) / period))
    for k in range(kmin, kmax + 1):
        s = x0 + k * period
        cov += np.clip(np.minimum(hi, s + stripe_w) - np.maximum(lo, s), 0.0, 1.0)
    return np.clip(cov, 0.0, 1.0)


def render_frame(shape, xs, ys, *, sigma=2.5, amps=150.0, background=40.0, gradient=10.0,
                 blur_dx=None, blur_dy=None, n_sub=1, x_drum=None, stripe_rows=(0, 32),
                 stripe_period=32.0, stripe_width=12.0, drum_level=170.0, tape_level=25.0,
                 gain=4.0, read_noise=1.5, rng=None, dtype=np.uint8, optics="gaussian",
                 **bright_core):
    """One frame (uint8 by default) with grains at (xs, ys) px and the drum at x_drum px.

    ``optics="gaussian"``: each grain is a pixel-integrated Gaussian (``sigma``, peak
    ``amps``); ``optics="bright_core"``: a glass bead, its centre ``amps`` above the
    background, a bright core inside a dark rim, parameters as ``BRIGHT_CORE`` (override by
    keyword; ``sigma`` unused). Values above 255 saturate in uint8 like a camera."""
    from continuum.tools.errors import InputError
    if optics not in ("gaussian", "bright_core"):
        raise InputError("optics", optics, "'gaussian' or 'bright_core'")
    bad = set(bright_core) - set(BRIGHT_CORE)
    if bad:
        raise InputError("render_frame keyword", sorted(bad)[0], "one of " + ", ".join(BRIGHT_CORE))
    h, w = shape
    img = np.empty((h, w), np.float64)
    img[:] = background + gradient * (np.arange(h)[:, None] / max(h - 1, 1) - 0.5)
    if x_drum is not None and stripe_rows is not None:
        r0, r1 = stripe_rows
        prof = stripe_profile(w, x_drum, stripe_period, stripe_width)
        img[r0:r1] = drum_level - (drum_level - tape_level) * prof[None, :]
    xs = np.ascontiguousarray(xs, np.float64)
    ys = np.ascontiguousarray(ys, np.float64)
    n = xs.size
    amps = np.broadcast_to(np.asarray(amps, np.float64), (n,)).copy()
    bx = np.zeros(n) if blur_dx is None else np.broadcast_to(
        np.asarray(blur_dx, np.float64), (n,)).copy()
    by = np.zeros(n) if blur_dy is None else np.broadcast_to(
        np.asarray(blur_dy, np.float64), (n,)).copy()
    if n and optics == "gaussian":
        _render_kernel()(img, xs, ys, amps, float(sigma), bx, by, int(max(n_sub, 1)))
    elif n:
        o = dict(BRIGHT_CORE, **bright_core)
        hx, hy = highlight_offsets(xs, ys, (h, w), o["highlight_px"], o["lamp"])
        # the rim removes a fraction of the local background (the lamp's gradient included)
        bl = img[np.clip(np.rint(ys).astype(int), 0, h - 1), np.clip(np.rint(xs).astype(int), 0, w - 1)]
        rim = o["rim_depth"] * bl
        k = _render_kernel()
        ns = int(max(n_sub, 1))
        k(img, xs + hx, ys + hy, amps + rim, float(o["core_sigma"]), bx, by, ns)
        k(img, xs, ys, -rim, float(o["rim_sigma"]), bx, by, ns)
    if rng is not None:
        if gain and gain > 0:
            img = rng.poisson(np.clip(img, 0, None) * gain) / gain
        if read_noise and read_noise > 0:
            img = img + rng.normal(0.0, read_noise, img.shape)
    if np.issubdtype(np.dtype(dtype), np.integer):
        return np.clip(np.rint(img), 0, np.iinfo(dtype).max).astype(dtype)
    return img.astype(dtype)


def render_tracks(tracks, shape=None, seed=0, amps=None, progress=False, **kw):
    """Render every frame of a Tracks (x, y px; drum x_drum px); returns (n, h, w) uint8.

    ``amps``: per-feature peak values (else the ``signal`` column if finite, else 150)."""
    f = tracks.features
    if shape is None:
        shape = (int(tracks.meta["image_height"]), int(tracks.meta["image_width"]))
    n = tracks.n_frames
    rng = np.random.default_rng(seed)
    out = np.empty((n,) + tuple(shape), np.uint8)
    fr = f["frame"].to_numpy()
    order = np.argsort(fr, kind="stable")
    bounds = np.searchsorted(fr[order], np.arange(n + 1))
    x, y = f["x"].to_numpy(), f["y"].to_numpy()
    if amps is None:
        s = f["signal"].to_numpy() if "signal" in f else np.full(len(f), np.nan)
        amps = np.where(np.isfinite(s), s, 150.0)
    amps = np.broadcast_to(np.asarray(amps, float), (len(f),))
    bdx = f["blur_dx"].to_numpy() if "blur_dx" in f else None
    bdy = f["blur_dy"].to_numpy() if "blur_dy" in f else None
    drum = dict(zip(tracks.drum["frame"].to_numpy(), tracks.drum["x_drum"].to_numpy()))
    it = range(n)
    if progress:
        from tqdm import tqdm
        it = tqdm(it, desc="render", unit="frame", file=__import__("sys").stderr)
    for k in it:
        sel = order[bounds[k]:bounds[k + 1]]
        out[k] = render_frame(shape, x[sel], y[sel], amps=amps[sel],
                              blur_dx=None if bdx is None else bdx[sel],
                              blur_dy=None if bdy is None else bdy[sel],
                              x_drum=drum.get(k), rng=rng, **kw)
    return out


def depth_profile(y, y0, y1):
    return np.sin(np.pi * np.clip((y - y0) / (y1 - y0), 0, 1))


def synthetic_movie(n_frames=1048, shape=(512, 512), fps=500.0, f=4.0, A=2.5, phi_D=0.4,
                    dphi0=0.25, dphi1=0.35, drift=2.0, lane_dx=27.0, lane_dy=26.0,
                    jitter=4.0, sigma_u=60.0, tau_u=0.01, stripe_rows=(0, 32),
                    exposure=0.0, seed=1):
    """Truth Tracks for the bench movie (see module doc) and a dict of its parameters.

    sigma_u [px/s], tau_u [s]: std and correlation time of each grain's own x-velocity
    noise; exposure [frames]: motion-blur length as a fraction of the frame interval.
    Extra feature columns: ``dphi_true`` (local lag), ``amp_true`` (local amplitude), ``blur_dx``,
    ``blur_dy``. The ``signal`` column holds each grain's rendered peak value.
    """
    from harness.tracks.format import Tracks, make_meta
    rng = np.random.default_rng(seed)
    h, w = shape
    y0 = stripe_rows[1] + 8.0 if stripe_rows else 8.0
    y1 = h - 8.0
    L = y1 - y0
    om = 2 * np.pi * f
    dt = 1.0 / fps
    t = np.arange(n_frames) * dt
    x_drum = A * np.cos(om * t + phi_D)
    n_lanes = int((w - 16) // lane_dx)
    lanes_x = 8 + lane_dx * (np.arange(n_lanes) + 0.5) + (w - 16 - n_lanes * lane_dx) / 2
    n_per = int(L // lane_dy)
    period = n_per * lane_dy                      # the lane's grains wrap around this loop
    v_lane = drift * (1 + 0.12 * rng.standard_normal(n_lanes))
    rows = []
    pid_next = 0
    a_ou = math.exp(-dt / tau_u)
    for li in range(n_lanes):
        s0 = lane_dy * np.arange(n_per) + rng.uniform(-jitter, jitter, n_per)
        xj = rng.uniform(-jitter, jitter, n_per)
        amp = 150.0 * (1 + 0.15 * rng.standard_normal(n_per)).clip(0.6, 1.5)
        ids = np.arange(n_per) + pid_next
        pid_next += n_per
        x = lanes_x[li] + xj
        u_noise = sigma_u * rng.standard_normal(n_per)
        lap_prev = np.zeros(n_per, np.int64)
        for k in range(n_frames):
            s = s0 + v_lane[li] * k
            lap = np.floor(s / period).astype(np.int64)
            ypos = y0 + (s - lap * period)
            new = lap != lap_prev
            if k and new.any():                   # re-entered at the top: a new grain
                nn = int(new.sum())
                ids[new] = pid_next + np.arange(nn)
                pid_next += nn
                x[new] = lanes_x[li] + rng.uniform(-jitter, jitter, nn)
                amp[new] = 150.0 * (1 + 0.15 * rng.standard_normal(nn)).clip(0.6, 1.5)
            lap_prev = lap
            hy = depth_profile(ypos, y0, y1)
            dphi = dphi0 + dphi1 * hy
            ag = A * (1 - 0.35 * hy)
            u = -om * ag * np.sin(om * t[k] + phi_D - dphi) + u_noise
            vis = (ypos >= y0 + 2) & (ypos <= y1 - 2)
            rows.append(np.column_stack([np.full(n_per, k), ids, x.copy(), ypos, amp, dphi, ag,
                                         u * dt * exposure, np.full(n_per, v_lane[li] * exposure),
                                         vis]))
            # position at the next frame: the exact integral of the local oscillation over
            # the frame interval (so x(t) = x0 + A_g cos(2 pi f t + phi_D - dphi) + noise,
            # a continuous trajectory sampled at the frames) plus the noise velocity
            x = x + ag * (np.cos(om * (t[k] + dt) + phi_D - dphi) -
                          np.cos(om * t[k] + phi_D - dphi)) + u_noise * dt
            u_noise = a_ou * u_noise + sigma_u * math.sqrt(1 - a_ou ** 2) * \
                rng.standard_normal(n_per)
    arr = np.concatenate(rows)
    arr = arr[arr[:, 9] > 0]
    import pandas as pd
    feats = pd.DataFrame({"frame": arr[:, 0].astype(np.int64), "particle": arr[:, 1].astype(np.int64),
                          "x": arr[:, 2], "y": arr[:, 3], "signal": arr[:, 4],
                          "dphi_true": arr[:, 5], "amp_true": arr[:, 6], "blur_dx": arr[:, 7],
                          "blur_dy": arr[:, 8]})
    feats = feats.sort_values(["frame", "particle"], kind="stable").reset_index(drop=True)
    drum = pd.DataFrame({"frame": np.arange(n_frames), "x_drum": x_drum})
    params = dict(n_frames=n_frames, shape=list(shape), fps=fps, f=f, A=A, phi_D=phi_D,
                  dphi0=dphi0, dphi1=dphi1, drift=drift, sigma_u=sigma_u, tau_u=tau_u,
                  y_range=[y0, y1], stripe_rows=list(stripe_rows) if stripe_rows else None,
                  exposure=exposure, seed=seed, sigma_px=2.5)
    meta = make_meta(fps=fps, mm_per_px=0.1, image_width=w, image_height=h,
                     camera={"model": "rendered", "sigma_px": 2.5},
                     source={"kind": "video", "path": "synthetic", "truth": True,
                             "params": params, "forcing": [[A, f, phi_D]]})
    return Tracks(feats, drum, meta).validate(), params
