"""``drumrheo bench coarse``: the cross-section coarse-graining, banded against dense.

One synthetic drum dump (N grains of d = 2 mm, uniform in the half-disc of a 5 cm drum, random
velocities; the cost depends on N and the grid only), the fields of
``harness.measure.coarse_yz`` on the grid the drum reports use (cell d/2 over the diameter,
the Gaussian of width d/2): the banded implementation and the dense reference timed side by
side in one run, interleaved, medians of the repeats, their ratio, and the largest relative
difference of every field (accuracy beside speed). Report: ``OUT/bench_coarse.json`` and
``BENCH_COARSE.md``.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from continuum.tools.io import atomic_write_text, write_json


def synthetic_dump(n: int, R: float = 0.05, d: float = 0.002, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    r = R * np.sqrt(rng.uniform(0, 1, 4 * n))
    a = rng.uniform(np.pi, 2 * np.pi, 4 * n)                   # the lower half-disc
    keep = r < R - 0.5 * d
    y, z = (r * np.cos(a))[keep][:n], (r * np.sin(a))[keep][:n]
    pos = np.column_stack([rng.uniform(0, 0.016, y.size), y, z])
    return {"pos": pos, "vel": rng.normal(0, 0.1, (y.size, 3)), "radius": np.full(y.size, d / 2)}


def bench_coarse(out_dir="runs/bench/coarse", grains=(2000, 4500, 9000), repeats: int = 5,
                 R: float = 0.05, d: float = 0.002) -> dict:
    from harness.measure.coarse import Gaussian
    from harness.measure.coarse_yz import snapshot_fields_yz, snapshot_fields_yz_dense
    kern = Gaussian(0.5 * d)
    h = 0.5 * d
    grid = np.arange(-R, R + 0.5 * h, h)
    cases = []
    for n in grains:
        dmp = synthetic_dump(int(n), R, d)
        args = (kern, grid, dmp["pos"], dmp["vel"], dmp["radius"], 2500.0, 0.016)
        snapshot_fields_yz(*args), snapshot_fields_yz_dense(*args)        # warm-up (BLAS threads)
        t_b, t_d = [], []
        for _ in range(int(repeats)):                   # interleaved: the same machine state
            t0 = time.perf_counter()
            a = snapshot_fields_yz(*args)
            t_b.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            b = snapshot_fields_yz_dense(*args)
            t_d.append(time.perf_counter() - t0)
        diff = 0.0
        for k in ("rho", "phi", "p"):
            diff = max(diff, float(np.max(np.abs(a[k] - b[k])) / np.max(np.abs(b[k]))))
        for c in a["K"]:
            diff = max(diff, float(np.max(np.abs(a["K"][c] - b["K"][c])) /
                                   np.max(np.abs(b["K"][c]))))
        mb, md = float(np.median(t_b)), float(np.median(t_d))
        cases.append({"grains": int(dmp["pos"].shape[0]), "grid": [grid.size, grid.size],
                      "banded_ms": 1e3 * mb, "dense_ms": 1e3 * md, "speedup": md / mb,
                      "banded_dumps_per_s": 1.0 / mb, "max_rel_difference": diff})
    rep = {"what": "cross-section fields of one dump: banded (bincount) vs dense (matmul)",
           "kernel": kern.describe(), "cell": h, "repeats": int(repeats), "cases": cases,
           "load_average": list(os.getloadavg()), "cpus": os.cpu_count()}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "bench_coarse.json", rep)
    lines = ["# drumrheo bench coarse", "",
             f"One synthetic drum dump, grid {grid.size} x {grid.size} (cell d/2), Gaussian "
             f"w = d/2; medians of {repeats} interleaved repeats; load average "
             f"{', '.join(f'{x:.1f}' for x in rep['load_average'])} on {rep['cpus']} CPUs.", "",
             "| grains | banded [ms] | dense [ms] | speed-up | dumps/s (banded) | max rel. difference |",
             "|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {c['grains']} | {c['banded_ms']:.1f} | {c['dense_ms']:.1f} | {c['speedup']:.1f} | "
              f"{c['banded_dumps_per_s']:.0f} | {c['max_rel_difference']:.1e} |" for c in cases]
    atomic_write_text(out / "BENCH_COARSE.md", "\n".join(lines) + "\n")
    rep["report"] = str(out / "BENCH_COARSE.md")
    return rep
