"""Execute one spec: render -> run the engine -> convert dumps to results.h5 -> status.

* A finished run (status ``done``, results.h5 present, same spec digest) is not redone.
* A killed run resumes from its last readable checkpoint (``restart/*.restart``): the deck's
  resume form re-reads it, re-issues every fix under the same ID (LIGGGHTS then restores
  the ``move/mesh`` state, so the drum law continues without a phase jump: tested), and
  runs ``upto`` the end step. Dumps after the checkpoint are forgotten and written again.
* Dumps are converted into ``results.partial.h5`` while the engine runs (a dump file is
  complete once a later one exists); the file is renamed ``results.h5`` when the run ends.
* Progress: a tqdm bar on stderr fed by the thermo rows of the engine's screen.

The deck side is reached through a *renderer* (:class:`Plan` is what the runner needs
from it); :class:`SpecRenderer` adapts ``harness.dem.spec`` / ``harness.dem.deck`` .
"""
from __future__ import annotations

import os
import re
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np

from continuum.tools.errors import ComputationFailed, InputError, one_line
from harness.dem import dump as dumpmod
from harness.dem import oscillation
from harness.dem.engine import (Engine, describe_engine_error, engine_errors, parse_version,
                                stop_stale_engine)
from continuum.tools.io import atomic_write_text
from harness.dem.store import (ResultsWriter, RunDir, check_name, drumrheo_commit,
                               is_run_folder, log_tail, now_iso)


@dataclass
class Plan:
    """What the runner needs to know about a rendered deck.

    Quantities only known while the engine runs (the spin-up length is detected in the
    run) come from marker lines the deck prints, ``drumrheo: <key> = <value>``:
    ``oscillation_start_step`` (the step the move/mesh oscillation fixes are issued, the
    law's t = 0 unless ``t_ref`` is given) and ``end_step``.
    """
    input_file: Path                      # the deck's main input (absolute)
    dt: float                             # time step (s), constant over the run
    forcing: list                         # [(A m, f Hz, phase rad), ...]
    phase_reference: dict                 # logged as is (JSON) in results.h5
    end_step: int | None = None           # last step; None: from the marker
    max_steps: int | None = None          # progress-bar total while end_step is unknown
    t_ref: float | None = None            # sim time (s) of t = 0 of the law; None: marker
    oscillation_start_step: int | None = None   # None: from the marker
    scene: str = "drum"
    scene_attrs: dict = field(default_factory=dict)
    dump_pattern: str = "post/dump.*.txt"
    mesh_pattern: str | None = "post/mesh.*.stl"
    contact_pattern: str | None = None    # contact dumps (dump local), converted at the end
    mesh_file: Path | None = None         # the mesh at rest (the deck's STL)
    dump_every: int | None = None         # steps between dumps (the converter's gap guard)
    x_offset: float = 0.0                 # law constant: x_mesh - x_rest = offset + sum(...)
    resume: Callable[[Path, int], Path] | None = None
    markers: dict = field(default_factory=dict)

    def get(self, key: str):
        v = getattr(self, key, None)
        return v if v is not None else self.markers.get(key)

    def law_origin(self) -> float | None:
        if self.t_ref is not None:
            return float(self.t_ref)
        s = self.get("oscillation_start_step")
        return None if s is None else int(s) * self.dt


class Renderer(Protocol):
    def digest(self, spec: Any) -> str: ...
    def spec_text(self, spec: Any) -> str: ...
    def render(self, spec: Any, deck_dir: Path) -> Plan: ...


MARKER_RE = re.compile(r"^\s*drumrheo:\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(\S+)")
EVENT_RE = re.compile(r"^\s*DRUMRHEO\s+(\w+)\s*(.*)$")


def parse_marker_line(line: str) -> dict:
    """Markers of one screen line.

    Two forms: ``drumrheo: key = value`` and ``DRUMRHEO <event> key value key value ...``
    (the deck templates' form; ``DRUMRHEO record_start step N ... end_step M`` gives
    ``oscillation_start_step`` = N and ``end_step`` = M).
    """
    m = MARKER_RE.match(line)
    if m:
        return {m.group(1): _number(m.group(2))}
    m = EVENT_RE.match(line)
    if not m:
        return {}
    ev, toks = m.group(1), m.group(2).split()
    out = {}
    for k, v in zip(toks[0::2], toks[1::2]):
        if re.fullmatch(r"[A-Za-z_]\w*", k):
            out[f"{ev}.{k}"] = _number(v)
    if ev == "record_start":
        if "record_start.step" in out:
            out["oscillation_start_step"] = out["record_start.step"]
        if "record_start.end_step" in out:
            out["end_step"] = out["record_start.end_step"]
    return out


