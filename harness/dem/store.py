"""The run store: the run folder, its ``status.json`` and ``results.h5``.

Layout of ``runs/<name>/``::

    spec.toml        the spec as run (its digest names nothing; the folder name does)
    deck/            the rendered deck, the mesh STL (and resume decks deck/resume-<step>.in)
    dump/            raw engine dumps (binary dump custom .bin; dump mesh/stl for the drum)
    restart/         engine checkpoints
    segments/        per engine segment: log.<k>.liggghts, screen.<k>.txt
    log.liggghts     the engine log of all segments, concatenated (written when done)
    status.json      pending | running | done | failed (+ engine version, wall time, commit)
    results.h5       written as results.partial.h5 while running, renamed when complete

Nothing half-written looks complete: status.json and results.h5 are written to a temp
name in the same folder and ``os.replace``-d.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

from continuum.tools.io import write_json

import numpy as np

from continuum.tools.errors import InputError

STATES = ("pending", "running", "done", "failed")
RESULTS = "results.h5"
PARTIAL = "results.partial.h5"
REPO = Path(__file__).resolve().parents[2]


# ---- small utilities -------------------------------------------------------------------
def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")



_COMMIT: str | None = None


def drumrheo_commit() -> str:
    """``git rev-parse HEAD`` of the drumrheo checkout (+ ``-dirty`` if harness/ changed)."""
    global _COMMIT
    if _COMMIT is None:
        try:
            head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"],
                                  capture_output=True, text=True, timeout=20).stdout.strip()
            dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--",
                                    "harness", "dem_inputs"], capture_output=True, text=True,
                                   timeout=20).stdout.strip()
            _COMMIT = (head or "unknown") + ("-dirty" if dirty else "")
        except (OSError, subprocess.SubprocessError):
            _COMMIT = "unknown"
    return _COMMIT


# ---- names -------------------------------------------------------------------------------
NAME_MAX = 200
# what a drumrheo run folder may hold before its status.json exists (a run killed early)
RUN_ENTRIES = {"spec.toml", "deck", "dump", "post", "restart", "segments", "log.liggghts",
               "status.json", RESULTS, PARTIAL, ".lock", "driver.txt"}   # driver.txt: sweeps


def check_name(field: str, name) -> str:
    """A run or sweep name that stays one folder inside its parent: no path separators,
    no ``..``, no control characters (refused with an InputError naming ``field``)."""
    import unicodedata
    valid = (f"1-{NAME_MAX} bytes (UTF-8: the filesystem counts bytes) without '/', '\\', "
             "'..', control characters or a leading '-'")
    if not isinstance(name, str) or not name or len(name.encode("utf-8", "surrogatepass")) > NAME_MAX:
        raise InputError(field, name, valid)
    bad = [c for c in name if c in "/\\" or c == os.sep or unicodedata.category(c)[0] == "C"]
    if bad or ".." in name or name in (".",) or name.startswith("-") or name != name.strip():
        raise InputError(field, name, valid)
    return name


def is_run_folder(path: Path) -> bool:
    """True if ``path`` is absent, empty, or holds only what drumrheo writes into a run."""
    path = Path(path)
    if not path.exists():
        return True
    if not path.is_dir():
        return False
    try:
        st = json.loads((path / "status.json").read_text())
        if isinstance(st, dict) and st.get("spec_digest") and st.get("state") in STATES:
            return True
    except (OSError, ValueError):
        pass
    import re
    # a kill -9 inside an atomic write leaves its hidden temp file (continuum.tools.io: .NAME.tmpPID)
    entries = {e.name for e in path.iterdir()
               if not re.fullmatch(r"\..+\.tmp\d+(\.\w+)?|\.drumrheo-probe-.*", e.name)}
    return entries <= RUN_ENTRIES and "status.json" not in entries


# ---- the run folder --------------------------------------------------------------------
@dataclass(frozen=True)
class RunDir:
    path: Path

    def __post_init__(self):
        object.__setattr__(self, "path", Path(self.path).absolute())

    spec_toml = property(lambda self: self.path / "spec.toml")
    deck = property(lambda self: self.path / "deck")
    post = property(lambda self: self.path / "post")
    restart = property(lambda self: self.path / "restart")
    segments = property(lambda self: self.path / "segments")
    log = property(lambda self: self.path / "log.liggghts")
    status_file = property(lambda self: self.path / "status.json")
    results = property(lambda self: self.path / RESULTS)
    partial = property(lambda self: self.path / PARTIAL)

    def create(self) -> "RunDir":
        for d in (self.path, self.deck, self.restart, self.segments):
            d.mkdir(parents=True, exist_ok=True)
        return self

    # status -------------------------------------------------------------------------
    def status(self) -> dict:
        try:
            return json.loads(self.status_file.read_text())
        except (OSError, ValueError):
            return {}

    def write_status(self, **fields: Any) -> dict:
        st = self.status()
        st.update(fields)
        if st.get("state") not in STATES:
            raise ValueError(f"bad run state {st.get('state')!r}")
        st["updated_at"] = now_iso()
        write_json(self.status_file, st)          # the one writer: no NaN, unknown types as str
        return st

    def is_done(self, digest: str | None = None) -> bool:
        st = self.status()
        if st.get("state") != "done" or not self.results.is_file():
            return False
        return digest is None or st.get("spec_digest") == digest

    def lock(self):
        """An exclusive ``flock`` on the folder (released by the kernel if we are killed)."""
        import fcntl
        self.path.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path / ".lock", os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RunLocked(self.path) from None
        return fd

    def checkpoints(self) -> list[tuple[int, Path]]:
        from harness.dem.dump import dump_files
        return dump_files(self.restart, "*.restart")


class RunLocked(InputError):
    """Another drumrheo process holds the run folder's lock."""

    def __init__(self, path: Path):
        super().__init__("run", str(path), "a run folder no other drumrheo process is "
                         "running (wait for it, or choose another --name)",
                         "locked by another process")


