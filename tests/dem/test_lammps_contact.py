"""The contact model on both engines, one or two grains (harness.dem.contact_probe).

References: the documented Hertz model with e-damping integrated by an adaptive ODE solver
(restitution and contact duration, pair and wall), and the closed form -(5/7) mu_r g of a
grain rolling against a constant rolling-friction torque mu_r r F_n (cdt). Both engines
must meet the references, so they meet each other.
"""
from __future__ import annotations

import pytest

from harness.dem import contact_probe as cp

pytestmark = pytest.mark.engine

MATS = {"tiny-grain": cp.Material(),                         # 4 mm, e 0.9 (tiny examples)
        "soft-lossy": cp.Material(diameter=0.002, restitution=0.5, rolling=0.3)}


def test_reference_is_the_documented_model():
    # no damping: the Hertz duration 2.87 (m*^2 / (R* E*^2 v))^(1/5) (harness.dem.rayleigh)
    from harness.dem.rayleigh import hertz_time_closed
    m = cp.Material(restitution=1.0)
    ref = cp.hertz_reference(m, 0.5, wall=False)
    th = hertz_time_closed(m.diameter / 2, m.density, m.youngs, m.poisson, 0.5)
    assert ref["e"] == pytest.approx(1.0, abs=1e-9)
    assert ref["t_c"] == pytest.approx(th, rel=2e-3)        # 2.87 is rounded (2.868)
    # with damping, e of this model is the e it was given (velocity independent)
    for e in (0.5, 0.9):
        for v in (0.1, 1.0):
            assert cp.hertz_reference(cp.Material(restitution=e), v, False)["e"] == \
                pytest.approx(e, rel=1e-6)


@pytest.mark.parametrize("engine", ["liggghts", "lammps"])
@pytest.mark.parametrize("mat", list(MATS))
@pytest.mark.parametrize("probe", ["pair", "wall"])
def test_restitution_and_contact_time(engine, mat, probe):
    m = MATS[mat]
    r = cp.run_probe(engine, m, probe, v=0.5)
    ref = r["reference"]
    print(f"{engine} {probe} {mat}: e {r['e']:.6f} (ref {ref['e']:.6f}), t_c {r['t_c']:.4e} s "
          f"(ref {ref['t_c']:.4e} s, dt {r['dt']:.2e} s)")
    assert r["e"] == pytest.approx(ref["e"], rel=2e-3)
    # t_c is counted in steps (400 per contact): one step is 0.25 %
    assert r["t_c"] == pytest.approx(ref["t_c"], rel=6e-3)


@pytest.mark.parametrize("engine", ["liggghts", "lammps"])
@pytest.mark.parametrize("mat", list(MATS))
def test_rolling_friction_deceleration(engine, mat):
    m = MATS[mat]
    r = cp.run_probe(engine, m, "roll", v=0.5)
    print(f"{engine} roll {mat}: deceleration {r['decel']:.5f} m/s^2, closed form "
          f"{r['closed_form']:.5f}")
    assert r["decel"] == pytest.approx(r["closed_form"], rel=5e-3)
