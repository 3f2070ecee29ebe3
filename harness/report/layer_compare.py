"""Layer runs against the mu(I) continuum: what ``drumrheo compare`` does for inclined layers.

Per run (:func:`layer_run`), over one analysed window (after ``skip`` s of switch-on transient,
the longest whole number of the law's common period):

* ``top_layer``: every grain of the top layer (``harness.measure.top_layer``): delta_phi and
  amplitude ratio per forced component with the noise-floor and moving-block intervals;
* ``camera``: the camera-visible grains through the tracks format and the same analysis as
  video (``harness.tracks.from_dem`` + ``harness.measure.phase.analyse``) on the same window;
  ``ci_low/ci_high`` the wider of its bootstrap over tracks and its noise-floor interval;
* the continuum at the run's state: tau = t_eta f with t_eta = 3 u_top/(2 tan(theta) g cos(theta))
  from the top layer's measured u_top; the linear closed form (``continuum.linear``) always,
  ``phase_lag_continuum_rad`` = the finite-amplitude layer at exactly the run's superposed
  forcing with the DEM material's law when a material is given (:func:`continuum_at_forcing`);
* the record-length study: the same fits on the two halves of the window (CI width against
  record length; the cost of each length from the run's engine CPU seconds).

Several runs (:func:`compare_layer_runs`): the rows of every (run, component, source), the
numerics-independence entries against a ``baseline`` run (the change read from the specs),
figures and ``summary.json`` / ``summary.md``.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError
from continuum.tools.io import atomic_write_text, save_png, write_json
from harness.run import component_index

ROW_KEYS = ("run", "f", "tau", "a", "source", "phase_lag_rad", "ci_low", "ci_high",
            "phase_lag_continuum_rad", "cpu_min")
INDEPENDENCE_KEYS = ("change", "phase_lag_rad", "ci_low", "ci_high", "baseline_phase_lag_rad")


def is_layer_run(run_dir) -> bool:
    from harness.run import Run
    return Run(run_dir).spec.get("scene", {}).get("kind") == "layer"


# --- cost ---------------------------------------------------------------------------------------
def run_cost(run_dir) -> dict:
    """Engine CPU seconds of a run, preparation and record apart (``store.run_cpu``)."""
    from harness.run import Run
    return Run(run_dir).cost


# --- the continuum at the run's forcing -----------------------------------------------------------
def continuum_at_forcing(run_dir, law, u_top: float, theta: float, h: float, d: float,
                         material=None, profiles: bool = False, solver: str = "periodic") -> dict:
    """The continuum for the run: the linear closed form at tau = t_eta f always; with
    ``material`` (a material file path or a loaded ``continuum.material.Material``) the
    finite-amplitude layer under exactly the run's superposed law (``continuum.superposed.
    solve_law``: harmonic balance by default), the material's mu(I) shape (mu_s, mu_2) and
    the run's measured u_top as the scale (tau_k = t_eta f_k, a_k = V_k / u_top)."""
    from continuum import linear
    from continuum.params import t_eta_from_u_top
    t_eta = t_eta_from_u_top(u_top, math.tan(theta), theta)
    tau = t_eta * np.asarray(law.f)
    out = {"t_eta": t_eta, "tau": tau.tolist(), "u_top": u_top,
           "linear_phase_lag_rad": linear.phase_lag(tau).tolist(),
           "linear_amplitude_ratio": linear.amplitude_ratio(tau).tolist(),
           "phase_lag_rad": [None] * len(law.f), "amplitude_ratio": [None] * len(law.f),
           "finite_amplitude": None}
    if material is None:
        out["finite_amplitude"] = ("not computed: no material file given (the finite-amplitude "
                                   "solve needs the DEM material's mu(I))")
        return out
    from continuum.material import Material, load_material
    from continuum.params import BaseLaw as ContinuumLaw, BaseOscillation
    from continuum.superposed import solve_law
    mat = material if isinstance(material, Material) else load_material(material)
    layer = mat.layer(math.degrees(theta), h, d=d)
    claw = ContinuumLaw(tuple(BaseOscillation(f=float(f), displacement=float(A), phase=float(p))
                              for A, f, p in zip(law.A, law.f, law.phi)))
    from continuum.periodic import ConvergenceError
    fallback = None
    try:
        r = solve_law(layer, claw, solver=solver, u_top=u_top, profiles=profiles)
    except ConvergenceError as exc:
        if solver != "periodic":
            raise
        # a long common period with many harmonics: BDF time stepping over whole periods
        # instead (the drum campaign's solver; the two agree to 1e-5 rad where both converge)
        fallback = f"harmonic balance not converged ({exc}); time stepping used"
        solver = "response"
        r = solve_law(layer, claw, solver=solver, u_top=u_top, profiles=profiles)
    out["phase_lag_rad"] = [c["phase_lag_rad"] for c in r["components"]]
    out["amplitude_ratio"] = [c["amplitude_ratio"] for c in r["components"]]
    out["finite_amplitude"] = {"solver": solver, "material": getattr(mat, "name", ""),
                               "fallback": fallback,
                               "material_file": str(getattr(mat, "path", "")),
                               "mu_s": layer.mu_s, "mu_2": layer.mu_2, "i0": layer.i0,
                               "law": {k: v for k, v in r["law"].items() if not isinstance(v, list)},
                               "components": r["components"]}
    if profiles:
        out["s_nodes"] = r.get("s_nodes")
    return out


