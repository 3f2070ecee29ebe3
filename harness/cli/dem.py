"""``drumrheo deck | run | sweep`` and ``drumrheo bench dem``.

    drumrheo deck SPEC.toml --out DIR
    drumrheo run SPEC.toml [--np N] [--runs-dir DIR] [--name NAME] [--json]
    drumrheo sweep SWEEP.toml [--executor local|dask|slurm] [--jobs J] [--np N]
                   [--scheduler ADDRESS] [--dask-cluster local|slurm] [--partition P]
                   [--time-limit T] [--cores-per-run C] [--account A] [--requeue R]
                   [--runs-dir DIR] [--json] [--plan [--bench-json FILE]]
    drumrheo bench dem [--json] [--repeats R]

Every spec is loaded and validated before any engine starts: a bad spec exits 2 with the
InputError message (harness.cli prints it).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path


def register(subparsers, bench_subparsers) -> None:
    p = subparsers.add_parser("deck", help="render a spec into a LIGGGHTS deck (no run)")
    p.add_argument("spec", type=Path, help="SPEC.toml")
    p.add_argument("--out", type=Path, required=True, help="folder for the deck")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--engine", choices=("liggghts", "lammps"), default="liggghts",
                   help="deck for this engine (default liggghts)")
    p.set_defaults(func=cmd_deck)

    p = subparsers.add_parser("run", help="run a spec with LIGGGHTS into runs/<name>/")
    p.add_argument("spec", type=Path, help="SPEC.toml")
    p.add_argument("--np", type=int, default=1, help="MPI ranks (default 1)")
    p.add_argument("--runs-dir", type=Path, default=Path("runs"), help="default runs/")
    p.add_argument("--name", default=None, help="run folder name (default: spec name-digest)")
    p.add_argument("--json", action="store_true", help="print the final status as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--engine", choices=("liggghts", "lammps"), default="liggghts",
                   help="DEM engine (default liggghts); lammps runs the same spec with the "
                        "LAMMPS decks into runs/<name>-lammps-<digest>/")
    p.set_defaults(func=cmd_run)

    p = subparsers.add_parser("repair", help="rebuild a run's status.json from what is on disk "
                              "(or say, exit 3, what cannot be recovered)")
    p.add_argument("run", type=Path, metavar="RUN_DIR", help="a run folder")
    p.add_argument("--json", action="store_true", help="print the status as JSON")
    p.set_defaults(func=cmd_repair)

    p = subparsers.add_parser("soak", help="hold a sweep under random kills (engines, "
                              "workers, the driver), let it finish, check it against an "
                              "undisturbed sweep")
    p.add_argument("sweep", type=Path, help="SWEEP.toml (tiny points)")
    p.add_argument("--executor", choices=("local", "slurm"), default="local",
                   help="local pool or a Slurm job array (default local)")
    p.add_argument("--local-slurm", action="store_true",
                   help="slurm: start a single-node Slurm in a temporary folder for the soak "
                        "(root; harness.dem.localslurm)")
    p.add_argument("--jobs", "-j", type=int, default=2, help="points side by side (default 2)")
    p.add_argument("--minutes", type=float, default=10.0,
                   help="length of the fault phase (default 10)")
    p.add_argument("--every", type=float, nargs=2, default=[10.0, 30.0], metavar=("LO", "HI"),
                   help="seconds between kills, uniform in [LO, HI] (default 10 30)")
    p.add_argument("--max-kills", type=int, default=None,
                   help="end the fault phase after this many kills (a short soak)")
    p.add_argument("--kinds", default="engine,worker,driver",
                   help="what may be killed, comma-separated (default engine,worker,driver)")
    p.add_argument("--seed", type=int, default=0, help="seed of the kill times and targets")
    p.add_argument("--requeue", type=int, default=3,
                   help="per driver: restarts of a point that ended not done (default 3)")
    p.add_argument("--runs-dir", type=Path, default=Path("runs/soak"),
                   help="the disturbed sweep's runs folder (default runs/soak)")
    p.add_argument("--reference", type=Path, default=None,
                   help="runs folder of the undisturbed sweep (default RUNS_DIR-ref; run "
                        "there first if not done)")
    p.add_argument("--out", type=Path, default=None, help="write the report (JSON) here")
    p.add_argument("--summary", type=Path, default=None, metavar="FILE",
                   help="add the report to a campaign summary.json (soaks[executor])")
    p.add_argument("--readme", type=Path, nargs="*", default=[], metavar="README",
                   help="with --summary: rewrite the soak table in these READMEs")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=cmd_soak)

    p = subparsers.add_parser("sweep", help="run a grid of specs (SWEEP.toml), resumable")
    p.add_argument("sweep", type=Path, help="SWEEP.toml")
    p.add_argument("--jobs", "-j", type=int, default=None,
                   help="local: runs side by side; dask: workers to start (default 1)")
    p.add_argument("--np", "--ranks", dest="np", type=int, default=None,
                   help="MPI ranks per run (default 1)")
    p.add_argument("--runs-dir", type=Path, default=Path("runs"), help="default runs/")
    p.add_argument("--json", action="store_true", help="one JSON object per run + summary")
    p.add_argument("--executor", choices=("local", "dask", "slurm"), default=None,
                   help="how points are launched (default local; or [executor] kind)")
    p.add_argument("--scheduler", default=None,
                   help="dask: address of an existing scheduler (default: start a cluster)")
    p.add_argument("--dask-cluster", choices=("local", "slurm"), default=None,
                   help="dask without --scheduler: LocalCluster or dask-jobqueue SLURMCluster")
    p.add_argument("--partition", default=None, help="slurm: partition")
    p.add_argument("--time-limit", default=None, help="slurm: time limit per run (HH:MM:SS)")
    p.add_argument("--cores-per-run", type=int, default=None,
                   help="slurm/dask-on-slurm: cores per run (default: ranks)")
    p.add_argument("--account", default=None, help="slurm: account")
    p.add_argument("--requeue", type=int, default=None,
                   help="resubmissions of a point that ended not done (default 1)")
    p.add_argument("--mpi-launcher", choices=("mpirun", "srun"), default=None,
                   help="slurm: how ranks > 1 start inside an array task (default mpirun)")
    p.add_argument("--plan", action="store_true",
                   help="print the CPU-hours per point and in all (measured throughput); "
                        "run nothing")
    p.add_argument("--bench-json", type=Path, default=None,
                   help="--plan: the bench dem report to take the throughput from "
                        "(default runs/bench/dem/bench_dem.json)")
    p.add_argument("--engine", choices=("liggghts", "lammps"), default="liggghts",
                   help="DEM engine (default liggghts; lammps runs into <sweep>-lammps/)")
    p.set_defaults(func=cmd_sweep)

    p = subparsers.add_parser("crosscheck", help="the same spec on LIGGGHTS and LAMMPS: "
                                                 "profiles, I, delta_phi with 95 %% CIs")
    p.add_argument("--liggghts", nargs="+", type=Path, required=True, metavar="RUN_DIR",
                   help="finished LIGGGHTS run folders (seeds of one spec)")
    p.add_argument("--lammps", nargs="+", type=Path, required=True, metavar="RUN_DIR",
                   help="finished LAMMPS run folders of the same spec")
    p.add_argument("--out", type=Path, required=True, help="folder for NAME.json + NAME.png")
    p.add_argument("--name", default="crosscheck", help="report name (default crosscheck)")
    p.add_argument("--skip", type=float, default=1.0,
                   help="layer: seconds of the record before the top-layer delta_phi (switch-on; "
                        "default 1)")
    p.add_argument("--blocks", type=int, default=4, help="time blocks per run (default 4)")
    p.add_argument("--json", action="store_true", help="one JSON summary line")
    p.set_defaults(func=cmd_crosscheck)

    b = bench_subparsers.add_parser("dem", help="DEM particle-steps/s at 1 and 2 ranks; "
                                                 "drumrheo overhead over a bare engine run")
    b.add_argument("--json", action="store_true", help="one JSON summary object")
    b.add_argument("--repeats", type=int, default=5, help="repeats per case (median)")
    b.add_argument("--steps", type=int, default=3000, help="engine steps per case")
    b.add_argument("--out", type=Path, default=Path("runs/bench/dem"))
    b.add_argument("--engine", choices=("liggghts", "both"), default="liggghts",
                   help="liggghts: speed and drumrheo's overhead (default); both: LIGGGHTS "
                        "and LAMMPS side by side on the same scene (runs/bench/dem/engines/)")
    b.add_argument("--slab-mm", type=float, default=None,
                   help="with --engine both: slab length [mm] (default 12, ~6,750 grains)")
    b.add_argument("--ranks", default="1,2",
                   help="with --engine both: rank counts, comma separated (default 1,2)")
    b.add_argument("--profile", action="store_true",
                   help="where a step's time goes per scene (drum, layer) beside the engine's "
                        "own granular benchmark (the chute), each deck feature changed alone "
                        "(runs/bench/dem/profile/; --json: one object per scene)")
    b.add_argument("--binary", default=None, metavar="LIGGGHTS",
                   help="with --profile: another build of LIGGGHTS, run on the unchanged decks "
                        "as one more variant per scene (its speed-up beside the others)")
    b.set_defaults(func=cmd_bench)


def _load(path: Path):
    from harness.dem.spec import load_spec
    return load_spec(path)


def cmd_deck(args) -> int:
    from harness.dem import deck as deckmod
    from harness.cli import emit_json
    spec = _load(args.spec)
    if getattr(args, "engine", "liggghts") == "lammps":
        from harness.dem import lammps as deckmod            # noqa: F811 (same interface)
        deckmod.check_supported(spec)
    args.out.mkdir(parents=True, exist_ok=True)
    rdk = deckmod.render_deck(spec, args.out)
    info = {"spec": str(args.spec), "digest": spec.digest(), "out": str(args.out),
            "input": str(rdk.input), "geometry": str(rdk.geometry),
            "mesh": str(rdk.geometry) if spec.scene.kind == "drum" else "",
            "max_steps": getattr(rdk, "max_steps", None),
            "phase_reference": getattr(rdk, "phase_reference", None)}
    if args.json:
        emit_json(info)
    else:
        print(f"deck for {args.spec} (digest {info['digest'][:12]}) in {args.out}")
        print(f"  input: {info['input']}")
        print(f"  geometry: {info['geometry']}")
    return 0


def cmd_repair(args) -> int:
    from harness.cli import emit_json
    from harness.dem.repair import repair
    st = repair(args.run)
    if args.json:
        emit_json(st)
    else:
        how = f" (repaired: {st['repaired_because']})" if st.get("repaired_because") else ""
        print(f"{args.run}: {st['state']}{how}" + (f"; {st['error']}" if st.get("error") else ""))
    return 0


def cmd_soak(args) -> int:
    import contextlib
    import tempfile
    from continuum.tools.io import write_json
    from harness.cli import emit_json
    from harness.dem import sweep as sw
    from harness.dem.soak import SoakConfig, soak
    cfg = SoakConfig(sweep=args.sweep, runs_dir=args.runs_dir, executor=args.executor,
                     jobs=args.jobs, minutes=args.minutes, every=tuple(args.every),
                     seed=args.seed, requeue=args.requeue, reference=args.reference,
                     max_kills=args.max_kills,
                     kinds=tuple(k.strip() for k in args.kinds.split(",") if k.strip()))
    cfg.check()
    sw.load_sweep(args.sweep)                    # every point's spec valid before anything runs
    with contextlib.ExitStack() as stack:
        if args.local_slurm:
            from harness.dem.localslurm import LocalSlurm
            ls = LocalSlurm(Path(stack.enter_context(tempfile.TemporaryDirectory(
                prefix="drumrheo-slurm-"))))
            ls.start()
            stack.callback(ls.stop)
            old = os.environ.get("SLURM_CONF")
            os.environ["SLURM_CONF"] = str(ls.conf)
            stack.callback(lambda: os.environ.__setitem__("SLURM_CONF", old) if old
                           else os.environ.pop("SLURM_CONF", None))
        rep = soak(cfg, progress=not args.json)
    if args.out:
        write_json(args.out, rep, indent=1)
    if args.summary:
        from continuum.tools.io import replace_block
        from harness.dem.soak import BLOCK_END, BLOCK_START, add_to_summary, readme_block
        doc = add_to_summary(args.summary, rep)
        for readme in args.readme:
            replace_block(readme, readme_block(doc), BLOCK_START, BLOCK_END, heading="Soak")
    if args.json:
        emit_json(rep)
    else:
        c = rep["checks"]
        print(f"soak {rep['sweep']} ({rep['executor']}): {rep['kills']} kills "
              f"{rep['kills_by_kind']} over {rep['minutes_under_faults']} min, "
              f"{rep['points']} points, {rep['driver_starts']} driver starts; "
              + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in c.items()))
        for f in rep["failures"]:
            print(f"  {f}", file=sys.stderr)
    return 0 if rep["ok"] else 3


def cmd_run(args) -> int:
    from harness.cli import emit_json
    from harness.dem.runner import check_nprocs, run_spec
    check_nprocs("--np", args.np)
    if args.name is not None:
        from harness.dem.store import check_name
        check_name("--name", args.name)
    from harness.dem import lammps
    spec = _load(args.spec)                     # raises InputError before any engine
    eng = getattr(args, "engine", "liggghts")
    if eng == "lammps":
        lammps.check_supported(spec)
    renderer = lammps.renderer_for(eng)
    engine = lammps.find_engine(eng)
    st = run_spec(spec, args.runs_dir, name=args.name or lammps.default_run_name(spec, eng),
                  nprocs=args.np, renderer=renderer, engine=engine,
                  progress=not args.no_progress and not args.json)
    summary = _summary(args.runs_dir, st)
    if args.json:
        emit_json(summary)
    else:
        print(f"{summary['run_dir']}: {summary['state']}"
              + ("" if st.get("redone", True) else " (finished before; not redone)")
              + f", {summary['n_dumps']} dumps, wall {summary['wall_time_s']:.1f} s")
        if st.get("state") == "failed":
            print(f"  error: {st.get('error')}\n  see {summary['run_dir']}/status.json",
                  file=sys.stderr)
    return 0 if st.get("state") == "done" else 3     # 3: a failed computation


def _summary(runs_dir: Path, st: dict) -> dict:
    return {"run_dir": str(Path(runs_dir) / st.get("name", "")), "state": st.get("state"),
            "spec_digest": st.get("spec_digest"), "engine_version": st.get("engine_version"),
            "np": st.get("np"), "wall_time_s": float(st.get("wall_time_s") or 0.0),
            "n_dumps": int(st.get("n_dumps") or 0), "segments": len(st.get("segments", [])),
            "engine": st.get("engine", "liggghts"),
            "redone": st.get("redone", True), "error": st.get("error")}


def cmd_sweep(args) -> int:
    from harness.cli import emit_json
    from harness.dem import executors as exmod
    from harness.dem import sweep as sw
    from harness.dem.runner import check_nprocs
    if args.np is not None and args.executor in (None, "local"):
        check_nprocs("--np", args.np)     # local runs: no more ranks than this machine's cores
    swp = sw.load_sweep(args.sweep)               # validates every run's spec first
    opts = exmod.executor_options(
        swp.executor, kind=args.executor, jobs=args.jobs, ranks=args.np,
        scheduler=args.scheduler, dask_cluster=args.dask_cluster, partition=args.partition,
        time_limit=args.time_limit, cores_per_run=args.cores_per_run, account=args.account,
        requeue=args.requeue, mpi_launcher=args.mpi_launcher)
    if args.plan:
        return _print_plan(swp, opts, args)
    eng = getattr(args, "engine", "liggghts")
    root = swp.name if eng == "liggghts" else f"{swp.name}-{eng}"
    ex = exmod.make_executor(opts, Path(args.runs_dir) / root)
    res = sw.run_sweep(swp, args.runs_dir, jobs=opts.jobs, nprocs=opts.ranks, executor=ex,
                       progress=not args.json, engine=eng)
    if args.json:
        for r in res["runs"]:
            emit_json(r)
        emit_json({k: v for k, v in res.items() if k != "runs"})
    else:
        for r in res["runs"]:
            print(f"{r['name']:40s} {r['state']:8s} {r['action']}")
        print(f"sweep {res['sweep']}: {res['n_done']}/{res['n_runs']} done, "
              f"{res['n_ran']} ran now, {res['n_skipped']} finished before")
    return 0 if res["n_done"] == res["n_runs"] else 3


def _print_plan(swp, opts, args) -> int:
    from harness.cli import emit_json
    from harness.bench.plan import plan_sweep
    plan = plan_sweep(swp, ranks=opts.ranks, cores=opts.cores, runs_dir=args.runs_dir,
                      bench_json=args.bench_json,
                      say=lambda m: print(m, file=sys.stderr))
    if args.json:
        for r in plan["points"]:
            emit_json(r)
        emit_json({k: v for k, v in plan.items() if k != "points"})
        return 0
    print(f"plan of sweep {swp.name}: {len(plan['points'])} points, {opts.ranks} rank(s) "
          f"each, executor {opts.kind}")
    print(f"  throughput {plan['particle_steps_per_s']:.3g} particle-steps/s per run "
          f"({plan['throughput_source']})")
    print(f"  {'point':40s} {'grains':>7s} {'steps':>9s} {'CPU-h':>8s} {'wall-h':>8s}")
    for r in plan["points"]:
        print(f"  {r['name']:40s} {r['grains']:7d} {r['steps']:9d} {r['cpu_hours']:8.4f} "
              f"{r['wall_hours']:8.4f}")
    print(f"  total: {plan['cpu_hours']:.4f} CPU-hours ({plan['cpu_hours_max']:.4f} if every "
          f"spin-up runs to its maximum), {plan['todo_cpu_hours']:.4f} still to run")


def cmd_crosscheck(args) -> int:
    from continuum.tools.errors import InputError
    from harness.report import crosscheck as xc
    from harness.dem.store import RunDir
    for p in [*args.liggghts, *args.lammps]:
        if not RunDir(p).is_done():
            raise InputError("RUN_DIR", str(p), "a finished run folder (status done, results.h5)")
    res = xc.crosscheck(args.liggghts, args.lammps, blocks=args.blocks, skip=args.skip)
    data = xc.write_report(res, args.out, args.name)
    if args.json:
        from harness.cli import emit_json
        emit_json({"report": str(args.out / f"{args.name}.json"), "scene": data["scene"],
                   "all_agree": data["all_agree"],
                   "agree": {k: v.get("agree") if k != "profile" else
                             f"{v['n_agree']}/{v['n_bins']}"
                             for k, v in data["quantities"].items()}})
        return 0
    print(f"{data['scene']}: LIGGGHTS vs LAMMPS, 95 % intervals ({args.blocks} blocks a run)")
    for k, v in data["quantities"].items():
        if k == "profile":
            print(f"  u(depth): {v['n_agree']}/{v['n_bins']} bins agree, max |diff| "
                  f"{v['max_abs_difference']:.4f} m/s")
            continue
        print(f"  {k:22s} {v['a']['mean']:10.4g} +- {v['a']['half_width']:<9.3g} "
              f"{v['b']['mean']:10.4g} +- {v['b']['half_width']:<9.3g} "
              f"{'agree' if v['agree'] else 'DIFFER' if v['agree'] is False else '?'}")
    print(f"report: {args.out / (args.name + '.json')}, figure {args.out / data['figure']}")
    return 0


def cmd_bench(args) -> int:
    say = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    if getattr(args, "profile", False):
        if args.engine != "liggghts":
            from continuum.tools.errors import InputError
            raise InputError("--engine", args.engine, "liggghts with --profile")
        if args.binary is not None:
            import os
            from continuum.tools.errors import InputError
            if not (os.path.isfile(args.binary) and os.access(args.binary, os.X_OK)):
                raise InputError("--binary", args.binary, "an executable LIGGGHTS binary")
        from harness.bench.dem_profile import run_profile
        s = run_profile(args.out, steps=args.steps, repeats=args.repeats, say=say,
                        binary=args.binary)
        if args.json:
            from harness.cli import emit_json
            for row in s["scenes"]:
                emit_json(row)
        else:
            print((Path(args.out) / "profile" / "BENCH_DEM_PROFILE.md").read_text())
        return 0
    if getattr(args, "binary", None) is not None:
        from continuum.tools.errors import InputError
        raise InputError("--binary", args.binary, "only with --profile")
    if getattr(args, "engine", "liggghts") == "both":
        from harness.bench.dem_engines import run_bench_engines
        ranks = [int(x) for x in str(args.ranks).split(",") if x.strip()]
        s = run_bench_engines(args.out, steps=args.steps, repeats=args.repeats, ranks=ranks,
                              say=say, progress=not args.json,
                              slab=None if args.slab_mm is None else args.slab_mm * 1e-3)
        if args.json:
            from harness.cli import emit_json
            emit_json(s)
        else:
            print((Path(args.out) / "engines" / "BENCH_DEM_ENGINES.md").read_text())
        return 0
    from harness.bench.dem import run_bench
    s = run_bench(args.out, steps=args.steps, repeats=args.repeats, say=say)
    if args.json:
        from harness.cli import emit_json
        emit_json({k: v for k, v in s.items() if k != "rows"})
    else:
        print((Path(args.out) / "BENCH_DEM.md").read_text())
    return 0
