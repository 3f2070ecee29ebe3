"""Rendered video, drum stripes, linking, scoring and the CLI (track on MRAW/AVI/TIFF/folder,
bench tracker --json)."""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from harness.video.artificial import render_frame, stripe_profile, synthetic_movie, render_tracks
from harness.video.stripe import drum_displacement, edges, parse_roi
from harness.video.score import lock_ratio, match_frame

warnings.filterwarnings("ignore", module="trackpy")


def test_renderer_truth_is_the_spot_centre():
    rng = np.random.default_rng(0)
    xs, ys = rng.uniform(20, 80, 5), rng.uniform(20, 80, 5)
    for x, y in zip(xs, ys):
        img = render_frame((100, 100), [x], [y], background=0, gradient=0, x_drum=None,
                           dtype=np.float64)
        yy, xx = np.mgrid[:100, :100]
        m = img.sum()
        assert m == pytest.approx(150 * 2 * np.pi * 2.5 ** 2, rel=1e-5)   # integrated (4 sigma window)
        assert (img * xx).sum() / m == pytest.approx(x, abs=1e-4)
        assert (img * yy).sum() / m == pytest.approx(y, abs=1e-4)
    # motion blur: the centroid stays at the exposure midpoint
    img = render_frame((100, 100), [50.3], [40.7], blur_dx=[3.0], blur_dy=[1.0], n_sub=7,
                       background=0, gradient=0, dtype=np.float64)
    yy, xx = np.mgrid[:100, :100]
    assert (img * xx).sum() / img.sum() == pytest.approx(50.3, abs=1e-4)


def test_stripe_profile_coverage():
    p = stripe_profile(200, 3.3, 32.0, 12.0)
    # stripes at 3.3 + 32 k, width 12, clipped to [-0.5, 199.5]
    exact = sum(max(0.0, min(199.5, s + 12) - max(-0.5, s)) for s in 3.3 + 32 * np.arange(-1, 8))
    assert p.sum() == pytest.approx(exact, abs=1e-9)


def test_stripe_displacement_within_005px():
    rng = np.random.default_rng(3)
    # random walk with steps up to 1 px: total travel beyond one stripe period (32 px)
    xd = 0.37 + np.r_[0, np.cumsum(rng.uniform(-0.8, 1.8, 80))]
    assert xd.max() - xd.min() > 32
    fr = [render_frame((64, 256), [], [], x_drum=x, rng=rng) for x in xd]
    d = drum_displacement(fr, parse_roi("2:30,:"))
    err = d - (xd - xd[0])
    assert np.abs(err).max() < 0.05
    clean = [render_frame((64, 256), [], [], x_drum=x, dtype=np.float64) for x in xd[:10]]
    assert np.abs(drum_displacement(clean, (2, 30, None, None)) - (xd[:10] - xd[0])).max() < 1e-9
    # edges of one profile: positions of a known stripe pattern
    pos, pol = edges(stripe_profile(256, 5.25, 32.0, 12.0) * -100 + 150)
    assert np.allclose(np.sort(pos[pol < 0]) % 32, 5.25, atol=1e-9)
    assert np.allclose(np.sort(pos[pol > 0]) % 32, 17.25, atol=1e-9)


def test_lock_ratio_and_matching():
    rng = np.random.default_rng(0)
    assert lock_ratio(rng.uniform(0, 100, 200000)) < 1.05
    locked = np.round(rng.uniform(0, 100, 20000)) + rng.normal(0, 0.1, 20000)
    assert lock_ratio(locked) > 5
    a = np.array([[0.0, 0], [10, 0], [20, 0]])
    b = np.array([[0.5, 0], [10.2, 0], [50, 0]])
    i, j = match_frame(a, b, 2.0)
    assert list(i) == [0, 1] and list(j) == [0, 1]


@pytest.fixture(scope="module")
def small_movie():
    truth, params = synthetic_movie(n_frames=40, seed=2, exposure=0.25)
    movie = render_tracks(truth, seed=2, n_sub=3, stripe_rows=tuple(params["stripe_rows"]))
    return truth, params, movie


