"""A Dask client for sweeps: an existing scheduler, a ``distributed.LocalCluster``, or
dask-jobqueue's ``SLURMCluster`` (Dask workers as Slurm jobs).

One definition for both sweeps: ``continuum sweep --executor dask|slurm`` hands
``client.get_executor()`` (a ``concurrent.futures.Executor``) to ``param_sweep.run_sweep``;
the DEM sweep (``harness.dem.executors``) submits its points to the same client. Dask is
imported here only when a client is asked for.
"""
from __future__ import annotations

import logging
import sys
from dataclasses import dataclass, field
from typing import Any, Callable

from .errors import InputError

CLUSTERS = ("local", "slurm")


@dataclass
class DaskHandle:
    client: Any
    cluster: Any = None          # None: an existing scheduler we only connect to
    kind: str = "scheduler"      # scheduler | local | slurm
    address: str = ""
    _closers: list = field(default_factory=list)

    def close(self) -> None:
        for fn in (self.client.close, *(self._closers or []),
                   *([self.cluster.close] if self.cluster is not None else [])):
            try:
                fn()
            except Exception:  # noqa: BLE001 - closing a half-dead cluster must not raise
                pass


def check_slurm() -> None:
    """A reachable Slurm (sbatch on PATH, squeue answers) before any worker job is asked for."""
    import shutil
    import subprocess
    if not shutil.which("sbatch") or not shutil.which("squeue"):
        raise InputError("executor", "slurm", "a Slurm client on PATH (sbatch, squeue)")
    try:
        r = subprocess.run(["squeue", "-h", "-o", "%i"], capture_output=True, text=True,
                           timeout=20)
        err = r.stderr.strip() if r.returncode else ""
    except subprocess.TimeoutExpired:
        err = "squeue did not answer in 20 s"
    if err:
        raise InputError("executor", "slurm", "a reachable slurmctld (squeue works)",
                         err[-300:])


def dask_client(scheduler: str | None = None, n_workers: int = 2, cluster: str = "local",
                cores: int = 1, memory: str = "2GB", partition: str | None = None,
                account: str | None = None, walltime: str | None = None,
                job_extra: tuple[str, ...] = (), log_directory: str | None = None,
                worker_setup: Callable[[], None] | None = None) -> DaskHandle:
    """Connect to ``scheduler`` (an address such as ``tcp://host:8786``) or start a cluster.

    ``cluster="local"``: ``LocalCluster(n_workers, threads_per_worker=1)`` (processes with a
    nanny: a killed worker is restarted and its tasks rescheduled). ``cluster="slurm"``:
    ``SLURMCluster`` with ``n_workers`` jobs of ``cores`` cores each on ``partition``.
    ``worker_setup`` runs once on every worker (e.g. one BLAS thread per worker);
    ``log_directory``: where the Slurm worker jobs write their output.
    """
    if cluster not in CLUSTERS:
        raise InputError("dask cluster", cluster, " | ".join(CLUSTERS))
    if int(n_workers) < 1:
        raise InputError("workers", n_workers, "an integer >= 1")
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - a dependency in pyproject.toml
        raise InputError("executor", "dask", "an installed dask.distributed", str(exc)) from None
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise InputError("scheduler", scheduler, "the address of a running Dask "
                             "scheduler (tcp://host:port)", str(exc)) from None
        h = DaskHandle(client, None, "scheduler", scheduler)
    elif cluster == "local":
        from distributed import LocalCluster
        # no dashboard: several sweeps (and the tests) may run on one machine
        lc = LocalCluster(n_workers=int(n_workers), threads_per_worker=1, processes=True,
                          dashboard_address=None, silence_logs=logging.ERROR)
        h = DaskHandle(Client(lc), lc, "local", lc.scheduler_address)
    else:
        check_slurm()
        from dask_jobqueue import SLURMCluster
        sc = SLURMCluster(cores=int(cores), processes=1, memory=memory, queue=partition,
                          account=account, walltime=walltime, python=sys.executable,
                          job_extra_directives=list(job_extra), log_directory=log_directory,
                          scheduler_options={"dashboard_address": None})
        sc.scale(jobs=int(n_workers))
        h = DaskHandle(Client(sc), sc, "slurm", sc.scheduler_address)
    if worker_setup is not None:
        h.client.register_worker_callbacks(worker_setup)
    return h
