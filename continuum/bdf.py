"""Implicit BDF time stepping of the scaled layer to its periodic steady state, and harmonic analysis.

    dv/dt' = R(v; b(t')),   b(t') = -a sin(w t' + phase)   (continuum.discretize; w = 2 pi tau)

Method
------
* Fixed step dt = T/M (M steps per period T = 2 pi / w), BDF of order k <= 4:
  v_n - sum_j alpha_kj v_{n-j} = beta_k dt R(v_n, t_n); Newton on the 2x2 block-tridiagonal
  matrix I - beta dt dR/dv (numba block Thomas; numpy twin: banded LAPACK), predictor = polynomial
  extrapolation of the history, stop when max|dv| < newton_rtol * min(a, 1) (1e-7) (scaled with the
  amplitude, or the small-amplitude phase never settles). A step whose Newton does not converge in
  ``newton_maxit`` iterations (or produces a non-finite value) raises SolverError: never a NaN.
* Start (``start="linear"``, default): v_y = discrete steady (Bagnold) state; v_x and the BDF
  history = the exact periodic solution of the BDF-discretised LINEARISED problem
  (v_x,n = Re(X z^n), z = e^{i w dt}, (rho(z)/(beta dt) - J_xx) X = dR_x/db * B, B = i a e^{i phase}),
  so the full order is used from the first step and, at small amplitude, the first period is
  already periodic to O(a^2). ``start="rest"``: v_x = 0, orders 1, 2, 3, 4 on the first steps.
* Each period the kernel accumulates the discrete Fourier coefficients c_k = (2/M) sum v_n e^{-ikwt_n}
  (c_0 = mean) at every node; :func:`analyse` turns them into the phase lag (first harmonic,
  unwrapped along depth from the base; lag positive), amplitude ratio, harmonic content and the
  mean surface velocity.
* Periodic steady state: the solver compares consecutive periods (phase lag, log amplitude ratio,
  mean surface speed); with d_p the change at period p and rho = d_p/d_{p-1} (geometric decay of the
  slowest mode: u_x ~ e^{-1.96 t'}, the mean flow much slower), the distance to the limit is
  estimated as d_p/(1 - rho); converged when that is below the tolerance for every monitored
  quantity (or d_p < tol/10 with no measurable decay). ``max_periods`` reached: ``on_fail="raise"``
  -> SolverError, ``"warn"`` -> RuntimeWarning and converged=False.
* Slow mode: from three consecutive end-of-period states (the periodic part cancels) the decay
  factor rho of a dominant slow mode is measured (collinear differences, cos > 0.999) and used as a
  lower bound of the decay rate in the tail test. ``accelerate=True`` (opt-in) also jumps the whole
  BDF history to the limit of that geometric tail once rho is stable, then judges periodicity on the
  periods after the last jump only (>= 6, tolerances / 5): 3-10x fewer periods at finite amplitude,
  agreement with the plain run / harmonic balance to <= 5e-5 rad on the cases of SOLVER.md.

Public API: ``integrate_periodic(grid, co, a, omega, ...) -> PeriodicSolution``, ``analyse``,
``SolverError``, ``BDF_ALPHA``, ``BDF_BETA``, ``linear_periodic_history``.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from . import discretize as D

BDF_ALPHA = np.array([[1.0, 0.0, 0.0, 0.0],
                      [4.0 / 3.0, -1.0 / 3.0, 0.0, 0.0],
                      [18.0 / 11.0, -9.0 / 11.0, 2.0 / 11.0, 0.0],
                      [48.0 / 25.0, -36.0 / 25.0, 16.0 / 25.0, -3.0 / 25.0]])
BDF_BETA = np.array([1.0, 2.0 / 3.0, 6.0 / 11.0, 12.0 / 25.0])
# predictor: extrapolation from the last k values (k = 1..4)
EXTRAP = np.array([[1.0, 0.0, 0.0, 0.0],
                   [2.0, -1.0, 0.0, 0.0],
                   [3.0, -3.0, 1.0, 0.0],
                   [4.0, -6.0, 4.0, -1.0]])


class SolverError(RuntimeError):
    """The time-domain solver failed (Newton divergence, non-finite state, no periodic state)."""


# ---- numba kernel: one period ---------------------------------------------------------------
@nb.njit(cache=True)
def _refresh_k(v, b, sf, ds, vol, ms, dm, q, eps2, bdt, lo, di, up, db):
    """Jacobian at v -> factorised iteration matrix I - bdt dR/dv (in lo, di, up)."""
    n = v.shape[0]
    D._jacobian_k(v, b, sf, ds, vol, ms, dm, q, eps2, lo, di, up, db)
    for i in range(n):
        for a in range(2):
            for c in range(2):
                lo[i, a, c] = -bdt * lo[i, a, c]
                up[i, a, c] = -bdt * up[i, a, c]
                di[i, a, c] = -bdt * di[i, a, c]
            di[i, a, a] += 1.0
    D._block_factor_k(lo, di, up)


@nb.njit(cache=True)
def _residual_pre_k(v, b, cr, cf, iv, e2d, ms, dm, q, R):
    """_residual_k with per-face factors precomputed: cr = (2/3)/(ds sqrt(sf)), cf = 1.5 sf,
    iv = 1/vol, e2d = eps^2 ds^2 (same arithmetic up to round-off)."""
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
        Gd = math.sqrt(dy * dy + dx * dx + e2d[j])
        r = cr[j] * Gd
        c = cf[j] * (ms + dm * r / (r + q)) / Gd
        fy = c * dy
        fx = c * dx
        R[j, 0] = (fy - fy_prev) * iv[j] + 1.5
        R[j, 1] = (fx - fx_prev) * iv[j]
        fy_prev = fy
        fx_prev = fx


@nb.njit(cache=True)
def _period_k(hist, nhist, max_order, t0, dt, M, bom, bamp, bph, sf, ds, vol,
              ms, dm, q, eps2, tol, maxit, alpha, beta, extrap, lo, di, up, fstate, wk, nfull, fc, fs):
    """Advance M BDF steps from t0 (hist[0] = newest state). Returns (status, nhist, iters, maxits).

    Base law b(t) = sum_k -bamp[k] sin(bom[k] t + bph[k]) (superposed sinusoids).
    fc/fs rows kk are Fourier sums at the angular frequencies wk[kk] (rows < nfull at every node,
    the others at the surface only).

    Newton with the factorised iteration matrix (lo, di, up) kept across steps and periods:
    fstate[0] = the beta*dt it was built with (0 = none), fstate[1] counts refreshes. It is rebuilt
    at the current iterate when beta*dt changes or the contraction rate exceeds 0.1 (so a hard
    step falls back to full Newton).
    status 0 = ok, k > 0 = Newton failed at step k. fc/fs (K+1, n+1, 2) receive
    sum_n v_n cos(wk t_n), sum_n v_n sin(wk t_n) over the M new states (row n = the base).
    """
    n = hist.shape[1]
    nc = bom.shape[0]
    nh = fc.shape[0]
    R = np.empty((n, 2))
    db = np.empty((n, 2))
    rhs = np.empty((n, 2))
    v = np.empty((n, 2))
    x = np.empty((n, 2))
    xl = np.zeros((n, 2))
    cr = np.empty(n); cf = np.empty(n); iv = np.empty(n); e2d = np.empty(n)
    for j in range(n):
        cr[j] = (2.0 / 3.0) / (ds[j] * math.sqrt(sf[j]))
        cf[j] = 1.5 * sf[j]
        iv[j] = 1.0 / vol[j]
        e2d[j] = eps2 * ds[j] * ds[j]
    fc[:] = 0.0
    fs[:] = 0.0
    iters = 0
    maxits = 0
    for step in range(1, M + 1):
        t = t0 + step * dt
        b = 0.0
        for kc in range(nc):
            b -= bamp[kc] * math.sin(bom[kc] * t + bph[kc])
        k = min(max_order, nhist)
        ke = min(4, nhist)
        bdt = beta[k - 1] * dt
        for i in range(n):
            for c in range(2):
                s0 = 0.0
                s1 = 0.0
                for jj in range(k):
                    s0 += alpha[k - 1, jj] * hist[jj, i, c]
                for jj in range(ke):
                    s1 += extrap[ke - 1, jj] * hist[jj, i, c]
                rhs[i, c] = s0
                v[i, c] = s1
        if fstate[0] != bdt:
            _refresh_k(v, b, sf, ds, vol, ms, dm, q, eps2, bdt, lo, di, up, db)
            fstate[0] = bdt
            fstate[1] += 1.0
        ok = False
        errp = 0.0
        gprev = 1e300
        lam = 1.0
        nback = 0
        it = 0
        while it < maxit:
            _residual_pre_k(v, b, cr, cf, iv, e2d, ms, dm, q, R)
            gn = 0.0
            for i in range(n):
                for a in range(2):
                    x[i, a] = v[i, a] - rhs[i, a] - bdt * R[i, a]
                    e = abs(x[i, a])
                    if not (e <= gn):
                        gn = e if e == e else 1e300
            if gn > gprev and nback < 8:
                # the last update raised the nonlinear residual: halve it (backtracking)
                lam *= 0.5
                for i in range(n):
                    for a in range(2):
                        v[i, a] += lam * xl[i, a]
                nback += 1
                continue
            gprev = gn
            nback = 0
            lam = 1.0
            D._block_subst_k(lo, di, up, x)
            err = 0.0
            for i in range(n):
                for a in range(2):
                    v[i, a] -= x[i, a]
                    xl[i, a] = x[i, a]
                    e = abs(x[i, a])
                    if not (e <= err):          # NaN-safe max
                        err = e if e == e else 1e300
            iters += 1
            it += 1
            if err >= 1e300:
                break
            # converged: |dv| < tol, or the contraction-rate estimate of the remaining error is
            th = err / errp if it > 1 else 1.0
            if err < tol or (th < 0.5 and th / (1.0 - th) * err < tol):
                ok = True
                if it > maxits:
                    maxits = it
                break
            if it > 1 and (err > 0.1 * errp or it >= 4):   # slow contraction: Jacobian at this iterate
                _refresh_k(v, b, sf, ds, vol, ms, dm, q, eps2, bdt, lo, di, up, db)
                fstate[1] += 1.0
            errp = err
        if not ok:
            fstate[0] = 0.0
            return step, nhist, iters, maxit
        for jj in range(3, 0, -1):
            for i in range(n):
                for c in range(2):
                    hist[jj, i, c] = hist[jj - 1, i, c]
        for i in range(n):
            for c in range(2):
                hist[0, i, c] = v[i, c]
        nhist = min(nhist + 1, 4)
        for kk in range(nh):
            ck = math.cos(wk[kk] * t)
            sk = math.sin(wk[kk] * t)
            if kk < nfull:      # mean and first harmonics at every node; higher ones at the surface
                for i in range(n):
                    for c in range(2):
                        fc[kk, i, c] += v[i, c] * ck
                        fs[kk, i, c] += v[i, c] * sk
            else:
                for c in range(2):
                    fc[kk, 0, c] += v[0, c] * ck
                    fs[kk, 0, c] += v[0, c] * sk
            fc[kk, n, 1] += b * ck
            fs[kk, n, 1] += b * sk
    return 0, nhist, iters, maxits


_KERNELS: dict = {}


def _kernels():
    """(period, start): the ahead-of-time build of _period_k/_start_k when it matches the current
    source (continuum.aot: no numba set-up on a fresh process's first call), else the JIT ones."""
    k = _KERNELS.get("k")
    if k is None:
        from . import aot
        mod = aot.load()
        k = (mod.period_k, mod.start_k) if mod is not None else (_period_k, _start_k)
        _KERNELS["k"] = k
    return k


class _NpFactor:
    """State of the numpy twin's iteration matrix (mirrors lo/di/up + fstate of the kernel)."""
    def __init__(self):
        self.fac = None
        self.bdt = 0.0
        self.refreshes = 0


def _refresh_np(v, b, grid, co, bdt, st):
    lo, di, up, _db = D.jacobian(v, b, grid, co)
    st.fac = D.block_factor(-bdt * lo, np.eye(2)[None] - bdt * di, -bdt * up)
    st.bdt = bdt
    st.refreshes += 1


def _period_np(hist, nhist, max_order, t0, dt, M, bom, bamp, bph, grid, co, tol, maxit, st, wk, nfull,
               fc, fs):
    """numpy twin of _period_k: the same algorithm with the numpy residual/jacobian and LAPACK."""
    n = grid.n
    fc[:], fs[:] = 0.0, 0.0
    iters = maxits = 0
    for step in range(1, M + 1):
        t = t0 + step * dt
        b = float(-np.sum(bamp * np.sin(bom * t + bph)))
        k, ke = min(max_order, nhist), min(4, nhist)
        bdt = BDF_BETA[k - 1] * dt
        rhs = np.tensordot(BDF_ALPHA[k - 1, :k], hist[:k], axes=1)
        v = np.tensordot(EXTRAP[ke - 1, :ke], hist[:ke], axes=1)
        if st.bdt != bdt:
            _refresh_np(v, b, grid, co, bdt, st)
        ok = False
        errp = 0.0
        gprev = 1e300
        lam = 1.0
        nback = 0
        it = 0
        xl = np.zeros((n, 2))
        while it < maxit:
            R = D.residual(v, b, grid, co)
            G = v - rhs - bdt * R
            gn = float(np.max(np.abs(G)))
            if not np.isfinite(gn):
                gn = 1e300
            if gn > gprev and nback < 8:
                lam *= 0.5
                v = v + lam * xl
                nback += 1
                continue
            gprev = gn
            nback = 0
            lam = 1.0
            x = D.block_factor_solve(st.fac, G)
            v = v - x
            xl = x
            iters += 1
            it += 1
            err = float(np.max(np.abs(x)))
            if not np.isfinite(err):
                break
            th = err / errp if it > 1 else 1.0
            if err < tol or (th < 0.5 and th / (1.0 - th) * err < tol):
                ok = True
                maxits = max(maxits, it)
                break
            if it > 1 and (err > 0.1 * errp or it >= 4):
                _refresh_np(v, b, grid, co, bdt, st)
            errp = err
        if not ok:
            st.bdt = 0.0
            return step, nhist, iters, maxit
        hist[1:] = hist[:-1].copy()
        hist[0] = v
        nhist = min(nhist + 1, 4)
        ck = np.cos(wk * t)
        sk = np.sin(wk * t)
        fc[:nfull, :n] += ck[:nfull, None, None] * v[None]
        fs[:nfull, :n] += sk[:nfull, None, None] * v[None]
        fc[nfull:, 0] += ck[nfull:, None] * v[0][None]
        fs[nfull:, 0] += sk[nfull:, None] * v[0][None]
        fc[:, n, 1] += b * ck
        fs[:, n, 1] += b * sk
    return 0, nhist, iters, maxits


# ---- start -------------------------------------------------------------------------------------
tri_c = D.tri_c


@nb.njit(cache=True)
def _start_k(vy0, sig, B, Mq, sf, ds, vol, ms, dm, q, eps2, rounds, mean_flow):
    """numba twin of the numpy path of linear_periodic_history: returns (v_y, X)."""
    n = vy0.shape[0]
    v0 = np.zeros((n, 2))
    lo = np.zeros((n, 2, 2)); di = np.zeros((n, 2, 2)); up = np.zeros((n, 2, 2)); db = np.zeros((n, 2))
    tl = np.empty(n, dtype=np.complex128); td = np.empty(n, dtype=np.complex128)
    tu = np.empty(n, dtype=np.complex128); tr = np.empty(n, dtype=np.complex128)
    yl = np.empty(n, dtype=np.complex128); yd = np.empty(n, dtype=np.complex128)
    yu = np.empty(n, dtype=np.complex128)
    for i in range(n):
        v0[i, 0] = vy0[i]
    D._jacobian_k(v0, 0.0, sf, ds, vol, ms, dm, q, eps2, lo, di, up, db)
    for i in range(n):
        yl[i] = lo[i, 0, 0]; yd[i] = di[i, 0, 0]; yu[i] = up[i, 0, 0]
    vy = vy0.copy()
    X = np.zeros(n, dtype=np.complex128)
    R = np.empty((n, 2))
    vv = np.empty((n, 2))
    nr = rounds if mean_flow else 1
    for rnd in range(nr + (1 if mean_flow else 0)):
        for i in range(n):
            v0[i, 0] = vy[i]
            v0[i, 1] = 0.0
        D._jacobian_k(v0, 0.0, sf, ds, vol, ms, dm, q, eps2, lo, di, up, db)
        for i in range(n):
            tl[i] = -lo[i, 1, 1]; td[i] = sig - di[i, 1, 1]; tu[i] = -up[i, 1, 1]
            tr[i] = db[i, 1] * B
        X = tri_c(tl, td, tu, tr)
        if (not mean_flow) or rnd == nr:
            break
        ry = np.zeros(n, dtype=np.complex128)
        for m in range(Mq):
            e = np.exp(1j * (2.0 * np.pi * m / Mq))
            for i in range(n):
                vv[i, 0] = vy[i]
                vv[i, 1] = (X[i] * e).real
            D._residual_k(vv, (B * e).real, sf, ds, vol, ms, dm, q, eps2, R)
            for i in range(n):
                ry[i] += R[i, 0]
        for i in range(n):
            ry[i] /= Mq
        dv = tri_c(yl, yd, yu, ry)
        for i in range(n):
            vy[i] -= dv[i].real
    return vy, X


def linear_periodic_history(grid, co, vy_nodes, a, omega, phase, dt, order, mean_flow=True, rounds=2,
                            backend="numpy", harmonics=None):
    """History (4, n, 2) at t = 0, -dt, -2dt, -3dt: v_x the periodic solution of the BDF(order)-
    discretised problem linearised about v_y (see module docstring); with ``mean_flow`` the v_y of the
    history gets the second-order mean-flow correction J_yy dv_y = -<R_y(v_y, v_x(t))>_period (the
    oscillation's shear speeds up the mean downhill flow), ``rounds`` times, and v_x is recomputed
    about the corrected v_y. backend "numba" = kernel _start_k, "numpy" = this function's twin.

    Superposed base law: ``a``, ``omega``, ``phase`` may be sequences (one entry per sinusoid) and
    ``harmonics`` the integers n_k with omega_k = n_k omega_0; the linear solutions superpose and the
    mean-flow average runs over the common period 2 pi/omega_0 (numpy path for more than one
    sinusoid: a one-off cost per solve)."""
    n = grid.n
    amps = np.atleast_1d(np.asarray(a, float))
    oms = np.atleast_1d(np.asarray(omega, float))
    phs = np.atleast_1d(np.asarray(phase, float)) * np.ones_like(amps)
    ns = np.ones(1, int) if harmonics is None else np.atleast_1d(np.asarray(harmonics, int))
    k = order
    zs = np.exp(1j * oms * dt)
    sigs = np.array([(1.0 - sum(BDF_ALPHA[k - 1, j] * z ** (-(j + 1)) for j in range(k))) /
                     (BDF_BETA[k - 1] * dt) for z in zs])
    Bs = 1j * amps * np.exp(1j * phs)
    vy0 = np.asarray(vy_nodes, float)[:-1].copy()
    om0 = float(oms[0] / ns[0])
    Mq = max(16, int(round(2 * math.pi / (om0 * dt))))
    if backend == "numba" and amps.size == 1:
        sf, ds, vol = grid.arrays()
        ms, dm, q, eps2 = (float(x) for x in co.tuple())
        vy, X = _kernels()[1](np.ascontiguousarray(vy0), complex(sigs[0]), complex(Bs[0]), int(Mq),
                              sf, ds, vol, ms, dm, q, eps2, int(rounds), bool(mean_flow))
        Xs = [X]
    else:
        from scipy.linalg import solve_banded

        def tri(lo, di, up, rhs):
            ab = np.zeros((3, n), dtype=complex)
            ab[0, 1:], ab[1], ab[2, :-1] = up[:-1], di, lo[1:]
            return solve_banded((1, 1), ab, rhs)

        def x_about(vy):
            lo, di, up, db = D.jacobian(np.column_stack([vy, np.zeros(n)]), 0.0, grid, co)
            return [tri(-lo[:, 1, 1], sg - di[:, 1, 1], -up[:, 1, 1], db[:, 1] * B)
                    for sg, B in zip(sigs, Bs)]

        vy = vy0.copy()
        Xs = x_about(vy)
        if mean_flow:
            lo0, di0, up0, _ = D.jacobian(np.column_stack([vy0, np.zeros(n)]), 0.0, grid, co)
            for _rnd in range(rounds):
                Ry = np.zeros(n)
                for m in range(Mq):
                    vx = np.zeros(n)
                    bb = 0.0
                    for X, B, nk in zip(Xs, Bs, ns):
                        e = np.exp(2j * math.pi * m * nk / Mq)
                        vx += np.real(X * e)
                        bb += float(np.real(B * e))
                    Ry += D.residual(np.column_stack([vy, vx]), bb, grid, co)[:, 0]
                vy = vy - np.real(tri(lo0[:, 0, 0], di0[:, 0, 0], up0[:, 0, 0], Ry / Mq))
                Xs = x_about(vy)
    hist = np.zeros((4, n, 2))
    for j in range(4):
        hist[j, :, 0] = vy
        hist[j, :, 1] = sum(np.real(X * z ** (-j)) for X, z in zip(Xs, zs))
    return hist


def slow_rate(grid, co, vy_nodes) -> float:
    """Slowest decay rate (per t_eta) of the linearised downhill (mean-flow) problem about v_y:
    smallest eigenvalue of -J_yy (symmetrised with the control volumes). The mean flow of the
    oscillated layer relaxes at about this rate (measured 0.168 at a = 0.1, tau = 1 against 0.164
    here for the reference layer; 0.0095 at atan mu_s + 0.1 deg), so it bounds the geometric tail of
    the periodic-state test from below: the test cannot stop while a slow mode is still creeping."""
    n = grid.n
    v = np.zeros((n, 2))
    v[:, 0] = np.asarray(vy_nodes, float)[:-1]
    lo, di, up, _db = D.jacobian(v, 0.0, grid, co)
    sv = np.sqrt(grid.vol)
    d = -di[:, 0, 0]
    off = -up[:-1, 0, 0] * sv[:-1] / sv[1:]
    return _smallest_eig_spd_tridiag(d, off)


def _smallest_eig_spd_tridiag(d, off, iters=60):
    """Smallest eigenvalue of the symmetric positive definite tridiagonal matrix (d, off) by inverse
    iteration with Rayleigh quotients (the tridiagonal kernel; no scipy on the first call's path;
    checked against scipy.linalg.eigh_tridiagonal in the tests). 0 if it is not positive."""
    n = d.size
    if n == 1:
        return float(d[0]) if d[0] > 0 else 0.0
    lo = np.zeros(n, complex)
    lo[1:] = off
    up = np.zeros(n, complex)
    up[:-1] = off
    dd = np.ascontiguousarray(d, dtype=complex)
    x = np.ones(n, complex) / math.sqrt(n)
    lam = 0.0
    from .periodic import periodic_kernels as _pk
    tri = _pk()[2]
    for _ in range(iters):
        y = tri(lo, dd, up, x)
        nrm = float(np.sqrt(np.sum(np.abs(y) ** 2)))
        if not (nrm > 0 and math.isfinite(nrm)):
            return 0.0
        x = y / nrm
        sx = d * x.real
        sx[:-1] += off * x.real[1:]
        sx[1:] += off * x.real[:-1]
        new = float(np.dot(x.real, sx))
        if abs(new - lam) <= 1e-13 * abs(new):
            lam = new
            break
        lam = new
    return lam if lam > 0 and math.isfinite(lam) else 0.0


# ---- analysis ------------------------------------------------------------------------------
def _quick(fc, fs, M, prev_lag, row=1):
    """(phase lag, amplitude ratio, mean surface v_y) of one period at Fourier row ``row``, the lag
    continued from the previous period's (exact while it changes by < pi per period)."""
    c1s = complex(fc[row, 0, 1], -fs[row, 0, 1])
    c1b = complex(fc[row, -1, 1], -fs[row, -1, 1])
    rel = c1s / c1b
    th = math.atan2(rel.imag, rel.real)                # wrapped -lag
    d = th + prev_lag
    d = (d + math.pi) % (2 * math.pi) - math.pi
    return prev_lag - d, abs(rel), fc[0, 0, 0] / M


def _component(c, row):
    """Lag and amplitude profiles of the u_x response at Fourier row ``row`` (c: coefficients)."""
    cx1 = c[row, :, 1]
    rel = cx1 / cx1[-1]
    ph = np.unwrap(np.angle(rel[::-1]))[::-1]         # 0 at the base, continuous toward the surface
    return -ph, np.abs(rel), abs(cx1[0])


def analyse(fc, fs, M, a, layout=None):
    """Fourier sums of one period -> dict of phase lag, amplitude ratio, harmonics, mean flow.

    c_k = (2/M) sum v_n e^{-i w_k t_n} (c_0: mean = (1/M) sum). Phase lag = arg c1_base - arg c1_surf
    unwrapped node by node from the base; lag positive. ``layout`` (superposed base law):
    {"rows": [row of component k], "harm": {(k, h): row}}; then ``components`` lists each one's
    lag, amplitude ratio, profiles and harmonics (|h-th|/|1st| of surface u_x)."""
    c = (fc - 1j * fs) * (2.0 / M)
    c[0] *= 0.5
    lagprof, ampprof, surf_x1 = _component(c, 1)
    out = {
        "phase_lag_rad": float(lagprof[0]),
        "amplitude_ratio": float(ampprof[0]),
        "mean_vy_surface": float(np.real(c[0, 0, 0])),
        "lag_profile": lagprof,
        "amp_profile": ampprof,
        "cx": c[:, :, 1],
        "cy": c[:, :, 0],
    }
    if layout is None:
        harm = {}
        for kk in range(2, c.shape[0]):
            harm[f"x{kk}_over_x1"] = float(abs(c[kk, 0, 1]) / surf_x1) if surf_x1 > 0 else float("nan")
        for kk in range(1, min(c.shape[0], 4)):
            harm[f"y{kk}_over_utop"] = float(abs(c[kk, 0, 0]))
        out["harmonics"] = harm
        return out
    comps = []
    for k, row in enumerate(layout["rows"]):
        lp, ap, sx = _component(c, row)
        harm = {f"x{h}_over_x1": (float(abs(c[r, 0, 1]) / sx) if sx > 0 else float("nan"))
                for (kk, h), r in sorted(layout["harm"].items()) if kk == k}
        harm["y1_over_utop"] = float(abs(c[row, 0, 0]))
        comps.append({"phase_lag_rad": float(lp[0]), "amplitude_ratio": float(ap[0]),
                      "lag_profile": lp, "amp_profile": ap, "harmonics": harm})
    out["components"] = comps
    out["harmonics"] = comps[0]["harmonics"]
    return out


@dataclass
class PeriodicSolution:
    phase_lag_rad: float
    amplitude_ratio: float
    mean_vy_surface: float            # scaled mean downhill surface velocity (steady discrete ~ 1)
    vy_steady_surface: float          # discrete steady value (reference for the mean-flow change)
    harmonics: dict
    periods: int
    converged: bool
    newton_iters: int
    max_newton_iters: int
    steps: int
    jacobian_updates: int
    wall_s: float
    accelerations: int = 0
    history: list = field(default_factory=list)   # per period (phase_lag, amp_ratio, mean_vy)
    lag_profile: np.ndarray | None = None
    amp_profile: np.ndarray | None = None
    final_state: np.ndarray | None = None
    components: list | None = None    # superposed base law: one dict per sinusoid (see analyse)
    slow_rate: float = 0.0            # floor of the mean-flow decay rate used by the tail test

    @property
    def delta_u_top_rel(self) -> float:
        return self.mean_vy_surface / self.vy_steady_surface - 1.0


def _converged(hist_q, tol, rho_min=0.0):
    """Geometric-tail test on the sequence of per-period values of one quantity; the decay rate per
    period is at least ``rho_min`` (the slow-mode rate measured on the whole state, and the floor
    from the linearised mean-flow problem)."""
    if len(hist_q) < 2:
        return False
    d = [abs(hist_q[i] - hist_q[i - 1]) for i in range(1, len(hist_q))]
    dp = d[-1]
    if not math.isfinite(dp):
        return False
    if len(d) == 1:
        return dp / (1.0 - rho_min) < 0.1 * tol
    rho = max(dp / d[-2] if d[-2] > 0 else 0.0, rho_min)
    if rho < 1.0:
        return dp / (1.0 - rho) < tol
    return dp < 0.1 * tol


SLOW_RATE_SAFETY = 0.9      # the floor uses 0.9 x the linearised mean-flow rate (measured 0.98-1.0x)


def integrate_periodic(grid, co, a, omega, phase=0.0, *, steps_per_period=50, order=4,
                       start="linear", backend="numba", newton_rtol=1e-7, newton_maxit=12,
                       tol_phase=1e-5, tol_amp=1e-5, tol_mean=None, min_periods=2,
                       max_periods=2000, nharm=6, on_fail="raise", vy_start=None, accelerate=False,
                       progress=None, slow_floor=True) -> PeriodicSolution:
    """Time-step the scaled layer (grid, co) forced at the base by b = -a sin(omega t' + phase)
    until periodic. a = V/u_top > 0, omega = 2 pi tau. See the module docstring."""
    a, omega, phase = float(a), float(omega), float(phase)
    if not (a > 0 and math.isfinite(a)):
        raise SolverError(f"amplitude a = {a!r} must be > 0 (the phase is undefined at zero amplitude)")
    wk = omega * np.arange(nharm, dtype=float)
    return _integrate(grid, co, np.array([a]), np.array([1]), omega, np.array([phase]), wk, 2, None,
                      steps_per_period=steps_per_period, order=order, start=start, backend=backend,
                      newton_rtol=newton_rtol, newton_maxit=newton_maxit, tol_phase=tol_phase,
                      tol_amp=tol_amp, tol_mean=tol_mean, min_periods=min_periods,
                      max_periods=max_periods, on_fail=on_fail, vy_start=vy_start,
                      accelerate=accelerate, progress=progress, slow_floor=slow_floor)


def integrate_superposed(grid, co, amps, harmonics, omega0, phases, *, steps_per_period=50,
                         harmonics_out=(3,), **kw) -> PeriodicSolution:
    """Time-step the layer forced by a superposition b = sum_k -a_k sin(n_k omega0 t' + phase_k)
    until periodic over the common period 2 pi/omega0 (n_k distinct positive integers).
    ``steps_per_period`` counts steps per period of the FASTEST sinusoid (the common period gets
    steps_per_period * max(n_k)). Returns a PeriodicSolution whose ``components`` hold each
    sinusoid's lag, amplitude ratio, depth profiles and harmonics h in ``harmonics_out`` (|h-th|/|1st|
    of surface u_x at h n_k omega0); the top-level lag/ratio are those of the first sinusoid. All
    components' lag and amplitude ratio, and the mean flow, enter the periodic-state test."""
    amps = np.asarray(amps, float)
    ns = np.asarray(harmonics, int)
    phases = np.asarray(phases, float) * np.ones_like(amps)
    if amps.ndim != 1 or not (1 <= amps.size <= 8) or ns.shape != amps.shape:
        raise SolverError(f"1..8 sinusoids with one harmonic number each; got {amps.size}, {ns.size}")
    if not (np.all(amps > 0) and np.all(np.isfinite(amps))):
        raise SolverError(f"amplitudes {amps.tolist()} must be > 0 (the phase is undefined at zero)")
    if np.any(ns < 1) or len(set(ns.tolist())) != ns.size:
        raise SolverError(f"harmonic numbers {ns.tolist()} must be distinct positive integers")
    omega0 = float(omega0)
    wk = [0.0] + [float(n) * omega0 for n in ns]
    harm = {}
    for k, n in enumerate(ns):
        for h in harmonics_out:
            harm[(k, int(h))] = len(wk)
            wk.append(float(h * n) * omega0)
    layout = {"rows": list(range(1, 1 + ns.size)), "harm": harm}
    M = int(steps_per_period) * int(ns.max())
    return _integrate(grid, co, amps, ns, omega0, phases, np.asarray(wk), 1 + ns.size, layout,
                      steps_per_period=M, **kw)


def _integrate(grid, co, amps, ns, omega0, phases, wk, nfull, layout, *, steps_per_period=50, order=4,
               start="linear", backend="numba", newton_rtol=1e-7, newton_maxit=12,
               tol_phase=1e-5, tol_amp=1e-5, tol_mean=None, min_periods=2,
               max_periods=2000, on_fail="raise", vy_start=None, accelerate=False,
               progress=None, slow_floor=True) -> PeriodicSolution:
    """The driver of integrate_periodic / integrate_superposed (period = 2 pi / omega0, M steps)."""
    t_wall = time.perf_counter()
    if order not in (1, 2, 3, 4):
        raise ValueError(f"order = {order!r}; valid: 1..4")
    if backend not in ("numba", "numpy"):
        raise ValueError(f"backend = {backend!r}; valid: 'numba', 'numpy'")
    bom = np.ascontiguousarray(ns * omega0, dtype=float)
    bamp = np.ascontiguousarray(amps, dtype=float)
    bph = np.ascontiguousarray(phases, dtype=float)
    wk = np.ascontiguousarray(wk, dtype=float)
    nfull = int(nfull)
    ncomp = bamp.size
    amin = float(bamp.min())
    M = int(steps_per_period)
    T = 2.0 * math.pi / omega0
    dt = T / M
    vy = D.steady_state(grid, co) if vy_start is None else np.asarray(vy_start, float)
    if start == "linear":
        if layout is None:
            hist = linear_periodic_history(grid, co, vy, bamp[0], bom[0], bph[0], dt, order,
                                           backend=backend)
        else:
            hist = linear_periodic_history(grid, co, vy, bamp, bom, bph, dt, order, backend=backend,
                                           harmonics=ns)
        nhist = 4
    elif start == "rest":
        hist = np.zeros((4, grid.n, 2))
        hist[0, :, 0] = vy[:-1]
        nhist = 1
    else:
        raise ValueError(f"start = {start!r}; valid: 'linear', 'rest'")
    asum = float(bamp.sum())
    if tol_mean is None:       # the mean-flow change is ~4 a^2; d(dphi)/d(du_top/u_top) ~ 1
        tol_mean = min(1e-5, max(1e-8, 0.05 * asum * asum))
    # the Newton tolerance scales with the smallest amplitude (its phase must settle too)
    tol_abs = max(newton_rtol * min(amin, 1.0), 2e-14)      # floor: round-off of O(1) v_y
    # floor of the slow mean-flow decay per period (see slow_rate): without it a difference
    # sequence that dips through zero (the phase overshoots, then creeps back) looked converged
    lam = slow_rate(grid, co, vy) if slow_floor else 0.0
    rho_floor = math.exp(-SLOW_RATE_SAFETY * lam * T) if lam > 0 else 0.0
    nh = wk.size
    fc = np.zeros((nh, grid.n + 1, 2))
    fs = np.zeros_like(fc)
    sf, ds, vol = grid.arrays()
    ms, dm, q, eps2 = co.tuple()
    flo = np.zeros((grid.n, 2, 2)); fdi = np.zeros((grid.n, 2, 2)); fup = np.zeros((grid.n, 2, 2))
    fstate = np.zeros(2)
    npf = _NpFactor()
    rows = []
    ends = []
    last_jump = 0
    conv_from = 0
    jumps = 0
    rho_slow = 0.0
    rho_jump = 0.0
    iters = maxits = 0
    converged = False
    res = None
    crow = list(range(1, 1 + ncomp))
    period_k = _kernels()[0]
    ms, dm, q, eps2 = (float(x) for x in (ms, dm, q, eps2))
    order, M, newton_maxit, nhist = int(order), int(M), int(newton_maxit), int(nhist)
    t_f, dt = float(T), float(dt)
    tol_abs = float(tol_abs)
    for p in range(max_periods):
        t0 = float(p * t_f)
        if backend == "numba":
            st, nhist, it, mi = period_k(hist, nhist, order, t0, dt, M, bom, bamp, bph, sf, ds, vol,
                                         ms, dm, q, eps2, tol_abs, newton_maxit,
                                         BDF_ALPHA, BDF_BETA, EXTRAP, flo, fdi, fup, fstate, wk, nfull,
                                         fc, fs)
        else:
            st, nhist, it, mi = _period_np(hist, nhist, order, t0, dt, M, bom, bamp, bph, grid, co,
                                           tol_abs, newton_maxit, npf, wk, nfull, fc, fs)
        iters += it
        maxits = max(maxits, mi)
        if st != 0:
            raise SolverError(
                f"Newton did not converge within {newton_maxit} iterations at step {st} of period "
                f"{p + 1} (t' = {t0 + st * dt:.4g}, a = {bamp.tolist()}, tau = "
                f"{(bom / 2 / math.pi).tolist()}, {grid}); try more steps per period or a "
                f"regularisation eps > 0")
        if not np.all(np.isfinite(hist[0])):
            raise SolverError(f"non-finite state in period {p + 1}")
        if not rows or last_jump == p:
            res = analyse(fc, fs, M, amin, layout)        # unwrapped along depth from the base
            cl = res["components"] if layout is not None else [res]
            qs_now = [(c["phase_lag_rad"], c["amplitude_ratio"]) for c in cl]
            mean = res["mean_vy_surface"]
        else:
            qs_now = []
            for k, r in enumerate(crow):
                lg, am, mean = _quick(fc, fs, M, rows[-1][2 * k], r)   # continued from the last period
                qs_now.append((lg, am))
        if not all(q2[1] > 0 and math.isfinite(q2[0]) and math.isfinite(q2[1]) for q2 in qs_now) \
                or not math.isfinite(mean):
            raise SolverError(f"non-finite or zero response in period {p + 1}")
        row = []
        for lg, am in qs_now:
            row += [lg, math.log(am)]
        row.append(mean)
        rows.append(tuple(row))
        if progress is not None:
            progress(p + 1, rows[-1])
        # slow-mode rate from consecutive end-of-period states (the periodic part cancels)
        ends.append(hist[0].copy())
        if len(ends) > 3:
            ends.pop(0)
        if len(ends) == 3:
            d1 = (ends[2] - ends[1]).ravel()
            d0 = (ends[1] - ends[0]).ravel()
            n0 = float(d0 @ d0)
            n1 = float(d1 @ d1)
            if n0 > 0 and n1 > 0:
                rho = float(d1 @ d0) / n0
                cos = float(d1 @ d0) / math.sqrt(n0 * n1)
                if cos > 0.999 and 0.0 < rho < 1.0:
                    stable = abs(rho - rho_slow) < 0.02 * (1.0 - rho)
                    rho_slow = rho                      # one mode dominates: its decay per period
                    if (accelerate and stable and p + 1 - last_jump >= 4 and 0.6 < rho < 0.999
                            and math.sqrt(n1) > 1e-3 * tol_mean):
                        rho_jump = rho
                        # jump to the limit of its geometric tail (all BDF history levels alike)
                        hist[:] += ((ends[2] - ends[1]) * (rho / (1.0 - rho)))[None]
                        last_jump = p + 1
                        conv_from = len(rows)          # periodicity is judged after the jump only
                        ends.clear()
                        jumps += 1
        if p + 1 >= min_periods and len(rows) - conv_from >= (2 if jumps == 0 else 6):
            rmin = max(rho_slow, rho_jump, rho_floor)
            f = 1.0 if jumps == 0 else 0.2          # after a jump the tail is less regular: stricter
            qs = list(zip(*rows[conv_from:]))
            ok = _converged(qs[-1], f * tol_mean, rmin)
            for k in range(ncomp):
                ok = ok and _converged(qs[2 * k], f * tol_phase, rmin) and \
                    _converged(qs[2 * k + 1], f * tol_amp, rmin)
            if ok:
                converged = True
                break
    res = analyse(fc, fs, M, amin, layout)      # the reported lag: unwrapped along depth from the base
    sol = PeriodicSolution(
        phase_lag_rad=res["phase_lag_rad"], amplitude_ratio=res["amplitude_ratio"],
        mean_vy_surface=res["mean_vy_surface"], vy_steady_surface=float(vy[0]),
        harmonics=res["harmonics"], periods=len(rows), converged=converged, newton_iters=iters,
        accelerations=jumps,
        max_newton_iters=maxits, steps=len(rows) * M,
        jacobian_updates=int(fstate[1]) if backend == "numba" else npf.refreshes,
        wall_s=time.perf_counter() - t_wall,
        history=rows, lag_profile=res["lag_profile"], amp_profile=res["amp_profile"],
        final_state=hist[0].copy(), components=res.get("components"), slow_rate=lam)
    if not converged:
        last = ""
        if len(rows) > 1:
            last = "; last change per period (phase, log amp, ..., mean v_y): " + ", ".join(
                f"{abs(x1 - x0):.2e}" for x0, x1 in zip(rows[-2], rows[-1]))
        msg = (f"no periodic steady state after max_periods = {max_periods} periods (tau = "
               f"{(bom / 2 / math.pi).tolist()}, a = {bamp.tolist()}){last}")
        if on_fail == "raise":
            raise SolverError(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
    return sol