def continuum_for_summary(summary: dict, material, solver: str = "periodic") -> list[dict]:
    """The finite-amplitude continuum of every run of a layer ``summary`` (``compare``'s
    summary.json, ``runs`` with their theta, h, d, measured u_top and the spec's forcing) under
    ``material``, without the raw runs: the continuum depends on nothing else. One entry per
    (run, component): the stored ``phase_lag_continuum_rad`` and amplitude ratio beside the
    new ones. With the material the summary was made with it gives the stored values back."""
    from harness.measure.top_layer import BaseLaw
    from continuum.material import load_material
    mat = load_material(material) if not hasattr(material, "layer") else material
    out = []
    for r in summary["runs"]:
        comps = r["spec"]["forcing"]["components"]
        law = BaseLaw(tuple(float(c["amplitude"]) for c in comps),
                      tuple(float(c["frequency"]) for c in comps),
                      tuple(float(c.get("phase", 0.0)) for c in comps))
        c = continuum_at_forcing(r["run_dir"], law, r["u_top"], math.radians(r["theta_deg"]),
                                 r["h"], r["d"], material=mat, solver=solver)
        old = r["continuum"]
        for k, f in enumerate(law.f):
            out.append({"run": r["run"], "k": k, "f": float(f), "tau": c["tau"][k],
                        "phase_lag_continuum_rad": c["phase_lag_rad"][k],
                        "amplitude_ratio_continuum": c["amplitude_ratio"][k],
                        "stored_phase_lag_continuum_rad": old["phase_lag_rad"][k],
                        "stored_amplitude_ratio_continuum": old["amplitude_ratio"][k],
                        "shift_rad": c["phase_lag_rad"][k] - old["phase_lag_rad"][k]})
    return out


def write_law_update(summary_path, material, out_path) -> dict:
    """A committed layer summary against another material file: its top-layer rows with the
    continuum re-evaluated (:func:`continuum_for_summary`) and DEM - continuum, as JSON."""
    s = json.loads(Path(summary_path).read_text())
    tops = [x for x in s["rows"] if x["source"] == "top_layer"]
    top = {(x["run"], k): x for x, k in zip(tops, component_index(tops))}
    rows = continuum_for_summary(s, material)
    for x in rows:
        t = top[(x["run"], x["k"])]
        x.update(phase_lag_rad=t["phase_lag_rad"], ci_low=t["ci_low"], ci_high=t["ci_high"],
                 dem_minus_continuum_rad=t["phase_lag_rad"] - x["phase_lag_continuum_rad"])
    doc = {"summary": str(summary_path), "material_file": str(material),
           "source": "top_layer rows of the summary; the continuum re-evaluated from the "
                     "summary alone (harness.report.layer_compare.continuum_for_summary)",
           "rows": rows}
    write_json(out_path, doc)
    return doc


# --- one run ------------------------------------------------------------------------------------
def _wider(r):
    lo = np.nanmin([r.get("ci_low", np.nan), r.get("ci_noise_low", np.nan)])
    hi = np.nanmax([r.get("ci_high", np.nan), r.get("ci_noise_high", np.nan)])
    return float(lo), float(hi)


def camera_rows(run_dir, series, idx, out_tracks: Path, n_boot: int, progress: bool) -> list[dict]:
    """The camera-visible grains over the same window, through the video analysis."""
    from harness.measure.phase import analyse
    from harness.run import Run
    from harness.tracks import format as T
    from harness.tracks.camera import Camera
    from harness.tracks.from_dem import dem_to_tracks, periods
    res = Run(run_dir).results
    dtd = float(np.median(np.diff(res.time)))
    cam = Camera(fps=1.0 / dtd, duration=len(idx) * dtd, start=float(res.time[idx[0]]),
                 image_width=None, image_height=None).resolve(*periods(res))
    tr = dem_to_tracks(res, cam, run_path=str(run_dir), progress=progress)
    T.write_tracks(out_tracks, tr)
    rows = []
    for p in analyse(tr, n_boot=n_boot, f_hint=list(series.law.f)):
        d = p.to_json()
        lo, hi = _wider(d)
        d.update(source="camera", ci_boot_low=d["ci_low"], ci_boot_high=d["ci_high"],
                 ci_low=lo, ci_high=hi, u_top_camera=d.pop("u_top"))
        rows.append(d)
    return rows


