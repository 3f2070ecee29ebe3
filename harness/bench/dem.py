"""``drumrheo bench dem``: LIGGGHTS speed on the drum slab, and drumrheo's overhead.

The case is the paper's drum (R = 5 cm, 2 mm glass beads, fill 0.5) in a 12 mm periodic
slab (~6,750 beads, demo-drum.toml's grains; 6 d is the thinnest slab the deck splits
along the periodic x axis for 2 ranks) with a short schedule. It is prepared once
with ``drumrheo run`` (fill, settle, one spin-up chunk; cached in
``runs/bench/dem/prep/``); every measurement then runs the same record phase of
``--steps`` steps from the record-start checkpoint, with the deck's dumps (500 fps) on:

* bare: ``liggghts -in deck/in.resume.liggghts`` (``mpirun -np 2`` for 2 ranks; the deck
  says ``processors * 1 1``: the 2 ranks split the periodic x axis), screen to a file;
* drumrheo: the runner resuming the same checkpoint with the same deck (engine on a pty,
  dumps converted to results.h5 while it runs, status, log, finalize).

Cases are interleaved (bare, drumrheo, bare, drumrheo, ...) for 1 and 2 ranks, ``--repeats``
times; the figures are medians. Particle-steps/s = grains x steps / bare wall time.
Writes runs/bench/dem/bench_dem.json, BENCH_DEM.md, bench_dem.png. The machine may be
shared: the load average is recorded next to the timings.

Conversion costs, side by side on the run's own dumps (``conversion_costs``): the binary
``dump custom`` the decks write vs the same snapshots as ``%.17g`` text (written here from
the binary values, the deck's former text format) read three ways (drumrheo's numpy block
parser, ``np.loadtxt``, pandas' C parser), all checked bitwise against the binary values;
the mesh STL; one HDF5 append per dump vs one batch.
"""
from __future__ import annotations

import os
import shutil
import statistics
import time
from pathlib import Path

from continuum.tools.io import save_png, write_json

BENCH_SPEC = {
    "name": "bench-drum-slab",
    "scene.length": 0.012,             # 6 d: the deck splits 2 ranks along x (facts)
    "schedule.fill_chunk": 0.1, "schedule.fill_max_chunks": 12,
    "schedule.settle": 0.05, "schedule.spinup_chunk": 0.05,
    "schedule.spinup_min_chunks": 1, "schedule.spinup_max_chunks": 1,
    "output.checkpoint_interval": 10.0,
}


def bench_spec(steps: int):
    from harness.dem.spec import load_spec
    repo = Path(__file__).resolve().parents[2]
    base = load_spec(repo / "dem_inputs" / "examples" / "demo-drum.toml")
    dt = base.dt
    # record = steps * dt, commensurate with the 500 fps dumps
    per = base.dump_every
    steps = max(per, int(round(steps / per)) * per)
    return base.replace(**BENCH_SPEC, **{"schedule.record": steps * dt}), steps


def _copy_case(prep: Path, dst: Path, ck: Path, with_segments: bool) -> None:
    if dst.exists():
        shutil.rmtree(dst)
    (dst / "restart").mkdir(parents=True)
    shutil.copytree(prep / "deck", dst / "deck")
    shutil.copy2(ck, dst / "restart" / ck.name)
    shutil.copy2(prep / "spec.toml", dst / "spec.toml")
    if with_segments:
        (dst / "segments").mkdir()
        shutil.copy2(prep / "segments" / "screen.0.txt", dst / "segments" / "screen.0.txt")


def run_bench(out, steps: int = 3000, repeats: int = 5, say=print) -> dict:
    """Prepare the bench slab (cached), time bare engine and drumrheo side by side at 1 and 2
    ranks, measure the dump parsers; write bench_dem.json, BENCH_DEM.md and bench_dem.png."""
    out = Path(out).absolute()
    out.mkdir(parents=True, exist_ok=True)
    spec, steps = bench_spec(int(steps))
    prep, st, ck, natoms, law_err = _prepare(spec, steps, out, say)
    times, driver = _time_cases(spec, prep, st, ck, out / "cases", int(repeats), say)
    say("  conversion costs (parsers side by side) ...")
    conv = conversion_costs(out / "cases" / "np1-drumrheo", out / "parse")
    rows = [_row(np_, natoms, steps, times, driver) for np_ in (1, 2)]
    summary = {
        "bench": "dem", "case": "drum slab R=5cm L=12mm d=2mm fill 0.5 (demo-drum grains)",
        "grains": natoms, "steps": steps, "dt": spec.dt, "repeats": int(repeats),
        "dt_over_rayleigh": st["timestep_check"].get("dt_over_rayleigh_max"),
        "drum_law_vs_engine_max_m": law_err,
        "particle_steps_per_s_1rank": rows[0]["particle_steps_per_s"],
        "particle_steps_per_s_2ranks": rows[1]["particle_steps_per_s"],
        "speedup_2ranks": rows[1]["particle_steps_per_s"] / rows[0]["particle_steps_per_s"],
        "overhead_target": 1.02,
        "load_average": list(os.getloadavg()), "cpus": os.cpu_count(),
        "note": "medians of interleaved repeats; the machine is shared with other jobs "
                "(load average above): absolute speeds are lower bounds",
        "engine_version": st.get("engine_version"), "rows": rows,
        "conversion_ms_per_dump": conv,
    }
    for r, tag in zip(rows, ("1rank", "2ranks")):
        summary[f"overhead_ratio_{tag}"] = r["overhead_ratio"]
        summary[f"overhead_ratio_pairs_{tag}"] = r["overhead_ratio_median_of_pairs"]
        summary[f"overhead_ratio_cpu_bound_{tag}"] = r["overhead_ratio_cpu_bound"]
    write_json(out / "bench_dem.json", summary)
    _markdown(out / "BENCH_DEM.md", summary)
    _plot(out / "bench_dem.png", summary)
    return summary


