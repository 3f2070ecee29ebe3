"""Shared piece of the kill -9 / run-again tests: wait until a ``drumrheo run`` is past a
mid-record checkpoint, then kill its whole session.

The runner resumes from the last checkpoint whose step the engine's screen has passed, so
the kill waits for the screen (segments/screen.0.txt), not only for the checkpoint file:
a kill between the two would restart from the previous checkpoint and test less."""
from __future__ import annotations

import os
import signal
import subprocess
import time

from harness.dem.dump import read_thermo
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
