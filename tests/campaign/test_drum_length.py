"""The slab-length roll-up on hand-built drum-campaign summaries: the 1/L fit against exact
points and its interval's coverage by simulation, the seed pairs' z, the contract keys."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from harness.campaign import length as dl


def test_exact_points_give_the_model_back():
    L = np.array([8.0, 16.0, 32.0, 64.0])
    y = 0.3 + 0.8 / L
    r = dl.fit_inverse_length(L, y, np.full(4, 0.03))
    assert r["a"] == pytest.approx(0.3, abs=1e-12) and r["b"] == pytest.approx(0.8, abs=1e-10)
    assert r["chi2"] == pytest.approx(0.0, abs=1e-18)
    # the correction left at 64 mm (0.0125) is inside that point's half-width, but b = 0.8 is
    # 4.4 standard errors from 0 (se_b 0.183): not converged
    assert r["correction_at_L_max"] == pytest.approx(0.8 / 64)
    assert r["se_b"] == pytest.approx(0.1827, rel=1e-3)
    assert r["converged"] is False
    flat = dl.fit_inverse_length(L, np.full(4, 0.3), np.full(4, 0.03))
    assert flat["converged"] is True and abs(flat["b"]) < 1e-12


def test_interval_covers_the_limit_in_95_percent_of_simulated_campaigns():
    rng = np.random.default_rng(1)
    L = np.array([8.0, 16.0, 16.0, 32.0, 64.0])
    half = np.array([0.05, 0.03, 0.03, 0.025, 0.02])
    hit, n = 0, 4000
    for _ in range(n):
        y = 0.25 - 0.6 / L + rng.normal(0.0, half / dl.Z95)
        r = dl.fit_inverse_length(L, y, half)
        hit += r["ci_low"] <= 0.25 <= r["ci_high"]
    # the chi2 scaling max(1, chi2/dof) can only widen it: at least nominal, not much above
    assert 0.94 <= hit / n <= 0.995


def test_scatter_beyond_the_intervals_widens_the_limit():
    L = np.array([8.0, 16.0, 32.0, 64.0])
    half = np.full(4, 0.01)
    y = 0.3 + np.array([0.05, -0.05, 0.05, -0.05])
    r = dl.fit_inverse_length(L, y, half)
    assert r["chi2_red"] > 10
    assert r["ci_high"] - r["ci_low"] > 2 * 2 * math.sqrt(r["chi2_red"]) * 0.01 / dl.Z95


def _summary(tmp_path, name, L, seed, record, lags, cont, half=0.02, caps=None, V=0.025):
    run = {"run": name, "slab_length": L, "record_s": record, "theta_deg": 22.8, "u_top": 0.18,
           "h": 0.016, "omega": 1.13097, "d": 0.002, "V_drum": [0.025, 0.025],
           "forcing": [[0.002, 2.0, 0.0], [0.0013, 3.0, 0.0]]}
    run["V_drum"] = [V, V]
    if seed is not None:
        run["seed"] = seed
    if caps is not None:
        run["end_caps"] = caps
    rows = []
    for f, y, c in zip((2.0, 3.0), lags, cont):
        for src in ("top_layer", "camera"):
            rows.append({"run": name, "source": src, "f": f, "tau": 0.072 * f, "phase_lag_rad": y,
                         "ci_low": y - half, "ci_high": y + half, "phase_lag_continuum_rad": c,
                         "cpu_min": 10.0 * L / 0.008})
    p = tmp_path / f"{name}.json"
    p.write_text(json.dumps({"runs": [run], "rows": rows}))
    return p


def test_roll_up_of_hand_built_summaries(tmp_path):
    paths = [_summary(tmp_path, "a", 0.008, None, 8.2, (0.40, 0.50), (0.30, 0.40), half=0.05),
             _summary(tmp_path, "b", 0.016, 15485863, 8.2, (0.45, 0.55), (0.30, 0.40)),
             _summary(tmp_path, "c", 0.016, 32452843, 8.2, (0.47, 0.59), (0.30, 0.40)),
             _summary(tmp_path, "d", 0.032, None, 16.2, (0.48, 0.60), (0.30, 0.40)),
             _summary(tmp_path, "e", 0.032, None, 16.2, (0.40, 0.52), (0.30, 0.40), caps=True),
             _summary(tmp_path, "g", 0.032, None, 16.2, (0.9, 0.9), (0.30, 0.40), V=0.05)]
    s = dl.drum_length(paths, tmp_path / "out")
    assert len(s["rows"]) == 10                       # top layer only, one design
    assert [x["run"] for x in s["left_out"]] == ["g"]
    r = s["rows"][0]
    for k in ("L_mm", "seed", "end_caps", "f", "tau", "phase_lag_rad", "ci_low", "ci_high",
              "phase_lag_continuum_rad", "cpu_min"):
        assert k in r
    assert r["seed"] == 32452843 and r["seed_recorded"] is False
    assert {x["L_mm"] for x in s["rows"]} == {8.0, 16.0, 32.0}
    ext = {e["f"]: e for e in s["extrapolated"]}
    assert set(ext) == {2.0, 3.0}
    for k in ("f", "tau", "phase_lag_rad", "ci_low", "ci_high", "excess_rad", "excess_ci_low",
              "excess_ci_high", "model", "converged"):
        assert k in ext[2.0]
    assert ext[2.0]["n_runs"] == 4                                # the capped run is left out
    # the excess is the phase lag's fit shifted by the (here constant) continuum
    assert ext[2.0]["excess_rad"] == pytest.approx(ext[2.0]["phase_lag_rad"] - 0.30, abs=1e-12)
    # seeds: one pair at (16 mm, 8.2 s) per frequency; z = (0.45 - 0.47) / (sqrt 2 * 0.02 / z95)
    pairs = [p for p in s["seed_pairs"] if p["f"] == 2.0]
    assert len(pairs) == 1
    assert abs(pairs[0]["z"]) == pytest.approx(0.02 / (math.sqrt(2) * 0.02 / dl.Z95))
    assert (tmp_path / "out" / "dphi_vs_length.png").stat().st_size > 10_000
    assert "NaN" not in (tmp_path / "out" / "summary.json").read_text()


def test_a_summary_without_runs_is_refused(tmp_path):
    p = tmp_path / "x.json"
    p.write_text(json.dumps({"rows": []}))
    from continuum.tools.errors import InputError
    with pytest.raises(InputError):
        dl.drum_length([p], tmp_path / "out")


def test_the_same_grain_layer_is_set_beside_the_limit(tmp_path):
    paths = [_summary(tmp_path, "a", 0.008, None, 8.2, (0.40, 0.50), (0.30, 0.40)),
             _summary(tmp_path, "b", 0.016, None, 8.2, (0.45, 0.55), (0.30, 0.40))]
    lay = tmp_path / "layer.json"
    lay.write_text(json.dumps({"material": "m.toml", "rows": [
        {"run": "x", "source": "top_layer", "f": 1.0, "tau": 0.2, "phase_lag_rad": 0.5,
         "ci_low": 0.47, "ci_high": 0.53, "phase_lag_continuum_rad": 0.52},
        {"run": "x", "source": "camera", "f": 1.0, "tau": 0.2, "phase_lag_rad": 0.9,
         "ci_low": 0.8, "ci_high": 1.0, "phase_lag_continuum_rad": 0.52}]}))
    s = dl.drum_length(paths, tmp_path / "out", layer=lay)
    assert len(s["layer_same_grains"]) == 1
    x = s["layer_same_grains"][0]
    assert x["excess_rad"] == pytest.approx(-0.02) and x["excess_ci_high"] == pytest.approx(0.01)
    assert (tmp_path / "out" / "verdict.png").stat().st_size > 10_000
    assert "same grains (m.toml)" in (tmp_path / "out" / "summary.md").read_text()


def test_a_closed_drum_is_set_beside_the_periodic_slab_in_the_block(tmp_path):
    paths = [_summary(tmp_path, "a", 0.008, None, 8.2, (0.40, 0.50), (0.30, 0.40)),
             _summary(tmp_path, "b", 0.032, None, 8.2, (0.45, 0.55), (0.30, 0.40)),
             _summary(tmp_path, "c", 0.032, None, 8.2, (0.49, 0.55), (0.30, 0.40), caps=True)]
    s = dl.drum_length(paths, tmp_path / "out")
    block = dl.readme_block(s)
    # 2 Hz: closed 0.49 against periodic 0.45, both +-0.02: z = 1.96 * 0.04 / (sqrt 2 * 0.02)
    assert (f"| 32 | 2 | 0.144 | 22.80, 22.80 | 0.180, 0.180 | +0.190 ± 0.020 | +0.150 ± 0.020 | "
            f"{1.96 * 0.04 / (2 ** 0.5 * 0.02):+.2f} |") in block
    assert all(not e["n_runs"] == 3 for e in s["extrapolated"])     # the closed run is not fitted


def test_cli_refuses_a_missing_summary_in_one_line(tmp_path):
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-m", "harness.cli", "drum-length",
                          str(tmp_path / "none.json"), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "SUMMARY.json" in lines[0] and "none.json" in lines[0]
    assert not (tmp_path / "o").exists()


def test_realization_pairs_widen_every_row_of_their_frequency(tmp_path):
    """Two seeds at 16 mm whose excess differs by 0.10 and 0.02 rad at 2 and 3 Hz with
    half-widths 0.02: z = d / (sqrt 2 * 0.02 / 1.96); one pair per frequency, so the factor is
    pooled, k = sqrt((z1^2 + z2^2) / 2), and every row's interval is k times wider."""
    paths = [_summary(tmp_path, "a", 0.008, None, 8.2, (0.40, 0.50), (0.30, 0.40)),
             _summary(tmp_path, "b", 0.016, 15485863, 8.2, (0.45, 0.55), (0.30, 0.40)),
             _summary(tmp_path, "c", 0.016, 32452843, 8.2, (0.55, 0.57), (0.30, 0.40))]
    s = dl.drum_length(paths, tmp_path / "out")
    sig = 0.02 / dl.Z95
    z = np.array([0.10, 0.02]) / (math.sqrt(2) * sig)
    k = math.sqrt(np.mean(z ** 2))
    fac = {x["f"]: x for x in s["ensemble"]["factors"]}
    assert fac[2.0]["scope"] == "pooled" and fac[2.0]["factor"] == pytest.approx(k)
    for r in s["rows"]:
        assert r["ci_high_run"] - r["ci_low_run"] == pytest.approx(0.04)
        assert r["ci_high"] - r["ci_low"] == pytest.approx(0.04 * k)
        assert r["excess_ci_high"] - r["excess_ci_low"] == pytest.approx(0.04 * k)
    # the limit is fitted on the widened intervals: exact points, se scales with k
    plain = dl.fit_inverse_length([8.0, 16.0, 16.0], [0.1, 0.15, 0.25], [0.02 * k] * 3)
    e2 = next(e for e in s["extrapolated"] if e["f"] == 2.0)
    assert e2["fit_excess"]["se_a"] == pytest.approx(plain["se_a"])
    assert "Ensemble term" in dl.readme_block(s)
