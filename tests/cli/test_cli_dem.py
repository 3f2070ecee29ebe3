"""``drumrheo run`` / ``drumrheo deck`` with the deck layer's real decks and real LIGGGHTS.

The spec is dem_inputs/examples/tiny-drum.toml (202 grains of 4 mm) with a shortened
schedule (settle 0.02 s, one 0.02 s spin-up chunk, 0.1 s of record), ~4 s of engine time.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from harness.cli import main
from harness.dem.store import RunDir, load_results
from killwait import kill_mid_record

REPO = Path(__file__).resolve().parents[2]
DRUMRHEO = [sys.executable, "-m", "harness.cli"]
SHORT = {"schedule.settle": 0.02, "schedule.spinup_chunk": 0.02,
         "schedule.spinup_min_chunks": 1, "schedule.spinup_max_chunks": 1,
         "schedule.record": 0.1, "output.checkpoint_interval": 0.02}


def short_spec(path: Path, **more) -> Path:
    from harness.dem.spec import load_spec
    s = load_spec(REPO / "dem_inputs" / "examples" / "tiny-drum.toml").replace(**SHORT, **more)
    path.write_text(s.to_toml())
    return path


# ---- bad input: exit 2 before anything starts ------------------------------------------
BAD = [
    ("scene.fill", 1.5, "scene.fill"),
    ("numerics.dt", 1e-3, "numerics.dt"),                     # above the Rayleigh limit
    ("forcing.components[0].peak_acceleration", 12.0, "peak_acceleration"),
]


@pytest.mark.parametrize("key,value,field", BAD)
def test_bad_spec_exits_2_before_the_engine(tmp_path, capsys, key, value, field):
    src = (REPO / "dem_inputs" / "examples" / "tiny-drum.toml").read_text()
    doc = tomllib.loads(src)
    from harness.dem.sweep import set_dotted
    set_dotted(doc, key, value)
    import tomli_w
    bad = tmp_path / "bad.toml"
    bad.write_text(tomli_w.dumps(doc))
    runs = tmp_path / "runs"
    rc = main(["run", str(bad), "--runs-dir", str(runs)])
    err = capsys.readouterr().err
    assert rc == 2
    assert field in err and "valid" in err
    assert not runs.exists()                                   # nothing was started


def test_bad_np_and_missing_spec_exit_2(tmp_path, capsys):
    spec = short_spec(tmp_path / "s.toml")
    assert main(["run", str(spec), "--np", "0", "--runs-dir", str(tmp_path / "r")]) == 2
    assert "--np" in capsys.readouterr().err
    assert main(["run", str(tmp_path / "nope.toml")]) == 2
    assert not (tmp_path / "r").exists()


def test_deck_command_renders(tmp_path):
    spec = short_spec(tmp_path / "s.toml")
    out = subprocess.run(DRUMRHEO + ["deck", str(spec), "--out", str(tmp_path / "d"),
                                     "--json"], capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert Path(info["input"]).is_file() and Path(info["mesh"]).is_file()
    assert "check/timestep/gran" in Path(info["input"]).read_text()


# ---- a real run -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("ref")
    spec = short_spec(d / "s.toml")
    out = subprocess.run(DRUMRHEO + ["run", str(spec), "--runs-dir", str(d / "runs"),
                                     "--name", "ref"],
                         capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return spec, d / "runs" / "ref", RunDir(d / "runs" / "ref").status(), out


@pytest.mark.engine
def test_run_displacement_equals_law_and_engine(reference_run):
    spec_path, run_dir, st0, _ = reference_run
    assert st0["state"] == "done" and st0["n_dumps"] >= 20
    r = load_results(run_dir)
    spec = tomllib.loads(spec_path.read_text())
    # the law from the spec text and the log's record_start line, evaluated here
    log = (run_dir / "log.liggghts").read_text()
    line = [ln for ln in log.splitlines() if ln.startswith("DRUMRHEO record_start")][-1]
    n0 = int(line.split()[3])
    dt = r.attrs["dt"]
    t0 = n0 * dt
    x = np.zeros(len(r))
    for c in spec["forcing"]["components"]:
        f, ph = c["frequency"], c.get("phase", 0.0)
        a = c["peak_acceleration"] / (2 * math.pi * f) ** 2
        x += a * (np.cos(2 * math.pi * f * (r.time - t0) + ph) - math.cos(ph))
    assert np.abs(r.drum_displacement - x).max() <= 1e-9
    assert r.step[0] == n0 and r.attrs["phase_reference"]["osc_start_step"] == n0
    # what the engine did with its mesh, at every dump, to 1e-9 m (and its print bound)
    assert np.all(np.isfinite(r.drum_measured))
    err = np.abs(r.drum_measured - r.drum_displacement)
    assert err.max() <= 1e-9, err.max()
    assert np.all(err <= r.drum_measured_bound + 1e-12)
    assert np.abs(r.drum_displacement).max() > 1e-4          # it did move (A = 0.5 mm)
    # check/timestep/gran kept in the stored log and thermo; dt below the Rayleigh limit
    assert "check/timestep/gran" in log
    st = RunDir(run_dir).status()
    assert 0 < st["timestep_check"]["dt_over_rayleigh_max"] <= 0.2
    assert np.all(np.isfinite(r.thermo["tscheck"]))
    assert r.attrs["engine_version"].startswith("LIGGGHTS-PUBLIC 3.8.0")
    assert st["drumrheo_commit"] and st["wall_time_s"] > 0


@pytest.mark.engine
def test_progress_bar_and_not_redone(reference_run):
    spec_path, run_dir, st, out = reference_run
    # tqdm on stderr, fed by the thermo rows: reaches the end step the deck announced
    end = st["markers"]["end_step"]
    assert "step/s" in out.stderr and f"{end}/{end}" in out.stderr
    assert "done" in out.stdout
    again = subprocess.run(DRUMRHEO + ["run", str(spec_path), "--runs-dir",
                                       str(run_dir.parent), "--name", "ref", "--json"],
                           capture_output=True, text=True, cwd=REPO, timeout=60)
    assert again.returncode == 0
    summary = json.loads(again.stdout.strip().splitlines()[-1])
    assert summary["redone"] is False and summary["segments"] == 1


@pytest.mark.engine
def test_kill9_drumrheo_run_then_run_again(reference_run, tmp_path):
    spec_path, ref_dir, *_ = reference_run
    runs = tmp_path / "runs"
    rd = RunDir(runs / "k")
    # relative --runs-dir, started elsewhere than the repository
    argv = DRUMRHEO + ["run", str(spec_path), "--runs-dir", "runs", "--name", "k",
                       "--no-progress"]
    # kill once the screen (what the runner resumes from) is past a mid-record checkpoint
    # that leaves 5 of the reference's dumps after it
    kill_mid_record(argv, rd, 60, latest=int(load_results(ref_dir).step[-6]), cwd=tmp_path)
    assert rd.status()["state"] == "running" and not rd.results.exists()
    out = subprocess.run(argv + ["--json"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    st = rd.status()
    assert st["state"] == "done" and len(st["segments"]) == 2
    k0 = st["segments"][1]["start_step"]
    a, b = load_results(ref_dir), load_results(rd.path)
    # same dumps, same grains, the same drum law through the restart (bitwise)
    np.testing.assert_array_equal(a.step, b.step)
    np.testing.assert_array_equal(a.offsets, b.offsets)
    np.testing.assert_array_equal(a.drum_displacement, b.drum_displacement)
    np.testing.assert_array_equal(a.drum_measured, b.drum_measured)
    assert k0 > a.step[0]
    # every dump, before and after the checkpoint: bitwise. The deck writes exact
    # checkpoints (`run 0 post no` then write_restart, see harness/dem/RUNS.md) and dumps
    # positions and velocities with %.17g, so the resumed run is the uninterrupted one.
    after = a.step > k0
    assert after.sum() >= 5
    for k in range(len(a)):
        da, db = a.dump(k), b.dump(k)
        for key in ("id", "type", "radius", "pos", "vel"):
            np.testing.assert_array_equal(da[key], db[key], err_msg=f"dump {k} {key}")
    dmax = max(np.abs(a.dump(k)["pos"] - b.dump(k)["pos"]).max()
               for k in np.flatnonzero(after))
    print(f"resume difference after step {k0}: max |dx| = {dmax:.3e} m "
          f"over {after.sum()} dumps")
    assert dmax == 0.0
    # the thermo rows too (kinetic energies after the restart)
    np.testing.assert_array_equal(a.thermo["step"], b.thermo["step"])
    cols = [c for c in a.thermo if c not in ("step", "cpu")]
    assert "kineng" in cols and "rke" in cols
    # check/timestep/gran's vector (tscheck*) is 0 in the resumed segment's first row:
    # the fix has not evaluated yet after read_restart (a diagnostic, not the state)
    fresh = a.thermo["step"] == k0
    for col in cols:
        sel = ~fresh if col.startswith("tscheck") else slice(None)
        np.testing.assert_array_equal(a.thermo[col][sel], b.thermo[col][sel], err_msg=col)


@pytest.mark.engine
@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="--np 2 needs 2 cores")
def test_kill9_resume_on_two_ranks_bitwise(tmp_path):
    """The same kill -9 / run-again on 2 MPI ranks: bitwise too. Before the decks reloaded
    every checkpoint (clear + read_restart in the uninterrupted run as well) the resumed
    run was 1.8e-7 m off ~1,300 steps later: read_restart deals the atoms to the ranks in
    file order, which sets the order of the neighbour lists and so of the force sums."""
    spec_path = short_spec(tmp_path / "s.toml")
    base = DRUMRHEO + ["run", str(spec_path), "--runs-dir", str(tmp_path / "runs"),
                       "--np", "2", "--no-progress"]
    out = subprocess.run(base + ["--name", "ref"], capture_output=True, text=True, cwd=REPO,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    rd = RunDir(tmp_path / "runs" / "k")
    kill_mid_record(base + ["--name", "k"], rd, 60, cwd=REPO,
                    latest=int(load_results(tmp_path / "runs" / "ref").step[-6]))
    out = subprocess.run(base + ["--name", "k"], capture_output=True, text=True, cwd=REPO,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    st = rd.status()
    assert st["state"] == "done" and len(st["segments"]) == 2
    k0 = st["segments"][1]["start_step"]
    a, b = load_results(tmp_path / "runs" / "ref"), load_results(rd.path)
    np.testing.assert_array_equal(a.step, b.step)
    np.testing.assert_array_equal(a.drum_displacement, b.drum_displacement)
    assert np.abs(b.drum_measured - b.drum_displacement).max() <= 1e-9
    for k in np.flatnonzero(a.step <= k0):                  # before the checkpoint: equal
        np.testing.assert_array_equal(a.dump(k)["pos"], b.dump(k)["pos"])
    after = np.flatnonzero(a.step > k0)
    assert len(after) >= 5
    dmax = max(np.abs(a.dump(k)["pos"] - b.dump(k)["pos"]).max() for k in after)
    print(f"2 ranks: resume at {k0}, max |dx| after = {dmax:.3e} m over {len(after)} dumps")
    assert dmax == 0.0
    for k in after:
        np.testing.assert_array_equal(a.dump(k)["vel"], b.dump(k)["vel"])
