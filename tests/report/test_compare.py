"""`drumrheo compare`: DEM delta_phi beside the continuum for the run's own flow state.

Runs are written with the run store's ResultsWriter from hand-built tilted packings (the law
is known; no simulation). The grains are given the phase lag the continuum predicts for
mu_true = 0.40 at the packing's u_top and theta, so the reference is that closed form:
the fitted mu must come back as 0.40 and the tanθ prediction must equal
continuum.linear.phase_lag at tau(tanθ).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from continuum import linear
from harness import cli
from test_camera import _Packing, R

MU_TRUE = 0.40
U_TOP = 0.02 * (1 - R / (3 * 2.02 * R))      # the visible (top) layer of the packing


def _write_run(path, f):
    from harness.dem.store import RunDir, ResultsWriter
    th = math.radians(25.0)
    tau = 3 * U_TOP * f / (2 * MU_TRUE * 9.81 * math.cos(th))
    lag = float(linear.phase_lag(tau))
    pk = _Packing(f=f, phi_D=0.6, phi_P=0.6 - lag)
    rd = RunDir(path).create()
    w = ResultsWriter(rd)
    for k in range(len(pk.time)):
        w.append(k * 400, float(pk.time[k]), pk.dump(k), float(pk.drum_displacement[k]), 0.0)
    w.finalize({"scene": "drum", "spec_digest": f"hand-built-{f}", "dt": 1e-5,
                "phase_reference": json.dumps({"t0": pk.t_ref})}, pk.scene, {"step": [0]})
    return rd.path, lag


def test_compare_report(tmp_path, capsys):
    runs = [_write_run(tmp_path / f"run{f:g}", f) for f in (2.0, 4.0)]
    out = tmp_path / "report"
    argv = ["compare", *[str(p) for p, _ in runs], "--out", str(out), "--json", "--n-boot", "50",
            "--view", "normal", "--fps", "250", "--duration", "0.5", "--mm-per-px", "0.05",
            "--height", "300"]
    assert cli.main(argv) == 0
    lines = [json.loads(ln) for ln in capsys.readouterr().out.strip().splitlines()]
    rows, summary = lines[:-1], lines[-1]
    assert len(rows) == 2
    th = math.radians(25.0)
    for row, (_, lag) in zip(rows, runs):
        assert row["phase_lag_rad"] == pytest.approx(lag, abs=2e-3)
        tau_tan = 3 * row["u_top"] * row["f"] / (2 * math.tan(th) * 9.81 * math.cos(th))
        assert row["tau_tan"] == pytest.approx(tau_tan, rel=0.03)       # theta fitted to 0.5 deg
        assert row["dphi_continuum"] == pytest.approx(float(linear.phase_lag(row["tau_tan"])),
                                                      rel=1e-12)
        assert row["mu_fit"] == pytest.approx(MU_TRUE, rel=0.02)
        assert row["u_top"] == pytest.approx(U_TOP, rel=1e-3)
    assert set(summary["figures"]) == {"dphi_vs_f", "collapse", "mu_vs_tan_theta"}
    for p in summary["figures"].values():
        assert (out / p.split("/")[-1]).stat().st_size > 10_000
    md = (out / "summary.md").read_text()
    assert "fitted μ = 0.4" in md and "collapse.png" in md
    # the report states the record (0.5 s at 250 fps = 125 frames), the tracks, the noise floor
    # and the solid fraction of the continuum reference
    assert "125 frames at 250 fps" in md and "noise floor" in md and "φ = 0.6" in md
    for row in rows:
        assert row["n_frames"] == 125 and row["noise_floor_m_s"] > 0 and row["snr"] > 0
        assert row["ci_noise_low"] < row["phase_lag_rad"] < row["ci_noise_high"]
    js = json.loads((out / "summary.json").read_text())
    assert len(js["runs"]) == 2 and js["runs"][0]["continuum"]["mu"] == pytest.approx(
        math.tan(th), rel=0.03)
    # resume: the tracks are cached and not made again
    mt = (out / "tracks" / "run2.h5").stat().st_mtime_ns
    assert cli.main(argv) == 0
    capsys.readouterr()
    assert (out / "tracks" / "run2.h5").stat().st_mtime_ns == mt


def test_demo_without_spec_is_a_clear_error(tmp_path, capsys):
    rc = cli.main(["demo", "--spec", str(tmp_path / "none.toml")])
    assert rc == 2 and "--spec" in capsys.readouterr().err


def test_fit_mu_goes_through_continuum_fitter():
    """Three frequencies in the linear regime, delta_phi from the closed form at mu = 0.45:
    continuum.fit.fit_mu (linear model, ~1 % high by construction) recovers mu; one frequency
    goes to the closed-form model, which is then the exact root."""
    from harness.report.compare import fit_mu
    th, u = math.radians(24.0), 0.05
    f = np.array([0.5, 1.0, 1.5])
    tau = 3 * u * f / (2 * 0.45 * 9.81 * math.cos(th))
    r = fit_mu(f, linear.phase_lag(tau), 0.01, u, th)
    assert r["method"].startswith("continuum.fit.fit_mu")
    assert r["mu"] == pytest.approx(0.45, rel=0.02)
    one = fit_mu(f[:1], linear.phase_lag(tau[:1]), 0.01, u, th)
    assert one["mu"] == pytest.approx(0.45, rel=1e-6) and "closed_form" in one["method"]


def test_spinup_state_reads_the_runs_own_decision(tmp_path):
    """The report surfaces the deck's steady-flow decision (markers kept in status.json)."""
    from harness.report.compare import spinup_state
    (tmp_path / "status.json").write_text(json.dumps({"markers": {
        "spinup_result.steady": 0, "spinup_result.chunks": 4, "spinup.rel_change": 0.311}}))
    assert spinup_state(tmp_path) == {"steady": False, "chunks": 4, "last_rel_change": 0.311}
    (tmp_path / "status.json").write_text(json.dumps({"markers": {
        "spinup_result.steady": 1, "spinup_result.chunks": 3, "spinup.rel_change": 0.02}}))
    assert spinup_state(tmp_path)["steady"] is True
    (tmp_path / "status.json").write_text(json.dumps({"markers": {}}))
    assert spinup_state(tmp_path) == {}


def test_collapse_error_bars_are_the_noise_seeing_interval():
    # the collapse figure's bars: the wider of the bootstrap over tracks and the noise floor
    from harness.report.compare import honest_error
    rows = [{"phase_lag_rad": 1.0, "ci_low": 0.9, "ci_high": 1.1, "ci_noise_low": 0.62,
             "ci_noise_high": 1.38},
            {"phase_lag_rad": 0.5, "ci_low": 0.2, "ci_high": 0.9, "ci_noise_low": 0.4,
             "ci_noise_high": 0.6}]
    e = honest_error(rows)
    assert e[:, 0] == pytest.approx([0.38, 0.38])
    assert e[:, 1] == pytest.approx([0.3, 0.4])
