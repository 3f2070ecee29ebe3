"""Issue 16 on real brightfield frames (trackpy-examples' tutorial footage, tests/data/
trackpy-brightfield): at trackpy's tutorial parameters (diameter 9, minmass 300) drumrheo and
trackpy.locate differ in y far more than in x, because the disk is smaller than the beads
(~14 px): the bandpass (Gaussian - 9 px boxcar) of the bright core is hollow at the centre,
the centroid follows the disk (centroid_gain ~ 0.5-1) and lands on one of the ring's
near-equal maxima (top or bottom here), which trackpy's truncation and drumrheo's float32
weights break differently. A disk that holds the bead removes it (VIDEO.md)."""
import warnings

import numpy as np
import pytest

from harness.video.detect import Locator, centroid_gain, locate

pytest.importorskip("trackpy")


@pytest.fixture(scope="module")
def frames(data_dir):
    from PIL import Image
    files = sorted((data_dir / "trackpy-brightfield").glob("bf_*.png"))
    assert len(files) == 20
    return [np.asarray(Image.open(f)) for f in files]


def _diff(a, b, r=3.0):
    """(dy, dx) of mutual-nearest matches of two feature tables (y, x columns)."""
    from scipy.spatial import cKDTree
    t = cKDTree(b[["y", "x"]].values)
    dist, j = t.query(a[["y", "x"]].values)
    ok = dist < r
    return np.c_[a.y.values[ok] - b.y.values[j[ok]], a.x.values[ok] - b.x.values[j[ok]]]


def _vs(frames, d, ref, r=3.0, **kw):
    return np.concatenate([_diff(locate(f, d, minmass=300, **kw), b, r)
                           for f, b in zip(frames, ref)])


@pytest.fixture(scope="module")
def trackpy9(frames):
    import trackpy as tp
    tp.quiet()
    return [tp.locate(f, 9, minmass=300) for f in frames]


@pytest.fixture(scope="module")
def ring(frames, trackpy9):
    """trackpy's locate_brightfield_ring: a second method, from the dark ring's edge."""
    import trackpy as tp
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for f, s in zip(frames, trackpy9):
            seed = s[["x", "y"]].copy()
            seed["r"] = 7
            seed["particle"] = np.arange(len(seed))
            out.append(tp.locate_brightfield_ring(f, 15, previous_coords=seed, processes=1))
    return out


def test_issue16_signature_is_the_undersized_disk(frames, trackpy9):
    e = _vs(frames, 9, trackpy9)
    assert len(e) == 60                                     # 3 beads x 20 frames, all matched
    sd_y, sd_x = e.std(0)
    assert sd_y > 3 * sd_x and np.abs(e[:, 0]).max() > 0.5  # the y-only difference, with jumps
    # nothing in the pipeline differs: with trackpy's truncation drumrheo is trackpy
    assert np.abs(_vs(frames, 9, trackpy9, quantize=True)).max() < 0.005
    # the disk is too small: the centroid follows it
    L = Locator(9, minmass=300)
    g = np.concatenate([centroid_gain(f, L.locate(f)[:, :2], L) for f in frames])
    assert np.median(g, axis=0).max() > 0.5


def test_bead_sized_disk_is_determined_and_agrees(frames, ring):
    import trackpy as tp
    L = Locator(15, minmass=300)
    g = np.concatenate([centroid_gain(f, L.locate(f)[:, :2], L) for f in frames])
    assert np.median(g, axis=0).max() < 0.1
    e = np.concatenate([_diff(locate(f, 15, minmass=300), tp.locate(f, 15, minmass=300))
                        for f in frames])
    assert len(e) == 60 and e.std(0).max() < 0.01
    # against the ring-edge fit, d = 15 is ~2x closer in y and ~4x in x (RMS) than d = 9
    rms9 = np.sqrt((_vs(frames, 9, ring, r=4) ** 2).mean(0))
    rms15 = np.sqrt((_vs(frames, 15, ring, r=4) ** 2).mean(0))
    assert rms15[0] < rms9[0] / 1.5 and rms15[1] < rms9[1] / 3 and rms15.max() < 0.6


def test_track_warns_when_the_disk_is_smaller_than_the_beads(data_dir, capsys):
    from harness.video.pipeline import track_video
    folder = data_dir / "trackpy-brightfield"
    tr, s = track_video(folder, diameter=9, minmass=300, link=False, progress=False)
    assert max(s["centroid_gain"]) > 0.3
    assert any("centroids follow the disk" in w for w in tr.meta["source"]["warnings"])
    assert "centroids follow the disk" in capsys.readouterr().err
    tr, s = track_video(folder, diameter=15, minmass=300, link=False, progress=False)
    assert max(s["centroid_gain"]) < 0.1
    assert not any("centroids follow" in w for w in tr.meta["source"]["warnings"])
