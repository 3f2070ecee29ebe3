"""Size classes of a binary mixture's tracks (issue 28): the camera sees both sizes, and so do
the tracks (the ``size`` column: DEM tracks write r_px / sqrt 2, trackpy its radius of gyration;
either way proportional to the grain's radius).

A track's size is the median of its features' sizes (one grain, one class for the whole
track). :func:`size_split` puts the threshold in the widest gap of the tracks' log sizes
(a 1 + 2 mm mixture: a factor 2 between the classes, the spread of a class a few per cent), and
refuses when there is no clear gap: no size class is then defined (``None``).
:func:`select_size_class` keeps the tracks of ``small``, ``large`` or ``all``.
"""
from __future__ import annotations

import math

import numpy as np

from continuum.tools.errors import InputError

SIZE_CLASSES = ("all", "small", "large")
MIN_GAP = math.log(1.3)      # the classes must be 30 % apart in size, the widest gap in log size


def track_sizes(features) -> tuple[np.ndarray, np.ndarray]:
    """(particle ids, median size per track) of the linked features (particle >= 0)."""
    f = features[features["particle"] >= 0]
    if "size" not in f or not len(f):
        raise InputError("tracks", "size", "features with a size column (linked tracks)")
    med = f.groupby("particle")["size"].median()
    return med.index.to_numpy(), med.to_numpy(float)


def size_split(sizes) -> float | None:
    """The size between the two classes (geometric midpoint of the widest gap in log size),
    or None when the widest gap is under MIN_GAP (one size, or a spread without classes)."""
    s = np.sort(np.asarray(sizes, float))
    s = s[np.isfinite(s) & (s > 0)]
    if len(s) < 2:
        return None
    ls = np.log(s)
    gaps = np.diff(ls)
    i = int(np.argmax(gaps))
    if gaps[i] < MIN_GAP:
        return None
    return float(math.exp(0.5 * (ls[i] + ls[i + 1])))


def select_size_class(tracks, size_class: str):
    """The tracks of one size class (a new Tracks; ``all``: the tracks as they are), with
    ``meta["size_class"]`` = {"class", "split_px", "n_tracks"}."""
    from dataclasses import replace
    if size_class not in SIZE_CLASSES:
        raise InputError("--size-class", size_class, " | ".join(SIZE_CLASSES))
    if size_class == "all":
        return tracks
    ids, sz = track_sizes(tracks.features)
    split = size_split(sz)
    if split is None:
        raise InputError("--size-class", size_class, "all (these tracks have one size class)",
                         f"the widest gap between track sizes is under {math.exp(MIN_GAP):.2g}x")
    keep = ids[sz < split] if size_class == "small" else ids[sz >= split]
    f = tracks.features
    feats = f[f["particle"].isin(keep)].reset_index(drop=True)
    meta = dict(tracks.meta, size_class={"class": size_class, "split_px": split,
                                         "n_tracks": int(len(keep))})
    return replace(tracks, features=feats, meta=meta)
