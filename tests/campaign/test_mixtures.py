"""``drumrheo mixtures``: the response of a two-size drum per size class.

Engine-free: the per-dump class means and the volume-mean diameter against closed forms; a
constructed bed whose small and large surface grains move with known, different lags is
recovered through the drum campaign's top-layer rule and the fit. With LIGGGHTS: two tiny
two-size drum runs end to end (CLI), the per-dump means conserve the top layer's momentum
over the classes, the summary keeps the segregation part and carries no NaN."""
from __future__ import annotations

import json
import math
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from harness.campaign import mixtures as M

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "dem"))


def test_class_means_and_volume_mean_diameter_closed_form():
    # 3 small (d 1) and 2 large (d 2) in the top layer, 1 large below it
    r = np.array([0.5, 0.5, 0.5, 1.0, 1.0, 1.0])
    vel = np.zeros((6, 3))
    vel[:, 0] = [1.0, 2.0, 3.0, 10.0, 20.0, 99.0]
    top = np.array([1, 1, 1, 1, 1, 0], bool)
    got = M.class_means(vel, r, top, M.split_diameter(r))
    assert got["small"][:2] == (2.0, 3)
    assert math.isnan(got["large"][0]) and got["large"][1] == 2      # < MIN_CLASS_COUNT: a gap
    assert got["all"][0] == pytest.approx(36.0 / 5) and got["all"][1] == 5
    # d_v = sum d^4 / sum d^3 = (3 + 2 * 16) / (3 + 2 * 8)
    assert got["all"][2] == pytest.approx(35.0 / 19.0, rel=1e-14)
    assert got["small_fraction"] == pytest.approx(0.6)
    assert M.volume_mean_diameter([1, 1, 1, 2, 2]) == pytest.approx(35.0 / 19.0, rel=1e-14)
    # by volume fractions: 3 * 1 : 2 * 8 -> f = (3/19, 16/19), d_v = sum f_i d_i
    assert M.volume_mean_diameter([1, 1, 1, 2, 2]) == pytest.approx(3 / 19 + 2 * 16 / 19)
    assert M.split_diameter([0.0005] * 4) is None
    assert M.split_diameter([0.0005, 0.001]) == pytest.approx(2 * math.sqrt(0.0005 * 0.001))


def test_mix_of_the_contract_specs():
    def spec(name):
        return tomllib.loads((REPO / "dem_inputs" / "examples" / name).read_text())
    assert M.mix_of(spec("mixture-50.toml")) == pytest.approx(0.5)
    assert M.mix_of(spec("mixture-75.toml")) == pytest.approx(0.75)
    assert M.mix_of({"grains": {"diameters": [0.002], "volume_fractions": [1.0]}}) == 0.0
    assert M.mix_of({"grains": {"diameters": [0.001], "volume_fractions": [1.0]}}) == 1.0


def _bed(rng, n_small=3000, n_large=400, R=0.05):
    """A flat bed y in [-R, R], z in [-2 cm, 0] of 1 and 2 mm grains, sorted so that every
    column's top has both sizes."""
    y = rng.uniform(-R, R, n_small + n_large)
    z = rng.uniform(-0.02, 0.0, n_small + n_large)
    r = np.r_[np.full(n_small, 0.0005), np.full(n_large, 0.001)]
    z -= r                                           # tops below z = 0
    pos = np.column_stack([np.zeros_like(y), y, z])
    return pos, r