def run_cpu(st: dict) -> dict:
    """Engine CPU seconds of a run from its status.json ``st`` (segments), split into the
    preparation (fill, settle, spin-up) and the record by steps. A segment without its CPU
    time (killed before it was reaped, or older than the field) is estimated at the CPU per
    step of the others (``steps_estimated`` says how many steps were), so a resumed run's
    cost is never missing; it is NaN only if no segment was reaped. The one definition of a
    run's cost (layer and drum comparisons, the rheology campaign)."""
    m = st.get("markers", {})
    n0 = m.get("record_start.step") or m.get("oscillation_start_step")
    n_end = m.get("record_start.end_step") or m.get("end_step")
    segs = st.get("segments", [])
    bounds = [s.get("start_step", 0) or 0 for s in segs[1:]] + [n_end]
    known_cpu = known_steps = 0.0
    missing_steps = 0.0
    for s, b in zip(segs, bounds):
        steps = float((b or 0) - (s.get("start_step", 0) or 0))
        cpu = s.get("cpu_time_s", s.get("engine_cpu_s"))    # engine_cpu_s: runs made before the rename
        if cpu is not None:
            known_cpu += cpu
            known_steps += steps
        else:
            missing_steps += max(steps, 0.0)
    per_step = known_cpu / known_steps if known_steps > 0 else float("nan")
    total = known_cpu + missing_steps * per_step
    rec_steps = float(n_end - n0) if (n0 is not None and n_end is not None) else float("nan")
    return {"cpu_s": total, "cpu_s_measured": known_cpu, "steps_estimated": missing_steps,
            "cpu_s_per_step": per_step, "record_steps": rec_steps,
            "prep_cpu_s": total - rec_steps * per_step, "record_cpu_s": rec_steps * per_step,
            "dt": m.get("record_start.dt"), "wall_s": st.get("wall_time_s")}


def log_tail(path: str | Path, nlines: int = 40) -> str:
    try:
        lines = Path(path).read_text(errors="replace").splitlines()
    except OSError:
        return ""
    return "\n".join(lines[-nlines:])


