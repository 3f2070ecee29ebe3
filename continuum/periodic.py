"""Periodic state of the oscillated mu(I) layer at finite amplitude: harmonic balance.

Problem (dimensionless, Contract C; s = z/h, t' = t/t_eta, v = u/u_top):
    dv/dt' = (3/2) d/ds [ m(r) s v_s/|v_s| ] + (3/2) e_y,   r = (2/3)|v_s|/sqrt(s),
    v_y(1) = 0,  v_x(1, t') = -a sin(2 pi tau t'),  zero flux at s = 0,
with a = V/u_top the base velocity amplitude. Brute time stepping needs hundreds of periods at
large tau because the mean downhill flow relaxes slowly; here the periodic state is found directly.

Method: time collocation ("harmonic balance") on Nt equally spaced times of one period
T' = 1/tau with the exact Fourier differentiation matrix D (Nyquist mode dropped), and the
vertex-centred finite volumes of the graded grid s_i = (i/N)^{4/3} (stresses on faces, the same
scheme as continuum.discretize) at every time. Unknowns are ordered by space node, so Newton's
Jacobian is block tridiagonal in space with dense (2 Nt) x (2 Nt) blocks; one block-Thomas solve
costs ~ N (2 Nt)^3. Start: the exact discrete Bagnold state (face shear -(3/2) sqrt(s_f), m = 1)
plus the discrete linear periodic solution; continuation in amplitude if a Newton run fails.
The time discretisation is spectral: no time-step error for a smooth periodic state; the
truncation is checked by the tail of the surface spectrum (``nt="auto"`` doubles Nt until the
phase lag changes by less than ``phase_tol``).

Kernels: ``_newton_step_nb`` (numba) and ``_newton_step_np`` (plain numpy twin, the reference).
Zero amplitude returns the exact a -> 0 limit (the discrete linear problem), flagged ``linear``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import numba

from .tools.errors import InputError, check_range

GRADING = 4.0 / 3.0


class ConvergenceError(RuntimeError):
    """Newton did not reach the tolerance (raised, never returned silently)."""


# ---------------------------------------------------------------------------------------------
# grid and time operator
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Grid:
    """Vertex-centred grid: nodes s_0 = 0 (surface) .. s_N = 1 (base)."""

    n_cells: int
    s: np.ndarray        # (N+1,) nodes
    sf: np.ndarray       # (N,) face positions (midpoints), face i between nodes i and i+1
    hf: np.ndarray       # (N,) node spacing across face i
    vol: np.ndarray      # (N,) control volumes of the unknown nodes 0..N-1


def cells_for_tau(tau: float, a: float = 0.0) -> int:
    """The default grid, the time-domain solver's rule (continuum.response.auto_cells): from the
    measured 120-cell error envelope at (tau, a), enough cells for <= 5e-5 rad of spatial
    error (120 up to tau ~ 2 at small amplitude, 236 at tau = 3, 953 at tau = 11.2; SOLVER.md)."""
    from .resolution import auto_cells
    # rounded: tau = t_eta * (tau/t_eta) may land 1e-16 above a table point, and the same scaled
    # point must get the same grid in every curve (dedup relies on it)
    return auto_cells(round(float(tau), 9), round(float(a), 12))


def resolve_cells(n_cells, tau: float, a: float = 0.0) -> int:
    """``n_cells`` = an integer or "auto" (-> cells_for_tau(tau, a))."""
    if isinstance(n_cells, str):
        if n_cells != "auto":
            raise InputError("n_cells", n_cells, "an integer 4 <= n_cells <= 100000, or 'auto'")
        return cells_for_tau(tau, a)
    return n_cells


def make_grid(n_cells: int, grading: float = GRADING, base: float | None = None) -> Grid:
    """The grid of continuum.discretize (same nodes, faces, volumes), in this module's names."""
    from .discretize import Grid as _DGrid
    if not isinstance(n_cells, (int, np.integer)):
        raise InputError("n_cells", n_cells, "integer 4 <= n_cells <= 100000")
    from .discretize import DEFAULT_BASE_REFINE
    g = _DGrid(int(n_cells), grading, DEFAULT_BASE_REFINE if base is None else base)
    return Grid(g.n, g.s.copy(), g.sf.copy(), g.ds.copy(), g.vol.copy())