def test_constructed_bed_recovers_each_class_lag():
    """Small and large surface grains moving as the drum delayed by lag_c + noise: the top-layer
    rule, the class split and fit_response give each class's lag back inside its interval."""
    from harness.campaign.drum import drum_regions
    from harness.measure.top_layer import BaseLaw, fit_response
    rng = np.random.default_rng(3)
    pos, r = _bed(rng)
    split = M.split_diameter(r)
    d_mean = 2 * float(np.mean(r))
    _, top, _, _ = drum_regions(pos, r, d_mean, 1.0)
    assert top.sum() > 50
    f, V = 2.0, 0.02
    law = BaseLaw((V / (2 * math.pi * f),), (f,), (0.0,))
    lags = {"small": 0.3, "large": 0.9}
    t = np.arange(400) * 0.01
    ux = {c: np.empty(t.size) for c in M.SIZE_CLASSES}
    for k, tk in enumerate(t):
        vel = np.zeros_like(pos)
        small = 2 * r < split
        for c, m in (("small", small), ("large", ~small)):
            # the drum's own velocity delayed by lag / (2 pi f): a lag of ``lag`` rad
            u = float(law.velocity(np.array([tk - lags[c] / (2 * math.pi * f)]))[0])
            vel[m, 0] = u + rng.normal(0, 0.01, m.sum())
        got = M.class_means(vel, r, top, split)
        for c in M.SIZE_CLASSES:
            ux[c][k] = got[c][0]
    for c, lag in lags.items():
        row = fit_response(t, ux[c], law, n_boot=200)[0]
        assert row["ci_low"] < lag < row["ci_high"], (c, row["phase_lag_rad"])
        assert abs(row["phase_lag_rad"] - lag) < 0.05
    # all = the count-weighted mean: its lag lies between the two classes'
    row = fit_response(t, ux["all"], law, n_boot=200)[0]
    assert lags["small"] < row["phase_lag_rad"] < lags["large"]


def test_precision_closed_form_and_its_half_width_projection():
    """The CPU-against-half-width figures by hand, and their premise: fit_response's interval
    on a record 4x as long is about half as wide (AR(1) noise, the medians of 5 seeds)."""
    from harness.measure.top_layer import BaseLaw, fit_response
    rows = [{"size_class": "all", "ci_low": 0.0, "ci_high": 0.12, "record_s": 10.0},
            {"size_class": "all", "ci_low": 0.0, "ci_high": 0.20, "record_s": 10.0},
            {"size_class": "all", "ci_low": 0.0, "ci_high": 0.08, "record_s": 10.0},
            {"size_class": "small", "ci_low": 0.0, "ci_high": 2.0, "record_s": 10.0}]
    p = M.precision(rows, 100.0, {"record_start.step": 500, "end_step": 1000})
    assert p["hw_median_rad"] == pytest.approx(0.06) and p["hw_max_rad"] == pytest.approx(0.10)
    assert p["record_step_share"] == pytest.approx(0.5)
    # (0.06 / 0.03)^2 = 4: the record 4x, the other half of the CPU unchanged
    assert p["record_s_for_target"] == pytest.approx(40.0)
    assert p["cpu_min_for_target"] == pytest.approx(100.0 * (0.5 + 0.5 * 4))
    p = M.precision(rows, 100.0, {"record_start.step": 500, "end_step": 1000,
                                  "fill_result.atoms": 600})
    assert p["grains"] == 600 and p["grain_steps_per_cpu_s"] == pytest.approx(600 * 1000 / 6000)
    assert M.precision(rows, 100.0, {})["cpu_min_for_target"] is None
    assert M.precision(rows, 100.0, {})["grain_steps_per_cpu_s"] is None
    assert M.precision(rows[3:], 100.0, {}) is None
    f, V, dt = 2.0, 0.02, 0.1
    law = BaseLaw((V / (2 * math.pi * f),), (f,), (0.0,))
    ratio = []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        t = np.arange(1600) * dt
        e = np.zeros(t.size)
        for k in range(1, t.size):               # correlated over ~3 samples, as a slab's mean
            e[k] = 0.7 * e[k - 1] + rng.normal(0, 0.01)
        u = law.velocity(t - 0.5 / (2 * math.pi * f)) + e
        hw = [0.5 * (r["ci_high"] - r["ci_low"]) for r in
              (fit_response(t[:n], u[:n], law, n_boot=200)[0] for n in (400, 1600))]
        ratio.append(hw[0] / hw[1])
    assert 1.5 < float(np.median(ratio)) < 2.7, ratio


