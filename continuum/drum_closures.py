"""The viscosity of the drum's base state for the axial perturbation: the three closures.

All three give eta(y, z) for ``drum_axial.drum_response`` on one base state (DRUM_AXIAL.md:
for a law tau = eta(state) gamma_dot whose stress is coaxial with the strain rate, a small
shear perpendicular to the base shear sees the secant viscosity |tau| / |gamma_dot|).

``dem``
    The DEM's own: eta = |tau| / |gamma_dot| of the measured stress (contact + kinetic,
    ``BaseState.measured_stress``) and the coarse-grained mean flow's shear rate.
``local``
    mu(I) of the material file at the base state's P and |gamma_dot| (``drum_axial.
    local_viscosity``): P lithostatic, or the DEM's measured P (``pressure="measured"``).
``nonlocal``
    Granular fluidity (Kamrin & Koval 2012, Henann & Kamrin 2013): with mu = |tau| / P of the
    measured stress, the steady fluidity g solves on the cross-section

        xi^2 lap g = g - g_loc,   xi = A d / sqrt(|mu - mu_s|),
        g_loc = sqrt(P / rho_p) / d * I_loc(mu) / mu    (0 where mu <= mu_s),

    g = 0 on the drum's rough wall (the condition of Kamrin & Henann 2015 on a rough base;
    ``wall="flux"`` for zero flux there) and zero flux on the free surface; then
    gamma_dot = g mu and eta = P / g. I_loc inverts the local law: the material's
    mu(I) = mu_s + (mu_2 - mu_s) I / (I + I0), I_loc = I0 (mu - mu_s) / (mu_2 - mu) (the
    ``material`` form), or Henann & Kamrin's linear I_loc = (mu - mu_s) / b (the ``linear``
    form, with their glass-bead mu_s, b). As A -> 0, g -> g_loc: the local law inverted at the
    measured stress ratio (tests/continuum/test_drum_closures.py). The material form is
    inverted only up to ``mu_max``, the steepest layer its law was measured at
    (:func:`mu_window_top`), and held there above it: in the top grain layer P -> 0 and the
    DEM's |tau|/P scatters up to mu_2, where I_loc diverges; unclipped, 0.1 % of the
    cross-section's area there carried 75-80 % of the fluidity's source and the lag moved by
    0.01 rad, not monotonically, under refinement (DRUM_AXIAL.md).

Every closure caps eta at ``eta_max`` where the base barely shears (the bed: rigid to that cap)
and floors it at ``eta_min`` where there is no material (phi < ``phi_min``), as ``local``.
The discretisation is ``drum_axial``'s: P1 finite elements, coefficients per triangle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .drum_axial import BaseState, Mesh, assemble, cap_viscosity, hat_gradients, on_mesh
from .tools.errors import InputError, check_range

ETA_MAX = 1e4            # Pa s: the rigid bed's cap (drum-continuum's sensitivity: cap / 10)
ETA_MIN = 1e-2
PHI_MIN = 0.05

#: Henann & Kamrin (2013) for glass beads (their calibration on Jop et al. 2005's mu(I))
HK_GLASS = {"A": 0.48, "b": 0.9377, "mu_s": 0.3819}


def dem_viscosity(base: BaseState, *, eta_max: float = ETA_MAX, eta_min: float = ETA_MIN,
                  phi_min: float = PHI_MIN) -> np.ndarray:
    """The ``dem`` closure on the base state's grid: |tau| / |gamma_dot| of the DEM."""
    _, tau = base.measured_stress()
    gd = base.shear_rate()
    with np.errstate(divide="ignore", invalid="ignore"):
        eta = np.where(gd > 0, np.abs(tau) / gd, np.inf)
    return cap_viscosity(eta, base.phi, eta_max, eta_min, phi_min)


@dataclass(frozen=True)
class Fluidity:
    """Parameters of the nonlocal closure: A, and the local law it reduces to ("material":
    mu_s, mu_2, I0; "linear": mu_s, b)."""
    A: float
    mu_s: float
    form: str = "material"
    mu_2: float | None = None
    I0: float | None = None
    b: float | None = None
    mu_max: float | None = None     # the local law inverted up to this stress ratio, held beyond

    def __post_init__(self):
        check_range("A", self.A, 0.0, 100.0)
        check_range("mu_s", self.mu_s, 0.0, 5.0)
        if self.form == "material":
            if self.mu_2 is None or self.I0 is None or not self.mu_2 > self.mu_s:
                raise InputError("fluidity", f"mu_2={self.mu_2}, I0={self.I0}",
                                 "mu_2 > mu_s and I0 > 0 for the material form")
            check_range("I0", self.I0, 0.0, 100.0)
        elif self.form == "linear":
            if self.b is None:
                raise InputError("fluidity b", "missing", "b > 0 for the linear form")
            check_range("b", self.b, 0.0, 100.0)
        else:
            raise InputError("fluidity form", self.form, "material | linear")
        if self.mu_max is not None:
            check_range("mu_max", self.mu_max, 0.0, 10.0)

    def I_loc(self, mu: np.ndarray) -> np.ndarray:
        """The local law's inertial number at stress ratio mu (0 at mu <= mu_s; at mu above
        ``mu_max`` that of mu_max)."""
        mu = np.asarray(mu, float)
        if self.mu_max is not None:
            mu = np.minimum(mu, self.mu_max)
        x = np.maximum(mu - self.mu_s, 0.0)
        if self.form == "linear":
            return x / self.b
        # mu -> mu_2 is I -> infinity: held just below it
        return self.I0 * x / np.maximum(self.mu_2 - mu, 1e-3 * (self.mu_2 - self.mu_s))

    def describe(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if v is not None}


