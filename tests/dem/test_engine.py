"""The engine profile (harness/dem/engine.py): command lines, environment, version, errors, and
a real 2-rank run (mpirun) of the tiny deck giving the same grains as 1 rank."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from continuum.tools.errors import InputError
from harness.dem.engine import Engine, engine_errors, parse_version, stale_engine_alive
from harness.dem.runner import run_spec
from harness.dem.store import load_results
from test_runner_tinydeck import TinyRenderer

DATA = Path(__file__).resolve().parents[1] / "data" / "dem"


def test_argv_and_environment():
    e = Engine(executable="/usr/bin/liggghts", mpirun="/usr/bin/mpirun")
    assert e.argv("in.x", "log.x", 1) == ["/usr/bin/liggghts", "-in", "in.x", "-log", "log.x"]
    assert e.argv("in.x", "log.x", 2)[:3] == ["/usr/bin/mpirun", "-np", "2"]
    assert "-screen" not in e.argv("in.x", "log.x", 2)      # -screen none segfaults on STL
    env = e.environment()
    assert env["OMPI_ALLOW_RUN_AS_ROOT"] == "1" and env["OMPI_ALLOW_RUN_AS_ROOT_CONFIRM"] == "1"
    with pytest.raises(InputError, match="np"):
        e.argv("in.x", "log.x", 0)
    with pytest.raises(InputError, match="np"):
        Engine(executable="/usr/bin/liggghts", mpirun=None).argv("in.x", "log.x", 2)


def test_find_and_version(monkeypatch):
    monkeypatch.setenv("DRUMRHEO_LIGGGHTS", "/nonexistent/liggghts")
    with pytest.raises(InputError, match="engine.executable"):
        Engine.find()
    monkeypatch.delenv("DRUMRHEO_LIGGGHTS")
    e = Engine.find()
    assert Path(e.executable).name == "liggghts"
    v = e.version()
    assert v.startswith("LIGGGHTS-PUBLIC 3.8.0")
    assert parse_version((DATA / "log.liggghts").read_text()) == v
    assert parse_version("no banner") is None


def test_engine_errors_and_stale_detection(tmp_path):
    text = "x\nERROR: Invalid fix style (./src/modify.cpp:123)\nERROR on proc 0: y\n"
    assert engine_errors(text) == ["ERROR: Invalid fix style (./src/modify.cpp:123)",
                                   "ERROR on proc 0: y"]
    assert not stale_engine_alive(None, tmp_path)
    assert not stale_engine_alive(os.getpid(), tmp_path)    # python, elsewhere: not stale


@pytest.mark.engine
def test_two_ranks_same_grains_as_one(tmp_path):
    rdr = TinyRenderer()
    spec = {"end_step": 1500, "length": 0.008}      # 2 mm sub-domains cannot take 2 mm grains
    a = run_spec(spec, tmp_path / "a", name="r", renderer=rdr, nprocs=1, progress=False)
    b = run_spec(spec, tmp_path / "b", name="r", renderer=rdr, nprocs=2, progress=False)
    assert a["state"] == b["state"] == "done", b.get("error")
    assert b["segments"][0]["argv"][:3][1:] == ["-np", "2"]
    assert "2 by 1 by 1 MPI processor grid" in (tmp_path / "b" / "r" / "log.liggghts").read_text()
    ra, rb = load_results(tmp_path / "a" / "r"), load_results(tmp_path / "b" / "r")
    np.testing.assert_array_equal(ra.step, rb.step)
    np.testing.assert_array_equal(ra.dump(0)["id"], rb.dump(0)["id"])
    assert len(ra.dump(-1)["id"]) == len(rb.dump(-1)["id"]) == 150     # no grain lost
    np.testing.assert_array_equal(ra.drum_displacement, rb.drum_displacement)
    np.testing.assert_allclose(ra.drum_measured, rb.drum_measured, atol=1e-8)
