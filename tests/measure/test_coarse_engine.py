"""The coarse-graining on a real LIGGGHTS run: dem_inputs/examples/tiny-layer-steady.toml
(229 grains of 4 mm, 25 deg, contact snapshots) through the run store, then
``drumrheo profiles`` and ``drumrheo rheology`` as a user runs them.

The self-checks are identities of the coarse-graining (mass; sigma_zz = the weight above;
sigma_yz / sigma_zz = tan theta in steady flow); on this tiny, collisional layer (I ~ 0.7, a
4 s record) they hold to their statistical errors, which the tolerances use (the campaign's
1,146-grain runs: mass 1e-7, weight 0.75-2.6 %, ratio +0.5-1.6 %, see
dem_inputs/campaigns/rheology/README.md)."""
from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
DRUMRHEO = [sys.executable, "-m", "harness.cli"]
pytestmark = pytest.mark.engine


@pytest.fixture(scope="module")
def steady_run(tmp_path_factory):
    from harness.dem.runner import run_spec
    from harness.dem.spec import load_spec
    spec = load_spec(REPO / "dem_inputs" / "examples" / "tiny-layer-steady.toml")
    runs = tmp_path_factory.mktemp("runs")
    st = run_spec(spec, runs, progress=False)
    assert st["state"] == "done", st.get("error")
    return runs / st["name"]


def test_results_carry_the_contact_snapshots(steady_run):
    from harness.dem.store import load_results
    r = load_results(steady_run)
    n = len(r.contact_step)
    assert n >= 90                                  # 25 per second over the 4 s record
    assert np.all(np.diff(r.contact_step) > 0)
    c = r.contacts(n // 2)
    br = np.linalg.norm(c["pos_i"] - c["pos_j"], axis=1)
    # minimum image: no branch longer than a diameter (4 mm) plus the overlap
    assert br.max() <= 0.004 * 1.001 and br.min() > 0.003
    assert np.all(c["id"][:, 0] < c["id"][:, 1])


def test_profiles_cli_self_checks(steady_run, tmp_path):
    png = tmp_path / "profiles.png"
    out = subprocess.run(DRUMRHEO + ["profiles", str(steady_run), "--json", "--plot", str(png),
                                     "--blocks", "8"],
                         capture_output=True, text=True, check=True, cwd=REPO)
    lines = [json.loads(x) for x in out.stdout.splitlines()]
    s = lines[-1]
    for k in ("mass_balance_err", "weight_balance_err", "stress_ratio_bulk", "tan_theta",
              "I_bulk", "phi_bulk", "steady"):
        assert k in s, k
    assert s["mass_balance_err"] <= 0.01
    assert s["tan_theta"] == pytest.approx(math.tan(math.radians(25.0)), rel=1e-6)
    assert s["steady"] is True, s["steady_test"]["decision"]
    rows = [x for x in lines[:-1] if s["bulk"][0] <= x["z"] <= s["bulk"][1]]
    assert len(rows) > 20
    dev = np.array([(x["sigma_zz"] - x["weight_zz"]) for x in rows])
    err = np.array([x["sigma_zz_err"] for x in rows])
    # the weight above within 3 block errors everywhere in the bulk, and within 10 % (four
    # realizations of this 8 d layer at 25 deg, measured: 7.4-8.9 % where steady, 11.9 % in
    # the one the steady test flags; at 24 deg it stops in 5 of 6, the old fixture's luck)
    assert np.all(np.abs(dev) <= 3 * err), (dev / err).round(2)
    assert s["weight_balance_err"] <= 0.10
    rel = s["stress_ratio_bulk"] / s["tan_theta"] - 1
    assert abs(rel) <= 3 * s["stress_ratio_bulk_err"] / s["tan_theta"] and abs(rel) <= 0.10
    assert 0.5 < s["phi_bulk"] < 0.64 and 0.05 < s["I_bulk"] < 2.0
    assert png.stat().st_size > 10000


def test_rheology_cli_writes_the_material_and_the_json_contract(steady_run, tmp_path):
    mat = tmp_path / "tiny.toml"
    out = subprocess.run(DRUMRHEO + ["rheology", str(steady_run), "--out", str(mat), "--json",
                                     "--n-boot", "40", "--blocks", "8",
                                     "--plot", str(tmp_path / "law.png")],
                         capture_output=True, text=True, check=True, cwd=REPO)
    j = json.loads(out.stdout.splitlines()[-1])
    for k in ("mu_s", "mu_2", "I0", "mu_s_ci", "mu_2_ci", "I0_ci", "n_runs", "n_points"):
        assert k in j, k
    for k in ("mu_s_ci", "mu_2_ci", "I0_ci"):
        assert len(j[k]) == 2
    assert j["n_runs"] == 1 and j["n_points"] >= 5
    t = tomllib.loads(mat.read_text())
    assert t["material"]["d"] == 0.004 and t["material"]["rho_p"] == 2500.0
    # one angle pins mu at its I only: the law there equals the measured stress ratio
    from harness.rheology.fit import mu_of_I
    I = 0.5 * (j["I_range"][0] + j["I_range"][1])
    law = t["law"]
    assert float(mu_of_I(I, law["mu_s"], law["mu_2"], law["I0"])) == pytest.approx(
        math.tan(math.radians(25.0)), rel=0.10)
    assert t["provenance"]["runs"][0]["spec_digest"]


def test_bulk_options_move_the_bulk_and_an_empty_bulk_is_one_line(steady_run, tmp_path):
    out = subprocess.run(DRUMRHEO + ["profiles", str(steady_run), "--json", "--blocks", "8",
                                     "--bulk-base", "5", "--bulk-surface", "3"],
                         capture_output=True, text=True, check=True, cwd=REPO)
    s = json.loads(out.stdout.splitlines()[-1])
    d = 0.004
    assert s["bulk"][0] == pytest.approx(5 * d) and s["bulk"][1] == pytest.approx(s["h"] - 3 * d)
    assert s["bulk_rule"].startswith("5 d above the base") and "3 d below" in s["bulk_rule"]
    bad = subprocess.run(DRUMRHEO + ["rheology", str(steady_run), "--out",
                                     str(tmp_path / "x.toml"), "--bulk-base", "50", "--json"],
                         capture_output=True, text=True, cwd=REPO)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1, bad.stderr
    assert "--bulk-base" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "x.toml").exists()


