"""DEM sweeps on Dask: a real ``distributed.LocalCluster`` with 2 worker processes started
here, real LIGGGHTS on the tiny drum (short schedule, ~6 s of CPU a point).

Faults: kill -9 of the Dask worker running a point half way (the nanny restarts it, the
scheduler reschedules the point, it resumes from its checkpoint); kill -9 of a point's
engine (the run ends ``failed``, the executor's requeue resumes it). The sweep completes,
every dump once, nothing redone."""
from __future__ import annotations

import os
import signal
import time

import pytest

from executor_cases import (REPO, assert_complete_once, cli_sweep_case, driver_of, engine_of,
                            engines_under, join_sweep, run_cli, start_cli, sweep_argv,
                            sweep_case, sweep_in_thread, wait_half_way)
from harness.dem.executors import DaskExecutor, executor_options
from harness.dem.store import RunDir
from harness.dem.sweep import run_sweep

pytestmark = [pytest.mark.dask, pytest.mark.engine]


@pytest.fixture()
def cluster():
    import logging
    from distributed import LocalCluster
    try:
        lc = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None, silence_logs=logging.ERROR)
    except Exception as exc:  # noqa: BLE001 - a scheduler that cannot start fails the test
        pytest.fail(f"could not start a Dask LocalCluster: {exc!r}")
    yield lc
    lc.close()


@pytest.mark.timeout(600)
def test_kill_worker_and_engine_mid_sweep_completes_nothing_lost(tmp_path, cluster):
    sw, runs, root, names = sweep_case(tmp_path)
    ex = DaskExecutor(executor_options(kind="dask", scheduler=cluster.scheduler_address,
                                       requeue=2))
    workers = set(ex.client.run(os.getpid).values())
    assert len(workers) == 2
    t, out = sweep_in_thread(sw, runs, ex)

    # 1. kill -9 the worker process that runs a point half way
    a = wait_half_way(root, names)
    assert a is not None, "no point got half way"
    drv = driver_of(a)
    assert drv is not None and drv[1] in workers, (a, drv, workers)
    os.kill(drv[1], signal.SIGKILL)
    # 2. kill -9 the engine of another point half way (the run ends failed -> retried)
    b = wait_half_way(root, names, exclude=(a,))
    assert b is not None
    eng = engine_of(root / b)
    assert eng is not None
    os.kill(eng, signal.SIGKILL)

    res = join_sweep(t, out)
    assert res["n_done"] == 3 and res["executor"] == "dask", \
        ([(r["name"], r["state"], r.get("error")) for r in res["runs"]], ex.attempts)
    # the engine's point ended failed and the executor submitted it again
    assert [x["point"] for x in ex.attempts].count(b) >= 1, ex.attempts
    segs = assert_complete_once(root, names)
    assert segs[a] >= 2 and segs[b] >= 2             # both resumed from a checkpoint
    for n in (a, b):                                 # resumed, not restarted from step 0
        st = RunDir(root / n).status()
        assert st["segments"][-1]["start_step"] > 0
    # run_sweep closed its client; the cluster lives on, its killed worker restarted
    ex2 = DaskExecutor(executor_options(kind="dask", scheduler=cluster.scheduler_address))
    new_workers = set(ex2.client.run(os.getpid).values())
    assert drv[1] not in new_workers and len(new_workers) == 2
    # resubmitting is idempotent: the same sweep again runs nothing
    res2 = run_sweep(sw, runs, executor=ex2, progress=False)
    assert res2["n_ran"] == 0 and res2["n_done"] == 3
    time.sleep(0.3)
    assert engines_under(runs) == []


@pytest.mark.timeout(600)
def test_cli_tiny_sweep_on_dask_both_done(tmp_path):
    """The contract: drumrheo sweep dem_inputs/examples/tiny-sweep.toml --executor dask
    --runs-dir DIR (a LocalCluster of the sweep file's 2 workers) -> both runs done."""
    lines = run_cli(sweep_argv(REPO / "dem_inputs" / "examples" / "tiny-sweep.toml", "dask",
                               tmp_path))
    assert [r["state"] for r in lines[:-1]] == ["done", "done"]
    assert lines[-1]["n_done"] == 2 and lines[-1]["executor"] == "dask"
    for r in lines[:-1]:
        assert RunDir(r["run_dir"]).is_done(r["spec_digest"])


def test_unreachable_scheduler_exits_2_naming_it(tmp_path, capsys):
    from harness.cli import main
    from executor_cases import short_sweep as mk
    rc = main(["sweep", str(mk(tmp_path)), "--executor", "dask", "--scheduler",
               "tcp://127.0.0.1:9", "--runs-dir", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert rc == 2 and "scheduler = 'tcp://127.0.0.1:9'" in err and "Traceback" not in err
    assert not (tmp_path / "runs").exists()


@pytest.mark.timeout(600)
def test_kill9_of_the_dask_driver_leaves_nothing_and_resumes(tmp_path):
    """kill -9 of ``drumrheo sweep --executor dask`` alone (its LocalCluster's workers and
    their engines are its children): nothing survives it; the same command again finishes
    every point, the interrupted ones resumed from their checkpoints."""
    cmd, root, names = cli_sweep_case(tmp_path, "drv", "dask", "--jobs", "2")
    runs = root.parent
    p = start_cli(cmd)
    a = wait_half_way(root, names, n_ck=2)
    assert a is not None
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    t_end = time.monotonic() + 20
    while time.monotonic() < t_end and (engines_under(runs) or driver_of(a)):
        time.sleep(0.2)
    assert engines_under(runs) == [] and driver_of(a) is None   # no orphan
    assert RunDir(root / a).status()["state"] == "running"      # killed half way
    run_cli(cmd)
    segs = assert_complete_once(root, names)
    assert segs[a] >= 2 and RunDir(root / a).status()["segments"][-1]["start_step"] > 0