# ---- results.h5 writer -----------------------------------------------------------------
_PARTICLE_SETS = (("id", np.int64, ()), ("type", np.int32, ()), ("radius", np.float64, ()),
                  ("pos", np.float64, (3,)), ("vel", np.float64, (3,)))
_DUMP_SETS = (("dumps/time", np.float64), ("dumps/step", np.int64),
              ("drum/displacement", np.float64), ("drum/velocity", np.float64),
              ("drum/measured_displacement", np.float64),
              ("drum/measured_bound", np.float64))


class ResultsWriter:
    """Appends dumps to ``results.partial.h5``; :meth:`finalize` renames it ``results.h5``.

    If the partial file is unreadable (the driver was killed inside an HDF5 write), it is
    discarded and rebuilt from the raw dumps, which are kept in ``post/``.
    """

    def __init__(self, run_dir: RunDir):
        import h5py
        self.rd = run_dir
        self._h5py = h5py
        try:
            self.f = h5py.File(run_dir.partial, "a")
            self._ensure()
        except (OSError, KeyError, ValueError):
            run_dir.partial.unlink(missing_ok=True)
            self.f = h5py.File(run_dir.partial, "a")
            self._ensure()

    def _ensure(self) -> None:
        f = self.f
        if "particles/offsets" in f:
            return
        for name, dt in _DUMP_SETS:
            f.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dt, chunks=(1024,))
        f.create_dataset("particles/offsets", data=np.zeros(1, np.int64), maxshape=(None,),
                         chunks=(1024,))
        for name, dt, tail in _PARTICLE_SETS:
            f.create_dataset(f"particles/{name}", shape=(0, *tail), maxshape=(None, *tail),
                             dtype=dt, chunks=(16384, *tail))

    @property
    def steps(self) -> np.ndarray:
        return self.f["dumps/step"][:]

    def truncate_after(self, step: int) -> None:
        """Forget dumps after ``step`` (the resumed engine writes them again)."""
        steps = self.steps
        keep = int(np.searchsorted(steps, step, side="right"))
        if keep == len(steps):
            return
        f = self.f
        m = int(f["particles/offsets"][keep])
        for name, _ in _DUMP_SETS:
            f[name].resize((keep,))
        f["particles/offsets"].resize((keep + 1,))
        for name, _, _ in _PARTICLE_SETS:
            f[f"particles/{name}"].resize((m, *f[f"particles/{name}"].shape[1:]))
        f.flush()

    def append(self, step: int, time: float, parts: dict, disp: float, vel: float,
               measured: float = np.nan, bound: float = np.nan) -> None:
        self.append_many([(step, time, parts, disp, vel, measured, bound)])

    def append_many(self, rows: list) -> None:
        """Append dumps ``(step, time, parts, disp, vel, measured, bound)`` in step order:
        one resize and one write per dataset for the whole batch, one flush (cheaper than
        a dump at a time: HDF5's per-call cost dominates for a few thousand grains)."""
        if not rows:
            return
        f = self.f
        k = f["dumps/step"].shape[0]
        prev = int(f["dumps/step"][k - 1]) if k else None
        for r in rows:
            if prev is not None and int(r[0]) <= prev:
                raise ValueError(f"dump step {r[0]} not after {prev}")
            prev = int(r[0])
        m0 = int(f["particles/offsets"][k])
        ns = np.array([len(r[2]["id"]) for r in rows], dtype=np.int64)
        self._check_room(int(ns.sum()) * 72 + 64 * len(rows))
        m1 = m0 + int(ns.sum())
        for name, dt, tail in _PARTICLE_SETS:
            ds = f[f"particles/{name}"]
            ds.resize((m1, *tail))
            ds[m0:m1] = (np.asarray(rows[0][2][name], dtype=dt) if len(rows) == 1 else
                         np.concatenate([np.asarray(r[2][name], dtype=dt) for r in rows]))
        off = f["particles/offsets"]
        off.resize((k + 1 + len(rows),))
        off[k + 1:] = m0 + np.cumsum(ns)
        for j, name in ((0, "dumps/step"), (1, "dumps/time"), (3, "drum/displacement"),
                        (4, "drum/velocity"), (5, "drum/measured_displacement"),
                        (6, "drum/measured_bound")):
            col = [r[j] for r in rows]
            f[name].resize((k + len(rows),))
            f[name][k:] = np.asarray(col, dtype=f[name].dtype)
        f.flush()

    def _check_room(self, nbytes: int) -> None:
        """Refuse a write the disk (or the file-size limit) cannot take, before HDF5 tries:
        after a failed write HDF5's cleanup can crash the process, so a full disk is
        reported as an OSError here, with the room that was left."""
        import errno
        import resource
        need = 2 * nbytes + (1 << 20)
        path = self.rd.partial
        try:
            st = os.statvfs(path.parent)
            free = st.f_bavail * st.f_frsize
            size = path.stat().st_size if path.exists() else 0
        except OSError:
            return
        if free < need:
            raise OSError(errno.ENOSPC, f"no space left on the device ({free / 1e6:.1f} MB "
                          f"free, ~{need / 1e6:.1f} MB needed)", str(path))
        soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        if soft != resource.RLIM_INFINITY and size + need > soft:
            raise OSError(errno.EFBIG, f"file size limit {soft} bytes reached", str(path))

    def write_contacts(self, snaps: list, dt: float) -> int:
        """All contact snapshots (``harness.dem.dump.read_contacts`` dicts, step order) as
        /contacts: step, time, offsets (CSR like /particles), pos_i, pos_j (minimum image
        of i), id (n, 2), force (on i from j). Written once, when the run ends."""
        f = self.f
        if "contacts" in f:
            del f["contacts"]
        g = f.create_group("contacts")
        steps = np.array([s["step"] for s in snaps], dtype=np.int64)
        ns = np.array([len(s["id"]) for s in snaps], dtype=np.int64)
        g.create_dataset("step", data=steps)
        g.create_dataset("time", data=steps * float(dt))
        g.create_dataset("offsets", data=np.concatenate([[0], np.cumsum(ns)]).astype(np.int64))
        for name, tail, dtp in (("pos_i", (3,), np.float64), ("pos_j", (3,), np.float64),
                                ("id", (2,), np.int64), ("force", (3,), np.float64)):
            data = (np.concatenate([s[name] for s in snaps]) if snaps
                    else np.zeros((0, *tail), dtp))
            g.create_dataset(name, data=data.astype(dtp), chunks=True if len(data) else None,
                             compression="gzip" if len(data) > 4096 else None,
                             compression_opts=1 if len(data) > 4096 else None)
        if snaps:
            g.attrs["box"] = json.dumps(np.asarray(snaps[0]["box"]).tolist())
            g.attrs["periodic"] = json.dumps(np.asarray(snaps[0]["periodic"]).tolist())
        g.attrs["columns"] = ("pair/gran/local pos id force: pos_j at the minimum image of "
                              "pos_i; force on i from j; one row per pair, id_i < id_j")
        f.flush()
        return len(snaps)

    def finalize(self, attrs: dict, scene: dict, thermo: dict) -> Path:
        f = self.f
        for k, v in attrs.items():
            f.attrs[k] = v if not isinstance(v, (dict, list)) else json.dumps(v)
        g = f.require_group("scene")
        for k, v in scene.items():
            g.attrs[k] = json.dumps(v) if isinstance(v, (dict, list, tuple)) else v
        if "thermo" in f:
            del f["thermo"]
        t = f.create_group("thermo")
        for k, v in thermo.items():
            t.create_dataset(k, data=np.asarray(v))
        f.close()
        os.replace(self.rd.partial, self.rd.results)
        return self.rd.results

    def close(self) -> None:
        try:
            self.f.close()
        except Exception:  # pragma: no cover
            pass