def _prepare(spec, steps, out: Path, say):
    """Run the bench spec once up to its record checkpoint (cached by digest)."""
    from harness.dem.runner import run_spec
    from harness.dem.store import RunDir
    from harness.run import Run
    say(f"bench dem: preparing {spec.name} (cached in {out / 'prep'}) ...")
    t0 = time.monotonic()
    st = run_spec(spec, out / "prep", name=f"slab-{spec.digest()[:8]}", progress=False)
    if st.get("state") != "done":
        raise RuntimeError(f"bench preparation failed: {st.get('error')}")
    prep = out / "prep" / f"slab-{spec.digest()[:8]}"
    n0 = int(st["markers"]["oscillation_start_step"])
    ck = next(p for s, p in RunDir(prep).checkpoints() if s == n0 and "record" in p.name)
    res = Run(prep).results
    natoms = int(len(res.dump(0)["id"]))
    law_err = float(abs(res.drum_measured - res.drum_displacement).max())
    say(f"  prepared in {time.monotonic() - t0:.0f} s: {natoms} grains, record {steps} steps")
    return prep, st, ck, natoms, law_err


def _time_cases(spec, prep: Path, st: dict, ck: Path, cases: Path, repeats: int, say):
    """Interleaved repeats: the bare engine on the resume deck, then drumrheo resuming the same
    checkpoint, at 1 and 2 ranks."""
    from harness.dem import deck as deckmod
    from harness.dem.engine import Engine
    from harness.dem.runner import run_spec
    from harness.dem.store import RunDir
    engine = Engine.find()
    n0 = int(st["markers"]["oscillation_start_step"])
    times = {(np_, kind): [] for np_ in (1, 2) for kind in ("bare", "drumrheo")}
    driver = {1: [], 2: []}
    for rep in range(repeats):
        for np_ in (1, 2):
            bdir = cases / f"np{np_}-bare"
            _copy_case(prep, bdir, ck, with_segments=False)
            rdk = deckmod.render_resume(spec, bdir / "deck", (bdir / "restart" / ck.name),
                                        n0, run_dir=bdir)
            tb = time.monotonic()
            rc = engine.run_bare(Path(rdk.input).resolve(), bdir, np_)
            tb = time.monotonic() - tb
            if rc != 0:
                raise RuntimeError(f"bare engine failed in {bdir} (rc {rc})")
            ddir = cases / f"np{np_}-drumrheo"
            _copy_case(prep, ddir, ck, with_segments=True)
            RunDir(ddir).write_status(state="running", spec_digest=spec.digest(),
                                      markers=st["markers"], segments=[])
            td, cpu0 = time.monotonic(), _self_cpu()
            s2 = run_spec(spec, cases, name=ddir.name, nprocs=np_, progress=False)
            td, cpu = time.monotonic() - td, _self_cpu() - cpu0
            if s2.get("state") != "done":
                raise RuntimeError(f"drumrheo run failed in {ddir}: {s2.get('error')}")
            driver[np_].append(dict(s2.get("driver_s", {}), cpu=cpu))
            times[(np_, "bare")].append(tb)
            times[(np_, "drumrheo")].append(td)
            say(f"  repeat {rep + 1}, {np_} rank(s): bare {tb:.2f} s, drumrheo {td:.2f} s")
    return times, driver


