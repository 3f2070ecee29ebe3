"""Saving figures: one atomic PNG writer for every layer (continuum and harness).

The figure is written to a hidden temporary name in the target folder, then renamed, so a
half-written PNG never looks complete. The figure is closed afterwards.
"""
from __future__ import annotations

import os
from pathlib import Path


def save_png(fig, path, dpi: int = 110) -> Path:
    import matplotlib.pyplot as plt
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.png")
    try:
        fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)
    os.replace(tmp, path)
    return path
