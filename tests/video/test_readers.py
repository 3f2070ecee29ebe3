"""Video readers on the shared real Photron files and colloid PNGs, and on AVI/TIFF/MRAW/PNG
files written here from rendered frames. Checksums (sha256 of the frame array bytes) were
computed once with harness.video.readers and are cross-checked by an independent decode
(pyMRAW's numba 12-bit unpacker, a raw np.fromfile read, imageio + explicit luminance)."""
from __future__ import annotations

import hashlib

import numpy as np
import pytest

from continuum.tools.errors import InputError
from harness.video.readers import open_video, unpack12, LUMA
from harness.video.score import match_frame


def sha(a):
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def test_photron_12bit_packed(data_dir):
    import pyMRAW
    path = data_dir / "photron/ball_12bit.cihx"
    r = open_video(path)
    m = r.meta
    assert (len(r), m["n_frames"], m["width"], m["height"]) == (15, 15, 384, 384)
    assert (m["bit_depth"], m["container_bits"], m["fps"]) == (12, 12, 30000.0)
    f2 = r[2]
    assert f2.dtype == np.uint16 and f2.shape == (384, 384) and f2.max() <= 4095
    assert sha(f2) == "fbc42a458f182c597fd0582b3d95323069861338f682c902c249900eca9d2b5d"
    ref, _ = pyMRAW.load_video(str(path))            # independent decoder (numba, whole file)
    for k in range(len(r)):
        np.testing.assert_array_equal(r[k], ref[k])
    assert r[-1].shape == (384, 384)
    with pytest.raises(IndexError):
        r[15]


def test_photron_16bit_container(data_dir):
    path = data_dir / "photron/beam.cihx"
    r = open_video(path)
    m = r.meta
    assert (len(r), m["width"], m["height"]) == (4, 1024, 80)
    assert (m["bit_depth"], m["container_bits"], m["fps"]) == (12, 16, 50000.0)
    f2 = r[2]
    assert isinstance(r._mm, np.memmap)                # lazy, memory-mapped
    assert sha(f2) == "0466d1bfffdfa91107cc474bf1861b25a66ec0254ff2c57c112391a8b4bdb139"
    raw = np.fromfile(data_dir / "photron/beam.mraw", dtype="<u2").reshape(4, 80, 1024)
    np.testing.assert_array_equal(f2, raw[2])
    assert raw.max() <= 4095                           # 12 effective bits, lower side
    # the .mraw path opens the same recording
    np.testing.assert_array_equal(open_video(data_dir / "photron/beam.mraw")[2], f2)


def test_colloid_folder_rgba_to_grey(data_dir):
    import imageio.v3 as iio
    d = data_dir / "colloids-bulk-water"
    r = open_video(d)
    m = r.meta
    assert (len(r), m["width"], m["height"], m["bit_depth"]) == (24, 640, 424, 8)
    f0 = r[0]
    assert f0.dtype == np.uint8 and f0.shape == (424, 640)
    assert sha(f0) == "174c0f6b8d9d564d1f1e9e227b57ea02c032adca96e7370992ec8eff36bc6ef3"
    rgba = iio.imread(d / "bulk_water_000.png")
    assert rgba.shape == (424, 640, 4)
    g = rgba[..., 0] * 0.2125 + rgba[..., 1] * 0.7154 + rgba[..., 2] * 0.0721   # float64
    assert np.abs(f0.astype(float) - g).max() <= 0.5 + 1e-3


def _frames(n=6, shape=(48, 64), seed=0, hi=255):
    from harness.video.artificial import render_frame
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        xs, ys = rng.uniform(5, shape[1] - 5, 8), rng.uniform(5, shape[0] - 5, 8)
        out.append(render_frame(shape, xs, ys, rng=rng))
    a = np.array(out)
    return (a.astype(np.uint16) * (hi // 255)) if hi > 255 else a


def test_avi_lossless_roundtrip(tmp_path):
    import cv2
    fr = _frames()
    p = tmp_path / "m.avi"
    w = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"FFV1"), 500.0, (64, 48), isColor=False)
    for f in fr:
        w.write(f)
    w.release()
    r = open_video(p)
    assert (len(r), r.meta["width"], r.meta["height"], r.meta["fps"]) == (6, 64, 48, 500.0)
    for k in (0, 3, 1, 5):                             # random access
        np.testing.assert_array_equal(r[k], fr[k])
    r.close()