def _row(np_, natoms, steps, times, driver) -> dict:
    b = statistics.median(times[(np_, "bare")])
    d = statistics.median(times[(np_, "drumrheo")])
    ratios = [x / y for x, y in zip(times[(np_, "drumrheo")], times[(np_, "bare")])]
    med = lambda key: statistics.median(x.get(key, float("nan")) for x in driver[np_])  # noqa: E731
    return {"ranks": np_, "grains": natoms, "steps": steps,
            "bare_wall_s": b, "drumrheo_wall_s": d,
            "particle_steps_per_s": natoms * steps / b,
            "overhead_ratio": d / b, "overhead_ratio_median_of_pairs": statistics.median(ratios),
            "driver_before_engine_s": med("before_engine"),
            "driver_after_engine_s": med("after_engine"),
            "driver_cpu_s": med("cpu"),
            # contention-robust: drumrheo's own CPU time (all its threads: conversion, pty
            # reader, status) added to the bare wall time
            "overhead_ratio_cpu_bound": 1.0 + med("cpu") / b,
            "bare_all_s": times[(np_, "bare")], "drumrheo_all_s": times[(np_, "drumrheo")]}


def _self_cpu() -> float:
    """CPU seconds (user + system) of this process, all threads (not the engine's)."""
    import resource
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _markdown(path: Path, s: dict) -> None:
    lines = ["# drumrheo bench dem\n",
             f"{s['case']}: {s['grains']} grains, {s['steps']} steps of dt = {s['dt']:.4g} s "
             f"(dt/t_Rayleigh = {s['dt_over_rayleigh']}), dumps at 500 fps; "
             f"drum law vs engine mesh: max {s['drum_law_vs_engine_max_m']:.2e} m. "
             f"Medians of {s['repeats']} interleaved repeats. Shared machine: load average "
             f"{', '.join(f'{x:.1f}' for x in s['load_average'])} on {s['cpus']} CPUs.\n",
             "| ranks | bare liggghts [s] | drumrheo [s] | drumrheo / bare (medians) "
             "| median of pair ratios | 1 + driver CPU / bare | particle-steps/s "
             "| drumrheo before / after the engine [s] | driver CPU [s] |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in s["rows"]:
        lines.append(f"| {r['ranks']} | {r['bare_wall_s']:.2f} | {r['drumrheo_wall_s']:.2f} | "
                     f"{r['overhead_ratio']:.3f} | {r['overhead_ratio_median_of_pairs']:.3f} | "
                     f"{r['overhead_ratio_cpu_bound']:.3f} | {r['particle_steps_per_s']:.3g} | "
                     f"{r['driver_before_engine_s']:.2f} / {r['driver_after_engine_s']:.2f} | "
                     f"{r['driver_cpu_s']:.2f} |")
    lines.append(f"\n2-rank speed-up: {s['speedup_2ranks']:.2f}; overhead target <= "
                 f"{s['overhead_target']}.\n")
    c = s.get("conversion_ms_per_dump")
    if c:
        lines += [f"Conversion of one {s['grains']}-grain dump, median of {c['repeats']} reads of "
                  f"{c['dumps']} dumps [ms] (all text readers bitwise equal to the binary):\n",
                  "| step | ms |", "|---|---:|"]
        for k, label in CONVERSION_LABELS:
            lines.append(f"| {label} | {c[k]:.2f} |")
        lines.append("")
    path.write_text("\n".join(lines) + "\n")


def _plot(path: Path, s: dict) -> None:
    from continuum.tools.figures import pyplot
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    r = s["rows"]
    a1.bar([str(x["ranks"]) for x in r], [x["particle_steps_per_s"] / 1e6 for x in r],
           color="tab:blue")
    a1.set_xlabel("MPI ranks (split along x)")
    a1.set_ylabel("M particle-steps / s")
    a1.set_title(f"LIGGGHTS, {s['grains']} grains")
    w = 0.38
    xs = range(len(r))
    a2.bar([x - w / 2 for x in xs], [x["bare_wall_s"] for x in r], w, label="bare liggghts")
    a2.bar([x + w / 2 for x in xs], [x["drumrheo_wall_s"] for x in r], w, label="drumrheo run")
    for x, row in zip(xs, r):
        a2.text(x, max(row["bare_wall_s"], row["drumrheo_wall_s"]) * 1.02,
                f"x{row['overhead_ratio']:.3f}", ha="center", fontsize=9)
    a2.set_xticks(list(xs), [f"{x['ranks']} rank(s)" for x in r])
    a2.set_ylabel("wall time [s] (median)")
    a2.set_title("same deck, side by side")
    a2.legend(fontsize=8)
    fig.tight_layout()
    save_png(fig, path)


CONVERSION_LABELS = (
    ("binary_read_dump", "binary dump custom, harness.dem.dump.read_dump (np.frombuffer)"),
    ("text17_read_dump", "%.17g text, harness.dem.dump.read_dump (pandas C parser block)"),
    ("text17_np_fromstring", "%.17g text, np.fromstring block (the former parser)"),
    ("text17_np_loadtxt", "%.17g text, np.loadtxt(skiprows=9)"),
    ("text17_pandas_c", "%.17g text, pandas.read_csv(engine='c')"),
    ("particles_sort_wrap", "dump.particles (sort by id, periodic wrap)"),
    ("mesh_stl", "dump mesh/stl vertices (regex)"),
    ("h5_append_each", "results.h5: one append + flush per dump"),
    ("h5_append_batch", "results.h5: append_many of all dumps, per dump"),
)


def _text17(snap) -> str:
    """The snapshot as LIGGGHTS' text ``dump custom`` with ``%.17g`` (ids/types %d)."""
    import numpy as np
    cols = snap.columns
    arr = np.column_stack([snap.data[c] for c in cols])
    fmt = " ".join("%d" if c in ("id", "type") else "%.17g" for c in cols)
    b = snap.box
    head = (f"ITEM: TIMESTEP\n{snap.step}\nITEM: NUMBER OF ATOMS\n{len(arr)}\n"
            f"ITEM: BOX BOUNDS pp ff ff\n" + "".join(f"{float(lo)!r} {float(hi)!r}\n" for lo, hi in b) +
            "ITEM: ATOMS " + " ".join(cols) + "\n")
    body = "".join(fmt % tuple(r) + " \n" for r in arr)     # LIGGGHTS ends rows with " "
    return head + body


def conversion_costs(case: Path, scratch: Path, ndumps: int = 8, repeats: int = 5) -> dict:
    """Per-dump conversion costs [ms] on ``case``'s dumps (medians), readers side by side."""
    import numpy as np
    import pandas as pd
    from harness.dem import dump as dumpmod
    from harness.dem.store import ResultsWriter, RunDir
    scratch.mkdir(parents=True, exist_ok=True)
    bins = dumpmod.dump_files(case, "dump/dump.*.bin")[:ndumps]
    meshes = dumpmod.dump_files(case, "dump/mesh.*.stl")[:ndumps]
    if not bins:
        return {}
    texts = []
    for step, p in bins:
        snap = dumpmod.read_dump(p)[0]
        q = scratch / f"dump.{step}.txt"
        q.write_text(_text17(snap))
        texts.append((snap, q))
    names = texts[0][0].columns

    def binary(k):
        return dumpmod.read_dump(bins[k][1])[0]

    def ours(k):
        return dumpmod.read_dump(texts[k][1])[0]

    def fromstring(k):          # drumrheo's former block parser
        text = texts[k][1].read_text()
        body = text.split("\n", 9)[9]
        return np.fromstring(body, dtype=np.float64, sep=" ").reshape(-1, len(names))

    def loadtxt(k):
        return np.loadtxt(texts[k][1], skiprows=9, ndmin=2)

    def pandas_c(k):
        return pd.read_csv(texts[k][1], sep=r"\s+", header=None, skiprows=9, engine="c",
                           dtype=np.float64).to_numpy()

    def as_array(x):
        return np.column_stack([x.data[c] for c in names]) if isinstance(x, dumpmod.Snapshot) else x

    def particles(k):
        return dumpmod.particles(texts[k][0])

    def mesh(k):
        return dumpmod.read_stl_vertices(meshes[k % len(meshes)][1]) if meshes else None

    out: dict = {"dumps": len(bins), "repeats": repeats}
    for key, fn in (("binary_read_dump", binary), ("text17_read_dump", ours),
                    ("text17_np_fromstring", fromstring), ("text17_np_loadtxt", loadtxt),
                    ("text17_pandas_c", pandas_c),
                    ("particles_sort_wrap", particles), ("mesh_stl", mesh)):
        per = []
        for _ in range(repeats):
            for k in range(len(bins)):
                t0 = time.perf_counter()
                r = fn(k)
                per.append(time.perf_counter() - t0)
                if key.startswith("text17") or key == "binary_read_dump":
                    ref = as_array(texts[k][0])
                    if not np.array_equal(as_array(r), ref):
                        raise RuntimeError(f"{key}: dump {bins[k][0]} differs from binary")
        out[key] = 1e3 * statistics.median(per)
    parts = [dumpmod.particles(s) for s, _ in texts]
    for key, batch in (("h5_append_each", False), ("h5_append_batch", True)):
        per = []
        for _ in range(repeats):
            d = scratch / "h5" / key
            shutil.rmtree(d, ignore_errors=True)
            d.mkdir(parents=True)
            w = ResultsWriter(RunDir(d))
            rows = [(s, s * 1e-5, p, 0.0, 0.0, 0.0, 0.0) for s, p in
                    zip(range(1, len(parts) + 1), parts)]
            t0 = time.perf_counter()
            if batch:
                w.append_many(rows)
            else:
                for r in rows:
                    w.append(*r)
            per.append((time.perf_counter() - t0) / len(rows))
            w.close()
        out[key] = 1e3 * statistics.median(per)
    out["binary_speedup_over_text"] = out["text17_read_dump"] / out["binary_read_dump"]
    return out
