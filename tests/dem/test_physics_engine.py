"""Physical validity of the two scenes with real LIGGGHTS (tiny examples, <= 500 grains).

The tiny drum (dem_inputs/examples/tiny-drum.toml, 202 grains of 4 mm in a 3 cm drum
turning at 3 rad/s, 5 Hz axial forcing at 0.05 g) is rendered and run once for the module
(~10 s on one core); the tiny layer (248 grains of 4 mm, 6 d deep, 28 deg) likewise (~4 s).
References: the drum's angular velocity Omega (solid-body rotation of the deep grains),
the drum's velocity law (the grains' x-velocity component at f cannot exceed it), the
deck's own law for the drum/base position, and, for the layer, a monotone u_y(z).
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
from harness.dem.dump import dump_files, read_dump
from harness.dem.spec import Spec

REPO = Path(__file__).resolve().parents[2]
EX = REPO / "dem_inputs" / "examples"
LIGGGHTS = shutil.which("liggghts") or "/usr/bin/liggghts"

pytestmark = pytest.mark.engine


def run_case(name: str, root: Path) -> dict:
    spec = Spec.from_toml(EX / f"{name}.toml")
    run = root / name
    rd = deckmod.render_deck(spec, run / "deck")
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    with open(run / "screen.txt", "w") as fh:     # stdout to a file: -screen none segfaults
        subprocess.run([LIGGGHTS, "-in", "deck/in.liggghts", "-log", "log.liggghts"],
                       cwd=run, stdout=fh, stderr=subprocess.STDOUT, timeout=90, env=env,
                       check=True)
    screen = (run / "screen.txt").read_text()
    frames = []
    for step, p in dump_files(run, rd.dump_pattern):      # binary dump custom
        snap = read_dump(p)[0]
        frames.append((step, np.column_stack([snap.data[c] for c in snap.columns])))
    frames.sort(key=lambda f: f[0])
    return {"spec": spec, "run": run, "rendered": rd, "screen": screen,
            "steps": np.array([f[0] for f in frames]), "frames": [f[1] for f in frames],
            "n0": deckmod.parse_record_start(screen)}


@pytest.fixture(scope="module")
def drum(tmp_path_factory):
    return run_case("tiny-drum", tmp_path_factory.mktemp("dem-physics"))


@pytest.fixture(scope="module")
def layer(tmp_path_factory):
    return run_case("tiny-layer", tmp_path_factory.mktemp("dem-physics"))


def fit_at(t: np.ndarray, u: np.ndarray, *fs: float) -> list[tuple[float, float]]:
    """u ~ sum_j -U_j sin(2 pi f_j t + phi_j) + c0 + c1 t (joint least squares):
    returns [(U_j, phi_j), ...]."""
    cols = []
    for f in fs:
        w = 2 * math.pi * f
        cols += [np.cos(w * t), np.sin(w * t)]
    M = np.c_[tuple(cols) + (np.ones_like(t), t)]
    c, *_ = np.linalg.lstsq(M, u, rcond=None)
    # -U sin(wt + phi) = -U sin(phi) cos(wt) - U cos(phi) sin(wt)
    return [(math.hypot(c[2 * j], c[2 * j + 1]), math.atan2(-c[2 * j], -c[2 * j + 1]))
            for j in range(len(fs))]


def test_drum_fills_and_stays_inside(drum):
    s, v = drum["spec"], drum["rendered"].variables
    assert re.search(rf"DRUMRHEO fill_result atoms {v['ngrains']} target {v['ngrains']}",
                     drum["screen"])
    assert re.search(r"DRUMRHEO spinup_result steady [01] chunks \d+", drum["screen"])
    assert "Dangerous builds = 0" in drum["screen"]
    R = s.scene.radius
    for a in drum["frames"]:
        grains = a[a[:, 1] != 3]
        assert len(grains) == v["ngrains"] <= 500
        rp = np.hypot(grains[:, 4], grains[:, 5]) + grains[:, 2]
        assert rp.max() < R + 0.05 * s.grains.d_max          # overlap with the wall < 5 % d
    # the bed is half full: the mean height of the grains below the axis
    zs = np.concatenate([a[:, 5] for a in drum["frames"]])
    assert np.mean(zs < 0) > 0.6


def test_deep_grains_rotate_with_the_drum(drum):
    s = drum["spec"]
    R, d, Om = s.scene.radius, s.grains.d_max, s.scene.omega
    ws = []
    for a in drum["frames"]:
        y, z, vy, vz = a[:, 4], a[:, 5], a[:, 7], a[:, 8]
        rp = np.hypot(y, z)
        deep = (rp > R - d) & (z < -0.5 * R)       # the grains on the wall, low in the bed
        ws.append(np.mean((y[deep] * vz[deep] - z[deep] * vy[deep]) / rp[deep] ** 2))
    w = float(np.mean(ws))
    print(f"tiny drum: deep grains' angular velocity {w:.4f} rad/s, Omega = {Om} rad/s, "
          f"ratio {w / Om:.4f}")
    assert abs(w / Om - 1) < 0.05


def test_oscillation_reaches_the_grains(drum):
    s = drum["spec"]
    n0 = drum["n0"]
    assert n0 == drum["steps"][0]
    t = (drum["steps"] - n0) * s.dt
    ux = np.array([a[:, 6].mean() for a in drum["frames"]])
    (A, f, phiD), = s.forcing.table()
    # noise floor: a frequency that is not forced, fitted jointly
    (U, phiP), (Un, _) = fit_at(t, ux, f, 1.37 * f)
    UD = 2 * math.pi * f * A
    lag = (phiD - phiP + math.pi / 2) % (2 * math.pi) - math.pi / 2
    print(f"tiny drum: grains' mean u_x at f = {f} Hz: amplitude {U:.4e} m/s, drum "
          f"{UD:.4e} m/s (ratio {U / UD:.3f}), phase lag {lag:.3f} rad; unforced "
          f"{1.37 * f:.2f} Hz: {Un:.2e} m/s")
    # no larger than the drum's, within three times the measured noise floor (the bed's
    # solid-body part follows the drum rigidly: the ratio is close to 1 by physics)
    assert U <= UD + 3 * Un
    assert U > 0.3 * UD and U > 5 * Un
    assert -math.pi / 2 <= lag < 3 * math.pi / 2


def test_drum_mesh_position_is_the_law(drum):
    s, n0, run = drum["spec"], drum["n0"], drum["run"]
    errs, xmax = [], 0.0
    for p in (run / "dump").glob("mesh.*.stl"):
        step = int(p.name.split(".")[1])
        xs = np.array([float(ln.split()[1]) for ln in p.read_text().splitlines()
                       if ln.strip().startswith("vertex")])
        x0 = xs[xs < 0.5 * s.slab_length]
        errs.append(np.abs(x0 - deckmod.engine_offset(s, step, n0)).max())
        xmax = max(xmax, np.abs(x0).max())
    print(f"tiny drum: {len(errs)} mesh dumps, max |mesh x - law| = {max(errs):.3e} m "
          f"(|offset| <= {xmax:.2e} m, printed to 6 digits)")
    assert len(errs) == len(drum["steps"])
    assert max(errs) < 1e-9


def test_layer_flows_faster_toward_the_surface(layer):
    s = layer["spec"]
    d = s.grains.d_max
    z = np.concatenate([a[a[:, 1] != 3, 5] for a in layer["frames"]])
    vy = np.concatenate([a[a[:, 1] != 3, 7] for a in layer["frames"]])
    top = np.quantile(z, 0.98)
    edges = np.linspace(0.0, top, 6)
    prof = [vy[(z >= lo) & (z < hi)].mean() for lo, hi in zip(edges[:-1], edges[1:])]
    print("tiny layer u_y(z): " + ", ".join(f"{0.5 * (lo + hi) / d:.1f} d: {u:.3f} m/s"
                                            for lo, hi, u in zip(edges[:-1], edges[1:], prof)))
    assert all(b > a for a, b in zip(prof[:-1], prof[1:]))
    assert prof[-1] > 3 * max(prof[0], 1e-6) and prof[-1] > 0.02
    # downhill is +y; no mean flow across the slope beyond the forcing's reach
    vx = np.concatenate([a[a[:, 1] != 3, 6] for a in layer["frames"]])
    assert abs(vx.mean()) < 0.1 * prof[-1]


def test_layer_base_follows_the_law(layer):
    s, n0 = layer["spec"], layer["n0"]
    L = s.slab_length
    ref = None
    errs = []
    for step, a in zip(layer["steps"], layer["frames"]):
        base = a[a[:, 1] == 3]
        assert len(base) == layer["rendered"].variables["nbase"]
        if ref is None:
            ref = base[:, 3].copy()
            assert step == n0
        dx = base[:, 3] - ref
        dx = (dx + L / 2) % L - L / 2                    # periodic wrap
        errs.append(np.abs(dx - deckmod.engine_offset(s, step, n0)).max())
        assert np.abs(base[:, 7:9]).max() == 0.0           # frozen in y and z
    print(f"tiny layer: base x offset vs law over {len(errs)} dumps: {max(errs):.2e} m")
    assert max(errs) < 1e-9


def test_engine_timestep_check_agrees(drum):
    """LIGGGHTS' own check/timestep/gran (thermo column f_tscheck[1] = dt / t_Rayleigh)
    against harness.dem.rayleigh's closed form; its Hertz fraction stays below our limit."""
    from harness.dem import rayleigh as ts
    s = drum["spec"]
    rows = []
    cols = None
    for ln in drum["screen"].splitlines():
        w = ln.split()
        if w[:2] == ["Step", "Atoms"]:
            cols = w
            continue
        if cols and len(w) == len(cols) and w[0].isdigit() and int(w[1]) > 0:
            rows.append([float(w[4]), float(w[5])])
        elif w and w[0] == "Loop":
            cols = None
    a = np.array(rows)
    ray, hertz = a[:, 0], a[:, 1]
    ours = s.dt / ts.rayleigh_time(s)
    print(f"dt/t_Rayleigh: LIGGGHTS {ray[ray > 0][0]:.8f}, harness.dem.rayleigh {ours:.8f}; "
          f"dt/t_Hertz (LIGGGHTS) max {hertz.max():.4f}")
    assert np.allclose(ray[ray > 0], ours, rtol=1e-6)
    assert 0 < hertz.max() < ts.HERTZ_LIMIT


