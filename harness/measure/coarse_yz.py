"""Coarse-graining on the drum's cross-section: the (y, z) coordinates of ``coarse``'s kernels.

The drum slab is periodic (or capped) along its axis x; its fields are averaged over x and
live on a square (y, z) grid through the axis. With W the 1-D kernel of ``coarse`` (unit
integral), the product kernel W(y) W(z) and L_x the slab's length, per snapshot:

    rho(y, z)   = sum_i m_i W(y - y_i) W(z - z_i) / L_x          (and phi with V_i, p_a with m_i v_ia)
    K_ab(y, z)  = sum_i m_i v_ia v_ib W W / L_x
    sigma^c_ab  = sum_pairs f_a r_b  int_0^1 W(y - y(s)) W(z - z(s)) ds / L_x,
                  r = x_i - x_j (minimum image), f on i from j, x(s) = x_i - s r,

compressive positive, as ``coarse.contact_stress`` on the layer. The branch integral has no
closed form for a product kernel; it is Gauss-Legendre with ``n_quad`` points (4: for the
cut Gaussian of width d/2 and branches of ~d, within 5e-4 of the field's maximum of 16 points,
tests/measure/test_coarse_yz.py). Every field's integral over the plane is that of the grid
quadrature of the kernel (within 2e-4 at a grid step of the kernel's width): the integral of
sigma^c is sum f_a r_b / L_x, the virial.

Two implementations of every field, equal to round-off (tests/measure/test_coarse_yz.py):
the dense one (grid x grains weight matrices and a matrix product, the reference) and the
banded one used on a uniform grid: each grain touches only the K = 2 support / h + 1 grid
lines of its kernel's support per axis, so its K x K weights are scattered with one bincount
per field (a drum dump of 4,500 grains on a 101 x 101 grid: milliseconds instead of a dense
product over every grid point and grain; `drumrheo bench continuum` does not time it, the
test does not either: speed is measured by hand, see harness/campaign/DRUM.md).

Components kept: the in-plane ones (yy, zz, yz) and xx, enough for the pressure and the
deviatoric norm of a base state whose mean axial shear stresses (xy, xz) vanish
(``continuum.drum_axial.stress_invariants``).
"""
from __future__ import annotations

import numpy as np

#: stress components kept, as (a, b) index pairs into x y z
COMPONENTS = {"xx": (0, 0), "yy": (1, 1), "zz": (2, 2), "yz": (1, 2)}


def _w(kernel, grid, q):
    return kernel.w(grid[:, None] - np.asarray(q, float)[None, :])


def _uniform_step(grid) -> float | None:
    g = np.asarray(grid, float)
    if g.size < 2:
        return None
    h = (g[-1] - g[0]) / (g.size - 1)
    return h if h > 0 and np.allclose(np.diff(g), h, rtol=1e-9, atol=0.0) else None


def _band(kernel, grid, q, h: float):
    """(index (N, K), weight (N, K)) of the K grid lines within each grain's kernel support;
    lines off the grid get weight 0 (index clipped)."""
    q = np.asarray(q, float)
    K = int(np.ceil(2.0 * kernel.support / h)) + 1
    i0 = np.ceil((q - kernel.support - grid[0]) / h - 1e-9).astype(np.int64)
    idx = i0[:, None] + np.arange(K)[None, :]
    w = kernel.w((grid[0] + idx * h) - q[:, None])
    off = (idx < 0) | (idx >= grid.size)
    w[off] = 0.0
    return np.clip(idx, 0, grid.size - 1), w


