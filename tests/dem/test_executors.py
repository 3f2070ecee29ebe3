"""Executor options (CLI and the sweep file's [executor] table), bad input refused before
anything starts, and ``sweep --plan``'s arithmetic against its own inputs."""
from __future__ import annotations

import json

import pytest

from continuum.tools.errors import InputError
from executor_cases import REPO, short_sweep
from harness.dem.executors import ExecutorOptions, executor_options
from harness.dem.sweep import load_sweep

TINY_SWEEP = REPO / "dem_inputs" / "examples" / "tiny-sweep.toml"


def test_cli_wins_over_the_table_and_defaults():
    o = executor_options({"kind": "slurm", "partition": "big", "ranks": 2, "requeue": 3},
                         partition="small", ranks=None, kind=None)
    assert (o.kind, o.partition, o.ranks, o.requeue, o.cores) == ("slurm", "small", 2, 3, 2)
    assert executor_options() == ExecutorOptions()
    assert executor_options(cores_per_run=4, ranks=2).cores == 4


@pytest.mark.parametrize("table,cli,field", [
    ({"kind": "pbs"}, {}, "executor.kind"),
    ({"nonsense": 1}, {}, "executor.nonsense"),
    ({}, {"time_limit": "ten minutes"}, "--time-limit"),
    ({}, {"requeue": -1}, "--requeue"),
    ({"ranks": 0}, {}, "executor.ranks"),
    ({"ranks": 4, "cores_per_run": 2}, {}, "executor.cores_per_run"),
    ({}, {"partition": "a b"}, "--partition"),
    ({}, {"scheduler": "nowhere"}, "--scheduler"),
    ({"poll_s": 0.0}, {}, "executor.poll_s"),
])
def test_bad_options_name_field_value_and_range(table, cli, field):
    with pytest.raises(InputError) as ei:
        executor_options(table, **cli)
    assert ei.value.field == field


def test_tiny_sweep_example_two_points_and_executor_table():
    sw = load_sweep(TINY_SWEEP)
    assert [r.name for r in sw.runs] == ["000-frequency5", "001-frequency8"]
    assert sw.executor["kind"] == "local" and sw.executor["jobs"] == 2
    assert {r.spec.forcing.components[0].frequency for r in sw.runs} == {5.0, 8.0}


