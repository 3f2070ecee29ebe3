"""LAMMPS as the second engine: the tiny examples through ``drumrheo run --engine lammps``.

Contract: ``drumrheo run dem_inputs/examples/tiny-drum.toml --engine lammps --runs-dir DIR``
ends ``done`` with results.h5; the same for tiny-layer. The runs are real (the lammps wheel,
one rank, ~5 s each); the checks are the physical ones of test_physics_engine.py for the
LIGGGHTS decks: solid-body rotation at Omega of the deep grains, the oscillation's law as
the engine evaluated it, the base grains on the law, a monotone u_y(z) in the layer.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.dem import deck as deckmod
from harness.dem import lammps
from harness.dem.spec import Spec
from harness.dem.store import load_results

REPO = Path(__file__).resolve().parents[2]
EX = REPO / "dem_inputs" / "examples"
DRUMRHEO = [sys.executable, "-m", "harness.cli"]

pytestmark = pytest.mark.engine


def cli_run(name: str, runs: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    out = subprocess.run(DRUMRHEO + ["run", str(EX / f"{name}.toml"), "--engine", "lammps",
                                     "--runs-dir", str(runs), "--json"],
                         capture_output=True, text=True, cwd=REPO, env=env, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    info = json.loads(out.stdout.strip().splitlines()[-1])
    return {"info": info, "spec": Spec.from_toml(EX / f"{name}.toml"),
            "results": load_results(info["run_dir"]), "run_dir": Path(info["run_dir"])}


@pytest.fixture(scope="module")
def drum(tmp_path_factory):
    return cli_run("tiny-drum", tmp_path_factory.mktemp("lammps-runs"))


@pytest.fixture(scope="module")
def layer(tmp_path_factory):
    return cli_run("tiny-layer", tmp_path_factory.mktemp("lammps-runs"))


@pytest.mark.parametrize("case", ["drum", "layer"])
def test_contract_run_ends_done_with_results(case, request):
    c = request.getfixturevalue(case)
    info, rd = c["info"], c["run_dir"]
    assert info["state"] == "done" and info["engine"] == "lammps"
    assert (rd / "results.h5").is_file() and not (rd / "results.partial.h5").exists()
    assert rd.name.startswith(f"tiny-{case}-lammps-")
    st = json.loads((rd / "status.json").read_text())
    assert st["engine"] == "lammps" and "LAMMPS" not in st["engine_version"]
    assert "2025" in st["engine_version"]
    r = c["results"]
    assert r.attrs["engine"] == "lammps"
    assert len(r) == info["n_dumps"] > 100
    # the same spec's digest is kept in results.h5; the run store's digest names the engine
    assert r.attrs["spec_digest"] == lammps.engine_digest(c["spec"], "lammps")


def test_the_two_engines_never_share_a_run_folder():
    s = Spec.from_toml(EX / "tiny-drum.toml")
    assert lammps.engine_digest(s, "liggghts") == s.digest()
    assert lammps.engine_digest(s, "lammps") != s.digest()
    assert lammps.default_run_name(s, "liggghts") is None


def test_drum_fills_stays_inside_and_rotates_at_omega(drum):
    s, r = drum["spec"], drum["results"]
    R, d, Om = s.scene.radius, s.grains.d_max, s.scene.omega
    n = deckmod.n_grains(s)
    ws, over = [], 0.0
    for k in range(len(r)):
        p = r.dump(k)
        assert len(p["id"]) == n
        y, z = p["pos"][:, 1], p["pos"][:, 2]
        vy, vz = p["vel"][:, 1], p["vel"][:, 2]
        rp = np.hypot(y, z)
        over = max(over, float((rp + p["radius"]).max() - R))
        deep = (rp > R - d) & (z < -0.5 * R)
        ws.append(np.mean((y[deep] * vz[deep] - z[deep] * vy[deep]) / rp[deep] ** 2))
    w = float(np.mean(ws))
    print(f"lammps tiny drum: deep grains {w:.4f} rad/s (Omega {Om}), wall overlap "
          f"{over / d:.3f} d")
    assert over < 0.05 * d
    assert abs(w / Om - 1) < 0.05            # the rotating region drags the bed, +x sense


def test_drum_wall_law_is_the_phase_reference(drum):
    # the region's offset variable as LAMMPS evaluated it (thermo v_xd, 8 digits) against
    # the deck's law x_D(t) - x_D(t0) on the absolute step
    s, r = drum["spec"], drum["results"]
    n0 = r.attrs["phase_reference"]["osc_start_step"]
    th = r.thermo
    rec = np.isfinite(th["v_xd"])
    steps, xd = th["step"][rec], th["v_xd"][rec]
    law = deckmod.engine_offset(s, steps, n0)
    A = s.forcing.table()[0][0]
    print(f"lammps tiny drum: {rec.sum()} thermo rows, max |v_xd - law| = "
          f"{np.abs(xd - law).max():.2e} m (A = {A:.2e} m)")
    assert rec.sum() > 10 and np.abs(xd - law).max() < 1e-7 * A + 1e-15
    # and the law in results.h5 is the one the LIGGGHTS runs carry
    from harness.dem import oscillation
    comps = s.forcing.table()
    x_expect = oscillation.displacement(comps, r.time, n0 * s.dt) \
        + oscillation.written_offset(comps)
    assert np.abs(r.drum_displacement - x_expect).max() < 1e-12


def test_oscillation_reaches_the_grains(drum):
    s, r = drum["spec"], drum["results"]
    n0 = r.attrs["phase_reference"]["osc_start_step"]
    t = (np.asarray(r.step) - n0) * s.dt
    ux = np.array([r.dump(k)["vel"][:, 0].mean() for k in range(len(r))])
    (A, f, phiD), = s.forcing.table()
    w = 2 * math.pi * f
    M = np.c_[np.cos(w * t), np.sin(w * t), np.cos(1.37 * w * t), np.sin(1.37 * w * t),
              np.ones_like(t), t]
    c, *_ = np.linalg.lstsq(M, ux, rcond=None)
    U, Un, UD = math.hypot(c[0], c[1]), math.hypot(c[2], c[3]), w * A
    print(f"lammps tiny drum: mean u_x at {f} Hz {U:.3e} m/s, drum {UD:.3e}, unforced {Un:.1e}")
    assert U <= UD + 3 * Un and U > 0.3 * UD and U > 5 * Un


def test_layer_base_follows_the_law_and_flows(layer):
    s, r = layer["spec"], layer["results"]
    n0 = r.attrs["phase_reference"]["osc_start_step"]
    L = s.slab_length
    p0 = r.dump(0)
    base = p0["type"] == 3
    assert r.step[0] == n0 and base.sum() == deckmod.deck_variables(
        s, {"datafile": "x", "dumpdir": "d", "restartdir": "r"})["nbase"]
    errs, z, vy = [], [], []
    for k in range(len(r)):
        p = r.dump(k)
        dx = p["pos"][base, 0] - p0["pos"][base, 0]
        dx = (dx + L / 2) % L - L / 2
        errs.append(np.abs(dx - deckmod.engine_offset(s, p["step"], n0)).max())
        assert np.abs(p["vel"][base, 1:]).max() == 0.0
        z.append(p["pos"][~base, 2])
        vy.append(p["vel"][~base, 1])
    print(f"lammps tiny layer: base x vs law max {max(errs):.1e} m")
    assert max(errs) < 1e-12
    z, vy = np.concatenate(z), np.concatenate(vy)
    edges = np.linspace(0.0, np.quantile(z, 0.98), 6)
    prof = [vy[(z >= lo) & (z < hi)].mean() for lo, hi in zip(edges[:-1], edges[1:])]
    print("lammps tiny layer u_y(z): " + ", ".join(f"{u:.3f}" for u in prof))
    assert all(b > a for a, b in zip(prof[:-1], prof[1:])) and prof[-1] > 0.02


SHORT = {"schedule.settle": 0.02, "schedule.spinup_chunk": 0.02,
         "schedule.spinup_min_chunks": 1, "schedule.spinup_max_chunks": 1,
         "schedule.record": 0.1, "output.checkpoint_interval": 0.02}


@pytest.mark.parametrize("case", ["tiny-drum", "tiny-layer"])
def test_kill9_then_run_again_is_bitwise(tmp_path, case):
    """kill -9 of ``drumrheo run --engine lammps`` past a mid-record checkpoint, then the
    same command again: every dump equals the uninterrupted run's, bit for bit (the deck
    re-issues the pair style after read_restart, the wall fix restores its region's
    motion, fix move the base's origin)."""
    from harness.dem.store import RunDir
    from killwait import kill_mid_record
    spec = tmp_path / "s.toml"
    spec.write_text(Spec.from_toml(EX / f"{case}.toml").replace(**SHORT).to_toml())
    env = dict(os.environ, PYTHONPATH=str(REPO))
    base = DRUMRHEO + ["run", str(spec), "--engine", "lammps", "--runs-dir",
                       str(tmp_path / "runs"), "--no-progress"]
    ref = subprocess.run(base + ["--name", "ref"], capture_output=True, text=True, env=env,
                         timeout=300)
    assert ref.returncode == 0, ref.stderr[-2000:]
    rd = RunDir(tmp_path / "runs" / "k")
    kill_mid_record(base + ["--name", "k"], rd, 120, env=env,
                    latest=int(load_results(tmp_path / "runs" / "ref").step[-6]))
    assert rd.status()["state"] == "running" and not rd.results.exists()
    again = subprocess.run(base + ["--name", "k", "--json"], capture_output=True, text=True,
                           env=env, timeout=300)
    assert again.returncode == 0, again.stderr[-2000:]
    st = rd.status()
    assert st["state"] == "done" and len(st["segments"]) == 2
    k0 = st["segments"][1]["start_step"]
    a, b = load_results(tmp_path / "runs" / "ref"), load_results(rd.path)
    np.testing.assert_array_equal(a.step, b.step)
    assert (a.step > k0).sum() >= 5
    for k in range(len(a)):
        da, db = a.dump(k), b.dump(k)
        for key in ("id", "type", "radius", "pos", "vel"):
            np.testing.assert_array_equal(da[key], db[key], err_msg=f"dump {k} {key}")
    np.testing.assert_array_equal(a.drum_displacement, b.drum_displacement)
    for col in ("c_kin", "c_rke", "v_xd"):
        np.testing.assert_array_equal(a.thermo[col], b.thermo[col], err_msg=col)