# ---- results.h5 reader -----------------------------------------------------------------
def h5_attr(v):
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, str) and v[:1] in "[{":
        try:
            return json.loads(v)
        except ValueError:
            return v
    return v


class Results:
    """A finished run's ``results.h5`` (arrays are loaded on access, per dump)."""

    def __init__(self, path: str | Path):
        import h5py
        self.path = Path(path)
        with h5py.File(self.path, "r") as f:
            self.attrs = {k: h5_attr(v) for k, v in f.attrs.items()}
            self.scene = {k: h5_attr(v) for k, v in f["scene"].attrs.items()} \
                if "scene" in f else {}
            _check_scene(self.scene, self.path)
            self.time = f["dumps/time"][:]
            self.step = f["dumps/step"][:]
            self.offsets = f["particles/offsets"][:]
            self.drum_displacement = f["drum/displacement"][:]
            self.drum_velocity = f["drum/velocity"][:]
            self.drum_measured = f["drum/measured_displacement"][:] \
                if "drum/measured_displacement" in f else None
            self.drum_measured_bound = f["drum/measured_bound"][:] \
                if "drum/measured_bound" in f else None
            self.thermo = {k: f["thermo"][k][:] for k in f["thermo"]} if "thermo" in f else {}
            c = f["contacts"] if "contacts" in f else None
            self.contact_step = c["step"][:] if c is not None else np.zeros(0, np.int64)
            self.contact_time = c["time"][:] if c is not None else np.zeros(0)
            self._contact_offsets = c["offsets"][:] if c is not None else np.zeros(1, np.int64)

    def __len__(self) -> int:
        return len(self.time)

    @property
    def spec_digest(self) -> str:
        return self.attrs.get("spec_digest", "")

    @property
    def kind(self) -> str | None:
        return scene_kind(self)

    def dump(self, k: int) -> dict:
        return next(self.dumps([k]))

    def contacts(self, k: int) -> dict:
        """Contact snapshot k: {"pos_i", "pos_j", "id", "force", "time", "step"} (see
        ``ResultsWriter.write_contacts``); runs without contact output have none."""
        import h5py
        n = len(self.contact_step)
        if not -n <= k < n:
            raise IndexError(f"contact snapshot {k} of {n}")
        k %= n
        a, b = int(self._contact_offsets[k]), int(self._contact_offsets[k + 1])
        with h5py.File(self.path, "r") as f:
            out = {m: f[f"contacts/{m}"][a:b] for m in ("pos_i", "pos_j", "id", "force")}
        out["time"], out["step"] = float(self.contact_time[k]), int(self.contact_step[k])
        return out

    def frames(self) -> Iterator[dict]:
        return self.dumps(range(len(self)))

    def dumps(self, idx, names=None) -> Iterator[dict]:
        """Dumps ``idx`` as :meth:`dump` gives them, the file opened once and only the particle
        sets ``names`` read (default all): a pass over many dumps that needs positions only
        reads a third of the data and skips an open per dump (7x faster on a 4500-grain
        record)."""
        import h5py
        names = [n for n, _, _ in _PARTICLE_SETS] if names is None else list(names)
        with h5py.File(self.path, "r") as f:
            sets = {n: f[f"particles/{n}"] for n in names}
            for k in idx:
                k = int(k)
                if not -len(self) <= k < len(self):
                    raise IndexError(f"dump {k} of {len(self)}")
                k %= len(self)
                a, b = int(self.offsets[k]), int(self.offsets[k + 1])
                out = {n: v[a:b] for n, v in sets.items()}
                for n in ("pos", "vel"):          # what the project wrote only when finite
                    if n in out and not np.isfinite(out[n]).all():
                        raise InputError("results.h5", str(self.path),
                                         "finite positions and velocities in every dump "
                                         "(`drumrheo repair RUN_DIR` re-checks the run)",
                                         f"non-finite {n} in dump {k} (step {int(self.step[k])})")
                out["time"], out["step"] = float(self.time[k]), int(self.step[k])
                yield out


