"""DEM sweeps on Slurm: a real single-node Slurm (munged, slurmctld, slurmd in a temp
folder, harness.dem.localslurm) started by this module as root, real LIGGGHTS on the tiny
drum (short schedule, ~6 s of CPU a point).

A sweep is one job array (one task per point). Faults: ``scancel`` of an array task half
way (CANCELLED, the run not done -> submitted again, resumes from its checkpoint); kill -9
of a point's engine (the run ends failed, the task FAILED -> requeued, resumes). A driver
killed mid-sweep and started again adopts the array tasks still running instead of
submitting them twice. If the scheduler cannot start, the tests fail with the reason."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from executor_cases import (REPO, assert_complete_once, cli_sweep_case, engine_of,
                            engines_under, join_sweep, run_cli, short_sweep, start_cli,
                            sweep_argv, sweep_case, sweep_in_thread, wait_half_way)
from harness.dem.executors import SlurmExecutor, executor_options
from harness.dem.store import RunDir
from harness.dem.sweep import load_sweep, run_sweep

pytestmark = [pytest.mark.slurm, pytest.mark.engine]


def _squeue(job: str) -> dict:
    r = subprocess.run(["squeue", "-h", "-r", "--states=all", "-j", job, "-o", "%i|%T"],
                       capture_output=True, text=True)
    return dict(ln.split("|") for ln in r.stdout.split())


def _task_of(sweep_dir: Path, name: str, timeout: float = 10.0) -> str:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        try:
            jobs = json.loads((sweep_dir / "slurm" / "jobs.json").read_text())
            job, idx = jobs[name]["attempts"][-1]
            return f"{job}_{idx}"
        except (OSError, ValueError, KeyError):
            time.sleep(0.1)
    raise AssertionError(f"no array task recorded for {name}")


@pytest.mark.timeout(600)
def test_scancel_and_engine_kill_mid_sweep_requeued_nothing_lost(tmp_path, slurm):
    sw, runs, root, names = sweep_case(tmp_path)
    ex = SlurmExecutor(executor_options(kind="slurm", requeue=2, poll_s=0.3),
                       root / "slurm")
    t, out = sweep_in_thread(sw, runs, ex)
    a = wait_half_way(root, names)
    assert a is not None, "no point got half way"
    task_a = _task_of(root, a)
    subprocess.run(["scancel", task_a], check=True)             # cancel the array task
    b = wait_half_way(root, names, exclude=(a,))
    assert b is not None
    eng = engine_of(root / b)
    assert eng is not None
    os.kill(eng, signal.SIGKILL)                                 # the engine dies: FAILED
    res = join_sweep(t, out)
    assert res["n_done"] == 3 and res["executor"] == "slurm", res
    segs = assert_complete_once(root, names)
    assert segs[a] >= 2 and segs[b] >= 2
    jobs = json.loads((root / "slurm" / "jobs.json").read_text())
    assert jobs[a]["states"][0].endswith("CANCELLED") and len(jobs[a]["attempts"]) == 2
    assert jobs[b]["states"][0].endswith("FAILED") and len(jobs[b]["attempts"]) == 2
    assert jobs[a]["states"][-1].endswith("COMPLETED")
    assert jobs[b]["states"][-1].endswith("COMPLETED")
    others = [n for n in names if n not in (a, b)]
    assert all(len(jobs[n]["attempts"]) == 1 for n in others)   # one array, one task a point
    first = {tuple(jobs[n]["attempts"][0])[0] for n in names}
    assert len(first) == 1
    for n in (a, b):
        assert RunDir(root / n).status()["segments"][-1]["start_step"] > 0
    # resubmitting is idempotent: nothing is submitted, nothing runs
    ex2 = SlurmExecutor(executor_options(kind="slurm", poll_s=0.3), root / "slurm")
    res2 = run_sweep(sw, runs, executor=ex2, progress=False)
    assert res2["n_ran"] == 0 and res2["n_done"] == 3 and ex2.log == []
    time.sleep(0.3)
    assert engines_under(runs) == []


@pytest.mark.timeout(600)
def test_killed_driver_adopts_running_tasks(tmp_path, slurm):
    """kill -9 of the sweep driver while its array runs; the sweep started again adopts
    the queued/running tasks (no second submission) and completes."""
    cmd, root, names = cli_sweep_case(tmp_path, "adopt", "slurm")
    p = start_cli(cmd, new_session=True)
    a = wait_half_way(root, names, n_ck=1)
    assert a is not None
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    job = _task_of(root, a).split("_")[0]
    assert any(s == "RUNNING" for s in _squeue(job).values())  # the array outlives it
    run_cli(cmd)
    jobs = json.loads((root / "slurm" / "jobs.json").read_text())
    assert all(len(jobs[n]["attempts"]) == 1 for n in names), jobs   # adopted, not resubmitted
    assert_complete_once(root, names)


@pytest.mark.timeout(600)
def test_cli_tiny_sweep_on_slurm_both_done(tmp_path, slurm):
    """The contract: drumrheo sweep dem_inputs/examples/tiny-sweep.toml --executor slurm."""
    lines = run_cli(sweep_argv(REPO / "dem_inputs" / "examples" / "tiny-sweep.toml", "slurm",
                               tmp_path))
    assert [r["state"] for r in lines[:-1]] == ["done", "done"]
    assert lines[-1]["n_done"] == 2 and lines[-1]["executor"] == "slurm"
    jobs = json.loads((tmp_path / "tiny-sweep" / "slurm" / "jobs.json").read_text())
    assert {tuple(v["attempts"][0])[0] for v in jobs.values()} == \
        {jobs["000-frequency5"]["attempts"][0][0]}             # one job array


@pytest.mark.timeout(600)
@pytest.mark.parametrize("launcher", ["mpirun", "srun"])
def test_two_ranks_inside_an_array_task(tmp_path, slurm, launcher):
    """--np 2: the array task holds 2 tasks (cores) and the engine runs on 2 ranks, started
    by mpirun, or by srun --mpi=pmix inside the allocation (mpi_launcher = "srun")."""
    sw = load_sweep(short_sweep(tmp_path, values=(2.5,), name=f"np2-{launcher}"))
    runs = tmp_path / "runs"
    root = runs / sw.name
    ex = SlurmExecutor(executor_options(kind="slurm", ranks=2, mpi_launcher=launcher,
                                        requeue=0, poll_s=0.3), root / "slurm")
    res = run_sweep(sw, runs, nprocs=2, executor=ex, progress=False)
    name = sw.runs[0].name
    assert res["n_done"] == 1, res["runs"][0].get("error")
    st = RunDir(root / name).status()
    assert st["np"] == 2 and Path(st["segments"][0]["argv"][0]).name == launcher
    screen = (root / name / "segments" / "screen.0.txt").read_text()
    assert "on 2 procs" in screen
    assert "#SBATCH --ntasks=2" in (root / "slurm" / "point.sbatch").read_text()
    assert_complete_once(root, [name])


@pytest.mark.timeout(600)
def test_dask_on_slurm_cluster_runs_the_sweep(tmp_path, slurm):
    """--executor dask --dask-cluster slurm: dask-jobqueue's SLURMCluster submits the Dask
    workers as Slurm jobs; the points run on them into the same run store."""
    sw_file = short_sweep(tmp_path, values=(2.5, 3.0), name="dask-slurm")
    lines = run_cli(sweep_argv(sw_file, "dask", tmp_path / "runs", "--dask-cluster", "slurm",
                               "--jobs", "2"))
    assert lines[-1]["n_done"] == 2 and lines[-1]["executor"] == "dask"
    root = tmp_path / "runs" / "dask-slurm"
    assert_complete_once(root, [r["name"] for r in lines[:-1]])
    logs = list((root / "dask-slurm").glob("*.out")) + list((root / "dask-slurm").glob("*.err"))
    assert logs and any("distributed.worker" in p.read_text() or "Worker" in p.read_text()
                        for p in logs)                       # the workers were Slurm jobs


def test_options_the_cluster_refuses_exit_2_before_anything(tmp_path, slurm, capsys):
    """A partition the cluster does not have, or more ranks than a node holds, is refused
    by ``sbatch --test-only`` before any folder, job or engine exists."""
    from harness.cli import main
    sw = short_sweep(tmp_path)
    runs = tmp_path / "runs"
    assert main(["sweep", str(sw), "--executor", "slurm", "--partition", "nowhere",
                 "--runs-dir", str(runs)]) == 2
    err = capsys.readouterr().err
    assert "--partition = 'nowhere'" in err and "invalid partition" in err.lower()
    n = (os.cpu_count() or 1) + 1
    assert main(["sweep", str(sw), "--executor", "slurm", "--np", str(n),
                 "--runs-dir", str(runs)]) == 2
    assert "--np/--cores-per-run" in capsys.readouterr().err
    assert not runs.exists()


@pytest.mark.timeout(600)
def test_controller_restart_mid_sweep_completes(tmp_path, slurm):
    """slurmctld stopped for 3 s and started again while the array runs: squeue fails
    meanwhile (the driver asks again, it does not take the tasks for lost), slurmctld
    recovers the jobs from its state folder, every point done once, one attempt each."""
    sw, runs, root, names = sweep_case(tmp_path, values=(2.5, 3.0), name="ctld")
    ex = SlurmExecutor(executor_options(kind="slurm", requeue=0, poll_s=0.3), root / "slurm")
    t, out = sweep_in_thread(sw, runs, ex)
    assert wait_half_way(root, names, n_ck=1) is not None
    slurm.restart("slurmctld", down_s=3.0)
    res = join_sweep(t, out)
    assert res["n_done"] == 2, res
    segs = assert_complete_once(root, names)
    assert all(v == 1 for v in segs.values())                  # never interrupted
    jobs = json.loads((root / "slurm" / "jobs.json").read_text())
    assert all(len(jobs[n]["attempts"]) == 1 for n in names)
