"""``drumrheo calibrate`` on the real engine (tiny drum, 202 grains): Brent's method on the
dynamic angle converges to the target within the tolerance, every evaluation is a run in the
run store whose angle is re-measured independently from its results.h5, and running the
calibration again re-uses the runs (same digests, no engine started)."""
from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import pytest

from harness.rheology.calibrate import calibrate, evaluate
from harness.dem.spec import Spec
from harness.dem.store import load_results
from harness.tracks.flowstate import dynamic_angle

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.engine


def test_calibrate_tiny_drum_friction(tmp_path):
    base = Spec.from_toml(REPO / "dem_inputs" / "examples" / "tiny-drum.toml")
    runs = tmp_path / "runs"
    lo, hi = 0.05, 0.8
    # the end points first (the calibration will find them in the run store)
    ends = [evaluate(base.replace(**{"grains.friction": x, "name": f"{base.name}-cal"}), runs)
            for x in (lo, hi)]
    assert ends[1].theta_deg > ends[0].theta_deg + 2.0        # friction raises the angle
    target = 0.5 * (ends[0].theta_deg + ends[1].theta_deg)
    tol = 0.3 * (ends[1].theta_deg - ends[0].theta_deg)
    out = tmp_path / "cal.toml"
    cal = calibrate(base, "grains.friction", target, bracket=(lo, hi), tol_deg=tol,
                    step=1e-3, runs_dir=runs, out=out, progress=False, max_evals=6)
    assert cal.converged and abs(cal.theta_deg - target) <= tol
    assert lo < cal.value < hi
    names = {e.name for e in cal.evaluations}
    assert len(names) == len(cal.evaluations) >= 3           # two ends + at least one step
    for e in cal.evaluations:                                 # independent re-measurement
        th, se, _ = dynamic_angle(load_results(runs / e.name))
        assert math.degrees(th) == pytest.approx(e.theta_deg, abs=1e-9)
        st = json.loads((runs / e.name / "status.json").read_text())
        assert st["state"] == "done" and st["spec_digest"] == e.digest
    doc = tomllib.loads(out.read_text())
    assert doc["calibration"]["converged"] is True
    assert [r["digest"] for r in doc["runs"]] == [e.digest for e in cal.evaluations]
    # again: the same sequence, every run read back from the store (no engine segment added)
    seg = {e.name: len(json.loads((runs / e.name / "status.json").read_text())["segments"])
           for e in cal.evaluations}
    again = calibrate(base, "grains.friction", target, bracket=(lo, hi), tol_deg=tol,
                      step=1e-3, runs_dir=runs, progress=False, max_evals=6)
    assert again.value == cal.value and len(again.evaluations) == len(cal.evaluations)
    for e in again.evaluations:
        assert len(json.loads((runs / e.name / "status.json").read_text())["segments"]) \
            == seg[e.name]


@pytest.mark.parametrize("spec_name, args, field", [
    ("tiny-drum.toml", ["--bracket", "0.5", "0.5"], "--bracket"),
    ("tiny-drum.toml", ["--param", "grains.nosuch"], "grains.nosuch"),
    ("tiny-drum.toml", ["--target-deg", "-3"], "--target-deg"),
    ("tiny-layer.toml", [], "scene.kind"),
])
def test_calibrate_cli_refuses_bad_input_before_any_run(spec_name, args, field, tmp_path,
                                                        capsys, monkeypatch):
    """In-process (``harness.cli.main``, as tests/cli/test_bad_inputs.py): one error line
    naming the field, exit 2, no run folder and no calibration file."""
    from harness.cli import main
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("DRUMRHEO_LIGGGHTS", "/bin/false")   # a case that got to the engine fails
    argv = ["calibrate", str(REPO / "dem_inputs" / "examples" / spec_name),
            "--out", str(tmp_path / "c.toml"), "--runs-dir", str(tmp_path / "r"), *args]
    try:
        rc = main(argv)
    except SystemExit as exc:              # argparse: usage error
        rc = exc.code
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if "error:" in ln]
    assert rc == 2, err
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in err, err
    assert not (tmp_path / "r").exists() and not (tmp_path / "c.toml").exists()
