"""Sweeps: a base spec and grids over any spec field -> a list of runs with stable names.

SWEEP.toml::

    name = "omega-scan"                  # the sweep folder: <runs-dir>/<name>/
    base = "../examples/tiny-drum.toml"  # a spec file (relative to SWEEP.toml) ...
    # [base] ...                         # ... or the spec inline as a table
    [grid]                               # the cartesian product of these lists, in order
    "scene.omega" = [0.5, 1.0]
    "forcing.components[0].frequency" = [2.0, 4.0]
    [[cases]]                            # optional: single runs with their own overrides
    "scene.omega" = 2.0                  # (one-at-a-time variations), run after the grid
    "grains.youngs_modulus" = 2e7

Run k of the product is named ``<k:03d>-<leaf><value>-...`` (e.g. ``001-omega0.5-
frequency4``): the name depends only on the sweep file, so running the same sweep again
finds the same folders. Every run's spec is built and validated before anything starts.

Execution goes through an :class:`Executor`: a task is one ``drumrheo run`` command line
(spec file, runs dir, name, ranks), so a cluster back end only has to launch command lines.
:class:`LocalExecutor` runs J of them side by side (two 1-rank jobs beat one 2-rank job
here); Dask and Slurm (a job array) are in :mod:`harness.dem.executors`, chosen with
``--executor`` or the sweep file's ``[executor]`` table (kept in :attr:`Sweep.executor`). A killed sweep is resumed by running it again: finished runs (status ``done``, same
digest) are skipped, a run killed half way resumes from its checkpoint.
"""
from __future__ import annotations

import itertools
import json
import re
import sys
import threading
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from continuum.tools.errors import InputError
from continuum.tools.io import atomic_write_text, write_json
# the executors live beside the sweep; re-exported here (harness.dem.sweep.LocalExecutor)
from harness.dem.executors import (Executor, LocalExecutor, RunTask,  # noqa: F401
                                   executor_options)
from harness.dem.store import RunDir, check_name, now_iso


@dataclass(frozen=True)
class SweepRun:
    name: str
    overrides: dict
    spec: Any


@dataclass(frozen=True)
class Sweep:
    name: str
    source: Path
    runs: tuple[SweepRun, ...]
    executor: dict = field(default_factory=dict)    # the [executor] table, checked later


# ---- building --------------------------------------------------------------------------
_INDEX_RE = re.compile(r"^(\w+)\[(\d+)\]$")


def set_dotted(d: dict, key: str, value) -> None:
    """``d["a"]["b"][0]["c"] = value`` for key ``a.b[0].c`` (creating tables as needed)."""
    parts = key.split(".")
    cur: Any = d
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        m = _INDEX_RE.match(part)
        if m:
            name, idx = m.group(1), int(m.group(2))
            lst = cur.setdefault(name, [])
            if not isinstance(lst, list) or idx >= len(lst):
                raise InputError(f"grid.{key}", value, f"an existing list element "
                                 f"({name} has {len(lst) if isinstance(lst, list) else 0})")
            if last:
                lst[idx] = value
            else:
                cur = lst[idx]
        else:
            if last:
                cur[part] = value
            else:
                cur = cur.setdefault(part, {})
                if not isinstance(cur, dict):
                    raise InputError(f"grid.{key}", value, "a path through TOML tables")


def _fmt(v) -> str:
    s = f"{v:g}" if isinstance(v, float) else str(v)
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", s)


def run_name(k: int, overrides: dict) -> str:
    leaf = [re.sub(r"\[\d+\]", "", key.split(".")[-1]) for key in overrides]
    tail = "-".join(f"{lf}{_fmt(v)}" for lf, v in zip(leaf, overrides.values()))
    return (f"{k:03d}-{tail}" if tail else f"{k:03d}")[:120]


def load_sweep(path: str | Path, spec_from_dict: Callable | None = None) -> Sweep:
    """Read SWEEP.toml, build and validate every run's spec (InputError on the first bad)."""
    import copy
    path = Path(path)
    if not path.is_file():
        raise InputError("sweep", str(path), "an existing SWEEP.toml")
    doc = _read_toml("sweep", path)
    if spec_from_dict is None:
        from harness.dem.spec import Spec
        spec_from_dict = Spec.from_dict
    unknown = sorted(set(doc) - {"name", "base", "grid", "cases", "executor"})
    if unknown:
        raise InputError(f"sweep.{unknown[0]}", doc[unknown[0]],
                         "name | base | grid | cases | executor")
    executor = doc.get("executor", {})
    if not isinstance(executor, dict):
        raise InputError("sweep.executor", executor, "a table of executor options")
    name = doc.get("name", path.stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.+-]+", name):
        raise InputError("sweep.name", name, "a word of letters, digits, _ . + -")
    check_name("sweep.name", name)
    base = doc.get("base")
    if isinstance(base, str):
        bp = (path.parent / base).resolve()
        if not bp.is_file():
            raise InputError("sweep.base", base, "a spec TOML file (relative to SWEEP.toml)")
        base = _read_toml("sweep.base", bp)
    if not isinstance(base, dict):
        raise InputError("sweep.base", base, "a spec file name or an inline [base] table")
    grid = doc.get("grid", {})
    if not isinstance(grid, dict):
        raise InputError("sweep.grid", grid, "a table of field = [values]")
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise InputError(f"grid.{k}", v, "a non-empty list of values")
    cases = doc.get("cases", [])
    if not isinstance(cases, list) or not all(isinstance(c, dict) and c for c in cases):
        raise InputError("sweep.cases", cases, "an array of tables [[cases]] of field = value")
    keys = list(grid)
    # the grid first, then the cases (one-at-a-time variations, e.g. numerics checks): on a
    # machine with less CPU than planned the main results come first
    combos = ([dict(zip(keys, combo)) for combo in itertools.product(*(grid[key] for key in keys))]
              if (keys or not cases) else []) + [dict(c) for c in cases]
    runs = []
    for k, over in enumerate(combos):
        d = copy.deepcopy(base)
        for key, v in over.items():
            set_dotted(d, key, v)
        rn = check_name(f"sweep run name (point {k})", run_name(k, over))
        d["name"] = f"{name}-{rn}"[:100]
        runs.append(SweepRun(rn, over, spec_from_dict(d)))
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise InputError("sweep.grid", keys, "values that give distinct run names")
    seen: dict = {}
    for r in runs:              # the same physics twice is a mistake, not two runs
        key = _physics_digest(r.spec)
        if key in seen:
            raise InputError("sweep.grid", r.overrides, "points that give distinct specs",
                             f"run {r.name} is the same spec as {seen[key]}")
        seen[key] = r.name
    if executor:
        executor_options(executor)                  # bad options refused before any run
    return Sweep(name, path, tuple(runs), dict(executor))


