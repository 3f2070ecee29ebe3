"""Fitting the DEM material's law from steady layer runs: the work behind ``drumrheo
profiles`` and ``drumrheo rheology`` (the CLI parses and prints only).

:class:`CoarseOptions` (the coarse-graining choices, checked by name), :func:`layer_profiles`
(one run's profiles), :func:`fit_material` (steady runs -> the law, the Bagnold check, the
numerics variants, the stiffness series -> the material TOML and the summary).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from continuum.tools.errors import InputError


@dataclass(frozen=True)
class CoarseOptions:
    kernel: str = "gaussian"
    width: float = 0.5             # grain diameters
    blocks: int | None = None
    skip: float = 0.0              # s
    bulk_base: float = 3.0         # grain diameters
    bulk_surface: float = 2.0      # grain diameters

    def check(self) -> "CoarseOptions":
        if not (math.isfinite(self.width) and self.width > 0):
            raise InputError("--width", self.width, "width > 0 [grain diameters]")
        if self.blocks is not None and self.blocks < 3:
            raise InputError("--blocks", self.blocks, "an integer >= 3")
        for opt, v in (("--bulk-base", self.bulk_base), ("--bulk-surface", self.bulk_surface)):
            if not (math.isfinite(v) and v >= 0):
                raise InputError(opt, v, "a distance >= 0 [grain diameters]")
        return self


def layer_profiles(run: Path, opts: CoarseOptions, progress: bool = True):
    """Coarse-grained depth profiles of one finished layer run."""
    from harness.measure import coarse
    from harness.run import Run
    run = Path(run)
    if not (run / "results.h5").is_file() and not str(run).endswith(".h5"):
        raise InputError("RUN_DIR", str(run), "a finished run folder (with results.h5)")
    opts.check()
    d = float(max(Run(run).scene.get("grains", {}).get("diameters", [0.002])))
    kern = coarse.make_kernel(opts.kernel, opts.width * d)
    p = coarse.compute_layer_profiles(run, kern, n_blocks=opts.blocks, skip=opts.skip,
                                      progress=progress, bulk_base=opts.bulk_base,
                                      bulk_surface=opts.bulk_surface)
    if not coarse.bulk_mask(p).any():     # its surface is known only now
        raise InputError("--bulk-base/--bulk-surface",
                         f"{opts.bulk_base:g} d / {opts.bulk_surface:g} d",
                         f"a bulk inside {run} (its surface is "
                         f"{p.info['z_surface'] / p.d:.1f} d above the base)")
    return p


def fit_material(runs, out: Path, *, opts: CoarseOptions, variants=(), include_unsteady=False,
                 n_boot: int = 400, name: str | None = None, plot=None, profiles_plot=None,
                 summary=None, command: str = "", progress: bool = True, log=None) -> dict:
    """Steady runs -> the fitted law in the material TOML ``out`` (and the summary JSON).
    Returns {"out": the contract object, "law", "bagnold", "independence", "stiffness"};
    ``log(text)`` receives one line per run (the CLI prints them)."""
    from continuum.tools.io import write_json
    from harness.measure import coarse
    from harness.rheology import fit as rheology
    variants = list(variants)
    profs, sums, left = [], [], []
    for run in runs:
        p = layer_profiles(run, opts, progress)
        s = coarse.summary(p)
        sums.append(s)
        if s["steady"] or include_unsteady:
            profs.append(p)
        else:
            left.append({"run_dir": str(run), "why": s["steady_test"]["decision"]})
        if log is not None:
            log(f"{run}: theta {s['theta_deg']:.2f} deg, I_bulk {s['I_bulk']:.4f}, mu "
                f"{s['stress_ratio_bulk']:.4f}: {s['steady_test']['decision']}")
    if not profs:
        raise InputError("RUN_DIR", " ".join(map(str, runs)),
                         "at least one run that passes the steady test (or --include-unsteady)")
    law = rheology.fit_law(profs, n_boot=n_boot, progress=progress)
    half = None
    if all(p.n_blocks >= 4 for p in profs):     # what half the record would have given
        half = rheology.fit_law(profs, n_boot=min(n_boot, 200),
                                blocks=slice(0, profs[0].n_blocks // 2))
    bag = [rheology.bagnold_check(p, law) for p in profs]
    var, vs = [], {}
    if variants:
        by_theta = {round(s["theta_deg"], 3): s for s in sums}
        for v in variants:
            vs[str(v)] = coarse.summary(layer_profiles(v, opts, progress))
        for vname, s in vs.items():
            ref = by_theta.get(round(s["theta_deg"], 3))
            if ref is None:
                raise InputError("--variants", vname, "a run at the angle of a fitted run")
            var += rheology.independence(ref, {vname: s})
    for r in var:
        r["law_check"] = rheology.law_band_check(law, vs[r["variant"]])
    stiff = stiffness_series_of(sums, variants, vs)
    d, rho_p = profs[0].d, profs[0].rho_p
    extra = {"left_out_unsteady": left, "n_boot": law["n_boot"]}
    doc = rheology.material_document(law, d, rho_p, name or Path(out).stem,
                                     rheology.provenance(profs, command, extra))
    rheology.write_material(out, doc)
    res = {"mu_s": law["mu_s"], "mu_2": law["mu_2"], "I0": law["I0"],
           "mu_s_ci": law["mu_s_ci"], "mu_2_ci": law["mu_2_ci"], "I0_ci": law["I0_ci"],
           "n_runs": law["n_runs"], "n_points": law["n_points"],
           "phi": law["phi"], "phi_ci": law["phi_ci"], "phi_max": law["phi_max"],
           "b": law["b"], "I_range": law["I_range"], "material": str(out),
           "left_out_unsteady": [x["run_dir"] for x in left]}
    if plot:
        res["plot"] = str(rheology.plot_law(law, profs, plot,
                                            title=f"{Path(out).name}: {law['n_runs']} runs"))
    if profiles_plot:
        res["profiles_plot"] = str(coarse.plot_overview(profs, profiles_plot,
                                                        title=f"{law['n_runs']} steady runs"))
    if summary:
        write_json(summary, {
            "law": {k: v for k, v in law.items() if k not in ("points", "bootstrap")},
            "law_half_record": ({k: v for k, v in half.items()
                                 if k not in ("points", "bootstrap")} if half else None),
            "runs": [{k: v for k, v in s.items() if k not in ("frame", "bulk_rule")}
                     for s in sums],
            "bagnold": bag, "independence": var, "stiffness_series": stiff,
            "left_out_unsteady": left,
            "record_length": rheology.record_length(profs),
            "cost": [rheology.run_cost(r) for r in list(runs) + variants],
            "command": command})
        res["summary"] = str(summary)
        import json
        from continuum.tools.io import refresh_block
        refresh_block(Path(summary).parent / "README.md", BLOCK_START, BLOCK_END,
                      lambda: readme_block(json.loads(Path(summary).read_text(encoding="utf-8"))))
    return {"out": res, "law": law, "bagnold": bag, "independence": var, "stiffness": stiff}


def stiffness_series_of(sums: list, variants: list, vs: dict) -> list:
    """Each angle where variants differ from the fitted run in Young's modulus alone: the
    series I_bulk(E) (harness.rheology.fit.stiffness_series)."""
    from harness.rheology import fit as rheology
    from harness.run import Run

    def grains(run):
        return Run(run).scene.get("grains", {})

    def angle(s):
        return round(s["theta_deg"], 3)

    g_var = {str(v): grains(v) for v in variants}         # each run's file read once
    out = []
    for ref in sums:
        at = [v for v in variants if angle(vs[str(v)]) == angle(ref)]
        if not at:
            continue
        g0 = grains(ref["run_dir"])
        pts = [{"E": g0["youngs_modulus"], "I_bulk": ref["I_bulk"],
                "I_bulk_err": ref["I_bulk_err"], "run_dir": ref["run_dir"]}]
        for v in at:
            s, g = vs[str(v)], g_var[str(v)]
            same = all(g.get(k) == g0.get(k) for k in set(g) | set(g0)
                       if k not in ("youngs_modulus", "softening"))
            if same and g.get("youngs_modulus") != g0.get("youngs_modulus"):
                pts.append({"E": g["youngs_modulus"], "I_bulk": s["I_bulk"],
                            "I_bulk_err": s["I_bulk_err"], "run_dir": str(v)})
        if len(pts) > 1:
            out.append(dict(rheology.stiffness_series(pts), theta_deg=ref["theta_deg"],
                            runs=[q["run_dir"] for q in sorted(pts, key=lambda q: q["E"])]))
    return out


BLOCK_START = "<!-- generated by drumrheo rheology from summary.json: do not edit -->"
BLOCK_END = "<!-- end of generated block -->"


def readme_block(summary: dict) -> str:
    """A rheology campaign README's results from its summary.json: the fitted law with its
    bootstrap intervals, the admissible steady angles, every fitted run's bulk state and
    self-checks, and the cost."""
    import math
    law = summary["law"]
    ci = lambda k: f"[{law[k + '_ci'][0]:.3f}, {law[k + '_ci'][1]:.3f}]"      # noqa: E731
    lines = [BLOCK_START, "",
             f"{law['n_runs']} steady runs, {law['n_points']} bulk points, I = "
             f"{law['I_range'][0]:.2f}–{law['I_range'][1]:.2f}, {law['n_boot']} bootstrap "
             "replicates over time blocks:", "",
             "| | fit | 95 % CI |", "|---|---:|---|",
             f"| μs | {law['mu_s']:.3f} | {ci('mu_s')} |",
             f"| μ₂ | {law['mu_2']:.3f} | {ci('mu_2')} |",
             f"| I0 | {law['I0']:.3f} | {ci('I0')} |",
             f"| φ (bulk mean) | {law['phi']:.4f} | [{law['phi_ci'][0]:.4f}, {law['phi_ci'][1]:.4f}] |",
             f"| φ(I) = φ_max − b I | {law['phi_max']:.3f} − {law['b']:.3f} I | |", "",
             f"Admissible steady angles of the fitted law: atan μs = "
             f"{math.degrees(math.atan(law['mu_s'])):.1f}° < θ < atan μ₂ = "
             f"{math.degrees(math.atan(law['mu_2'])):.1f}°.", "",
             "| θ | h [mm] | I_bulk | φ_bulk | u_top [m/s] | ∫φ dz vs grain volume | "
             "weight balance | σ_yζ/σ_zz vs tanθ | blocks | steady | CPU-min |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    cost = {c["run_dir"]: c for c in summary.get("cost", []) if c.get("cpu_s") is not None}
    for r in sorted(summary["runs"], key=lambda r: r["theta_deg"]):
        c = cost.get(r["run_dir"], {})
        cpu = f"{c['cpu_s'] / 60:.1f}" if "cpu_s" in c else "–"
        lines.append(f"| {r['theta_deg']:.1f}° | {1e3 * r['h']:.2f} | "
                     f"{r['I_bulk']:.4f} ± {r['I_bulk_err']:.4f} | "
                     f"{r['phi_bulk']:.3f} | {r['u_top']:.3f} | {r['mass_balance_err']:.1e} | "
                     f"{100 * r['weight_balance_err']:.2f} % | "
                     f"{100 * r['stress_ratio_rel_dev']:+.2f} % | {r['n_blocks']} | "
                     f"{'yes' if r['steady'] else '**no** (left out)'} | {cpu} |")
    fitted = {r["run_dir"] for r in summary["runs"]}
    cpus = [c["cpu_s"] / 60 for k, c in cost.items() if k in fitted]
    if cpus:
        lines += ["", f"Engine CPU of these runs: {min(cpus):.1f}–{max(cpus):.1f} min per run, "
                      f"{sum(cpus):.1f} in all ({len(cpus)} runs)."]
    lines += ["", BLOCK_END]
    return "\n".join(lines)
