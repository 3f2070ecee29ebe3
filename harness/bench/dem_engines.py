"""``drumrheo bench dem --engine both``: LIGGGHTS and LAMMPS side by side on one scene.

The scene is ``bench dem``'s drum slab (harness.bench.dem.bench_spec: R = 5 cm, 2 mm beads,
fill 0.5, 12 mm slab, ~6,750 grains). Each engine prepares it once with its own decks
(``drumrheo run`` / ``--engine lammps``: fill, settle, one spin-up chunk; cached in
``<out>/prep-<engine>/``), then every measurement runs the same record phase of ``--steps``
steps from that engine's record-start checkpoint with its bare binary and its resume deck
(dumps on, as in a run: LIGGGHTS binary, LAMMPS %.17g text). The engines alternate
(liggghts, lammps, liggghts, ...) ``--repeats`` times at each rank count; the figures are
medians, particle-steps/s = grains x steps / wall time, and the ratio is LAMMPS / LIGGGHTS
of the medians and the median of the per-repeat ratios (robust to slow load drifts).

Differences that belong to the engines and stay in the comparison: LIGGGHTS' wall is the
120-gon STL mesh, LAMMPS' a smooth cylinder region; the dump formats above.
Writes ``<out>/bench_dem_engines.json``, ``BENCH_DEM_ENGINES.md``, ``bench_dem_engines.png``.
"""
from __future__ import annotations

import os
import shutil
import statistics
import time
from pathlib import Path

from continuum.tools.io import atomic_write_text, json_safe, save_png, write_json

ENGINES = ("liggghts", "lammps")


def _prepare(engine: str, spec, out: Path, progress: bool) -> dict:
    from harness.dem import lammps
    from harness.dem.runner import run_spec
    from harness.dem.store import RunDir
    from harness.run import Run
    name = f"slab-{lammps.engine_digest(spec, engine)[:8]}"
    st = run_spec(spec, out / f"prep-{engine}", name=name, progress=progress,
                  renderer=lammps.renderer_for(engine), engine=lammps.find_engine(engine))
    if st.get("state") != "done":
        raise RuntimeError(f"bench preparation on {engine} failed: {st.get('error')}")
    prep = out / f"prep-{engine}" / name
    n0 = int(st["markers"]["oscillation_start_step"])
    ck = next(p for s, p in RunDir(prep).checkpoints() if s == n0 and "record" in p.name)
    natoms = int(len(Run(prep).results.dump(0)["id"]))
    return {"prep": prep, "n0": n0, "checkpoint": ck, "grains": natoms,
            "engine_version": st.get("engine_version")}


def _case(engine: str, spec, info: dict, dst: Path) -> Path:
    """A fresh copy of the prepared run with its resume deck; returns the input file."""
    from harness.dem import deck as deckmod
    from harness.dem import lammps
    if dst.exists():
        shutil.rmtree(dst)
    (dst / "restart").mkdir(parents=True)
    shutil.copytree(info["prep"] / "deck", dst / "deck")
    shutil.copy2(info["checkpoint"], dst / "restart" / info["checkpoint"].name)
    for p in (info["prep"] / "restart").glob("settle.*.restart"):   # LAMMPS: spin start
        shutil.copy2(p, dst / "restart" / p.name)
    mod = lammps if engine == "lammps" else deckmod
    rdk = mod.render_resume(spec, dst / "deck", dst / "restart" / info["checkpoint"].name,
                            info["n0"], run_dir=dst)
    return Path(rdk.input).resolve()