def fourier_diff_matrix(nt: int, period: float) -> np.ndarray:
    """Exact derivative of the trigonometric interpolant on nt equispaced points (even nt)."""
    if nt < 2 or nt % 2:
        raise InputError("nt", nt, "an even integer >= 2")
    k = np.fft.fftfreq(nt, d=1.0 / nt)
    k[nt // 2] = 0.0                              # drop the Nyquist mode (keeps D real)
    ik = 2j * np.pi / period * k
    eye = np.eye(nt)
    return np.ascontiguousarray(np.real(np.fft.ifft(ik[:, None] * np.fft.fft(eye, axis=0), axis=0)))


_BAGNOLD_CACHE: dict = {}


def bagnold(grid: Grid) -> np.ndarray:
    """Exact discrete steady state: face shear v_y,s = -(3/2) sqrt(s_f) (m = 1 on every face).
    Cached per grid (called for every start and every sweep point); a read-only array."""
    key = (grid.n_cells, float(grid.s[1]), float(grid.s[grid.n_cells // 2]), float(grid.s[-2]))
    out = _BAGNOLD_CACHE.get(key)
    if out is None:
        # the same formula as discretize.bagnold_discrete, on this grid's faces
        out = np.concatenate([np.cumsum((1.5 * np.sqrt(grid.sf) * grid.hf)[::-1])[::-1], [0.0]])
        out = np.array(out, dtype=float)
        out.setflags(write=False)
        if len(_BAGNOLD_CACHE) < 64:
            _BAGNOLD_CACHE[key] = out
    return out


def linear_periodic(grid: Grid, tau: float) -> complex | np.ndarray:
    """Discrete linear response U(s)/U_base (complex, nodes 0..N) of du/dt' = d/ds(sqrt(s) u_s).
    Solved by the tridiagonal kernel (AOT or numba; no scipy on the path of a first curve)."""
    n = grid.n_cells
    w = 2.0 * np.pi * tau
    c = np.sqrt(grid.sf) / grid.hf               # face conductances
    diag = 1j * w * grid.vol + c + np.concatenate([[0.0], c[:-1]])
    off = np.zeros(n, dtype=complex)
    off[:-1] = -c[:-1]
    lo = np.zeros(n, dtype=complex)
    lo[1:] = -c[:-1]
    rhs = np.zeros(n, dtype=complex)
    rhs[-1] = c[-1] * 1.0                        # U_N = 1
    u = periodic_kernels()[2](lo, np.ascontiguousarray(diag, dtype=complex), off, rhs)
    return np.concatenate([u, [1.0 + 0j]])


# ---------------------------------------------------------------------------------------------
# one Newton step: residual, block-tridiagonal Jacobian, block Thomas (numpy twin)
# ---------------------------------------------------------------------------------------------
def _face_terms_np(v, vb, hf, sf, mu_s, mu_2, tan_t, q, eps):
    """Face fluxes F (N,2,Nt) and the 2x2 flux Jacobians dF/dg per face and time (N,Nt,2,2)."""
    vfull = np.concatenate([v, vb[None]], axis=0)           # (N+1, 2, Nt)
    g = (vfull[1:] - vfull[:-1]) / hf[:, None, None]        # (N, 2, Nt)
    nrm = np.sqrt(g[:, 0] ** 2 + g[:, 1] ** 2 + eps * eps)  # (N, Nt)
    rs = np.sqrt(sf)[:, None]
    r = (2.0 / 3.0) * nrm / rs
    m = (mu_s + (mu_2 - mu_s) * r / (r + q)) / tan_t
    mp = (mu_2 - mu_s) * q / (r + q) ** 2 / tan_t * (2.0 / 3.0) / rs   # dm/dn
    c = 1.5 * sf[:, None]
    F = (c * m / nrm)[:, None, :] * g
    gh = g / nrm[:, None, :]
    a_ = c * m / nrm
    b_ = c * (mp - m / nrm)
    J = np.empty(g.shape[:1] + (g.shape[2], 2, 2))
    J[..., 0, 0] = a_ + b_ * gh[:, 0] * gh[:, 0]
    J[..., 1, 1] = a_ + b_ * gh[:, 1] * gh[:, 1]
    J[..., 0, 1] = b_ * gh[:, 0] * gh[:, 1]
    J[..., 1, 0] = J[..., 0, 1]
    return F, J


def _residual_np(v, vb, D, grid, mu_s, mu_2, tan_t, q, eps):
    F, J = _face_terms_np(v, vb, grid.hf, grid.sf, mu_s, mu_2, tan_t, q, eps)
    Fm = np.concatenate([np.zeros((1,) + F.shape[1:]), F[:-1]], axis=0)
    R = grid.vol[:, None, None] * np.einsum("kl,icl->ick", D, v) - (F - Fm)
    R[:, 1, :] -= 1.5 * grid.vol[:, None]
    return R, J


def _embed(Jk, nt):
    """(Nt,2,2) per-time 2x2 blocks -> (2Nt, 2Nt) matrix, index c*Nt + k."""
    out = np.zeros((2 * nt, 2 * nt))
    idx = np.arange(nt)
    for c in range(2):
        for cc in range(2):
            out[c * nt + idx, cc * nt + idx] = Jk[:, c, cc]
    return out


def _newton_step_np(v, vb, D, grid, mu_s, mu_2, tan_t, q, eps):
    """Return (delta (N,2,Nt), residual max-norm) for one Newton step (numpy twin)."""
    n, _, nt = v.shape
    R, J = _residual_np(v, vb, D, grid, mu_s, mu_2, tan_t, q, eps)
    DD = np.zeros((2 * nt, 2 * nt))
    DD[:nt, :nt] = D
    DD[nt:, nt:] = D
    rhs = -R.reshape(n, 2 * nt)
    Cp = np.empty((n, 2 * nt, 2 * nt))
    dp = np.empty((n, 2 * nt))
    for i in range(n):
        Ei = _embed(J[i], nt) / grid.hf[i]
        M = grid.vol[i] * DD + Ei
        b = rhs[i].copy()
        if i > 0:
            El = _embed(J[i - 1], nt) / grid.hf[i - 1]
            M = M + El
            low = -El
            M = M - low @ Cp[i - 1]
            b = b - low @ dp[i - 1]
        up = -Ei
        sol = np.linalg.solve(M, np.concatenate([up, b[:, None]], axis=1))
        Cp[i] = sol[:, :-1]
        dp[i] = sol[:, -1]
    x = np.empty((n, 2 * nt))
    x[n - 1] = dp[n - 1]
    for i in range(n - 2, -1, -1):
        x[i] = dp[i] - Cp[i] @ x[i + 1]
    return x.reshape(n, 2, nt), float(np.max(np.abs(R)))


# ---------------------------------------------------------------------------------------------
# numba kernel (same algebra, explicit loops)
# ---------------------------------------------------------------------------------------------
@numba.njit(cache=True)
def _face_jac_k(g0, g1, sf, mu_s, mu_2, tan_t, q, eps):
    nrm = math.sqrt(g0 * g0 + g1 * g1 + eps * eps)
    rs = math.sqrt(sf)
    r = (2.0 / 3.0) * nrm / rs
    m = (mu_s + (mu_2 - mu_s) * r / (r + q)) / tan_t
    mp = (mu_2 - mu_s) * q / ((r + q) * (r + q)) / tan_t * (2.0 / 3.0) / rs
    c = 1.5 * sf
    a_ = c * m / nrm
    b_ = c * (mp - m / nrm)
    h0 = g0 / nrm
    h1 = g1 / nrm
    return (a_ * g0, a_ * g1, a_ + b_ * h0 * h0, b_ * h0 * h1, a_ + b_ * h1 * h1)

@numba.njit(cache=True)
def _gauss_solve_k(M, B):
    """In place: B <- M^{-1} B by Gaussian elimination with partial pivoting (M is destroyed).
    A zero pivot puts inf in B (caught as non-finite by the caller: never a silent NaN)."""
    m = M.shape[0]
    nc = B.shape[1]
    for k in range(m):
        p = k
        best = abs(M[k, k])
        for i in range(k + 1, m):
            if abs(M[i, k]) > best:
                best = abs(M[i, k])
                p = i
        if p != k:
            for j in range(k, m):
                t = M[k, j]
                M[k, j] = M[p, j]
                M[p, j] = t
            for j in range(nc):
                t = B[k, j]
                B[k, j] = B[p, j]
                B[p, j] = t
        piv = M[k, k]
        if piv == 0.0:
            for j in range(nc):
                B[k, j] = np.inf
            continue
        inv = 1.0 / piv
        for i in range(k + 1, m):
            l = M[i, k] * inv
            if l != 0.0:
                for j in range(k + 1, m):
                    M[i, j] -= l * M[k, j]
                for j in range(nc):
                    B[i, j] -= l * B[k, j]
    for k in range(m - 1, -1, -1):
        for i in range(k + 1, m):
            l = M[k, i]
            for j in range(nc):
                B[k, j] -= l * B[i, j]
        d = M[k, k]
        inv = 1.0 / d if d != 0.0 else np.inf
        for j in range(nc):
            B[k, j] *= inv


@numba.njit(cache=True)
def _step_k(v, vb, D, hf, sf, vol, mu_s, mu_2, tan_t, q, eps):
    n = v.shape[0]
    nt = v.shape[2]
    m2 = 2 * nt
    F = np.zeros((n, 2, nt))
    J = np.zeros((n, nt, 3))
    for i in range(n):
        for k in range(nt):
            if i + 1 < n:
                g0 = (v[i + 1, 0, k] - v[i, 0, k]) / hf[i]
                g1 = (v[i + 1, 1, k] - v[i, 1, k]) / hf[i]
            else:
                g0 = (vb[0, k] - v[i, 0, k]) / hf[i]
                g1 = (vb[1, k] - v[i, 1, k]) / hf[i]
            f0, f1, j00, j01, j11 = _face_jac_k(g0, g1, sf[i], mu_s, mu_2, tan_t, q, eps)
            F[i, 0, k] = f0
            F[i, 1, k] = f1
            J[i, k, 0] = j00 / hf[i]
            J[i, k, 1] = j01 / hf[i]
            J[i, k, 2] = j11 / hf[i]
    rhs = np.zeros((n, m2))
    rmax = 0.0
    for i in range(n):
        for c in range(2):
            for k in range(nt):
                acc = 0.0
                for l in range(nt):
                    acc += D[k, l] * v[i, c, l]
                r = vol[i] * acc - F[i, c, k]
                if i > 0:
                    r += F[i - 1, c, k]
                if c == 1:
                    r -= 1.5 * vol[i]
                rhs[i, c * nt + k] = -r
                if abs(r) > rmax:
                    rmax = abs(r)
    Cp = np.zeros((n, m2, m2))
    dp = np.zeros((n, m2))
    M = np.zeros((m2, m2))
    B = np.zeros((m2, m2 + 1))
    for i in range(n):
        M[:, :] = 0.0
        B[:, :] = 0.0
        for c in range(2):
            for k in range(nt):
                for l in range(nt):
                    M[c * nt + k, c * nt + l] = vol[i] * D[k, l]
        for k in range(nt):
            j00 = J[i, k, 0]
            j01 = J[i, k, 1]
            j11 = J[i, k, 2]
            M[k, k] += j00
            M[k, nt + k] += j01
            M[nt + k, k] += j01
            M[nt + k, nt + k] += j11
            B[k, k] = -j00
            B[k, nt + k] = -j01
            B[nt + k, k] = -j01
            B[nt + k, nt + k] = -j11
        for r_ in range(m2):
            B[r_, m2] = rhs[i, r_]
        if i > 0:
            for k in range(nt):
                l00 = J[i - 1, k, 0]
                l01 = J[i - 1, k, 1]
                l11 = J[i - 1, k, 2]
                M[k, k] += l00
                M[k, nt + k] += l01
                M[nt + k, k] += l01
                M[nt + k, nt + k] += l11
                # M -= low @ Cp[i-1], low = -E(J_{i-1}); B[:, m2] -= low @ dp[i-1]
                for col in range(m2):
                    x0 = Cp[i - 1, k, col]
                    x1 = Cp[i - 1, nt + k, col]
                    M[k, col] += l00 * x0 + l01 * x1
                    M[nt + k, col] += l01 * x0 + l11 * x1
                x0 = dp[i - 1, k]
                x1 = dp[i - 1, nt + k]
                B[k, m2] += l00 * x0 + l01 * x1
                B[nt + k, m2] += l01 * x0 + l11 * x1
        # B <- M^{-1} B, in-kernel pivoted elimination for every block size: no LAPACK call
        # overhead for small blocks, and no multithreaded BLAS spinning on a loaded machine
        # (measured: 128x128 blocks through np.linalg.solve took ~7 s a step under load).
        _gauss_solve_k(M, B)
        for r_ in range(m2):
            for col in range(m2):
                Cp[i, r_, col] = B[r_, col]
            dp[i, r_] = B[r_, m2]
    x = np.zeros((n, m2))
    for r_ in range(m2):
        x[n - 1, r_] = dp[n - 1, r_]
    for i in range(n - 2, -1, -1):
        for r_ in range(m2):
            acc = dp[i, r_]
            for col in range(m2):
                acc -= Cp[i, r_, col] * x[i + 1, col]
            x[i, r_] = acc
    out = np.zeros((n, 2, nt))
    for i in range(n):
        for c in range(2):
            for k in range(nt):
                out[i, c, k] = x[i, c * nt + k]
    return out, rmax


@numba.njit(cache=True)
def _merit_k(v, vb, D, hf, sf, vol, mu_s, mu_2, tan_t, q, eps, ax):
    """max|R_x|/ax + max|R_y| of the collocation residual (inf if non-finite); numba twin of merit."""
    n = v.shape[0]
    nt = v.shape[2]
    fprev = np.zeros((2, nt))
    mx = 0.0
    my = 0.0
    for i in range(n):
        for k in range(nt):
            if i + 1 < n:
                g0 = (v[i + 1, 0, k] - v[i, 0, k]) / hf[i]
                g1 = (v[i + 1, 1, k] - v[i, 1, k]) / hf[i]
            else:
                g0 = (vb[0, k] - v[i, 0, k]) / hf[i]
                g1 = (vb[1, k] - v[i, 1, k]) / hf[i]
            f0, f1, j00, j01, j11 = _face_jac_k(g0, g1, sf[i], mu_s, mu_2, tan_t, q, eps)
            a0 = 0.0
            a1 = 0.0
            for l in range(nt):
                a0 += D[k, l] * v[i, 0, l]
                a1 += D[k, l] * v[i, 1, l]
            r0 = vol[i] * a0 - f0 + fprev[0, k]
            r1 = vol[i] * a1 - f1 + fprev[1, k] - 1.5 * vol[i]
            fprev[0, k] = f0
            fprev[1, k] = f1
            if not (abs(r0) < 1e300 and abs(r1) < 1e300):
                return np.inf
            if abs(r0) > mx:
                mx = abs(r0)
            if abs(r1) > my:
                my = abs(r1)
    return mx / ax + my


def periodic_kernels():
    """(step, merit, tridiagonal solve): the ahead-of-time build of _step_k/_merit_k when it matches the current
    source (continuum.aot: no numba set-up on a fresh process's first call), else the JIT ones."""
    k = _KERNELS.get("k")
    if k is None:
        from . import aot
        mod = aot.load()
        from .discretize import tri_c
        k = (mod.step_k, mod.merit_k, mod.tri_c) if mod is not None else (_step_k, _merit_k, tri_c)
        _KERNELS["k"] = k
    return k


_KERNELS: dict = {}


def _newton_step_nb(v, vb, D, grid, mu_s, mu_2, tan_t, q, eps):
    c = np.ascontiguousarray
    return periodic_kernels()[0](c(v, dtype=float), c(vb, dtype=float), c(D, dtype=float), c(grid.hf),
                         c(grid.sf), c(grid.vol), float(mu_s), float(mu_2), float(tan_t), float(q),
                         float(eps))


def _residual_norm(v, vb, D, grid, mu_s, mu_2, tan_t, q, eps):
    R, _ = _residual_np(v, vb, D, grid, mu_s, mu_2, tan_t, q, eps)
    return float(np.max(np.abs(R)))


# ---------------------------------------------------------------------------------------------
# driver
# ---------------------------------------------------------------------------------------------
@dataclass
class PeriodicResult:
    """Periodic state at one (theta, mu_s, mu_2, tau, a). Angles in rad, velocities / u_top."""

    tau: float
    a: float                      # base velocity amplitude / u_top
    phase_lag_rad: float          # delta_phi = phi_D - phi_P of the surface first harmonic
    amplitude_ratio: float        # |first harmonic of surface u_x| / base amplitude
    harmonics: np.ndarray         # |c_n| / |c_1| of surface u_x, n = 1 .. Nt/2 - 1
    du_top_rel: float             # mean surface downhill speed / steady - 1
    spectral_tail: float          # |c_n|/|c_1| of the highest resolved odd harmonic (1 if none)
    nt: int
    n_cells: int
    newton_iters: int
    linear: bool = False          # True: the exact a -> 0 limit (no nonlinear solve)
    v: np.ndarray | None = field(default=None, repr=False)   # (N, 2, Nt) state, nodes 0..N-1

    def as_dict(self) -> dict:
        return {"tau": self.tau, "a": self.a, "phase_lag_rad": self.phase_lag_rad,
                "amplitude_ratio": self.amplitude_ratio,
                "harmonic3_rel": float(self.harmonics[2]) if self.harmonics.size > 2 else 0.0,
                "du_top_rel": self.du_top_rel, "spectral_tail": self.spectral_tail,
                "nt": self.nt, "n_cells": self.n_cells, "newton_iters": self.newton_iters,
                "linear": self.linear}


def _closest_branch(raw: float, ref: float) -> float:
    return raw + 2.0 * math.pi * round((ref - raw) / (2.0 * math.pi))


def _scaled_law(theta_deg, mu_s, mu_2):
    tan_t = math.tan(math.radians(theta_deg))
    lo, hi = math.degrees(math.atan(mu_s)), math.degrees(math.atan(mu_2))
    if not (lo < theta_deg < hi):
        raise InputError("theta", theta_deg, f"{lo:.3f} < theta < {hi:.3f} deg for mu_s = {mu_s:g}, "
                         f"mu_2 = {mu_2:g}", "no steady flow outside atan(mu_s) < theta < atan(mu_2)")
    q = (mu_2 - tan_t) / (tan_t - mu_s)
    return tan_t, q


def _initial_state(grid, tau, a, nt):
    phase = 2.0 * np.pi * np.arange(nt) / nt
    U = linear_periodic(grid, tau)
    vx = np.real(1j * a * U[:-1, None] * np.exp(1j * phase)[None, :])
    vy = np.repeat(bagnold(grid)[:-1, None], nt, axis=1)
    return np.stack([vx, vy], axis=1)


def _base(a, nt):
    phase = 2.0 * np.pi * np.arange(nt) / nt
    return np.stack([-a * np.sin(phase), np.zeros(nt)])


def _resample(v, nt_new):
    """Trigonometric interpolation of a (N, 2, nt) periodic state onto nt_new points."""
    nt = v.shape[2]
    if nt == nt_new:
        return v.copy()
    c = np.fft.rfft(v, axis=2) / nt
    m = min(c.shape[2], nt_new // 2 + 1)
    c2 = np.zeros(v.shape[:2] + (nt_new // 2 + 1,), dtype=complex)
    c2[..., :m] = c[..., :m]
    c2[..., min(nt, nt_new) // 2] = 0.0            # Nyquist of the coarser set
    return np.fft.irfft(c2 * nt_new, n=nt_new, axis=2)


def _newton(v, vb, D, grid, law, a, rtol, max_iter, step_fn):
    mu_s, mu_2, tan_t, q, eps = law
    ax = max(a, 1e-300)

    def merit(w):
        if step_fn is _newton_step_nb:
            c = np.ascontiguousarray
            return float(periodic_kernels()[1](c(w, dtype=float), c(vb, dtype=float), c(D, dtype=float),
                                       c(grid.hf), c(grid.sf), c(grid.vol), float(mu_s), float(mu_2),
                                       float(tan_t), float(q), float(eps), float(ax)))
        R, _ = _residual_np(w, vb, D, grid, mu_s, mu_2, tan_t, q, eps)
        if not np.all(np.isfinite(R)):
            return math.inf
        return float(np.max(np.abs(R[:, 0])) / ax + np.max(np.abs(R[:, 1])))

    f0 = merit(v)
    e_prev = math.inf
    for it in range(1, max_iter + 1):
        dv, _ = step_fn(v, vb, D, grid, mu_s, mu_2, tan_t, q, eps)
        if not np.all(np.isfinite(dv)):
            return v, it, False
        lam = 1.0
        for _ in range(12):
            w = v + lam * dv
            # keep the downhill shear strictly negative (|gamma_dot| > 0, the physical branch)
            vyf = np.concatenate([w[:, 1], np.zeros((1, w.shape[2]))], axis=0)
            ok = np.all(np.diff(vyf, axis=0) < 0.0)
            f1 = merit(w) if ok else math.inf
            if f1 < (1.0 - 1e-4 * lam) * f0 or f1 < 1e-12:
                break
            lam *= 0.5
        else:
            return v, it, False
        v, f0 = w, f1
        e = max(float(np.max(np.abs(dv[:, 0]))) / ax, float(np.max(np.abs(dv[:, 1]))))
        # quadratic convergence: after a full step of size e the error is ~ e^2 (checked by the
        # contraction of the previous step), so stop at e <= sqrt(rtol) once contraction is seen
        if lam == 1.0 and (e <= rtol or (e <= math.sqrt(rtol) and e <= 0.1 * e_prev)):
            return v, it, True
        e_prev = e if lam == 1.0 else math.inf
    return v, max_iter, False


def _postprocess(v, grid, tau, a, nt, iters):
    vb = _base(a, nt)
    cs = np.fft.rfft(v[0, 0]) / nt
    cb = np.fft.rfft(vb[0]) / nt
    R = cs[1] / cb[1]
    from .linear import branch_guess
    dphi = _closest_branch(-math.atan2(R.imag, R.real), float(branch_guess(tau)))
    harm = np.abs(cs[1:nt // 2]) / abs(cs[1])
    nmax = (nt // 2 - 1) if (nt // 2 - 1) % 2 else (nt // 2 - 2)   # highest resolved odd harmonic
    tail = float(harm[nmax - 1]) if nmax >= 3 else 1.0
    vy0 = bagnold(grid)[0]
    du = float(np.mean(v[0, 1]) / vy0 - 1.0)
    return PeriodicResult(float(tau), float(a), float(dphi), float(abs(R)), harm, du,
                          tail, nt, grid.n_cells, iters, False, v)


def solve_periodic(theta_deg: float, mu_s: float, mu_2: float, tau: float, a: float,
                   n_cells: int | str = "auto", nt: int | str = 8, backend: str = "numba",
                   rtol: float = 1e-9, max_iter: int = 40, guess: np.ndarray | None = None,
                   phase_tol: float = 1e-5, eps: float = 1e-12,
                   grid: Grid | None = None) -> PeriodicResult:
    """Periodic state of the scaled problem (depends on theta, mu_s, mu_2, tau, a only).

    tau = t_eta f (0 < tau <= 100), a = base velocity amplitude / u_top (0 <= a <= 10).
    n_cells: grid cells, or "auto" (default: cells_for_tau(tau, a), the time-domain solver's rule;
    ignored when ``grid`` is given).
    nt: collocation times per period (even) or "auto" (double until delta_phi changes
    < phase_tol or the spectral tail < 1e-7). backend "numba" | "numpy" (the twin). Raises ConvergenceError (never NaN).
    """
    tau = check_range("tau", tau, 0.0, 100.0)
    a = check_range("a", a, 0.0, 10.0, lo_open=False, unit="of u_top")
    tan_t, q = _scaled_law(theta_deg, mu_s, mu_2)
    if backend not in ("numba", "numpy"):
        raise InputError("backend", backend, "'numba' or 'numpy'")
    grid = grid or make_grid(resolve_cells(n_cells, tau, a))
    if a == 0.0:
        from .linear import phase_lag
        U0 = linear_periodic(grid, tau)[0]
        return PeriodicResult(tau, 0.0, _closest_branch(-math.atan2(U0.imag, U0.real),
                              float(phase_lag(tau))), float(abs(U0)), np.array([1.0]), 0.0, 0.0,
                              0, grid.n_cells, 0, True, None)
    if nt == "auto":
        nt0 = 8 if a <= 0.3 else (16 if a <= 1.0 else 32)
        prev = solve_periodic(theta_deg, mu_s, mu_2, tau, a, nt=nt0, backend=backend, rtol=rtol,
                              max_iter=max_iter, guess=guess, eps=eps, grid=grid)
        while True:
            nxt = solve_periodic(theta_deg, mu_s, mu_2, tau, a, nt=2 * prev.nt, backend=backend,
                                 rtol=rtol, max_iter=max_iter, guess=_resample(prev.v, 2 * prev.nt),
                                 eps=eps, grid=grid)
            if abs(nxt.phase_lag_rad - prev.phase_lag_rad) < phase_tol or nxt.spectral_tail < 1e-7:
                return nxt
            if nxt.nt >= 128:
                raise ConvergenceError(f"harmonic balance not converged in Nt up to 128 at tau = "
                                       f"{tau:g}, a = {a:g}: delta_phi still changes by "
                                       f"{abs(nxt.phase_lag_rad - prev.phase_lag_rad):.2e} rad")
            prev = nxt
    nt = int(nt)
    if nt < 4 or nt % 2:
        raise InputError("nt", nt, "an even integer >= 4, or 'auto'")
    step_fn = _newton_step_nb if backend == "numba" else _newton_step_np
    D = fourier_diff_matrix(nt, 1.0 / tau)
    law = (float(mu_s), float(mu_2), tan_t, q, eps)
    vb = _base(a, nt)
    v0 = _initial_state(grid, tau, a, nt) if guess is None else _resample(np.asarray(guess, float), nt)
    total = 0
    v, it, ok = _newton(v0, vb, D, grid, law, a, rtol, max_iter, step_fn)
    total += it
    if not ok and guess is not None:        # a poor guess: restart from the linear state
        v, it, ok = _newton(_initial_state(grid, tau, a, nt), vb, D, grid, law, a, rtol,
                            max_iter, step_fn)
        total += it
    for k in (4, 16):                        # continuation in amplitude
        if ok:
            break
        v = _initial_state(grid, tau, a / k, nt)
        for j in range(1, k + 1):
            aj = a * j / k
            if j > 1:
                v = v.copy()
                v[:, 0] *= j / (j - 1.0)     # rescale the x part to the new amplitude
            v, it, ok = _newton(v, _base(aj, nt), D, grid, law, aj, rtol, max_iter, step_fn)
            total += it
            if not ok:
                break
    if not ok:
        raise ConvergenceError(f"harmonic balance Newton did not converge at theta = {theta_deg:g}, "
                               f"mu_s = {mu_s:g}, mu_2 = {mu_2:g}, tau = {tau:g}, a = {a:g} "
                               f"(Nt = {nt}, N = {grid.n_cells}) even with amplitude continuation")
    res = _postprocess(v, grid, tau, a, nt, total)
    if not (math.isfinite(res.phase_lag_rad) and math.isfinite(res.du_top_rel)):
        raise ConvergenceError(f"non-finite periodic state at tau = {tau:g}, a = {a:g}")
    return res


def periodic_response(layer, forcing, n_cells: int | str = "auto", nt: int | str = 8,
                      backend: str = "numba", **kw) -> dict:
    """Physical front end: LayerParams + BaseOscillation -> dict with f, tau, phase_lag_rad, ..."""
    tau = float(layer.tau(forcing.f))
    a = forcing.ratio_to_utop(layer)
    r = solve_periodic(layer.theta_deg, layer.mu_s, layer.mu_2, tau, a, n_cells=n_cells, nt=nt,
                       backend=backend, **kw)
    d = r.as_dict()
    d.update(f=float(forcing.f), t_eta=layer.t_eta, u_top=layer.u_top,
             du_top=r.du_top_rel * layer.u_top)
    return d


# ---------------------------------------------------------------------------------------------
# superposed sinusoids over the common period
# ---------------------------------------------------------------------------------------------
@dataclass
class SuperposedPeriodic:
    """Periodic state under b = sum_k -a_k sin(n_k 2 pi tau0 t' + phase_k) (scaled, common period
    1/tau0). Per component k: phase lag, amplitude ratio, third harmonic, depth profiles."""

    tau0: float
    harmonics_n: tuple
    a: tuple
    phase_lag_rad: list
    amplitude_ratio: list
    harmonic3_rel: list
    lag_profiles: list
    amp_profiles: list
    du_top_rel: float
    spectral_tail: float
    nt: int
    n_cells: int
    newton_iters: int
    s_nodes: np.ndarray | None = field(default=None, repr=False)
    v: np.ndarray | None = field(default=None, repr=False)


def _base_superposed(amps, ns, phases, nt):
    th = 2.0 * np.pi * np.arange(nt) / nt
    bx = np.zeros(nt)
    for a_, n_, p_ in zip(amps, ns, phases):
        bx -= a_ * np.sin(n_ * th + p_)
    return np.stack([bx, np.zeros(nt)])


def _initial_superposed(grid, tau0, amps, ns, phases, nt):
    th = 2.0 * np.pi * np.arange(nt) / nt
    vx = np.zeros((grid.n_cells, nt))
    for a_, n_, p_ in zip(amps, ns, phases):
        U = linear_periodic(grid, n_ * tau0)
        vx += np.real(1j * a_ * U[:-1, None] * np.exp(1j * (n_ * th + p_))[None, :])
    vy = np.repeat(bagnold(grid)[:-1, None], nt, axis=1)
    return np.stack([vx, vy], axis=1)


def solve_periodic_superposed(theta_deg: float, mu_s: float, mu_2: float, tau0: float, ns, amps,
                              phases=None, n_cells: int | str = "auto", nt: int | str = "auto",
                              backend: str = "numba", rtol: float = 1e-9, max_iter: int = 40,
                              phase_tol: float = 1e-5, eps: float = 1e-12,
                              grid: Grid | None = None) -> SuperposedPeriodic:
    """Harmonic balance over the common period for a superposition of sinusoids n_k tau0.

    n_cells "auto": the largest cells_for_tau(n_k tau0, sum a) over the components (the summed
    amplitude sets the nonlinearity). nt "auto": 8 (16 above a sum of 0.3, 32 above 1) collocation
    times per period of the fastest sinusoid, doubled until every component's delta_phi moves
    < phase_tol or the spectral tail is < 1e-7 (at most 256). Raises ConvergenceError (never NaN)."""
    tau0 = check_range("tau0", tau0, 0.0, 100.0)
    ns = tuple(int(n) for n in ns)
    amps = tuple(float(check_range(f"a[{k}]", a_, 0.0, 10.0, unit="of u_top")) for k, a_ in enumerate(amps))
    phases = tuple(0.0 for _ in ns) if phases is None else tuple(float(p) for p in phases)
    if not (1 <= len(ns) == len(amps) == len(phases) <= 8) or min(ns) < 1 or len(set(ns)) != len(ns):
        raise InputError("harmonics", ns, "1..8 distinct positive integers, one amplitude and phase each")
    if max(ns) * tau0 > 100.0:
        raise InputError("tau", max(ns) * tau0, "tau <= 100 for every component")
    tan_t, q = _scaled_law(theta_deg, mu_s, mu_2)
    if backend not in ("numba", "numpy"):
        raise InputError("backend", backend, "'numba' or 'numpy'")
    asum = float(sum(amps))
    if grid is None:
        n = max(resolve_cells(n_cells, n_ * tau0, asum) for n_ in ns)
        grid = make_grid(n)
    nmax = max(ns)
    if nt == "auto":
        per = 8 if asum <= 0.3 else (16 if asum <= 1.0 else 32)
        cur = nmax * per
        cur += cur % 2
        prev = solve_periodic_superposed(theta_deg, mu_s, mu_2, tau0, ns, amps, phases, nt=cur,
                                         backend=backend, rtol=rtol, max_iter=max_iter, eps=eps,
                                         grid=grid)
        while prev.spectral_tail >= 1e-7:
            if 2 * prev.nt > 256:
                raise ConvergenceError(f"harmonic balance not converged in Nt up to 256 (spectral "
                                       f"tail {prev.spectral_tail:.2e}) at tau0 = {tau0:g}, n = {ns}")
            nxt = solve_periodic_superposed(theta_deg, mu_s, mu_2, tau0, ns, amps, phases,
                                            nt=2 * prev.nt, backend=backend, rtol=rtol,
                                            max_iter=max_iter, eps=eps, grid=grid)
            if max(abs(x - y) for x, y in zip(nxt.phase_lag_rad, prev.phase_lag_rad)) < phase_tol:
                return nxt
            prev = nxt
        return prev
    nt = int(nt)
    if nt < 2 * nmax + 2 or nt % 2:
        raise InputError("nt", nt, f"an even integer >= {2 * nmax + 2} (the fastest sinusoid is "
                         f"harmonic {nmax} of the common period), or 'auto'")
    step_fn = _newton_step_nb if backend == "numba" else _newton_step_np
    D = fourier_diff_matrix(nt, 1.0 / tau0)
    law = (float(mu_s), float(mu_2), tan_t, q, eps)
    amin = min(a_ for a_ in amps)
    if amin <= 0:
        raise InputError("a", amps, "every amplitude > 0 (the phase is undefined at zero amplitude)")
    vb = _base_superposed(amps, ns, phases, nt)
    v, total, ok = None, 0, False
    for k in (1, 4, 16):                       # continuation in amplitude when a run fails
        v = _initial_superposed(grid, tau0, [a_ / k for a_ in amps], ns, phases, nt)
        for j in range(1, k + 1):
            sc = j / k
            if j > 1:
                v = v.copy()
                v[:, 0] *= j / (j - 1.0)
            v, it, ok = _newton(v, _base_superposed([a_ * sc for a_ in amps], ns, phases, nt), D, grid,
                                law, amin * sc, rtol, max_iter, step_fn)
            total += it
            if not ok:
                break
        if ok:
            break
    if not ok:
        raise ConvergenceError(f"harmonic balance Newton did not converge for the superposition "
                               f"n = {ns}, a = {amps} at tau0 = {tau0:g} (Nt = {nt}, N = {grid.n_cells})")
    from .linear import branch_guess
    cn = np.fft.rfft(v[:, 0], axis=1) / nt          # (N, nt/2+1): u_x at every node
    cb = np.fft.rfft(vb[0]) / nt
    lags, ratios, h3, lprof, aprof = [], [], [], [], []
    for n_ in ns:
        rel = np.concatenate([cn[:, n_] / cb[n_], [1.0 + 0j]])
        prof = -np.unwrap(np.angle(rel[::-1]))[::-1]
        raw = float(prof[0])
        lag = _closest_branch(raw, float(branch_guess(n_ * tau0)))
        lags.append(lag)
        ratios.append(float(abs(rel[0])))
        h3.append(float(abs(cn[0, 3 * n_]) / abs(cn[0, n_])) if 3 * n_ < nt // 2 else float("nan"))
        lprof.append(prof + (lag - raw))
        aprof.append(np.abs(rel))
    top = np.abs(cn[0, 1:nt // 2])
    hi = top[max(0, int(0.75 * (nt // 2 - 1))):]
    tail = float(hi.max() / max(abs(cn[0, n_]) for n_ in ns)) if hi.size else 1.0
    du = float(np.mean(v[0, 1]) / bagnold(grid)[0] - 1.0)
    if not all(math.isfinite(x) for x in lags + [du]):
        raise ConvergenceError(f"non-finite periodic state at tau0 = {tau0:g}, n = {ns}")
    return SuperposedPeriodic(float(tau0), ns, amps, lags, ratios, h3, lprof, aprof, du, tail, nt,
                              grid.n_cells, total, grid.s.copy(), v)
