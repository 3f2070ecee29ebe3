"""harness.campaign.drum on hand-built drum results with known truth.

References: a tilted packing (the test_camera packing, several superposed components) whose
surface row lags the drum by a given delta_phi per component and whose deeper rows follow the
drum: both sources (all top-layer grains, camera) must return that lag, tau must be
continuum.params' t_eta f at the packing's own surface speed, and summary.json must carry the
contract keys with finite values. Coverage of the camera route's interval on synthetic tracks
whose grains share a time-correlated (collective) velocity noise, against the bootstrap over
tracks, which must not cover (binomial bounds over repeated records).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from harness import cli
from harness.measure.top_layer import BaseLaw
from harness.measure.phase import wrap_pi
from harness.tracks import format as T

R = 1e-3                                      # grain radius [m]
FPS = 250.0
T_REC = 2.0                                   # record [s]
LAW = BaseLaw((0.4e-3, 0.15e-3), (2.0, 5.0), (0.3, -1.0))
LAG = (0.45, 1.2)                             # surface row behind the drum [rad]
RATIO = (0.8, 0.5)
U_SURF = 0.005                                # downhill speed of the surface row [m/s] (slow: the
                                              # uphill end it uncovers stays outside the central chord)


class DrumPacking:
    """A results-like tilted square packing: the surface row flows downhill at U_SURF and
    oscillates along x with ratio x the drum amplitude and LAG behind it; deeper rows are
    carried with the drum (lag 0, ratio 1). Dumps at FPS on the law's clock + t_ref."""

    def __init__(self, theta_deg=25.0, t_ref=0.01):
        self.theta, self.t_ref = math.radians(theta_deg), t_ref
        self.L = 8 * R
        self.time = t_ref + np.arange(int(T_REC * FPS)) / FPS
        tl = self.time - t_ref
        self.drum_displacement = LAW.displacement(tl)
        self.scene = {"slab_length": self.L, "x_lo": 0.0, "kind": "drum",
                      "forcing": [list(c) for c in zip(LAW.A, LAW.f, LAW.phi)]}
        self.attrs = {"scene": "drum", "spec_digest": "hand-built", "dt": 1e-5,
                      "phase_reference": json.dumps({"t0": t_ref})}
        sp = 2.02 * R
        X, S, N = np.meshgrid(np.arange(4) * sp + R, np.arange(-30, 30) * sp,
                              np.arange(5) * sp + R, indexing="ij")
        self.x0, self.s0, self.n0 = X.ravel(), S.ravel(), N.ravel()
        self.id = np.arange(self.x0.size) + 1
        self.top = self.n0 < 1.5 * R
        self.u = np.where(self.top, U_SURF, 0.0)

    def _x(self, t):
        """Axial displacement and velocity of the top row and of the rest."""
        xt = vt = xb = vb = 0.0
        for A, f, p, lag, ra in zip(LAW.A, LAW.f, LAW.phi, LAG, RATIO):
            w = 2 * np.pi * f
            xt, vt = xt + ra * A * np.cos(w * t + p - lag), vt - ra * A * w * np.sin(w * t + p - lag)
            xb, vb = xb + A * np.cos(w * t + p), vb - A * w * np.sin(w * t + p)
        return np.where(self.top, xt, xb), np.where(self.top, vt, vb)

    def dump(self, k):
        t = self.time[k] - self.t_ref
        c, s = math.cos(self.theta), math.sin(self.theta)
        e_down, e_norm = np.array([c, -s]), np.array([s, c])
        yz = (self.s0 + self.u * t)[:, None] * e_down[None, :] - self.n0[:, None] * e_norm[None, :]
        dx, ux = self._x(t)
        vel = np.column_stack([ux, self.u[:, None] * e_down[None, :]])
        return {"id": self.id, "type": np.ones_like(self.id), "radius": np.full(self.id.size, R),
                "pos": np.column_stack([np.mod(self.x0 + dx, self.L), yz]), "vel": vel,
                "time": self.time[k], "step": k}