def test_tiff_stack_memmap(tmp_path):
    import tifffile
    fr = _frames(hi=4095 * 16)
    p = tmp_path / "s.tif"
    tifffile.imwrite(p, fr, imagej=True, metadata={"axes": "TYX", "finterval": 0.002})
    r = open_video(p)
    assert r.meta["memmap"] and len(r) == 6 and r.meta["dtype"] == "uint16"
    assert r.meta["fps"] == pytest.approx(500.0)
    np.testing.assert_array_equal(np.array(list(r)), fr)
    # compressed: page by page
    p2 = tmp_path / "c.tif"
    tifffile.imwrite(p2, fr[:, :, :], compression="zlib")
    r2 = open_video(p2)
    assert not r2.meta["memmap"] and len(r2) == 6
    np.testing.assert_array_equal(r2[4], fr[4])


def test_mraw_8_12_16_written(tmp_path):
    import pyMRAW
    fr16 = _frames(hi=4095 * 16) // 16                 # 12-bit values
    fr8 = _frames(seed=3)
    for bits, fr in ((8, fr8), (16, fr16)):
        pyMRAW.save_mraw(fr, str(tmp_path / f"b{bits}.cih"), bit_depth=bits,
                         info_dict={"Record Rate(fps)": 500})
        r = open_video(tmp_path / f"b{bits}.cih")
        assert r.meta["container_bits"] == bits and len(r) == 6
        np.testing.assert_array_equal(r[5], fr[5])
    # 12-bit packed, written with an independent packer (two samples -> three bytes)
    v = fr16.reshape(-1, 2).astype(np.uint32)
    packed = np.empty((v.shape[0], 3), np.uint8)
    packed[:, 0] = v[:, 0] >> 4
    packed[:, 1] = ((v[:, 0] & 0xF) << 4) | (v[:, 1] >> 8)
    packed[:, 2] = v[:, 1] & 0xFF
    np.testing.assert_array_equal(unpack12(packed.ravel()), fr16.ravel())
    txt = (tmp_path / "b16.cih").read_text().replace("Color Bit : 16", "Color Bit : 12")
    assert "Color Bit : 12" in txt
    (tmp_path / "b12.cih").write_text(txt)
    packed.tofile(tmp_path / "b12.mraw")
    r = open_video(tmp_path / "b12.cih")
    assert r.meta["container_bits"] == 12 and r.meta["bit_depth"] == 12
    np.testing.assert_array_equal(r[3], fr16[3])


def test_png_folder_rgba(tmp_path):
    from PIL import Image
    rng = np.random.default_rng(1)
    rgba = rng.integers(0, 256, (3, 20, 30, 4), dtype=np.uint8)
    for k in range(3):
        Image.fromarray(rgba[k], "RGBA").save(tmp_path / f"im_{k + 8}.png")   # 8, 9, 10
    r = open_video(tmp_path, fps=100)
    assert len(r) == 3 and r.meta["fps"] == 100.0
    assert [p.split("_")[-1] for p in r.files] == ["8.png", "9.png", "10.png"]  # natural order
    g = np.rint(rgba[2, ..., :3].astype(np.float64) @ np.array(LUMA))
    assert np.abs(r[2].astype(float) - g).max() <= 1


def test_bad_paths(tmp_path):
    with pytest.raises(InputError, match="video"):
        open_video(tmp_path / "missing.avi")
    (tmp_path / "x.xyz").write_text("no")
    with pytest.raises(InputError, match="video"):
        open_video(tmp_path / "x.xyz")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no image"):
        open_video(tmp_path / "empty")


def _write_movie(path, frames, fps=50, codec="libx264", pix="yuv420p", opts=None):
    import av
    c = av.open(str(path), "w")
    st = c.add_stream(codec, rate=fps)
    st.height, st.width = frames[0].shape
    st.pix_fmt = pix
    if opts:
        st.options = opts
    for f in frames:
        fr = av.VideoFrame.from_ndarray(np.repeat(f[:, :, None], 3, 2), format="rgb24")
        for p in st.encode(fr):
            c.mux(p)
    for p in st.encode():
        c.mux(p)
    c.close()


