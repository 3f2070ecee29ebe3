"""Linking on a rendered movie with known identities: grains hidden for longer than trackpy's
memory break into fragments, the diagnostic finds every break without the truth, stitching
restores one track per grain, and when the gap is longer than allowed it says so."""
from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from harness.video.artificial import render_tracks, synthetic_movie
from harness.video.detect import COLUMNS, Locator
from harness.video.link import diagnose, link, stitch
from harness.video.score import match_frame

warnings.filterwarnings("ignore", module="trackpy")
HIDE = (20, 27)                 # frames [20, 27): 7 frames, longer than memory = 3


@pytest.fixture(scope="module")
def occluded():
    truth, params = synthetic_movie(n_frames=60, seed=5, exposure=0.25)
    f = truth.features
    y0, y1 = params["y_range"]
    # grains visible from frame 10 to 50 in mid-field: hide six of them for HIDE
    span = f.groupby("particle")["frame"].agg(["min", "max"])
    mid = f[(f.frame == HIDE[0]) & (f.y > y0 + 60) & (f.y < y1 - 60) & (f.x > 40) & (f.x < 470)]
    ok = mid.particle[mid.particle.map(span["min"]).le(10) & mid.particle.map(span["max"]).ge(50)]
    hidden = ok.to_numpy()[::7][:6]
    assert len(hidden) == 6
    amps = f["signal"].to_numpy().copy()
    amps[f.particle.isin(hidden) & (f.frame >= HIDE[0]) & (f.frame < HIDE[1])] = 0.0
    movie = render_tracks(truth, seed=5, n_sub=3, amps=amps,
                          stripe_rows=tuple(params["stripe_rows"]))
    loc = Locator(11, minmass=500)
    parts = [np.column_stack([loc.locate(im), np.full(len(loc.locate(im)), k)])
             for k, im in enumerate(movie)]
    det = pd.DataFrame(np.concatenate(parts), columns=COLUMNS + ["frame"])
    det["frame"] = det["frame"].astype(np.int64)
    det = det[det.y >= params["stripe_rows"][1] + 5].reset_index(drop=True)
    # the true identity of each detection (mutual nearest within 2 px)
    det["true_id"] = -1
    for k in range(len(movie)):
        di = np.nonzero(det.frame.to_numpy() == k)[0]
        tk = f[f.frame == k]
        a, b = match_frame(det.loc[di, ["x", "y"]].to_numpy(), tk[["x", "y"]].to_numpy(), 2.0)
        det.loc[di[a], "true_id"] = tk.particle.to_numpy()[b]
    # grains wrap (leave, and re-enter at the top as new ones) after one lane period
    region = (0, 512, y0, y0 + int((y1 - y0) // 26.0) * 26.0)
    return det, hidden, region, len(movie)


def identity_scores(tr, min_obs=5):
    """Per true grain: the tracks covering it; per track: its purity."""
    t = tr[tr.true_id >= 0]
    per_grain = t.groupby("true_id")["particle"].nunique()
    n_obs = t.groupby("true_id").size()
    per_grain = per_grain[n_obs >= min_obs]
    purity = t.groupby("particle")["true_id"].agg(lambda s: s.value_counts().iloc[0] / len(s))
    return per_grain, purity


def test_occlusion_breaks_tracks_and_stitching_mends_them(occluded):
    det, hidden, region, n = occluded
    linked = link(det, 8.0, memory=3, drift=(0.0, 2.0))
    per_grain, purity = identity_scores(linked)
    assert (per_grain[per_grain.index.isin(hidden)] == 2).all()      # each hidden grain: 2
    assert (per_grain[~per_grain.index.isin(hidden)] == 1).all()     # the others: 1
    dg = diagnose(linked, region, edge=8.0, frames=(0, n - 1))
    assert not dg["one_track_per_grain"]
    assert dg["n_interior_starts"] == 6 and dg["n_interior_ends"] == 6
    assert {b["frame"] for b in dg["breaks"] if b["kind"] == "start"} <= set(range(HIDE[1], HIDE[1] + 2))
    assert "inside the field" in dg["message"]

    st, info = stitch(linked, max_gap=10, search_range=6.0)
    assert info["n_stitched"] == 6 and info["n_ambiguous"] == 0
    per_grain, purity = identity_scores(st)
    assert (per_grain == 1).all()                                      # one track per grain
    assert purity.min() == 1.0                                         # and nothing mixed
    dg = diagnose(st, region, edge=8.0, frames=(0, n - 1))
    assert dg["one_track_per_grain"] and dg["n_breaks"] == 0
    assert dg["max_gap"] == HIDE[1] - HIDE[0]


def test_gap_longer_than_allowed_is_reported(occluded):
    det, hidden, region, n = occluded
    linked = link(det, 8.0, memory=3, drift=(0.0, 2.0))
    st, info = stitch(linked, max_gap=4, search_range=6.0)   # the gap is 7 frames
    assert info["n_stitched"] == 0
    dg = diagnose(st, region, edge=8.0, frames=(0, n - 1))
    assert dg["n_breaks"] == 12 and not dg["one_track_per_grain"]
    assert dg["breaks"][0]["frame"] == HIDE[0] - 1                     # the first end


def test_stitch_bad_input():
    from continuum.tools.errors import InputError
    df = pd.DataFrame(dict(frame=[0, 1], x=[0.0, 1.0], y=[0.0, 0.0], particle=[0, 0]))
    with pytest.raises(InputError, match="max_gap"):
        stitch(df, 0, 5.0)
    with pytest.raises(InputError, match="search_range"):
        stitch(df, 3, -1.0)


def test_common_rms_over_grains_both_found():
    """common_rms: each detector's RMS over the true grains every detector matched, from the
    matches' true_index; a detector that also finds a far-off faint grain is not charged for
    it there (closed form: errors 0.1 and 0.2 px on the common grains)."""
    import pandas as pd
    from harness.video.score import common_rms, position_scores
    truth = pd.DataFrame({"frame": [0, 0, 0], "x": [20.0, 40.0, 60.0], "y": [30.0, 30.0, 30.0]})
    a = pd.DataFrame({"frame": [0, 0, 0], "x": [20.1, 40.1, 61.5], "y": [30.1, 30.1, 30.0]})
    b = pd.DataFrame({"frame": [0, 0], "x": [20.2, 40.2], "y": [30.2, 30.2]})
    s = {n: position_scores(d, truth, (64, 80), border=2) for n, d in (("a", a), ("b", b))}
    assert s["a"]["n_matched"] == 3 and s["b"]["n_matched"] == 2
    c = common_rms(s)
    assert c["n_common"] == 2
    assert c["a"] == pytest.approx(0.1) and c["b"] == pytest.approx(0.2)
    assert s["a"]["rms_px"] > 0.5                    # its own RMS is charged with the third