def test_seed_pooled_closed_form():
    """Two seeds of one state: the inverse-variance mean of the excess and 1/sqrt(sum hw^-2) by
    hand; a third run with another slab pools with nothing; a row without a continuum is left
    out."""
    def run(name, seed, L, rows):
        return {"run": name, "mix": 1.0, "start": "one size", "d_sizes": [0.001],
                "slab_length": L, "omega": 1.13, "seed": seed,
                "rows": [{"size_class": "all", "f": f, "phase_lag_rad": c + e,
                          "ci_low": c + e - hw, "ci_high": c + e + hw,
                          "phase_lag_continuum_rad": c, "excess_rad": e}
                         for f, c, e, hw in rows]}
    runs = [run("a", 1, 0.004, [(3.0, 1.0, 0.06, 0.03), (4.0, 1.2, 0.0, 0.05)]),
            run("b", 2, 0.004, [(3.0, 0.9, 0.00, 0.06), (4.0, 1.2, 0.0, 0.05)]),
            run("c", 3, 0.008, [(3.0, 1.0, 0.50, 0.01)])]
    runs[1]["rows"][1].update(phase_lag_continuum_rad=None, excess_rad=None)
    pool = M.seed_pooled(runs)
    assert len(pool) == 1 and pool[0]["runs"] == ["a", "b"] and pool[0]["seeds"] == [1, 2]
    w1, w2 = 1 / 0.03 ** 2, 1 / 0.06 ** 2
    assert pool[0]["excess_rad"] == pytest.approx((0.06 * w1 + 0.0 * w2) / (w1 + w2))
    assert pool[0]["half_width_rad"] == pytest.approx((w1 + w2) ** -0.5)
    assert M.seed_pooled(runs[:1] + runs[2:]) == []


def test_redraw_from_the_summary_alone_keeps_its_numbers(tmp_path):
    """``drumrheo mixtures-figures`` (redraw) on a copy of the committed campaign: summary.json
    unchanged as data, the README block the committed one, a figure written."""
    import shutil
    src = REPO / "dem_inputs" / "campaigns" / "mixtures"
    for name in ("summary.json", "README.md"):
        shutil.copy(src / name, tmp_path / name)
    from harness.cli import main
    assert main(["mixtures-figures", str(tmp_path / "summary.json")]) == 0
    assert (json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))
            == json.loads((src / "summary.json").read_text(encoding="utf-8")))
    assert (tmp_path / "README.md").read_text() == (src / "README.md").read_text()
    assert (tmp_path / "mixtures_dphi.png").stat().st_size > 10_000


def test_committed_seed_pool_is_that_of_its_rows():
    """The committed summary's seed_pooled is seed_pooled of its own runs and rows."""
    doc = json.loads((REPO / "dem_inputs" / "campaigns" / "mixtures" / "summary.json")
                     .read_text(encoding="utf-8"))
    assert doc["seed_pooled"] and doc["seed_pooled"] == M.seed_pooled(M.runs_of_summary(doc))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from test_drum_start_engine import two_start_runs
    # tiny-drum's own 3 rad/s: the surface flows within the short spin-up
    return two_start_runs(tmp_path_factory.mktemp("mixtures") / "runs", "mix",
                          **{"schedule.record": 0.4, "output.dump_rate": 100.0,
                             "scene.omega": 3.0})


@pytest.mark.engine
def test_class_means_conserve_the_top_layer(runs):
    """Per dump, count-weighted class means add up to the whole top layer's mean (where all
    three are present), and the classes' counts add up to the top layer's."""
    from harness.run import Run
    s = M.mixture_series(Run(runs["mixed"]), progress=False)
    n, ux = s["n"], s["ux"]
    assert np.array_equal(n["small"] + n["large"], n["all"])
    ok = np.isfinite(ux["small"]) & np.isfinite(ux["large"])
    assert ok.sum() >= 10
    mom = (n["small"] * ux["small"] + n["large"] * ux["large"])[ok]
    np.testing.assert_allclose(mom, (n["all"] * ux["all"])[ok], rtol=1e-12, atol=1e-15)
    assert s["split"] == pytest.approx(2 * math.sqrt(0.0015 * 0.0025))


