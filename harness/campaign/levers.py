"""The drum's precision levers side by side: CPU-minutes against the 95 % half-width of δφ.

Each ``drum-campaign`` summary holds, per run, its window study (``cost_vs_ci.table``: the
whole record, the first camera record, the halves and quarters, each with the CPU a run of that
record costs). This module reads those tables from several summaries (no run folder) and puts
every (run, window) of one drum, grain size and Ω on one figure: the record lever (windows and
longer records), the amplitude lever and the slab lever. A curve "reaches" when the interval
at every one of its frequencies is within the target on its wider side (``Interval.reaches``,
continuum/tools/interval.py: the one rule of the project).

The half-width drawn and tabled is 0.5 (ci_high − ci_low) (``Interval.half``).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from continuum.tools.errors import InputError
from continuum.tools.interval import Interval, side_reaches
from continuum.tools.io import atomic_write_text, save_png, write_json

TARGET_RAD = 0.03
BUDGET_CPU_MIN = 30.0


def lever_points(summaries: dict, source: str = "top_layer", omega=None, d=None) -> list[dict]:
    """One point per (summary, run, window) of ``source``: the slab length L [m], the record
    [s], the largest drum velocity amplitude V [m/s], the CPU-minutes of that record, the
    frequencies and their half-widths, the largest half-width and how many reach
    ``TARGET_RAD``. ``summaries``: {label: path of a drum-campaign summary.json}; ``omega``
    [rad/s] and ``d`` [m], when given, keep only runs of that drum (to 0.5 %)."""
    points = []
    for label, path in summaries.items():
        s = json.loads(Path(path).read_text(encoding="utf-8"))
        table = (s.get("cost_vs_ci") or {}).get("table")
        if not table:
            raise InputError("summary", str(path), "a drum-campaign summary.json with cost_vs_ci.table")
        groups: dict = {}
        for r in table:
            if r["source"] != source:
                continue
            if omega is not None and abs(r["omega"] / omega - 1.0) > 5e-3:
                continue
            if d is not None and abs(r["d"] / d - 1.0) > 5e-3:
                continue
            groups.setdefault((r["run"], r["window"]), []).append(r)
        for (run, window), rows in groups.items():
            rows = sorted(rows, key=lambda r: r["f"])
            ivs = [Interval.of(r) for r in rows]
            hw = [iv.half for iv in ivs]
            ls = [iv.larger_side for iv in ivs]
            worst = max(h if math.isfinite(h) else math.inf for h in hw)
            points.append({
                "summary": label, "run": run, "window": window, "full": window == "full",
                "slab_length": float(rows[0]["slab_length"]), "record_s": float(rows[0]["record_s"]),
                "V_max": max(float(r["V_drum"]) for r in rows),
                "n_components": int(rows[0]["n_components"]),
                "cpu_min": float(rows[0]["cpu_min"]),
                "f": [float(r["f"]) for r in rows], "half_width_rad": hw,
                "max_half_width_rad": worst, "larger_side_rad": ls,
                **_reach(ls)})
    if not points:
        raise InputError("summaries", ", ".join(map(str, summaries.values())),
                         f"at least one {source} row of the chosen drum")
    return points


def pair_point(path, label: str = "antithetic") -> dict:
    """An antithetic pair (``drumrheo antithetic``'s antithetic.json) as one lever point: the
    two runs' CPU together against the pair's half-widths."""
    try:
        s = json.loads(Path(path).read_text(encoding="utf-8"))
        rows = sorted(s["rows"], key=lambda r: r["f"])
        hw = [float(r["half_pair_rad"]) for r in rows]
        cpu = float(sum(s["cpu_min"]))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError("--pair", str(path), f"an antithetic.json of drumrheo antithetic ({exc})")
    worst = max(h if math.isfinite(h) else math.inf for h in hw)
    return {"summary": label, "run": Path(s["run_plus"]).name + " ± pair", "window": "full",
            "full": True, "slab_length": float(s["slab_length"]), "record_s": float(s["record_s"]),
            "V_max": float(s["V_max"]), "n_components": len(rows), "cpu_min": cpu,
            "f": [float(r["f"]) for r in rows], "half_width_rad": hw, "max_half_width_rad": worst,
            "larger_side_rad": list(hw), **_reach(hw), "antithetic": True}


def _reach(larger_sides) -> dict:
    """The one rule (continuum.tools.interval): a frequency reaches +-TARGET_RAD when its
    interval's larger side does; a curve when every frequency does."""
    ok = [side_reaches(x, TARGET_RAD) for x in larger_sides]
    return {"n_reach": sum(ok), "n_f": len(ok), "reaches": all(ok),
            "max_larger_side_rad": max(x if math.isfinite(x) else math.inf for x in larger_sides)}


def frontier(points) -> list[dict]:
    """The measured frontier: the points no other point beats in both CPU and the largest
    half-width (sorted by CPU)."""
    pts = sorted((p for p in points if math.isfinite(p["max_half_width_rad"])),
                 key=lambda p: (p["cpu_min"], p["max_half_width_rad"]))
    out, best = [], math.inf
    for p in pts:
        if p["max_half_width_rad"] < best:
            out.append(p)
            best = p["max_half_width_rad"]
    return out


def _marker(V: float) -> str:
    """The drum velocity amplitude's marker: 12.5, 25, 35 and 50-60 mm/s."""
    return "v" if V < 0.02 else ("o" if V < 0.03 else ("s" if V < 0.04 else "D"))


def _label(p) -> str:
    return (f"{1e3 * p['slab_length']:.0f} mm, {p['record_s']:.0f} s, "
            f"{1e3 * p['V_max']:.0f} mm/s")


def plot_levers(points, png, title: str = "") -> Path:
    """Left: the largest half-width over a curve's frequencies against its CPU-minutes (every
    window small, the whole records large; colour = slab length). Right: the whole records'
    half-width per frequency."""
    from matplotlib.ticker import FuncFormatter, NullFormatter
    from continuum.tools.figures import pyplot
    plt = pyplot()
    lengths = sorted({round(p["slab_length"], 6) for p in points})
    cmap = plt.get_cmap("viridis")
    col = {L: cmap(i / max(len(lengths) - 1, 1)) for i, L in enumerate(lengths)}
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(15, 5.4))
    for p in points:
        c = col[round(p["slab_length"], 6)]
        y = p["max_half_width_rad"]
        if not math.isfinite(y):
            continue
        big = p["full"]
        mk = _marker(p["V_max"])
        a1.plot(p["cpu_min"], y, mk, ms=9 if big else 4, color=c, alpha=1.0 if big else 0.55,
                mec="k" if big else "none")
        if big:
            a1.annotate(_label(p), (p["cpu_min"], y), fontsize=6.5, xytext=(4, 3),
                        textcoords="offset points")
            a2.plot(p["f"], p["half_width_rad"], "-" + mk, color=c, ms=5, label=_label(p))
    for a in (a1, a2):
        a.axhline(TARGET_RAD, color="r", ls="--", lw=1)
        a.set_yscale("log")
        a.set_ylim(0.015, 0.6)          # windows of a part of a period are off the top
        a.grid(alpha=0.3, which="both")
    fr = frontier(points)
    a1.step([p["cpu_min"] for p in fr], [p["max_half_width_rad"] for p in fr], where="post",
            color="k", lw=0.8, alpha=0.6, label="measured frontier")
    for p in points:
        if p.get("antithetic"):
            a1.plot(p["cpu_min"], p["max_half_width_rad"], "*", ms=14, color="tab:red",
                    mec="k", label="antithetic pair (both runs' CPU)")
    a1.axvline(BUDGET_CPU_MIN, color="grey", ls=":", lw=1)
    a1.axvline(0.5 * BUDGET_CPU_MIN, color="grey", ls=":", lw=0.6)
    a1.set_xscale("log")
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    for ax in (a1.yaxis, a2.yaxis):
        ax.set_major_formatter(plain)
        ax.set_minor_formatter(plain)
    a1.xaxis.set_major_formatter(plain)
    a1.xaxis.set_minor_formatter(NullFormatter())
    a1.set_xticks([5, 10, 15, 20, 30, 50, 100, 150, 300])
    a1.set_xlabel("CPU-minutes per curve (preparation + record)")
    a1.set_ylabel("largest 95 % half-width over the curve's frequencies [rad]")
    a1.set_title("every window (small) and whole record (large); colour: slab length",
                 fontsize=9)
    for L in lengths:
        a1.plot([], [], "o", color=col[L], label=f"slab {1e3 * L:.0f} mm")
    for V, name in ((0.0125, "V 12.5 mm/s"), (0.025, "V 25 mm/s"), (0.055, "V 50-60 mm/s")):
        a1.plot([], [], _marker(V), color="k", label=name)
    a1.legend(fontsize=7, loc="upper right")
    a2.set_xscale("log")                    # (resets the axis' formatters)
    a2.xaxis.set_major_formatter(plain)
    a2.xaxis.set_minor_formatter(plain)
    a2.set_xlabel("f [Hz]")
    a2.set_ylabel("95 % half-width [rad] (whole records)")
    a2.legend(fontsize=6.5, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(title or "drum precision levers: red dashed = ±0.03 rad, dotted = 30 and 15 "
                          "CPU-min; intervals see the collective noise", fontsize=10)
    fig.tight_layout()
    return save_png(fig, png)


def markdown_table(points) -> str:
    head = ("| summary | run | window | slab | record | V | CPU-min | half-widths [rad] | "
            "reach ±0.03 |\n|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for p in sorted(points, key=lambda p: (not p["full"], p["cpu_min"])):
        hw = ", ".join(f"{h:.3f}" for h in p["half_width_rad"])
        lines.append(f"| {p['summary']} | {p['run'][:28]} | {p['window']} | "
                     f"{1e3 * p['slab_length']:.0f} mm | {p['record_s']:.1f} s | "
                     f"{1e3 * p['V_max']:.0f} mm/s | {p['cpu_min']:.1f} | {hw} | "
                     f"{p['n_reach']}/{p['n_f']} |")
    return "\n".join(lines) + "\n"


def cheapest(points) -> dict | None:
    """The cheapest point (a whole record or a window of one) that reaches the target at every
    frequency, if any."""
    ok = [p for p in points if p["reaches"]]
    return min(ok, key=lambda p: p["cpu_min"]) if ok else None


def ensemble_factors(path) -> dict:
    """{f: factor} of a drum-length summary's ensemble term."""
    try:
        s = json.loads(Path(path).read_text(encoding="utf-8"))
        return {float(x["f"]): float(x["factor"]) for x in s["ensemble"]["factors"]}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError("--ensemble", str(path), f"a drum-length summary.json with an ensemble "
                                                   f"term ({exc})")


def apply_factors(points, factors: dict) -> None:
    """Each point's half-widths times the ensemble factor of their frequency (the run's own
    kept as ``half_width_run_rad``); the reach counts and the largest half-width redone."""
    for p in points:
        p["half_width_run_rad"] = list(p["half_width_rad"])
        k = [next((v for f, v in factors.items() if abs(f - x) < 1e-6), 1.0) for x in p["f"]]
        p["half_width_rad"] = [h * a for h, a in zip(p["half_width_rad"], k)]
        p["ensemble_factor"] = k
        p["max_half_width_rad"] = max(h if math.isfinite(h) else math.inf for h in p["half_width_rad"])
        p["larger_side_run_rad"] = list(p["larger_side_rad"])
        p["larger_side_rad"] = [h * a for h, a in zip(p["larger_side_rad"], k)]
        p.update(_reach(p["larger_side_rad"]))


def write_levers(summaries: dict, out_dir, *, omega=None, d=None, stem: str = "levers_all",
                 pairs=(), ensemble=None) -> dict:
    """``stem``.png, .md and .json in ``out_dir`` from the summaries' window studies (and the
    antithetic pairs' antithetic.json files, ``pairs``); with ``ensemble`` (a drum-length
    summary) every half-width is widened by its frequency's ensemble factor."""
    out = Path(out_dir)
    pts = lever_points(summaries, omega=omega, d=d) + [pair_point(p) for p in pairs]
    factors = ensemble_factors(ensemble) if ensemble is not None else {}
    if factors:
        apply_factors(pts, factors)
    out.mkdir(parents=True, exist_ok=True)
    png = plot_levers(pts, out / f"{stem}.png")
    best = cheapest(pts)
    full = [p for p in pts if p["full"]]
    doc = {"target_rad": TARGET_RAD, "budget_cpu_min": BUDGET_CPU_MIN,
           "summaries": {k: str(v) for k, v in summaries.items()}, "omega": omega, "d": d,
           "cheapest_reaching": best,
           "best_within_budget": min((p for p in pts if p["cpu_min"] <= BUDGET_CPU_MIN),
                                     key=lambda p: p["max_half_width_rad"], default=None),
           "frontier": [{k: p[k] for k in ("summary", "run", "window", "slab_length",
                                            "record_s", "cpu_min", "max_half_width_rad")}
                        for p in frontier(pts)],
           "pairs": [str(p) for p in pairs],
           "ensemble": None if ensemble is None else str(ensemble),
           "ensemble_factors": [{"f": f, "factor": v} for f, v in sorted(factors.items())],
           "n_points": len(pts), "n_full": len(full), "points": pts}
    write_json(out / f"{stem}.json", doc)
    atomic_write_text(out / f"{stem}.md", markdown_table(pts))
    from continuum.tools.io import refresh_block
    refresh_block(out / "README.md", BLOCK_START, BLOCK_END,
                  lambda: readme_block(json.loads((out / f"{stem}.json").read_text())))
    return {"png": str(png), "json": str(out / f"{stem}.json"), "md": str(out / f"{stem}.md"),
            "doc": doc}



BLOCK_START = "<!-- generated by drumrheo drum-levers from levers_all.json: do not edit -->"
BLOCK_END = "<!-- end of the levers block -->"


def readme_block(doc: dict) -> str:
    """The levers' numbers for a README, from levers_all.json alone."""
    ens = doc.get("ensemble_factors") or []
    lines = [BLOCK_START, "",
             f"{doc['n_points']} points ({doc['n_full']} whole records); target ±{doc['target_rad']:g} "
             f"rad at every frequency, budget {doc['budget_cpu_min']:g} CPU-min per curve."
             + (" Half-widths times the ensemble factors "
                + ", ".join(f"{x['factor']:.2f} at {x['f']:g} Hz" for x in ens if x["factor"] > 1)
                + " (drum-length)." if ens else ""), "",
             "The measured frontier (no point is both cheaper and more precise):", "",
             "| summary | run | window | slab | record | CPU-min | largest half-width |",
             "|---|---|---|---:|---:|---:|---:|"]
    for p in doc["frontier"]:
        lines.append(f"| {p['summary']} | {p['run'][:40]} | {p['window']} | "
                     f"{1e3 * p['slab_length']:.0f} mm | {p['record_s']:.1f} s | "
                     f"{p['cpu_min']:.1f} | {p['max_half_width_rad']:.3f} |")
    c, b = doc["cheapest_reaching"], doc["best_within_budget"]
    lines += ["", "Cheapest curve reaching the target: "
              + ("none" if c is None else f"{c['summary']}/{c['run'][:40]} {c['window']}, "
                                          f"{c['cpu_min']:.1f} CPU-min")
              + "; most precise within the budget: "
              + ("none" if b is None else f"{b['summary']}/{b['run'][:40]} {b['window']}, "
                                          f"{b['cpu_min']:.1f} CPU-min, largest half-width "
                                          f"{b['max_half_width_rad']:.3f}") + ".",
              "", BLOCK_END]
    return "\n".join(lines)
