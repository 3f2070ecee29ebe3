"""``compare --material``: the Bagnold reference of the comparison uses the material file's law
and phi (closed form: u_top = (2/3) C h^{3/2}, C = I* sqrt(phi g cos theta) / d)."""
from __future__ import annotations

import math

import pytest

from harness.rheology import fit as rheology
from harness.report.compare import continuum_prediction


def test_bagnold_reference_uses_the_material_law(tmp_path):
    material = pytest.importorskip("continuum.material")
    law = {"mu_s": 0.36, "mu_2": 0.75, "I0": 0.5, "phi": 0.57, "mu_s_ci": [0.35, 0.37],
           "mu_2_ci": [0.7, 0.8], "I0_ci": [0.4, 0.6], "phi_ci": [0.56, 0.58],
           "phi_max": 0.57, "b": 0.0, "bootstrap": {"mu_s": [0.36, 0.37], "mu_2": [0.75, 0.74],
                                                      "I0": [0.5, 0.52], "phi": [0.57, 0.571]}}
    p = rheology.write_material(tmp_path / "m.toml", rheology.material_document(
        law, 0.002, 2500.0, "m", {"command": "test"}))
    m = material.load_material(p)
    theta, h, d = math.radians(26.0), 0.02, 0.002
    out = continuum_prediction(0.3, theta, [1.0, 2.0], d=d, h=h, material=m)
    t = math.tan(theta)
    i_star = law["I0"] * (t - law["mu_s"]) / (law["mu_2"] - t)
    C = i_star * math.sqrt(law["phi"] * 9.81 * math.cos(theta)) / d
    assert out["bagnold"]["u_top"] == pytest.approx(2 / 3 * C * h ** 1.5, rel=1e-9)
    assert out["phi"] == pytest.approx(0.57)
    default = continuum_prediction(0.3, theta, [1.0, 2.0], d=d, h=h)
    assert default["bagnold"]["u_top"] != pytest.approx(out["bagnold"]["u_top"], rel=0.05)
