"""Issue 16's y-only difference (real brightfield footage: drumrheo's y differed from
trackpy's by 0.25 px sd, x by 0.07 px): the hypotheses, each tested on rendered bright-core
frames against the truth and against trackpy.locate, in x and in y separately.

* every reader path keeps rows as rows and columns as columns, for non-square frames, in
  every format the readers accept (written here, read back: bit-identical where lossless,
  and for H.264 the x and y errors against the truth alike on both decoders);
* integer and float inputs (uint8, uint16, float 0..1, float 0..255) do not make y differ;
* what does reproduce a one-axis difference between two centroid detectors is an image
  elongated along one axis (motion streak, double exposure): the difference follows the
  motion, not the image's rows (transposing the frames moves it to x).
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from harness.video import detect
from harness.video.artificial import render_frame
from harness.video.readers import open_video
from harness.video.score import match_frame

warnings.filterwarnings("ignore", module="trackpy")


def grains(n, seed, shape, vy=0.7, vx=0.3, spacing=40, **kw):
    """Bright-core beads on a grid (spacing px apart), moving (vx, vy) px/frame; uint8 frames
    (n, h, w) and the truth (n, k, 2) as (x, y)."""
    rng = np.random.default_rng(seed)
    h, w = shape
    ys, xs = np.mgrid[20:h - 20:spacing, 20:w - 20:spacing]
    xs = xs.ravel() + rng.uniform(-3, 3, xs.size)
    ys = ys.ravel() + rng.uniform(-3, 3, ys.size)
    amps = 130 * rng.uniform(0.8, 1.2, xs.size)
    out, truth = [], []
    for k in range(n):
        x, y = xs + vx * k, ys + vy * k
        out.append(render_frame(shape, x, y, amps=amps, background=110, gradient=20,
                                x_drum=None, rng=rng, optics="bright_core", **kw))
        truth.append(np.c_[x, y])
    return np.array(out), np.array(truth)


def xy_errors(frames, truth, d=9, minmass=300.0, trackpy=True):
    """RMS error against truth in (x, y) for drumrheo (and trackpy), and the sd of the
    per-feature difference drumrheo - trackpy in (x, y)."""
    import trackpy as tp
    loc = detect.Locator(d, minmass=minmass)
    ed, et, dd = [], [], []
    for img, tru in zip(frames, truth):
        a = loc.locate(img)[:, [1, 0]]
        i, j = match_frame(a, tru, 2.0)
        ed.append(a[i] - tru[j])
        if trackpy:
            b = tp.locate(img, d, minmass=minmass, engine="numba")[["x", "y"]].to_numpy()
            i, j = match_frame(b, tru, 2.0)
            et.append(b[i] - tru[j])
            i, j = match_frame(a, b, 3.0)
            dd.append(a[i] - b[j])
    rms = lambda e: np.sqrt(np.mean(np.concatenate(e) ** 2, axis=0))    # noqa: E731
    out = dict(rms_d=rms(ed), n=len(np.concatenate(ed)))
    if trackpy:
        out.update(rms_t=rms(et), sd_diff=np.concatenate(dd).std(axis=0),
                   max_diff=np.abs(np.concatenate(dd)).max(axis=0))
    return out


def _write(fmt, frames, path):
    """frames (n, h, w) written in one of the readers' formats; returns the path to open."""
    import cv2
    n, h, w = frames.shape
    if fmt == "tiff":
        import tifffile
        p = path / "s.tif"
        tifffile.imwrite(p, frames, imagej=True, metadata={"axes": "TYX", "finterval": 0.002})
    elif fmt == "tiff_zlib_u16":
        import tifffile
        p = path / "c.tif"
        tifffile.imwrite(p, frames, compression="zlib")
    elif fmt in ("png", "png_u16", "png_rgb"):
        from PIL import Image
        p = path / "png"
        p.mkdir()
        for k, f in enumerate(frames):
            im = Image.fromarray(np.repeat(f[:, :, None], 3, 2) if fmt == "png_rgb" else f)
            im.save(p / f"f_{k}.png")
    elif fmt in ("mraw8", "mraw16"):
        import pyMRAW
        bits = 8 if fmt == "mraw8" else 16
        p = path / f"m{bits}.cih"
        pyMRAW.save_mraw(frames, str(p), bit_depth=bits, info_dict={"Record Rate(fps)": 500})
    elif fmt == "avi_ffv1":
        p = path / "m.avi"
        wr = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"FFV1"), 500.0, (w, h),
                             isColor=False)
        for f in frames:
            wr.write(f)
        wr.release()
    else:
        from test_readers import _write_movie
        p = path / "m.mp4"
        _write_movie(p, list(frames), opts={"crf": "8", "g": "6", "bf": "2"})
    return p


