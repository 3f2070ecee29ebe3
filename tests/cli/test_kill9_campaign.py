"""kill -9 at random points of runs and sweeps, then the same command again: the result is
bitwise the uninterrupted one (real LIGGGHTS, the tiny drum with a short schedule).

The kill times are drawn (fixed seed) over the whole wall time of the uninterrupted command,
so they land in the fill, settle, spin-up, record, the conversion and the final rename alike.
8 kills of ``drumrheo run`` and 3 of ``drumrheo sweep`` (2 runs side by side).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from harness.dem.spec import load_spec
from harness.dem.store import RunDir, results_difference

pytestmark = pytest.mark.engine
REPO = Path(__file__).resolve().parents[2]
DRUMRHEO = [sys.executable, "-m", "harness.cli"]
SHORT = {"schedule.settle": 0.02, "schedule.spinup_chunk": 0.02,
         "schedule.spinup_min_chunks": 1, "schedule.spinup_max_chunks": 1,
         "schedule.record": 0.06, "output.checkpoint_interval": 0.02}


def _spec(tmp: Path) -> Path:
    s = load_spec(REPO / "dem_inputs" / "examples" / "tiny-drum.toml").replace(**SHORT)
    p = tmp / "short.toml"
    p.write_text(s.to_toml())
    return p


def _same(a_dir: Path, b_dir: Path) -> None:
    assert results_difference(a_dir, b_dir) is None, results_difference(a_dir, b_dir)


def _kill_after(argv, seconds: float, cwd: Path, screen: Path | None = None,
                at_step: int | None = None) -> None:
    """Start ``argv``; kill -9 its session after ``seconds`` or, with ``at_step``, once the
    engine's screen shows a thermo row at or past that step (a point of the simulation,
    independent of the machine's load)."""
    from harness.dem.dump import read_thermo
    p = subprocess.Popen(argv, cwd=cwd, start_new_session=True, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    t_end = time.monotonic() + (seconds if at_step is None else 300)
    while p.poll() is None and time.monotonic() < t_end:
        if at_step is not None and screen is not None and screen.is_file():
            s = read_thermo(screen.read_text(errors="replace"))["step"]
            if len(s) and int(s.max()) >= at_step:
                break
        time.sleep(0.02)
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGKILL)          # the driver and its engine: kill -9
    p.wait()


def test_kill9_runs_at_random_points(tmp_path):
    spec = _spec(tmp_path)
    runs = tmp_path / "runs"
    base = DRUMRHEO + ["run", str(spec), "--runs-dir", str(runs), "--no-progress"]
    t0 = time.monotonic()
    ref = subprocess.run(base + ["--name", "ref"], cwd=REPO, capture_output=True, text=True,
                         timeout=300)
    wall = time.monotonic() - t0
    assert ref.returncode == 0, ref.stderr[-2000:]
    mk = RunDir(runs / "ref").status()["markers"]
    end, spin = int(mk["end_step"]), int(mk["phase_spinup.start_step"])
    rng = np.random.default_rng(20261215)
    # 4 kills at random wall times (anywhere: start-up, fill, conversion, the final rename)
    # and 4 at random steps after the settle checkpoint (spin-up and record, where a resume
    # from a checkpoint is possible; the fill takes most of the steps of this short spec)
    points = [("time", float(t)) for t in np.sort(rng.uniform(0.05, 0.97, 4)) * wall] + \
             [("step", int(s)) for s in np.sort(rng.integers(spin + 1, end, 4))]
    resumed = 0
    for i, (kind, at) in enumerate(points):
        name = f"k{i}"
        scr = runs / name / "segments" / "screen.0.txt"
        _kill_after(base + ["--name", name], at if kind == "time" else 300, REPO,
                    screen=scr, at_step=at if kind == "step" else None)
        st = RunDir(runs / name).status()
        assert st.get("state") in (None, "pending", "running", "done"), st
        out = subprocess.run(base + ["--name", name, "--json"], cwd=REPO, capture_output=True,
                             text=True, timeout=300)
        assert out.returncode == 0, (kind, at, out.stderr[-2000:])
        summary = json.loads(out.stdout.strip().splitlines()[-1])
        assert summary["state"] == "done"
        resumed += summary["segments"] > 1 and \
            RunDir(runs / name).status()["segments"][-1]["start_step"] > 0
        _same(runs / "ref", runs / name)
    print(f"kill points {points} (end step {end}, {wall:.1f} s); {resumed} resumed from a "
          "checkpoint, the others started again or had finished")
    assert resumed >= 2


def test_kill9_sweeps_at_random_points(tmp_path):
    spec = _spec(tmp_path)
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'name = "k9"\nbase = "{spec}"\n[grid]\n"scene.omega" = [2.5, 3.0]\n')
    argv = DRUMRHEO + ["sweep", str(sweep), "--jobs", "2", "--json"]
    t0 = time.monotonic()
    ref = subprocess.run(argv + ["--runs-dir", str(tmp_path / "ref")], cwd=REPO,
                         capture_output=True, text=True, timeout=600)
    wall = time.monotonic() - t0
    assert ref.returncode == 0, ref.stderr[-2000:]
    rng = np.random.default_rng(7)
    for i, t in enumerate(np.sort(rng.uniform(0.2, 0.95, 3)) * wall):
        rd = tmp_path / f"k{i}"
        _kill_after(argv + ["--runs-dir", str(rd)], float(t), REPO)
        out = subprocess.run(argv + ["--runs-dir", str(rd)], cwd=REPO, capture_output=True,
                             text=True, timeout=600)
        assert out.returncode == 0, (t, out.stderr[-2000:])
        summary = json.loads(out.stdout.strip().splitlines()[-1])
        assert summary["n_done"] == summary["n_runs"] == 2
        for run in ("000-omega2.5", "001-omega3"):
            _same(tmp_path / "ref" / "k9" / run, rd / "k9" / run)
