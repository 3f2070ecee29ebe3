"""A soak: one sweep held under sustained faults, then let finish, then checked.

The sweep's own driver (``drumrheo sweep``) runs in its own session while this module kills,
at random intervals drawn from ``every`` (seconds), one of

* ``engine``  - a running point's LIGGGHTS (kill -9): the run ends ``failed``, the executor
  starts it again (``--requeue``) and it resumes from its newest checkpoint;
* ``worker``  - what runs the point: on the local pool the ``drumrheo run`` process (kill -9;
  its engine gets PDEATHSIG), on Slurm the array task (``scancel``);
* ``driver``  - the ``drumrheo sweep`` process (kill -9 of its session); started again at
  once: the local pool's runs die with it and resume, a Slurm array outlives it and is
  adopted.

When the fault phase is over the driver is let finish (started again while points are not
done), and the soak checks what the issue asks: every point ``done`` once (its ``finished_at``
never changes after it was first seen done), results bitwise equal to an undisturbed sweep of
the same file (:func:`harness.dem.store.results_difference`), no engine or ``drumrheo run``
left under the sweep's folder, no Slurm task of the sweep still queued or running, no lock
held, no partial results file. The report is one JSON object (:func:`soak`)."""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from continuum.tools.errors import InputError

KINDS = ("engine", "worker", "driver")


