"""Response of the oscillated mu(I) layer from the nonlinear time-domain solver (physical units in/out).

``solve_response(layer, forcing, ...) -> Response``: scales the problem (s = z/h, t' = t/t_eta,
v = u/u_top; continuum.params), time-steps it to its periodic steady state (continuum.bdf:
BDF4 + Newton on the graded finite-volume grid of continuum.discretize) and reports

    f, tau = t_eta f, phase_lag_rad (surface behind base, first harmonic, unwrapped along depth from
    the base; a lag is positive), amplitude_ratio (|surface| / |base|, first harmonic), harmonics
    (|k-th| / |1st| of u_x at the surface; |k-th| of u_y at the surface over u_top),
    delta_u_top_rel (change of the mean downhill surface speed, relative to the discrete steady
    state), periods used, converged flag, wall_s, and the closed-form linear values for comparison.

``response_curve(layer, freqs, ...)``: one Response per frequency (same amplitude spec).
``curve_work_precision(...)``: wall time per 10-frequency curve against the max phase error vs the
closed form, for grids / steps per period / methods / backends (used by ``drumrheo bench continuum``).
``auto_cells(tau)``: the default grid: 120 cells up to tau = 3, growing like tau^{3/4} beyond (the
u_x wave has to be resolved near the base; measured error ~ tau^{1.6} / N^{2.2}).
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .tools.errors import InputError, check_range
from .params import BaseOscillation, LayerParams

METHODS = {"bdf2": 2, "bdf3": 3, "bdf4": 4}
BACKENDS = ("numba", "numpy")
from .discretize import DEFAULT_BASE_REFINE as BASE_REFINE   # the default grid also refines toward the base
from .resolution import DEFAULT_CELLS, DEFAULT_STEPS, auto_cells, auto_steps  # noqa: F401 (re-exported)

@dataclass
class Response:
    f: float
    tau: float
    phase_lag_rad: float
    amplitude_ratio: float
    t_eta: float
    u_top: float
    wall_s: float
    phi: float
    closed_form_phase_lag_rad: float
    closed_form_amplitude_ratio: float
    amplitude_over_u_top: float
    velocity_amplitude: float
    harmonics: dict
    delta_u_top_rel: float
    periods: int
    converged: bool
    cells: int
    steps_per_period: int
    method: str
    backend: str
    epsilon: float
    newton_iters_per_step: float
    lag_profile: np.ndarray | None = field(default=None, repr=False)
    amp_profile: np.ndarray | None = field(default=None, repr=False)
    s_nodes: np.ndarray | None = field(default=None, repr=False)

    def to_dict(self, profiles: bool = False) -> dict:
        d = asdict(self)
        for k in ("lag_profile", "amp_profile", "s_nodes"):
            v = d.pop(k)
            if profiles and v is not None:
                d[k] = np.asarray(v).tolist()
        return d


def check_solver_args(cells, steps_per_period, method, backend, eps_phys, grading, grid_base=0.0):
    if cells != "auto":
        if not (isinstance(cells, (int, np.integer)) and 8 <= int(cells) <= 20000):
            raise InputError("cells", cells, "'auto' or an integer 8 <= cells <= 20000")
    if steps_per_period != "auto" and not (isinstance(steps_per_period, (int, np.integer))
                                            and 8 <= int(steps_per_period) <= 100000):
        raise InputError("steps_per_period", steps_per_period,
                         "'auto' or an integer 8 <= steps_per_period <= 100000")
    check_range("grid_base", grid_base, 0.0, 1.0, lo_open=False, hi_open=True)
    if method not in METHODS:
        raise InputError("method", method, " | ".join(METHODS))
    if backend not in BACKENDS:
        raise InputError("backend", backend, " | ".join(BACKENDS))
    check_range("epsilon", eps_phys, 0.0, None, lo_open=False, unit="1/s")
    check_range("grading", grading, 1.0, 3.0, lo_open=False)


def solve_response(layer: LayerParams, forcing: BaseOscillation, *, cells="auto", steps_per_period="auto",
                   method="bdf4", backend="numba", eps_phys=0.0, grading=4.0 / 3.0,
                   grid_base=BASE_REFINE, max_periods=5000, on_fail="raise", tol_phase=1e-5,
                   tol_amp=1e-5, tol_mean=None, start="linear", newton_rtol=1e-7,
                   accelerate=False) -> Response:
    """Time-domain response of ``layer`` to the base oscillation ``forcing`` (see module docstring).

    Defaults: ``cells="auto"`` = auto_cells(tau, a), ``steps_per_period="auto"`` = auto_steps(tau, a),
    the grid refined toward the base (``grid_base`` 0.8): within 1e-4 rad of the refined answer
    for tau <= 3, a <= 1 (SOLVER.md "Default grid").

    Raises InputError (zero amplitude: the phase is undefined; bad solver options) before any work,
    continuum.bdf.SolverError if Newton fails or (``on_fail="raise"``) no periodic state is
    reached within ``max_periods`` (``on_fail="warn"``: RuntimeWarning and converged=False)."""
    from . import discretize as D
    from . import linear
    from .bdf import integrate_periodic

    if not isinstance(layer, LayerParams):
        raise InputError("layer", type(layer).__name__, "a continuum.params.LayerParams")
    if not isinstance(forcing, BaseOscillation):
        raise InputError("forcing", type(forcing).__name__, "a continuum.params.BaseOscillation")
    check_solver_args(cells, steps_per_period, method, backend, eps_phys, grading, grid_base)
    V = forcing.velocity_amplitude(layer)
    a = V / layer.u_top
    if not a > 0:
        raise InputError("amplitude", V, "velocity amplitude > 0 [m/s]",
                         "zero amplitude: the phase lag is undefined")
    if not a <= 100:
        raise InputError("amplitude", V, f"amplitude <= 100 u_top = {100 * layer.u_top:.4g} m/s")
    tau = float(layer.tau(forcing.f))
    if not (1e-4 <= tau <= 100):
        raise InputError("f", forcing.f, f"{1e-4 / layer.t_eta:.4g} <= f <= {100 / layer.t_eta:.4g} Hz "
                         f"(1e-4 <= tau = t_eta f <= 100, t_eta = {layer.t_eta:.4g} s)")
    n = auto_cells(tau, a) if cells == "auto" else int(cells)
    steps_per_period = auto_steps(tau, a) if steps_per_period == "auto" else int(steps_per_period)
    t0 = time.perf_counter()
    grid = D.Grid(n, grading=grading, base=grid_base)
    co = D.Coeffs.from_layer(layer, eps_phys=eps_phys)
    sol = integrate_periodic(grid, co, a, 2.0 * math.pi * tau, forcing.phase,
                             steps_per_period=int(steps_per_period), order=METHODS[method],
                             backend=backend, max_periods=max_periods, on_fail=on_fail,
                             tol_phase=tol_phase, tol_amp=tol_amp, tol_mean=tol_mean, start=start,
                             newton_rtol=newton_rtol, accelerate=accelerate)
    wall = time.perf_counter() - t0
    return Response(
        f=float(forcing.f), tau=tau, phase_lag_rad=sol.phase_lag_rad,
        amplitude_ratio=sol.amplitude_ratio, t_eta=layer.t_eta, u_top=layer.u_top, wall_s=wall,
        phi=layer.phi, closed_form_phase_lag_rad=float(linear.phase_lag(tau)),
        closed_form_amplitude_ratio=float(linear.amplitude_ratio(tau)),
        amplitude_over_u_top=a, velocity_amplitude=V, harmonics=sol.harmonics,
        delta_u_top_rel=sol.delta_u_top_rel, periods=sol.periods, converged=sol.converged,
        cells=n, steps_per_period=int(steps_per_period), method=method, backend=backend,
        epsilon=float(eps_phys), newton_iters_per_step=sol.newton_iters / max(sol.steps, 1),
        lag_profile=sol.lag_profile, amp_profile=sol.amp_profile, s_nodes=grid.s)


def response_curve(layer, freqs, *, ratio=None, velocity=None, displacement=None, phase=0.0,
                   progress=False, **kw) -> list[Response]:
    """One :class:`Response` per frequency; the amplitude is given once (ratio / velocity / displacement)."""
    freqs = [float(f) for f in np.atleast_1d(freqs)]
    forcings = [BaseOscillation(f, ratio=ratio, velocity=velocity, displacement=displacement, phase=phase)
                for f in freqs]
    for fo in forcings:        # validate everything before any work
        if not fo.velocity_amplitude(layer) > 0:
            raise InputError("amplitude", fo.velocity_amplitude(layer), "velocity amplitude > 0 [m/s]",
                             "zero amplitude: the phase lag is undefined")
    it = forcings
    if progress:
        from tqdm import tqdm
        it = tqdm(forcings, desc="continuum response", unit="f", leave=False)
    return [solve_response(layer, fo, **kw) for fo in it]


def curve_work_precision(cells=(40, 80, 120, 160, 320), steps=(25, 50, 100), methods=("bdf2", "bdf4"),
                         backends=("numba",), taus=None, a=1e-3, repeats=3, layer=None,
                         numpy_max_cells=160) -> list[dict]:
    """Work-precision rows for one 10-frequency curve (tau = 0.02..2, log spaced) in the linear regime.

    Each row: cells, steps_per_period, method, backend, curve_ms (median of ``repeats`` wall times
    of the whole curve, repeats interleaved over the settings; numba compile excluded by a warm-up),
    max_err_rad (max |dphi - closed form|), periods (total over the curve). The numpy twin is run once per setting (repeats = 1) and only
    for cells <= numpy_max_cells (it is ~100x slower)."""
    from . import linear
    from .discretize import Coeffs, Grid
    from .bdf import integrate_periodic
    layer = layer or LayerParams()
    taus = np.geomspace(0.02, 2.0, 10) if taus is None else np.asarray(taus, float)
    co = Coeffs.from_layer(layer)
    exact = linear.phase_lag(taus)
    integrate_periodic(Grid(16), co, a, 2 * math.pi * 0.5, steps_per_period=16)     # compile/warm up
    settings = [(be, meth, int(n), int(M)) for be in backends for meth in methods for n in cells
                for M in steps if not (be == "numpy" and n > numpy_max_cells)]
    grids = {n: Grid(n, base=BASE_REFINE) for (_b, _m, n, _M) in settings}   # the solvers' grid
    times = {k: [] for k in settings}
    errs, pers = {}, {}
    # repeats interleaved round-robin over the settings, so that a shared machine's load drifts
    # affect every setting alike; the numpy twin runs once.
    for rep in range(max(1, int(repeats))):
        for key in settings:
            be, meth, n, M = key
            if be == "numpy" and rep > 0:
                continue
            t0 = time.perf_counter()
            lag, per = [], 0
            for tau in taus:
                s = integrate_periodic(grids[n], co, a, 2 * math.pi * tau, steps_per_period=M,
                                       order=METHODS[meth], backend=be)
                lag.append(s.phase_lag_rad)
                per += s.periods
            times[key].append(time.perf_counter() - t0)
            errs[key] = float(np.max(np.abs(np.asarray(lag) - exact)))
            pers[key] = per
    rows = []
    for key in settings:
        be, meth, n, M = key
        rows.append({"cells": n, "steps_per_period": M, "method": meth, "backend": be,
                     "curve_ms": 1e3 * float(np.median(times[key])), "max_err_rad": errs[key],
                     "periods": pers[key], "repeats": len(times[key]),
                     "tau_min": float(taus[0]), "tau_max": float(taus[-1]), "a": a})
    return rows