LOSSLESS = ["tiff", "tiff_zlib_u16", "png", "png_u16", "png_rgb", "mraw8", "mraw16",
            "avi_ffv1"]


@pytest.mark.parametrize("shape", [(96, 176), (176, 96)])
@pytest.mark.parametrize("fmt", LOSSLESS)
def test_lossless_reader_paths_keep_rows_and_columns(tmp_path, fmt, shape):
    """Non-square frames of moving beads through every lossless format: bit-identical after
    reading (no transpose, no row stride or field order, no flip, no dtype change, the frame
    order kept), 16-bit containers included."""
    frames, _ = grains(5, 1, shape)
    if fmt in ("tiff_zlib_u16", "png_u16", "mraw16"):
        frames = frames.astype(np.uint16) * 16            # 12-bit samples in 16-bit
    r = open_video(_write(fmt, frames, tmp_path))
    assert (len(r), r.meta["height"], r.meta["width"]) == (5,) + shape
    for k in (0, 3, 1, 4):
        np.testing.assert_array_equal(r[k], frames[k])
    r.close()


@pytest.mark.parametrize("reader", ["opencv", "pyav"])
def test_h264_x_and_y_alike_against_truth(tmp_path, reader):
    """H.264 (yuv420p, B-frames) of non-square bright-core frames, beads moving in +y: on both
    decoders the errors against the truth are alike in x and y (no row shift, no field or
    chroma artefact in y only) and frame k is frame k (a frame offset would show as a y error
    of 0.7 px, the beads' motion per frame)."""
    frames, truth = grains(12, 2, (176, 304))
    r = open_video(_write("mp4", frames, tmp_path), reader=reader)
    assert (len(r), r.meta["height"], r.meta["width"]) == (12, 176, 304)
    got = np.array([r[k] for k in range(12)])
    r.close()
    e = xy_errors(got, truth, trackpy=False)
    ref = xy_errors(frames, truth, trackpy=False)
    assert e["n"] == ref["n"] and e["n"] >= 12 * 24
    assert np.all(e["rms_d"] < 0.08)
    assert 0.75 < e["rms_d"][1] / e["rms_d"][0] < 1.33
    assert np.all(np.abs(e["rms_d"] - ref["rms_d"]) < 0.03)


@pytest.mark.parametrize("conv,minmass", [
    (lambda a: a.astype(np.uint16) * 16, 300.0 * 16),
    (lambda a: a / 255.0, 300.0 / 255),
    (lambda a: a.astype(np.float64), 300.0)], ids=["uint16", "float01", "float255"])
def test_dtypes_do_not_make_y_differ(conv, minmass):
    """The same frames as uint16 (x16), float in [0, 1] and float in [0, 255]: drumrheo and
    trackpy agree to < 0.005 px sd in x and in y alike."""
    frames, truth = grains(3, 3, (300, 500))
    e = xy_errors([conv(f) for f in frames], truth, minmass=minmass)
    assert e["n"] >= 3 * 80                          # 84 beads a frame
    assert np.all(e["sd_diff"] < 0.005) and np.all(e["max_diff"] < 0.02)
    assert np.all(np.abs(e["rms_d"] - e["rms_t"]) < 0.002)


def test_one_axis_difference_follows_the_motion_streak():
    """Beads streaked 6 px along y by motion during the exposure: the disk (radius 4) cannot
    hold the streak, the centroid's fixed point along it is ill-defined and small weight
    differences between drumrheo and trackpy move it: their difference in y is many times
    that in x, and the y error against truth too. Transposed frames (streaks along x): the
    difference moves to x. Without a streak both agree to < 0.003 px in both axes."""
    frames, truth = grains(4, 9, (500, 500), vy=0.0, vx=0.0, blur_dy=6.0, n_sub=9)
    e = xy_errors(frames, truth)
    assert e["n"] > 100
    assert e["sd_diff"][1] > 5 * e["sd_diff"][0] and e["max_diff"][1] > 0.1
    assert e["rms_d"][1] > 2 * e["rms_d"][0] and e["rms_t"][1] > 2 * e["rms_t"][0]
    t = xy_errors(np.ascontiguousarray(frames.transpose(0, 2, 1)), truth[:, :, ::-1])
    assert t["sd_diff"][0] > 5 * t["sd_diff"][1]
    still, tru = grains(4, 9, (500, 500), vy=0.0, vx=0.0)
    s = xy_errors(still, tru)
    assert np.all(s["sd_diff"] < 0.003)
