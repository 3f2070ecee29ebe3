"""Deck rendering: deterministic, header-only differences, verbatim bodies, STL and rough
base geometry, resume headers; with real LIGGGHTS: the phase reference (the engine's mesh
position against the law at every dump, also across a restart) and wiggle's convention.
"""
from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from harness.dem import deck as deckmod
from harness.dem import mesh as meshmod
from harness.dem.spec import Spec

REPO = Path(__file__).resolve().parents[2]
EX = REPO / "dem_inputs" / "examples"
TEMPLATES = REPO / "dem_inputs" / "templates"
LIGGGHTS = shutil.which("liggghts") or "/usr/bin/liggghts"


def split(text: str) -> tuple[str, str]:
    head, body = text.split(deckmod.HEADER_MARK + "\n", 1)
    return head, body


@pytest.mark.parametrize("name", ["tiny-drum", "tiny-layer", "demo-drum"])
def test_render_byte_identical(tmp_path, name):
    s = Spec.from_toml(EX / f"{name}.toml")
    a = deckmod.render_deck(s, tmp_path / "a" / "deck")
    b = deckmod.render_deck(Spec.from_toml(s.to_toml()), tmp_path / "b" / "deck")
    assert a.input.read_bytes() == b.input.read_bytes()
    assert a.geometry.read_bytes() == b.geometry.read_bytes()
    assert a.variables == b.variables


@pytest.mark.parametrize("name,change,expect", [
    ("tiny-drum", {"grains.friction": 0.3}, {"mu_gg"}),
    ("tiny-drum", {"scene.omega": 2.0}, {"omega", "rot_period"}),
    ("tiny-layer", {"scene.theta": 0.45}, {"theta", "gy", "gz"}),
])
def test_changed_parameter_changes_only_header(tmp_path, name, change, expect):
    s = Spec.from_toml(EX / f"{name}.toml")
    a = deckmod.render_deck(s, tmp_path / "a" / "deck")
    b = deckmod.render_deck(s.replace(**change), tmp_path / "b" / "deck")
    ha, ba = split(a.input.read_text())
    hb, bb = split(b.input.read_text())
    assert ba == bb
    diff = {la.split()[1] for la, lb in zip(ha.splitlines(), hb.splitlines())
            if la != lb and la.startswith("variable")}
    assert diff == expect
    changed_comments = [la for la, lb in zip(ha.splitlines(), hb.splitlines())
                        if la != lb and not la.startswith("variable")]
    assert len(changed_comments) == 1 and "digest" in changed_comments[0]


@pytest.mark.parametrize("scene", ["drum", "layer"])
def test_body_is_template_verbatim_without_random_ids(tmp_path, scene):
    s = Spec.from_toml(EX / f"tiny-{scene}.toml")
    r = deckmod.render_deck(s, tmp_path / "deck")
    _, body = split(r.input.read_text())
    assert body == (TEMPLATES / f"{scene}.in").read_text()
    for m in re.finditer(r"^\s*(fix|dump|compute|region)\s+(\S+)", body, re.M):
        assert "$" not in m.group(2) and re.fullmatch(r"[a-z][a-z0-9]*", m.group(2)), m.group(0)
    # every variable the body uses is defined in the header or the body itself
    head, _ = split(r.input.read_text())
    defined = set(re.findall(r"^\s*variable\s+(\w+)", r.input.read_text(), re.M))
    used = set(re.findall(r"\$\{(\w+)\}", body)) | set(re.findall(r"\bv_(\w+)", body))
    assert used <= defined, used - defined
    assert "check/timestep/gran" in body


def test_drum_stl_geometry(tmp_path):
    s = Spec.from_toml(EX / "tiny-drum.toml")
    p1 = meshmod.write_drum_stl(s, tmp_path / "a.stl")
    p2 = meshmod.write_drum_stl(s, tmp_path / "b.stl")
    assert p1.read_bytes() == p2.read_bytes()
    text = p1.read_text()
    normals = np.array([[float(x) for x in ln.split()[2:5]] for ln in text.splitlines()
                        if ln.strip().startswith("facet normal")])
    verts = np.array([[float(x) for x in ln.split()[1:4]] for ln in text.splitlines()
                      if ln.strip().startswith("vertex")]).reshape(-1, 3, 3)
    n = s.scene.facets
    assert len(normals) == 2 * n == len(verts)
    R, L = s.scene.radius, s.slab_length
    cross = np.cross(verts[:, 1] - verts[:, 0], verts[:, 2] - verts[:, 0])
    unit = cross / np.linalg.norm(cross, axis=1)[:, None]
    assert np.allclose(unit, normals, atol=1e-12)            # winding agrees with normal
    centroid = verts.mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", normals, centroid) < 0)   # inward
    dist = -np.einsum("ij,ij->i", normals, verts[:, 0])          # plane distance to axis
    assert np.allclose(dist, R, rtol=1e-12)
    assert verts[..., 0].min() == 0.0 and verts[..., 0].max() == pytest.approx(L, abs=1e-15)
    # every triangle spans the whole periodic length (no seam)
    span = verts[..., 0].max(axis=1) - verts[..., 0].min(axis=1)
    assert np.allclose(span, L)


