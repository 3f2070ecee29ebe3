"""The soak (harness.dem.soak, ``drumrheo soak``): a sweep held under random kills of engines,
workers and the driver, let finish, checked against an undisturbed sweep of the same file.

The short versions (here, in the default suite): 6 tiny points (2 s records) on 2 workers, 3 kills (one of
each kind: the kinds take turns), on the local pool and on a real single-node Slurm. The full
soak (>= 30 points, >= 10 minutes, kills every 10-30 s) is ``pytest -m soak`` and the committed
campaign ``dem_inputs/campaigns/soak/``."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from executor_cases import REPO, short_sweep
from harness.dem.soak import SoakConfig, soak
from harness.dem.store import results_difference

pytestmark = pytest.mark.engine


def _short(tmp_path: Path, executor: str, **kw) -> dict:
    # 2 s records (~5 s a point on a quiet core, 6 points on 2 workers ~15 s): on a quiet
    # machine 0.2 s records finished before the third kill
    sw = short_sweep(tmp_path, values=(2.5, 2.75, 3.0, 3.25, 3.5, 3.75), name=f"soak-{executor}",
                     record=2.0)
    cfg = SoakConfig(sweep=sw, runs_dir=tmp_path / "runs", executor=executor, jobs=2,
                     minutes=5.0, every=(1.5, 3.0), max_kills=3, seed=3, requeue=2, **kw)
    return soak(cfg, progress=False)


def _assert_survived(rep: dict) -> None:
    assert rep["ok"], rep["failures"]
    assert rep["kills"] == 3 and rep["points"] == 6
    assert rep["kills_by_kind"] == {"engine": 1, "worker": 1, "driver": 1}, rep["kill_log"]
    assert all(rep["checks"].values()), rep["checks"]
    assert rep["driver_starts"] >= 2                  # the killed driver was started again
    # (whether a kill lands mid-run or on a point just finishing, or on an adopted task, depends
    # on the machine's load: the full soak counts the resumed points; here every point ran)
    assert rep["segments"] >= rep["points"]


@pytest.mark.timeout(900)
def test_short_soak_on_the_local_pool(tmp_path):
    rep = _short(tmp_path, "local")
    _assert_survived(rep)
    # the bitwise check can fail: two different points of the same sweep differ
    root = tmp_path / "runs" / "soak-local"
    a, b = sorted(p for p in root.iterdir() if (p / "results.h5").exists())[:2]
    assert results_difference(a, b) is not None
    assert results_difference(a, tmp_path / "runs-ref" / "soak-local" / a.name) is None


@pytest.mark.slurm
@pytest.mark.timeout(900)
def test_short_soak_on_slurm(tmp_path, slurm):
    rep = _short(tmp_path, "slurm")
    _assert_survived(rep)
    scancel = [k for k in rep["kill_log"] if k["kind"] == "worker"]
    assert scancel and scancel[0]["how"] == "scancel"


def test_bad_soak_options_one_line_before_anything(tmp_path, capsys):
    from harness.cli import main
    sw = short_sweep(tmp_path, values=(2.5,))
    runs = tmp_path / "runs"
    for argv, needle in ((["--every", "30", "10"], "--every"), (["--minutes", "0"], "--minutes"),
                         (["--kinds", "engine,disk"], "--kinds"),
                         (["--max-kills", "0"], "--max-kills")):
        assert main(["soak", str(sw), "--runs-dir", str(runs), *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and needle in err, err
    assert not runs.exists()


@pytest.mark.soak
@pytest.mark.slurm
@pytest.mark.timeout(4 * 3600)
@pytest.mark.parametrize("executor", ["local", "slurm"])
def test_full_soak_of_the_committed_campaign(tmp_path, executor, request):
    """The campaign's soak: 32 points, 10 minutes of kills every 10-30 s (``pytest -m soak``)."""
    if executor == "slurm":
        request.getfixturevalue("slurm")
    camp = REPO / "dem_inputs" / "campaigns" / "soak"
    cfg = SoakConfig(sweep=camp / "soak.sweep.toml", runs_dir=tmp_path / "runs",
                     executor=executor, jobs=2, minutes=10.0, every=(10.0, 30.0), seed=1)
    rep = soak(cfg, progress=False)
    assert rep["ok"], rep["failures"]
    assert rep["points"] >= 30 and rep["minutes_under_faults"] >= 10 and rep["kills"] >= 20
    print(json.dumps({k: v for k, v in rep.items() if k != "kill_log"}))