def test_bad_input_one_line_before_any_work(tmp_path):
    out = subprocess.run(DRUMRHEO + ["profiles", str(tmp_path), "--json"],
                         capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "RUN_DIR" in out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.slow
def test_kill9_in_the_record_resumes_the_contact_snapshots_bitwise(steady_run, tmp_path):
    """kill -9 of `drumrheo run` after a record checkpoint, then the same command: the contact
    snapshots are those of the uninterrupted run (1 rank: bitwise), none lost or doubled."""
    from harness.dem.store import RunDir, load_results
    from killwait import kill_past_checkpoint
    spec = REPO / "dem_inputs" / "examples" / "tiny-layer-steady.toml"
    rd = RunDir(tmp_path / "runs" / "k")
    argv = DRUMRHEO + ["run", str(spec), "--runs-dir", str(tmp_path / "runs"), "--name", "k",
                       "--no-progress"]
    p = subprocess.Popen(argv, cwd=REPO, start_new_session=True, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    assert kill_past_checkpoint(p, rd, 240, min_records=2, margin=2000, poll=0.1), \
        "the run ended before it could be killed"
    out = subprocess.run(argv + ["--json"], cwd=REPO, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert len(rd.status()["segments"]) == 2
    a, b = load_results(steady_run), load_results(rd.path)
    np.testing.assert_array_equal(a.contact_step, b.contact_step)
    for k in range(len(a.contact_step)):
        ca, cb = a.contacts(k), b.contacts(k)
        for key in ("id", "pos_i", "pos_j", "force"):
            np.testing.assert_array_equal(ca[key], cb[key], err_msg=f"snapshot {k} {key}")