def test_bad_executor_table_exits_2_before_any_run(tmp_path, capsys):
    from harness.cli import main
    sw = short_sweep(tmp_path, executor='[executor]\nkind = "slurm"\ntime_limit = "soon"\n')
    rc = main(["sweep", str(sw), "--runs-dir", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert rc == 2 and "executor.time_limit" in err and "soon" in err
    assert "Traceback" not in err and not (tmp_path / "r").exists()
    sw = short_sweep(tmp_path / "ok")
    rc = main(["sweep", str(sw), "--runs-dir", str(tmp_path / "r"), "--executor", "local",
               "--time-limit", "1:00:00", "--requeue", "-2"])
    assert rc == 2 and "--requeue" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_plan_is_grains_times_steps_over_the_bench_throughput(tmp_path, capsys):
    """CPU-hours per point = n_grains x nominal steps / particle-steps/s x cores, from a
    bench dem report of *this* engine build; a report of another build is refused."""
    from harness.cli import main
    from harness.dem import deck as deckmod
    from harness.dem.engine import Engine
    version = Engine.find().version()
    bench = tmp_path / "bench_dem.json"
    bench.write_text(json.dumps({"engine_version": version, "grains": 6750, "repeats": 7,
                                 "particle_steps_per_s_1rank": 2.0e6,
                                 "particle_steps_per_s_2ranks": 3.0e6}))
    rc = main(["sweep", str(TINY_SWEEP), "--plan", "--json", "--bench-json", str(bench),
               "--np", "2", "--runs-dir", str(tmp_path / "r")])
    assert rc == 0
    lines = [json.loads(ln) for ln in capsys.readouterr().out.strip().splitlines()]
    pts, total = lines[:-1], lines[-1]
    sw = load_sweep(TINY_SWEEP)
    for p, r in zip(pts, sw.runs):
        rdk = deckmod.render_deck(r.spec, tmp_path / "deck" / r.name, run_dir=tmp_path / "x")
        grains = rdk.variables["ngrains"]
        assert p["grains"] == grains and p["steps"] == rdk.nominal_steps
        assert p["cpu_hours"] == pytest.approx(grains * rdk.nominal_steps / 3.0e6 / 3600 * 2,
                                               rel=1e-12)
        assert p["cpu_hours_max"] >= p["cpu_hours"] and not p["done"]
    assert total["cpu_hours"] == pytest.approx(sum(p["cpu_hours"] for p in pts), rel=1e-12)
    assert total["particle_steps_per_s"] == 3.0e6 and "2 ranks" in total["throughput_source"]
    assert not (tmp_path / "r").exists()                      # --plan runs nothing
    bench.write_text(json.dumps({"engine_version": "LIGGGHTS-PUBLIC 0.0 other build",
                                 "particle_steps_per_s_1rank": 1.0,
                                 "particle_steps_per_s_2ranks": 1.0}))
    assert main(["sweep", str(TINY_SWEEP), "--plan", "--bench-json", str(bench)]) == 2
    assert "--bench-json" in capsys.readouterr().err


@pytest.mark.engine
@pytest.mark.timeout(600)
def test_local_executor_requeues_a_failed_run_which_resumes(tmp_path):
    """kill -9 of a point's engine half way: the run ends failed; the local pool starts it
    again (requeue = 1) and it resumes from its checkpoint; every dump once."""
    import os
    import signal

    from executor_cases import (assert_complete_once, engine_of, join_sweep, sweep_case,
                                sweep_in_thread, wait_half_way)
    from harness.dem.executors import make_executor
    from harness.dem.store import RunDir
    sw, runs, root, names = sweep_case(tmp_path, values=(2.5, 3.0))
    ex = make_executor(executor_options(kind="local", jobs=2, requeue=1), root)
    t, out = sweep_in_thread(sw, runs, ex)
    a = wait_half_way(root, names)
    assert a is not None
    eng = engine_of(root / a)
    assert eng is not None
    os.kill(eng, signal.SIGKILL)
    assert join_sweep(t, out)["n_done"] == 2
    segs = assert_complete_once(root, names)
    assert segs[a] >= 2 and RunDir(root / a).status()["segments"][-1]["start_step"] > 0
    import json as _json
    states = [_json.loads(ln)["state"] for ln in (root / a / "driver.txt").read_text()
              .splitlines() if ln.startswith("{")]
    assert states == ["failed", "done"]                     # one failure, one requeue


def test_run_point_waits_for_a_live_holder_and_does_not_run_twice(tmp_path):
    """A point whose folder lock is held (a live attempt elsewhere) is waited for; if that
    attempt finishes it, this one returns 0 without running its command line."""
    import os
    import threading
    import time

    from harness.dem.executors import run_point
    from harness.dem.store import RunDir
    rd = RunDir(tmp_path / "p")
    fd = rd.lock()
    marker = tmp_path / "ran"
    argv = ["/bin/sh", "-c", f"touch {marker}; exit 1"]
    out = {}
    t = threading.Thread(target=lambda: out.update(rc=run_point(argv, rd.path, "d1")))
    t.start()
    time.sleep(0.6)
    assert t.is_alive() and not marker.exists()              # waiting on the lock
    rd.results.write_bytes(b"x")
    rd.write_status(state="done", spec_digest="d1")
    os.close(fd)                                             # the holder ends
    t.join(timeout=10)
    assert out == {"rc": 0} and not marker.exists()          # not run a second time
    rd.write_status(state="failed")                          # a point that fails: raises
    with pytest.raises(RuntimeError, match="ended failed"):
        run_point(argv, rd.path, "d1")
    assert marker.exists()
