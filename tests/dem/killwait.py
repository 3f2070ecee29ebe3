"""Shared piece of the kill -9 / run-again tests: wait until a ``drumrheo run`` is past a
mid-record checkpoint, then kill its whole session.

The runner resumes from the last checkpoint whose step the engine's screen has passed, so
the kill waits for the screen (segments/screen.0.txt), not only for the checkpoint file:
a kill between the two would restart from the previous checkpoint and test less.

On a loaded machine the poll can wake after a small engine has passed several more
checkpoints: ``kill_mid_record`` retries on a fresh run directory until the resume point
leaves the dumps a test compares after it."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time

from harness.dem.dump import read_thermo
from harness.dem.runner import resumable_checkpoints
from harness.dem.store import RunDir


def record_steps(rd: RunDir) -> list[int]:
    """Steps of the record checkpoints written so far, ascending."""
    if not rd.restart.is_dir():
        return []
    return sorted(s for s, f in rd.checkpoints() if f.name.startswith("record-"))


def kill_past_checkpoint(p: subprocess.Popen, rd: RunDir, timeout: float, *,
                         min_records: int = 3, margin: int = 0,
                         poll: float = 0.05) -> bool:
    """kill -9 the session of ``p`` (started with ``start_new_session=True``) once at least
    ``min_records`` record checkpoints exist and the screen's last thermo step is more than
    ``margin`` steps past the second one; then wait for ``p``. False if the run ended, or
    ``timeout`` s passed, first."""
    killed = False
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and p.poll() is None:
        recs = record_steps(rd)
        scr = rd.segments / "screen.0.txt"
        seen = read_thermo(scr.read_text(errors="replace"))["step"] \
            if len(recs) >= min_records and scr.is_file() else []
        if len(seen) and int(seen.max()) > recs[1] + margin:
            os.killpg(p.pid, signal.SIGKILL)
            killed = True
            break
        time.sleep(poll)
    p.wait()
    return killed


def resume_step(rd: RunDir) -> int | None:
    """The checkpoint step ``drumrheo run`` resumes from (the runner's own rule)."""
    ks = resumable_checkpoints(rd)
    return ks[-1][0] if ks else None


def kill_mid_record(argv: list[str], rd: RunDir, timeout: float, *, latest: int,
                    attempts: int = 3, cwd=None, env=None, **kw) -> int:
    """Start ``argv`` (a ``drumrheo run``) in its own session and ``kill_past_checkpoint`` it,
    retried on a fresh run directory while the run would resume after step ``latest``.
    Returns the resume step."""
    for _ in range(attempts):
        p = subprocess.Popen(argv, cwd=cwd, env=env, start_new_session=True,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        if not kill_past_checkpoint(p, rd, timeout, **kw):
            raise AssertionError("the run ended before it could be killed")
        k = resume_step(rd)
        if k is not None and k <= latest:
            return k
        shutil.rmtree(rd.path)
    raise AssertionError(f"{attempts} kills all left the resume point past step {latest}")
