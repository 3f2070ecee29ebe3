"""Parsers of LIGGGHTS output: ``dump custom`` text snapshots, ``dump mesh/stl`` and the
thermo table of ``log.liggghts``.

A ``dump custom`` file holds one or more snapshots::

    ITEM: TIMESTEP / step / ITEM: NUMBER OF ATOMS / n / ITEM: BOX BOUNDS pp ff ff /
    3 lines / ITEM: ATOMS id type radius x y z vx vy vz / n rows

The rows of a snapshot are read in one block by pandas' C text parser, not line by line.
Precision is what the deck asked for: LIGGGHTS' default ``%g`` keeps 6 digits; ``%.17g``
is bitwise exact.

drumrheo's decks write ``dump custom`` in LIGGGHTS' **binary** form (a file name ending in
``.bin``): raw doubles, bitwise exact and ~40x cheaper to read than the text (measured in
harness/dem/RUNS.md). The binary layout of LIGGGHTS 3.8 (LAMMPS' DumpCustom::header_binary /
write_binary, native little-endian), per snapshot::

    int64 step, int64 natoms, int32 triclinic, int32 boundary[3][2] (0 p, 1 f, 2 s, 3 m),
    float64 xlo xhi ylo yhi zlo zhi (+ xy xz yz if triclinic), int32 size_one,
    int32 nchunks, then nchunks x (int32 n, float64 values[n]), rows of size_one values

The column names are not in the file: ``read_dump(path, columns=...)`` (default: the
decks' ``id type radius x y z vx vy vz``).
"""
from __future__ import annotations

import io
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

STEP_RE = re.compile(r"\.(\d+)\.[A-Za-z0-9]+$")
_VERTEX_RE = re.compile(r"vertex\s+(\S+)\s+(\S+)\s+(\S+)")


@dataclass
class Snapshot:
    step: int
    box: np.ndarray            # (3, 2) lo, hi
    columns: list[str]
    data: dict                 # column -> 1-D array
    periodic: tuple = (False, False, False)   # from "BOX BOUNDS pp ff ff"

    @property
    def natoms(self) -> int:
        return len(next(iter(self.data.values()))) if self.data else 0


def _read_block(text: str, ncols: int) -> np.ndarray:
    """The rows of a snapshot in one C call: pandas' C parser with its correctly rounded
    ("high") float conversion; measured 6x faster than numpy's ``fromstring`` and 4x faster
    than ``np.loadtxt`` on 6,750-grain ``%.17g`` dumps, bitwise equal (harness/dem/RUNS.md)."""
    if not text.strip():
        return np.empty((0, ncols))
    import pandas as pd
    df = pd.read_csv(io.StringIO(text), sep=r"\s+", header=None, engine="c",
                     dtype=np.float64)
    if df.shape[1] != ncols:
        raise ValueError(f"{df.shape[1]} columns, header says {ncols}")
    return df.to_numpy()


DECK_COLUMNS = ("id", "type", "radius", "x", "y", "z", "vx", "vy", "vz")
_BOUNDARY = {0: "p", 1: "f", 2: "s", 3: "m"}