def record_length_study(series, idx, n_boot: int, cost: dict, skip: float = 0.0) -> list[dict]:
    """CI widths of the top-layer fit on the whole window and on its two halves (whole common
    periods when the window holds an even number of them), with the CPU a run of that analysed
    length costs (preparation + the skipped transient + the window)."""
    from harness.measure.top_layer import fit_response
    out = []
    n = len(idx)
    dt = float(np.median(np.diff(series.t)))
    T_c = series.law.common_period()
    halves = [idx[: n // 2], idx[n // 2:]] if round(n * dt / T_c) % 2 == 0 else []
    per_s = cost["cpu_s_per_step"] / cost["dt"] if cost.get("dt") else float("nan")
    for name, parts in (("full", [idx]), ("half", halves)):
        if not parts:
            continue
        fits = [fit_response(series.t[p], series.ux_top[p], series.law, n_boot=n_boot, seed=i)
                for i, p in enumerate(parts)]
        L = len(parts[0]) * dt
        for k, f in enumerate(series.law.f):
            w = [x[k]["ci_high"] - x[k]["ci_low"] for x in fits]
            out.append({"window": name, "record_s": L, "f": float(f), "ci_width_rad": float(np.mean(w)),
                        "probes_bracket": all(x[k]["probes_bracket"] for x in fits),
                        "ci_width_each": w, "n_windows": len(parts),
                        "cpu_min": (cost["prep_cpu_s"] + (L + skip) * per_s) / 60.0,
                        "record_cpu_min": L * per_s / 60.0})
    return out


def speed_vs_error(results: list[dict], target: float = 0.03) -> list[dict]:
    """CPU minutes per curve against the CI half-width per component: the measured record
    lengths (full window and its halves) and, from the full window, the record length and
    CPU that ``target`` rad (95 % half-width) needs if the half-width falls as L^(-1/2)
    (checked by the halves: ``halves_ratio`` = half-window width / full width, sqrt 2 for
    that law) and, a model only, as 1/V at twice the velocity amplitude."""
    out = []
    for r in results:
        c = r["cost"]
        rate = c["cpu_s_per_step"] / c["dt"] if c.get("dt") else float("nan")   # CPU s per sim s
        by_f = {}
        for s in r["record_length"]:
            by_f.setdefault(s["f"], {})[s["window"]] = s
        for f, w in by_f.items():
            full = w["full"]
            half = w.get("half")
            hw = full["ci_width_rad"] / 2
            L_need = full["record_s"] * (hw / target) ** 2
            row = {"run": r["run"], "f": f, "tau": next(x["tau"] for x in r["rows"] if x["f"] == f),
                   "record_s": full["record_s"], "ci_half_rad": hw, "cpu_min": full["cpu_min"],
                   "half_record_ci_half_rad": half["ci_width_rad"] / 2 if half else None,
                   "half_record_probes_bracket": half["probes_bracket"] if half else None,
                   "half_record_cpu_min": half["cpu_min"] if half else None,
                   "halves_ratio": half["ci_width_rad"] / full["ci_width_rad"] if half else None,
                   "record_s_for_target": L_need,
                   "cpu_min_for_target": (c["prep_cpu_s"] + (L_need + r["skip_s"]) * rate) / 60.0,
                   "record_s_for_target_at_2x_amplitude_model": L_need / 4.0,
                   "cpu_min_for_target_at_2x_amplitude_model":
                       (c["prep_cpu_s"] + (L_need / 4.0 + r["skip_s"]) * rate) / 60.0,
                   "cpu_s_per_sim_s": rate, "prep_cpu_min": c["prep_cpu_s"] / 60.0, "target_rad": target}
            out.append(row)
    return out


def depth_profiles(run_dir, series, idx, cont: dict, progress: bool) -> tuple[list, str]:
    """Coarse-grained u_x(z) per dump (harness.measure.coarse), fitted per height like the
    top layer, with the linear continuum's profile at the same tau beside each point:
    s = (z_s - z)/z_s (0 at the mean free surface, 1 at the base's highest centres)."""
    from continuum import linear
    from harness.measure.top_layer import profile_rows, profile_series
    import importlib.util
    if importlib.util.find_spec("harness.measure.coarse") is None:
        return [], "not computed: needs the coarse-graining module harness.measure.coarse"
    ps = profile_series(run_dir, progress=progress)
    rows = profile_rows(ps, series.law, idx)
    for r in rows:
        k = list(series.law.f).index(r["f"])
        tau = cont["tau"][k]
        sv = min(max(r["s"], 0.0), 1.0)
        r["tau"] = tau
        r["phase_lag_linear_rad"] = float(linear.phase_lag_profile(sv, tau))
        r["amplitude_ratio_linear"] = float(abs(complex(linear.profile(sv, tau))))
    return rows, ""


def plot_profiles(rows, series, cont, png):
    from continuum.tools.figures import pyplot
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 5), sharey=True)
    for j, f in enumerate(series.law.f):
        xs = [r for r in rows if r["f"] == f]
        if not xs:
            continue
        sv = np.array([r["s"] for r in xs])
        c = f"C{j}"
        ax[0].plot([r["amplitude_ratio"] for r in xs], sv, "o", ms=3, color=c,
                   label=f"DEM {f:.3g} Hz (τ = {cont['tau'][j]:.2f})")
        ax[0].plot([r["amplitude_ratio_linear"] for r in xs], sv, "-", color=c, lw=1)
        lag = np.array([r["phase_lag_rad"] for r in xs])
        e = np.array([[r["phase_lag_rad"] - r["ci_low"], r["ci_high"] - r["phase_lag_rad"]] for r in xs]).T
        ax[1].errorbar(lag, sv, xerr=np.maximum(e, 0), fmt="o", ms=3, color=c, capsize=1)
        ax[1].plot([r["phase_lag_linear_rad"] for r in xs], sv, "-", color=c, lw=1)
    ax[0].plot([], [], "k-", lw=1, label="continuum, linear, same τ")
    ax[0].set_ylim(1.02, -0.02)
    ax[0].set_ylabel("s = (z_s − z)/z_s  (0 free surface, 1 base)")
    ax[0].set_xlabel("u_x amplitude / base amplitude")
    ax[1].set_xlabel("δφ(z) behind the base [rad] (95 %)")
    ax[0].legend(fontsize=7)
    fig.suptitle(f"θ = {math.degrees(series.theta):.1f}°: coarse-grained depth profiles (Gaussian "
                 f"kernel d/2) against the μ(I) continuum", fontsize=9)
    fig.tight_layout()
    return save_png(fig, png)


