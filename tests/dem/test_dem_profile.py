"""bench dem --profile: the engine-log parser on hand-written logs, the chute reference on the
real engine against an independent count of its neighbours and contacts, and every variant's
deck edits against the current templates."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from harness.bench import dem_profile as dp
from harness.dem import deck
from harness.dem.spec import load_spec

EX = Path(__file__).resolve().parents[2] / "dem_inputs" / "examples"

LIGGGHTS_LOG = """run 2000
Loop time of 2.5 on 1 procs for 2000 steps with 4000 atoms, finish time x

Pair  time (%) = 2.0 (80.0)
Neigh time (%) = 0.1 (4.0)
Comm  time (%) = 0.05 (2.0)
Outpt time (%) = 0.05 (2.0)
Other time (%) = 0.3 (12.0)

Total # of neighbors = 32000
Ave neighs/atom = 8
Neighbor list builds = 19
Dangerous builds = 0
run 0
Loop time of 0.0 on 1 procs for 0 steps with 4000 atoms, finish time x
Ave neighs/atom = 7.5
"""

LAMMPS_LOG = """Loop time of 1.0 on 1 procs for 1000 steps with 5000 atoms

Section |  min time  |  avg time  |  max time  |%varavg| %total
---------------------------------------------------------------
Pair    | 0.8        | 0.8        | 0.8        |   0.0 | 80.00
Neigh   | 0.05       | 0.05       | 0.05       |   0.0 |  5.00
Comm    | 0.05       | 0.05       | 0.05       |   0.0 |  5.00
Output  | 0          | 0          | 0          |   0.0 |  0.00
Modify  | 0.07       | 0.07       | 0.07       |   0.0 |  7.00
Other   |            | 0.03       |            |       |  3.00

