"""The superposed-frequency designs of the drum campaign (issue 13), printed as TOML.

    python dem_inputs/campaigns/drum-dphi/design.py 12 0.025   # T = 12 s, V = 25 mm/s

Frequencies f = k/T (whole periods in the record T) near 0.5, 0.8, 1.3, 2, 2.9, 4 Hz, with no
k equal to 2k_i, 3k_i, k_i +- k_j or k_i + k_j - k_l of the others (so the second and third
order responses of a weakly nonlinear flow fall on unforced k, which are then noise probes),
and forced k at least 2 apart. Equal velocity amplitudes V (the noise floor of the drum's
surface is about flat over 1-4 Hz: harness/dem/DEM.md, "The demo case"); Schroeder phases
-pi k (k - 1) / N keep the peak drive velocity low (a crest factor near sqrt(2)).
"""
from __future__ import annotations

import itertools
import math
import sys

TARGETS = (0.5, 0.8, 1.3, 2.0, 2.9, 4.0)


def design(T: float, targets=TARGETS, min_gap: int = 2):
    best = None
    cands = [range(max(2, int(t * T * 0.75)), int(t * T * 1.3) + 1) for t in targets]
    for ks in itertools.product(*cands):
        if len(set(ks)) < len(ks) or min(b - a for a, b in zip(ks, ks[1:])) < min_gap:
            continue
        bad = {2 * a for a in ks} | {3 * a for a in ks}
        bad |= {a + b for a in ks for b in ks if a != b} | {abs(a - b) for a in ks for b in ks}
        bad |= {a + b - c for a in ks for b in ks for c in ks if len({a, b, c}) == 3}
        if set(ks) & bad:
            continue
        err = sum(abs(math.log(k / T / t)) for k, t in zip(ks, targets))
        if best is None or err < best[0]:
            best = (err, ks)
    return None if best is None else best[1]


def components(T: float, V: float):
    ks = design(T)
    n = len(ks)
    out = []
    for i, k in enumerate(ks, start=1):
        f = k / T
        A = V / (2 * math.pi * f)
        ph = (-math.pi * i * (i - 1) / n) % (2 * math.pi)
        out.append((k, f, A, ph))
    return out


if __name__ == "__main__":
    T, V = float(sys.argv[1]), float(sys.argv[2])
    for k, f, A, ph in components(T, V):
        print(f"[[forcing.components]]   # k = {k}: {f:.6g} Hz, V = {V * 1e3:g} mm/s, "
              f"{A * (2 * math.pi * f) ** 2 / 9.81:.4f} g")
        print(f"frequency = {f:.10g}\namplitude = {A:.6e}\nphase = {ph:.6f}\n")
