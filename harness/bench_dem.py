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
"""
from __future__ import annotations

import json
import os
import shutil
import statistics
import sys
import time
from pathlib import Path

BENCH_SPEC = {
    "name": "bench-drum-slab",
    "scene.length": 0.012,             # 6 d: the deck splits 2 ranks along x (facts)
    "schedule.fill_chunk": 0.1, "schedule.fill_max_chunks": 12,
    "schedule.settle": 0.05, "schedule.spinup_chunk": 0.05,
    "schedule.spinup_min_chunks": 1, "schedule.spinup_max_chunks": 1,
    "output.checkpoint_interval": 10.0,
}


def bench_spec(steps: int):
    from harness.spec import load_spec
    repo = Path(__file__).resolve().parents[1]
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


def main(args) -> int:
    from harness import deck as deckmod
    from harness.cli import emit_json
    from harness.engine import Engine
    from harness.runner import run_spec
    from harness.store import RunDir, load_results

    out = Path(args.out).absolute()
    out.mkdir(parents=True, exist_ok=True)
    spec, steps = bench_spec(int(args.steps))
    engine = Engine.find()
    say = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    say(f"bench dem: preparing {spec.name} (cached in {out / 'prep'}) ...")
    t0 = time.monotonic()
    st = run_spec(spec, out / "prep", name=f"slab-{spec.digest()[:8]}", progress=not args.json)
    if st.get("state") != "done":
        raise RuntimeError(f"bench preparation failed: {st.get('error')}")
    prep = out / "prep" / f"slab-{spec.digest()[:8]}"
    n0 = int(st["markers"]["oscillation_start_step"])
    ck = next(p for s, p in RunDir(prep).checkpoints() if s == n0 and "record" in p.name)
    res = load_results(prep)
    natoms = int(len(res.dump(0)["id"]))
    law_err = float(abs(res.drum_measured - res.drum_displacement).max())
    say(f"  prepared in {time.monotonic() - t0:.0f} s: {natoms} grains, record {steps} steps")

    cases = out / "cases"
    times = {(np_, kind): [] for np_ in (1, 2) for kind in ("bare", "drumrheo")}
    driver = {1: [], 2: []}
    for rep in range(int(args.repeats)):
        for np_ in (1, 2):
            # bare engine on the same resume deck
            bdir = cases / f"np{np_}-bare"
            _copy_case(prep, bdir, ck, with_segments=False)
            rdk = deckmod.render_resume(spec, bdir / "deck", (bdir / "restart" / ck.name),
                                        n0, run_dir=bdir)
            tb = time.monotonic()
            rc = engine.run_bare(Path(rdk.input).resolve(), bdir, np_)
            tb = time.monotonic() - tb
            if rc != 0:
                raise RuntimeError(f"bare engine failed in {bdir} (rc {rc})")
            # drumrheo resuming the same checkpoint
            ddir = cases / f"np{np_}-drumrheo"
            _copy_case(prep, ddir, ck, with_segments=True)
            RunDir(ddir).write_status(state="running", spec_digest=spec.digest(),
                                      markers=st["markers"], segments=[])
            td = time.monotonic()
            s2 = run_spec(spec, cases, name=ddir.name, nprocs=np_, progress=False)
            td = time.monotonic() - td
            if s2.get("state") != "done":
                raise RuntimeError(f"drumrheo run failed in {ddir}: {s2.get('error')}")
            driver[np_].append(s2.get("driver_s", {}))
            times[(np_, "bare")].append(tb)
            times[(np_, "drumrheo")].append(td)
            say(f"  repeat {rep + 1}, {np_} rank(s): bare {tb:.2f} s, drumrheo {td:.2f} s")

    load = os.getloadavg()
    rows = []
    for np_ in (1, 2):
        b = statistics.median(times[(np_, "bare")])
        d = statistics.median(times[(np_, "drumrheo")])
        ratios = [x / y for x, y in zip(times[(np_, "drumrheo")], times[(np_, "bare")])]
        rows.append({"ranks": np_, "grains": natoms, "steps": steps,
                     "bare_wall_s": b, "drumrheo_wall_s": d,
                     "particle_steps_per_s": natoms * steps / b,
                     "overhead_ratio": d / b, "overhead_ratio_median_of_pairs":
                         statistics.median(ratios),
                     "driver_before_engine_s": statistics.median(
                         x.get("before_engine", float("nan")) for x in driver[np_]),
                     "driver_after_engine_s": statistics.median(
                         x.get("after_engine", float("nan")) for x in driver[np_]),
                     "bare_all_s": times[(np_, "bare")],
                     "drumrheo_all_s": times[(np_, "drumrheo")]})
    summary = {
        "bench": "dem", "case": "drum slab R=5cm L=12mm d=2mm fill 0.5 (demo-drum grains)",
        "grains": natoms, "steps": steps, "dt": spec.dt, "repeats": int(args.repeats),
        "dt_over_rayleigh": st["timestep_check"].get("dt_over_rayleigh_max"),
        "drum_law_vs_engine_max_m": law_err,
        "particle_steps_per_s_1rank": rows[0]["particle_steps_per_s"],
        "particle_steps_per_s_2ranks": rows[1]["particle_steps_per_s"],
        "speedup_2ranks": rows[1]["particle_steps_per_s"] / rows[0]["particle_steps_per_s"],
        "overhead_ratio_1rank": rows[0]["overhead_ratio"],
        "overhead_ratio_2ranks": rows[1]["overhead_ratio"],
        "overhead_target": 1.02,
        "load_average": list(load), "cpus": os.cpu_count(),
        "note": "medians of interleaved repeats; the machine is shared with other jobs "
                "(load average above): absolute speeds are lower bounds",
        "engine_version": st.get("engine_version"), "rows": rows,
    }
    (out / "bench_dem.json").write_text(json.dumps(summary, indent=2) + "\n")
    _markdown(out / "BENCH_DEM.md", summary)
    _plot(out / "bench_dem.png", summary)
    if args.json:
        emit_json({k: v for k, v in summary.items() if k != "rows"})
    else:
        print((out / "BENCH_DEM.md").read_text())
    return 0


def _markdown(path: Path, s: dict) -> None:
    lines = [f"# drumrheo bench dem\n",
             f"{s['case']}: {s['grains']} grains, {s['steps']} steps of dt = {s['dt']:.4g} s "
             f"(dt/t_Rayleigh = {s['dt_over_rayleigh']}), dumps at 500 fps; "
             f"drum law vs engine mesh: max {s['drum_law_vs_engine_max_m']:.2e} m. "
             f"Medians of {s['repeats']} interleaved repeats. Shared machine: load average "
             f"{', '.join(f'{x:.1f}' for x in s['load_average'])} on {s['cpus']} CPUs.\n",
             "| ranks | bare liggghts [s] | drumrheo [s] | drumrheo / bare | particle-steps/s "
             "| drumrheo before / after the engine [s] |",
             "|---:|---:|---:|---:|---:|---:|"]
    for r in s["rows"]:
        lines.append(f"| {r['ranks']} | {r['bare_wall_s']:.2f} | {r['drumrheo_wall_s']:.2f} | "
                     f"{r['overhead_ratio']:.3f} | {r['particle_steps_per_s']:.3g} | "
                     f"{r['driver_before_engine_s']:.2f} / {r['driver_after_engine_s']:.2f} |")
    lines.append(f"\n2-rank speed-up: {s['speedup_2ranks']:.2f}; overhead target <= "
                 f"{s['overhead_target']}.\n")
    path.write_text("\n".join(lines) + "\n")


def _plot(path: Path, s: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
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
    fig.savefig(path, dpi=110)
    plt.close(fig)