def solve_fluidity(mesh: Mesh, c: np.ndarray, g_loc: np.ndarray, wall: str = "zero",
                   rigid: np.ndarray | None = None) -> np.ndarray:
    """Nodal g of lap g = c (g - g_loc) on the half-disc, c = 1/xi^2 and g_loc per triangle;
    zero flux on the free surface, g = 0 (``wall="zero"``) or zero flux (``"flux"``) on the wall;
    g = 0 also on the nodes ``rigid`` (a boolean per node: the rigid bed)."""
    from scipy.sparse.linalg import spsolve
    c = np.maximum(np.asarray(c, float), 1e-300)
    K, M, _ = assemble(mesh, 1.0, c)
    P, T = mesh.points, mesh.triangles
    area = hat_gradients(mesh)[0]
    rhs = np.zeros(len(P))
    np.add.at(rhs, T.ravel(), np.repeat(c * np.asarray(g_loc, float) * area / 3.0, 3))
    S = (K + M).tocsr()
    g = np.zeros(len(P))
    if wall not in ("zero", "flux"):
        raise InputError("wall", wall, "zero | flux")
    free = np.ones(len(P), bool) if rigid is None else ~np.asarray(rigid, bool)
    if wall == "zero":
        free[mesh.wall] = False
    if free.all():
        return spsolve(S.tocsc(), rhs)
    g[free] = spsolve(S[free][:, free].tocsc(), rhs[free])
    return g


