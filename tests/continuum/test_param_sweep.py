"""Sweep planning (admissibility, counts), curves vs the closed form, dedup/resume/pool identity, CLI."""
from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from continuum import linear
from continuum import param_sweep as S
from continuum.tools.errors import InputError
from continuum.params import LayerParams

SMALL = {"d": [1e-3, 3e-3], "theta_deg": [20.0, 24.0], "h": [7e-3, 15e-3], "mu_s": [0.36, 0.39],
         "mu_2": [0.6]}


def test_default_plan_counts_and_reasons():
    plan = S.plan_sweep()
    d = S.drop_summary(plan)
    assert d["total"] == 3 * 11 * 5 * 4 * 4 == 2640
    # kept = 15 (d, h) x 4 mu_2 x (#theta > atan mu_s for each mu_s), counted independently
    n_theta = sum(sum(1 for t in range(18, 29) if t > math.degrees(math.atan(ms)))
                  for ms in (0.33, 0.36, 0.39, 0.42))
    assert d["kept"] == 15 * 4 * n_theta == 1920 and d["kept"] > 800
    assert d["below_atan_mu_s"] == 720 and d["above_atan_mu_2"] == 0
    assert all(r["theta_deg"] == 18.0 or "atan(mu_s)" in r["reason"] for r in plan.dropped)
    assert all(np.allclose(f, np.geomspace(0.5, 4, 10)) for f in plan.freqs)
    plan = S.plan_sweep(grid={"mu_2": [0.40], "mu_s": [0.33]}, freq_mode="tau")
    assert S.drop_summary(plan)["above_atan_mu_2"] > 0
    for L, f in zip(plan.layers, plan.freqs):
        assert np.allclose(L.tau(f), np.geomspace(0.01, 3, 10))


def test_amplitude_specs():
    L = LayerParams()
    assert S.parse_amplitude("linear") == ("linear", 0.0)
    assert S.parse_amplitude("0.1") == ("ratio", 0.1)
    amp = S.parse_amplitude("disp:1e-4")
    assert np.allclose(S.amplitude_ratio(amp, L, [1.0, 2.0]), 2 * np.pi * np.array([1, 2]) * 1e-4 / L.u_top)
    with pytest.raises(InputError, match="amplitude"):
        S.parse_amplitude("loud")
    with pytest.raises(InputError, match="freq_mode"):
        S.plan_sweep(freq_mode="octave")


def test_linear_sweep_collapses_onto_closed_form():
    plan = S.plan_sweep(grid=SMALL, amplitude="linear")
    res = S.run_sweep(plan, workers=1, progress=False)
    tab = res["table"]
    c = {k: i for i, k in enumerate(S.COLUMNS)}
    tau = tab[:, c["tau"]]
    assert np.all(tab[:, c["ok"]] == 1)
    err = np.abs(tab[:, c["phase_lag_rad"]] - linear.phase_lag(tau))
    assert np.max(err) < 5e-4       # this grid reaches tau ~ 0.66; tau ~ 11: the test below


def test_finite_amplitude_curve_against_small_amplitude():
    L = LayerParams(theta_deg=23, mu_s=0.38, mu_2=0.6)
    f = L.freq([0.05, 0.3, 1.0, 2.0])
    c0 = S.response_curve(L, f, "linear")
    c1 = S.response_curve(L, f, 1e-3)
    c2 = S.response_curve(L, f, 0.1)
    assert np.max(np.abs(c1["phase_lag_rad"] - c0["phase_lag_rad"])) < 2e-5   # O(a^2) = ~7 a^2
    assert np.all(c2["phase_lag_rad"] > c0["phase_lag_rad"])        # faster mean flow, more lag
    assert 4.1 < c2["du_top_rel"][2] / 0.01 < 4.5                    # measured fact at tau = 1


def test_dedup_pool_and_resume_give_identical_tables(tmp_path):
    plan = S.plan_sweep(grid=SMALL, amplitude=0.1, freq_mode="tau", n_freq=4)
    full = S.run_sweep(plan, workers=1, progress=False)
    ded = S.run_sweep(plan, workers=1, dedup=True, progress=False)
    assert ded["n_solved_curves"] < full["n_solved_curves"]
    assert ded["n_solved_curves"] == len({L.scaled_key() for L in plan.layers})
    np.testing.assert_allclose(ded["table"], full["table"], rtol=1e-10, atol=1e-12)
    out = str(tmp_path)
    r1 = S.run_sweep(plan, workers=2, out_dir=out, chunk_curves=2, progress=False)
    np.testing.assert_allclose(r1["table"], full["table"], rtol=1e-10, atol=1e-12)
    chunks = sorted(os.listdir(os.path.join(out, "chunks", os.listdir(os.path.join(out, "chunks"))[0])))
    assert len(chunks) == math.ceil(plan.n_curves / 2) and not any("tmp" in c for c in chunks)
    # a killed run: one chunk missing -> only that one is recomputed
    d = os.path.join(out, "chunks", os.listdir(os.path.join(out, "chunks"))[0])
    os.remove(os.path.join(d, chunks[1]))
    r2 = S.run_sweep(plan, workers=1, out_dir=out, chunk_curves=2, progress=False)
    assert r2["resumed_chunks"] == len(chunks) - 1
    np.testing.assert_allclose(r2["table"], full["table"], rtol=1e-10, atol=1e-12)