def layer_run(run_dir, out_dir: Path, *, skip: float = 1.0, n_boot: int = 400, material=None,
              with_camera: bool = True, progress: bool = True, tracks_dir=None,
              profiles: bool = True) -> dict:
    from harness.measure.top_layer import layer_series, top_layer_rows
    run_dir = Path(run_dir)
    name = run_dir.name
    series = layer_series(run_dir, progress=progress)
    idx = series.window(skip)
    top = top_layer_rows(series, skip=skip, n_boot=n_boot)
    u_top = top[0]["u_top"]
    cost = run_cost(run_dir)
    cont = continuum_at_forcing(run_dir, series.law, u_top, series.theta, series.h, series.d,
                                material=material)
    cam = []
    if with_camera:
        td = Path(tracks_dir) if tracks_dir is not None else out_dir / "tracks"
        td.mkdir(parents=True, exist_ok=True)
        cam = camera_rows(run_dir, series, idx, td / f"{name}.h5", n_boot, progress)
    rows = []
    for src in (top, cam):
        for k, r in enumerate(src):
            x = {"run": name, "f": float(series.law.f[k]), "tau": cont["tau"][k],
                 "a": float(series.law.V[k] / u_top), "source": r["source"],
                 "phase_lag_rad": r["phase_lag_rad"], "ci_low": r["ci_low"], "ci_high": r["ci_high"],
                 "phase_lag_continuum_rad": cont["phase_lag_rad"][k],
                 "cpu_min": cost["cpu_s"] / 60.0,
                 "amplitude_ratio": r["amplitude_ratio"],
                 "amplitude_ratio_continuum": cont["amplitude_ratio"][k],
                 "phase_lag_linear_rad": cont["linear_phase_lag_rad"][k],
                 "amplitude_ratio_linear": cont["linear_amplitude_ratio"][k]}
            x.update({kk: v for kk, v in r.items() if kk not in x and not isinstance(v, list)})
            rows.append(x)
    study = record_length_study(series, idx, n_boot, cost, skip)
    prof, prof_png = [], None
    if profiles:
        prof, prof_note = depth_profiles(run_dir, series, idx, cont, progress)
        if prof_note:
            print(f"[compare] depth profiles {prof_note}", file=sys.stderr)
        if prof:
            prof_png = str(plot_profiles(prof, series, cont, out_dir / f"profiles_{name}.png"))
    fig = plot_series(series, idx, top, out_dir / f"series_{name}.png")
    st = flow_steady_test(series, idx)
    if not st["steady"]:
        print(f"[compare] {name}: the mean flow drifts over the window: {st['decision']}",
              file=sys.stderr)
    return {"run": name, "run_dir": str(run_dir), "theta_deg": math.degrees(series.theta),
            "h": series.h, "d": series.d, "u_top": u_top, "t_eta": cont["t_eta"],
            "window_s": [float(series.t[idx[0]]), float(series.t[idx[-1]])], "skip_s": skip,
            "window_len_s": len(idx) * float(np.median(np.diff(series.t))),
            "n_top_mean": top[0]["n_top_mean"], "base_check_m": series.base_check,
            "cost": cost, "continuum": cont, "rows": rows, "record_length": study,
            "spec": _spec(run_dir), "figure": str(fig), "profiles": prof,
            "profiles_figure": prof_png, "steady_test": st}


def flow_steady_test(series, idx) -> dict:
    """Is the mean flow steady over the analysed window? ``coarse.steady_test`` on the top
    layer's mean downhill velocity (blocks of at least 2 τ_int): a layer still accelerating
    through its record has a drifting u_top, hence a drifting τ."""
    from harness.measure.coarse import auto_blocks, steady_test
    from continuum.params import G
    t, u = series.t[idx], series.uy_top[idx]
    nb, tau_int = auto_blocks(t, u)
    out = steady_test(t, u, nb, G * math.sin(series.theta))
    out["tau_int_s"] = tau_int
    return out


def _spec(run_dir) -> dict:
    from harness.run import Run
    return Run(run_dir).spec


def _flat(d: dict, prefix="") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for i, x in enumerate(v):
                out.update(_flat(x, f"{key}[{i}]."))
        else:
            out[key] = v
    return out


def spec_change(base: dict, other: dict) -> str:
    """The fields in which two specs differ (name excluded), as 'field: a -> b; ...'."""
    a, b = _flat(base), _flat(other)
    diffs = [f"{k}: {a.get(k)} -> {b.get(k)}" for k in sorted(set(a) | set(b))
             if k != "name" and a.get(k) != b.get(k)]
    return "; ".join(diffs) if diffs else "none"


def lag_at_tau(curve, tau_from: float, lag_from: float, tau_to: float) -> float:
    """δφ carried from tau_from to tau_to along a measured curve's shape: log δφ against log τ
    interpolated piecewise-linearly through ``curve`` [(tau, lag), ...] (extrapolated by the end
    segments), anchored at (tau_from, lag_from). Exact for a power law δφ ∝ τ^s. A numerics
    change that moves u_top moves τ = t_η f with it; comparing δφ at one τ needs this."""
    pts = sorted((float(t), float(y)) for t, y in curve if t > 0 and y > 0)
    if len(pts) < 2 or lag_from <= 0 or tau_from <= 0 or tau_to <= 0:
        return float("nan")
    lt, ly = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])

    def L(x):
        x = math.log(x)
        k = int(np.clip(np.searchsorted(lt, x) - 1, 0, len(lt) - 2))
        return ly[k] + (ly[k + 1] - ly[k]) * (x - lt[k]) / (lt[k + 1] - lt[k])
    return float(lag_from * math.exp(L(tau_to) - L(tau_from)))


