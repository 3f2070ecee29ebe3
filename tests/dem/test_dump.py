"""Parsers of LIGGGHTS output on canned files from a real run (see tests/data/dem/README.md).

References are independent of the parser under test: a line-by-line pure-Python reading,
the thermo's own atom count and kinetic energy (the engine's sum) against what the dumped
velocities give, and the rotation about x leaving the mesh's x extent unchanged.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from harness.dem import dump

DATA = Path(__file__).resolve().parents[1] / "data" / "dem"
RHO = 2500.0


def _naive(path: Path) -> dict:
    """Reference parse: line by line, no numpy/pandas."""
    lines = path.read_text().splitlines()
    out, i = {}, 0
    while i < len(lines):
        assert lines[i] == "ITEM: TIMESTEP"
        step, n = int(lines[i + 1]), int(lines[i + 3])
        cols = lines[i + 8].split()[2:]
        rows = [[float(v) for v in ln.split()] for ln in lines[i + 9:i + 9 + n]]
        out[step] = (cols, rows)
        i += 9 + n
    return out


@pytest.mark.parametrize("name", ["dump.1500.txt", "all_g6.txt"])
def test_dump_matches_line_by_line_reading(name):
    path = DATA / name
    snaps = dump.read_dump(path)
    ref = _naive(path)
    assert [s.step for s in snaps] == sorted(ref)
    for s in snaps:
        cols, rows = ref[s.step]
        assert s.columns == cols
        assert s.natoms == len(rows)
        for k, c in enumerate(cols):
            np.testing.assert_array_equal(s.data[c], [r[k] for r in rows])


def test_multi_snapshot_file_and_empty_snapshot():
    snaps = dump.read_dump(DATA / "all_g6.txt")
    assert [s.step for s in snaps] == [0, 500, 1000, 1500]
    assert snaps[0].natoms == 0                       # before insertion
    assert all(s.natoms == 40 for s in snaps[1:])
    np.testing.assert_allclose(snaps[1].box, [[0, 0.004], [-0.021, 0.021], [-0.021, 0.021]])


def test_particles_sorted_and_shaped():
    p = dump.particles(dump.read_dump(DATA / "dump.1500.txt")[0])
    assert p["pos"].shape == (40, 3) and p["vel"].shape == (40, 3)
    assert np.all(np.diff(p["id"]) > 0) and p["id"].dtype == np.int64
    assert p["type"].dtype == np.int32 and np.all(p["radius"] == 0.001)
    # every grain inside the drum (R = 2 cm minus a radius, with a small overlap allowed)
    r = np.hypot(p["pos"][:, 1], p["pos"][:, 2])
    assert np.all(r < 0.02 - 0.001 + 1e-4)


def test_full_and_g6_dumps_agree_to_six_digits():
    full = dump.particles(dump.read_dump(DATA / "dump.1500.txt")[0])
    g6 = dump.particles(dump.read_dump(DATA / "all_g6.txt")[-1])
    np.testing.assert_array_equal(full["id"], g6["id"])
    np.testing.assert_allclose(g6["pos"], full["pos"], rtol=5.1e-6, atol=1e-12)
    assert np.abs(g6["pos"] - full["pos"]).max() > 0      # the default format does round


def test_thermo_against_the_dumps():
    text = (DATA / "log.liggghts").read_text()
    th = dump.read_thermo(text)
    assert th["step"][0] == 0 and th["step"][-1] == 1500
    assert np.all(np.diff(th["step"]) > 0)                 # duplicate run boundaries merged
    assert set(th) >= {"step", "atoms", "kineng", "rke"}
    k = int(np.flatnonzero(th["step"] == 1500)[0])
    assert th["atoms"][k] == 40
    p = dump.particles(dump.read_dump(DATA / "dump.1500.txt")[0])
    m = RHO * 4.0 / 3.0 * math.pi * p["radius"] ** 3
    ke = 0.5 * np.sum(m * np.sum(p["vel"] ** 2, axis=1))
    # the engine prints 8 significant digits of its own sum
    assert ke == pytest.approx(th["kineng"][k], rel=1e-7)


def test_thermo_progress_rows():
    seen: list = []
    assert dump.thermo_progress("    Step    Atoms         KinEng            rke ", seen) is None
    assert dump.thermo_progress("    1250       40  1.2e-05  3e-07 ", seen) == 1250
    assert dump.thermo_progress("Loop time of 0.04 on 1 procs", seen) is None
    assert dump.thermo_progress("1250 40", seen) is None      # wrong column count


def test_mesh_stl_dump():
    rest = dump.read_stl_vertices(DATA / "drum.stl")
    moved = dump.read_stl_vertices(DATA / "mesh.1500.stl")
    assert rest.shape == moved.shape == (360, 3)
    # rotation about x keeps every vertex's distance to the axis
    r0 = np.sort(np.hypot(rest[:, 1], rest[:, 2]))
    r1 = np.sort(np.hypot(moved[:, 1], moved[:, 2]))
    np.testing.assert_allclose(r1, r0, rtol=2e-5)
    # and the x extent is shifted by one displacement (the wiggle), up to the 6 digits
    d = moved[:, 0].max() - rest[:, 0].max()
    assert d == pytest.approx(moved[:, 0].min() - rest[:, 0].min(), abs=1e-8)
    bound = dump.stl_print_bound(np.array([0.00459502, -0.000404977, 0.0]))
    np.testing.assert_allclose(bound[:2], [5e-9, 5e-10])


def test_dump_files_sorted_by_step(tmp_path):
    for s in (10, 2, 100):
        (tmp_path / f"dump.{s}.txt").write_text("")
    (tmp_path / "record-77.300.restart").write_text("x")
    assert [s for s, _ in dump.dump_files(tmp_path, "dump.*.txt")] == [2, 10, 100]
    assert [s for s, _ in dump.dump_files(tmp_path, "*.restart")] == [300]


def test_wrap_periodic_like_the_engine():
    box = np.array([[0.0, 0.004], [-0.021, 0.021], [-0.021, 0.021]])
    pos = np.array([[0.0040000813028327215, 0.03, 0.0], [-1e-7, 0.0, 0.0], [0.002, 0, 0]])
    w = dump.wrap_periodic(pos, box, (True, False, False))
    assert w[0, 0] == 0.0040000813028327215 - 0.004          # the same operation as LAMMPS
    assert w[1, 0] == -1e-7 + 0.004 and w[2, 0] == 0.002
    assert w[0, 1] == 0.03                                    # fixed boundary: untouched
    snap = dump.read_dump(DATA / "dump.1500.txt")[0]
    assert snap.periodic == (True, False, False)
    x = dump.particles(snap)["pos"][:, 0]
    assert np.all((x >= 0) & (x < 0.004))


# ---- binary dump custom (the decks' form) ---------------------------------------------
@pytest.mark.parametrize("bin_name,txt_name,nchunks", [
    ("dump.1500.bin", "dump.1500.txt", 1),              # 1 rank: one chunk
    ("dump_np2.1500.bin", "dump_np2.1500.txt", 2)])     # mpirun -np 2: one chunk per rank
def test_binary_dump_equals_the_17_digit_text_of_the_same_step(bin_name, txt_name, nchunks):
    """LIGGGHTS wrote both files at the same step of one run (README): the binary values are
    bitwise the %.17g text, read by the independent line-by-line reference."""
    raw = (DATA / bin_name).read_bytes()
    assert int(np.frombuffer(raw, "<i4", 1, 96)[0]) == nchunks   # the header's chunk count
    (snap,) = dump.read_dump(DATA / bin_name)
    cols, rows = _naive(DATA / txt_name)[1500]
    assert snap.step == 1500 and snap.columns == cols and snap.natoms == len(rows) == 40
    for k, c in enumerate(cols):
        np.testing.assert_array_equal(snap.data[c], [r[k] for r in rows])
    np.testing.assert_array_equal(snap.box, [[0, 0.004], [-0.021, 0.021], [-0.021, 0.021]])
    assert snap.periodic == (True, False, False)
    a = dump.particles(snap)
    b = dump.particles(dump.read_dump(DATA / txt_name)[0])
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


def test_binary_dump_torn_or_wrong_columns_is_an_error(tmp_path):
    raw = (DATA / "dump.1500.bin").read_bytes()
    for cut in (50, 104, len(raw) - 8):                 # header, chunk size, values
        p = tmp_path / f"dump.{cut}.bin"
        p.write_bytes(raw[:cut])
        with pytest.raises(ValueError, match="torn"):
            dump.read_dump(p)
    with pytest.raises(ValueError, match="values per atom"):
        dump.read_dump(DATA / "dump.1500.bin", columns=("id", "type", "x"))
    two = tmp_path / "dump.2.bin"                        # two snapshots in one file
    two.write_bytes(raw + raw)
    assert [s.step for s in dump.read_dump(two)] == [1500, 1500]
