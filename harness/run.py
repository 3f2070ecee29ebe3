"""One reader of a run folder: what it was asked, what happened, what it made.

``Run(path)`` (a run folder, or its results.h5) in the spirit of signac's job: one object holds
the run's state point and documents, every consumer reads through it, and nothing else parses
``spec.toml`` or ``status.json``.

* ``.spec`` — the run's own spec.toml as written when it started (a dict; {} if absent or
  unreadable), ``.typed_spec`` — the same validated as ``harness.dem.spec.Spec``;
* ``.kind`` — "drum" | "layer" (the spec's scene, else the results' attribute);
* ``.seed`` — the spec's seed, or the spec default where it names none (``seed_recorded``);
* ``.status`` / ``.state`` / ``.markers`` — status.json ({} if absent), its state and the
  markers the deck printed; ``.cost`` — engine CPU (``store.run_cpu``);
* ``.spinup`` — what the deck's steady-flow detection decided (markers);
* ``.results`` — ``store.Results`` of a finished run (InputError naming the folder otherwise);
* ``.scene`` / ``.forcing`` / ``.clock`` — the results' scene, its forcing table [(A, f, phi)],
  and (dump times on the law's clock, the phase reference t0);
* ``.flow`` — ``flow_state.json`` (the camera record's measured flow state) or None.

It sits on ``harness.dem`` only (the layer test: between dem and tracks), so the tracks and
everything above read runs through it.
"""
from __future__ import annotations

import json
import math
import tomllib
from functools import cached_property
from pathlib import Path

import numpy as np

from continuum.tools.errors import InputError


FLOW_STATE_FILE = "flow_state.json"


def phase_reference_time(attrs: dict) -> float:
    """Sim time [s] that is t = 0 of the oscillation law, from results attrs."""
    pr = attrs.get("phase_reference", {})
    if isinstance(pr, str):
        import json
        try:
            pr = json.loads(pr)
        except ValueError:
            pr = {}
    if not isinstance(pr, dict):
        return 0.0
    for k in ("t0", "t_ref", "t_ref_s", "sim_time"):
        v = pr.get(k)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
            return float(v)
    dt = pr.get("dt")
    for k in ("osc_start_step", "step"):          # the record-start step n0: t0 = n0 dt
        n0 = pr.get(k)
        if isinstance(n0, int) and not isinstance(n0, bool) and isinstance(dt, (int, float)):
            return n0 * float(dt)
    return 0.0



def component_index(rows, by: tuple[str, ...] = ("run",)) -> list[int]:
    """The forcing component's index ``k`` of each summary row: the row's own ``"k"`` (its
    index in the run's forcing table) or, in summaries written before rows carried it, the rank
    of its frequency among the distinct frequencies of the rows with the same ``by`` keys
    (every forcing table of the project lists its components by increasing f). Rows of one
    run from two documents are joined on (run, k), never on rounded frequencies."""
    freqs: dict = {}
    for r in rows:
        if "k" not in r:
            freqs.setdefault(tuple(r.get(b) for b in by), set()).add(float(r["f"]))
    rank = {key: {f: i for i, f in enumerate(sorted(fs))} for key, fs in freqs.items()}
    return [int(r["k"]) if "k" in r else rank[tuple(r.get(b) for b in by)][float(r["f"])]
            for r in rows]


def default_seed() -> int:
    """The spec's default seed (runs whose spec names none)."""
    from harness.dem.spec import Numerics
    return Numerics().seed


class Run:
    def __init__(self, path):
        p = Path(path)
        self.path = p.parent if p.suffix == ".h5" else p

    def __repr__(self) -> str:
        return f"Run({str(self.path)!r})"

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def dir(self):
        from harness.dem.store import RunDir
        return RunDir(self.path)

    # --- what it was asked -------------------------------------------------------------------
    @cached_property
    def spec(self) -> dict:
        try:
            return tomllib.loads((self.path / "spec.toml").read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            return {}

    @cached_property
    def typed_spec(self):
        from harness.dem.spec import load_spec
        return load_spec(self.path / "spec.toml")

    @property
    def kind(self) -> str | None:
        k = self.spec.get("scene", {}).get("kind")
        if k is None and (self.path / "results.h5").is_file():
            try:
                k = self.results.kind
            except InputError:
                k = None
        return k

    @property
    def seed_recorded(self) -> bool:
        return "seed" in self.spec.get("numerics", {})

    @property
    def seed(self) -> int:
        return int(self.spec.get("numerics", {}).get("seed", default_seed()))

    # --- what happened ---------------------------------------------------------------------------
    @property
    def status(self) -> dict:
        st = self.dir.status()
        return st if isinstance(st, dict) else {}

    @property
    def state(self) -> str | None:
        return self.status.get("state")

    @property
    def markers(self) -> dict:
        m = self.status.get("markers", {})
        return m if isinstance(m, dict) else {}

    @property
    def cost(self) -> dict:
        from harness.dem.store import run_cpu
        return run_cpu(self.status)

    @property
    def cpu_min(self) -> float:
        return self.cost["cpu_s"] / 60.0

    @property
    def spinup(self) -> dict:
        """The deck's steady-flow detection: steady, chunks, the last relative change of the
        mean KE ({} where the deck printed none)."""
        m = self.markers
        if "spinup_result.steady" not in m:
            return {}
        return {"steady": bool(int(m["spinup_result.steady"])),
                "chunks": int(m.get("spinup_result.chunks", 0)),
                "last_rel_change": float(m.get("spinup.rel_change", float("nan")))}

    # --- what it made ----------------------------------------------------------------------------
    @cached_property
    def results(self):
        from harness.dem.store import load_results
        try:
            return load_results(self.path)
        except FileNotFoundError as exc:
            raise InputError("RUN_DIR", str(self.path), "a finished run folder with results.h5",
                             str(exc)) from None

    @property
    def scene(self) -> dict:
        return dict(self.results.scene or {})

    @property
    def forcing(self) -> list:
        """The forcing table [(A [m], f [Hz], phi [rad]), ...] the run recorded."""
        return list(self.scene.get("forcing", []))

    @property
    def clock(self) -> tuple[np.ndarray, float]:
        """(dump times on the oscillation law's clock [s], the law's t0 in sim time [s])."""
        res = self.results
        t_ref = phase_reference_time(res.attrs)
        return np.asarray(res.time, float) - t_ref, t_ref

    @property
    def flow(self) -> dict | None:
        """flow_state.json (``harness.tracks.from_dem.write_flow_state``) or None."""
        try:
            return json.loads((self.path / FLOW_STATE_FILE).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