def test_synthetic_movie_spec(small_movie):
    truth, params, movie = small_movie
    f = truth.features
    per = f.groupby("frame").size()
    assert 280 <= per.mean() <= 330 and movie.shape == (40, 512, 512)
    v = f.sort_values(["particle", "frame"])
    dy = np.diff(v.y.to_numpy())[np.diff(v.particle.to_numpy()) == 0]
    assert 1.6 < np.median(dy) < 2.4                       # ~2 px/frame downhill
    assert f.particle.nunique() > per.max()                # grains enter and leave
    t = np.arange(40) / params["fps"]
    np.testing.assert_allclose(truth.drum.x_drum,
                               params["A"] * np.cos(2 * np.pi * params["f"] * t + params["phi_D"]))
    # the grains' x velocity follows the local law -2 pi A_g f sin(2 pi f t + phi_D - dphi)
    g = v[v.particle == v.particle.value_counts().idxmax()]
    u = np.diff(g.x.to_numpy()) * params["fps"]
    om = 2 * np.pi * params["f"]
    tm = (g.frame.to_numpy()[:-1] + 0.5) / params["fps"]          # mid-interval
    law = -om * g.amp_true.to_numpy()[:-1] * np.sin(om * tm + params["phi_D"]
                                                     - g.dphi_true.to_numpy()[:-1])
    assert np.std(u - law) == pytest.approx(params["sigma_u"], rel=0.5)   # its own noise


def test_link_recovers_identities(small_movie):
    from harness.video.detect import batch
    from harness.video.link import link
    truth, params, movie = small_movie
    det = batch(movie, 11, minmass=500)
    det = det[det.y > 40].reset_index(drop=True)
    lk = link(det, 8.0, memory=2, drift=(0, 2.0))
    assert (lk.particle >= 0).all()
    # map each detection to its true grain, then each track to its majority grain
    tf = truth.features
    owner = np.full(len(lk), -1)
    for k in range(len(movie)):
        d = np.nonzero(lk.frame.to_numpy() == k)[0]
        t = tf[tf.frame == k]
        i, j = match_frame(lk[["x", "y"]].to_numpy()[d], t[["x", "y"]].to_numpy(), 2.0)
        owner[d[i]] = t.particle.to_numpy()[j]
    ok = owner >= 0
    df = lk[ok].assign(owner=owner[ok])
    purity = df.groupby("particle").owner.agg(lambda s: s.value_counts().iloc[0] / len(s))
    assert purity.min() > 0.95 and (purity == 1).mean() > 0.99
    # a true grain is not split into many tracks
    assert df.groupby("owner").particle.nunique().mean() < 1.1


