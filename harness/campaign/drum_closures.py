"""The drum continuum's three closures on one run, their intervals, and the split of the DEM's lag.

For a run whose base state carries the DEM's stress (``output.contact_rate``), on one mesh:

* ``local`` — mu(I) of the material at the measured P and |gamma_dot|; ``local_lithostatic``
  the first step's (P = phi rho_p g cos(theta) zeta);
* ``dem`` — |tau| / |gamma_dot| of the DEM;
* ``nonlocal`` — granular fluidity with the material's mu(I) as its local law and A fitted to
  the same material's stopping height (``h_stop.toml`` of the campaign: a 10 d layer stops at
  20 deg and flows at 21 deg; Kamrin & Henann 2015's H_stop / d = pi A / (2 sqrt(tan theta -
  mu_s)) at the middle of that bracket); ``nonlocal_hk`` Henann & Kamrin's glass beads (A 0.48,
  b 0.9377, mu_s 0.3819); ``nonlocal_wall_flux`` the fitted one with zero flux at the wall.

Intervals (95 %) of every closure's lag and of every term of the split see two noises:
  - the base state's: the same closures on ``n_blocks`` base states of consecutive parts of the
    record (t quantile on n_blocks - 1 dof of their standard error);
  - the law's: ``n_law`` joint bootstrap laws of the material file (half the 2.5-97.5 % range);
    A of ``nonlocal`` is refitted to each law's mu_s, and the h_stop bracket's half-width added;
combined in quadrature. The DEM's own interval is its top-layer row's (the drum-campaign's).

The split per run and f (``write_summary``, contract of issue 25): geometry = local (2D) - 1D
linear layer; local_law = dem - local; nonlocal = nonlocal - local; residual = DEM - best, best
the closure nearest the DEM over the run's frequencies (sum of squares).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError
from continuum.tools.io import write_json

CLOSURES = ("local", "local_lithostatic", "dem", "nonlocal", "nonlocal_hk", "nonlocal_wall_flux",
            "local_rigid1", "dem_rigid1", "nonlocal_rigid1")
RIGID_GD = 1.0             # 1/s: the explicit rigid bed of the *_rigid1 variants (~ 1/10 the layer's)
RIGID_SENSITIVITY = (0.3, 1.0, 3.0)
SPLIT_TERMS = ("geometry_rad", "local_law_rad", "nonlocal_rad", "residual_rad")
H_STOP_FILE = "h_stop.toml"


def h_stop_fit(out_dir) -> dict:
    """The stopping-height facts of ``out_dir/h_stop.toml`` (h_over_d, theta_stop_deg,
    theta_flow_deg, source)."""
    import tomllib
    p = Path(out_dir) / H_STOP_FILE
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
        return {"h_over_d": float(doc["h_over_d"]), "theta_stop_deg": float(doc["theta_stop_deg"]),
                "theta_flow_deg": float(doc["theta_flow_deg"]), "source": str(doc.get("source", ""))}
    except (OSError, KeyError, ValueError, tomllib.TOMLDecodeError) as exc:
        raise InputError(H_STOP_FILE, str(p), "h_over_d, theta_stop_deg, theta_flow_deg", str(exc))


def a_bracket(hs: dict, mu_s: float) -> tuple[float, float]:
    """A at the middle of the stop/flow bracket and its half-width (from the two ends)."""
    from continuum.drum_closures import a_from_h_stop
    lo = a_from_h_stop(hs["h_over_d"], math.radians(hs["theta_stop_deg"]), mu_s)
    hi = a_from_h_stop(hs["h_over_d"], math.radians(hs["theta_flow_deg"]), mu_s)
    return 0.5 * (lo + hi), 0.5 * abs(hi - lo)


def _lags(base, mesh, freqs, law: dict, A: float, mu_max: float | None = None) -> dict:
    """Every closure's top-layer lag per f on one base state for one law (``mu_max``: the
    nonlocal closure inverts the law up to it, ``drum_closures.mu_window_top``)."""
    from types import SimpleNamespace
    from continuum.drum_closures import Fluidity, closure_response, fluidity_from
    # a law sample as the closures read a material
    m = SimpleNamespace(mu_s=law["mu_s"], mu_2=law["mu_2"], I0=law["I0"], name="sample")
    fl = Fluidity(A=A, mu_s=m.mu_s, mu_2=m.mu_2, I0=m.I0, mu_max=mu_max)
    spec = {"local": dict(law="local", material=m, pressure="measured"),
            "local_lithostatic": dict(law="local", material=m, pressure="lithostatic"),
            "dem": dict(law="dem"),
            "nonlocal": dict(law="nonlocal", fluidity=fl),
            "nonlocal_hk": dict(law="nonlocal", fluidity=fluidity_from(form="hk-glass")),
            "nonlocal_wall_flux": dict(law="nonlocal", fluidity=fl, wall="flux"),
            "local_rigid1": dict(law="local", material=m, pressure="measured", rigid_gd=RIGID_GD),
            "dem_rigid1": dict(law="dem", rigid_gd=RIGID_GD),
            "nonlocal_rigid1": dict(law="nonlocal", fluidity=fl, rigid_gd=RIGID_GD)}
    out = {}
    for name, kw in spec.items():
        kw = dict(kw)
        lw = kw.pop("law")
        r = closure_response(base, lw, freqs, mesh=mesh, **kw)
        out[name] = [x["phase_lag_rad"] for x in r["rows"]]
    return out


FINITE_STEPS_PER_PERIOD = 80


def _finite_amplitude(run, base, mesh, law: dict) -> dict:
    """The local closure at the run's own forcing amplitude (time domain, |gamma_dot| with the
    perturbation's shear) beside the same solver's linear limit (so the time step's error
    cancels in their difference)."""
    import time
    from continuum.drum_time import drum_time_response
    comps = [(2 * math.pi * float(f) * float(A), float(f), float(ph) + 0.5 * math.pi)
             for A, f, ph in run.forcing if float(A) > 0]        # the drum's velocity
    t0 = time.perf_counter()
    kw = dict(steps_per_period=FINITE_STEPS_PER_PERIOD, periods=2, pressure="measured")
    fin = drum_time_response(base, mesh, comps, law, **kw)
    lin = drum_time_response(base, mesh, comps, law, linear=True, **kw)
    return {"f": [r["f"] for r in fin], "V_drum_m_s": [c[0] for c in comps],
            "finite": [r["phase_lag_rad"] for r in fin], "linear": [r["phase_lag_rad"] for r in lin],
            "amplitude_ratio_finite": [r["amplitude_ratio"] for r in fin],
            "steps_per_period": FINITE_STEPS_PER_PERIOD, "periods": 2, "dt_s": fin[0]["dt_s"],
            "closure": "local (measured P)", "seconds": time.perf_counter() - t0}


def _rigid_lags(base, mesh, freqs, mat, A: float, rigid_gd: float,
                mu_max: float | None = None) -> dict:
    """local, dem and nonlocal with the explicit rigid bed below ``rigid_gd`` [1/s]."""
    from continuum.drum_closures import Fluidity, closure_response
    fl = Fluidity(A=A, mu_s=mat.mu_s, mu_2=mat.mu_2, I0=mat.I0, mu_max=mu_max)
    out = {}
    for name, kw in (("local", dict(material=mat)), ("dem", {}), ("nonlocal", dict(fluidity=fl))):
        r = closure_response(base, name, freqs, mesh=mesh, rigid_gd=rigid_gd, **kw)
        out[name] = [x["phase_lag_rad"] for x in r["rows"]]
    return out


def closures_of_run(run, base, mat, freqs, out_dir, *, skip: float, stride: int,
                    n_blocks: int, n_law: int, t_eta, progress: bool = False) -> dict:
    """Lags of every closure (CLOSURES) with their intervals and the parts behind them."""
    import time
    from continuum.drum_axial import BaseState, half_disc_mesh
    from continuum.drum_closures import mu_window_top
    from harness.report.drum_base import write_base_state
    from tqdm import tqdm
    t0 = time.perf_counter()
    hs = h_stop_fit(out_dir)
    A, A_half = a_bracket(hs, mat.mu_s)
    mesh = half_disc_mesh(base.R, 40, 240, surface_grading=2.0)
    full_law = {"mu_s": mat.mu_s, "mu_2": mat.mu_2, "I0": mat.I0}
    mu_max = mu_window_top(mat)
    full = _lags(base, mesh, freqs, full_law, A, mu_max)
    sens = {str(rg): _rigid_lags(base, mesh, freqs, mat, A, rg, mu_max)
            for rg in RIGID_SENSITIVITY}
    # the h_stop bracket: the fitted A's two ends
    ends = [_lags(base, mesh, freqs, full_law, a, mu_max)["nonlocal"]
            for a in (A - A_half, A + A_half)]
    # the base state's noise: consecutive parts of the record
    t = np.asarray(run.results.time, float)
    rec = float(t[-1] - t[0])
    edges = np.linspace(skip, rec + 1e-9, n_blocks + 1)
    blocks = []
    bdir = Path(out_dir) / "blocks"
    for k in tqdm(range(n_blocks), desc=f"base-state blocks {run.name}", disable=not progress):
        p = write_base_state(run.path, bdir / f".block{k}_{run.name}.npz", skip=float(edges[k]),
                             stride=stride, until=float(edges[k + 1]), t_eta=t_eta)
        blocks.append(_lags(BaseState.load(p), mesh, freqs, full_law, A, mu_max))
        p.unlink()
    # the law's: joint bootstrap samples, A refitted to each mu_s
    laws, dropped = [], 0
    for lw in tqdm(mat.samples(n_law), desc=f"law samples {run.name}", disable=not progress):
        try:
            a_k, _ = a_bracket(hs, lw["mu_s"])
            laws.append(_lags(base, mesh, freqs, lw, a_k, mu_max))
        except InputError:                  # a sample's mu_s above tan theta_stop: no A
            dropped += 1
    try:
        bdir.rmdir()
    except OSError:
        pass
    finite = _finite_amplitude(run, base, mesh, full_law)
    return {"freqs": list(freqs), "lags": full, "rigid_sensitivity": sens, "finite_amplitude": finite, "blocks": blocks, "law_samples": laws,
            "law_samples_dropped": dropped, "nonlocal_A_ends": ends, "A_fit": A,
            "A_fit_half_width": A_half, "nonlocal_mu_max": mu_max, "h_stop": hs,
            "n_blocks": n_blocks,
            "record_edges_s": edges.tolist(), "mesh": {"n_r": 40, "n_theta": 240, "grading": 2.0,
                                                       "n_cells": int(len(mesh.triangles))},
            "seconds": time.perf_counter() - t0}


# --- intervals and the split ---------------------------------------------------------------------
def _interval(v: float, values_blocks, values_laws, extra: float = 0.0) -> tuple[float, float]:
    """95 % interval of one quantity (value ``v``): its block values' t interval, its
    law-sample values' 2.5-97.5 % range about v (asymmetric: a law near mu_s can move a
    closure far one way only) and ``extra``, combined in quadrature side by side."""
    from scipy.stats import t as student
    hb = 0.0
    vb = np.asarray(values_blocks, float)
    if vb.size >= 2:
        hb = float(student.ppf(0.975, vb.size - 1) * vb.std(ddof=1) / math.sqrt(vb.size))
    vl = np.asarray(values_laws, float)
    lo_l = hi_l = 0.0
    if vl.size >= 2:
        lo_l = max(v - float(np.percentile(vl, 2.5)), 0.0)
        hi_l = max(float(np.percentile(vl, 97.5)) - v, 0.0)
    return (v - math.sqrt(hb ** 2 + lo_l ** 2 + extra ** 2),
            v + math.sqrt(hb ** 2 + hi_l ** 2 + extra ** 2))


def _term(cl: dict, k: int, fn, extra=0.0) -> tuple[float, float, float]:
    """A function of the closures' lags at frequency index k: value and its 95 % interval."""
    v = fn(cl["lags"], k)
    vb = [fn(b, k) for b in cl["blocks"]]
    vl = [fn(s, k) for s in cl["law_samples"]]
    return (v, *_interval(v, vb, vl, extra))


