"""How sweep points are launched: a local pool, Dask, or a Slurm job array.

An executor only launches command lines (:class:`harness.dem.sweep.RunTask`: one
``drumrheo run SPEC --runs-dir ROOT --name NAME --np N``); the run store is what they write.
Every point runs into the shared run store under its name, and the runner keys it by the
spec's digest: a point already ``done`` returns at once, a point killed half way resumes
from its last checkpoint. So resubmitting is idempotent and a lost worker or a cancelled
array task costs at most one checkpoint interval.

* ``local``: :class:`harness.dem.sweep.LocalExecutor` (J subprocesses side by side).
* ``dask``: :class:`DaskExecutor`: ``--scheduler ADDRESS`` (an existing cluster), else a
  ``distributed.LocalCluster`` of J workers, or (``dask_cluster = "slurm"``) dask-jobqueue's
  ``SLURMCluster``. A point is ``client.submit(run_point, ...)`` with a key made of the
  point's name and digest (a resubmission in the same client is the same task); a killed
  worker's task is rescheduled by the scheduler, and a task that ends erred without its run
  ``done`` is submitted again (a new key) up to ``requeue`` times.
* ``slurm``: :class:`SlurmExecutor`: one ``sbatch --array`` job, one array task per point
  (``mpirun`` inside for ranks > 1, or ``srun`` with ``mpi_launcher = "srun"``); states
  from ``squeue`` (``sacct`` when the job has left slurmctld's memory). An array task that
  ends without its run ``done`` (scancel, node failure, time limit, a failed engine) is
  submitted again up to ``requeue`` times; it resumes from its checkpoint. Array tasks
  still queued or running from a killed driver are adopted, not submitted twice
  (``<sweep>/slurm/jobs.json``).

Options (CLI or the sweep file's ``[executor]`` table, the CLI wins): ``kind``, ``jobs``,
``scheduler``, ``dask_cluster``, ``partition``, ``time_limit``, ``ranks``,
``cores_per_run``, ``account``, ``requeue``, ``mpi_launcher``, ``memory``, ``poll_s``.
"""
from __future__ import annotations

import json
import os
import re
import shlex
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Protocol

from continuum.tools.errors import InputError
from continuum.tools.io import atomic_write_text, write_json
from harness.dem.store import RunDir

KINDS = ("local", "dask", "slurm")
_TIME_RE = re.compile(r"^(\d+-)?\d+(:\d{1,2}){0,2}$|^\d+$")
_WORD_RE = re.compile(r"^[A-Za-z0-9_.,+-]+$")
TERMINAL = {"COMPLETED", "FAILED", "CANCELLED", "TIMEOUT", "NODE_FAIL", "PREEMPTED",
            "OUT_OF_MEMORY", "BOOT_FAIL", "DEADLINE", "REVOKED", "SPECIAL_EXIT"}
ACTIVE = {"PENDING", "CONFIGURING", "RUNNING", "COMPLETING", "SUSPENDED", "REQUEUED",
          "REQUEUE_HOLD", "REQUEUE_FED", "RESIZING", "SIGNALING", "STAGE_OUT", "STOPPED"}


# ---- options ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ExecutorOptions:
    kind: str = "local"
    jobs: int = 1                     # local: runs side by side; dask: workers to start
    scheduler: str | None = None      # dask: an existing scheduler's address
    dask_cluster: str = "local"       # dask without a scheduler: local | slurm
    partition: str | None = None
    time_limit: str | None = None     # Slurm time (MM, HH:MM:SS, D-HH:MM:SS)
    ranks: int = 1                    # MPI ranks per run (drumrheo run --np)
    cores_per_run: int | None = None  # cores reserved per run (default: ranks)
    account: str | None = None
    requeue: int = 1                  # resubmissions of a point that ended not done
    mpi_launcher: str = "mpirun"      # mpirun | srun (inside a Slurm task)
    memory: str = "2GB"               # dask-jobqueue worker memory
    poll_s: float = 1.0               # Slurm: squeue interval

    @property
    def cores(self) -> int:
        return int(self.cores_per_run or self.ranks)