def test_cli_track_formats(tmp_path, small_movie, data_dir):
    import cv2
    import tifffile
    from harness.cli import main
    from harness.tracks.format import read_tracks
    truth, params, movie = small_movie
    mv = movie[:12]
    p_avi = tmp_path / "m.avi"
    w = cv2.VideoWriter(str(p_avi), cv2.VideoWriter_fourcc(*"FFV1"), 500.0, (512, 512),
                        isColor=False)
    for f in mv:
        w.write(f)
    w.release()
    p_tif = tmp_path / "m.tif"
    tifffile.imwrite(p_tif, mv, imagej=True, metadata={"axes": "TYX", "finterval": 0.002})
    res = {}
    for name, p in (("avi", p_avi), ("tif", p_tif)):
        out = tmp_path / f"{name}.h5"
        rc = main(["track", str(p), "--out", str(out), "--minmass", "500", "--mm-per-px", "0.1",
                   "--stripe-roi", "2:30,:", "--search-range", "8", "--drift", "0,2"])
        assert rc == 0
        tr = read_tracks(out)
        assert tr.fps == 500.0 and tr.meta["image_width"] == 512
        assert tr.meta["source"]["kind"] == "video"
        assert len(tr.drum) == 12 and tr.drum.x_drum.iloc[0] == 0.0
        xd = truth.drum.x_drum.to_numpy()[:12]
        assert np.abs(tr.drum.x_drum.to_numpy() - (xd - xd[0])).max() < 0.05
        assert (tr.features.particle >= 0).all() and (tr.features.y > 30).all()
        res[name] = tr.features
    # lossless AVI and TIFF give the same tracks
    np.testing.assert_allclose(res["avi"][["x", "y"]].to_numpy(), res["tif"][["x", "y"]].to_numpy())
    # detection on the AVI vs truth
    f0 = res["avi"][res["avi"].frame == 3]
    t0 = truth.features[truth.features.frame == 3]
    i, j = match_frame(f0[["x", "y"]].to_numpy(), t0[["x", "y"]].to_numpy(), 2.0)
    assert len(i) > 0.97 * ((t0.y > 45) & (t0.y < 500) & (t0.x > 11) & (t0.x < 500)).sum()
    assert np.sqrt(np.mean((f0[["x", "y"]].to_numpy()[i] - t0[["x", "y"]].to_numpy()[j]) ** 2)) < 0.06
    # the real MRAW (16-bit container), json summary
    out = tmp_path / "beam.h5"
    assert main(["track", str(data_dir / "photron/beam.cihx"), "--out", str(out),
                 "--diameter", "9", "--minmass", "2000", "--no-link"]) == 0
    tr = read_tracks(out)
    assert tr.fps == 50000.0 and tr.meta["camera"]["bit_depth"] == 12
    assert (tr.features.particle == -1).all() and set(tr.features.frame) <= {0, 1, 2, 3}
    # bad input: exit code 2, no file
    assert main(["track", str(p_avi), "--out", str(tmp_path / "bad.h5"), "--diameter", "10"]) == 2
    assert not (tmp_path / "bad.h5").exists()


def test_bench_tracker_json(tmp_path, capsys):
    """The contract: the original keys, plus crlb_px, plus the same figures for the
    bright-core movie under optics.bright_core."""
    from harness.cli import main
    from harness.bench.tracker import JSON_KEYS, OPTICS_KEYS
    rc = main(["bench", "tracker", "--frames", "130", "--bright-frames", "130", "--repeats",
               "1", "--timing-frames", "8", "--out-dir", str(tmp_path), "--json"])
    assert rc == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.strip()]
    assert len(lines) == 1                                 # one JSON object, nothing else
    obj = json.loads(lines[0])
    assert tuple(obj)[:len(JSON_KEYS)] == JSON_KEYS
    assert tuple(obj) == OPTICS_KEYS + ("optics",)
    assert obj["rms_px_drumrheo"] < 0.06 and obj["recall_drumrheo"] > 0.98
    assert obj["rms_px_drumrheo"] <= obj["rms_px_trackpy"] * 1.02
    assert abs(obj["dphi_err_drumrheo"] - obj["dphi_err_truth"]) < 0.01
    assert 0.5 * obj["rms_px_drumrheo"] < obj["crlb_px"] < obj["rms_px_drumrheo"]
    bc = obj["optics"]["bright_core"]
    assert tuple(bc) == OPTICS_KEYS
    assert bc["recall_drumrheo"] > 0.97 and bc["rms_px_drumrheo"] <= bc["rms_px_trackpy"] * 1.02
    assert bc["crlb_px"] < bc["rms_px_drumrheo"] < 0.1
    for f in ("report.md", "report.json", "tracker.png"):
        assert (tmp_path / f).exists()
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["extra"]["by_optics"]["bright_core"]["n_tracks_true"] > 0
    ex = rep["extra"]
    assert 0 < ex["n_common"] <= min(ex["n_matched_drumrheo"], ex["n_matched_trackpy"])
    assert abs(ex["rms_px_common_drumrheo"] / ex["rms_px_common_trackpy"] - 1) < 0.02
    # bad input: one line naming the field, before any work
    assert main(["bench", "tracker", "--optics", "gaussian,fisheye", "--out-dir",
                 str(tmp_path / "x")]) == 2
    assert "optics" in capsys.readouterr().err