def split_rows(doc: dict) -> tuple[list[dict], list[dict]]:
    """(rows, split) of one drum_continuum JSON (the contract of issue 25)."""
    rows, split = [], []
    cl = doc.get("closures")
    dem_rows = doc["rows"]
    for k, r in enumerate(dem_rows):
        base = {"run": doc["run"], "f": r["f"], "tau": r["tau"],
                "phase_lag_dem_rad": r["phase_lag_dem_rad"], "dem_ci_low": r["ci_low"],
                "dem_ci_high": r["ci_high"], "phase_lag_layer1d_rad": r["phase_lag_layer_linear_rad"],
                "phase_lag_layer1d_finite_rad": r["phase_lag_layer_rad"]}
        if cl is None:
            rows.append({**base, "law": "local_lithostatic",
                         "phase_lag_rad": r["phase_lag_drum_local_rad"],
                         "ci_low": None, "ci_high": None})
            continue
        for name in CLOSURES:
            extra = 0.0
            if name == "nonlocal":
                extra = 0.5 * abs(cl["nonlocal_A_ends"][1][k] - cl["nonlocal_A_ends"][0][k])
            v, lo, hi = _term(cl, k, lambda L, i, n=name: L[n][i], extra)
            rows.append({**base, "law": name, "phase_lag_rad": v, "ci_low": lo, "ci_high": hi})
    if cl is None:
        for r in dem_rows:
            g = (r["phase_lag_drum_local_rad"] - r["phase_lag_layer_linear_rad"]
                 if r["phase_lag_layer_linear_rad"] is not None else None)
            split.append({"run": doc["run"], "f": r["f"], "tau": r["tau"], "local_variant": "local_lithostatic",
                          "geometry_rad": g, "geometry_rad_ci_low": None, "geometry_rad_ci_high": None,
                          **{f"{t}{s}": None for t in SPLIT_TERMS[1:] + ("nonlocal_rigid1_rad",) for s in ("", "_ci_low", "_ci_high")}})
        return rows, split
    # best: the closure nearest the DEM over the run's frequencies
    dem_v = np.array([r["phase_lag_dem_rad"] for r in dem_rows])
    best = min(("dem", "local", "nonlocal"),
               key=lambda n: float(np.sum((dem_v - np.array(cl["lags"][n])) ** 2)))
    ends = cl["nonlocal_A_ends"]
    for k, r in enumerate(dem_rows):
        one_d = r["phase_lag_layer_linear_rad"]
        terms = {"geometry_rad": _term(cl, k, lambda L, i: L["local"][i] - one_d),
                 "local_law_rad": _term(cl, k, lambda L, i: L["dem"][i] - L["local"][i]),
                 "nonlocal_rad": _term(cl, k, lambda L, i: L["nonlocal"][i] - L["local"][i],
                                       0.5 * abs(ends[1][k] - ends[0][k])),
                 # the same with the explicit rigid bed (both closures on it)
                 "nonlocal_rigid1_rad": _term(cl, k, lambda L, i: L["nonlocal_rigid1"][i]
                                              - L["local_rigid1"][i])}
        bv, b_lo, b_hi = _term(cl, k, lambda L, i: L[best][i])
        d = r["phase_lag_dem_rad"]
        # DEM - best: the DEM's low side with the model's high side, and the other way
        lo_h = math.hypot(d - r["ci_low"], b_hi - bv)
        hi_h = math.hypot(r["ci_high"] - d, bv - b_lo)
        row = {"run": doc["run"], "f": r["f"], "tau": r["tau"], "local_variant": "local",
               "best": best}
        for name, (v, lo, hi) in terms.items():
            row.update({name: v, f"{name}_ci_low": lo, f"{name}_ci_high": hi})
        row.update({"residual_rad": d - bv, "residual_rad_ci_low": d - bv - lo_h,
                    "residual_rad_ci_high": d - bv + hi_h})
        split.append(row)
    return rows, split