def test_binary_mixture_fills_by_volume_fractions(tmp_path):
    """Each species is inserted to its own count (N_i = x_i V_solid / V_i): a single
    distribution would insert the large grains first and fall short of the small ones."""
    d = Spec.from_toml(EX / "tiny-drum.toml").to_dict()
    d["grains"].update({"diameters": [0.004, 0.005], "volume_fractions": [0.5, 0.5]})
    d["scene"]["length"] = 0.01
    d["schedule"].update({"settle": 0.02, "spinup_chunk": 0.02, "spinup_min_chunks": 1,
                          "spinup_max_chunks": 1, "record": 0.02})
    s = Spec.from_dict(d)
    run = tmp_path / "mix"
    rd = deckmod.render_deck(s, run / "deck")
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    with open(run / "screen.txt", "w") as fh:
        subprocess.run([LIGGGHTS, "-in", "deck/in.liggghts"], cwd=run, stdout=fh,
                       stderr=subprocess.STDOUT, timeout=90, env=env, check=True)
    snap = read_dump(dump_files(run, rd.dump_pattern)[-1][1])[0]
    a = np.column_stack([snap.data[c] for c in snap.columns])
    n1, n2 = (a[:, 1] == 1).sum(), (a[:, 1] == 2).sum()
    assert (n1, n2) == (rd.variables["ngrains1"], rd.variables["ngrains2"])
    assert set(a[a[:, 1] == 1, 2]) == {0.002} and set(a[a[:, 1] == 2, 2]) == {0.0025}
    v1, v2 = n1 * 0.004 ** 3, n2 * 0.005 ** 3
    print(f"mixture: {n1} x 4 mm + {n2} x 5 mm, volume fraction of the small ones "
          f"{v1 / (v1 + v2):.3f} (spec 0.5)")
    assert abs(v1 / (v1 + v2) - 0.5) < 0.02
