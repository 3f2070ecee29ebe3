"""Response curves delta_phi(f) and the paper's parameter sweep (over 800 curves).

Grid (default, the paper's ranges): d in {1, 2, 3} mm, theta = 18..28 deg every 1 deg,
h in {7, 9, 11, 13, 15} mm, mu_s in {0.33, 0.36, 0.39, 0.42}, mu_2 in {0.55, 0.58, 0.61, 0.64},
I0 = 0.279, rho_p = 2500, phi = 0.6: 2640 combinations; inadmissible ones (theta <= atan mu_s or
theta >= atan mu_2: no steady flow) are dropped and counted with their reason.

Frequencies (``freq_mode``):
  * "physical" (default): the experiment's f = 0.5..4 Hz, 10 log-spaced frequencies per curve;
    tau = t_eta f then covers ~3e-4..11 over the grid (t_eta spans 0.5 ms..2.8 s), so the
    collapse is visible over tau ~ 0.01..3 from the ensemble, as in the paper's figure.
  * "tau": 10 log-spaced tau in [0.01, 3] per curve (f = tau / t_eta).
Amplitude (``amplitude``): "linear" (the exact a -> 0 limit: discrete linear solve), a float =
fraction of u_top (e.g. 0.1), or "disp:<A in m>" = a fixed physical displacement A (base velocity
2 pi f A, so a = 2 pi f A / u_top varies from curve to curve and collapse fails where a is large).

Grid: per point from (tau, a) (``n_cells="auto"``, the time-domain solver's rule response.auto_cells:
120 cells up to tau ~ 2 at small amplitude, 953 at the sweep's largest tau = 11.2; refined toward the
base), so every point is within 1e-4 rad of the closed form at small amplitude (worst 5.3e-5);
column ``n_cells``.

The scaled problem depends only on (theta, mu_s, mu_2, tau, a). ``dedup=True`` solves each distinct
scaled point once (exact matches of the key; effective in "tau" mode, useless in "physical" mode
where tau differs from curve to curve); the full un-deduplicated sweep is the default.

Parallel: a process pool (``workers``, default 2) over chunks of curves, tqdm bar on stderr;
each worker is limited to one BLAS thread (``_limit_blas_threads``).
Resumable: each finished chunk is written atomically to ``<out>/chunks/chunk_XXXXX.npz``; a rerun
with the same settings skips finished chunks (the settings digest is part of the chunk folder).
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from .tools.errors import InputError
from .tools.io import to_json
from .params import G

DEFAULT_GRID = {
    "d": [1e-3, 2e-3, 3e-3],
    "theta_deg": [float(t) for t in range(18, 29)],
    "h": [7e-3, 9e-3, 11e-3, 13e-3, 15e-3],
    "mu_s": [0.33, 0.36, 0.39, 0.42],
    "mu_2": [0.55, 0.58, 0.61, 0.64],
}
F_PHYSICAL = (0.5, 4.0)
TAU_WINDOW = (0.01, 3.0)
N_FREQ = 10
COLUMNS = ["curve", "d", "theta_deg", "h", "mu_s", "mu_2", "t_eta", "u_top", "f", "tau", "a",
           "phase_lag_rad", "amplitude_ratio", "du_top_rel", "harmonic3_rel", "newton_iters", "ok",
           "n_cells"]


@dataclass
class SweepPlan:
    layers: list                      # admissible LayerParams
    dropped: list                     # dicts: parameters + reason
    freqs: list                       # per curve: np.ndarray of f [Hz]
    amplitude: object
    settings: dict = field(default_factory=dict)

    @property
    def n_curves(self) -> int:
        return len(self.layers)


def parse_amplitude(spec):
    """'linear' | float fraction of u_top | 'disp:<m>' -> ('linear', 0) | ('ratio', x) | ('disp', A)."""
    if spec is None or spec == "linear" or spec == 0 or spec == "0":
        return ("linear", 0.0)
    if isinstance(spec, str) and spec.startswith("disp:"):
        try:
            A = float(spec[5:])
        except ValueError:
            raise InputError("amplitude", spec, "'linear', a fraction of u_top, or 'disp:<A in m>'") from None
        if not (A > 0 and math.isfinite(A)):
            raise InputError("amplitude", spec, "displacement A > 0 [m]")
        return ("disp", A)
    try:
        x = float(spec)
    except (TypeError, ValueError):
        raise InputError("amplitude", spec, "'linear', a fraction of u_top, or 'disp:<A in m>'") from None
    if not (0 <= x <= 10 and math.isfinite(x)):
        raise InputError("amplitude", spec, "0 <= a <= 10 (fraction of u_top)")
    return ("linear", 0.0) if x == 0 else ("ratio", x)


def amplitude_ratio(amp, layer, f):
    kind, x = amp
    if kind == "linear":
        return np.zeros_like(np.asarray(f, float))
    if kind == "ratio":
        return np.full_like(np.asarray(f, float), x)
    return 2 * np.pi * np.asarray(f, float) * x / layer.u_top


def plan_sweep(grid: dict | None = None, freq_mode: str = "physical", n_freq: int = N_FREQ,
               f_range=F_PHYSICAL, tau_window=TAU_WINDOW, amplitude="linear", i0=0.279,
               rho_p=2500.0, phi=0.6, g=G) -> SweepPlan:
    from .params import LayerParams
    grid = {**DEFAULT_GRID, **(grid or {})}
    if freq_mode not in ("physical", "tau"):
        raise InputError("freq_mode", freq_mode, "'physical' or 'tau'")
    if not (2 <= int(n_freq) <= 200):
        raise InputError("n_freq", n_freq, "2 <= n_freq <= 200")
    amp = parse_amplitude(amplitude)
    layers, dropped, freqs = [], [], []
    for d, th, h, ms, m2 in itertools.product(grid["d"], grid["theta_deg"], grid["h"],
                                              grid["mu_s"], grid["mu_2"]):
        lo, hi = math.degrees(math.atan(ms)), math.degrees(math.atan(m2))
        rec = {"d": d, "theta_deg": th, "h": h, "mu_s": ms, "mu_2": m2}
        if th <= lo:
            dropped.append({**rec, "reason": f"theta <= atan(mu_s) = {lo:.3f} deg (layer stops)"})
            continue
        if th >= hi:
            dropped.append({**rec, "reason": f"theta >= atan(mu_2) = {hi:.3f} deg (layer accelerates)"})
            continue
        L = LayerParams(d=d, theta_deg=th, h=h, mu_s=ms, mu_2=m2, i0=i0, rho_p=rho_p, phi=phi, g=g)
        layers.append(L)
        if freq_mode == "physical":
            freqs.append(np.geomspace(f_range[0], f_range[1], n_freq))
        else:
            freqs.append(np.geomspace(tau_window[0], tau_window[1], n_freq) / L.t_eta)
    settings = {"grid": grid, "freq_mode": freq_mode, "n_freq": int(n_freq),
                "f_range": list(f_range), "tau_window": list(tau_window), "amplitude": list(amp),
                "i0": i0, "rho_p": rho_p, "phi": phi, "g": g}
    return SweepPlan(layers, dropped, freqs, amp, settings)


# ---------------------------------------------------------------------------------------------
# one curve
# ---------------------------------------------------------------------------------------------
def nt_for_amplitude(nt, a, tau=0.0):
    """Collocation times: ``nt`` is a minimum, raised to 16 for a > 0.3 and 32 for a > 1 (u_top),
    where the higher harmonics grow (the starting values of periodic's nt="auto"), and to 16 for
    tau > 3 at a > 0.01: at a = 0.1 the Nt = 8 truncation error of delta_phi grows with tau
    (vs Nt = 32: 1.7e-5 rad at tau = 3, 5.2e-5 at 5, 1.2e-4 at 8, 1.9e-4 at 11.2; Nt = 16: < 1e-9;
    at a = 0.01 Nt = 8 is within 2e-9)."""
    if nt == "auto":
        return "auto"
    nt = int(nt)
    if a > 1.0:
        return max(nt, 32)
    if a > 0.3 or (round(float(tau), 9) > 3.0 and a > 0.01):     # rounded: see cells_for_tau
        return max(nt, 16)
    return nt


def _regrid(w, old, new):
    """Node values (N_old, 2, nt) of a correction that vanishes at the base (s = 1) -> the nodes of
    ``new`` (linear interpolation in s); identity when the grids are the same."""
    if old.n_cells == new.n_cells:
        return w
    out = np.empty((new.n_cells, w.shape[1], w.shape[2]))
    for c in range(w.shape[1]):
        for k in range(w.shape[2]):
            out[:, c, k] = np.interp(new.s[:-1], old.s, np.append(w[:, c, k], 0.0))
    return out


def response_curve(layer, freqs, amplitude="linear", n_cells: int | str = "auto", nt: int | str = 8,
                   backend: str = "numba", tau_override=None) -> dict:
    """delta_phi(f) of one layer: arrays f, tau, a, phase_lag_rad, amplitude_ratio, du_top_rel, ...

    n_cells: "auto" (default) chooses the grid per point from tau with the time-domain solver's rule
    (periodic.cells_for_tau = response.auto_cells(tau, a)), so every point stays within 1e-4 rad of
    the closed form at small amplitude up to the
    sweep's tau ~ 11; an integer fixes the grid for the whole curve.
    Frequencies are solved in increasing tau; Newton starts from the linear periodic state at this
    tau plus the nonlinear correction of the previous frequency (scaled by (a/a_prev)^3 for u_x and
    (a/a_prev)^2 for u_y; interpolated in s when the grid changes): ~2 Newton iterations per point.
    A point that fails raises periodic.ConvergenceError (the sweep records it as not ok).
    """
    from . import periodic as P
    amp = parse_amplitude(amplitude) if not isinstance(amplitude, tuple) else amplitude
    f = np.asarray(freqs, dtype=float)
    tau = np.asarray(layer.tau(f) if tau_override is None else tau_override, dtype=float)
    a = amplitude_ratio(amp, layer, f)
    grids = {}

    def grid_for(t, aa):
        n = P.resolve_cells(n_cells, t, aa)
        if n not in grids:
            grids[n] = P.make_grid(n)
        return grids[n]
    out = {k: np.zeros(f.size) for k in ("phase_lag_rad", "amplitude_ratio", "du_top_rel",
                                          "harmonic3_rel", "newton_iters", "n_cells")}
    corr = None          # nonlinear correction (state - linear start) of the previous frequency
    for j in np.argsort(tau):
        ntj = nt_for_amplitude(nt, a[j], tau[j])
        grid = grid_for(float(tau[j]), float(a[j]))
        guess = None
        lin = P._initial_state(grid, float(tau[j]), float(a[j]), ntj) \
            if ntj != "auto" and a[j] > 0 else None
        if corr is not None and lin is not None:
            s_ = a[j] / a_prev       # predictor: linear start at this tau + the scaled correction
            guess = lin + _regrid(P._resample(corr, ntj), corr_grid, grid) * \
                np.array([s_ ** 3, s_ ** 2])[None, :, None]
        r = P.solve_periodic(layer.theta_deg, layer.mu_s, layer.mu_2, float(tau[j]), float(a[j]),
                             nt=ntj, backend=backend, grid=grid, guess=guess)
        if r.v is not None and lin is not None and r.nt == ntj:
            corr = r.v - lin
            corr_grid = grid
            a_prev = float(a[j])
        else:
            corr = None
        out["phase_lag_rad"][j] = r.phase_lag_rad
        out["amplitude_ratio"][j] = r.amplitude_ratio
        out["du_top_rel"][j] = r.du_top_rel
        out["harmonic3_rel"][j] = r.harmonics[2] if r.harmonics.size > 2 else 0.0
        out["newton_iters"][j] = r.newton_iters
        out["n_cells"][j] = grid.n_cells
    out.update(f=f, tau=tau, a=a, t_eta=layer.t_eta, u_top=layer.u_top)
    return out


def _curve_rows(idx, layer, freqs, amp, n_cells, nt, backend):
    from .periodic import ConvergenceError
    try:
        c = response_curve(layer, freqs, amp, n_cells=n_cells, nt=nt, backend=backend)
        ok = np.ones(len(freqs))
    except ConvergenceError:              # retry point by point so one hard point does not sink all
        f = np.asarray(freqs, float)
        c = {k: np.full(f.size, np.nan) for k in ("phase_lag_rad", "amplitude_ratio", "du_top_rel",
                                                   "harmonic3_rel", "newton_iters")}
        from .periodic import resolve_cells
        c["n_cells"] = np.array([resolve_cells(n_cells, t, aa) for t, aa in
                                 zip(layer.tau(f), amplitude_ratio(amp, layer, f))], float)
        ok = np.zeros(f.size)
        for j in range(f.size):
            try:
                cj = response_curve(layer, f[j:j + 1], amp, n_cells=n_cells, nt="auto", backend=backend)
                for k in c:
                    c[k][j] = cj[k][0]
                ok[j] = 1
            except ConvergenceError:
                pass
        c.update(f=f, tau=layer.tau(f), a=amplitude_ratio(amp, layer, f))
    n = len(freqs)
    rows = np.empty((n, len(COLUMNS)))
    base = [idx, layer.d, layer.theta_deg, layer.h, layer.mu_s, layer.mu_2, layer.t_eta, layer.u_top]
    for j in range(n):
        rows[j] = base + [c["f"][j], c["tau"][j], c["a"][j], c["phase_lag_rad"][j],
                          c["amplitude_ratio"][j], c["du_top_rel"][j], c["harmonic3_rel"][j],
                          c["newton_iters"][j], ok[j], c["n_cells"][j]]
    return rows


_BLAS_LIMIT = None


def _limit_blas_threads():
    """Process-pool initializer: one BLAS/LAPACK thread per worker (the pool already has one worker
    per core). The numba kernels call no BLAS, but the numpy twin (backend="numpy") and large-Nt
    points (nt="auto" retries reach Nt = 64..128) call np.linalg.solve on 2Nt x 2Nt blocks, where
    multithreaded OpenBLAS in 2 workers on 2 cores spins: measured (8 curves x 2 f, numpy backend,
    Nt = 64, 2 workers, shared machine) 108 s and 178 s with OpenBLAS' default 2 threads per worker
    vs 9.9 s with 1. Only the workers are limited (threadpoolctl), never the parent or the tests."""
    global _BLAS_LIMIT
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:                       # pragma: no cover - a dependency in pyproject.toml
        return
    _BLAS_LIMIT = threadpool_limits(limits=1, user_api="blas")


def _run_chunk(args):
    items, amp, n_cells, nt, backend, path = args
    t0, c0 = time.perf_counter(), time.process_time()
    rows = np.concatenate([_curve_rows(i, L, f, amp, n_cells, nt, backend) for i, L, f in items])
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0      # all threads of this worker: cpu/wall > 1 = threads spinning
    if path is not None:
        tmp = path + ".tmp.npz"
        np.savez(tmp, rows=rows, wall=wall, cpu=cpu)
        os.replace(tmp, path)
    return rows, wall, cpu


def _settings_digest(plan, n_cells, nt, dedup):
    s = json.dumps({**plan.settings, "n_cells": n_cells, "nt": nt, "dedup": dedup},
                   sort_keys=True, default=str)
    return hashlib.sha256(s.encode()).hexdigest()[:12]


def run_sweep(plan: SweepPlan, n_cells: int | str = "auto", nt: int | str = 8, workers: int = 2,
              backend: str = "numba", dedup: bool = False, out_dir: str | None = None,
              chunk_curves: int = 16, progress: bool = True, executor=None) -> dict:
    """Solve every curve of the plan. Returns {'table': (rows, COLUMNS) array, 'wall_s', ...}.

    ``executor``: any ``concurrent.futures.Executor`` (e.g. a Dask client's
    ``get_executor()``, see continuum.tools.cluster) instead of the local process pool; chunks
    already on disk (``out_dir``) are not solved again, so a killed sweep resumes."""
    from concurrent.futures import ProcessPoolExecutor
    from tqdm import tqdm
    t0 = time.perf_counter()
    items = [(i, L, f) for i, (L, f) in enumerate(zip(plan.layers, plan.freqs))]
    mapping = None
    if dedup:                       # one representative per distinct scaled curve
        keys = {}
        mapping = []
        for i, L, f in items:
            a = amplitude_ratio(plan.amplitude, L, f)
            k = (L.scaled_key(), tuple(np.round(L.tau(f), 10)), tuple(np.round(a, 12)))
            mapping.append(keys.setdefault(k, len(keys)))
        rep = {}
        for (i, L, f), u in zip(items, mapping):
            rep.setdefault(u, (i, L, f))
        solve_items = [rep[u] for u in range(len(rep))]
    else:
        solve_items = items
    chunk_dir = None
    if out_dir is not None:
        chunk_dir = os.path.join(out_dir, "chunks", _settings_digest(plan, n_cells, nt, dedup))
        os.makedirs(chunk_dir, exist_ok=True)
    chunks = [solve_items[k:k + chunk_curves] for k in range(0, len(solve_items), chunk_curves)]
    results = [None] * len(chunks)
    todo = []
    for ci, ch in enumerate(chunks):
        path = None if chunk_dir is None else os.path.join(chunk_dir, f"chunk_{ci:05d}.npz")
        if path is not None and os.path.exists(path):
            with np.load(path) as z:
                results[ci] = (z["rows"], float(z["wall"]), float(z["cpu"]) if "cpu" in z else math.nan)
        else:
            todo.append((ci, (ch, plan.amplitude, n_cells, nt, backend, path)))
    resumed = len(chunks) - len(todo)
    bar = tqdm(total=len(chunks), initial=resumed, desc="sweep chunks", unit="chunk",
               disable=not progress, file=None)
    if executor is not None:
        from concurrent.futures import as_completed
        futs = {executor.submit(_run_chunk, a): ci for ci, a in todo}
        for fu in as_completed(futs):
            results[futs[fu]] = fu.result()
            bar.update(1)
    elif workers <= 1 or len(todo) <= 1:
        for ci, a in todo:
            results[ci] = _run_chunk(a)
            bar.update(1)
    else:
        with ProcessPoolExecutor(max_workers=workers, initializer=_limit_blas_threads) as ex:
            futs = {ex.submit(_run_chunk, a): ci for ci, a in todo}
            from concurrent.futures import as_completed
            for fu in as_completed(futs):
                results[futs[fu]] = fu.result()
                bar.update(1)
    bar.close()
    table = np.concatenate([r[0] for r in results]) if results else np.zeros((0, len(COLUMNS)))
    if dedup:                       # expand representatives to every curve
        by_curve = {int(i): table[table[:, 0] == i] for i in np.unique(table[:, 0])}
        rep_index = {u: solve_items[u][0] for u in range(len(solve_items))}
        full = []
        for (i, L, f), u in zip(items, mapping):
            rows = by_curve[rep_index[u]].copy()
            rows[:, 0:8] = [i, L.d, L.theta_deg, L.h, L.mu_s, L.mu_2, L.t_eta, L.u_top]
            rows[:, 8] = f
            full.append(rows)
        table = np.concatenate(full) if full else table
    return {"table": table, "columns": COLUMNS, "wall_s": time.perf_counter() - t0,
            "n_curves": plan.n_curves, "n_solved_curves": len(solve_items),
            "n_dropped": len(plan.dropped), "resumed_chunks": resumed,
            "n_failed_points": int(np.sum(table[:, COLUMNS.index("ok")] == 0)),
            # summed over chunks (resumed ones included): the workers' CPU time over their wall
            # time; ~1 means no BLAS/OpenMP threads spinning beside the numba kernels
            "chunk_wall_s": float(sum(r[1] for r in results)),
            "chunk_cpu_s": float(sum(r[2] for r in results))}


def write_table(path: str, table: np.ndarray, meta: dict | None = None) -> None:
    """CSV of the sweep (atomic): a '# ' JSON header line with the settings, then the columns."""
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        fh.write("# " + to_json(meta or {}) + "\n")          # strict: no NaN in the header
        fh.write(",".join(COLUMNS) + "\n")
        np.savetxt(fh, table, delimiter=",", fmt="%.10g")
    os.replace(tmp, path)


def read_table(path: str):
    with open(path) as fh:
        meta = json.loads(fh.readline()[2:])
        cols = fh.readline().strip().split(",")
    tab = np.loadtxt(path, delimiter=",", skiprows=2, ndmin=2)
    return tab, cols, meta


def drop_summary(plan: SweepPlan) -> dict:
    out = {"total": plan.n_curves + len(plan.dropped), "kept": plan.n_curves,
           "dropped": len(plan.dropped), "below_atan_mu_s": 0, "above_atan_mu_2": 0}
    for d in plan.dropped:
        out["below_atan_mu_s" if "mu_s" in d["reason"] else "above_atan_mu_2"] += 1
    return out
