"""The drumrheo tracks format: surface-grain tracks in trackpy's columns.

One HDF5 file holds what a camera saw, whether the camera is real (video tracker) or
virtual (DEM -> :mod:`harness.tracks.camera`):

* ``/tracks/<col>`` 1-D datasets, trackpy's columns in this order:
  ``frame`` (int64), ``particle`` (int64, -1 = not linked yet), ``x``, ``y``, ``mass``,
  ``size``, ``ecc``, ``signal``, ``raw_mass``, ``ep`` (float64). x, y in pixels; x along the
  drum axis (the oscillation direction), y downhill in the image.
* ``/extra/<col>`` optional further per-feature float/int columns (e.g. the DEM depth or a
  rendered-video truth), same length, loaded after the standard columns.
* ``/drum/frame`` (int64), ``/drum/x_drum`` (float64, px): the drum position per frame.
* root attrs: ``format`` = "drumrheo-tracks", ``format_version`` = 1, ``fps``, ``mm_per_px``,
  ``image_width``, ``image_height`` (px), ``camera`` (JSON), ``source`` (JSON, with ``kind``
  "dem" | "video"), ``t0`` (s: the time of frame 0 on the source's clock; default 0).

Frame k is taken at t = t0 + k / fps. See harness/tracks/TRACKS.md.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from continuum.tools.errors import InputError
from continuum.tools.io import atomic_path, to_json

FORMAT = "drumrheo-tracks"
FORMAT_VERSION = 1
COLUMNS = ("frame", "particle", "x", "y", "mass", "size", "ecc", "signal", "raw_mass", "ep")
INT_COLUMNS = ("frame", "particle")
DRUM_COLUMNS = ("frame", "x_drum")
SOURCE_KINDS = ("dem", "video")
META_REQUIRED = ("fps", "mm_per_px", "image_width", "image_height", "camera", "source")


@dataclass
class Tracks:
    """Features (trackpy columns, px), drum track (frame, x_drum px) and metadata."""
    features: pd.DataFrame
    drum: pd.DataFrame
    meta: dict = field(default_factory=dict)

    # --- convenience --------------------------------------------------------------------
    @property
    def fps(self) -> float:
        return float(self.meta["fps"])

    @property
    def mm_per_px(self) -> float:
        return float(self.meta["mm_per_px"])

    @property
    def t0(self) -> float:
        return float(self.meta.get("t0", 0.0))

    @property
    def n_frames(self) -> int:
        f = np.concatenate([self.features["frame"].to_numpy(), self.drum["frame"].to_numpy()])
        return int(f.max() - f.min() + 1) if f.size else 0

    @property
    def n_tracks(self) -> int:
        p = self.features["particle"].to_numpy()
        return int(np.unique(p[p >= 0]).size)

    def frame_time(self, frame) -> np.ndarray:
        """Time [s] of frame index/indices on the source clock: t0 + frame / fps."""
        return self.t0 + np.asarray(frame, dtype=float) / self.fps

    def validate(self) -> "Tracks":
        self.features = normalise_features(self.features)
        self.drum = normalise_drum(self.drum)
        self.meta = normalise_meta(self.meta)
        return self


def empty_features(n: int = 0) -> pd.DataFrame:
    """A features frame of n rows with the standard columns and dtypes (zeros, particle -1)."""
    data = {c: np.zeros(n, np.int64 if c in INT_COLUMNS else np.float64) for c in COLUMNS}
    data["particle"][:] = -1
    return pd.DataFrame(data)


def normalise_features(df: pd.DataFrame) -> pd.DataFrame:
    """Columns in Contract-B order and dtype; missing optional columns filled with NaN
    (particle with -1); extra columns kept after them. Raises InputError on bad input."""
    if not isinstance(df, pd.DataFrame):
        raise InputError("tracks.features", type(df).__name__, "a pandas DataFrame")
    for c in ("frame", "x", "y"):
        if c not in df.columns:
            raise InputError(f"tracks.features.{c}", "missing",
                             f"columns {list(COLUMNS)} (frame, x, y required)")
    n = len(df)
    out = {}
    for c in COLUMNS:
        if c in df.columns:
            v = df[c].to_numpy()
        elif c == "particle":
            v = np.full(n, -1, np.int64)
        else:
            v = np.full(n, np.nan)
        if c in INT_COLUMNS:
            vf = np.asarray(v, dtype=float)
            if n and (not np.all(np.isfinite(vf)) or np.any(vf != np.round(vf))):
                raise InputError(f"tracks.features.{c}", "non-integer values", "integers")
            v = vf.astype(np.int64)
            if c == "frame" and n and v.min() < 0:
                raise InputError("tracks.features.frame", int(v.min()), "frame >= 0")
            if c == "particle" and n and v.min() < -1:
                raise InputError("tracks.features.particle", int(v.min()),
                                 "particle >= 0, or -1 for unlinked")
        else:
            v = np.asarray(v, dtype=np.float64)
        out[c] = v
    for c in ("x", "y"):
        if n and not np.all(np.isfinite(out[c])):
            raise InputError(f"tracks.features.{c}", "NaN/inf", "finite pixel coordinates")
    for c in df.columns:
        if c not in out:
            out[c] = df[c].to_numpy()
    return pd.DataFrame(out)


def normalise_drum(df) -> pd.DataFrame:
    if df is None:
        df = pd.DataFrame({"frame": np.zeros(0, np.int64), "x_drum": np.zeros(0)})
    if not isinstance(df, pd.DataFrame):
        df = pd.DataFrame(df)
    for c in DRUM_COLUMNS:
        if c not in df.columns:
            raise InputError(f"tracks.drum.{c}", "missing", "columns frame, x_drum")
    fr = np.asarray(df["frame"].to_numpy(), dtype=np.int64)
    xd = np.asarray(df["x_drum"].to_numpy(), dtype=np.float64)
    if xd.size and not np.all(np.isfinite(xd)):
        raise InputError("tracks.drum.x_drum", f"{int((~np.isfinite(xd)).sum())} NaN/inf rows",
                         "finite drum positions (drop the frames where the drum was not seen)")
    if fr.size and np.any(np.diff(fr) <= 0):
        raise InputError("tracks.drum.frame", "not strictly increasing", "increasing frames")
    return pd.DataFrame({"frame": fr, "x_drum": xd})


def normalise_meta(meta: dict) -> dict:
    from continuum.tools.errors import check_range
    m = dict(meta)
    for k in META_REQUIRED:
        if k not in m:
            raise InputError(f"tracks.meta.{k}", "missing", f"keys {list(META_REQUIRED)}")
    m["fps"] = check_range("tracks.meta.fps", m["fps"], 0, None, unit="frames/s")
    m["mm_per_px"] = check_range("tracks.meta.mm_per_px", m["mm_per_px"], 0, None,
                                 unit="mm/px")
    for k in ("image_width", "image_height"):
        v = check_range(f"tracks.meta.{k}", m[k], 0, None, unit="px")
        if v != int(v):
            raise InputError(f"tracks.meta.{k}", m[k], "a positive integer [px]")
        m[k] = int(v)
    m["t0"] = check_range("tracks.meta.t0", m.get("t0", 0.0), unit="s")
    for k in ("camera", "source"):
        if isinstance(m[k], str):
            m[k] = json.loads(m[k])
        if not isinstance(m[k], dict):
            raise InputError(f"tracks.meta.{k}", m[k], "a dict (stored as a JSON string)")
    kind = m["source"].get("kind")
    if kind not in SOURCE_KINDS:
        raise InputError("tracks.meta.source.kind", kind, f"one of {list(SOURCE_KINDS)}")
    return m


# --- HDF5 --------------------------------------------------------------------------------
def write_tracks(path, tracks: Tracks) -> Path:
    """Write ``tracks`` to ``path`` atomically (temp file in the same folder, os.replace)."""
    import h5py
    tracks = Tracks(tracks.features, tracks.drum, tracks.meta).validate()
    path = Path(path)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h:
            h.attrs["format"] = FORMAT
            h.attrs["format_version"] = FORMAT_VERSION
            for k, v in tracks.meta.items():
                if k in ("camera", "source"):
                    h.attrs[k] = to_json(v, sort_keys=True)
                elif isinstance(v, (dict, list, tuple)):
                    h.attrs[k] = to_json(v)
                elif v is None:
                    h.attrs[k] = "null"
                else:
                    h.attrs[k] = v
            g = h.create_group("tracks")
            g.attrs["columns"] = json.dumps(list(COLUMNS))
            feats = tracks.features
            for c in COLUMNS:
                g.create_dataset(c, data=feats[c].to_numpy(), compression="gzip",
                                 compression_opts=4, shuffle=True)
            extra = [c for c in feats.columns if c not in COLUMNS]
            if extra:
                ge = h.create_group("extra")
                ge.attrs["columns"] = json.dumps(extra)
                for c in extra:
                    v = feats[c].to_numpy()
                    if v.dtype.kind not in "biuf":
                        raise InputError(f"tracks.features.{c}", str(v.dtype),
                                         "numeric extra columns only")
                    ge.create_dataset(c, data=v, compression="gzip", compression_opts=4)
            gd = h.create_group("drum")
            gd.create_dataset("frame", data=tracks.drum["frame"].to_numpy())
            gd.create_dataset("x_drum", data=tracks.drum["x_drum"].to_numpy())
    return path


def _check_file(h, path) -> None:
    fmt = h.attrs.get("format")
    if isinstance(fmt, bytes):
        fmt = fmt.decode()
    if fmt != FORMAT:
        raise InputError("tracks file", str(path), f"an HDF5 file with attr format={FORMAT!r}",
                         f"found format={fmt!r}")
    ver = int(h.attrs.get("format_version", -1))
    if ver != FORMAT_VERSION:
        raise InputError("tracks.format_version", ver, f"{FORMAT_VERSION}")


def _open(path):
    """h5py.File(path, "r"), or an InputError naming the file (empty, truncated, not HDF5)."""
    import h5py
    path = Path(path)
    if not path.is_file():
        raise InputError("tracks file", str(path), "an existing drumrheo-tracks HDF5 file")
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise InputError("tracks file", str(path), "a drumrheo-tracks HDF5 file",
                         " ".join(str(exc).split())[:200]) from None


def read_meta(path) -> dict:
    """Only the metadata of a tracks file (cheap)."""
    with _open(path) as h:
        _check_file(h, path)
        return _meta_from_attrs(h.attrs)


def _meta_from_attrs(attrs) -> dict:
    m = {}
    for k, v in attrs.items():
        if k in ("format", "format_version"):
            continue
        if isinstance(v, bytes):
            v = v.decode()
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, str) and (k in ("camera", "source") or v[:1] in "[{"):
            try:
                v = json.loads(v)
            except ValueError:
                if k in ("camera", "source"):
                    raise
        m[k] = v
    return m


def read_tracks(path) -> Tracks:
    """Read a tracks file written by :func:`write_tracks`."""
    path = Path(path)
    with _open(path) as h:
        _check_file(h, path)
        meta = _meta_from_attrs(h.attrs)
        try:
            data = {c: h["tracks"][c][()] for c in COLUMNS}
            if "extra" in h:
                for c in json.loads(h["extra"].attrs["columns"]):
                    data[c] = h["extra"][c][()]
            drum = pd.DataFrame({"frame": h["drum/frame"][()],
                                 "x_drum": h["drum/x_drum"][()]})
        except (KeyError, OSError, ValueError) as exc:
            raise InputError("tracks file", str(path), "groups /tracks (trackpy columns) and "
                             "/drum (frame, x_drum)", " ".join(str(exc).split())[:160]) from None
    feats = pd.DataFrame(data)
    return Tracks(feats, drum, meta).validate()     # what a file says is checked like input


def load_dataframe(path) -> pd.DataFrame:
    """The features as a trackpy-compatible DataFrame (frame, particle, x, y, mass, ...).

    ``df.attrs`` carries the metadata (fps, mm_per_px, ...); the drum track is
    ``df.attrs['drum']`` as a dict of lists. Unlinked files (particle all -1) can be passed
    straight to ``trackpy.link`` after dropping the particle column.
    """
    t = read_tracks(path)
    df = t.features
    df.attrs.update(t.meta)
    df.attrs["drum"] = {"frame": t.drum["frame"].tolist(), "x_drum": t.drum["x_drum"].tolist()}
    return df


def export_csv(tracks: Tracks, out_dir) -> dict:
    """Write ``features.csv``, ``drum.csv`` and ``meta.json`` into ``out_dir`` (atomically,
    each file). Returns {name: path}."""
    if isinstance(tracks, (str, Path)):
        tracks = read_tracks(tracks)
    tracks = Tracks(tracks.features, tracks.drum, tracks.meta).validate()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = dict(tracks.meta)
    meta.update(format=FORMAT, format_version=FORMAT_VERSION)
    paths = {}
    for name, writer in (
            ("features.csv", lambda p: tracks.features.to_csv(p, index=False)),
            ("drum.csv", lambda p: tracks.drum.to_csv(p, index=False)),
            ("meta.json", lambda p: Path(p).write_text(
                to_json(meta, indent=2, sort_keys=True) + "\n"))):
        with atomic_path(out / name) as tmp:
            writer(tmp)
        paths[name] = out / name
    return paths


def read_csv(out_dir) -> Tracks:
    """Inverse of :func:`export_csv`."""
    d = Path(out_dir)
    meta = json.loads((d / "meta.json").read_text())
    meta.pop("format", None)
    meta.pop("format_version", None)
    return Tracks(pd.read_csv(d / "features.csv"), pd.read_csv(d / "drum.csv"),
                  meta).validate()


def make_meta(*, fps: float, mm_per_px: float, image_width: int, image_height: int,
              camera: dict, source: dict, t0: float = 0.0, **extra: Any) -> dict:
    """Build and validate a metadata dict (keyword-only, so nothing is misplaced)."""
    m = dict(fps=fps, mm_per_px=mm_per_px, image_width=image_width,
             image_height=image_height, camera=camera, source=source, t0=t0)
    m.update(extra)
    return normalise_meta(m)