def matched_tau(entry: dict, baseline_rows: list[dict]) -> dict:
    """The shift of an independence entry at one τ: the baseline's δφ carried to the changed
    run's τ along the baseline's own top-layer δφ(τ) (``lag_at_tau``), against the same
    interval of the difference."""
    top = [r for r in baseline_rows if r["source"] == "top_layer"]
    b = next(r for r in top if r["f"] == entry["f"])
    at = lag_at_tau([(r["tau"], r["phase_lag_rad"]) for r in top], b["tau"],
                    entry["baseline_phase_lag_rad"], entry["tau"])
    if not math.isfinite(at):             # a curve of one point has no shape to carry along
        return {"baseline_tau": b["tau"], "baseline_phase_lag_at_tau_rad": None,
                "shift_at_tau_rad": None, "within_ci_at_tau": None}
    shift = entry["phase_lag_rad"] - at
    return {"baseline_tau": b["tau"], "baseline_phase_lag_at_tau_rad": at,
            "shift_at_tau_rad": shift,
            "within_ci_at_tau": bool(abs(shift) <= entry["ci_of_difference_half_rad"])}


def independence(results: list[dict], baseline: str, baseline_rows_for=None) -> list[dict]:
    """One entry per (changed run, component) of the top layer against the baseline run.
    ``baseline_rows_for(length_s)``: the baseline's top-layer rows over a window of that
    length (same skip), used when a changed run's window is shorter than the baseline's."""
    base = next((r for r in results if r["run"] == baseline or r["run_dir"] == baseline
                 or Path(r["run_dir"]) == Path(baseline)), None)
    if base is None:
        raise InputError("--baseline", baseline, f"one of the compared runs {[r['run'] for r in results]}")
    out = []
    for r in results:
        if r is base or r["theta_deg"] != base["theta_deg"]:
            continue
        L, Lb = r.get("window_len_s"), base.get("window_len_s")
        rows_b = base["rows"]
        if baseline_rows_for is not None and L is not None and Lb is not None and abs(L - Lb) > 1e-6:
            rows_b = baseline_rows_for(L)
        bt = {x["f"]: x for x in rows_b if x["source"] == "top_layer"}
        change = spec_change(base["spec"], r["spec"])
        for x in r["rows"]:
            if x["source"] != "top_layer" or x["f"] not in bt:
                continue
            b = bt[x["f"]]
            half = 0.5 * math.hypot(x["ci_high"] - x["ci_low"], b["ci_high"] - b["ci_low"])
            out.append({"change": change, "run": r["run"], "f": x["f"], "tau": x["tau"],
                        "phase_lag_rad": x["phase_lag_rad"], "ci_low": x["ci_low"],
                        "ci_high": x["ci_high"], "baseline_phase_lag_rad": b["phase_lag_rad"],
                        "baseline_ci_low": b["ci_low"], "baseline_ci_high": b["ci_high"],
                        "baseline_window_s": L if rows_b is not base["rows"] else base.get("window_len_s"),
                        "shift_rad": x["phase_lag_rad"] - b["phase_lag_rad"],
                        "within_ci": abs(x["phase_lag_rad"] - b["phase_lag_rad"]) <= half,
                        "ci_of_difference_half_rad": half})
            out[-1].update(matched_tau(out[-1], base["rows"]))
    return out


def _indent_of(text: str) -> int:
    """The indentation a committed JSON summary was written with (1 or 2), so that a rewrite
    changes only what it adds."""
    return 1 if text.startswith('{\n "') else 2


def write_matched_tau(summary_path, baseline: str, out_path=None,
                      campaign: str | None = None) -> list[dict]:
    """Fill the independence entries of a committed layer summary with their shift at one τ
    (``matched_tau``), from the summary alone: ``baseline`` names the run whose rows give the
    δφ(τ) shape; in a merged summary (``add_campaign``) run names repeat across campaigns, so
    ``campaign`` says whose rows. Written to ``out_path``, or in place (the summary's own
    indentation kept)."""
    path = Path(summary_path)
    text = path.read_text()
    s = json.loads(text)
    rows = [r for r in s["rows"] if r["run"] == baseline
            and (campaign is None or r.get("campaign") == campaign)]
    if not rows:
        raise InputError("baseline", baseline, f"a run of {summary_path}")
    fs = [(r["source"], r["f"]) for r in rows]
    if len(set(fs)) != len(fs):
        raise InputError("campaign", campaign, "the campaign whose rows hold the baseline run "
                         f"{baseline!r} once (its name repeats in {summary_path})")
    for e in s["independence"]:
        e.update(matched_tau(e, rows))
    write_json(out_path or path, s, indent=_indent_of(text))
    return s["independence"]


_PART_ONLY = ("profiles", "rows")     # the bulky per-run entries a merged summary points to


