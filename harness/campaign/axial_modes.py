"""Why the slab's length matters: the flowing layer's axial velocity modes and its passage time.

``drumrheo axial-modes RUN_DIR... --out DIR [--length-summary drum-length/summary.json]``.
Per drum run (finished; every ``stride``-th dump; the top layer of
``drum_campaign.drum_regions``, the analysis's own rule):

* **axial modes** (periodic slabs): the top layer's axial-velocity fluctuation about its own
  mean, du_i = u_x,i - U, decomposed on the slab's modes k_n = 2 pi n / L,
  a_n = sum_i du_i exp(-i k_n x_i); the structure factor S(k_n) = <|a_n|^2 / N> / <du^2>
  (1 for grains moving independently; above 1 where neighbours along the axis move together).
  A periodic slab holds only wavelengths L/n: correlated motion longer than L is cut off, and
  the part of the grains' momentum exchange it carries with it.
* **the collective mode** (n = 0): the top-layer mean U less its forced response (linear least
  squares at the law's frequencies), S_0 = N <U_res^2> / <du^2>: what the k = 0 mode of the slab
  adds to the noise of delta_phi.
* **passage**: the time a grain spends in the flowing layer (its top within ``flow_depth_d`` d
  of the fitted surface line), from its entry to its exit, from the grain ids of consecutive
  sampled dumps (gaps of one sample closed; passages cut by the record's ends dropped): the
  second time scale beside the forcing period, the same at every L if the layer is.

With ``--length-summary`` the figure also carries the bed's and the wall layer's lag behind
the drum against L (rows of ``drumrheo drum-length``). Writes ``axial_modes.json`` and
``axial_modes.png``.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError
from continuum.tools.io import save_png, write_json

FLOW_DEPTH_D = 4.0


def passages(member: np.ndarray, dt: float) -> np.ndarray:
    """Durations [s] of the runs of True along axis 1 of ``member`` (grains x samples), gaps of
    one sample closed, runs touching the first or last sample dropped (censored)."""
    m = np.asarray(member, bool).copy()
    if m.shape[1] >= 3:
        gap = ~m[:, 1:-1] & m[:, :-2] & m[:, 2:]
        m[:, 1:-1] |= gap
    pad = np.zeros((m.shape[0], 1), bool)
    e = np.diff(np.hstack([pad, m, pad]).astype(np.int8), axis=1)
    out = []
    for g in range(m.shape[0]):
        starts = np.nonzero(e[g] == 1)[0]
        ends = np.nonzero(e[g] == -1)[0]
        for a, b in zip(starts, ends):
            if a > 0 and b < m.shape[1]:
                out.append((b - a) * dt)
    return np.asarray(out, float)


def structure_factor(x: np.ndarray, du: np.ndarray, L: float, n_max: int) -> np.ndarray:
    """|sum_i du_i exp(-i k_n x_i)|^2 / N for n = 1..n_max, k_n = 2 pi n / L."""
    k = 2.0 * math.pi * np.arange(1, n_max + 1) / L
    a = np.exp(-1j * np.outer(k, x)) @ du
    return np.abs(a) ** 2 / max(du.size, 1)


def run_modes(run_dir, stride: int = 10, top_depth: float = 1.0,
              flow_depth_d: float = FLOW_DEPTH_D, n_bins: int | None = None, n_boot: int = 200,
              progress: bool = True) -> dict:
    """The axial modes, collective mode and passage times of one finished drum run.
    ``n_bins`` of the top layer along x: default 4, and for a closed drum bins of 4 d (at
    least 4), so that the lag is resolved against the distance from a cap."""
    from harness.campaign.drum import drum_regions
    from harness.run import Run
    from harness.measure.top_layer import record_clock
    from harness.measure.phase import fit_linear
    from harness.dem.store import iter_dumps
    res = Run(run_dir).results
    scene = dict(res.scene or {})
    from harness.dem.store import scene_kind
    if scene_kind(res) == "layer":
        raise InputError("RUN_DIR", str(run_dir), "a drum run (scene kind 'drum')")
    L = float(scene["slab_length"])
    periodic = not scene.get("end_caps")
    law, t, _ = record_clock(res)
    idx = np.arange(0, t.size, max(int(stride), 1))
    ts = t[idx]
    dts = float(np.median(np.diff(ts)))
    S, du2, U, nt, U_all = [], [], [], [], []
    xdrum = np.asarray(res.drum_displacement, float)[idx]
    if n_bins is None:
        g = scene.get("grains") if isinstance(scene.get("grains"), dict) else {}
        d_spec = float(max(g.get("diameters", [0.002])))
        n_bins = 4 if periodic else max(4, int(round(L / (4.0 * d_spec))))
    edges = np.linspace(0.0, L, n_bins + 1)
    U_bins = np.full((len(idx), n_bins), np.nan)
    ids0 = None
    member = None
    d_mean = float("nan")
    it = iter_dumps(res, idx, ("id", "pos", "vel", "radius"))
    if progress:
        import sys
        from tqdm import tqdm
        it = tqdm(it, total=len(idx), desc=f"axial modes {Path(run_dir).name}", unit="dump",
                  file=sys.stderr)
    for j, dmp in enumerate(it):
        pos, vel, r, ids = dmp["pos"], dmp["vel"], dmp["radius"], dmp["id"]
        if j == 0:
            d_mean = 2.0 * float(np.mean(r))
            ids0 = np.sort(ids)
            member = np.zeros((ids0.size, len(idx)), bool)
            n_max = max(int(L / d_mean), 1)
        s, top, _, _ = drum_regions(pos, r, d_mean, top_depth)
        flowing = s.depth(pos) - r <= flow_depth_d * d_mean
        member[np.searchsorted(ids0, ids[flowing]), j] = True
        u = vel[top, 0]
        U.append(float(u.mean()) if u.size else np.nan)
        U_all.append(float(vel[:, 0].mean()))
        # the top layer by axial position in the drum's frame (the caps move with it)
        xr = np.mod(pos[top, 0], L) if periodic else pos[top, 0] - xdrum[j]
        xb = np.digitize(xr, edges) - 1
        for b in range(n_bins):
            m = xb == b
            if m.any():
                U_bins[j, b] = u[m].mean()
        nt.append(int(u.size))
        d = u - u.mean() if u.size else u
        du2.append(float(np.mean(d ** 2)) if u.size else np.nan)
        if periodic and u.size:
            S.append(structure_factor(pos[top, 0], d, L, n_max))
    U = np.asarray(U)
    ok = np.isfinite(U)
    _, _, s2 = fit_linear(ts[ok], U[ok], list(law.f))
    var_du = float(np.nanmean(du2))
    # grains that all move alike (no fluctuation) have no structure factor
    var_ok = math.isfinite(var_du) and var_du > 0.0
    pas = passages(member, dts)
    from harness.measure.top_layer import fit_response

    def lags(series):
        okk = np.isfinite(series)
        if okk.sum() < 16:
            return []
        return [{"f": x["f"], "phase_lag_rad": x["phase_lag_rad"], "ci_low": x["ci_low"],
                 "ci_high": x["ci_high"], "amplitude_ratio": x["amplitude_ratio"]}
                for x in fit_response(ts[okk], series[okk], law, n_boot=n_boot)]
    bins = [{"x_lo_mm": 1e3 * edges[b], "x_hi_mm": 1e3 * edges[b + 1], "rows": lags(U_bins[:, b])}
            for b in range(n_bins)]
    out = {"run": Path(run_dir).name, "run_dir": str(run_dir), "L_mm": 1e3 * L,
           "end_caps": not periodic, "d": d_mean, "stride": int(stride), "sample_s": dts,
           "n_samples": int(len(idx)), "top_depth_d": top_depth, "n_top_mean": float(np.mean(nt)),
           "du_rms_m_s": math.sqrt(var_du) if math.isfinite(var_du) else None,
           "collective_rms_m_s": math.sqrt(s2),
           "S0": float(np.mean(nt)) * s2 / var_du if var_ok else None,
           "flow_depth_d": flow_depth_d, "passages": int(pas.size),
           "passage_median_s": float(np.median(pas)) if pas.size else None,
           "passage_mean_s": float(np.mean(pas)) if pas.size else None,
           "passage_quartiles_s": [float(q) for q in np.quantile(pas, [0.25, 0.75])] if pas.size else None,
           "passage_hist": _hist(pas, dts),
           "all_grains": lags(np.asarray(U_all)), "top_by_x": bins}
    if periodic and S and var_ok:
        Sm = np.mean(np.asarray(S), axis=0) / var_du
        n = np.arange(1, Sm.size + 1)
        out.update(n=n.tolist(), wavelength_mm=(1e3 * L / n).tolist(), S_k=Sm.tolist())
    return out


def _hist(x: np.ndarray, dt: float, per_bin: int = 3, t_max: float = 2.0) -> dict:
    """Histogram of durations that are multiples of the sample dt: each bin holds exactly
    ``per_bin`` of the possible values (bins of another width alias into a comb)."""
    nb = max(int(t_max / (per_bin * dt)), 1)
    edges = (np.arange(nb + 1) * per_bin + 0.5) * dt
    h, _ = np.histogram(x, edges)
    return {"edges_s": edges.tolist(), "counts": h.tolist()}


def axial_modes(run_dirs, out_dir, length_summary=None, stride: int = 10,
                progress: bool = True) -> dict:
    out_dir = Path(out_dir)
    rows = sorted((run_modes(r, stride=stride, progress=progress) for r in run_dirs),
                  key=lambda r: (r["L_mm"], r["end_caps"], r["run"]))
    bed = []
    if length_summary is not None:
        try:
            s = json.loads(Path(length_summary).read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError("--length-summary", str(length_summary),
                             f"a readable drum-length summary.json ({exc})")
        bed = [{k: r.get(k) for k in ("run", "L_mm", "seed", "end_caps", "f", "tau",
                                      "phase_lag_bed_rad", "bed_ci_low", "bed_ci_high",
                                      "phase_lag_wall_rad", "excess_rad", "excess_vs_bed_rad")}
               for r in s.get("rows", []) if "phase_lag_bed_rad" in r]
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = {"runs": rows, "bed_rows": bed, "length_summary": None if length_summary is None
               else str(length_summary)}
    write_json(out_dir / "axial_modes.json", summary)
    summary["figure"] = str(plot(out_dir / "axial_modes.png", summary))
    if any(r["end_caps"] for r in summary["runs"]):
        summary["figure_caps"] = str(plot_cap_distance(out_dir / "cap_distance.png", summary))
    if (out_dir / "README.md").is_file():
        from continuum.tools.io import replace_block
        replace_block(out_dir / "README.md", readme_block(summary), BLOCK_START, BLOCK_END)
    return summary


BLOCK_START = "<!-- generated by drumrheo axial-modes from axial_modes.json: do not edit -->"
BLOCK_END = "<!-- end of the axial-modes block -->"


def readme_block(s: dict) -> str:
    """The README's numbers on the axial modes, from axial_modes.json alone."""
    lines = [BLOCK_START, "", "| run | L [mm] | caps | S(k) at λ = L | S(k) at λ = 8 mm | "
             "collective rms [mm/s] | S₀ | passage median [IQR] [s] |",
             "|---|---:|---|---:|---:|---:|---:|---|"]
    for r in s["runs"]:
        s_l = s_8 = "-"
        if "S_k" in r:
            s_l = f"{r['S_k'][0]:.2f}"
            i8 = int(np.argmin(np.abs(np.asarray(r["wavelength_mm"]) - 8.0)))
            if abs(r["wavelength_mm"][i8] - 8.0) < 0.5:
                s_8 = f"{r['S_k'][i8]:.2f}"
        q = r["passage_quartiles_s"]
        pm = "-" if r["passage_median_s"] is None else (
            f"{r['passage_median_s']:.2f} [{q[0]:.2f}, {q[1]:.2f}]")
        s0 = "-" if r["S0"] is None else f"{r['S0']:.2f}"
        lines.append(f"| {r['run']} | {r['L_mm']:g} | {'yes' if r['end_caps'] else 'no'} | {s_l} | "
                     f"{s_8} | {1e3 * r['collective_rms_m_s']:.2f} | {s0} | {pm} |")
    fs = [x["f"] for x in s["runs"][0]["all_grains"]] if s["runs"] and s["runs"][0]["all_grains"] else []
    if fs:
        lines += ["", "Mean u_x of all grains, lag behind the drum [rad] (95 % half-width):", "",
                  "| run | L [mm] | caps | " + " | ".join(f"{f:g} Hz" for f in fs) + " |",
                  "|---|---:|---|" + "---:|" * len(fs)]
        for r in s["runs"]:
            lines.append(f"| {r['run']} | {r['L_mm']:g} | {'yes' if r['end_caps'] else 'no'} | "
                         + " | ".join(f"{x['phase_lag_rad']:+.3f} ± {0.5 * (x['ci_high'] - x['ci_low']):.3f}"
                                      for x in r["all_grains"]) + " |")
        f_hi = max(fs)
        lines += ["", f"The top layer by axial position (drum frame), lag at {f_hi:g} Hz [rad]:", "",
                  "| run | L [mm] | caps | bins [mm]: lag ± half-width |", "|---|---:|---|---|"]
        for r in s["runs"]:
            cells = []
            for b in r["top_by_x"]:
                x = next((y for y in b["rows"] if y["f"] == f_hi), None)
                if x is not None:
                    cells.append(f"{b['x_lo_mm']:g}–{b['x_hi_mm']:g}: {x['phase_lag_rad']:.3f} ± "
                                 f"{0.5 * (x['ci_high'] - x['ci_low']):.3f}")
            lines.append(f"| {r['run']} | {r['L_mm']:g} | {'yes' if r['end_caps'] else 'no'} | "
                         + "; ".join(cells) + " |")
    lines += ["", BLOCK_END]
    return "\n".join(lines)


