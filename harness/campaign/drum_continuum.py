"""The drum's own continuum beside the DEM and the 1D layer, per forced frequency.

``drumrheo drum-continuum RUN_DIR --material FILE --summary SUMMARY.json --out DIR``: the run's
base state (``harness.report.drum_base``: one file, cached in OUT), the ``local`` closure
(mu(I) of the material file at the base state's P and |gamma_dot|, ``continuum.drum_axial``),
the linear axial response on the cross-section at each of the run's forced frequencies, and
the top layer's lag set beside the DEM's (the drum-campaign summary's top-layer rows of that
run, with their intervals) and the 1D layer continuum of the same summary. Variants stated with
every result: without the in-plane advection, and with the bed's viscosity cap 10x lower (the
answer must not depend on it).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError
from continuum.tools.io import save_png, write_json

ETA_MAX = 1e4          # Pa s: the bed's cap (rigid to that)


def drum_continuum(run_dir, material, summary, out_dir, *, stride: int = 20,
                   skip: float = 0.2, n_blocks: int = 4, n_law: int = 30,
                   progress: bool = False, maps: bool = False) -> dict:
    from continuum.drum_axial import BaseState, drum_response, half_disc_mesh, local_viscosity
    from continuum.material import load_material
    from harness.report.drum_base import write_base_state
    from harness.run import Run
    run = Run(run_dir)
    mat = load_material(material)
    try:
        s = json.loads(Path(summary).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError("--summary", str(summary), f"a readable drum-campaign summary.json ({exc})")
    dem = {r["f"]: r for r in s.get("rows", []) if r.get("source") == "top_layer"
           and r.get("run") == run.name}
    if not dem:
        raise InputError("--summary", str(summary), f"top-layer rows of the run {run.name}")
    t_eta = _t_eta(s, run.name, dem)
    out_dir = Path(out_dir)
    base_path = out_dir / f"drum_base_{run.name}.npz"
    res_file = run.path / "results.h5"
    if not base_path.is_file() or base_path.stat().st_mtime < res_file.stat().st_mtime:
        write_base_state(run.path, base_path, skip=skip, stride=stride, t_eta=t_eta)
    # the run's own copy, for drumrheo continuum drum --run RUN_DIR
    post = run.path / "post" / "drum_base.npz"
    post.parent.mkdir(parents=True, exist_ok=True)
    import shutil
    shutil.copyfile(base_path, post)
    base = BaseState.load(base_path)
    freqs = sorted(float(c[1]) for c in run.forcing if float(c[0]) > 0)
    law = dict(mu_s=mat.mu_s, mu_2=mat.mu_2, I0=mat.I0)
    eta = local_viscosity(base, **law, eta_max=ETA_MAX)
    mesh = half_disc_mesh(base.R, 40, 240, surface_grading=2.0)   # one mesh for the variants
    main = drum_response(base, freqs, eta, mesh=mesh)
    no_adv = drum_response(base, freqs, eta, advection=False, mesh=mesh)
    cap = drum_response(base, freqs, local_viscosity(base, **law, eta_max=0.1 * ETA_MAX),
                        mesh=mesh)
    rows = []
    # the DEM's row of each component by its index in the forcing table (summaries written
    # before rows carried "k": the row at the same frequency)
    k_of = {float(c[1]): i for i, c in enumerate(run.forcing) if float(c[0]) > 0}
    by_k = {r["k"]: r for r in dem.values() if "k" in r}
    for a, b, c in zip(main, no_adv, cap):
        x = by_k.get(k_of.get(a["f"])) or min(dem.items(), key=lambda kv: abs(kv[0] - a["f"]))[1]
        rows.append({"f": a["f"], "tau": x["tau"], "phase_lag_dem_rad": x["phase_lag_rad"],
                     "ci_low": x["ci_low"], "ci_high": x["ci_high"],
                     "phase_lag_layer_rad": x["phase_lag_continuum_rad"],
                     "phase_lag_layer_linear_rad": x.get("phase_lag_linear_rad"),
                     "phase_lag_drum_local_rad": a["phase_lag_rad"],
                     "amplitude_ratio_drum_local": a["amplitude_ratio"],
                     "phase_lag_drum_local_no_advection_rad": b["phase_lag_rad"],
                     "phase_lag_drum_local_cap_low_rad": c["phase_lag_rad"],
                     "excess_over_drum_rad": x["phase_lag_rad"] - a["phase_lag_rad"],
                     "excess_over_layer_rad": x["phase_lag_rad"] - x["phase_lag_continuum_rad"]})
    zeta_c, eta_c = _centre_profile(base, eta)
    doc = {"run": run.name, "run_dir": str(run.path), "material": str(material),
           "summary": str(summary), "closure": "local", "eta_max_pa_s": ETA_MAX,
           "slab_length_m": float(run.scene.get("slab_length", 0.0)) or None,
           "base_state": str(base_path), "theta_deg": math.degrees(base.theta),
           "surface_offset_m": base.offset, "t_eta_s": t_eta, "rows": rows,
           "eta_centre_profile": {"zeta_m": zeta_c, "eta_pa_s": eta_c},
           "caveats": ["P is the layer's lithostatic phi rho_p g cos(theta) zeta, not the DEM's "
                       "stress", "|gamma_dot| from the coarse-grained mean velocity (kernel d/2)",
                       "the half-disc is cut at the measured surface line (offset from the axis "
                       "moves the wall by as much at the chord's ends)",
                       f"the bed's viscosity capped at {ETA_MAX:g} Pa s (the variant at a tenth "
                       "is in the rows)", "one run, one seed"]}
    if base.has_stress:
        from harness.campaign.drum_closures import closures_of_run
        doc["closures"] = closures_of_run(run, base, mat, freqs, out_dir, skip=skip,
                                          stride=stride, n_blocks=n_blocks, n_law=n_law,
                                          t_eta=t_eta, progress=progress)
    if maps:
        doc["phase_maps"] = _phase_maps(run, base, mat, freqs, out_dir, skip, doc.get("closures"),
                                        progress)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / f"drum_continuum_{run.name}.json", doc)
    doc["figure"] = str(plot(out_dir / f"drum_continuum_{run.name}.png", doc))
    from harness.campaign import drum_closures as dcl
    summ = json.loads(dcl.write_summary(out_dir).read_text(encoding="utf-8"))
    readme = out_dir / "README.md"
    from continuum.tools.io import refresh_block
    refresh_block(readme, BLOCK_START, BLOCK_END, lambda: readme_block(collect(out_dir)))
    refresh_block(readme, dcl.BLOCK_START, dcl.BLOCK_END, lambda: dcl.readme_block(summ))
    return doc


def _phase_maps(run, base, mat, freqs, out_dir, skip, closures, progress) -> dict:
    """The DEM's phase maps (cached in OUT) beside the closures' maps on the same bins."""
    from continuum.drum_axial import half_disc_mesh
    from continuum.drum_closures import Fluidity, closure_response
    from harness.report import drum_phase_maps as pm
    path = Path(out_dir) / f"phase_maps_{run.name}.npz"
    if path.is_file():
        with np.load(path) as f:
            m = {k: f[k] for k in ("s", "zeta", "f", "lag", "ci_low", "ci_high",
                                   "amplitude_ratio", "grains_per_dump")}
            m.update({k: float(f[k]) for k in ("cell", "d", "R", "theta")})
            m["n_dumps"] = int(f["n_dumps"])
    else:
        m = pm.phase_maps(run.results, skip=skip, progress=progress)
    mesh = half_disc_mesh(base.R, 40, 240, surface_grading=2.0)
    laws = {"local": dict(material=mat, pressure="measured" if base.has_stress else "lithostatic")}
    if base.has_stress:
        laws["dem"] = {}
        if closures:
            laws["nonlocal"] = dict(fluidity=Fluidity(
                A=closures["A_fit"], mu_s=mat.mu_s, mu_2=mat.mu_2, I0=mat.I0,
                mu_max=closures.get("nonlocal_mu_max")))
    models, compare = {}, {}
    for law, kw in laws.items():
        r = closure_response(base, law, list(m["f"]), mesh=mesh, maps=True, **kw)
        models[law] = pm.model_on_bins(m, mesh.points, mesh.triangles,
                                       np.array([x["w"] for x in r["rows"]]))
        compare[law] = pm.compare_maps(m, models[law])
    pm.write_phase_maps(path, m, models)
    best = "dem" if "dem" in models else "local"
    png = pm.plot_maps(Path(out_dir) / f"phase_maps_{run.name}.png", m, models[best],
                       f"{best} closure")
    return {"file": str(path), "figure": str(png), "cell_m": m["cell"], "n_dumps": m["n_dumps"],
            "compare": compare}


def _t_eta(summary: dict, run: str, dem: dict) -> float | None:
    """The run's t_eta from its drum-campaign summary (tau / f of its rows: one value)."""
    v = [r["tau"] / r["f"] for r in dem.values() if r.get("tau") and r.get("f")]
    return float(np.median(v)) if v else None