def _physics_digest(spec) -> str:
    """Digest of a spec without its name (two runs with equal digests are duplicates)."""
    import hashlib
    if not hasattr(spec, "to_dict"):
        return repr(spec)
    d = dict(spec.to_dict())
    d.pop("name", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()


def _read_toml(field: str, path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise InputError(field, str(path), "a UTF-8 TOML file",
                         f"byte {exc.start} is not UTF-8") from None
    except OSError as exc:
        raise InputError(field, str(path), "a readable TOML file",
                         exc.strerror or str(exc)) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(field, str(path), "valid TOML", why=str(exc)) from None




# ---- running ---------------------------------------------------------------------------
def run_sweep(sweep: Sweep, runs_dir: str | Path = "runs", jobs: int = 1, nprocs: int = 1,
              executor: Executor | None = None, progress: bool = True,
              engine: str = "liggghts") -> dict:
    """Run every run of ``sweep`` not finished yet; returns a summary (also sweep.json).

    ``engine``: liggghts (runs in ``runs_dir/<sweep>/``) or lammps (``<sweep>-lammps/``)."""
    from tqdm import tqdm
    from harness.dem.lammps import engine_digest
    root = Path(runs_dir) / (sweep.name if engine == "liggghts" else f"{sweep.name}-{engine}")
    (root / "specs").mkdir(parents=True, exist_ok=True)
    manifest = root / "sweep.json"
    tasks, rows = [], []
    for r in sweep.runs:
        rd = RunDir(root / r.name)
        digest = engine_digest(r.spec, engine)
        row = {"name": r.name, "run_dir": str(rd.path), "overrides": r.overrides,
               "spec_digest": digest}
        if rd.is_done(digest):
            row.update(state="done", action="skipped (finished before)")
        else:
            sp = root / "specs" / f"{r.name}.toml"
            atomic_write_text(sp, r.spec.to_toml())
            argv = (sys.executable, "-m", "harness.cli", "run", str(sp.absolute()), "--runs-dir",
                    str(root.absolute()), "--name", r.name, "--np", str(int(nprocs)), "--json",
                    "--no-progress") + (("--engine", engine) if engine != "liggghts" else ())
            tasks.append((row, RunTask(r.name, argv, rd.path, digest)))
            row.update(state=rd.status().get("state", "pending"), action="queued")
        rows.append(row)

    def save():
        write_json(manifest, {"sweep": sweep.name, "source": str(sweep.source),
                              "updated_at": now_iso(), "runs": rows})
    save()
    ex = executor or LocalExecutor(jobs)
    lock = threading.Lock()
    bar = tqdm(total=len(rows), initial=len(rows) - len(tasks), unit="run", file=sys.stderr,
               desc=f"sweep {sweep.name}", disable=not progress)
    futs = []
    # a batch back end (a Slurm job array) takes all points at once
    submitted = (ex.submit_all([t for _, t in tasks]) if hasattr(ex, "submit_all")
                 else [ex.submit(t) for _, t in tasks])
    for (row, task), fut in zip(tasks, submitted):

        def done(f, row=row, task=task):
            st = RunDir(task.run_dir).status()
            with lock:
                row.update(state=st.get("state", "failed"), action="ran",
                           exit_code=f.result() if not f.exception() else None,
                           segments=len(st.get("segments", [])),
                           error=st.get("error") or (str(f.exception()) if f.exception()
                                                     else None))
                save()
                bar.update(1)
        fut.add_done_callback(done)
        futs.append(fut)
    for f in futs:
        f.exception()
    ex.shutdown()
    bar.close()
    with lock:              # a done-callback may still be saving on the executor's thread
        save()
    n_done = sum(r["state"] == "done" for r in rows)
    return {"sweep": sweep.name, "engine": engine, "sweep_dir": str(root),
            "executor": getattr(ex, "kind", type(ex).__name__), "n_runs": len(rows),
            "n_done": n_done, "n_ran": len(tasks),
            "n_skipped": len(rows) - len(tasks), "runs": rows}
