"""The closed drum (scene.end_caps): a watertight mesh with inward normals, a spec whose
periodic digest does not move, refusals, and on the real engine grains held between the caps
as they rotate and oscillate."""
from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from continuum.tools.errors import InputError
from harness.dem import deck, mesh
from harness.dem.spec import load_spec

EX = Path(__file__).resolve().parents[2] / "dem_inputs" / "examples"


def _capped(**kw):
    return load_spec(EX / "tiny-drum.toml").replace(**{"name": "tiny-drum-capped",
                                                      "scene.end_caps": True,
                                                      "scene.length": 0.016, **kw})


def test_capped_mesh_is_closed_with_inward_normals():
    tris = mesh.drum_triangles(0.03, 0.016, 24, end_caps=True)
    assert len(tris) == 4 * 24
    key = lambda v: tuple(round(c, 12) for c in v)        # noqa: E731
    edges = Counter()
    verts = set()
    for n, (a, b, c) in tris:
        a, b, c = key(a), key(b), key(c)
        verts |= {a, b, c}
        for e in ((a, b), (b, c), (c, a)):
            edges[tuple(sorted(e))] += 1
        # counter-clockwise about the normal, which points to the axis / into the drum
        nn = np.cross(np.subtract(b, a), np.subtract(c, a))
        assert np.dot(nn, n) > 0
        centroid = np.mean([a, b, c], axis=0)
        inward = np.array([0.008, 0.0, 0.0]) - centroid         # toward the drum's centre
        assert np.dot(n, inward) > 0
    assert set(edges.values()) == {2}                          # every edge on two triangles
    assert len(verts) - len(edges) + len(tris) == 2            # Euler: a closed sphere-like surface


def test_periodic_spec_keeps_its_digest_and_deck():
    s = load_spec(EX / "tiny-drum.toml")
    assert "end_caps" not in s.to_toml()
    v = deck.deck_variables(s, {})
    assert (v["xbound"], v["xlo"], v["xhi"]) == ("p", 0.0, s.slab_length)
    assert (v["xins_lo"], v["xins_hi"]) == (0.0, s.slab_length)


def test_capped_box_holds_the_caps_at_their_largest_excursion():
    s = _capped()
    v = deck.deck_variables(s, {})
    reach = sum(abs(A) for A, _, _ in s.forcing.table())
    assert v["xbound"] == "f"
    assert v["xlo"] < -reach and v["xhi"] > s.slab_length + reach
    assert 0.0 < v["xins_lo"] < v["xins_hi"] < s.slab_length


def test_bad_end_caps_and_lammps_are_refused():
    with pytest.raises(InputError) as e:
        load_spec(EX / "tiny-drum.toml").replace(**{"scene.end_caps": "yes"})
    assert e.value.field == "scene.end_caps"
    from harness.dem import lammps
    with pytest.raises(InputError) as e:
        lammps.check_supported(_capped())
    assert e.value.field == "scene.end_caps"


@pytest.mark.engine
def test_grains_stay_between_the_moving_caps(tmp_path):
    from harness.dem.runner import run_spec
    from harness.dem.store import load_results
    spec = _capped(**{"schedule.record": 0.2})
    st = run_spec(spec, tmp_path, name="capped", progress=False)
    assert st["state"] == "done", st.get("error")
    res = load_results(tmp_path / "capped")
    disp = np.asarray(res.drum_displacement)
    assert np.ptp(disp) > 1e-4                                  # the drum did oscillate
    n = None
    for k in range(len(disp)):
        d = res.dump(k)
        x = d["pos"][:, 0] - disp[k]
        r = d["radius"]
        n = len(x)
        # inside the closed drum up to a contact overlap (soft grains: a few % of d)
        assert (x - r).min() > -0.05 * 2 * r.max()
        assert (spec.slab_length - x - r).min() > -0.05 * 2 * r.max()
    assert n == deck.n_grains(spec) and n <= 500
    # the analysis takes a closed drum's top layer from its central half, in the drum's frame
    from harness.campaign import drum as dc
    s = dc.drum_series(tmp_path / "capped", progress=False)
    assert s.meta["x_window_m"] == pytest.approx([0.25 * spec.slab_length, 0.75 * spec.slab_length])
    full = dc.top_layer_means(res, len(s.t), 1.0, False)
    assert 0.3 < np.nanmean(s.n_top) / np.nanmean(full["nt"]) < 0.7