# ---- processes --------------------------------------------------------------------------
def processes():
    """(pid, parent pid, argv, cwd) of every process this user can see."""
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            cmd = [c.decode(errors="replace") for c in (p / "cmdline").read_bytes().split(b"\0")
                   if c]
            ppid = int((p / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cwd = os.path.realpath(os.readlink(p / "cwd"))
        except (OSError, ValueError, IndexError):
            continue
        yield int(p.name), ppid, cmd, cwd


def _under(path: str, root) -> bool:
    r = os.path.realpath(root)
    return path == r or path.startswith(r + os.sep)


def engines_under(root) -> list[int]:
    """Engines (LIGGGHTS, mpirun) whose working folder is under ``root``."""
    return [pid for pid, _, cmd, cwd in processes()
            if cmd and _under(cwd, root) and Path(cmd[0]).name in ("liggghts", "mpirun", "lmp")]


def engine_of(run_dir) -> int | None:
    """The LIGGGHTS process working in ``run_dir`` (None if there is none)."""
    r = os.path.realpath(run_dir)
    for pid, _, cmd, cwd in processes():
        if cwd == r and cmd and "liggghts" in Path(cmd[0]).name:
            return pid
    return None


def run_processes_under(root) -> dict[int, str]:
    """{pid: point name} of the ``drumrheo run ... --runs-dir D --name N`` processes whose D
    is ``root`` or under it (a sweep runs its points with D = RUNS/<sweep>)."""
    out = {}
    for pid, _, cmd, _ in processes():
        if "harness.cli" in cmd and "run" in cmd and "--name" in cmd and "--runs-dir" in cmd:
            try:
                d = cmd[cmd.index("--runs-dir") + 1]
                if _under(os.path.realpath(d), root):
                    out[pid] = cmd[cmd.index("--name") + 1]
            except IndexError:
                continue
    return out


# ---- the soak ---------------------------------------------------------------------------
@dataclass
class SoakConfig:
    sweep: Path
    runs_dir: Path
    executor: str = "local"                    # local | slurm
    jobs: int = 2
    minutes: float = 10.0                      # length of the fault phase
    max_kills: int | None = None               # ... or until this many kills (a short soak)
    every: tuple[float, float] = (10.0, 30.0)  # seconds between kills (uniform)
    seed: int = 0
    requeue: int = 3                           # per driver: resubmissions of a point
    kinds: tuple[str, ...] = KINDS
    reference: Path | None = None              # runs dir of an undisturbed sweep (else run one)
    finish_timeout_s: float = 3600.0
    log: list = field(default_factory=list, repr=False)

    def check(self) -> None:
        if self.executor not in ("local", "slurm"):
            raise InputError("--executor", self.executor, "local | slurm")
        if not (self.minutes > 0 and self.minutes <= 24 * 60):
            raise InputError("--minutes", self.minutes, "a number with 0 < minutes <= 1440")
        lo, hi = self.every
        if not (0 < lo <= hi <= 3600):
            raise InputError("--every", f"{lo} {hi}", "two numbers with 0 < LO <= HI <= 3600")
        if self.max_kills is not None and not 1 <= self.max_kills <= 100_000:
            raise InputError("--max-kills", self.max_kills, "an integer from 1 to 100000")
        bad = [k for k in self.kinds if k not in KINDS]
        if bad or not self.kinds:
            raise InputError("--kinds", ",".join(self.kinds), " | ".join(KINDS))


def sweep_argv(cfg: SoakConfig, runs_dir: Path) -> list[str]:
    """The ``drumrheo sweep`` command line the soak holds under faults."""
    return [sys.executable, "-m", "harness.cli", "sweep", str(cfg.sweep), "--executor",
            cfg.executor, "--jobs", str(cfg.jobs), "--requeue", str(cfg.requeue),
            "--runs-dir", str(runs_dir), "--json"]


def _env() -> dict:
    repo = str(Path(__file__).resolve().parents[2])
    pp = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": repo if not pp else f"{repo}{os.pathsep}{pp}"}


def _start(argv, log: Path) -> subprocess.Popen:
    out = open(log, "ab")
    try:
        return subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True, env=_env())
    finally:
        out.close()


def run_reference(cfg: SoakConfig, runs_dir: Path) -> float:
    """The sweep undisturbed into ``runs_dir`` (local pool, the same jobs): its wall seconds."""
    t0 = time.monotonic()
    argv = sweep_argv(SoakConfig(**{**asdict(cfg), "executor": "local", "log": []}), runs_dir)
    r = subprocess.run(argv, capture_output=True, text=True, env=_env())
    if r.returncode != 0:
        raise RuntimeError(f"the undisturbed sweep failed (exit {r.returncode}): "
                           f"{r.stderr.strip().splitlines()[-1:] or r.stdout[-300:]}")
    return time.monotonic() - t0


def _points(root: Path) -> list[str]:
    sw = json.loads((root / "sweep.json").read_text())
    return [r["name"] for r in sw["runs"]]


def _status(run_dir: Path) -> dict:
    from harness.dem.store import RunDir
    return RunDir(run_dir).status()


def _slurm_states(root: Path) -> dict[str, str]:
    """{JOB_IDX: state} that squeue reports for the sweep's array tasks (jobs.json)."""
    try:
        jobs = json.loads((root / "slurm" / "jobs.json").read_text())
    except (OSError, ValueError):
        return {}
    ids = sorted({str(a[0]) for v in jobs.values() for a in v.get("attempts", [])})
    if not ids:
        return {}
    r = subprocess.run(["squeue", "-h", "-r", "-j", ",".join(ids), "-o", "%i|%T"],
                       capture_output=True, text=True, timeout=60)
    return dict(ln.split("|", 1) for ln in r.stdout.split() if "|" in ln)


ACTIVE = ("PENDING", "RUNNING", "CONFIGURING", "COMPLETING")


class _Soak:
    def __init__(self, cfg: SoakConfig):
        self.cfg = cfg
        self.rng = random.Random(cfg.seed)
        self.runs = Path(cfg.runs_dir)
        self.runs.mkdir(parents=True, exist_ok=True)
        self.driver_log = self.runs / "soak-driver.log"
        self.driver: subprocess.Popen | None = None
        self.driver_starts = 0
        self.kills: list[dict] = []
        self.done_at: dict[str, str] = {}
        self.redone: list[str] = []
        self.root: Path | None = None
        self._turn = self.rng.randrange(len(cfg.kinds))
        self._points: list[str] | None = None

    def start_driver(self) -> None:
        self.driver = _start(sweep_argv(self.cfg, self.runs), self.driver_log)
        self.driver_starts += 1

    def watch(self) -> None:
        """Note when each point is first seen done; a second finish is a point done twice."""
        if self.root is None:
            from harness.dem.sweep import load_sweep
            self.root = self.runs / load_sweep(self.cfg.sweep).name
        if not (self.root / "sweep.json").is_file():
            return
        for n in self.points():
            st = _status(self.root / n)
            if st.get("state") == "done":
                f = str(st.get("finished_at"))
                if n in self.done_at and self.done_at[n] != f and n not in self.redone:
                    self.redone.append(n)
                self.done_at.setdefault(n, f)

    def kill_one(self, t: float) -> dict | None:
        """Kill a target of the kind whose turn it is (the kinds take turns, from a random
        first; the target within a kind is drawn); None when that kind has nothing to kill
        now (the caller asks again, and passes the turn on after a while)."""
        kind = self.cfg.kinds[self._turn]
        k = getattr(self, f"_kill_{kind}")()
        if k is not None:
            k.update(kind=kind, t_s=round(t, 1))
            self.kills.append(k)
            self.pass_turn()
        return k

    def pass_turn(self) -> None:
        self._turn = (self._turn + 1) % len(self.cfg.kinds)

    def _kill_engine(self):
        pids = [p for p in engines_under(self.root or self.runs)]
        if not pids:
            return None
        pid = self.rng.choice(sorted(pids))
        os.kill(pid, signal.SIGKILL)
        return {"pid": pid}

    def _kill_worker(self):
        if self.cfg.executor == "slurm":
            tasks = [t for t, st in (_slurm_states(self.root) if self.root else {}).items()
                     if st == "RUNNING"]
            if not tasks:
                return None
            task = self.rng.choice(sorted(tasks))
            subprocess.run(["scancel", task], capture_output=True, timeout=60)
            return {"task": task, "how": "scancel"}
        procs = run_processes_under(self.runs)
        if not procs:
            return None
        pid = self.rng.choice(sorted(procs))
        os.kill(pid, signal.SIGKILL)
        return {"pid": pid, "point": procs[pid]}

    def _kill_driver(self):
        d = self.driver
        if d is None or d.poll() is not None:
            return None
        os.killpg(d.pid, signal.SIGKILL)
        d.wait()
        self.start_driver()
        return {"pid": d.pid, "restarted": True}

    def points(self) -> list[str]:
        """The sweep's point names (sweep.json, written once by the first driver)."""
        if self._points is None:
            self._points = _points(self.root)
        return self._points

    def all_done(self) -> bool:
        return self.root is not None and (self.root / "sweep.json").is_file() and \
            all(_status(self.root / n).get("state") == "done" for n in self.points())


def soak(cfg: SoakConfig, progress: bool = True) -> dict:
    """Run the soak of ``cfg`` (:mod:`harness.dem.soak`): the report, with ``ok`` true when
    every check holds."""
    from harness.dem.store import results_difference
    cfg.check()
    s = _Soak(cfg)
    ref_runs = Path(cfg.reference) if cfg.reference else s.runs.parent / (s.runs.name + "-ref")
    from harness.dem.sweep import load_sweep
    name = load_sweep(cfg.sweep).name
    ref_wall = None
    if not (ref_runs / name / "sweep.json").is_file() or not all(
            _status(ref_runs / name / n).get("state") == "done"
            for n in _points(ref_runs / name)):
        ref_wall = run_reference(cfg, ref_runs)
    t0 = time.monotonic()
    s.start_driver()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=int(cfg.minutes * 60), desc=f"soak {name} ({cfg.executor})",
                   unit="s", leave=False)
    next_kill = t0 + s.rng.uniform(*cfg.every)
    ended_early = False
    while (now := time.monotonic()) - t0 < cfg.minutes * 60 and \
            (cfg.max_kills is None or len(s.kills) < cfg.max_kills):
        s.watch()
        if now >= next_kill:
            if s.kill_one(now - t0) is not None:
                next_kill = now + s.rng.uniform(*cfg.every)
            elif now - next_kill > cfg.every[1]:    # nothing of this kind to kill for long
                s.pass_turn()
                next_kill = now
        if s.driver.poll() is not None:
            if s.all_done():
                ended_early = True
                break
            s.start_driver()
        if bar is not None:
            bar.n = int(now - t0)
            bar.set_postfix(kills=len(s.kills), done=len(s.done_at))
            bar.refresh()
        time.sleep(0.25)
    if bar is not None:
        bar.close()
    fault_s = time.monotonic() - t0
    # let it finish: the driver to its end, started again while points are not done
    t_end = time.monotonic() + cfg.finish_timeout_s
    while time.monotonic() < t_end:
        if s.driver.poll() is None:
            s.watch()
            time.sleep(0.5)
            continue
        if s.all_done():
            break
        s.start_driver()
    s.watch()
    wall = time.monotonic() - t0
    time.sleep(1.0)                           # a killed engine's parent may still be reaping
    return _report(cfg, s, name, ref_runs, fault_s, wall, ref_wall, ended_early,
                   results_difference)