def test_layer_base_geometry(tmp_path):
    s = Spec.from_toml(EX / "tiny-layer.toml")
    a = meshmod.write_layer_data(s, tmp_path / "a.data").read_bytes()
    b = meshmod.write_layer_data(s, tmp_path / "b.data").read_bytes()
    assert a == b
    geo = meshmod.layer_geometry(s)
    P = np.array(geo["points"])
    d = s.grains.d_max
    assert P[:, 2].max() == 0.0 and P[:, 2].min() >= -s.scene.base_jitter * d - 1e-15
    # no overlap, periodic images included
    box = np.array([geo["lx"], geo["ly"]])
    dmin = np.inf
    for i in range(len(P)):
        dd = P[i, :2] - P[:, :2]
        dd -= box * np.round(dd / box)
        r = np.sqrt((dd ** 2).sum(1) + (P[i, 2] - P[:, 2]) ** 2)
        r[i] = np.inf
        dmin = min(dmin, r.min())
    assert dmin >= d
    assert dmin < 1.5 * d                                         # a rough, dense base
    changed = meshmod.layer_geometry(s.replace(**{"numerics.seed": 15485863}))
    assert not np.allclose(np.array(changed["points"])[:, 2], P[:, 2])


def test_restart_names_and_resume_header(tmp_path):
    s = Spec.from_toml(EX / "tiny-drum.toml")
    assert deckmod.restart_info("record-25200.33600.restart") == {
        "phase": 3, "step": 33600, "osc_start_step": 25200,
        "file": "record-25200.33600.restart"}
    assert deckmod.restart_info("settle.18200.restart")["phase"] == 2
    assert deckmod.restart_info("other.restart") is None
    run = tmp_path / "run"
    fresh = deckmod.render_deck(s, run / "deck")
    (run / "restart" / "record-25200.33600.restart").write_text("x")
    (run / "restart" / "settle.18200.restart").write_text("x")
    assert deckmod.latest_restart(run / "restart")["step"] == 33600
    res = deckmod.render_resume(s, run / "deck", "restart/record-25200.33600.restart", 33600)
    hf, bf = split(fresh.input.read_text())
    hr, br = split(res.input.read_text())
    assert bf == br
    assert "variable resume_phase equal 3" in hr
    assert "variable osc_start_step equal 25200" in hr
    assert "variable restart_file string restart/record-25200.33600.restart" in hr
    assert res.phase_reference["osc_start_step"] == 25200
    assert res.phase_reference["t0"] == pytest.approx(25200 * s.dt)
    # from the end of the settle phase: spin-up again, n0 decided by the resumed run
    res2 = deckmod.render_resume(s, run / "deck", "restart/settle.18200.restart")
    hr2, br2 = split(res2.input.read_text())
    assert br2 == bf
    assert "variable resume_phase equal 2" in hr2 and "variable osc_start_step equal -1" in hr2
    assert res2.phase_reference["osc_start_step"] is None


def test_engine_offset_equals_law_difference():
    s = Spec.from_toml(EX / "demo-drum.toml")
    n0 = 123450
    steps = n0 + np.arange(0, 60000, 97)
    t, t0 = steps * s.dt, n0 * s.dt
    from harness.dem import oscillation as osc
    c = s.forcing.table()
    law = osc.displacement(c, t, t0) - osc.displacement(c, t0, t0)
    assert np.abs(deckmod.engine_offset(s, steps, n0) - law).max() < 1e-15
    # velocity: the derivative of the displacement (central differences)
    h = 1e-6
    num = (osc.displacement(c, t + h, t0) - osc.displacement(c, t - h, t0)) / (2 * h)
    assert np.abs(osc.velocity(c, t, t0) - num).max() < 1e-8


