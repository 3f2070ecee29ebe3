"""``drumrheo bench coarse`` writes its report: both implementations timed on one synthetic
dump, their fields equal to round-off (the report's accuracy column is itself checked)."""
from __future__ import annotations

import json

import numpy as np


def test_bench_coarse_report(tmp_path, capsys):
    from harness.bench.coarse import synthetic_dump
    from harness.cli import main
    rc = main(["bench", "coarse", "--grains", "300", "800", "--repeats", "1", "--out",
               str(tmp_path), "--json"])
    assert rc == 0
    rep = json.loads((tmp_path / "bench_coarse.json").read_text())
    assert [c["grains"] for c in rep["cases"]] == [300, 800]
    for c in rep["cases"]:
        assert c["max_rel_difference"] < 1e-12
        assert c["banded_ms"] > 0 and c["dense_ms"] > 0
    assert (tmp_path / "BENCH_COARSE.md").read_text().count("\n|") == 4
    d = synthetic_dump(500)
    r = np.hypot(d["pos"][:, 1], d["pos"][:, 2])
    assert d["pos"].shape == (500, 3) and r.max() < 0.05 and d["pos"][:, 2].max() <= 0