def add_campaign(summary_path, part_path, name: str) -> dict:
    """Merge a campaign's layer summary (``compare``'s summary.json) into the campaign folder's
    top-level summary: its rows tagged ``"campaign": name`` (replacing rows of that name, so a
    rerun does not duplicate them) and, under the key ``name``, the part's path (relative to
    the top-level file) and sha256 with its small entries. The runs' depth profiles and rows
    stay in the part alone (committed beside it): copying them made the top-level summary
    1 MB. The top-level summary's own indentation is kept."""
    import hashlib
    import os
    path, part_path = Path(summary_path), Path(part_path)
    text, part_text = path.read_text(), part_path.read_text()
    s, part = json.loads(text), json.loads(part_text)
    s["rows"] = ([r for r in s["rows"] if r.get("campaign") != name]
                 + [dict(r, campaign=name) for r in part["rows"]])
    entry = {k: v for k, v in part.items() if k not in ("rows", "runs")}
    entry["runs"] = [{k: v for k, v in r.items() if k not in _PART_ONLY}
                     for r in part.get("runs", [])]
    entry["summary"] = os.path.relpath(part_path.resolve(), path.resolve().parent)
    entry["sha256"] = hashlib.sha256(part_text.encode()).hexdigest()
    s[name] = entry
    write_json(path, s, indent=_indent_of(text))
    return s


# --- figures ----------------------------------------------------------------------------------
def plot_series(series, idx, rows, png):
    from continuum.tools.figures import pyplot
    plt = pyplot()
    t = series.t[idx]
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ax[0].plot(t, series.law.velocity(t), "-", color="C0", lw=1, label="base u_D (the law)")
    ax[0].plot(t, series.ux_top[idx], ".", ms=2, color="C3", label="top layer: mean u_x")
    fit = sum(r["V_grains"] * np.cos(2 * np.pi * r["f"] * t + r["phi_grains"] + np.pi / 2) for r in rows)
    ax[0].plot(t, fit + np.mean(series.ux_top[idx]) - np.mean(fit), "-", color="k", lw=0.8, label="fit")
    ax[0].set_ylabel("u_x [m/s]")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[1].plot(t, series.uy_top[idx], "-", color="C2", lw=0.8, label="top layer: mean u_y (downhill)")
    ax[1].set_ylabel("u_y [m/s]")
    ax[1].set_xlabel("t on the law's clock [s]")
    ax[1].legend(fontsize=7)
    lag = ", ".join(f"{r['f']:.3g} Hz: {r['phase_lag_rad']:.3f} [{r['ci_low']:.3f}, {r['ci_high']:.3f}]"
                    for r in rows)
    ax[0].set_title(f"θ = {math.degrees(series.theta):.1f}°, δφ (95 %) {lag}", fontsize=8)
    fig.tight_layout()
    return save_png(fig, png)


def redraw(summary_path, out=None) -> dict:
    """A layer compare summary's campaign figures (dphi_vs_tau, verdict, speed_vs_error) again
    from the summary alone (its runs carry their rows): {name: path}."""
    p = Path(summary_path)
    s = json.loads(p.read_text())
    return figures(s["runs"], Path(out) if out else p.parent, s.get("independence", []))


