"""Phase lag of the oscillated inclined layer from ALL grains of its top layer (results.h5).

The camera route (``harness.tracks.from_dem`` + ``harness.measure.phase``) sees the grains a
camera would see; this one reads every mobile grain of every dump, so it is the reference the
camera route is compared with, and it gives depth profiles too.

Series (:func:`layer_series`)
    per dump: the free surface z_s (``harness.tracks.flowstate.layer_surface``: mean over
    downhill bins of the top of the highest grain), the **top layer** = mobile grains whose top
    is within ``top_depth`` grain diameters of z_s, and the mean of their u_x (the oscillation
    axis) and u_y (downhill) straight from the dumped velocities (no finite differences).
    Time is on the oscillation law's clock (t = 0 at the record start n0).
Fit (:func:`fit_response`)
    u(t) = sum_k V_k cos(2 pi f_k t + psi_k) + nuisance + c by linear least squares at the
    forced frequencies; the nuisance terms are the second-order combinations 2 f_i and
    f_i +- f_j (a finite-amplitude response puts power there; unfitted it would be counted as
    noise). The base's velocity is u_D = sum_k V_Dk cos(2 pi f_k t + phi_k + pi/2) (the
    displacement x_D = sum A_k cos(2 pi f_k t + phi_k), V_D = 2 pi f A), so the grains' phase
    is phi_P = psi - pi/2 and delta_phi = phi_D - phi_P (grains lagging positive), wrapped by
    ``phase.wrap_lag``; the amplitude ratio is V/V_D.
Intervals (both see collective and time-correlated noise: they work on the time series of the
whole top layer's mean, not on a resample of grains)
    * noise floor: the fit repeated with unforced probe frequencies k/T added
      (``phase.probe_frequencies``: away from the forced ones and their second-order
      combinations); the rms fitted amplitude sigma_V of the ``n_local`` probes nearest a
      component is its noise (coloured noise: local); se(delta_phi) = sigma_V/(sqrt 2 V),
      se(ratio) = sigma_V/(sqrt 2 V_D);
    * moving-block bootstrap over time: the fit's residual is resampled in circular blocks of
      ``block`` samples (default: 10 integrated autocorrelation times of the residual, at
      least n^(1/3), at most n/6), added to the fitted signal and refitted; percentile
      interval of delta_phi.
    ``ci_low``/``ci_high`` are the wider of the two (each is reported on its own as well).
    A bootstrap over grains (the drum demo's) misses the part of the noise the grains share;
    tests/measure/test_layer_phase.py measures the coverage of all three on synthetic layers.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from continuum.tools.errors import InputError
from harness.measure.phase import probe_frequencies, wrap_lag, wrap_pi

TWO_PI = 2.0 * math.pi
BASE_TYPE = 3            # the decks' frozen base grains


# --- the law --------------------------------------------------------------------------------
@dataclass(frozen=True)
class BaseLaw:
    """The base's displacement x_D(t) = sum_k A_k cos(2 pi f_k t + phi_k) (our convention)."""
    A: tuple
    f: tuple
    phi: tuple

    @classmethod
    def from_table(cls, table) -> "BaseLaw":
        """From results' scene ``forcing``: rows (A, f, phase)."""
        rows = [tuple(float(x) for x in r) for r in table]
        if not rows:
            raise InputError("scene.forcing", "[]", "at least one oscillation component")
        return cls(tuple(r[0] for r in rows), tuple(r[1] for r in rows), tuple(r[2] for r in rows))

    @property
    def V(self) -> np.ndarray:
        """Velocity amplitudes 2 pi f A [m/s]."""
        return TWO_PI * np.asarray(self.f) * np.asarray(self.A)

    def velocity(self, t) -> np.ndarray:
        t = np.asarray(t, float)
        return -sum(TWO_PI * f * A * np.sin(TWO_PI * f * t + p)
                    for A, f, p in zip(self.A, self.f, self.phi))

    def displacement(self, t) -> np.ndarray:
        t = np.asarray(t, float)
        return sum(A * np.cos(TWO_PI * f * t + p) for A, f, p in zip(self.A, self.f, self.phi))

    def common_period(self, max_den: int = 1000) -> float:
        """Smallest T with f_k T an integer for every k (frequencies read as fractions)."""
        fr = [Fraction(f).limit_denominator(max_den) for f in self.f]
        num = math.gcd(*[x.numerator for x in fr]) if len(fr) > 1 else fr[0].numerator
        den = math.lcm(*[x.denominator for x in fr]) if len(fr) > 1 else fr[0].denominator
        return float(Fraction(den, num))