def parse_markers(text: str) -> dict:
    """All markers of an engine screen (later ones win)."""
    out: dict = {}
    for ln in text.splitlines():
        out.update(parse_marker_line(ln))
    return out


def _number(v: str):
    for conv in (int, float):
        try:
            return conv(v)
        except ValueError:
            pass
    return v


# ---- the drum law and the engine's drum ------------------------------------------------
def drum_law(plan: Plan, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drum displacement and velocity along x at times ``t`` from the spec's law.

    x(t) = offset + sum_k A_k cos(2 pi f_k (t - t_ref) + phase_k) once the oscillation is on
    (t >= t_ref); the rest position 0 before.
    """
    t = np.asarray(t, dtype=float)
    t_ref = plan.law_origin()
    if t_ref is None:                     # not started yet: the drum is at rest
        return np.zeros(t.shape), np.zeros(t.shape)
    x = float(plan.x_offset) + oscillation.displacement(plan.forcing, t, t_ref)
    u = oscillation.velocity(plan.forcing, t, t_ref)
    tau = t - t_ref
    on = tau >= -0.5 * plan.dt
    return np.where(on, x, 0.0), np.where(on, u, 0.0)


def measured_displacement(rest_x: np.ndarray, dumped_x: np.ndarray) -> tuple[float, float]:
    """The mesh's axial displacement in a ``dump mesh/stl`` file, and its print bound.

    x is unchanged by the rotation about the x axis, so every vertex moved by the same d.
    Vertices are grouped by their rest x; the group printed with the finest absolute
    precision (nearest x = 0; LIGGGHTS prints 6 significant digits) gives d. The bound is
    the mean half-unit of the last printed digit of that group.
    """
    rx = np.unique(np.round(rest_x, 12))
    d_est = float(dumped_x.mean() - rest_x.mean())
    gap = float(np.diff(rx).min()) if len(rx) > 1 else 1.0
    best = (float("nan"), float("inf"))
    for c in rx:
        sel = np.abs(dumped_x - (c + d_est)) < 0.25 * gap
        if not sel.any():
            continue
        bound = float(dumpmod.stl_print_bound(dumped_x[sel]).mean())
        if bound < best[1]:
            best = (float(dumped_x[sel].mean() - c), bound)
    return best


class _Converter:
    """Turns complete dump files into rows of results.partial.h5, in step order."""

    def __init__(self, rd: RunDir, plan: Plan, writer: ResultsWriter):
        self.rd, self.plan, self.w = rd, plan, writer
        st = writer.steps
        self.last = int(st[-1]) if len(st) else -1
        mf = plan.mesh_file
        self.rest_x = (dumpmod.read_stl_vertices(mf)[:, 0]
                       if mf and Path(mf).is_file() else None)

    BATCH = 32           # dumps per HDF5 write (one resize/write/flush per batch)

    def poll(self, final: bool = False) -> int:
        rows: list = []
        try:
            return self._poll(final, rows)
        finally:
            self.w.append_many(rows)     # what was read, also if a later dump failed

    def _poll(self, final: bool, rows: list) -> int:
        files = dumpmod.dump_files(self.rd.path, self.plan.dump_pattern)
        meshes = dict(dumpmod.dump_files(self.rd.path, self.plan.mesh_pattern)) \
            if self.plan.mesh_pattern else {}
        n = 0
        for i, (step, path) in enumerate(files):
            if step <= self.last:
                continue
            if not final and i == len(files) - 1:
                break          # the newest file may still be being written
            de = self.plan.dump_every
            if not final and de and self.last >= 0 and step != self.last + de:
                # a directory listing taken while the engine writes can miss a file created
                # during it (readdir order is not creation order): wait for the next poll
                # instead of stepping over it, which would leave a gap for good
                break
            try:
                snaps = dumpmod.read_dump(path)
            except (ValueError, IndexError):
                if final:
                    raise
                break          # being (re)written by the engine: next poll
            if not snaps:             # an empty file: being written, or a full disk
                if final:
                    raise ValueError(f"dump {path.name} is empty (disk full?)")
                break
            parts = dumpmod.particles(snaps[-1])
            t = step * self.plan.dt
            x, u = drum_law(self.plan, np.array([t]))
            meas, bound = float("nan"), float("nan")
            if step in meshes and self.rest_x is not None:
                vx = dumpmod.read_stl_vertices(meshes[step])[:, 0]
                if len(vx) == len(self.rest_x):
                    meas, bound = measured_displacement(self.rest_x, vx)
            rows.append((step, t, parts, float(x[0]), float(u[0]), meas, bound))
            if len(rows) >= self.BATCH:
                self.w.append_many(rows)
                rows.clear()
            self.last = step
            n += 1
        return n


def _progress_bar(total: int | None, initial: int, enabled: bool, desc: str):
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, unit="step", file=sys.stderr, desc=desc,
                disable=not enabled, dynamic_ncols=True, mininterval=0.5)


def _children_cpu_s() -> float:
    """User + system CPU seconds of this process's reaped children (the engine segments)."""
    import resource
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return float(ru.ru_utime + ru.ru_stime)


def segment_screens(rd: RunDir) -> list[Path]:
    return sorted(rd.segments.glob("screen.*.txt"), key=lambda p: int(p.name.split(".")[1]))


def resumable_checkpoints(rd: RunDir) -> list:
    """The (step, file) checkpoints a run may resume from: non-empty, and reached by the
    stored thermo (the screen of a killed engine loses its last lines; a checkpoint past them
    would leave thermo rows missing). A resume takes the last."""
    seen = dumpmod.read_thermo("\n".join(p.read_text(errors="replace")
                                         for p in segment_screens(rd)))["step"]
    return [c for c in rd.checkpoints()
            if c[1].stat().st_size > 0 and len(seen) and c[0] <= int(seen.max())]


def _timestep_lines(text: str) -> list[str]:
    """LIGGGHTS' check/timestep/gran report lines (kept in status.json too)."""
    keys = ("rayleigh", "hertz time", "timestep/gran")
    return [ln.strip() for ln in text.splitlines() if any(k in ln.lower() for k in keys)][:20]


def _timestep_check(full: str, thermo: dict) -> dict:
    """check/timestep/gran: its warnings, and the largest dt / (Rayleigh, Hertz) time
    fractions if the deck put its vector in the thermo (``f_<id>[1] f_<id>[2]``)."""
    out: dict = {"lines": _timestep_lines(full)}
    cols = [c for c in thermo if "tscheck" in c or "timestep" in c]
    for c, label in zip(sorted(cols), ("dt_over_rayleigh_max", "dt_over_hertz_max")):
        v = np.asarray(thermo[c], dtype=float)
        v = v[np.isfinite(v)]
        if len(v):
            out[label] = float(v.max())
    return out


def _wait_converting(proc, poll: Callable[[], None], interval: float = 0.5) -> int:
    """Wait for the engine while a low-priority thread converts dumps (``poll``).

    The converter thread is niced to 19 (Linux: per thread), so that on a machine whose
    cores are all running engine ranks it takes only idle time; what it has not done by
    the end is done by the final poll, at normal priority.
    """
    stop = threading.Event()
    failure: list = []

    def loop():
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
        except (OSError, AttributeError):
            pass
        while not stop.wait(interval):
            try:
                poll()
            except Exception as exc:   # a conversion error must not kill the engine run
                failure.append(exc)
                return
    th = threading.Thread(target=loop, name="drumrheo-convert", daemon=True)
    th.start()
    try:
        rc = proc.wait()
    finally:
        stop.set()
        th.join()
    if failure:
        raise failure[0]
    return rc


# ---- health of a run -------------------------------------------------------------------
def fill_problem(markers: dict) -> str | None:
    """The fill's shortfall, from the deck's ``DRUMRHEO fill_result atoms n target N``."""
    n, target = markers.get("fill_result.atoms"), markers.get("fill_result.target")
    if isinstance(n, (int, float)) and isinstance(target, (int, float)) and n != target:
        return (f"fill: {int(n)} of {int(target)} grains inserted (the scene is too small "
                "or too crowded for insert/pack; a larger slab or fewer ranks)")
    return None


def health_problem(plan: Plan, f, thermo: dict) -> str | None:
    """What makes a finished engine run unusable, or None.

    Checked over every dump of results.partial.h5 and the thermo rows: the number of atoms
    is the same in every dump and every thermo row after the fill (the decks also stop
    the engine on a lost atom: ``thermo_modify lost error``), positions and velocities are
    finite, the grains are inside the drum (centre within R of the axis) or above the
    layer's base (centre above the lowest base grain), and there is at least one dump.
    """
    steps = f["dumps/step"][:]
    if len(steps) == 0:
        return "no dump was written"
    off = f["particles/offsets"][:]
    counts = np.diff(off)
    if len(np.unique(counts)) > 1:
        k = int(np.flatnonzero(counts != counts[0])[0])
        return (f"atom count changed: {int(counts[0])} atoms at step {int(steps[0])}, "
                f"{int(counts[k])} at step {int(steps[k])}")
    gaps = np.diff(steps)
    if len(gaps) and (gaps != gaps[0]).any():
        k = int(np.flatnonzero(gaps != gaps[0])[0])
        return f"dumps missing between steps {int(steps[k])} and {int(steps[k + 1])}"
    n0, end = plan.get("oscillation_start_step"), plan.get("end_step")
    if isinstance(n0, int) and int(steps[0]) != n0:
        return f"first dump at step {int(steps[0])}, not at the record start {n0}"
    if isinstance(end, int) and int(steps[-1]) != end:
        return f"last dump at step {int(steps[-1])}, not at the end step {end}"
    n_atoms = int(counts[0])
    fill_step = plan.markers.get("fill_result.step")
    if "atoms" in thermo and len(thermo["atoms"]):
        a = np.asarray(thermo["atoms"], dtype=float)
        s = np.asarray(thermo["step"], dtype=float)
        sel = s >= (float(fill_step) if isinstance(fill_step, (int, float)) else s.max())
        if sel.any() and (np.unique(a[sel]).size > 1 or a[sel][-1] != n_atoms):
            return (f"atom count in the thermo rows after the fill: {sorted(set(a[sel]))} "
                    f"(dumps: {n_atoms})")
    radius = plan.scene_attrs.get("radius")
    chunk = max(1, 2_000_000 // max(n_atoms, 1))          # dumps per read
    base_z = None
    for k0 in range(0, len(steps), chunk):
        a, b = int(off[k0]), int(off[min(k0 + chunk, len(steps))])
        pos = f["particles/pos"][a:b]
        vel = f["particles/vel"][a:b]
        typ = f["particles/type"][a:b]
        bad = ~(np.isfinite(pos).all(axis=1) & np.isfinite(vel).all(axis=1))
        if bad.any():
            k = k0 + int(np.searchsorted(off[k0 + 1:], a + np.flatnonzero(bad)[0], "right"))
            return f"non-finite position or velocity at step {int(steps[k])}"
        if plan.scene == "drum" and radius:
            r = np.hypot(pos[:, 1], pos[:, 2])
            out = r > float(radius)
            if out.any():
                i = int(np.flatnonzero(out)[0])
                k = k0 + int(np.searchsorted(off[k0 + 1:], a + i, "right"))
                return (f"a grain left the drum: centre {r[i]:.4g} m from the axis "
                        f"(R = {float(radius):.4g} m) at step {int(steps[k])}")
        elif plan.scene == "layer":
            mob, base = typ != 3, typ == 3
            if base.any():
                bz = float(pos[base, 2].min())
                base_z = bz if base_z is None else min(base_z, bz)
            if base_z is not None and mob.any() and float(pos[mob, 2].min()) < base_z:
                return (f"a grain fell below the base: z = {float(pos[mob, 2].min()):.4g} m "
                        f"< lowest base centre {base_z:.4g} m")
            if not mob.any():
                return "no mobile grain in a dump of the layer"
    return None


# ---- running ---------------------------------------------------------------------------
def run_spec(spec: Any, runs_dir: str | Path = "runs", name: str | None = None,
             nprocs: int = 1, renderer: Renderer | None = None, engine: Engine | None = None,
             progress: bool = True, convert_during: bool | None = None) -> dict:
    """Run ``spec`` in ``runs_dir/name`` (default name: the spec's name or digest).

    ``convert_during``: convert dumps while the engine runs (default: when the engine's
    ranks leave a core free, i.e. nprocs < cpu count; else after the engine ends).

    Returns the final status dict (``state`` done | failed). Raises InputError before the
    engine starts if the spec or the options are bad.
    """
    renderer = renderer or SpecRenderer()
    digest = renderer.digest(spec)       # the spec was validated when it was built
    check_nprocs("np", nprocs)
    engine = engine or Engine.find()
    engine.argv("in.liggghts", "log.liggghts", int(nprocs))   # mpirun present for np > 1
    run_name = check_name("name", name) if name is not None else \
        check_name("name", default_name(spec, digest))
    rd = RunDir(Path(runs_dir) / run_name)
    if not is_run_folder(rd.path):
        # never clean a folder drumrheo did not make
        raise InputError("name", run_name, "a new folder name or a drumrheo run folder",
                         f"{rd.path} exists and holds files that are not a drumrheo run")
    lockfd = rd.lock()
    try:
        if convert_during is None:
            convert_during = int(nprocs) < (os.cpu_count() or 1)
        return _run_locked(spec, rd, digest, int(nprocs), renderer, engine, progress,
                           convert_during)
    except Exception as exc:            # noqa: BLE001 - h5py raises RuntimeError on EFBIG
        if isinstance(exc, InputError):
            raise
        # disk full, an unreadable dump, ...: the run is failed, never left running. The
        # HDF5 file is not closed here: after a failed write HDF5's close retries it
        m = re.search(r"filename = '([^']*)'.*?errno = (\d+), error message = '([^']*)'",
                      str(exc), re.S)
        reason = (f"{m.group(1)}: {m.group(3)} (errno {m.group(2)}; disk full?)" if m else
                  one_line(f"{type(exc).__name__}: {exc}"))
        fields = dict(state="failed", engine_pid=None, error=reason,
                      log_tail=_last_screen_tail(rd))
        try:
            rd.write_status(**fields)
        except OSError:
            # a full disk has no room for the new status.json: results.partial.h5 goes
            # (a resume rebuilds it from the raw dumps, which are kept), then retry
            try:                 # truncate first: HDF5 still holds it open
                os.truncate(rd.partial, 0)
                rd.partial.unlink()
            except OSError:
                pass
            try:
                rd.write_status(**fields)
            except OSError:
                pass
        raise RunFailed(rd.path, reason) from exc
    finally:
        os.close(lockfd)


class RunFailed(ComputationFailed):
    """A run that could not be completed (status.json says failed when it could be written)."""

    def __init__(self, path: Path, reason: str):
        self.path, self.reason = Path(path), reason
        super().__init__(f"run {path} failed: {reason}")


def check_nprocs(field: str, nprocs) -> int:
    """MPI ranks: an integer from 1 to the machine's core count (more ranks than cores
    only slow a DEM run down, and too many sub-domains leave insert/pack no room)."""
    cores = os.cpu_count() or 1
    if isinstance(nprocs, bool) or not isinstance(nprocs, (int, np.integer)) \
            or not 1 <= int(nprocs) <= cores:
        raise InputError(field, nprocs, f"an integer from 1 to {cores} (the core count)")
    return int(nprocs)


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return f"; its last line: {lines[-1][:300]}" if lines else "; it printed nothing"


def _last_screen_tail(rd: RunDir) -> str:
    scr = segment_screens(rd) if rd.segments.is_dir() else []
    return log_tail(scr[-1]) if scr else ""


def default_name(spec: Any, digest: str) -> str:
    n = getattr(spec, "name", None)
    return f"{n}-{digest[:8]}" if n and n != "unnamed" else digest[:16]


def _keep_checkpoint_contacts(rd: RunDir, plan: Plan, start_step: int) -> None:
    """A resumed engine writes the contact snapshot of its first step (the checkpoint step)
    again, from its setup: measured, 15 % of those contacts then carry other tangential
    forces than the uninterrupted engine wrote (the trajectory is the same, bitwise). So the
    snapshot written before the kill is put aside and restored after the segment."""
    _restore_kept_contacts(rd)                 # from an earlier resume killed in turn
    if not plan.contact_pattern:
        return
    for stp, p in dumpmod.dump_files(rd.path, plan.contact_pattern):
        if stp == start_step:
            os.replace(p, p.with_name(p.name + ".kept"))


def _restore_kept_contacts(rd: RunDir) -> None:
    for p in (rd.path / "dump").glob("*.kept"):
        os.replace(p, p.with_name(p.name[:-len(".kept")]))


def _run_locked(spec, rd: RunDir, digest: str, nprocs: int, renderer: Renderer,
                engine: Engine, progress: bool, convert_during: bool = True) -> dict:
    t_call = time.monotonic()
    st = rd.status()
    if rd.is_done(digest):
        st["redone"] = False
        return st
    if st.get("spec_digest") not in (None, digest):
        raise InputError("name", rd.path.name, "a run folder holding the same spec "
                         f"(digest {str(st.get('spec_digest'))[:12]}) or a new name",
                         f"this spec's digest is {digest[:12]}")
    rd.create()
    stop_stale_engine(st.get("engine_pid"), rd.path)
    if not rd.spec_toml.exists():
        atomic_write_text(rd.spec_toml, renderer.spec_text(spec))
    if not st:
        rd.write_status(state="pending", name=rd.path.name, spec_digest=digest, np=nprocs,
                        created_at=now_iso())
    plan = renderer.render(spec, rd.deck)

    checkpoints = resumable_checkpoints(rd)
    resuming = bool(checkpoints) and st.get("state") in ("running", "failed")
    if not resuming:       # fresh start: nothing before the first checkpoint is kept
        for d in (rd.restart, rd.segments):
            for p in d.glob("*"):
                p.unlink()
        for pat in (plan.dump_pattern, plan.mesh_pattern, plan.contact_pattern):
            for _, p in (dumpmod.dump_files(rd.path, pat) if pat else []):
                p.unlink()
        for p in (rd.path / "dump").glob("*.kept"):
            p.unlink()
        rd.partial.unlink(missing_ok=True)
        checkpoints, st = [], {}
    wall = float(st.get("wall_time_s", 0.0))
    segments = list(st.get("segments", []))
    version = st.get("engine_version")
    plan.markers.update(st.get("markers", {}))
    for scr in segment_screens(rd):      # markers printed by the killed segments
        plan.markers.update(parse_markers(scr.read_text(errors="replace")))

    while True:
        start_step, restart_file = 0, None
        if checkpoints:
            start_step, restart_file = checkpoints[-1]
            if plan.resume is None:
                raise InputError("deck", "resume", "a deck with a resume form")
            input_file = plan.resume(restart_file, start_step)
        else:
            input_file = plan.input_file
        k = len(segment_screens(rd))
        screen = rd.segments / f"screen.{k}.txt"
        if restart_file is not None:      # stale dumps of the killed segment go: the
            for pat in (plan.dump_pattern, plan.mesh_pattern,   # the engine rewrites them
                        plan.contact_pattern):
                for stp, p in (dumpmod.dump_files(rd.path, pat) if pat else []):
                    if stp > start_step:
                        p.unlink()
            _keep_checkpoint_contacts(rd, plan, start_step)
        writer = ResultsWriter(rd)
        writer.truncate_after(start_step if restart_file else -1)
        conv = _Converter(rd, plan, writer)
        bar = _progress_bar(plan.get("end_step") or plan.max_steps, start_step, progress,
                            rd.path.name)
        cols: list = []
        mlock = threading.Lock()
        unhealthy: list = []          # a health check failed while the engine ran
        running: list = []

        def on_line(line: str, bar=bar, cols=cols):
            mk = parse_marker_line(line)
            if mk:
                with mlock:
                    plan.markers.update(mk)
                if "end_step" in mk:
                    bar.total = int(mk["end_step"])
                    bar.refresh()
                bad = fill_problem(mk)
                if bad and not unhealthy:     # no point simulating a half-filled scene
                    unhealthy.append(bad)
                    if running:
                        running[0].proc.terminate()
                return
            s = dumpmod.thermo_progress(line, cols)
            if s is not None and s > bar.n:
                bar.update(s - bar.n)

        t0 = time.monotonic()
        cpu0 = _children_cpu_s()
        proc = engine.launch(input_file, rd.path, screen, rd.segments / f"log.{k}.liggghts",
                             nprocs, on_line=on_line)
        running.append(proc)
        if unhealthy:
            proc.proc.terminate()
        seg = {"index": k, "start_step": start_step,
               "restart_file": str(restart_file.relative_to(rd.path)) if restart_file else None,
               "np": nprocs, "argv": proc.argv, "started_at": now_iso()}
        rd.write_status(state="running", name=rd.path.name, spec_digest=digest, np=nprocs,
                        engine=getattr(renderer, "engine", "liggghts"), engine_pid=proc.pid,
                        drumrheo_commit=drumrheo_commit(),
                        started_at=st.get("started_at") or now_iso(),
                        segments=segments + [seg], wall_time_s=wall, markers=plan.markers)
        last_marker_save = [dict(plan.markers)]

        def poll():
            if convert_during:
                conv.poll()
            with mlock:
                now = dict(plan.markers)
            if now != last_marker_save[0]:                # keep markers for a resume
                last_marker_save[0] = now
                rd.write_status(markers=now)

        rc = _wait_converting(proc, poll)
        if proc.write_error is not None:
            raise proc.write_error
        dtw = time.monotonic() - t0
        cpu_seg = _children_cpu_s() - cpu0
        bar.close()
        wall += dtw
        text = screen.read_text(errors="replace") if screen.exists() else ""
        # an engine profile may read its own banner (LAMMPS); LIGGGHTS' is the default
        version = getattr(engine, "parse_version", parse_version)(text) or version
        plan.markers.update(parse_markers(text))
        errors = engine_errors(text)
        # the engine's own CPU time (all ranks: mpirun reaps them): on a shared machine the
        # wall time says little about the cost of a run
        seg.update(rc=rc, wall_time_s=dtw, cpu_time_s=cpu_seg, finished_at=now_iso())
        segments.append(seg)
        _restore_kept_contacts(rd)
        if unhealthy:
            writer.close()
            rd.write_status(state="failed", engine_version=version, wall_time_s=wall,
                            segments=segments, engine_pid=None, log_tail=log_tail(screen),
                            markers=plan.markers, error=unhealthy[0])
            return rd.status()
        if rc == 0 and not errors:
            t_engine_end = t0 + dtw           # what follows is drumrheo's own time
            tc = time.monotonic()
            conv.poll(final=True)
            t_convert = time.monotonic() - tc
            break
        writer.close()
        if restart_file is not None and any("restart" in e.lower() for e in errors):
            restart_file.unlink()              # an unreadable (half-written) checkpoint
            checkpoints = checkpoints[:-1]
            continue
        rd.write_status(state="failed", engine_version=version, wall_time_s=wall,
                        segments=segments, engine_pid=None, log_tail=log_tail(screen),
                        markers=plan.markers,
                        error=(describe_engine_error(errors[0]) if errors
                               else f"engine exit code {rc}" + _last_line(text)))
        return rd.status()
    out = _finish(rd, plan, writer, digest, version, wall, segments)
    # drumrheo's own time around the engine (the bench reports it)
    return rd.write_status(driver_s={"before_engine": t0 - t_call,
                                     "after_engine": time.monotonic() - t_engine_end,
                                     "convert_after_engine": t_convert,
                                     "total": time.monotonic() - t_call}) \
        if out.get("state") == "done" else out


def _finish(rd: RunDir, plan: Plan, writer: ResultsWriter, digest: str, version, wall,
            segments) -> dict:
    texts = [p.read_text(errors="replace") for p in segment_screens(rd)]
    for t in texts:
        plan.markers.update(parse_markers(t))
    # log.liggghts: the engine's own logs (they echo the input commands), one per segment;
    # a killed segment's log may lack its last buffered lines: its screen is used then
    logs = []
    for i, scr in enumerate(segment_screens(rd)):
        lg = rd.segments / f"log.{scr.name.split('.')[1]}.liggghts"
        t = lg.read_text(errors="replace") if lg.is_file() else ""
        logs.append(t if "Total wall time" in t or "Loop time" in t[-4000:] else texts[i])
    full = "".join(f"# ---- drumrheo: engine segment {i} ----\n{t}"
                   for i, t in enumerate(logs))
    atomic_write_text(rd.log, full)
    thermo = dumpmod.read_thermo("\n".join(texts))
    last_step = int(thermo["step"][-1]) if len(thermo["step"]) else -1
    end_step = plan.get("end_step")
    if end_step is not None and last_step < int(end_step):
        writer.close()
        rd.write_status(state="failed", engine_version=version, wall_time_s=wall,
                        segments=segments, engine_pid=None, log_tail=log_tail(rd.log),
                        error=f"engine stopped at step {last_step} < end_step {end_step}")
        return rd.status()
    bad = fill_problem(plan.markers) or health_problem(plan, writer.f, thermo)
    if bad:
        writer.close()
        rd.write_status(state="failed", engine_version=version, wall_time_s=wall,
                        segments=segments, engine_pid=None, log_tail=log_tail(rd.log),
                        markers=plan.markers, error=bad)
        return rd.status()
    # the law from the final markers (a dump converted before a marker was read is redone)
    t = writer.f["dumps/time"][:]
    x, u = drum_law(plan, t)
    writer.f["drum/displacement"][:] = x
    writer.f["drum/velocity"][:] = u
    pref = dict(plan.phase_reference)
    if plan.law_origin() is not None:
        t0 = plan.law_origin()
        n0 = int(round(t0 / plan.dt))
        for k, v in (("t0", t0), ("osc_start_step", n0), ("time", t0), ("step", n0)):
            if pref.get(k) is None:
                pref[k] = v
    attrs = {"spec_digest": digest, "scene": plan.scene, "engine_version": version or "",
             "engine": str(plan.scene_attrs.get("engine", "liggghts")),
             "dt": float(plan.dt), "phase_reference": pref,
             "drumrheo_commit": drumrheo_commit(), "spec_toml": rd.spec_toml.read_text(),
             "markers": plan.markers}
    scene = dict(plan.scene_attrs)
    scene["forcing"] = [list(map(float, c)) for c in plan.forcing]
    n = len(t)
    if plan.contact_pattern:
        snaps = [dumpmod.read_contacts(p)
                 for _, p in dumpmod.dump_files(rd.path, plan.contact_pattern)]
        writer.write_contacts(snaps, plan.dt)
    writer.finalize(attrs, scene, thermo)
    return rd.write_status(state="done", engine_version=version, wall_time_s=wall,
                           segments=segments, engine_pid=None, finished_at=now_iso(),
                           n_dumps=n, timestep_check=_timestep_check(full, thermo),
                           markers=plan.markers, log_tail=None, error=None)


# ---- the adapter to the deck layer (harness.dem.spec / harness.dem.deck) -----------------------
class SpecRenderer:
    """Renderer over ``harness.dem.spec.Spec`` and ``deck.render_deck``/``render_resume``."""

    def digest(self, spec) -> str:
        return spec.digest()

    def spec_text(self, spec) -> str:
        return spec.to_toml()

    def render(self, spec, deck_dir: Path) -> Plan:
        from harness.dem import deck as deckmod
        rdk = deckmod.render_deck(spec, deck_dir)
        return plan_from_rendered(spec, rdk, deck_dir)


def plan_from_rendered(spec, rdk, deck_dir: Path) -> Plan:
    """A Plan from a :class:`harness.dem.deck.RenderedDeck`."""
    from harness.dem import deck as deckmod
    pref = dict(rdk.phase_reference)
    forcing = [tuple(map(float, c)) for c in spec.forcing.table()]
    t0 = pref.get("t0")
    n0 = pref.get("osc_start_step")
    # the deck's mesh sits at its written position at n0: offset x_D(t) - x_D(t0)
    x_off = oscillation.written_offset(forcing)
    run_dir = Path(rdk.run_dir).resolve()
    geom = rdk.geometry

    def resume(restart_file: Path, step: int) -> Path:
        r = deckmod.render_resume(spec, deck_dir, Path(restart_file).resolve(), step,
                                  run_dir=run_dir)
        return Path(r.input).resolve()

    return Plan(
        input_file=Path(rdk.input).resolve(), dt=float(spec.dt), forcing=forcing,
        phase_reference=pref, max_steps=int(rdk.max_steps) or None,
        t_ref=float(t0) if t0 is not None else None,
        oscillation_start_step=int(n0) if n0 is not None else None,
        scene=rdk.scene, scene_attrs=dict(rdk.scene_attrs),
        dump_pattern=rdk.dump_pattern, mesh_pattern=rdk.mesh_dump_pattern,
        contact_pattern=rdk.contact_dump_pattern,
        mesh_file=(Path(geom).resolve() if geom and str(geom).endswith(".stl") else None),
        x_offset=x_off, resume=resume, dump_every=int(spec.dump_every))
