"""The material file, the DEM spec / run readers, and the CLI contracts built on them
(``continuum response|periodic --spec/--run [--material] --json``, ``continuum steady --material``)."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from continuum.dem_input import law_from_doc, law_from_run, run_flow_state
from continuum.tools.errors import InputError
from continuum.material import band, load_material

ROOT = Path(__file__).resolve().parents[2]
LAYER_SPEC = ROOT / "dem_inputs" / "examples" / "paper-layer-d2mm.toml"
TINY_SPEC = ROOT / "dem_inputs" / "examples" / "tiny-layer.toml"
DRUM_SPEC = ROOT / "dem_inputs" / "examples" / "demo-drum.toml"

MATERIAL = """
[material]
name = "test-glass"
d = 0.002
rho_p = 2500.0
[law]
mu_s = 0.38
mu_2 = 0.60
I0 = 0.279
phi = 0.6
[law.ci95]
mu_s = [0.37, 0.39]
mu_2 = [0.58, 0.62]
I0 = [0.25, 0.31]
phi = [0.58, 0.62]
{boot}
[provenance]
command = "test"
"""


def _material(tmp_path, boot=True, **repl):
    rng = np.random.default_rng(1)
    b = ""
    if boot:
        ms = 0.38 + 0.005 * rng.standard_normal(30)
        b = ("[law.bootstrap]\n"
             f"mu_s = {[float(x) for x in np.round(ms, 6)]}\n"
             f"mu_2 = {[float(x) for x in np.round(0.60 + 0.01 * rng.standard_normal(30), 6)]}\n"
             f"I0 = {[float(x) for x in np.round(0.279 + 0.015 * rng.standard_normal(30), 6)]}\n")
    text = MATERIAL.replace("{boot}", b)
    for k, v in repl.items():
        text = text.replace(k, v)
    p = tmp_path / "mat.toml"
    p.write_text(text)
    return p


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "harness.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=ROOT, timeout=600)


def test_material_loads_validates_and_samples(tmp_path):
    m = load_material(_material(tmp_path))
    assert m.name == "test-glass" and m.band_source == "bootstrap" and len(m.samples(10)) == 10
    lay = m.layer(23.0, 0.01)
    assert lay.mu_s == 0.38 and lay.i0 == 0.279 and lay.phi == 0.6 and lay.d == 0.002
    m2 = load_material(_material(tmp_path, boot=False))
    assert m2.band_source == "ci95"
    s = m2.samples(400)
    sd = np.std([x["mu_2"] for x in s])
    assert abs(sd - 0.04 / 3.92) < 0.15 * 0.04 / 3.92               # sd = CI width / 3.92
    for bad, field in [("mu_2 = 0.60", "law.mu_2"), ("I0 = [0.25, 0.31]", "law.ci95.I0"),
                       ("d = 0.002", "material.d")]:
        repl = {"mu_2 = 0.60": "mu_2 = 0.30", "I0 = [0.25, 0.31]": "I0 = [0.25]",
                "d = 0.002": "d = -1.0"}[bad]
        with pytest.raises(InputError) as e:
            load_material(_material(tmp_path, **{bad: repl}))
        assert e.value.field == field
    # as the harness writes it (tomli_w): unknown intervals as nan, a failed bootstrap draw, phi(I)
    m3 = load_material(_material(tmp_path, **{"phi = [0.58, 0.62]": "phi = [nan, nan]",
                                              "[provenance]": "[phi_of_I]\nphi_max = 0.62\nb = 0.2\n[provenance]"}))
    assert m3.ci95["phi"] is None and m3.phi_of_I == {"phi_max": 0.62, "b": 0.2}
    assert m3.layer(23.0, 0.01).phi == pytest.approx(0.62 - 0.2 * m3.layer(23.0, 0.01).i_star)
    assert all(s_["phi"] == 0.6 for s_ in m3.samples(5))            # bootstrap has no phi; CI unknown
    p4 = _material(tmp_path)
    head, boot = p4.read_text().split("[law.bootstrap]")
    boot = boot.replace("I0 = [", "I0 = [nan, -1.0, ", 1)
    boot = boot.replace("mu_s = [", "mu_s = [0.38, 0.38, ", 1).replace("mu_2 = [", "mu_2 = [0.6, 0.6, ", 1)
    p4.write_text(head + "[law.bootstrap]" + boot)
    m4 = load_material(p4)
    assert m4.bootstrap_dropped == 2 and len(m4.bootstrap["mu_s"]) == 30
    assert band([1.0, 2.0, 3.0, 4.0]) == pytest.approx([1.075, 3.925])
    assert band([1.0]) is None


def law_from_spec(path):
    """A spec as drumrheo hands it to the continuum: the harness's one spec parser, then the
    continuum's reader of the flow-state schema."""
    from harness.dem.spec import load_spec
    return law_from_doc(load_spec(path).continuum_input(), str(path), {"spec": str(path)})