def second_order(freqs, f_max: float, tol: float) -> list[float]:
    """2 f_i, f_i + f_j, |f_i - f_j| inside (tol, f_max), none within ``tol`` of a forced
    frequency or of each other."""
    fs = [float(f) for f in freqs]
    cand = [2 * f for f in fs] + [a + b for i, a in enumerate(fs) for b in fs[i + 1:]] \
        + [abs(a - b) for i, a in enumerate(fs) for b in fs[i + 1:]]
    out: list[float] = []
    for c in sorted(cand):
        if not tol < c < f_max:
            continue
        if any(abs(c - f) < tol for f in fs + out):
            continue
        out.append(c)
    return out


# --- the fit ----------------------------------------------------------------------------------
def design_matrix(t, freqs):
    cols = []
    for f in freqs:
        w = TWO_PI * f * t
        cols += [np.cos(w), np.sin(w)]
    cols.append(np.ones_like(t))
    return np.column_stack(cols)


def _lag_ratio(beta, law: BaseLaw):
    """delta_phi, amplitude ratio, V and phi_P per forced component from the cos/sin
    coefficients ``beta`` (p,) or (p, B) (then each output is (nf, B))."""
    nf = len(law.f)
    beta = np.asarray(beta, float)
    a, b = beta[0:2 * nf:2], beta[1:2 * nf:2]
    shape = (nf,) + (1,) * (beta.ndim - 1)
    V = np.hypot(a, b)
    psi = np.arctan2(-b, a)                      # u = V cos(wt + psi)
    phi_p = wrap_pi(psi - 0.5 * math.pi)
    lag = wrap_lag(np.asarray(law.phi).reshape(shape) - phi_p)
    return (np.atleast_1d(lag), np.atleast_1d(V / law.V.reshape(shape)), np.atleast_1d(V),
            np.atleast_1d(phi_p))


