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


@pytest.mark.parametrize("engine", ["liggghts", "lammps"])
def test_oblique_impact_sliding_is_coulomb(engine):
    # v_t > (7/2) mu (1 + e) v_n: the grain slides throughout, v_t' = v_t - mu (1 + e) v_n
    m = MATS["tiny-grain"]
    r = cp.run_probe(engine, m, "oblique", v=0.3, vt=2.0)
    print(f"{engine} oblique sliding: v_t' {r['vt_out']:.6f} m/s, Coulomb "
          f"{r['sliding_closed_form']:.6f}")
    assert r["slides_throughout"]
    # measured: LAMMPS 1.2e-5 relative, LIGGGHTS -6.1e-4 (its cap acts on the spring only)
    assert r["vt_out"] == pytest.approx(r["sliding_closed_form"], rel=2e-3)


def test_oblique_impact_sticking_engines_side_by_side():
    # no closed form while it sticks: the tangential spring and where its cap acts differ;
    # measured 0.2710 (LIGGGHTS) vs 0.2747 m/s (LAMMPS) at v_t = 0.5, v_n = 0.3 m/s
    m = MATS["tiny-grain"]
    a = cp.run_probe("liggghts", m, "oblique", v=0.3, vt=0.5)
    b = cp.run_probe("lammps", m, "oblique", v=0.3, vt=0.5)
    print(f"oblique sticking: v_t' LIGGGHTS {a['vt_out']:.5f}, LAMMPS {b['vt_out']:.5f} m/s "
          f"(Coulomb sliding would give {a['sliding_closed_form']:.5f})")
    assert not a["slides_throughout"]
    assert a["vt_out"] > a["sliding_closed_form"] and b["vt_out"] > b["sliding_closed_form"]
    assert b["vt_out"] == pytest.approx(a["vt_out"], rel=0.03)