def read_dump_binary(path: str | Path, columns=DECK_COLUMNS) -> list[Snapshot]:
    """All snapshots of a binary ``dump custom`` file (``*.bin``, layout in the module doc).

    Raises ValueError for a torn or inconsistent file (a dump the engine is still writing).
    """
    buf = Path(path).read_bytes()
    cols = list(columns)
    snaps: list[Snapshot] = []
    pos, size = 0, len(buf)
    i8, i4, f8 = np.dtype("<i8"), np.dtype("<i4"), np.dtype("<f8")
    while pos < size:
        if size - pos < 100:
            raise ValueError(f"{path}: torn binary header at byte {pos}")
        step, natoms = np.frombuffer(buf, i8, 2, pos)
        tri = int(np.frombuffer(buf, i4, 1, pos + 16)[0])
        bnd = np.frombuffer(buf, i4, 6, pos + 20)
        pos += 44
        nbox = 9 if tri else 6
        box = np.frombuffer(buf, f8, nbox, pos)[:6].reshape(3, 2).copy()
        pos += 8 * nbox
        size_one, nchunks = (int(v) for v in np.frombuffer(buf, i4, 2, pos))
        pos += 8
        if size_one != len(cols):
            raise ValueError(f"{path}: {size_one} values per atom, expected {len(cols)} "
                             f"columns {cols}")
        parts = []
        for _ in range(nchunks):
            if size - pos < 4:
                raise ValueError(f"{path}: torn binary chunk at byte {pos}")
            n = int(np.frombuffer(buf, i4, 1, pos)[0])
            pos += 4
            if n < 0 or n % size_one or size - pos < 8 * n:
                raise ValueError(f"{path}: torn binary chunk of {n} values at byte {pos}")
            parts.append(np.frombuffer(buf, f8, n, pos))
            pos += 8 * n
        arr = (np.concatenate(parts) if len(parts) != 1 else parts[0].copy()) \
            .reshape(-1, size_one) if parts else np.empty((0, size_one))
        if arr.shape[0] != int(natoms):
            raise ValueError(f"{path}: {arr.shape[0]} rows, header says {int(natoms)}")
        periodic = tuple(_BOUNDARY.get(int(bnd[2 * k]), "?") == "p" for k in range(3))
        snaps.append(Snapshot(int(step), box, cols,
                              {c: arr[:, k] for k, c in enumerate(cols)}, periodic))
    return snaps


def read_dump(path: str | Path, columns=DECK_COLUMNS) -> list[Snapshot]:
    """All snapshots of a ``dump custom`` file: text, or binary if the name ends in ``.bin``
    (``columns`` names the binary values; a text file names its own)."""
    if str(path).endswith(".bin"):
        return read_dump_binary(path, columns)
    return read_dump_text(path)


def read_dump_text(path: str | Path) -> list[Snapshot]:
    """All snapshots of a ``dump custom`` text file."""
    text = Path(path).read_text()
    snaps: list[Snapshot] = []
    pos = 0
    while True:
        i = text.find("ITEM: TIMESTEP", pos)
        if i < 0:
            break
        lines_iter = iter(text[i:].split("\n", 9))
        head = [next(lines_iter, "") for _ in range(9)]
        rest_start = i + sum(len(h) + 1 for h in head)
        step = int(head[1])
        n = int(head[3])
        box = np.array([[float(v) for v in head[k].split()[:2]] for k in (5, 6, 7)])
        if not head[8].startswith("ITEM: ATOMS"):
            raise ValueError(f"{path}: unexpected dump header line {head[8]!r}")
        cols = head[8].split()[2:]
        end = text.find("ITEM: TIMESTEP", rest_start)
        end = len(text) if end < 0 else end
        arr = _read_block(text[rest_start:end], len(cols))
        if arr.shape[0] != n:
            raise ValueError(f"{path}: {arr.shape[0]} rows, header says {n}")
        flags = head[4].split()[3:6]
        periodic = tuple(f == "pp" for f in flags) + (False,) * (3 - len(flags))
        snaps.append(Snapshot(step, box, cols, {c: arr[:, k] for k, c in enumerate(cols)},
                              periodic))
        pos = end
    return snaps


def dump_files(folder: str | Path, pattern: str) -> list[tuple[int, Path]]:
    """(step, path) of the files matching ``pattern`` (with ``*`` = step), sorted by step."""
    out = []
    for p in Path(folder).glob(pattern):
        m = STEP_RE.search(p.name)
        if m:
            out.append((int(m.group(1)), p))
    return sorted(out)


