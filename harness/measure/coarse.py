"""Coarse-graining of DEM runs: kernel x coordinates x fields (Goldhirsch 2010, Weinhart et al.
2012, in the spirit of MercuryCG).

* **Kernel** (:class:`Gaussian`, :class:`Lucy`): a 1-D weight W(q) with unit integral, its
  cumulative F(q) (for the exact line integral of a contact's stress along its branch vector).
* **Coordinates** (:class:`HeightZ`): which coordinate a grain or a contact point maps to and
  over which area the 1-D fields are spread. The inclined layer uses the height z above the
  base (the DEM frame: z up, y downhill, x the oscillation axis, base grain centres at z <= 0);
  the drum will add its own frame.
* **Fields** (:func:`snapshot_fields`, :func:`contact_stress`): per snapshot, with A the area,
    rho(q)   = sum_i m_i W(q - q_i) / A            phi(q) = sum_i V_i W(q - q_i) / A
    p_a(q)   = sum_i m_i v_ia W(q - q_i) / A       K_ab(q) = sum_i m_i v_ia v_ib W(q - q_i) / A
    sigma^c_ab(q) = sum_pairs f_a r_b  L(q; q_i, q_j) / A,   r = x_i - x_j, f on i from j,
    L = int_0^1 W(q - q_i - s (q_j - q_i)) ds = (F(q - q_i) - F(q - q_j)) / (q_j - q_i),
  compressive stresses positive. Time averages (over the record, and over time blocks for
  the errors): u = <p>/<rho>, kinetic stress sigma^k_ab = <K_ab> - <rho> u_a u_b (the momentum
  flux about the time-mean flow, so the time-averaged momentum balance is exact), and the
  total stress sigma = sigma^c + sigma^k.

Steady layer identities checked by :func:`layer_profiles` (they test the coarse-graining, not
the rheology): int phi dz = sum V_i / A; sigma_zz(z) = int_z^inf rho g cos(theta) dz';
sigma_yz/sigma_zz = tan(theta). In the continuum's frame (depth zeta = z_s - z from the free
surface, z_s where phi falls to half its bulk value) the shear stress is
sigma_{y zeta} = -sigma_yz > 0 and mu = sigma_{y zeta} / sigma_zz; the shear rate is
|gamma_dot| = sqrt(u_x,z^2 + u_y,z^2) and I = |gamma_dot| d / sqrt(P / rho_p) with P = sigma_zz.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.special import ndtr

from continuum.tools.errors import InputError
from continuum.params import G

BASE_TYPE = 3        # the decks' frozen base grains / wall type


# ---------------------------------------------------------------------------------- kernels
@dataclass(frozen=True)
class Gaussian:
    """Gaussian of standard deviation w, cut at ``cutoff`` w and shifted down by its value
    there so that it is continuous (a jump at the cut would put O(dz) errors into every
    quadrature and finite difference of the fields); renormalised to unit integral."""
    width: float
    cutoff: float = 3.0

    def __post_init__(self):
        if not self.width > 0:
            raise InputError("kernel.width", self.width, "width > 0 [m]")

    @property
    def support(self) -> float:
        return self.cutoff * self.width

    @property
    def _g_cut(self) -> float:
        return math.exp(-0.5 * self.cutoff ** 2) / (math.sqrt(2 * math.pi) * self.width)

    @property
    def _norm(self) -> float:
        return 2.0 * ndtr(self.cutoff) - 1.0 - 2.0 * self.support * self._g_cut

    # evaluated inside the support only (most of a grid x grains matrix lies outside it)
    def w(self, q):
        shape = np.shape(q)
        q = np.atleast_1d(np.asarray(q, dtype=float))
        out = np.zeros(q.shape)
        m = np.abs(q) < self.support
        qm = q[m]
        out[m] = (np.exp(-0.5 * (qm / self.width) ** 2) / (math.sqrt(2 * math.pi) * self.width)
                  - self._g_cut) / self._norm
        return out.reshape(shape)

    def cdf(self, q):
        shape = np.shape(q)
        q = np.atleast_1d(np.asarray(q, dtype=float))
        out = (q >= self.support).astype(float)
        m = np.abs(q) < self.support
        qm = q[m]
        out[m] = (ndtr(qm / self.width) - ndtr(-self.cutoff)
                  - self._g_cut * (qm + self.support)) / self._norm
        return out.reshape(shape)

    def describe(self) -> dict:
        return {"kernel": "gaussian (shifted to 0 at the cut)", "width": self.width,
                "cutoff": self.support}


@dataclass(frozen=True)
class Lucy:
    """Lucy's polynomial W(q) = 5/(4c) (1 + 3r)(1 - r)^3, r = |q|/c < 1 (compact, C^2)."""
    c: float

    def __post_init__(self):
        if not self.c > 0:
            raise InputError("kernel.width", self.c, "width > 0 [m]")

    @property
    def width(self) -> float:
        return self.c

    @property
    def support(self) -> float:
        return self.c

    def w(self, q):
        r = np.abs(np.asarray(q, dtype=float)) / self.c
        return np.where(r < 1, 1.25 / self.c * (1 + 3 * r) * (1 - r) ** 3, 0.0)

    def cdf(self, q):
        q = np.asarray(q, dtype=float)
        r = np.minimum(np.abs(q) / self.c, 1.0)
        g = r - 2 * r ** 3 + 2 * r ** 4 - 0.6 * r ** 5        # int_0^r (1+3t)(1-t)^3 dt
        return 0.5 + np.sign(q) * 1.25 * g

    def describe(self) -> dict:
        return {"kernel": "lucy", "width": self.c, "cutoff": self.c}


