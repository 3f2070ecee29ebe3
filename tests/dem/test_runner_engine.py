"""Runs with the real LIGGGHTS on the tiny drum deck (test_dem_run_tinydeck.py, 150 grains).

* the drum displacement stored in results.h5 is the spec's law (checked against an
  independent evaluation, to 1e-9 m) and what the engine did with its mesh (the
  ``dump mesh/stl`` vertices, 6 printed digits) is checked against a model of LIGGGHTS'
  ``move/mesh wiggle`` stepping (measured: x_n = sum_{i=1..n} v(t_i) dt);
* kill -9 of the driver in the middle of a run, then the same run again: it resumes from
  the last checkpoint and its results are bitwise those of an uninterrupted run;
* a finished run is not redone; a failed run keeps the engine's error and log tail.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from harness.dem.dump import read_thermo
from harness.dem.runner import run_spec
from harness.dem.store import RunDir, load_results
from test_runner_tinydeck import DEFAULT, TinyRenderer

pytestmark = pytest.mark.engine
TESTS = Path(__file__).parent


def _law(step, s):
    """Independent evaluation of the spec's law for the tiny deck (wiggle from settle)."""
    w = 2 * math.pi * s["freq"]
    tau = (np.asarray(step) - s["settle_steps"]) * s["dt"]
    return s["amp"] * np.sin(w * tau), s["amp"] * w * np.cos(w * tau)


def _engine_model(step, s):
    """LIGGGHTS' wiggle stepping: the mesh moves by v(t_i) dt with v at the step's end."""
    w, dt = 2 * math.pi * s["freq"], s["dt"]
    n_max = int(np.max(step)) - s["settle_steps"]
    inc = s["amp"] * w * dt * np.cos(w * dt * np.arange(1, n_max + 1))
    x = np.concatenate([[0.0], np.cumsum(inc)])
    return x[np.asarray(step) - s["settle_steps"]]


def test_run_law_engine_mesh_and_timestep_check(tmp_path):
    st = run_spec({}, tmp_path, name="a", renderer=TinyRenderer(), progress=False)
    assert st["state"] == "done", st.get("error")
    assert st["engine_version"].startswith("LIGGGHTS-PUBLIC 3.8.0")
    r = load_results(tmp_path / "a")
    s = DEFAULT
    np.testing.assert_array_equal(r.step, np.arange(1000, 3001, 250))
    np.testing.assert_allclose(r.time, r.step * 1e-5, rtol=0, atol=1e-15)
    x, u = _law(r.step, s)
    assert np.abs(r.drum_displacement - x).max() <= 1e-9
    assert np.abs(r.drum_velocity - u).max() <= 1e-9 * 2 * math.pi * s["freq"]
    # what the engine did: every dump has a mesh, within its print precision of the model
    assert np.all(np.isfinite(r.drum_measured))
    model = _engine_model(r.step, s)
    assert np.all(np.abs(r.drum_measured - model) <= r.drum_measured_bound + 1e-12)
    assert r.drum_measured_bound.max() <= 5e-9
    # the engine's drum deviates from the continuous law by its O(dt) stepping only
    dev = np.abs(r.drum_measured - x).max()
    w = 2 * math.pi * s["freq"]
    assert dev <= s["amp"] * w * s["dt"]                   # measured 1.14e-7 m here
    # a one-step error of the phase reference would be seen (>> the print bound)
    shifted = _engine_model(r.step + 1, s)
    assert np.abs(r.drum_measured - shifted)[1:].max() > 20 * r.drum_measured_bound.max()
    # the phase reference is logged
    assert r.attrs["phase_reference"]["step"] == 1000
    assert r.attrs["phase_reference"]["time"] == pytest.approx(0.01, abs=1e-15)
    # check/timestep/gran output kept: in the log and in the thermo; dt is 11.6 % of t_R
    log = (tmp_path / "a" / "log.liggghts").read_text()
    assert "check/timestep/gran" in (tmp_path / "a" / "deck" / "in.tiny").read_text()
    assert "tscheck" in log
    frac = st["timestep_check"]["dt_over_rayleigh_max"]
    t_r = math.pi * 1e-3 * math.sqrt(2500 / (1e7 / 2.6)) / (0.1631 * 0.3 + 0.8766)
    assert frac == pytest.approx(1e-5 / t_r, rel=1e-6)
    # thermo stored and atoms conserved
    assert np.all(r.thermo["atoms"][r.thermo["step"] >= 1000] == 150)


def test_finished_run_is_not_redone(tmp_path):
    rdr = TinyRenderer()
    spec = {"end_step": 1500}
    run_spec(spec, tmp_path, name="a", renderer=rdr, progress=False)
    res = tmp_path / "a" / "results.h5"
    m0 = res.stat().st_mtime_ns
    st = run_spec(spec, tmp_path, name="a", renderer=rdr, progress=False)
    assert st["redone"] is False and st["state"] == "done"
    assert res.stat().st_mtime_ns == m0
    assert len(st["segments"]) == 1
    # another spec under the same name is refused, naming the field
    from continuum.tools.errors import InputError
    with pytest.raises(InputError, match="name"):
        run_spec({"end_step": 1750}, tmp_path, name="a", renderer=rdr, progress=False)


