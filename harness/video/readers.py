"""Lazy video readers: Photron MRAW (+CIHX/CIH), AVI/MP4 (OpenCV), multipage TIFF, image folders.

``open_video(path)`` dispatches on the extension (or on a folder) and returns a reader with

* ``len(reader)``, ``reader[k]`` -> 2-D numpy array (grey; colour is converted with the
  ITU-R 709 luminance weights 0.2125 R + 0.7154 G + 0.0721 B, as skimage/pims ``as_grey``,
  rounded back to the source's integer dtype; alpha is dropped), iteration;
* ``reader.meta``: ``fps`` (None if the file does not say), ``bit_depth`` (effective bits of
  the sensor data), ``container_bits`` (bits per stored sample), ``width``, ``height``,
  ``n_frames``, ``dtype``, ``kind``, ``path``.

Nothing is decoded before a frame is asked for. MRAW 8/16-bit and uncompressed TIFF stacks
are numpy memory maps; 12-bit packed MRAW is memory-mapped as bytes and each frame is
unpacked on demand (pyMRAW decodes the whole file into RAM, which a 1000-frame 1 Mpx
recording cannot afford). Heavy imports (cv2, tifffile, PIL, pyMRAW) happen inside.
"""
from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError

LUMA = (0.2125, 0.7154, 0.0721)
PHOTRON_EXT = {".cihx", ".cih", ".mraw"}
MOVIE_EXT = {".avi", ".mp4", ".mov", ".mkv", ".m4v"}
TIFF_EXT = {".tif", ".tiff"}
IMAGE_EXT = {".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp"}


def to_grey(img: np.ndarray, bgr: bool = False) -> np.ndarray:
    """Colour (H, W, 3|4) -> grey (H, W) in the input's dtype; grey input is returned as is."""
    if img.ndim == 2:
        return img
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise InputError("image.shape", img.shape, "(H, W), (H, W, 3) or (H, W, 4)")
    rgb = img[..., :3].astype(np.float32)
    if bgr:
        rgb = rgb[..., ::-1]
    g = rgb[..., 0] * LUMA[0] + rgb[..., 1] * LUMA[1] + rgb[..., 2] * LUMA[2]
    if np.issubdtype(img.dtype, np.integer):
        return np.clip(np.rint(g), 0, np.iinfo(img.dtype).max).astype(img.dtype)
    return g.astype(img.dtype)


def unpack12(raw: np.ndarray) -> np.ndarray:
    """Unpack 12-bit packed big-endian pairs (3 bytes -> 2 samples), as Photron writes them."""
    b = np.asarray(raw, dtype=np.uint8).reshape(-1, 3).astype(np.uint16)
    out = np.empty((b.shape[0], 2), dtype=np.uint16)
    out[:, 0] = (b[:, 0] << 4) | (b[:, 1] >> 4)
    out[:, 1] = ((b[:, 1] & 0x0F) << 8) | b[:, 2]
    return out.reshape(-1)


class VideoReader:
    """Base class: subclasses set ``meta`` and implement ``_read(k)``."""

    meta: dict

    def __len__(self) -> int:
        return int(self.meta["n_frames"])

    def __getitem__(self, k: int) -> np.ndarray:
        n = len(self)
        k = int(k)
        if k < 0:
            k += n
        if not 0 <= k < n:
            raise IndexError(f"frame {k} out of range 0..{n - 1}")
        return self._read(k)

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _read(self, k: int) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError


class PhotronReader(VideoReader):
    """Photron ``.cihx``/``.cih`` + ``.mraw`` (8, 12 packed or 16-bit samples)."""

    def __init__(self, path):
        import pyMRAW
        p = Path(path)
        if p.suffix.lower() == ".mraw":
            for ext in (".cihx", ".cih"):
                if p.with_suffix(ext).exists():
                    p = p.with_suffix(ext)
                    break
            else:
                raise InputError("video", str(path), "an .mraw with its .cihx/.cih beside it",
                                 "no camera info file found")
        cih = pyMRAW.get_cih(str(p))
        self.cih = cih
        mraw = p.with_suffix(".mraw")
        if not mraw.exists():
            raise InputError("video", str(mraw), "an existing .mraw file next to the .cih(x)")
        n, h, w = int(cih["Total Frame"]), int(cih["Image Height"]), int(cih["Image Width"])
        bits = int(cih["Color Bit"])
        eff = int(cih.get("EffectiveBit Depth") or bits)
        side = str(cih.get("EffectiveBit Side") or "Lower").lower()
        if bits not in (8, 12, 16):
            raise InputError("Color Bit", bits, "8, 12 or 16", f"in {p}")
        frame_bytes = h * w * bits // 8
        size = mraw.stat().st_size
        if size < n * frame_bytes:
            raise InputError("mraw size", size, f">= {n * frame_bytes} bytes "
                             f"({n} frames of {w}x{h} at {bits} bit)", str(mraw))
        if bits == 16:
            self._mm = np.memmap(mraw, dtype=np.uint16, mode="r", shape=(n, h, w))
        elif bits == 8:
            self._mm = np.memmap(mraw, dtype=np.uint8, mode="r", shape=(n, h, w))
        else:
            self._mm = np.memmap(mraw, dtype=np.uint8, mode="r", shape=(n, frame_bytes))
        self._shift = (bits - eff) if (side == "higher" and bits == 16 and eff < 16) else 0
        self._bits, self._hw = bits, (h, w)
        self.meta = dict(kind="photron", path=str(p), fps=float(cih["Record Rate(fps)"]),
                         bit_depth=eff, container_bits=bits, width=w, height=h, n_frames=n,
                         dtype="uint8" if bits == 8 else "uint16",
                         camera=str(cih.get("Camera Type", "")),
                         shutter=cih.get("Shutter Speed(s)"))

    def _read(self, k):
        if self._bits == 12:
            return unpack12(self._mm[k]).reshape(self._hw)
        a = self._mm[k]
        if self._shift:
            return np.right_shift(a, self._shift)
        return a

    def close(self):
        self._mm = None