def write_run(path, cpu_s=120.0):
    """The packing as a finished run folder: results.h5, spec.toml, status.json with the
    CPU time of its one engine segment and the record markers."""
    from harness.dem.store import ResultsWriter, RunDir
    pk = DrumPacking()
    rd = RunDir(path).create()
    w = ResultsWriter(rd)
    for k in range(len(pk.time)):
        w.append(k * 400, float(pk.time[k]), pk.dump(k), float(pk.drum_displacement[k]), 0.0)
    w.finalize(pk.attrs, pk.scene, {"step": [0]})
    (rd.path / "spec.toml").write_text('name = "hand"\n[scene]\nkind = "drum"\nomega = 1.131\n'
                                       'length = 0.008\n')
    n0, n1 = 100_000, 100_000 + int(T_REC / 1e-5)
    rd.write_status(state="done", segments=[{"index": 0, "start_step": 0, "cpu_time_s": cpu_s}],
                    markers={"record_start.step": n0, "record_start.end_step": n1,
                             "record_start.dt": 1e-5})
    return rd.path, pk


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    base = tmp_path_factory.mktemp("drumcamp")
    run, pk = write_run(base / "hand-drum")
    cal = base / "cal.toml"
    cal.write_text('[calibration]\nparam = "grains.friction"\nvalue = 0.3\ntheta_deg = 23.1\n'
                   'target_deg = 23.0\n\n[[runs]]\nvalue = 0.3\ntheta_deg = 23.1\n')
    out = base / "out"
    argv = ["drum-campaign", str(run), "--out", str(out), "--calibration", str(cal),
            "--window", "1.0", "--n-boot", "50", "--json"]
    assert cli.main(argv) == 0
    return out, pk


def test_both_sources_return_the_lag_and_tau(campaign):
    from continuum.params import t_eta_from_u_top
    out, pk = campaign
    s = json.loads((out / "summary.json").read_text())
    th = math.radians(s["theta_deg"])
    assert s["theta_deg"] == pytest.approx(25.0, abs=0.5)
    # the camera sees the surface row (u_top of its grains) and so does the top layer
    assert s["u_top"] == pytest.approx(U_SURF, rel=1e-3)
    rows = s["rows"]
    assert {r["source"] for r in rows} == {"top_layer", "camera"}
    assert [r["contract"] for r in rows] == [r["source"] == "top_layer" for r in rows]
    for r in rows:
        k = list(LAW.f).index(r["f"])
        assert wrap_pi(r["phase_lag_rad"] - LAG[k]) == pytest.approx(0.0, abs=2e-3)
        assert r["ci_low"] <= r["phase_lag_rad"] <= r["ci_high"]
        tau = t_eta_from_u_top(s["u_top"], math.tan(th), th) * r["f"]
        assert r["tau"] == pytest.approx(tau, rel=1e-9)
        assert r["cpu_min"] == pytest.approx(2.0)
    top = [r for r in rows if r["source"] == "top_layer"]
    assert all(r["amplitude_ratio"] == pytest.approx(RATIO[i], rel=1e-3) for i, r in enumerate(top))