def collect(out_dir) -> list[dict]:
    """Every drum_continuum_*.json of a folder, by slab length then run name."""
    docs = [json.loads(p.read_text(encoding="utf-8"))
            for p in sorted(Path(out_dir).glob("drum_continuum_*.json"))]
    return sorted(docs, key=lambda d: (d.get("slab_length_m") or 0.0, d["run"]))


def _centre_profile(base, eta):
    """eta against depth below the surface line at the chord's middle (|s| < 2 d)."""
    Y, Z = np.meshgrid(base.y, base.z, indexing="ij")
    s_ = Y * base.e_downhill[0] + Z * base.e_downhill[1]
    m = (np.abs(s_) < 2 * base.d) & (base.zeta > 0) & (base.phi > 0.05)
    zs = np.arange(0.0, 0.6 * base.R, 0.5 * base.d)
    out = []
    for a, b in zip(zs[:-1], zs[1:]):
        k = m & (base.zeta >= a) & (base.zeta < b)
        out.append(float(np.median(eta[k])) if k.any() else None)
    return [float(0.5 * (a + b)) for a, b in zip(zs[:-1], zs[1:])], out


def plot(path: Path, doc: dict) -> Path:
    from continuum.tools.figures import legend_below, plain_log, pyplot
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(12, 6.0))
    rows = doc["rows"]
    f = np.array([r["f"] for r in rows])
    a = ax[0]
    a.errorbar(f, [r["phase_lag_dem_rad"] for r in rows],
               yerr=[[r["phase_lag_dem_rad"] - r["ci_low"] for r in rows],
                     [r["ci_high"] - r["phase_lag_dem_rad"] for r in rows]],
               fmt="o", color="k", capsize=2, zorder=5, label="DEM, top layer (95 %)")
    a.plot(f, [r["phase_lag_layer_rad"] for r in rows], "s--", color="tab:blue",
           label="1D layer, finite amplitude (the drum campaign's)")
    if all(r["phase_lag_layer_linear_rad"] is not None for r in rows):
        a.plot(f, [r["phase_lag_layer_linear_rad"] for r in rows], "s:", color="tab:blue", mfc="none",
               label="1D layer, linear")
    a.plot(f, [r["phase_lag_drum_local_rad"] for r in rows], "D-", color="tab:red",
           label="drum cross-section, local μ(I), linear")
    # it lies within a few mrad of the red curve: drawn on top, open, with the gap in its label
    na = [r["phase_lag_drum_local_no_advection_rad"] for r in rows]
    gap = max(abs(x - r["phase_lag_drum_local_rad"]) for x, r in zip(na, rows))
    a.plot(f, na, "o:", color="tab:red", mfc="white", ms=3.5, lw=1.0, zorder=6,
           label=f"  the same without the in-plane advection (≤ {gap:.3f} rad from it)")
    if doc.get("closures"):
        from harness.campaign.drum_closures import split_rows
        crow, _ = split_rows(doc)
        style = {"local": ("tab:orange", "v", "drum, local μ(I) at the measured P"),
                 "dem": ("tab:green", "^", "drum, the DEM's own η = |τ|/|γ̇|"),
                 "nonlocal": ("tab:purple", "P", "drum, nonlocal fluidity (A from h_stop)"),
                 "nonlocal_hk": ("tab:gray", "x", "drum, nonlocal, Henann–Kamrin glass")}
        for k, (name, (col, mk, lab)) in enumerate(style.items()):
            rr = [r for r in crow if r["law"] == name]
            v = np.array([r["phase_lag_rad"] for r in rr])
            fk = f * (1 + 0.02 * (k - 1.5))            # side by side
            a.errorbar(fk, v, yerr=[v - [r["ci_low"] for r in rr], [r["ci_high"] for r in rr] - v],
                       fmt=mk + "-", color=col, ms=4, lw=0.8, capsize=2, label=lab)
        top = 1.8 * max(r["ci_high"] for r in rows)
        a.set_ylim(-0.05, top)
        a.set_xlabel("f [Hz]   (closures' 95 %: base-state blocks and law samples)")
    a.set_xscale("log")
    plain_log(a, "x", (0.5, 1, 2, 4))
    if not doc.get("closures"):
        a.set_xlabel("f [Hz]")
    a.set_ylabel("δφ of the top layer behind the drum [rad]")
    a.set_title(f"{doc['run']}: θ {doc['theta_deg']:.1f}°, law {Path(doc['material']).name}",
                fontsize=9)
    legend_below(a, ncol=2, fontsize=7)      # the curves fill the upper left
    b = ax[1]
    pr = doc["eta_centre_profile"]
    z = [1e3 * x for x, y in zip(pr["zeta_m"], pr["eta_pa_s"]) if y is not None]
    e = [y for y in pr["eta_pa_s"] if y is not None]
    b.semilogy(z, e, "-", color="tab:red")
    b.axhline(doc["eta_max_pa_s"], color="0.5", ls=":", lw=0.8)
    b.set_xlabel("depth below the surface line at the chord's middle [mm]")
    b.set_ylabel("η = μ(I) P / |γ̇| [Pa s] (dotted: the bed's cap)")
    b.set_title("the local closure's viscosity on the DEM's base state", fontsize=9)
    fig.suptitle("the drum's own continuum (axial response on the cross-section) beside the DEM "
                 "and the 1D layer; |γ̇| of the coarse-grained mean flow;\nρ_b = φ ρ_p with φ "
                 "measured per bin; the red curve and the right panel: P lithostatic", fontsize=9)
    fig.tight_layout()
    return save_png(fig, path)