def test_spec_reader_takes_the_forcing_and_the_layer():
    di = law_from_spec(LAYER_SPEC)
    f0, ns = di.law.harmonics()
    assert (f0, ns) == (0.5, (1, 2, 4, 8)) and di.scene == "layer"
    assert di.theta_deg == pytest.approx(26.0, abs=1e-4) and di.h == 0.01 and di.d == 0.002
    c = di.law.components[3]                 # peak_acceleration 0.0392 at 4 Hz -> A = a/(2 pi f)^2
    assert c.displacement == pytest.approx(0.0392 / (2 * math.pi * 4.0) ** 2)
    dd = law_from_spec(DRUM_SPEC)
    assert dd.law.harmonics()[1] == (3, 7) and dd.theta_deg is None and dd.law.components[1].phase == 1.0


def _run_dir(tmp_path, how):
    rd = tmp_path / f"run-{how}"
    rd.mkdir()
    (rd / "spec.toml").write_text(TINY_SPEC.read_text())
    (rd / "status.json").write_text(json.dumps({"state": "done"}))
    flow = {"theta": math.radians(27.5), "h": 0.02, "u_top_dem": 0.4, "d": 0.0041}
    if how == "json":
        (rd / "flow_state.json").write_text(json.dumps(flow))
    else:
        import h5py
        with h5py.File(rd / ("results.h5" if how == "results" else "tracks.h5"), "w") as f:
            f.attrs["flow_state" if how == "results" else "flow"] = json.dumps(flow)
    return rd


@pytest.mark.parametrize("how", ["json", "results", "tracks"])
def test_run_reader_takes_the_measured_flow_state(tmp_path, how):
    rd = _run_dir(tmp_path, how)
    fs = run_flow_state(rd)
    assert fs["theta_deg"] == pytest.approx(27.5) and fs["u_top"] == 0.4 and fs["d"] == 0.0041
    from harness.dem.spec import load_spec
    # an old run's flow file without the forcing: its spec, read by the harness, gives it
    with pytest.raises(InputError, match="holds its forcing"):
        law_from_run(rd)
    di = law_from_run(rd, spec_doc=load_spec(rd / "spec.toml").continuum_input())
    assert di.measured["h"] == 0.02 and di.law.harmonics()[1] == (1,)


def test_run_without_a_flow_state_or_unfinished_is_refused(tmp_path):
    rd = tmp_path / "bare"
    rd.mkdir()
    (rd / "spec.toml").write_text(TINY_SPEC.read_text())
    with pytest.raises(InputError, match="flow_state"):
        law_from_run(rd)
    from harness.dem.spec import load_spec
    with pytest.raises(InputError, match="flow_state"):
        law_from_run(rd, spec_doc=load_spec(rd / "spec.toml").continuum_input())
    (rd / "status.json").write_text(json.dumps({"state": "failed"}))
    r = _cli("continuum", "response", "--run", rd, "--json")     # the harness reads status.json
    assert r.returncode == 2 and "finished run" in r.stderr and "'failed'" in r.stderr, r.stderr


def test_cli_response_spec_material_json_contract(tmp_path):
    mat = _material(tmp_path)
    r = _cli("continuum", "response", "--spec", TINY_SPEC, "--material", mat, "--band-samples", "8", "--json")
    assert r.returncode == 0, r.stderr
    rows = [json.loads(x) for x in r.stdout.splitlines()]
    assert len(rows) == 1
    row = rows[0]
    for k in ("f", "tau", "a", "phase_lag_rad", "amplitude_ratio", "u_top", "t_eta", "phase_lag_band"):
        assert k in row, k
    lo, hi = row["phase_lag_band"]
    assert lo < row["phase_lag_rad"] < hi and hi - lo < 1.0
    assert row["f"] == 5.0 and row["theta_deg"] == pytest.approx(28.0, abs=1e-3)
    # the same through the harmonic balance (periodic), within the 1e-4 rad of the defaults
    p = _cli("continuum", "periodic", "--spec", TINY_SPEC, "--material", mat, "--json")
    assert p.returncode == 0, p.stderr
    prow = json.loads(p.stdout.splitlines()[0])
    assert abs(prow["phase_lag_rad"] - row["phase_lag_rad"]) < 1e-4
    assert "phase_lag_band" not in prow or prow["phase_lag_band"] is None or len(prow["phase_lag_band"]) == 2