def _check_scene(scene: dict, path) -> None:
    """What the readers take from results.h5's /scene, checked once when it is opened: the
    forcing table and the geometry's numbers (a damaged attribute is named, with its file)."""
    import math
    fo = scene.get("forcing")
    if fo is not None:
        ok = isinstance(fo, (list, tuple)) and all(
            isinstance(c, (list, tuple)) and len(c) == 3 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in c) for c in fo)
        if not ok:
            raise InputError("results.h5 scene.forcing", str(fo)[:60],
                             "a list of [amplitude m, frequency Hz, phase rad]", f"in {path}")
    for key in ("radius", "slab_length", "length", "omega", "theta", "lx", "ly"):
        v = scene.get(key)
        if v is not None and not (isinstance(v, (int, float)) and not isinstance(v, bool)
                                  and math.isfinite(v)):
            raise InputError(f"results.h5 scene.{key}", str(v)[:60], "a finite number",
                             f"in {path}")


def scene_kind(results) -> str | None:
    """The scene kind a run's results recorded ("drum" or "layer"), for Results and any
    results-like object with ``attrs`` and ``scene``: the one rule for it."""
    scene = dict(getattr(results, "scene", None) or {})
    return str(getattr(results, "attrs", {}).get("scene", scene.get("kind", ""))) or None