def _block_over_full(cl: dict) -> dict:
    """Per closure: the range over blocks of the median (over f) ratio block lag / full lag."""
    out = {}
    for n, full in cl["lags"].items():
        full = np.asarray(full, float)
        r = [float(np.median(np.asarray(b[n], float) / full)) for b in cl["blocks"]]
        out[n] = {"min": min(r), "max": max(r)}
    return out


def write_summary(out_dir) -> Path:
    """``summary.json`` of the campaign folder from every drum_continuum_*.json in it."""
    out_dir = Path(out_dir)
    rows, split, runs = [], [], []
    for p in sorted(out_dir.glob("drum_continuum_*.json")):
        doc = json.loads(p.read_text(encoding="utf-8"))
        r, s = split_rows(doc)
        rows += r
        split += s
        cl = doc.get("closures") or {}
        runs.append({"run": doc["run"], "slab_length_m": doc.get("slab_length_m"),
                     "theta_deg": doc["theta_deg"], "has_stress": bool(cl),
                     "A_fit": cl.get("A_fit"), "A_fit_half_width": cl.get("A_fit_half_width"),
                     "n_blocks": cl.get("n_blocks"), "n_law_samples": len(cl.get("law_samples", [])),
                     "law_samples_dropped": cl.get("law_samples_dropped"),
                     "rigid_sensitivity": cl.get("rigid_sensitivity"),
                     "block_over_full": _block_over_full(cl) if cl else None,
                     "phase_maps": (doc.get("phase_maps") or {}).get("compare"),
                     "finite_amplitude": cl.get("finite_amplitude"),
                     "seconds": cl.get("seconds")})
    doc = {"rows": rows, "split": split, "runs": runs,
           "laws": {"dem": "|tau|/|gamma_dot| of the DEM (contact + kinetic stress)",
                    "local": "mu(I) of the material at the measured P and |gamma_dot|",
                    "local_lithostatic": "mu(I) at the lithostatic P (the first step's)",
                    "nonlocal": "granular fluidity, the material's mu(I), A from its h_stop, g = 0 at the wall",
                    "nonlocal_hk": "granular fluidity, Henann & Kamrin's glass beads (A 0.48, b 0.9377, mu_s 0.3819)",
                    "nonlocal_wall_flux": "as nonlocal with zero flux at the wall",
                    "local_rigid1": "local with the explicit rigid bed (eta the cap, |gamma_dot| < 1/s)",
                    "dem_rigid1": "dem with the explicit rigid bed",
                    "nonlocal_rigid1": "nonlocal with the explicit rigid bed (g = 0 there)"},
           "split_terms": {"geometry_rad": "local (2D) - 1D linear layer",
                           "local_law_rad": "dem - local", "nonlocal_rad": "nonlocal - local",
                           "residual_rad": "DEM - best (best: the closure nearest the DEM)"},
           "layer1d": "the 1D layer's linear lag at the run's tau (the drum campaign's)",
           "interval": "95 %: base-state blocks (t on n-1 dof) and material law samples in "
                       "quadrature; the DEM's its top-layer row's"}
    return write_json(out_dir / "summary.json", doc)


