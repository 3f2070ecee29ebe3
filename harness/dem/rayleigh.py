"""DEM time step: Rayleigh time, Hertz contact time, recommended and maximal dt.

Closed forms (the same as LIGGGHTS' ``fix check/timestep/gran``, kept in every deck so that
its estimate lands in the log):

    t_R = pi r sqrt(rho / G) / (0.1631 nu + 0.8766),    G = E / (2 (1 + nu))
    t_H = 2.87 (m*^2 / (r* E*^2 v))^(1/5),   m* = m/2, r* = r/2, E* = E / (2 (1 - nu^2))

for the smallest grain (r = d_min / 2) with the softened Young's modulus. The impact
velocity v is the largest expected relative speed: max(Omega R (drum wall), sqrt(2 g d),
the forcing's peak velocity sum 2 pi A f), times 2 for safety.

A dt above ``RAYLEIGH_LIMIT`` x t_R or ``HERTZ_LIMIT`` x t_H is refused; the recommended dt
is ``numerics.dt_safety`` x t_R (default 0.15), capped by ``HERTZ_SAFETY`` x t_H, then rounded
DOWN so that 1/(dump_rate dt) is an integer (dumps fall on exact steps).
"""
from __future__ import annotations

import math

from continuum.params import G  # noqa: E402  (the one g)
RAYLEIGH_LIMIT = 0.2
HERTZ_LIMIT = 0.2
HERTZ_SAFETY = 0.1


def rayleigh_time_closed(radius: float, density: float, youngs: float, poisson: float) -> float:
    shear = youngs / (2.0 * (1.0 + poisson))
    return math.pi * radius * math.sqrt(density / shear) / (0.1631 * poisson + 0.8766)


def hertz_time_closed(radius: float, density: float, youngs: float, poisson: float,
                      velocity: float) -> float:
    """Duration of a head-on Hertz collision of two equal spheres at relative speed v."""
    m = density * 4.0 / 3.0 * math.pi * radius ** 3
    m_eff, r_eff = m / 2.0, radius / 2.0
    y_eff = youngs / (2.0 * (1.0 - poisson ** 2))
    return 2.87 * (m_eff ** 2 / (r_eff * y_eff ** 2 * velocity)) ** 0.2


def impact_velocity(spec) -> float:
    """Largest expected relative grain speed [m/s] (x2 safety), see module doc."""
    g = spec.grains
    v = math.sqrt(2.0 * G * g.d_max)
    sc = spec.scene
    if sc.kind == "drum":
        v = max(v, sc.omega * sc.radius)
    else:  # a layer of depth h flows at most like a free fall over h
        v = max(v, math.sqrt(2.0 * G * sc.depth * math.sin(sc.theta)))
    v = max(v, sum(2 * math.pi * c.A * c.frequency for c in spec.forcing.components))
    return 2.0 * v


def rayleigh_time(spec) -> float:
    g = spec.grains
    return rayleigh_time_closed(g.d_min / 2, g.density, g.youngs_modulus, g.poisson)


def hertz_time(spec) -> float:
    g = spec.grains
    return hertz_time_closed(g.d_min / 2, g.density, g.youngs_modulus, g.poisson,
                             impact_velocity(spec))


def dt_limit(spec) -> float:
    """Largest accepted dt [s]."""
    return min(RAYLEIGH_LIMIT * rayleigh_time(spec), HERTZ_LIMIT * hertz_time(spec))


def recommended_dt(spec) -> float:
    """safety x t_R (capped by the Hertz time), rounded down to 1/(dump_rate k)."""
    raw = min(spec.numerics.dt_safety * rayleigh_time(spec), HERTZ_SAFETY * hertz_time(spec))
    k = math.ceil(1.0 / (spec.output.dump_rate * raw) - 1e-9)
    return 1.0 / (spec.output.dump_rate * k)


def report(spec) -> dict:
    """Figures for the log / JSON output."""
    dt = spec.dt
    tr, th = rayleigh_time(spec), hertz_time(spec)
    return {"dt": dt, "rayleigh_time": tr, "hertz_time": th,
            "impact_velocity": impact_velocity(spec),
            "dt_over_rayleigh": dt / tr, "dt_over_hertz": dt / th,
            "dt_limit": dt_limit(spec)}
