"""Cramér–Rao bound of a grain's position in the rendered optics.

The expected image of one grain, mu_k(theta) with theta = (x, y, amplitude, local
background), is rendered noise-free in float64 by ``harness.video.artificial.render_frame``
(the same optics, pixel integration and motion blur as the movie). The camera noise is
Poisson (``gain`` photo-electrons per grey level) plus Gaussian read noise plus uniform
quantisation, so pixel k has variance v_k = mu_k / gain + read_noise^2 + 1/12; in the Gaussian
approximation of that noise the Fisher information is

    F_ij = sum_k (d mu_k / d theta_i)(d mu_k / d theta_j) / v_k,

with the derivatives by central differences (the rendered model is smooth in theta: exact
erf pixel integrals). The bound on x (y) is sqrt((F^-1)_xx) with the amplitude and the
background unknown (nuisance parameters, as they are to a detector). Saturated pixels
(mu > 255 - 3 sqrt(v)) carry no information about theta and are left out. Any unbiased
estimator has RMS >= the bound; a biased one (any centroid in a finite window) may not obey
it, so the bound is a floor to read beside the RMS, not a test of it.
"""
from __future__ import annotations

import numpy as np


def _mu(x, y, amp, bg, patch, blur, n_sub, optics, optics_kw):
    from harness.video.artificial import render_frame
    return render_frame((patch, patch), [x], [y], amps=[amp], background=bg, gradient=0.0,
                        blur_dx=[blur[0]], blur_dy=[blur[1]], n_sub=n_sub, x_drum=None,
                        rng=None, dtype=np.float64, optics=optics, **optics_kw)


def fisher(amp, bg, frac=(0.0, 0.0), blur=(0.0, 0.0), n_sub=1, gain=4.0, read_noise=1.5,
           optics="gaussian", patch=33, step=1e-3, sat=255.0, quantisation=True,
           **optics_kw) -> np.ndarray:
    """4x4 Fisher matrix for (x, y, amplitude, background) of one grain at the patch centre
    plus ``frac`` (sub-pixel offset), peak ``amp`` above a uniform background ``bg``."""
    c = patch // 2
    x, y = c + frac[0], c + frac[1]
    th = np.array([x, y, amp, bg], float)
    steps = np.array([step, step, max(abs(amp), 1.0) * step, max(abs(bg), 1.0) * step])
    J = []
    for i in range(4):
        a, b = th.copy(), th.copy()
        a[i] += steps[i]
        b[i] -= steps[i]
        J.append((_mu(*a, patch, blur, n_sub, optics, optics_kw) -
                  _mu(*b, patch, blur, n_sub, optics, optics_kw)).ravel() / (2 * steps[i]))
    J = np.array(J)
    mu = _mu(*th, patch, blur, n_sub, optics, optics_kw).ravel()
    v = np.clip(mu, 0, None) / gain + read_noise ** 2 + (1.0 / 12.0 if quantisation else 0.0)
    ok = mu < sat - 3 * np.sqrt(v)
    Jw = J[:, ok] / v[ok]
    return Jw @ J[:, ok].T


def crlb_xy(amp, bg, **kw):
    """(sigma_x, sigma_y) lower bounds [px] for one grain (see ``fisher``)."""
    F = fisher(amp, bg, **kw)
    C = np.linalg.inv(F)
    return float(np.sqrt(C[0, 0])), float(np.sqrt(C[1, 1]))


def movie_crlb(features, shape, background=40.0, gradient=10.0, n_sub=1, gain=4.0,
               read_noise=1.5, optics="gaussian", n_sample=200, seed=0, amp_scale=1.0,
               **optics_kw) -> dict:
    """The bound for a rendered movie's grains: ``n_sample`` true features drawn at random,
    each with its own peak (``signal`` x ``amp_scale``), sub-pixel position, motion blur and
    local background (the movie's vertical gradient); ``crlb_px`` = sqrt(mean((vx + vy)/2)),
    the RMS a bound-reaching estimator would have, comparable to ``rms_px``."""
    rng = np.random.default_rng(seed)
    f = features
    idx = rng.choice(len(f), size=min(n_sample, len(f)), replace=False)
    h = shape[0]
    vx, vy = [], []
    for i in idx:
        row = f.iloc[int(i)]
        bg = background + gradient * (float(row["y"]) / max(h - 1, 1) - 0.5)
        blur = (float(row["blur_dx"]) if "blur_dx" in f else 0.0,
                float(row["blur_dy"]) if "blur_dy" in f else 0.0)
        sx, sy = crlb_xy(float(row["signal"]) * amp_scale, bg,
                         frac=(float(row["x"]) % 1.0, float(row["y"]) % 1.0), blur=blur,
                         n_sub=n_sub, gain=gain, read_noise=read_noise, optics=optics,
                         **optics_kw)
        vx.append(sx ** 2)
        vy.append(sy ** 2)
    vx, vy = np.array(vx), np.array(vy)
    return dict(crlb_px=float(np.sqrt(np.mean((vx + vy) / 2))),
                crlb_x_px=float(np.sqrt(vx.mean())), crlb_y_px=float(np.sqrt(vy.mean())),
                n_sample=int(len(idx)))
