"""The layer campaign's verdict across its sub-campaigns: δφ_DEM − δφ_continuum against τ.

``compare`` writes one summary per campaign (``layer_compare``); ``add_campaign`` merges their
rows, tagged by campaign, into ``dem_inputs/campaigns/layer-dphi/summary.json``. The
sub-campaigns were compared under the law of the day; a campaign whose continuum was later
recomputed under the current law (``write_law_update``) is read through that file, so every
point of the verdict uses one law. This module reads the merged rows only (no run folder).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from continuum.tools.errors import InputError
from continuum.tools.interval import Interval
from continuum.tools.io import atomic_write_text, save_png, write_json
from harness.run import component_index

_MARKERS = {25: "o", 26: "^", 27: "s"}


def merged_points(summary_path, campaigns, law_updates: dict | None = None,
                  source: str = "top_layer", target: float = 0.03) -> list[dict]:
    """One point per (campaign, run, component) of ``source``: f, τ, a, θ, δφ with its 95 %
    interval, the continuum's δφ (from ``law_updates[campaign]``, a law-update JSON, where
    given), DEM − continuum with the interval moved with it, the half-width (the larger
    side), ``reaches`` (half-width ≤ ``target``) and ``beyond`` (+1 / −1 when the interval
    lies above / below the continuum, else 0). The numerics variants (the changed runs of
    ``independence``: E x 4 is another material) are left out."""
    s = json.loads(Path(summary_path).read_text())
    law_updates = law_updates or {}
    variants = {e["run"] for e in s.get("independence", [])}
    points = []
    for name in campaigns:
        rows = [r for r in s["rows"] if r.get("campaign") == name and r["source"] == source
                and r["run"] not in variants]
        if not rows:
            raise InputError("campaign", name, f"a campaign with {source} rows in {summary_path}")
        upd = {}
        if name in law_updates:
            u = json.loads(Path(law_updates[name]).read_text())
            upd = {(x["run"], k): x["phase_lag_continuum_rad"]
                   for x, k in zip(u["rows"], component_index(u["rows"]))}
        for r, k in zip(rows, component_index(rows)):
            cont = upd.get((r["run"], k), r["phase_lag_continuum_rad"])
            if cont is None:
                raise InputError("phase_lag_continuum_rad", None, f"a continuum value for "
                                 f"{name}/{r['run']} at {r['f']:g} Hz (compare --material)")
            iv = Interval.of(r)
            dv = iv.shifted(cont)
            d, lo, hi = dv.value, dv.low, dv.high
            hw = iv.larger_side
            points.append({"campaign": name, "run": r["run"], "theta_deg": r["theta_deg"],
                           "f": r["f"], "tau": r["tau"], "a": r["a"],
                           "phase_lag_rad": r["phase_lag_rad"], "ci_low": r["ci_low"],
                           "ci_high": r["ci_high"], "phase_lag_continuum_rad": cont,
                           "dem_minus_continuum_rad": d, "diff_low": lo, "diff_high": hi,
                           "half_width_rad": hw, "reaches": iv.reaches(target),
                           "beyond": 1 if lo > 0 else (-1 if hi < 0 else 0),
                           "cpu_min": r.get("cpu_min")})
    return points


def _styled(points: list[dict]):
    """(point, colour, marker, legend label or None): colour = campaign, marker = angle, one
    label per (campaign, angle). The two figures share it."""
    camps = list(dict.fromkeys(p["campaign"] for p in points))
    seen = set()
    for p in points:
        th = round(p["theta_deg"])
        key = (p["campaign"], th)
        lab = f"{p['campaign']} {th}°" if key not in seen else None
        seen.add(key)
        yield p, f"C{camps.index(p['campaign'])}", _MARKERS.get(th, "D"), lab


def plot_merged(points: list[dict], png, law: str, target: float = 0.03) -> Path:
    """Two panels against τ: DEM − continuum with its 95 % interval, and the half-width with
    the target; colour = campaign, marker = angle."""
    from continuum.tools.figures import pyplot
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(13, 5))
    for p, c, mk, lab in _styled(points):
        ax[0].errorbar(p["tau"], p["dem_minus_continuum_rad"],
                       yerr=[[p["dem_minus_continuum_rad"] - p["diff_low"]],
                             [p["diff_high"] - p["dem_minus_continuum_rad"]]],
                       fmt=mk, color=c, capsize=3, label=lab)
        ax[1].plot(p["tau"], p["half_width_rad"], mk, color=c, label=lab)
    ax[0].axhline(0, color="k", lw=0.8)
    ax[0].set_xscale("log")
    ax[0].set_xlabel("τ = t_η f (t_η from the measured u_top; φ does not enter)")
    ax[0].set_ylabel("δφ_DEM − δφ_continuum [rad] (95 % CI of the DEM)")
    ax[0].set_title(f"top layer against the finite-amplitude μ(I) layer at the DEM's forcing "
                    f"({law})", fontsize=8)
    ax[0].legend(fontsize=7)
    ax[1].axhline(target, color="k", ls="--", lw=0.8, label=f"±{target:g} rad")
    ax[1].set_xscale("log")
    ax[1].set_yscale("log")
    ax[1].set_xlabel("τ")
    ax[1].set_ylabel("95 % half-width of δφ [rad]")
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    return save_png(fig, png)


def plot_speed(points: list[dict], png, target: float = 0.03) -> Path:
    """CPU-minutes of each run (preparation + record) against each component's half-width,
    colour = campaign (a design), τ written beside each point: the designs side by side."""
    from continuum.tools.figures import pyplot
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5.5))
    for p, c, mk, lab in _styled([p for p in points if p.get("cpu_min") is not None]):
        ax.plot(p["cpu_min"], p["half_width_rad"], mk, color=c, label=lab)
        ax.annotate(f"{p['tau']:.2g}", (p["cpu_min"], p["half_width_rad"]), fontsize=6,
                    xytext=(3, 2), textcoords="offset points")
    ax.axhline(target, color="k", ls="--", lw=0.8, label=f"±{target:g} rad")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("engine CPU minutes per curve (preparation + record)")
    ax.set_ylabel("95 % half-width of δφ [rad] (numbers: τ)")
    ax.set_title("speed against error, every design measured (top layer)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_png(fig, png)


def markdown_table(points: list[dict]) -> str:
    """The verdict as a Markdown table, by τ."""
    L = ["| campaign | θ | f [Hz] | τ | a | δφ DEM | δφ continuum | DEM − continuum (95 %) | ±0.03? | beyond |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for p in sorted(points, key=lambda p: (round(p["theta_deg"]), p["tau"])):
        b = {1: "DEM lags more", -1: "DEM lags less", 0: ""}[p["beyond"]]
        L.append(f"| {p['campaign']} | {p['theta_deg']:.0f}° | {p['f']:.3g} | {p['tau']:.3f} | "
                 f"{p['a']:.3f} | {p['phase_lag_rad']:.3f} | {p['phase_lag_continuum_rad']:.3f} | "
                 f"{p['dem_minus_continuum_rad']:+.3f} ± {p['half_width_rad']:.3f} | "
                 f"{'yes' if p['reaches'] else 'no'} | {b} |")
    return "\n".join(L) + "\n"


def write_merged_verdict(summary_path, campaigns, out_dir, law: str,
                         law_updates: dict | None = None) -> dict:
    """``verdict_all.png``, ``speed_vs_error_all.png``, ``verdict_all.md`` and
    ``verdict_all.json`` (this return value, file names relative) in ``out_dir``; returns the points and the
    τ range (per angle) where the half-width reaches ±0.03 rad."""
    pts = merged_points(summary_path, campaigns, law_updates)
    out = Path(out_dir)
    png = plot_merged(pts, out / "verdict_all.png", law)
    speed = plot_speed(pts, out / "speed_vs_error_all.png")
    atomic_write_text(out / "verdict_all.md", markdown_table(pts))
    reach = {}
    for th in sorted({round(p["theta_deg"]) for p in pts}):
        taus = [p["tau"] for p in pts if round(p["theta_deg"]) == th and p["reaches"]]
        reach[str(th)] = [min(taus), max(taus)] if taus else None
    v = {"law": law, "campaigns": list(campaigns), "tau_reaching_target": reach,
         "max_abs_excess_beyond": max((abs(p["dem_minus_continuum_rad"]) for p in pts
                                       if p["beyond"] > 0), default=0.0),
         "n_beyond": {"more": sum(p["beyond"] > 0 for p in pts),
                      "less": sum(p["beyond"] < 0 for p in pts)},
         "finite": all(math.isfinite(p["dem_minus_continuum_rad"]) for p in pts),
         "png": png.name, "speed_png": speed.name, "points": pts}
    write_json(out / "verdict_all.json", v)
    return dict(v, png=str(png), speed_png=str(speed))


BLOCK_START = "<!-- generated by drumrheo layer-campaign verdict from verdict_all.json: do not edit -->"
BLOCK_END = "<!-- end of generated verdict -->"


def readme_block(v: dict, target: float = 0.03) -> str:
    """The verdict's numbers for the campaign README, from ``verdict_all.json`` alone."""
    P = v["points"]
    taus = [p["tau"] for p in P]
    L = [BLOCK_START, "",
         f"- {len(P)} top-layer points of the campaigns {', '.join(v['campaigns'])} under "
         f"`{v['law']}`, τ = {min(taus):.3g}–{max(taus):.3g}."]
    for side, word in (("more", "above (the DEM lagging more)"), ("less", "below")):
        pts = [p for p in P if (p["beyond"] > 0) == (side == "more") and p["beyond"] != 0]
        if pts:
            d = [abs(p["dem_minus_continuum_rad"]) for p in pts]
            t = [p["tau"] for p in pts]
            L.append(f"- DEM − continuum beyond its 95 % interval {word}: at {len(pts)}, by "
                     f"{min(d):.3f}–{max(d):.3f} rad, τ {min(t):.2g}–{max(t):.3g}.")
        else:
            L.append(f"- DEM − continuum beyond its 95 % interval {word}: at none.")
    reach = ", ".join(f"{lo:.2g}–{hi:.3g} at {th}°" for th, r in v["tau_reaching_target"].items()
                      if r for lo, hi in [r])
    L.append(f"- The τ range where the half-width (the larger side) is ≤ {target:g} rad: {reach}.")
    hi = [p["half_width_rad"] for p in P if p["reaches"] and 0.95 <= p["tau"] <= 2.1]
    if hi:
        L.append(f"- At τ ≈ 1–2.1 the points that reach ±{target:g} have half-widths "
                 f"{min(hi):.3f}–{max(hi):.3f} rad.")
    L += ["", BLOCK_END]
    return "\n".join(L)
