"""Parameters of the GDR-MiDi mu(I) inclined layer and its steady (Bagnold) state.

Conventions
-----------
z = 0 is the free surface, z = h the base; y is downhill, x the oscillation direction.
Inertia number  I = |gamma_dot| d / sqrt(P / rho_p),  pressure  P = phi rho_p g z cos(theta)
(bulk density phi*rho_p; phi = 1 recovers the paper's single-rho convention).
Friction law    mu(I) = mu_s + (mu_2 - mu_s) / (1 + I0 / I).

Steady flow has mu(I*) = tan(theta) at every depth, so gamma_dot = C sqrt(z) with
    C = I* sqrt(phi g cos(theta)) / d                      [s^-1 m^-1/2]
(the paper's C = I/(d sqrt(g cos(theta))) is dimensionally wrong), the Bagnold profile
    u_y(z) = (2/3) C (h^{3/2} - z^{3/2}),   u_top = (2/3) C h^{3/2},
and the viscous time  t_eta = C h^{3/2} / (mu g cos(theta)) = 3 u_top / (2 mu g cos(theta))
with mu = tan(theta).

Dimensionless form (s = z/h, t' = t/t_eta, v = u/u_top):
    dv/dt' = (3/2) d/ds [ m(r) s v_s / |v_s| ] + (3/2) e_y,   r = (2/3)|v_s| / sqrt(s),
    m(r) = mu(I* r) / tan(theta) = [mu_s + (mu_2 - mu_s) r / (r + q)] / tan(theta),
    q = I0 / I* = (mu_2 - tan(theta)) / (tan(theta) - mu_s).
So the scaled problem depends on (theta, mu_s, mu_2) only: d, h, I0, phi, g, rho_p drop out.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .tools.errors import InputError, check_range

G = 9.81          # m/s^2: the one value of gravity every layer (and every DEM deck) uses


def t_eta_from_u_top(u_top, mu, theta_rad, g=G):
    """Viscous time of the layer, t_eta = C h^{3/2} / (mu g cos theta) = 3 u_top / (2 mu g cos theta)."""
    return 3.0 * u_top / (2.0 * mu * g * math.cos(theta_rad))


def tau_from_u_top(u_top, f, mu, theta_rad, g=G):
    """tau = t_eta / t_f = t_eta f (array-friendly in f)."""
    return t_eta_from_u_top(u_top, mu, theta_rad, g) * np.asarray(f, dtype=float)


@dataclass(frozen=True)
class LayerParams:
    """A flowing layer: grains, inclination, friction law. SI units, theta in degrees.

    Validated on construction; an inadmissible theta (outside atan mu_s < theta < atan mu_2)
    raises InputError naming theta and the admissible range for these mu_s, mu_2.
    """

    d: float = 2e-3              # grain diameter [m]
    theta_deg: float = 23.0      # inclination of the free surface [deg]
    h: float = 10e-3             # thickness of the flowing layer [m]
    mu_s: float = 0.38
    mu_2: float = 0.60
    i0: float = 0.279
    rho_p: float = 2500.0        # grain (material) density [kg/m^3]
    phi: float = 0.6             # solid fraction: P uses phi*rho_p; phi = 1 is the paper's rho
    g: float = G           # [m/s^2]

    def __post_init__(self):
        check_range("d", self.d, 0.0, 0.1, unit="m")
        check_range("h", self.h, 0.0, 10.0, unit="m")
        check_range("rho_p", self.rho_p, 0.0, 1e5, unit="kg/m^3")
        check_range("phi", self.phi, 0.0, 1.0, unit="solid fraction")
        check_range("g", self.g, 0.0, 1e3, unit="m/s^2")
        check_range("i0", self.i0, 0.0, 1e3)
        check_range("mu_s", self.mu_s, 0.0, 10.0)
        mu2 = check_range("mu_2", self.mu_2, 0.0, 10.0)
        if not mu2 > self.mu_s:
            raise InputError("mu_2", self.mu_2, f"mu_2 > mu_s = {self.mu_s:g}",
                             "the friction law must increase with I")
        th = check_range("theta", self.theta_deg, 0.0, 90.0, hi_open=True, unit="deg")
        lo, hi = self.admissible_theta_deg
        if not (lo < th < hi):
            raise InputError(
                "theta", self.theta_deg,
                f"atan(mu_s) < theta < atan(mu_2), i.e. {lo:.3f} < theta < {hi:.3f} deg "
                f"for mu_s = {self.mu_s:g}, mu_2 = {self.mu_2:g}",
                "no steady flow: below atan(mu_s) the layer stops, above atan(mu_2) it accelerates")

    # ---- admissibility -------------------------------------------------------------
    @property
    def admissible_theta_deg(self) -> tuple[float, float]:
        return math.degrees(math.atan(self.mu_s)), math.degrees(math.atan(self.mu_2))

    # ---- steady state ----------------------------------------------------------------
    @property
    def theta(self) -> float:
        return math.radians(self.theta_deg)

    @property
    def mu(self) -> float:
        """Effective friction of the steady flow, mu(I*) = tan(theta)."""
        return math.tan(self.theta)

    @property
    def q(self) -> float:
        """I0 / I* = (mu_2 - tan theta)/(tan theta - mu_s)."""
        t = self.mu
        return (self.mu_2 - t) / (t - self.mu_s)

    @property
    def i_star(self) -> float:
        """Steady inertia number, from mu(I*) = tan(theta)."""
        return self.i0 / self.q

    @property
    def C(self) -> float:
        """gamma_dot = C sqrt(z); C = I* sqrt(phi g cos(theta)) / d."""
        return self.i_star * math.sqrt(self.phi * self.g * math.cos(self.theta)) / self.d

    @property
    def u_top(self) -> float:
        return 2.0 / 3.0 * self.C * self.h ** 1.5

    @property
    def t_eta(self) -> float:
        """t_eta = C h^{3/2} / (mu g cos theta) = 3 u_top / (2 mu g cos theta)."""
        return t_eta_from_u_top(self.u_top, self.mu, self.theta, self.g)

    def tau(self, f):
        """tau = t_eta / t_f = t_eta f (array-friendly)."""
        return tau_from_u_top(self.u_top, f, self.mu, self.theta, self.g)

    def freq(self, tau):
        return np.asarray(tau, dtype=float) / self.t_eta

    def mu_of_i(self, i):
        i = np.asarray(i, dtype=float)
        return self.mu_s + (self.mu_2 - self.mu_s) * i / (i + self.i0)

    def m_of_r(self, r):
        """Scaled friction m(r) = mu(I* r)/tan(theta); m(1) = 1."""
        r = np.asarray(r, dtype=float)
        return (self.mu_s + (self.mu_2 - self.mu_s) * r / (r + self.q)) / self.mu

    def gamma_dot(self, z):
        return self.C * np.sqrt(np.asarray(z, dtype=float))

    def u_steady(self, z):
        """Bagnold profile u_y(z) = (2/3) C (h^{3/2} - z^{3/2})."""
        z = np.asarray(z, dtype=float)
        return 2.0 / 3.0 * self.C * (self.h ** 1.5 - z ** 1.5)

    def pressure(self, z):
        return self.phi * self.rho_p * self.g * math.cos(self.theta) * np.asarray(z, dtype=float)

    def scaled_key(self) -> tuple[float, float, float]:
        """What the dimensionless problem depends on: (theta_deg, mu_s, mu_2)."""
        return (self.theta_deg, self.mu_s, self.mu_2)

    def with_(self, **kw) -> "LayerParams":
        return replace(self, **kw)

    def summary(self) -> dict:
        return {"d": self.d, "theta_deg": self.theta_deg, "h": self.h, "mu_s": self.mu_s,
                "mu_2": self.mu_2, "i0": self.i0, "rho_p": self.rho_p, "phi": self.phi,
                "g": self.g, "i_star": self.i_star, "C": self.C, "u_top": self.u_top,
                "t_eta": self.t_eta, "mu": self.mu}


@dataclass(frozen=True)
class BaseOscillation:
    """One sinusoid of the base along x: x_b(t) = A cos(2 pi f t + phase), u_b = -2 pi A f sin(...).

    Give exactly one of velocity amplitude V = 2 pi A f [m/s], displacement A [m], or
    ratio = V / u_top (a fraction of the steady surface speed). (Named apart from the DEM spec's
    ``Forcing`` of harness.dem.spec, whose components are these sinusoids.)
    """

    f: float
    velocity: float | None = None
    displacement: float | None = None
    ratio: float | None = None
    phase: float = 0.0

    def __post_init__(self):
        check_range("f", self.f, 0.0, 1e6, unit="Hz")
        given = [k for k in ("velocity", "displacement", "ratio") if getattr(self, k) is not None]
        if len(given) != 1:
            raise InputError("amplitude", {k: getattr(self, k) for k in given} or None,
                             "exactly one of velocity, displacement, ratio (fraction of u_top)")
        k = given[0]
        check_range(k, getattr(self, k), 0.0, None, lo_open=False,
                    unit={"velocity": "m/s", "displacement": "m", "ratio": "of u_top"}[k])
        check_range("phase", self.phase, None, None, unit="rad")

    def velocity_amplitude(self, layer: LayerParams, u_top: float | None = None) -> float:
        if self.velocity is not None:
            return float(self.velocity)
        if self.displacement is not None:
            return 2.0 * math.pi * self.f * float(self.displacement)
        return float(self.ratio) * (layer.u_top if u_top is None else float(u_top))

    def ratio_to_utop(self, layer: LayerParams, u_top: float | None = None) -> float:
        return self.velocity_amplitude(layer, u_top) / (layer.u_top if u_top is None else float(u_top))


MAX_COMPONENTS = 8            # as many sinusoids as a DEM spec's [[forcing.components]] carries
COMMENSURATE_RTOL = 1e-5      # f_k / f_min within this of p/q: treated as commensurate
MAX_DENOMINATOR = 64          # q <= 64, and at most 64 x 8 periods of the fastest sinusoid


@dataclass(frozen=True)
class BaseLaw:
    """A base law of superposed sinusoids (1..8 :class:`BaseOscillation`), as the DEM drives it.

    The continuum solves it to its periodic state over the common period T = 1/f0 (every f_k = n_k f0
    with integers n_k). Frequencies whose ratios are rational with denominator <= 64 to a relative
    1e-5 are commensurate (then f_k is snapped to n_k f0: a relative change <= 1e-5). Otherwise give
    ``record`` [s]: the frequencies are then analysed over that record, i.e. snapped to the nearest
    multiple of 1/record (as a DEM record of that length resolves them), and the snapped values are
    reported beside the given ones.
    """

    components: tuple
    record: float | None = None

    def __post_init__(self):
        comps = tuple(self.components)
        object.__setattr__(self, "components", comps)
        if not (1 <= len(comps) <= MAX_COMPONENTS):
            raise InputError("forcing.components", len(comps), f"1 to {MAX_COMPONENTS} sinusoids")
        for i, c in enumerate(comps):
            if not isinstance(c, BaseOscillation):
                raise InputError(f"forcing.components[{i}]", c, "a continuum.params.BaseOscillation")
        if self.record is not None:
            check_range("record", self.record, 0.0, 1e6, unit="s")
        self.harmonics()           # validates commensurability / distinctness

    def harmonics(self) -> tuple[float, tuple[int, ...]]:
        """(f0 [Hz], (n_1, ..., n_K)): every component is solved at n_k f0."""
        fs = [float(c.f) for c in self.components]
        if self.record is not None:
            f0 = 1.0 / float(self.record)
            ns = tuple(int(round(f / f0)) for f in fs)
            bad = [i for i, n in enumerate(ns) if n < 1]
            if bad:
                raise InputError(f"forcing.components[{bad[0]}].frequency", fs[bad[0]],
                                 f">= 0.5/record = {0.5 * f0:.4g} Hz (at least one period in the record)")
        else:
            fmin = min(fs)
            for q in range(1, MAX_DENOMINATOR + 1):
                ns = tuple(int(round(q * f / fmin)) for f in fs)
                if all(abs(n * fmin / q - f) <= COMMENSURATE_RTOL * f for n, f in zip(ns, fs)):
                    f0 = fmin / q
                    break
            else:
                raise InputError("forcing.components", [round(f, 9) for f in fs],
                                 f"commensurate frequencies (f_k/f_min = p/q with q <= {MAX_DENOMINATOR} "
                                 f"to a relative {COMMENSURATE_RTOL:g}), or give a record length",
                                 "the superposition has no common period")
        if len(set(ns)) != len(ns):
            raise InputError("forcing.components", [round(f, 9) for f in fs],
                             "distinct frequencies (after snapping to multiples of 1/record)")
        if max(ns) > MAX_DENOMINATOR * 8:
            raise InputError("forcing.components", [round(f, 9) for f in fs],
                             f"a common period of at most {MAX_DENOMINATOR * 8} periods of the fastest "
                             f"sinusoid (here {max(ns)})")
        return f0, ns

    @property
    def common_period(self) -> float:
        return 1.0 / self.harmonics()[0]

    def solved_frequencies(self) -> tuple[float, ...]:
        f0, ns = self.harmonics()
        return tuple(n * f0 for n in ns)