class MovieReader(VideoReader):
    """AVI/MP4/... through OpenCV (8-bit, converted to grey)."""

    def __init__(self, path):
        import cv2
        self._cv2 = cv2
        self._path = str(path)
        self._cap = cv2.VideoCapture(self._path)
        if not self._cap.isOpened():
            raise InputError("video", self._path, "a movie file OpenCV can open")
        n = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        w = int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        h = int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        fps = float(self._cap.get(cv2.CAP_PROP_FPS)) or None
        self._pos = 0
        self.meta = dict(kind="movie", reader="opencv", path=self._path, fps=fps, bit_depth=8,
                         container_bits=8, width=w, height=h, n_frames=n, dtype="uint8")

    def _read(self, k):
        cv2 = self._cv2
        if k != self._pos:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, k)
        ok, img = self._cap.read()
        if not ok:
            raise IndexError(f"frame {k} could not be decoded from {self._path}")
        self._pos = k + 1
        return to_grey(img, bgr=True)

    def close(self):
        if self._cap is not None:
            self._cap.release()
            self._cap = None


class PyAVReader(VideoReader):
    """AVI/MP4/MKV/... through PyAV (FFmpeg's libraries): a second decoding path beside
    OpenCV's, with exact frame indexing. Opening demuxes the packets once (no decoding) to
    list every frame's presentation time; ``reader[k]`` decodes forward when k follows the
    last frame read, else seeks to the keyframe before frame k and decodes up to it. Frames
    are converted to RGB by FFmpeg and to grey by ``to_grey`` (the same luminance as the
    OpenCV path)."""

    def __init__(self, path):
        try:
            import av
        except ImportError:                                       # pragma: no cover
            raise InputError("reader", "pyav", "an installed PyAV (pip install av)") from None
        self._path = str(path)
        try:
            self._c = av.open(self._path)
        except Exception as e:
            raise InputError("video", self._path, "a movie file FFmpeg can open", str(e)) from None
        if not self._c.streams.video:
            raise InputError("video", self._path, "a file with a video stream")
        st = self._c.streams.video[0]
        pts = sorted(p.pts for p in self._c.demux(st) if p.pts is not None and p.size)
        self._pts = np.asarray(pts, dtype=np.int64)
        self._index = {int(t): i for i, t in enumerate(self._pts)}
        rate = st.average_rate or st.guessed_rate
        fps = float(rate) if rate else None
        self._st = st
        self._gen = None
        self._next = None
        self.meta = dict(kind="movie", reader="pyav", path=self._path, fps=fps, bit_depth=8,
                         container_bits=8, width=int(st.codec_context.width),
                         height=int(st.codec_context.height), n_frames=int(len(self._pts)),
                         dtype="uint8", codec=st.codec_context.name)

    def _restart(self, k):
        self._c.seek(int(self._pts[k]), stream=self._st, backward=True, any_frame=False)
        self._gen = self._c.decode(self._st)

    def _read(self, k):
        if self._gen is None or k != self._next:
            self._restart(k)
        target = int(self._pts[k])
        for fr in self._gen:
            if fr.pts is None or fr.pts < target:
                continue
            if fr.pts > target:                  # seek overshot (no keyframe before k)
                break
            self._next = k + 1
            return to_grey(fr.to_ndarray(format="rgb24"))
        if k > 0 and self._restart_from_start(k):
            return self._read(k)
        raise IndexError(f"frame {k} could not be decoded from {self._path}")

    def _restart_from_start(self, k):
        # a stream whose first keyframe is late: decode from the start instead of seeking
        if getattr(self, "_from_start", False):
            return False
        self._from_start = True
        self._c.seek(0, stream=self._st)
        self._gen = self._c.decode(self._st)
        self._next = k
        return True

    def close(self):
        if self._c is not None:
            self._c.close()
            self._c = None