def integrated_autocorrelation_time(x: np.ndarray, dt: float) -> float:
    """tau_int = dt (1/2 + sum_k rho_k), summed to the first rho_k <= 0."""
    x = np.asarray(x, float) - np.mean(x)
    n = x.size
    if n < 4 or not np.any(x):
        return float("nan")
    F = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(F * np.conj(F))[:n]
    ac = ac / ac[0]
    neg = np.nonzero(ac[1:n // 2] <= 0)[0]
    m = int(neg[0]) + 1 if neg.size else n // 2
    return float(dt * (0.5 + ac[1:m].sum()))


def block_length(resid, dt: float) -> int:
    """Default block: 10 integrated autocorrelation times, at least n^(1/3), at most n/6."""
    n = resid.size
    ti = integrated_autocorrelation_time(resid, dt)
    b = 10.0 * ti / dt if math.isfinite(ti) else 1.0
    return int(min(max(math.ceil(b), math.ceil(n ** (1 / 3))), max(n // 6, 1)))


def band_noise(t, resid, X, freqs, band_hz: float = 0.5, min_dof: int = 16):
    """White-equivalent noise variance of the residual near each of ``freqs``, from the
    residual's own periodogram in a band of fixed width in Hz (widened until it holds
    ``min_dof`` free dimensions): sigma^2 = E_B / (N_B - tr(P_B H)), E_B the residual energy
    in the band's Fourier bins, N_B their real dimensions and tr(P_B H) the part of the fit's
    hat matrix in the band (the dimensions the fit took out). Unlike the probes k/T, whose
    avoidance zones 0.75/T push them out of the forced band when T is short (a red spectrum
    then reads low), the band stays where the components are at every T.
    Returns (sigma2, dof) per frequency."""
    n = resid.size
    dt = float(np.median(np.diff(t)))
    g = np.fft.rfftfreq(n, dt)
    w = np.full(g.size, 2.0)
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0
    E = w * np.abs(np.fft.rfft(resid)) ** 2 / n                    # energy per bin
    Q = np.linalg.qr(X)[0]
    L = w * np.sum(np.abs(np.fft.rfft(Q, axis=0)) ** 2, axis=1) / n  # leverage per bin
    out = []
    for f in freqs:
        half = band_hz
        while True:
            m = np.abs(g - f) <= half
            dof = float(np.sum(w[m]) - np.sum(L[m]))
            if dof >= min_dof or m.all():
                break
            half *= 1.5
        out.append((float(np.sum(E[m]) / dof) if dof > 0 else float("inf"), dof))
    return out


def block_bootstrap(resid: np.ndarray, block: int, n_boot: int, rng) -> np.ndarray:
    """(n, n_boot) circular moving-block resamples of ``resid``."""
    n = resid.size
    nb = math.ceil(n / block)
    starts = rng.integers(0, n, size=(n_boot, nb))
    idx = (starts[:, :, None] + np.arange(block)[None, None, :]).reshape(n_boot, -1)[:, :n] % n
    return resid[idx].T


def fit_response(t, u, law: BaseLaw, *, n_boot: int = 400, block: int | None = None,
                 ci: float = 0.95, n_probe: int = 24, n_local: int = 4, seed: int = 0,
                 f_max: float | None = None, iid_bootstrap: bool = False) -> list[dict]:
    """delta_phi, amplitude ratio and their intervals per forced component of ``law`` for the
    velocity series u(t) [m/s] sampled at t [s] on the law's clock (uniform sampling).

    Returns one dict per component: f, phase_lag_rad, amplitude_ratio, V_grains, phi_grains,
    ci_low/ci_high (the wider of the two intervals), ci_noise_low/high, se_phi_noise,
    se_ratio_noise, noise_floor_m_s, snr, ci_block_low/high, block_s, record_s, n_samples.
    ``iid_bootstrap`` adds ci_iid_low/high (residuals resampled one by one: blind to time
    correlation; for the tests' comparison only)."""
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    ok = np.isfinite(u)
    t, u = t[ok], u[ok]
    n = t.size
    if n < 16:
        raise InputError("velocity series", f"{n} samples", ">= 16 samples")
    dt = float(np.median(np.diff(t)))
    T = float(t[-1] - t[0]) + dt
    fnyq = 0.5 / dt
    fmax = min(f_max if f_max is not None else 0.45 / dt, 0.45 / dt)
    if max(law.f) >= fnyq:
        raise InputError("forcing.frequency", max(law.f), f"< Nyquist {fnyq:g} Hz of the dumps")
    forced = list(law.f)
    nuis = second_order(forced, fmax, 0.75 / T)
    X = design_matrix(t, forced + nuis)
    pinv = np.linalg.pinv(X)
    beta = pinv @ u
    model = X @ beta
    resid = u - model
    lag, ratio, V, phi_p = _lag_ratio(beta, law)
    # noise floor at unforced probes
    probes = probe_frequencies(forced, T, fmax, n_probe)
    probes = [p for p in probes if all(abs(p - q) > 0.75 / T for q in nuis)]
    local = [float("nan")] * len(forced)
    if probes:
        k0 = 2 * (len(forced) + len(nuis))
        if ok.all():
            Xp = design_matrix(t, forced + nuis + probes)
            bp = np.linalg.lstsq(Xp, u, rcond=None)[0]
            cp = bp[k0:k0 + 2 * len(probes)]
        else:
            # a series with gaps (a size class absent from some dumps): the probes jointly
            # become nearly collinear and their amplitudes blow up (measured: a floor of 0.9
            # m/s on a series of std 0.04 m/s, 105 of 166 dumps); one probe per fit instead
            cp = np.concatenate([np.linalg.lstsq(design_matrix(t, forced + nuis + [q]), u,
                                                 rcond=None)[0][k0:k0 + 2] for q in probes])
        amp = np.hypot(cp[0::2], cp[1::2])
        pf = np.asarray(probes)
        local = [float(np.sqrt(np.mean(amp[np.argsort(np.abs(pf - f))[:n_local]] ** 2)))
                 for f in forced]
    # sigma_V is estimated from 2 n_local quadratures: Student's t with that many degrees of
    # freedom (the normal quantile covered 0.92 instead of 0.95 with 4 probes, measured)
    z = _t_quantile(ci, 2 * min(n_local, max(len(probes), 1)))
    a = 0.5 * (1.0 - ci)
    # band floor: the residual's own spectrum near each component, through the fit's
    # covariance sigma^2 (X'X)^-1 (it sees the inflation by nearly collinear nuisance terms)
    cov = np.linalg.pinv(X.T @ X)
    se_band, dof_band = [], []
    for j, (s2, dof) in enumerate(band_noise(t, resid, X, forced)):
        ca, cb = beta[2 * j], beta[2 * j + 1]
        va, vb, cab = cov[2 * j, 2 * j], cov[2 * j + 1, 2 * j + 1], cov[2 * j, 2 * j + 1]
        V2 = ca * ca + cb * cb
        # delta method for psi = atan2(-b, a): grad = (b, -a) / V^2
        var = s2 * (cb * cb * va + ca * ca * vb - 2 * ca * cb * cab) / (V2 * V2) if V2 > 0 else float("inf")
        se_band.append(math.sqrt(var))
        dof_band.append(dof)
    # moving-block bootstrap over time
    b = block if block is not None else block_length(resid, dt)
    rng = np.random.default_rng(seed)
    R = block_bootstrap(resid, b, n_boot, rng)
    B = pinv @ (model[:, None] + R)                          # (p, n_boot)
    lag_b = _lag_ratio(B, law)[0].T                           # (n_boot, nf)
    lag_b = lag[None, :] + wrap_pi(lag_b - lag[None, :])     # unwrapped around the estimate
    if iid_bootstrap:
        Ri = resid[rng.integers(0, n, size=(n, n_boot))]
        Bi = pinv @ (model[:, None] + Ri)
        lag_i = _lag_ratio(Bi, law)[0].T
        lag_i = lag[None, :] + wrap_pi(lag_i - lag[None, :])
    out = []
    for j, f in enumerate(forced):
        sig = local[j]
        se_n = sig / (math.sqrt(2.0) * V[j]) if V[j] > 0 else float("inf")
        lo_n, hi_n = float(lag[j] - z * se_n), float(lag[j] + z * se_n)
        lo_b, hi_b = (float(x) for x in np.quantile(lag_b[:, j], [a, 1 - a]))
        zb = _t_quantile(ci, max(dof_band[j], 1.0))
        lo_s, hi_s = float(lag[j] - zb * se_band[j]), float(lag[j] + zb * se_band[j])
        lo, hi = min(lo_n, lo_b, lo_s), max(hi_n, hi_b, hi_s)
        row = {"f": float(f), "phase_lag_rad": float(lag[j]), "ci_low": lo, "ci_high": hi,
               "amplitude_ratio": float(ratio[j]), "V_base": float(law.V[j]),
               "V_grains": float(V[j]), "phi_grains": float(phi_p[j]), "phi_base": float(law.phi[j]),
               "ci_noise_low": lo_n, "ci_noise_high": hi_n, "se_phi_noise": se_n,
               "se_ratio_noise": sig / (math.sqrt(2.0) * float(law.V[j])),
               "noise_floor_m_s": sig, "snr": float(V[j] / sig) if sig > 0 else float("inf"),
               "ci_block_low": lo_b, "ci_block_high": hi_b, "block_s": b * dt,
               "ci_band_low": lo_s, "ci_band_high": hi_s, "se_phi_band": se_band[j],
               "dof_band": dof_band[j],
               "se_phi_block": float(np.std(lag_b[:, j])),
               "record_s": T, "n_samples": int(n), "n_boot": int(n_boot), "ci_level": ci,
               "n_probe": len(probes), "n_nuisance": len(nuis),
               # with a red spectrum the floor is only local if probes lie on both sides
               "probes_bracket": bool(probes) and min(probes) < f < max(probes)}
        if iid_bootstrap:
            lo_i, hi_i = np.quantile(lag_i[:, j], [a, 1 - a])
            row.update(ci_iid_low=float(lo_i), ci_iid_high=float(hi_i))
        out.append(row)
    return out


def _t_quantile(ci: float, dof: float) -> float:
    from scipy.stats import t as student_t
    return float(student_t.ppf(0.5 + 0.5 * ci, dof))


# --- the series of a run ----------------------------------------------------------------------
@dataclass
class LayerSeries:
    """Per-dump means of a layer run on the law's clock."""
    t: np.ndarray                # (K,) s, law clock
    ux_top: np.ndarray           # (K,) mean u_x of the top layer [m/s]
    uy_top: np.ndarray           # (K,) mean u_y (downhill) of the top layer [m/s]
    n_top: np.ndarray            # (K,) grains in the top layer
    z_surface: np.ndarray        # (K,) m, free surface above the base's highest centre
    law: BaseLaw
    theta: float
    h: float                     # spec depth [m]
    d: float                     # mean grain diameter [m]
    base_check: float            # max |stored base displacement - law - const| [m]
    meta: dict = field(default_factory=dict)

    def window(self, skip: float = 1.0, length: float | None = None) -> np.ndarray:
        """Indices of the analysed window: after ``skip`` s, the longest whole number of the
        law's common period (or exactly ``length`` s) that the record holds."""
        dt = float(np.median(np.diff(self.t)))
        T_c = self.law.common_period()
        avail = self.t[-1] + dt - (self.t[0] + skip)
        L = length if length is not None else math.floor(avail / T_c + 1e-9) * T_c
        if not (L > 0 and L <= avail + 1e-9):
            raise InputError("window", f"{length if length is not None else avail:g} s",
                             f"0 < length <= {avail:g} s after skipping {skip:g} s "
                             f"(common period {T_c:g} s)")
        nL = int(round(L / dt))
        i0 = int(np.searchsorted(self.t, self.t[0] + skip - 1e-9 * dt))
        i1 = i0 + nL
        if i1 > self.t.size:          # keep the end of the record, drop from the start
            i0, i1 = self.t.size - nL, self.t.size
        return np.arange(i0, i1)


def record_clock(res):
    """(law, t, t_ref): the run's base law (results.h5 /scene forcing), its dump times on that
    law's clock and the phase reference t0 the run logged. One place for the series readers."""
    from harness.run import phase_reference_time
    scene = dict(res.scene or {})
    t_ref = phase_reference_time(res.attrs)
    return BaseLaw.from_table(scene.get("forcing", [])), np.asarray(res.time, float) - t_ref, t_ref


def dump_range(n: int, progress: bool, desc: str):
    """range(n) over the dumps, with a tqdm bar on stderr when ``progress``."""
    if not progress:
        return range(n)
    from tqdm import tqdm
    return tqdm(range(n), desc=desc, unit="dump", file=sys.stderr)


def layer_series(run_dir, top_depth: float = 1.0, progress: bool = True) -> LayerSeries:
    """Top-layer means of every dump of a finished layer run (see module docstring)."""
    from harness.run import Run
    from harness.tracks.flowstate import layer_surface
    res = Run(run_dir).results
    scene = dict(res.scene or {})
    from harness.dem.store import scene_kind
    if scene_kind(res) != "layer":
        raise InputError("RUN_DIR", str(run_dir), "an inclined-layer run (scene kind 'layer')")
    law, t, t_ref = record_clock(res)
    theta = float(scene["theta"])
    K = t.size
    ux, uy, nt, zs = (np.full(K, np.nan) for _ in range(4))
    it = dump_range(K, progress, "top layer")
    d_mean = float("nan")
    for k in it:
        dmp = res.dump(k)
        m = np.asarray(dmp["type"]) != BASE_TYPE
        pos, vel, r = dmp["pos"][m], dmp["vel"][m], dmp["radius"][m]
        if k == 0:
            d_mean = 2.0 * float(np.mean(r))
        surf = layer_surface(pos, r, theta)
        top = pos[:, 2] + r >= surf.a - top_depth * d_mean
        ux[k], uy[k], nt[k], zs[k] = vel[top, 0].mean(), vel[top, 1].mean(), top.sum(), surf.a
    disp = np.asarray(res.drum_displacement, float)
    dev = disp - law.displacement(t)
    base_check = float(np.max(np.abs(dev - np.median(dev)))) if K else float("nan")
    return LayerSeries(t, ux, uy, nt, zs, law, theta, float(scene.get("depth", scene.get("h", 0.0))),
                       d_mean, base_check, {"run_dir": str(run_dir), "top_depth_d": top_depth,
                                            "t_ref": t_ref, "n_dumps": int(K)})


def top_layer_rows(series: LayerSeries, skip: float = 1.0, length: float | None = None,
                   n_boot: int = 400, seed: int = 0) -> list[dict]:
    """``fit_response`` of the top layer's u_x over the analysed window, with u_top (mean u_y
    of the top layer over the window), a = V_D/u_top, t_eta and tau (mu = tan theta)."""
    from continuum.params import t_eta_from_u_top
    idx = series.window(skip, length)
    rows = fit_response(series.t[idx], series.ux_top[idx], series.law, n_boot=n_boot, seed=seed)
    u_top = float(np.mean(series.uy_top[idx]))
    mu = math.tan(series.theta)
    t_eta = float(t_eta_from_u_top(u_top, mu, series.theta))
    for r in rows:
        r.update(source="top_layer", u_top=u_top, a=r["V_base"] / u_top, t_eta=t_eta,
                 tau=t_eta * r["f"], theta_deg=math.degrees(series.theta),
                 n_top_mean=float(np.mean(series.n_top[idx])), window_start_s=float(series.t[idx[0]]))
    return rows


# --- depth profiles ------------------------------------------------------------------------
@dataclass
class ProfileSeries:
    """Coarse-grained u_x(z, t) of a layer run on a fixed height grid (DEM frame: z above the
    base's highest centre), one row per dump, and the mean free surface."""
    t: np.ndarray                # (K,) law clock
    z: np.ndarray                # (G,) m
    ux: np.ndarray               # (K, G) m/s, momentum / mass density (NaN where no mass)
    phi: np.ndarray              # (K, G) solid fraction
    z_surface: float             # mean z_s over the dumps
    kernel: dict


def profile_series(run_dir, width: float | None = None, dz: float | None = None,
                   progress: bool = True) -> ProfileSeries:
    """u_x(z) of every dump by the coarse-graining of ``harness.measure.coarse`` (Gaussian
    kernel of ``width``, default d/2, on a grid of ``dz``, default d/4)."""
    from harness.measure import coarse
    from harness.run import Run
    from harness.tracks.flowstate import layer_surface
    res = Run(run_dir).results
    scene = dict(res.scene or {})
    theta = float(scene["theta"])
    area = float(scene["lx"]) * float(scene["ly"])
    rho_p = float(scene.get("grains", {}).get("density", 2500.0)) \
        if isinstance(scene.get("grains"), dict) else 2500.0
    first = res.dump(0)
    m = np.asarray(first["type"]) != BASE_TYPE
    d = 2.0 * float(np.mean(first["radius"][m]))
    w = width if width is not None else 0.5 * d
    step = dz if dz is not None else 0.25 * d
    ztop = float(np.max(first["pos"][m, 2])) + 2 * d
    grid = np.arange(0.0, ztop + step, step)
    kern = coarse.Gaussian(w)
    coord = coarse.HeightZ(grid, area)
    _, t, _ = record_clock(res)
    K = t.size
    ux = np.full((K, grid.size), np.nan)
    ph = np.full((K, grid.size), np.nan)
    zs = np.empty(K)
    it = dump_range(K, progress, "profiles")
    for k in it:
        dmp = res.dump(k)
        m = np.asarray(dmp["type"]) != BASE_TYPE
        f = coarse.snapshot_fields(kern, coord, dmp["pos"][m], dmp["vel"][m], dmp["radius"][m], rho_p)
        with np.errstate(invalid="ignore", divide="ignore"):
            ux[k] = np.where(f["rho"] > 0, f["p"][:, 0] / f["rho"], np.nan)
        ph[k] = f["phi"]
        zs[k] = layer_surface(dmp["pos"][m], dmp["radius"][m], theta).a
    return ProfileSeries(t, grid, ux, ph, float(np.mean(zs)), kern.describe())


def profile_rows(ps: ProfileSeries, law: BaseLaw, idx, every: int = 2, min_phi: float = 0.2,
                 n_boot: int = 200) -> list[dict]:
    """Per grid height (every ``every``-th point, solid fraction >= ``min_phi`` on average):
    amplitude ratio and delta_phi of u_x per component with the top-layer intervals."""
    out = []
    phim = np.nanmean(ps.phi[idx], axis=0)
    for g in range(0, ps.z.size, every):
        if not phim[g] >= min_phi:
            continue
        u = ps.ux[idx, g]
        if np.mean(np.isfinite(u)) < 0.99:
            continue
        for r in fit_response(ps.t[idx], u, law, n_boot=n_boot, seed=g):
            out.append({"z": float(ps.z[g]), "depth": float(ps.z_surface - ps.z[g]),
                        "s": float((ps.z_surface - ps.z[g]) / ps.z_surface), "phi": float(phim[g]),
                        "f": r["f"], "phase_lag_rad": r["phase_lag_rad"], "ci_low": r["ci_low"],
                        "ci_high": r["ci_high"], "amplitude_ratio": r["amplitude_ratio"],
                        "se_ratio_noise": r["se_ratio_noise"]})
    return out