def test_table_roundtrip(tmp_path):
    plan = S.plan_sweep(grid={**SMALL, "d": [2e-3], "h": [1e-2]}, amplitude="linear", n_freq=3)
    res = S.run_sweep(plan, workers=1, progress=False)
    p = str(tmp_path / "t.csv")
    S.write_table(p, res["table"], {"x": 1})
    tab, cols, meta = S.read_table(p)
    assert cols == S.COLUMNS and meta == {"x": 1}
    np.testing.assert_allclose(tab, res["table"], rtol=1e-9)


def test_cli_sweep_and_collapse(tmp_path, capsys):
    from harness.cli import main
    out = str(tmp_path / "sw")
    assert main(["continuum", "sweep", "--quick", "--amplitude", "0.1", "--workers", "1",
                 "--json", "--out", out]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["curves"] == 5 and d["dropped"] == 1 and d["failed_points"] == 0
    assert main(["continuum", "collapse", "--quick", "--workers", "1", "--json", "--out", out]) == 0
    rows = [json.loads(x) for x in capsys.readouterr().out.strip().splitlines()]
    assert [r["amplitude"] for r in rows] == ["linear", "0.1", "disp:1e-4"]
    assert rows[0]["max_abs_dev_rad"] < 5e-4 < rows[1]["max_abs_dev_rad"]
    assert os.path.getsize(rows[0]["png"]) > 10000
    assert main(["continuum", "sweep", "--quick", "--amplitude", "-3", "--out", out]) == 2


def test_fixed_displacement_curve_large_amplitude_matches_auto_nt():
    """a up to ~2 u_top along a fixed-displacement curve: the raised Nt agrees with nt='auto'."""
    from continuum import periodic as P
    L = LayerParams(d=3e-3, theta_deg=20.0, h=7e-3, mu_s=0.36, mu_2=0.64)   # slowest layer
    f = np.array([0.5, 2.0, 4.0])
    c = S.response_curve(L, f, "disp:1e-4")
    assert c["a"].max() > 1.0
    for j in range(f.size):
        r = P.solve_periodic(20.0, 0.36, 0.64, float(c["tau"][j]), float(c["a"][j]), nt="auto")
        assert abs(c["phase_lag_rad"][j] - r.phase_lag_rad) < 1e-4


def test_worst_physical_sweep_point_within_1e4_of_closed_form():
    """The physical-frequency sweep reaches tau ~ 11 (slowest layer at 4 Hz). With the per-point
    grid (n_cells='auto', the time-domain rule response.auto_cells(tau, a)) every point of that
    curve is within 1e-4 rad of the closed form at small amplitude, in the a -> 0 limit and through
    the nonlinear harmonic-balance Newton at a = 1e-4; the old fixed 120-cell grid is not (the
    check can fail: 2.6e-3 rad at tau = 11)."""
    plan = S.plan_sweep(amplitude="linear")
    k = int(np.argmax([L.t_eta for L in plan.layers]))
    L, f = plan.layers[k], plan.freqs[k]
    tau = L.tau(f)
    assert tau.max() > 10.0                                   # the sweep's worst point is here
    exact = linear.phase_lag(tau)
    for amp in ("linear", 1e-4):
        c = S.response_curve(L, f, amp)
        err = np.abs(c["phase_lag_rad"] - exact)
        assert np.max(err) < 1e-4, (amp, err)
        assert c["n_cells"][np.argmax(tau)] > 600 and c["n_cells"][np.argmin(tau)] == 120
    fixed = S.response_curve(L, f, "linear", n_cells=120)
    assert np.max(np.abs(fixed["phase_lag_rad"] - exact)) > 2e-3
    # finite amplitude at the same point: the sweep's Nt (16 above tau = 3) equals nt="auto"
    from continuum import periodic as P
    c = S.response_curve(L, f[-2:], 0.1)
    r = P.solve_periodic(L.theta_deg, L.mu_s, L.mu_2, float(c["tau"][-1]), 0.1, nt="auto")
    assert abs(c["phase_lag_rad"][-1] - r.phase_lag_rad) < 1e-6


def _blas_threads():
    from threadpoolctl import threadpool_info
    return [d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"]


def test_pool_workers_use_one_blas_thread_parent_untouched():
    """The sweep's pool initializer limits BLAS to 1 thread in each worker (2 workers x OpenBLAS'
    default threads spun on 2 cores in the numpy twin at large Nt), and leaves the parent alone."""
    from concurrent.futures import ProcessPoolExecutor
    pytest.importorskip("threadpoolctl")
    before = _blas_threads()
    with ProcessPoolExecutor(max_workers=1, initializer=S._limit_blas_threads) as ex:
        inside = ex.submit(_blas_threads).result()
    assert inside and all(n == 1 for n in inside)
    assert _blas_threads() == before