def plot(path: Path, s: dict) -> Path:
    from continuum.tools.figures import plain_log, pyplot
    plt = pyplot()
    fig, ax = plt.subplots(2, 2, figsize=(11, 8.2))
    per = [r for r in s["runs"] if "S_k" in r]
    cmap = plt.get_cmap("viridis")
    Ls = sorted({r["L_mm"] for r in per})
    col = {L: cmap(0.85 * i / max(len(Ls) - 1, 1)) for i, L in enumerate(Ls)}
    a = ax[0, 0]
    for r in per:
        a.plot(r["wavelength_mm"], r["S_k"], "o-", ms=3, lw=0.8, color=col[r["L_mm"]],
               label=f"L = {r['L_mm']:g} mm ({r['run'][:3]})")
    a.axhline(1.0, color="0.5", lw=0.7, ls="--")
    a.set_xscale("log")
    a.set_yscale("log")
    plain_log(a, "x", (2, 4, 8, 16, 32, 64))
    plain_log(a, "y", (0.7, 0.8, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0))
    a.set_xlabel("axial wavelength L / n [mm]")
    a.set_ylabel("S(k) = <|Σ δu_x e^{-ikx}|²> / (N <δu_x²>)")
    a.set_title("(a) top layer's axial velocity: modes of each slab", fontsize=9)
    a.legend(fontsize=7, loc="upper left")
    a = ax[0, 1]
    for r in s["runs"]:
        a.plot(r["L_mm"], r["collective_rms_m_s"] * 1e3, "s" if r["end_caps"] else "o",
               color="tab:red" if r["end_caps"] else col.get(r["L_mm"], "k"), ms=6)
    xs = np.array(sorted({r["L_mm"] for r in s["runs"]}))
    if per:
        r0 = min(per, key=lambda r: r["L_mm"])
        a.plot(xs, r0["collective_rms_m_s"] * 1e3 * np.sqrt(r0["L_mm"] / xs), "k:", lw=0.8,
               label="∝ L^(-1/2) (independent axial patches)")
        a.legend(fontsize=7, loc="upper right")
    a.set_xscale("log")
    a.set_yscale("log")
    plain_log(a, "x", (8, 16, 32, 64))
    plain_log(a, "y", (1.0, 1.5, 2.0, 3.0, 4.0, 5.0))
    a.set_xlabel("L [mm] (squares: closed drum, its whole length)")
    a.set_ylabel("top-layer mean u_x less its forced part, rms [mm/s]")
    a.set_title("(b) the collective (k = 0) noise of the top layer", fontsize=9)
    a = ax[1, 0]
    fs = sorted({b["f"] for b in s["bed_rows"]})
    fcm = plt.get_cmap("plasma")
    for i, f in enumerate(fs):
        c = fcm(0.85 * i / max(len(fs) - 1, 1))
        for caps, mk in ((False, "o"), (True, "s")):
            q = sorted([b for b in s["bed_rows"] if b["f"] == f and bool(b["end_caps"]) == caps],
                       key=lambda b: b["L_mm"])
            if not q:
                continue
            a.errorbar([b["L_mm"] * (1 + 0.02 * i) for b in q], [b["phase_lag_bed_rad"] for b in q],
                       yerr=[[b["phase_lag_bed_rad"] - b["bed_ci_low"] for b in q],
                             [b["bed_ci_high"] - b["phase_lag_bed_rad"] for b in q]],
                       fmt=mk, ms=4, capsize=2, color=c, label=None if caps else f"bed, {f:g} Hz")
            a.plot([b["L_mm"] * (1 + 0.02 * i) for b in q], [b["phase_lag_wall_rad"] for b in q],
                   "x", ms=5, color=c)
    a.axhline(0.0, color="0.5", lw=0.6)
    a.set_xscale("log")
    plain_log(a, "x", (8, 16, 32, 64))
    a.set_xlabel("L [mm]")
    a.set_ylabel("lag behind the drum [rad] (95 %)")
    a.set_title("(c) the bed (o; squares: closed drum, central half; ≥ 10 d deep)\nand the "
                "wall layer (x) against the drum", fontsize=9)
    if fs:
        a.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3)
    a = ax[1, 1]
    for r in s["runs"]:
        h = r["passage_hist"]
        e = np.asarray(h["edges_s"])
        c = np.asarray(h["counts"], float)
        if c.sum() and r["passage_median_s"] is not None:
            a.step(e[:-1], c / c.sum() / np.diff(e), where="post",
                   color="tab:red" if r["end_caps"] else col.get(r["L_mm"], "k"),
                   label=f"L = {r['L_mm']:g} mm{' caps' if r['end_caps'] else ''}: median "
                         f"{r['passage_median_s']:.2f} s")
    for f in fs:
        a.axvline(1.0 / f, color="0.7", lw=0.6)
    a.set_xlabel(f"time in the flowing layer (top within {FLOW_DEPTH_D:g} d) [s]; grey: forcing periods")
    a.set_ylabel("probability density [1/s]")
    a.set_title("(d) passage through the flowing layer", fontsize=9)
    if a.get_legend_handles_labels()[0]:
        a.legend(fontsize=7, loc="upper right")
    fig.suptitle("calibrated drum (2 mm, μ_p 0.181, 0.18 Hz): what the periodic slab's length "
                 "cuts (top layer = within 1 d of the surface line, central chord)", fontsize=10)
    fig.tight_layout()
    save_png(fig, path)
    return path


