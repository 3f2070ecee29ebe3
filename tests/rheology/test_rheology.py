"""mu(I) fit, phi(I), the material file layout and the independence verdicts
(harness.rheology.fit) against synthetic data of a known law."""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from harness.rheology import fit as rheology


def test_fit_recovers_a_known_law_from_noisy_points():
    rng = np.random.default_rng(4)
    I = np.geomspace(0.01, 1.0, 120)
    true = (0.40, 0.70, 0.25)
    mu = rheology.mu_of_I(I, *true) + 0.003 * rng.standard_normal(len(I))
    ms, m2, i0 = rheology.fit_mu_I(I, mu, np.full(len(I), 0.003))
    assert ms == pytest.approx(true[0], abs=0.01)
    assert m2 == pytest.approx(true[1], abs=0.03)
    assert i0 == pytest.approx(true[2], rel=0.2)
    # on a narrow range of I only mu there is pinned, not mu_2 and I0 separately
    sel = (I > 0.1) & (I < 0.2)
    ms2, m22, i02 = rheology.fit_mu_I(I[sel], mu[sel], np.full(sel.sum(), 0.003))
    Im = 0.14
    assert rheology.mu_of_I(Im, ms2, m22, i02) == pytest.approx(rheology.mu_of_I(Im, *true),
                                                                abs=0.003)


def test_fit_refuses_too_few_points():
    from continuum.tools.errors import InputError
    with pytest.raises(InputError, match="points"):
        rheology.fit_mu_I([0.1, 0.2], [0.5, 0.55])


def test_phi_of_I_is_the_least_squares_line():
    I = np.linspace(0.01, 0.5, 30)
    pm, b = rheology.fit_phi_I(I, 0.61 - 0.3 * I)
    assert pm == pytest.approx(0.61, abs=1e-12) and b == pytest.approx(0.3, abs=1e-12)


def test_material_file_has_the_shared_layout(tmp_path):
    law = {"mu_s": 0.41, "mu_2": 0.7, "I0": 0.3, "phi": 0.58, "mu_s_ci": [0.4, 0.42],
           "mu_2_ci": [0.6, 0.9], "I0_ci": [0.1, 0.5], "phi_ci": [0.57, 0.59],
           "phi_max": 0.6, "b": 0.2, "bootstrap": {"mu_s": [0.41, 0.40], "mu_2": [0.7, 0.8],
                                                    "I0": [0.3, 0.35]}}
    doc = rheology.material_document(law, 0.002, 2500.0, "glass-2mm",
                                     {"command": "drumrheo rheology ...", "commit": "abc"})
    p = rheology.write_material(tmp_path / "m.toml", doc)
    t = tomllib.loads(p.read_text())
    assert t["material"] == {"name": "glass-2mm", "d": 0.002, "rho_p": 2500.0}
    assert {k: t["law"][k] for k in ("mu_s", "mu_2", "I0", "phi")} == {
        "mu_s": 0.41, "mu_2": 0.7, "I0": 0.3, "phi": 0.58}
    assert t["law"]["ci95"] == {"mu_s": [0.4, 0.42], "mu_2": [0.6, 0.9], "I0": [0.1, 0.5],
                                "phi": [0.57, 0.59]}
    assert len({len(v) for v in t["law"]["bootstrap"].values()}) == 1
    assert t["phi_of_I"] == {"phi_max": 0.6, "b": 0.2}
    assert t["provenance"]["commit"] == "abc"


def test_independence_verdict_uses_both_errors():
    ref = {"theta_deg": 26.0, "I_bulk": 0.10, "I_bulk_err": 0.002,
           "stress_ratio_bulk": 0.488, "stress_ratio_bulk_err": 0.003,
           "phi_bulk": 0.58, "phi_bulk_err": 0.001}
    near = dict(ref, I_bulk=0.104)               # 0.004 < 1.96 * sqrt(2) * 0.002 = 0.0055
    far = dict(ref, I_bulk=0.110)
    rows = rheology.independence(ref, {"near": near, "far": far})
    assert rows[0]["I_bulk_within_ci"] and not rows[1]["I_bulk_within_ci"]
    assert rows[0]["I_bulk_diff_ci95"] == pytest.approx(1.96 * math.sqrt(2) * 0.002)