def figures(results: list[dict], out: Path, indep: list[dict]) -> dict:
    from continuum.tools.figures import legend_below, note, pyplot, short_label
    plt = pyplot()
    from continuum import linear
    paths = {}
    rows = [x for r in results for x in r["rows"]]
    taus = [x["tau"] for x in rows]
    tg = np.linspace(0, 1.15 * max(taus + [0.3]), 300)
    fig, ax = plt.subplots(1, 2, figsize=(12, 6.5))
    ax[0].plot(tg, linear.phase_lag(tg), "k-", lw=1, label="continuum, linear (closed form)")
    ax[1].plot(tg, linear.amplitude_ratio(tg), "k-", lw=1, label="continuum, linear")
    for i, r in enumerate(results):
        for src, mk, dx in (("top_layer", "o", 0.0), ("camera", "s", 0.01)):
            xs = [x for x in r["rows"] if x["source"] == src]
            if not xs:
                continue
            tau = np.array([x["tau"] for x in xs]) * (1 + dx)
            y = np.array([x["phase_lag_rad"] for x in xs])
            e = np.array([[x["phase_lag_rad"] - x["ci_low"], x["ci_high"] - x["phase_lag_rad"]] for x in xs]).T
            ax[0].errorbar(tau, y, yerr=np.maximum(e, 0), fmt=mk, color=f"C{i}", mfc="none" if src == "camera" else None,
                           capsize=2, label=f"{short_label(r['run'])} ({r['theta_deg']:.0f}°) {src}")
            ax[1].plot(tau, [x["amplitude_ratio"] for x in xs], mk, color=f"C{i}",
                       mfc="none" if src == "camera" else None,
                       label=f"{short_label(r['run'])} {src}")
            fa = [x["phase_lag_continuum_rad"] for x in xs]
            if src == "top_layer" and all(v is not None for v in fa):      # once per run
                ax[0].plot(tau, fa, "x", color=f"C{i}", ms=8,
                           label=f"{short_label(r['run'])}: continuum at its forcing")
    ax[0].set_xlabel("τ = t_η f (t_η from the top layer's u_top, μ = tanθ)")
    ax[0].set_ylabel("δφ [rad] (95 % CI)")
    ax[1].set_xlabel("τ")
    ax[1].set_ylabel("amplitude ratio (top layer / base)")
    legend_below(ax[0], ncol=2, fontsize=7)
    legend_below(ax[1], ncol=2, fontsize=7)
    note(fig, "τ from the measured top-layer u_top (t_η = 3 u_top/(2 μ g cosθ)): no solid "
              "fraction φ enters. Error bars: 95 % intervals that see the collective noise.")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    paths["dphi_vs_tau"] = str(save_png(fig, out / "dphi_vs_tau.png"))
    # the verdict: DEM minus continuum against tau
    fig, ax = plt.subplots(figsize=(7.5, 6.5))
    for i, r in enumerate(results):
        for src, mk, dx in (("top_layer", "o", 0.0), ("camera", "s", 0.015)):
            xs = [x for x in r["rows"] if x["source"] == src]
            if not xs:
                continue
            fa = all(x["phase_lag_continuum_rad"] is not None for x in xs)
            ref = np.array([x["phase_lag_continuum_rad"] if fa else x["phase_lag_linear_rad"] for x in xs])
            y = np.array([x["phase_lag_rad"] for x in xs]) - ref
            e = np.array([[x["phase_lag_rad"] - x["ci_low"], x["ci_high"] - x["phase_lag_rad"]] for x in xs]).T
            ax.errorbar(np.array([x["tau"] for x in xs]) * (1 + dx), y, yerr=np.maximum(e, 0), fmt=mk,
                        color=f"C{i}", mfc="none" if src == "camera" else None, capsize=3,
                        label=f"{short_label(r['run'])} ({r['theta_deg']:.0f}°) {src} − "
                              f"{'continuum at its forcing' if fa else 'linear continuum'}")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel("τ = t_η f")
    ax.set_ylabel("δφ_DEM − δφ_continuum [rad] (95 % CI of the DEM)")
    legend_below(ax, ncol=1, fontsize=6.5)
    fig.tight_layout()
    paths["verdict"] = str(save_png(fig, out / "verdict.png"))
    # record length
    study = [(r["run"], s) for r in results for s in r["record_length"]]
    if study:
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        for j, f in enumerate(sorted({s["f"] for _, s in study})):
            pts = sorted((s["cpu_min"], s["ci_width_rad"]) for _, s in study if s["f"] == f)
            ax.loglog(*zip(*pts), "o-", color=f"C{j}", label=f"{f:.3g} Hz")
        ax.axhline(0.06, color="k", ls="--", lw=0.8, label="±0.03 rad")
        ax.set_xlabel("CPU minutes per curve (preparation + record)")
        ax.set_ylabel("95 % CI width of δφ [rad]")
        ax.set_title("speed against error (top layer; record length)", fontsize=9)
        ax.legend(fontsize=7)
        fig.tight_layout()
        paths["speed_vs_error"] = str(save_png(fig, out / "speed_vs_error.png"))
    if indep:
        fig, ax = plt.subplots(figsize=(6.5, 5.8))
        changes = sorted({x["change"] for x in indep})
        for j, c in enumerate(changes):
            xs = [x for x in indep if x["change"] == c]
            ax.errorbar([x["tau"] for x in xs], [x["shift_rad"] for x in xs],
                        yerr=[x["ci_of_difference_half_rad"] for x in xs], fmt="o", capsize=3,
                        color=f"C{j}", label=c)
        ax.axhline(0, color="k", lw=0.8)
        ax.set_xlabel("τ")
        ax.set_ylabel("δφ(changed) − δφ(baseline) [rad], 95 %")
        legend_below(ax, ncol=1, fontsize=6.5)
        fig.tight_layout()
        paths["independence"] = str(save_png(fig, out / "independence.png"))
    return paths


