"""Tracks from a tiny real DEM run (LIGGGHTS, dem_inputs/examples/tiny-drum.toml, 202 grains).

References: the spec's own forcing law (amplitude, frequency, phase on the law's clock must be
what the tracks' drum fit returns), the tracks format's column/metadata list, and a second
visibility method: a ray from the camera through each tracked grain's centre must not hit
another grain's sphere in front of it (ray-sphere test, independent of the z-buffer).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.tracks import format as T

pytestmark = pytest.mark.engine

REPO_SPEC = "dem_inputs/examples/tiny-drum.toml"


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory, repo_dir):
    from harness.dem.runner import run_spec
    from harness.dem.spec import load_spec
    runs = tmp_path_factory.mktemp("runs")
    spec = load_spec(repo_dir / REPO_SPEC)
    st = run_spec(spec, runs, progress=False)
    assert st["state"] == "done", st.get("error")
    return spec, runs / st["name"]


def test_tracks_from_tiny_dem_run(tiny_run, tmp_path):
    from harness.tracks import from_dem as dem_tracks
    from harness.measure import phase
    from harness.tracks.camera import Camera
    from harness.dem.store import load_results
    spec, run_dir = tiny_run
    res = load_results(run_dir)
    cam = Camera(mm_per_px=0.2, image_width=36, image_height=256)    # slab 8 mm: 40 px max
    tr = dem_tracks.dem_to_tracks(res, cam, run_path=str(run_dir), progress=False)
    p = T.write_tracks(tmp_path / "t.h5", tr)
    back = T.read_tracks(p)
    f = back.features
    assert list(f.columns[:10]) == list(T.COLUMNS) and len(f) > 1000
    for c in T.COLUMNS:
        assert np.all(np.isfinite(f[c].to_numpy())), c
    m = back.meta
    for k in ("fps", "mm_per_px", "image_width", "image_height", "camera", "source", "t0"):
        assert k in m
    assert m["source"]["kind"] == "dem" and m["camera"]["view"] == "vertical"
    assert m["fps"] == pytest.approx(500.0) and m["flow"]["d"] == pytest.approx(0.004)
    assert 15 < m["flow"]["theta_deg"] < 50 and m["flow"]["h"] > 0
    ids = set(res.dump(0)["id"].tolist())
    assert set(f["particle"].unique()) <= ids
    assert f["signal"].min() >= 0.5 and f["x"].between(-0.5, 35.5).all()
    # drum track = the spec's law on the law's clock
    (A, fq, ph), = spec.forcing.table()
    (r,) = phase.analyse(back, n_boot=100)
    assert r.f == pytest.approx(fq, rel=1e-6)
    assert r.A_drum_m == pytest.approx(A, rel=1e-4)
    assert r.phi_drum == pytest.approx(ph, abs=1e-4)
    assert r.ci_low <= r.phase_lag_rad <= r.ci_high and r.n_tracks > 20
    assert 0 < r.u_top < 1.0
    # second visibility method on a few frames: ray-sphere test of each tracked centre
    frames = back.features.groupby("frame")
    s = cam.mm_per_px * 1e-3
    first = m["source"]["first_dump"]
    stride = m["source"]["dump_stride"]
    L = m["camera"]["period_x_m"]
    agree = total = 0
    for k in (0, 100, 200):
        d = res.dump(first + k * stride)
        pos, rad = d["pos"], d["radius"]
        row = {int(i): n for n, i in enumerate(d["id"])}
        for pid in frames.get_group(k)["particle"]:
            i = row[int(pid)]
            dx = (pos[:, 0] - pos[i, 0] + 0.5 * L) % L - 0.5 * L       # periodic in x
            dy = pos[:, 1] - pos[i, 1]
            rho2 = dx**2 + dy**2
            # sphere j blocks the vertical ray through centre i above it
            top_j = pos[:, 2] + np.sqrt(np.maximum(rad**2 - rho2, 0))
            blocks = (rho2 < rad**2) & (top_j > pos[i, 2] + rad[i]) & (np.arange(len(rad)) != i)
            agree += not blocks.any()
            total += 1
    assert total > 50 and agree / total >= 0.95


def test_tracks_write_the_flow_state_that_continuum_run_reads(tiny_run, tmp_path, capsys):
    """``drumrheo tracks RUN_DIR`` writes RUN_DIR/flow_state.json; ``drumrheo continuum
    periodic --run RUN_DIR`` then takes theta, h, u_top, d from it (its ``source`` names the
    file): the same numbers as the tracks file's own ``flow`` (written elsewhere, so the
    continuum cannot have read them there)."""
    import json
    from harness.cli import main
    _, run_dir = tiny_run
    out = tmp_path / "t.h5"
    assert main(["tracks", str(run_dir), "--out", str(out), "--json"]) == 0
    n_frames = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["n_frames"]
    fs_path = run_dir / "flow_state.json"
    fs = json.loads(fs_path.read_text())
    flow = T.read_tracks(out).meta["flow"]
    assert fs["theta"] == flow["theta"] and fs["h"] == flow["h"] and fs["d"] == flow["d"]
    # u_top: the camera route's, the one compare and phase take (the surface grains' beside it)
    from harness.tracks.flowstate import u_top_from_tracks
    tr = T.read_tracks(out)
    cam = u_top_from_tracks(tr.features, tr.fps, tr.meta)
    assert cam > 0 and fs["u_top_estimator"] == "camera"
    assert fs["u_top"] == pytest.approx(cam, rel=1e-12)
    assert fs["u_top_estimators"]["surface_grains"] == flow["u_top_dem"]
    assert fs["record"]["n_frames"] == n_frames
    assert not list(run_dir.glob(".flow_state.json.tmp*"))            # written atomically
    # an admissible mu(I) law around the measured angle (mu_s < tan theta < mu_2)
    mu = math.tan(flow["theta"])
    rc = main(["continuum", "periodic", "--run", str(run_dir), "--mu-s", f"{0.8 * mu:.6g}",
               "--mu-2", f"{1.5 * mu:.6g}", "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    row = json.loads(cap.out.strip().splitlines()[0])
    assert row["source"]["flow_state"] == str(fs_path)
    assert row["theta_deg"] == pytest.approx(math.degrees(flow["theta"]), rel=1e-12)
    assert row["h"] == pytest.approx(flow["h"], rel=1e-12)
    assert row["d"] == pytest.approx(flow["d"], rel=1e-12)
    assert row["u_top"] == pytest.approx(cam, rel=1e-12)
    assert row["u_top_estimator"] == "camera"
    # the forcing came from the same file, not from a second parse of the spec: it is the
    # spec's (amplitude, frequency, phase) and the continuum names no spec as its source
    from continuum.dem_input import law_from_doc
    from harness.dem.spec import load_spec
    spec_law = law_from_doc(load_spec(run_dir / "spec.toml").continuum_input(), "spec",
                            {}).law
    got = [c for c in fs["forcing"] if c[0] > 0]
    assert [c[1] for c in got] == pytest.approx([c.f for c in spec_law.components], rel=1e-12)
    assert [c[0] for c in got] == pytest.approx([c.displacement for c in spec_law.components],
                                                 rel=1e-9)
    assert row["source"]["spec"] is None