def run_bench_engines(out, steps: int = 3000, repeats: int = 5, ranks=(1, 2), say=print,
                      progress: bool = True, slab: float | None = None) -> dict:
    """Measure both engines on the bench scene; writes the report under ``out/engines``.

    ``slab``: the slab length [m] (default: bench dem's 12 mm, ~6,750 grains; 0.004 is
    demo-drum's 4 mm slab, ~2,250 grains, for a machine too busy for the large one)."""
    from continuum.tools.errors import InputError
    from harness.bench.dem import bench_spec
    from harness.dem import lammps
    ranks = [int(n) for n in ranks]
    if not ranks or min(ranks) < 1:
        raise InputError("--ranks", ranks, "rank counts >= 1, comma separated")
    out = Path(out).absolute() / "engines"
    out.mkdir(parents=True, exist_ok=True)
    spec, steps = bench_spec(int(steps))
    if slab is not None:
        from continuum.tools.errors import check_range
        spec = spec.replace(**{"scene.length": check_range("--slab-mm", slab * 1e3, 2.0,
                                                           100.0, unit="mm") * 1e-3})
    infos, engines = {}, {}
    for e in ENGINES:
        say(f"bench dem --engine both: preparing {spec.name} on {e} (cached in "
            f"{out / f'prep-{e}'}) ...")
        t0 = time.monotonic()
        infos[e] = _prepare(e, spec, out, progress=progress)
        engines[e] = lammps.find_engine(e)
        say(f"  {e}: {infos[e]['grains']} grains, prepared in {time.monotonic() - t0:.0f} s")
    times = {(e, n): [] for e in ENGINES for n in ranks}
    for rep in range(int(repeats)):
        for n in ranks:
            for e in ENGINES:
                d = out / "cases" / f"{e}-np{n}"
                inp = _case(e, spec, infos[e], d)
                t0 = time.monotonic()
                rc = engines[e].run_bare(inp, d, n, log_file=f"log.bare.{e}")
                dt = time.monotonic() - t0
                if rc != 0:
                    raise RuntimeError(f"bare {e} failed in {d} (rc {rc})")
                times[(e, n)].append(dt)
                say(f"  repeat {rep + 1}, {n} rank(s), {e}: {dt:.2f} s")
    rows = []
    for n in ranks:
        row = {"ranks": n, "steps": steps}
        for e in ENGINES:
            med = statistics.median(times[(e, n)])
            row[e] = {"wall_s": med, "all_s": times[(e, n)], "grains": infos[e]["grains"],
                      "particle_steps_per_s": infos[e]["grains"] * steps / med}
        pairs = [b / a for a, b in zip(times[("liggghts", n)], times[("lammps", n)])]
        row["lammps_over_liggghts_wall"] = row["lammps"]["wall_s"] / row["liggghts"]["wall_s"]
        row["lammps_over_liggghts_wall_pairs"] = statistics.median(pairs)
        row["lammps_over_liggghts_particle_steps"] = (
            row["lammps"]["particle_steps_per_s"] / row["liggghts"]["particle_steps_per_s"])
        rows.append(row)
    summary = {"bench": "dem-engines",
               "case": f"drum slab R=5cm L={spec.slab_length * 1e3:g}mm d=2mm fill 0.5",
               "steps": steps, "dt": spec.dt, "repeats": int(repeats),
               "engine_versions": {e: infos[e]["engine_version"] for e in ENGINES},
               "grains": {e: infos[e]["grains"] for e in ENGINES},
               "load_average": list(os.getloadavg()), "cpus": os.cpu_count(),
               "differences": "LIGGGHTS wall: 120-gon STL mesh, binary dumps; LAMMPS wall: "
                              "smooth cylinder region, %.17g text dumps",
               "rows": rows}
    write_json(out / "bench_dem_engines.json", summary)
    _markdown(out / "BENCH_DEM_ENGINES.md", summary)
    _plot(out / "bench_dem_engines.png", summary)
    return json_safe(summary)


def _markdown(path: Path, s: dict) -> None:
    v = s["engine_versions"]
    lines = ["# drumrheo bench dem --engine both\n",
             f"{s['case']}: {s['grains']['liggghts']} (LIGGGHTS) / {s['grains']['lammps']} "
             f"(LAMMPS) grains, {s['steps']} record steps of dt = {s['dt']:.4g} s from each "
             f"engine's record-start checkpoint, dumps on. LIGGGHTS {v['liggghts']}, LAMMPS "
             f"{v['lammps']}. Medians of {s['repeats']} alternating repeats; load average "
             f"{', '.join(f'{x:.1f}' for x in s['load_average'])} on {s['cpus']} CPUs. "
             f"{s['differences']}.\n",
             "| ranks | LIGGGHTS [s] | LAMMPS [s] | LIGGGHTS particle-steps/s "
             "| LAMMPS particle-steps/s | LAMMPS / LIGGGHTS wall (medians) "
             "| median of pair ratios |", "|---:|---:|---:|---:|---:|---:|---:|"]
    for r in s["rows"]:
        lines.append(f"| {r['ranks']} | {r['liggghts']['wall_s']:.2f} | "
                     f"{r['lammps']['wall_s']:.2f} | "
                     f"{r['liggghts']['particle_steps_per_s']:.3g} | "
                     f"{r['lammps']['particle_steps_per_s']:.3g} | "
                     f"{r['lammps_over_liggghts_wall']:.3f} | "
                     f"{r['lammps_over_liggghts_wall_pairs']:.3f} |")
    atomic_write_text(path, "\n".join(lines) + "\n")


def _plot(path: Path, s: dict) -> None:
    from continuum.tools.figures import pyplot
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    w = 0.38
    xs = range(len(s["rows"]))
    for k, e in enumerate(ENGINES):
        ax.bar([x + (k - 0.5) * w for x in xs],
               [r[e]["particle_steps_per_s"] / 1e6 for r in s["rows"]], w, label=e)
    ax.set_xticks(list(xs), [f"{r['ranks']} rank(s)" for r in s["rows"]])
    ax.set_ylabel("M particle-steps / s (median)")
    ax.set_title(f"same spec, both engines ({s['steps']} steps)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_png(fig, path)