def nonlocal_viscosity(base: BaseState, mesh: Mesh, fl: Fluidity, *, wall: str = "zero",
                       eta_max: float = ETA_MAX, eta_min: float = ETA_MIN,
                       phi_min: float = PHI_MIN, rigid_gd: float = 0.0) -> dict:
    """The ``nonlocal`` closure per triangle of ``mesh``: {"eta", "g" (nodal), "g_loc",
    "mu", "P" (per triangle)}. ``rigid_gd`` > 0 [1/s]: the bed explicit, g = 0 on every node
    of a triangle whose measured |gamma_dot| is below it (and, as in every closure, eta there
    the cap)."""
    P_g, tau_g = base.measured_stress()
    P = np.maximum(on_mesh(base, mesh, P_g, 0.0), 0.0)
    tau = np.abs(on_mesh(base, mesh, tau_g, 0.0))
    phi = on_mesh(base, mesh, base.phi, float(np.nanmax(base.phi)))
    # the stress ratio where there is pressure; above the surface (no grains) it is mu_s
    p_floor = 1e-6 * float(np.max(P)) if P.size else 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.where(P > p_floor, tau / P, fl.mu_s)
    g_loc = np.sqrt(P / base.rho_p) / base.d * fl.I_loc(mu) / np.maximum(mu, 1e-12)
    c = np.abs(mu - fl.mu_s) / (fl.A * base.d) ** 2
    rigid_t = rigid_triangles(base, mesh, rigid_gd)
    rigid = None
    if rigid_t.any():
        rigid = np.zeros(len(mesh.points), bool)
        rigid[mesh.triangles[rigid_t].ravel()] = True
    g = solve_fluidity(mesh, c, g_loc, wall=wall, rigid=rigid)
    g_t = np.maximum(g[mesh.triangles].mean(axis=1), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        eta = np.where(g_t > 0, P / g_t, np.inf)
    eta = np.where(rigid_t, np.inf, eta)
    return {"eta": cap_viscosity(eta, phi, eta_max, eta_min, phi_min), "g": g, "g_loc": g_loc,
            "mu": mu, "P": P, "rigid": rigid_t}


def rigid_triangles(base: BaseState, mesh: Mesh, rigid_gd: float) -> np.ndarray:
    """Triangles of the explicit rigid bed: measured |gamma_dot| below ``rigid_gd`` [1/s]
    (none for 0), in the material (phi > PHI_MIN)."""
    check_range("rigid_gd", rigid_gd, 0.0, 1e4, lo_open=False, unit="1/s")
    if rigid_gd <= 0:
        return np.zeros(len(mesh.triangles), bool)
    gd = on_mesh(base, mesh, base.shear_rate(), 0.0)
    phi = on_mesh(base, mesh, base.phi, float(np.nanmax(base.phi)))
    return (gd < rigid_gd) & (phi > PHI_MIN)


def a_from_h_stop(h_stop_over_d: float, theta_stop: float, mu_s: float) -> float:
    """A from a stopping height: Kamrin & Henann (2015)'s arrested-state stability on a rough
    base (g = 0 there, zero flux at the surface), H_stop / d = pi A / (2 sqrt(tan theta - mu_s))."""
    x = math.tan(theta_stop) - mu_s
    if not x > 0:
        raise InputError("theta_stop", f"{math.degrees(theta_stop):.4g} deg",
                         f"an angle with tan(theta) > mu_s = {mu_s:.4g}")
    return 2.0 * h_stop_over_d * math.sqrt(x) / math.pi


# --- one closure's response, as ``drumrheo continuum drum`` reports it --------------------------
LAWS = ("dem", "local", "nonlocal")


def fluidity_from(material=None, *, A: float | None = None, form: str = "material") -> Fluidity:
    """The nonlocal closure's parameters: ``form="hk-glass"``: Henann & Kamrin's glass beads
    (A, b, mu_s), A overridable; ``"material"``: the material file's mu_s, mu_2, I0 with A
    (default Henann & Kamrin's 0.48)."""
    if form == "hk-glass":
        return Fluidity(A=HK_GLASS["A"] if A is None else A, mu_s=HK_GLASS["mu_s"],
                        form="linear", b=HK_GLASS["b"])
    if form != "material":
        raise InputError("--fluidity", form, "material | hk-glass")
    if material is None:
        raise InputError("--material", "missing", "a material file (the nonlocal closure's "
                         "local law), or --fluidity hk-glass")
    return Fluidity(A=HK_GLASS["A"] if A is None else A, mu_s=material.mu_s,
                    mu_2=material.mu_2, I0=material.I0, mu_max=mu_window_top(material))


def mu_window_top(material) -> float | None:
    """The largest stress ratio the material's law was measured at: tan of its steepest steady
    calibration layer (``[[provenance.runs]] theta_deg``); None if the file does not say."""
    runs = (getattr(material, "provenance", None) or {}).get("runs") or []
    th = [float(r["theta_deg"]) for r in runs if isinstance(r, dict) and "theta_deg" in r]
    return math.tan(math.radians(max(th))) if th else None


def closure_response(base: BaseState, law: str, freqs, *, material=None, fluidity=None,
                     pressure: str = "measured", wall: str = "zero", mesh: Mesh | None = None,
                     t_eta: float | None = None, maps: bool = False,
                     rigid_gd: float = 0.0) -> dict:
    """{"rows": one per f (f, tau, law, phase_lag_rad, amplitude_ratio, n_cells[, w]),
    "mesh", "eta" (per triangle), "closure" (what was used)} of one closure on ``base``."""
    from .drum_axial import drum_response, fields_on_mesh, half_disc_mesh, local_viscosity
    if law not in LAWS:
        raise InputError("--law", law, " | ".join(LAWS))
    mesh = mesh or half_disc_mesh(base.R, 40, 240, surface_grading=2.0)
    info: dict = {"law": law}
    if law == "dem":
        eta_grid, eta_tri = dem_viscosity(base), None
        info["eta"] = "|tau| / |gamma_dot| of the DEM (contact + kinetic stress)"
    elif law == "local":
        if material is None:
            raise InputError("--material", "missing", "a material file for the local closure")
        if pressure == "measured" and not base.has_stress:
            pressure = "lithostatic"
        eta_grid = local_viscosity(base, material.mu_s, material.mu_2, material.I0,
                                   pressure=pressure)
        eta_tri = None
        info.update(eta="mu(I) P / |gamma_dot|", pressure=pressure,
                    material=getattr(material, "name", None))
    else:
        fl = fluidity or fluidity_from(material)
        nl = nonlocal_viscosity(base, mesh, fl, wall=wall, rigid_gd=rigid_gd)
        eta_grid, eta_tri = None, nl["eta"]
        info.update(eta="P / g (steady granular fluidity)", fluidity=fl.describe(), wall=wall)
    if rigid_gd > 0:               # the explicit rigid bed: the cap below the threshold
        info["rigid_below_gamma_dot"] = rigid_gd
        if eta_tri is None:
            eta_tri, _, _ = fields_on_mesh(base, mesh, eta_grid)
            eta_grid = None
        eta_tri = np.where(rigid_triangles(base, mesh, rigid_gd), ETA_MAX, eta_tri)
    rows = drum_response(base, freqs, eta_grid, mesh=mesh, eta_tri=eta_tri, maps=maps)
    for r in rows:
        r["law"] = law
        r["tau"] = None if t_eta is None else float(t_eta) * r["f"]
    eta, _, _ = fields_on_mesh(base, mesh, eta_grid, eta_tri=eta_tri)
    return {"rows": rows, "mesh": mesh, "eta": eta, "closure": info}