class _Plane:
    """The banded product weights of one set of points on the (grid, grid) plane."""

    def __init__(self, kernel, grid, y, z, h: float):
        iy, wy = _band(kernel, grid, y, h)
        iz, wz = _band(kernel, grid, z, h)
        self.n = grid.size
        self.flat = (iy[:, :, None] * self.n + iz[:, None, :]).ravel()
        self.W = (wy[:, :, None] * wz[:, None, :]).reshape(len(wy), -1)

    def field(self, a) -> np.ndarray:
        """sum_i a_i W(y - y_i) W(z - z_i) on the grid, (n, n)."""
        vals = (np.asarray(a, float)[:, None] * self.W).ravel()
        return np.bincount(self.flat, weights=vals, minlength=self.n * self.n).reshape(
            self.n, self.n)


def snapshot_fields_yz(kernel, grid, pos, vel, radius, density: float, length: float) -> dict:
    """rho, phi, p (3, ny, nz), K[comp] on the (grid, grid) plane for one grain snapshot
    (banded on a uniform grid, else :func:`snapshot_fields_yz_dense`)."""
    grid = np.asarray(grid, float)
    h = _uniform_step(grid)
    if h is None:
        return snapshot_fields_yz_dense(kernel, grid, pos, vel, radius, density, length)
    pos, vel = np.asarray(pos, float), np.asarray(vel, float)
    v = 4.0 / 3.0 * np.pi * np.asarray(radius, float) ** 3
    m = density * v
    pl = _Plane(kernel, grid, pos[:, 1], pos[:, 2], h)
    out = {"rho": pl.field(m) / length, "phi": pl.field(v) / length,
           "p": np.stack([pl.field(m * vel[:, a]) for a in range(3)]) / length}
    out["K"] = {c: pl.field(m * vel[:, a] * vel[:, b]) / length
                for c, (a, b) in COMPONENTS.items()}
    return out


def snapshot_fields_yz_dense(kernel, grid, pos, vel, radius, density: float,
                             length: float) -> dict:
    """The reference of :func:`snapshot_fields_yz`: dense weight matrices, any grid."""
    pos, vel = np.asarray(pos, float), np.asarray(vel, float)
    v = 4.0 / 3.0 * np.pi * np.asarray(radius, float) ** 3
    m = density * v
    Wy, Wz = _w(kernel, grid, pos[:, 1]), _w(kernel, grid, pos[:, 2])
    out = {"rho": (Wy * m) @ Wz.T / length, "phi": (Wy * v) @ Wz.T / length,
           "p": np.stack([(Wy * (m * vel[:, a])) @ Wz.T for a in range(3)]) / length}
    out["K"] = {c: (Wy * (m * vel[:, a] * vel[:, b])) @ Wz.T / length
                for c, (a, b) in COMPONENTS.items()}
    return out


def contact_stress_yz(kernel, grid, pos_i, pos_j, force, length: float,
                      n_quad: int = 4, dense: bool = False) -> dict:
    """sigma^c[comp] (ny, nz) of one contact snapshot on the (grid, grid) plane (banded on a
    uniform grid; ``dense`` or another grid: the dense reference)."""
    pi, pj = np.asarray(pos_i, float), np.asarray(pos_j, float)
    f = np.asarray(force, float)
    r = pi - pj
    grid = np.asarray(grid, float)
    h = None if dense else _uniform_step(grid)
    s, wq = np.polynomial.legendre.leggauss(int(n_quad))
    s, wq = 0.5 * (s + 1.0), 0.5 * wq             # on [0, 1]
    fr = {c: f[:, a] * r[:, b] for c, (a, b) in COMPONENTS.items()}
    out = {c: np.zeros((grid.size, grid.size)) for c in COMPONENTS}
    for sk, wk in zip(s, wq):
        x = pi - sk * r
        if h is None:
            Wy, Wz = _w(kernel, grid, x[:, 1]), _w(kernel, grid, x[:, 2])
            for c in COMPONENTS:
                out[c] += wk * ((Wy * fr[c]) @ Wz.T)
        else:
            pl = _Plane(kernel, grid, x[:, 1], x[:, 2], h)
            for c in COMPONENTS:
                out[c] += wk * pl.field(fr[c])
    return {c: a / length for c, a in out.items()}
