"""The demo's points beside the committed campaign (harness.report.demo.beside_campaign): the
campaign's delta_phi interpolated at the demo's tau (linear, hand numbers), a point outside
the campaign's tau range said so, the figure and the report section written; and the committed
campaign the demo uses exists with camera rows (a user's clone has it)."""
import json

import pytest

from harness.report.demo import CAMPAIGN, CAMPAIGN_RUN, beside_campaign


def test_interpolation_range_and_outputs(tmp_path):
    camp = tmp_path / "summary.json"
    camp.write_text(json.dumps({"rows": [
        {"run": "r", "source": "camera", "tau": t, "phase_lag_rad": y, "ci_low": y - 0.05,
         "ci_high": y + 0.05} for t, y in ((0.1, 0.4), (0.2, 0.8), (0.3, 1.1))]
        + [{"run": "r", "source": "top_layer", "tau": 0.15, "phase_lag_rad": 9.0,
            "ci_low": 8.9, "ci_high": 9.1}]}))
    (tmp_path / "summary.md").write_text("# report\n")
    js = {"phase_lags": [{"f": 1.4, "tau_tan": 0.15, "phase_lag_rad": 0.5, "ci_noise_low": 0.1,
                          "ci_noise_high": 0.9},
                         {"f": 5.0, "tau_tan": 0.5, "phase_lag_rad": 1.3, "ci_noise_low": None,
                          "ci_noise_high": None}]}
    b = beside_campaign(js, tmp_path, camp, "r")
    assert b["points"][0]["campaign_phase_lag_rad"] == pytest.approx(0.6)   # halfway 0.4 -> 0.8
    assert b["points"][1]["campaign_phase_lag_rad"] is None
    assert (tmp_path / "beside_campaign.png").stat().st_size > 10_000
    md = (tmp_path / "summary.md").read_text()
    assert "## Beside the committed campaign" in md and "outside its τ range" in md
    assert "| 1.400 | 0.150 | 0.500 [0.100, 0.900] | 0.600 |" in md


def test_the_committed_campaign_has_the_demo_drum_rows():
    rows = [r for r in json.loads(CAMPAIGN.read_text())["rows"]
            if r["run"] == CAMPAIGN_RUN and r["source"] == "camera"]
    assert len(rows) == 6 and all(0 < r["tau"] < 1 for r in rows)