_VALID = {
    "kind": "local | dask | slurm", "jobs": "an integer >= 1",
    "scheduler": "a Dask scheduler address such as tcp://host:8786",
    "dask_cluster": "local | slurm", "partition": "a Slurm partition name",
    "time_limit": "a Slurm time: MM, HH:MM:SS or D-HH:MM:SS",
    "ranks": "an integer >= 1", "cores_per_run": "an integer >= ranks",
    "account": "a Slurm account name", "requeue": "an integer >= 0",
    "mpi_launcher": "mpirun | srun", "memory": "a size such as 2GB",
    "poll_s": "a number of seconds in [0.1, 600]",
}


def executor_options(table: dict | None = None, **cli: Any) -> ExecutorOptions:
    """Options from a sweep file's ``[executor]`` table and the CLI (non-None CLI values
    win); InputError naming the field, its value and the valid range."""
    table = dict(table or {})
    names = {f.name for f in fields(ExecutorOptions)}
    for k in table:
        if k not in names:
            raise InputError(f"executor.{k}", table[k], " | ".join(sorted(names)))
    merged = {**table, **{k: v for k, v in cli.items() if v is not None}}
    src = {k: ("--" + k.replace("_", "-") if cli.get(k) is not None else f"executor.{k}")
           for k in merged}
    out = {}
    for k, v in merged.items():
        out[k] = _check(src[k], k, v)
    opts = ExecutorOptions(**out)
    if opts.cores_per_run is not None and opts.cores_per_run < opts.ranks:
        raise InputError(src.get("cores_per_run", "cores_per_run"), opts.cores_per_run,
                         _VALID["cores_per_run"], f"ranks = {opts.ranks}")
    return opts


def _check(name: str, key: str, v):
    bad = InputError(name, v, _VALID[key])
    if key in ("jobs", "ranks", "cores_per_run", "requeue"):
        if isinstance(v, bool) or not isinstance(v, int) or v < (0 if key == "requeue" else 1):
            raise bad
        return int(v)
    if key == "poll_s":
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.1 <= v <= 600:
            raise bad
        return float(v)
    if not isinstance(v, str) or not v:
        raise bad
    if key == "kind" and v not in KINDS or key == "dask_cluster" and v not in ("local",
                                                                                "slurm"):
        raise bad
    if key == "mpi_launcher" and v not in ("mpirun", "srun"):
        raise bad
    if key == "time_limit" and not _TIME_RE.match(v):
        raise bad
    if key in ("partition", "account", "memory") and not _WORD_RE.match(v):
        raise bad
    if key == "scheduler" and not re.match(r"^[a-z]+://\S+$|^[\w.-]+:\d+$", v):
        raise bad
    return v


def _pdeathsig():
    import ctypes
    try:
        ctypes.CDLL("libc.so.6").prctl(1, int(signal.SIGTERM), 0, 0, 0)
    except OSError:  # pragma: no cover
        pass


# ---- the task and the local pool -------------------------------------------------------
@dataclass(frozen=True)
class RunTask:
    """One run as a command line (what any back end launches)."""
    name: str
    argv: tuple[str, ...]
    run_dir: Path
    digest: str | None = None       # the spec's digest: "done" means done with this spec


class Executor(Protocol):
    def submit(self, task: RunTask) -> Future: ...
    def shutdown(self) -> None: ...


class LocalExecutor:
    """J ``drumrheo run`` subprocesses side by side (threads wait on them).

    ``retries``: a run that ends not ``done`` is started again (it resumes from its
    checkpoint) up to this many times."""
    kind = "local"

    def __init__(self, jobs: int = 1, retries: int = 0):
        self.pool = ThreadPoolExecutor(max_workers=max(1, int(jobs)))
        self.retries = int(retries)
        self._procs: list[subprocess.Popen] = []
        self._lock = threading.Lock()

    def _run(self, task: RunTask) -> int:
        task.run_dir.mkdir(parents=True, exist_ok=True)
        for attempt in range(self.retries + 1):
            with open(task.run_dir / "driver.txt", "ab") as out:
                p = subprocess.Popen(list(task.argv), stdout=out, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, preexec_fn=_pdeathsig)
                with self._lock:
                    self._procs.append(p)
                rc = p.wait()
            if rc == 0 or RunDir(task.run_dir).is_done(task.digest):
                return rc
        return rc

    def submit(self, task: RunTask) -> Future:
        return self.pool.submit(self._run, task)

    def shutdown(self) -> None:
        self.pool.shutdown(wait=True)