def cap_profile(r: dict) -> list[dict]:
    """A closed drum's top-layer lag against the distance from the nearer cap [d], per bin."""
    d_mm = 1e3 * r["d"]
    out = []
    for b in r["top_by_x"]:
        xc = 0.5 * (b["x_lo_mm"] + b["x_hi_mm"])
        dist = min(xc, r["L_mm"] - xc) / d_mm
        for x in b["rows"]:
            out.append({"distance_d": dist, "f": x["f"], "phase_lag_rad": x["phase_lag_rad"],
                        "ci_low": x["ci_low"], "ci_high": x["ci_high"]})
    return out


def plot_cap_distance(path: Path, s: dict) -> Path:
    """The top layer's lag against the distance from the nearer cap (closed drums), beside
    the longest periodic slab's top layer (its bins' mean: a slab has no cap)."""
    from continuum.tools.figures import pyplot
    from continuum.tools.interval import Interval, yerr
    plt = pyplot()
    caps = [r for r in s["runs"] if r["end_caps"]]
    per = [r for r in s["runs"] if not r["end_caps"]]
    ref = max(per, key=lambda r: r["L_mm"]) if per else None
    fs = sorted({x["f"] for r in caps for b in r["top_by_x"] for x in b["rows"]})
    cmap = plt.get_cmap("plasma")
    col = {f: cmap(0.85 * i / max(len(fs) - 1, 1)) for i, f in enumerate(fs)}
    fig, ax = plt.subplots(figsize=(8.5, 5.2))
    marks = ["s", "o", "^", "D"]
    for j, r in enumerate(sorted(caps, key=lambda r: r["L_mm"])):
        prof = cap_profile(r)
        for f in fs:
            q = sorted((x for x in prof if x["f"] == f), key=lambda x: x["distance_d"])
            iv = [Interval.of(x) for x in q]
            ax.errorbar([x["distance_d"] + 0.15 * j for x in q], [i.value for i in iv], yerr=yerr(iv),
                        fmt=marks[j % 4], ms=4, capsize=2, lw=0.8, color=col[f], mfc="none" if j else None,
                        label=(f"{f:g} Hz" if j == len(caps) - 1 else None))
        ax.plot([], [], marks[j % 4], color="0.3", mfc="none" if j else None,
                label=f"closed drum L = {r['L_mm']:g} mm")
    if ref is not None:
        xmax = max(x["distance_d"] for r in caps for x in cap_profile(r)) + 1.0
        for f in fs:
            v = [x["phase_lag_rad"] for b in ref["top_by_x"] for x in b["rows"] if x["f"] == f]
            if v:
                ax.hlines(float(np.mean(v)), 0.0, xmax, colors=[col[f]], linestyles=":", lw=1.0)
        ax.plot([], [], ":", color="0.3", label=f"periodic slab L = {ref['L_mm']:g} mm (no cap)")
    ax.set_xlabel("distance of the top layer's bin from the nearer end cap [d]")
    ax.set_ylabel("δφ of the top layer behind the drum [rad] (95 %)")
    ax.set_title("how far an end cap reaches: the top layer's lag along closed drums", fontsize=9)
    ax.legend(fontsize=7, ncol=2, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    return save_png(fig, path)
