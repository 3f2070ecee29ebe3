"""drumrheo compare on inclined-layer runs: a real tiny layer (LIGGGHTS, 248 grains) through
both routes (all top-layer grains; camera tracks + the video analysis), the report's contract
keys, the run's engine CPU time, and the independence bookkeeping.

References: the stored base displacement against the spec's law (exact up to a constant);
the two routes against each other (the camera sees a subset of the same top layer: their
lags must agree within the combined interval); the engine's CPU time against its wall time.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from continuum.tools.errors import InputError

from harness.report.layer_compare import (ROW_KEYS, add_campaign, independence, lag_at_tau,
                                            spec_change, write_matched_tau)

REPO = Path(__file__).resolve().parents[2]
EX = REPO / "dem_inputs" / "examples"


@pytest.fixture(scope="module")
def layer_run(tmp_path_factory):
    from harness.dem.runner import run_spec
    from harness.dem.spec import Spec
    # tiny-layer with two components on T = 0.2 s (5 and 15 Hz; 10, 20 Hz are second order)
    # and 0.6 s of record (three common periods after a 0.0 s skip window of 0.6 s)
    s = Spec.from_toml(EX / "tiny-layer.toml").replace(**{
        "forcing.components": [{"frequency": 5.0, "amplitude": 0.6e-3, "phase": 0.0},
                               {"frequency": 15.0, "amplitude": 0.1e-3, "phase": 0.5}],
        "schedule.record": 0.6, "output.dump_rate": 250.0})
    root = tmp_path_factory.mktemp("layer-compare")
    os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    st = run_spec(s, root / "runs", name="tiny-osc", progress=False)
    assert st["state"] == "done", st.get("error")
    return root / "runs" / "tiny-osc"


@pytest.mark.engine
def test_compare_layer_run_both_routes(layer_run, tmp_path):
    from harness.report.compare import run_compare
    s = run_compare([layer_run], tmp_path / "rep", n_boot=100, progress=False, skip=0.0)
    doc = json.loads((tmp_path / "rep" / "summary.json").read_text())    # strict JSON
    assert (tmp_path / "rep" / "summary.md").is_file()
    for k in ("dphi_vs_tau", "speed_vs_error", "series_tiny-osc"):
        assert Path(s["figures"][k]).is_file()
    rows = doc["rows"]
    assert {r["source"] for r in rows} == {"top_layer", "camera"}
    assert len(rows) == 4                        # 2 components x 2 sources
    for r in rows:
        assert list(r)[:len(ROW_KEYS)] == list(ROW_KEYS)
        assert r["ci_low"] <= r["phase_lag_rad"] <= r["ci_high"]
    run = doc["runs"][0]
    # the stored base displacement is the law (up to the deck's constant offset)
    assert run["base_check_m"] < 1e-12
    # the engine's CPU seconds are recorded and cannot exceed its wall time (1 rank)
    c = run["cost"]
    assert c["steps_estimated"] == 0
    assert 0 < c["cpu_s"] <= 1.05 * c["wall_s"]
    assert rows[0]["cpu_min"] == pytest.approx(c["cpu_s"] / 60)
    # the two routes see the same top layer: their lags agree within the combined interval
    top = {r["f"]: r for r in rows if r["source"] == "top_layer"}
    for r in (x for x in rows if x["source"] == "camera"):
        t = top[r["f"]]
        half = math.hypot(r["ci_high"] - r["ci_low"], t["ci_high"] - t["ci_low"]) / 2
        d = (r["phase_lag_rad"] - t["phase_lag_rad"] + math.pi) % (2 * math.pi) - math.pi
        assert abs(d) <= half, (r["f"], r["phase_lag_rad"], t["phase_lag_rad"], half)
    # tau from the top layer's u_top: t_eta = 3 u_top / (2 tan(theta) g cos(theta))
    th = math.radians(run["theta_deg"])
    assert run["t_eta"] == pytest.approx(3 * run["u_top"] / (2 * math.tan(th) * 9.81 * math.cos(th)),
                                         rel=1e-3)


@pytest.mark.engine
def test_compare_cli_layer_json_and_bad_skip(layer_run, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    base = [sys.executable, "-m", "harness.cli", "compare", str(layer_run), "--out", str(tmp_path / "c")]
    p = subprocess.run(base + ["--skip", "-1"], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 2
    assert "--skip" in p.stderr and "-1" in p.stderr and "Traceback" not in p.stderr
    p = subprocess.run(base + ["--json", "--no-camera", "--skip", "0", "--n-boot", "50"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr
    lines = [json.loads(x) for x in p.stdout.splitlines()]
    assert [x["source"] for x in lines[:-1]] == ["top_layer", "top_layer"]
    assert "independence" in lines[-1]


def test_spec_change_names_the_changed_fields():
    a = {"name": "x", "grains": {"youngs_modulus": 5e6}, "scene": {"lx": 0.02},
         "forcing": {"components": [{"frequency": 1.0}]}}
    b = {"name": "y", "grains": {"youngs_modulus": 2e7}, "scene": {"lx": 0.02},
         "forcing": {"components": [{"frequency": 1.0}]}}
    assert spec_change(a, b) == "grains.youngs_modulus: 5000000.0 -> 20000000.0"
    assert spec_change(a, a) == "none"


def test_independence_entries():
    def run(name, lag, lo, hi, E):
        return {"run": name, "run_dir": name, "theta_deg": 26.0,
                "spec": {"grains": {"youngs_modulus": E}},
                "rows": [{"source": "top_layer", "f": 1.0, "tau": 0.3, "phase_lag_rad": lag,
                          "ci_low": lo, "ci_high": hi}]}
    res = [run("base", 1.00, 0.95, 1.05, 5e6), run("E4", 1.02, 0.97, 1.07, 2e7)]
    ind = independence(res, "base")
    assert len(ind) == 1
    x = ind[0]
    assert x["change"] == "grains.youngs_modulus: 5000000.0 -> 20000000.0"
    assert x["baseline_phase_lag_rad"] == 1.00 and x["phase_lag_rad"] == 1.02
    assert x["ci_of_difference_half_rad"] == pytest.approx(math.hypot(0.1, 0.1) / 2)
    assert x["within_ci"]
    assert x["shift_at_tau_rad"] is None            # one frequency: no δφ(τ) shape to carry along


def test_independence_at_one_tau_follows_the_baselines_curve(tmp_path):
    """A change that only slows the flow (τ 7 % lower at every f) and leaves δφ(τ) alone: on a
    power law δφ = 1.2 τ^0.8 (log-log interpolation is exact there) the raw shift is large and
    outside the interval, the shift at one τ is zero; a true 0.1 rad offset stays 0.1."""
    taus = [0.09, 0.27, 0.8, 1.3]
    curve = lambda t: 1.2 * t ** 0.8

    def run(name, scale, offset, E):
        return {"run": name, "run_dir": name, "theta_deg": 25.0,
                "spec": {"grains": {"youngs_modulus": E}},
                "rows": [{"source": "top_layer", "f": f, "tau": t * scale,
                          "phase_lag_rad": curve(t * scale) + offset,
                          "ci_low": curve(t * scale) + offset - 0.01,
                          "ci_high": curve(t * scale) + offset + 0.01}
                         for f, t in zip((1 / 3, 1.0, 3.0, 5.0), taus)]}
    for offset, expect in ((0.0, True), (0.1, False)):
        res = [run("base", 1.0, 0.0, 5e6), run("E4", 0.93, offset, 2e7)]
        ind = independence(res, "base")
        assert len(ind) == 4
        for x in ind:
            assert x["shift_at_tau_rad"] == pytest.approx(offset, abs=1e-12)
            assert x["within_ci_at_tau"] is expect
        if offset == 0.0:
            assert not any(x["within_ci"] for x in ind[1:])   # the raw shift: 0.024-0.075 rad against 0.014
        if offset == 0.1:                  # the same from a written summary alone
            f = tmp_path / "summary.json"
            strip = [{k: v for k, v in x.items() if "at_tau" not in k and k != "baseline_tau"}
                     for x in ind]
            f.write_text(json.dumps({"rows": [dict(r, run="base") for r in res[0]["rows"]],
                                     "independence": strip}, indent=1))
            again = write_matched_tau(f, "base")
            assert [x["shift_at_tau_rad"] for x in again] == \
                pytest.approx([x["shift_at_tau_rad"] for x in ind], abs=1e-12)
            assert json.loads(f.read_text())["independence"][0]["within_ci_at_tau"] is False
            # merged with a campaign whose run has the same name: refused unless named
            merged = json.loads(f.read_text())
            merged["rows"] = ([dict(r, campaign="precise") for r in merged["rows"]]
                              + [dict(r, campaign="deep", phase_lag_rad=9.0)
                                 for r in merged["rows"]])
            f.write_text(json.dumps(merged, indent=1))
            with pytest.raises(InputError):
                write_matched_tau(f, "base")
            named = write_matched_tau(f, "base", campaign="precise")
            assert [x["shift_at_tau_rad"] for x in named] == \
                pytest.approx([x["shift_at_tau_rad"] for x in ind], abs=1e-12)
    # between and beyond the points, against the closed form
    assert lag_at_tau([(t, curve(t)) for t in taus], 0.27, curve(0.27), 0.5) == \
        pytest.approx(curve(0.5), rel=1e-12)
    assert lag_at_tau([(t, curve(t)) for t in taus], 0.09, curve(0.09), 0.05) == \
        pytest.approx(curve(0.05), rel=1e-12)


def test_continuum_at_forcing_small_amplitude_is_the_closed_form(tmp_path):
    """The finite-amplitude layer under a run's law (displacements, phases, u_top scaling) at
    a = 0.005 must reproduce the linear closed form at the same tau."""
    from continuum import linear
    from harness.report.layer_compare import continuum_at_forcing
    from harness.measure.top_layer import BaseLaw
    mat = tmp_path / "ref.toml"
    mat.write_text('[material]\nname = "ref"\nd = 0.002\nrho_p = 2500.0\n'
                   '[law]\nmu_s = 0.38\nmu_2 = 0.60\nI0 = 0.279\nphi = 0.6\n'
                   '[law.ci95]\nmu_s = [nan, nan]\nmu_2 = [nan, nan]\nI0 = [nan, nan]\nphi = [nan, nan]\n')
    theta, u_top = math.radians(26.0), 1.0
    t_eta = 3 * u_top / (2 * math.tan(theta) * 9.81 * math.cos(theta))
    f = 0.5 / t_eta                                             # tau = 0.5
    V = 0.005 * u_top
    law = BaseLaw((V / (2 * math.pi * f),), (f,), (0.7,))
    c = continuum_at_forcing(None, law, u_top, theta, 0.02, 0.002, material=mat)
    assert c["tau"][0] == pytest.approx(0.5, rel=1e-3)
    assert c["phase_lag_rad"][0] == pytest.approx(float(linear.phase_lag(0.5)), abs=2e-3)
    assert c["amplitude_ratio"][0] == pytest.approx(float(linear.amplitude_ratio(0.5)), abs=2e-3)
    assert c["finite_amplitude"]["mu_s"] == 0.38


def test_continuum_for_summary_gives_the_committed_continuum_back():
    """The continuum column of a committed layer summary depends only on what the summary
    stores (theta, h, d, measured u_top, the spec's forcing) and the material: re-evaluated
    from the summary alone with the material it was made with, it is the value the full
    compare path wrote from the raw run (independent: that path read the run's results.h5)."""
    import json
    from harness.report.layer_compare import continuum_for_summary
    root = Path(__file__).resolve().parents[2]
    s = json.loads((root / "dem_inputs/campaigns/layer-dphi/precise/summary.json").read_text())
    run = next(r for r in s["runs"] if r["run"] == "001-theta0.471239")        # 27 deg
    out = continuum_for_summary({"runs": [run]},
                                root / "dem_inputs/materials/glass-2mm-5runs.toml")
    assert [round(x["f"], 6) for x in out] == [0.333333, 1.0, 3.0, 5.0]
    for x in out:
        assert abs(x["shift_rad"]) < 1e-9
        assert x["amplitude_ratio_continuum"] == pytest.approx(
            x["stored_amplitude_ratio_continuum"], abs=1e-9)


def test_flow_steady_test_tells_a_drifting_layer():
    """The oscillated layer's mean-flow check: a steady u_y with red-ish noise passes, the same
    with a 2 %/s ramp (u_top, hence τ, moving 30 % over the window) does not."""
    from types import SimpleNamespace
    from harness.report.layer_compare import flow_steady_test
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 15.0, 0.005)
    noise = np.convolve(rng.normal(0, 0.01, t.size), np.ones(20) / 20, mode="same")
    idx = np.arange(t.size)
    flat = SimpleNamespace(t=t, uy_top=1.0 + noise, theta=math.radians(25.0))
    ramp = SimpleNamespace(t=t, uy_top=1.0 + 0.02 * t + noise, theta=math.radians(25.0))
    a, b = flow_steady_test(flat, idx), flow_steady_test(ramp, idx)
    assert a["steady"] and not b["steady"]
    assert b["accel"] == pytest.approx(0.02, rel=0.05)


def test_add_campaign_tags_rows_and_replaces_on_rerun(tmp_path):
    top, part = tmp_path / "summary.json", tmp_path / "part.json"
    top.write_text(json.dumps({"rows": [{"run": "a", "f": 1.0, "campaign": "precise"}],
                               "independence": []}, indent=1))
    part.write_text(json.dumps({"rows": [{"run": "b", "f": 1.0}, {"run": "b", "f": 2.0}],
                                "runs": [{"run": "b", "profiles": [1, 2], "rows": [3]}],
                                "speed_vs_error": {"k": 1}}))
    for _ in range(2):                      # a second merge replaces, it does not duplicate
        s = add_campaign(top, part, "deep")
    again = json.loads(top.read_text())
    assert again == s
    assert [(r["run"], r["campaign"]) for r in again["rows"]] == \
        [("a", "precise"), ("b", "deep"), ("b", "deep")]
    # a pointer to the part (relative path, digest) and its small entries, not its profiles
    assert again["deep"] == {"runs": [{"run": "b"}], "speed_vs_error": {"k": 1},
                             "summary": "part.json",
                             "sha256": hashlib.sha256(part.read_bytes()).hexdigest()}
    assert top.read_text().startswith('{\n "rows"')          # the file's indentation kept


def test_merged_verdict_uses_the_law_update_and_flags_the_excess(tmp_path):
    from harness.campaign.layer_verdict import merged_points, write_merged_verdict
    row = dict(source="top_layer", theta_deg=25.0, a=0.1, cpu_min=5.0)
    top = tmp_path / "summary.json"
    top.write_text(json.dumps({"rows": [
        dict(row, run="r1", f=1.0, tau=0.3, phase_lag_rad=1.00, ci_low=0.98, ci_high=1.029,
             phase_lag_continuum_rad=0.90, campaign="old"),          # recomputed below
        dict(row, run="r1", f=1.0, tau=0.3, phase_lag_rad=1.00, ci_low=0.90, ci_high=1.10,
             phase_lag_continuum_rad=0.50, campaign="old", source="camera"),
        dict(row, run="r2", f=2.0, tau=1.2, phase_lag_rad=2.00, ci_low=1.95, ci_high=2.04,
             phase_lag_continuum_rad=1.90, campaign="new"),
        dict(row, run="r2", f=3.0, tau=1.8, phase_lag_rad=3.00, ci_low=2.80, ci_high=3.30,
             phase_lag_continuum_rad=3.10, campaign="new"),
        dict(row, run="r2-E4", f=3.0, tau=1.8, phase_lag_rad=3.00, ci_low=2.80, ci_high=3.30,
             phase_lag_continuum_rad=3.10, campaign="new")],            # a numerics variant
        "independence": [{"run": "r2-E4"}]}))
    upd = tmp_path / "law-update.json"
    upd.write_text(json.dumps({"rows": [{"run": "r1", "f": 1.0, "phase_lag_continuum_rad": 1.01}]}))
    pts = merged_points(top, ["old", "new"], {"old": upd})
    assert len(pts) == 3                  # top layer only, the numerics variant left out
    p0, p1, p2 = pts
    assert p0["dem_minus_continuum_rad"] == pytest.approx(-0.01)     # the updated law
    assert (p0["diff_low"], p0["diff_high"]) == pytest.approx((-0.03, 0.019))
    assert p0["half_width_rad"] == pytest.approx(0.029) and p0["reaches"] and p0["beyond"] == 0
    assert p1["beyond"] == 1 and p1["half_width_rad"] == pytest.approx(0.05) and not p1["reaches"]
    assert p2["beyond"] == 0 and p2["half_width_rad"] == pytest.approx(0.30)
    v = write_merged_verdict(top, ["old", "new"], tmp_path, law="test law", law_updates={"old": upd})
    assert Path(v["png"]).is_file() and (tmp_path / "verdict_all.md").is_file()
    assert Path(v["speed_png"]).is_file()
    assert json.loads((tmp_path / "verdict_all.json").read_text())["n_beyond"] == v["n_beyond"]
    assert v["tau_reaching_target"] == {"25": [0.3, 0.3]}
    assert v["n_beyond"] == {"more": 1, "less": 0}
    assert v["max_abs_excess_beyond"] == pytest.approx(0.10)
    with pytest.raises(InputError):
        merged_points(top, ["absent"])