def test_sweep_on_lammps_runs_into_its_own_folder_and_resumes(tmp_path):
    """``drumrheo sweep SWEEP --engine lammps``: runs in <runs>/<sweep>-lammps/, each run
    ``done``; the same sweep again skips them (digest of spec + engine)."""
    spec = tmp_path / "layer.toml"
    spec.write_text(Spec.from_toml(EX / "tiny-layer.toml").replace(**SHORT).to_toml())
    (tmp_path / "s.sweep.toml").write_text(
        'name = "sw"\nbase = "layer.toml"\n[grid]\n"numerics.seed" = [10007]\n')
    env = dict(os.environ, PYTHONPATH=str(REPO))
    argv = DRUMRHEO + ["sweep", str(tmp_path / "s.sweep.toml"), "--engine", "lammps",
                       "--runs-dir", str(tmp_path / "runs"), "--json"]
    out = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["engine"] == "lammps" and summary["n_done"] == 1
    assert summary["sweep_dir"].endswith("sw-lammps")
    r = load_results(tmp_path / "runs" / "sw-lammps" / "000-seed10007")
    assert r.attrs["engine"] == "lammps"
    again = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=120)
    s2 = json.loads(again.stdout.strip().splitlines()[-1])
    assert again.returncode == 0 and s2["n_skipped"] == 1 and s2["n_ran"] == 0


