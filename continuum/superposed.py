"""The layer under the DEM's own base law: superposed sinusoids at finite amplitude.

``solve_law(layer, law, solver="response"|"periodic", u_top=None, ...) -> dict``:
one entry per sinusoid in ``components`` (f, f_solved, tau, a = V/u_top, phase, phase_lag_rad,
amplitude_ratio, u_top, t_eta, harmonic3_rel, closed form beside it, optional depth profiles) and
the law's global results (change of the mean flow ``delta_u_top_rel``, periods / Nt, grid, the
common period). ``solver="response"``: BDF4 time stepping to the periodic state over the common
period (continuum.bdf.integrate_superposed); ``"periodic"``: harmonic balance over the common period
(continuum.periodic.solve_periodic_superposed). The two are independent second methods of each other
(test: tests/continuum/test_superposed.py).

Scaling: with ``u_top`` (a run's measured surface speed) t_eta = 3 u_top/(2 tan(theta) g cos(theta))
(params.t_eta_from_u_top, mu = tan theta in steady flow), a_k = V_k/u_top; otherwise the layer's own steady u_top and t_eta.

Defaults (cells, steps) come from the error model of response.auto_cells / auto_steps evaluated at
each component's tau and the SUMMED amplitude (the nonlinearity sees the total base shear); the
largest over the components is used.

``with_band(layer_fn, material, ...)``: the same solve for laws sampled from the material's
uncertainty (continuum.material) -> ``phase_lag_band`` (and ``amplitude_ratio_band``) per component.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .tools.errors import InputError
from .params import BaseLaw, LayerParams, t_eta_from_u_top

SOLVERS = ("response", "periodic")


def scaled_law(layer: LayerParams, law: BaseLaw, u_top: float | None = None) -> dict:
    """tau0, n_k, a_k, phases, u_top, t_eta of ``law`` on ``layer`` (validated, before any work)."""
    if not isinstance(layer, LayerParams):
        raise InputError("layer", type(layer).__name__, "a continuum.params.LayerParams")
    if not isinstance(law, BaseLaw):
        raise InputError("law", type(law).__name__, "a continuum.params.BaseLaw")
    u = layer.u_top if u_top is None else float(u_top)
    t_eta = layer.t_eta if u_top is None else t_eta_from_u_top(u, layer.mu, layer.theta, layer.g)
    f0, ns = law.harmonics()
    amps, V = [], []
    for i, c in enumerate(law.components):
        v = c.velocity_amplitude(layer, u)
        if not v > 0:
            raise InputError(f"forcing.components[{i}].amplitude", v, "velocity amplitude > 0 [m/s]",
                             "zero amplitude: the phase lag is undefined")
        if not v / u <= 10:
            raise InputError(f"forcing.components[{i}].amplitude", v,
                             f"velocity amplitude <= 10 u_top = {10 * u:.4g} m/s")
        amps.append(v / u)
        V.append(v)
    tau0 = t_eta * f0
    for i, n in enumerate(ns):
        t = n * tau0
        if not (1e-4 <= t <= 100):
            raise InputError(f"forcing.components[{i}].frequency", law.components[i].f,
                             f"{1e-4 / t_eta:.4g} <= f <= {100 / t_eta:.4g} Hz (1e-4 <= tau = t_eta f "
                             f"<= 100, t_eta = {t_eta:.4g} s)")
    return {"tau0": tau0, "ns": tuple(ns), "a": tuple(amps), "V": tuple(V),
            "phases": tuple(float(c.phase) for c in law.components), "u_top": u, "t_eta": t_eta,
            "f0": f0, "u_top_law": layer.u_top, "t_eta_law": layer.t_eta}


def default_cells_steps(sc: dict) -> tuple[int, int]:
    from .resolution import auto_cells, auto_steps
    asum = float(sum(sc["a"]))
    taus = [n * sc["tau0"] for n in sc["ns"]]
    cells = max(auto_cells(t, asum) for t in taus)
    # steps per period of the FASTEST sinusoid; slower ones get proportionally more
    nmax = max(sc["ns"])
    steps = max(math.ceil(auto_steps(t, asum) * n / nmax) for t, n in zip(taus, sc["ns"]))
    return int(cells), int(10 * math.ceil(steps / 10))


def solve_law(layer: LayerParams, law: BaseLaw, *, solver: str = "response", u_top: float | None = None,
              cells="auto", steps_per_period="auto", nt="auto", method: str = "bdf4",
              backend: str = "numba", max_periods: int = 5000, on_fail: str = "raise",
              grid_base: float | None = None, profiles: bool = False, tol_phase: float = 1e-5) -> dict:
    """Periodic state of ``layer`` under ``law`` (see module docstring)."""
    from . import discretize as D
    from . import linear
    from .response import BASE_REFINE, METHODS, check_solver_args
    if solver not in SOLVERS:
        raise InputError("solver", solver, " | ".join(SOLVERS))
    gb = BASE_REFINE if grid_base is None else float(grid_base)
    check_solver_args(cells, steps_per_period, method, backend, 0.0, 4.0 / 3.0, gb)
    sc = scaled_law(layer, law, u_top)
    n_auto, m_auto = default_cells_steps(sc)
    n = n_auto if cells == "auto" else int(cells)
    t0 = time.perf_counter()
    fsol = law.solved_frequencies()
    comps = []
    if solver == "response":
        from .bdf import integrate_superposed
        M = m_auto if steps_per_period == "auto" else int(steps_per_period)
        grid = D.Grid(n, base=gb)
        co = D.Coeffs.from_layer(layer)
        sol = integrate_superposed(grid, co, sc["a"], sc["ns"], 2.0 * math.pi * sc["tau0"], sc["phases"],
                                   steps_per_period=M, order=METHODS[method], backend=backend,
                                   max_periods=max_periods, on_fail=on_fail, tol_phase=tol_phase,
                                   tol_amp=tol_phase)
        per = [(c["phase_lag_rad"], c["amplitude_ratio"], c["harmonics"].get("x3_over_x1", float("nan")),
                c["lag_profile"], c["amp_profile"]) for c in sol.components]
        glob = {"solver": "response", "method": method, "steps_per_period": M,
                "steps_per_common_period": M * max(sc["ns"]), "periods": sol.periods,
                "converged": bool(sol.converged), "delta_u_top_rel": sol.delta_u_top_rel,
                "newton_iters_per_step": sol.newton_iters / max(sol.steps, 1)}
        s_nodes = grid.s
    else:
        from .periodic import make_grid, solve_periodic_superposed
        pg = make_grid(n, base=gb)
        r = solve_periodic_superposed(layer.theta_deg, layer.mu_s, layer.mu_2, sc["tau0"], sc["ns"],
                                      sc["a"], sc["phases"], nt=nt, backend=backend, grid=pg)
        per = list(zip(r.phase_lag_rad, r.amplitude_ratio, r.harmonic3_rel, r.lag_profiles, r.amp_profiles))
        glob = {"solver": "periodic", "nt": r.nt, "converged": True, "delta_u_top_rel": r.du_top_rel,
                "spectral_tail": r.spectral_tail, "newton_iters": r.newton_iters}
        s_nodes = pg.s
    for k, (c, (lag, amp, h3, lp, ap)) in enumerate(zip(law.components, per)):
        tau = sc["ns"][k] * sc["tau0"]
        d = {"component": k, "f": float(c.f), "f_solved": float(fsol[k]), "tau": float(tau),
             "a": float(sc["a"][k]), "phase": float(c.phase), "velocity_amplitude": float(sc["V"][k]),
             "phase_lag_rad": float(lag), "amplitude_ratio": float(amp), "u_top": float(sc["u_top"]),
             "t_eta": float(sc["t_eta"]), "harmonic3_rel": float(h3),
             "closed_form_phase_lag_rad": float(linear.phase_lag(tau)),
             "closed_form_amplitude_ratio": float(linear.amplitude_ratio(tau))}
        if profiles:
            d["lag_profile"] = np.asarray(lp).tolist()
            d["amp_profile"] = np.asarray(ap).tolist()
        comps.append(d)
    glob.update({"cells": n, "grid_base": gb, "common_period": 1.0 / sc["f0"], "f0": sc["f0"],
                 "harmonic_numbers": list(sc["ns"]), "a_sum": float(sum(sc["a"])),
                 "u_top": sc["u_top"], "t_eta": sc["t_eta"], "u_top_law": sc["u_top_law"],
                 "t_eta_law": sc["t_eta_law"], "phi": layer.phi, "theta_deg": layer.theta_deg,
                 "wall_s": time.perf_counter() - t0})
    out = {"components": comps, "law": glob}
    if profiles:
        out["s_nodes"] = np.asarray(s_nodes).tolist()
    return out


def with_band(result: dict, layer_for, material, law: BaseLaw, *, n_samples: int | None = None,
              progress: bool = False, **kw) -> dict:
    """Add ``phase_lag_band`` / ``amplitude_ratio_band`` (95 %) to each component of ``result``:
    ``layer_for(sample_law_dict) -> LayerParams`` builds the layer of each sampled law (a sample
    outside atan mu_s < theta < atan mu_2 has no steady flow: dropped and counted); each sample is
    solved with the same solver and settings (``kw``) as the central one."""
    from .bdf import SolverError
    from .material import BAND_SAMPLES, band
    from .periodic import ConvergenceError
    samples = material.samples(BAND_SAMPLES if n_samples is None else int(n_samples))
    it = samples
    if progress:
        import sys
        from tqdm import tqdm
        it = tqdm(samples, desc="prediction band", unit="law", file=sys.stderr, leave=False)
    lags = [[] for _ in result["components"]]
    amps = [[] for _ in result["components"]]
    dropped = failed = 0
    for s in it:
        try:
            lay = layer_for(s)
        except InputError:
            dropped += 1
            continue
        try:
            r = solve_law(lay, law, on_fail="raise", **kw)
        except (SolverError, ConvergenceError, InputError):
            failed += 1
            continue
        for k, c in enumerate(r["components"]):
            lags[k].append(c["phase_lag_rad"])
            amps[k].append(c["amplitude_ratio"])
    for k, c in enumerate(result["components"]):
        c["phase_lag_band"] = band(lags[k])
        c["amplitude_ratio_band"] = band(amps[k])
    result["law"].update({"band_samples": len(samples), "band_used": len(lags[0]) if lags else 0,
                          "band_dropped_no_flow": dropped, "band_failed": failed,
                          "band_source": material.band_source, "band_level": 0.95})
    return result


def cross_talk(theta_deg: float = 23.0, mu_s: float = 0.38, mu_2: float = 0.60, tau0: float = 0.3,
               ns=(1, 3), amps=(0.01, 0.03, 0.1, 0.3), n_cells: int = 120) -> list[dict]:
    """How far each component's delta_phi moves when the others are on (harmonic balance over the
    common period): for equal amplitudes a of every component, shift_k = dphi_k(all on) -
    dphi_k(alone at the same a), and the same with the others at a while component k is at 0.01
    (its own nonlinearity small). Also each component's solo nonlinear shift dphi_k(a) - dphi_k(a->0)."""
    from .periodic import make_grid, solve_periodic, solve_periodic_superposed
    grid = make_grid(n_cells)
    lin = {n: solve_periodic(theta_deg, mu_s, mu_2, n * tau0, 0.0, grid=grid).phase_lag_rad for n in ns}
    rows = []
    for a in amps:
        sup = solve_periodic_superposed(theta_deg, mu_s, mu_2, tau0, ns, [a] * len(ns), grid=grid)
        for k, n in enumerate(ns):
            solo = solve_periodic(theta_deg, mu_s, mu_2, n * tau0, a, nt="auto", grid=grid).phase_lag_rad
            probe = [0.01 if j == k else a for j in range(len(ns))]
            sp = solve_periodic_superposed(theta_deg, mu_s, mu_2, tau0, ns, probe, grid=grid)
            solo01 = solve_periodic(theta_deg, mu_s, mu_2, n * tau0, 0.01, nt="auto", grid=grid).phase_lag_rad
            rows.append({"a_others": a, "component": k, "tau": n * tau0, "a_self": a,
                         "solo_shift_rad": solo - lin[n], "cross_talk_rad": sup.phase_lag_rad[k] - solo,
                         "cross_talk_small_self_rad": sp.phase_lag_rad[k] - solo01,
                         "du_top_rel_all": sup.du_top_rel})
    return rows
