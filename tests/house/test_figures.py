"""Every committed figure readable at 100 %, as far as a machine can tell: a few panels per
row (width / height <= 4.5) and nothing cut at the canvas' edge (the outer 2 px are
background: labels, legends and notes inside)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
FIGURES = sorted(p for d in ("dem_inputs", "continuum", "harness") for p in (REPO / d).rglob("*.png"))


def test_there_are_committed_figures():
    assert len(FIGURES) > 50


@pytest.mark.parametrize("path", FIGURES, ids=lambda p: str(p.relative_to(REPO)))
def test_a_committed_figure_fits_and_nothing_is_cut_at_its_edge(path):
    from matplotlib.image import imread
    im = imread(path)
    grey = im[..., :3].mean(axis=2) if im.ndim == 3 else im
    h, w = grey.shape
    assert w / h <= 4.5, f"{w} x {h} px: more panels in a row than a reader can take"
    frame = np.concatenate([grey[:2].ravel(), grey[-2:].ravel(), grey[:, :2].ravel(),
                            grey[:, -2:].ravel()])
    assert np.mean(frame < 0.78) <= 0.002, "ink at the canvas' edge: something is cut off"
