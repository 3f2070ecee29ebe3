"""``drumrheo layer-campaign``: the layer campaigns' roll-ups as commands. On a copy of the
committed layer-dphi campaign the verdict and the matched-tau shifts regenerate the committed
files exactly, and merging a part again changes nothing but the order of the rows."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

from harness.cli import main

REPO = Path(__file__).resolve().parents[2]
CAMP = REPO / "dem_inputs" / "campaigns" / "layer-dphi"


def _copy(tmp_path: Path) -> Path:
    d = tmp_path / "layer-dphi"
    shutil.copytree(CAMP, d)
    return d


def test_verdict_and_matched_tau_regenerate_the_committed_files(tmp_path):
    d = _copy(tmp_path)
    out = tmp_path / "verdict"
    assert main(["layer-campaign", "verdict", str(d / "summary.json"), "--campaigns", "precise",
                 "deep", "long", "strong", "strong-46s", "low-tau", "--law", "glass-2mm.toml",
                 "--law-update", f"precise={d / 'precise' / 'law-update.json'}",
                 "--out", str(out), "--readme", str(d / "README.md")]) == 0
    assert (d / "README.md").read_text() == (CAMP / "README.md").read_text()
    assert json.loads((out / "verdict_all.json").read_text()) == \
        json.loads((CAMP / "verdict_all.json").read_text())
    assert (out / "verdict_all.md").read_text() == (CAMP / "verdict_all.md").read_text()
    assert main(["layer-campaign", "matched-tau", str(d / "precise" / "summary.json"),
                 "--baseline", "000-theta0.436332"]) == 0
    assert main(["layer-campaign", "matched-tau", str(d / "summary.json"),
                 "--baseline", "000-theta0.436332", "--campaign", "precise"]) == 0
    for f in ("summary.json", "precise/summary.json"):
        assert (d / f).read_text() == (CAMP / f).read_text(), f


def test_adding_a_part_again_keeps_its_rows_once(tmp_path):
    d = _copy(tmp_path)
    before = json.loads((d / "summary.json").read_text())
    assert main(["layer-campaign", "add", str(d / "summary.json"), "--part",
                 str(d / "low-tau" / "summary.json"), "--name", "low-tau"]) == 0
    after = json.loads((d / "summary.json").read_text())
    key = lambda r: (r.get("campaign"), r["run"], r["source"], r["f"])   # noqa: E731
    assert sorted(map(json.dumps, sorted(before["rows"], key=key))) == \
        sorted(map(json.dumps, sorted(after["rows"], key=key)))
    assert {k: v for k, v in after.items() if k != "rows"} == \
        {k: v for k, v in before.items() if k != "rows"}


def test_a_bad_law_update_is_one_line(tmp_path, capsys):
    d = _copy(tmp_path)
    assert main(["layer-campaign", "verdict", str(d / "summary.json"), "--campaigns", "deep",
                 "--law", "x", "--law-update", "precise", "--out", str(tmp_path / "v")]) == 2
    err = capsys.readouterr().err
    assert "--law-update" in err and err.count("\n") == 1
    assert not (tmp_path / "v").exists()
