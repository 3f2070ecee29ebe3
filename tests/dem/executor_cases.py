"""Shared pieces of the executor tests (Dask, Slurm): a short tiny-drum sweep, the
``drumrheo sweep`` command line on it, waiting for a point to be half way, finding its
processes, and the "nothing lost, nothing duplicated" check against the run store."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from harness.dem.soak import engine_of, engines_under, processes  # noqa: F401 (re-exported)
from harness.dem.store import RunDir, load_results

REPO = Path(__file__).resolve().parents[2]
RECORD = 0.2                  # s of record phase: 100 dumps at 500 fps, ~6 s of CPU a point
CHECKPOINT = 0.02
# wall-time limits of the scheduler tests: seconds on a quiet 2-core machine, but minutes
# when other jobs share the cores (measured here at load average 20: 5-10 x slower)
LIMIT = 500


def short_sweep(d: Path, values=(2.5, 3.0, 3.5), name="exec-scan", executor: str = "",
                record: float = RECORD) -> Path:
    from harness.dem.spec import load_spec
    s = load_spec(REPO / "dem_inputs" / "examples" / "tiny-drum.toml").replace(**{
        "schedule.settle": 0.02, "schedule.spinup_chunk": 0.02,
        "schedule.spinup_min_chunks": 1, "schedule.spinup_max_chunks": 1,
        "schedule.record": record, "output.checkpoint_interval": CHECKPOINT})
    d.mkdir(parents=True, exist_ok=True)
    (d / "base.toml").write_text(s.to_toml())
    p = d / "SWEEP.toml"
    grid = ", ".join(f"{v}" for v in values)
    p.write_text(f'name = "{name}"\nbase = "base.toml"\n[grid]\n"scene.omega" = [{grid}]\n'
                 + executor)
    return p


def sweep_argv(sweep_file: Path, executor: str, runs: Path, *more: str) -> list[str]:
    """``drumrheo sweep SWEEP --executor EXECUTOR [more] --runs-dir RUNS --json``."""
    return [sys.executable, "-m", "harness.cli", "sweep", str(sweep_file), "--executor",
            executor, *more, "--runs-dir", str(runs), "--json"]


def sweep_case(tmp_path: Path, values=(2.5, 3.0, 3.5), name: str = "exec-scan"):
    """The short sweep, loaded: (sweep, runs folder, sweep root, point names)."""
    from harness.dem.sweep import load_sweep
    sw = load_sweep(short_sweep(tmp_path, values=values, name=name))
    runs = tmp_path / "runs"
    return sw, runs, runs / sw.name, [r.name for r in sw.runs]


def sweep_in_thread(sw, runs: Path, ex):
    """``run_sweep`` on ``ex`` in a thread, so that the test can hurt it meanwhile:
    (thread, out); see join_sweep."""
    from harness.dem.sweep import run_sweep
    out = {}

    def go():
        try:
            out["res"] = run_sweep(sw, runs, executor=ex, progress=False)
        except BaseException as exc:  # noqa: BLE001 - reported by join_sweep
            out["exc"] = exc
    t = threading.Thread(target=go)
    t.start()
    return t, out


def join_sweep(t: threading.Thread, out: dict) -> dict:
    """The sweep's summary, once its thread ended (within LIMIT s) without raising."""
    t.join(timeout=LIMIT)
    assert not t.is_alive(), f"the sweep did not end within {LIMIT} s"
    assert "exc" not in out, out.get("exc")
    return out["res"]


def cli_sweep_case(tmp_path: Path, name: str, executor: str, *more: str):
    """The two-point short sweep ``name`` and its command line: (argv, sweep root, names)."""
    sw, runs, root, names = sweep_case(tmp_path, values=(2.5, 3.0), name=name)
    return sweep_argv(tmp_path / "SWEEP.toml", executor, runs, *more), root, names


def _cli_env() -> dict:
    # read at call time: the slurm fixture sets SLURM_CONF after this module is imported
    return {**os.environ, "PYTHONPATH": str(REPO)}


def start_cli(argv, new_session: bool = False) -> subprocess.Popen:
    """Start a ``drumrheo`` command line in the background, its output discarded."""
    return subprocess.Popen(argv, cwd=REPO, env=_cli_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=new_session)


def run_cli(argv) -> list[dict]:
    """Run a ``drumrheo ... --json`` command line to its end (exit 0): its JSON lines."""
    out = subprocess.run(argv, cwd=REPO, env=_cli_env(), capture_output=True, text=True,
                         timeout=LIMIT)
    assert out.returncode == 0, out.stderr[-3000:]
    return [json.loads(ln) for ln in out.stdout.strip().splitlines()]


def record_checkpoints(run_dir: Path) -> int:
    return len(list((Path(run_dir) / "restart").glob("record-*.restart")))


def wait_half_way(root: Path, names, n_ck: int = 3, timeout: float = 300.0, exclude=()):
    """The first point that is running with >= n_ck record checkpoints (None on timeout)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        for n in names:
            if n in exclude:
                continue
            rd = RunDir(root / n)
            if rd.status().get("state") == "running" and record_checkpoints(rd.path) >= n_ck:
                return n
        time.sleep(0.05)
    return None


def driver_of(run_name: str) -> tuple[int, int] | None:
    """(pid, parent pid) of the ``drumrheo run ... --name run_name`` process."""
    for pid, ppid, cmd, _ in processes():
        if "harness.cli" in cmd and "run" in cmd and "--name" in cmd and \
                cmd[cmd.index("--name") + 1] == run_name:
            return pid, ppid
    return None


def assert_complete_once(root: Path, names) -> dict:
    """Every point done, each dump exactly once (same steps as every other point: the
    points share the schedule), results.h5 steps strictly increasing; returns segments."""
    steps, segs = {}, {}
    for n in names:
        st = RunDir(root / n).status()
        assert st["state"] == "done", (n, st.get("error"))
        r = load_results(root / n)
        assert np.all(np.diff(r.step) > 0), n          # nothing written twice
        steps[n] = r.step
        segs[n] = len(st["segments"])
        assert not (root / n / "results.partial.h5").exists()
    ref = steps[names[0]]
    expected = int(round(RECORD * 500)) + 1
    for n in names:
        assert len(steps[n]) == expected, (n, len(steps[n]))   # nothing lost
        assert np.array_equal(steps[n] - steps[n][0], ref - ref[0]), n
    return segs
