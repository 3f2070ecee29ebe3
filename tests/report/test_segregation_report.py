"""``drumrheo segregation`` on real two-size drum runs (LIGGGHTS, ~360 grains, a few seconds
each): the layered start reads as segregated from its first dump and the mixed pour does not;
the surface composition against constructed beds with known answers; the JSON has no NaN."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "dem"))
from test_drum_start_engine import two_start_runs  # noqa: E402  (the two-size tiny drum)

from harness.report.segregation import SURFACE_D, surface_small_fraction  # noqa: E402


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return two_start_runs(tmp_path_factory.mktemp("segregation") / "runs", "seg",
                          **{"schedule.record": 0.3, "output.dump_rate": 50.0})


@pytest.mark.engine
def test_layered_reads_segregated_and_mixed_does_not(runs, tmp_path):
    from harness.cli import main
    rc = main(["segregation", str(runs["mixed"]), str(runs["layered"]), "--out", str(tmp_path)])
    assert rc == 0
    text = (tmp_path / "segregation.json").read_text()
    assert "NaN" not in text
    doc = json.loads(text)
    by = {r["start"]: r for r in doc["runs"]}
    assert set(by) == {"mixed", "layered"}
    m, l_ = by["mixed"], by["layered"]
    assert len(m["lacey"]) == len(m["time"]) == 16            # 0.3 s at 50 dumps/s, both ends
    # Lacey: 1 randomly mixed, 0 segregated; the layered bed is far from mixed at the start
    assert l_["lacey"][0] < 0.5 < m["lacey"][0], (l_["lacey"][0], m["lacey"][0])
    # small grains on top: at the surface they are nearly all there is (0.82 of the bed by
    # number); the mixed pour's surface has its share of large ones (measured 0.67: pouring
    # lifts the large grains a little, the mixed bed's small ones sit 0.19 of the largest
    # separation lower, test_drum_start_engine)
    assert l_["surface_small"][0] > 0.95
    assert m["surface_small"][0] < l_["surface_small"][0] - 0.15
    assert (tmp_path / "segregation.png").stat().st_size > 10_000


def test_surface_fraction_of_constructed_beds():
    rng = np.random.default_rng(1)
    d_large, R = 0.002, 0.05
    n = 4000
    y = rng.uniform(-R, R, n)
    z = rng.uniform(-0.03, 0.0, n)
    pos = np.column_stack([np.zeros(n), y, z])
    w = SURFACE_D * d_large
    small = rng.uniform(size=n) < 0.3
    # a flat bed: the top layer is the grains within w of the column's highest grain
    col_top = {}
    cols = np.floor(y / w).astype(int)
    for c in np.unique(cols):
        col_top[c] = z[cols == c].max()
    in_top = z > np.array([col_top[c] for c in cols]) - w
    win = in_top & (np.abs(y) < R / 2)
    assert surface_small_fraction(pos, small, d_large, R) == pytest.approx(small[win].mean(),
                                                                           abs=1e-12)
    # the top layer all small, the rest large: the surface is all small
    assert surface_small_fraction(pos, in_top, d_large, R) == 1.0
    assert surface_small_fraction(pos, ~in_top, d_large, R) == 0.0
    assert math.isnan(surface_small_fraction(pos[np.abs(y) > R / 2], small[np.abs(y) > R / 2],
                                             d_large, R))


@pytest.mark.engine
def test_readme_block_is_written_from_the_json(runs, tmp_path):
    from harness.report.segregation import BLOCK_END, BLOCK_START, readme_block, segregation
    (tmp_path / "README.md").write_text(f"# x\n\n{BLOCK_START}\n{BLOCK_END}\n")
    doc = segregation([runs["mixed"], runs["layered"]], tmp_path)
    text = (tmp_path / "README.md").read_text()
    blk = readme_block(json.loads((tmp_path / "segregation.json").read_text()))
    assert blk in text and blk == readme_block(doc)
    assert "| seg-mixed | mixed | 16 |" in blk and "| seg-layered | layered | 16 |" in blk


@pytest.mark.engine
def test_summary_keeps_rows_and_carries_the_contract_keys(runs, tmp_path):
    from harness.cli import main
    summ = tmp_path / "summary.json"
    summ.write_text(json.dumps({"rows": [{"mix": 0.5, "size_class": "all", "f": 1.0}],
                                "rows_status": "one row"}))
    assert main(["segregation", str(runs["layered"]), "--out", str(tmp_path / "s"),
                 "--summary", str(summ)]) == 0
    doc = json.loads(summ.read_text())
    assert doc["rows"] == [{"mix": 0.5, "size_class": "all", "f": 1.0}]
    (seg,) = doc["segregation"]
    assert {"turn", "index", "plateau"} <= set(seg) and seg["start"] == "layered"
    assert seg["mix"] == 0.5 and isinstance(seg["plateau"], bool)