def _report(cfg, s: _Soak, name, ref_runs, fault_s, wall, ref_wall, ended_early, diff) -> dict:
    root = s.runs / name
    points = _points(root)
    failures = []
    states = {n: _status(root / n).get("state") for n in points}
    not_done = [n for n, v in states.items() if v != "done"]
    if not_done:
        failures.append(f"not done: {not_done}")
    if s.redone:
        failures.append(f"done twice: {s.redone}")
    differ = {}
    for n in points:
        if states[n] == "done":
            d = diff(ref_runs / name / n, root / n)
            if d:
                differ[n] = d
    if differ:
        failures.append(f"results differ from the undisturbed sweep: {differ}")
    orphans = {"engines": engines_under(root), "runs": sorted(run_processes_under(s.runs)),
               "slurm": sorted(t for t, st in _slurm_states(root).items() if st in ACTIVE)
               if cfg.executor == "slurm" else []}
    if any(orphans.values()):
        failures.append(f"left running: {orphans}")
    from harness.dem.executors import wait_unlocked
    from harness.dem.store import PARTIAL
    locked = [n for n in points if not wait_unlocked(root / n, timeout=0.0)]
    partial = [n for n in points if (root / n / PARTIAL).exists()]
    if locked:
        failures.append(f"locks held: {locked}")
    if partial:
        failures.append(f"partial results left: {partial}")
    if ended_early:
        failures.append(f"the sweep finished after {fault_s / 60:.1f} of {cfg.minutes} minutes "
                        f"of faults and {len(s.kills)} kills (give it more or longer points)")
    segs = {n: len(_status(root / n).get("segments", [])) for n in points}
    resumed = sum(1 for n in points if any(
        int(g.get("start_step") or 0) > 0 for g in _status(root / n).get("segments", [])[1:]))
    by_kind = {k: sum(1 for x in s.kills if x["kind"] == k) for k in KINDS}
    return {"sweep": name, "executor": cfg.executor, "jobs": cfg.jobs, "points": len(points),
            "minutes_under_faults": round(fault_s / 60, 2), "minutes_asked": cfg.minutes,
            "max_kills": cfg.max_kills,
            "every_s": list(cfg.every), "seed": cfg.seed, "requeue": cfg.requeue,
            "kills": len(s.kills), "kills_by_kind": by_kind,
            "driver_starts": s.driver_starts, "segments": sum(segs.values()),
            "points_resumed_from_checkpoint": resumed,
            "wall_s": round(wall, 1), "reference_wall_s": None if ref_wall is None
            else round(ref_wall, 1),
            "checks": {"every_point_done_once": not not_done and not s.redone,
                       "bitwise_equal_to_undisturbed": not differ and not not_done,
                       "no_orphan_process": not any(orphans.values()),
                       "no_stale_lock": not locked and not partial},
            "ok": not failures, "failures": failures, "kill_log": s.kills}


