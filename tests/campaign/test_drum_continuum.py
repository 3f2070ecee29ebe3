"""drumrheo drum-continuum on a hand-built drum run (test_drum_campaign.write_run): the base
state file the harness writes has what the continuum reads, and the command's rows carry the
DEM's and the layer's numbers it was given; the committed campaign README block is its JSON."""
import json
from pathlib import Path

import numpy as np
import pytest

from continuum.drum_axial import BASE_FILE_KEYS, BaseState

CAMPAIGNS = Path(__file__).resolve().parents[2] / "dem_inputs" / "campaigns"


def _solid_body_run(path):
    """A finished drum run of grains in solid-body rotation below a tilted line (the drum-flow
    tests' field, test_drum_flow._Drum), written through the store as a run is."""
    from harness.dem.store import ResultsWriter, RunDir
    from test_drum_flow import _Drum, _lattice, _sbr
    forcing = [[0.002, 1.0, 0.0], [0.001, 3.0, 1.0]]
    dr = _Drum(_lattice(), _sbr, 20, 50.0, forcing)
    rd = RunDir(path).create()
    w = ResultsWriter(rd)
    for k in range(len(dr.time)):
        w.append(k * 100, float(dr.time[k]), dr.dump(k), 0.0, 0.0)
    w.finalize(dr.attrs, dr.scene, {"step": [0]})
    (rd.path / "spec.toml").write_text('name = "sbr"\n[scene]\nkind = "drum"\n')
    rd.write_status(state="done", segments=[{"index": 0, "start_step": 0, "cpu_time_s": 60.0}])
    return rd.path, dr, forcing


def test_a_rigidly_rotating_drum_follows_its_wall(tmp_path):
    """Solid-body rotation: |gamma_dot| = 0, the local closure's viscosity is the bed's cap
    everywhere there is material, and the top layer follows the drum (lag ~ 0, ratio ~ 1);
    the base-state file holds what the continuum reads; the rows carry the DEM's numbers."""
    from harness.cli import main
    from harness.report.drum_base import write_base_state
    run, dr, forcing = _solid_body_run(tmp_path / "sbr")
    p = write_base_state(run, tmp_path / "b.npz", skip=0.0, stride=2)
    assert set(BASE_FILE_KEYS) <= set(np.load(p).files)
    base = BaseState.load(p)
    assert base.R == pytest.approx(dr.scene["radius"]) and base.rho_p == 2500.0
    assert abs(base.e_downhill @ base.e_normal) < 1e-12
    summ = tmp_path / "summary.json"
    summ.write_text(json.dumps({"rows": [
        {"run": "sbr", "source": "top_layer", "f": c[1], "tau": 0.1 * c[1],
         "phase_lag_rad": 0.5, "ci_low": 0.45, "ci_high": 0.55,
         "phase_lag_continuum_rad": 0.4, "phase_lag_linear_rad": 0.38} for c in forcing]}))
    mat = CAMPAIGNS.parent / "materials" / "glass-2mm-cal.toml"
    out = tmp_path / "out"
    assert main(["drum-continuum", str(run), "--material", str(mat), "--summary", str(summ),
                 "--out", str(out), "--stride", "2"]) == 0
    doc = json.loads((out / "drum_continuum_sbr.json").read_text())
    assert [r["f"] for r in doc["rows"]] == pytest.approx([1.0, 3.0])
    for r in doc["rows"]:
        assert abs(r["phase_lag_drum_local_rad"]) < 0.01
        assert r["amplitude_ratio_drum_local"] == pytest.approx(1.0, abs=0.01)
        assert r["phase_lag_dem_rad"] == 0.5 and r["phase_lag_layer_rad"] == 0.4
        assert r["excess_over_drum_rad"] == pytest.approx(0.5 - r["phase_lag_drum_local_rad"])
    assert "NaN" not in (out / "drum_continuum_sbr.json").read_text()


def test_the_committed_readme_block_is_its_json():
    from harness.campaign import drum_continuum as dc
    d = CAMPAIGNS / "drum-continuum"
    text = (d / "README.md").read_text(encoding="utf-8")
    a, b = text.index(dc.BLOCK_START), text.index(dc.BLOCK_END) + len(dc.BLOCK_END)
    assert text[a:b] == dc.readme_block(dc.collect(d))