# ----------------------------------------------------------------------------- engine
def run_engine(run_dir: Path, inp: Path, timeout=60) -> str:
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    with open(run_dir / "screen.txt", "w") as fh:     # not -screen none: segfaults with STL
        subprocess.run([LIGGGHTS, "-in", os.path.relpath(inp, run_dir), "-log",
                        "log.liggghts"], cwd=run_dir, stdout=fh, stderr=subprocess.STDOUT,
                       timeout=timeout, env=env, check=True)
    return (run_dir / "screen.txt").read_text()


def mesh_offsets(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """(steps, x of the vertices written at x = 0) from dump/mesh.<step>.stl: at rest those
    vertices are at x = 0, so their x is the mesh offset. dump mesh/stl prints 6 significant
    digits, i.e. a resolution of 5e-7 x |offset| (<= 5e-10 m for |offset| <= 1 mm)."""
    out = []
    for p in (run_dir / "dump").glob("mesh.*.stl"):
        step = int(p.name.split(".")[1])
        xs = np.array([float(ln.split()[1]) for ln in p.read_text().splitlines()
                       if ln.strip().startswith("vertex")])
        x0 = xs[xs < 0.5 * xs.max()]
        assert np.ptp(x0) <= 1e-6 * max(1e-9, np.abs(x0).max()) + 1e-12
        out.append((step, x0.mean()))
    out.sort()
    return np.array([o[0] for o in out]), np.array([o[1] for o in out])


def print_resolution(x: np.ndarray) -> np.ndarray:
    """Half a unit of the 6th significant digit of each printed value (%g)."""
    ax = np.maximum(np.abs(x), 1e-300)
    return 0.5 * 10.0 ** (np.floor(np.log10(ax)) - 5) * (1 + 1e-6) + 1e-18


def short_drum() -> Spec:
    s = Spec.from_toml(EX / "tiny-drum.toml")
    d = s.to_dict()
    d["forcing"]["components"] = [
        {"frequency": 5.0, "amplitude": 3e-4, "phase": 0.7},
        {"frequency": 11.0, "amplitude": 1e-4, "phase": -2.0},
        {"frequency": 23.0, "peak_acceleration": 0.5, "phase": 3.0}]
    d["schedule"].update({"fill_max_chunks": 2, "settle": 0.02, "spinup_chunk": 0.02,
                          "spinup_min_chunks": 1, "spinup_max_chunks": 1, "record": 0.2})
    d["output"]["checkpoint_interval"] = 0.1
    return Spec.from_dict(d)


@pytest.mark.engine
@pytest.mark.timeout(60)
def test_phase_reference_mesh_follows_law_across_restart(tmp_path):
    s = short_drum()
    run = tmp_path / "run"
    r = deckmod.render_deck(s, run / "deck")
    screen = run_engine(run, r.input)
    n0 = deckmod.parse_record_start(screen)
    assert n0 is not None and n0 % s.dump_every == 0
    steps, x = mesh_offsets(run)
    assert steps[0] == n0 and len(steps) == s.schedule.record * s.output.dump_rate + 1
    err = np.abs(x - deckmod.engine_offset(s, steps, n0))
    print(f"phase reference: {len(steps)} dumps, max |mesh x - law| = {err.max():.3e} m, "
          f"max |offset| = {np.abs(x).max():.3e} m")
    assert err.max() < 1e-9
    assert np.all(err <= print_resolution(x))         # exact up to the STL's 6 digits
    assert np.abs(x).max() > 3e-4                     # the law is not trivially zero
    # resume from the middle of the record: the re-issued fix keeps the law
    rst = sorted((run / "restart").glob(f"record-{n0}.*.restart"),
                 key=lambda p: deckmod.restart_info(p)["step"])
    mid = [p for p in rst if deckmod.restart_info(p)["step"] > n0][0]
    run2 = tmp_path / "resumed"
    (run2 / "restart").mkdir(parents=True)
    shutil.copy(mid, run2 / "restart" / mid.name)
    r2 = deckmod.render_resume(s, run2 / "deck", f"restart/{mid.name}")
    screen2 = run_engine(run2, r2.input)
    assert "DRUMRHEO resume phase 3" in screen2 and "DRUMRHEO done" in screen2
    steps2, x2 = mesh_offsets(run2)
    assert steps2[0] == deckmod.restart_info(mid)["step"] and steps2[-1] == steps[-1]
    err2 = np.abs(x2 - deckmod.engine_offset(s, steps2, n0))
    print(f"after restart at step {steps2[0]}: max |mesh x - law| = {err2.max():.3e} m")
    assert err2.max() < 1e-9
    assert np.all(err2 <= print_resolution(x2))


WIGGLE_DECK = """atom_style granular
atom_modify map array sort 0 0
boundary p f f
newton off
communicate single vel yes
units si
region box block 0 {L} -0.04 0.04 -0.04 0.04 units box
create_box 3 box
neighbor 0.001 bin
timestep {dt}
fix m1 all property/global youngsModulus peratomtype 5e6 5e6 5e6
fix m2 all property/global poissonsRatio peratomtype 0.25 0.25 0.25
fix m3 all property/global coefficientRestitution peratomtypepair 3 0.9 0.9 0.9 0.9 0.9 0.9 0.9 0.9 0.9
fix m4 all property/global coefficientFriction peratomtypepair 3 0.5 0.5 0.5 0.5 0.5 0.5 0.5 0.5 0.5
pair_style gran model hertz tangential history
pair_coeff * *
create_atoms 1 single 0.002 0 0 units box
set atom 1 diameter 0.002 density 2500
fix cyl all mesh/surface file drum.stl type 3
fix wall all wall/gran model hertz tangential history mesh n_meshes 1 meshes cyl
fix integr all nve/sphere
run {n1}
fix wig all move/mesh mesh cyl wiggle amplitude {A} 0. 0. period {T}
dump dm all mesh/stl {every} dump/mesh.*.stl
run {n2}
"""


@pytest.mark.engine
@pytest.mark.timeout(60)
def test_wiggle_convention_is_sin_from_issue_step(tmp_path):
    """Why the decks do not use wiggle. Measured: wiggle integrates the velocity
    A w cos(w k dt) of the END of each step k = 1..m after the issue step n1, so its offset is
    x_m = A w dt [sin(m th + th/2) / (2 sin(th/2)) - 1/2], th = w dt: sin-based, phase counted
    from the issue step (our phi = -pi/2), shifted by +th/2 and centred at -A th/2."""
    s = Spec.from_toml(EX / "tiny-drum.toml")
    run = tmp_path
    (run / "dump").mkdir()
    meshmod.write_drum_stl(s, run / "drum.stl")
    dt, n1, A, T = 1e-5, 137, 4e-4, 0.01
    (run / "in.wiggle").write_text(WIGGLE_DECK.format(L=s.slab_length, dt=dt, n1=n1, A=A, T=T,
                                                      every=50, n2=2000))
    run_engine(run, run / "in.wiggle")
    steps, x = mesh_offsets(run)
    th = 2 * np.pi * dt / T
    m = steps - n1
    discrete = A * th * (np.sin(m * th + th / 2) / (2 * np.sin(th / 2)) - 0.5)
    naive = A * np.sin(m * th)                            # the manual's X0 + A sin(w delta)
    from_zero = A * np.sin(steps * th)                    # phase counted from step 0
    e_discrete = np.abs(x - discrete).max()
    print(f"wiggle: max |x - discrete sum| = {e_discrete:.2e} m; |x - A sin(w delta)| = "
          f"{np.abs(x - naive).max():.2e} m (= A w dt / 2 x (1 - cos) = "
          f"{A * th:.2e} m at most); from step 0: {np.abs(x - from_zero).max():.2e} m")
    assert e_discrete < 1e-9
    assert np.abs(x - naive).max() == pytest.approx(A * th, rel=0.02)
    assert np.abs(x - from_zero).max() > 1e-4


def short_layer() -> Spec:
    s = Spec.from_toml(EX / "tiny-layer.toml")
    d = s.to_dict()
    d["forcing"]["components"] = [{"frequency": 5.0, "amplitude": 4e-4, "phase": 1.1},
                                  {"frequency": 13.0, "amplitude": 1e-4, "phase": -0.4}]
    d["schedule"].update({"settle": 0.02, "spinup_chunk": 0.02, "spinup_min_chunks": 1,
                          "spinup_max_chunks": 1, "record": 0.2})
    d["output"]["checkpoint_interval"] = 0.1
    return Spec.from_dict(d)


def base_offsets(run_dir: Path, ref_x: np.ndarray | None, L: float):
    """(steps, max-over-base x offsets) of the frozen base from dump/dump.<step>.bin."""
    from harness.dem.dump import dump_files, read_dump
    rows = []
    for step, p in dump_files(run_dir, "dump/dump.*.bin"):
        d = read_dump(p)[0].data
        rows.append((step, d["x"][d["type"] == 3]))
    rows.sort(key=lambda r: r[0])
    ref = rows[0][1] if ref_x is None else ref_x
    dx = np.array([(r[1] - ref + L / 2) % L - L / 2 for r in rows])
    return np.array([r[0] for r in rows]), dx, ref


@pytest.mark.engine
@pytest.mark.timeout(60)
def test_layer_base_follows_law_across_restart(tmp_path):
    s = short_layer()
    L = s.slab_length
    run = tmp_path / "run"
    r = deckmod.render_deck(s, run / "deck")
    n0 = deckmod.parse_record_start(run_engine(run, r.input))
    steps, dx, ref = base_offsets(run, None, L)
    assert steps[0] == n0
    law = deckmod.engine_offset(s, steps, n0)
    err = np.abs(dx - law[:, None]).max()
    assert err < 1e-12 and np.abs(law).max() > 4e-4
    rst = sorted(p for p in (run / "restart").glob(f"record-{n0}.*.restart")
                 if deckmod.restart_info(p)["step"] > n0)[0]
    run2 = tmp_path / "resumed"
    (run2 / "restart").mkdir(parents=True)
    shutil.copy(rst, run2 / "restart" / rst.name)
    r2 = deckmod.render_resume(s, run2 / "deck", f"restart/{rst.name}")
    assert "DRUMRHEO resume phase 3" in run_engine(run2, r2.input)
    steps2, dx2, _ = base_offsets(run2, ref, L)
    assert steps2[0] == deckmod.restart_info(rst)["step"] and steps2[-1] == steps[-1]
    err2 = np.abs(dx2 - deckmod.engine_offset(s, steps2, n0)[:, None]).max()
    print(f"layer base vs law: {err:.2e} m; after restart at {steps2[0]}: {err2:.2e} m")
    assert err2 < 1e-12


def test_binary_mixture_variables(tmp_path):
    d = Spec.from_toml(EX / "tiny-drum.toml").to_dict()
    d["grains"].update({"diameters": [0.004, 0.006], "volume_fractions": [0.3, 0.7]})
    d["scene"].pop("length")
    d["scene"]["radius"] = 0.04
    s = Spec.from_dict(d)
    v = deckmod.render_deck(s, tmp_path / "deck").variables
    assert (v["r1"], v["r2"]) == (0.002, 0.003)
    # counts by volume: x_i V_s / V_i, with V_s = fill pi R^2 L phi
    vs = 0.5 * math.pi * 0.04 ** 2 * s.slab_length * 0.6
    n1, n2 = 0.3 * vs / (math.pi * 0.004 ** 3 / 6), 0.7 * vs / (math.pi * 0.006 ** 3 / 6)
    assert (v["ngrains1"], v["ngrains2"]) == (round(n1), round(n2))
    assert v["ngrains"] == round(n1) + round(n2)
    assert s.slab_length == pytest.approx(10 * 0.006)       # the rule uses d_max
    assert s.dt <= s.numerics.dt_safety * ts_rayleigh(s) * (1 + 1e-12)   # smallest grain sets dt
    assert s.dt > 0.9 * s.numerics.dt_safety * ts_rayleigh(s)


def ts_rayleigh(s):
    from harness.dem import rayleigh as timestep
    return timestep.rayleigh_time_closed(0.002, 2500.0, 5e6, 0.25)


def test_layer_base_lateral_jitter_destroys_lattice_order():
    """Lateral jitter j (uniform +-j/2 cells in x): the base's structure factor at the lattice
    vector G = 4 pi / s_x along x is 1 for the plain lattice and E|S| = sin(2 pi j)/(2 pi j)
    with jitter (closed form of the uniform distribution's characteristic function)."""
    s = Spec.from_toml(EX / "tiny-layer.toml").replace(
        **{"scene.lx": 0.05, "scene.ly": 0.05})
    plain = meshmod.layer_geometry(s)
    P0 = np.array(plain["points"])
    nx = len(np.unique(np.round(P0[:, 1], 12)))        # rows
    sx = plain["lx"] / (len(P0) / nx)

    def S(P):
        return abs(np.exp(1j * 4 * np.pi * P[:, 0] / sx).mean())

    assert S(P0) == pytest.approx(1.0, abs=1e-9)
    j = 0.25
    J = np.array(meshmod.layer_geometry(s.replace(**{"scene.base_lateral_jitter": j}))["points"])
    assert np.array_equal(J[:, 2], P0[:, 2])            # the vertical jitter is unchanged
    assert (J[:, 0] >= 0).all() and (J[:, 0] < plain["lx"]).all()
    assert (J[:, 1] >= 0).all() and (J[:, 1] < plain["ly"]).all()
    expect = np.sin(2 * np.pi * j) / (2 * np.pi * j)    # 0.637
    assert S(J) == pytest.approx(expect, abs=4 / np.sqrt(len(J)))
    # no jitter given: the spec (and so its digest) is the one of before
    assert "base_lateral_jitter" not in s.to_toml()