def wrap_periodic(pos: np.ndarray, box: np.ndarray, periodic) -> np.ndarray:
    """Positions put into the periodic box exactly as LAMMPS' Domain::remap does
    (x -= L if x >= hi, x += L if x < lo), so that a dump written before and one written
    after the engine's own remap (e.g. at a run's setup) give the same numbers."""
    pos = np.array(pos, dtype=np.float64, copy=True)
    for k in range(3):
        if periodic[k]:
            lo, hi = float(box[k, 0]), float(box[k, 1])
            prd = hi - lo
            x = pos[:, k]
            x[x >= hi] -= prd
            x[x < lo] += prd
    return pos


def particles(snap: Snapshot, wrap: bool = True) -> dict:
    """id, type, radius, pos (n,3), vel (n,3) of a snapshot, sorted by id; positions
    wrapped into the periodic box (``wrap``)."""
    d = snap.data
    order = np.argsort(d["id"], kind="stable")
    rad = d["radius"] if "radius" in d else (0.5 * d["diameter"] if "diameter" in d else
                                             np.full(len(order), np.nan))
    vel = (np.column_stack([d["vx"], d["vy"], d["vz"]]) if "vx" in d
           else np.full((len(order), 3), np.nan))
    return {"id": d["id"][order].astype(np.int64),
            "type": d["type"][order].astype(np.int32),
            "radius": rad[order],
            "pos": (wrap_periodic(np.column_stack([d["x"], d["y"], d["z"]]), snap.box,
                                  snap.periodic) if wrap else
                    np.column_stack([d["x"], d["y"], d["z"]]))[order],
            "vel": vel[order]}


# ---- dump mesh/stl ---------------------------------------------------------------------
def read_stl_vertices(path: str | Path) -> np.ndarray:
    """(m, 3) vertices of an ASCII STL (as LIGGGHTS' ``dump mesh/stl`` writes them)."""
    rows = _VERTEX_RE.findall(Path(path).read_text())     # one C regex pass (0.7 ms for
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)   # 240 facets vs 0.9 by lines)


def stl_print_bound(v: np.ndarray, digits: int = 6) -> np.ndarray:
    """Half a unit in the last printed place of ``%g`` (``digits`` significant) values."""
    a = np.abs(np.asarray(v, dtype=float))
    e = np.floor(np.log10(np.where(a > 0, a, 1.0)))
    return np.where(a > 0, 0.5 * 10.0 ** (e - (digits - 1)), 0.5 * 10.0 ** (-300))


# ---- thermo ----------------------------------------------------------------------------
def read_thermo(text: str) -> dict[str, np.ndarray]:
    """The thermo table(s) of a LIGGGHTS log/screen: column -> array, rows of all runs.

    Each ``run`` prints a header line starting with ``Step`` and rows until ``Loop time``.
    Columns missing from a run's header are NaN there. A step printed twice (the last row
    of one run and the first of the next) keeps its later row.
    """
    rows: list[dict] = []
    cols: list[str] | None = None
    for ln in text.splitlines():
        s = ln.split()
        if not s:
            continue
        if s[0] == "Step":
            cols = _unique(s)
            continue
        if cols is None:
            continue
        if s[0] == "Loop" or s[0].startswith("ERROR"):
            cols = None
            continue
        if len(s) != len(cols):
            continue
        try:
            vals = [float(v) for v in s]
        except ValueError:
            continue
        rows.append(dict(zip(cols, vals)))
    return thermo_table(rows)


def _unique(names: list[str]) -> list[str]:
    """LIGGGHTS truncates long thermo names (``f_ts[1] f_ts[2]`` -> ``ts[ ts[``): number
    repeated names ``name``, ``name_2``, ... in their order."""
    out, seen = [], {}
    for n in names:
        n = n.rstrip("[")
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n}_{seen[n]}")
    return out


