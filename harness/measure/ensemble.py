"""Independent realizations of one state point: the spread one record's interval cannot see.

A run's 95 % interval (``top_layer.fit_response``: noise floor at unforced probes, the
residual's band spectrum, a moving-block bootstrap over time) sees the noise inside its record.
It cannot see what changes from one realization to the next over times longer than the record
(a slow collective mode, a drift of the flow state), nor the error of its own noise estimate
from a few probes. Two realizations of one state point (other seeds, or other decks: round-off
makes a new trajectory) measure that directly:

    z = (x_1 - x_2) / sqrt(s_1^2 + s_2^2),   s = half-width / 1.96,

is N(0, 1) if the intervals are right. The **Birge factor** k = sqrt(sum z^2 / n) over n pairs
is the factor the intervals are short by (chi^2 with n degrees of freedom tests k = 1). The
ensemble term widens each interval by k where k > 1 (each side: half -> k * half): the missing
noise is taken to scale with the noise the record sees, which it does across slab lengths and
record lengths when its origin is the same spectrum read too low.

One rule for the drum and the layer (:func:`ensemble_factors`): per frequency where it has
``min_pairs`` pairs or more, else one factor pooled over all the pairs. How well the widened
intervals cover is checked by leaving each pair out of its own factor (:func:`leave_one_out`):
the factor of the other pairs applied to it (a factor fitted to a pair covers it by
construction). ``tests/measure/test_ensemble.py`` checks the coverage on synthetic
realizations with a shared slow term of known size.
"""
from __future__ import annotations

import math

import numpy as np

Z95 = 1.959963984540054


def pair_z(x1: float, half1: float, x2: float, half2: float, z: float = Z95) -> float:
    """(x1 - x2) / sqrt(s1^2 + s2^2) with s = half / z."""
    return (x1 - x2) / math.hypot(half1 / z, half2 / z)


def birge(zs) -> dict:
    """Birge factor k = sqrt(sum z^2 / n) of pair z values, its chi^2 test of k = 1 and the
    number of |z| beyond the 95 % quantile."""
    from scipy import stats
    zs = np.asarray([z for z in zs if np.isfinite(z)], float)
    n = int(zs.size)
    if n == 0:
        return {"n_pairs": 0, "k": None, "chi2": None, "p_value": None, "outside_95": 0}
    chi2 = float(np.sum(zs ** 2))
    return {"n_pairs": n, "k": math.sqrt(chi2 / n), "chi2": chi2,
            "p_value": float(stats.chi2.sf(chi2, n)), "outside_95": int(np.sum(np.abs(zs) > Z95))}


def ensemble_factors(pairs, key: str = "f", min_pairs: int = 3) -> dict:
    """Per ``key`` value (e.g. each forced frequency): the ensemble factor max(1, k).

    ``pairs``: dicts with ``key`` and ``z``. Where a value has ``min_pairs`` pairs or more, its
    own Birge factor; else the one pooled over all pairs (``scope`` says which). Returns
    {value: {"factor", "scope", "k", "n_pairs", "chi2", "p_value", "outside_95"}}."""
    pooled = birge([p["z"] for p in pairs])
    out = {}
    for v in sorted({p[key] for p in pairs}):
        own = birge([p["z"] for p in pairs if p[key] == v])
        b, scope = (own, "own") if own["n_pairs"] >= min_pairs else (pooled, "pooled")
        out[v] = {**b, "factor": max(1.0, b["k"] or 1.0), "scope": scope}
    return out


def leave_one_out(pairs, key: str = "f", min_pairs: int = 3) -> dict:
    """Coverage of the widened intervals with each pair left out of its own factor: the pair's
    z divided by the factor :func:`ensemble_factors` gives from the other pairs.
    Returns {"n_pairs", "outside_95_before", "outside_95_after", "rms_z_before", "rms_z_after"}."""
    zs, za = [], []
    for i, p in enumerate(pairs):
        rest = pairs[:i] + pairs[i + 1:]
        fac = ensemble_factors(rest, key, min_pairs).get(p[key])
        if fac is None:                 # its value has no other pair: the pooled rest
            b = birge([q["z"] for q in rest])
            k = max(1.0, b["k"] or 1.0)
        else:
            k = fac["factor"]
        zs.append(p["z"])
        za.append(p["z"] / k)
    zs, za = np.asarray(zs, float), np.asarray(za, float)
    if not zs.size:
        return {"n_pairs": 0}
    return {"n_pairs": int(zs.size),
            "outside_95_before": int(np.sum(np.abs(zs) > Z95)),
            "outside_95_after": int(np.sum(np.abs(za) > Z95)),
            "rms_z_before": float(np.sqrt(np.mean(zs ** 2))),
            "rms_z_after": float(np.sqrt(np.mean(za ** 2)))}


def widen(x: float, lo: float, hi: float, factor: float) -> tuple[float, float]:
    """The interval [lo, hi] around x with each side's half-width times ``factor``."""
    return x - factor * (x - lo), x + factor * (hi - x)
