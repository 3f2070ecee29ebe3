"""Segregation of a two-size drum run, dump by dump: ``drumrheo segregation RUN... --out DIR``.

Per dump (harness.measure.segregation): Lacey's index over square bins of the cross-section
(``BIN_D_SMALL`` small diameters a side, the bins of fewer than 4 grains left out), the radial
separation S = (<r>_large - <r>_small) / R about the bed's centre of mass, and the surface
composition: the number fraction of small grains in the top layer (within ``SURFACE_D`` large
diameters of the highest grain of its column, columns ``SURFACE_D`` large diameters wide) in
the camera's window (the middle half of the surface, |y| < R / 2). Per run: the turn means
(the last, partial turn left out) and the plateau test of ``segregation.plateau``.

Writes ``segregation.json`` (``runs``: per run its start, times, the three indices per dump,
``turn``, ``index`` (Lacey's turn means), ``radial`` (turn means), ``plateau``) and
``segregation.png`` (the indices against turns; the last dump's cross-section coloured by size).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError
from continuum.tools.io import save_png, write_json
from harness.measure import segregation as seg
from harness.run import Run
from harness.tracks.sizes import size_split

BIN_D_SMALL = 4.0          # Lacey bin side in small diameters (~40 grains a bin at phi 0.6)
SURFACE_D = 2.0            # top layer thickness and column width, in large diameters


def surface_small_fraction(pos, small, d_large: float, R: float) -> float:
    """Number fraction of small grains in the top layer within |y| < R/2 (module doc)."""
    yz = np.asarray(pos, float)[:, -2:]
    s = np.asarray(small, bool)
    w = SURFACE_D * d_large
    col = np.floor(yz[:, 0] / w).astype(np.int64)
    top = np.full(col.max() - col.min() + 1, -np.inf)
    np.maximum.at(top, col - col.min(), yz[:, 1])
    in_top = yz[:, 1] > top[col - col.min()] - w
    win = in_top & (np.abs(yz[:, 0]) < 0.5 * R)
    return float(s[win].mean()) if win.any() else math.nan


def run_segregation(run_dir) -> dict:
    """The three indices per dump of one run, their turn means and the plateau test."""
    run = Run(run_dir)
    res = run.results
    sc = run.scene
    if sc.get("kind") != "drum":
        raise InputError("RUN", str(run.path), "a drum run", f"scene kind {sc.get('kind')!r}")
    R, omega = float(sc["radius"]), float(sc["omega"])
    t, lac, rad, surf = [], [], [], []
    d_small = d_large = None
    for fr in res.dumps(range(len(res)), names=("radius", "pos")):
        r = np.asarray(fr["radius"], float)
        split = size_split(2.0 * r)          # the tracks' rule: the widest gap in log size
        small = 2.0 * r < split if split is not None else np.zeros(r.size, bool)
        if not (small.any() and (~small).any()):
            raise InputError("RUN", str(run.path), "a run of two grain sizes",
                             f"one size ({2 * r.min():.4g} m)")
        d_small, d_large = 2 * r.min(), 2 * r.max()
        t.append(float(fr["time"]))
        lac.append(seg.lacey(fr["pos"], small, BIN_D_SMALL * d_small))
        rad.append(seg.radial_separation(fr["pos"], small, R))
        surf.append(surface_small_fraction(fr["pos"], small, d_large, R))
    if len(t) < 2:
        raise InputError("RUN", str(run.path), "a run with at least 2 dumps", f"{len(t)} dumps")
    t = np.asarray(t)
    turn, lacey_means = seg.per_turn(t, lac, omega)
    _, radial_means = seg.per_turn(t, rad, omega)
    _, surf_means = seg.per_turn(t, surf, omega)
    small_fraction = float(np.mean(small))
    mix = run.spec.get("grains", {}).get("volume_fractions")
    diam = run.spec.get("grains", {}).get("diameters")
    mix = (float(mix[int(np.argmin(diam))]) if mix and diam and len(diam) == len(mix) == 2
           else None)
    return {"run": run.name, "start": sc.get("start", "mixed"), "mix": mix, "omega": omega,
            "radius": R,
            "slab_length": sc.get("slab_length"), "d_small": d_small, "d_large": d_large,
            "small_number_fraction": small_fraction, "cpu_min": run.cpu_min,
            "lacey_bin": BIN_D_SMALL * d_small,
            "time": (t - t[0]).tolist(), "lacey": lac, "radial": rad, "surface_small": surf,
            "turn": (turn + 1).tolist(), "index": lacey_means.tolist(),
            "radial_turn": radial_means.tolist(), "surface_small_turn": surf_means.tolist(),
            "plateau": seg.plateau(lacey_means),
            "last_dump": {"y": np.asarray(fr["pos"])[:, 1].tolist(),     # the loop's last dump
                          "z": np.asarray(fr["pos"])[:, 2].tolist(),
                          "d": (2 * np.asarray(fr["radius"])).tolist()}}


def segregation(run_dirs, out_dir) -> dict:
    """:func:`run_segregation` of every run into ``out_dir/segregation.{json,png}``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = [run_segregation(r) for r in run_dirs]
    doc = {"what": "segregation of two-size drum runs per dump and per turn "
                   "(harness.report.segregation)",
           "lacey": "M = (s0^2 - s^2)/(s0^2 - sr^2): 0 segregated, 1 random (number fractions)",
           "radial": "(<r>_large - <r>_small)/R about the bed's centre of mass: > 0 small core",
           "surface_small": f"small number fraction in the top {SURFACE_D:g} d_large, |y| < R/2",
           "runs": [{k: v for k, v in r.items() if k != "last_dump"} for r in runs]}
    write_json(out / "segregation.json", doc)
    doc["figure"] = str(plot(out / "segregation.png", runs))
    from continuum.tools.io import refresh_block
    refresh_block(out / "README.md", BLOCK_START, BLOCK_END, lambda: readme_block(doc))
    return doc


