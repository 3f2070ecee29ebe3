"""`drumrheo phase TRACKS.h5 --json` (the key contract) and `drumrheo tracks RUN_DIR --out`.

The run folder for `drumrheo tracks` is written with the run store's own ResultsWriter from
the hand-built tilted packing of test_camera_visibility (not a simulation: the engine path is
tests/test_tracks_engine.py); the reference values are that packing's known law.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from harness import cli
from harness.tracks import format as T

from test_phase import synthetic

KEYS = ["f", "phi_drum", "phi_grains", "phase_lag_rad", "ci_low", "ci_high", "u_top",
        "n_tracks"]


def _run(argv, capsys):
    rc = cli.main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_phase_json_contract(tmp_path, capsys):
    comps = ((1.5, 3.0, 0.4, 2.0, 0.1), (3.5, 1.5, -2.0, 0.8, 2.9))
    p = T.write_tracks(tmp_path / "t.h5", synthetic(comps=comps, sigma_u=20.0, seed=2))
    rc, out, _ = _run(["phase", str(p), "--json", "--n-boot", "100", "--theta", "23"], capsys)
    assert rc == 0
    rows = [json.loads(ln) for ln in out.strip().splitlines()]
    assert len(rows) == 2
    for row, (f, _, pd_, _, pp) in zip(rows, comps):
        assert list(row)[:8] == KEYS
        assert row["f"] == pytest.approx(f, abs=1e-3)
        lag = (pd_ - pp + math.pi / 2) % (2 * math.pi) - math.pi / 2
        assert row["ci_low"] < lag < row["ci_high"]
        assert row["u_top"] == pytest.approx(0.08, rel=1e-6)     # 800 px/s * 0.1 mm/px
        assert row["n_tracks"] == 150
        # tau with mu = tan(theta): 3 u_top f / (2 tan(th) g cos(th))
        th = math.radians(23)
        assert row["tau"] == pytest.approx(
            3 * row["u_top"] * row["f"] / (2 * math.tan(th) * 9.81 * math.cos(th)), rel=1e-12)
    rc, out, _ = _run(["phase", str(p), "--n-boot", "50", "--plot", str(tmp_path / "p.png")],
                      capsys)
    assert rc == 0 and "dphi" in out and (tmp_path / "p.png").stat().st_size > 10_000


def test_phase_bad_input_exits_2(tmp_path, capsys):
    rc, _, err = _run(["phase", str(tmp_path / "missing.h5"), "--json"], capsys)
    assert rc == 2 and "tracks file" in err
    tr = synthetic()
    tr.features["particle"] = -1                                   # unlinked video features
    p = T.write_tracks(tmp_path / "u.h5", tr)
    rc, _, err = _run(["phase", str(p)], capsys)
    assert rc == 2 and "particle" in err and "link" in err


def test_tracks_command_on_a_run_folder(tmp_path, capsys):
    from harness.dem.store import RunDir, ResultsWriter
    from test_camera import _Packing
    pk = _Packing()
    rd = RunDir(tmp_path / "run").create()
    w = ResultsWriter(rd)
    for k in range(len(pk.time)):
        d = pk.dump(k)
        w.append(k * 400, float(pk.time[k]), d, float(pk.drum_displacement[k]), 0.0)
    w.finalize({"scene": "drum", "spec_digest": "hand-built", "dt": 1e-5,
                "phase_reference": json.dumps({"t_ref": pk.t_ref})}, pk.scene, {"step": [0]})
    out = tmp_path / "tr.h5"
    rc, so, _ = _run(["tracks", str(rd.path), "--out", str(out), "--view", "normal",
                      "--fps", "250", "--duration", "0.5", "--mm-per-px", "0.05",
                      "--height", "300", "--json"], capsys)
    assert rc == 0
    s = json.loads(so)
    assert s["n_frames"] == 125 and s["image_width"] == int(0.9 * pk.L / 0.05e-3)
    assert s["theta_deg"] == pytest.approx(25.0, abs=0.5)
    rc, so, _ = _run(["phase", str(out), "--json", "--n-boot", "50"], capsys)
    row = json.loads(so)
    assert row["phase_lag_rad"] == pytest.approx(0.5, abs=1e-3)
    assert row["theta_deg"] == pytest.approx(25.0, abs=0.5)
    rc, _, err = _run(["tracks", str(tmp_path / "nothing"), "--out", str(out)], capsys)
    assert rc == 2 and "RUN_DIR" in err
