"""results.h5 writer/reader and status.json, without the engine.

The particle data come from the canned real dump (tests/data/dem/README.md).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from harness.dem import dump
from continuum.tools.errors import InputError
from harness.dem.store import (ResultsWriter, RunDir, RunLocked, check_name, is_run_folder,
                               load_results)

DATA = Path(__file__).resolve().parents[1] / "data" / "dem"


def _parts():
    return dump.particles(dump.read_dump(DATA / "dump.1500.txt")[0])


def _fill(rd: RunDir, steps):
    w = ResultsWriter(rd)
    p = _parts()
    for s in steps:
        q = dict(p)
        q["pos"] = p["pos"] + s          # distinguishable per dump
        w.append(s, s * 1e-5, q, 1e-6 * s, 2e-6 * s, 1e-6 * s, 1e-10)
    return w


def test_round_trip_contract_a(tmp_path):
    rd = RunDir(tmp_path / "r").create()
    w = _fill(rd, [1000, 1250, 1500])
    assert not rd.results.exists() and rd.partial.exists()    # not complete yet
    w.finalize({"spec_digest": "abc", "scene": "drum", "engine_version": "3.8.0",
                "dt": 1e-5, "phase_reference": {"step": 1000, "time": 0.01},
                "drumrheo_commit": "x", "spec_toml": "a = 1\n"},
               {"radius": 0.02, "slab_length": 0.004, "axis": "x", "omega": 3.14,
                "forcing": [[1e-4, 20.0, -1.57]]},
               {"step": np.array([0, 1500]), "kineng": np.array([0.0, 1.0])})
    assert rd.results.exists() and not rd.partial.exists()
    r = load_results(rd.path)
    assert len(r) == 3
    np.testing.assert_array_equal(r.step, [1000, 1250, 1500])
    np.testing.assert_allclose(r.time, [0.01, 0.0125, 0.015])
    np.testing.assert_array_equal(r.offsets, [0, 40, 80, 120])
    d = r.dump(1)
    p = _parts()
    np.testing.assert_array_equal(d["pos"], p["pos"] + 1250)
    np.testing.assert_array_equal(d["vel"], p["vel"])
    np.testing.assert_array_equal(d["id"], p["id"])
    assert d["step"] == 1250 and len(list(r.frames())) == 3
    # the one-open reader gives the same dumps, only the sets asked for
    for k, e in zip([2, 0, -2], r.dumps([2, 0, -2], ("pos", "radius"))):
        ref = r.dump(k)
        assert set(e) == {"pos", "radius", "time", "step"}
        np.testing.assert_array_equal(e["pos"], ref["pos"])
        np.testing.assert_array_equal(e["radius"], ref["radius"])
        assert (e["time"], e["step"]) == (ref["time"], ref["step"])
    assert [set(e) for e in r.dumps([1])] == [set(d)]
    with pytest.raises(IndexError):
        list(r.dumps([3]))
    assert r.attrs["phase_reference"] == {"step": 1000, "time": 0.01}
    assert r.scene["forcing"] == [[1e-4, 20.0, -1.57]] and r.scene["axis"] == "x"
    np.testing.assert_allclose(r.drum_displacement, [1e-3, 1.25e-3, 1.5e-3])
    np.testing.assert_array_equal(r.thermo["step"], [0, 1500])
    with h5py.File(rd.results) as f:        # the raw layout named in harness/dem/RUNS.md
        for name in ("dumps/time", "dumps/step", "particles/offsets", "particles/id",
                     "particles/type", "particles/radius", "particles/pos", "particles/vel",
                     "drum/displacement", "drum/velocity", "thermo/step"):
            assert name in f, name
        assert f["particles/id"].dtype == np.int64 and f["particles/type"].dtype == np.int32
        assert f["particles/pos"].shape == (120, 3)
        for a in ("spec_digest", "scene", "engine_version", "dt", "phase_reference",
                  "drumrheo_commit", "spec_toml"):
            assert a in f.attrs, a
        assert json.loads(f.attrs["phase_reference"])["step"] == 1000


def test_truncate_after_for_resume(tmp_path):
    rd = RunDir(tmp_path / "r").create()
    w = _fill(rd, [1000, 1250, 1500, 1750])
    w.truncate_after(1250)
    np.testing.assert_array_equal(w.steps, [1000, 1250])
    assert w.f["particles/pos"].shape[0] == 80
    with pytest.raises(ValueError):
        w.append(1250, 0.0, _parts(), 0, 0)              # steps must increase
    w.close()
    w2 = ResultsWriter(rd)                               # reopened: state persisted
    np.testing.assert_array_equal(w2.steps, [1000, 1250])
    w2.close()


def test_corrupt_partial_is_rebuilt(tmp_path):
    rd = RunDir(tmp_path / "r").create()
    rd.partial.write_bytes(b"\x89HDF\r\n garbage from a killed writer")
    w = ResultsWriter(rd)
    assert len(w.steps) == 0
    w.close()


def test_unfinished_run_has_no_results(tmp_path):
    rd = RunDir(tmp_path / "r").create()
    _fill(rd, [1000]).close()
    with pytest.raises(InputError, match="results.h5"):
        load_results(rd.path)


def test_status_is_atomic_and_validated(tmp_path):
    rd = RunDir(tmp_path / "r").create()
    rd.write_status(state="pending", spec_digest="d1")
    rd.write_status(state="running")
    st = rd.status()
    assert st["state"] == "running" and st["spec_digest"] == "d1"
    assert not list(rd.path.glob(".status.json.tmp*"))
    with pytest.raises(ValueError):
        rd.write_status(state="finished")                 # not one of the four states
    assert rd.status()["state"] == "running"
    assert not rd.is_done()
    rd.write_status(state="done")
    assert not rd.is_done()                                # no results.h5: not done


def test_lock_is_exclusive(tmp_path):
    import os
    rd = RunDir(tmp_path / "r").create()
    fd = rd.lock()
    with pytest.raises(RunLocked, match="no other drumrheo process"):
        rd.lock()
    os.close(fd)
    os.close(rd.lock())


# ---- names, foreign folders, refusal of unusable runs -----------------------------------
@pytest.mark.parametrize("name", ["../x", "..", "/abs", "a/b", "a\\b", "a\x00b", "tab\there",
                                  "new\nline", "", " lead", "-opt", "x" * 201, ".", "a..b",
                                  "\x7f", "bell\x07", None, 3])
def test_bad_run_names_are_refused(name):
    with pytest.raises(InputError, match="valid"):
        check_name("--name", name)


@pytest.mark.parametrize("name", ["tiny-drum-6f108c8c", "001-omega1.5-frequency4", "a.b",
                                  "Ω-scan", "x" * 200])
def test_good_run_names_pass(name):
    assert check_name("--name", name) == name


def test_foreign_folder_is_not_a_run(tmp_path):
    assert is_run_folder(tmp_path / "absent")
    (tmp_path / "empty").mkdir()
    assert is_run_folder(tmp_path / "empty")
    killed_early = RunDir(tmp_path / "k").create()          # deck/, restart/, segments/
    (killed_early.path / ".lock").write_text("")
    (killed_early.path / ".spec.toml.tmp4242").write_text("killed inside an atomic write")
    assert is_run_folder(killed_early.path)
    mine = tmp_path / "mine"
    (mine / "restart").mkdir(parents=True)
    (mine / "thesis.tex").write_text("do not delete")
    assert not is_run_folder(mine)
    rd = RunDir(tmp_path / "run").create()
    rd.write_status(state="failed", spec_digest="d")
    (rd.path / "notes.txt").write_text("a run folder with a user's note stays a run")
    assert is_run_folder(rd.path)
    (tmp_path / "file").write_text("x")
    assert not is_run_folder(tmp_path / "file")


def test_failed_run_is_refused_by_name(tmp_path):
    rd = RunDir(tmp_path / "bad").create()
    w = _fill(rd, [1000, 1010])
    w.finalize({"spec_digest": "d"}, {}, {})
    rd.write_status(state="failed", spec_digest="d", error="fill: 14 of 385 grains inserted")
    with pytest.raises(InputError) as e:
        load_results(rd.path)
    msg = str(e.value)
    assert "bad" in msg and "failed" in msg and "14 of 385" in msg
    rd.write_status(state="done")
    assert len(load_results(rd.path)) == 2


@pytest.mark.parametrize("content", [b"", b"\x89HDF\r\n\x1a\n" + b"\0" * 40,
                                     bytes(range(256)) * 8])
def test_corrupt_results_h5_is_one_clear_error(tmp_path, content):
    p = tmp_path / "results.h5"
    p.write_bytes(content)
    with pytest.raises(InputError, match="results.h5"):
        load_results(p)


def test_live_conversion_never_steps_over_a_dump_not_listed_yet(tmp_path):
    """The converter polls the dump folder while the engine writes. A listing taken during a
    write can hold a newer file but miss an older one (readdir order is not creation order;
    seen once in a 12,000-dump run). The live poll must stop at the hole and take the file at
    the next poll, so results.partial.h5 has every dump in order and no gap."""
    from harness.dem.runner import Plan, _Converter
    rd = RunDir(tmp_path / "r").create()
    (rd.path / "dump").mkdir()
    src = (DATA / "dump.1500.txt").read_text()
    de = 100

    def put(step):
        (rd.path / "dump" / f"dump.{step}.txt").write_text(src)
    plan = Plan(input_file=tmp_path / "in", dt=1e-4, forcing=[], phase_reference={},
                scene="layer", dump_pattern="dump/dump.*.txt", mesh_pattern=None,
                dump_every=de)
    w = ResultsWriter(rd)
    conv = _Converter(rd, plan, w)
    for s in (0, 100, 300, 400):          # 200 not listed yet; 400 is the newest (skipped)
        put(s)
    assert conv.poll() == 2 and list(w.steps) == [0, 100]
    put(200)
    put(500)
    assert conv.poll() == 3 and list(w.steps) == [0, 100, 200, 300, 400]
    assert conv.poll(final=True) == 1
    assert list(w.steps) == [0, 100, 200, 300, 400, 500]


def test_run_cpu_estimates_a_killed_segment_at_the_others_rate():
    from harness.dem.store import run_cpu
    # three segments: 0-1000 (10 s), 1000-3000 killed (no CPU reaped), 3000-4000 (12 s);
    # the record is steps 2000-4000
    st = {"markers": {"record_start.step": 2000, "record_start.end_step": 4000},
          "wall_time_s": 30.0,
          "segments": [{"start_step": 0, "cpu_time_s": 10.0},
                       {"start_step": 1000},
                       {"start_step": 3000, "cpu_time_s": 12.0}]}
    c = run_cpu(st)
    per = 22.0 / 2000                               # the reaped segments' CPU per step
    assert c["cpu_s_per_step"] == pytest.approx(per)
    assert c["steps_estimated"] == 2000
    assert c["cpu_s_measured"] == pytest.approx(22.0)
    assert c["cpu_s"] == pytest.approx(22.0 + 2000 * per)
    assert c["record_cpu_s"] == pytest.approx(2000 * per)
    assert c["prep_cpu_s"] + c["record_cpu_s"] == pytest.approx(c["cpu_s"])
    # no segment reaped: the cost is unknown (NaN), not zero
    assert math.isnan(run_cpu({"segments": [{"start_step": 0}],
                               "markers": {"end_step": 10}})["cpu_s"])