def test_cli_response_freq_with_material_band(tmp_path):
    mat = _material(tmp_path, boot=False)
    r = _cli("continuum", "response", "--freq", "2", "--theta", "24", "--material", mat, "--band-samples",
             "6", "--json")
    assert r.returncode == 0, r.stderr
    row = json.loads(r.stdout.splitlines()[0])
    lo, hi = row["phase_lag_band"]
    assert lo < row["phase_lag_rad"] < hi and row["band_source"] == "ci95" and row["band_used"] == 6


def test_cli_run_uses_the_measured_u_top(tmp_path):
    rd = _run_dir(tmp_path, "json")
    png = tmp_path / "law.png"
    r = _cli("continuum", "response", "--run", rd, "--json", "--plot", png)
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10000
    row = json.loads(r.stdout.splitlines()[0])
    th = math.radians(27.5)
    assert row["u_top"] == 0.4 and row["d"] == 0.0041 and row["h"] == 0.02
    assert row["t_eta"] == pytest.approx(3 * 0.4 / (2 * math.tan(th) * 9.81 * math.cos(th)))
    assert row["tau"] == pytest.approx(row["t_eta"] * 5.0)


def test_cli_bad_inputs_one_line_exit_2(tmp_path):
    mat = _material(tmp_path, **{"mu_2 = 0.60": "mu_2 = 0.30"})
    for args in (["continuum", "response", "--spec", TINY_SPEC, "--material", mat, "--json"],
                 ["continuum", "response", "--spec", DRUM_SPEC, "--json"],
                 ["continuum", "periodic", "--spec", tmp_path / "missing.toml"],
                 ["continuum", "response", "--json"],
                 ["continuum", "steady", "--material", mat, "--theta", "23", "--h", "0.01"],
                 ["continuum", "response", "--freq", "2", "--band-samples", "5"],
                 ["continuum", "periodic", "--freq", "1", "--nt", "abc"],
                 ["continuum", "periodic", "--spec", TINY_SPEC, "--nt", "7"],
                 ["bench", "continuum", "--workers", "0", "--out", tmp_path / "b"],
                 ["bench", "continuum", "--sections", "cold_start,nope", "--out", tmp_path / "b"]):
        r = _cli(*args)
        assert r.returncode == 2, (args, r.stderr)
        assert "Traceback" not in r.stderr and r.stdout == ""
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "b").exists()                 # refused before any work


def test_cli_steady_material_bands(tmp_path):
    mat = _material(tmp_path)
    r = _cli("continuum", "steady", "--material", mat, "--theta", "23", "--h", "0.01", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["mu_s"] == 0.38 and d["material"] == "test-glass" and d["band_source"] == "bootstrap"
    lo, hi = d["u_top_band"]
    assert lo < d["u_top"] < hi
    assert d["t_eta_band"][0] < d["t_eta"] < d["t_eta_band"][1]


def test_run_with_the_forcing_in_its_flow_state_file_needs_nothing_else(tmp_path):
    """flow_state.json as the harness writes it (forcing [[A, f, phase]], zero slots left in):
    no spec.toml, no status.json, and the law is the file's; a malformed sinusoid is named."""
    rd = tmp_path / "run"
    rd.mkdir()
    doc = {"theta": math.radians(24.0), "h": 0.016, "u_top": 0.18, "d": 0.002, "scene": "drum",
           "name": "hand", "record_s": 8.0,
           "forcing": [[0.004, 0.5, 0.0], [0.0, 0.0, 0.0], [0.0013, 3.0, 2.0]]}
    (rd / "flow_state.json").write_text(json.dumps(doc))
    di = law_from_run(rd)
    assert [c.f for c in di.law.components] == [0.5, 3.0]
    assert [c.displacement for c in di.law.components] == [0.004, 0.0013]
    assert [c.phase for c in di.law.components] == [0.0, 2.0]
    assert di.measured["u_top"] == 0.18 and di.measured["theta_deg"] == pytest.approx(24.0)
    assert di.source == {"run": str(rd), "flow_state": str(rd / "flow_state.json")}
    doc["forcing"][0] = [0.004, -1.0, 0.0]
    (rd / "flow_state.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="frequency"):
        law_from_run(rd)