def make_kernel(name: str, width: float):
    if name == "gaussian":
        return Gaussian(width)
    if name == "lucy":
        return Lucy(width)
    raise InputError("--kernel", name, "gaussian | lucy")


# ---------------------------------------------------------------------------------- coordinates
@dataclass(frozen=True)
class HeightZ:
    """The layer's coordinate: height z above the base (DEM frame), fields per unit area of
    the periodic box (lx ly)."""
    grid: np.ndarray
    area: float

    def project(self, pos: np.ndarray) -> np.ndarray:
        return np.asarray(pos)[..., 2]


# ---------------------------------------------------------------------------------- fields
def _weights(kernel, grid, q):
    """(n_grid, n) kernel matrix W(grid_k - q_i)."""
    return kernel.w(grid[:, None] - q[None, :])


def snapshot_fields(kernel, coord: HeightZ, pos, vel, radius, density: float) -> dict:
    """rho, phi, p_a, K_ab (a, b in x y z) on the grid for one grain snapshot (mobile grains)."""
    vol = (4.0 / 3.0) * np.pi * np.asarray(radius, dtype=float) ** 3
    m = density * vol
    W = _weights(kernel, coord.grid, coord.project(pos)) / coord.area
    vel = np.asarray(vel, dtype=float)
    mv = m[:, None] * vel
    n = len(m)
    # one matrix product (BLAS) for the 9 components instead of an einsum over three indices
    K = (W @ (mv[:, :, None] * vel[:, None, :]).reshape(n, 9)).reshape(-1, 3, 3)
    return {"rho": W @ m, "phi": W @ vol, "p": W @ mv, "K": K}


def line_weights(kernel, grid, qi, qj):
    """(n_grid, n) exact line integrals of W along the branches from q_i to q_j."""
    dq = qj - qi
    small = np.abs(dq) < 1e-9 * max(kernel.width, 1e-300)
    safe = np.where(small, 1.0, dq)
    L = (kernel.cdf(grid[:, None] - qi[None, :]) - kernel.cdf(grid[:, None] - qj[None, :])) \
        / safe[None, :]
    if small.any():     # a horizontal branch: the kernel at its (common) height
        L[:, small] = kernel.w(grid[:, None] - qi[None, small])
    return L


def contact_stress(kernel, coord: HeightZ, pos_i, pos_j, force) -> np.ndarray:
    """sigma^c_ab on the grid (n_grid, 3, 3), compressive positive: sum f_a r_b L / A."""
    r = np.asarray(pos_i, dtype=float) - np.asarray(pos_j, dtype=float)
    L = line_weights(kernel, coord.grid, coord.project(pos_i), coord.project(pos_j)) / coord.area
    f = np.asarray(force, dtype=float)
    return (L @ (f[:, :, None] * r[:, None, :]).reshape(len(f), 9)).reshape(-1, 3, 3)


