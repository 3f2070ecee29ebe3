"""Broken runs are ``failed`` (with the reason and the log tail), never ``done``; faults
leave a clear state; folders drumrheo did not make are never cleaned.

Real LIGGGHTS on the tiny drum (<= 344 grains). The health checks themselves
(``health_problem``) are also exercised on synthetic results files, where each defect can
be planted exactly.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest

from continuum.tools.errors import InputError
from harness.dem.engine import Engine
from harness.dem.runner import Plan, fill_problem, health_problem, run_spec
from harness.dem.spec import load_spec
from harness.dem.store import ResultsWriter, RunDir

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "dem_inputs" / "examples" / "tiny-drum.toml"
DRUMRHEO = [sys.executable, "-m", "harness.cli"]
SHORT = {"schedule.settle": 0.02, "schedule.spinup_chunk": 0.02,
         "schedule.spinup_min_chunks": 1, "schedule.spinup_max_chunks": 1,
         "schedule.record": 0.06, "output.checkpoint_interval": 0.02}


# ---- the checks on planted defects -------------------------------------------------------
def _results(tmp_path, n_dumps=4, n=20, plant=None, scene="drum"):
    rd = RunDir(tmp_path / f"r-{uuid.uuid4().hex[:6]}").create()
    w = ResultsWriter(rd)
    rng = np.random.default_rng(1)
    rows = []
    for k in range(n_dumps):
        m = n
        pos = rng.uniform(-0.01, 0.01, (m, 3))
        typ = np.ones(m, np.int32)
        if scene == "layer":
            pos[:, 2] = np.abs(pos[:, 2]) + 0.002
            typ[:5] = 3
            pos[:5, 2] = -0.001
        parts = {"id": np.arange(1, m + 1), "type": typ, "radius": np.full(m, 0.001),
                 "pos": pos, "vel": np.zeros((m, 3))}
        if plant:
            parts = plant(k, parts)
        rows.append((100 + 10 * k, (100 + 10 * k) * 1e-5, parts, 0.0, 0.0, np.nan, np.nan))
    w.append_many(rows)
    plan = Plan(input_file=Path("x"), dt=1e-5, forcing=[], phase_reference={},
                scene=scene, scene_attrs={"radius": 0.03} if scene == "drum" else {},
                markers={"oscillation_start_step": 100, "end_step": 100 + 10 * (n_dumps - 1)})
    return plan, w


def test_healthy_synthetic_run_passes(tmp_path):
    for scene in ("drum", "layer"):
        plan, w = _results(tmp_path, scene=scene)
        assert health_problem(plan, w.f, {}) is None
        w.close()


def _nan(k, p):
    if k == 2:
        p["pos"] = p["pos"].copy()
        p["pos"][3, 1] = np.nan
    return p


def _outside(k, p):
    if k == 1:
        p["pos"] = p["pos"].copy()
        p["pos"][0, 1:] = [0.025, 0.02]          # 3.2 cm from the axis of a 3 cm drum
    return p


def _lost(k, p):
    if k == 3:
        p = {key: v[:-2] for key, v in p.items()}
    return p


def _below(k, p):
    p["pos"] = p["pos"].copy()
    p["pos"][7, 2] = -0.004
    return p


@pytest.mark.parametrize("plant,scene,needle", [
    (_nan, "drum", "non-finite position or velocity at step 120"),
    (_outside, "drum", "a grain left the drum"),
    (_lost, "drum", "atom count changed: 20 atoms at step 100, 18 at step 130"),
    (_below, "layer", "a grain fell below the base"),
])
def test_planted_defects_are_named(tmp_path, plant, scene, needle):
    plan, w = _results(tmp_path, plant=plant, scene=scene)
    assert needle in (health_problem(plan, w.f, {}) or "")
    w.close()


def test_thermo_atom_count_and_dump_gaps(tmp_path):
    plan, w = _results(tmp_path)
    plan.markers["fill_result.step"] = 50
    thermo = {"step": np.array([40, 50, 60, 100]), "atoms": np.array([10, 20, 19, 20])}
    assert "atom count in the thermo rows" in health_problem(plan, w.f, thermo)
    plan.markers["end_step"] = 200
    assert "last dump at step 130, not at the end step 200" in health_problem(plan, w.f, {})
    w.close()
    assert fill_problem({"fill_result.atoms": 14, "fill_result.target": 385}).startswith(
        "fill: 14 of 385 grains")
    assert fill_problem({"fill_result.atoms": 385, "fill_result.target": 385}) is None


# ---- the real engine ---------------------------------------------------------------------
@pytest.mark.engine
def test_underfilled_drum_fails_early_and_is_refused_downstream(tmp_path):
    spec = load_spec(TINY).replace(**{"scene.fill": 0.85, "schedule.fill_max_chunks": 1})
    st = run_spec(spec, tmp_path / "runs", name="under", progress=False)
    assert st["state"] == "failed"
    assert st["error"].startswith("fill: ") and " of 344 grains inserted" in st["error"]
    n = int(st["error"].split()[1])
    assert 0 < n < 344
    assert "fill_result" in st["log_tail"]
    rd = RunDir(tmp_path / "runs" / "under")
    assert not rd.results.exists()
    # stopped at the fill: the record phase never started
    assert "record_start.step" not in st["markers"]
    out = subprocess.run(DRUMRHEO + ["tracks", str(rd.path), "--out", str(tmp_path / "t.h5")],
                         capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert "under" in out.stderr and "failed" in out.stderr and "of 344" in out.stderr
    assert not (tmp_path / "t.h5").exists()


@pytest.mark.engine
def test_foreign_folder_is_refused_and_untouched(tmp_path):
    d = tmp_path / "runs" / "mine"
    for sub in ("restart", "segments", "dump"):
        (d / sub).mkdir(parents=True)
    (d / "restart" / "a.restart").write_text("keep")
    (d / "segments" / "screen.0.txt").write_text("keep")
    (d / "dump" / "dump.100.bin").write_text("keep")
    (d / "paper.tex").write_text("keep")
    before = sorted(str(p.relative_to(d)) for p in d.rglob("*"))
    with pytest.raises(InputError, match="not a drumrheo run"):
        run_spec(load_spec(TINY), tmp_path / "runs", name="mine", progress=False)
    assert sorted(str(p.relative_to(d)) for p in d.rglob("*")) == before
    assert all(p.read_text() == "keep" for p in d.rglob("*") if p.is_file())


@pytest.mark.parametrize("name", ["../../x", "/abs/x", "..", "a\x1bb"])
def test_escaping_names_write_nothing(tmp_path, name):
    runs = tmp_path / "a" / "b" / "runs"
    with pytest.raises(InputError, match="name"):
        run_spec(load_spec(TINY), runs, name=name, progress=False)
    assert not any(tmp_path.rglob("*"))
    assert not Path("/abs").exists()


def test_missing_mpirun_refused_before_any_folder(tmp_path):
    eng = Engine(executable=shutil.which("liggghts") or "/usr/bin/liggghts", mpirun=None)
    np_ = 2 if (os.cpu_count() or 1) >= 2 else 1
    if np_ == 1:
        pytest.skip("needs 2 cores for --np 2")
    with pytest.raises(InputError, match="mpirun"):
        run_spec(load_spec(TINY), tmp_path / "runs", name="m", nprocs=2, engine=eng,
                 progress=False)
    assert not (tmp_path / "runs").exists()


def test_np_above_the_core_count_is_refused(tmp_path):
    with pytest.raises(InputError, match="core count"):
        run_spec(load_spec(TINY), tmp_path / "runs", name="m",
                 nprocs=(os.cpu_count() or 1) + 1, progress=False)
    assert not (tmp_path / "runs").exists()


def test_second_concurrent_run_is_one_line(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(load_spec(TINY).to_toml())
    rd = RunDir(tmp_path / "runs" / "busy")
    fd = rd.lock()                        # another drumrheo holds the run
    try:
        out = subprocess.run(DRUMRHEO + ["run", str(spec), "--runs-dir", str(tmp_path / "runs"),
                                         "--name", "busy", "--no-progress"],
                             capture_output=True, text=True, cwd=REPO, timeout=120)
    finally:
        os.close(fd)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [out.stderr.strip()]
    assert "busy" in out.stderr and "no other drumrheo process" in out.stderr
    assert not rd.status_file.exists()


@pytest.fixture
def small_disk(tmp_path):
    mnt = tmp_path / "disk"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {r.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.engine
def test_disk_full_is_failed_with_one_line(small_disk, tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(load_spec(TINY).to_toml())       # ~3 MB of dumps + results: too much
    out = subprocess.run(DRUMRHEO + ["run", str(spec), "--runs-dir", str(small_disk),
                                     "--name", "full", "--no-progress"],
                         capture_output=True, text=True, cwd=REPO, timeout=300)
    assert out.returncode == 3, out.stderr[-2000:]
    assert "Traceback" not in out.stderr
    err = [ln for ln in out.stderr.splitlines() if ln.startswith("drumrheo: error:")]
    assert len(err) == 1 and "full" in err[0]
    assert any(k in err[0] for k in ("no space", "empty", "Errno 28", "exit code"))
    st = json.loads((small_disk / "full" / "status.json").read_text())
    assert st["state"] == "failed" and st["error"]
    assert not (small_disk / "full" / "results.h5").exists()


def test_file_size_limit_is_failed_not_running(tmp_path):
    """The writer refuses an append the file-size limit cannot take (HDF5 would crash)."""
    import resource
    rd = RunDir(tmp_path / "r").create()
    w = ResultsWriter(rd)
    parts = {"id": np.arange(1, 1001), "type": np.ones(1000, np.int32),
             "radius": np.full(1000, 1e-3), "pos": np.zeros((1000, 3)),
             "vel": np.zeros((1000, 3))}
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, hard))
    try:
        with pytest.raises(OSError, match="file size limit"):
            for k in range(100):
                w.append(k, k * 1e-5, parts, 0.0, 0.0)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
    w.close()