def test_summary_has_the_contract_keys_with_finite_values(campaign):
    out, _ = campaign
    text = (out / "summary.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    s = json.loads(text)
    for k in ("theta_deg", "u_top", "h"):
        assert isinstance(s[k], float) and math.isfinite(s[k])
    assert s["calibration"]["parameters"]["value"] == 0.3 and len(s["calibration"]["runs"]) == 1
    for r in s["rows"]:
        for k in ("f", "tau", "d", "omega", "phase_lag_rad", "ci_low", "ci_high", "cpu_min"):
            assert isinstance(r[k], (int, float)) and math.isfinite(r[k]), (k, r[k])
        assert "phase_lag_continuum_rad" in r          # null: no material file given
    # windows: full (2 s), the first 1 s, the halves; both sources; the cost of each length is
    # the preparation + L at the record's CPU rate (120 CPU-s over 300,000 steps, 200,000 of
    # them the 2 s record at dt = 1e-5)
    tab = s["cost_vs_ci"]["table"]
    assert {x["window"] for x in tab} == {"full", "first_1s", "half_1", "half_2"}
    assert {x["source"] for x in tab} == {"top_layer", "camera"}
    per_step = 120.0 / 300_000
    for x in tab:
        want = (100_000 * per_step + x["record_s"] / 1e-5 * per_step) / 60
        assert x["cpu_min"] == pytest.approx(want, rel=1e-4)
    for k in ("fig2_dphi_vs_f", "fig3_collapse", "cost_vs_ci", "mu_vs_tan_theta"):
        assert (out / f"{k}.png").stat().st_size > 10_000
    md = (out / "summary.md").read_text()
    assert "fig3_collapse.png" in md and "p = 1/2" in md


def test_scaling_exponent_is_read_from_the_windows():
    from harness.campaign.drum import scaling_exponent
    g = [{"record_s": L, "ci_half_rad": 0.3 * L ** -0.7} for L in (1.0, 2.0, 4.0)]
    h = [{"record_s": L, "ci_half_rad": 0.05 * L ** -0.7} for L in (3.0, 6.0)]
    assert scaling_exponent([g, h]) == pytest.approx(0.7, abs=1e-12)
    assert math.isnan(scaling_exponent([g[:1]]))


def shared_noise_tracks(rng, n_part=120, fps=500.0, n=1048, sd_shared=12.0, tc=0.1):
    """Tracks in px: every grain oscillates with LAG behind the drum, plus a velocity noise
    shared by all grains (Ornstein-Uhlenbeck, sd px/s, correlation tc) and its own walk."""
    t = np.arange(n) / fps
    a = math.exp(-1 / (fps * tc))
    us = np.empty(n)
    us[0] = rng.normal() * sd_shared
    e = rng.normal(size=n) * sd_shared * math.sqrt(1 - a * a)
    for i in range(1, n):
        us[i] = a * us[i - 1] + e[i]
    Xs = np.cumsum(us) / fps
    s = 1e3 / 0.1                                                  # px per m at 0.1 mm/px
    resp = sum(RATIO[k] * LAW.A[k] * s * np.cos(2 * np.pi * F2[k] * t + LAW.phi[k] - LAG[k])
               for k in range(2))
    fr, pid, x, y = [], [], [], []
    for p in range(n_part):
        fr.append(np.arange(n))
        pid.append(np.full(n, p))
        x.append(100 + 3 * p + resp + Xs + np.cumsum(rng.normal(0, 20.0 / fps, n)))
        y.append(rng.uniform(0, 50) + 400.0 * t)
    df = pd.DataFrame(dict(frame=np.concatenate(fr), particle=np.concatenate(pid),
                           x=np.concatenate(x), y=np.concatenate(y)))
    xd = sum(LAW.A[k] * s * np.cos(2 * np.pi * F2[k] * t + LAW.phi[k]) for k in range(2))
    meta = T.make_meta(fps=fps, mm_per_px=0.1, image_width=512, image_height=512,
                       camera={"model": "synthetic"}, source={"kind": "video", "path": "syn"}, t0=0.0)
    return T.Tracks(df, pd.DataFrame(dict(frame=np.arange(n), x_drum=xd)), meta).validate()


F2 = (3 / 2.096, 7 / 2.096)                   # the demo's commensurate pair


@pytest.mark.slow
def test_camera_interval_covers_with_shared_noise_where_the_bootstrap_does_not():
    from harness.campaign.drum import camera_interval_rows
    law = BaseLaw(LAW.A, F2, LAW.phi)
    rng = np.random.default_rng(5)
    hit = {"ci": 0, "boot": 0}
    n_rec = 40
    for rec in range(n_rec):
        rows = camera_interval_rows(shared_noise_tracks(rng), law, n_boot=100, seed=rec)
        for k, r in enumerate(rows):
            hit["ci"] += r["ci_low"] <= r["phase_lag_rad"] - wrap_pi(r["phase_lag_rad"] - LAG[k]) <= r["ci_high"]
            hit["boot"] += r["ci_boot_low"] <= r["phase_lag_rad"] - wrap_pi(r["phase_lag_rad"] - LAG[k]) <= r["ci_boot_high"]
    cov = {k: v / (2 * n_rec) for k, v in hit.items()}
    print("coverage", cov)
    # 80 intervals: binomial sd 0.024 at 0.95
    assert cov["ci"] >= 0.88
    assert cov["boot"] <= 0.6


def test_record_windows_leave_out_the_switch_on():
    from harness.campaign.drum import record_windows
    dt = 0.002
    w = {name: (i0, i1) for name, i0, i1 in record_windows(6101, dt, (2.096,), f_min=0.5,
                                                           skip=0.2)}
    assert w["full"] == (100, 6101)                    # 12.0 s: whole periods of k/12 s
    assert (w["full"][1] - w["full"][0]) * dt == pytest.approx(12.0, abs=1.5 * dt)
    assert w["first_2.096s"] == (100, 100 + 1048)
    assert w["half_1"][0] == 100 and w["half_2"][1] <= 6101
    assert record_windows(6101, dt, (), f_min=0.5)[0] == ("full", 0, 6101)


def test_top_layer_series_is_cached_beside_the_tracks(tmp_path):
    """Reference: the extraction without a cache. The second call reads the cache (a cache
    file rewritten with marked values under the same key is what it returns, the file is not
    rewritten), a changed top_depth or a rewritten results.h5 re-extracts, a broken cache file
    is a miss."""
    import os
    from harness.campaign.drum import (drum_series, read_series_cache, series_key,
                                                write_series_cache)
    run, _ = write_run(tmp_path / "hand-drum")
    ref = drum_series(run, progress=False)
    cache = tmp_path / "tracks" / "hand-drum.top_layer.npz"
    first = drum_series(run, progress=False, cache=cache)
    assert first.meta["cache"] == "written" and cache.is_file()
    st = cache.stat()
    second = drum_series(run, progress=False, cache=cache)
    assert second.meta["cache"] == "read"
    assert (cache.stat().st_ino, cache.stat().st_mtime_ns) == (st.st_ino, st.st_mtime_ns)
    for s in (first, second):
        for n in ("ux_top", "us_top", "n_top", "theta", "t"):
            np.testing.assert_array_equal(getattr(s, n), getattr(ref, n))
        assert s.d == ref.d and s.base_check == ref.base_check
    # the values come from the file: mark them and read them back
    key = series_key(run, 1.0)
    got = read_series_cache(cache, key, ref.t.size)
    write_series_cache(cache, key, dict(got, ux=got["ux"] + 1.0))
    np.testing.assert_array_equal(drum_series(run, progress=False, cache=cache).ux_top,
                                  ref.ux_top + 1.0)
    # another parameter: extracted again (and the cache now holds that one)
    deep = drum_series(run, top_depth=2.0, progress=False, cache=cache)
    assert deep.meta["cache"] == "written"
    np.testing.assert_array_equal(deep.n_top, drum_series(run, top_depth=2.0,
                                                          progress=False).n_top)
    assert np.nanmean(deep.n_top) > np.nanmean(ref.n_top)
    # a rewritten results.h5 (new mtime): extracted again
    h5 = run / "results.h5"
    os.utime(h5, ns=(h5.stat().st_atime_ns, h5.stat().st_mtime_ns + 10**9))
    assert drum_series(run, top_depth=2.0, progress=False, cache=cache).meta["cache"] == "written"
    cache.write_bytes(b"PK\x03\x04 not a whole file")
    again = drum_series(run, progress=False, cache=cache)
    assert again.meta["cache"] == "written"
    np.testing.assert_array_equal(again.ux_top, ref.ux_top)