class TiffReader(VideoReader):
    """Multipage TIFF: a memory map of the whole stack when the data are contiguous."""

    def __init__(self, path):
        import tifffile
        self._path = str(path)
        self._tf = tifffile.TiffFile(self._path)
        pages = self._tf.pages
        n = len(pages)
        p0 = pages[0]
        self._mm = None
        try:
            mm = tifffile.memmap(self._path, mode="r")
            if mm.ndim == 2:
                mm = mm[None]
            if mm.shape[0] == n or n == 1:
                self._mm = mm
                n = mm.shape[0]
        except Exception:  # compressed / non-contiguous: page by page
            self._mm = None
        shape = p0.shape
        h, w = int(shape[0]), int(shape[1])
        dtype = np.dtype(p0.dtype)
        fps = None
        ij = self._tf.imagej_metadata or {}
        if ij.get("finterval"):
            fps = 1.0 / float(ij["finterval"])
        elif ij.get("fps"):
            fps = float(ij["fps"])
        bits = int(getattr(p0, "bitspersample", dtype.itemsize * 8))
        self.meta = dict(kind="tiff", path=self._path, fps=fps, bit_depth=bits,
                         container_bits=dtype.itemsize * 8, width=w, height=h, n_frames=n,
                         dtype=str(dtype), memmap=self._mm is not None)

    def _read(self, k):
        if self._mm is not None:
            return to_grey(np.asarray(self._mm[k]))
        return to_grey(self._tf.pages[k].asarray())

    def close(self):
        self._mm = None
        if self._tf is not None:
            self._tf.close()
            self._tf = None


def _natural_key(name: str):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


class FolderReader(VideoReader):
    """A folder of images (PNG/TIFF/JPEG/BMP), natural sort order, one frame per file."""

    def __init__(self, path, pattern_ext=None):
        from PIL import Image
        self._Image = Image
        self._path = str(path)
        exts = pattern_ext or IMAGE_EXT
        files = sorted((f for f in os.listdir(self._path)
                        if Path(f).suffix.lower() in exts), key=_natural_key)
        if not files:
            raise InputError("video", self._path, f"a folder holding images ({sorted(exts)})",
                             "no image found")
        self.files = [os.path.join(self._path, f) for f in files]
        first = self._load(0)
        bits = first.dtype.itemsize * 8
        self.meta = dict(kind="folder", path=self._path, fps=None, bit_depth=bits,
                         container_bits=bits, width=int(first.shape[1]),
                         height=int(first.shape[0]), n_frames=len(files), dtype=str(first.dtype))

    def _load(self, k):
        with self._Image.open(self.files[k]) as im:
            if im.mode in ("I;16", "I;16B", "I;16L"):
                a = np.array(im, dtype=np.uint16)
            elif im.mode in ("P", "LA", "PA", "CMYK", "YCbCr", "HSV"):
                a = np.array(im.convert("RGBA"))
            else:
                a = np.array(im)
        if a.dtype == bool:
            a = a.astype(np.uint8) * 255
        return to_grey(a)

    def _read(self, k):
        a = self._load(k)
        if a.shape != (self.meta["height"], self.meta["width"]):
            raise InputError(f"frame {k} shape", a.shape,
                             f"({self.meta['height']}, {self.meta['width']}) as frame 0",
                             self.files[k])
        return a


def open_video(path, fps: float | None = None, reader: str = "opencv") -> VideoReader:
    """Open a video by extension (.cihx/.cih/.mraw, .avi/.mp4/..., .tif/.tiff) or a folder.

    ``fps`` overrides (or supplies) the frame rate in ``meta``; ``reader`` chooses the movie
    decoder ("opencv" or "pyav"; other formats have one reader each).
    """
    if reader not in ("opencv", "pyav"):
        raise InputError("reader", reader, "'opencv' or 'pyav'")
    p = Path(path)
    if not p.exists():
        raise InputError("video", str(path), "an existing file or folder")
    ext = p.suffix.lower()
    if not p.is_dir() and ext not in PHOTRON_EXT | MOVIE_EXT | TIFF_EXT:
        raise InputError("video", str(path), "a folder of images or a file ending in "
                         + ", ".join(sorted(PHOTRON_EXT | MOVIE_EXT | TIFF_EXT)))
    try:
        if p.is_dir():
            r = FolderReader(p)
        elif ext in PHOTRON_EXT:
            r = PhotronReader(p)
        elif ext in MOVIE_EXT:
            r = PyAVReader(p) if reader == "pyav" else MovieReader(p)
        else:
            r = TiffReader(p)
    except InputError:
        raise
    except Exception as exc:   # noqa: BLE001 - any reader's failure on a corrupt file
        raise InputError("video", str(path), "a readable video (Photron CIHX/CIH+MRAW, "
                         "AVI/MP4, TIFF or a folder of images)",
                         f"{type(exc).__name__}: {exc}") from None
    if fps is not None:
        r.meta["fps"] = float(fps)
    return r