def test_failed_run_keeps_error_and_log_tail(tmp_path):
    st = run_spec({"extra": "fix bad all no/such/style"}, tmp_path, name="bad",
                  renderer=TinyRenderer(), progress=False)
    assert st["state"] == "failed"
    assert "ERROR" in st["error"] and "no/such/style" in st["error"]
    assert "no/such/style" in st["log_tail"]
    assert not (tmp_path / "bad" / "results.h5").exists()


KILL_SPEC = dict(end_step=13000, restart_every=1000, dump_every=500)
DRIVER = ("import json, sys; sys.path.insert(0, sys.argv[3]);"
          "from test_runner_tinydeck import TinyRenderer;"
          "from harness.dem.runner import run_spec;"
          "run_spec(json.loads(sys.argv[1]), sys.argv[2], name='k', renderer=TinyRenderer(),"
          " progress=False)")


def _engines_in(run_dir: Path) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                if os.path.realpath(os.readlink(p / "cwd")) == os.path.realpath(run_dir) and \
                        b"liggghts" in (p / "cmdline").read_bytes():
                    out.append(int(p.name))
            except OSError:
                pass
    return out


def test_kill9_then_resume_matches_uninterrupted(tmp_path):
    rdr = TinyRenderer()
    ref = run_spec(KILL_SPEC, tmp_path / "ref", name="k", renderer=rdr, progress=False)
    assert ref["state"] == "done"
    kdir = tmp_path / "kill"
    proc = subprocess.Popen([sys.executable, "-c", DRIVER, json.dumps(KILL_SPEC), str(kdir),
                             str(TESTS)], start_new_session=True, cwd=TESTS.parents[1])
    rd = RunDir(kdir / "k")
    t_end = time.monotonic() + 25
    killed_at = None
    while time.monotonic() < t_end and proc.poll() is None:
        cps = [s for s, _ in rd.checkpoints()] if rd.restart.is_dir() else []
        # kill once the engine's screen has passed the checkpoint too (the runner resumes
        # from the last checkpoint the screen passed; under load the screen lags behind)
        scr = rd.segments / "screen.0.txt"
        seen = read_thermo(scr.read_text(errors="replace"))["step"] \
            if cps and max(cps) >= 5000 and scr.is_file() else []
        if len(seen) and int(seen.max()) >= max(cps):
            os.killpg(proc.pid, signal.SIGKILL)          # driver and engine: kill -9
            killed_at = max(cps)
            break
        time.sleep(0.02)
    proc.wait()
    assert killed_at is not None, "the run finished before it could be killed"
    assert rd.status()["state"] == "running" and not rd.results.exists()
    time.sleep(0.2)
    assert _engines_in(rd.path) == []                  # no orphaned engine
    st = run_spec(KILL_SPEC, kdir, name="k", renderer=rdr, progress=False)
    assert st["state"] == "done", st.get("error")
    assert len(st["segments"]) == 2
    resumed_from = st["segments"][1]["start_step"]
    # the last checkpoint, or the one before if the killed screen had not reached it
    assert killed_at - KILL_SPEC["restart_every"] <= resumed_from <= killed_at
    assert resumed_from >= 4000
    assert st["segments"][1]["restart_file"].startswith("restart/")
    a, b = load_results(tmp_path / "ref" / "k"), load_results(rd.path)
    np.testing.assert_array_equal(a.step, b.step)
    np.testing.assert_array_equal(a.offsets, b.offsets)
    for k in range(len(a)):                               # bitwise: LIGGGHTS restarts are
        da, db = a.dump(k), b.dump(k)                     # exact with the same fix IDs
        for key in ("id", "type", "radius", "pos", "vel"):
            np.testing.assert_array_equal(da[key], db[key], err_msg=f"dump {k} {key}")
    # the drum law continues through the restart: the engine's mesh is the same as in
    # the uninterrupted run, and on the model, after the resume too
    np.testing.assert_array_equal(a.drum_measured, b.drum_measured)
    np.testing.assert_array_equal(a.drum_displacement, b.drum_displacement)
    after = b.step > resumed_from
    assert after.sum() >= 3
    model = _engine_model(b.step, {**DEFAULT, **KILL_SPEC})
    assert np.all(np.abs(b.drum_measured - model)[after] <= b.drum_measured_bound[after]
                  + 1e-12)
    # thermo of the overlap is identical too (the killed segment's rows were replaced)
    for key in ("kineng", "rke"):
        np.testing.assert_array_equal(a.thermo[key], b.thermo[key])
