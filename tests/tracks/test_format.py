"""The tracks format: the tracks file round-trips, is written atomically, and trackpy accepts it.

The trackpy checks use a synthetic movie whose truth is known: N grains on a lattice
(spacing 12 px), a uniform drift (0.4, 1.5) px/frame plus independent Gaussian steps of
sigma = 0.1 px per component. References: identities (link), the imposed drift
(compute_drift) and the diffusive MSD 2*sigma^2*lag (emsd).
"""
from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pandas as pd
import pytest

from continuum.tools.errors import InputError
from harness.tracks import format as T


def _movie(n_side=8, n_frames=40, drift=(0.4, 1.5), sigma=0.1, seed=1):
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(n_side) * 12.0 + 20, np.arange(n_side) * 12.0 + 20)
    x0, y0 = gx.ravel(), gy.ravel()
    n = x0.size
    steps = rng.normal(0, sigma, size=(n_frames, n, 2))
    steps[0] = 0
    walk = np.cumsum(steps, axis=0)
    fr = np.repeat(np.arange(n_frames), n)
    pid = np.tile(np.arange(n), n_frames)
    x = (x0[None, :] + drift[0] * np.arange(n_frames)[:, None] + walk[..., 0]).ravel()
    y = (y0[None, :] + drift[1] * np.arange(n_frames)[:, None] + walk[..., 1]).ravel()
    df = pd.DataFrame({"frame": fr, "particle": np.full(fr.size, -1), "x": x, "y": y,
                       "mass": 100.0, "size": 2.0, "ecc": 0.05, "signal": 10.0,
                       "raw_mass": 120.0, "ep": 0.01, "truth_id": pid})
    drum = pd.DataFrame({"frame": np.arange(n_frames), "x_drum": np.sin(np.arange(n_frames))})
    meta = T.make_meta(fps=500.0, mm_per_px=0.1, image_width=256, image_height=512,
                       camera={"model": "synthetic"}, source={"kind": "video", "path": "none"})
    return T.Tracks(df, drum, meta)


def test_roundtrip_layout_and_dtypes(tmp_path):
    tr = _movie()
    p = T.write_tracks(tmp_path / "t.h5", tr)
    with h5py.File(p, "r") as h:
        assert h.attrs["format"] == "drumrheo-tracks" and h.attrs["format_version"] == 1
        assert list(json.loads(h["tracks"].attrs["columns"])) == list(T.COLUMNS)
        for c in T.COLUMNS:
            assert h["tracks"][c].dtype == (np.int64 if c in T.INT_COLUMNS else np.float64)
        assert h["drum/frame"].dtype == np.int64 and h["drum/x_drum"].dtype == np.float64
        assert json.loads(h.attrs["source"])["kind"] == "video"
        for k in ("fps", "mm_per_px", "image_width", "image_height", "camera"):
            assert k in h.attrs
    back = T.read_tracks(p)
    assert list(back.features.columns[:10]) == list(T.COLUMNS)
    pd.testing.assert_frame_equal(back.features, T.normalise_features(tr.features))
    pd.testing.assert_frame_equal(back.drum, tr.drum)
    assert back.meta["camera"] == {"model": "synthetic"} and back.fps == 500.0
    np.testing.assert_allclose(back.frame_time([0, 500]), [0.0, 1.0])
    # CSV export round-trips too
    paths = T.export_csv(back, tmp_path / "csv")
    assert set(paths) == {"features.csv", "drum.csv", "meta.json"}
    again = T.read_csv(tmp_path / "csv")
    pd.testing.assert_frame_equal(again.features, back.features, check_exact=False, rtol=1e-12)
    assert again.meta == back.meta


def test_atomic_write_leaves_no_partial_file(tmp_path):
    tr = _movie()
    tr.features["bad"] = "text"          # non-numeric extra column fails mid-write
    with pytest.raises(InputError):
        T.write_tracks(tmp_path / "t.h5", tr)
    assert os.listdir(tmp_path) == []     # neither the final name nor a temp file


def test_bad_input_names_the_field(tmp_path):
    tr = _movie()
    with pytest.raises(InputError, match="tracks.meta.fps"):
        T.make_meta(fps=-1, mm_per_px=0.1, image_width=10, image_height=10, camera={},
                    source={"kind": "dem"})
    with pytest.raises(InputError, match="source.kind"):
        T.make_meta(fps=1, mm_per_px=0.1, image_width=10, image_height=10, camera={},
                    source={"kind": "film"})
    bad = tr.features.drop(columns="x")
    with pytest.raises(InputError, match="tracks.features.x"):
        T.write_tracks(tmp_path / "t.h5", T.Tracks(bad, tr.drum, tr.meta))
    (tmp_path / "other.h5").write_bytes(b"")
    with h5py.File(tmp_path / "other.h5", "w") as h:
        h.attrs["format"] = "something"
    with pytest.raises(InputError, match="format"):
        T.read_tracks(tmp_path / "other.h5")


def test_trackpy_link_drift_emsd_accept_loaded_frame(tmp_path):
    import trackpy as tp
    tp.quiet()
    tr = _movie()
    p = T.write_tracks(tmp_path / "t.h5", tr)
    df = T.load_dataframe(p)
    assert df.attrs["fps"] == 500.0 and len(df.attrs["drum"]["frame"]) == 40
    # link the unlinked features: every trajectory must be one true grain
    linked = tp.link(df.drop(columns="particle"), search_range=4.0, memory=0)
    groups = linked.groupby("particle")["truth_id"].nunique()
    assert (groups == 1).all() and linked["particle"].nunique() == 64
    # the linked frame written back and re-loaded is what trackpy's analysis consumes
    tr2 = T.Tracks(linked, tr.drum, tr.meta)
    df2 = T.load_dataframe(T.write_tracks(tmp_path / "l.h5", tr2))
    assert (df2["particle"] >= 0).all()
    drift = tp.compute_drift(df2)
    sigma, n = 0.1, 64
    lastf = drift.index.max()
    # imposed drift; the ensemble-mean walk has std sigma*sqrt(frames/n)
    tol = 4 * sigma * np.sqrt(lastf / n)
    assert abs(drift.loc[lastf, "y"] - 1.5 * lastf) < tol
    assert abs(drift.loc[lastf, "x"] - 0.4 * lastf) < tol
    em = tp.emsd(tp.subtract_drift(df2, drift), mpp=1.0, fps=1.0, max_lagtime=5)
    lag = em.index.to_numpy()
    np.testing.assert_allclose(em.to_numpy(), 2 * sigma**2 * lag, rtol=0.2)