def make_executor(opts: ExecutorOptions, sweep_dir: Path):
    """The executor for ``opts`` (dask/slurm start their client or check sbatch now)."""
    if opts.kind == "local":
        return LocalExecutor(opts.jobs, retries=opts.requeue)
    if opts.kind == "dask":
        return DaskExecutor(opts, Path(sweep_dir) / "dask-slurm")
    return SlurmExecutor(opts, Path(sweep_dir) / "slurm")


# ---- one point (what a Dask worker or a Slurm array task runs) ---------------------------
def wait_unlocked(run_dir: Path, timeout: float = 7 * 86400.0) -> bool:
    """Wait until no process holds the run folder's lock; True if it is free.

    The lock is an flock, released by the kernel when its holder dies, so a held lock means
    a live process is working on the point (a killed attempt's driver still dying, or a
    worker the scheduler gave up on that is in fact alive): waiting for it is right."""
    import fcntl
    lock = Path(run_dir) / ".lock"
    t_end = time.monotonic() + timeout
    while True:
        if not lock.exists():
            return True
        fd = os.open(lock, os.O_RDWR)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            fcntl.flock(fd, fcntl.LOCK_UN)
            return True
        except BlockingIOError:
            if time.monotonic() > t_end:
                return False
        finally:
            os.close(fd)
        time.sleep(0.2)


def run_point(argv: list[str] | tuple[str, ...], run_dir: str | Path, digest: str | None = None,
              env: dict | None = None) -> int:
    """Run one point's ``drumrheo run`` command line; its output goes to ``driver.txt``.

    Returns 0 when the run is ``done`` (with ``digest``), also when another process held
    the point and finished it meanwhile; raises RuntimeError otherwise so that the Dask
    executor requeues it (the next attempt resumes from the checkpoint)."""
    rd = RunDir(run_dir)
    rd.path.mkdir(parents=True, exist_ok=True)
    rc = 0
    if not rd.is_done(digest):
        wait_unlocked(rd.path)
    if not rd.is_done(digest):
        with open(rd.path / "driver.txt", "ab") as out:
            out.write(f"--- {time.strftime('%Y-%m-%dT%H:%M:%S')} on {os.uname().nodename} "
                      f"pid {os.getpid()}\n".encode())
            out.flush()
            # cwd given: a worker restarted by its nanny may sit in a folder that is gone
            rc = subprocess.call(list(argv), stdout=out, stderr=subprocess.STDOUT,
                                 stdin=subprocess.DEVNULL, preexec_fn=_pdeathsig,
                                 cwd=str(rd.path.parent),
                                 env={**os.environ, **(env or {})})
    if not rd.is_done(digest):
        st = rd.status()
        raise RuntimeError(f"run {rd.path.name} ended {st.get('state', 'without status')} "
                           f"(exit {rc}): {st.get('error')}")
    return 0


