"""Linking features into tracks: trackpy.link with a drift predictor for the downhill flow.

``link(features, search_range, memory=0, drift=(0, v))`` returns the features with a
``particle`` column (ids >= 0), frames in order. The predictor is trackpy's
``predict.DriftPredict``: the next position is the last one plus the mean frame-to-frame
displacement of all particles linked in the previous pair of frames (the downhill drift
plus the common oscillation), started from ``drift`` = (dx, dy) px/frame for the first
pair. ``predictor="none"`` links without prediction (trackpy.link as is).
"""
from __future__ import annotations

import numpy as np

from continuum.errors import InputError, check_range


def link(features, search_range: float, memory: int = 0, drift=(0.0, 0.0),
         predictor: str = "drift", adaptive_stop=None, adaptive_step: float = 0.95,
         progress: bool = False):
    import logging
    import pandas as pd
    import trackpy as tp
    check_range("search_range", search_range, 0, None, unit="px")
    if int(memory) != memory or memory < 0:
        raise InputError("memory", memory, "an integer >= 0 [frames]")
    if predictor not in ("drift", "none"):
        raise InputError("predictor", predictor, "'drift' or 'none'")
    for c in ("frame", "x", "y"):
        if c not in features.columns:
            raise InputError(f"features.{c}", "missing", "columns frame, x, y")
    if not progress:
        tp.quiet()
    else:
        logging.getLogger("trackpy").setLevel(logging.INFO)
    f = features.drop(columns=["particle"], errors="ignore")
    f = f.sort_values("frame", kind="stable").reset_index(drop=True)
    if len(f) == 0:
        out = f.copy()
        out["particle"] = np.zeros(0, np.int64)
        return out
    kw = dict(memory=int(memory))
    if adaptive_stop is not None:
        kw.update(adaptive_stop=float(adaptive_stop), adaptive_step=float(adaptive_step))
    if predictor == "drift":
        dx, dy = (float(v) for v in drift)
        pred = tp.predict.DriftPredict(initial_guess=[dy, dx], pos_columns=["y", "x"])
        out = pred.link_df(f, float(search_range), pos_columns=["y", "x"], **kw)
        out = pd.DataFrame(out)
    else:
        out = tp.link(f, float(search_range), pos_columns=["y", "x"], **kw)
    out["particle"] = out["particle"].astype(np.int64)
    return out.sort_values(["frame", "particle"], kind="stable").reset_index(drop=True)