def merge_into_summary(path, doc: dict) -> dict:
    """The mixtures campaign's ``summary.json`` (issue 28's contract) with its ``segregation``
    part from ``doc`` (per run: ``run``, ``start``, ``mix`` (volume fraction of small grains),
    ``turn``, ``index`` (Lacey's turn means), ``plateau``); its ``rows`` (the response per run
    and frequency, ``drumrheo mixtures``) and every other key are kept as they are, ``rows``
    ``[]`` where there are none yet, and ``rows_status`` says so."""
    import json
    path = Path(path)
    old = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    seg = [{"run": r["run"], "start": r["start"], "mix": r.get("mix"), "turn": r["turn"],
            "index": r["index"], "radial": r["radial_turn"],
            "surface_small": r["surface_small_turn"], "plateau": r["plateau"]["plateau"],
            "plateau_test": r["plateau"], "slab_length": r["slab_length"],
            "cpu_min": r["cpu_min"]} for r in doc["runs"]]
    rows = old.get("rows", [])
    out = dict(old)              # the response part (drumrheo mixtures) stays as it is
    out.update({"rows": rows, "segregation": seg,
                "rows_status": old.get("rows_status") if rows else
                "none yet: no mixture response run (the paper-scale set is planned, not run)",
                "segregation_source": "harness.report.segregation (drumrheo segregation)"})
    write_json(path, out)
    return out


BLOCK_START = "<!-- generated by drumrheo segregation from segregation.json: do not edit -->"
BLOCK_END = "<!-- end of generated block -->"


def readme_block(doc: dict) -> str:
    """Per run: its start, the three indices' turn means, the plateau test, the CPU."""
    from continuum.tools.figures import short_label
    lines = [BLOCK_START, "", "| run | start | slab | turn | Lacey M | radial S | small at the "
             "surface |", "|---|---|---|---|---|---|---|"]
    for r in doc["runs"]:
        for k, t in enumerate(r["turn"]):
            lines.append(f"| {short_label(r['run'])} | {r['start']} | {1e3 * (r['slab_length'] or 0):.0f} mm "
                         f"| {t} | {r['index'][k]:.3f} | {r['radial_turn'][k]:+.3f} | "
                         f"{r['surface_small_turn'][k]:.3f} |")
    lines += ["", "| run | start | dumps | first dump: M, S, small at the surface | last dump: "
              "M, S, small at the surface | plateau (last turns) | CPU-min |",
              "|---|---|---|---|---|---|---|"]
    for r in doc["runs"]:
        pl = r["plateau"]
        pls = ("yes" if pl["plateau"] else "no") + (
            f" (slope {pl['slope_per_turn']:+.3f}/turn over {pl['n_turns']} turns)"
            if pl.get("slope_per_turn") is not None else f" ({pl.get('why', '')})")
        lines.append(f"| {short_label(r['run'])} | {r['start']} | {len(r['time'])} | "
                     f"{r['lacey'][0]:.3f}, {r['radial'][0]:+.3f}, {r['surface_small'][0]:.3f} | "
                     f"{r['lacey'][-1]:.3f}, {r['radial'][-1]:+.3f}, {r['surface_small'][-1]:.3f} | "
                     f"{pls} | {r['cpu_min']:.1f} |")
    lines += ["", BLOCK_END]
    return "\n".join(lines)


def plot(path, runs) -> Path:
    from continuum.tools.figures import legend_below, note, pyplot, short_label
    plt = pyplot()
    n = len(runs)
    fig, axes = plt.subplots(1, 3 + min(n, 1), figsize=(13.5, 3.6))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, r in enumerate(runs):
        turns = np.asarray(r["time"]) * r["omega"] / (2 * math.pi)
        lab = f"{r['start']} start ({short_label(r['run'])})"
        for ax, key in zip(axes[:3], ("lacey", "radial", "surface_small")):
            ax.plot(turns, r[key], "-", lw=0.8, color=colours[i % 10], label=lab)
    for ax, yl in zip(axes[:3], ("Lacey M (1 mixed, 0 segregated)",
                                 "radial separation S", "small fraction at the surface")):
        ax.set_xlabel("turns since the record started")
        ax.set_ylabel(yl, fontsize=8)
        legend_below(ax, ncol=1)
    r = runs[-1]
    ld = r["last_dump"]
    small = np.asarray(ld["d"]) < size_split(ld["d"])
    ax = axes[3]
    ax.scatter(np.asarray(ld["y"])[~small] * 100, np.asarray(ld["z"])[~small] * 100, s=2,
               c="tab:orange", label=f"{1e3 * r['d_large']:.0f} mm", rasterized=True)
    ax.scatter(np.asarray(ld["y"])[small] * 100, np.asarray(ld["z"])[small] * 100, s=0.6,
               c="tab:blue", label=f"{1e3 * r['d_small']:.0f} mm", rasterized=True)
    ax.set_aspect("equal")
    ax.set_xlabel("y [cm]")
    ax.set_ylabel("z [cm]")
    ax.set_title(f"last dump, {r['start']} start", fontsize=8)
    # the bed fills the lower half: the upper left corner is free of grains
    ax.legend(loc="upper left", fontsize=6.5, markerscale=3, frameon=False)
    note(fig, f"drum R = {100 * r['radius']:.0f} cm, slab {1e3 * (r['slab_length'] or 0):.0f} mm, "
              f"Omega = {r['omega'] / (2 * math.pi):.3g} Hz; Lacey bins "
              f"{1e3 * r['lacey_bin']:.0f} mm")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return save_png(fig, path)