Ave neighs/atom = 6
Neighbor list builds = 10
Dangerous builds = 0
"""


def test_parse_liggghts_log_by_hand():
    b = dp.parse_log(LIGGGHTS_LOG)
    assert [x.steps for x in b] == [2000, 0]
    f = dp.timed_figures(b)
    assert f["grain_steps_per_s"] == pytest.approx(4000 * 2000 / 2.5)
    assert f["us_per_grain_step"] == pytest.approx(1e6 * 2.5 / (4000 * 2000))
    assert f["pair_fraction"] == pytest.approx(0.8)
    assert f["fractions"]["output"] == pytest.approx(0.02)        # "Outpt" in LIGGGHTS 3.8
    assert sum(f["fractions"].values()) == pytest.approx(1.0)
    assert f["neighbors_per_grain"] == 8.0 and f["neighbor_builds"] == 19


def test_parse_lammps_table_by_hand():
    f = dp.timed_figures(dp.parse_log(LAMMPS_LOG))
    assert f["fractions"]["modify"] == pytest.approx(0.07)
    assert f["fractions"]["other"] == pytest.approx(0.03)
    assert sum(f["fractions"].values()) == pytest.approx(1.0)
    assert f["neighbors_per_grain"] == 6.0


def test_a_log_without_a_timed_run_is_refused():
    with pytest.raises(RuntimeError, match="no timed run"):
        dp.timed_figures(dp.parse_log("Loop time of 0 on 1 procs for 0 steps with 5 atoms\n"))


def test_chute_header_maps_in_chute_to_si_units():
    h = dp.chute_header(d=0.002, rho=2500.0, g=9.81)
    m = 2500.0 * np.pi * 0.002 ** 3 / 6
    t0 = np.sqrt(0.002 / 9.81)
    # in.chute (LJ, d = m = g = 1): k_n 2e5, gamma_n 50, dt 1e-4, skin 0.1
    assert h["kn"] / (m * 9.81 / 0.002) == pytest.approx(2e5)
    assert h["gn"] * t0 == pytest.approx(50.0)
    assert h["dt"] / t0 == pytest.approx(1e-4)
    assert h["skin"] == pytest.approx(0.1 * 0.002)
    assert np.degrees(np.arctan2(h["gx"], -h["gz"])) == pytest.approx(26.0)


def _pairs(a, box, cut_extra: float, periodic: bool):
    """Pairs (i < j) closer than r_i + r_j + cut_extra, minimum image in x, y if periodic."""
    x = a[:, 3:6]
    d = x[:, None, :] - x[None, :, :]
    if periodic:
        L = box[:2, 1] - box[:2, 0]
        d[..., :2] -= L * np.round(d[..., :2] / L)
    r = np.sqrt((d ** 2).sum(-1))
    rs = a[:, 2][:, None] + a[:, 2][None, :]
    m = np.triu(r < rs + cut_extra, 1)
    both_base = (a[:, 1][:, None] == 2) & (a[:, 1][None, :] == 2)
    return m & ~both_base


@pytest.mark.engine
def test_chute_reference_neighbours_and_contacts_against_a_direct_count(tmp_path):
    from harness.dem.engine import Engine
    fig = dp.run_chute(Engine.find(), tmp_path / "chute", cells=(4, 3, 4), settle=20000,
                       steps=1000)
    box, a = dp.read_text_dump(tmp_path / "chute" / "final.dump")
    n = len(a)
    assert fig["grains"] == n and n <= 500
    assert sum(fig["fractions"].values()) == pytest.approx(1.0, abs=0.01)
    skin = dp.chute_header()["skin"]
    # newton off on one rank: a pair across a periodic face is listed from both of its images
    allp = _pairs(a, box, skin, periodic=True).sum()
    direct = _pairs(a, box, skin, periodic=False).sum()
    expected = (direct + 2 * (allp - direct)) / n
    assert fig["final_neighbors_per_grain"] == pytest.approx(expected, rel=1e-3)
    # contacts: the k-d tree count against all pairs by brute force (base-base excluded)
    ov = _pairs(a, box, 0.0, periodic=True).sum()
    assert fig["coordination"] == pytest.approx(2 * ov / n, rel=1e-12)
    assert 1.0 < fig["coordination"] < 8.0


def test_coordination_on_a_hand_built_periodic_chain():
    # four grains of radius 1 in a periodic box of 7.9: 0-1, 1-2, 2-3 touch at 1.9; 3-0 across
    # the face at 2.2 (no contact); a fifth grain far above touches nothing
    x = np.array([[0.1, 0, 0], [2.0, 0, 0], [3.9, 0, 0], [5.8, 0, 0], [0.1, 0, 10.0]])
    box = np.array([[0.0, 7.9], [-5, 5], [-5, 20]])
    r = np.ones(5)
    t = np.array([1, 1, 1, 1, 1])
    assert dp.coordination(x, r, t, box, (True, False, False)) == pytest.approx(2 * 3 / 5)
    x[3, 0] = 6.1                   # now 3-0 touch across the face at 1.9, 2-3 part at 2.2
    assert dp.coordination(x, r, t, box, (True, False, False)) == pytest.approx(2 * 3 / 5)
    assert dp.coordination(x, r, t, box, (False, False, False)) == pytest.approx(2 * 2 / 5)
    t[:2] = 2                       # the pair 0-1 excluded as base-base
    assert dp.coordination(x, r, t, box, (True, False, False), exclude_type=2) == pytest.approx(2 * 2 / 5)


@pytest.mark.parametrize("scene", sorted(dp.SCENES))
def test_every_variant_edit_applies_to_the_current_deck(tmp_path, scene):
    fname, changes = dp.SCENES[scene]
    spec = load_spec(EX / fname).replace(**changes)
    text = deck.render_deck(spec, tmp_path / "deck").input.read_text()
    for name, (scenes, ch, edits, physics) in dp.VARIANTS.items():
        if scene not in scenes:
            continue
        out = dp._edit(text, dp.expand_edits(spec, edits), {"omega_R": 1.0})
        assert out != text or not edits, name
        assert physics
        for e in dp.expand_edits(spec, edits):
            if e[0] == "re":
                assert e[2] in out
            elif e[0].startswith("@"):
                assert f"variable {e[0][1:]} equal" in out.split("label body_start")[0]
    # the lookup formulas the variant restores: every slot, every number a variable
    for name, f in dp.LOOKUP_FORMULAS.items():
        assert "v_A8" in f and "v_p1" in f and "step-v_n0" in f, name


def test_hooke_springs_match_the_hertz_tangent_stiffness_and_restitution():
    import math
    spec = load_spec(EX / "drum-dphi-fig2.toml")
    ed = dict((e[0], e[1]) for e in dp.hooke_edits(spec) if e[0] != "re")
    props = ed["pair_style      gran"]
    kn = float(props.split("kn peratomtypepair 3 ")[1].split()[0])
    g = spec.grains
    # Hertz: F = 4/3 E* sqrt(R*) delta^1.5, dF/ddelta = 2 E* sqrt(R* delta)
    Es, Rs, delta = g.youngs_modulus / (2 * (1 - g.poisson ** 2)), g.d_max / 4, 0.005 * g.d_max
    F = lambda x: 4 / 3 * Es * math.sqrt(Rs) * x ** 1.5            # noqa: E731
    assert kn == pytest.approx((F(delta * 1.001) - F(delta * 0.999)) / (0.002 * delta), rel=1e-5)
    # a linear spring-dashpot with this gamma_n rebounds with the spec's restitution
    m = 0.5 * g.density * math.pi * g.d_max ** 3 / 6
    gn = float(props.split("gamman peratomtypepair 3 ")[1].split()[0])
    w0 = math.sqrt(kn / m)
    zeta = gn / (2 * w0)
    assert math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)) == pytest.approx(g.restitution, rel=1e-9)


@pytest.mark.engine
def test_another_build_is_named_by_its_banner_and_checked_before_any_run(tmp_path, capsys,
                                                                         monkeypatch):
    import shutil
    monkeypatch.chdir(tmp_path)
    from harness.cli import main
    from harness.dem.engine import Engine
    exe = shutil.which("liggghts") or "/usr/bin/liggghts"
    assert dp.other_version(Engine.find(exe)).startswith("LIGGGHTS")
    assert main(["bench", "dem", "--profile", "--binary", str(tmp_path / "nope"),
                 "--out", str(tmp_path / "b")]) == 2
    assert "--binary" in capsys.readouterr().err
    assert main(["bench", "dem", "--binary", exe, "--out", str(tmp_path / "b")]) == 2
    assert "only with --profile" in capsys.readouterr().err
    assert not (tmp_path / "b" / "profile").exists()
    assert not (tmp_path / "log.liggghts").exists()           # the banner is read elsewhere