def _marked_frames(n, shape, seed=0):
    """Rendered grains moving downhill, plus a frame-number bar code in the top rows."""
    from harness.video.artificial import render_frame
    rng = np.random.default_rng(seed)
    h, w = shape
    xs0 = np.linspace(16, w - 16, 6) + rng.uniform(-1, 1, 6)         # apart, inside
    ys0 = np.where(np.arange(6) % 2, 26.0, 44.0) + rng.uniform(0, 1, 6)
    out, truth = [], []
    for k in range(n):
        xs, ys = xs0 + 0.3 * np.sin(0.4 * k), ys0 + 0.35 * k
        img = render_frame(shape, xs, ys, x_drum=None, rng=rng, background=50, gradient=0)
        img[:10] = 0
        for b in range(7):                          # 7 bits of k, 6 px per bit, bright = 1
            if (k >> b) & 1:
                img[2:8, 4 + 8 * b:10 + 8 * b] = 250
        out.append(img)
        truth.append(np.c_[xs, ys])
    return out, truth


def _code(img):
    return sum(1 << b for b in range(7) if img[3:7, 5 + 8 * b:9 + 8 * b].mean() > 125)


@pytest.mark.parametrize("shape,pix,opts", [((96, 128), "yuv420p", {"g": "12", "bf": "3"}),
                                            ((77, 131), "yuv444p", {"g": "9", "bf": "2"})])
def test_mp4_two_decoders_agree_and_seek_exactly(tmp_path, shape, pix, opts):
    """H.264 with B-frames and short GOPs (also an odd frame size): OpenCV and PyAV give the
    same frame count, fps, pixels, sequentially and in random order; every frame is the one
    its bar code says; the detector finds the same grains on both."""
    from harness.video.detect import Locator
    from harness.video.readers import open_video
    frames, truth = _marked_frames(40, shape)
    p = tmp_path / "m.mp4"
    _write_movie(p, frames, pix=pix, opts=dict(opts, crf="12"))
    rc, ra = open_video(p), open_video(p, reader="pyav")
    assert ra.meta["reader"] == "pyav" and rc.meta["reader"] == "opencv"
    assert len(rc) == len(ra) == 40 and rc.meta["fps"] == ra.meta["fps"] == 50.0
    assert (ra.meta["height"], ra.meta["width"]) == shape
    seq_c, seq_a = [rc[k] for k in range(40)], [ra[k] for k in range(40)]
    assert [_code(f) for f in seq_a] == list(range(40))
    for a, c in zip(seq_a, seq_c):
        assert a.shape == shape and np.abs(a.astype(int) - c.astype(int)).max() <= 1
    order = np.random.default_rng(1).permutation(40)
    for k in order[:15]:                             # random access on both
        np.testing.assert_array_equal(ra[int(k)], seq_a[k])
        np.testing.assert_array_equal(rc[int(k)], seq_c[k])
    loc = Locator(11, minmass=200)
    err = []
    for k in range(0, 40, 5):
        fa, fc = loc.locate(seq_a[k]), loc.locate(seq_c[k])
        i, j = match_frame(fa[:, [1, 0]], truth[k], 2.0)
        err.append(fa[i][:, [1, 0]] - truth[k][j])
        assert len(fa) == len(fc) and np.abs(fa[:, :2] - fc[:, :2]).max() < 0.02
    err = np.concatenate(err)
    assert len(err) == 8 * 6 and np.sqrt(np.mean(err ** 2)) < 0.1   # lossy, but close
    rc.close()
    ra.close()


def test_pyav_bad_input(tmp_path):
    from continuum.tools.errors import InputError
    from harness.video.readers import open_video
    bad = tmp_path / "x.mp4"
    bad.write_bytes(b"not a movie")
    with pytest.raises(InputError, match="video"):
        open_video(bad, reader="pyav")
    with pytest.raises(InputError, match="reader"):
        open_video(bad, reader="gstreamer")


def test_track_cli_pyav_stitch(tmp_path, capsys):
    """drumrheo track on an MP4 through PyAV, with stitching: one JSON line with the link
    diagnostic (the six grains stay inside the field, so none may break)."""
    import json
    from harness.cli import main
    frames, _ = _marked_frames(30, (96, 128))
    for f in frames:
        f[:10] = 50                                   # no bar code: grains only
    p = tmp_path / "g.mp4"
    _write_movie(p, frames, opts={"crf": "12"})
    out = tmp_path / "g.h5"
    rc = main(["track", str(p), "--out", str(out), "--diameter", "11", "--minmass", "200",
               "--reader", "pyav", "--stitch-gap", "5", "--search-range", "4", "--json"])
    assert rc == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.strip()]
    s = json.loads(lines[-1])
    assert s["n_tracks"] == 6 and s["n_breaks"] == 0 and s["one_track_per_grain"] is True
    assert main(["track", str(p), "--out", str(tmp_path / "b.h5"), "--stitch-gap", "-1"]) == 2
    assert not (tmp_path / "b.h5").exists()
