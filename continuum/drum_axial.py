"""The drum's axial response on its cross-section: linear, in the frequency domain.

The drum (radius R, half full) oscillates along its axis x with velocity W e^{i w t}. On the
cross-section (y along the free surface, z up, the filled part z <= 0, y^2 + z^2 <= R^2) the
axial velocity of the grains w(y, z) e^{i w t} obeys, to first order in the perturbation,

    rho_b (i w w + u . grad w) = div (eta grad w)                      in the filled half-disc,
    w = s W                                                              on the wall r = R,
    eta dw/dn = 0                                                        on the free surface z = 0,

with u(y, z) the in-plane base flow (the rotation, the flowing layer), rho_b = phi rho_p the bulk
density, eta(y, z) the base state's viscosity for a perpendicular perturbation (DRUM_AXIAL.md:
for a mu(I)-type law eta = mu(I) P / |gamma_dot|, the secant viscosity, is also the tangent one
for a shear perpendicular to the base shear) and s the wall's slip factor (1: no slip).

Discretization: P1 finite elements on a triangulation of the half-disc (:func:`half_disc_mesh`),
eta, rho_b and u constant per triangle; Galerkin for every term (the stiffness
int eta grad phi_i . grad phi_j, the mass int rho_b phi_i phi_j, the advection
int rho_b phi_i u . grad phi_j); the wall's nodes carry the Dirichlet value, the surface's
Neumann condition is natural. One sparse complex solve per frequency (:func:`solve_axial`).

Tests (tests/continuum/test_drum_axial.py): uniform eta and rho_b, no base flow, against the
closed form w = s W J0(kappa r) / J0(kappa R), kappa^2 = -i w rho_b / eta (the axisymmetric
solution satisfies the surface condition by symmetry); second-order convergence of the error;
a solid-body rotation u = Omega x r leaves that solution unchanged (u . grad w = 0 for w(r));
w -> s W as w -> 0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .tools.errors import InputError, check_range


@dataclass(frozen=True)
class Mesh:
    points: np.ndarray          # (N, 2) y, z [m]
    triangles: np.ndarray       # (T, 3) node indices, counter-clockwise
    wall: np.ndarray            # node indices on r = R (Dirichlet)
    surface: np.ndarray         # node indices on z = 0
    R: float

    @property
    def centroids(self) -> np.ndarray:
        return self.points[self.triangles].mean(axis=1)

    @property
    def h_max(self) -> float:
        p = self.points[self.triangles]
        e = np.linalg.norm(p - np.roll(p, 1, axis=1), axis=2)
        return float(e.max())


def half_disc_mesh(R: float, n_r: int, n_theta: int, surface_grading: float = 1.0) -> Mesh:
    """A triangulation of the filled half-disc {y^2 + z^2 <= R^2, z <= 0}: n_r rings, the outer
    ring with n_theta intervals over the half circle (inner rings in proportion, at least 2),
    the centre one node. ``surface_grading`` > 1 packs the rings' angular nodes toward the free
    surface (angles mapped by a power law), where the flowing layer is."""
    check_range("R", R, 0.0, 10.0, unit="m")
    if int(n_r) < 2 or int(n_theta) < 4:
        raise InputError("mesh", f"n_r={n_r}, n_theta={n_theta}", "n_r >= 2 and n_theta >= 4")
    check_range("surface_grading", surface_grading, 0.0, 10.0)
    pts = [(0.0, 0.0)]
    rings = [[0]]
    for i in range(1, int(n_r) + 1):
        r = R * i / n_r
        m = max(2, int(round(n_theta * i / n_r)))
        s = np.linspace(0.0, 1.0, m + 1)
        # graded toward both ends (the surface): symmetric power map of [0, 1]
        g = float(surface_grading)
        if g != 1.0:
            t = 1.0 - 2.0 * s                    # -1 .. 1; the ends |t| = 1 are the surface
            s = 0.5 * (1.0 - np.sign(t) * (1.0 - (1.0 - np.abs(t)) ** g))
        ang = math.pi + math.pi * s              # pi .. 2 pi: the lower half (z <= 0)
        idx = []
        for a in ang:
            pts.append((r * math.cos(a), r * math.sin(a)))
            idx.append(len(pts) - 1)
        rings.append(idx)
    P = np.array(pts, float)
    P[np.abs(P[:, 1]) < 1e-15 * R, 1] = 0.0
    from scipy.spatial import Delaunay
    tri = Delaunay(P)
    T = tri.simplices.copy()
    # drop slivers Delaunay may put on the straight edge (zero-area triangles)
    a = _areas(P, T)
    T = T[np.abs(a) > 1e-14 * R * R]
    a = _areas(P, T)
    T[a < 0] = T[a < 0][:, [0, 2, 1]]
    wall = np.array(rings[-1], int)
    surface = np.nonzero(np.abs(P[:, 1]) <= 1e-12 * R)[0]
    return Mesh(P, T, wall, surface, float(R))


def _areas(P, T) -> np.ndarray:
    p0, p1, p2 = P[T[:, 0]], P[T[:, 1]], P[T[:, 2]]
    return 0.5 * ((p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p0[:, 1])
                  - (p2[:, 0] - p0[:, 0]) * (p1[:, 1] - p0[:, 1]))


def _per_triangle(v, n: int, name: str) -> np.ndarray:
    a = np.broadcast_to(np.asarray(v, float), (n,)) if np.ndim(v) == 0 else np.asarray(v, float)
    if a.shape != (n,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise InputError(name, f"shape {np.shape(v)}", f"a positive finite value or one per triangle ({n})")
    return a


def assemble(mesh: Mesh, eta, rho, u=None):
    """(K, M, A): stiffness with eta, mass with rho_b, advection rho_b u . grad (sparse, N x N).
    eta, rho: scalars or one value per triangle; u: None or (T, 2) per triangle [m/s]."""
    import scipy.sparse as sp
    P, T = mesh.points, mesh.triangles
    nT, N = len(T), len(P)
    eta = _per_triangle(eta, nT, "eta")
    rho = _per_triangle(rho, nT, "rho_b")
    x, y = P[T, 0], P[T, 1]                                   # (T, 3)
    area = _areas(P, T)
    # gradients of the three hat functions: b = (y_j - y_k), c = (x_k - x_j) over 2 area
    b = np.stack([y[:, 1] - y[:, 2], y[:, 2] - y[:, 0], y[:, 0] - y[:, 1]], axis=1) / (2 * area)[:, None]
    c = np.stack([x[:, 2] - x[:, 1], x[:, 0] - x[:, 2], x[:, 1] - x[:, 0]], axis=1) / (2 * area)[:, None]
    Ke = (eta * area)[:, None, None] * (b[:, :, None] * b[:, None, :] + c[:, :, None] * c[:, None, :])
    Me = (rho * area / 12.0)[:, None, None] * (np.ones((3, 3)) + np.eye(3))[None]
    rows = np.repeat(T, 3, axis=1).ravel()
    cols = np.tile(T, (1, 3)).ravel()
    K = sp.csr_matrix((Ke.ravel(), (rows, cols)), shape=(N, N))
    M = sp.csr_matrix((Me.ravel(), (rows, cols)), shape=(N, N))
    A = sp.csr_matrix((N, N))
    if u is not None:
        u = np.asarray(u, float)
        if u.shape != (nT, 2) or not np.all(np.isfinite(u)):
            raise InputError("u", f"shape {u.shape}", f"(triangles, 2) finite = ({nT}, 2)")
        # int phi_i (u . grad phi_j) = area/3 (u . grad phi_j): phi_i integrates to area/3
        ug = u[:, 0:1] * b + u[:, 1:2] * c                     # (T, 3): u . grad phi_j
        Ae = (rho * area / 3.0)[:, None, None] * np.broadcast_to(ug[:, None, :], (nT, 3, 3))
        A = sp.csr_matrix((Ae.ravel(), (rows, cols)), shape=(N, N))
    return K, M, A


def solve_axial(mesh: Mesh, omega: float, eta, rho, u=None, W: complex = 1.0,
                slip: float = 1.0) -> np.ndarray:
    """Nodal complex amplitudes w of the axial velocity for the drum's W e^{i omega t}."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve
    check_range("omega", omega, 0.0, 1e5, lo_open=False, unit="rad/s")
    check_range("slip", slip, 0.0, 1.0, lo_open=False)
    K, M, A = assemble(mesh, eta, rho, u)
    S = (K + 1j * omega * M + A).tocsr().astype(complex)
    N = S.shape[0]
    d = np.zeros(N, bool)
    d[mesh.wall] = True
    wd = complex(slip * W)
    rhs = -(S[:, d] @ np.full(d.sum(), wd))
    free = ~d
    w = np.full(N, wd, complex)
    w[free] = spsolve(S[free][:, free].tocsc(), rhs[free])
    return w


def lag(w, W: complex = 1.0) -> np.ndarray:
    """Phase lag of the grains behind the drum, -arg(w / W) (a lag positive)."""
    return -np.angle(np.asarray(w) / W)


def bessel_reference(r, R: float, omega: float, eta: float, rho: float, W: complex = 1.0):
    """The closed form for uniform eta, rho_b and no base flow: W J0(kappa r) / J0(kappa R),
    kappa^2 = -i omega rho_b / eta."""
    from scipy.special import jv
    kappa = np.sqrt(-1j * omega * rho / eta)
    return W * jv(0, kappa * np.asarray(r)) / jv(0, kappa * R)
