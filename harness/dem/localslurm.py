"""A single-node Slurm cluster in one folder (munged + slurmctld + slurmd), for the tests and
for trying ``drumrheo sweep --executor slurm`` on one machine.

    python -m harness.dem.localslurm start DIR     # prints: export SLURM_CONF=DIR/slurm.conf
    python -m harness.dem.localslurm stop DIR

Everything lives in DIR: its own munge key and socket (no system munged is touched), state,
spool, logs, pid files, and free TCP ports, so it runs beside any other Slurm. Needs root
(``SlurmUser=root``) and Debian's ``slurm-wlm munge`` (``make setup`` installs them). The
configuration is the one measured to work on this kind of machine:
``ProctrackType=proctrack/linuxproc``, ``TaskPlugin=task/none``,
``SelectType=select/cons_tres`` + ``CR_Core``, ``AuthType=auth/munge``, one node with the
machine's CPUs in one partition. No accounting daemon: states come from squeue (finished
jobs stay visible for ``MinJobAge`` = 600 s).
"""
from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

DAEMONS = ("munged", "slurmctld", "slurmd")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _mem_mb() -> int:
    """The node's memory in MB (sbatch --mem, which dask-jobqueue passes, needs it)."""
    try:
        kb = int(next(ln for ln in open("/proc/meminfo") if ln.startswith("MemTotal")).split()[1])
        return max(1, kb // 1024 - 512)
    except (OSError, StopIteration, ValueError):
        return 1024


def _find(name: str) -> str:
    for d in ("/usr/sbin", "/usr/bin", "/sbin"):
        if os.access(f"{d}/{name}", os.X_OK):
            return f"{d}/{name}"
    exe = shutil.which(name)
    if not exe:
        raise RuntimeError(f"{name} not found: install the Debian packages slurm-wlm munge "
                           "(make setup)")
    return exe


def _tail(path: Path, n: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no log)"


class LocalSlurm:
    def __init__(self, root: str | Path, cpus: int | None = None, partition: str = "debug"):
        self.root = Path(root).absolute()
        self.cpus = int(cpus or os.cpu_count() or 1)
        self.partition = partition
        self.conf = self.root / "slurm.conf"

    @property
    def env(self) -> dict:
        return {"SLURM_CONF": str(self.conf)}

    def _pidfile(self, d: str) -> Path:
        return self.root / f"{d}.pid"

    def start(self, timeout: float = 30.0) -> "LocalSlurm":
        if os.geteuid() != 0:
            raise RuntimeError("a local Slurm needs root (SlurmUser=root); run as root")
        exes = {d: _find(d) for d in DAEMONS}
        r = self.root
        for sub in ("state", "spool", "log"):
            (r / sub).mkdir(parents=True, exist_ok=True)
        key = r / "munge.key"
        if not key.exists():
            key.write_bytes(os.urandom(1024))
        os.chmod(key, 0o400)
        sock = r / "munge.sock"
        run = subprocess.run([exes["munged"], "--force", f"--socket={sock}",
                              f"--key-file={key}", f"--log-file={r / 'log' / 'munged.log'}",
                              f"--pid-file={self._pidfile('munged')}",
                              f"--seed-file={r / 'munged.seed'}"], capture_output=True,
                             text=True)
        if run.returncode != 0:
            raise RuntimeError(f"munged did not start: {run.stderr.strip()}\n"
                               f"{_tail(r / 'log' / 'munged.log')}")
        host = socket.gethostname().split(".")[0]
        conf = f"""# written by harness.dem.localslurm
ClusterName=drumrheo
SlurmctldHost={host}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket={sock}
CredType=cred/munge
SlurmctldPort={_free_port()}
SlurmdPort={_free_port()}
StateSaveLocation={r / 'state'}
SlurmdSpoolDir={r / 'spool'}
SlurmctldPidFile={self._pidfile('slurmctld')}
SlurmdPidFile={self._pidfile('slurmd')}
SlurmctldLogFile={r / 'log' / 'slurmctld.log'}
SlurmdLogFile={r / 'log' / 'slurmd.log'}
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
SchedulerParameters=sched_interval=1
MinJobAge=600
KillWait=5
NodeName={host} NodeAddr=127.0.0.1 CPUs={self.cpus} RealMemory={_mem_mb()} State=UNKNOWN
PartitionName={self.partition} Nodes=ALL Default=YES MaxTime=INFINITE State=UP
"""
        self.conf.write_text(conf)
        env = {**os.environ, **self.env}
        for d in ("slurmctld", "slurmd"):
            run = subprocess.run([exes[d], "-f", str(self.conf)], capture_output=True,
                                 text=True, env=env)
            if run.returncode != 0:
                self.stop()
                raise RuntimeError(f"{d} did not start: {run.stderr.strip()}\n"
                                   f"{_tail(r / 'log' / (d + '.log'))}")
        t_end = time.monotonic() + timeout
        out = ""
        while time.monotonic() < t_end:
            q = subprocess.run([_find("sinfo"), "-h", "-o", "%T"], capture_output=True,
                               text=True, env=env)
            out = (q.stdout + q.stderr).strip()
            if q.returncode == 0 and out in ("idle", "mixed", "allocated"):
                return self
            time.sleep(0.3)
        self.stop()
        raise RuntimeError(f"the local Slurm node did not become idle in {timeout:g} s "
                           f"(sinfo: {out!r})\nslurmctld:\n{_tail(r / 'log' / 'slurmctld.log')}"
                           f"\nslurmd:\n{_tail(r / 'log' / 'slurmd.log')}")

    def restart(self, daemon: str = "slurmctld", down_s: float = 0.0) -> None:
        """Stop ``daemon`` and start it again after ``down_s`` s (it recovers its jobs
        from the state folder): the fault of a controller restart."""
        if daemon not in ("slurmctld", "slurmd"):
            raise ValueError(daemon)
        self.stop(daemons=(daemon,))
        time.sleep(down_s)
        run = subprocess.run([_find(daemon), "-f", str(self.conf)], capture_output=True,
                             text=True, env={**os.environ, **self.env})
        if run.returncode != 0:
            raise RuntimeError(f"{daemon} did not restart: {run.stderr.strip()}\n"
                               f"{_tail(self.root / 'log' / (daemon + '.log'))}")

    def stop(self, timeout: float = 10.0, daemons=("slurmd", "slurmctld", "munged")) -> None:
        """Stop the daemons this folder started (by their pid files), slurmd first."""
        for d in daemons:
            pf = self._pidfile(d)
            try:
                pid = int(pf.read_text().split()[0])
            except (OSError, ValueError, IndexError):
                continue
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:
                continue
            t_end = time.monotonic() + timeout
            while time.monotonic() < t_end:
                try:
                    os.kill(pid, 0)
                except ProcessLookupError:
                    break
                time.sleep(0.1)
            else:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("start", "stop"):
        print("usage: python -m harness.dem.localslurm start|stop DIR", file=sys.stderr)
        return 2
    ls = LocalSlurm(argv[1])
    if argv[0] == "start":
        try:
            ls.start()
        except RuntimeError as exc:
            print(f"localslurm: {exc}", file=sys.stderr)
            return 1
        print(f"export SLURM_CONF={ls.conf}")
    else:
        ls.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
