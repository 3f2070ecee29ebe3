"""The drum's δφ against the periodic slab's length: rows, seeds, and the limit L → ∞.

Reads ``drum-campaign`` summaries only (no run folder): every run of the same drum, grain and
design (forcing frequencies and amplitudes; runs of another design are listed in ``left_out``),
at whatever slab length, record and seed. Per run and forced frequency (the contract
source, all top-layer grains):

* ``rows``: ``L_mm``, ``seed``, ``end_caps``, ``f``, ``tau``, ``phase_lag_rad``, ``ci_low``,
  ``ci_high``, ``phase_lag_continuum_rad`` (the run's own continuum: its θ, h, u_top and
  forcing), ``cpu_min``, and the excess δφ − δφ_continuum with the run's interval shifted.
* ``extrapolated`` (one per frequency): a weighted least-squares fit of
  ``δφ(L) = δφ∞ + b / L`` (``MODEL``: the leading finite-size correction of a periodic slab,
  whose axial modes k = 2πn/L and their share of the noise and the response scale with 1/L)
  over every periodic run. Weights 1/σ², σ = half-width / z of each run's 95 % interval; the
  95 % interval of δφ∞ is z times the fit's standard error, or, where the points scatter beyond
  their intervals (χ²/dof > 1), Student's t on the covariance scaled by χ²/dof. The model is tested against the points:
  χ²/dof and its p-value are reported. ``converged`` = the remaining correction at the longest
  slab, |b| / L_max, is within 1.96 of its standard error and within that slab's own half-width.
  The excess is extrapolated the same way (each run against its own continuum).
* ``seeds``: at every (L, record) with two or more realizations, the spread of δφ against the
  reported intervals: z = (δφ₁ − δφ₂) / √(σ₁² + σ₂²) per pair and frequency (|z| > 1.96 in more
  than 5 % of the pairs means the intervals miss realization-to-realization noise).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError
from continuum.tools.io import atomic_write_text, replace_block, save_png, write_json
from harness.run import component_index, default_seed

MODEL = "phase_lag(L) = phase_lag_inf + b / L (weighted least squares, 1/L finite-size term)"
Z95 = 1.959963984540054
CONTRACT_SOURCE = "top_layer"


def collect_rows(summaries, source: str = CONTRACT_SOURCE) -> list[dict]:
    """One row per (run, forced frequency) of every summary, periodic and capped alike."""
    rows = []
    for path in summaries:
        try:
            s = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError("summary", str(path), f"a readable drum-campaign summary.json ({exc})")
        runs = {r["run"]: r for r in s.get("runs", [])}
        if not runs:
            raise InputError("summary", str(path), "a drum-campaign summary.json with runs")
        for x in s["rows"]:
            if x.get("source") != source:
                continue
            run = runs[x["run"]]
            cont = x["phase_lag_continuum_rad"]
            rows.append({
                "run": x["run"], "summary": str(path), "L_mm": 1e3 * float(run["slab_length"]),
                "seed": int(run.get("seed", default_seed())),
                "seed_recorded": "seed" in run,
                "end_caps": bool(run.get("end_caps", False)),
                "record_s": float(run["record_s"]), "f": float(x["f"]), "tau": float(x["tau"]),
                "phase_lag_rad": float(x["phase_lag_rad"]), "ci_low": float(x["ci_low"]),
                "ci_high": float(x["ci_high"]), "phase_lag_continuum_rad": float(cont),
                "excess_rad": float(x["phase_lag_rad"] - cont),
                "excess_ci_low": float(x["ci_low"] - cont), "excess_ci_high": float(x["ci_high"] - cont),
                "cpu_min": float(x["cpu_min"]), "theta_deg": float(run["theta_deg"]),
                "u_top": float(run["u_top"]), "h": float(run["h"]),
                "omega": float(run["omega"]), "d": float(run["d"]),
                "design": _design_key(run)})
            if "phase_lag_bed_rad" in x:       # runs analysed with the bed (drum_campaign)
                tb = x["phase_lag_top_vs_bed_rad"]
                rows[-1].update({
                    "phase_lag_bed_rad": x["phase_lag_bed_rad"],
                    "bed_ci_low": x["ci_low_bed"], "bed_ci_high": x["ci_high_bed"],
                    "amplitude_ratio_bed": x["amplitude_ratio_bed"],
                    "phase_lag_wall_rad": x.get("phase_lag_wall_rad"),
                    "phase_lag_top_vs_bed_rad": tb,
                    "excess_vs_bed_rad": tb - cont,
                    "excess_vs_bed_ci_low": x["ci_low_top_vs_bed"] - cont,
                    "excess_vs_bed_ci_high": x["ci_high_top_vs_bed"] - cont})
    return rows


def _design_key(run: dict) -> str:
    """The forcing (f and drum velocity amplitude per component, 4 significant digits) and the
    drum (d, Omega): runs of one design are the ones compared."""
    comps = run.get("forcing") or []
    V = run.get("V_drum") or [None] * len(comps)
    parts = [f"{c[1]:.4g}Hz@{v:.4g}" if v is not None else f"{c[1]:.4g}Hz" for c, v in zip(comps, V)]
    return f"d={run['d']:.4g} omega={run['omega']:.5g} " + " ".join(parts)


def one_design(rows) -> tuple[list[dict], list[dict]]:
    """The rows of the most common design, and the runs left out (another design)."""
    from collections import Counter
    if not rows:
        return rows, []
    keep = Counter(r["design"] for r in rows).most_common(1)[0][0]
    out = sorted({(r["run"], r["summary"], r["design"]) for r in rows if r["design"] != keep})
    return ([r for r in rows if r["design"] == keep],
            [{"run": a, "summary": b, "design": c, "reason": "another design"} for a, b, c in out])


def fit_inverse_length(L, y, half) -> dict:
    """y = a + b / L by weighted least squares (σ = half / z95); the 95 % interval of a (z, or
    Student's t on dof = n − 2 with the covariance scaled by χ²/dof where that exceeds 1)."""
    from scipy import stats
    L, y, half = (np.asarray(v, float) for v in (L, y, half))
    sig = np.maximum(half / Z95, 1e-9)
    X = np.column_stack([np.ones_like(L), 1.0 / L])
    W = 1.0 / sig ** 2
    A = X.T @ (W[:, None] * X)
    beta = np.linalg.solve(A, X.T @ (W * y))
    cov = np.linalg.inv(A)
    res = y - X @ beta
    chi2 = float(np.sum(W * res ** 2))
    dof = len(y) - 2
    # the runs' own intervals are known sigmas (z); scatter beyond them (chi2/dof > 1, the
    # Birge ratio) rescales the covariance, which is then estimated from dof points (Student t)
    inflated = dof > 0 and chi2 / dof > 1.0
    cov = cov * (chi2 / dof if inflated else 1.0)
    t = float(stats.t.ppf(0.975, dof)) if inflated else Z95
    se_a, se_b = math.sqrt(cov[0, 0]), math.sqrt(cov[1, 1])
    p = float(stats.chi2.sf(chi2, dof)) if dof > 0 else None
    Lmax = float(L.max())
    corr = abs(beta[1]) / Lmax
    i = int(np.argmax(L))
    return {"a": float(beta[0]), "b": float(beta[1]), "se_a": se_a, "se_b": se_b,
            "ci_low": float(beta[0] - t * se_a), "ci_high": float(beta[0] + t * se_a),
            "chi2": chi2, "dof": dof, "chi2_red": chi2 / dof if dof > 0 else None, "p_value": p,
            "n": int(len(y)), "L_max_mm": Lmax, "correction_at_L_max": corr,
            "converged": bool(corr <= Z95 * se_b / Lmax and corr <= half[i])}


def extrapolate(rows) -> list[dict]:
    """Per forced frequency: δφ∞ and the excess∞ over the periodic runs (:func:`fit_inverse_length`)."""
    out = []
    per = [r for r in rows if not r["end_caps"]]
    for f in sorted({r["f"] for r in per}):
        rs = [r for r in per if r["f"] == f]
        if len({r["L_mm"] for r in rs}) < 2:
            continue
        L = [r["L_mm"] for r in rs]
        half = [0.5 * (r["ci_high"] - r["ci_low"]) for r in rs]
        ph = fit_inverse_length(L, [r["phase_lag_rad"] for r in rs], half)
        ex = fit_inverse_length(L, [r["excess_rad"] for r in rs], half)
        # tau at L -> infinity: the flow state barely moves with L; the mean over the runs
        tau = float(np.mean([r["tau"] for r in rs]))
        out.append({"f": f, "tau": tau, "phase_lag_rad": ph["a"], "ci_low": ph["ci_low"],
                    "ci_high": ph["ci_high"], "excess_rad": ex["a"], "excess_ci_low": ex["ci_low"],
                    "excess_ci_high": ex["ci_high"], "model": MODEL,
                    "converged": bool(ph["converged"] and ex["converged"]),
                    "fit_phase_lag": ph, "fit_excess": ex,
                    "L_mm": sorted(set(L)), "n_runs": len(rs)})
    return out


def seed_spread(rows) -> list[dict]:
    """Pairs of realizations at one (L, record, end caps): z per frequency."""
    out = []
    groups: dict = {}
    for r, k in zip(rows, component_index(rows)):
        groups.setdefault((r["L_mm"], round(r["record_s"], 1), r["end_caps"], k), []).append(r)
    for (L, rec, caps, _), rs in sorted(groups.items()):
        f = rs[0]["f"]
        for i in range(len(rs)):
            for j in range(i + 1, len(rs)):
                a, b = rs[i], rs[j]
                sa = 0.5 * (a["ci_high"] - a["ci_low"]) / Z95
                sb = 0.5 * (b["ci_high"] - b["ci_low"]) / Z95
                out.append({"L_mm": L, "record_s": rec, "end_caps": caps, "f": f,
                            "tau": 0.5 * (a["tau"] + b["tau"]),
                            "runs": [a["run"], b["run"]], "seeds": [a["seed"], b["seed"]],
                            "summaries": [a["summary"], b["summary"]],
                            "phase_lag_rad": [a["phase_lag_rad"], b["phase_lag_rad"]],
                            "half_width_rad": [Z95 * sa, Z95 * sb],
                            "theta_deg": [a["theta_deg"], b["theta_deg"]], "h": [a["h"], b["h"]],
                            "u_top": [a["u_top"], b["u_top"]], "cpu_min": [a["cpu_min"], b["cpu_min"]],
                            "difference_rad": a["phase_lag_rad"] - b["phase_lag_rad"],
                            "z": (a["phase_lag_rad"] - b["phase_lag_rad"]) / math.hypot(sa, sb),
                            # each against its own continuum: a small difference of flow state
                            # between the realizations is not counted as noise
                            "z_excess": (a["excess_rad"] - b["excess_rad"]) / math.hypot(sa, sb)})
    return out


def apply_ensemble(rows, pairs, key: str = "z_excess") -> dict:
    """The ensemble term (``harness.measure.ensemble``) from the realization pairs, applied to
    every row of the same frequency: ``ci_low``/``ci_high`` and the excess interval widened by
    the frequency's factor (the run's own kept as ``*_run``). Returns the factors and the
    leave-one-out coverage."""
    from harness.measure.ensemble import ensemble_factors, leave_one_out, widen
    zp = [{"f": p["f"], "z": p[key]} for p in pairs]
    fac = ensemble_factors(zp) if zp else {}
    for r in rows:
        k = fac.get(r["f"], {}).get("factor", 1.0)
        if "ci_low" in r:                    # (layer rows carry the excess only)
            r.setdefault("ci_low_run", r["ci_low"])
            r.setdefault("ci_high_run", r["ci_high"])
            r["ci_low"], r["ci_high"] = widen(r["phase_lag_rad"], r["ci_low_run"],
                                              r["ci_high_run"], k)
        r.setdefault("excess_ci_low_run", r["excess_ci_low"])
        r.setdefault("excess_ci_high_run", r["excess_ci_high"])
        r["excess_ci_low"], r["excess_ci_high"] = widen(r["excess_rad"], r["excess_ci_low_run"],
                                                        r["excess_ci_high_run"], k)
        r["ensemble_factor"] = k
    return {"z": key, "factors": [{"f": f, **v} for f, v in fac.items()],
            "leave_one_out": leave_one_out(zp) if zp else {"n_pairs": 0}}


def layer_pairs(rows) -> list[dict]:
    """Pairs of layer realizations of one angle (other seeds) per component: z of the excess."""
    out = []
    groups: dict = {}
    for r, k in zip(rows, component_index(rows)):
        if r.get("theta_deg") is not None:
            groups.setdefault((round(r["theta_deg"], 2), k), []).append(r)
    for (th, _), rs in sorted(groups.items()):
        f = rs[0]["f"]
        for i in range(len(rs)):
            for j in range(i + 1, len(rs)):
                a, b = rs[i], rs[j]
                sa = 0.5 * (a["excess_ci_high"] - a["excess_ci_low"]) / Z95
                sb = 0.5 * (b["excess_ci_high"] - b["excess_ci_low"]) / Z95
                out.append({"theta_deg": th, "f": f, "runs": [a["run"], b["run"]],
                            "z_excess": (a["excess_rad"] - b["excess_rad"]) / math.hypot(sa, sb)})
    return out


def layer_rows(path, source: str = "top_layer") -> list[dict]:
    """The excess δφ − δφ_continuum per (run, component) of a layer ``compare`` summary."""
    try:
        s = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError("--layer", str(path), f"a readable layer compare summary.json ({exc})")
    out = []
    for x in s.get("rows", []):
        if x.get("source") != source or x.get("phase_lag_continuum_rad") is None:
            continue
        c = x["phase_lag_continuum_rad"]
        out.append({"run": x["run"], "f": x["f"], "tau": x["tau"],
                    "excess_rad": x["phase_lag_rad"] - c, "excess_ci_low": x["ci_low"] - c,
                    "excess_ci_high": x["ci_high"] - c, "material": s.get("material"),
                    "theta_deg": x.get("theta_deg")})
    if not out:
        raise InputError("--layer", str(path), "a layer compare summary.json with top-layer rows")
    return out


def drum_length(summaries, out_dir, layer=None) -> dict:
    """summary.json, summary.md and the figure of the slab-length study under ``out_dir``;
    ``layer``: a layer ``compare`` summary (the same grains) whose excess is set beside the
    drum's limit per τ."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows, left_out = one_design(collect_rows(summaries))
    if not rows:
        raise InputError("summary", ", ".join(map(str, summaries)), "summaries with top-layer rows")
    pairs = seed_spread(rows)                # on the runs' own intervals
    ens = apply_ensemble(rows, pairs)
    ext = extrapolate(rows)                  # on the widened ones
    lay = layer_rows(layer) if layer is not None else []
    lay_pairs = layer_pairs(lay)
    lay_ens = apply_ensemble(lay, lay_pairs) if lay_pairs else None
    zs = np.array([p["z"] for p in pairs])
    s = {"rows": rows, "extrapolated": ext, "seed_pairs": pairs, "design": rows[0]["design"],
         "layer_same_grains": lay, "layer_pairs": lay_pairs, "layer_ensemble": lay_ens,
         "left_out": left_out, "ensemble": ens,
         "seed_coverage": {"pairs": len(pairs),
                           "outside_95": int(np.sum(np.abs(zs) > Z95)) if len(zs) else 0,
                           "rms_z": float(np.sqrt(np.mean(zs ** 2))) if len(zs) else None},
         "source": CONTRACT_SOURCE, "summaries": [str(p) for p in summaries],
         "caveats": ["the continuum of each run uses the calibrated material's law at the run's "
                     "own theta, h, u_top (camera estimator) and forcing; its law band is not in "
                     "the excess interval", "seed: the spec default where a run's summary did "
                     "not record it (seed_recorded false)",
                     "runs of one seed but other decks (round-off) count as realizations"]}
    write_json(out_dir / "summary.json", s)
    _markdown(out_dir / "summary.md", s)
    s["figures"] = {"length": str(plot(out_dir / "dphi_vs_length.png", s))}
    if pairs:
        s["figures"]["seeds"] = str(plot_seeds(out_dir / "seed_coverage.png", s))
    if s["layer_same_grains"]:
        s["figures"]["verdict"] = str(plot_verdict(out_dir / "verdict.png", s))
    if (out_dir / "README.md").is_file():
        write_readme_block(out_dir / "README.md", s)
    return s


BLOCK_START = "<!-- generated by drumrheo drum-length from summary.json: do not edit -->"
BLOCK_END = "<!-- end of the generated block -->"


def readme_block(s: dict) -> str:
    """The campaign README's numbers, from the summary alone (tests compare the committed
    README with this, so prose cannot drift from the JSON)."""
    Ls = sorted({r["L_mm"] for r in s["rows"] if not r["end_caps"]})
    seeds = {L: sorted({r["seed"] for r in s["rows"] if r["L_mm"] == L}) for L in Ls}
    lines = [BLOCK_START, "",
             f"Periodic slabs: {', '.join(f'{L:g} mm ({len(seeds[L])} seed(s))' for L in Ls)}; "
             f"{len({(r['summary'], r['run']) for r in s['rows'] if not r['end_caps']})} periodic "
             f"runs, {len({(r['summary'], r['run']) for r in s['rows'] if r['end_caps']})} closed "
             "drum(s). Per frequency, the "
             f"excess over μ(I) extrapolated to L → ∞ ({MODEL}):", "",
             "| f [Hz] | τ | excess∞ [95 %] | χ²/dof | converged |", "|---:|---:|---|---:|---|"]
    for e in s["extrapolated"]:
        fp = e["fit_excess"]
        chi = "-" if fp["chi2_red"] is None else f"{fp['chi2_red']:.2f}"
        lines.append(f"| {e['f']:g} | {e['tau']:.3f} | {e['excess_rad']:+.3f} "
                     f"[{e['excess_ci_low']:+.3f}, {e['excess_ci_high']:+.3f}] | {chi} | "
                     f"{'yes' if e['converged'] else 'no'} |")
    c = s["seed_coverage"]
    if c["pairs"]:
        lines += ["", f"Realizations of one (L, record): {c['pairs']} pairs (frequency by "
                      f"frequency), {c['outside_95']} beyond their combined 95 % interval, rms z "
                      f"{c['rms_z']:.2f}."]
    lines += ensemble_lines(s)
    bed = [r for r in s["rows"] if "phase_lag_bed_rad" in r and not r["end_caps"]]
    if bed:
        hi = max(bed, key=lambda r: r["f"])
        lines += ["", f"Under the layer ({len({(r['summary'], r['run']) for r in bed})} periodic runs "
                      f"analysed with the bed): the bed lags the drum by "
                      f"{min(r['phase_lag_bed_rad'] for r in bed):+.4f} to "
                      f"{max(r['phase_lag_bed_rad'] for r in bed):+.4f} rad; at "
                      f"{hi['f']:g} Hz the excess against the bed's own motion is "
                      + ", ".join(f"{r['excess_vs_bed_rad']:+.3f}" for r in bed if r["f"] == hi["f"])
                      + " rad against "
                      + ", ".join(f"{r['excess_rad']:+.3f}" for r in bed if r["f"] == hi["f"])
                      + " against the drum."]
    caps = [r for r in s["rows"] if r["end_caps"]]
    if caps:
        lines += ["", "Closed drums (end caps; top layer of the central half) beside the periodic "
                      "slab of the same length (the first periodic run listed at that L); z of the "
                      "excess (each against its own continuum: the flow states differ):", "",
                  "| L [mm] | f [Hz] | τ | θ closed, periodic [°] | u_top closed, periodic [m/s] "
                  "| excess, closed | excess, periodic | z |",
                  "|---:|---:|---:|---|---|---|---|---:|"]
        for c in sorted(caps, key=lambda r: (r["L_mm"], r["f"])):
            p = next((x for x in s["rows"] if not x["end_caps"] and x["L_mm"] == c["L_mm"]
                      and x["f"] == c["f"]), None)
            hc = 0.5 * (c["ci_high"] - c["ci_low"])
            if p is None:
                lines.append(f"| {c['L_mm']:g} | {c['f']:g} | {c['tau']:.3f} | "
                             f"{c['theta_deg']:.2f}, - | {c['u_top']:.3f}, - | "
                             f"{c['excess_rad']:+.3f} ± {hc:.3f} | - | - |")
                continue
            hp = 0.5 * (p["ci_high"] - p["ci_low"])
            z = Z95 * (c["excess_rad"] - p["excess_rad"]) / math.hypot(hc, hp)
            lines.append(f"| {c['L_mm']:g} | {c['f']:g} | {c['tau']:.3f} | "
                         f"{c['theta_deg']:.2f}, {p['theta_deg']:.2f} | "
                         f"{c['u_top']:.3f}, {p['u_top']:.3f} | "
                         f"{c['excess_rad']:+.3f} ± {hc:.3f} | {p['excess_rad']:+.3f} ± {hp:.3f} | "
                         f"{z:+.2f} |")
    lines += ["", BLOCK_END]
    return "\n".join(lines)


def ensemble_lines(s: dict) -> list[str]:
    """The ensemble term in words: factors per frequency and the leave-one-out coverage."""
    out = []
    ens = s.get("ensemble") or {}
    if ens.get("factors"):
        lo = ens["leave_one_out"]
        wid = [x for x in ens["factors"] if x["factor"] > 1.0]
        out += ["", "Ensemble term (pairs of realizations, each run against its own continuum; "
                    "`harness.measure.ensemble`): intervals widened by the Birge factor "
                    + (", ".join(f"{x['factor']:.2f} at {x['f']:g} Hz (χ² {x['chi2']:.1f} on "
                                 f"{x['n_pairs']}, p {x['p_value']:.3f})" for x in wid)
                       if wid else "(none above 1)")
                    + "; 1 elsewhere. Left out of its own factor, "
                    f"{lo['outside_95_before']} → {lo['outside_95_after']} of {lo['n_pairs']} "
                    f"pairs beyond 95 %, rms z {lo['rms_z_before']:.2f} → {lo['rms_z_after']:.2f}."]
    le = s.get("layer_ensemble")
    if le and le.get("factors"):
        x = le["factors"][0]
        lo = le["leave_one_out"]
        out += ["", f"The same-grain layer's two seeds ({x['n_pairs']} components): Birge "
                    f"factor {x['k']:.2f} ({x['scope']}, χ² {x['chi2']:.1f}, p {x['p_value']:.4f}); "
                    f"its intervals are widened by {x['factor']:.2f} in the verdict (left out: "
                    f"{lo['outside_95_before']} → {lo['outside_95_after']} of {lo['n_pairs']} "
                    "beyond 95 %)."]
    return out


def write_readme_block(readme: Path, s: dict) -> None:
    replace_block(readme, readme_block(s), BLOCK_START, BLOCK_END, heading="Where it stands")


def plot_verdict(path: Path, s: dict) -> Path:
    """Excess over μ(I) against τ: the drum at each L, its limit L → ∞, the same-grain layer."""
    from continuum.tools.figures import pyplot
    from harness.campaign.drum_figures import phi_note
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10.0, 4.8))
    Ls = sorted({r["L_mm"] for r in s["rows"] if not r["end_caps"]})
    cmap = plt.get_cmap("Blues")
    for i, L in enumerate(Ls):
        q = [r for r in s["rows"] if r["L_mm"] == L and not r["end_caps"]]
        ax.errorbar([r["tau"] * (1 + 0.01 * i) for r in q], [r["excess_rad"] for r in q],
                    yerr=[[r["excess_rad"] - r["excess_ci_low"] for r in q],
                          [r["excess_ci_high"] - r["excess_rad"] for r in q]],
                    fmt="o", ms=3, lw=0.8, capsize=1.5, color=cmap(0.35 + 0.6 * i / max(len(Ls) - 1, 1)),
                    label=f"drum, periodic L = {L:g} mm")
    e = s["extrapolated"]
    ax.errorbar([x["tau"] for x in e], [x["excess_rad"] for x in e],
                yerr=[[x["excess_rad"] - x["excess_ci_low"] for x in e],
                      [x["excess_ci_high"] - x["excess_rad"] for x in e]],
                fmt="D", ms=5, color="k", capsize=2, label="drum, L → ∞ (a + b/L)")
    lay = s["layer_same_grains"]
    ax.errorbar([x["tau"] for x in lay], [x["excess_rad"] for x in lay],
                yerr=[[x["excess_rad"] - x["excess_ci_low"] for x in lay],
                      [x["excess_ci_high"] - x["excess_rad"] for x in lay]],
                fmt="s", ms=5, color="tab:red", capsize=2,
                label="inclined layer, same grains\n(intervals × its ensemble factor)")
    ax.axhline(0.0, color="0.5", lw=0.7)
    ax.set_xlabel("τ = t_η f")
    ax.set_ylabel("δφ_DEM − δφ_μ(I) [rad] (95 %)")
    ax.set_title("excess lag over the finite-amplitude μ(I) layer (law glass-2mm-cal, each run's "
                 "own state and forcing; top layer)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    phi_note(fig)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    save_png(fig, path)
    return path


def _markdown(path: Path, s: dict) -> None:
    lines = ["# δφ against the slab length (top layer, 95 % intervals)\n",
             "| f [Hz] | τ | L [mm] | seed | record [s] | caps | δφ | continuum | excess | CPU-min |",
             "|---:|---:|---:|---:|---:|---|---|---:|---|---:|"]
    for r in sorted(s["rows"], key=lambda r: (r["f"], r["L_mm"], r["seed"], r["record_s"])):
        h = 0.5 * (r["ci_high"] - r["ci_low"])
        lines.append(f"| {r['f']:g} | {r['tau']:.3f} | {r['L_mm']:g} | {r['seed']} | "
                     f"{r['record_s']:.1f} | {'yes' if r['end_caps'] else 'no'} | "
                     f"{r['phase_lag_rad']:.3f} ± {h:.3f} | {r['phase_lag_continuum_rad']:.3f} | "
                     f"{r['excess_rad']:+.3f} ± {h:.3f} | {r['cpu_min']:.1f} |")
    lines += ["", f"Model: {MODEL}.", "",
              "| f [Hz] | τ | δφ∞ [95 %] | excess∞ [95 %] | χ²/dof (p) | b [rad mm] | converged |",
              "|---:|---:|---|---|---|---:|---|"]
    for e in s["extrapolated"]:
        fp = e["fit_phase_lag"]
        chi = "-" if fp["chi2_red"] is None else f"{fp['chi2_red']:.2f} ({fp['p_value']:.2f})"
        lines.append(f"| {e['f']:g} | {e['tau']:.3f} | {e['phase_lag_rad']:.3f} "
                     f"[{e['ci_low']:.3f}, {e['ci_high']:.3f}] | {e['excess_rad']:+.3f} "
                     f"[{e['excess_ci_low']:+.3f}, {e['excess_ci_high']:+.3f}] | {chi} | "
                     f"{fp['b']:+.3f} ± {fp['se_b']:.3f} | {'yes' if e['converged'] else 'no'} |")
    if s["layer_same_grains"]:
        lines += ["", f"The layer of the same grains ({s['layer_same_grains'][0]['material']}), "
                      "DEM − continuum per component beside the drum's limit:", "",
                  "| source | τ | excess [95 %] |", "|---|---:|---|"]
        pts = [("drum, L → ∞", e["tau"], e["excess_rad"], e["excess_ci_low"], e["excess_ci_high"])
               for e in s["extrapolated"]]
        pts += [(f"layer {x['run']}", x["tau"], x["excess_rad"], x["excess_ci_low"],
                 x["excess_ci_high"]) for x in s["layer_same_grains"]]
        for name, tau, e, lo, hi in sorted(pts, key=lambda p: p[1]):
            lines.append(f"| {name} | {tau:.3f} | {e:+.3f} [{lo:+.3f}, {hi:+.3f}] |")
    bed = [r for r in s["rows"] if "phase_lag_bed_rad" in r]
    if bed:
        lines += ["", "Under the layer (runs analysed with the bed): the bed's lag behind the drum "
                      "(grains ≥ 10 d below the surface, ≥ 1 d from the wall), the wall layer's, and "
                      "the excess of the top layer measured against its own bed's motion:", "",
                  "| f [Hz] | L [mm] | seed | record [s] | bed lag | bed ratio | wall lag "
                  "| excess vs drum | excess vs bed |", "|---:|---:|---:|---:|---|---:|---:|---|---|"]
        for r in sorted(bed, key=lambda r: (r["f"], r["L_mm"], r["seed"])):
            hb = 0.5 * (r["bed_ci_high"] - r["bed_ci_low"])
            he = 0.5 * (r["excess_vs_bed_ci_high"] - r["excess_vs_bed_ci_low"])
            h = 0.5 * (r["ci_high"] - r["ci_low"])
            wl = r.get("phase_lag_wall_rad")
            lines.append(f"| {r['f']:g} | {r['L_mm']:g} | {r['seed']} | {r['record_s']:.1f} | "
                         f"{r['phase_lag_bed_rad']:+.4f} ± {hb:.4f} | "
                         f"{r['amplitude_ratio_bed']:.4f} | "
                         f"{'-' if wl is None else f'{wl:+.4f}'} | "
                         f"{r['excess_rad']:+.3f} ± {h:.3f} | {r['excess_vs_bed_rad']:+.3f} ± {he:.3f} |")
    lines += ensemble_lines(s)
    c = s["seed_coverage"]
    lines += ["", f"Realizations: {c['pairs']} pairs, {c['outside_95']} outside their combined "
                  f"95 % interval, rms z {c['rms_z'] if c['rms_z'] is None else round(c['rms_z'], 2)}.",
              "", "| L [mm] | record [s] | f [Hz] | runs (seeds) | δφ | difference | z | θ [°] "
                  "| h [mm] | u_top [m/s] | CPU-min |", "|---:|---:|---:|---|---|---:|---:|---|---|---|---|"]
    for p in s["seed_pairs"]:
        lines.append(f"| {p['L_mm']:g} | {p['record_s']:.1f} | {p['f']:g} | "
                     f"{_label(p, 0)} ({p['seeds'][0]}), {_label(p, 1)} ({p['seeds'][1]}) | "
                     f"{p['phase_lag_rad'][0]:.3f} ± {p['half_width_rad'][0]:.3f}, "
                     f"{p['phase_lag_rad'][1]:.3f} ± {p['half_width_rad'][1]:.3f} | "
                     f"{p['difference_rad']:+.3f} | {p['z']:+.2f} | "
                     f"{p['theta_deg'][0]:.2f}, {p['theta_deg'][1]:.2f} | "
                     f"{1e3 * p['h'][0]:.2f}, {1e3 * p['h'][1]:.2f} | "
                     f"{p['u_top'][0]:.4f}, {p['u_top'][1]:.4f} | "
                     f"{p['cpu_min'][0]:.1f}, {p['cpu_min'][1]:.1f} |")
    atomic_write_text(path, "\n".join(lines) + "\n")


def plot_seeds(path: Path, s: dict) -> Path:
    """z of every pair of realizations against tau, with the band a 95 % interval promises."""
    from continuum.tools.figures import pyplot
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.6), constrained_layout=True)
    groups = sorted({(p["L_mm"], p["record_s"]) for p in s["seed_pairs"]})
    fac = {x["f"]: x["factor"] for x in (s.get("ensemble") or {}).get("factors", [])}
    for (L, rec), mk in zip(groups, "osD^v<>"):
        q = [p for p in s["seed_pairs"] if (p["L_mm"], p["record_s"]) == (L, rec)]
        line, = ax.plot([p["tau"] for p in q], [p["z"] for p in q], mk, ms=5, ls="none",
                        label=f"L = {L:g} mm, {rec:g} s ({len(q) // max(len({p['f'] for p in q}), 1)} pair"
                              f"{'s' if len(q) > len({p['f'] for p in q}) else ''})")
        if fac:
            ax.plot([1.02 * p["tau"] for p in q], [p["z_excess"] / fac.get(p["f"], 1.0) for p in q],
                    mk, ms=5, ls="none", mfc="none", color=line.get_color())
    ax.axhspan(-Z95, Z95, color="0.9", zorder=0, label="|z| < 1.96 (95 % of pairs if the "
                                                         "intervals see all noise)")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_xlim(0.0, 1.1 * max(p["tau"] for p in s["seed_pairs"]))
    ax.set_xlabel("τ = t_η f (u_top measured: no φ)")
    ax.set_ylabel("z = (δφ₁ − δφ₂) / √(σ₁² + σ₂²)")
    c = s["seed_coverage"]
    title = (f"drum realizations of one design (top layer): {c['outside_95']} of {c['pairs']} "
             f"pairs beyond 95 %, rms z {c['rms_z']:.2f} (filled: δφ, run intervals)")
    if fac:
        lo = s["ensemble"]["leave_one_out"]
        title += (f"\nopen: excess z / the frequency's ensemble factor; each pair left out of "
                  f"its own factor: {lo['outside_95_after']} beyond, rms z {lo['rms_z_after']:.2f}")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    save_png(fig, path)
    return path


def _label(pair: dict, i: int) -> str:
    """summary folder / run: runs of two campaigns may share a name."""
    return f"{Path(pair['summaries'][i]).parent.name}/{pair['runs'][i]}"


def plot(path: Path, s: dict) -> Path:
    from continuum.tools.figures import pyplot
    from harness.campaign.drum_figures import phi_note
    plt = pyplot()
    fs = sorted({r["f"] for r in s["rows"]})
    ncol = 3
    nrow = math.ceil(len(fs) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.4 * nrow), squeeze=False)
    ext = {e["f"]: e for e in s["extrapolated"]}
    for ax, f in zip(axes.flat, fs):
        rs = [r for r in s["rows"] if r["f"] == f]
        for caps, mk, col in ((False, "o", "tab:blue"), (True, "s", "tab:red")):
            q = [r for r in rs if r["end_caps"] == caps]
            if not q:
                continue
            # realizations at one L side by side (a small offset in 1/L, by order)
            seen: dict = {}
            x = []
            for r in q:
                k = seen.setdefault(r["L_mm"], 0)
                seen[r["L_mm"]] = k + 1
                x.append(1.0 / r["L_mm"] * (1.0 + 0.03 * k))
            x = np.array(x)
            y = np.array([r["excess_rad"] for r in q])
            e = np.array([[r["excess_rad"] - r["excess_ci_low"], r["excess_ci_high"] - r["excess_rad"]]
                          for r in q]).T
            ax.errorbar(x, y, yerr=e, fmt=mk, color=col, ms=4, capsize=2,
                        label="end caps" if caps else "periodic slab")
        if f in ext:
            fe = ext[f]["fit_excess"]
            xx = np.linspace(0.0, 1.05 / min(r["L_mm"] for r in rs), 50)
            ax.plot(xx, fe["a"] + fe["b"] * xx, color="k", lw=0.8, label="a + b / L")
            ax.errorbar([0.0], [fe["a"]], yerr=[[fe["a"] - fe["ci_low"]], [fe["ci_high"] - fe["a"]]],
                        fmt="D", color="k", ms=4, capsize=2, label="L → ∞")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_xlim(-0.004, 1.2 / min(r["L_mm"] for r in rs))
        ax.set_title(f"f = {f:g} Hz, τ ≈ {np.mean([r['tau'] for r in rs]):.2f}", fontsize=9)
        ax.set_xlabel("1 / L [1/mm]")
        ax.set_ylabel("δφ − δφ_continuum [rad]")
        ax.tick_params(labelsize=8)
    for ax in list(axes.flat)[len(fs):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7, loc="best")
    fig.suptitle("drum, 2 mm calibrated grains, 0.18 Hz: excess lag over the finite-amplitude "
                 "μ(I) layer (law glass-2mm-cal, each run's own θ, h, u_top) against 1/L",
                 fontsize=9)
    phi_note(fig)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    save_png(fig, path)
    return path