# ---- Dask -------------------------------------------------------------------------------
class DaskExecutor:
    """Points as Dask tasks on an existing scheduler, a LocalCluster or a SLURMCluster."""
    kind = "dask"

    def __init__(self, opts: ExecutorOptions, log_dir: str | Path | None = None):
        from continuum.tools.cluster import dask_client
        self.opts = opts
        self.handle = dask_client(opts.scheduler, n_workers=opts.jobs, cluster=opts.dask_cluster,
                                  cores=opts.cores, memory=opts.memory,
                                  partition=opts.partition, account=opts.account,
                                  walltime=opts.time_limit,
                                  log_directory=str(log_dir) if log_dir else None)
        self.client = self.handle.client
        self._dask_futures: list = []
        self._closing = False
        self.attempts: list[dict] = []               # requeues, in order

    @property
    def address(self) -> str:
        return self.handle.address

    def submit(self, task) -> Future:
        """One point as a Dask task; when it ends erred and its run is not ``done`` (a failed
        engine, a worker lost too often), it is submitted again under a new key, up to
        ``requeue`` times (each attempt resumes from the checkpoint).

        The requeue is the client's, not Dask's ``retries``: the count is then ours whatever
        the scheduler does with a task whose worker died while its erred report was in
        flight (seen once on a loaded CI machine: one point ended erred after one failure)."""
        digest = getattr(task, "digest", None)
        base = f"drumrheo-run-{task.name}-{(digest or 'nodigest')[:12]}"
        cf: Future = Future()
        cf.set_running_or_notify_cancel()

        def attempt(k: int) -> None:
            df = self.client.submit(run_point, list(task.argv), str(task.run_dir), digest,
                                    key=base if k == 0 else f"{base}-requeue{k}",
                                    pure=False, retries=0)
            self._dask_futures.append(df)
            df.add_done_callback(lambda d, k=k: relay(d, k))

        def relay(d, k: int) -> None:
            try:
                cf.set_result(d.result())
                return
            except BaseException as exc:  # noqa: BLE001 - requeued or relayed to the caller
                err = exc
            if (k < self.opts.requeue and not self._closing
                    and not RunDir(task.run_dir).is_done(digest)):
                self.attempts.append({"point": task.name, "attempt": k + 1,
                                      "after": f"{type(err).__name__}: {err}"[:300]})
                try:
                    attempt(k + 1)
                    return
                except BaseException as exc:  # noqa: BLE001 - a closed client: relayed
                    err = exc
            cf.set_exception(err)

        attempt(0)
        return cf

    def shutdown(self) -> None:
        self._closing = True
        self.handle.close()


# ---- Slurm ------------------------------------------------------------------------------
def _slurm_cmd(name: str) -> str:
    import shutil
    exe = shutil.which(name)
    if not exe:
        raise InputError("executor", "slurm", f"a Slurm client on PATH ({name} not found)",
                         "install slurm-client / slurm-wlm")
    return exe


@dataclass
class _Point:
    index: int
    task: Any
    future: Future
    attempts: list = field(default_factory=list)      # [(job_id, array_index), ...]
    states: list = field(default_factory=list)