def iter_dumps(results, idx, names=None) -> Iterator[dict]:
    """Dumps ``idx`` of ``results``: :meth:`Results.dumps` (the file opened once, only the
    sets ``names``) when it has it, else its ``dump`` per index (hand-built results in tests)."""
    many = getattr(results, "dumps", None)
    if many is not None:
        return many(idx, names)
    return (results.dump(int(k)) for k in idx)


def results_difference(a_dir: str | Path, b_dir: str | Path) -> str | None:
    """None when two runs' results are bitwise equal (steps, offsets, the drum's motion, every
    dump's id/type/pos/vel, every thermo column but the engine's CPU time), else the first
    difference in words: what "a resumed run is the uninterrupted one" means."""
    a, b = load_results(a_dir), load_results(b_dir)
    for name in ("step", "offsets", "drum_displacement"):
        if not np.array_equal(getattr(a, name), getattr(b, name)):
            return f"{name} differ"
    for k, (da, db) in enumerate(zip(a.frames(), b.frames())):
        for key in ("id", "type", "pos", "vel"):
            if not np.array_equal(da[key], db[key]):
                return f"dump {k} (step {int(a.step[k])}) {key} differ"
    if set(a.thermo) != set(b.thermo):
        return f"thermo columns differ: {sorted(set(a.thermo) ^ set(b.thermo))}"
    for col in a.thermo:
        if col != "cpu" and not np.array_equal(a.thermo[col], b.thermo[col], equal_nan=True):
            return f"thermo {col} differ"
    return None


def load_results(run_dir: str | Path) -> Results:
    """``Results`` of ``run_dir`` (a run folder or a results.h5 path); only finished runs.

    A run whose status.json is not ``done`` (failed, running, pending) is refused by name
    with its state and error; a missing or unreadable results.h5 too (InputError)."""
    p = Path(run_dir)
    folder = p.parent if p.suffix == ".h5" else p
    st_file = folder / "status.json"
    if st_file.is_file():
        try:
            st = json.loads(st_file.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            st = {}
        state = st.get("state") if isinstance(st, dict) else None
        if state != "done":
            why = f"its status is {state!r}"
            if isinstance(st, dict) and st.get("error"):
                why += f": {st['error']}"
            raise InputError("RUN_DIR", str(folder), "a run whose status.json says done", why)
    p = p if p.suffix == ".h5" else p / RESULTS
    if not p.is_file():
        raise InputError("RUN_DIR", str(run_dir), "a finished run folder with results.h5",
                         f"{p} does not exist (run not finished?)")
    try:
        return Results(p)
    except InputError:
        raise                              # already names the attribute and the file
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise InputError("results.h5", str(p), "an HDF5 file written by drumrheo run",
                         f"{type(exc).__name__}: {exc}") from None