def thermo_table(rows: list[dict]) -> dict[str, np.ndarray]:
    if not rows:
        return {"step": np.empty(0, dtype=np.int64)}
    by_step: dict[int, dict] = {}
    for r in rows:
        by_step[int(r["Step"])] = r
    steps = sorted(by_step)
    names = []
    for r in rows:
        for c in r:
            if c != "Step" and c not in names:
                names.append(c)
    out = {"step": np.asarray(steps, dtype=np.int64)}
    for c in names:
        out[_col_name(c)] = np.asarray([by_step[s].get(c, np.nan) for s in steps])
    return out


def _col_name(c: str) -> str:
    """HDF5-safe thermo column name (c_rke -> c_rke, v_x[1] -> v_x_1)."""
    return re.sub(r"[^A-Za-z0-9_]+", "_", c).strip("_").lower() or "col"


def thermo_progress(line: str, ncols_seen: list) -> int | None:
    """The step of a thermo row seen on the screen (for the progress bar), else None."""
    s = line.split()
    if not s:
        return None
    if s[0] == "Step":
        ncols_seen[:] = [len(s)]
        return None
    if ncols_seen and len(s) == ncols_seen[0] and s[0].isdigit():
        return int(s[0])
    return None


# ---- contacts (dump local of compute pair/gran/local pos id force) ----------------------
CONTACT_COLUMNS = 12     # x y z of i, x y z of j, id_i, id_j, periodic flag, force on i


def read_contacts(path: str | Path) -> dict:
    """One ``dump local`` snapshot of the decks' contact dump -> {"step", "box" (3, 2),
    "periodic" (3,), "pos_i" (n, 3), "pos_j" (n, 3), "id" (n, 2), "force" (n, 3)}.

    The engine writes j's position wrapped into the box (measured): ``pos_j`` is put at the
    minimum image of i, so pos_i - pos_j is the branch vector. Each pair appears once, with
    id_i < id_j (the force flipped when swapped; a pair listed by two ranks is kept once),
    sorted by (id_i, id_j).
    """
    import pandas as pd
    p = Path(path)
    with open(p) as fh:
        head = [fh.readline() for _ in range(9)]
    if not head[0].startswith("ITEM: TIMESTEP") or not head[8].startswith("ITEM: ENTRIES"):
        raise ValueError(f"{p}: not a dump local file")
    step = int(head[1])
    n = int(head[3])
    periodic = np.array([c == "pp" for c in head[4].split()[3:6]])
    box = np.array([[float(v) for v in head[k].split()[:2]] for k in (5, 6, 7)])
    if n:
        a = pd.read_csv(p, sep=r"\s+", skiprows=9, header=None,
                        usecols=range(CONTACT_COLUMNS), dtype=np.float64).to_numpy()
    else:
        a = np.zeros((0, CONTACT_COLUMNS))
    if len(a) != n:
        raise ValueError(f"{p}: {len(a)} contacts of {n} (being written?)")
    pi, pj, ids, f = a[:, 0:3].copy(), a[:, 3:6].copy(), a[:, 6:8].astype(np.int64), a[:, 9:12].copy()
    swap = ids[:, 0] > ids[:, 1]
    pi[swap], pj[swap] = a[swap, 3:6], a[swap, 0:3]
    ids[swap] = ids[swap][:, ::-1]
    f[swap] = -f[swap]
    if n:
        key = ids[:, 0] * (int(ids.max()) + 1) + ids[:, 1]
        # canonical order (by id pair): a resumed engine lists the same contacts in another
        # order (its neighbour lists are rebuilt after read_restart)
        _, keep = np.unique(key, return_index=True)
        pi, pj, ids, f = pi[keep], pj[keep], ids[keep], f[keep]
    L = box[:, 1] - box[:, 0]
    for ax in range(3):
        if periodic[ax]:
            dlt = pj[:, ax] - pi[:, ax]
            pj[:, ax] -= L[ax] * np.round(dlt / L[ax])
    return {"step": step, "box": box, "periodic": periodic, "pos_i": pi, "pos_j": pj,
            "id": ids, "force": f}