def test_deck_command_renders_the_lammps_deck(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    out = subprocess.run(DRUMRHEO + ["deck", str(EX / "tiny-layer.toml"), "--engine", "lammps",
                                     "--out", str(tmp_path / "deck"), "--json"],
                         capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout.strip().splitlines()[-1])
    text = Path(info["input"]).read_text()
    assert Path(info["input"]).name == "in.lammps"
    assert "pair_style      granular" in text and "damping coeff_restitution" in text
    assert "templates/lammps/layer.in" in text
    # the header is the LIGGGHTS deck's plus the LAMMPS-only values
    v = lammps.lammps_variables(Spec.from_toml(EX / "tiny-layer.toml"))
    for k in ("xgt", "kroll", "groll", "commcut"):
        assert f"variable {k} equal" in text and k in v


def test_tracks_and_phase_run_unchanged_on_a_lammps_run(drum):
    """results.h5 of a LAMMPS run through the unchanged chain: virtual camera -> tracks ->
    phase. The drum's own fit must give back the law's frequency and phase (the camera sees
    /drum/displacement), the grains' lag a finite interval."""
    from harness.measure import phase
    from harness.tracks import from_dem
    from harness.tracks.camera import Camera
    r = drum["results"]
    px, _ = from_dem.periods(r)
    mpp = Camera().mm_per_px * 1e-3
    cam = Camera(fps=500.0, duration=0.39, image_width=int(0.9 * px / mpp)).validate()
    tr = from_dem.dem_to_tracks(r, cam, run_path=str(drum["run_dir"]), progress=False)
    assert tr.n_tracks > 10
    (A, f, ph), = drum["spec"].forcing.table()
    res = phase.analyse(tr, n_boot=100, seed=0, progress=False, f_hint=[f])
    j = res[0].to_json()
    print(f"lammps tiny drum through the camera: {tr.n_tracks} tracks, f {j['f']:.4f} Hz, "
          f"phi_D {j['phi_drum']:.4f} (law {ph}), dphi {j['phase_lag_rad']:.3f} "
          f"[{j['ci_low']:.3f}, {j['ci_high']:.3f}]")
    assert j["f"] == pytest.approx(f, rel=2e-3)
    # tracks keep the phase reference: the drum's phase is the law's phi (t from t0)
    assert abs((j["phi_drum"] - ph + math.pi) % (2 * math.pi) - math.pi) < 0.02
    assert j["ci_low"] <= j["phase_lag_rad"] <= j["ci_high"]
    assert np.isfinite(j["ci_low"]) and j["ci_high"] - j["ci_low"] < math.pi


def test_crosscheck_top_layer_route_on_a_real_layer(layer):
    """The engine cross-check's delta_phi route (the oscillated layer's own analysis after the
    switch-on): a run against itself differs by exactly 0 with a finite, positive interval at
    every forcing frequency (the two sides are the same analysis of the same data), and a
    record too short after ``skip`` is refused with its reason, not fitted."""
    from harness.report import crosscheck as xc
    rd = layer["run_dir"]
    out = xc.top_layer_lags(rd, rd, skip=0.1)
    freqs = [c.frequency for c in layer["spec"].forcing.components]
    assert sorted(out) == sorted([f"dphi_top_layer_{f:g}Hz" for f in freqs]
                                 + [f"ratio_top_layer_{f:g}Hz" for f in freqs])
    for v in out.values():
        assert v["difference"] == 0.0 and v["agree"] is True
        assert 0.0 < v["half_width"] < 10.0
    short = xc.top_layer_lags(rd, rd, skip=0.35)
    assert set(short) == {"reason"} and "shorter than one period" in short["reason"]
