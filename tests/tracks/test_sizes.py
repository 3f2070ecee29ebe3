"""Size classes of a mixture's tracks (harness.tracks.sizes) and the phase per class."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from continuum.tools.errors import InputError
from harness.measure import phase as P
from harness.tracks import format as T
from harness.tracks.sizes import select_size_class, size_split
from test_phase import synthetic


def _mixture():
    """Small grains (size 4 px) lagging the drum by 0.5 rad and large (8 px) by 0.9 rad at 4 Hz,
    one drum: two synthetic sets merged, the large ones' ids shifted."""
    a = synthetic(comps=((4.0, 3.0, 0.7, 2.0, 0.2),), seed=1, n_part=150)
    b = synthetic(comps=((4.0, 3.0, 0.7, 2.0, -0.2),), seed=2, n_part=150)
    fa, fb = a.features.copy(), b.features.copy()
    fa["size"] = 4.0 * (1 + 0.02 * np.random.default_rng(3).standard_normal(len(fa)))
    fb["size"] = 8.0 * (1 + 0.02 * np.random.default_rng(4).standard_normal(len(fb)))
    fb["particle"] += int(fa["particle"].max()) + 1
    feats = pd.concat([fa, fb], ignore_index=True).sort_values(["frame", "particle"])
    return T.Tracks(feats.reset_index(drop=True), a.drum, a.meta).validate()


def test_the_split_sits_in_the_gap_and_needs_one():
    assert size_split([4.0, 4.1, 3.9, 8.0, 8.2]) == pytest.approx(math.sqrt(4.1 * 8.0))
    assert size_split([4.0, 4.1, 4.3, 4.6]) is None            # a spread, no classes
    assert size_split([5.0]) is None


def test_phase_per_size_class_recovers_each_class_lag():
    tr = _mixture()
    got = {}
    for cls in ("small", "large", "all"):
        sub = select_size_class(tr, cls)
        r = P.analyse(sub, n_boot=100, f_hint=[4.0])[0]
        got[cls] = r
    # phi_D = 0.7; the small grains' phase 0.2 -> lag 0.5, the large ones' -0.2 -> lag 0.9
    assert got["small"].ci_low <= 0.5 <= got["small"].ci_high
    assert got["large"].ci_low <= 0.9 <= got["large"].ci_high
    assert abs(got["small"].phase_lag_rad - 0.5) < 0.05 and abs(got["large"].phase_lag_rad - 0.9) < 0.05
    assert got["small"].phase_lag_rad < got["all"].phase_lag_rad < got["large"].phase_lag_rad
    assert select_size_class(tr, "small").meta["size_class"]["n_tracks"] == 150


def test_one_size_has_no_class():
    tr = synthetic()
    tr.features["size"] = 5.0
    with pytest.raises(InputError, match="one size class"):
        select_size_class(tr, "small")
    assert select_size_class(tr, "all") is tr


def test_phase_command_per_size_class(tmp_path, capsys):
    import json
    from harness.cli import main
    p = tmp_path / "mix.h5"
    T.write_tracks(p, _mixture())
    assert main(["phase", str(p), "--size-class", "large", "--freq", "4", "--n-boot", "50",
                 "--json"]) == 0
    row = json.loads(capsys.readouterr().out.strip().splitlines()[0])
    assert row["size_class"] == "large" and abs(row["phase_lag_rad"] - 0.9) < 0.05