# --- the campaign README's generated block ------------------------------------------------------
BLOCK_START = "<!-- generated by drumrheo drum-continuum from summary.json (closures, split): do not edit -->"
BLOCK_END = "<!-- end of the closures block -->"


def _ci(v, lo, hi, sign=False) -> str:
    f = "{:+.3f}" if sign else "{:.3f}"
    if v is None:
        return "-"
    if lo is None:
        return f.format(v)
    return f"{f.format(v)} [{f.format(lo)}, {f.format(hi)}]"


def readme_block(summary: dict) -> str:
    lines = [BLOCK_START]
    runs = {r["run"]: r for r in summary["runs"]}
    for run, info in runs.items():
        rows = [r for r in summary["rows"] if r["run"] == run]
        split = [s for s in summary["split"] if s["run"] == run]
        if not info["has_stress"]:
            continue
        by = {}
        for r in rows:
            by.setdefault(r["f"], {})[r["law"]] = r
        lines += ["", f"Run `{run}` (θ {info['theta_deg']:.2f}°; the base state's stress from "
                  f"its contact snapshots), nonlocal A = {info['A_fit']:.3f} ± "
                  f"{info['A_fit_half_width']:.3f} from h_stop; intervals 95 % over "
                  f"{info['n_blocks']} base-state blocks and {info['n_law_samples']} law samples. "
                  "δφ of the top layer [rad]:", "",
                  "| f [Hz] | τ | DEM [95 %] | 1D layer, linear | local, lithostatic P | local | dem "
                  "| nonlocal | nonlocal, HK glass | nonlocal, wall flux |",
                  "|---:|---:|---|---:|---|---|---|---|---|---|"]
        for f, d in sorted(by.items()):
            x = d["dem"]
            lines.append(f"| {f:g} | {x['tau']:.3f} | "
                         f"{_ci(x['phase_lag_dem_rad'], x['dem_ci_low'], x['dem_ci_high'])} | "
                         f"{x['phase_lag_layer1d_rad']:.3f} | "
                         + " | ".join(_ci(d[n]["phase_lag_rad"], d[n]["ci_low"], d[n]["ci_high"])
                                      for n in ("local_lithostatic", "local", "dem", "nonlocal",
                                                "nonlocal_hk", "nonlocal_wall_flux")) + " |")
        lines += ["", "The same with the bed explicit (rigid where the measured |γ̇| < "
                  f"{RIGID_GD:g}/s: η the cap, g = 0), and the lag's sensitivity to that threshold "
                  "(the full base state) [rad]:", "",
                  "| f [Hz] | local, rigid bed | dem, rigid bed | nonlocal, rigid bed | "
                  + " | ".join(f"local / dem / nonlocal at {rg:g}/s" for rg in RIGID_SENSITIVITY)
                  + " |", "|---:|---|---|---|" + "---|" * len(RIGID_SENSITIVITY)]
        sens = info.get("rigid_sensitivity") or {}
        for k, (f, d) in enumerate(sorted(by.items())):
            cells = [_ci(d[n]["phase_lag_rad"], d[n]["ci_low"], d[n]["ci_high"])
                     for n in ("local_rigid1", "dem_rigid1", "nonlocal_rigid1")]
            cells += [" / ".join(f"{sens[str(rg)][n][k]:.3f}" for n in ("local", "dem", "nonlocal"))
                      for rg in RIGID_SENSITIVITY]
            lines.append(f"| {f:g} | " + " | ".join(cells) + " |")
        ratio = info.get("block_over_full") or {}
        if ratio:
            lines += ["", "The closures on the record's quarters against the whole record (median "
                      "over frequencies of block lag / full lag; noise in the stress near μ_s is "
                      "rectified by the fluidity): " + ", ".join(
                          f"{n} {ratio[n]['min']:.2f}–{ratio[n]['max']:.2f}" for n in
                          ("local", "dem", "nonlocal", "nonlocal_rigid1") if n in ratio) + "."]
        fa = info.get("finite_amplitude")
        if fa:
            lines += ["", f"Finite amplitude (the run's own forcing, {fa['V_drum_m_s'][0] * 1e3:.0f} mm/s per "
                      "component; `local` at the measured P in the time domain, |γ̇| with the "
                      f"perturbation's shear, {fa['steps_per_period']} steps per period of the "
                      "fastest component) against the same solver's linear limit [rad]:", "",
                      "| f [Hz] | linear | finite | finite − linear |", "|---:|---:|---:|---:|"]
            for f, a, b_ in zip(fa["f"], fa["linear"], fa["finite"]):
                lines.append(f"| {f:g} | {a:.3f} | {b_:.3f} | {b_ - a:+.3f} |")
        pmc = info.get("phase_maps")
        if pmc:
            laws = list(pmc)
            lines += ["", "The DEM's phase maps (lag of u_x per 2 d × 2 d bin of the cross-section, "
                      "`phase_maps_<run>.png`) against each closure's on the same bins: rms of "
                      "(DEM − model)/σ over the bins (1 if they agree within the DEM's noise), and "
                      "the mean DEM − model [rad]:", "",
                      "| f [Hz] | bins | " + " | ".join(f"{n}: rms z, mean" for n in laws) + " |",
                      "|---:|---:|" + "---|" * len(laws)]
            for k, c0 in enumerate(pmc[laws[0]]):
                lines.append(f"| {c0['f']:g} | {c0['n_bins']} | " + " | ".join(
                    f"{pmc[n][k]['rms_z']:.2f}, {pmc[n][k]['mean_diff_rad']:+.3f}" for n in laws) + " |")
        lines += ["", f"The split of DEM − 1D layer for `{run}` [rad] (best closure: "
                  f"`{split[0]['best']}`):", "",
                  "| f [Hz] | τ | geometry (local − 1D) | law in the drum (dem − local) "
                  "| non-locality (nonlocal − local) | residual (DEM − best) "
                  "| non-locality, rigid bed |",
                  "|---:|---:|---|---|---|---|---|"]
        for s in split:
            lines.append(f"| {s['f']:g} | {s['tau']:.3f} | " + " | ".join(
                _ci(s[t], s[f"{t}_ci_low"], s[f"{t}_ci_high"], sign=True)
                for t in SPLIT_TERMS + ("nonlocal_rigid1_rad",)) + " |")
    plain = [r for r in runs.values() if not r["has_stress"]]
    if plain:
        lines += ["", "Runs without the stress (no contact snapshots): geometry only, with the "
                  "lithostatic local closure, local − 1D layer [rad]:", "",
                  "| run | " + " | ".join(f"{s['f']:g} Hz" for s in summary["split"]
                                         if s["run"] == plain[0]["run"]) + " |",
                  "|---|" + "---:|" * sum(1 for s in summary["split"] if s["run"] == plain[0]["run"])]
        for info in plain:
            ss = [s for s in summary["split"] if s["run"] == info["run"]]
            lines.append(f"| `{info['run']}` | " + " | ".join(
                "-" if s["geometry_rad"] is None else f"{s['geometry_rad']:+.3f}" for s in ss) + " |")
    lines += ["", BLOCK_END]
    return "\n".join(lines)