class SlurmExecutor:
    """All points as one ``sbatch --array`` job (one task per point), polled with squeue."""
    kind = "slurm"

    def __init__(self, opts: ExecutorOptions, work_dir: Path):
        self.opts = opts
        self.dir = Path(work_dir).absolute()
        self.sbatch, self.squeue = _slurm_cmd("sbatch"), _slurm_cmd("squeue")
        self.points: list[_Point] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.log: list[dict] = []                     # submissions and requeues, in order
        from continuum.tools.cluster import check_slurm
        check_slurm()                                 # sbatch, squeue, a live slurmctld
        self._check_directives()
        self.dir.mkdir(parents=True, exist_ok=True)
        # earlier drivers' record of the sweep, read once: every save merges this driver's
        # points into it in memory (the file is the sweep's record, not this driver's)
        self._history = self._read_jobs()

    def _directives(self) -> list[str]:
        o = self.opts
        d = [f"--ntasks={o.ranks}", f"--cpus-per-task={max(1, o.cores // o.ranks)}",
             "--nodes=1", "--no-requeue"]
        d += [f"--partition={o.partition}"] if o.partition else []
        d += [f"--time={o.time_limit}"] if o.time_limit else []
        d += [f"--account={o.account}"] if o.account else []
        return d

    def _check_directives(self) -> None:
        """``sbatch --test-only`` with this sweep's directives: a partition, account, time
        limit or rank count the cluster refuses is an InputError before anything runs."""
        r = subprocess.run([self.sbatch, "--test-only", *self._directives(), "--wrap", "true"],
                           capture_output=True, text=True, timeout=30)
        if r.returncode == 0:
            return
        msg = " ".join(r.stderr.split())[-300:]
        o, low = self.opts, msg.lower()
        for key, name, value in (("partition", "--partition", o.partition),
                                 ("account", "--account", o.account),
                                 ("time limit", "--time-limit", o.time_limit)):
            if key in low:
                raise InputError(name, value, "what this Slurm cluster accepts", msg)
        raise InputError("--np/--cores-per-run", f"{o.ranks}/{o.cores}",
                         "ranks and cores a node of this Slurm cluster has", msg)

    # a single task submit is an array of one
    def submit(self, task) -> Future:
        return self.submit_all([task])[0]

    def submit_all(self, tasks: list) -> list[Future]:
        tasks = list(tasks)
        start = len(self.points)
        tasks_file = self.dir / "tasks.json"
        known = json.loads(tasks_file.read_text()) if tasks_file.exists() else {}
        # a task still running from a killed driver is adopted only if it runs this spec
        adopted = {n: a for n, a in self._adoptable().items()
                   if known.get(n, {}).get("digest") == next(
                       (getattr(t, "digest", None) for t in tasks if t.name == n), None)}
        for t in tasks:
            known[t.name] = {"argv": list(t.argv), "run_dir": str(t.run_dir),
                             "digest": getattr(t, "digest", None)}
        write_json(tasks_file, known, indent=1)
        new = []
        for i, t in enumerate(tasks):
            p = _Point(start + i, t, Future())
            p.future.set_running_or_notify_cancel()
            self.points.append(p)
            if t.name in adopted:
                p.attempts.append(adopted[t.name])
                self.log.append({"point": t.name, "action": "adopted", "job": adopted[t.name]})
            else:
                new.append(p)
        if new:
            self._sbatch(new)
        if self._thread is None:
            self._thread = threading.Thread(target=self._poll, daemon=True)
            self._thread.start()
        return [p.future for p in self.points[start:]]

    # -- submission ---------------------------------------------------------------------
    def _script(self) -> Path:
        o = self.opts
        lines = ["#!/bin/bash", f"#SBATCH --job-name=drumrheo-{self.dir.parent.name}"[:80],
                 f"#SBATCH --output={self.dir}/%A_%a.out"]
        lines += [f"#SBATCH {d}" for d in self._directives()]
        launcher = "export DRUMRHEO_MPIRUN=srun\n" if o.mpi_launcher == "srun" else ""
        # the point of each array index is in this submission's map file
        lines += ["set -u", launcher,
                  f"exec {shlex.quote(sys.executable)} -m harness.dem.executors slurm-task "
                  f"{shlex.quote(str(self.dir))} \"$1\" \"$SLURM_ARRAY_TASK_ID\""]
        path = self.dir / "point.sbatch"
        atomic_write_text(path, "\n".join(lines) + "\n")
        return path

    def _sbatch(self, pts: list[_Point]) -> None:
        sub = f"sub{int(time.time() * 1000)}-{len(self.log)}"
        write_json(self.dir / f"{sub}.json", [p.task.name for p in pts], indent=None)
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(
            [str(Path(__file__).resolve().parents[2])]
            + [x for x in os.environ.get("PYTHONPATH", "").split(os.pathsep) if x])}
        argv = [self.sbatch, "--parsable", f"--array=0-{len(pts) - 1}", str(self._script()),
                sub]
        r = subprocess.run(argv, capture_output=True, text=True, env=env,
                           cwd=str(self.dir))
        if r.returncode != 0:
            raise RuntimeError(f"sbatch failed: {r.stderr.strip()}")
        job = r.stdout.strip().split(";")[0]
        for k, p in enumerate(pts):
            p.attempts.append((job, k))
            self.log.append({"point": p.task.name, "action": "submitted" if
                             len(p.attempts) == 1 else "requeued", "job": f"{job}_{k}"})
        self._save_jobs()

    def _read_jobs(self) -> dict:
        """jobs.json as the last driver left it ({} if none or unreadable)."""
        f = self.dir / "jobs.json"
        try:
            return json.loads(f.read_text()) if f.exists() else {}
        except ValueError:
            return {}

    def _jobs(self) -> dict:
        """The sweep's record as jobs.json holds it: the earlier drivers' (read at start),
        this driver's points over them. Points of an earlier driver that this one does not
        run (they finished meanwhile) keep their history."""
        return {**self._history, **{p.task.name: {"attempts": [list(a) for a in p.attempts],
                                                  "states": p.states} for p in self.points}}

    def _save_jobs(self) -> None:
        write_json(self.dir / "jobs.json", self._jobs(), indent=1)

    def _adoptable(self) -> dict:
        """Points whose last recorded array task is still queued or running."""
        last = {n: tuple(v["attempts"][-1]) for n, v in self._jobs().items()
                if v.get("attempts")}
        states = self._states({j for j, _ in last.values()}) or {}
        return {n: a for n, a in last.items() if states.get(a) in ACTIVE}

    # -- status -------------------------------------------------------------------------
    def _states(self, jobs: set) -> dict | None:
        """{(job, index): STATE} from squeue (all states, arrays expanded), else sacct;
        None when squeue did not answer."""
        if not jobs:
            return {}
        out: dict = {}
        try:
            r = subprocess.run([self.squeue, "-h", "-r", "--states=all", "-j", ",".join(jobs),
                                "-o", "%i|%T"], capture_output=True, text=True, timeout=60)
        except subprocess.TimeoutExpired:
            return None
        if r.returncode != 0:       # slurmctld busy or restarting: ask again next poll
            return None
        for ln in r.stdout.split():
            m = re.match(r"^(\d+)_(\d+)\|(\S+)$", ln.strip())
            if m:
                out[(m.group(1), int(m.group(2)))] = m.group(3)
        missing = {j for j in jobs if not any(k[0] == j for k in out)}
        if missing:
            import shutil
            sacct = shutil.which("sacct")
            if sacct:
                r = subprocess.run([sacct, "-n", "-P", "-X", "-j", ",".join(missing), "-o",
                                    "JobID,State"], capture_output=True, text=True, timeout=60)
                for ln in r.stdout.splitlines():
                    m = re.match(r"^(\d+)_(\d+)\|(\S+)", ln.strip())
                    if m:
                        out[(m.group(1), int(m.group(2)))] = m.group(3)
        return out

    def _poll(self) -> None:
        gone_since: dict = {}
        while not self._stop.is_set():
            try:
                self._poll_once(gone_since)
            except Exception as exc:  # noqa: BLE001 - never leave the sweep waiting forever
                for p in self.points:
                    if not p.future.done():
                        p.future.set_exception(exc)
                return
            self._stop.wait(self.opts.poll_s)

    def _poll_once(self, gone_since: dict) -> None:
        with self._lock:
            open_pts = [p for p in self.points if not p.future.done()]
        if not open_pts:
            return
        states = self._states({p.attempts[-1][0] for p in open_pts})
        if states is None:
            return
        requeue = []
        for p in open_pts:
            a = p.attempts[-1]
            s = states.get(a)
            if s is None:     # neither in squeue (yet / any more) nor in sacct
                gone_since.setdefault(a, time.monotonic())
                if time.monotonic() - gone_since[a] < 30:
                    continue
                s = "UNKNOWN"
            if s in ACTIVE:
                continue
            p.states.append(f"{a[0]}_{a[1]}:{s}")
            if RunDir(p.task.run_dir).is_done(getattr(p.task, "digest", None)):
                p.future.set_result(0)
            elif len(p.attempts) <= self.opts.requeue:
                requeue.append(p)
            else:
                p.future.set_result(1)
        if requeue:
            try:
                self._sbatch(requeue)
            except RuntimeError as exc:
                for p in requeue:
                    p.future.set_exception(exc)
        self._save_jobs()

    def shutdown(self) -> None:
        for p in list(self.points):
            try:
                p.future.exception()
            except Exception:  # noqa: BLE001
                pass
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        self._save_jobs()


def _slurm_task(work_dir: str, submission: str, index: str) -> int:
    """Entry of one array task: the point at ``index`` of ``submission``."""
    d = Path(work_dir)
    names = json.loads((d / f"{submission}.json").read_text())
    name = names[int(index)]
    t = json.loads((d / "tasks.json").read_text())[name]
    print(f"drumrheo slurm task {os.environ.get('SLURM_JOB_ID')} point {name}", flush=True)
    try:
        return run_point(t["argv"], t["run_dir"], t.get("digest"))
    except RuntimeError as exc:
        print(exc, file=sys.stderr)
        return 1


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "slurm-task":
        sys.exit(_slurm_task(*sys.argv[2:]))
    sys.exit("usage: python -m harness.dem.executors slurm-task WORK_DIR SUBMISSION INDEX")
