"""The Cramér–Rao bound of the rendered optics against closed forms, and beside a detector."""
from __future__ import annotations

import math

import numpy as np

from harness.video.crlb import crlb_xy, fisher


def test_gaussian_spot_closed_form():
    """A Gaussian spot of peak A in white noise s (read noise only): F_xx = (pi/2) A^2 / s^2,
    independent of sigma (continuous limit); pixel integration scales the peak by
    sigma^2 / (sigma^2 + 1/12). Amplitude and background decouple from x by symmetry."""
    A, s_read = 100.0, 2.0
    s2 = s_read ** 2 + 1 / 12                       # the bound includes quantisation
    for sigma in (2.5, 3.5):
        sx, sy = crlb_xy(A, 50.0, gain=1e12, read_noise=s_read, sigma=sigma, patch=41)
        a_eff = A * sigma ** 2 / (sigma ** 2 + 1 / 12)
        expect = math.sqrt(s2 / (math.pi / 2)) / a_eff
        assert abs(sx / expect - 1) < 2e-3 and abs(sy / expect - 1) < 2e-3
    F = fisher(A, 50.0, gain=1e12, read_noise=s_read, sigma=2.5, patch=41)
    assert abs(F[0, 2]) < 1e-6 * F[0, 0] and abs(F[0, 3]) < 1e-6 * F[0, 0]


def test_shot_noise_scaling_and_bright_core():
    """Shot-noise limited (no read noise, bright spot on black): the bound scales as
    1/sqrt(gain); the bright-core optics' bound is finite and isotropic when the highlight is
    centred, and grows along the lamp's direction when it is not."""
    kw = dict(read_noise=0.0, sigma=2.5, patch=41, quantisation=False, sat=np.inf)
    a = crlb_xy(2000.0, 1.0, gain=1.0, **kw)[0]
    b = crlb_xy(2000.0, 1.0, gain=16.0, **kw)[0]
    assert abs(a / b / 4 - 1) < 1e-6
    sx, sy = crlb_xy(90.0, 110.0, optics="bright_core")
    assert 0.01 < sx < 0.1 and abs(sx / sy - 1) < 1e-6


def test_com_detector_sits_above_the_bound():
    """The detector's RMS on noisy renders of one grain is above (not far above) the bound."""
    from harness.video.artificial import render_frame
    from harness.video.detect import Locator
    rng = np.random.default_rng(0)
    loc = Locator(11, minmass=100)
    err = []
    for _ in range(300):
        x, y = 32 + rng.random(), 32 + rng.random()
        img = render_frame((64, 64), [x], [y], amps=[150.0], background=40, gradient=0,
                           x_drum=None, rng=rng)
        f = loc.locate(img)
        j = np.argmin(np.hypot(f[:, 1] - x, f[:, 0] - y))
        err.append((f[j, 1] - x, f[j, 0] - y))
    rms = float(np.sqrt(np.mean(np.square(err))))
    bound = crlb_xy(150.0, 40.0, frac=(0.5, 0.5))[0]
    assert bound < rms < 3 * bound
