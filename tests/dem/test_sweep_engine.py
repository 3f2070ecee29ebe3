"""``drumrheo sweep``: grids over spec fields, stable names, and kill -9 of the whole sweep
(driver, workers and engines) then the same sweep again: no finished run redone, none
lost. Real LIGGGHTS on the tiny drum with a shortened schedule (~4 s per run)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from continuum.tools.errors import InputError
from harness.dem.soak import engines_under
from harness.dem.store import RunDir, load_results
from harness.dem.sweep import load_sweep, run_name, set_dotted

REPO = Path(__file__).resolve().parents[2]
DRUMRHEO = [sys.executable, "-m", "harness.cli"]


def _short_base(d: Path) -> Path:
    from harness.dem.spec import load_spec
    s = load_spec(REPO / "dem_inputs" / "examples" / "tiny-drum.toml").replace(**{
        "schedule.settle": 0.02, "schedule.spinup_chunk": 0.02,
        "schedule.spinup_min_chunks": 1, "schedule.spinup_max_chunks": 1,
        "schedule.record": 0.06, "output.checkpoint_interval": 0.02})
    p = d / "base.toml"
    p.write_text(s.to_toml())
    return p


def _sweep_file(d: Path, grid: str) -> Path:
    _short_base(d)
    p = d / "SWEEP.toml"
    p.write_text(f'name = "omega-scan"\nbase = "base.toml"\n[grid]\n{grid}\n')
    return p


def test_grid_names_and_overrides(tmp_path):
    sw = load_sweep(_sweep_file(tmp_path, '"scene.omega" = [2.5, 3.0]\n'
                                          '"forcing.components[0].frequency" = [4.0, 5.0]'))
    assert [r.name for r in sw.runs] == ["000-omega2.5-frequency4", "001-omega2.5-frequency5",
                                         "002-omega3-frequency4", "003-omega3-frequency5"]
    assert sw.runs[1].spec.scene.omega == 2.5
    assert sw.runs[1].spec.forcing.components[0].frequency == 5.0
    assert sw.runs[1].spec.name == "omega-scan-001-omega2.5-frequency5"
    assert len({r.spec.digest() for r in sw.runs}) == 4
    again = load_sweep(tmp_path / "SWEEP.toml")                 # stable
    assert [r.spec.digest() for r in again.runs] == [r.spec.digest() for r in sw.runs]
    assert run_name(7, {}) == "007"


def test_bad_sweeps_are_refused_naming_the_field(tmp_path):
    with pytest.raises(InputError, match="scene.fill"):
        load_sweep(_sweep_file(tmp_path, '"scene.fill" = [0.5, 1.2]'))
    with pytest.raises(InputError, match="scene.nonsense"):
        load_sweep(_sweep_file(tmp_path, '"scene.nonsense" = [1]'))
    with pytest.raises(InputError, match="grid.scene.omega"):
        load_sweep(_sweep_file(tmp_path, '"scene.omega" = []'))
    with pytest.raises(InputError, match=r"components\[3\]"):
        load_sweep(_sweep_file(tmp_path, '"forcing.components[3].frequency" = [1.0]'))
    d = {"a": [{"b": 1}]}
    set_dotted(d, "a[0].b", 2)
    set_dotted(d, "c.d", 3)
    assert d == {"a": [{"b": 2}], "c": {"d": 3}}


def test_sweep_cli_bad_jobs_exit_2(tmp_path, capsys):
    from harness.cli import main
    sw = _sweep_file(tmp_path, '"scene.omega" = [2.5]')
    assert main(["sweep", str(sw), "--jobs", "0", "--runs-dir", str(tmp_path / "r")]) == 2
    assert "--jobs" in capsys.readouterr().err


@pytest.mark.engine
def test_kill9_sweep_then_again_nothing_redone_nothing_lost(tmp_path):
    sw = _sweep_file(tmp_path, '"scene.omega" = [2.5, 3.0, 3.5]')
    runs = tmp_path / "runs"
    root = runs / "omega-scan"
    names = [r.name for r in load_sweep(sw).runs]
    p = subprocess.Popen(DRUMRHEO + ["sweep", str(sw), "--jobs", "2", "--runs-dir", str(runs)],
                         cwd=REPO, start_new_session=True, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    killed = None
    t_end = time.monotonic() + 90
    while time.monotonic() < t_end and p.poll() is None:
        states = {n: RunDir(root / n).status().get("state") for n in names}
        if "done" in states.values() and "running" in states.values():
            os.killpg(p.pid, signal.SIGKILL)                 # the whole sweep, kill -9
            killed = states
            break
        time.sleep(0.05)
    p.wait()
    assert killed is not None, "the sweep finished before it could be killed"
    time.sleep(0.3)
    assert engines_under(runs) == []                        # no orphaned engine
    done_before = [n for n, s in killed.items() if s == "done"]
    stamp = {n: ((root / n / "results.h5").stat().st_mtime_ns,
                 RunDir(root / n).status()["finished_at"]) for n in done_before}
    out = subprocess.run(DRUMRHEO + ["sweep", str(sw), "--jobs", "2", "--runs-dir", str(runs),
                                     "--json"], cwd=REPO, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = [json.loads(ln) for ln in out.stdout.strip().splitlines()]
    rows, summary = {r["name"]: r for r in lines[:-1]}, lines[-1]
    assert summary["n_runs"] == 3 and summary["n_done"] == 3
    assert summary["n_skipped"] == len(done_before)
    for n in done_before:                                    # not redone
        assert rows[n]["action"].startswith("skipped")
        assert ((root / n / "results.h5").stat().st_mtime_ns,
                RunDir(root / n).status()["finished_at"]) == stamp[n]
    for n in names:                                          # none lost
        st = RunDir(root / n).status()
        assert st["state"] == "done"
        assert len(load_results(root / n)) >= 10
    manifest = json.loads((root / "sweep.json").read_text())
    assert [r["state"] for r in manifest["runs"]] == ["done"] * 3