def test_law_band_check_against_the_closed_form_law():
    """A point on the law is inside its band; a point moved along I (the stiffer grains'
    signature: the same mu at a smaller I) by more than the band is outside. The band is the
    bootstrap laws' spread at that I (closed-form mu(I) of each replicate)."""
    rng = np.random.default_rng(3)
    law = {"mu_s": 0.30, "mu_2": 0.70, "I0": 0.60,
           "bootstrap": {"mu_s": list(0.30 + 0.005 * rng.standard_normal(200)),
                         "mu_2": list(0.70 + 0.005 * rng.standard_normal(200)),
                         "I0": list(0.60 + 0.01 * rng.standard_normal(200))}}
    I = 0.3
    mu = float(rheology.mu_of_I(I, 0.30, 0.70, 0.60))          # 0.4333
    on = rheology.law_band_check(law, {"I_bulk": I, "stress_ratio_bulk": mu,
                                       "stress_ratio_bulk_err": 0.001})
    assert on["within_law_band"] and abs(on["mu_minus_law"]) < 1e-12
    lo, hi = on["mu_law_band95"]
    assert lo < mu < hi and hi - lo < 0.02
    # the same mu at I 20 % lower: mu_law there is 0.4074, 0.026 below: outside
    off = rheology.law_band_check(law, {"I_bulk": 0.8 * I, "stress_ratio_bulk": mu,
                                        "stress_ratio_bulk_err": 0.001})
    assert not off["within_law_band"]
    assert off["mu_minus_law"] == pytest.approx(mu - float(rheology.mu_of_I(0.24, 0.3, 0.7, 0.6)))


def test_stiffness_series_recovers_the_closed_form_stiff_limit():
    """I(E) = I_inf + c E^-p on E0, 4 E0, 16 E0: Richardson's estimate gives p and I_inf back
    exactly; a step larger than its interval is flagged, a small one is not."""
    I_inf, c, p = 0.26, 0.0484 * 5e6 ** 0.4, 0.4
    pts = [{"E": E, "I_bulk": I_inf + c * E ** -p, "I_bulk_err": 0.0015}
           for E in (8e7, 5e6, 2e7)]                         # any order
    s = rheology.stiffness_series(pts)
    assert s["E"] == [5e6, 2e7, 8e7]
    assert s["order_p"] == pytest.approx(p, rel=1e-9)
    assert s["I_stiff_limit"] == pytest.approx(I_inf, rel=1e-9)
    d1, d2 = (st["I_diff"] for st in s["steps"])
    assert d1 == pytest.approx(-0.0484 * (1 - 4 ** -p), rel=1e-9)       # -0.0206
    assert d2 == pytest.approx(-0.0484 * (4 ** -p - 16 ** -p), rel=1e-9)   # -0.0118
    assert not s["steps"][0]["within_ci"]                    # 0.0206 > 1.96 sqrt(2) 0.0015
    assert not s["steps"][1]["within_ci"]                    # 0.0118 > 0.0042
    # the stiffest point 10x less certain: its step (0.0118) is inside 1.96 sqrt(0.0015^2 +
    # 0.01^2) = 0.0198, and only that step's interval widens
    loose = rheology.stiffness_series([dict(q, I_bulk_err=0.01) if q["E"] == 8e7 else q
                                       for q in pts])
    assert [st["within_ci"] for st in loose["steps"]] == [False, True]
    assert loose["steps"][1]["I_diff_ci95"] == pytest.approx(1.96 * math.hypot(0.0015, 0.01))
    # not converging (the second step larger): no extrapolation
    bad = [dict(pts[0]), dict(pts[1]), dict(pts[2], I_bulk=pts[2]["I_bulk"] + 0.05)]
    assert rheology.stiffness_series(bad)["I_stiff_limit"] is None
