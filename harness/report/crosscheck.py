"""The engine cross-check: the same specs run on LIGGGHTS and on LAMMPS, compared with CIs.

``crosscheck(runs_a, runs_b)`` takes the finished run folders of each engine (one or more
seeds of one spec each) and compares, per scene:

* inclined layer: the downhill velocity profile u(z) (bins of d/2 above the base), u_top,
  the bulk solid fraction phi, the dense-equivalent thickness H and the inertia number at
  mid-height I = gammadot d / sqrt(P/rho_p), P the weight of the grains above
  (:func:`layer_blocks`);
* drum: the wall layer's angular velocity over Omega, the bed's mean u_x at each forcing
  frequency (amplitude ratio and lag behind the drum);
* both: the surface grains' phase lag delta_phi per forcing frequency from the unchanged
  chain DEM -> virtual camera tracks -> ``harness.measure.phase`` (with tau = t_eta f).

Error bars. Profile, u_top, phi, I, the bed's u_x: the record of every run is cut into
``blocks`` consecutive time blocks (1 s each for the campaign, >> the layer's t_eta ~ 0.07 s
and the drum's forcing period), the block means of all seeds are the samples (so collective
motion and time correlation are inside them), the CI is Student's t over those samples.
delta_phi: the phase module's bootstrap interval of each run, combined with the scatter
between seeds when there are several. Two engines agree on a quantity when
|a - b| <= the half-width of the 95 % interval of the difference (both half-widths in
quadrature).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from continuum.params import G
from harness.run import component_index


# ----------------------------------------------------------------------------- statistics
def t_quantile(p: float, dof: int) -> float:
    from scipy.stats import t
    return float(t.ppf(p, dof))


def mean_ci(samples, level: float = 0.95) -> dict:
    x = np.asarray([s for s in samples if np.isfinite(s)], float)
    n = len(x)
    if n == 0:
        return {"mean": float("nan"), "half_width": float("nan"), "n": 0}
    if n == 1:
        return {"mean": float(x[0]), "half_width": float("nan"), "n": 1}
    hw = t_quantile(0.5 + level / 2, n - 1) * float(x.std(ddof=1)) / math.sqrt(n)
    return {"mean": float(x.mean()), "half_width": hw, "n": n}


def agree(a: dict, b: dict) -> dict:
    diff = a["mean"] - b["mean"]
    hw = math.hypot(a["half_width"], b["half_width"])
    return {"a": a, "b": b, "difference": diff, "half_width": hw,
            "agree": bool(abs(diff) <= hw) if np.isfinite(hw) else None,
            "relative_difference": diff / b["mean"] if b["mean"] else float("nan")}


# ----------------------------------------------------------------------------- per run
def _blocks(n: int, k: int) -> list[np.ndarray]:
    return [b for b in np.array_split(np.arange(n), k) if len(b)]


def layer_blocks(results, blocks: int = 4) -> dict:
    """Per time block, in bins of d/2 of the height z above the base (its top at z = 0):
    the downhill velocity u(z) and the solid fraction phi(z); and from them

    * H = the dense-equivalent thickness, (solid volume per area) / phi_bulk, phi_bulk the
      mean phi over 0.25 H .. 0.75 H (two passes from the highest centre);
    * P(z) = rho_p g cos(theta) * integral_z^top phi dz' (the weight above: no assumption
      on phi), I = gammadot d / sqrt(P/rho_p) at z = H/2, gammadot the slope of a straight
      line through u over 0.3 H .. 0.7 H;
    * u_top = u over H - d .. H.
    The bins are the same for every run of a spec (up to 1.6 h of the spec: dilation)."""
    sc = results.scene
    theta, h = float(sc["theta"]), float(sc["h"])
    area = float(sc["lx"]) * float(sc["ly"])
    frames = [results.dump(k) for k in range(len(results))]
    d = 2 * float(np.mean(frames[0]["radius"][frames[0]["type"] != 3]))
    dz = 0.5 * d
    nb = int(math.ceil(1.6 * h / dz))
    zc = (np.arange(nb) + 0.5) * dz
    out = {"z": zc, "d": d, "u": [], "phi_z": [], "u_top": [], "phi": [], "I": [],
           "gammadot": [], "H": []}
    for idx in _blocks(len(frames), blocks):
        fr = [frames[k] for k in idx]
        mob = [f["type"] != 3 for f in fr]
        z = np.concatenate([f["pos"][m, 2] for f, m in zip(fr, mob)])
        uy = np.concatenate([f["vel"][m, 1] for f, m in zip(fr, mob)])
        vol = np.concatenate([4.0 / 3.0 * math.pi * f["radius"][m] ** 3
                              for f, m in zip(fr, mob)])
        k = np.clip((z / dz).astype(int), 0, nb - 1)
        ok = z >= 0
        cnt = np.bincount(k[ok], minlength=nb)
        su = np.bincount(k[ok], weights=uy[ok], minlength=nb)
        sv = np.bincount(k[ok], weights=vol[ok], minlength=nb)
        phi_z = sv / (area * dz * len(fr))
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(cnt >= len(fr), su / cnt, np.nan)   # >= one grain a frame
        solid = float(phi_z.sum() * dz)
        H = float(z.max())
        for _ in range(2):
            mid = (zc > 0.25 * H) & (zc < 0.75 * H)
            phib = float(phi_z[mid].mean())
            H = solid / phib
        above = np.cumsum(phi_z[::-1])[::-1] * dz            # integral from the bin up
        zm = 0.5 * H
        jm = min(int(zm / dz), nb - 1)
        # integral from zm up: the bins above jm, and the part of bin jm above zm
        pint = float(above[jm] - phi_z[jm] * (zm - jm * dz))
        win = (zc > 0.3 * H) & (zc < 0.7 * H) & np.isfinite(u)
        gd = float(np.polyfit(zc[win], u[win], 1)[0]) if win.sum() >= 3 else float("nan")
        top = (zc > H - d) & (zc < H) & np.isfinite(u)
        out["u"].append(u)
        out["phi_z"].append(phi_z)
        out["phi"].append(phib)
        out["H"].append(H)
        out["gammadot"].append(gd)
        out["I"].append(gd * d / math.sqrt(G * math.cos(theta) * pint))
        out["u_top"].append(float(np.average(u[top], weights=cnt[top])) if top.any()
                            else float("nan"))
    out["u"] = np.array(out["u"])
    out["phi_z"] = np.array(out["phi_z"])
    out["depth"] = zc          # kept for the figure (the height above the base)
    return out


def _fit_lags(t, u, forcing):
    """u(t) ~ sum_k -U_k sin(w_k t + phi_P,k) + c0 + c1 t: lags phi_D - phi_P (wrapped
    to [-pi/2, 3 pi/2)), amplitude ratios U_k / (w_k A_k), and the residual."""
    cols = []
    for _, f, _ in forcing:
        w = 2 * math.pi * f
        cols += [np.cos(w * t), np.sin(w * t)]
    M = np.c_[tuple(cols) + (np.ones_like(t), t)]
    c, *_ = np.linalg.lstsq(M, u, rcond=None)
    lags, ratios = [], []
    for j, (A, f, phd) in enumerate(forcing):
        php = math.atan2(-c[2 * j], -c[2 * j + 1])
        lags.append(float((phd - php + math.pi / 2) % (2 * math.pi) - math.pi / 2))
        ratios.append(math.hypot(c[2 * j], c[2 * j + 1]) / (2 * math.pi * f * A))
    return lags, ratios, u - M @ c


def surface_lag_dem(results, top: float | None = None, n_probe: int = 12) -> dict:
    """delta_phi of the top grains (z in H - top .. H, top = d) straight from the dumps: their
    mean u_x against the base's law, all forcing frequencies fitted jointly over the whole
    record. The 95 % interval comes from the noise at nearby unforced frequencies: the
    residual is fitted at ``n_probe`` probe frequencies f +- k/T (k >= 2, away from every
    forcing frequency) and the spread of those coefficients, s, gives sd(lag) = s / U.
    On synthetic AR(1) noise (correlation 5 frames, 60 seeds) the spread of the estimates
    was 0.171 rad, this sd 0.140 (a moving-block bootstrap of the residual: 0.126, the fit
    removes the residual's own power at f); coverage of the 95 % interval 52/60
    (tests/report/test_crosscheck.py: 35/40)."""
    lb = layer_blocks(results, blocks=1)
    H, d = float(lb["H"][0]), lb["d"]
    top = d if top is None else top
    forcing = [tuple(c) for c in results.scene["forcing"]]
    t0 = float(results.attrs["phase_reference"]["t0"])
    t = np.asarray(results.time, float) - t0
    ux = []
    for k in range(len(results)):
        f = results.dump(k)
        m = (f["type"] != 3) & (f["pos"][:, 2] > H - top) & (f["pos"][:, 2] < H)
        ux.append(f["vel"][m, 0].mean() if m.any() else np.nan)
    ux = np.asarray(ux)
    ok = np.isfinite(ux)
    t, ux = t[ok], ux[ok]
    lags, ratios, res = _fit_lags(t, ux, forcing)
    T = float(t[-1] - t[0])
    fmax = 0.5 / float(np.median(np.diff(t)))
    forced = [c[1] for c in forcing]
    out = {}
    for j, (A, f, _) in enumerate(forcing):
        probes, k = [], 2
        while len(probes) < n_probe and k < 200:
            for fp in (f - k / T, f + k / T):
                if 0 < fp < fmax and all(abs(fp - g) >= 2 / T for g in forced):
                    probes.append(fp)
            k += 1
        coef = []
        for fp in probes[:n_probe]:
            w = 2 * math.pi * fp
            M = np.c_[np.cos(w * t), np.sin(w * t)]
            c, *_ = np.linalg.lstsq(M, res, rcond=None)
            coef += list(c)
        s_coef = float(np.sqrt(np.mean(np.square(coef))))
        U = ratios[j] * 2 * math.pi * f * A
        hw = 1.96 * s_coef / U if U > 0 else float("inf")
        out[f] = {"mean": lags[j], "half_width": float(min(hw, math.pi)), "n": int(len(t)),
                  "ci_low": lags[j] - hw, "ci_high": lags[j] + hw,
                  "amplitude_ratio": ratios[j], "noise_coef": s_coef,
                  "probes": len(probes[:n_probe])}
    return {"H": H, "top": top, "lags": out}


def drum_blocks(results, blocks: int = 4) -> dict:
    """Per time block: wall layer's omega/Omega; the bed's mean u_x fitted at the forcing
    frequencies (amplitude ratio to the drum's velocity amplitude and lag behind it)."""
    sc = results.scene
    R, Om = float(sc["radius"]), float(sc["omega"])
    forcing = [tuple(c) for c in sc["forcing"]]
    t = np.asarray(results.time, float)
    frames = [results.dump(k) for k in range(len(results))]
    ux = np.array([f["vel"][:, 0].mean() for f in frames])
    out = {"omega_ratio": [], "ratio": {f: [] for _, f, _ in forcing},
           "lag": {f: [] for _, f, _ in forcing}}
    t0 = float(results.attrs["phase_reference"]["t0"])
    for idx in _blocks(len(frames), blocks):
        ws = []
        for k in idx:
            p = frames[k]
            y, z = p["pos"][:, 1], p["pos"][:, 2]
            rp = np.hypot(y, z)
            deep = (rp > R - 2 * p["radius"].max()) & (z < -0.5 * R)
            vy, vz = p["vel"][deep, 1], p["vel"][deep, 2]
            ws.append(np.mean((y[deep] * vz - z[deep] * vy) / rp[deep] ** 2))
        out["omega_ratio"].append(float(np.mean(ws)) / Om)
        tt, uu = t[idx] - t0, ux[idx]
        cols = []
        for _, f, _ in forcing:
            w = 2 * math.pi * f
            cols += [np.cos(w * tt), np.sin(w * tt)]
        M = np.c_[tuple(cols) + (np.ones_like(tt), tt)]
        c, *_ = np.linalg.lstsq(M, uu, rcond=None)
        for j, (A, f, phd) in enumerate(forcing):
            U = math.hypot(c[2 * j], c[2 * j + 1])
            php = math.atan2(-c[2 * j], -c[2 * j + 1])     # u = -U sin(w t + phi_P)
            out["ratio"][f].append(U / (2 * math.pi * f * A))
            out["lag"][f].append(float((phd - php + math.pi / 2) % (2 * math.pi) - math.pi / 2))
    return out


def surface_phase(run_dir, fps: float | None = None, n_boot: int = 200, seed: int = 0) -> list:
    """delta_phi per forcing frequency of the camera-visible grains (the unchanged chain)."""
    from harness.measure import phase
    from harness.run import Run
    from continuum.params import tau_from_u_top
    from harness.tracks import from_dem
    from harness.tracks.camera import Camera
    res = Run(run_dir).results
    t = np.asarray(res.time, float)
    dt_dump = float(np.median(np.diff(t)))
    fps = fps or 1.0 / dt_dump
    px, py = from_dem.periods(res)
    mpp = Camera().mm_per_px * 1e-3            # as `drumrheo tracks` sizes the image
    cam = Camera(fps=fps, duration=(len(t) - 1) * dt_dump * 0.999,
                 image_width=min(512, int(0.9 * px / mpp)) if px else 512,
                 image_height=min(512, int(0.9 * py / mpp)) if py else 512).validate()
    tr = from_dem.dem_to_tracks(res, cam, run_path=str(run_dir), progress=False)
    rows = phase.analyse(tr, n_boot=n_boot, seed=seed, progress=False,
                         f_hint=[c[1] for c in res.scene["forcing"]])
    flow = tr.meta.get("flow", {}) or {}
    theta = float(flow.get("theta", res.scene.get("theta", 0.0)))
    out = []
    for r in rows:
        j = r.to_json()
        mu = math.tan(theta)
        out.append({"f": j["f"], "phase_lag_rad": j["phase_lag_rad"], "ci_low": j["ci_low"],
                    "ci_high": j["ci_high"], "u_top": j["u_top"],
                    "tau": float(tau_from_u_top(j["u_top"], j["f"], mu, theta)) if mu else None,
                    "n_tracks": j["n_tracks"]})
    return out


# ----------------------------------------------------------------------------- comparison
def _engine_phase(per_run: list[list[dict]]) -> dict:
    """Seeds of one engine -> {k: {f, mean, half_width, tau}} per forcing component k
    (``harness.run.component_index``; bootstrap and seed scatter)."""
    by_k: dict = {}
    for rows in per_run:
        for r, k in zip(rows, component_index(rows, by=())):
            by_k.setdefault(k, []).append(r)
    out = {}
    for k in sorted(by_k):
        rs = by_k[k]
        vals = [r["phase_lag_rad"] for r in rs]
        hws = [0.5 * (r["ci_high"] - r["ci_low"]) for r in rs]
        taus = [r["tau"] for r in rs]
        n = len(vals)
        boot = math.sqrt(sum(h * h for h in hws)) / n
        seedsc = mean_ci(vals)["half_width"] if n > 1 else 0.0
        out[k] = {"f": float(rs[0]["f"]), "mean": float(np.mean(vals)),
                  "half_width": math.hypot(boot, seedsc), "n": n,
                  "tau": float(np.mean(taus)) if all(x is not None for x in taus) else None}
    return out


def top_layer_lags(run_a, run_b, skip: float = 1.0) -> dict:
    """The layer's delta_phi and amplitude ratio per component through the oscillated
    layer's own analysis (``top_layer.top_layer_rows``: the switch-on's first ``skip`` s
    left out, 95 % intervals that see the collective noise), one run per engine, as
    ``agree`` entries keyed ``dphi_top_layer_<f>Hz`` / ``ratio_top_layer_<f>Hz``. Empty
    with a reason when the record after ``skip`` holds less than one period of the lowest
    forcing frequency."""
    from harness.measure.top_layer import layer_series, top_layer_rows
    sa, sb = layer_series(run_a, progress=False), layer_series(run_b, progress=False)
    f_low = min(float(f) for f in sa.law.f)
    span = min(float(s.t[-1] - s.t[0]) for s in (sa, sb)) - skip
    if f_low <= 0 or span < 1.0 / f_low:
        return {"reason": f"record after the {skip:g} s switch-on ({span:.3g} s) is shorter "
                          f"than one period of {f_low:g} Hz"}
    ra, rb = top_layer_rows(sa, skip=skip), top_layer_rows(sb, skip=skip)
    out: dict = {}
    for a, b in zip(ra, rb):
        pa, pb = ({"mean": r["phase_lag_rad"], "n": 1,
                   "half_width": max(r["phase_lag_rad"] - r["ci_low"],
                                     r["ci_high"] - r["phase_lag_rad"])} for r in (a, b))
        out[f"dphi_top_layer_{a['f']:g}Hz"] = dict(agree(pa, pb), tau=(a["tau"], b["tau"]))
        qa, qb = ({"mean": r["amplitude_ratio"], "n": 1,
                   "half_width": 1.96 * r["se_ratio_noise"]} for r in (a, b))
        out[f"ratio_top_layer_{a['f']:g}Hz"] = agree(qa, qb)
    return out


def crosscheck(runs_a, runs_b, names=("liggghts", "lammps"), blocks: int = 4,
               phase: bool | None = None, skip: float = 1.0) -> dict:
    """``phase``: the camera chain's delta_phi (default: drum only; the layer's top grains
    move ~2 d per frame at the campaign's 100 dumps/s, too far for the linker, so the
    layer's delta_phi is taken from the dumps, :func:`surface_lag_dem` over the whole record
    and :func:`top_layer_lags` after ``skip`` s)."""
    from harness.run import Run
    ra = [Run(p).results for p in runs_a]
    rb = [Run(p).results for p in runs_b]
    from harness.dem.store import scene_kind
    scene = str(scene_kind(ra[0]))
    out: dict = {"scene": scene, "engines": list(names), "blocks_per_run": blocks,
                 "runs": {names[0]: [str(p) for p in runs_a], names[1]: [str(p) for p in runs_b]},
                 "engine_versions": {names[0]: ra[0].attrs.get("engine_version"),
                                     names[1]: rb[0].attrs.get("engine_version")},
                 "quantities": {}}
    q = out["quantities"]
    if scene == "layer":
        la = [layer_blocks(r, blocks) for r in ra]
        lb = [layer_blocks(r, blocks) for r in rb]
        for key in ("u_top", "phi", "H", "I", "gammadot"):
            q[key] = agree(mean_ci(sum((x[key] for x in la), [])),
                           mean_ci(sum((x[key] for x in lb), [])))
        depth = la[0]["depth"]
        ua, ub = np.vstack([x["u"] for x in la]), np.vstack([x["u"] for x in lb])
        prof = []
        for k, z in enumerate(depth):
            a, b = mean_ci(ua[:, k]), mean_ci(ub[:, k])
            if a["n"] >= 2 and b["n"] >= 2:
                prof.append(dict(agree(a, b), z=float(z)))
        q["profile"] = {"bins": prof, "d": la[0]["d"],
                        "n_bins": len(prof),
                        "n_agree": int(sum(bool(p["agree"]) for p in prof)),
                        "max_abs_difference": float(max(abs(p["difference"]) for p in prof))}
        # the top grains' delta_phi straight from the dumps (one run each: bootstrap CI)
        from continuum.params import tau_from_u_top
        th = float(ra[0].scene["theta"])
        sa, sb = surface_lag_dem(ra[0]), surface_lag_dem(rb[0])
        out["surface_lag_dem"] = {names[0]: sa, names[1]: sb}
        for f in sa["lags"]:
            ta = float(tau_from_u_top(q["u_top"]["a"]["mean"], f, math.tan(th), th))
            tb = float(tau_from_u_top(q["u_top"]["b"]["mean"], f, math.tan(th), th))
            from continuum.linear import phase_lag
            q[f"dphi_dem_{f:g}Hz"] = dict(agree(sa["lags"][f], sb["lags"][f]), tau=(ta, tb),
                                          continuum_linear=(float(phase_lag(ta)),
                                                            float(phase_lag(tb))))
        tl = top_layer_lags(runs_a[0], runs_b[0], skip=skip)
        if "reason" in tl:
            out["top_layer_lags"] = tl["reason"]
        else:
            q.update(tl)
        out["h"] = float(ra[0].scene["h"])
        out["theta_deg"] = math.degrees(float(ra[0].scene["theta"]))
    else:
        da = [drum_blocks(r, blocks) for r in ra]
        db = [drum_blocks(r, blocks) for r in rb]
        q["omega_ratio"] = agree(mean_ci(sum((x["omega_ratio"] for x in da), [])),
                                 mean_ci(sum((x["omega_ratio"] for x in db), [])))
        for f in da[0]["ratio"]:
            q[f"bed_ux_ratio_{f:g}Hz"] = agree(mean_ci(sum((x["ratio"][f] for x in da), [])),
                                               mean_ci(sum((x["ratio"][f] for x in db), [])))
            q[f"bed_ux_lag_{f:g}Hz"] = agree(mean_ci(sum((x["lag"][f] for x in da), [])),
                                             mean_ci(sum((x["lag"][f] for x in db), [])))
    if phase is None:
        phase = scene != "layer"
    if phase:
        rows_a = [surface_phase(p) for p in runs_a]
        rows_b = [surface_phase(p) for p in runs_b]
        out["surface_phase_per_run"] = {names[0]: rows_a, names[1]: rows_b}
        pa, pb = _engine_phase(rows_a), _engine_phase(rows_b)
        for k in pa:
            if k in pb:
                q[f"dphi_{round(pa[k]['f'], 6):g}Hz"] = dict(agree(pa[k], pb[k]),
                                                            tau=(pa[k]["tau"], pb[k]["tau"]))
    out["all_agree"] = all(v.get("agree") in (True, None) for k, v in q.items()
                           if k != "profile") and (
        "profile" not in q or q["profile"]["n_agree"] == q["profile"]["n_bins"])
    out["_profiles"] = ({"depth": la[0]["depth"], names[0]: ua, names[1]: ub}
                        if scene == "layer" else None)
    return out


def figure(res: dict, path) -> Path:
    """Profiles with their 95 % bands (layer) and delta_phi per frequency, both engines."""
    from continuum.tools.figures import pyplot
    plt = pyplot()
    from continuum.tools.io import save_png
    names = res["engines"]
    q = res["quantities"]
    pref = "dphi_dem_" if any(k.startswith("dphi_dem_") for k in q) else "dphi_"
    dph = sorted((k for k in q if k.startswith(pref)), key=lambda k: float(k[len(pref):-2]))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    ax = axes[0]
    if res.get("_profiles") is not None:
        p = res["_profiles"]
        d = q["profile"]["d"]
        for name, col in zip(names, ("C0", "C3")):
            m = np.array([mean_ci(c)["mean"] for c in p[name].T])
            hw = np.array([mean_ci(c)["half_width"] for c in p[name].T])
            ax.plot(m, p["depth"] / d, "-", color=col, label=name)
            ax.fill_betweenx(p["depth"] / d, m - hw, m + hw, color=col, alpha=0.25)
        ax.set_xlabel("downhill u [m/s]")
        ax.set_ylabel("height above the base z [d]")
        ax.set_title(f"layer theta = {res['theta_deg']:.1f} deg: u(z), 95 % bands")
    else:
        keys = [k for k in q if k.startswith(("omega_ratio", "bed_ux_ratio"))]
        for j, (name, col) in enumerate(zip(names, ("C0", "C3"))):
            side = "a" if j == 0 else "b"
            ax.errorbar(np.arange(len(keys)) + 0.1 * (2 * j - 1),
                        [q[k][side]["mean"] for k in keys],
                        yerr=[q[k][side]["half_width"] for k in keys], fmt="o", color=col,
                        label=name, capsize=3)
        ax.set_xticks(range(len(keys)), keys, rotation=15, fontsize=7)
        ax.set_xlim(-0.6, len(keys) - 0.4)
        ax.set_title("drum: wall layer / drum, bed u_x / drum u_x (95 %)")
    ax.legend(fontsize=8)
    ax = axes[1]
    xs = np.arange(len(dph))
    for j, (name, col) in enumerate(zip(names, ("C0", "C3"))):
        side = "a" if j == 0 else "b"
        ax.errorbar(xs + 0.1 * (2 * j - 1), [q[k][side]["mean"] for k in dph],
                    yerr=[q[k][side]["half_width"] for k in dph], fmt="o", color=col,
                    label=name, capsize=3)
    labels = []
    for k in dph:
        ta = q[k].get("tau") or (None, None)
        labels.append(f"{float(k[len(pref):-2]):g} Hz" + (f"\ntau {ta[0]:.2f}/{ta[1]:.2f}"
                                                  if ta[0] is not None else ""))
    ax.set_xticks(xs, labels, fontsize=8)
    ax.set_xlim(-0.6, len(dph) - 0.4)
    ax.set_ylabel("surface phase lag delta_phi [rad] (95 %)")
    ax.set_title(("top grains' u_x, from the dumps" if pref == "dphi_dem_" else
                  "camera tracks -> phase") + " (tau at mu = tan theta)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_png(fig, path)


def write_report(res: dict, out_dir, name: str) -> dict:
    """summary JSON (NaN -> null) and the PNG into ``out_dir`` (atomic)."""
    import json
    from continuum.tools.io import write_json
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    png = figure(res, out_dir / f"{name}.png")
    data = {k: v for k, v in res.items() if not k.startswith("_")}
    data["figure"] = png.name
    write_json(out_dir / f"{name}.json", data, indent=1)
    # summary.json: one small entry per report name (the campaign's headline figures)
    summ_path = out_dir / "summary.json"
    summ = json.loads(summ_path.read_text()) if summ_path.is_file() else {}
    entry = {"scene": data["scene"], "all_agree": data["all_agree"], "report": f"{name}.json",
             "figure": png.name, "engine_versions": data["engine_versions"],
             "runs_per_engine": {k: len(v) for k, v in data["runs"].items()},
             "blocks_per_run": data["blocks_per_run"], "quantities": {}}
    for k, v in data["quantities"].items():
        if k == "profile":
            entry["quantities"][k] = {kk: v[kk] for kk in ("n_bins", "n_agree",
                                                           "max_abs_difference")}
        else:
            entry["quantities"][k] = {"liggghts": [v["a"]["mean"], v["a"]["half_width"]],
                                      "lammps": [v["b"]["mean"], v["b"]["half_width"]],
                                      "difference": v["difference"],
                                      "half_width_95": v["half_width"], "agree": v["agree"]}
            if "tau" in v:
                entry["quantities"][k]["tau"] = v["tau"]
    summ[name] = entry
    write_json(summ_path, summ, indent=1)
    from continuum.tools.io import refresh_block
    refresh_block(out_dir / "README.md", BLOCK_START, BLOCK_END, lambda: readme_block(summ))
    return data


BLOCK_START = "<!-- generated by drumrheo crosscheck from summary.json: do not edit -->"
BLOCK_END = "<!-- end of generated block -->"
_LABELS = {"u_top": ("u_top [m/s]", 1.0), "phi": ("φ (bulk)", 1.0), "H": ("H [mm]", 1e3),
           "I": ("I at H/2", 1.0), "gammadot": ("γ̇ at H/2 [1/s]", 1.0),
           "omega_ratio": ("wall layer's rotation / Ω", 1.0),
           "bed_ux_ratio_5Hz": ("bed's mean u_x at 5 Hz / drum's", 1.0),
           "bed_ux_lag_5Hz": ("bed's mean u_x lag at 5 Hz [rad]", 1.0),
           "dphi_5Hz": ("surface δφ at 5 Hz, camera chain [rad]", 1.0)}


def _label(key: str) -> tuple[str, float]:
    if key in _LABELS:
        return _LABELS[key]
    for pre, what in (("dphi_dem_", "δφ, whole-record fit"), ("dphi_top_layer_", "δφ, top layer"),
                      ("ratio_top_layer_", "amplitude ratio, top layer")):
        if key.startswith(pre):
            return f"{what}, {float(key[len(pre):-2]):.3g} Hz", 1.0
    return key, 1.0


def _pm(v: float, hw: float) -> str:
    """value +- half-width, both to the half-width's second significant digit."""
    import math
    dec = max(0, 1 - math.floor(math.log10(abs(hw)))) if hw and math.isfinite(hw) else 3
    return f"{v:.{dec}f} ± {hw:.{dec}f}"


def readme_block(summary: dict) -> str:
    """The engine cross-check's headline figures per case from its summary.json: each
    quantity on both engines (mean +- 95 % half-width), their difference against the combined
    half-width, and whether they agree."""
    lines = [BLOCK_START]
    seen = set()
    for name, e in summary.items():
        if e["report"] in seen:          # an alias of a case under a second key
            continue
        seen.add(e["report"])
        runs = e["runs_per_engine"]
        lines += ["", f"**{name}** (`{e['report']}`, `{e['figure']}`; {e['scene']}; runs per "
                      f"engine: LIGGGHTS {runs['liggghts']}, LAMMPS {runs['lammps']}; "
                      f"{e['blocks_per_run']} time blocks a run; all agree: "
                      f"{'yes' if e['all_agree'] else 'no'}):", "",
                  "| quantity | τ | LIGGGHTS | LAMMPS | difference [95 %] | agree |",
                  "|---|---|---|---|---|---|"]
        for k, q in e["quantities"].items():
            if k == "profile":
                lines.append(f"| u(z), {q['n_bins']} bins | | | | max {q['max_abs_difference']:.4f}"
                             f" m/s | {q['n_agree']}/{q['n_bins']} bins |")
                continue
            lab, sc = _label(k)
            tau = " / ".join(f"{t:.3f}" for t in q["tau"]) if q.get("tau") else ""
            a, b = q["liggghts"], q["lammps"]
            d = _pm(sc * q["difference"], sc * q["half_width_95"])
            lines.append(f"| {lab} | {tau} | {_pm(sc * a[0], sc * a[1])} | "
                         f"{_pm(sc * b[0], sc * b[1])} | {'' if d.startswith('-') else '+'}{d} | "
                         f"{'yes' if q['agree'] else '**no**'} |")
    lines += ["", BLOCK_END]
    return "\n".join(lines)
