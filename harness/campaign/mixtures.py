"""The mixtures campaign (issue 28): ``drumrheo mixtures RUN... --out DIR --material FILE``.

Per drum run (two sizes, or one size: the monodisperse curves beside them):

* **The top layer per size class.** Every dump's top layer is the drum campaign's one rule
  (``harness.campaign.drum.drum_regions``: the top within ``top_depth`` number-mean diameters
  of the fitted surface line, over its central chord). It is split at the geometric mean of the
  two diameters into ``small`` and ``large``; ``all`` is the whole top layer. Per dump and class:
  the mean u_x (the drum axis, the oscillation), the grain count, and the volume-mean diameter
  d_v = sum d^4 / sum d^3 of the top layer. A class with fewer than ``MIN_CLASS_COUNT`` grains
  in a dump is a gap in its series (NaN, left out of the fit), not a zero.
* **Its response.** Each class's series after the switch-on (``skip`` s) is fitted at the
  drum's law by ``harness.measure.top_layer.fit_response``. The interval is the widest of the
  noise floor at unforced frequencies, the band noise and a moving-block bootstrap over time;
  all three see the noise the grains share (the layer and drum campaigns' design, tested there).
* **The flow state** of the same window comes from the dumps (``flowstate.dem_flow_state`` over
  ``FLOW_FRAMES`` dumps spread over it): theta, h, and u_top. The u_top estimator is the
  dumped downhill velocity of the camera-visible surface grains in the chord window
  (``U_TOP_RULE``). Then t_eta = 3 u_top / (2 tan(theta) g cos(theta)) and tau = t_eta f.
* **The continuum.** The mixture's own mu(I) is not measured. The stated approximation is the
  DEM material's law measured on the calibrated monodisperse grains (the material file), taken
  at d = the top layer's d_v. Rognon et al. 2007 (J. Fluid Mech. 596, bidisperse disks down an
  incline) and Tripathi & Khakhar 2011 (Phys. Fluids 23, 113302, binary spheres) found a binary
  dense flow's mu(I) on the one-size law with a mean diameter in I. With the run's measured
  u_top as the scale (``continuum_at_forcing``), d and I0 only set u_top, so the prediction
  depends on the law through mu_s and mu_2 alone. The approximation is therefore "the mixture
  has the one-size grains' mu_s and mu_2". The same layer is also solved at d_small and
  d_large, as the check of that (``continuum_d_spread_rad``).

``mixtures`` merges ``rows`` (issue 28's contract: ``mix``, ``size_class``, ``f``, ``tau``,
``phase_lag_rad``, ``ci_low``, ``ci_high``, ``phase_lag_continuum_rad``, ``cpu_min``, and more
per row), ``runs``, ``law``, ``u_top_estimator``, ``reference`` and ``caveats`` into
``summary.json``, keeping its ``segregation`` part (``drumrheo segregation --summary``). It
writes ``mixtures_dphi.png`` and the README's generated block.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError
from continuum.tools.io import save_png, write_json
from harness.tracks.sizes import SIZE_CLASSES, size_split

MIN_CLASS_COUNT = 3          # grains of a class in a dump's top layer for a sample of its mean
FLOW_FRAMES = 60             # dumps pooled for the flow state (spread over the window)
SMALL_D = 0.001              # the paper's small grains: ``mix`` is their volume fraction
U_TOP_ESTIMATOR = ("dem_surface: dumped downhill velocity of the camera-visible surface grains "
                   "in the chord window |s| <= R/4 (harness.tracks.flowstate.U_TOP_RULE)")
ROW_KEYS = ("mix", "size_class", "f", "tau", "phase_lag_rad", "ci_low", "ci_high",
            "phase_lag_continuum_rad", "cpu_min")


# --- per dump ------------------------------------------------------------------------------------
def split_diameter(radius) -> float | None:
    """The diameter between the two sizes of a dump's grains: the tracks' own rule
    (``harness.tracks.sizes.size_split``, the geometric midpoint of the widest gap), None for
    one size."""
    return size_split(2.0 * np.asarray(radius, float))


def class_means(vel, radius, top, split) -> dict:
    """Per size class of the top-layer mask ``top``: (mean u_x, count, d_v), and the top
    layer's d_v and small number fraction (plain numpy; the per-dump step)."""
    d = 2.0 * np.asarray(radius, float)
    top = np.asarray(top, bool)
    masks = {"all": top}
    if split is not None:
        masks["small"], masks["large"] = top & (d < split), top & (d >= split)
    out = {}
    for cls, m in masks.items():
        n = int(m.sum())
        ok = n >= MIN_CLASS_COUNT
        out[cls] = (float(np.mean(vel[m, 0])) if ok else math.nan, n,
                    volume_mean_diameter(d[m]) if n else math.nan)
    n_top = int(top.sum())
    out["small_fraction"] = (float(masks["small"].sum()) / n_top
                             if split is not None and n_top else math.nan)
    return out


