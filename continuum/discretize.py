"""Spatial discretisation of the scaled mu(I) layer: grid, finite-volume residual, Jacobian.

Stable API (cont-hb's periodic solver reuses it; later changes keep these signatures)
------------------------------------------------------------------------------------
Scaled problem (continuum.params docstring): s = z/h in [0, 1] (0 = free surface, 1 = base),
t' = t/t_eta, v = u/u_top,

    dv/dt' = R(v; b) = (3/2) d/ds [ m(r) s v_s/|v_s| ] + (3/2) e_y,   r = (2/3)|v_s|/sqrt(s),

v = (v_y, v_x); base (s = 1): v_y = 0, v_x = b (base velocity / u_top); surface: zero flux.

``Grid(n, grading=4/3)``          nodes s_0 = 0 .. s_n = 1, s_i = (i/n)^grading (graded toward the
                                  free surface); faces j = 0..n-1 between nodes j and j+1 at
                                  ``sf[j] = (s_j + s_{j+1})/2``; ``ds[j] = s_{j+1} - s_j``;
                                  control volume of node i (0..n-1) ``vol[i] = sf[i] - sf[i-1]``
                                  (``vol[0] = sf[0]``; surface half-cell).  Attributes: n, s, sf, ds, vol.
``Coeffs.from_layer(layer, eps=0.0)``  m(r) = ms + dm r/(r + q); eps = regularisation of |v_s| in
                                  SCALED units (|v_s| -> sqrt(|v_s|^2 + eps^2)); physical epsilon
                                  [1/s] -> eps = epsilon h / u_top (``Coeffs.from_layer(..., eps_phys=)``).
``Coeffs.tuple()``                (ms, dm, q, eps2) for the numba kernels.
Unknowns: ``v`` array of shape (n, 2): v[i] = (v_y, v_x) at node i = 0..n-1 (node n = base, Dirichlet).

``residual(v, b, grid, co) -> (n, 2)``               dv/dt' at the nodes (numpy reference).
``jacobian(v, b, grid, co) -> (lo, di, up, db)``     2x2 blocks, each (n, 2, 2):
        lo[i] = dR_i/dv_{i-1} (lo[0] = 0),  di[i] = dR_i/dv_i,  up[i] = dR_i/dv_{i+1} (up[n-1] = 0),
        db (n, 2) = dR/db (only the last row is non-zero).  Block [a, c] = dR_a / dv_c, a, c in (y, x).
``residual_nb / jacobian_nb``                        numba twins, same arguments, same results
                                                     (round-off), kernels ``_residual_k``/``_jacobian_k``.
``face_flux(v, b, grid, co) -> (n, 2)``              face stresses F_j (scaled), for diagnostics.
``bagnold_discrete(grid) -> (n+1,)``                 exact steady discrete v_y (eps = 0): r = 1 on every
                                                     face, v_j - v_{j+1} = (3/2) sqrt(sf_j) ds_j.
``steady_state(grid, co) -> (n+1,)``                 Newton on the steady y problem (any eps).
``linear_operator(grid) -> (lo, di, up, db)``        the linear u_x operator d/ds(sqrt(s) d/ds)
                                                     (scalar tridiagonal), the small-amplitude limit.
``block_solve(lo, di, up, rhs)``                     block-tridiagonal solve (numpy: banded LAPACK);
``block_solve_nb``                                   numba block Thomas (no pivoting: the matrices of
                                                     implicit steps are block diagonally dominant).
``block_factor / block_factor_solve``                factor once, solve many (numpy: LAPACK dgbtrf/dgbtrs;
                                                     numba kernels ``_block_factor_k``/``_block_subst_k``).

Discretisation: vertex-centred finite volumes; on face j the gradient g = (v_{j+1}-v_j)/ds_j (both
components), G = sqrt(g_y^2 + g_x^2 + eps^2), flux F_j = (3/2) m(r_j) sf_j g/G, r_j = (2/3)G/sqrt(sf_j);
F_{-1} = 0 (free surface). R_i = (F_i - F_{i-1})/vol_i + (3/2) e_y. Pressure (~ s) is only used at
faces (sf > 0), so P > 0 wherever it is used. Grading s = sigma^{4/3} restores order 2 (the
diffusivity ~ sqrt(s); a uniform grid gives ~1.5) and keeps the number of cells per local
wavelength of the u_x wave ~ s^{1/4}/sqrt(omega) uniform in depth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .tools.errors import InputError

__all__ = ["Grid", "Coeffs", "residual", "jacobian", "residual_nb", "jacobian_nb", "face_flux",
           "bagnold_discrete", "steady_state", "linear_operator", "block_solve", "block_solve_nb",
           "block_factor", "block_factor_solve"]


DEFAULT_BASE_REFINE = 0.8    # the solvers' default grid (response, periodic): see SOLVER.md "Default grid"


class Grid:
    """Vertex-centred grid on s in [0, 1], graded toward the free surface s = 0.

    s = w(sigma^grading), w(x) = x + (base/pi) sin(pi x): ``base`` = 0 is the plain power grading;
    0 < base < 1 also refines toward the base (w'(1) = 1 - base) without changing the surface
    behaviour (w'(0) = 1 + base, still s ~ sigma^grading), where the finite-amplitude shear of the
    u_x wave concentrates (see SOLVER.md "Default grid")."""

    def __init__(self, n: int, grading: float = 4.0 / 3.0, base: float = 0.0):
        if not (isinstance(n, (int, np.integer)) and 4 <= int(n) <= 100000):
            raise InputError("cells", n, "integer 4 <= cells <= 100000")
        if not (math.isfinite(grading) and 1.0 <= grading <= 3.0):
            raise InputError("grading", grading, "1 <= grading <= 3 (s = sigma^grading)")
        if not (math.isfinite(base) and 0.0 <= base < 1.0):
            raise InputError("grid_base", base, "0 <= grid_base < 1 (base refinement)")
        self.n = int(n)
        self.grading = float(grading)
        self.base = float(base)
        sig = np.linspace(0.0, 1.0, self.n + 1)
        x = sig ** self.grading
        self.s = x + (self.base / math.pi) * np.sin(math.pi * x) if self.base else x
        self.s[0] = 0.0
        self.s[-1] = 1.0
        self.ds = np.diff(self.s)
        self.sf = 0.5 * (self.s[1:] + self.s[:-1])
        self.vol = np.empty(self.n)
        self.vol[0] = self.sf[0]
        self.vol[1:] = np.diff(self.sf)
        self.sqsf = np.sqrt(self.sf)

    def arrays(self):
        """(sf, ds, vol) as contiguous float64 arrays for the numba kernels."""
        return (np.ascontiguousarray(self.sf), np.ascontiguousarray(self.ds),
                np.ascontiguousarray(self.vol))

    def __repr__(self):
        return f"Grid(n={self.n}, grading={self.grading:g}, base={self.base:g})"


@dataclass(frozen=True)
class Coeffs:
    """Scaled friction law m(r) = ms + dm r/(r+q) (m(1) = 1) and the regularisation eps (scaled)."""

    ms: float
    dm: float
    q: float
    eps: float = 0.0

    @classmethod
    def from_layer(cls, layer, eps: float = 0.0, eps_phys: float | None = None) -> "Coeffs":
        t = layer.mu
        if eps_phys is not None:
            if not (math.isfinite(eps_phys) and eps_phys >= 0):
                raise InputError("epsilon", eps_phys, "epsilon >= 0 [1/s]")
            eps = eps_phys * layer.h / layer.u_top
        if not (math.isfinite(eps) and eps >= 0):
            raise InputError("eps", eps, "eps >= 0 (scaled)")
        return cls(layer.mu_s / t, (layer.mu_2 - layer.mu_s) / t, layer.q, float(eps))

    def tuple(self):
        return (self.ms, self.dm, self.q, self.eps * self.eps)

    def m(self, r):
        return self.ms + self.dm * r / (r + self.q)

    def dm_dr(self, r):
        return self.dm * self.q / (r + self.q) ** 2


# ---- numpy reference ------------------------------------------------------------------------
def _face_terms(v, b, grid, co):
    vn = np.empty((grid.n + 1, 2))
    vn[:-1] = v
    vn[-1, 0] = 0.0
    vn[-1, 1] = b
    g = np.diff(vn, axis=0) / grid.ds[:, None]
    G = np.sqrt(g[:, 0] ** 2 + g[:, 1] ** 2 + co.eps ** 2)
    r = (2.0 / 3.0) * G / grid.sqsf
    m = co.m(r)
    K = 1.5 * grid.sf * m / G
    return g, G, r, m, K


def face_flux(v, b, grid, co):
    """Scaled face stresses F_j = (3/2) m(r) sf g/G, shape (n, 2)."""
    g, G, r, m, K = _face_terms(np.asarray(v, float), float(b), grid, co)
    return K[:, None] * g


def residual(v, b, grid, co):
    """dv/dt' at nodes 0..n-1 (numpy reference). v: (n, 2), b: base x velocity (scaled)."""
    F = face_flux(v, b, grid, co)
    R = np.empty_like(F)
    R[0] = F[0]
    R[1:] = F[1:] - F[:-1]
    R /= grid.vol[:, None]
    R[:, 0] += 1.5
    return R


def jacobian(v, b, grid, co):
    """Block-tridiagonal Jacobian of residual: (lo, di, up, db), see module docstring."""
    g, G, r, m, K = _face_terms(np.asarray(v, float), float(b), grid, co)
    n = grid.n
    dK = 1.5 * grid.sf * (co.dm_dr(r) * (2.0 / 3.0) / grid.sqsf / G - m / G ** 2)
    A = K[:, None, None] * np.eye(2)[None] + (dK / G)[:, None, None] * g[:, :, None] * g[:, None, :]
    A /= grid.ds[:, None, None]                         # dF_j/dv_{j+1} = A_j, dF_j/dv_j = -A_j
    iv = (1.0 / grid.vol)[:, None, None]
    up = np.zeros((n, 2, 2))
    lo = np.zeros((n, 2, 2))
    di = -A * iv
    up[:-1] = A[:-1] * iv[:-1]
    lo[1:] = A[:-1] * iv[1:]
    di[1:] -= A[:-1] * iv[1:]
    db = np.zeros((n, 2))
    db[-1] = A[-1, :, 1] * iv[-1, 0, 0]
    return lo, di, up, db


def bagnold_discrete(grid):
    """Exact steady solution of the discrete equations (eps = 0), nodes 0..n (v_y(base) = 0).

    Steady balance gives F_j = -(3/2) sf_j on every face, i.e. m(r_j) = 1, r_j = 1:
    v_j - v_{j+1} = (3/2) sqrt(sf_j) ds_j  (a midpoint rule for 1 - s^{3/2}, order 2 on the graded grid).
    """
    inc = 1.5 * grid.sqsf * grid.ds
    vy = np.zeros(grid.n + 1)
    vy[:-1] = np.cumsum(inc[::-1])[::-1]
    return vy


def steady_state(grid, co, tol=1e-13, maxit=50):
    """Steady v_y (nodes 0..n) of the discrete equations by Newton (needed when eps > 0)."""
    vy = bagnold_discrete(grid)
    if co.eps == 0.0:
        return vy
    v = np.zeros((grid.n, 2))
    v[:, 0] = vy[:-1]
    for _ in range(maxit):
        R = residual(v, 0.0, grid, co)[:, 0]
        lo, di, up, _db = jacobian(v, 0.0, grid, co)
        ab = np.zeros((3, grid.n))
        ab[0, 1:] = up[:-1, 0, 0]
        ab[1] = di[:, 0, 0]
        ab[2, :-1] = lo[1:, 0, 0]
        from scipy.linalg import solve_banded
        dv = solve_banded((1, 1), ab, -R)
        v[:, 0] += dv
        if np.max(np.abs(dv)) < tol:
            out = np.zeros(grid.n + 1)
            out[:-1] = v[:, 0]
            return out
    raise RuntimeError(f"steady_state: Newton did not converge in {maxit} iterations (eps={co.eps:g})")


def linear_operator(grid):
    """Small-amplitude u_x operator d/ds(sqrt(s) d/ds): scalar (lo, di, up, db), each (n,)."""
    a = grid.sqsf / grid.ds
    iv = 1.0 / grid.vol
    n = grid.n
    di = -a * iv
    di[1:] -= a[:-1] * iv[1:]
    up = np.zeros(n)
    lo = np.zeros(n)
    up[:-1] = a[:-1] * iv[:-1]
    lo[1:] = a[:-1] * iv[1:]
    db = np.zeros(n)
    db[-1] = a[-1] * iv[-1]
    return lo, di, up, db


def block_solve(lo, di, up, rhs):
    """Solve the block-tridiagonal system (2x2 blocks) by banded LAPACK (numpy/scipy reference).

    lo, di, up: (n, 2, 2); rhs: (n, 2) or (n, 2, k). Interleaved unknowns (y0, x0, y1, x1, ...).
    """
    from scipy.linalg import solve_banded
    n = di.shape[0]
    N = 2 * n
    ab = np.zeros((7, N))                 # (l, u) = (3, 3); ab[3 + i - j, j] = A[i, j]
    for a in range(2):
        for c in range(2):
            i = 2 * np.arange(n) + a
            j = 2 * np.arange(n) + c
            ab[3 + i - j, j] = di[:, a, c]
            ab[3 + i[:-1] - (j[1:]), j[1:]] = up[:-1, a, c]
            ab[3 + i[1:] - j[:-1], j[:-1]] = lo[1:, a, c]
    r = np.asarray(rhs).reshape(N, -1)
    x = solve_banded((3, 3), ab, r)
    return x.reshape(np.asarray(rhs).shape)


def _banded(lo, di, up):
    n = di.shape[0]
    N = 2 * n
    ab = np.zeros((10, N))                # dgbtrf storage: kl extra rows; ab[6 + i - j, j] = A[i, j]
    for a in range(2):
        for c in range(2):
            i = 2 * np.arange(n) + a
            j = 2 * np.arange(n) + c
            ab[6 + i - j, j] = di[:, a, c]
            ab[6 + i[:-1] - j[1:], j[1:]] = up[:-1, a, c]
            ab[6 + i[1:] - j[:-1], j[:-1]] = lo[1:, a, c]
    return ab


def block_factor(lo, di, up):
    """LU factorisation (banded LAPACK dgbtrf) of the block-tridiagonal matrix, for repeated solves."""
    from scipy.linalg import lapack
    lu, piv, info = lapack.dgbtrf(_banded(lo, di, up), 3, 3)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular block-tridiagonal matrix (dgbtrf info = {info})")
    return lu, piv


def block_factor_solve(fac, rhs):
    """Solve with a :func:`block_factor` result; rhs (n, 2) -> (n, 2)."""
    from scipy.linalg import lapack
    lu, piv = fac
    x, info = lapack.dgbtrs(lu, 3, 3, np.asarray(rhs, float).reshape(-1, 1), piv)
    return x.reshape(np.shape(rhs))


# ---- numba twins -----------------------------------------------------------------------------
import numba as _nb  # noqa: E402  (the kernels below are compiled lazily on first call, cache=True)


@_nb.njit(cache=True, fastmath=False)
def _face_k(v, b, j, n, sf, ds, ms, dm, q, eps2):
    """Face j: returns gy, gx, G, K, dK/G (flux F = K g; dF/dg = K I + (dK/G) g g^T)."""
    if j < n - 1:
        gy = (v[j + 1, 0] - v[j, 0]) / ds[j]
        gx = (v[j + 1, 1] - v[j, 1]) / ds[j]
    else:
        gy = (0.0 - v[j, 0]) / ds[j]
        gx = (b - v[j, 1]) / ds[j]
    G = math.sqrt(gy * gy + gx * gx + eps2)
    sq = math.sqrt(sf[j])
    r = (2.0 / 3.0) * G / sq
    m = ms + dm * r / (r + q)
    dmr = dm * q / ((r + q) * (r + q))
    K = 1.5 * sf[j] * m / G
    dK = 1.5 * sf[j] * (dmr * (2.0 / 3.0) / sq / G - m / (G * G))
    return gy, gx, G, K, dK / G


@_nb.njit(cache=True, fastmath=False)
def _residual_k(v, b, sf, ds, vol, ms, dm, q, eps2, out):
    n = v.shape[0]
    fy_prev = 0.0
    fx_prev = 0.0
    for j in range(n):
        if j < n - 1:
            dy = v[j + 1, 0] - v[j, 0]
            dx = v[j + 1, 1] - v[j, 1]
        else:
            dy = -v[j, 0]
            dx = b - v[j, 1]
        # F = (3/2) sf m(r) g/G with g = d/ds_j: K g = 1.5 sf m / (G ds) * d, G ds = |d| (eps scaled)
        Gd = math.sqrt(dy * dy + dx * dx + eps2 * ds[j] * ds[j])
        r = (2.0 / 3.0) * Gd / (ds[j] * math.sqrt(sf[j]))
        m = ms + dm * r / (r + q)
        c = 1.5 * sf[j] * m / Gd
        fy = c * dy
        fx = c * dx
        out[j, 0] = (fy - fy_prev) / vol[j] + 1.5
        out[j, 1] = (fx - fx_prev) / vol[j]
        fy_prev = fy
        fx_prev = fx


@_nb.njit(cache=True, fastmath=False)
def _jacobian_k(v, b, sf, ds, vol, ms, dm, q, eps2, lo, di, up, db):
    n = v.shape[0]
    for i in range(n):
        for a in range(2):
            for c in range(2):
                lo[i, a, c] = 0.0
                di[i, a, c] = 0.0
                up[i, a, c] = 0.0
            db[i, a] = 0.0
    for j in range(n):
        gy, gx, G, K, dKG = _face_k(v, b, j, n, sf, ds, ms, dm, q, eps2)
        a00 = (K + dKG * gy * gy) / ds[j]
        a01 = (dKG * gy * gx) / ds[j]
        a11 = (K + dKG * gx * gx) / ds[j]
        iv = 1.0 / vol[j]
        # node j (face j is its lower face in s): +F_j
        di[j, 0, 0] -= a00 * iv
        di[j, 0, 1] -= a01 * iv
        di[j, 1, 0] -= a01 * iv
        di[j, 1, 1] -= a11 * iv
        if j < n - 1:
            up[j, 0, 0] = a00 * iv
            up[j, 0, 1] = a01 * iv
            up[j, 1, 0] = a01 * iv
            up[j, 1, 1] = a11 * iv
            iv1 = 1.0 / vol[j + 1]          # node j+1: -F_j
            lo[j + 1, 0, 0] = a00 * iv1
            lo[j + 1, 0, 1] = a01 * iv1
            lo[j + 1, 1, 0] = a01 * iv1
            lo[j + 1, 1, 1] = a11 * iv1
            di[j + 1, 0, 0] -= a00 * iv1
            di[j + 1, 0, 1] -= a01 * iv1
            di[j + 1, 1, 0] -= a01 * iv1
            di[j + 1, 1, 1] -= a11 * iv1
        else:
            db[j, 0] = a01 * iv
            db[j, 1] = a11 * iv


@_nb.njit(cache=True, fastmath=False)
def _block_solve_k(lo, di, up, x):
    """In-place block Thomas: di is overwritten, x (n, 2) becomes the solution."""
    n = di.shape[0]
    for i in range(n):
        if i > 0:
            # di_i -= lo_i * W_{i-1};  x_i -= lo_i x_{i-1};  with W_{i-1} = D_{i-1}^{-1} up_{i-1} (in up-store)
            l00 = lo[i, 0, 0]; l01 = lo[i, 0, 1]; l10 = lo[i, 1, 0]; l11 = lo[i, 1, 1]
            w00 = up[i - 1, 0, 0]; w01 = up[i - 1, 0, 1]; w10 = up[i - 1, 1, 0]; w11 = up[i - 1, 1, 1]
            di[i, 0, 0] -= l00 * w00 + l01 * w10
            di[i, 0, 1] -= l00 * w01 + l01 * w11
            di[i, 1, 0] -= l10 * w00 + l11 * w10
            di[i, 1, 1] -= l10 * w01 + l11 * w11
            x0 = x[i - 1, 0]; x1 = x[i - 1, 1]
            x[i, 0] -= l00 * x0 + l01 * x1
            x[i, 1] -= l10 * x0 + l11 * x1
        d00 = di[i, 0, 0]; d01 = di[i, 0, 1]; d10 = di[i, 1, 0]; d11 = di[i, 1, 1]
        det = d00 * d11 - d01 * d10
        i00 = d11 / det; i01 = -d01 / det; i10 = -d10 / det; i11 = d00 / det
        x0 = x[i, 0]; x1 = x[i, 1]
        x[i, 0] = i00 * x0 + i01 * x1
        x[i, 1] = i10 * x0 + i11 * x1
        if i < n - 1:
            u00 = up[i, 0, 0]; u01 = up[i, 0, 1]; u10 = up[i, 1, 0]; u11 = up[i, 1, 1]
            up[i, 0, 0] = i00 * u00 + i01 * u10
            up[i, 0, 1] = i00 * u01 + i01 * u11
            up[i, 1, 0] = i10 * u00 + i11 * u10
            up[i, 1, 1] = i10 * u01 + i11 * u11
    for i in range(n - 2, -1, -1):
        x[i, 0] -= up[i, 0, 0] * x[i + 1, 0] + up[i, 0, 1] * x[i + 1, 1]
        x[i, 1] -= up[i, 1, 0] * x[i + 1, 0] + up[i, 1, 1] * x[i + 1, 1]


@_nb.njit(cache=True, fastmath=False)
def _block_factor_k(lo, di, up):
    """In-place block Thomas factorisation: di -> inverse pivot blocks, up -> W = D'^-1 U."""
    n = di.shape[0]
    for i in range(n):
        if i > 0:
            l00 = lo[i, 0, 0]; l01 = lo[i, 0, 1]; l10 = lo[i, 1, 0]; l11 = lo[i, 1, 1]
            w00 = up[i - 1, 0, 0]; w01 = up[i - 1, 0, 1]; w10 = up[i - 1, 1, 0]; w11 = up[i - 1, 1, 1]
            di[i, 0, 0] -= l00 * w00 + l01 * w10
            di[i, 0, 1] -= l00 * w01 + l01 * w11
            di[i, 1, 0] -= l10 * w00 + l11 * w10
            di[i, 1, 1] -= l10 * w01 + l11 * w11
        d00 = di[i, 0, 0]; d01 = di[i, 0, 1]; d10 = di[i, 1, 0]; d11 = di[i, 1, 1]
        det = d00 * d11 - d01 * d10
        i00 = d11 / det; i01 = -d01 / det; i10 = -d10 / det; i11 = d00 / det
        di[i, 0, 0] = i00; di[i, 0, 1] = i01; di[i, 1, 0] = i10; di[i, 1, 1] = i11
        if i < n - 1:
            u00 = up[i, 0, 0]; u01 = up[i, 0, 1]; u10 = up[i, 1, 0]; u11 = up[i, 1, 1]
            up[i, 0, 0] = i00 * u00 + i01 * u10
            up[i, 0, 1] = i00 * u01 + i01 * u11
            up[i, 1, 0] = i10 * u00 + i11 * u10
            up[i, 1, 1] = i10 * u01 + i11 * u11


@_nb.njit(cache=True, fastmath=False)
def _block_subst_k(lo, dinv, w, x):
    """Solve in place with a _block_factor_k factorisation (lo unchanged, dinv, w)."""
    n = dinv.shape[0]
    for i in range(n):
        x0 = x[i, 0]; x1 = x[i, 1]
        if i > 0:
            y0 = x[i - 1, 0]; y1 = x[i - 1, 1]
            x0 -= lo[i, 0, 0] * y0 + lo[i, 0, 1] * y1
            x1 -= lo[i, 1, 0] * y0 + lo[i, 1, 1] * y1
        x[i, 0] = dinv[i, 0, 0] * x0 + dinv[i, 0, 1] * x1
        x[i, 1] = dinv[i, 1, 0] * x0 + dinv[i, 1, 1] * x1
    for i in range(n - 2, -1, -1):
        x[i, 0] -= w[i, 0, 0] * x[i + 1, 0] + w[i, 0, 1] * x[i + 1, 1]
        x[i, 1] -= w[i, 1, 0] * x[i + 1, 0] + w[i, 1, 1] * x[i + 1, 1]


def residual_nb(v, b, grid, co):
    """Numba twin of :func:`residual`."""
    sf, ds, vol = grid.arrays()
    out = np.empty((grid.n, 2))
    _residual_k(np.ascontiguousarray(v, dtype=float), float(b), sf, ds, vol, *co.tuple(), out)
    return out


def jacobian_nb(v, b, grid, co):
    """Numba twin of :func:`jacobian`."""
    sf, ds, vol = grid.arrays()
    n = grid.n
    lo = np.zeros((n, 2, 2)); di = np.zeros((n, 2, 2)); up = np.zeros((n, 2, 2)); db = np.zeros((n, 2))
    _jacobian_k(np.ascontiguousarray(v, dtype=float), float(b), sf, ds, vol, *co.tuple(),
                lo, di, up, db)
    return lo, di, up, db


def block_solve_nb(lo, di, up, rhs):
    """Block Thomas (numba) for rhs (n, 2); inputs are not modified. Returns the solution (n, 2)."""
    x = np.ascontiguousarray(rhs, dtype=float).copy()
    _block_solve_k(np.ascontiguousarray(lo, dtype=float), np.array(di, dtype=float),
                   np.array(up, dtype=float), x)
    return x


@_nb.njit(cache=True, fastmath=False)
def tri_c(lo, di, up, rhs):
    """Scalar tridiagonal solve (complex): row i = lo[i] x[i-1] + di[i] x[i] + up[i] x[i+1]."""
    n = di.shape[0]
    c = np.empty(n, dtype=np.complex128)
    x = np.empty(n, dtype=np.complex128)
    piv = di[0]
    c[0] = up[0] / piv
    x[0] = rhs[0] / piv
    for i in range(1, n):
        piv = di[i] - lo[i] * c[i - 1]
        c[i] = up[i] / piv if i < n - 1 else 0.0
        x[i] = (rhs[i] - lo[i] * x[i - 1]) / piv
    for i in range(n - 2, -1, -1):
        x[i] -= c[i] * x[i + 1]
    return x
