"""``drumrheo sweep SWEEP.toml --plan``: CPU-hours per point and in all, before anything runs.

Cost of a point = grains x engine steps / throughput, with

* grains: what the deck inserts (``deck.n_grains``, the count written into the deck);
* steps: the rendered deck's nominal schedule (fill chunks the deck expects, settle, the
  minimum spin-up plus the consecutive checks, record), and its maximum (every spin-up chunk
  used) beside it;
* throughput: particle-steps/s measured by ``drumrheo bench dem`` *with this engine build*
  (the report's ``engine_version`` must equal the banner of the LIGGGHTS found now). With
  no such report the bench is run on the spot (1 repeat, 1,000 steps, its preparation
  cached in ``runs/bench/dem/prep``) and the plan says so. 1 rank uses the 1-rank figure,
  2 ranks the 2-rank figure; more ranks are extrapolated linearly from the 2-rank figure
  (stated in ``throughput_source``).

CPU-hours = wall-hours x cores per run (a rank holds its core even while it waits).
"""
from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Callable

from continuum.tools.errors import InputError

DEFAULT_BENCH = Path("runs/bench/dem/bench_dem.json")


def point_cost(spec) -> dict:
    """Grains and steps (nominal, maximum) of one spec's deck."""
    from harness.dem import deck as deckmod
    with tempfile.TemporaryDirectory(prefix="drumrheo-plan-") as d:
        rdk = deckmod.render_deck(spec, Path(d) / "deck", run_dir=Path(d))
    return {"grains": int(deckmod.n_grains(spec)), "steps": int(rdk.nominal_steps),
            "steps_max": int(rdk.max_steps), "dt": float(spec.dt)}


def throughput(ranks: int, bench_json: Path | None = None, engine_version: str | None = None,
               measure: bool = True, say: Callable[[str], None] = print) -> tuple[float, str]:
    """(particle-steps/s of one run on ``ranks`` ranks, where the figure comes from)."""
    if engine_version is None:
        from harness.dem.engine import Engine
        engine_version = Engine.find().version()
    path = Path(bench_json or DEFAULT_BENCH)
    rep = None
    if path.is_file():
        try:
            rep = json.loads(path.read_text())
        except ValueError:
            rep = None
    if rep is not None and rep.get("engine_version") != engine_version:
        say(f"plan: {path} was measured with {rep.get('engine_version')!r}, "
            f"not this build ({engine_version!r}): not used")
        rep = None
    how = f"bench dem report {path}"
    if rep is None:
        if not measure or bench_json is not None:
            raise InputError("--bench-json", str(path), "a bench dem report of this engine "
                             f"build ({engine_version})", "run `drumrheo bench dem`")
        say("plan: no bench dem report of this engine build; measuring it now "
            "(drumrheo bench dem --repeats 1 --steps 1000; the slab is prepared once, "
            "a few minutes, then cached) ...")
        from harness.bench.dem import run_bench
        rep = run_bench(path.parent, steps=1000, repeats=1, say=say)
        how = f"measured now by bench dem (1 repeat), {path}"
    p1 = float(rep["particle_steps_per_s_1rank"])
    p2 = float(rep["particle_steps_per_s_2ranks"])
    load = rep.get("load_average") or []
    when = (f"{rep.get('grains')} grains, {rep.get('repeats')} repeats, load average "
            f"{load[0]:.1f} on {rep.get('cpus')} cores, " if load else
            f"{rep.get('grains')} grains, {rep.get('repeats')} repeats, ") + engine_version
    if ranks == 1:
        return p1, f"{how}: 1 rank ({when})"
    if ranks == 2:
        return p2, f"{how}: 2 ranks ({when})"
    return p2 * ranks / 2, f"{how}: 2 ranks x {ranks}/2, linear extrapolation ({when})"


def plan_sweep(sweep, ranks: int = 1, cores: int | None = None, runs_dir: str | Path = "runs",
               bench_json: Path | None = None, engine_version: str | None = None,
               measure: bool = True, say: Callable[[str], None] = print) -> dict:
    """CPU-hours of every point of ``sweep`` and in all (points already done counted apart)."""
    from harness.dem.store import RunDir
    cores = int(cores or ranks)
    pss, source = throughput(ranks, bench_json, engine_version, measure, say)
    root = Path(runs_dir) / sweep.name
    pts, todo = [], 0.0
    for r in sweep.runs:
        c = point_cost(r.spec)
        wall_h = c["grains"] * c["steps"] / pss / 3600.0
        row = {"name": r.name, "overrides": r.overrides, **c, "ranks": ranks, "cores": cores,
               "wall_hours": wall_h, "cpu_hours": wall_h * cores,
               "cpu_hours_max": c["grains"] * c["steps_max"] / pss / 3600.0 * cores,
               "done": RunDir(root / r.name).is_done(r.spec.digest())}
        if not row["done"]:
            todo += row["cpu_hours"]
        pts.append(row)
    return {"sweep": sweep.name, "n_points": len(pts), "ranks": ranks, "cores_per_run": cores,
            "particle_steps_per_s": pss, "throughput_source": source,
            "cpu_hours": sum(p["cpu_hours"] for p in pts),
            "cpu_hours_max": sum(p["cpu_hours_max"] for p in pts),
            "todo_cpu_hours": todo, "points": pts}