def volume_mean_diameter(d) -> float:
    """d_v = sum d^4 / sum d^3 (the volume-weighted mean diameter, sum f_i d_i by volume)."""
    d = np.asarray(d, float)
    return float(np.sum(d ** 4) / np.sum(d ** 3))


# --- one run -------------------------------------------------------------------------------------
def mix_of(spec: dict) -> float:
    """Volume fraction of the 1 mm grains in the spec (0 for a spec without them)."""
    g = spec.get("grains", {})
    diam, frac = list(g.get("diameters", [])), list(g.get("volume_fractions", [1.0]))
    if len(frac) != len(diam):
        frac = [1.0 / max(len(diam), 1)] * len(diam)
    return float(sum(f for dd, f in zip(diam, frac) if abs(float(dd) - SMALL_D) < 0.01 * SMALL_D))


def mixture_series(run, top_depth: float = 1.0, progress: bool = True, skip: float = 0.2):
    """The per-dump class means of a finished drum run and FLOW_FRAMES dumps of the window
    after ``skip`` for the flow state."""
    from harness.campaign.drum import drum_regions
    from harness.dem.store import iter_dumps
    from harness.measure.top_layer import dump_range, record_clock
    res = run.results
    law, t, _ = record_clock(res)
    K = t.size
    if K < 16:
        raise InputError("RUN_DIR", str(run.path), "a drum run with at least 16 dumps", f"{K}")
    i0 = int(np.searchsorted(t, t[0] + skip - 1e-9))
    keep = set(np.unique(np.linspace(i0, K - 1, min(FLOW_FRAMES, K - i0)).round().astype(int)))
    ux = {c: np.full(K, np.nan) for c in SIZE_CLASSES}
    n = {c: np.zeros(K) for c in SIZE_CLASSES}
    dv = {c: np.full(K, np.nan) for c in SIZE_CLASSES}
    small = np.full(K, np.nan)
    frames, split, d_mean = [], None, math.nan
    it = iter_dumps(res, dump_range(K, progress, "mixture top layer"), ("pos", "vel", "radius"))
    for k, dmp in zip(range(K), it):
        pos, vel, r = dmp["pos"], dmp["vel"], dmp["radius"]
        if k == 0:
            d_mean, split = 2.0 * float(np.mean(r)), split_diameter(r)
        _, top, _, _ = drum_regions(pos, r, d_mean, top_depth)
        got = class_means(vel, r, top, split)
        for c in SIZE_CLASSES:
            if c in got:
                ux[c][k], n[c][k], dv[c][k] = got[c]
        small[k] = got["small_fraction"]
        if k in keep:
            frames.append({"pos": pos, "vel": vel, "radius": r})
    return {"t": t, "law": law, "i0": i0, "ux": ux, "n": n, "dv": dv, "small": small,
            "frames": frames, "split": split, "d_mean": d_mean,
            "d_sizes": sorted({round(2 * float(x), 9) for x in np.unique(r)})}