# ---------------------------------------------------------------------------------- time series
def integrated_autocorrelation_time(x: np.ndarray, dt: float) -> float:
    """tau_int = dt (1/2 + sum_k rho_k), summed until rho first drops below 0 (Sokal's window
    would be tighter; this is the simple, conservative first-zero rule)."""
    x = np.asarray(x, dtype=float)
    x = x - x.mean()
    n = len(x)
    if n < 4 or not np.any(x):
        return float("nan")
    f = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[:n]
    ac /= ac[0]
    s = 0.5
    for k in range(1, n // 2):
        if ac[k] <= 0:
            break
        s += ac[k]
    return float(s * dt)


def steady_test(t: np.ndarray, u: np.ndarray, n_blocks: int, g_along: float,
                drift_tol: float = 0.05, accel_tol: float = 0.005) -> dict:
    """Steady or slowly accelerating? A straight line through the block means of the mean
    downhill velocity U(t) gives the acceleration a, its error from the blocks' scatter about
    the line (blocks at least 2 tau_int long, see :func:`auto_blocks`, so that they are
    nearly independent). The flow is called steady unless it is shown to drift: the drift
    over the record (|a| - 2 err) T / U must be <= ``drift_tol`` (I then moves by less than
    ~drift_tol / 2) and (|a| - 2 err) / (g sin theta) <= ``accel_tol`` (the unbalanced share
    of the shear stress, i.e. the bias of mu = sigma_yz / sigma_zz). Both the point values
    and these 95 % lower bounds are logged."""
    t, u = np.asarray(t, float), np.asarray(u, float)
    nb = max(3, min(n_blocks, len(t) // 2))
    idx = np.array_split(np.arange(len(t)), nb)
    tb = np.array([t[i].mean() for i in idx])
    ub = np.array([u[i].mean() for i in idx])
    A = np.column_stack([np.ones(nb), tb - tb.mean()])
    coef, *_ = np.linalg.lstsq(A, ub, rcond=None)
    res = ub - A @ coef
    s2 = float(res @ res) / max(nb - 2, 1)
    a = float(coef[1])
    a_err = float(math.sqrt(s2 / float(((tb - tb.mean()) ** 2).sum())))
    T = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    U = float(u.mean())
    a_lo = max(0.0, abs(a) - 2 * a_err)
    drift = abs(a) * T / abs(U) if U else float("inf")
    drift_lo = a_lo * T / abs(U) if U else float("inf")
    acc = abs(a) / g_along if g_along else float("inf")
    acc_lo = a_lo / g_along if g_along else float("inf")
    steady = bool(drift_lo <= drift_tol and acc_lo <= accel_tol)
    return {"steady": steady, "u_mean": U, "accel": a, "accel_err": a_err,
            "drift_over_record": drift, "drift_lower_95": drift_lo,
            "accel_over_g_sin_theta": acc, "accel_over_g_sin_theta_lower_95": acc_lo,
            "record_s": T, "n_blocks": nb, "drift_tol": drift_tol, "accel_tol": accel_tol,
            "decision": (f"{'steady' if steady else 'NOT steady'}: U = {U:.4g} m/s, "
                         f"a = {a:.3g} +- {a_err:.2g} m/s^2 over {T:.3g} s ({nb} blocks): "
                         f"drift {drift:.3g} (95 % lower bound {drift_lo:.3g}, tol "
                         f"{drift_tol:g}), a/(g sin theta) {acc:.3g} (lower bound "
                         f"{acc_lo:.3g}, tol {accel_tol:g})")}


def auto_blocks(t, u, lo: int = 4, hi: int = 10) -> tuple[int, float]:
    """Blocks of at least 2 tau_int of the layer's mean velocity (its slowest, collective
    mode), between ``lo`` and ``hi`` of them: (n_blocks, tau_int)."""
    t = np.asarray(t, float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else float("nan")
    tau = integrated_autocorrelation_time(u, dt)
    T = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    n = int(T // (2 * tau)) if math.isfinite(tau) and tau > 0 else hi
    return max(lo, min(hi, n)), tau


# ---------------------------------------------------------------------------------- layer
@dataclass
class LayerProfiles:
    """Time-averaged depth profiles of one layer run, with their time blocks."""
    z: np.ndarray                     # height above the base [m] (DEM frame, grid)
    blocks: dict                      # name -> (n_blocks, ...) block means
    n_blocks: int
    d: float
    rho_p: float
    theta: float
    area: float
    kernel: dict
    grain_volume_per_area: float
    info: dict = field(default_factory=dict)

    # -- derived fields from (resampled) block means -----------------------------------
    @staticmethod
    def derive(m: dict, z: np.ndarray, rho_p: float, d: float, theta: float) -> dict:
        rho = m["rho"]
        with np.errstate(invalid="ignore", divide="ignore"):
            u = m["p"] / rho[..., None]
        u = np.where(rho[..., None] > 1e-9 * rho.max(), u, 0.0)
        sk = m["K"] - rho[..., None, None] * u[..., :, None] * u[..., None, :]
        sig = m["sc"] + sk
        szz = sig[..., 2, 2]
        # depth frame: zeta = z_s - z flips every component with one z index
        s_yzeta, s_xzeta = -sig[..., 1, 2], -sig[..., 0, 2]
        dz = np.gradient(z)
        gx = -np.gradient(u[..., 0], z, axis=-1)        # d/d zeta = -d/dz
        gy = -np.gradient(u[..., 1], z, axis=-1)
        gam = np.sqrt(gx ** 2 + gy ** 2)
        with np.errstate(invalid="ignore", divide="ignore"):
            mu = s_yzeta / szz
            I = gam * d / np.sqrt(np.where(szz > 0, szz, np.nan) / rho_p)
        # the weight above z: int_z^inf rho g cos(theta) (and g sin(theta) downhill)
        col = np.flip(np.cumsum(np.flip(rho * dz, -1), -1), -1) - 0.5 * rho * dz
        return {"rho": rho, "phi": m["phi"], "u": u, "sigma_c": m["sc"], "sigma_k": sk,
                "sigma": sig, "sigma_zz": szz, "sigma_yzeta": s_yzeta, "sigma_xzeta": s_xzeta,
                "gamma_dot": gam, "mu": mu, "I": I,
                "weight_zz": col * G * math.cos(theta), "weight_yz": col * G * math.sin(theta)}

    def mean_fields(self) -> dict:
        m = {k: v.mean(0) for k, v in self.blocks.items()}
        return self.derive(m, self.z, self.rho_p, self.d, self.theta)

    def block_fields(self, idx=None) -> dict:
        """Derived fields of each block (or of the blocks ``idx``) on its own."""
        b = self.blocks if idx is None else {k: v[idx] for k, v in self.blocks.items()}
        return self.derive(b, self.z, self.rho_p, self.d, self.theta)

    def errors(self) -> dict:
        """Standard errors of the derived fields from the scatter of the block values."""
        bf = self.block_fields()
        with warnings.catch_warnings():     # bins above the surface are NaN in every block
            warnings.simplefilter("ignore", RuntimeWarning)
            return {k: np.nanstd(v, 0, ddof=1) / math.sqrt(self.n_blocks) for k, v in bf.items()}


def _surface(z, phi, d):
    """z_s: the highest height where phi is half its bulk value (median of phi between 3 d
    and half the grain column)."""
    top = z[phi > 1e-3 * phi.max()].max()
    sel = (z >= 3 * d) & (z <= 0.5 * top)
    ref = float(np.median(phi[sel])) if sel.any() else float(phi.max())
    above = np.nonzero(phi >= 0.5 * ref)[0]
    k = above.max()
    if k + 1 < len(z):                                    # linear crossing
        f0, f1 = phi[k] - 0.5 * ref, phi[k + 1] - 0.5 * ref
        return float(z[k] + (z[k + 1] - z[k]) * f0 / (f0 - f1)), ref
    return float(z[k]), ref


def _mean_u(s: dict) -> float:
    """Mass-weighted mean downhill velocity of the mobile grains of one dump."""
    mob = s["type"] != BASE_TYPE
    return float(np.average(s["vel"][mob, 1], weights=s["radius"][mob] ** 3))


def compute_layer_profiles(run_dir, kernel=None, dz: float | None = None,
                           n_blocks: int | None = None, skip: float = 0.0,
                           progress: bool = False, bulk_base: float = 3.0,
                           bulk_surface: float = 2.0) -> LayerProfiles:
    """Coarse-grain a finished layer run (results.h5 with /contacts) over its whole record
    (after ``skip`` s): grain fields from every dump, contact stress from every contact
    snapshot, both split into ``n_blocks`` equal time blocks (None: :func:`auto_blocks`,
    blocks of at least 2 tau_int of the layer's mean velocity, 4 to 10 of them). The bulk
    is ``bulk_base`` d above the base to ``bulk_surface`` d below the surface."""
    from tqdm import tqdm
    from harness.run import Run
    r = Run(run_dir).results
    sc = r.scene
    if sc.get("kind") != "layer":
        raise InputError("RUN_DIR", str(run_dir), "a layer run (scene kind 'layer')")
    if not len(r.contact_step):
        raise InputError("RUN_DIR", str(run_dir),
                         "a run with contact snapshots (output.contact_rate in its spec)")
    grains = sc["grains"] if isinstance(sc.get("grains"), dict) else {}
    rho_p = float(grains.get("density", 2500.0))
    d = float(max(grains.get("diameters", [0.002])))
    theta = float(sc["theta"])
    area = float(sc["lx"]) * float(sc["ly"])
    kernel = kernel or Gaussian(0.5 * d)
    dz = dz or d / 10
    # everything in memory, the file opened once (a Results.dump per snapshot reopens it)
    import h5py
    with h5py.File(r.path, "r") as fh:
        P = {n: fh[f"particles/{n}"][:] for n in ("id", "type", "radius", "pos", "vel")}
        C = {n: fh[f"contacts/{n}"][:] for n in ("pos_i", "pos_j", "id", "force")}
    off, coff = r.offsets, r._contact_offsets

    def dump(k):
        a, b = int(off[k]), int(off[k + 1])
        out = {n: v[a:b] for n, v in P.items()}
        out["time"] = float(r.time[k])
        return out

    def contacts(k):
        a, b = int(coff[k]), int(coff[k + 1])
        out = {n: v[a:b] for n, v in C.items()}
        out["time"] = float(r.contact_time[k])
        return out
    t0 = float(r.time[0]) + skip
    kd = [k for k in range(len(r)) if r.time[k] >= t0 - 1e-12]
    kc = [k for k in range(len(r.contact_step)) if r.contact_time[k] >= t0 - 1e-12]
    tau_auto = None
    if n_blocks is None:
        tu = [_mean_u(dump(k)) for k in kd]
        n_blocks, tau_auto = auto_blocks(r.time[kd], np.array(tu))
    if len(kd) < 2 * n_blocks or len(kc) < n_blocks:
        raise InputError("--blocks", n_blocks, f"<= {min(len(kd) // 2, len(kc))} for this "
                         f"record ({len(kd)} dumps, {len(kc)} contact snapshots)")
    first = dump(kd[0])
    mob0 = first["type"] != BASE_TYPE
    zmax = float(first["pos"][mob0, 2].max())
    zb = float(first["pos"][~mob0, 2].min()) if (~mob0).any() else 0.0
    z = np.arange(zb - kernel.support - d, zmax + 2 * d + kernel.support + dz, dz)
    coord = HeightZ(z, area)
    tmin, tmax = float(r.time[kd[0]]), float(r.time[kd[-1]])
    edges = np.linspace(tmin, tmax + 1e-9, n_blocks + 1)
    ng = len(z)
    acc = {"rho": np.zeros((n_blocks, ng)), "phi": np.zeros((n_blocks, ng)),
           "p": np.zeros((n_blocks, ng, 3)), "K": np.zeros((n_blocks, ng, 3, 3)),
           "sc": np.zeros((n_blocks, ng, 3, 3))}
    nd, nc = np.zeros(n_blocks), np.zeros(n_blocks)
    t_series, u_series, vol0 = [], [], None
    types = None
    for k in tqdm(kd, desc="grains", disable=not progress, unit="dump"):
        s = dump(k)
        mob = s["type"] != BASE_TYPE
        b = min(int(np.searchsorted(edges, s["time"], side="right")) - 1, n_blocks - 1)
        f = snapshot_fields(kernel, coord, s["pos"][mob], s["vel"][mob], s["radius"][mob],
                            rho_p)
        for key in ("rho", "phi", "p", "K"):
            acc[key][b] += f[key]
        nd[b] += 1
        t_series.append(s["time"])
        u_series.append(_mean_u(s))
        if vol0 is None:
            vol0 = float((4 / 3 * np.pi * s["radius"][mob] ** 3).sum())
            types = dict(zip(s["id"].tolist(), s["type"].tolist()))
    base_ids = np.array(sorted(i for i, t in types.items() if t == BASE_TYPE), dtype=np.int64)
    mu_series, tc_series = [], []
    for k in tqdm(kc, desc="contacts", disable=not progress, unit="snapshot"):
        c = contacts(k)
        # base-base pairs of the frozen base are not part of the material
        keep = ~(np.isin(c["id"][:, 0], base_ids) & np.isin(c["id"][:, 1], base_ids))
        b = min(int(np.searchsorted(edges, c["time"], side="right")) - 1, n_blocks - 1)
        s_c = contact_stress(kernel, coord, c["pos_i"][keep], c["pos_j"][keep],
                             c["force"][keep])
        acc["sc"][b] += s_c
        nc[b] += 1
        tc_series.append(c["time"])
        mu_series.append(s_c)
    if (nd == 0).any() or (nc == 0).any():
        raise InputError("--blocks", n_blocks, "fewer blocks: some have no snapshot")
    for key in ("rho", "phi", "p", "K"):
        acc[key] /= nd.reshape((-1,) + (1,) * (acc[key].ndim - 1))
    acc["sc"] /= nc[:, None, None, None]
    prof = LayerProfiles(z=z, blocks=acc, n_blocks=n_blocks, d=d, rho_p=rho_p, theta=theta,
                         area=area, kernel=kernel.describe(),
                         grain_volume_per_area=vol0 / area)
    mean = prof.mean_fields()
    z_s, phi_ref = _surface(z, mean["phi"], d)
    lo, hi = bulk_base * d, z_s - bulk_surface * d
    bulk = (z >= lo) & (z <= hi)
    # time correlation of the collective motion and of the bulk contact stress ratio
    t_series, u_series = np.array(t_series), np.array(u_series)
    ddt = float(np.median(np.diff(t_series))) if len(t_series) > 1 else float("nan")
    tcs = np.array(tc_series)
    cdt = float(np.median(np.diff(tcs))) if len(tcs) > 1 else float("nan")
    ratio_series = np.array([(-s[bulk, 1, 2].sum()) / s[bulk, 2, 2].sum() for s in mu_series]) \
        if bulk.any() else np.zeros(0)
    prof.info = {
        "run_dir": str(run_dir), "spec_digest": r.spec_digest, "z_surface": z_s,
        "phi_ref": phi_ref, "bulk": [lo, hi],
        "bulk_rule": f"{bulk_base:g} d above the base (z = 0: the highest base centre) to "
                     f"{bulk_surface:g} d below the surface z_s (phi = half its bulk value)",
        "n_dumps": len(kd), "n_contact_snapshots": len(kc), "record": [tmin, tmax],
        "block_s": (tmax - tmin) / n_blocks, "dump_interval": ddt, "contact_interval": cdt,
        "blocks_rule": ("auto: blocks >= 2 tau_int of the mean velocity, 4-10"
                        if tau_auto is not None else "given"),
        "t": t_series, "u_mean": u_series,
        "tau_int_u": integrated_autocorrelation_time(u_series, ddt),
        "tau_int_stress_ratio": (integrated_autocorrelation_time(ratio_series, cdt)
                                 if len(ratio_series) > 1 else float("nan")),
        "markers": r.attrs.get("markers", {}), "spec_toml": r.attrs.get("spec_toml", ""),
        "drumrheo_commit": r.attrs.get("drumrheo_commit", ""),
    }
    return prof


def bulk_mask(prof: LayerProfiles) -> np.ndarray:
    lo, hi = prof.info["bulk"]
    return (prof.z >= lo) & (prof.z <= hi)


def summary(prof: LayerProfiles, steady_kw: dict | None = None) -> dict:
    """The self-checks and bulk values of one run (the `drumrheo profiles --json` summary)."""
    m = prof.mean_fields()
    e = prof.errors()
    z, d = prof.z, prof.d
    bulk = bulk_mask(prof)
    dz = np.gradient(z)
    mass = float((m["phi"] * dz).sum())
    mass_err = abs(mass - prof.grain_volume_per_area) / prof.grain_volume_per_area
    with np.errstate(invalid="ignore", divide="ignore"):
        wrel = (m["sigma_zz"] - m["weight_zz"]) / m["weight_zz"]
    wb = float(np.nanmax(np.abs(wrel[bulk]))) if bulk.any() else float("nan")
    szz_b = float((m["sigma_zz"][bulk] * dz[bulk]).sum())
    syz_b = float((m["sigma_yzeta"][bulk] * dz[bulk]).sum())
    ratio = syz_b / szz_b if szz_b else float("nan")
    bf = prof.block_fields()
    rb = (bf["sigma_yzeta"][:, bulk] * dz[bulk]).sum(1) / (bf["sigma_zz"][:, bulk] * dz[bulk]).sum(1)
    ratio_err = float(np.std(rb, ddof=1) / math.sqrt(prof.n_blocks))
    Ib = bf["I"][:, bulk].mean(1)
    I_bulk = float(np.nanmean(m["I"][bulk]))
    phi_bulk = float(m["phi"][bulk].mean())
    phib = bf["phi"][:, bulk].mean(1)
    tan = math.tan(prof.theta)
    st = steady_test(prof.info["t"], prof.info["u_mean"], prof.n_blocks,
                     G * math.sin(prof.theta), **(steady_kw or {}))
    z_s = prof.info["z_surface"]
    top = np.argmin(np.abs(z - z_s))
    out = {
        "run_dir": prof.info["run_dir"], "theta_deg": math.degrees(prof.theta),
        "mass_balance_err": mass_err,
        "weight_balance_err": wb,
        "stress_ratio_bulk": ratio, "stress_ratio_bulk_err": ratio_err,
        "stress_ratio_rel_dev": ratio / tan - 1.0,
        "tan_theta": tan,
        "I_bulk": I_bulk, "I_bulk_err": float(np.std(Ib, ddof=1) / math.sqrt(prof.n_blocks)),
        "phi_bulk": phi_bulk,
        "phi_bulk_err": float(np.std(phib, ddof=1) / math.sqrt(prof.n_blocks)),
        "steady": st["steady"], "steady_test": st,
        "h": z_s, "u_top": float(m["u"][top, 1]), "u_slip": float(np.interp(0.0, z, m["u"][:, 1])),
        "mu_bulk_err_max": float(np.nanmax(e["mu"][bulk])) if bulk.any() else float("nan"),
        "bulk": prof.info["bulk"], "bulk_rule": prof.info["bulk_rule"],
        "kernel": prof.kernel, "grid_dz": float(z[1] - z[0]),
        "frame": "DEM: z up from the base (highest base centre z = 0), y downhill, x the "
                 "oscillation axis; continuum depth zeta = z_s - z (0 at the free surface, "
                 "h = z_s at the base); sigma_{y zeta} = -sigma_yz",
        "n_blocks": prof.n_blocks, "block_s": prof.info["block_s"],
        "blocks_rule": prof.info.get("blocks_rule", ""),
        "n_dumps": prof.info["n_dumps"], "n_contact_snapshots": prof.info["n_contact_snapshots"],
        "tau_int_u": prof.info["tau_int_u"],
        "tau_int_stress_ratio": prof.info["tau_int_stress_ratio"],
        "P": "sigma_zz (contact + kinetic)", "gamma_dot": "sqrt(u_x,zeta^2 + u_y,zeta^2)",
    }
    return out


def profile_rows(prof: LayerProfiles, every: int = 1) -> list[dict]:
    """One row per grid height (depth frame and DEM frame), with block errors."""
    m, e = prof.mean_fields(), prof.errors()
    z_s = prof.info["z_surface"]
    rows = []
    for k in range(0, len(prof.z), every):
        if m["phi"][k] < 1e-4:
            continue
        rows.append({"z": float(prof.z[k]), "depth": float(z_s - prof.z[k]),
                     "phi": float(m["phi"][k]), "phi_err": float(e["phi"][k]),
                     "u_x": float(m["u"][k, 0]), "u_y": float(m["u"][k, 1]),
                     "u_z": float(m["u"][k, 2]), "u_y_err": float(e["u"][k, 1]),
                     "sigma_zz": float(m["sigma_zz"][k]), "sigma_zz_err": float(e["sigma_zz"][k]),
                     "sigma_yz": float(m["sigma_yzeta"][k]),
                     "sigma_yz_err": float(e["sigma_yzeta"][k]),
                     "sigma_xz": float(m["sigma_xzeta"][k]),
                     "sigma_zz_kinetic": float(m["sigma_k"][k, 2, 2]),
                     "sigma_yz_kinetic": float(-m["sigma_k"][k, 1, 2]),
                     "weight_zz": float(m["weight_zz"][k]),
                     "gamma_dot": float(m["gamma_dot"][k]), "mu": float(m["mu"][k]),
                     "mu_err": float(e["mu"][k]), "I": float(m["I"][k]),
                     "I_err": float(e["I"][k])})
    return rows


def plot_profiles(prof: LayerProfiles, path, title: str = "") -> Path:
    from continuum.tools.figures import pyplot
    plt = pyplot()
    from continuum.tools.io import save_png
    m, e = prof.mean_fields(), prof.errors()
    s = summary(prof)
    d = prof.d
    zs = prof.info["z_surface"]
    zeta = (zs - prof.z) / d
    show = m["phi"] > 0.02
    bulk = bulk_mask(prof)
    fig, ax = plt.subplots(1, 5, figsize=(17, 4.6), sharey=True)
    a = ax[0]
    a.plot(m["phi"][show], zeta[show], "k-")
    a.axhspan(zeta[bulk].min(), zeta[bulk].max(), color="0.9", zorder=0)
    a.set_xlabel("packing fraction phi")
    a.set_ylabel("depth zeta / d (0: free surface)")
    a.set_title(f"int phi dz: err {s['mass_balance_err']:.1e}")
    a = ax[1]
    a.errorbar(m["u"][show, 1], zeta[show], xerr=e["u"][show, 1], fmt="b-", ecolor="0.6")
    a.set_xlabel("u_y [m/s]")
    a.set_title(f"u_top {s['u_top']:.3f}, slip {s['u_slip']:.3f} m/s")
    a = ax[2]
    a.plot(m["sigma_zz"][show], zeta[show], "k-", label="sigma_zz (contact + kinetic)")
    a.plot(m["weight_zz"][show], zeta[show], "r--", label="weight above")
    a.plot(m["sigma_yzeta"][show], zeta[show], "b-", label="sigma_y zeta")
    a.plot(m["sigma_xzeta"][show], zeta[show], "g-", lw=0.8, label="sigma_x zeta")
    a.set_xlabel("stress [Pa]")
    a.legend(fontsize=7)
    a.set_title(f"weight balance (bulk): {s['weight_balance_err']:.2%}")
    a = ax[3]
    a.errorbar(m["mu"][show], zeta[show], xerr=e["mu"][show], fmt="k-", ecolor="0.6")
    a.axvline(s["tan_theta"], color="r", ls="--", label="tan theta")
    a.set_xlim(0, 1)
    a.set_xlabel("mu = sigma_y zeta / sigma_zz")
    a.legend(fontsize=7)
    a.set_title(f"bulk ratio/tan: {s['stress_ratio_rel_dev']:+.2%}")
    a = ax[4]
    a.errorbar(m["I"][show], zeta[show], xerr=e["I"][show], fmt="m-", ecolor="0.6")
    a.set_xlabel("I = |gamma_dot| d / sqrt(P/rho_p)")
    a.set_xlim(0, max(0.05, 2.5 * s["I_bulk"]))
    a.set_title(f"I_bulk {s['I_bulk']:.3f}, phi_bulk {s['phi_bulk']:.3f}")
    ax[0].invert_yaxis()
    k = prof.kernel
    fig.suptitle((title or Path(prof.info["run_dir"]).name)
                 + f": theta {math.degrees(prof.theta):.2f} deg, {k['kernel']} kernel w = "
                 f"{k['width'] / d:.2g} d, {prof.n_blocks} time blocks of "
                 f"{prof.info['block_s']:.2g} s, steady: {s['steady']} (grey: bulk)",
                 fontsize=9)
    fig.tight_layout()
    return save_png(fig, path)


def plot_overview(profs: list, path, title: str = "") -> Path:
    """All runs' depth profiles in one figure: phi, u_y, and the two stress self-checks
    (sigma_zz / weight above - 1, and sigma_y zeta / sigma_zz / tan theta - 1), bulk marked."""
    from continuum.tools.figures import pyplot
    plt = pyplot()
    from continuum.tools.io import save_png
    fig, ax = plt.subplots(1, 4, figsize=(15, 4.8), sharey=True)
    cmap = plt.get_cmap("viridis")
    for i, p in enumerate(profs):
        m, e = p.mean_fields(), p.errors()
        zs = p.info["z_surface"]
        zeta = (zs - p.z) / p.d
        show = m["phi"] > 0.05
        b = bulk_mask(p)
        c = cmap(i / max(1, len(profs) - 1))
        lab = f"{math.degrees(p.theta):.1f} deg"
        ax[0].plot(m["phi"][show], zeta[show], color=c, label=lab)
        ax[1].plot(m["u"][show, 1], zeta[show], color=c)
        with np.errstate(invalid="ignore", divide="ignore"):
            w = m["sigma_zz"] / m["weight_zz"] - 1
            r = m["mu"] / math.tan(p.theta) - 1
            we = e["sigma_zz"] / m["weight_zz"]
            re_ = e["mu"] / math.tan(p.theta)
        ax[2].plot(w[b], zeta[b], color=c)
        ax[2].fill_betweenx(zeta[b], (w - 2 * we)[b], (w + 2 * we)[b], color=c, alpha=0.15)
        ax[3].plot(r[b], zeta[b], color=c)
        ax[3].fill_betweenx(zeta[b], (r - 2 * re_)[b], (r + 2 * re_)[b], color=c, alpha=0.15)
    for a in ax[2:]:
        a.axvline(0, color="k", lw=0.8)
        for x in (-0.02, 0.02):
            a.axvline(x, color="r", ls=":", lw=0.8)
    ax[0].set_xlabel("packing fraction phi")
    ax[0].set_ylabel("depth zeta / d (0: free surface)")
    ax[0].legend(fontsize=7)
    ax[1].set_xlabel("u_y [m/s]")
    ax[2].set_xlabel("sigma_zz / weight above - 1 (bulk, +-2 err)")
    ax[3].set_xlabel("(sigma_y zeta / sigma_zz) / tan theta - 1 (bulk, +-2 err)")
    ax[2].set_xlim(-0.08, 0.08)
    ax[3].set_xlim(-0.15, 0.15)
    ax[0].invert_yaxis()
    k = profs[0].kernel if profs else {}
    nbs = sorted({p.n_blocks for p in profs})
    fig.suptitle((title or "depth profiles") + (f": {k.get('kernel', '')} kernel w = "
                                                f"{k.get('width', 0) / profs[0].d:.2g} d, "
                                                f"{nbs[0]}-{nbs[-1]} time blocks per run; "
                                                f"red: +-2 %" if profs else ""), fontsize=9)
    fig.tight_layout()
    return save_png(fig, path)