@pytest.mark.engine
def test_mixtures_command_end_to_end_keeps_segregation(runs, tmp_path, capsys):
    from harness.cli import main
    from harness.report import segregation as S
    out = tmp_path / "mixtures"
    out.mkdir()
    summ = out / "summary.json"
    (out / "README.md").write_text(f"# x\n\n{S.BLOCK_START}\n{S.BLOCK_END}\n\n"
                                   f"{M.BLOCK_START}\n{M.BLOCK_END}\n")
    assert main(["segregation", str(runs["mixed"]), str(runs["layered"]), "--out", str(out),
                 "--summary", str(summ)]) == 0
    mat = REPO / "dem_inputs" / "materials" / "glass-2mm-cal.toml"
    assert main(["mixtures", str(runs["mixed"]), str(runs["layered"]), "--out", str(out),
                 "--material", str(mat), "--n-boot", "50", "--json"]) == 0
    text = summ.read_text()
    assert "NaN" not in text and "Infinity" not in text
    doc = json.loads(text)
    assert [r["run"] for r in doc["segregation"]] == ["mix-mixed", "mix-layered"]
    rows = doc["rows"]
    assert rows and all(set(M.ROW_KEYS) <= set(x) for x in rows)
    assert {x["size_class"] for x in rows} <= set(M.SIZE_CLASSES)
    assert {x["run"] for x in rows if x["size_class"] == "all"} == {"mix-mixed", "mix-layered"}
    for x in rows:
        assert x["mix"] == 0.0                    # 3 and 5 mm grains: no 1 mm ones
        assert x["f"] == 5.0 and x["ci_low"] <= x["phase_lag_rad"] <= x["ci_high"]
    # tau = t_eta f with the run's own u_top and theta (continuum.params)
    from continuum.params import t_eta_from_u_top
    r0 = doc["runs"][0]
    th = math.radians(r0["theta_deg"])
    assert rows[0]["tau"] == pytest.approx(t_eta_from_u_top(r0["u_top"], math.tan(th), th) * 5.0)
    assert doc["u_top_estimator"].startswith("dem_surface")
    # the segregation command again keeps the rows
    assert main(["segregation", str(runs["mixed"]), "--out", str(out), "--summary", str(summ)]) == 0
    assert json.loads(summ.read_text())["rows"] == rows
    readme = (out / "README.md").read_text()
    assert "| run | class | f [Hz] |" in readme and "| mix-mixed | all | 5 |" in readme
    assert "| run | start | slab | turn |" in readme
    assert (out / "mixtures_dphi.png").stat().st_size > 10_000


def test_continuum_at_the_measured_u_top_does_not_see_d():
    """The stated approximation's reach: with u_top measured, d (and I0) only set u_top, so the
    finite-amplitude layer at d = 1 mm and 2 mm is the same; u_top itself does move it."""
    from continuum.material import load_material
    from harness.measure.top_layer import BaseLaw
    from harness.report.layer_compare import continuum_at_forcing
    mat = load_material(REPO / "dem_inputs" / "materials" / "glass-2mm-cal.toml")
    law = BaseLaw((0.002,), (2.0,), (0.0,))
    th, h = math.radians(22.3), 0.0146

    def lag(u_top, d):
        return continuum_at_forcing(None, law, u_top, th, h, d, material=mat,
                                    solver="response")["phase_lag_rad"][0]
    a, b = lag(0.18, 0.001), lag(0.18, 0.002)
    assert a == pytest.approx(b, abs=1e-9)
    assert abs(lag(0.12, 0.002) - b) > 0.05       # t_eta = 3 u_top / (2 mu g cos theta)