def mixture_run(run_dir, material, *, skip: float = 0.2, n_boot: int = 400,
                top_depth: float = 1.0, progress: bool = True) -> dict:
    """Everything of one run: rows per (size class, component), the flow state, the continuum at
    d_v and its band over d_small..d_large, the top layer's composition."""
    from continuum.params import t_eta_from_u_top
    from harness.measure.top_layer import fit_response
    from harness.report.layer_compare import continuum_at_forcing
    from harness.run import Run
    from harness.tracks.flowstate import dem_flow_state
    run = Run(run_dir)
    sc = run.scene
    if sc.get("kind") != "drum":
        raise InputError("RUN_DIR", str(run.path), "a drum run", f"scene kind {sc.get('kind')!r}")
    s = mixture_series(run, top_depth, progress, skip)
    t, law, i0 = s["t"], s["law"], s["i0"]
    flow = dem_flow_state(s["frames"], radius=float(sc["radius"]),
                          period_x=float(sc.get("slab_length") or 0) or None)
    theta, h, u_top = float(flow.theta), float(flow.h), float(flow.u_top_dem)
    d_v = float(np.nanmean(s["dv"]["all"][i0:]))
    sizes = s["d_sizes"] if s["split"] is not None else [d_v]
    conts = {}
    for key, d in (("d_v", d_v), ("d_small", min(sizes)), ("d_large", max(sizes))):
        if key != "d_v" and s["split"] is None:
            continue
        if not u_top > 0:                # no downhill flow: no t_eta, no continuum
            nf = len(law.f)
            conts[key] = {"phase_lag_rad": [None] * nf, "linear_phase_lag_rad": [None] * nf,
                          "finite_amplitude": f"not computed: u_top = {u_top:.4g} m/s, the "
                                              "surface does not flow downhill"}
            continue
        try:
            conts[key] = continuum_at_forcing(run.path, law, u_top, theta, h, d,
                                              material=material, solver="response")
        except InputError as exc:        # theta outside the law's steady range: say so
            conts[key] = continuum_at_forcing(run.path, law, u_top, theta, h, d, material=None)
            conts[key]["finite_amplitude"] = f"not computed: {exc}"
    cont = conts["d_v"]
    t_eta = float(t_eta_from_u_top(u_top, math.tan(theta), theta)) if u_top > 0 else None
    mix = mix_of(run.spec)
    start = sc.get("start") or ("mixed" if s["split"] is not None else "one size")
    classes = [c for c in SIZE_CLASSES if s["split"] is not None or c == "all"]
    rows, halves = [], []
    n_an = t.size - i0
    for c in classes:
        u = s["ux"][c][i0:]
        present = float(np.isfinite(u).mean())
        if np.isfinite(u).sum() < 16:
            continue
        fits = fit_response(t[i0:], u, law, n_boot=n_boot)
        for k, r in enumerate(fits):
            band = [conts[x]["phase_lag_rad"][k] for x in ("d_small", "d_large") if x in conts]
            band = [b for b in band if b is not None]
            rows.append({
                "run": run.name, "sweep": run.path.parent.name, "mix": mix, "size_class": c,
                "f": r["f"],
                "tau": None if t_eta is None else t_eta * r["f"],
                "phase_lag_rad": r["phase_lag_rad"], "ci_low": r["ci_low"], "ci_high": r["ci_high"],
                "phase_lag_continuum_rad": cont["phase_lag_rad"][k],
                "excess_rad": (r["phase_lag_rad"] - cont["phase_lag_rad"][k]
                               if cont["phase_lag_rad"][k] is not None else None),
                "phase_lag_linear_rad": cont["linear_phase_lag_rad"][k],
                "continuum_d_low_rad": min(band) if band else None,
                "continuum_d_high_rad": max(band) if band else None,
                "cpu_min": run.cpu_min, "start": start,
                "slab_length": sc.get("slab_length"), "omega": float(sc["omega"]),
                "record_s": r["record_s"], "amplitude_ratio": r["amplitude_ratio"],
                "n_top_mean": float(np.mean(s["n"][c][i0:])), "present_fraction": present,
                "d_class": float(np.nanmean(s["dv"][c][i0:])), "snr": r["snr"],
                "block_s": r["block_s"]})
        # the drift check: the same fit on the window's two halves
        for j, (a, b) in enumerate(((i0, i0 + n_an // 2), (i0 + n_an // 2, t.size))):
            if np.isfinite(s["ux"][c][a:b]).sum() >= 16:
                for r in fit_response(t[a:b], s["ux"][c][a:b], law, n_boot=n_boot):
                    halves.append({"size_class": c, "half": j + 1, "f": r["f"],
                                   "phase_lag_rad": r["phase_lag_rad"], "ci_low": r["ci_low"],
                                   "ci_high": r["ci_high"]})
    return {"run": run.name, "sweep": run.path.parent.name, "run_dir": str(run.path), "mix": mix,
            "start": start,
            "slab_length": sc.get("slab_length"), "omega": float(sc["omega"]),
            "seed": run.seed, "theta_deg": math.degrees(theta), "h": h, "u_top": u_top,
            "t_eta": t_eta, "d_v_top": d_v, "d_sizes": s["d_sizes"], "split_d": s["split"],
            "top_depth_d": top_depth, "d_number_mean": s["d_mean"],
            "small_number_fraction_top": (float(np.nanmean(s["small"][i0:]))
                                          if s["split"] is not None else None),
            "record_s": float(t[-1] - t[i0]), "skip_s": skip, "n_dumps": int(t.size),
            "flow": {k: v for k, v in flow.to_dict().items() if k != "surface"},
            "cpu_min": run.cpu_min,
            "precision": precision(rows, run.cpu_min, run.markers),
            "continuum": {k: {"phase_lag_rad": v["phase_lag_rad"],
                              "finite_amplitude": (v["finite_amplitude"]
                                                   if isinstance(v["finite_amplitude"], str)
                                                   else {kk: vv for kk, vv in
                                                         v["finite_amplitude"].items()
                                                         if kk != "components"})}
                          for k, v in conts.items()},
            "rows": rows, "halves": halves}


HW_TARGET = 0.03   # rad: the layer campaign's reach, the yardstick of "the best precision"


def precision(rows: list[dict], cpu_min: float, markers: dict) -> dict | None:
    """CPU against half-width for one run's ``all`` rows: the median 95 % half-width over the
    forced frequencies, the record's share of the engine steps (the grains are the same in
    every phase, so CPU goes with steps) and what +-HW_TARGET would take if the half-width falls
    as record^-1/2 (a stationary record's block-bootstrap interval): a projection, said so."""
    alls = [x for x in rows if x["size_class"] == "all"]
    if not alls:
        return None
    hw = [0.5 * (x["ci_high"] - x["ci_low"]) for x in alls]
    hw_med = float(np.median(hw))
    try:
        a, b = int(markers["record_start.step"]), int(markers["end_step"])
        share = (b - a) / b if b > 0 else None
    except (KeyError, TypeError, ValueError):
        share = None
    rec = float(alls[0]["record_s"])
    factor = (hw_med / HW_TARGET) ** 2
    out = {"hw_median_rad": hw_med, "hw_max_rad": float(max(hw)), "cpu_min": cpu_min,
           "record_s": rec, "record_step_share": share,
           "hw_target_rad": HW_TARGET, "record_s_for_target": rec * factor,
           "cpu_min_for_target": None, "projection": "half-width ~ record^-1/2"}
    if share is not None and cpu_min:
        out["cpu_min_for_target"] = cpu_min * ((1 - share) + share * factor)
    # the engine's throughput, every step counted at the full count (the fill's few % have fewer)
    try:
        n = int(markers["fill_result.atoms"])
        out["grains"] = n
        out["grain_steps_per_cpu_s"] = n * int(markers["end_step"]) / (60.0 * cpu_min)
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        out["grains"], out["grain_steps_per_cpu_s"] = None, None
    return out


# --- the campaign --------------------------------------------------------------------------------
def reference_rows(path) -> list[dict]:
    """The top-layer rows of a drum-campaign summary.json (the monodisperse curve beside)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError("--reference", str(path), "a drum-campaign summary.json", str(exc)) from None
    runs = {r["run"]: r for r in doc.get("runs", []) if isinstance(r, dict)}
    rows = [r for r in doc.get("rows", []) if isinstance(r, dict) and r.get("source") == "top_layer"]
    # the summary's main run (drum-campaign: the first run given)
    main = next(iter(runs), rows[0]["run"] if rows else None)
    rows = [r for r in rows if r.get("run") == main]
    if not rows:
        raise InputError("--reference", str(path), "a drum-campaign summary.json with top_layer rows")
    return [{"run": r["run"], "f": r["f"], "tau": r["tau"], "d": r.get("d"),
             "phase_lag_rad": r["phase_lag_rad"], "ci_low": r["ci_low"], "ci_high": r["ci_high"],
             "phase_lag_continuum_rad": r.get("phase_lag_continuum_rad"),
             "slab_length": runs.get(r["run"], {}).get("slab_length"),
             "record_s": runs.get(r["run"], {}).get("record_s"), "summary": str(path)}
            for r in rows]


def mixtures(run_dirs, out_dir, material, *, summary=None, reference=None, skip: float = 0.2,
             n_boot: int = 400, top_depth: float = 1.0, progress: bool = True) -> dict:
    """:func:`mixture_run` of every run merged into ``summary`` (default OUT/summary.json),
    with the figure and the README block."""
    from continuum.material import load_material
    from continuum.tools.io import refresh_block
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    mat = load_material(material)
    ref = reference_rows(reference) if reference else []
    runs = [mixture_run(r, mat, skip=skip, n_boot=n_boot, top_depth=top_depth,
                        progress=progress) for r in run_dirs]
    path = Path(summary) if summary else out / "summary.json"
    old = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    doc = dict(old)
    doc.update({
        "rows": [x for r in runs for x in r["rows"]],
        "rows_status": f"measured: {len(runs)} run(s) (harness.campaign.mixtures)",
        "runs": [{k: v for k, v in r.items() if k != "rows"} for r in runs],
        "law": {"material_file": str(material), "name": mat.name, "mu_s": mat.mu_s,
                "mu_2": mat.mu_2, "I0": mat.I0, "phi": mat.phi, "d_measured": mat.d,
                "approximation": "the monodisperse law of the same grains at d = d_v of the "
                                 "top layer (Rognon et al. 2007; Tripathi & Khakhar 2011); at "
                                 "the measured u_top only its mu_s and mu_2 enter; "
                                 "continuum_d_low/high_rad: the same at d_small and d_large"},
        "continuum_d_spread_rad": _d_spread(runs),
        "seed_pooled": seed_pooled(runs),
        "u_top_estimator": U_TOP_ESTIMATOR,
        "top_layer": "harness.campaign.drum.drum_regions, split at the geometric mean diameter",
        "reference": ref,
        "caveats": caveats(runs, ref)})
    write_json(path, doc)
    doc["figure"] = str(plot(out / "mixtures_dphi.png", runs, ref, doc["law"]))
    refresh_block(out / "README.md", BLOCK_START, BLOCK_END, lambda: readme_block(doc))
    return doc


def runs_of_summary(doc: dict) -> list[dict]:
    """The per-run dicts of :func:`mixture_run` back from a summary (its ``runs`` with their
    ``rows``): what the figure, the seed pool and the README block are made of."""
    return [dict(r, rows=[x for x in doc["rows"] if x["run"] == r["run"]]) for r in doc["runs"]]


def redraw(summary, out_dir=None) -> dict:
    """The seed pool, the figure and the README block made anew from a summary.json alone (no
    run is read: for a figure or text change once the raw runs are gone); into ``out_dir``,
    default the summary's folder."""
    from continuum.tools.io import refresh_block
    path = Path(summary)
    out = Path(out_dir) if out_dir else path.parent
    doc = json.loads(path.read_text(encoding="utf-8"))
    runs = runs_of_summary(doc)
    doc["seed_pooled"] = seed_pooled(runs)
    fig = str(plot(out / "mixtures_dphi.png", runs, doc["reference"], doc["law"]))
    write_json(path, doc)           # only once all of it was made from the summary
    doc["figure"] = fig
    refresh_block(out / "README.md", BLOCK_START, BLOCK_END, lambda: readme_block(doc))
    return doc


def _spread_text(sp: float) -> str:
    """The d check in words: the table prints 3 decimals, so a spread below half of the last
    one reads as 'the same'."""
    return ("it gives the same δφ to 0.001 rad" if sp < 5e-4
            else f"it differs by at most {sp:.3f} rad")


def _d_spread(runs: list[dict]):
    """The largest difference of the continuum's delta_phi between d_small and d_large over
    every two-size row (None without one): how much the choice of d in the law moves it."""
    sp = [abs(x["continuum_d_high_rad"] - x["continuum_d_low_rad"]) for r in runs
          for x in r["rows"] if x.get("continuum_d_low_rad") is not None]
    return max(sp) if sp else None


def seed_pooled(runs: list[dict]) -> list[dict]:
    """Runs that differ only in their seed (same mix, start, sizes, slab, Ω), pooled per class
    and f: the inverse-variance mean of the excess over the continuum, with the pooled 95 %
    half-width 1/sqrt(sum hw_i^-2) (each run's half-width already carries its own noise floor,
    band and block bootstrap; seeds are independent). Groups of one seed are left out."""
    groups: dict = {}
    for r in runs:
        key = (r["mix"], r["start"], tuple(r.get("d_sizes") or ()), r.get("slab_length"),
               r.get("omega"))
        groups.setdefault(key, []).append(r)
    out = []
    for grp in groups.values():
        if len({r.get("seed") for r in grp}) < 2:
            continue
        by: dict = {}
        for r in grp:
            for x in r["rows"]:
                hw = 0.5 * (x["ci_high"] - x["ci_low"])
                if x["excess_rad"] is not None and hw > 0:
                    by.setdefault((x["size_class"], x["f"]), []).append((x["excess_rad"], hw))
        for (cls, f), v in sorted(by.items()):
            if len(v) < len(grp):
                continue
            w = np.array([1.0 / hw ** 2 for _, hw in v])
            out.append({"runs": [label(r) for r in grp], "seeds": [r.get("seed") for r in grp],
                        "mix": grp[0]["mix"], "size_class": cls, "f": f,
                        "excess_rad": float(np.sum(w * [e for e, _ in v]) / w.sum()),
                        "half_width_rad": float(1.0 / np.sqrt(w.sum()))})
    return out


def caveats(runs: list[dict], ref: list[dict]) -> list[str]:
    out = []
    for r in runs:
        L = 1e3 * float(r["slab_length"] or 0)
        out.append(f"{r['run']}: one seed ({r['seed']}), slab {L:.0f} mm, "
                   f"{r['record_s']:.1f} s analysed, "
                   + (r["start"] if r["start"] == "one size" else f"{r['start']} start"))
    Ls = {round(1e3 * float(r["slab_length"] or 0)) for r in runs}
    Lr = {round(1e3 * float(x["slab_length"] or 0)) for x in ref}
    if ref and Ls != Lr:
        out.append(f"the reference curve's slab ({sorted(Lr)} mm) is not the runs' "
                   f"({sorted(Ls)} mm): drum-length's excess grows with the slab length")
    return out


def label(r: dict) -> str:
    """A run as tables and legends name it: a sweep point by its sweep and index
    (``sweep/000``), any other run by its name."""
    from continuum.tools.figures import short_label
    s = short_label(r["run"])
    return f"{r['sweep']}/{s}" if r.get("sweep") and s.isdigit() and s != r["run"] else s


BLOCK_START = "<!-- generated by drumrheo mixtures from summary.json: do not edit -->"
BLOCK_END = "<!-- end of generated block -->"


def readme_block(doc: dict) -> str:
    """Per run its state; per row the class's delta_phi, its interval and the continuum."""
    law = doc["law"]
    lines = [BLOCK_START, "", "| run | mix (1 mm) | start | slab | analysed | theta | h | u_top "
             "| d_v (top) | small in the top layer | CPU-min |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in doc["runs"]:
        sm = r["small_number_fraction_top"]
        lines.append(f"| {label(r)} | {r['mix']:.2f} | {r['start']} | "
                     f"{1e3 * float(r['slab_length'] or 0):.0f} mm | {r['record_s']:.1f} s | "
                     f"{r['theta_deg']:.2f}° | {1e3 * r['h']:.1f} mm | {r['u_top']:.3f} m/s | "
                     f"{1e3 * r['d_v_top']:.2f} mm | {'—' if sm is None else f'{sm:.2f}'} | "
                     f"{r['cpu_min']:.1f} |")
    pr = [(r, r.get("precision")) for r in doc["runs"] if r.get("precision")]
    if pr:
        tgt = pr[0][1]["hw_target_rad"]
        lines += ["", f"CPU against half-width (class `all`; the last two columns project "
                      f"±{tgt:g} rad with the half-width ∝ record^-1/2; record = dumps × dump "
                      f"interval, one interval more than 'analysed' above, first to last dump):",
                  "",
                  "| run | grains | M grain-steps per CPU-s | CPU-min | record | record's share "
                  f"of the steps | median (max) 95 % half-width | record for ±{tgt:g} | "
                  f"CPU-min for ±{tgt:g} |", "|---|---|---|---|---|---|---|---|---|"]
        for r, p in pr:
            sh = p["record_step_share"]
            cm = p["cpu_min_for_target"]
            rate = p.get("grain_steps_per_cpu_s")
            lines.append(f"| {label(r)} | {p.get('grains') or '—'} | "
                         f"{'—' if rate is None else f'{rate / 1e6:.2f}'} | "
                         f"{p['cpu_min']:.1f} | {p['record_s']:.1f} s | "
                         f"{'—' if sh is None else f'{sh:.2f}'} | {p['hw_median_rad']:.3f} "
                         f"({p['hw_max_rad']:.3f}) | {p['record_s_for_target']:.0f} s | "
                         f"{'—' if cm is None else f'{cm:.0f}'} |")
    sp = doc.get("continuum_d_spread_rad")
    lines += ["", f"Continuum: {law['name']} (mu_s {law['mu_s']:.3f}, mu_2 {law['mu_2']:.3f}, "
              f"I0 {law['I0']:.3f}, phi {law['phi']:.2f}) at d = d_v and the run's θ, h, u_top"
              + ("" if sp is None else f"; at d_small and d_large {_spread_text(sp)}")
              + ".", "",
              "| run | class | f [Hz] | τ | δφ_DEM [95 %] | δφ_continuum | excess |",
              "|---|---|---|---|---|---|---|"]
    for x in doc["rows"]:
        c, e = x["phase_lag_continuum_rad"], x["excess_rad"]
        ex = "—" if e is None else f"{e:+.3f} ± {0.5 * (x['ci_high'] - x['ci_low']):.3f}"
        tau = "—" if x["tau"] is None else f"{x['tau']:.3f}"
        lines.append(f"| {label(x)} | {x['size_class']} | {x['f']:g} | {tau} | "
                     f"{x['phase_lag_rad']:.3f} [{x['ci_low']:.3f}, {x['ci_high']:.3f}] | "
                     f"{'—' if c is None else f'{c:.3f}'} | {ex} |")
    pool = doc.get("seed_pooled") or []
    if pool:
        lines += ["", "Seeds pooled (runs that differ only in their seed; inverse-variance mean "
                      "of the excess, pooled 95 % half-width):", "",
                  "| runs | seeds | class | f [Hz] | excess |", "|---|---|---|---|---|"]
        for x in pool:
            lines.append(f"| {', '.join(x['runs'])} | {', '.join(str(s) for s in x['seeds'])} | "
                         f"{x['size_class']} | {x['f']:g} | {x['excess_rad']:+.3f} ± "
                         f"{x['half_width_rad']:.3f} |")
    lines += ["", BLOCK_END]
    return "\n".join(lines)


def plot(path, runs: list[dict], ref: list[dict], law: dict) -> Path:
    """One panel per run: delta_phi(f) per size class, the continuum at d_v and its d band,
    the reference curve in grey."""
    from continuum.tools.figures import note, plain_log, pyplot, short_label
    plt = pyplot()
    n = max(len(runs), 1)
    ncol = min(n, 3)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 4.6 * nrow), squeeze=False)
    style = {"all": ("o", "k", 0.0), "small": ("v", "tab:blue", -0.05),
             "large": ("^", "tab:orange", 0.05)}
    # the same slab's 2 mm run, if one is among the runs, is drawn beside every mixture
    mono2 = next((r for r in runs if r["mix"] == 0.0 and r["split_d"] is None), None)
    beside = []
    if mono2 is not None:
        beside.append(([x for x in mono2["rows"] if x["size_class"] == "all"], "s", "0.45",
                       f"2 mm alone, same slab ({label(mono2)})"))
    if ref:
        beside.append((ref, "D", "0.7", f"2 mm alone ({Path(ref[0]['summary']).parent.name}/"
                                        f"{short_label(ref[0]['run'])}, "
                                        f"{1e3 * float(ref[0]['slab_length'] or 0):.0f} mm slab)"))
    for ax, r in zip(axes.flat, runs):
        f = np.array(sorted({x["f"] for x in r["rows"]}))
        for j, (xs, mk, col, lab) in enumerate(beside if r is not mono2 else beside[1:]):
            ax.errorbar([x["f"] * (1.1 + 0.05 * j) for x in xs], [x["phase_lag_rad"] for x in xs],
                        yerr=[[x["phase_lag_rad"] - x["ci_low"] for x in xs],
                              [x["ci_high"] - x["phase_lag_rad"] for x in xs]],
                        fmt=mk, ms=3, color=col, lw=0.8, capsize=2, label=lab)
        c = r["continuum"]["d_v"]["phase_lag_rad"]
        if c and all(v is not None for v in c):
            ax.plot(f, c, "-", color="tab:red", lw=1.2,
                    label=f"continuum at the run's state, d_v = {1e3 * r['d_v_top']:.2f} mm")
        for cls, (mk, col, dx) in style.items():
            xs = [x for x in r["rows"] if x["size_class"] == cls]
            if xs:
                ax.errorbar([x["f"] * (1 + dx) for x in xs], [x["phase_lag_rad"] for x in xs],
                            yerr=[[x["phase_lag_rad"] - x["ci_low"] for x in xs],
                                  [x["ci_high"] - x["phase_lag_rad"] for x in xs]],
                            fmt=mk, ms=4, color=col, lw=0.9, capsize=2, label=f"DEM top layer, {cls}")
        ax.set_xscale("log")
        plain_log(ax, "x", (0.5, 1, 2, 4))
        ax.set_xlabel("f [Hz]")
        ax.set_ylabel("δφ [rad]")
        what = (f"{100 * r['mix']:.0f} % 1 mm, {r['start']} start" if r["split_d"] is not None
                else f"d = {1e3 * r['d_sizes'][0]:g} mm alone")
        ax.set_title(f"{label(r)}: {what},\n"
                     f"slab {1e3 * float(r['slab_length'] or 0):.0f} mm, {r['record_s']:.1f} s, "
                     f"seed {r.get('seed')}",
                     fontsize=8)
        ax.legend(fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=1,
                  frameon=False)
    for ax in list(axes.flat)[len(runs):]:
        ax.axis("off")
    spread = _d_spread(runs)
    note(fig, f"continuum: {law['name']} (phi = {law['phi']:.2f}, the law's own) at the run's "
              f"theta, h, u_top (u_top: the camera-visible surface grains' dumped velocity)"
              + (f"; at d_small and d_large {_spread_text(spread)}"
                 if spread is not None else "") + "; DEM bars: 95 % (noise floor, band, block bootstrap)")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return save_png(fig, path)