BLOCK_START = "<!-- generated by drumrheo drum-continuum from its JSON: do not edit -->"
BLOCK_END = "<!-- end of the drum-continuum block -->"


def readme_block(docs) -> str:
    """The README's table, one block of rows per run (``docs``: :func:`collect`)."""
    docs = [docs] if isinstance(docs, dict) else list(docs)
    lines = [BLOCK_START]
    for doc in docs:
        lines += _run_lines(doc)
    lines += ["", BLOCK_END]
    return "\n".join(lines)


def _run_lines(doc: dict) -> list[str]:
    L = doc.get("slab_length_m")
    lines = ["", f"Run `{doc['run']}`" + (f" ({1e3 * L:g} mm slab" if L else " (") +
             f", θ {doc['theta_deg']:.2f}°), closure "
             f"`{doc['closure']}`, law `{Path(doc['material']).name}`, bed cap "
             f"{doc['eta_max_pa_s']:g} Pa s; δφ of the top layer [rad]:", "",
             "| f [Hz] | τ | DEM [95 %] | 1D layer, finite | 1D layer, linear | drum, local, linear "
             "| no advection | cap / 10 | DEM − drum |", "|---:|---:|---|---:|---:|---:|---:|---:|---:|"]
    for r in doc["rows"]:
        lin = "-" if r["phase_lag_layer_linear_rad"] is None else f"{r['phase_lag_layer_linear_rad']:.3f}"
        lines.append(f"| {r['f']:g} | {r['tau']:.3f} | {r['phase_lag_dem_rad']:.3f} "
                     f"[{r['ci_low']:.3f}, {r['ci_high']:.3f}] | {r['phase_lag_layer_rad']:.3f} | "
                     f"{lin} | {r['phase_lag_drum_local_rad']:.3f} | "
                     f"{r['phase_lag_drum_local_no_advection_rad']:.3f} | "
                     f"{r['phase_lag_drum_local_cap_low_rad']:.3f} | "
                     f"{r['excess_over_drum_rad']:+.3f} |")
    return lines