def markdown(summary: dict) -> str:
    L = ["# Oscillated inclined layer: DEM δφ against the μ(I) continuum", "",
         "δφ = φ_D − φ_P (grains lagging the base positive), wrapped to [−π/2, 3π/2); 95 % "
         "intervals: top layer = the wider of the noise floor at unforced k/T (Student t) and a "
         "moving-block bootstrap over time; camera = the wider of the bootstrap over tracks and "
         "its noise floor. τ = t_η f, t_η = 3 u_top/(2 tanθ g cosθ) with the top layer's u_top "
         "(φ does not enter).", ""]
    for r in summary["runs"]:
        c = r["cost"]
        L += [f"## {r['run']}", "",
              f"- θ = {r['theta_deg']:.2f}°, h = {r['h'] * 1e3:.1f} mm, d = {r['d'] * 1e3:.2f} mm; "
              f"u_top = {r['u_top']:.4f} m/s (top layer, {r['n_top_mean']:.0f} grains), "
              f"t_η = {r['t_eta']:.4f} s",
              f"- window {r['window_s'][0]:.3f}–{r['window_s'][1]:.3f} s on the law's clock "
              f"(first {r['skip_s']:g} s skipped); base against the law: {r['base_check_m']:.2g} m",
              f"- engine CPU {c['cpu_s'] / 60:.2f} min ({c['cpu_s_measured'] / 60:.2f} measured, "
              f"{c['steps_estimated']:.0f} steps estimated); record {c['record_cpu_s'] / 60:.2f} min",
              f"- continuum: {r['continuum'].get('finite_amplitude') or 'finite amplitude at the run forcing'}",
              f"- mean flow over the window: {r['steady_test']['decision']}" if r.get("steady_test")
              else "- mean flow over the window: not tested",
              "", "| source | f [Hz] | τ | a | δφ [rad] | 95 % CI | δφ continuum | δφ linear | ratio | ratio linear | SNR |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for x in r["rows"]:
            fa = x["phase_lag_continuum_rad"]
            L.append(f"| {x['source']} | {x['f']:.4g} | {x['tau']:.3f} | {x['a']:.3f} | "
                     f"{x['phase_lag_rad']:.3f} | [{x['ci_low']:.3f}, {x['ci_high']:.3f}] | "
                     f"{'—' if fa is None else f'{fa:.3f}'} | {x['phase_lag_linear_rad']:.3f} | "
                     f"{x['amplitude_ratio']:.3f} | {x['amplitude_ratio_linear']:.3f} | "
                     f"{x.get('snr', float('nan')):.1f} |")
        L += ["", "Record length (top layer): " + "; ".join(
            f"{s['record_s']:.1f} s: {s['f']:.3g} Hz ±{s['ci_width_rad'] / 2:.3f} rad "
            f"({s['cpu_min']:.1f} CPU-min)" for s in r["record_length"]), ""]
    if summary.get("speed_vs_error"):
        L += ["## Speed against error (top layer)", "",
              "| run | f [Hz] | τ | record [s] | ±CI [rad] | CPU-min | half record ±CI | halves / full | record for ±0.03 [s] | CPU-min for ±0.03 | same at 2× amplitude (model) |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for x in summary["speed_vs_error"]:
            hh = x["half_record_ci_half_rad"]
            hr = "—" if x["halves_ratio"] is None else f"{x['halves_ratio']:.2f}"
            if x["half_record_probes_bracket"] is False:
                hr += " (no probe below f: floor not local)"
            L.append(f"| {x['run']} | {x['f']:.4g} | {x['tau']:.3f} | {x['record_s']:.1f} | {x['ci_half_rad']:.3f} | "
                     f"{x['cpu_min']:.2f} | {'—' if hh is None else f'{hh:.3f}'} | "
                     f"{hr} | "
                     f"{x['record_s_for_target']:.0f} | {x['cpu_min_for_target']:.1f} | "
                     f"{x['cpu_min_for_target_at_2x_amplitude_model']:.1f} |")
        L.append("")
    if summary.get("independence"):
        L += ["## Numerics independence (top layer)", "",
              "| change | f [Hz] | δφ [rad] | 95 % CI | baseline δφ | shift | within CI "
              "| shift at the run's τ | within |", "|---|---|---|---|---|---|---|---|---|"]
        for x in summary["independence"]:
            at = x.get("shift_at_tau_rad")
            at_s = "—" if at is None else f"{at:+.3f}"
            w = x.get("within_ci_at_tau")
            L.append(f"| {x['change']} | {x['f']:.4g} | {x['phase_lag_rad']:.3f} | [{x['ci_low']:.3f}, "
                     f"{x['ci_high']:.3f}] | {x['baseline_phase_lag_rad']:.3f} | {x['shift_rad']:+.3f} | "
                     f"{'yes' if x['within_ci'] else 'NO'} | {at_s} | "
                     f"{'—' if w is None else ('yes' if w else 'NO')} |")
        L.append("")
    L += ["## Figures", ""] + [f"![{k}]({Path(p).name})" for k, p in summary["figures"].items()] + [""]
    return "\n".join(L)


def compare_layer_runs(runs, out, *, baseline: str | None = None, skip: float = 1.0,
                       n_boot: int = 400, material=None, with_camera: bool = True,
                       progress: bool = True, tracks_dir=None, profiles: bool = True) -> dict:
    """Layer report of ``runs`` in ``out`` (camera tracks in ``tracks_dir``, default
    OUT/tracks; ``baseline``: the run the others are numerics changes of)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for i, rd in enumerate(runs):
        if progress:
            print(f"[compare] layer run {i + 1}/{len(runs)}: {rd}", file=sys.stderr, flush=True)
        results.append(layer_run(rd, out, skip=skip, n_boot=n_boot, material=material,
                                 with_camera=with_camera, progress=progress,
                                 tracks_dir=tracks_dir, profiles=profiles))
    indep = []
    if baseline:
        def base_rows(L):
            from harness.measure.top_layer import layer_series, top_layer_rows
            b = next(r for r in results if r["run"] == Path(baseline).name or r["run_dir"] == str(baseline))
            rows = top_layer_rows(layer_series(b["run_dir"], progress=False), skip=skip,
                                  length=L, n_boot=n_boot)
            return [dict(x, tau=x["tau"]) for x in rows]
        indep = independence(results, baseline, base_rows)
    paths = figures(results, out, indep)
    for r in results:
        paths[f"series_{r['run']}"] = r.pop("figure")
        pf = r.pop("profiles_figure")
        if pf:
            paths[f"profiles_{r['run']}"] = pf
    rows = [{k: x[k] for k in ROW_KEYS} | {kk: v for kk, v in x.items() if kk not in ROW_KEYS}
            for r in results for x in r["rows"]]
    summary = {"report": str(out), "figures": paths, "rows": rows, "independence": indep,
               "speed_vs_error": speed_vs_error(results), "runs": results,
               # the law the continuum used (None: the defaults of continuum.params)
               "material": None if material is None else str(material)}
    write_json(out / "summary.json", summary)
    atomic_write_text(out / "summary.md", markdown(summary))
    return summary