# ---- the committed record ------------------------------------------------------------------
BLOCK_START = "<!-- generated by drumrheo soak from dem_inputs/campaigns/soak/summary.json: do not edit -->"
BLOCK_END = "<!-- end of generated soak table -->"


def add_to_summary(path, rep: dict) -> dict:
    """The campaign's summary.json with this report under ``soaks[executor]`` (the kill log
    kept: a few dozen entries)."""
    from continuum.tools.io import write_json
    p = Path(path)
    doc = json.loads(p.read_text()) if p.is_file() else {}
    doc.setdefault("soaks", {})[rep["executor"]] = rep
    write_json(p, doc, indent=1)
    return doc


def readme_block(doc: dict) -> str:
    """The reliability table of the soaks in ``doc`` (summary.json), one row per executor."""
    L = [BLOCK_START, "",
         "| executor | points, workers | minutes under faults | kills: engine / worker / driver "
         "| driver starts | segments | every point done once | bitwise = undisturbed | no orphan "
         "| no stale lock |",
         "| --- | --- | ---: | --- | ---: | ---: | --- | --- | --- | --- |"]
    yes = {True: "yes", False: "**no**"}
    for ex in sorted(doc.get("soaks", {})):
        r = doc["soaks"][ex]
        k, c = r["kills_by_kind"], r["checks"]
        L.append(f"| {ex} | {r['points']}, {r['jobs']} | {r['minutes_under_faults']:.1f} | "
                 f"{r['kills']}: {k['engine']} / {k['worker']} / {k['driver']} | "
                 f"{r['driver_starts']} | {r['segments']} | {yes[c['every_point_done_once']]} | "
                 f"{yes[c['bitwise_equal_to_undisturbed']]} | {yes[c['no_orphan_process']]} | "
                 f"{yes[c['no_stale_lock']]} |")
    L += ["", "Kills every " + ", ".join(
        f"{doc['soaks'][ex]['every_s'][0]:g}–{doc['soaks'][ex]['every_s'][1]:g} s ({ex})"
        for ex in sorted(doc.get("soaks", {}))) + "; the undisturbed reference sweep ran once "
        "on the local pool; worker = the point's `drumrheo run` (local, kill -9) or its array "
        "task (Slurm, scancel).", BLOCK_END]
    return "\n".join(L)
